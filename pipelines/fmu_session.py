"""One FMI 2.0 or FMI 3.0 Co-Simulation instance of the StewartPlatform FMU, driven through fmpy.

The FMU's modelDescription decides: FMI 2.0 through fmpy's FMU2Slave, FMI 3.0 through FMU3Slave
(:mod:`pipelines.fmu3_api`: the inputs and outputs as arrays, one set and one get per row, the same
rows and buffers), so a run, a replay or a sweep of either FMU logs the same apart from its identity.

:class:`FmuSession` does the FMI life cycle -- instantiate, set parameters, setupExperiment,
enter/exit initialization, doStep per communication point, terminate, freeInstance -- and steps a
whole :class:`~pipelines.record.StepBatch` worth of inputs in one call.  :meth:`FmuSession.reset`
starts the next simulation on the same instance (fmi2Reset and a new setup): ``stewart run`` and
``stewart replay`` run one simulation per session, a sweep worker one per case.

Why the raw ctypes functions: fmpy's ``FMU2Slave.setReal``/``getReal`` build two ctypes arrays
from Python lists on every call, and ``doStep`` raises on fmi2Discard.  The runner instead calls
the same C functions fmpy has loaded and typed (``slave.dll.fmi2DoStep`` etc.) with value
reference arrays built once and numpy buffers passed by pointer, and reads the fmi2Status that
``fmi2DoStep`` returns, so a discarded step is data (a status event), not an exception.

The infeasible-pose policy (the FMU's ``infeasible_pose_policy``) decides what an infeasible step
returns: ``hold`` fmi2OK, ``warning`` fmi2Warning, ``discard`` fmi2Discard with the step not
accepted.  After an fmi2Discard, :meth:`FmuSession.step_batch` repeats that doStep once,
unchanged (same inputs, same communication point), which the FMU accepts with its outputs held:
so every communication point is accepted, none is lost and none is retried more than once.  The
step keeps the fmi2Discard as its ``fmi_status``.  Tunable parameters change between steps
through :meth:`FmuSession.set_parameters`.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import shutil
import sys
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

import stewart_core as sc

from . import fmu3_api
from .errors import FmuError, described
from .record import FMI_DISCARD, FMI_ERROR, FMI_WARNING, INPUT_NAMES, OUTPUT_NAMES
from .tempdirs import owned_prefix, remove_stale

#: Variant names in code order (the FMU's Integer ``variant`` parameter is the code).
VARIANTS = tuple(v.name for v in sc.vocabulary.VARIANTS)


#: Prefix of the directories the FMU is extracted into, under $TMPDIR; the pid that follows lets
#: the next run remove what a killed or crashed run left behind (:func:`remove_stale_extractions`).
EXTRACT_PREFIX = "stewart_fmu_run_"


def extraction_prefix(pid: int | None = None) -> str:
    return owned_prefix(EXTRACT_PREFIX, pid)


def remove_stale_extractions(pid: int | None = None) -> int:
    """Remove extraction directories in $TMPDIR of processes that no longer run (a SIGKILL or a
    crash cannot clean up after itself), or all of ``pid``'s.  Returns how many were removed."""
    return remove_stale(EXTRACT_PREFIX, pid)


#: The file in the extraction directory that takes what the dynamic loader writes to stderr while
#: it loads the FMU's library: a damaged library (corrupt relocations) makes ld.so print an
#: assertion and end the process with exit 127; the waiting process names that line instead.
LOADER_LOG = "loader.log"


