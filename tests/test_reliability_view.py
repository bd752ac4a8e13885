"""`stewart view --screenshot` under bad inputs and signals (issue 19): a damaged rrd, a time past
any nanosecond count, a PNG path that cannot be written -- one line and exit 2 each, before the
viewer starts; a SIGTERM ends it with exit 130 and nothing left behind, and after a SIGKILL the
kernel ends its headless viewer (~300 MB) and the next screenshot removes its temporary files."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import psutil
import pytest
from test_reliability_runner import REPO, one_line_error, stewart, wait_for

from pipelines.screenshot import TMP_PREFIX, _cut_copy


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("view") / "run"
    proc = stewart("run", "--duration", "0.3", "-q", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return out


def _damaged(run_dir: Path, dest: Path, how: str) -> Path:
    shutil.copytree(run_dir, dest)
    rrd = dest / "run.rrd"
    data = bytearray(rrd.read_bytes())
    if how == "empty":
        data = bytearray()
    elif how == "random bytes":
        data = bytearray(os.urandom(5000))
    elif how == "mcap bytes":
        data = bytearray((dest / "run.mcap").read_bytes())
    elif how == "three flipped bytes":
        for i in (len(data) // 4, len(data) // 2, 3 * len(data) // 4):
            data[i] ^= 0xFF
    rrd.write_bytes(bytes(data))
    return dest


@pytest.mark.parametrize("how", ["empty", "random bytes", "mcap bytes", "three flipped bytes"])
def test_a_damaged_rrd_is_one_line(run_dir, tmp_path, how):
    run = _damaged(run_dir, tmp_path / "run", how)
    proc = stewart("view", str(run), "--screenshot", str(tmp_path / "x.png"), timeout=60)
    one_line_error(proc, 2, rf"{run / 'run.rrd'}: not a readable rrd \(.*`stewart check` says more\)")
    assert not (tmp_path / "x.png").exists()


@pytest.mark.parametrize(("png", "message"), [
    ("{tmp}/missing/x.png", r"x.png: no such directory .*missing"),
    ("{tmp}", r": is a directory \(give the PNG's file name\)"),
    ("/proc/x.png", r"/proc/x.png: cannot write the PNG there"),
    ("/proc/self/x.png", r"x.png: cannot write the PNG there"),
])
def test_a_png_path_that_cannot_be_written_is_one_line_before_rendering(run_dir, tmp_path, png, message):
    proc = stewart("view", str(run_dir), "--screenshot", png.replace("{tmp}", str(tmp_path)), timeout=60)
    one_line_error(proc, 2, message)


def test_a_time_past_any_nanosecond_count_draws_the_end(run_dir, tmp_path):
    """--at 1e308 (OverflowError once) shows the run's end, as any time after the end does."""
    end = _cut_copy(run_dir / "run.rrd", tmp_path / "a.rrd", None)
    assert _cut_copy(run_dir / "run.rrd", tmp_path / "b.rrd", 1e308) == end == 299_000_000
    assert _cut_copy(run_dir / "run.rrd", tmp_path / "c.rrd", 1e9) == end


def _viewer_of(proc: subprocess.Popen) -> list[psutil.Process]:
    try:
        family = psutil.Process(proc.pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []
    out = []
    for p in family:
        try:
            if "--headless" in p.cmdline():
                out.append(p)
        except psutil.NoSuchProcess:
            pass
    return out


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_a_signal_leaves_no_viewer_running(run_dir, tmp_path, sig):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {**os.environ, "TMPDIR": str(tmp)}
    proc = subprocess.Popen([sys.executable, "-m", "pipelines.cli", "view", str(run_dir), "--screenshot",
                             str(tmp_path / "x.png"), "--size", "640x480"], cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: _viewer_of(proc), 300, "the headless viewer to start", proc)
        viewers = _viewer_of(proc)
        proc.send_signal(sig)                       # stewart only, not its process group
        _, stderr = proc.communicate(timeout=300)
        _, alive = psutil.wait_procs(viewers, timeout=120)
        assert not alive, [p.cmdline() for p in alive]
    finally:
        if proc.poll() is None:
            proc.kill()
    if sig == signal.SIGTERM:
        one_line_error(subprocess.CompletedProcess([], proc.returncode, "", stderr), 130, r"interrupted")
        assert list(tmp.iterdir()) == []
    else:                                           # a SIGKILL cannot clean up: the next screenshot does
        assert [p.name.startswith(f"{TMP_PREFIX}{proc.pid}_") for p in tmp.iterdir()] == [True], list(tmp.iterdir())
        bad = _damaged(run_dir, tmp_path / "bad", "empty")
        one_line_error(stewart("view", str(bad), "--screenshot", str(tmp_path / "y.png"), env=env), 2, "rrd")
        assert list(tmp.iterdir()) == []
    assert not (tmp_path / "x.png").exists()
