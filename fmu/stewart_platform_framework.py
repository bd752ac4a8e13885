"""FMI 2.0 framework of the pythonfmu slave: the state machine, the value store, type checks and FMU states.

The Python counterpart of the native build's ``fmu_framework.c``: this module owns everything FMI
and nothing of the model.  :class:`FmiSlave` keeps the values of all variables (indexed by value
reference), checks every get/set (value reference, type, causality, instance state), drives the
instance state machine (instantiated -> initialization -> stepping | invalid -> terminated),
serialises FMU states (versioned, GUID- and checksum-checked bytes) and logs.  The model
(``stewart_platform_fmu.py``) subclasses it and implements the ``model_*`` hooks, as the native
``stewart_model.c`` implements ``fmu_model.h``.

No exception may leave a method that pythonfmu calls from C: pythonfmu turns it into fmi2Fatal and
destroys the instance.  Every entry point therefore catches, logs through :meth:`log` with the
status the call should have, and returns.  The FMU's binary shim (``fmu/shim``) returns the worst
status logged during a call as the call's FMI status.

Shipped in the FMU's ``resources/`` next to the slave script; standard library and pythonfmu only.
"""

from __future__ import annotations

import json
import math
import re
import struct
from pathlib import Path
from typing import Any

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

_CAUSALITY = {c.name: c for c in Fmi2Causality}
_VARIABILITY = {v.name: v for v in Fmi2Variability}
_VARIABLE_CLASS = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
#: first line of a serialized state (the status shim checks it in C); then the GUID, the FNV-1a 64
#: of the JSON body, the body
STATE_MAGIC = b"stewart-fmu pythonfmu state 1\n"
#: ``format`` field of a state dictionary
STATE_FORMAT = "stewart-fmu state 2"
#: instance modes a restored FMU state may carry
MODES = ("instantiated", "initialization", "stepping", "invalid", "terminated")


