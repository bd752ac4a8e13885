"""What the logs show, read back from both files of one short run that crosses both stroke ends:
the legs telescope (cylinder and rod overlap at every logged step), and the time columns agree."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import psutil
import pytest
from scipy.spatial.transform import Rotation

import stewart_core as sc
from pipelines.checks import read_mcap_topic
from pipelines.errors import UserError
from pipelines.schemas import leg_values

REPO = Path(__file__).resolve().parents[1]
STEP_S = 0.002
# z from 0.40 to 1.10 m around the home height 0.75 m: leg lengths 0.55 .. 1.17 m, beyond both
# ends of the reference stroke [0.68, 1.05] m (and beyond the drawing's 0.068 m overlap margin)
SWEEP = ("-t", "sine", "-o", "amplitude=0,0,0.35,0,0,0", "-o", "frequency.z=0.5", "-o", "phase=0,0,0,0,0,0",
         "--duration", "2.2", "--step", str(STEP_S))


@pytest.fixture(scope="module")
def sweep_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("logs") / "sweep"
    proc = subprocess.run([sys.executable, "-m", "pipelines.cli", "run", *SWEEP, "--out", str(out), "-q"],
                          cwd=REPO, capture_output=True, text=True, timeout=900, env=dict(os.environ))
    assert proc.returncode == 0, proc.stderr
    return out


def _independent_legs(inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(b, a, l): U joints (6, 3), S joints (n, 6, 3) and leg lengths (n, 6) of the logged poses,
    with scipy's rotations (R = Rz(yaw) Ry(pitch) Rx(roll) is intrinsic z-y'-x'')."""
    params = sc.builtin_params("reference")
    b = np.asarray(params.base_joints_m)
    p = np.asarray(params.platform_joints_m)
    R = Rotation.from_euler("ZYX", inputs[:, [5, 4, 3]]).as_matrix()
    a = inputs[:, None, :3] + np.einsum("nij,kj->nki", R, p)
    return b, a, np.linalg.norm(a - b[None], axis=2)


def _mcap_inputs(path: Path) -> tuple[np.ndarray, np.ndarray]:
    msgs = read_mcap_topic(path, "/inputs")
    return np.array([t for t, _ in msgs]), np.array([list(m.pose) for _, m in msgs])


def test_the_run_crosses_both_stroke_ends(sweep_run):
    _, pose = _mcap_inputs(sweep_run / "run.mcap")
    _, _, length = _independent_legs(pose)
    assert length.min() < 0.68 - 0.05 and length.max() > 1.05 + 0.1


def test_mcap_legs_telescope_at_every_step(sweep_run):
    """Every step: the cylinder starts at the U joint, the rod ends at the S joint (its frame sits
    at the independently computed leg length), and the two overlap by at least 1 cm."""
    path = sweep_run / "run.mcap"
    times, pose = _mcap_inputs(path)
    _, _, length = _independent_legs(pose)
    # latest transform of each leg<i>_rod and latest drawn parts at or before each step
    rod_z: dict[str, list[tuple[int, float]]] = {}
    for t, msg in read_mcap_topic(path, "/tf"):
        for tf in msg.transforms:
            if tf.child_frame_id.endswith("_rod"):
                rod_z.setdefault(tf.child_frame_id, []).append((t, tf.translation.z))
    scenes = read_mcap_topic(path, "/scene")
    assert scenes[0][0] == times[0]
    checked = 0

    def latest(entity_id: str) -> np.ndarray:
        """(bottom, top) z of the entity's cylinder at each step, from the latest SceneUpdate at
        or before it that holds the entity (Foxglove replaces an entity by its id and keeps the
        others: an out-of-stroke step sends only the parts that changed)."""
        held = [(t, e.cylinders[0]) for t, upd in scenes for e in upd.entities if e.id == entity_id]
        at = np.searchsorted(np.array([t for t, _ in held]), times, side="right") - 1
        assert (at >= 0).all()
        return np.array([(c.pose.position.z - c.size.z / 2, c.pose.position.z + c.size.z / 2)
                         for _, c in held])[at]

    for i in range(6):
        leg, rod = f"leg{i + 1}", f"leg{i + 1}_rod"
        tz = np.array(rod_z[rod])
        row = np.searchsorted(tz[:, 0], times, side="right") - 1
        assert (row >= 0).all()
        l_tf = tz[row, 1]
        np.testing.assert_allclose(l_tf, length[:, i], atol=1e-9)
        (cyl_bottom, cyl_top), rod_parts = latest(leg).T, latest(rod).T
        rod_bottom, rod_top = l_tf + rod_parts[0], l_tf + rod_parts[1]
        np.testing.assert_allclose(cyl_bottom, 0.0, atol=1e-12)
        np.testing.assert_allclose(rod_top, l_tf, atol=1e-12)
        assert (cyl_top - rod_bottom >= 0.01).all(), f"{leg}: gap {np.min(cyl_top - rod_bottom)} m"
        assert (rod_bottom >= -1e-12).all() and (cyl_top <= l_tf + 1e-12).all()   # between the joints
        checked += len(times)
    assert checked == 6 * round(2.2 / STEP_S)


