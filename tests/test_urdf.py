"""The generated URDF (pipelines/urdf.py, ``stewart export urdf``), parsed by yourdfpy and checked
against a logged run: its links take the frames of the MCAP's /tf, and every piston tip meets its
platform joint -- the S joint computed here from the logged pose with scipy's rotations."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yourdfpy
from scipy.spatial.transform import Rotation

import stewart_core as sc
from pipelines.checks import read_mcap_topic

REPO = Path(__file__).resolve().parents[1]
#: A six-axis motion of the irregular platform beyond both stroke ends (held steps included).
RUN = ("-p", "irregular", "-t", "sine", "-o", "amplitude=0.03,0.03,0.3,0.05,0.05,0.1", "--duration", "1.5",
       "--step", "0.003")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("urdf") / "run"
    proc = subprocess.run([sys.executable, "-m", "pipelines.cli", "run", *RUN, "--out", str(out), "-q"], cwd=REPO,
                          capture_output=True, text=True, timeout=600, env=dict(os.environ))
    assert proc.returncode == 0, proc.stderr
    return out


def _tf_matrices(run: Path) -> list[dict[str, np.ndarray]]:
    """Per step, child frame -> 4x4 pose in its parent frame, from /tf (the constant world -> base once)."""
    steps = []
    for _, msg in read_mcap_topic(run / "run.mcap", "/tf"):
        frames = {}
        for tf in msg.transforms:
            m = np.eye(4)
            q = tf.rotation
            m[:3, :3] = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
            m[:3, 3] = [tf.translation.x, tf.translation.y, tf.translation.z]
            frames[tf.child_frame_id] = m
        if set(frames) != {"base"}:
            steps.append(frames)
    return steps


def test_urdf_links_are_the_tf_frames_and_piston_tips_meet_the_platform_joints(run_dir, tmp_path):
    from pipelines.urdf import joint_values

    params = sc.builtin_params("irregular")
    path = tmp_path / "irregular.urdf"
    proc = subprocess.run([sys.executable, "-m", "pipelines.cli", "export", "urdf", "-p", "irregular", "-o",
                           str(path)], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    robot = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False)
    links = {link.name for link in robot.robot.links}
    assert {"base", "platform"} | {f"leg{n}" for n in range(1, 7)} | {f"leg{n}_rod" for n in range(1, 7)} \
        | {f"u{n}" for n in range(1, 7)} | {f"s{n}" for n in range(1, 7)} <= links

    pose = np.array([list(m.pose) for _, m in read_mcap_topic(run_dir / "run.mcap", "/inputs")])
    tf = _tf_matrices(run_dir)
    assert len(tf) == len(pose) == 500
    R = Rotation.from_euler("ZYX", pose[:, [5, 4, 3]]).as_matrix()    # R = Rz(yaw) Ry(pitch) Rx(roll)
    s_joint = pose[:, None, :3] + np.einsum("nij,kj->nki", R, np.asarray(params.platform_joints_m))
    values = joint_values(params, pose)
    held = np.array([m.discarded for _, m in read_mcap_topic(run_dir / "run.mcap", "/status")])
    assert held.any() and not held.all()          # the run leaves the stroke: the check covers held steps
    worst = {"tip": 0.0, "frames": 0.0}
    for k in range(len(pose)):
        robot.update_cfg({name: float(values[name][k]) for name in robot.actuated_joint_names})
        platform = robot.get_transform("platform", "base")
        worst["frames"] = max(worst["frames"], np.abs(platform - tf[k]["platform"]).max())
        for n in range(1, 7):
            leg, rod = robot.get_transform(f"leg{n}", "base"), robot.get_transform(f"leg{n}_rod", "base")
            worst["frames"] = max(worst["frames"], np.abs(leg - tf[k][f"leg{n}"]).max(),
                                  np.abs(rod - tf[k][f"leg{n}"] @ tf[k][f"leg{n}_rod"]).max())
            tip, s = rod[:3, 3], robot.get_transform(f"s{n}", "base")[:3, 3]
            worst["tip"] = max(worst["tip"], np.abs(tip - s).max(), np.abs(tip - s_joint[k, n - 1]).max())
            np.testing.assert_allclose(robot.get_transform(f"u{n}", "base")[:3, 3], params.base_joints_m[n - 1],
                                       atol=1e-12)
    assert worst["tip"] <= 1e-9 and worst["frames"] <= 1e-9, worst


def test_export_urdf_to_an_unwritable_path_is_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "pipelines.cli", "export", "urdf", "-o",
                           str(tmp_path / "missing" / "x.urdf")], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "cannot write the URDF" in proc.stderr


def test_the_run_attaches_its_urdf_and_publishes_it_on_robot_description(run_dir):
    """run.mcap carries the URDF of its platform, byte for byte what `stewart export urdf` writes,
    as the attachment platform.urdf (recorded with its SHA-256, so `stewart check` verifies it) and
    once on /robot_description (Foxglove's URDF layer reads its `data`)."""
    import hashlib
    import json

    from mcap.reader import make_reader

    export = subprocess.run([sys.executable, "-m", "pipelines.cli", "export", "urdf", "-p", "irregular"], cwd=REPO,
                            capture_output=True, text=True, timeout=120)
    assert export.returncode == 0 and export.stdout.startswith("<?xml")
    with open(run_dir / "run.mcap", "rb") as f:
        reader = make_reader(f)
        attached = {a.name: a.data for a in reader.iter_attachments()}
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert attached["platform.urdf"].decode() == export.stdout
    recorded = json.loads(meta["stewart.run"]["attachments"])["platform.urdf"]
    assert recorded == hashlib.sha256(export.stdout.encode()).hexdigest()
    published = read_mcap_topic(run_dir / "run.mcap", "/robot_description")
    assert len(published) == 1 and published[0][1].data == export.stdout
