"""The second core of a small study: sweeps.forked (a function in a forked child), the cases, the
cross-check and the charts run there, and the charts' PNG encoder (decoded by Pillow, an independent
reader).

:mod:`sweeps.forked` forks only a process without other threads, and a test session that ran a Dask
cluster keeps Dask's threads (its IO loop, its offload pool): so every test of the fork runs in a
fresh interpreter (:func:`fresh_python`) and reports what it saw as JSON."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import textwrap
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from sweeps.raster import png_rgb8

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="sweeps.forked forks on Linux only")
REPO = Path(__file__).resolve().parents[1]
PAYLOAD = REPO / "examples" / "sweep_payload.toml"


def fresh_python(code: str, tmp_path: Path) -> dict:
    """Run ``code`` in a new interpreter (cwd ``tmp_path``, this checkout first on the path, its own
    TMPDIR); the JSON object it prints last.  Every process it forked left nothing in TMPDIR: no
    worker folder with a copy of the FMU, no extracted FMU (a forked process leaves with
    ``os._exit``, without exit handlers)."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
           "TMPDIR": str(tmp)}
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    left = sorted(p.name for p in tmp.iterdir() if p.name.startswith(("stewart_sweep_", "stewart_fmu_run_")))
    assert left == []
    return json.loads(proc.stdout.strip().splitlines()[-1])


MECHANISM = """
    import atexit, json, os, signal, threading, sys
    from pathlib import Path
    from sweeps import forked

    def square(x): return x * x
    def fail(text): raise ValueError(text)
    def die(): os.kill(os.getpid(), signal.SIGKILL)
    def wait_forever(path):
        Path(path).write_text("started")
        threading.Event().wait()

    out = {"can_fork": forked.can_fork()}
    job = forked.start(square, 12, what="a square")
    out["square"] = job.result()
    out["child_pid_differs"] = forked.start(os.getpid).result() != os.getpid()
    try:
        forked.start(fail, "bad value 3.5").result()
    except ValueError as exc:
        out["raised"] = ["ValueError", str(exc)]
    try:
        forked.start(die, what="the charts").result()
    except forked.ChildFailed as exc:
        out["died"] = str(exc)
    flag = Path("started")
    job = forked.start(wait_forever, str(flag))
    for _ in range(6000):                    # wait for the child to run (an event, not a duration)
        if flag.exists():
            break
        threading.Event().wait(0.01)
    out["child_started"] = flag.exists()
    job.cancel()
    try:
        os.waitpid(job.pid, os.WNOHANG)
        out["reaped"] = False
    except ChildProcessError:                # reaped: no such child any more
        out["reaped"] = True
    job.cancel()                             # idempotent
    marker = Path("exit-handler-ran")
    atexit.register(lambda: marker.write_text("ran") if os.getpid() != PARENT else None)
    out["exit_result"] = forked.start(len, "abc").result()
    out["child_ran_exit_handler"] = marker.exists()
    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    out["with_thread"] = [forked.can_fork(), forked.start(square, 2) is None]
    stop.set()
    t.join()
    out["after_thread"] = forked.can_fork()
    print(json.dumps(out))
"""


def test_fork_mechanism_in_a_fresh_process(tmp_path):
    got = fresh_python("PARENT = __import__('os').getpid()\n" + textwrap.dedent(MECHANISM), tmp_path)
    assert got["can_fork"] is True
    assert got["square"] == 144 and got["child_pid_differs"]               # computed in another process
    assert got["raised"] == ["ValueError", "bad value 3.5"]                 # its exception, with its message
    assert "the charts" in got["died"] and "signal 9" in got["died"]       # a killed child is named
    assert got["child_started"] and got["reaped"]                           # cancel kills and reaps
    assert got["exit_result"] == 3 and not got["child_ran_exit_handler"]   # os._exit: no exit handlers
    assert got["with_thread"] == [False, True] and got["after_thread"]     # no fork while a thread runs



