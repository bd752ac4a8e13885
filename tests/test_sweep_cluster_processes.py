"""The cluster recipe of docs/sweeps.md, tested: a `dask scheduler` and `dask worker`s started as separate
processes, the study run through `--scheduler`; losing every worker mid-study retries the cases on the
worker that comes back instead of failing them; Ctrl-C is one line and exit 130.  Every wait is for an
event (a file, a worker joining, a row arriving), never for a time."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from sweeps import results
from sweeps.case import FmuBlob
from sweeps.cluster import run_cases
from sweeps.design import load_study

REPO = Path(__file__).resolve().parents[1]

STUDY = """
[study]
name = "procs"
step_size = 0.001
duration = 3.0
[trajectory]
type = "sine"
duration = 3.0
[factors]
"platform.mass" = { from = 30.0, to = 90.0, num = NUM }
"""


def wait_for(predicate, what: str, proc: subprocess.Popen | None = None):
    """Poll ``predicate`` until it is true (a process that exits first fails the test with its output)."""
    while not predicate():
        if proc is not None and proc.poll() is not None:
            output = proc.stderr.read() if proc.stderr else ""
            pytest.fail(f"{what}: the process exited with {proc.returncode}: {output}")
        time.sleep(0.05)


@pytest.fixture
def scheduler(tmp_path):
    file = tmp_path / "scheduler.json"
    # the installed dask's command line (python -m dask), not a `dask` found on PATH
    dask = [sys.executable, "-m", "dask"]
    proc = subprocess.Popen([*dask, "scheduler", "--scheduler-file", str(file), "--port", "0", "--no-dashboard",
                             "--dashboard-address", "127.0.0.1:0"],     # its HTTP server: not 8787, maybe taken
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wait_for(lambda: file.exists() and file.stat().st_size > 0, "dask scheduler", proc)
    address = json.loads(file.read_text())["address"]
    workers: list[subprocess.Popen] = []

    def start_worker(name: str) -> subprocess.Popen:
        w = subprocess.Popen([*dask, "worker", address, "--nthreads", "1", "--no-nanny", "--name", name,
                              "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        workers.append(w)
        return w

    yield address, start_worker
    for w in workers:
        if w.poll() is None:
            w.kill()
            w.wait()
    proc.terminate()
    proc.wait(timeout=30)


@pytest.fixture(scope="module")
def blob() -> FmuBlob:
    from pipelines.runner import ensure_fmu

    return FmuBlob.read(ensure_fmu(None, lambda m: None))


def workers_seen(client) -> set[str]:
    return {w["name"] for w in client.scheduler_info(n_workers=-1)["workers"].values()}


@pytest.mark.parametrize("engine", ["fmu", "kernel"])
def test_losing_every_worker_retries_on_the_worker_that_comes_back(tmp_path, scheduler, blob, engine):
    from distributed import Client

    address, start_worker = scheduler
    path = tmp_path / "study.toml"
    path.write_text(textwrap.dedent(STUDY).replace("NUM", "40"))
    study = load_study(path)
    first = start_worker("first")
    with Client(address, timeout="30s") as client:
        client.wait_for_workers(1)
        killed = []

        def lose_the_only_worker(row):
            if not killed:                       # the first row: the worker has cases left, kill it
                first.send_signal(signal.SIGKILL)
                first.wait()
                killed.append(row["case_id"])
                start_worker("second")

        run = run_cases(client, study, blob if engine == "fmu" else None, tmp_path / "out", engine=engine,
                        cases_per_task=1, on_row=lose_the_only_worker)
        assert workers_seen(client) == {"second"}
    assert run.evaluated == len(study.cases) and run.failed == 0, [r["error"] for r in run.rows if not r["ok"]]
    pids = {r["worker"].split(":")[1] for r in run.rows}
    assert str(first.pid) in pids and len(pids) == 2                # the rest ran on the worker that came back


def test_the_command_on_a_scheduler_and_workers_of_their_own(tmp_path, scheduler, blob):
    """`stewart-sweep --scheduler tcp://...` with two `dask worker` processes: every case ran on them."""
    address, start_worker = scheduler
    for name in ("a", "b"):
        start_worker(name)
    path = tmp_path / "study.toml"
    path.write_text(textwrap.dedent(STUDY).replace("NUM", "6").replace("duration = 3.0", "duration = 0.2"))
    fmu = tmp_path / "x.fmu"
    fmu.write_bytes(blob.data)
    from distributed import Client

    with Client(address, timeout="30s") as client:
        client.wait_for_workers(2)
    proc = subprocess.run([sys.executable, "-m", "sweeps", str(path), "--scheduler", address, "--out",
                           str(tmp_path / "out"), "--fmu", str(fmu), "--cases-per-task", "1"],
                          cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    table = results.read_parquet(tmp_path / "out" / "results.parquet")
    assert len(table) == 6 and all(r["ok"] for r in table)
    assert len({r["worker"] for r in table}) == 2                   # both worker processes took cases
    assert f"{os.getpid()}" not in {r["worker"].split(":")[1] for r in table}


def test_ctrl_c_is_one_line_and_exit_130(tmp_path, blob):
    """SIGINT to the command's process group (what Ctrl-C in a terminal does) after the first case is
    written: one line, no traceback of the workers, exit 130; the finished cases are kept."""
    path = tmp_path / "study.toml"
    path.write_text(textwrap.dedent(STUDY).replace("NUM", "200"))
    fmu = tmp_path / "x.fmu"
    fmu.write_bytes(blob.data)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "sweeps", str(path), "--workers", "1", "--out", str(out),
                             "--fmu", str(fmu), "--engine", "fmu", "--cases-per-task", "1", "-q"], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    wait_for(lambda: (out / "cases").is_dir() and any((out / "cases").glob("*.json")), "first case", proc)
    os.killpg(proc.pid, signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, (stdout, stderr)
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("stewart-sweep: interrupted:"), stderr
    assert stdout == ""
    assert 1 <= len(list((out / "cases").glob("*.json"))) < 200
