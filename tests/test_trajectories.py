"""Trajectories: analytic derivatives, profiles, CSV reading and its error messages, specs."""

from __future__ import annotations

import math

import numpy as np
import pytest

import stewart_core as sc
from pipelines.errors import TrajectoryError
from pipelines.trajectories import (
    DEFAULT_P2P_OFFSET,
    CsvTrajectory,
    PointToPoint,
    Sine,
    make_trajectory,
    parse_overrides,
    trapezoid_profile,
)

HOME = sc.builtin_params("reference").home_pose


def _finite_difference_check(traj, times, h=1e-6, tol_d=1e-6, tol_dd=1e-4):
    t = np.asarray(times, float)
    p, pd, pdd = traj.sample(t)
    pp, pdp, _ = traj.sample(t + h)
    pm, pdm, _ = traj.sample(t - h)
    np.testing.assert_allclose((pp - pm) / (2 * h), pd, atol=tol_d)
    np.testing.assert_allclose((pdp - pdm) / (2 * h), pdd, atol=tol_dd)


def test_trapezoid_profile_reaches_end_at_rest_with_expected_peak_velocity():
    tau = np.linspace(-0.5, 2.5, 30001)
    s, sd, sdd = trapezoid_profile(tau, 2.0, 0.25)
    assert s[0] == 0.0 and s[-1] == 1.0
    assert sd[0] == 0.0 and sd[-1] == 0.0 and sdd[-1] == 0.0
    assert sd.max() == pytest.approx(1.0 / (2.0 - 0.5))        # v_max = 1 / (T - t_a)
    assert np.all(np.diff(s) >= -1e-15)
    # integral of the velocity is the displacement
    assert np.trapezoid(sd, tau) == pytest.approx(1.0, abs=1e-6)


def test_p2p_derivatives_are_exact_away_from_the_profile_corners():
    traj = PointToPoint(HOME, HOME + DEFAULT_P2P_OFFSET, move=2.0, accel_fraction=0.25, hold=0.5)
    _finite_difference_check(traj, [0.2, 0.7, 1.3, 1.9, 2.3, 2.8])
    p, pd, _ = traj.sample(np.array([0.0, traj.duration_s]))
    np.testing.assert_allclose(p[0], HOME)
    np.testing.assert_allclose(p[1], HOME + DEFAULT_P2P_OFFSET)
    assert np.all(pd == 0.0)


def test_p2p_rejects_bad_options():
    with pytest.raises(TrajectoryError, match="accel_fraction"):
        PointToPoint(HOME, HOME, accel_fraction=0.7)
    with pytest.raises(TrajectoryError, match="move"):
        PointToPoint(HOME, HOME, move=0.0)


def test_default_trajectories_stay_in_the_reference_workspace():
    params = sc.builtin_params("reference")
    for spec in ("p2p", "sine"):
        traj = make_trajectory(spec, params.home_pose)
        t = np.linspace(0.0, traj.duration_s, 301)
        pose, pd, pdd = traj.sample(t)
        res = sc.inverse_dynamics_batch(params, pose, pd, pdd)
        assert np.all(res.status == 0), spec


def test_sine_derivatives_and_options():
    traj = make_trajectory("sine", HOME, parse_overrides(["amplitude.z=0.05", "frequency=1,1,2,1,1,1",
                                                          "phase.yaw=90deg", "duration=4"]))
    assert isinstance(traj, Sine)
    assert traj.amplitude[2] == 0.05 and traj.frequency[2] == 2.0
    assert traj.phase[5] == pytest.approx(math.pi / 2)
    assert traj.duration_s == 4.0
    _finite_difference_check(traj, [0.0, 0.3, 1.7, 3.9])


def test_options_are_checked():
    with pytest.raises(TrajectoryError, match="unknown option 'speed'"):
        make_trajectory("p2p", HOME, {"speed": "3"})
    with pytest.raises(TrajectoryError, match="not a number"):
        make_trajectory("p2p", HOME, {"move": "fast"})
    with pytest.raises(TrajectoryError, match="expected 6 values"):
        make_trajectory("p2p", HOME, {"end": "0,0,1"})
    with pytest.raises(TrajectoryError, match="KEY=VALUE"):
        parse_overrides(["move"])
    with pytest.raises(TrajectoryError, match="unknown trajectory"):
        make_trajectory("zigzag", HOME)