ENDING = """
    import json, os, threading
    from pathlib import Path
    from sweeps import forked

    def state(pid):                           # the process's state letter (Z: ended, not reaped), or None
        try:
            with open(f"/proc/{pid}/stat") as f:
                return f.read().rsplit(")", 1)[1].split()[0]
        except FileNotFoundError:
            return None
    def wait_for(ready):                      # an event, not a duration (generous bound)
        for _ in range(6000):
            if ready():
                return True
            threading.Event().wait(0.01)
        return False
    parent, real_exit, may_exit = os.getpid(), os._exit, Path("child-may-exit")
    def held_exit(code):                      # a child's exit waits for the file: it outlives its result
        if os.getpid() != parent:
            wait_for(may_exit.exists)
        real_exit(code)
    os._exit = held_exit
    job = forked.start(os.getpid)
    pid = job.result()
    out = {"result_is_child": pid == job.pid != os.getpid(),
           "alive_after_result": state(pid) not in ("Z", None)}   # result() did not wait for its exit
    may_exit.touch()
    out["zombie_after_exit"] = wait_for(lambda: state(pid) == "Z")  # ended, not reaped yet
    may_exit.unlink()
    os._exit = real_exit
    forked.start(len, "ab").result()          # the next fork reaps it
    out["reaped_by_next_fork"] = state(pid) is None
    print(json.dumps(out))
"""


def test_a_child_that_sent_its_result_is_reaped_without_waiting_for_its_exit(tmp_path):
    got = fresh_python(ENDING, tmp_path)
    assert got == {"result_is_child": True, "alive_after_result": True, "zombie_after_exit": True,
                   "reaped_by_next_fork": True}


WAITING = """
    import json, os, sys, threading
    from pathlib import Path
    from sweeps import forked

    def prepare():
        Path("prepared").write_text(str(os.getpid()))
        import json                       # (stands for the slow imports of the real job)
    def failing_prepare():
        raise ImportError("no fmpy here")
    def job(shared, *more):
        return [Path("prepared").exists() and Path("prepared").read_text() == str(os.getpid()), shared, list(more)]

    out = {}
    w = forked.start_waiting(job, "inherited", prepare=prepare, what="the waiting job")
    for _ in range(6000):                    # the child prepares before it has its job (an event, not a duration)
        if Path("prepared").exists():
            break
        threading.Event().wait(0.01)
    out["prepared_first"] = Path("prepared").exists()
    w.send(1.5, {"cases": [3, 4]})
    out["result"] = w.result()
    try:
        w.send(2)
    except RuntimeError as exc:
        out["second_send"] = str(exc)
    w = forked.start_waiting(job, "x", prepare=failing_prepare)
    w.send("still runs")
    out["after_failed_prepare"] = w.result()[1:]
    w = forked.start_waiting(job, "never sent", prepare=prepare)
    pid = w.pid
    w.cancel()                               # never sent its job: it ends, and is reaped
    try:
        os.waitpid(pid, os.WNOHANG)
        out["unused_reaped"] = False
    except ChildProcessError:
        out["unused_reaped"] = True
    w.cancel()                               # idempotent
    print(json.dumps(out))
"""


def test_a_waiting_child_prepares_then_runs_the_job_it_is_sent(tmp_path):
    got = fresh_python(WAITING, tmp_path)
    assert got["prepared_first"]
    # prepare() ran in the child that ran the job; the inherited argument first, then the sent ones
    assert got["result"] == [True, "inherited", [1.5, {"cases": [3, 4]}]]
    assert "already sent" in got["second_send"]
    assert got["after_failed_prepare"] == ["x", ["still runs"]]   # a failed preparation is only lost time
    assert got["unused_reaped"]


