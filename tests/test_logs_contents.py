"""What the log files hold beyond the numbers: no path of the writing machine, chunks a reader can
hold at any step rate, and out-of-stroke steps that send only what changed in the scene."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from pipelines.checks import read_mcap_topic

REPO = Path(__file__).resolve().parents[1]
#: Heave beyond both stroke ends (as tests/test_logs_files.py's sweep), at 10 kHz.
FAST_SWEEP = ("-t", "sine", "-o", "amplitude=0,0,0.35,0,0,0", "-o", "frequency.z=0.5", "-o", "phase=0,0,0,0,0,0",
              "--duration", "2.2", "--step", "1e-4")
#: The most a chunk of run.mcap may hold, uncompressed [bytes] (the issue's 4 MB).
MAX_CHUNK_BYTES = 4 * 1024 * 1024


def stewart(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-m", "pipelines.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=900, env=dict(os.environ))
    assert proc.returncode == 0, proc.stderr
    return proc


@pytest.fixture(scope="module")
def fast_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("logs") / "fast"
    stewart("run", *FAST_SWEEP, "--out", str(out), "-q")
    return out


def test_mcap_chunks_stay_small_at_10_khz(fast_run):
    """22,000 steps at 10 kHz, beyond the stroke half the time (a SceneUpdate at most steps): every
    chunk holds at most 4 MB uncompressed (one runner batch, 1 s, is ~25 MB here)."""
    with open(fast_run / "run.mcap", "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    sizes = [c.uncompressed_size for c in chunks]
    assert max(sizes) <= MAX_CHUNK_BYTES, max(sizes)
    assert sum(sizes) > 10 * MAX_CHUNK_BYTES    # the run is large enough for the limit to matter


def test_out_of_stroke_steps_send_only_the_parts_that_changed(fast_run):
    """Between the periodic whole scenes (every 0.1 s), a step beyond the stroke sends a SceneUpdate
    of the leg parts whose drawing changed: no plates, never all twelve parts.  (That the parts
    held from earlier updates still telescope at every step: tests/test_logs_files.py.)"""
    whole, partial = 0, 0
    for _t, upd in read_mcap_topic(fast_run / "run.mcap", "/scene"):
        ids = {e.id for e in upd.entities}
        if "base" in ids:
            whole += 1
            assert len(ids) == 14
        else:
            partial += 1
            assert ids and ids <= {f"leg{i}" for i in range(1, 7)} | {f"leg{i}_rod" for i in range(1, 7)}
    held = np.array([m.discarded for _, m in read_mcap_topic(fast_run / "run.mcap", "/status")])
    changes = int(np.count_nonzero(held[1:] != held[:-1]))   # the whole scene there too: cylinders turn faint
    assert changes >= 4 and whole == 22 + changes and partial > 5_000, (whole, changes, partial)


def test_no_absolute_path_of_the_writing_machine_in_any_file(tmp_path):
    """A run given absolute paths (output directory, CSV trajectory, platform file, FMU) names them
    in its files by their file names: neither the directories nor the checkout appear in
    run.mcap (metadata, attachment names, every message), run.rrd (every chunk) or summary.json."""
    from rerun.chunk import RrdReader

    work = tmp_path / "machine-specific-dir"
    work.mkdir()
    shutil.copy(REPO / "examples" / "heave_yaw.csv", work / "moves.csv")
    shutil.copy(REPO / "stewart_core" / "platforms" / "reference.toml", work / "my_platform.toml")
    fmu = REPO / "fmu" / "build" / "StewartPlatform.fmu"
    stewart("build-fmu")
    shutil.copy(fmu, work / "mine.fmu")
    out = work / "run"
    stewart("run", "-t", f"csv:{work / 'moves.csv'}", "-o", "angles=deg", "-p", str(work / "my_platform.toml"),
            "--fmu", str(work / "mine.fmu"), "--duration", "0.05", "--out", str(out), "-q", cwd=tmp_path)
    # ... nor the temporary file the rrd writer hands rerun's URDF loader (rerun_sink.log_urdf)
    forbidden = [str(work), str(tmp_path), str(REPO), str(Path(tempfile.gettempdir()) / "stewart_urdf_")]

    texts = [(out / "summary.json").read_text()]
    with open(out / "run.mcap", "rb") as f:
        reader = make_reader(f)
        texts += [repr(m.metadata) for m in reader.iter_metadata()]
        texts += [a.name for a in reader.iter_attachments()]
        texts += [m.data.decode("latin-1") for _, _, m in reader.iter_messages()]
    for chunk in RrdReader(out / "run.rrd").stream().to_chunks():
        texts.append(repr(chunk.to_record_batch().to_pylist()))
    found = {d for d in forbidden for text in texts if d in text}
    assert not found, f"absolute paths in the files: {found}"
    assert "moves.csv" in texts[0] and "mine.fmu" in texts[0]     # still named, by file name
