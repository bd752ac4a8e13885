"""The StewartPoseSource FMU's interface: the runner's trajectory kinds as an FMU (no inputs).

Outputs pose, pose_dot and pose_ddot at the current communication point, named as the inverse FMU's
inputs (connections go name to name).  The Integer parameter ``trajectory`` selects the kind, the
others are the options of pipelines/trajectories.py under the kind's prefix (``p2p.move``,
``sine.amplitude.z``, ...), with the same defaults (the pose defaults are the reference platform's
home pose, as `stewart run` uses for that platform).  This table generates modelDescription.xml and
``fmu/native/pose_source/sp_variables.h`` (``python -m fmu.c_header``).  The csv kind reads its table
from the FMU's resources (:func:`trajectory_table` writes it from a runner's CSV file).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

import stewart_core as sc

from .model_interface import POSE_DDOT_UNITS, POSE_DOT_UNITS, ModelInterface, pose_group
from .stewart_platform_interface import Variable

MODEL_IDENTIFIER = "StewartPoseSource"
DESCRIPTION = ("Pose trajectory source for a 6-UPS Stewart platform (the runner's point-to-point and sine "
               "trajectories): pose, pose_dot, pose_ddot at every communication point")

#: Values of the Integer ``trajectory`` parameter: (code, the pipelines.trajectories kind).
KINDS: tuple[tuple[int, str], ...] = ((0, "p2p"), (1, "sine"), (2, "csv"))

#: The csv kind's table: ``resources/`` file of the FMU (:func:`fmu.models.pose_source_with_trajectory` writes
#: it), the most segments and the highest polynomial degree it may have.
TABLE_FILE = "trajectory.csv"
MAX_SEGMENTS = 4096
MAX_DEGREE = 5


def trajectory_table(csv_path, spline: str = "not-a-knot", angles: str = "rad") -> str:
    """The text of the csv kind's resource table for the runner's CSV trajectory ``csv_path`` (its format,
    ``stewart trajectories``; ``spline`` and ``angles`` as the runner's options): the runner's own
    interpolant (pipelines.trajectories.CsvTrajectory: a cubic spline, or the Hermite polynomial of the
    given derivatives) in the power basis of each segment, so the FMU evaluates the very polynomials the
    runner samples.  Rows: ``degree,K``; per segment its start time [s] and, for x, y, z, roll, pitch, yaw,
    the K + 1 coefficients of (t - start)^K .. (t - start)^0 [m, rad]; last row the end time.  Raises
    pipelines' TrajectoryError for a bad file, ValueError for more than MAX_SEGMENTS segments."""
    from scipy.interpolate import BPoly, PPoly

    from pipelines import trajectories as tr

    traj = tr.CsvTrajectory(csv_path, spline, angles)
    poly = traj.pose_interpolant     # what its sample() evaluates: a CubicSpline or a BPoly
    pp = PPoly.from_bernstein_basis(poly) if isinstance(poly, BPoly) else poly
    coef, breaks = np.asarray(pp.c, dtype=float), np.asarray(pp.x, dtype=float)   # (K + 1, N, 6), (N + 1,)
    degree, n_seg = coef.shape[0] - 1, coef.shape[1]
    if n_seg > MAX_SEGMENTS or degree > MAX_DEGREE:
        raise ValueError(f"{csv_path}: {n_seg} segments of degree {degree}; the pose source takes at most "
                         f"{MAX_SEGMENTS} of degree <= {MAX_DEGREE}")
    lines = [f"# StewartPoseSource trajectory table from {Path(csv_path).name} (spline={spline}, angles={angles}):",
             "# per segment its start t [s], then for x y z roll pitch yaw the coefficients of (t - start)^K .. ^0",
             f"degree,{degree}"]
    for i in range(n_seg):
        lines.append(",".join([repr(float(breaks[i]))] + [repr(float(coef[k, i, a])) for a in range(6)
                                                         for k in range(degree + 1)]))
    lines.append(repr(float(breaks[-1])))
    return "\n".join(lines) + "\n"

_FREQ_UNITS = ("1/s",) * 6


def _defaults():
    """The runner's option defaults (pipelines.trajectories), for the reference platform's home pose."""
    from pipelines import trajectories as tr

    home = np.asarray(sc.builtin_params("reference").home_pose, dtype=float)
    sine = {o.name: o.default for o in tr.Sine.OPTIONS}
    p2p = {o.name: o.default for o in tr.PointToPoint.OPTIONS}
    return home, home + tr.DEFAULT_P2P_OFFSET, p2p, sine


@functools.lru_cache(maxsize=1)
def interface() -> ModelInterface:
    home, end, p2p, sine = _defaults()
    spec: list[Variable] = [Variable(
        "trajectory", "Integer", "parameter", "fixed",
        "trajectory kind: " + ", ".join(f"{c} {k}" for c, k in KINDS)
        + f" (the table resources/{TABLE_FILE}: fmu.models.pose_source_with_trajectory)",
        start=0, min=0, max=len(KINDS) - 1,
        kind="kind")]
    spec += pose_group("p2p.start", "parameter", "fixed", "p2p: start pose.{k} (default: the home pose)",
                       starts=home, kind="p2p")
    spec += pose_group("p2p.end", "parameter", "fixed",
                       "p2p: end pose.{k} (default: home + (0.05, -0.03, 0.08 m, 4, -3, 10 deg))", starts=end,
                       kind="p2p")
    spec += [Variable("p2p.move", "Real", "parameter", "fixed", "p2p: duration of the move", "s",
                      float(p2p["move"]), kind="p2p"),
             Variable("p2p.accel_fraction", "Real", "parameter", "fixed",
                      "p2p: share of the move spent accelerating (and as much decelerating), in (0, 0.5]", "1",
                      float(p2p["accel_fraction"]), kind="p2p"),
             Variable("p2p.hold", "Real", "parameter", "fixed", "p2p: dwell at the start and at the end", "s",
                      float(p2p["hold"]), 0.0, kind="p2p")]
    spec += pose_group("sine.center", "parameter", "fixed", "sine: centre pose.{k} (default: the home pose)",
                       starts=home, kind="sine")
    spec += pose_group("sine.amplitude", "parameter", "fixed", "sine: amplitude of pose.{k}",
                       starts=sine["amplitude"], kind="sine")
    spec += pose_group("sine.frequency", "parameter", "fixed", "sine: frequency of pose.{k} [Hz]", _FREQ_UNITS,
                       starts=sine["frequency"], kind="sine")
    spec += pose_group("sine.phase", "parameter", "fixed", "sine: phase of pose.{k}", ("rad",) * 6,
                       starts=sine["phase"], kind="sine")
    spec += pose_group("pose", "output", "continuous", "commanded platform pose {k}", kind="output")
    spec += pose_group("pose_dot", "output", "continuous", "time derivative of pose.{k}", POSE_DOT_UNITS,
                       kind="output")
    spec += pose_group("pose_ddot", "output", "continuous", "second time derivative of pose.{k}", POSE_DDOT_UNITS,
                       kind="output")
    deps = {"pose": (), "pose_dot": (), "pose_ddot": ()}
    return ModelInterface(MODEL_IDENTIFIER, DESCRIPTION, tuple(spec), deps,
                          c_defines=tuple(f"#define SP_KIND_{k.upper()} {c}" for c, k in KINDS)
                          + (f"#define SP_N_KINDS {len(KINDS)}",
                             '#define SP_KIND_CHOICES "' + ", ".join(f"{c} ({k})" for c, k in KINDS) + '"',
                             f'#define SP_TABLE_FILE "{TABLE_FILE}"', f"#define SP_MAX_SEGMENTS {MAX_SEGMENTS}",
                             f"#define SP_MAX_DEGREE {MAX_DEGREE}"),
                          extra_units=(("1/s", (("s", -1),)),))