JOBS = """
    import json, os, signal, threading
    from sweeps import forked

    def state(pid):
        try:
            with open(f"/proc/{pid}/stat") as f:
                return f.read().rsplit(")", 1)[1].split()[0]
        except FileNotFoundError:
            return None
    def wait_ended(pid):                     # an event: the process is a zombie or gone
        for _ in range(6000):
            if state(pid) in ("Z", None):
                return True
            threading.Event().wait(0.01)
        return False

    out = {}
    w = forked.start_waiting(divmod, 17)
    w.send(5)
    out["first"] = list(w.result())
    w.submit(pow, 2, 10)                     # further jobs: module-level functions, pickled
    w.submit(os.getpid)
    w.submit(int, "not a number")
    out["idle_with_jobs_due"] = w.idle
    out["later"] = [w.result(), w.result() == w.pid]
    try:
        w.result()
    except ValueError as exc:                # a job's exception, raised here; the child goes on
        out["error"] = str(exc)
    out["idle"] = w.idle
    w.submit(len, "abc")
    out["after_error"] = w.result()
    w.finish()                               # no more jobs: it leaves by itself
    out["left"] = wait_ended(w.pid)
    try:
        w.submit(len, "x")
    except RuntimeError as exc:
        out["after_finish"] = str(exc)
    killed = forked.start_waiting(divmod, 7)
    killed.send(2)
    killed.result()
    killed.submit(os.kill, killed.pid, signal.SIGKILL)   # dies in its second job
    try:
        killed.result()
    except forked.ChildFailed as exc:
        out["died"] = str(exc)
    busy = forked.start_waiting(threading.Event().wait)
    busy.send()                              # never returns: finish() with a result due kills it
    busy.finish()
    try:
        os.waitpid(busy.pid, os.WNOHANG)
        out["busy_reaped"] = False
    except ChildProcessError:
        out["busy_reaped"] = True
    print(json.dumps(out))
"""


def test_a_waiting_child_runs_further_jobs_in_order_until_finished(tmp_path):
    got = fresh_python(JOBS, tmp_path)
    assert got["first"] == [3, 2]                                     # divmod(17, 5)
    assert got["later"] == [1024, True] and not got["idle_with_jobs_due"]
    assert "not a number" in got["error"] and got["idle"] and got["after_error"] == 3
    assert got["left"] and "has ended" in got["after_finish"]
    assert "killed by signal 9" in got["died"]
    assert got["busy_reaped"]


UNUSED = """
    import json, os, sys
    from pathlib import Path
    import sweeps.cluster as cluster
    from sweeps import forked
    from sweeps.cli import main

    children = []
    real = forked.start_waiting
    def recording(*a, **k):
        w = real(*a, **k)
        children.append(w.pid)
        return w
    forked.start_waiting = recording

    class NoCluster(Exception):
        pass
    def connect(*a, **k):                    # the study is too large to run here: it would go to Dask
        raise NoCluster("no cluster in this test")
    out = {}
    bad = Path("bad.toml")
    bad.write_text(chr(10).join(["[study]", "name = 'x'", "[factors]", "not_a_factor = [1, 2]", ""]))
    out["bad_rc"] = main([str(bad), "--out", "bad", "-q"])
    cluster.IN_PROCESS_STEPS, cluster.connect = 0, connect
    try:
        main([sys.argv[1], "--out", "big", "-q"])
    except NoCluster:
        out["went_to_dask"] = True
    def reaped(pid):
        try:
            os.waitpid(pid, os.WNOHANG)
            return False
        except ChildProcessError:
            return True
    out["children"] = len(children)
    out["all_reaped"] = all(reaped(pid) for pid in children)
    print(json.dumps(out))
"""


def test_an_unused_second_process_ends_with_the_command(tmp_path):
    """Forked before planning, the second process is ended and reaped when the study turns out to be
    bad input (exit 2) or too large to run without Dask (it goes to the cluster instead)."""
    got = fresh_python(UNUSED.replace("sys.argv[1]", repr(str(PAYLOAD))), tmp_path)
    assert got["bad_rc"] == 2 and got["went_to_dask"]
    assert got["children"] == 2 and got["all_reaped"]