def _rrd_column(path: Path, entity: str, column: str, n_steps: int | None = None) -> np.ndarray:
    """The temporal values of ``column`` at ``entity`` of an .rrd, one row per step, in step order;
    with ``n_steps``, the column may be logged at some steps only: each step gets its latest value
    (what rerun draws)."""
    from rerun.chunk import RrdReader

    steps, rows = [], []
    for chunk in RrdReader(path).stream().to_chunks():
        if str(chunk.entity_path) != entity or chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        if column not in rb.schema.names:
            continue
        steps.append(np.asarray(rb.column("step").cast("int64")))
        rows.extend(rb.column(column).to_pylist())
    steps = np.concatenate(steps)
    values = np.array(rows, dtype=float)[np.argsort(steps)].reshape(len(steps), -1)
    steps = np.sort(steps)
    if n_steps is None:
        np.testing.assert_array_equal(steps, np.arange(len(steps)))
        return values
    assert steps[0] == 0
    return values[np.searchsorted(steps, np.arange(n_steps), side="right") - 1]


def test_rrd_legs_telescope_at_every_step(sweep_run):
    """Every step, each leg in its own frames (float32: 1e-5 m): ``leg<n>`` at the U joint with z
    along the leg, ``leg<n>_rod`` the leg length up that axis; the cylinder (a part of its own)
    runs from the U joint, the rod ends at the S joint, and the two overlap by at least 1 cm."""
    _, pose = _mcap_inputs(sweep_run / "run.mcap")
    b, a, length = _independent_legs(pose)
    n_i = (a - b[None]) / length[..., None]
    rrd = sweep_run / "run.rrd"
    for i in range(6):
        leg = f"/world/base/leg{i + 1}"
        rod = f"{leg}/leg{i + 1}_rod"
        origin = _rrd_column(rrd, leg, "Transform3D:translation")
        np.testing.assert_allclose(origin, np.broadcast_to(b[i], origin.shape), atol=1e-6)
        q = _rrd_column(rrd, leg, "Transform3D:quaternion")           # x, y, z, w
        z_axis = Rotation.from_quat(q).apply([0.0, 0.0, 1.0])
        np.testing.assert_allclose(z_axis, n_i[:, i], atol=1e-5)
        rod_origin = _rrd_column(rrd, rod, "Transform3D:translation")
        np.testing.assert_allclose(rod_origin, np.stack([0 * length[:, i], 0 * length[:, i], length[:, i]], 1),
                                   atol=1e-5)
        n = len(pose)       # lengths and centres are logged where they change (rerun draws the latest)
        cyl_len = _rrd_column(rrd, f"{leg}/cylinder", "Cylinders3D:lengths", n)[:, 0]
        cyl_c = _rrd_column(rrd, f"{leg}/cylinder", "Cylinders3D:centers", n)
        rod_len = _rrd_column(rrd, f"{rod}/rod", "Cylinders3D:lengths", n)[:, 0]
        rod_c = _rrd_column(rrd, f"{rod}/rod", "Cylinders3D:centers", n)
        np.testing.assert_allclose(cyl_c[:, 2] - cyl_len / 2, 0.0, atol=1e-6)        # from the U joint
        np.testing.assert_allclose(rod_c[:, 2] + rod_len / 2, 0.0, atol=1e-6)        # to the S joint
        assert not cyl_c[:, :2].any() and not rod_c[:, :2].any()                    # on the leg's axis
        cyl_top, rod_bottom = cyl_len, length[:, i] - rod_len
        assert (cyl_top - rod_bottom >= 0.01).all(), f"leg {i + 1}: gap {np.min(cyl_top - rod_bottom)} m"
        assert (rod_bottom >= -1e-5).all() and (cyl_top <= length[:, i] + 1e-5).all()


