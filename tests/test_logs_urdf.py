"""The URDF in run.rrd, through rerun's URDF support: the links' geometry and fixed joints as
rerun's URDF loader logs them, each moving link tied to the frame whose transform is streamed at
every step.  Read back from the file with rerun's chunk reader (Arrow record batches) and checked
against two independent formulations: the S joints computed from the MCAP's logged poses with
scipy's rotations, and yourdfpy's forward kinematics of the URDF."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yourdfpy
from mcap.reader import make_reader
from scipy.spatial.transform import Rotation

import stewart_core as sc
from pipelines.checks import read_mcap_topic

REPO = Path(__file__).resolve().parents[1]
#: Six-axis motion of the irregular platform beyond both stroke ends (held steps included).
RUN = ("-p", "irregular", "-t", "sine", "-o", "amplitude=0.03,0.03,0.3,0.05,0.05,0.1", "--duration", "0.9",
       "--step", "0.003")
N_STEPS = 300


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("rrd_urdf") / "run"
    proc = subprocess.run([sys.executable, "-m", "pipelines.cli", "run", *RUN, "--out", str(out), "-q"], cwd=REPO,
                          capture_output=True, text=True, timeout=600, env=dict(os.environ))
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.fixture(scope="module")
def rrd(run_dir) -> dict:
    """What the rrd holds, by entity: temporal columns (rows in step order, every step once) and
    static ones."""
    from rerun.chunk import RrdReader

    temporal: dict[str, dict[str, list]] = {}
    static: dict[str, dict[str, list]] = {}
    for chunk in RrdReader(run_dir / "run.rrd").stream().to_chunks():
        rb = chunk.to_record_batch()
        entity = str(chunk.entity_path)
        cols = {name: rb.column(name).to_pylist() for name in rb.schema.names if ":" in name}
        if chunk.is_static:
            static.setdefault(entity, {}).update(cols)
        else:
            cols["step"] = rb.column("step").cast("int64").to_pylist()
            into = temporal.setdefault(entity, {})
            for name, values in cols.items():
                into.setdefault(name, []).extend(values)
    for cols in temporal.values():
        order = np.argsort(cols["step"], kind="stable")
        for name in cols:
            cols[name] = [cols[name][k] for k in order]
    return {"temporal": temporal, "static": static}


def _urdf_text(run_dir: Path) -> str:
    with open(run_dir / "run.mcap", "rb") as fh:
        return {a.name: a.data for a in make_reader(fh).iter_attachments()}["platform.urdf"].decode()


def _matrix(translation, quaternion) -> np.ndarray:
    m = np.eye(4)
    if quaternion is not None:
        m[:3, :3] = Rotation.from_quat(quaternion).as_matrix()
    if translation is not None:
        m[:3, 3] = translation
    return m


def _s_joints(run_dir: Path) -> np.ndarray:
    """(n, 6, 3) S-joint centres in the base frame from the MCAP's logged poses (scipy: R = Rz(yaw)
    Ry(pitch) Rx(roll) is the intrinsic z-y'-x'' sequence)."""
    pose = np.array([list(m.pose) for _, m in read_mcap_topic(run_dir / "run.mcap", "/inputs")])
    R = Rotation.from_euler("ZYX", pose[:, [5, 4, 3]]).as_matrix()
    p = np.asarray(sc.builtin_params("irregular").platform_joints_m)
    return pose[:, None, :3] + np.einsum("nij,kj->nki", R, p)


def _frame(rrd: dict, entity: str, k: int) -> np.ndarray:
    """4x4 transform of the frame entity ``entity`` at step ``k`` (translation and rotation, the
    missing one the identity, as rerun resolves a row)."""
    cols = rrd["temporal"][entity]
    t, q = cols.get("Transform3D:translation"), cols.get("Transform3D:quaternion")
    return _matrix(None if t is None else t[k][0], None if q is None else q[k][0])


def _static(rrd: dict, entity: str) -> tuple[str, str, np.ndarray]:
    cols = rrd["static"][entity]
    t, q = cols.get("Transform3D:translation"), cols.get("Transform3D:quaternion")
    return (cols["Transform3D:parent_frame"][0][0], cols["Transform3D:child_frame"][0][0],
            _matrix(None if t is None else t[0][0], None if q is None else q[0][0]))


#: The URDF's moving links -> the rrd's frame entity of the same name (the MCAP's /tf frames).
LINKS = {"platform": "/world/platform", **{f"leg{n}": f"/world/base/leg{n}" for n in range(1, 7)},
         **{f"leg{n}_rod": f"/world/base/leg{n}/leg{n}_rod" for n in range(1, 7)}}


