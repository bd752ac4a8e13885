"""Workspace mode: the required force over the acceleration box equals the brute-force maximum over its
64 corners, and the pose-only maps (stroke use, singularity margin, condition number) agree with
their definitions computed independently from stewart_core."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import stewart_core as sc
from sweeps.workspace import evaluate_poses, velocity_set

P = sc.builtin_params("irregular")
VEL = np.array([0.2, 0.1, 0.15, 0.4, 0.3, 0.6])
ACC = np.array([2.0, 1.5, 1.0, 5.0, 4.0, 7.0])


def poses() -> np.ndarray:
    rng = np.random.default_rng(5)
    return P.home_pose + rng.uniform(-1, 1, (4, 6)) * np.array([0.05, 0.05, 0.03, 0.08, 0.08, 0.15])


@pytest.mark.parametrize("points", ["axes", "corners"])
def test_required_force_is_the_maximum_over_the_acceleration_corners(points):
    q = poses()
    vset = velocity_set(VEL, points)
    assert len(vset) == (13 if points == "axes" else 65)
    got = evaluate_poses(sc.flatten_params(P), "full", q, vset, ACC, np.zeros(3), np.zeros(3))
    corners = np.array(list(itertools.product((-1.0, 1.0), repeat=6))) * ACC          # (64, 6)
    for k, pose in enumerate(q):
        force, power = np.zeros(6), np.zeros(6)
        for v in vset:
            r = sc.inverse_dynamics_batch(P, np.tile(pose, (64, 1)), np.tile(v, (64, 1)), corners)
            peak = np.abs(r.actuator_force_N).max(axis=0)
            force = np.maximum(force, peak)
            power = np.maximum(power, peak * np.abs(r.leg_rate_m_s[0]))
        np.testing.assert_allclose(got["required_force_N"][k], force, rtol=1e-9)
        np.testing.assert_allclose(got["required_power_W"][k], power, rtol=1e-9)


def test_velocity_sets():
    axes = velocity_set(np.array([0.1, 0, 0, 0, 0, 0.5]), "axes")
    assert {tuple(v) for v in axes} == {(0,) * 6, (0.1, 0, 0, 0, 0, 0), (-0.1, 0, 0, 0, 0, 0),
                                        (0, 0, 0, 0, 0, 0.5), (0, 0, 0, 0, 0, -0.5)}
    corners = velocity_set(np.array([0.1, 0, 0, 0, 0, 0.5]), "corners")
    assert len(corners) == 5 and {tuple(v) for v in corners[1:]} == {(a, 0, 0, 0, 0, b) for a in (0.1, -0.1)
                                                                    for b in (0.5, -0.5)}


def test_pose_maps_match_their_definitions():
    q = poses()
    got = evaluate_poses(sc.flatten_params(P), "full", q, velocity_set(VEL, "axes"), ACC, np.zeros(3), np.zeros(3))
    mid, half = 0.5 * (P.stroke_min_m + P.stroke_max_m), 0.5 * (P.stroke_max_m - P.stroke_min_m)
    for k, pose in enumerate(q):
        lengths, unit = sc.leg_vectors(P, pose)
        assert got["stroke_excursion"][k] == pytest.approx(np.max(np.abs(lengths - mid)) / half, rel=1e-12)
        margin = min(np.linalg.norm(np.cross(unit[i], P.base_axes[i])) for i in range(6))
        assert got["singularity_margin"][k] == pytest.approx(margin, rel=1e-12)
        r = sc.inverse_dynamics(P, pose, np.zeros(6), np.zeros(6))
        assert got["jacobian_cond"][k] == pytest.approx(float(r.jacobian_cond), rel=1e-12)
        np.testing.assert_allclose(got["leg_length_m"][k], lengths, rtol=1e-12)
    assert np.all(got["status"] == 0)


def test_infeasible_pose_is_flagged():
    far = P.home_pose + np.array([0.0, 0.0, 0.6, 0.0, 0.0, 0.0])         # above the stroke
    got = evaluate_poses(sc.flatten_params(P), "full", far[None], velocity_set(VEL, "axes"), ACC, np.zeros(3),
                         np.zeros(3))
    assert got["status"][0] & int(sc.Status.STROKE_LIMIT)
    assert got["stroke_excursion"][0] > 1.0


# --------------------------------------------------------------------------------------------
# the exact envelope (velocity_points = "exact", the default): against brute force on the kernel


def brute_force_envelope(pose, vel, acc, starts=12, seed=0):
    """Max over the box of |F_i|, searched on the kernel itself: every velocity corner, random points,
    and a bounded local optimisation (scipy L-BFGS-B) from the best of them; the acceleration at each
    velocity is the corner of the acceleration box that maximises |F_i| (F is affine in it)."""
    from scipy.optimize import minimize

    active = np.nonzero(vel > 0)[0]
    acc_corners = np.array(list(itertools.product((-1.0, 1.0), repeat=6))) * acc

    def force(qd_active: np.ndarray) -> np.ndarray:                 # (6,) max over the accelerations
        qd = np.zeros(6)
        qd[active] = qd_active
        r = sc.inverse_dynamics_batch(P, np.tile(pose, (64, 1)), np.tile(qd, (64, 1)), acc_corners)
        return np.abs(r.actuator_force_N).max(axis=0)

    rng = np.random.default_rng(seed)
    v = vel[active]
    points = [np.array(c) * v for c in itertools.product((-1.0, 1.0), repeat=len(active))]
    points += list(rng.uniform(-1, 1, (200, len(active))) * v)
    values = np.array([force(x) for x in points])                      # (points, legs)
    best = values.max(axis=0)
    for leg in range(6):
        for k in np.argsort(values[:, leg])[-starts:]:
            res = minimize(lambda x, i=leg: -force(x)[i], points[k], method="L-BFGS-B",
                           bounds=list(zip(-v, v, strict=True)), options={"ftol": 1e-15, "gtol": 1e-12})
            best[leg] = max(best[leg], -res.fun)
    return best


@pytest.mark.parametrize("vel", [
    np.array([0.2, 0.1, 0.15, 0.4, 0.3, 0.6]),                # the ordinary envelope
    np.array([0.0, 0.0, 0.0, 4.0, 4.0, 4.0]),                 # fast rotation: the worst case inside a face
])
def test_exact_required_force_is_the_maximum_over_the_box(vel):
    from sweeps.workspace import evaluate_poses_exact

    q = poses()[:2]
    got = evaluate_poses_exact(sc.flatten_params(P), "full", q, vel, ACC, np.zeros(3), np.zeros(3))
    for k, pose in enumerate(q):
        brute = brute_force_envelope(pose, vel, ACC, seed=k)
        # never below what the kernel reaches, and reached (to the optimiser's tolerance)
        assert np.all(got["required_force_N"][k] >= brute - 1e-9 * np.abs(brute)), (got["required_force_N"][k], brute)
        np.testing.assert_allclose(got["required_force_N"][k], brute, rtol=1e-7)


def test_fast_rotation_needs_more_than_sampled_velocities():
    """With large angular rates the worst force lies inside a face of the velocity box: the sampled
    modes (axes, corners) miss it, the exact envelope does not (checked above against brute force)."""
    from sweeps.workspace import evaluate_poses_exact

    vel = np.array([0.0, 0.0, 0.0, 4.0, 4.0, 4.0])
    q = poses()
    exact = evaluate_poses_exact(sc.flatten_params(P), "full", q, vel, ACC, np.zeros(3), np.zeros(3))
    for points in ("axes", "corners"):
        sampled = evaluate_poses(sc.flatten_params(P), "full", q, velocity_set(vel, points), ACC, np.zeros(3),
                                 np.zeros(3))
        assert np.all(exact["required_force_N"] >= sampled["required_force_N"] - 1e-9)
        assert np.max(exact["required_force_N"] - sampled["required_force_N"]) > 10.0       # [N]


def test_exact_speed_and_power_against_the_kernel():
    """Leg speed: the max of |dl_i/dt| over the box is at a corner (it is linear in pose_dot); the power
    column is a power some corner motion needs, and power_bound_W bounds every motion of the box."""
    from sweeps.workspace import evaluate_poses_exact

    q = poses()[:2]
    got = evaluate_poses_exact(sc.flatten_params(P), "full", q, VEL, ACC, np.zeros(3), np.zeros(3))
    v_corners = np.array(list(itertools.product((-1.0, 1.0), repeat=6))) * VEL
    a_corners = np.array(list(itertools.product((-1.0, 1.0), repeat=6))) * ACC
    rng = np.random.default_rng(3)
    for k, pose in enumerate(q):
        r = sc.inverse_dynamics_batch(P, np.tile(pose, (64, 1)), v_corners, np.zeros((64, 6)))
        np.testing.assert_allclose(got["required_speed_m_s"][k], np.abs(r.leg_rate_m_s).max(axis=0), rtol=1e-12)
        corner_power = np.zeros(6)
        for qd in v_corners:
            rr = sc.inverse_dynamics_batch(P, np.tile(pose, (64, 1)), np.tile(qd, (64, 1)), a_corners)
            corner_power = np.maximum(corner_power, np.abs(rr.actuator_force_N).max(0) * np.abs(rr.leg_rate_m_s[0]))
        np.testing.assert_allclose(got["required_power_W"][k], corner_power, rtol=1e-9)
        qd = rng.uniform(-1, 1, (200, 6)) * VEL
        qdd = rng.uniform(-1, 1, (200, 6)) * ACC
        rr = sc.inverse_dynamics_batch(P, np.tile(pose, (200, 1)), qd, qdd)
        assert np.all(np.abs(rr.actuator_force_N * rr.leg_rate_m_s).max(0) <= got["power_bound_W"][k] + 1e-9)


def test_every_cell_with_a_feasible_pose_is_coloured_and_the_map_agrees_with_the_report(tmp_path):
    from sweeps.workspace import WorkspaceResult, load_workspace, map_cells, workspace_table

    path = tmp_path / "ws.toml"
    path.write_text('[workspace]\n[workspace.grid]\nx = { from = -0.4, to = 0.4, num = 9 }\n'
                    'y = { from = -0.1, to = 0.1, num = 3 }\nz = { from = -0.05, to = 0.3, num = 4 }\n'
                    '[workspace.envelope]\nvelocity = [0.1, 0.1, 0.1, 0, 0, 0.2]\n'
                    'acceleration = [1, 1, 1, 0, 0, 2]\n')
    ws = load_workspace(path)
    assert ws.velocity_points == "exact"                              # the default
    from sweeps.workspace import evaluate_poses_exact

    values = evaluate_poses_exact(ws.params, ws.variant, ws.poses(), ws.velocity, ws.acceleration, ws.f_ext,
                                  ws.m_ext)
    cols = workspace_table(ws, WorkspaceResult(ws.poses(), values, 1.0, 1, 1))
    feasible = cols["feasible"].reshape(9, 3, 4)
    assert feasible.any(axis=2).sum() > feasible.all(axis=2).sum()    # some cells mix feasible and not
    grid = map_cells(ws, cols, "required_force_max_N", "max")
    assert grid.shape == (9, 4) or grid.shape == (9, 3)
    covers = feasible.any(axis=1) if grid.shape == (9, 4) else feasible.any(axis=2)
    np.testing.assert_array_equal(np.isfinite(grid), covers)
    assert np.nanmax(grid) == cols["required_force_max_N"][cols["feasible"]].max()


def test_a_grid_without_a_feasible_pose_says_so_in_one_line(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    path = tmp_path / "ws.toml"
    path.write_text('[workspace]\n[workspace.grid]\nz = { from = 0.6, to = 0.8, num = 3 }\n')
    proc = subprocess.run([sys.executable, "-m", "sweeps", "--workspace", str(path), "--workers", "1", "--out",
                           str(tmp_path / "out")], cwd=Path(__file__).resolve().parents[1], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    line = "No feasible pose in the grid: all 3 poses fail"
    assert sum(line in ln for ln in proc.stdout.splitlines()) == 1 and "stroke limit" in proc.stdout
    assert (tmp_path / "out" / "workspace.md").read_text().splitlines()[2].startswith(line)