NUMBERS = """
    import json, os, sys
    from sweeps import forked

    def take_all(numbers):
        return list(forked.claims(numbers, 0))

    out = {}
    numbers = forked.job_numbers(5000)
    child = forked.start(take_all, numbers)
    mine = list(forked.claims(numbers, 5000))
    theirs = child.result()
    out["mine"], out["theirs"] = len(mine), len(theirs)
    out["union_is_all"] = sorted(mine + theirs) == list(range(5000))
    out["none_twice"] = len(set(mine) | set(theirs)) == len(mine) + len(theirs)
    out["empty_after"] = numbers.take() is None
    numbers.close()
    out["too_many"] = forked.job_numbers(10 ** 7) is None          # 40 MB: more than a pipe may hold
    out["without"] = list(forked.claims(None, 3))
    out["imports_multiprocessing"] = "multiprocessing" in sys.modules
    print(json.dumps(out))
"""


def test_job_numbers_go_to_exactly_one_of_two_processes(tmp_path):
    got = fresh_python(NUMBERS, tmp_path)
    assert got["union_is_all"] and got["none_twice"] and got["empty_after"]
    assert got["mine"] + got["theirs"] == 5000
    assert got["too_many"] and got["without"] == [0, 1, 2]
    assert not got["imports_multiprocessing"]

NUMBERED = """
    import json, os, signal
    from sweeps import forked

    out = {}
    w = forked.start_waiting(divmod, 17)
    out["numbers"] = [w.send(5), w.submit(pow, 2, 10), w.submit(os.getpid)]
    out["second_first"] = w.result(1)          # job 0's result is read on the way and kept
    out["kept"] = list(w.result(0))
    out["oldest_left"] = w.result() == w.pid   # no number: the oldest not taken (job 2)
    for job in (1, 7):
        try:
            w.result(job)
        except RuntimeError as exc:
            out[f"again_{job}"] = str(exc)
    w.finish()
    k = forked.start_waiting(divmod, 7)
    k.send(2)
    dying = k.submit(os.kill, k.pid, signal.SIGKILL)
    try:
        k.result(dying)
    except forked.ChildFailed as exc:
        out["died"] = str(exc)
    out["kept_after_death"] = list(k.result(0))   # sent before it died
    print(json.dumps(out))
"""


def test_a_waiting_childs_results_are_taken_by_job_number(tmp_path):
    got = fresh_python(NUMBERED, tmp_path)
    assert got["numbers"] == [0, 1, 2]
    assert got["second_first"] == 1024 and got["kept"] == [3, 2] and got["oldest_left"]
    assert "job 1" in got["again_1"] and "already taken" in got["again_1"]
    assert "job 7" in got["again_7"] and "never asked for" in got["again_7"]
    assert "killed by signal 9" in got["died"] and got["kept_after_death"] == [3, 1]


# --- the PNG encoder -------------------------------------------------------------------------------