def _links_in_base(rrd: dict, k: int) -> dict[str, np.ndarray]:
    """Each moving link's pose in the base at step ``k``, composed from what the rrd holds: the
    streamed frame transforms and the static ties of the links to them."""
    out = {}
    for link, entity in LINKS.items():
        parent, child, tie = _static(rrd, f"/tf_static/link_{link}")
        assert (parent, child) == (f"tf#{entity}", link)
        m = np.eye(4)
        path = entity.split("/")
        for depth in range(3, len(path) + 1):        # /world/base/leg<n>/leg<n>_rod: nested frames
            ancestor = "/".join(path[:depth])
            if ancestor in rrd["temporal"]:
                m = m @ _frame(rrd, ancestor, k)
        out[link] = m @ tie
    return out


def test_every_piston_tip_meets_its_s_joint_at_every_step_the_rrd_holds(run_dir, rrd):
    """Composed from the rrd alone -- the streamed frames, the links tied to them, the URDF's
    fixed joint s<n> as rerun's URDF support logged it -- each piston tip (the origin of
    ``leg<n>_rod``) meets its platform joint ``s<n>``, and both meet the S joint of the logged
    pose (scipy), at every step, also at the held steps beyond the stroke.  rerun stores a
    transform as float32, so "meet" is to 5e-7 m here (1.1e-7 m measured) (the URDF itself closes to 1e-9 m from
    the MCAP's float64 poses: tests/test_urdf.py)."""
    held = np.array([m.discarded for _, m in read_mcap_topic(run_dir / "run.mcap", "/status")])
    assert held.any() and not held.all()
    for entity in LINKS.values():
        assert rrd["temporal"][entity]["step"] == list(range(N_STEPS)), entity
    s_pose = _s_joints(run_dir)
    worst = 0.0
    s_fixed = []
    for n in range(1, 7):
        parent, child, m = _static(rrd, f"/tf_static/s{n}_frame")
        assert (parent, child) == ("platform", f"s{n}")
        s_fixed.append(m)
    for k in range(N_STEPS):
        links = _links_in_base(rrd, k)
        for n in range(1, 7):
            tip = links[f"leg{n}_rod"][:3, 3]
            s = (links["platform"] @ s_fixed[n - 1])[:3, 3]
            worst = max(worst, np.abs(tip - s).max(), np.abs(tip - s_pose[k, n - 1]).max())
    assert worst <= 5e-7, worst


def test_the_links_the_rrd_moves_are_the_urdfs_at_the_logged_pose(run_dir, rrd, tmp_path):
    """At every step each moving link's pose composed from the rrd equals yourdfpy's forward
    kinematics of the run's URDF (the MCAP attachment) at that step's joint values, to float32
    precision: the URDF's geometry, drawn by rerun in the links' frames, sits where the URDF
    puts it."""
    from pipelines.urdf import joint_values

    urdf_path = tmp_path / "platform.urdf"
    urdf_path.write_text(_urdf_text(run_dir))
    robot = yourdfpy.URDF.load(str(urdf_path), build_scene_graph=True, load_meshes=False)
    pose = np.array([list(m.pose) for _, m in read_mcap_topic(run_dir / "run.mcap", "/inputs")])
    values = joint_values(sc.builtin_params("irregular"), pose)
    worst = 0.0
    for k in range(N_STEPS):
        robot.update_cfg({name: float(values[name][k]) for name in robot.actuated_joint_names})
        for link, m in _links_in_base(rrd, k).items():
            worst = max(worst, np.abs(robot.get_transform(link, "base") - m).max())
    assert worst <= 5e-7, worst


def test_the_urdf_geometry_is_in_the_links_frames_and_its_fixed_joints_are_static(rrd):
    """rerun's URDF loader put each link's visual in that link's named frame, under /world/urdf
    (hidden at first in the stored blueprint: the parts coloured by force are drawn in the same
    frames); the fixed joints u<n> (base) and s<n> (platform) are where the platform file puts
    the joints; the root ``base`` is tied to the world."""
    static = rrd["static"]
    urdf_frames = {v["CoordinateFrame:frame"][0][0] for e, v in static.items()
                   if e.startswith("/world/urdf/") and "/visual_geometries/" in e and "CoordinateFrame:frame" in v}
    assert urdf_frames == {"base", "platform"} | {f"leg{n}" for n in range(1, 7)} | {f"leg{n}_rod" for n in range(1, 7)}
    params = sc.builtin_params("irregular")
    for n in range(1, 7):
        parent, child, m = _static(rrd, f"/tf_static/u{n}_frame")
        assert (parent, child) == ("base", f"u{n}")
        np.testing.assert_allclose(m[:3, 3], params.base_joints_m[n - 1], atol=1e-7)
        parent, child, m = _static(rrd, f"/tf_static/s{n}_frame")
        np.testing.assert_allclose(m[:3, 3], params.platform_joints_m[n - 1], atol=1e-7)
    parent, child, m = _static(rrd, "/tf_static/link_base")
    assert (parent, child) == ("tf#/world/base", "base") and np.array_equal(m, np.eye(4))
