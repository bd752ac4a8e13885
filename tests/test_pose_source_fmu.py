"""The StewartPoseSource FMU: its samples are the runner's trajectories (pipelines.trajectories) to
1e-12 at every communication point, with the runner's option defaults and checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from model_fmu_support import ModelSlave, built_model_fmu, run_compliance_checker

import stewart_core as sc
from pipelines import trajectories as tr
from stewart_core.vocabulary import POSE_AXES

HOME = np.asarray(sc.builtin_params("reference").home_pose, dtype=float)
OUTPUTS = [f"{g}.{k}" for g in ("pose", "pose_dot", "pose_ddot") for k in POSE_AXES]


@pytest.fixture
def source():
    slaves = []

    def make(**kw):
        s = ModelSlave("pose_source", **kw)
        slaves.append(s)
        return s

    yield make
    for s in slaves:
        s.free()


def samples(s, h, n):
    """The outputs at 0, h, ..., n h (after init and after each doStep), (n + 1, 18)."""
    rows = [s.get(*OUTPUTS)]
    for k in range(n):
        assert s.step(k * h, h) == 0
        rows.append(s.get(*OUTPUTS))
    return np.array(rows)


def runner(traj, h, n):
    t = np.arange(n + 1) * h
    return np.hstack(traj.sample(t))


def pose_params(prefix, pose):
    return {f"{prefix}.{k}": float(x) for k, x in zip(POSE_AXES, pose, strict=True)}


def assert_close(got, want):
    assert got.shape == want.shape
    assert np.max(np.abs(got - want)) <= 1e-12 * max(1.0, np.max(np.abs(want)))


def test_default_is_the_runners_default_p2p(source):
    s = source()
    assert s.init() == 0
    traj = tr.make_trajectory("p2p", HOME)            # the runner's defaults for this platform
    h = 0.01
    n = round(traj.duration_s / h) + 20                # past the end: at rest at the end pose
    got = samples(s, h, n)
    assert_close(got, runner(traj, h, n))
    assert np.ptp(got[:, 2]) > 0.05                   # it moved (z by 8 cm)


def test_p2p_with_options(source):
    start = HOME + [0.01, 0.0, -0.02, 0.0, math.radians(2), 0.0]
    end = HOME + [-0.04, 0.03, 0.05, math.radians(-3), 0.0, math.radians(7)]
    traj = tr.PointToPoint(start, end, move=1.3, accel_fraction=0.5, hold=0.2)
    s = source()
    assert s.init(**pose_params("p2p.start", start), **pose_params("p2p.end", end),
                  **{"p2p.move": 1.3, "p2p.accel_fraction": 0.5, "p2p.hold": 0.2}) == 0
    assert_close(samples(s, 0.007, 260), runner(traj, 0.007, 260))


def test_sine_default_and_with_options(source):
    s = source()
    assert s.init(trajectory=1) == 0
    traj = tr.make_trajectory("sine", HOME)
    assert_close(samples(s, 0.01, 300), runner(traj, 0.01, 300))
    amp = [0.01, 0.02, 0.03, 0.04, 0.05, 0.06]
    freq = [1.0, 0.0, 2.5, 1.0, 1.0, 0.7]
    phase = [0.1, 0.2, 0.3, -1.0, 2.0, 0.0]
    traj = tr.Sine(HOME + 0.01, np.array(amp), np.array(freq), np.array(phase))
    s = source()
    assert s.init(trajectory=1, **pose_params("sine.center", HOME + 0.01), **pose_params("sine.amplitude", amp),
                  **pose_params("sine.frequency", freq), **pose_params("sine.phase", phase)) == 0
    assert_close(samples(s, 0.003, 400), runner(traj, 0.003, 400))


def test_outputs_at_a_start_time_other_than_zero(source):
    s = source()
    s.fmu.setupExperiment(startTime=1.25)
    s.fmu.enterInitializationMode()
    s.set(trajectory=1)
    s.fmu.exitInitializationMode()
    traj = tr.make_trajectory("sine", HOME)
    assert_close(np.array([s.get(*OUTPUTS)]), np.hstack(traj.sample(np.array([1.25]))))


@pytest.mark.parametrize(("params", "text"), [
    ({"p2p.move": 0.0}, "p2p.move = 0.0: must be > 0 s"),
    ({"p2p.accel_fraction": 0.6}, "p2p.accel_fraction = 0.6: must be in (0, 0.5]"),
    ({"p2p.hold": -1.0}, "p2p.hold = -1.0: must be >= 0 s"),
    ({"p2p.end.z": float("inf")}, "p2p.end.z = inf: must be finite"),
    ({"p2p.move": 1e-160}, "p2p.move = 1e-160: is too short"),
    ({"trajectory": 1, "sine.frequency.yaw": -0.5}, "sine.frequency.yaw = -0.5: must be >= 0 Hz"),
    ({"trajectory": 1, "sine.phase.x": float("nan")}, "sine.phase.x = nan: must be finite"),
    ({"trajectory": 5}, "trajectory = 5: must be one of 0 (p2p), 1 (sine)"),
])
def test_bad_parameters_are_an_error_naming_the_value(source, params, text):
    s = source()
    assert s.init(**params) == 3
    assert any(text in m for m in s.errors()), s.errors()
    assert s.step(0.0, 0.01) == 3


def test_the_runner_refuses_what_the_fmu_refuses():
    """The FMU's checks are the runner's: the same values fail there."""
    with pytest.raises(tr.TrajectoryError):
        tr.PointToPoint(HOME, HOME + 0.1, move=1e-160)
    with pytest.raises(tr.TrajectoryError):
        tr.PointToPoint(HOME, HOME, accel_fraction=0.6)
    with pytest.raises(tr.TrajectoryError):
        tr.Sine(HOME, HOME, -np.ones(6), HOME)


def test_fmpy_validation_passes():
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(built_model_fmu("pose_source"))) == []


def test_fmu_compliance_checker_passes(tmp_path):
    run_compliance_checker(built_model_fmu("pose_source"), tmp_path)


# ------------------------------------------------------------------------ csv: the runner's interpolant as a resource

CSV_POSE = """# a short move, pose only
t,x,y,z,roll,pitch,yaw
0,0,0,0.75,0,0,0
0.5,0.01,0.0,0.76,0.01,0,0.02
1.0,0.02,-0.01,0.78,0.02,-0.01,0.05
1.7,0.0,0.0,0.77,0.0,0.0,0.0
2.0,-0.01,0.01,0.75,0.0,0.01,-0.02
"""

CSV_DERIVATIVES = """t,x,y,z,roll,pitch,yaw,x_dot,y_dot,z_dot,roll_dot,pitch_dot,yaw_dot,\
x_ddot,y_ddot,z_ddot,roll_ddot,pitch_ddot,yaw_ddot
0.2,0,0,0.75,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0
0.9,0.02,0.01,0.77,1,2,3,0.05,0,0.1,5,0,-4,0.3,0.2,0.1,10,20,30
1.5,0.0,0.02,0.76,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0
"""


@pytest.mark.parametrize(("text", "options"), [
    (CSV_POSE, {}), (CSV_POSE, {"spline": "clamped"}), (CSV_POSE, {"spline": "natural"}),
    (CSV_DERIVATIVES, {"angles": "deg"}),
])
def test_csv_resource_plays_the_runners_interpolant(source, tmp_path, text, options):
    from fmu.models import pose_source_with_trajectory

    csv = tmp_path / "move.csv"
    csv.write_text(text)
    fmu = pose_source_with_trajectory(csv, tmp_path / "source.fmu", fmu=built_model_fmu("pose_source"), **options)
    s = source(fmu=fmu)
    assert s.init(trajectory=2) == 0
    traj = tr.CsvTrajectory(csv, **options)
    h, n = 0.01, 230                                  # from t = 0 (before the first sample) past the end
    got = samples(s, h, n)
    assert_close(got, runner(traj, h, n))
    assert np.ptp(got[:, 0]) > 0.01


def test_csv_without_its_table_is_an_error_naming_the_file(source):
    s = source()                                      # the FMU as built: no resources/trajectory.csv
    assert s.init(trajectory=2) == 3
    assert any("cannot open" in m and "trajectory.csv" in m for m in s.errors()), s.errors()


def test_a_damaged_table_is_an_error_naming_the_line(source, tmp_path):
    import zipfile

    from fmu.models import pose_source_with_trajectory

    csv = tmp_path / "move.csv"
    csv.write_text(CSV_POSE)
    good = pose_source_with_trajectory(csv, tmp_path / "good.fmu", fmu=built_model_fmu("pose_source"))
    with zipfile.ZipFile(good) as zf:
        entries = {n: zf.read(n) for n in zf.namelist()}
    lines = entries["resources/trajectory.csv"].decode().splitlines()
    lines[4] = lines[4].replace(",", ",x", 1)          # the second segment's row: a number that is not one
    entries["resources/trajectory.csv"] = ("\n".join(lines) + "\n").encode()
    bad = tmp_path / "bad.fmu"
    with zipfile.ZipFile(bad, "w") as zf:
        for name, data in entries.items():
            zf.writestr(name, data)
    s = source(fmu=bad)
    assert s.init(trajectory=2) == 3
    assert any("trajectory.csv, line 5: expected 25 numbers" in m for m in s.errors()), s.errors()
