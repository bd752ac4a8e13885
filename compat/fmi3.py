"""The scenario for the FMI 3.0 FMU: the same inputs and recorded values, as its arrays.

The FMI 3.0 StewartPlatform FMU (``fmu/build3.py``) takes ``pose[6]``, ``pose_dot[6]``,
``pose_ddot[6]`` and gives ``actuator_force[6]`` (:mod:`fmu.fmi3_interface`); the hosts that load
FMI 3.0 run the scenario on those, and their results are turned back into the scalar columns
(``pose.x`` .., ``actuator_force[1]`` ..) that :func:`compat.scenario.evaluate` judges, so both
FMUs are held to the same evaluation.  Hosts that do not load FMI 3.0 (libcosim, the FMU Compliance
Checker, OMSimulator, the wine host) say so in their adapter (``FMI3``).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from compat import scenario

INPUT_ARRAYS = ("pose", "pose_dot", "pose_ddot")
FORCE_ARRAY = "actuator_force"
#: what a run records: the input arrays, the forces, status and the policy read back
RECORDED3 = (*INPUT_ARRAYS, FORCE_ARRAY, scenario.STATUS, scenario.POLICY_PARAMETER)
#: array -> the scalar columns of its elements, in order
ELEMENTS = {**{a: scenario.INPUTS[6 * k:6 * k + 6] for k, a in enumerate(INPUT_ARRAYS)},
            FORCE_ARRAY: scenario.FORCES}


def to_scalars(table: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Array columns ((n, size) values) -> one column per element, under the FMI 2.0 names."""
    out: dict[str, np.ndarray] = {}
    for name, values in table.items():
        values = np.asarray(values, float)
        if name in ELEMENTS:
            for k, element in enumerate(ELEMENTS[name]):
                out[element] = values[:, k]
        else:
            out[name] = values
    return out


def write_input_csv3(path: Path, step_s: float) -> None:
    """The inputs as fmusim reads an array: one column per array, its elements separated by spaces."""
    t, values = scenario.input_rows(step_s)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time", *INPUT_ARRAYS])
        for ti, row in zip(t, values, strict=True):
            w.writerow([repr(float(ti)), *(" ".join(repr(float(v)) for v in row[6 * k:6 * k + 6])
                                           for k in range(len(INPUT_ARRAYS)))])


def table_from_rows3(header: list[str], rows: list[list[str]]) -> dict[str, np.ndarray]:
    """A CSV result whose array columns hold space-separated elements, as scalar columns."""
    names = [h.strip().strip('"') for h in header]
    table = {n: np.array([[float(x) for x in r[i].split()] for r in rows if r]) for i, n in enumerate(names)}
    return to_scalars({n: (v if n in ELEMENTS else v[:, 0]) for n, v in table.items()})