def _loading(log: Path, what: str, path: Path, fn: Any, *args: Any, **kwargs: Any) -> Any:
    """:func:`_fmu_call` with file descriptor 2 sent into ``log`` for the call (the loader writes
    there, not through Python); what it wrote goes on to stderr once the call is back."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(log, "wb") as fh:
            os.dup2(fh.fileno(), 2)
            try:
                return _fmu_call(what, path, fn, *args, **kwargs)
            finally:
                os.dup2(saved, 2)
    finally:
        os.close(saved)
        with contextlib.suppress(OSError):
            text = log.read_text(errors="replace")
            log.unlink()
            if text.strip():
                sys.stderr.write(text)


def loader_message(pid: int) -> str:
    """The last line the dynamic loader wrote while process ``pid`` (which died) loaded its FMU."""
    for path in Path(tempfile.gettempdir()).glob(f"{extraction_prefix(pid)}*/{LOADER_LOG}"):
        with contextlib.suppress(OSError):
            lines = [ln.strip() for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
            if lines:
                return lines[-1]
    return ""


def _fmu_call(what: str, path: Path, fn: Any, *args: Any, **kwargs: Any) -> Any:
    """fmpy's reading/extracting/loading of the FMU file ``path``; its failures (zip, XML, dlopen
    errors, bare Exceptions) become an FmuError naming the file."""
    try:
        return fn(*args, **kwargs)
    except Exception as exc:  # noqa: BLE001 -- only around the one fmpy call
        raise FmuError(f"{what} the FMU {path} failed: {described(exc)}") from None


def checked_model_description(fmu_path: Path, validate: bool = True) -> Any:
    """fmpy's model description of the FMU at ``fmu_path``, once it is known to be a Co-Simulation
    FMU with every variable the runner sets and reads.  Raises :class:`FmuError` naming the file
    (a file that is no FMU, another model, an FMU of an older interface).  ``validate``: check the
    XML against the FMI schema too (fmpy's default; loading the schema is 20 ms of a process's first
    read): False for a file already checked, e.g. the copy a study's worker runs."""
    from fmpy import read_model_description

    md = _fmu_call("reading", Path(fmu_path), read_model_description, str(fmu_path), validate=validate)
    if md.coSimulation is None:
        raise FmuError(f"{fmu_path} is not a Co-Simulation FMU")
    # FMI 3.0: the scalars the runner names are elements of the FMU's arrays (pipelines.fmu3_api)
    names = set(fmu3_api.element_names(md)) if fmu3_api.is_fmi3(md) else {v.name for v in md.modelVariables}
    missing = [n for n in (*INPUT_NAMES, *OUTPUT_NAMES, "status", "variant", "estimate_derivatives",
                           "infeasible_pose_policy", *(s.name for s in sc.PARAM_SPECS)) if n not in names]
    if missing:
        raise FmuError(f"{fmu_path} lacks {len(missing)} expected variables, e.g. {missing[:3]} "
                       "(rebuild it with `stewart build-fmu`)")
    return md


