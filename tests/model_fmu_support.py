"""Helpers for the tests of the closed loop's FMUs (plant, controller, pose source; no tests here):
each FMU built once per session into a temporary folder (this machine's binary), and an fmpy
FMU2Slave wrapper with name-based access that captures the FMU's log messages and every status."""

from __future__ import annotations

import functools
import os
import subprocess
import tempfile
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi2 import calloc as fmpy_calloc
from fmpy.fmi2 import free as fmpy_free

from fmu import models
from fmu.build import build_fmu, fmu_path, is_stale


def session_fmu_dir() -> Path:
    """The session's folder of host-binary FMUs (inverse and closed loop), shared with the test_system_*
    modules (:func:`systems.build.ensure_fmus` there finds them up to date), so each is built once."""
    return Path(tempfile.gettempdir()) / f"stewart-system-fmus-{os.getpid()}"


@functools.cache
def built_model_fmu(name: str) -> Path:
    """The FMU of closed-loop model ``name``, built once per session (host binary; reused when another
    module of the session built it already: the build's staleness check)."""
    return models.build_model_fmu(name, out_dir=session_fmu_dir())


@functools.cache
def built_model_fmu3(name: str) -> Path:
    """The FMI 3.0 FMU of closed-loop model ``name``, built once per session (host binary)."""
    from fmu.build3 import build_fmu3

    return build_fmu3(model=name, dest=session_fmu_dir() / f"{models.native_model(name).model_identifier}-fmi3.fmu")


@functools.cache
def built_inverse_fmu() -> Path:
    """The inverse-dynamics FMU (StewartPlatform), host binary, built once per session."""
    target = fmu_path(session_fmu_dir())
    return target if not is_stale(target, platforms="host") else build_fmu(session_fmu_dir())


@functools.cache
def unzipped(name: str) -> tuple[str, object]:
    """(folder, model description) of the FMU of ``name`` (a closed-loop model or ``inverse``)."""
    fmu = built_inverse_fmu() if name == "inverse" else built_model_fmu(name)
    return extract(str(fmu)), read_model_description(str(fmu))


class ModelSlave:
    """An instantiated FMU2Slave of a closed-loop FMU (or of the inverse FMU: ``name="inverse"``);
    ``messages``: list of (status, category, text); ``last_status``: the status of the last call made
    through :meth:`call` (the wrapper's methods use it)."""

    def __init__(self, name: str, logging_on: bool = False, instance: str = "instance", fmu: Path | None = None):
        """``fmu``: another FMU file of that model (e.g. with a resource) instead of the session's build."""
        directory, md = unzipped(name) if fmu is None else (extract(str(fmu)), read_model_description(str(fmu)))
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.type = {v.name: v.type for v in md.modelVariables}
        self.messages: list[tuple[int, str | None, str]] = []

        def logger(env, inst, status, category, message):
            self.messages.append((status, category.decode() if category else None, message.decode()))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy_calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy_free)
        self._callbacks = cb
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=directory,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance)
        self.fmu.instantiate(callbacks=cb, loggingOn=logging_on)
        self.last_status = 0

    def call(self, fn, *args):
        """Call an fmpy method; returns (status, result): fmpy raises on Error/Discard, this returns it."""
        try:
            result = fn(*args)
            status = 0
        except FMICallException as exc:
            result, status = None, exc.status
        self.last_status = status
        return status, result

    def set(self, **values) -> int:
        """Set variables by name (``s.set(**{"actuator_force[1]": 10.0})``); the worst status."""
        worst = 0
        for name, value in values.items():
            vr = [self.vr[name]]
            if self.type[name] == "Real":
                st, _ = self.call(self.fmu.setReal, vr, [float(value)])
            elif self.type[name] == "Integer":
                st, _ = self.call(self.fmu.setInteger, vr, [int(value)])
            else:
                st, _ = self.call(self.fmu.setBoolean, vr, [bool(value)])
            worst = max(worst, st)
        return worst

    def get(self, *names) -> list:
        out = []
        for name in names:
            getter = {"Real": self.fmu.getReal, "Integer": self.fmu.getInteger, "Boolean": self.fmu.getBoolean}
            st, value = self.call(getter[self.type[name]], [self.vr[name]])
            assert st == 0, f"get {name}: status {st}: {self.messages[-3:]}"
            out.append(value[0])
        return out

    def init(self, start_time: float = 0.0, **params) -> int:
        """setupExperiment, enterInitializationMode, the parameters, exitInitializationMode; the last status."""
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()
        assert self.set(**params) == 0, self.messages[-3:]
        st, _ = self.call(self.fmu.exitInitializationMode)
        return st

    def step(self, t: float, h: float) -> int:
        st, _ = self.call(self.fmu.doStep, t, h)
        return st

    def errors(self) -> list[str]:
        return [m for s, _, m in self.messages if s >= 3]

    def free(self) -> None:
        try:
            self.fmu.terminate()
        except FMICallException:
            pass
        self.fmu.freeInstance()


def compliance_checker() -> Path | None:
    """The FMU Compliance Checker that `python -m compat` built into its cache (compat/hosts/fmuchecker_host.py)."""
    from compat.toolchain import DEFAULT_CACHE

    exe = Path(DEFAULT_CACHE).expanduser() / "install" / "fmuchecker" / "fmuCheck.linux64"
    return exe if exe.is_file() else None


def run_compliance_checker(fmu: Path, work: Path, inputs: dict[str, float] | None = None, stop_s: float = 1.0):
    """Run the checker on ``fmu`` (inputs held at ``inputs`` from a CSV, step 0.01 s); skips without the
    checker; asserts it passed (exit 0, no ERROR or FATAL in its log, a row per step)."""
    exe = compliance_checker()
    if exe is None:
        pytest.skip("needs the FMU Compliance Checker, built by `python -m compat` into its cache")
    args = []
    if inputs:
        csv = work / "input.csv"
        csv.write_text("time," + ",".join(f'"{n}"' for n in inputs) + "\n"
                       + "".join(f"{t}," + ",".join(repr(float(v)) for v in inputs.values()) + "\n"
                                 for t in (0.0, stop_s)))
        args = ["-i", str(csv)]
    out, log = work / "out.csv", work / "log.txt"
    (work / "unzipped").mkdir(exist_ok=True)
    proc = subprocess.run([str(exe), *args, "-o", str(out), "-e", str(log), "-l", "3", "-h", "0.01",
                           "-s", str(stop_s), "-z", str(work / "unzipped"), str(fmu)],
                          capture_output=True, text=True, timeout=300)
    text = log.read_text(errors="replace")
    assert proc.returncode == 0, text[-2000:]
    assert "FATAL" not in text and "ERROR" not in text, text[-2000:]
    assert len(out.read_text().splitlines()) > 50 * stop_s
