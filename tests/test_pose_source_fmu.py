"""The StewartPoseSource FMU: its samples are the runner's trajectories (pipelines.trajectories) to
1e-12 at every communication point, with the runner's option defaults and checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from model_fmu_support import ModelSlave, built_model_fmu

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
