"""The log-writer processes (one per sink) are kept for the next run of the same process
(pipelines/sink_host.py): runs share them, a dead one is replaced, a failed one is never reused,
and the process still exits at once when it is done."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import psutil
import pytest

from pipelines.checks import check_mcap

REPO = Path(__file__).resolve().parents[1]

#: Runs three 0.3 s runs in one process; between runs 2 and 3 it does what argv[3] says to the idle
#: MCAP writer ("keep" or "kill"); prints the MCAP and rrd writer pids seen after each run.
THREE_RUNS = """
import os, signal, sys
from pathlib import Path
from pipelines import sink_host
from pipelines.runner import RunConfig, run

out, fmu, between = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
pids = []
for i in range(3):
    if i == 2 and between == "kill":
        os.kill(sink_host.idle_writer_pids()["mcap"], signal.SIGKILL)
        sink_host._idle_writers[("mcap",)].proc.join()
    run(RunConfig(trajectory="sine", traj_options={"duration": "0.3"}, out_dir=out / f"r{i}", quiet=True,
                  progress=False, fmu_path=fmu))
    w = sink_host.idle_writer_pids()
    pids.append((w["mcap"], w["rrd"]))
print(*(f"{m},{r}" for m, r in pids))
"""


@pytest.fixture(scope="module")
def fmu_file() -> Path:
    from pipelines.runner import ensure_fmu

    return ensure_fmu(None, lambda m: None)


def three_runs(tmp_path: Path, fmu_file: Path, between: str) -> list[tuple[int, int]]:
    proc = subprocess.run([sys.executable, "-c", THREE_RUNS, str(tmp_path), str(fmu_file), between], cwd=REPO,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    for i in range(3):
        assert check_mcap(tmp_path / f"r{i}" / "run.mcap") == [], i
    return [tuple(int(p) for p in run.split(",")) for run in proc.stdout.split()]


def gone(pid: int) -> bool:
    try:
        return psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True


def test_runs_of_one_process_share_one_writer_and_the_process_exits_at_once(tmp_path, fmu_file):
    pids = three_runs(tmp_path, fmu_file, "keep")
    assert len(set(pids)) == 1 and pids[0][0] != pids[0][1], pids     # two writers, the same in every run
    # the process exited (subprocess.run returned well inside its timeout) and took its writers along
    psutil.wait_procs([p for p in psutil.process_iter() if p.pid in pids[0]], timeout=120)
    assert gone(pids[0][0]) and gone(pids[0][1])


def test_a_dead_idle_writer_is_replaced_by_a_fresh_one(tmp_path, fmu_file):
    pids = three_runs(tmp_path, fmu_file, "kill")
    mcap, rrd = zip(*pids, strict=True)
    assert mcap[0] == mcap[1] != mcap[2], pids       # a fresh MCAP writer after the kill
    assert rrd[0] == rrd[1] == rrd[2], pids          # the rrd writer was not touched


def test_a_writer_whose_sink_failed_is_not_reused(tmp_path, fmu_file):
    """A sink error in run 1 (a write that fails as on a full disk) ends that writer; run 2 gets a
    fresh one and writes complete files."""
    code = """
import sys
from pathlib import Path
from pipelines import sink_host, mcap_sink
from pipelines.runner import RunConfig, run

out, fmu = Path(sys.argv[1]), Path(sys.argv[2])
orig = mcap_sink.McapSink.write
def failing(self, batch, *a):
    raise OSError(28, "No space left on device")
mcap_sink.McapSink.write = failing      # inherited by the writer forked below
try:
    run(RunConfig(trajectory="sine", traj_options={"duration": "0.3"}, out_dir=out / "r0", quiet=True,
                  progress=False, fmu_path=fmu))
    print("run 1 did not fail")
except Exception as exc:
    print("run 1 failed:", type(exc).__name__, exc, file=sys.stderr)
print("idle after failure:", "mcap" in sink_host.idle_writer_pids())
mcap_sink.McapSink.write = orig         # the next writer must be a fresh fork to see this
run(RunConfig(trajectory="sine", traj_options={"duration": "0.3"}, out_dir=out / "r1", quiet=True,
              progress=False, fmu_path=fmu))
print("run 2 ok")
"""
    proc = subprocess.run([sys.executable, "-c", code, str(tmp_path), str(fmu_file)], cwd=REPO, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "No space left on device" in proc.stderr
    assert "idle after failure: False" in proc.stdout, proc.stdout
    assert "run 2 ok" in proc.stdout
    assert check_mcap(tmp_path / "r1" / "run.mcap") == []


def test_an_idle_writer_ignores_ctrl_c_and_ends_with_its_parent(tmp_path, fmu_file):
    """SIGINT to the whole group between runs leaves the writer alone (only the parent decides);
    SIGKILL of the parent ends the idle writer (it reads EOF)."""
    code = """
import sys, time
from pathlib import Path
from pipelines import sink_host
from pipelines.runner import RunConfig, run
run(RunConfig(trajectory="sine", traj_options={"duration": "0.2"}, out_dir=Path(sys.argv[1]) / "r0", quiet=True,
              progress=False, fmu_path=Path(sys.argv[2])))
print(sink_host.idle_writer_pids()["mcap"], flush=True)
time.sleep(3600)                 # killed by the test
"""
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path), str(fmu_file)], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        writer = int(proc.stdout.readline())
        os.kill(writer, signal.SIGINT)
        assert psutil.Process(writer).status() != psutil.STATUS_ZOMBIE
        proc.kill()
        proc.wait(timeout=120)
        _, alive = psutil.wait_procs([psutil.Process(writer)], timeout=120)
        assert not alive
    finally:
        proc.kill()


def test_each_writer_ends_when_its_own_pipe_closes_whatever_the_order(tmp_path, fmu_file):
    """A writer forked later inherits the parent's end of the earlier writers' pipes; unless it
    closes them, the earlier writer sees no EOF while the later one lives and has to be killed.
    Retiring the first-forked writer first must end it by itself (exit code 0, not SIGKILL)."""
    code = """
import sys
from pathlib import Path
from pipelines import sink_host
from pipelines.runner import RunConfig, run
run(RunConfig(trajectory="sine", traj_options={"duration": "0.2"}, out_dir=Path(sys.argv[1]) / "r0", quiet=True,
              progress=False, fmu_path=Path(sys.argv[2])))
writers = [sink_host._idle_writers.pop(("mcap",)), sink_host._idle_writers.pop(("rrd",))]   # in fork order
for w in writers:
    w.retire(timeout=120.0)
    print(w.kinds[0], w.proc.exitcode)
"""
    proc = subprocess.run([sys.executable, "-c", code, str(tmp_path), str(fmu_file)], cwd=REPO, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["mcap", "0", "rrd", "0"], proc.stdout