def _mcap_start_ns(path: Path) -> int:
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        meta = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}
    return int(meta["stewart.run"]["start_time_ns"])


def test_every_timestamp_is_the_step_index_in_integer_ns_in_both_files(sweep_run):
    """MCAP: every message's log_time (and publish_time) is start + k h in integer ns.  rrd: every
    row of every temporal chunk has sim_time = k h [ns] for its step k, so rows match exactly."""
    from mcap.reader import make_reader
    from rerun.chunk import RrdReader

    h_ns = round(STEP_S * 1e9)
    start = _mcap_start_ns(sweep_run / "run.mcap")
    n = round(2.2 / STEP_S)
    by_topic: dict[str, list[tuple[int, int]]] = {}
    with open(sweep_run / "run.mcap", "rb") as fh:
        for _s, ch, m in make_reader(fh).iter_messages():
            assert m.log_time == m.publish_time
            by_topic.setdefault(ch.topic, []).append((m.sequence, m.log_time))
    # sequence: each channel's message count 1, 2, ... (foxglove-sdk's writer); the step is in log_time
    for topic, rows in by_topic.items():
        np.testing.assert_array_equal([seq for seq, _ in rows], np.arange(1, len(rows) + 1), err_msg=topic)
    assert by_topic["/tf"][0][1] == start       # the constant transforms, once at step 0
    by_topic["/tf"] = by_topic["/tf"][1:]
    for topic in ("/tf", "/legs", "/status", "/inputs"):
        log_time = np.array([t for _, t in by_topic[topic]])
        np.testing.assert_array_equal(log_time - start, np.arange(n) * h_ns, err_msg=topic)
    for topic in ("/scene", "/events"):
        log_time = np.array([t for _, t in by_topic[topic]])
        assert np.all((log_time - start) % h_ns == 0), topic
        assert np.all(np.diff(log_time) >= 0), topic
    mcap_sim_ns = {k: t for k, (_, t) in enumerate(by_topic["/status"])}
    rows = 0
    for chunk in RrdReader(sweep_run / "run.rrd").stream().to_chunks():
        if chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        names = rb.schema.names
        step = np.asarray(rb.column(names.index("step")).cast("int64"))
        sim_ns = np.asarray(rb.column(names.index("sim_time")).cast("int64"))
        np.testing.assert_array_equal(sim_ns, step * h_ns, err_msg=str(chunk.entity_path))
        np.testing.assert_array_equal(sim_ns, [mcap_sim_ns[k] - start for k in step.tolist()])
        rows += len(step)
    assert rows > 3 * n


def test_sim_ns_is_exact_integer_arithmetic():
    from fractions import Fraction

    from pipelines.record import sim_ns

    k = np.array([0, 1, 1025, 34_567, 99_999_999], dtype=np.int64)
    np.testing.assert_array_equal(sim_ns(k, 1e-3), [int(x) * 1_000_000 for x in k])
    h = 1.0 / 3000.0                                 # not a whole number of ns: nearest ns of k h
    want = [round(Fraction(h) * int(x) * 10**9) for x in k]
    assert np.max(np.abs(sim_ns(k, h) - np.array(want))) <= 1
    assert sim_ns(k, h).dtype == np.int64


