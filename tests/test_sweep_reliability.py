"""`stewart-sweep` under the bad inputs and faults of the second campaign (issue 19): a scheduler that
accepts connections and never answers (or another service), a plan too large for any machine (a
factor of 10^8 levels, 10^9 steps in a case, cases x steps beyond the study limit), values that
overflow, a damaged case file on resume, two studies into one directory, a double Ctrl-C.  Each
is one line naming the field, file or address, the documented exit code, and a bounded time (the
subprocess timeouts are bounds for a hang, far above the seconds each case takes)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest
from test_reliability_runner import small_fs  # noqa: F401 -- the 2 MiB tmpfs fixture

REPO = Path(__file__).resolve().parents[1]

STUDY = """
[study]
{study}
[trajectory]
type = "p2p"
[factors]
{factors}
"""


def sweep(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sweeps", *args], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout)


def study_file(tmp_path: Path, study: str = "", factors: str = '"platform.mass" = [30.0, 60.0]') -> Path:
    path = tmp_path / "study.toml"
    keys = {line.partition("=")[0].strip() for line in study.splitlines()}
    study = "\n".join([*(['name = "rel"'] if "name" not in keys else []),
                       *(["step_size = 0.01"] if "step_size" not in keys else []), study])
    path.write_text(textwrap.dedent(STUDY).format(study=study, factors=factors))
    return path


@pytest.fixture(scope="module")
def fmu_file() -> Path:
    from pipelines.runner import ensure_fmu

    return ensure_fmu(None, lambda m: None)


def one_line(proc: subprocess.CompletedProcess, code: int) -> str:
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == code, proc.stderr
    assert "Traceback" not in proc.stderr and len(lines) == 1, proc.stderr
    return lines[0]


# --------------------------------------------------------------------------------------------
# the plan: types, limits, overflow -- all before anything is drawn or run


@pytest.mark.parametrize(("study", "factors", "message"), [
    ('name = 5', None, r"study.name = 5: expected a text"),
    ('name = true', None, r"study.name = True: expected a text"),
    ('duration = 1e308', None, r"study.duration = 1e\+308 s at study.step_size = 0.01 s would be inf steps"),
    ('step_size = 5e-324', None, r"would be inf steps; a case has at most 100,000,000"),
    ('step_size = 0.001\nduration = 1e6', None, r"would be 1e\+09 steps; a case has at most 100,000,000"),
    ('', '"trajectory.move" = [1.0, 1e308]', r"trajectory.move = 1e\+308.* would be inf steps"),
    ('', '"trajectory.hold" = [1e308]', r"would be inf steps"),
    ('', '"platform.mass" = { from = 30.0, to = 90.0, num = 100000000 }',
     r"platform.mass.num = 100000000: more levels than a study may have \(100000\)"),
    ('', '"platform.mass" = { uniform = [30.0, 90.0], count = 100000000 }',
     r"platform.mass.count = 100000000: more levels than a study may have \(100000\)"),
    ('', '"platform.mass" = { from = 30.0, to = 90.0, step = 1e-300 }', r"levels from 30.0 to 90.0 .*too many"),
    ('design = "sampled"\nsamples = 100000\nduration = 2000.0', '"platform.mass" = { uniform = [30.0, 90.0] }',
     r"100000 cases of up to 200000 steps = 2e\+10 steps; a study plans at most 10,000,000,000"),
])
def test_a_plan_too_large_or_overflowing_is_one_line_and_exit_2(tmp_path, study, factors, message):
    import re

    path = study_file(tmp_path, study, factors or '"platform.mass" = [30.0, 60.0]')
    t0 = time.monotonic()
    line = one_line(sweep(str(path), "--dry-run", "--out", str(tmp_path / "o"), timeout=60), 2)
    assert re.search(message, line), line
    assert line.startswith(f"stewart-sweep: error: {path}"), line
    assert time.monotonic() - t0 < 60                    # (the subprocess timeout is the real bound)
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------------------------
# a scheduler address that does not answer as a Dask scheduler


class _Listener:
    """A local TCP port that accepts connections and then, as ``reply``, says nothing or sends text."""

    def __init__(self, reply: bytes | None):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(16)
        self.port = self.sock.getsockname()[1]
        self.reply = reply
        self.conns: list[socket.socket] = []
        self.stop = threading.Event()
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        self.sock.settimeout(0.2)
        while not self.stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            self.conns.append(conn)
            if self.reply is not None:
                try:
                    conn.recv(65536)
                    conn.sendall(self.reply)
                except OSError:
                    pass

    def close(self) -> None:
        self.stop.set()
        for c in [*self.conns, self.sock]:
            c.close()


@pytest.mark.parametrize("reply", [None, b"HTTP/1.0 400 Bad Request\r\nContent-Length: 11\r\n\r\nbad request"],
                         ids=["silent", "another-service"])
@pytest.mark.parametrize("workspace", [False, True], ids=["study", "workspace"])
def test_a_scheduler_that_does_not_answer_is_one_line_within_its_timeout(tmp_path, fmu_file, reply, workspace):
    from sweeps.cluster import SCHEDULER_TIMEOUT_S

    listener = _Listener(reply)
    try:
        if workspace:
            path = tmp_path / "ws.toml"
            path.write_text((REPO / "examples" / "workspace_reference.toml").read_text())
            args = ["--workspace", str(path)]
        else:
            args = [str(study_file(tmp_path)), "--fmu", str(fmu_file)]
        address = f"tcp://127.0.0.1:{listener.port}"
        t0 = time.monotonic()
        proc = sweep(*args, "-q", "--scheduler", address, "--out", str(tmp_path / "o"),
                     timeout=SCHEDULER_TIMEOUT_S + 60)
        line = one_line(proc, 2)
        assert time.monotonic() - t0 < SCHEDULER_TIMEOUT_S + 50
        assert f"--scheduler {address}: no Dask scheduler answered within {SCHEDULER_TIMEOUT_S:g} s" in line, line
        assert "memory" not in line
    finally:
        listener.close()


def test_the_scheduler_timeout_is_named_in_help():
    from sweeps.cluster import SCHEDULER_TIMEOUT_S

    proc = sweep("--help")
    assert proc.returncode == 0 and f"{SCHEDULER_TIMEOUT_S:g} s" in " ".join(proc.stdout.split())


# --------------------------------------------------------------------------------------------
# resuming, locking, interrupting


@pytest.mark.parametrize("damage", [b"{}", b"[]", b"null", b'{"case": 3}', b"\xff\xfe not UTF-8", b'{"case_id": 5}'])
def test_resuming_with_a_damaged_case_file_runs_that_case_again(tmp_path, fmu_file, damage):
    path = study_file(tmp_path)
    out = tmp_path / "o"
    first = sweep(str(path), "--out", str(out), "-q", "--fmu", str(fmu_file))
    assert first.returncode == 0, first.stderr
    victim = sorted((out / "cases").glob("*.json"))[0]
    good = json.loads(victim.read_text())
    victim.write_bytes(damage)
    proc = sweep(str(path), "--out", str(out), "-q", "--fmu", str(fmu_file))
    line = one_line(proc, 0)
    assert line.startswith(f"stewart-sweep: warning: {victim}: not a finished case") and "runs again" in line, line
    again = json.loads(victim.read_text())
    assert again["case_id"] == good["case_id"] and again["peak_force_max_N"] == good["peak_force_max_N"]


def test_a_second_study_on_the_same_directory_fails_at_once(tmp_path, fmu_file):
    from pipelines.outdir import DirLock

    path = study_file(tmp_path)
    out = tmp_path / "o"
    lock = DirLock(out, "study")                 # held as a running study holds it
    try:
        line = one_line(sweep(str(path), "--out", str(out), "-q", "--fmu", str(fmu_file)), 2)
    finally:
        lock.release()
    assert f"another study is writing to {out} (lock {tmp_path / '.o.lock'} held by pid {os.getpid()})" in line, line
    assert not (out / "study.json").exists()
    proc = sweep(str(path), "--out", str(out), "-q", "--fmu", str(fmu_file))    # the lock released: it runs
    assert proc.returncode == 0, proc.stderr
    assert not (tmp_path / ".o.lock").exists()


def test_a_double_ctrl_c_on_the_local_cluster_is_one_line_and_exit_130(tmp_path, fmu_file):
    """Two SIGINTs to the process group (a double Ctrl-C in a terminal) once the first case is
    written: one line, exit 130, no traceback of the client or the workers, the finished cases kept."""
    path = study_file(tmp_path, "step_size = 0.001\nduration = 3.0",
                      '"platform.mass" = { from = 30.0, to = 90.0, num = 200 }')
    out = tmp_path / "o"
    proc = subprocess.Popen([sys.executable, "-m", "sweeps", str(path), "--workers", "1", "--out", str(out),
                             "--engine", "fmu", "--fmu", str(fmu_file), "--cases-per-task", "1", "-q"], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 180
    while not ((out / "cases").is_dir() and any((out / "cases").glob("*.json"))):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no case finished"
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)
    time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and len(lines) == 1 and lines[0].startswith("stewart-sweep: interrupted"), stderr
    assert 1 <= len(list((out / "cases").glob("*.json"))) < 200


@pytest.mark.parametrize("used_kib", [2048, 2040, 2000, 1900])
def test_a_full_disk_is_one_line_and_exit_2(small_fs, fmu_file, used_kib):  # noqa: F811
    """The lock, study.json, a case file, the Parquet table or a plot meets the full disk."""
    (small_fs / "fill").write_bytes(bytes(used_kib * 1024))
    path = study_file(small_fs.parent)
    line = one_line(sweep(str(path), "-q", "--fmu", str(fmu_file), "--out", str(small_fs / "o")), 2)
    assert "No space left on device" in line and str(small_fs) in line, line
