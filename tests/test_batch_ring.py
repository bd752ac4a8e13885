"""The shared-memory ring through which the runner hands batches to its log writers
(pipelines/batch_ring.py, pipelines/sink_host.py)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import stewart_core as sc
from pipelines.batch_ring import BatchRing
from pipelines.checks import check_mcap, read_mcap_topic
from pipelines.record import OUTPUT_NAMES, StepBatch
from pipelines.scene import PlatformDrawing, scene_batch

REPO = Path(__file__).resolve().parents[1]


def _batch(n: int, seed: int) -> tuple[StepBatch, object]:
    rng = np.random.default_rng(seed)
    params = sc.builtin_params("reference")
    pose = params.home_pose + rng.normal(scale=0.02, size=(n, 6))
    inputs = np.hstack([pose, rng.normal(size=(n, 18))])
    outputs = rng.normal(size=(n, len(OUTPUT_NAMES)))
    batch = StepBatch(np.arange(n, dtype=np.int64) + 7, np.arange(n) * 1e-3, inputs, outputs,
                      rng.integers(0, 32, n).astype(np.int32), rng.integers(0, 3, n).astype(np.int8),
                      [(7, "a message")])
    return batch, scene_batch(PlatformDrawing.of(params), pose)


def test_a_batch_comes_back_from_its_slot_as_read_only_views_of_the_same_values():
    ring = BatchRing(slots=2, slot_bytes=4 << 20)
    first, scene1 = _batch(900, 1)
    second, scene2 = _batch(700, 2)
    l1 = ring.put(0, first, scene1)
    l2 = ring.put(1, second, scene2)
    for layout, batch, scene in ((l1, first, scene1), (l2, second, scene2)):
        got, got_scene = ring.take(layout, batch.messages)
        for name in ("step", "t", "inputs", "outputs", "status", "fmi_status"):
            a, b = getattr(got, name), getattr(batch, name)
            assert a.dtype == b.dtype and a.shape == b.shape, name
            np.testing.assert_array_equal(a, b, err_msg=name)
            assert not a.flags.writeable, name
        for name in ("platform_translation", "leg_quaternion", "out_of_stroke", "rod_length"):
            np.testing.assert_array_equal(getattr(got_scene, name), getattr(scene, name), err_msg=name)
        assert got.messages == batch.messages
        np.testing.assert_array_equal(got.valid, batch.valid)


def test_a_batch_larger_than_a_slot_is_refused_and_nothing_is_written():
    ring = BatchRing(slots=1, slot_bytes=64 << 10)
    small, scene = _batch(10, 3)
    layout = ring.put(0, small, scene)
    big, big_scene = _batch(1000, 4)           # ~1.4 MB
    assert ring.put(0, big, big_scene) is None
    got, _ = ring.take(layout, [])
    np.testing.assert_array_equal(got.outputs, small.outputs)   # the slot still holds the small batch


def _inputs_match_the_trajectory(out: Path, seconds: float) -> None:
    from pipelines.trajectories import make_trajectory

    rows = read_mcap_topic(out / "run.mcap", "/inputs")
    n = round(seconds / 1e-3)
    assert len(rows) == n
    pose = np.array([m.pose for _, m in rows])
    expected, _, _ = make_trajectory("sine", sc.builtin_params("reference").home_pose).sample(np.arange(n) * 1e-3)
    np.testing.assert_array_equal(pose, expected)


SLOW_MCAP_WRITER = """
import time
import pipelines.mcap_sink as M
_write = M.McapSink.write
def slow(self, batch, *a):
    time.sleep(0.3)                     # the runner gets ahead by more than the ring's slots
    return _write(self, batch, *a)
M.McapSink.write = slow
"""

SMALL_SLOTS = """
import pipelines.batch_ring as B
B.SLOT_BYTES = 1000                     # every batch too large: all go through the pipes
"""


@pytest.mark.parametrize("prelude", [SLOW_MCAP_WRITER, SMALL_SLOTS], ids=["slow-writer", "pipe-fallback"])
def test_every_step_reaches_the_mcap_as_it_was_sampled(tmp_path, prelude):
    """With a writer slower than the runner the runner must wait for a slot (else a batch would be
    overwritten before the writer read it: steps missing or repeated); with slots too small every
    batch goes through the pipe.  Either way the MCAP holds each step's inputs exactly."""
    out = tmp_path / "run"
    code = (f"import sys\n{prelude}\nfrom pipelines.cli import main\n"
            "sys.exit(main(sys.argv[1:]))")
    proc = subprocess.run([sys.executable, "-c", code, "run", "-t", "sine", "--duration", "6", "-q", "--out", str(out)],
                          cwd=REPO, capture_output=True, text=True, timeout=900,
                          env={**os.environ, "STEWART_NO_ISOLATION": "1"})
    assert proc.returncode == 0, proc.stderr
    assert check_mcap(out / "run.mcap") == []
    _inputs_match_the_trajectory(out, 6.0)
    status = read_mcap_topic(out / "run.mcap", "/status")
    assert [t for t, _ in status] == sorted({t for t, _ in status})      # no step twice