def test_leg_colours_follow_a_scale_taken_from_the_run(sweep_run):
    """The scale S in both files is the run's peak |force| (rounded up to 2 digits, so within 10 %
    above it); each /scene cylinder colour is the documented map at F / S: grey (190, 190, 190) at 0
    to red (220, 40, 30) at +S, blue (40, 90, 220) at -S -- so the colours change visibly over the run."""
    from mcap.reader import make_reader
    from rerun.chunk import RrdReader

    with open(sweep_run / "run.mcap", "rb") as fh:
        meta = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}
    scale = float(meta["stewart.run"]["force_color_scale_N"])
    forces = {t: (np.array(leg_values(m, "actuator_force")), m)
              for t, m in read_mcap_topic(sweep_run / "run.mcap", "/legs")}
    status = {t: m.discarded for t, m in read_mcap_topic(sweep_run / "run.mcap", "/status")}
    peak = max(np.abs(f).max() for t, (f, _) in forces.items() if not status[t])
    assert peak <= scale <= 1.1 * peak
    grey, red, blue = np.array([190, 190, 190]), np.array([220, 40, 30]), np.array([40, 90, 220])
    spread = []
    for t, upd in read_mcap_topic(sweep_run / "run.mcap", "/scene"):
        f = forces[t][0]
        ents = {e.id: e for e in upd.entities}
        for i in range(6):
            if f"leg{i + 1}" not in ents:      # an out-of-stroke step's update: only the parts that changed
                continue
            c = ents[f"leg{i + 1}"].cylinders[0].color
            x = np.clip(f[i] / scale, -1, 1)
            want = grey + abs(x) * ((red if x >= 0 else blue) - grey)
            np.testing.assert_allclose(np.array([c.r, c.g, c.b]) * 255, want, atol=0.51)
        if "leg1" in ents:
            spread.append(ents["leg1"].cylinders[0].color.g)
    assert np.ptp(spread) * 255 > 40          # visibly different colours over the run
    props = [ch for ch in RrdReader(sweep_run / "run.rrd").stream().to_chunks()
             if str(ch.entity_path).startswith("/__properties")]
    found = [rb.column(n).to_pylist()[0][0] for ch in props for rb in [ch.to_record_batch()]
             for n in rb.schema.names if n.endswith("force_color_scale_N")]
    assert found and float(found[0]) == scale


def test_per_step_data_is_lean(sweep_run):
    """Constant transforms go into /tf once; the rrd has one entity per plotted quantity (six
    series in one row per step), not one entity per leg."""
    from rerun.chunk import RrdReader

    from pipelines.checks import read_rrd_scalars

    n = round(2.2 / STEP_S)
    tfs = [m for _, m in read_mcap_topic(sweep_run / "run.mcap", "/tf")]
    world_base = [m for m in tfs if any(f.child_frame_id == "base" for f in m.transforms)]
    assert len(world_base) == 1 and len(tfs) == n + 1
    assert all(len(m.transforms) == 13 for m in tfs[1:])
    temporal = {str(ch.entity_path) for ch in RrdReader(sweep_run / "run.rrd").stream().to_chunks()
                if not ch.is_static and not str(ch.entity_path).startswith("/__")}
    parts = {f"/world/base/leg{i}{p}" for i in range(1, 7)
             for p in ("", "/cylinder", f"/leg{i}_rod", f"/leg{i}_rod/rod")}   # one entity per frame and part
    assert temporal == {"/world/platform", "/plots/actuator_force", "/plots/leg_length", "/plots/leg_rate",
                        "/plots/status", "/plots/jacobian_cond", "/events"} | parts
    legs = {t: (np.array(leg_values(m, "leg_length")), m.held)
            for t, m in read_mcap_topic(sweep_run / "run.mcap", "/legs")}
    steps, values = read_rrd_scalars(sweep_run / "run.rrd", "/plots/leg_length")
    np.testing.assert_array_equal(steps, np.arange(n))
    held = np.array([legs[t][1] for t in sorted(legs)])
    assert held.any() and not held.all()
    # the plotted values are the MCAP's where the step is valid, and left out (NaN) where held
    np.testing.assert_array_equal(values[~held], np.array([legs[t][0] for t in sorted(legs)])[~held])
    assert np.isnan(values[held]).all()


def test_screenshot_copy_is_cut_at_the_requested_time(sweep_run, tmp_path):
    """`stewart view --screenshot --at T` shows a copy of the recording that ends at T; this checks
    the copy without the viewer."""
    from rerun.chunk import RrdReader

    from pipelines.screenshot import _cut_copy

    copy = tmp_path / "view.rrd"
    assert _cut_copy(sweep_run / "run.rrd", copy, 0.5) == 500_000_000
    times, entities = [], set()
    for chunk in RrdReader(copy).stream().to_chunks():
        rb = chunk.to_record_batch()
        if not chunk.is_static and "sim_time" in rb.schema.names:
            times.extend(rb.column("sim_time").cast("int64").to_pylist())
            entities.add(str(chunk.entity_path))
    assert max(times) == 500_000_000 and len(set(times)) == 251
    assert {"/world/base/leg1/cylinder", "/plots/actuator_force"} <= entities
    with pytest.raises(UserError, match=r"--at must be a sim time >= 0 \[s\], got -0.1"):
        _cut_copy(sweep_run / "run.rrd", copy, -0.1)   # once hung the viewer waiting for rows