def test_p2p_end_with_degrees():
    traj = make_trajectory("p2p", HOME, {"end": "0,0,0.8,0,0,10deg"})
    assert traj.end[5] == pytest.approx(math.radians(10))


def _write(path, text):
    path.write_text(text)
    return path


def test_csv_cubic_spline_reproduces_a_cubic(tmp_path):
    t = np.linspace(0.0, 2.0, 21)
    x = 0.01 * t**3 - 0.02 * t**2 + 0.005 * t
    lines = ["t,x,y,z,roll,pitch,yaw", "# comment lines and blank lines are skipped", ""]
    lines += [f"{ti},{xi},0,0.75,0,0,{0.1 * ti}" for ti, xi in zip(t, x, strict=True)]
    traj = CsvTrajectory(_write(tmp_path / "a.csv", "\n".join(lines)))
    tq = np.array([0.05, 0.77, 1.333, 1.99])
    p, pd, pdd = traj.sample(tq)
    # not-a-knot reproduces any cubic exactly, so the derivatives are the analytic ones
    np.testing.assert_allclose(p[:, 0], 0.01 * tq**3 - 0.02 * tq**2 + 0.005 * tq, atol=1e-12)
    np.testing.assert_allclose(pd[:, 0], 0.03 * tq**2 - 0.04 * tq + 0.005, atol=1e-10)
    np.testing.assert_allclose(pdd[:, 0], 0.06 * tq - 0.04, atol=1e-9)
    np.testing.assert_allclose(pd[:, 5], 0.1, atol=1e-10)
    assert traj.duration_s == 2.0
    # held outside the samples, at rest
    p, pd, pdd = traj.sample(np.array([3.0]))
    assert p[0, 2] == pytest.approx(0.75) and np.all(pd == 0) and np.all(pdd == 0)


def test_csv_with_derivative_columns_matches_them_at_the_samples(tmp_path):
    cols = ["t", "x", "y", "z", "roll", "pitch", "yaw"]
    cols += [f"{a}_dot" for a in cols[1:7]] + [f"{a}_ddot" for a in cols[1:7]]
    t = np.linspace(0, 1, 6)
    w = 3.0
    rows = []
    for ti in t:
        pose = [0.02 * math.sin(w * ti), 0, 0.75, 0, 0, 0]
        dot = [0.02 * w * math.cos(w * ti), 0, 0, 0, 0, 0]
        ddot = [-0.02 * w * w * math.sin(w * ti), 0, 0, 0, 0, 0]
        rows.append(",".join(str(v) for v in [ti, *pose, *dot, *ddot]))
    traj = CsvTrajectory(_write(tmp_path / "d.csv", ",".join(cols) + "\n" + "\n".join(rows)))
    p, pd, pdd = traj.sample(t)
    np.testing.assert_allclose(pd[:, 0], 0.02 * w * np.cos(w * t), atol=1e-12)
    np.testing.assert_allclose(pdd[:, 0], -0.02 * w * w * np.sin(w * t), atol=1e-10)
    _finite_difference_check(traj, [0.11, 0.5, 0.93])


def test_csv_pose_interpolant_passes_through_the_samples_in_metres_and_radians(tmp_path):
    # fmu.pose_source_interface.trajectory_table exports this polynomial: at the file's times it is the file's
    # pose, its angles in radians for a file in degrees, and in between it is what sample() returns
    rows = [(0.0, 0.0, 0.01, 0.75, 0.0, 5.0, 0.0), (0.5, 0.02, 0.0, 0.76, 10.0, 0.0, -20.0),
            (1.0, 0.0, -0.01, 0.74, 0.0, -5.0, 30.0), (2.0, 0.01, 0.0, 0.75, 2.0, 0.0, 0.0)]
    text = "t,x,y,z,roll,pitch,yaw\n" + "\n".join(",".join(str(v) for v in r) for r in rows)
    traj = CsvTrajectory(_write(tmp_path / "deg.csv", text), angles="deg")
    poly = traj.pose_interpolant
    for t, *pose in rows:
        np.testing.assert_allclose(poly(t), pose[:3] + [math.radians(a) for a in pose[3:]], atol=1e-15)
    tq = np.array([0.1, 0.77, 1.5])
    np.testing.assert_array_equal(poly(tq), traj.sample(tq)[0])


