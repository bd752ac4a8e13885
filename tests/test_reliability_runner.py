"""Reliability of the `stewart` runner under bad inputs and faults (issue 10, runner side).

Every CLI case runs in a subprocess, so a crash or a hang is a failed test, not a lost test run.
Cases: the --out rules (refuse, replace only after success, one writer at a time), a full
filesystem (a 2 MiB tmpfs), unwritable and vanished output, double Ctrl-C, a killed runner or log
writer, an FMU library that crashes, one-line errors instead of tracebacks (and a traceback for a
genuine bug), `stewart check` / `summary` on damaged files, huge finite inputs.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import psutil
import pytest
from system_tools import require

from pipelines.checks import check_mcap, read_mcap_topic
from pipelines.schemas import leg_values

REPO = Path(__file__).resolve().parents[1]
ANSI = re.compile(r"\x1b\[")
QUICK = ("--duration", "0.05", "-q")


def stewart(*args: str, timeout: float = 120, env: dict | None = None, cwd: Path | None = None,
            prelude: str = "") -> subprocess.CompletedProcess:
    """The CLI in a subprocess; ``prelude`` is Python run before it (to inject a fault)."""
    code = f"import sys\n{prelude}\nfrom pipelines.cli import main\nsys.exit(main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", code, *args], cwd=cwd or REPO, capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, **(env or {})})


def popen(*args: str, env: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "pipelines.cli", *args], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, **(env or {})})


def one_line_error(proc: subprocess.CompletedProcess, code: int, pattern: str) -> None:
    """Exit ``code``, stderr exactly one line matching ``pattern``, no traceback, no ANSI."""
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == code, (proc.returncode, proc.stderr)
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr and not ANSI.search(proc.stderr), proc.stderr
    assert re.search(pattern, lines[0]), lines[0]


def wait_for(pred, timeout: float, what: str, proc: subprocess.Popen | None = None) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"process ended while waiting for {what}: {proc.communicate()}")
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def grown(path: Path, size: int):
    return lambda: path.exists() and path.stat().st_size >= size


def stream_steps(path: Path) -> int:
    """/status messages (one per step) a stream reader recovers from a possibly unfinalised MCAP."""
    from mcap.exceptions import EndOfFile
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    status_ids, n = set(), 0
    with open(path, "rb") as fh:
        try:
            for record in StreamReader(fh, validate_crcs=True).records:
                if isinstance(record, Channel) and record.topic == "/status":
                    status_ids.add(record.id)
                elif isinstance(record, Message) and record.channel_id in status_ids:
                    n += 1
        except (EndOfFile, struct.error):   # the file ends inside a record (cut by the full disk)
            pass
    return n


@pytest.fixture(scope="module")
def fmu_file() -> Path:
    from pipelines.runner import ensure_fmu

    return ensure_fmu(None, lambda m: None)


@pytest.fixture(scope="module")
def good_run(tmp_path_factory, fmu_file) -> Path:
    out = tmp_path_factory.mktemp("good") / "run"
    proc = stewart("run", "--fmu", str(fmu_file), "--duration", "0.3", "-q", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return out


def snapshot(path: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(path.iterdir())}


# --------------------------------------------------------------------------------------------
# --out: refuse, replace only after success, one writer at a time


def test_an_existing_run_is_refused_and_kept(tmp_path, good_run, fmu_file):
    out = tmp_path / "run"
    shutil.copytree(good_run, out)
    before = snapshot(out)
    proc = stewart("run", "--fmu", str(fmu_file), *QUICK, "--sinks", "none", "--out", str(out))
    one_line_error(proc, 2, rf"{re.escape(str(out))} already holds a run.*--replace")
    assert snapshot(out) == before
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    proc = stewart("run", "--fmu", str(fmu_file), *QUICK, "--replace", "--out", str(tmp_path / "other"))
    one_line_error(proc, 2, r"not a run directory.*notes.txt")
    assert (tmp_path / "other" / "notes.txt").read_text() == "mine"


def test_replace_happens_only_after_the_new_run_succeeded(tmp_path, good_run, fmu_file):
    out = tmp_path / "run"
    shutil.copytree(good_run, out)
    before = snapshot(out)
    broken = tmp_path / "broken.fmu"
    broken.write_bytes(fmu_file.read_bytes()[:5000])          # a truncated FMU file
    proc = stewart("run", "--fmu", str(broken), *QUICK, "--replace", "--out", str(out))
    one_line_error(proc, 1, r"FMU error")
    assert snapshot(out) == before                             # the earlier run is untouched
    proc = stewart("run", "--fmu", str(fmu_file), "--duration", "0.07", "-q", "--replace", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((out / "summary.json").read_text())
    assert doc["run"]["steps_done"] == 70 and doc["run"]["files"]["mcap"] == "run.mcap"
    assert check_mcap(out / "run.mcap") == [] and len(read_mcap_topic(out / "run.mcap", "/status")) == 70
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken.fmu", "run"]   # no staging or lock left


def test_a_second_run_on_the_same_directory_fails_at_once(tmp_path, fmu_file):
    out = tmp_path / "run"
    first = popen("run", "--fmu", str(fmu_file), "-t", "sine", "--duration", "600", "-q", "--sinks", "mcap",
                  "--out", str(out))
    frozen: list[psutil.Process] = []
    try:
        wait_for(grown(out / "run.mcap", 300_000), 300, "the first run to write", first)
        # the first run is frozen while the second is tried: it holds its lock however slow the
        # machine is (a run left free could end first), and the second cannot wait for the lock to
        # go: it must fail on its own, "at once", or time out
        parent = psutil.Process(first.pid)
        frozen = [parent, *parent.children(recursive=True)]
        for p in frozen:
            p.suspend()
        proc = stewart("run", "--fmu", str(fmu_file), *QUICK, "--replace", "--out", str(out), timeout=300)
        one_line_error(proc, 2, rf"another stewart run is writing to {re.escape(str(out))} \(lock .* held by pid \d+")
    finally:
        first.send_signal(signal.SIGINT)          # pending until it runs again: it cannot end first
        for p in frozen:
            p.resume()
        first.communicate(timeout=300)
    assert first.returncode == 130
    doc = json.loads((out / "summary.json").read_text())
    assert check_mcap(out / "run.mcap") == []
    assert len(read_mcap_topic(out / "run.mcap", "/status")) == doc["run"]["steps_done"] > 0


# --------------------------------------------------------------------------------------------
# full, unwritable and vanished output


@pytest.fixture
def small_fs(tmp_path):
    """A 2 MiB tmpfs (needs root and mount(8); the test is skipped, with the reason, otherwise)."""
    mnt = tmp_path / "fs"
    mnt.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mnt)], capture_output=True,
                          text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a 2 MiB tmpfs here: {proc.stderr.strip() or proc.returncode}")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


@pytest.mark.parametrize("sinks", ["mcap", "rrd", "mcap,rrd"])
def test_a_full_disk_stops_the_run_within_seconds_with_one_line(small_fs, fmu_file, sinks):
    out = small_fs / "run"
    # a run that went on writing would not end with this line (and a hang times out): no wall clock
    proc = stewart("run", "--fmu", str(fmu_file), "-t", "sine", "--duration", "30", "-q", "--sinks", sinks,
                   "--out", str(out), timeout=300)
    one_line_error(proc, 2, r"No space left on device|disk full")
    if "mcap" in sinks:
        assert stream_steps(out / "run.mcap") >= 1000     # every flushed batch (1 s = 1000 steps) readable
    assert not [p for p in psutil.process_iter(["cmdline"]) if str(out) in " ".join(p.info["cmdline"] or [])]


@pytest.mark.parametrize("used_kib", [1580, 1600, 1620, 1650, 1750, 1900, 2000, 2048])
def test_a_nearly_full_disk_is_one_line_within_seconds(small_fs, fmu_file, used_kib):
    """A short run into a file system with a little room left: the FMU's attachments, rerun's
    blueprint or the output directory's lock hit the full disk.  rerun then blocked for ever in
    save() or disconnect() after its file writer died (the run ended only when the 60 s close
    timeout killed the writer), and a full disk raised in the lock (a traceback)."""
    (small_fs / "fill").write_bytes(bytes(used_kib * 1024))
    out = small_fs / "run"
    proc = stewart("run", "--fmu", str(fmu_file), "--duration", "0.3", "-q", "--out", str(out), timeout=45)
    one_line_error(proc, 2, r"No space left on device|disk full")
    assert not [p for p in psutil.process_iter(["cmdline"]) if str(out) in " ".join(p.info["cmdline"] or [])]
    assert not (small_fs / ".run.lock").exists()


@pytest.mark.parametrize("line", [
    "\x1b[2m2026-12-20T17:56:46Z\x1b[0m \x1b[31mERROR\x1b[0m \x1b[2mre_log_encoding::rrd::file_sink\x1b[0m\x1b[2m:"
    "\x1b[0m Failed to write log stream to fs/run/run.rrd: Failed to write: No space left on device (os error 28)",
    "2026-12-20T18:03:56Z  WARN re_log_encoding::rrd::encoder: encoder couldn't be finished: Failed to write: "
    "No space left on device (os error 28)",
])
def test_reruns_lines_about_a_failed_write_are_recognised(line):
    """The log writer's parent reads these lines (rerun's only sign that its file writer died)."""
    from pipelines.sink_host import _ANSI, _FILE_WRITER_FAILED

    found = _FILE_WRITER_FAILED.search(_ANSI.sub(b"", line.encode()).decode())
    assert found and found.group(1) == "No space left on device (os error 28)"


def test_an_unwritable_output_directory_is_one_line(tmp_path, fmu_file):
    ro = tmp_path / "ro"
    ro.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(ro)], capture_output=True)
    if proc.returncode != 0:
        pytest.skip("cannot mount a read-only tmpfs here")
    try:
        proc = stewart("run", "--fmu", str(fmu_file), *QUICK, "--out", str(ro / "run"))
        one_line_error(proc, 2, r"(cannot create|not writable).*Read-only file system")
    finally:
        subprocess.run(["umount", "-l", str(ro)], capture_output=True)


def test_a_vanished_output_directory_stops_the_run(tmp_path, fmu_file):
    out = tmp_path / "run"
    proc = popen("run", "--fmu", str(fmu_file), "-t", "sine", "--duration", "120", "-q", "--sinks", "mcap",
                 "--out", str(out))
    wait_for(grown(out / "run.mcap", 300_000), 300, "the run to write", proc)
    shutil.rmtree(out)
    _, stderr = proc.communicate(timeout=300)    # 120 s of sim time left: only the check ends it
    one_line_error(subprocess.CompletedProcess([], proc.returncode, "", stderr), 2, r"vanished")


# --------------------------------------------------------------------------------------------
# signals and killed processes


def descendants(pid: int) -> list[psutil.Process]:
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


@pytest.mark.parametrize("in_process", [False, True], ids=["log-writer-process", "in-process"])
def test_double_ctrl_c_keeps_every_file_complete(tmp_path, fmu_file, in_process):
    out = tmp_path / "run"
    args = ["run", "--fmu", str(fmu_file), "-t", "sine", "--duration", "120", "-q", "--out", str(out)]
    proc = popen(*args, *(["--in-process-sinks"] if in_process else []))
    wait_for(grown(out / "run.mcap", 1_000_000), 300, "a few flushed batches", proc)
    # the terminal sends Ctrl-C to the whole process group: the runner and its workers
    for _ in range(2):
        for p in [psutil.Process(proc.pid), *descendants(proc.pid)]:
            try:
                p.send_signal(signal.SIGINT)
            except psutil.NoSuchProcess:
                pass
        time.sleep(0.05)
    _, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    doc = json.loads((out / "summary.json").read_text())
    done = doc["run"]["steps_done"]
    assert doc["run"]["interrupted"] and done > 0
    assert doc["run"]["steps_logged"] == {"mcap": done, "rrd": done}
    check = stewart("check", str(out))
    assert check.returncode == 0, check.stdout + check.stderr
    assert f"run.rrd: {done} steps" in check.stdout and f"run.mcap: {done} steps" in check.stdout


#: Python run before `stewart` (see :func:`stewart`) that sends the process a SIGINT at one moment
#: of its start, where the campaign found a KeyboardInterrupt traceback or a lost signal.
_SELF_SIGINT = "import os, signal\n_sigint = lambda *a, **k: os.kill(os.getpid(), signal.SIGINT)\n"
EARLY_MOMENTS = {
    # while pipelines.cli imports numpy (the import of stewart_core)
    "imports": _SELF_SIGINT + (
        "import builtins\n_import = builtins.__import__\n"
        "def _hook(name, *a, **k):\n"
        "    if name == 'stewart_core' and not getattr(builtins, '_sent', False):\n"
        "        builtins._sent = True; _sigint()\n"
        "    return _import(name, *a, **k)\n"
        "builtins.__import__ = _hook\n"),
    # while the options are checked (nothing opened yet)
    "planning": _SELF_SIGINT + (
        "import pipelines.runner as R\n_plan = R.plan_run\n"
        "R.plan_run = lambda cfg: (_sigint(), _plan(cfg))[1]\n"),
    # while the FMU loads, the log writers already started (before the first batch)
    "fmu loading": _SELF_SIGINT + (
        "import pipelines.runner as R\n_session = R.FmuSession\n"
        "R.FmuSession = lambda *a, **k: (_sigint(), _session(*a, **k))[1]\n"),
}


@pytest.mark.parametrize("isolated", [True, False], ids=["worker", "one-process"])
@pytest.mark.parametrize("moment", list(EARLY_MOMENTS))
def test_a_sigint_before_the_first_step_ends_the_run_with_exit_130(tmp_path, fmu_file, moment, isolated):
    out = tmp_path / "run"
    proc = stewart("run", "--fmu", str(fmu_file), "-q", "--duration", "2", "--out", str(out),
                   prelude=EARLY_MOMENTS[moment], env={} if isolated else {"STEWART_NO_ISOLATION": "1"})
    one_line_error(proc, 130, r"interrupted")
    if moment == "fmu loading":                 # the logs were open: finalised, with no step
        doc = json.loads((out / "summary.json").read_text())
        assert doc["run"]["interrupted"] and doc["run"]["steps_done"] == 0
        assert check_mcap(out / "run.mcap") == []
    else:                                       # stopped before anything was made
        assert not out.exists()


def test_a_killed_runner_leaves_no_process_behind(tmp_path, fmu_file):
    out = tmp_path / "run"
    proc = popen("run", "--fmu", str(fmu_file), "-t", "sine", "--duration", "120", "-q", "--out", str(out))
    wait_for(grown(out / "run.mcap", 500_000), 300, "the run to write", proc)
    family = descendants(proc.pid)
    assert len(family) >= 2                         # the process stepping the FMU and the log writer
    proc.kill()
    proc.communicate(timeout=300)
    gone, alive = psutil.wait_procs(family, timeout=120)
    assert not alive, [p.cmdline() for p in alive]
    assert check_mcap(out / "run.mcap") == []       # finalised on the way out
    doc = json.loads((out / "summary.json").read_text())
    assert len(read_mcap_topic(out / "run.mcap", "/status")) == doc["run"]["steps_logged"]["mcap"]


def test_a_killed_log_writer_ends_the_run_and_the_summary_claims_only_what_was_written(tmp_path, fmu_file):
    out = tmp_path / "run"
    proc = popen("run", "--fmu", str(fmu_file), "-t", "sine", "--duration", "120", "-q", "--sinks", "mcap",
                 "--out", str(out))
    # several batches written and acknowledged (a first megabyte can be reached inside the first batch,
    # before the writer has confirmed anything, and then 0 steps confirmed is the right answer)
    wait_for(grown(out / "run.mcap", 4_000_000), 300, "the run to write", proc)
    writers = [p for p in descendants(proc.pid) if p.ppid() != proc.pid]   # the worker's child
    assert len(writers) == 1
    writers[0].kill()
    _, stderr = proc.communicate(timeout=300)
    one_line_error(subprocess.CompletedProcess([], proc.returncode, "", stderr), 2, r"log-writer process died")
    doc = json.loads((out / "summary.json").read_text())
    held = stream_steps(out / "run.mcap")
    assert 0 < doc["run"]["steps_logged"]["mcap"] <= held
    assert doc["run"]["steps_logged"]["mcap"] < doc["run"]["steps_done"] or held == doc["run"]["steps_done"]
    check = stewart("check", str(out))
    assert check.returncode != 0 and "Traceback" not in check.stdout + check.stderr


# --------------------------------------------------------------------------------------------
# an FMU whose library crashes


CRASHING_FMU_C = r"""
#include <stdlib.h>
static int steps = 0;
#define STUB(name) int name(void) { return 0; }
STUB(fmi2SetDebugLogging) STUB(fmi2SetupExperiment) STUB(fmi2EnterInitializationMode)
STUB(fmi2ExitInitializationMode) STUB(fmi2Terminate) STUB(fmi2Reset) STUB(fmi2GetReal) STUB(fmi2GetInteger)
STUB(fmi2GetBoolean) STUB(fmi2GetString) STUB(fmi2SetReal) STUB(fmi2SetInteger) STUB(fmi2SetBoolean)
STUB(fmi2SetString) STUB(fmi2GetFMUstate) STUB(fmi2SetFMUstate) STUB(fmi2FreeFMUstate)
STUB(fmi2SerializedFMUstateSize) STUB(fmi2SerializeFMUstate) STUB(fmi2DeSerializeFMUstate)
STUB(fmi2GetDirectionalDerivative) STUB(fmi2SetRealInputDerivatives) STUB(fmi2GetRealOutputDerivatives)
STUB(fmi2CancelStep) STUB(fmi2GetStatus) STUB(fmi2GetRealStatus) STUB(fmi2GetIntegerStatus)
STUB(fmi2GetBooleanStatus) STUB(fmi2GetStringStatus)
const char *fmi2GetTypesPlatform(void) { return "default"; }
const char *fmi2GetVersion(void) { return "2.0"; }
void fmi2FreeInstance(void *c) { (void)c; }
void *fmi2Instantiate(void) { return &steps; }
int fmi2DoStep(void) { if (++steps >= 1500) *(volatile int *)0 = 1; return 0; }   /* SIGSEGV at step 1500 */
"""


@pytest.fixture(scope="module")
def crashing_fmu(tmp_path_factory, fmu_file) -> Path:
    """The real modelDescription with a library that segfaults in its 1500th fmi2DoStep."""
    import zipfile

    if not sys.platform.startswith("linux"):
        pytest.skip("builds a linux64 library")
    cc = require("cc")
    d = tmp_path_factory.mktemp("crash")
    (d / "crash.c").write_text(CRASHING_FMU_C)
    with zipfile.ZipFile(fmu_file) as zf:
        md = zf.read("modelDescription.xml")
    ident = re.search(rb'modelIdentifier="([^"]+)"', md).group(1).decode()
    subprocess.run([*cc, "-shared", "-fPIC", "-o", str(d / f"{ident}.so"), str(d / "crash.c")], check=True)
    fmu = d / "crash.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.writestr("modelDescription.xml", md)
        zf.write(d / f"{ident}.so", f"binaries/linux64/{ident}.so")
    return fmu


def test_a_crash_in_the_fmu_library_is_one_line_and_the_logs_survive(tmp_path, crashing_fmu):
    out = tmp_path / "run"
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    stale = tmp / "stewart_fmu_run_999999999_old"     # left by a run killed earlier (no such pid)
    stale.mkdir()
    proc = stewart("run", "--fmu", str(crashing_fmu), "--duration", "3", "-q", "--out", str(out),
                   env={"TMPDIR": str(tmp)})
    one_line_error(proc, 1, r"FMU error: .*died from SIGSEGV")
    assert check_mcap(out / "run.mcap") == []          # finalised by the log writer
    assert len(read_mcap_topic(out / "run.mcap", "/status")) >= 1000   # the batches before the crash
    assert list(tmp.iterdir()) == []                   # the crashed run's extraction and the stale one: removed


def _damaged_library_fmu(fmu_file: Path, dest: Path, how: str) -> Path:
    """A copy of the FMU whose linux64 library has its code zeroed or its relocations broken."""
    import zipfile

    import lief

    with zipfile.ZipFile(fmu_file) as zf:
        members = {name: zf.read(name) for name in zf.namelist()}
    lib = next(name for name in members if name.startswith("binaries/linux64/"))
    data = bytearray(members[lib])
    elf = lief.parse(bytes(data))
    if how == "zeroed text section":
        text = elf.get_section(".text")
        data[text.file_offset:text.file_offset + text.size] = bytes(text.size)
    else:                    # every Elf64_Rela's r_info zeroed: ld.so asserts and ends with exit 127
        rela = elf.get_section(".rela.dyn")
        for k in range(rela.file_offset, rela.file_offset + rela.size, 24):
            data[k + 8:k + 16] = bytes(8)
    members[lib] = bytes(data)
    with zipfile.ZipFile(dest, "w") as zf:
        for name, body in members.items():
            zf.writestr(name, body)
    return dest


@pytest.mark.parametrize(("how", "pattern"), [
    ("zeroed text section", r"died from SIG(SEGV|ILL|BUS)"),
    ("corrupt relocations", r"was ended with exit status 127 \(a crash in native code, .*ld\.so.*Assertion"),
])
def test_a_damaged_fmu_library_is_one_line_exit_1_and_leaves_no_extraction(tmp_path, fmu_file, how, pattern):
    if not sys.platform.startswith("linux"):
        pytest.skip("damages the linux64 library")
    fmu = _damaged_library_fmu(fmu_file, tmp_path / "damaged.fmu", how)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    proc = stewart("run", "--fmu", str(fmu), *QUICK, "--sinks", "none", "--out", str(tmp_path / "o"),
                   env={"TMPDIR": str(tmp)})
    one_line_error(proc, 1, r"FMU error: the process stepping the FMU " + pattern)
    assert list(tmp.iterdir()) == []


# --------------------------------------------------------------------------------------------
# one line and exit 2 instead of a traceback; a bug keeps its traceback


def _reference_toml_with(tmp: Path, name: str, **changes) -> Path:
    """The reference platform file with top-level keys replaced."""
    import tomllib

    import tomli_w

    doc = tomllib.loads((REPO / "stewart_core" / "platforms" / "reference.toml").read_text())
    doc.update(changes)
    path = tmp / name
    path.write_text(tomli_w.dumps(doc))
    return path


@pytest.mark.parametrize("args, pattern", [
    (["--step", "5e-324"], r"would be inf steps; a run has at most"),
    (["--duration", "1e308"], r"would be inf steps"),
    (["--step", "1e-9", "--duration", "1000"], r"would be 1e\+12 steps"),
    (["-o", "move=1e308"], r"would be inf steps"),
    (["-o", "move=1e-300"], r"move = 1e-300 s is too short"),
    (["-t", "sine", "-o", "frequency=1e200,0,0,0,0,0", "-o", "amplitude=1e200,0,0,0,0,0"],
     r"non-finite pose_dot.x = inf at t = 0 s"),
    (["-t", "{tmp}/utf8.toml"], r"utf8.toml: not valid TOML \(not UTF-8"),
    (["-p", "{tmp}/utf8.toml"], r"utf8.toml.*not a UTF-8 text file \(byte 21\)"),
    (["-p", "{tmp}/legs.toml"], r"leg\[1\] = 1: must be a table holding 'base_joint_m' \(in .*legs.toml\)"),
    (["-p", "{tmp}"], r"is a directory"),
    (["-t", "{tmp}/big.csv"], r"big.csv: the samples are too large to interpolate"),
    (["-t", "{tmp}/missing.toml"], r"no such trajectory file"),
])
def test_bad_inputs_give_one_line_and_exit_2(tmp_path, fmu_file, args, pattern):
    (tmp_path / "utf8.toml").write_bytes(b'type = "p2p"\nname = "\xff\xfe"\n')
    _reference_toml_with(tmp_path, "legs.toml", legs=[1, 2, 3, 4, 5, 6])
    (tmp_path / "big.csv").write_text("t,x,y,z,roll,pitch,yaw\n0,0,0,0.75,0,0,0\n0.1,0,0,1e308,0,0,0\n"
                                      "0.2,0,0,0.75,0,0,0\n")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in args]
    proc = stewart("run", "--fmu", str(fmu_file), "-q", "--sinks", "none", "--out", str(tmp_path / "o"), *argv)
    one_line_error(proc, 2, pattern)
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_out_of_memory_reading_a_csv_is_one_line(tmp_path, fmu_file):
    csv = tmp_path / "t.csv"
    csv.write_text("t,x,y,z,roll,pitch,yaw\n0,0,0,0.75,0,0,0\n1,0,0,0.75,0,0,0\n")
    # MemoryError where a 10M-row file under a memory limit raises it: while the rows are parsed
    prelude = ("import pipelines.trajectories as T\n"
               "def oom(*a): raise MemoryError\n"
               "T._parse_trajectory_csv = oom")
    proc = stewart("run", "--fmu", str(fmu_file), *QUICK, "--sinks", "none", "-t", str(csv),
                   "--out", str(tmp_path / "o"), prelude=prelude)
    one_line_error(proc, 2, r"t.csv: too large to load into memory")
    prelude = ("import pipelines.summary as S\n"
               "def oom(*a): raise MemoryError\n"
               "S.Summary.update = oom")
    proc = stewart("run", "--fmu", str(fmu_file), *QUICK, "--sinks", "none", "--out", str(tmp_path / "o2"),
                   prelude=prelude)
    one_line_error(proc, 2, r"out of memory")


def test_an_fmu_failure_is_one_line_and_exit_1(tmp_path):
    junk = tmp_path / "junk.fmu"
    junk.write_bytes(b"not a zip archive")
    proc = stewart("run", "--fmu", str(junk), *QUICK, "--out", str(tmp_path / "o"))
    one_line_error(proc, 1, r"FMU error: reading the FMU .*junk.fmu failed: BadZipFile")
    assert not (tmp_path / "o").exists()          # nothing left of a run that never started


def test_a_bug_keeps_its_traceback(tmp_path, fmu_file):
    prelude = ("import pipelines.summary as S\n"
               "def bug(*a): raise ZeroDivisionError('injected bug')\n"
               "S.Summary.update = bug")
    proc = stewart("run", "--fmu", str(fmu_file), *QUICK, "--sinks", "mcap", "--out", str(tmp_path / "o"),
                   prelude=prelude)
    assert proc.returncode == 1
    assert "Traceback (most recent call last)" in proc.stderr and "ZeroDivisionError: injected bug" in proc.stderr
    assert "FMU error" not in proc.stderr
    # a bug inside an FMU call's wrapper code is not an FMU error either
    prelude = ("import stewart_core as sc\n"
               "def bug(*a): raise KeyError('injected bug')\n"
               "import pipelines.fmu_session as F\nF.sc.flatten_params = bug")
    proc = stewart("run", "--fmu", str(fmu_file), *QUICK, "--sinks", "none", "--out", str(tmp_path / "o2"),
                   prelude=prelude)
    assert proc.returncode == 1 and "KeyError: 'injected bug'" in proc.stderr and "FMU error" not in proc.stderr


# --------------------------------------------------------------------------------------------
# stewart check / summary on damaged files


def _damage(run: Path, dest: Path, how: str) -> Path:
    shutil.copytree(run, dest)
    mcap, rrd, summ = dest / "run.mcap", dest / "run.rrd", dest / "summary.json"
    if how == "truncated mcap":
        mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    elif how == "mcap without its summary section":
        data = mcap.read_bytes()
        mcap.write_bytes(data[: data.rfind(b"\x0f")] if b"\x0f" in data[-200:] else data[:-200])
    elif how == "garbage mcap":
        mcap.write_bytes(b"\x89MCAP0\r\n" + os.urandom(5000))
    elif how == "flipped byte in mcap":
        data = bytearray(mcap.read_bytes())
        data[len(data) // 3] ^= 0xFF
        mcap.write_bytes(bytes(data))
    elif how == "empty mcap":
        mcap.write_bytes(b"")
    elif how == "empty rrd":
        rrd.write_bytes(b"")
    elif how == "truncated rrd":
        rrd.write_bytes(rrd.read_bytes()[: rrd.stat().st_size // 2])
    elif how == "rrd lacks its last byte":
        rrd.write_bytes(rrd.read_bytes()[:-1])
    elif how in ("no run.mcap", "no run.rrd"):
        (dest / how.removeprefix("no ")).unlink()
    elif how == "no summary.json":
        summ.unlink()
    elif how == "summary.json not JSON":
        summ.write_text('{"run": {"steps_done": 3')
    elif how == "summary.json wrong shape":
        summ.write_text(json.dumps({"run": {"steps_done": "many"}, "legs": [], "status": {}}))
    elif how == "summary.json claims more steps":
        doc = json.loads(summ.read_text())
        doc["run"]["steps_done"] += 1000
        doc["status"]["steps"] += 1000
        summ.write_text(json.dumps(doc))
    return dest


DAMAGES = ["truncated mcap", "mcap without its summary section", "garbage mcap", "flipped byte in mcap",
           "empty mcap", "empty rrd", "truncated rrd", "rrd lacks its last byte", "no run.mcap", "no run.rrd",
           "no summary.json", "summary.json not JSON",
           "summary.json wrong shape", "summary.json claims more steps"]


@pytest.mark.parametrize("how", DAMAGES)
def test_check_fails_on_a_damaged_run_with_a_message(tmp_path, good_run, how):
    run = _damage(good_run, tmp_path / "run", how)
    proc = stewart("check", str(run))
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr
    assert re.search(r"empty file|damaged|not finalised|no such file|not a valid JSON|missing|holds \d+ steps|"
                     r"FAILED|CRC", proc.stdout + proc.stderr), proc.stdout
    if how.startswith("no run."):         # the line names the file that is not there
        assert f"{run / how.removeprefix('no ')}: missing (summary.json lists it" in proc.stdout


def test_check_passes_an_intact_run(good_run):
    proc = stewart("check", str(good_run))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "run.mcap: 300 steps, as summary.json says" in proc.stdout


@pytest.mark.parametrize("how", ["no summary.json", "summary.json not JSON", "summary.json wrong shape"])
def test_summary_on_a_malformed_file_is_one_line(tmp_path, good_run, how):
    run = _damage(good_run, tmp_path / "run", how)
    one_line_error(stewart("summary", str(run)), 2, r"summary.json")


# --------------------------------------------------------------------------------------------
# huge finite inputs


def test_huge_finite_inputs_never_break_the_summary(tmp_path, fmu_file):
    out = tmp_path / "run"
    proc = stewart("run", "--fmu", str(fmu_file), *QUICK, "--f-ext", "1e308,0,0", "--m-ext", "0,0,1e308",
                   "--sinks", "mcap", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((out / "summary.json").read_text(), parse_constant=lambda c: pytest.fail(f"{c} in JSON"))
    st = doc["status"]
    assert st["steps"] == 50 and st["valid_steps"] + st["discarded_steps"] == 50
    status = read_mcap_topic(out / "run.mcap", "/status")
    legs = read_mcap_topic(out / "run.mcap", "/legs")
    # a step is valid only if every output is finite, whatever fmi2 status came with it
    for (_, s), (_, leg) in zip(status, legs, strict=True):
        finite = all(math.isfinite(v) for v in [*leg_values(leg, "actuator_force"), *leg_values(leg, "leg_length")])
        assert s.discarded or finite
    for leg in doc["legs"]:
        for key in ("peak_force_N", "rms_force_N"):
            assert leg[key] is None or math.isfinite(leg[key])


def test_summary_statistics_do_not_overflow_and_skip_non_finite_outputs():
    import stewart_core as sc
    from pipelines import record as rec
    from pipelines.record import StepBatch
    from pipelines.scene import PlatformDrawing, scene_batch
    from pipelines.summary import Summary

    params = sc.builtin_params("reference")
    n = 4
    outputs = np.zeros((n, len(rec.OUTPUT_NAMES)))
    outputs[:, rec.LENGTH] = 0.84
    outputs[:, rec.FORCE] = [[1e308] * 6, [-1e308] * 6, [1e308] * 6, [np.inf] * 6]
    outputs[3, rec.FORCE] = np.inf          # fmi2OK with inf: must count as discarded
    pose = np.tile(params.home_pose, (n, 1))
    batch = StepBatch(np.arange(n), np.arange(n) * 1e-3, np.hstack([pose, np.zeros((n, 18))]), outputs,
                      np.zeros(n, np.int32), np.zeros(n, np.int8), [])
    s = Summary((params.stroke_min_m, params.stroke_max_m))
    s.update(batch, scene_batch(PlatformDrawing.of(params), pose), [])
    legs = s.legs()
    assert s.valid_steps == 3 and s.discarded_steps == 1
    assert legs[0]["rms_force_N"] == pytest.approx(1e308, rel=1e-12)      # sqrt(mean of 3 x (1e308)^2)
    assert legs[0]["peak_abs_force_N"] == 1e308
    assert list(batch.nonfinite_ok_steps()) == [3]


# --------------------------------------------------------------------------------------------
# a log writer stuck inside a library call (as rerun was on a full disk)

STUCK_WRITER = ("import time\n"
                "import pipelines.sink_host as H, pipelines.mcap_sink as M\n"
                "H.SEND_TIMEOUT_S = H.FAILED_CLOSE_TIMEOUT_S = H.ORPHAN_GRACE_S = 2.0\n"
                "_write = M.McapSink.write\n"
                "def stuck(self, batch, *a):\n"
                "    if batch.step[0] >= 2000:\n"
                "        import os, pathlib\n"
                "        if os.environ.get('STUCK_MARKER'): pathlib.Path(os.environ['STUCK_MARKER']).touch()\n"
                "        time.sleep(3600)\n"
                "    return _write(self, batch, *a)\n"
                "M.McapSink.write = stuck")


def test_a_stuck_log_writer_is_killed_and_the_run_ends_with_one_line(tmp_path, fmu_file):
    out = tmp_path / "run"
    # the writer sleeps an hour: only the 2 s check ends the run (a hang times out), no wall clock
    proc = stewart("run", "--fmu", str(fmu_file), "-t", "sine", "--duration", "60", "-q", "--sinks", "mcap",
                   "--out", str(out), prelude=STUCK_WRITER, timeout=300)
    one_line_error(proc, 2, r"log writer took no data for 2 s")
    doc = json.loads((out / "summary.json").read_text())
    assert doc["run"]["steps_logged"]["mcap"] == 2000 <= stream_steps(out / "run.mcap")


def test_an_orphaned_stuck_log_writer_ends_itself(tmp_path, fmu_file):
    out = tmp_path / "run"
    code = f"import sys\n{STUCK_WRITER}\nfrom pipelines.cli import main\nsys.exit(main(sys.argv[1:]))"
    proc = subprocess.Popen([sys.executable, "-c", code, "run", "--fmu", str(fmu_file), "-t", "sine", "--duration",
                             "60", "-q", "--sinks", "mcap", "--out", str(out)], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env={**os.environ, "STEWART_NO_ISOLATION": "1", "STUCK_MARKER": str(tmp_path / "stuck")})
    wait_for((tmp_path / "stuck").exists, 300, "the writer to be stuck in its third batch", proc)
    family = descendants(proc.pid)
    assert len(family) == 1                           # the log writer (no worker process here)
    proc.kill()                                       # SIGKILL: no chance to stop the writer itself
    proc.communicate(timeout=300)
    # its main thread sleeps for an hour: only the watchdog (ORPHAN_GRACE_S = 2 s here) can end it
    _, alive = psutil.wait_procs(family, timeout=120)
    assert not alive


@pytest.mark.parametrize("name", ["100%", "a#b", "café"])
def test_an_awkward_tmpdir_never_kills_the_runner(tmp_path, fmu_file, name):
    """The FMU is extracted under $TMPDIR: whatever the name, the run works or fails in one line."""
    tmp = tmp_path / name
    tmp.mkdir()
    proc = stewart("run", "--fmu", str(fmu_file), *QUICK, "--sinks", "none", "--out", str(tmp_path / "o"),
                   env={"TMPDIR": str(tmp)})
    assert proc.returncode in (0, 1), proc.stderr
    if proc.returncode:
        one_line_error(proc, 1, r"FMU error")
    assert list(tmp.iterdir()) == []                   # the extraction directory is gone either way