def _magenta_pixels(png: Path) -> int:
    """Pixels of the out-of-stroke rod colour (scene.OUT_OF_STROKE_RGBA, 230/0/200, under the
    viewer's shading): red and blue high, green low."""
    from PIL import Image

    rgb = np.asarray(Image.open(png).convert("RGB")).astype(int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return int(((r > 120) & (b > 100) & (g < 60) & (r - g > 100)).sum())


def test_screenshot_shows_the_platform_at_the_requested_time(sweep_run, tmp_path, monkeypatch):
    """The headless picture is taken with the time cursor at T: at 0.5 s the run is beyond the
    upper stroke end (magenta rods), at 1.0 s inside the stroke (none).  A viewer that shows
    another time (rerun 0.47's --screenshot-to plays from the start) fails one of the two.
    Needs Mesa's CPU Vulkan driver (.ci/run installs mesa-vulkan-drivers)."""
    from PIL import Image
    from system_tools import require

    require("lavapipe")

    from pipelines.screenshot import screenshot

    # the viewers this test starts inherit this tag: another run of the suite on the machine has its own
    monkeypatch.setenv("STEWART_TEST_VIEWER_TAG", str(tmp_path))

    def ours(p) -> bool:
        try:
            return p.environ().get("STEWART_TEST_VIEWER_TAG") == str(tmp_path)
        except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
            return False

    def viewers() -> set[int]:
        """Headless rerun viewers started by this test (its window size and its tag)."""
        return {p.pid for p in psutil.process_iter(["cmdline"])
                if "--headless" in (p.info["cmdline"] or []) and "800x550" in (p.info["cmdline"] or []) and ours(p)}

    before = viewers()
    out_of_stroke, inside = tmp_path / "at-0.5.png", tmp_path / "at-1.0.png"
    assert screenshot(sweep_run / "run.rrd", out_of_stroke, 0.5, "800x550") == 0.5
    assert screenshot(sweep_run / "run.rrd", inside, 1.0, "800x550") == 1.0
    assert viewers() - before == set(), "a headless viewer was left running"
    assert Image.open(out_of_stroke).size == (800, 550)
    assert _magenta_pixels(out_of_stroke) > 200, _magenta_pixels(out_of_stroke)
    assert _magenta_pixels(inside) < 20, _magenta_pixels(inside)


def test_event_texts_name_the_time_once(sweep_run):
    events = [(t, m) for t, m in read_mcap_topic(sweep_run / "run.mcap", "/events") if m.name == "stewart.fmu"]
    assert len(events) >= 2
    for _t, msg in events:
        assert msg.message.count("t = ") == 1, msg.message
        assert "leg length outside the stroke" in msg.message or "back to ok" in msg.message


def test_stewart_check_accepts_a_run_with_status_events(sweep_run):
    proc = subprocess.run([sys.executable, "-m", "pipelines.cli", "check", str(sweep_run)], cwd=REPO,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "steps, as summary.json says" in proc.stdout


def test_events_name_every_leg_as_it_leaves_and_re_enters_the_stroke(sweep_run):
    """One event per leg and crossing of a stroke end, at the step it happens, in the legs' own
    numbering 1..6 -- crossings found here from the independently computed commanded lengths and
    the reference stroke [0.68, 1.05] m (the FMU's status events name only the legs out of stroke
    when the status changes)."""
    import re

    times, pose = _mcap_inputs(sweep_run / "run.mcap")
    _, _, length = _independent_legs(pose)
    out = (length < 0.68) | (length > 1.05)
    prev = np.vstack([np.zeros((1, 6), bool), out[:-1]])
    want = sorted((int(times[k]), int(i) + 1, bool(out[k, i])) for k, i in zip(*np.nonzero(out != prev), strict=True))
    got = []
    for t, msg in read_mcap_topic(sweep_run / "run.mcap", "/events"):
        if msg.name != "stewart.legs":
            continue
        m = re.match(r"t = [0-9.]+ s: leg (\d) (leaves|back in) the stroke", msg.message)
        assert m, msg.message
        got.append((t, int(m.group(1)), m.group(2) == "leaves"))
        assert (msg.level == msg.WARNING) == (m.group(2) == "leaves")
    assert sorted(got) == want and len(want) > 12