@pytest.mark.parametrize("text, expected", [
    ("t,x,y,z,roll,pitch,yaw\n0,0,0,0.75,0,0,0\n0.1,0,0,abc,0,0,0\n", r"line 3, column 4 \(z\): 'abc' is not a number"),
    ("t,x,y,z,roll,pitch\n0,0,0,0.75,0,0\n", r"line 1: missing column 'yaw'"),
    ("t,x,y,z,roll,pitch,yaw,speed\n", r"line 1, column 8: unknown column 'speed'"),
    ("t,x,y,z,roll,pitch,yaw\n0,0,0,0.75,0,0,0\n0.1,0,0,0.75,0,0\n", r"line 3: expected 7 fields"),
    ("t,x,y,z,roll,pitch,yaw\n0,0,0,0.75,0,0,0\n0,0,0,0.75,0,0,0\n", r"line 3, column 1 \(t\): time 0.0 is not after"),
    ("t,x,y,z,roll,pitch,yaw\n0,0,0,0.75,0,0,0\n0.1,nan,0,0.75,0,0,0\n",
     r"line 3, column 2 \(x\): .nan. is not a finite"),
    ("t,x,y,z,roll,pitch,yaw,x_dot\n0,0,0,0.75,0,0,0,0\n1,0,0,0.75,0,0,0,0\n", r"\*_dot columns must all be given"),
    ("t,x,y,z,roll,pitch,yaw\n0,0,0,0.75,0,0,0\n", r"need at least 2 samples"),
    ("# only a comment\n", r"empty trajectory file"),
    ("t,x,y,z,x,pitch,yaw\n", r"column 5: duplicate column 'x'"),
])
def test_malformed_csv_names_file_line_and_column(tmp_path, text, expected):
    path = _write(tmp_path / "bad.csv", text)
    with pytest.raises(TrajectoryError, match=expected) as info:
        make_trajectory(f"csv:{path}", HOME)
    assert str(path) in str(info.value)


def test_missing_csv(tmp_path):
    with pytest.raises(TrajectoryError, match="no such trajectory file"):
        make_trajectory(str(tmp_path / "nope.csv"), HOME)


def test_toml_spec_with_relative_csv_and_overrides(tmp_path):
    _write(tmp_path / "m.csv", "t,x,y,z,roll,pitch,yaw\n0,0,0,0.75,0,0,0\n1,0.01,0,0.76,0,0,0\n2,0,0,0.75,0,0,0\n")
    _write(tmp_path / "traj.toml", 'type = "csv"\npath = "m.csv"\nspline = "clamped"\n')
    traj = make_trajectory(str(tmp_path / "traj.toml"), HOME)
    assert isinstance(traj, CsvTrajectory) and traj.spline == "clamped"
    _, pd, _ = traj.sample(np.array([0.0, 2.0]))
    np.testing.assert_allclose(pd, 0.0, atol=1e-12)                 # clamped: at rest at both ends
    _write(tmp_path / "p.toml", 'type = "p2p"\nmove = 1.0\nend = [0.0, 0.0, 0.8, 0.0, 0.0, "5deg"]\n')
    traj = make_trajectory(str(tmp_path / "p.toml"), HOME, {"hold": "0"})
    assert traj.duration_s == 1.0 and traj.end[5] == pytest.approx(math.radians(5))
    _write(tmp_path / "bad.toml", 'type = "spiral"\n')
    with pytest.raises(TrajectoryError, match=r"bad.toml: key 'type'"):
        make_trajectory(str(tmp_path / "bad.toml"), HOME)
    _write(tmp_path / "bad2.toml", 'type = "p2p"\nmove = "x"\n')
    with pytest.raises(TrajectoryError, match=r"bad2.toml.*option move: 'x' is not a number"):
        make_trajectory(str(tmp_path / "bad2.toml"), HOME)
