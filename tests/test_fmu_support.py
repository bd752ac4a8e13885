"""Helpers shared by the FMU tests (no tests here): each build of the FMU (native C, pythonfmu)
built once per session, an fmpy FMU2Slave wrapper that captures the FMU's log messages, and the
reference trajectory.  Test modules that run against both builds set
``pytestmark = pytest.mark.parametrize("kind", KINDS)`` and pass ``kind`` on."""

from __future__ import annotations

import functools
import shutil
import tempfile
import zipfile
from pathlib import Path

import numpy as np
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
from lxml import etree

import stewart_core as sc
from fmu import build
from fmu import stewart_platform_interface as spi
from fmu.build import KINDS, build_fmu, fmu_path, is_stale

POSE_KEYS = ("x", "y", "z", "roll", "pitch", "yaw")
INPUT_NAMES = [v.name for v in spi.variables() if v.causality == "input"]
REAL_OUTPUT_NAMES = [v.name for v in spi.variables() if v.causality == "output" and v.type == "Real"]


__all__ = ["KINDS"]


@functools.lru_cache(maxsize=1)
def _build_root() -> Path:
    return Path(tempfile.mkdtemp(prefix="stewart_fmu_test_"))


@functools.cache
def built_fmu(kind: str = "native") -> Path:
    """The FMU of ``kind`` (``native`` or ``pythonfmu``), built once per test session into a
    temporary folder; the native one with every platform's binary (the distributable FMU).  A native
    FMU in fmu/build that is up to date with every platform (CI's ``stewart build-fmu --all-platforms``
    before pytest) is copied instead of built again: the same bytes (the build is reproducible), and the
    copy is checked by the same staleness test (GUID = hash of the current sources and toolchains)."""
    target = fmu_path(_build_root(), kind)
    if kind == "native" and not is_stale(fmu_path(), platforms="all"):
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(fmu_path(), target)     # a copy: a later rebuild of fmu/build cannot change it
        # and with this process's time stamp (a build of an older commit of the same sources has another
        # generationDateAndTime, which test_fmu_build's byte-for-byte rebuild would rightly tell apart)
        with zipfile.ZipFile(target) as zf:
            stamp = etree.fromstring(zf.read("modelDescription.xml")).get("generationDateAndTime")
        if not is_stale(target, platforms="all") and stamp == build._generation_time():
            return target
    return build_fmu(_build_root(), kind=kind, platforms="all")


@functools.cache
def unzipped(kind: str = "native") -> tuple[str, object]:
    """(extracted folder, model description) of :func:`built_fmu`, shared by the slaves."""
    fmu = built_fmu(kind)
    return extract(str(fmu)), read_model_description(str(fmu))


def cleanup() -> None:
    if _build_root.cache_info().currsize:
        shutil.rmtree(_build_root(), ignore_errors=True)


class Slave:
    """An instantiated FMU2Slave with name-based access and captured log messages
    (``messages``: list of (status, category, text))."""

    def __init__(self, name: str = "instance", logging_on: bool = True, kind: str = "native"):
        directory, md = unzipped(kind)
        self.kind = kind
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.messages: list[tuple[int, str | None, str]] = []

        def logger(env, instance, status, category, message):
            self.messages.append((status, category.decode() if category else None, message.decode()))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy_calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy_free)
        self._callbacks = cb           # keep the ctypes callbacks alive
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=directory,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=cb, loggingOn=logging_on)

    def init(self, start_time: float = 0.0, **params) -> None:
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()
        self.set(**params)
        self.fmu.exitInitializationMode()

    def set(self, **values) -> None:
        for name, value in values.items():
            name = name.replace("__", ".")
            if isinstance(value, bool):
                self.fmu.setBoolean([self.vr[name]], [value])
            elif isinstance(value, int):
                self.fmu.setInteger([self.vr[name]], [value])
            else:
                self.fmu.setReal([self.vr[name]], [float(value)])

    def set_named(self, values: dict[str, float]) -> None:
        self.fmu.setReal([self.vr[n] for n in values], [float(x) for x in values.values()])

    def set_inputs(self, pose, pose_dot=(0.0,) * 6, pose_ddot=(0.0,) * 6, f_ext=(0.0,) * 3,
                   m_ext=(0.0,) * 3) -> None:
        u = list(pose) + list(pose_dot) + list(pose_ddot) + list(f_ext) + list(m_ext)
        self.fmu.setReal([self.vr[n] for n in INPUT_NAMES], [float(x) for x in u])

    def outputs(self) -> np.ndarray:
        return np.array(self.fmu.getReal([self.vr[n] for n in REAL_OUTPUT_NAMES]))

    def status(self) -> int:
        return self.fmu.getInteger([self.vr["status"]])[0]

    def texts(self, min_status: int = 0) -> list[str]:
        return [m for s, _, m in self.messages if s >= min_status]

    def free(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def core_outputs(params, pose, pose_dot=(0.0,) * 6, pose_ddot=(0.0,) * 6, f_ext=(0.0,) * 3,
                 m_ext=(0.0,) * 3, variant="full") -> tuple[np.ndarray, int]:
    """The Real outputs in interface order, and the status, straight from stewart_core."""
    r = sc.inverse_dynamics(params, pose, pose_dot, pose_ddot, f_ext, m_ext, variant=variant)
    flat = np.concatenate([r.actuator_force_N, r.leg_length_m, r.leg_rate_m_s, r.leg_accel_m_s2,
                           r.joint_force_N.ravel(), r.ujoint_moment_N_m.ravel(), [r.jacobian_cond]])
    return flat, int(r.status)


def trajectory(t: float, home) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smooth test motion around ``home`` with exact derivatives: (pose, pose_dot, pose_ddot)."""
    a = np.array([0.03, -0.02, 0.04, 0.08, -0.06, 0.25])
    w = np.array([2.1, 1.7, 3.3, 2.9, 1.3, 4.1])
    phi = np.array([0.3, 1.1, -0.4, 0.8, 2.0, -1.2])
    s, c = np.sin(w * t + phi), np.cos(w * t + phi)
    return np.asarray(home) + a * s, a * w * c, -a * w**2 * s


def wrench(t: float) -> tuple[np.ndarray, np.ndarray]:
    """External force [N] and moment [N m] in the platform frame along the test trajectory."""
    return (np.array([5.0 * np.sin(t), -3.0, 20.0 * np.cos(2 * t)]),
            np.array([0.5, 1.5 * np.sin(3 * t), -0.7]))


def variable_steps(n: int, seed: int = 1) -> np.ndarray:
    """n communication step sizes between 0.5 ms and 20 ms [s]."""
    return np.random.default_rng(seed).uniform(5e-4, 2e-2, n)


def status_of(call, *args) -> int:
    """The fmi2Status of an fmpy call: fmpy raises for statuses above fmi2Warning, so the raw
    function (``fmu.fmi2DoStep``) is needed to tell fmi2OK from fmi2Warning."""
    try:
        call(*args)
    except FMICallException as exc:
        return exc.status
    return 0
