"""libcosim through libcosimpy (pip): two FMUs, the pose source's 18 outputs connected to the
StewartPlatform's pose, pose_dot and pose_ddot, the fixed-step algorithm, a last-value observer read
after every step (the inputs too: libcosim passes the source's values of the step just taken).
libcosim's fixed-step algorithm ends the execution ("Step not complete") on an fmi2Discard from
doStep; a warning passes."""

from __future__ import annotations

from pathlib import Path

from compat import scenario
from compat.hosts.base import HostInfo, Outcome, rows_to_table
from compat.pose_source import OUTPUT_VRS, PARAMETERS, SCENARIO_PARAMETERS, pose_source_fmu

NAME = "libcosim"
PIP = True
#: no rows for the FMI 3.0 FMU (tried: libcosimpy's add_local_slave of it ends the process with SIGSEGV)
FMI3 = ("libcosim imports FMI 1.0 and 2.0 FMUs (FMI Library); libcosimpy's add_local_slave of the FMI 3.0 FMU "
        "ends the process with a segmentation fault")


def prepare(cache) -> HostInfo:
    import libcosimpy
    from libcosimpy.__about__ import __version__
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    log_output_level(CosimLogLevel.ERROR)          # libcosim logs every FMI call at its default level
    return HostInfo(NAME, f"libcosimpy {__version__}", {"libcosimpy (PyPI, bundles libcosimc)": __version__},
                    {"pose_source": str(pose_source_fmu(cache.root)), "module": libcosimpy.__name__})


def run(info: HostInfo, fmu: Path, policy: int | None, work: Path) -> Outcome:
    from fmpy import read_model_description
    from libcosimpy._internal import get_last_error_message
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    vr = {v.name: v.valueReference for v in read_model_description(str(fmu)).modelVariables}
    execution = CosimExecution.from_step_size(step_size=round(info.step_s * 1e9))     # ns
    try:
        src = execution.add_local_slave(CosimLocalSlave(fmu_path=info.extra["pose_source"], instance_name="src"))
        sp = execution.add_local_slave(CosimLocalSlave(fmu_path=str(fmu), instance_name="sp"))
    except Exception as exc:                                 # libcosimpy asserts / raises on a load failure
        return Outcome.failed(f"{type(exc).__name__}: {exc or get_last_error_message()}")
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    for name, value in SCENARIO_PARAMETERS.items():
        execution.real_initial_value(src, PARAMETERS[name][0], value)
    if policy is not None:
        execution.integer_initial_value(sp, vr[scenario.POLICY_PARAMETER], policy)
    for out_vr, name in zip(OUTPUT_VRS, scenario.INPUTS, strict=True):
        if execution.connect_real_variables(src, out_vr, sp, vr[name]) != 0:      # C convention: 0 = success
            return Outcome.failed(f"cannot connect src:{out_vr} -> sp:{name}: {get_last_error_message()}")
    real_vrs = [vr[n] for n in (*scenario.INPUTS, *scenario.FORCES)]
    times, rows = [], []
    n_steps = round(scenario.STOP_S / info.step_s)
    ok, message = True, ""
    for _ in range(n_steps):
        if not execution.step():
            ok, message = False, f"step failed: {get_last_error_message().strip()}"
            break
        now = execution.status().current_time * 1e-9
        values = observer.last_real_values(sp, real_vrs)
        rows.append([*values, *observer.last_integer_values(sp, [vr[scenario.STATUS], vr[scenario.POLICY_PARAMETER]])])
        times.append(now)
    state = execution.status()
    if state.error_code != 0 and ok:
        ok, message = False, f"execution error {state.error_code}: {get_last_error_message().strip()}"
    return Outcome.from_table(rows_to_table(scenario.RECORDED, times, rows), ok, message,
                              state.current_time * 1e-9)