class FmuSession:
    """A running FMU instance.  Use as a context manager; :meth:`close` is idempotent.

    fmu_path: the .fmu file; params: platform parameters written to the FMU's parameters (a
    :class:`~stewart_core.PlatformParams`, or its flat form ``{name: value}``, written as it is: the
    FMU validates them); step_size: communication step h [s]; variant: ``full`` | ``no_spin`` |
    ``massless_legs``; estimate_derivatives: let the FMU estimate pose_dot/pose_ddot from past poses;
    stop_time [s] for setupExperiment; first_inputs: the inputs of t = 0 (see INPUT_NAMES).

    One instance serves many simulations: :meth:`reset` ends the current one and initialises the
    next (fmi2Reset, or a fresh instance from the same extracted files after a failure), so a study
    pays for the unzip and the library load once.  :meth:`instantiated` gives an instance with no
    simulation set up yet.  ``instances`` and ``resets`` count both ways of starting over.
    """

    def __init__(self, fmu_path: Path, params: sc.PlatformParams | Mapping[str, float], step_size: float, *,
                 variant: str = "full", estimate_derivatives: bool = False, stop_time: float | None = None,
                 first_inputs: np.ndarray | None = None, policy: int | None = None):
        self._open(fmu_path)
        try:
            self._setup(params, step_size, variant, estimate_derivatives, stop_time, first_inputs, policy)
        except BaseException:
            self.close()
            raise

    @classmethod
    def instantiated(cls, fmu_path: Path, validate: bool = True) -> FmuSession:
        """The FMU extracted, loaded and instantiated, nothing set up: call :meth:`reset` before stepping.
        ``validate``: its model description against the FMI schema (:func:`checked_model_description`)."""
        self = cls.__new__(cls)
        self._open(fmu_path, validate)
        return self

    def _open(self, fmu_path: Path, validate: bool = True) -> None:
        """Read the model description, extract the FMU, load its library and instantiate it."""
        from fmpy import extract
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2Real

        self.fmu_path = Path(fmu_path)
        self.step_size = 0.0
        self.messages: list[tuple[int, str]] = []
        self.current_step = 0
        self.instances = self.resets = 0
        self._slave: Any = None
        self._initialized = False
        self._failed = False
        self._unzip_dir: str | None = None
        self.model_description = md = checked_model_description(self.fmu_path, validate)
        self.guid = md.guid
        #: FMI 3.0 FMU (arrays, fmpy's FMU3Slave; pipelines.fmu3_api) or FMI 2.0
        self.fmi3 = fmu3_api.is_fmi3(md)
        self._api = "fmi3" if self.fmi3 else "fmi2"
        self._variables = variables = {v.name: v for v in md.modelVariables}
        #: the FMU's default infeasible_pose_policy (its start value) and the one in effect
        self.default_policy = int(variables["infeasible_pose_policy"].start)
        self.policy = self.default_policy

        elements = fmu3_api.element_names(md) if self.fmi3 else {}

        def vrs(names) -> Any:
            if self.fmi3:      # the parameters and status are scalars with their FMI 2.0 value references
                return (ctypes.c_uint * len(names))(*(elements[n][0] for n in names))
            return (ctypes.c_uint * len(names))(*(variables[n].valueReference for n in names))

        self._in_vr, self._n_in = vrs(INPUT_NAMES), len(INPUT_NAMES)
        self._out_vr, self._n_out = vrs(OUTPUT_NAMES), len(OUTPUT_NAMES)
        self._status_vr = vrs(["status"])
        self._param_names = [s.name for s in sc.PARAM_SPECS]
        self._param_vr = list(vrs(self._param_names))
        if self.fmi3:
            self._in_arrays = fmu3_api.array_layout(md, INPUT_NAMES)[0]
            self._out_arrays = fmu3_api.array_layout(md, OUTPUT_NAMES)[0]
        self._in_buf = np.zeros(self._n_in)
        self._out_buf = np.zeros(self._n_out)
        self._status_buf = (ctypes.c_int * 1)()
        self._in_ptr = self._in_buf.ctypes.data_as(ctypes.POINTER(fmi2Real))
        self._out_ptr = self._out_buf.ctypes.data_as(ctypes.POINTER(fmi2Real))

        # The FMU reports why a step was discarded through the logger; keep those messages (with the
        # step they belong to) for the status events instead of printing them.
        def log(_env, _instance, status, _category, message):
            # an FMI 2.0 message is a printf format: '%%' is one '%' (FMI 3.0's are plain text)
            text = message.decode("utf-8", "replace").replace("%%", "%") if message else ""
            self.messages.append((self.current_step, text))

        self._log3 = fmu3_api.logger(lambda item: self.messages.append(item), lambda: self.current_step)

        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(log)
        from fmpy.fmi2 import defaultCallbacks
        self._callbacks.allocateMemory = defaultCallbacks.allocateMemory
        self._callbacks.freeMemory = defaultCallbacks.freeMemory

        try:
            self._unzip_dir = tempfile.mkdtemp(prefix=extraction_prefix())
            _fmu_call("extracting", self.fmu_path, extract, str(self.fmu_path), unzipdir=self._unzip_dir)
            if self.fmi3:
                self._new_slave = lambda: _loading(Path(self._unzip_dir) / LOADER_LOG, "loading", self.fmu_path,
                                                   fmu3_api.new_slave, md, self._unzip_dir)
            else:
                self._new_slave = lambda: _loading(
                    Path(self._unzip_dir) / LOADER_LOG, "loading", self.fmu_path, FMU2Slave, guid=md.guid,
                    unzipDirectory=self._unzip_dir,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="stewart")
            self._instantiate()
        except BaseException:
            self.close()
            raise

    def _instantiate(self) -> None:
        """A new instance (fmi2Instantiate) from the extracted files."""
        self._slave = slave = self._new_slave()
        self.instances += 1
        self._initialized = self._failed = False
        if self.fmi3:
            self._call("fmi3InstantiateCoSimulation", slave.instantiate, loggingOn=False, logMessage=self._log3)
            calls = fmu3_api.Fmi3Calls(slave, self._in_arrays, self._out_arrays, self._status_vr[0])
            self._set_real, self._get_real = calls.set_real, calls.get_real
            self._get_integer, self._do_step, self._reset = calls.get_integer, calls.do_step, calls.reset
        else:
            self._call("fmi2Instantiate", slave.instantiate, callbacks=self._callbacks, loggingOn=False)
            dll = slave.dll
            self._set_real, self._get_real = dll.fmi2SetReal, dll.fmi2GetReal
            self._get_integer, self._do_step, self._reset = dll.fmi2GetInteger, dll.fmi2DoStep, dll.fmi2Reset
        self._component = slave.component

    def _free_instance(self) -> None:
        slave, self._slave = self._slave, None
        if slave is None:
            return
        try:
            if self._initialized and not self._failed:
                slave.terminate()
        except Exception:  # the instance is freed below either way
            pass
        try:
            slave.freeInstance()
        except Exception:  # an FMU that failed may refuse; the instance is gone either way
            pass

    def _setup(self, params: sc.PlatformParams | Mapping[str, float], step_size: float, variant: str,
               estimate_derivatives: bool, stop_time: float | None, first_inputs: np.ndarray | None,
               policy: int | None = None) -> None:
        """setupExperiment, the parameters, the inputs of t = 0 and enter/exit initialization."""
        if variant not in VARIANTS:
            raise FmuError(f"unknown variant {variant!r}; choose from {', '.join(VARIANTS)}")
        slave, variables = self._slave, self._variables
        self.step_size = float(step_size)
        self.current_step = 0
        flat = params if isinstance(params, Mapping) else sc.flatten_params(params)
        api = self._api
        set_real, set_integer, set_boolean = ((slave.setFloat64, slave.setInt32, slave.setBoolean) if self.fmi3
                                              else (slave.setReal, slave.setInteger, slave.setBoolean))
        real, integer = ("Float64", "Int32") if self.fmi3 else ("Real", "Integer")
        if not self.fmi3:   # FMI 3.0: the start and stop time go with fmi3EnterInitializationMode
            self._call("fmi2SetupExperiment", slave.setupExperiment, startTime=0.0, stopTime=stop_time)
        self._call(f"{api}Set{real} (parameters)", set_real, self._param_vr, [flat[n] for n in self._param_names])
        self._call(f"{api}Set{integer} (variant)", set_integer, [variables["variant"].valueReference],
                   [VARIANTS.index(variant)])
        self._call(f"{api}SetBoolean (estimate_derivatives)", set_boolean,
                   [variables["estimate_derivatives"].valueReference], [bool(estimate_derivatives)])
        self.policy = self.default_policy if policy is None else int(policy)
        self._call(f"{api}Set{integer} (infeasible_pose_policy)", set_integer,
                   [variables["infeasible_pose_policy"].valueReference], [self.policy])
        if first_inputs is not None:
            # inputs of t = 0 before initialization, so no evaluation ever sees the start values
            self._in_buf[:] = first_inputs
            rc = self._set_real(slave.component, self._in_vr, self._n_in, self._in_ptr)
            if rc >= FMI_ERROR:
                raise FmuError(f"{self.fmu_path}: {api}Set{real} (inputs at t = 0) returned {api}Status {rc}"
                               f"{self._detail()}")
        if self.fmi3:
            self._call("fmi3EnterInitializationMode", slave.enterInitializationMode, startTime=0.0,
                       stopTime=stop_time)
        else:
            self._call("fmi2EnterInitializationMode", slave.enterInitializationMode)
        self._call(f"{api}ExitInitializationMode", slave.exitInitializationMode)
        self._initialized = True

    def reset(self, params: sc.PlatformParams | Mapping[str, float], step_size: float, *, variant: str = "full",
              estimate_derivatives: bool = False, stop_time: float | None = None,
              first_inputs: np.ndarray | None = None, policy: int | None = None) -> None:
        """End the current simulation and set up the next one on the same instance (the arguments
        as for the constructor): fmi2Terminate + fmi2Reset, or -- after an fmi2Error/fmi2Fatal, or
        if fmi2Reset fails -- freeInstance and a new instance from the same extracted files.  The
        log messages and the step count start again.  Raises :class:`FmuError` if the FMU rejects
        the setup (the next reset then starts from a new instance)."""
        if self._unzip_dir is None:
            raise FmuError(f"{self.fmu_path}: the session is closed")
        if self._slave is None or self._failed:
            self._free_instance()
            self._instantiate()
        elif self._initialized:
            slave = self._slave
            try:
                slave.terminate()
            except Exception:  # noqa: BLE001 -- fmi2Reset below starts over either way
                pass
            self._initialized = False
            self.resets += 1
            if self._reset(slave.component) > FMI_WARNING:
                self._free_instance()
                self._instantiate()
        self.messages.clear()
        try:
            self._setup(params, step_size, variant, estimate_derivatives, stop_time, first_inputs, policy)
        except BaseException:
            self._failed = True
            raise

    def _detail(self) -> str:
        return f" (FMU says: {self.messages[-1][1]})" if self.messages else ""

    def _call(self, what: str, fn: Any, *args: Any, **kwargs: Any) -> Any:
        """An FMI call through fmpy: its failure (fmpy raises FMICallException, or a bare Exception)
        becomes an FmuError naming the call and the FMU's last message."""
        try:
            return fn(*args, **kwargs)
        except Exception as exc:  # noqa: BLE001 -- only around the one fmpy call
            raise FmuError(f"{self.fmu_path}: {what} failed ({described(exc)}){self._detail()}") from None

    # ----------------------------------------------------------------------------------------

    def step_batch(self, first_step: int, t: np.ndarray, inputs: np.ndarray, outputs: np.ndarray,
                   status: np.ndarray, fmi_status: np.ndarray, stop: Any = None) -> int:
        """Step the FMU over ``len(t)`` communication points.

        For each row k: set ``inputs[k]`` (see INPUT_NAMES), ``fmi2DoStep(t[k], h)`` -- once more,
        unchanged, if it returned fmi2Discard (the FMU accepts the repeat with its outputs held; see
        the module docstring) -- read the outputs into ``outputs[k]`` and ``status[k]``, store the
        doStep status (the first one) in ``fmi_status[k]``.  ``stop()`` is polled each step
        (Ctrl-C); returns the number of rows done.  Raises :class:`FmuError` if a step returns
        fmi2Error or fmi2Fatal (rows before it are filled).
        """
        # local names: this loop is the runner's hot path (about 10 us of Python per step)
        set_real, get_real, get_integer, do_step = self._set_real, self._get_real, self._get_integer, self._do_step
        comp, h = self._component, self.step_size
        in_vr, n_in, in_ptr, in_buf = self._in_vr, self._n_in, self._in_ptr, self._in_buf
        out_vr, n_out, out_ptr, out_buf = self._out_vr, self._n_out, self._out_ptr, self._out_buf
        st_vr, st_buf = self._status_vr, self._status_buf
        for k in range(len(t)):
            if stop is not None and stop():
                return k
            self.current_step = first_step + k
            in_buf[:] = inputs[k]
            rc = set_real(comp, in_vr, n_in, in_ptr)
            if rc < FMI_ERROR:
                rc = max(rc, do_step(comp, float(t[k]), h, 1))
                if rc == FMI_DISCARD:
                    # the discard policy: the step is not accepted; the repeat is (outputs held),
                    # so the FMU's time advances with the run's and no point is lost or retried again
                    again = do_step(comp, float(t[k]), h, 1)
                    if again >= FMI_ERROR:
                        rc = again
            if rc >= FMI_ERROR:
                fmi_status[k] = rc
                self._failed = True
                detail = f": {self.messages[-1][1]}" if self.messages else ""
                raise FmuError(f"the FMU failed at t = {t[k]:.6g} s (step {first_step + k}, "
                               f"{self._api}Status {rc}){detail}")
            get_real(comp, out_vr, n_out, out_ptr)
            get_integer(comp, st_vr, 1, st_buf)
            outputs[k] = out_buf
            status[k] = st_buf[0]
            fmi_status[k] = rc
        return len(t)

    def set_parameters(self, changes: Any) -> None:
        """Set tunable parameters between two steps: ``changes`` are
        :class:`~pipelines.tuning.ParamChange` s (``name``, ``new``, ``is_integer``), the Real ones
        in one fmi2SetReal call and the Integer ones in one fmi2SetInteger call, so the FMU
        validates each group as a whole.  Raises :class:`FmuError` with the FMU's message if it
        refuses them (it then keeps the values it had)."""
        slave = self._slave
        for integer in (False, True):
            group = [c for c in changes if c.is_integer == integer]
            if not group:
                continue
            vrs = [self._variables[c.name].valueReference for c in group]
            what = ", ".join(f"{c.name} = {c.new!r}" for c in group)
            if integer:
                set_integer = slave.setInt32 if self.fmi3 else slave.setInteger
                self._call(f"{self._api}Set{'Int32' if self.fmi3 else 'Integer'} ({what})", set_integer, vrs,
                           [int(c.new) for c in group])
            else:
                set_real = slave.setFloat64 if self.fmi3 else slave.setReal
                self._call(f"{self._api}Set{'Float64' if self.fmi3 else 'Real'} ({what})", set_real, vrs,
                           [float(c.new) for c in group])
            if any(c.name == "infeasible_pose_policy" for c in group):
                self.policy = int(next(c.new for c in group if c.name == "infeasible_pose_policy"))

    def take_messages(self) -> list[tuple[int, str]]:
        """FMU log messages since the last call, as (step index, text)."""
        out, self.messages = self.messages, []
        return out

    def close(self) -> None:
        """terminate (if initialised and not failed) and freeInstance; remove the unzipped FMU."""
        self._free_instance()
        if self._unzip_dir is not None:
            shutil.rmtree(self._unzip_dir, ignore_errors=True)
            self._unzip_dir = None

    def __enter__(self) -> FmuSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
