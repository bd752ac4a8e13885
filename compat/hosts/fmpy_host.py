"""fmpy (pip): ``simulate_fmu`` with the scenario as its ``input`` table.

fmpy applies the inputs at t, calls doStep(t, h) and samples the outputs at t + h, so each row holds
the inputs of one step earlier next to their outputs: the inputs are recorded too, and the
evaluation uses them.  A discarded doStep is repeated by fmpy from the same time.  The FMI 3.0 FMU
runs through FMU3Slave with the inputs as its arrays pose, pose_dot and pose_ddot (f_ext and m_ext
keep their start values: fmpy 0.3's input table stacks the array inputs, so they must have one size);
with FMI 3.0 fmpy does not repeat a discarded doStep: FMU3Slave raises at the discard and the run ends.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from compat import fmi3 as fmi3_scenario
from compat import scenario
from compat.hosts.base import HostInfo, Outcome

NAME = "fmpy"
PIP = True
FMI3 = True                 #: runs the FMI 3.0 FMU too


def prepare(cache) -> HostInfo:
    import fmpy
    return HostInfo(NAME, fmpy.__version__, {"fmpy (PyPI)": fmpy.__version__})


def run(info: HostInfo, fmu: Path, policy: int | None, work: Path) -> Outcome:
    from fmpy import read_model_description, simulate_fmu
    fmi3 = read_model_description(str(fmu)).fmiVersion.startswith("3")
    t, values = scenario.input_rows(info.step_s)
    if fmi3:
        signals = np.zeros(len(t), dtype=[("time", float)] + [(a, float, (6,)) for a in fmi3_scenario.INPUT_ARRAYS])
        signals["time"] = t
        for k, name in enumerate(fmi3_scenario.INPUT_ARRAYS):
            signals[name] = values[:, 6 * k:6 * k + 6]
        return _simulate(simulate_fmu, fmu, info, policy, signals, fmi3_scenario.RECORDED3, fmi3_scenario.to_scalars)
    # f_ext and m_ext stay 0: given as columns so that fmpy does not warn of missing inputs
    wrench = [f"{g}.{a}" for g in ("f_ext", "m_ext") for a in "xyz"]
    signals = np.zeros(len(t), dtype=[("time", float)] + [(n, float) for n in (*scenario.INPUTS, *wrench)])
    signals["time"] = t
    for i, name in enumerate(scenario.INPUTS):
        signals[name] = values[:, i]
    return _simulate(simulate_fmu, fmu, info, policy, signals, scenario.RECORDED, lambda table: table)


def _simulate(simulate_fmu, fmu: Path, info: HostInfo, policy: int | None, signals, recorded, columns) -> Outcome:
    recorder = []

    def keep_recorder(time, rec):           # the partial result survives an exception
        recorder[:] = [rec]
        return True

    messages = []

    def logger(*args):      # keep the FMU's last word, print nothing (FMI 2.0 and 3.0: the message is last)
        messages[:] = [args[-1].decode(errors="replace")]

    start = {} if policy is None else {scenario.POLICY_PARAMETER: policy}
    try:
        result = simulate_fmu(str(fmu), stop_time=scenario.STOP_S, step_size=info.step_s,
                              output_interval=info.step_s, start_values=start, input=signals,
                              output=list(recorded), step_finished=keep_recorder, logger=logger)
        ok, message = True, (f"last FMU message: {messages[0]}" if messages else "")
    except Exception as exc:                # fmpy raises FMICallException or Exception with the status
        if not recorder:
            return Outcome.failed(f"{type(exc).__name__}: {exc}")
        result, ok, message = recorder[0].result(), False, f"{type(exc).__name__}: {exc}"
    table = columns({name: np.asarray(result[name], float) for name in result.dtype.names})
    return Outcome.from_table(table, ok, message)
