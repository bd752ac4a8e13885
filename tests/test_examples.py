"""The files in examples/ stay valid: each trajectory loads and keeps the reference platform
inside its stroke, away from singularities."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import stewart_core as sc
from pipelines.trajectories import make_trajectory

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
REF = sc.builtin_params("reference")


@pytest.mark.parametrize(("spec", "options"), [(f"csv:{EXAMPLES / 'heave_yaw.csv'}", {"angles": "deg"}),
                                               (str(EXAMPLES / "p2p_yaw.toml"), {})])
def test_example_trajectory_stays_in_the_workspace(spec, options):
    traj = make_trajectory(spec, REF.home_pose, options)
    t = np.arange(0.0, traj.duration_s, 1e-3)
    poses, dots, ddots = traj.sample(t)
    res = sc.inverse_dynamics_batch(REF, poses, dots, ddots)
    assert traj.duration_s > 1.0
    assert np.all(res.status == 0)
    assert np.ptp(poses[:, 5]) > np.radians(5)          # the yaw really moves
