"""Ecos through ecospy (pip; its bundled library needs Debian's libtbb12, and unzip to open FMUs):
the pose source and the StewartPlatform in one simulation structure, the 18 real connections, a
fixed step, the values read through the simulation's getters after every step.  Ecos logs an
fmi2Discard from doStep (at its debug level) and goes on: its time advances past the discarded step."""

from __future__ import annotations

import shutil
from pathlib import Path

from compat import scenario
from compat.hosts.base import HostInfo, Outcome, rows_to_table
from compat.pose_source import SCENARIO_PARAMETERS, pose_source_fmu
from compat.toolchain import ToolUnavailable

NAME = "ecos"
PIP = True
#: why the FMI 3.0 FMU has no Ecos rows: ecospy 0.x loads it, initialises and steps it (through
#: fmi4c), but names variables only as a whole (``sp::pose``): an element of an array can be neither
#: connected nor set, and an array read as one value (``sp::actuator_force`` gives 0.0, while
#: ``sp::jacobian_cond``, a scalar, reads right)
FMI3 = ("Ecos (ecospy) loads and steps the FMI 3.0 FMU but addresses variables only by name: the array inputs "
        "pose, pose_dot and pose_ddot cannot be connected element by element, and an array output reads as one "
        "value (sp::actuator_force gives 0.0; the scalar sp::jacobian_cond reads right)")


def prepare(cache) -> HostInfo:
    if shutil.which("unzip") is None:
        raise ToolUnavailable("ecos unpacks FMUs with the unzip command, which is not installed (Debian unzip)")
    try:
        from ecospy.lib import EcosLib  # loads libecosc.so (needs libtbb.so.12)
    except (ImportError, OSError) as exc:
        raise ToolUnavailable(f"ecospy does not load: {exc}") from exc
    version = EcosLib.version()
    return HostInfo(NAME, f"ecospy {version}", {"ecospy (PyPI, bundles libecosc)": version},
                    {"pose_source": str(pose_source_fmu(cache.root))})


def _recorded(name: str) -> str:
    return f"sp::{name}"


def run(info: HostInfo, fmu: Path, policy: int | None, work: Path) -> Outcome:
    from ecospy import EcosSimulation, EcosSimulationStructure
    from ecospy.lib import EcosLib

    EcosLib.set_log_level("warn")
    try:
        structure = EcosSimulationStructure()
        structure.add_model("src", info.extra["pose_source"])
        structure.add_model("sp", str(fmu))
        for name in scenario.INPUTS:
            structure.make_real_connection(f"src::{name}", f"sp::{name}")
        params = {f"src::{k}": v for k, v in SCENARIO_PARAMETERS.items()}
        if policy is not None:
            params[_recorded(scenario.POLICY_PARAMETER)] = int(policy)
        structure.add_parameter_set("compat", params)
        sim = EcosSimulation(structure=structure, step_size=info.step_s)
    except Exception as exc:                    # ecospy raises Exception with the library's last error
        return Outcome.failed(f"{type(exc).__name__}: {exc}")
    times, rows = [], []
    ok, message = True, ""
    try:
        if not sim.init(parameter_set="compat"):
            return Outcome.failed(f"init failed: {EcosLib.get_last_error()}")
        for _ in range(round(scenario.STOP_S / info.step_s)):
            before = sim.get_time()
            now = sim.step()
            if not now > before:
                ok, message = False, f"step from t = {before:g} did not advance: {EcosLib.get_last_error()}"
                break
            rows.append([*(sim.get_real(_recorded(n)) for n in (*scenario.INPUTS, *scenario.FORCES)),
                         sim.get_integer(_recorded(scenario.STATUS)),
                         sim.get_integer(_recorded(scenario.POLICY_PARAMETER))])
            times.append(now)
    except Exception as exc:
        ok, message = False, f"{type(exc).__name__}: {exc}"
    reached = sim.get_time()
    try:
        sim.terminate()
    except Exception as exc:
        message = message or f"terminate: {exc}"
    sim.free()
    return Outcome.from_table(rows_to_table(scenario.RECORDED, times, rows), ok, message, reached)
