"""The one scenario every host runs, and how a host's result is judged against stewart_core.

The reference platform for 1 s: small sines on every axis and a smooth lift of ``pose.z``
(``LIFT_M * sin^2(pi t)``) that takes legs out of the stroke from 0.321 s to 0.648 s (328 of the
1,001 points at 1 ms) and back, so every host crosses a few hundred infeasible steps.  pose_dot and
pose_ddot are the exact time derivatives.  tests/c_host/pose_source.c computes the same motion in C
(parameters ``jump_m = 0``, ``lift_m = LIFT_M``) for the hosts that take their inputs from another FMU.

The evaluation takes the inputs the FMU actually saw from the recorded input variables (so a host's
sampling, one interval early or late, is not mistaken for a wrong force) and compares the actuator
forces at the feasible rows (status 0) with ``stewart_core.inverse_dynamics`` of those inputs.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import stewart_core as sc

PLATFORM = "reference"
STOP_S = 1.0
STEP_S = 0.001
#: for hosts too slow for 1,000 steps per run (says so in the report)
SLOW_STEP_S = 0.01
LIFT_M = 0.28
POLICY_PARAMETER = "infeasible_pose_policy"
#: each policy set explicitly, then the FMU's own default (None: no value set)
POLICIES: tuple[int | None, ...] = (0, 1, 2, None)
POLICY_NAMES = {0: "0 discard", 1: "1 warning", 2: "2 hold", None: "default"}
AXES = ("x", "y", "z", "roll", "pitch", "yaw")
INPUTS = tuple(f"{group}.{a}" for group in ("pose", "pose_dot", "pose_ddot") for a in AXES)
FORCES = tuple(f"actuator_force[{i}]" for i in range(1, 7))
STATUS = "status"
#: what every host records: the inputs the FMU saw, its forces, its status and the policy it ran with
#: (read back from the FMU: for the default run, that is the FMU's own default)
RECORDED = (*INPUTS, *FORCES, STATUS, POLICY_PARAMETER)
#: the sines on each axis (amplitude m or rad, angular frequency rad/s): pose_source.c has the same
SINES = ((0.01, 3.0), (-0.01, 2.0), (0.02, 5.0), (0.02, 4.0), (-0.02, 3.5), (0.05, 2.5))


def policy_label(policy: int | None) -> str:
    return POLICY_NAMES[policy]


def params() -> sc.Params:
    return sc.builtin_params(PLATFORM)


def motion(t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pose, pose_dot, pose_ddot), each (N, 6), at the times ``t_s``."""
    t = np.asarray(t_s, dtype=float)[:, None]
    amp = np.array([a for a, _ in SINES])
    w = np.array([w for _, w in SINES])
    pose = np.asarray(params().home_pose, float) + amp * np.sin(w * t)
    pose_dot = amp * w * np.cos(w * t)
    pose_ddot = -amp * w * w * np.sin(w * t)
    k = math.pi / STOP_S                                   # lift: LIFT_M sin^2(k t)
    pose[:, 2] += LIFT_M * np.sin(k * t[:, 0]) ** 2
    pose_dot[:, 2] += LIFT_M * k * np.sin(2 * k * t[:, 0])
    pose_ddot[:, 2] += 2 * LIFT_M * k * k * np.cos(2 * k * t[:, 0])
    return pose, pose_dot, pose_ddot


def times(step_s: float) -> np.ndarray:
    return np.arange(round(STOP_S / step_s) + 1) * step_s


def input_rows(step_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(time (N,), inputs (N, 18) in INPUTS order) on the grid of ``step_s``."""
    t = times(step_s)
    return t, np.hstack(motion(t))


def write_input_csv(path: Path, step_s: float) -> None:
    """The inputs as a CSV table (``time`` then one column per input), the format fmusim and the
    FMU Compliance Checker read."""
    t, values = input_rows(step_s)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time", *INPUTS])
        for ti, row in zip(t, values, strict=True):
            w.writerow([repr(float(ti)), *(repr(float(v)) for v in row)])


def table_from_rows(header: list[str], rows: list[list[str]]) -> dict[str, np.ndarray]:
    """A CSV result as columns by variable name (quotes and spaces around names dropped)."""
    names = [h.strip().strip('"') for h in header]
    data = np.array([[float(x) for x in r[: len(names)]] for r in rows if r], dtype=float).reshape(-1, len(names))
    return {n: data[:, i] for i, n in enumerate(names)}


@dataclass
class Evaluation:
    """What the matrix reports of one run's rows."""
    rows: int
    expected_rows: int
    duplicated_times: int
    time_reached_s: float | None
    infeasible_rows: int
    held_rows_wrong: int          #: infeasible rows whose forces differ from the last valid row's
    status_mismatches: int        #: rows whose status differs from the core's at the same inputs
    max_force_rel_diff: float | None
    inputs_source: str            #: "recorded" (the FMU's own input values) or "scenario" (the formula)
    policy_seen: str = "?"        #: the infeasible_pose_policy values read back from the FMU


def evaluate(table: dict[str, np.ndarray], step_s: float, time_column: str = "time") -> Evaluation:
    t = np.asarray(table[time_column], float)
    if len(t) == 0:
        return Evaluation(0, round(STOP_S / step_s) + 1, 0, None, 0, 0, 0, None, "none", "?")
    # one row per communication point from the host's first row (t = 0, or t = h for the hosts that
    # record only after a step) to the stop time
    expected = round((STOP_S - t[0]) / step_s) + 1
    duplicated = int(len(t) - len(np.unique(t)))
    if all(name in table for name in INPUTS):
        q = np.column_stack([table[n] for n in INPUTS])
        source = "recorded"
    else:
        q = np.hstack(motion(t))
        source = "scenario"
    forces = np.column_stack([table[n] for n in FORCES])
    status = np.asarray(table[STATUS]).astype(int)
    ref = sc.inverse_dynamics_batch(params(), q[:, 0:6], q[:, 6:12], q[:, 12:18])
    ref_forces = np.asarray(ref.actuator_force_N)
    ref_status = np.asarray(ref.status).astype(int)
    feasible = status == 0
    rel = None
    if feasible.any():
        diff = np.abs(forces[feasible] - ref_forces[feasible]) / np.maximum(np.abs(ref_forces[feasible]), 1.0)
        rel = float(diff.max())
    held_wrong = 0
    last_valid = None
    for i in range(len(t)):
        if feasible[i]:
            last_valid = forces[i]
        elif last_valid is not None and not np.array_equal(forces[i], last_valid):
            held_wrong += 1
    seen = ("/".join(str(int(v)) for v in np.unique(table[POLICY_PARAMETER]))
            if POLICY_PARAMETER in table else "?")
    return Evaluation(len(t), expected, duplicated, float(t[-1]), int((~feasible).sum()), held_wrong,
                      int((status != ref_status).sum()), rel, source, seen)
