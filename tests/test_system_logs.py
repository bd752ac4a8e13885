"""The logs of a system run (pipelines/system_log.py): run.mcap, run.rrd and summary.json of a
SystemResult, read back with mcap's reader and rerun's chunk reader (Arrow record batches), and
`stewart check` / `stewart view --screenshot` on the run directory.

The result is made here (not by running the loop, which tests/test_system_*.py do): a commanded
sine motion, a plant that lags it, forces split into a feedforward part (stewart_core's inverse
dynamics of the command) and a PD feedback, a stretch beyond the stroke in both FMUs' status."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import stewart_core as sc
from pipelines.checks import read_mcap_topic

REPO = Path(__file__).resolve().parents[1]
N, STEP_S = 400, 0.005


def _result():
    result_mod = pytest.importorskip("systems.result", reason="systems/result.py (the SystemResult) is missing")
    params = sc.builtin_params("reference")
    t = np.arange(N) * STEP_S
    home = np.asarray(params.home_pose, float)
    amp = np.array([0.02, 0.015, 0.2, 0.03, 0.02, 0.05])
    ref = home + amp * np.sin(2 * np.pi * 0.8 * t)[:, None]
    ref_dot = amp * 2 * np.pi * 0.8 * np.cos(2 * np.pi * 0.8 * t)[:, None]
    plant = home + amp * np.sin(2 * np.pi * 0.8 * (t - 0.04))[:, None]      # lags by 40 ms
    plant_dot = amp * 2 * np.pi * 0.8 * np.cos(2 * np.pi * 0.8 * (t - 0.04))[:, None]
    zeros = np.zeros_like(ref)
    inv = sc.inverse_dynamics_batch(params, ref, ref_dot, zeros)
    leg_ref = np.asarray(inv.leg_length_m)
    leg_plant = np.asarray(sc.inverse_dynamics_batch(params, plant, plant_dot, zeros).leg_length_m)
    ff = np.nan_to_num(np.asarray(inv.actuator_force_N))
    fb = 2e4 * (leg_ref - leg_plant)
    out = (leg_ref < params.stroke_min_m) | (leg_ref > params.stroke_max_m)
    status_inverse = np.where(out.any(axis=1), 1, 0)
    status_plant = np.zeros(N, dtype=int)
    status_plant[200:203] = 1
    return result_mod.SystemResult(
        time_s=t, pose_ref=ref, pose_ref_dot=ref_dot, pose_plant=plant, pose_plant_dot=plant_dot,
        leg_length_ref=leg_ref, leg_length_plant=leg_plant, force_feedforward=ff, force_feedback=fb,
        force_total=ff + fb, status_inverse=status_inverse, status_plant=status_plant, engine="libcosim",
        step_s=STEP_S, system_file="systems/loop.ssd", platform=params,
        fmu_paths={"inverse": "StewartPlatform.fmu", "plant": "StewartPlatformPlant.fmu"})


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    from pipelines.system_log import write_system_logs

    result = _result()
    out = tmp_path_factory.mktemp("system") / "run"
    files = write_system_logs(result, out, start_ns=1_800_000_000_123_456_789)
    return result, out, files


def _rrd(path: Path) -> dict:
    """entity -> column -> rows in step order (temporal chunks), and 'step' -> the step indexes."""
    from rerun.chunk import RrdReader

    out: dict[str, dict[str, list]] = {}
    for chunk in RrdReader(path).stream().to_chunks():
        if chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        cols = out.setdefault(str(chunk.entity_path), {})
        cols.setdefault("step", []).extend(rb.column("step").cast("int64").to_pylist())
        for name in rb.schema.names:
            if ":" in name:
                cols.setdefault(name, []).extend(rb.column(name).to_pylist())
    for cols in out.values():
        order = np.argsort(cols["step"], kind="stable")
        for name in cols:
            cols[name] = [cols[name][k] for k in order]
    return out


def test_the_mcap_holds_every_point_the_two_poses_and_the_force_split(written):
    result, out, files = written
    assert set(files) == {"mcap", "rrd", "summary"} and all(p.exists() for p in files.values())
    start = 1_800_000_000_123_456_789
    want_ns = start + np.rint(result.time_s * 1e9).astype(np.int64)
    poses = read_mcap_topic(out / "run.mcap", "/system/poses")
    assert [t for t, _ in poses] == want_ns.tolist()
    np.testing.assert_array_equal([list(m.pose_ref) for _, m in poses], result.pose_ref)
    np.testing.assert_array_equal([list(m.pose_plant) for _, m in poses], result.pose_plant)
    # the errors, computed here: distance of the origins [mm], largest |d roll|, |d pitch|, |d yaw| [deg]
    np.testing.assert_allclose([m.position_error_mm for _, m in poses],
                               1e3 * np.linalg.norm(result.pose_plant[:, :3] - result.pose_ref[:, :3], axis=1),
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose([m.angle_error_deg for _, m in poses],
                               np.degrees(np.abs(result.pose_plant[:, 3:] - result.pose_ref[:, 3:]).max(axis=1)),
                               rtol=1e-12, atol=1e-12)
    legs = read_mcap_topic(out / "run.mcap", "/system/legs")
    assert [t for t, _ in legs] == want_ns.tolist()
    for field, want in (("feedforward", result.force_feedforward), ("feedback", result.force_feedback),
                        ("total", result.force_total), ("leg_length_ref", result.leg_length_ref),
                        ("leg_length_plant", result.leg_length_plant)):
        # legs by name, leg1 .. leg6 (no index from 0)
        np.testing.assert_array_equal([[getattr(getattr(m, f"leg{n}"), field) for n in range(1, 7)]
                                       for _, m in legs], want)
    status = read_mcap_topic(out / "run.mcap", "/status")
    np.testing.assert_array_equal([(m.status_inverse, m.status_plant) for _, m in status],
                                  np.stack([result.status_inverse, result.status_plant], axis=1))
    tf = read_mcap_topic(out / "run.mcap", "/tf")
    per_point = [m for _, m in tf if any(x.child_frame_id == "platform_ref" for x in m.transforms)]
    assert len(per_point) == N
    ref = np.array([[x.translation.x, x.translation.y, x.translation.z] for m in per_point for x in m.transforms
                    if x.child_frame_id == "platform_ref"])
    plant = np.array([[x.translation.x, x.translation.y, x.translation.z] for m in per_point for x in m.transforms
                      if x.child_frame_id == "platform"])
    np.testing.assert_array_equal(ref, result.pose_ref[:, :3])
    np.testing.assert_array_equal(plant, result.pose_plant[:, :3])
    events = [m.message for _, m in read_mcap_topic(out / "run.mcap", "/events")]
    assert any("inverse status 1" in e for e in events) and any("plant status 1" in e for e in events)


def test_the_rrd_holds_every_point_the_two_poses_and_the_force_split(written):
    result, out, _ = written
    rrd = _rrd(out / "run.rrd")
    for entity in ("/world/platform", "/world/reference", "/plots/force_feedforward", "/plots/force_feedback",
                   "/plots/tracking", "/plots/status"):
        assert rrd[entity]["step"] == list(range(N)), entity
    np.testing.assert_array_equal(rrd["/plots/force_feedforward"]["Scalars:scalars"], result.force_feedforward)
    np.testing.assert_array_equal(rrd["/plots/force_feedback"]["Scalars:scalars"], result.force_feedback)
    np.testing.assert_array_equal(rrd["/plots/status"]["Scalars:scalars"],
                                  np.stack([result.status_inverse, result.status_plant], axis=1))
    for entity, pose in (("/world/platform", result.pose_plant), ("/world/reference", result.pose_ref)):
        xyz = np.array([row[0] for row in rrd[entity]["Transform3D:translation"]])
        np.testing.assert_array_equal(xyz, pose[:, :3].astype(np.float32))
        q = np.array([row[0] for row in rrd[entity]["Transform3D:quaternion"]])
        want = Rotation.from_euler("ZYX", pose[:, [5, 4, 3]]).as_quat()      # R = Rz(yaw) Ry(pitch) Rx(roll)
        np.testing.assert_allclose(np.abs(np.sum(q * want, axis=1)), 1.0, atol=1e-6)   # same rotation (+-q)
    t = np.array(rrd["/plots/tracking"]["Scalars:scalars"])
    np.testing.assert_allclose(t[:, 0], 1e3 * np.linalg.norm(result.pose_plant[:, :3] - result.pose_ref[:, :3], axis=1),
                               rtol=1e-12, atol=1e-12)


def test_summary_holds_the_tracking_figures(written):
    result, out, _ = written
    doc = json.loads((out / "summary.json").read_text())
    assert doc["kind"] == "system" and doc["run"]["steps_done"] == N and doc["status"]["steps"] == N
    err = 1e3 * np.linalg.norm(result.pose_plant[:, :3] - result.pose_ref[:, :3], axis=1)
    assert doc["tracking"]["max_position_error_mm"] == pytest.approx(err.max(), rel=1e-12)
    assert doc["run"]["files"] == {"mcap": "run.mcap", "rrd": "run.rrd", "summary": "summary.json"}
    assert [leg["leg"] for leg in doc["legs"]] == [1, 2, 3, 4, 5, 6]
    k = int(np.argmax(np.abs(result.force_feedback[:, 2])))
    assert doc["legs"][2]["peak_feedback_N"] == result.force_feedback[k, 2]


def test_stewart_check_passes_on_a_system_run_and_says_so(written):
    _, out, _ = written
    proc = subprocess.run([sys.executable, "-m", "pipelines.cli", "check", str(out)], cwd=REPO, capture_output=True,
                          text=True, timeout=600, env=dict(os.environ))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "a system run (closed loop, engine libcosim)" in proc.stdout
    assert f"run.mcap: {N} steps, as summary.json says" in proc.stdout
    assert f"run.rrd: {N} steps, as summary.json says" in proc.stdout


def test_stewart_check_finds_a_system_summary_that_disagrees(written, tmp_path):
    import shutil

    _, out, _ = written
    copy = tmp_path / "run"
    shutil.copytree(out, copy)
    doc = json.loads((copy / "summary.json").read_text())
    doc["run"]["steps_done"] = N - 1
    (copy / "summary.json").write_text(json.dumps(doc))
    proc = subprocess.run([sys.executable, "-m", "pipelines.cli", "check", str(copy)], cwd=REPO, capture_output=True,
                          text=True, timeout=600, env=dict(os.environ))
    assert proc.returncode == 1 and f"holds {N} steps but summary.json says steps_done = {N - 1}" in proc.stdout


def test_stewart_replay_of_a_system_run_is_one_line(written):
    _, out, _ = written
    proc = subprocess.run([sys.executable, "-m", "pipelines.cli", "replay", str(out)], cwd=REPO, capture_output=True,
                          text=True, timeout=600, env=dict(os.environ))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "a system run" in proc.stderr


def test_stewart_view_screenshot_of_a_system_run(written, tmp_path):
    """The picture has both platforms: the plant's (its legs drawn in the force colours) and the
    ghost of the commanded pose.  Needs Mesa's CPU Vulkan driver (.ci/run installs it)."""
    from system_tools import require

    require("lavapipe")
    _, out, _ = written
    png = tmp_path / "system.png"
    proc = subprocess.run([sys.executable, "-m", "pipelines.cli", "view", str(out), "--screenshot", str(png), "--at",
                           "0.3", "--size", "800x550"], cwd=REPO, capture_output=True, text=True, timeout=600,
                          env=dict(os.environ))
    assert proc.returncode == 0, proc.stderr
    assert "a system run" in proc.stdout
    from PIL import Image

    assert Image.open(png).size == (800, 550)