def fnv1a64(data: bytes) -> int:
    """FNV-1a 64-bit hash (the status shim computes the same in C)."""
    h = 0xCBF29CE484222325
    for byte in data:
        h = ((h ^ byte) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


class FmiSlave(Fmi2Slave):
    """The FMI side of a co-simulation slave whose variables are the table ``spec``.

    ``spec``: the variables in value-reference order, each with ``name``, ``type`` (Real, Integer,
    Boolean), ``causality``, ``variability``, ``description`` and ``start``.  The first ``n_inputs``
    variables are the Real inputs; the outputs follow the parameters.

    Hooks for the model (all called inside the framework's exception guard):

    * :meth:`model_setup` (start time), :meth:`model_exit_initialization` (validate the parameters;
      False rejects them, after logging why), :meth:`model_do_step` (stepping mode only),
    * :meth:`model_inputs_changed`, :meth:`model_parameters_changed` (a set stored a value),
      :meth:`model_values_changed` (a set stored a value other than the one before, bitwise),
      :meth:`model_tune` (tunable parameters were set while stepping: validate them),
      :meth:`model_refresh` (before a get that includes outputs),
    * :meth:`model_state`, :meth:`model_checked_state`, :meth:`model_apply_state` (FMU states).
    """

    model_identifier = "FMU"

    def __init__(self, spec: tuple, n_inputs: int, **kwargs: Any):
        super().__init__(**kwargs)
        self._spec = spec
        self._n_inputs = n_inputs
        # Value storage indexed by value reference (= index in the interface table).
        self._val: list = [v.start if v.start is not None else 0.0 for v in spec]
        self._out0 = next(vr for vr, v in enumerate(spec) if v.causality == "output")
        self._last_checked: dict[str, list] = {}   # per type: the last value-reference list that passed
        self._is_type = {t: bytes(v.type == t for v in spec) for t in _VARIABLE_CLASS}
        self._mode = "instantiated"    # -> initialization -> stepping | invalid -> terminated
        for v in spec:
            # pythonfmu reads values only through get_*/set_* (overridden below), never through a
            # variable's getter/setter, so none is given
            self.register_variable(_VARIABLE_CLASS[v.type](
                v.name, causality=_CAUSALITY[v.causality], variability=_VARIABILITY[v.variability],
                description=v.description), nested=False)

    # ------------------------------------------------------------------ model hooks (defaults)

    def model_setup(self, start_time: float) -> None:
        """fmi2SetupExperiment: the start time [s]."""

    def model_exit_initialization(self) -> bool:
        """Validate the parameters and build derived data; log and return False to reject them."""
        return True

    def model_do_step(self, t: float, h: float) -> bool:
        """fmi2DoStep in stepping mode: check the communication point, evaluate, advance time."""
        return True

    def model_inputs_changed(self) -> None:
        """An input was set."""

    def model_parameters_changed(self) -> None:
        """A parameter was set."""

    def model_values_changed(self) -> None:
        """A set stored a value other than the one before (bitwise)."""

    def model_tune(self) -> bool:
        """Tunable parameters were set while stepping: validate them and rebuild derived data; log
        and return False to reject them (the framework then restores the values from before)."""
        return True

    def model_refresh(self) -> None:
        """Make the outputs current before a get that reads outputs."""

    def model_state(self) -> dict:
        """JSON-compatible model fields of an FMU state."""
        return {}

    def model_checked_state(self, state: dict, fields: dict) -> dict:
        """The model fields of ``state`` after checking them (``fields``: the framework's checked
        ``val`` and ``mode``); raise ValueError naming the problem.  Must not touch the instance."""
        return {}

    def model_apply_state(self, fields: dict) -> None:
        """Apply the checked fields of a restored state (``val`` and ``mode`` already applied)."""

    # ------------------------------------------------------------------ FMI life cycle

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        try:
            self.model_setup(float(start_time))
        except Exception as exc:  # noqa: BLE001 -- never let an exception reach pythonfmu
            self._error(f"setupExperiment: {exc}")

    def enter_initialization_mode(self):
        if self._mode != "instantiated":
            self._error(f"enterInitializationMode called in state '{self._mode}'")
            return
        self._mode = "initialization"

    def exit_initialization_mode(self):
        try:
            if self._mode != "initialization":
                self._error(f"exitInitializationMode called in state '{self._mode}' "
                            "(call enterInitializationMode first)")
                return
            self._mode = "stepping" if self.model_exit_initialization() else "invalid"
        except Exception as exc:  # noqa: BLE001
            self._mode = "invalid"
            self._error(f"exitInitializationMode: unexpected {type(exc).__name__}: {exc}")

    def do_step(self, current_time, step_size):
        try:
            t, h = float(current_time), float(step_size)
            if self._mode != "stepping":
                why = ("the parameters are invalid" if self._mode == "invalid"
                       else f"the FMU is in state '{self._mode}'; call exitInitializationMode first")
                self._error(f"doStep(currentCommunicationPoint={t!r}, communicationStepSize={h!r}) "
                            f"rejected: {why}")
                return False
            return self.model_do_step(t, h)
        except Exception as exc:  # noqa: BLE001
            self._error(f"doStep: unexpected {type(exc).__name__}: {exc}")
            return False

    def terminate(self):
        self._mode = "terminated"

    # ------------------------------------------------------------------ get / set

    def _get_values(self, vrs):
        if any(vr >= self._out0 for vr in vrs):
            if self._mode == "invalid":
                # no model to evaluate: an output would be NaN or stale, never returned as fmi2OK
                self._error("outputs are not available, the parameters are invalid (fmi2Reset to start over)")
                return [math.nan if vr < len(self._spec) - 1 else 0 for vr in vrs]
            self.model_refresh()
        val = self._val
        return [val[vr] for vr in vrs]

    @staticmethod
    def _same(a, b) -> bool:
        """Bitwise equality of two stored values (-0.0 differs from 0.0, a NaN equals its own bits)."""
        return (a == b and (a != 0.0 or math.copysign(1.0, a) == math.copysign(1.0, b))) or (
            a != a and b != b and struct.pack("d", a) == struct.pack("d", b))

    def _set_values(self, vrs, values) -> None:
        val, spec, n_inputs = self._val, self._spec, self._n_inputs
        vrs, values = list(vrs), list(values)
        # check every value first: a rejected call changes nothing
        tuning = False
        for vr, value in zip(vrs, values, strict=True):
            if vr < n_inputs:
                continue
            v = spec[vr]
            if v.causality == "output":
                self._error(f"cannot set output {v.name}")
                return
            if self._mode not in ("instantiated", "initialization"):
                if v.variability != "tunable":
                    self._error(f"cannot set parameter {v.name} = {value!r} after initialization "
                                "(variability fixed; only tunable parameters may change during a run)")
                    return
                tuning = True
        before = [val[vr] for vr in vrs] if tuning else None
        changed = False
        for vr, value in zip(vrs, values, strict=True):
            v = spec[vr]
            x = bool(value) if v.type == "Boolean" else int(value) if v.type == "Integer" else float(value)
            if not self._same(x, val[vr]):
                changed = True
            val[vr] = x
            if vr < n_inputs:
                self.model_inputs_changed()
            else:
                self.model_parameters_changed()
        if tuning and not self.model_tune():
            for vr, x in zip(vrs, before, strict=True):   # rejected: the values from before
                val[vr] = x
            self.model_parameters_changed()
            self.model_tune()
            return
        if changed:
            self.model_values_changed()

    def _checked(self, vrs, type_name: str, what: str) -> bool:
        # masters repeat the same value-reference list every step: remember the last valid one
        if vrs == self._last_checked.get(type_name):
            return True
        mask = self._is_type[type_name]
        n = len(mask)
        bad = next((vr for vr in vrs if not (0 <= vr < n and mask[vr])), None)
        if bad is None:
            self._last_checked[type_name] = list(vrs)
            return True
        self._error(f"{what}: value reference {bad} is not a {type_name} variable of this FMU")
        return False

    def _get(self, vrs, type_name: str, convert, default):
        try:
            if self._checked(vrs, type_name, f"fmi2Get{type_name}"):
                return [convert(x) for x in self._get_values(vrs)]
        except Exception as exc:  # noqa: BLE001
            self._error(f"fmi2Get{type_name}: unexpected {type(exc).__name__}: {exc}")
        return [default] * len(vrs)

    def _set(self, vrs, values, type_name: str) -> None:
        try:
            if self._checked(vrs, type_name, f"fmi2Set{type_name}"):
                self._set_values(vrs, values)
        except Exception as exc:  # noqa: BLE001
            self._error(f"fmi2Set{type_name}: unexpected {type(exc).__name__}: {exc}")

    def get_real(self, vrs):
        return self._get(vrs, "Real", float, math.nan)

    def get_integer(self, vrs):
        return self._get(vrs, "Integer", int, 0)

    def get_boolean(self, vrs):
        return self._get(vrs, "Boolean", bool, False)

    def get_string(self, vrs):
        self._error("fmi2GetString: this FMU has no String variables")
        return [""] * len(vrs)

    def set_real(self, vrs, values):
        self._set(vrs, values, "Real")

    def set_integer(self, vrs, values):
        self._set(vrs, values, "Integer")

    def set_boolean(self, vrs, values):
        self._set(vrs, values, "Boolean")

    def set_string(self, vrs, values):
        self._error("fmi2SetString: this FMU has no String variables")

    # ------------------------------------------------------------------ FMU state

    def _get_fmu_state(self):
        # Plain JSON-compatible data (pythonfmu serializes it with json).
        try:
            return {"format": STATE_FORMAT, "guid": self._guid(), "val": list(self._val), "mode": self._mode,
                    **self.model_state()}
        except Exception as exc:  # noqa: BLE001
            self._error(f"fmi2GetFMUstate: unexpected {type(exc).__name__}: {exc}")
            return {}

    def _checked_state(self, state) -> dict:
        """The fields of ``state`` after checking every one; raises ValueError naming the problem.
        Nothing of the instance is touched."""
        if isinstance(state, dict) and state.get("format") == "rejected":
            raise ValueError(state.get("why", "unreadable bytes"))
        if not isinstance(state, dict) or state.get("format") != STATE_FORMAT:
            raise ValueError(f"not a {self.model_identifier} FMU state (format 2)")
        if state.get("guid") != self._guid():
            raise ValueError(f"written by another FMU (GUID {state.get('guid')!r}, this FMU is {self._guid()!r})")
        val = state["val"]
        if not isinstance(val, list) or len(val) != len(self._spec):
            raise ValueError(f"state has {len(val) if isinstance(val, list) else '?'} values, "
                             f"expected {len(self._spec)}")
        for v, x in zip(self._spec, val, strict=True):
            ok = {"Real": isinstance(x, float | int) and not isinstance(x, bool),
                  "Integer": isinstance(x, int) and not isinstance(x, bool),
                  "Boolean": isinstance(x, bool)}[v.type]
            if not ok:
                raise ValueError(f"{v.name} = {x!r} is not a {v.type} value")
        if state["mode"] not in MODES:
            raise ValueError(f"mode {state['mode']!r} is not one of {', '.join(MODES)}")
        fields = {"val": [float(x) if v.type == "Real" else x for v, x in zip(self._spec, val, strict=True)],
                  "mode": state["mode"]}
        fields.update(self.model_checked_state(state, fields))
        return fields

    def _guid(self) -> str:
        """The GUID in this FMU's modelDescription.xml (resources/../), '' if unreadable."""
        try:
            text = (Path(self.resources).parent / "modelDescription.xml").read_text(encoding="utf-8")
            return re.search(r'guid="([^"]*)"', text).group(1)
        except (OSError, TypeError, AttributeError):
            return ""

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        # pythonfmu calls this on the class: no instance here.  Layout: magic line, GUID line,
        # FNV-1a 64 of the JSON body (16 hex digits) line, body.  The status shim checks the same
        # header before pythonfmu parses anything (fmi2DeSerializeFMUstate -> fmi2Error).
        body = json.dumps(state).encode("utf-8")
        return STATE_MAGIC + str(state.get("guid", "")).encode() + b"\n" + f"{fnv1a64(body):016x}\n".encode() + body

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        """Parse serialized bytes; bytes that fail a check become a marker that fmi2SetFMUstate
        rejects with fmi2Error (this static method cannot log, and must never raise into pythonfmu)."""
        try:
            data = bytes(data)
            if not data.startswith(STATE_MAGIC):
                raise ValueError("not a StewartPlatform FMU state (bad magic or version)")
            guid, digest, body = data[len(STATE_MAGIC):].split(b"\n", 2)
            if f"{fnv1a64(body):016x}".encode() != digest:
                raise ValueError("checksum mismatch (corrupted bytes)")
            state = json.loads(body.decode("utf-8"))
            if not isinstance(state, dict) or state.get("guid") != guid.decode():
                raise ValueError("header and body disagree")
            return state
        except Exception as exc:  # noqa: BLE001
            return {"format": "rejected", "why": f"{type(exc).__name__}: {exc}"}

    def _set_fmu_state(self, state):
        try:
            fields = self._checked_state(state)
        except Exception as exc:  # noqa: BLE001 -- any malformed state is an error, never applied
            self._error(f"fmi2SetFMUstate: rejected FMU state ({type(exc).__name__}: {exc}); the instance "
                        "is unchanged")
            return
        # every check passed: apply all at once
        self._val = fields["val"]
        self._mode = fields["mode"]
        self.model_apply_state(fields)

    # ------------------------------------------------------------------ logging

    def _error(self, msg: str) -> None:
        # FMI 2.0 logger messages are printf formats: escape '%'
        self.log(msg.replace("%", "%%"), Fmi2Status.error)

    def _discard(self, msg: str) -> None:
        self.log(msg.replace("%", "%%"), Fmi2Status.discard)

    def _warning(self, msg: str) -> None:
        self.log(msg.replace("%", "%%"), Fmi2Status.warning)

    def _notice(self, msg: str) -> None:
        # the call returns fmi2OK; the message (start and end of a run of held steps) is a warning by
        # category, as the native build's fw_notice
        self.log(msg.replace("%", "%%"), Fmi2Status.ok, "logStatusWarning")
