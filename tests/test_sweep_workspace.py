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