@pytest.mark.parametrize("deflater", ["isal", "zlib"])
@pytest.mark.parametrize("size", [(1, 1), (7, 3), (301, 97)])
def test_png_decodes_to_the_same_pixels(tmp_path, monkeypatch, size, deflater):
    """With ISA-L (the [sweep] extra) and without it (zlib): Pillow reads back the pixels written."""
    if deflater == "zlib":
        monkeypatch.setitem(sys.modules, "isal", None)       # not installed: import isal raises
    else:
        assert importlib.util.find_spec("isal") is not None   # installed with the [sweep] extra
    w, h = size
    rgb = np.random.default_rng(w * h).integers(0, 256, (h, w, 3), dtype=np.uint8)
    rgb[: h // 2] = (255, 255, 255)                           # a chart's flat colour beside noise
    path = tmp_path / "x.png"
    path.write_bytes(png_rgb8(rgb.tobytes(), w, h))
    with Image.open(path) as im:
        assert im.format == "PNG" and im.mode == "RGB" and im.size == (w, h)
        assert np.array_equal(np.asarray(im), rgb)


def test_png_chunks_carry_their_crc():
    data = png_rgb8(bytes(3 * 4 * 2), 4, 2)
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, kinds = 8, []
    while pos < len(data):                   # walk the chunks: length, type, data, CRC-32(type + data)
        n = int.from_bytes(data[pos:pos + 4], "big")
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        assert int.from_bytes(data[pos + 8 + n:pos + 12 + n], "big") == zlib.crc32(kind + body)
        kinds.append(kind)
        pos += 12 + n
    assert kinds == [b"IHDR", b"IDAT", b"IEND"]


def test_png_refuses_pixels_of_another_size():
    with pytest.raises(ValueError, match=r"23 bytes of pixels for a 4 x 2 RGB image \(24 expected\)"):
        png_rgb8(bytes(23), 4, 2)


# --- a study with and without the second process: the same results ------------------------------

STUDY = """
    import json, os, sys, threading
    from pathlib import Path
    import sweeps.cluster as cluster
    from sweeps import forked
    from sweeps.case import RUN_COLUMNS
    from sweeps.cli import main

    seen = []
    def counting(real):
        def start(fn, *args, **kw):
            job = real(fn, *args, **kw)
            seen.append([kw.get("what"), job is not None])
            return job
        return start
    forked.start, forked.start_waiting = counting(forked.start), counting(forked.start_waiting)

    parent, marker = os.getpid(), Path("second-process-took-a-case")
    real_batch = cluster.run_batch
    def run_batch(cases, *args):       # the parent's first case waits until the child has taken one
        if os.getpid() != parent:
            if args[-1] == "kernel":    # a kernel case, not one of the cross-check's FMU runs
                marker.touch()
        elif not getattr(run_batch, "waited", False):
            run_batch.waited = True
            for _ in range(6000):
                if marker.exists():
                    break
                threading.Event().wait(0.01)
        return real_batch(cases, *args)
    cluster.run_batch = run_batch

    def table(out):
        import pyarrow.parquet as pq
        rows = pq.read_table(Path(out) / "results.parquet").to_pylist()
        same = lambda v: "nan" if isinstance(v, float) and v != v else v     # NaN == NaN, as in a table
        return ([{k: same(v) for k, v in r.items() if k not in RUN_COLUMNS} for r in rows],
                len({r["worker"] for r in rows}))

    result = {}
    for name, fork in (("a", True), ("b", False)):
        if not fork:
            forked.can_fork = lambda: False
        seen.clear()
        rc = main([sys.argv[1], "--out", name, "--fresh"])
        rows, workers = table(name)
        result[name] = {"rc": rc, "seen": list(seen), "workers": workers,
                        "pngs": {p.name: p.read_bytes().hex() for p in sorted(Path(name).glob("*.png"))},
                        "report": (Path(name) / "report.md").read_text(), "rows": rows}
    result["marker"] = marker.exists()
    print(json.dumps(result, default=str))
"""


def test_study_with_and_without_the_second_process(tmp_path):
    code = STUDY.replace("sys.argv[1]", repr(str(PAYLOAD)))
    got = fresh_python(code, tmp_path)
    a, b = got["a"], got["b"]
    assert a["rc"] == b["rc"] == 0
    assert ["the study's second process", True] in a["seen"] and ["the charts", True] in a["seen"]
    assert b["seen"] and not any(ran for _, ran in b["seen"])             # the same run, no fork at all
    assert got["marker"] and a["workers"] == 2 and b["workers"] == 1        # cases from both processes
    assert a["rows"] == b["rows"] and len(a["rows"]) == 36                  # every metric equal
    assert len(a["pngs"]) == 7 and a["pngs"] == b["pngs"]                   # the same charts, byte for byte
    for report in (a["report"], b["report"]):
        assert "every metric bitwise equal" in report
        for name in a["pngs"]:                                              # linked: the child's files came back
            assert f"({name})" in report
    assert "in this process and 1 forked (no Dask)" in a["report"]
    assert "in this process and" not in b["report"]


GOES_ON = """
    import json, os, sys, threading
    from pathlib import Path
    import sweeps.cluster as cluster
    import sweeps.results as results
    from sweeps.cli import main

    parent, marker = os.getpid(), Path("the-command-went-on")
    real_fmu_rows, real_write_all, real_write_table = cluster._fmu_rows, results.write_all, results.write_table
    def fmu_rows(cases, blob):      # the cross-check's FMU runs: held until the command makes its outputs
        seen = False
        for _ in range(2000):
            if marker.exists():
                seen = True
                break
            threading.Event().wait(0.01)
        Path("fmu-runs-saw-the-outputs-begin").write_text(json.dumps(seen))
        rows = real_fmu_rows(cases, blob)
        if os.environ.get("FMU_DIFFERS"):     # the second run: one metric of the FMU's rows differs
            rows[0]["leg2.peak_force_N"] += 1.0
        return rows
    def write_all(*args, **kwargs):
        marker.touch()
        return real_write_all(*args, **kwargs)
    def write_table(*args):
        Path(f"table-by-{'parent' if os.getpid() == parent else 'child'}").touch()
        return real_write_table(*args)
    cluster._fmu_rows, results.write_all, results.write_table = fmu_rows, write_all, write_table

    rc = main([sys.argv[1], "--out", "out", "--fresh", "-q"])
    import pyarrow.parquet as pq
    got = {"rc": rc, "saw": json.loads(Path("fmu-runs-saw-the-outputs-begin").read_text()),
           "table_by": sorted(p.name for p in Path(".").glob("table-by-*")),
           "rows": pq.read_table("out/results.parquet").num_rows, "report": Path("out/report.md").read_text()}
    marker.unlink()
    os.environ["FMU_DIFFERS"] = "1"
    got["rc_differs"] = main([sys.argv[1], "--out", "out2", "--fresh", "-q"])
    got["saw_differs"] = json.loads(Path("fmu-runs-saw-the-outputs-begin").read_text())
    got["report_differs"] = Path("out2/report.md").read_text()
    print(json.dumps(got))
"""


def test_the_command_makes_its_outputs_while_the_cross_check_still_runs(tmp_path):
    """Every case ran in the command's process while the second one ran the cross-check's FMU
    cases: the command goes on to the table and the charts without waiting for them; the second
    process writes the table after them, and the report has the cross-check's outcome."""
    got = fresh_python(GOES_ON.replace("sys.argv[1]", repr(str(PAYLOAD))), tmp_path)
    assert got["rc"] == 0 and got["saw"]                 # the FMU runs went on after the outputs began
    assert got["table_by"] == ["table-by-child"] and got["rows"] == 36
    assert "Cross-check: cases" in got["report"] and "every metric bitwise equal" in got["report"]
    # a difference found that late still fails the command and is in its report
    assert got["rc_differs"] == 1 and got["saw_differs"]
    assert "1 metrics differ" in got["report_differs"]


KILLED = """
    import json, os, signal, sys
    import sweeps.cluster as cluster
    from sweeps import forked
    from sweeps.case import FmuBlob
    from sweeps.design import load_study
    from pipelines.runner import ensure_fmu

    def dies_after_taking_a_case(next_case, pending, blob, record_root, engine, fmu_sample):
        next(forked.claims(next_case, len(pending)), None)     # takes a case (if one is left) ...
        os.kill(os.getpid(), signal.SIGKILL)                    # ... and dies without its rows
    cluster._second_process = dies_after_taking_a_case

    study = load_study(sys.argv[1])
    blob = FmuBlob.read(ensure_fmu(None, lambda _m: None))
    run = cluster.run_cases(None, study, blob, "out", fresh=True, crosscheck=2)
    print(json.dumps({"cases": [r["case"] for r in run.rows], "study": [c.index for c in study.cases],
                      "failed": run.failed, "processes": run.processes,
                      "mismatches": [list(m) for m in run.crosscheck.mismatches]}, default=str))
"""


def test_a_killed_second_process_loses_no_case(tmp_path):
    got = fresh_python(KILLED.replace("sys.argv[1]", repr(str(PAYLOAD))), tmp_path)
    assert got["processes"] == 2
    assert got["cases"] == got["study"] and len(got["cases"]) == 36 and got["failed"] == 0
    # the cross-check's FMU rows died with it: said, not passed
    case, col, _, error = got["mismatches"][0]
    assert col == "ok" and "killed by signal 9" in error


CHARTS_KILLED = """
    import json, os, signal, sys
    from pathlib import Path
    import sweeps.results as results
    from sweeps.cli import main

    parent = os.getpid()
    real = results._saved_charts
    def dies_in_the_child(*args):
        if os.getpid() != parent:
            os.kill(os.getpid(), signal.SIGKILL)     # the chart process dies (out of memory, say)
        return real(*args)
    results._saved_charts = dies_in_the_child
    rc = main([sys.argv[1], "--out", "out", "--fresh", "-q", "--crosscheck", "0"])
    print(json.dumps({"rc": rc, "pngs": sorted(p.name for p in Path("out").glob("*.png")),
                      "report": (Path("out") / "report.md").read_text()}))
"""


def test_a_killed_chart_process_leaves_the_charts_to_the_command(tmp_path):
    got = fresh_python(CHARTS_KILLED.replace("sys.argv[1]", repr(str(PAYLOAD))), tmp_path)
    assert got["rc"] == 0 and len(got["pngs"]) == 7
    for name in got["pngs"]:
        assert f"({name})" in got["report"]


TABLE = """
    import functools, json, os, signal, sys, threading
    from pathlib import Path
    import pyarrow.parquet as pq
    import sweeps.results as results
    from sweeps.cli import main

    parent, writers = os.getpid(), Path("writers")
    real = results.write_table
    @functools.wraps(real)                   # pickled by name, as the real one
    def write_table(*args):
        with writers.open("a") as f:
            f.write(("here" if os.getpid() == parent else "second process") + chr(10))
        if os.getpid() != parent and os.environ.get("KILL_TABLE"):
            os.kill(os.getpid(), signal.SIGKILL)     # the second process dies writing it
        if os.getpid() != parent and os.environ.get("AFTER_FAILURE"):
            while not Path("charts-failed").exists():    # the table is still being written when the charts fail
                threading.Event().wait(0.005)
            # and for a while after: a command that did not wait for it would kill it now (the correct
            # one waits whatever the delay; this only widens the window in which a wrong one shows)
            threading.Event().wait(0.3)
        return real(*args)
    results.write_table = write_table
    out = {}
    for name, kill in (("written", ""), ("killed", "1")):
        os.environ["KILL_TABLE"] = kill
        writers.write_text("")
        rc = main([sys.argv[1], "--out", name, "--fresh", "-q"])
        out[name] = {"rc": rc, "writers": writers.read_text().splitlines(),
                     "rows": pq.read_table(Path(name) / "results.parquet").num_rows}
    def full_disk(*args):                     # the command's charts fail while the table is being written
        Path("charts-failed").touch()
        raise OSError(28, "No space left on device")
    results._saved_charts = full_disk
    os.environ["KILL_TABLE"], os.environ["AFTER_FAILURE"] = "", "1"
    rc = main([sys.argv[1], "--out", "full", "--fresh", "-q"])
    out["full"] = {"rc": rc, "files": sorted(p.name for p in Path("full").iterdir() if p.is_file())}
    print(json.dumps(out))
"""


def test_the_second_process_writes_the_table_and_a_killed_one_leaves_it_to_the_command(tmp_path):
    got = fresh_python(TABLE.replace("sys.argv[1]", repr(str(PAYLOAD))), tmp_path)
    assert got["written"] == {"rc": 0, "writers": ["second process"], "rows": 36}
    assert got["killed"] == {"rc": 0, "writers": ["second process", "here"], "rows": 36}
    # an output error here (exit 2) waits for the table being written: whole, not killed half-written
    assert got["full"] == {"rc": 2, "files": ["results.parquet", "study.json"]}


def test_no_fork_outside_linux(monkeypatch):
    from sweeps import forked

    monkeypatch.setattr(sys, "platform", "darwin")      # os.fork exists there, but is not used
    assert not forked.can_fork()
    assert forked.start(len, "abc") is None
