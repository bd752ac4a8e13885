"""The batch-system and Kubernetes recipes of docs/sweeps.md ("Running on a cluster of machines"), run
as far as this machine allows: the documented dask-jobqueue clusters must write the documented job
scripts, the worker line of those scripts must start a worker that joins a scheduler started as a
separate process and runs a study; the Kubernetes manifests must fit together, and their containers'
commands, run here as processes, must run a study.  Every wait is for an event, never for a time."""

from __future__ import annotations

import ast
import json
import re
import shlex
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import dask_jobqueue
import psutil
import pytest
import yaml

from sweeps import results
from sweeps.case import FmuBlob

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "sweeps.md"
DOC_ADDRESS = "tcp://10.1.2.3:39521"      # the scheduler address the documented job scripts show

STUDY = """
[study]
name = "recipe"
step_size = 0.002
duration = 0.2
[trajectory]
type = "sine"
duration = 0.2
[factors]
"platform.mass" = [40.0, 80.0]
"""


def section_blocks(title: str) -> list[tuple[str, str]]:
    """The fenced code blocks (language, text) of the docs section headed ``### title``."""
    text = DOC.read_text()
    start = text.index(f"### {title}\n")
    end = min(i for i in (text.find("\n## ", start), text.find("\n### ", start + 4), len(text)) if i >= 0)
    return re.findall(r"```(\w+)\n(.*?)```", text[start:end], flags=re.S)


def documented_cluster_kwargs() -> dict:
    """The keyword arguments of the ``SLURMCluster(...)`` call in the documented cluster.py."""
    (code,) = [t for lang, t in section_blocks("SLURM or PBS (dask-jobqueue)") if lang == "python"]
    calls = [n for n in ast.walk(ast.parse(code)) if isinstance(n, ast.Call)
             and getattr(n.func, "id", None) == "SLURMCluster"]
    assert len(calls) == 1
    return {kw.arg: ast.literal_eval(kw.value) for kw in calls[0].keywords}


def documented_job_script(directive: str) -> str:
    (script,) = [t for lang, t in section_blocks("SLURM or PBS (dask-jobqueue)")
                 if lang == "sh" and f"\n{directive} " in t]
    return script


def wait_for(predicate, what: str, proc: subprocess.Popen, bound_s: float = 120.0):
    """Poll ``predicate`` until true; a process that exits first, or a generous bound, fails the test."""
    t_end = time.monotonic() + bound_s
    while not predicate():
        if proc.poll() is not None:
            pytest.fail(f"{what}: the process exited with {proc.returncode}")
        if time.monotonic() > t_end:
            pytest.fail(f"{what}: not within {bound_s:g} s")
        time.sleep(0.05)


def stop(*procs: subprocess.Popen) -> None:
    for p in procs:
        if p.poll() is None:
            p.terminate()
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@pytest.fixture(scope="module")
def fmu(tmp_path_factory) -> Path:
    from pipelines.runner import ensure_fmu

    path = tmp_path_factory.mktemp("fmu") / "x.fmu"
    path.write_bytes(FmuBlob.read(ensure_fmu(None, lambda m: None)).data)
    return path


def start_scheduler(argv: list[str], file: Path) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wait_for(lambda: file.exists() and file.stat().st_size > 0, "dask scheduler", proc)
    return proc, json.loads(file.read_text())["address"]


def study_on(address: str, tmp_path: Path, fmu: Path, worker: subprocess.Popen) -> list[dict]:
    """Wait for the worker to join, run the two-case study through ``--scheduler address``; its table."""
    from distributed import Client

    with Client(address, timeout="30s") as client:
        client.wait_for_workers(1, timeout=120)
        info = list(client.scheduler_info(n_workers=-1)["workers"].values())
    path = tmp_path / "study.toml"
    path.write_text(textwrap.dedent(STUDY))
    proc = subprocess.run([sys.executable, "-m", "sweeps", str(path), "--scheduler", address, "--out",
                           str(tmp_path / "out"), "--fmu", str(fmu), "--crosscheck", "0", "-q"],
                          cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    table = results.read_parquet(tmp_path / "out" / "results.parquet")
    assert len(table) == 2 and all(r["ok"] for r in table)
    # every case ran in the started worker (with a nanny: its child process), not in the client
    pids = {str(p.pid) for p in [psutil.Process(worker.pid), *psutil.Process(worker.pid).children(recursive=True)]}
    assert {r["worker"].split(":")[1] for r in table} <= pids
    return info


@pytest.mark.parametrize(("cluster", "directive"), [("SLURMCluster", "#SBATCH"), ("PBSCluster", "#PBS")])
def test_the_documented_jobqueue_cluster_writes_the_documented_job_script(cluster, directive):
    cls = getattr(dask_jobqueue, cluster)
    with cls(**documented_cluster_kwargs(), scheduler_options={"dashboard_address": "127.0.0.1:0"}) as c:
        script, address = c.job_script(), c.scheduler_address
    assert address.startswith("tcp://") and address in script
    got = script.replace(address, DOC_ADDRESS).replace(sys.executable, "PYTHON")
    assert got.splitlines() == documented_job_script(directive).splitlines()


def test_the_job_scripts_worker_line_joins_a_separate_scheduler_and_runs_a_study(tmp_path, fmu):
    """The last line of the documented job scripts (the same for SLURM and PBS), run here as the job
    would run it, with the address of a `dask scheduler` started as a process of its own."""
    lines = {documented_job_script(d).strip().splitlines()[-1] for d in ("#SBATCH", "#PBS")}
    assert len(lines) == 1
    argv = shlex.split(lines.pop())
    assert argv[0] == "PYTHON" and DOC_ADDRESS in argv and argv[argv.index("--nthreads") + 1] == "1"
    file = tmp_path / "scheduler.json"
    scheduler, address = start_scheduler([sys.executable, "-m", "dask", "scheduler", "--scheduler-file", str(file),
                                          "--port", "0", "--no-dashboard"], file)
    worker = subprocess.Popen([sys.executable if a == "PYTHON" else address if a == DOC_ADDRESS else a for a in argv],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        (info,) = study_on(address, tmp_path, fmu, worker)
        assert info["nthreads"] == 1 and info["name"] == "dummy-name"
        assert info["memory_limit"] == int(1.86 * 2 ** 30)          # the job's --memory-limit 1.86GiB
    finally:
        stop(worker, scheduler)


def test_the_kubernetes_manifests_fit_together_and_their_commands_run_a_study(tmp_path, fmu):
    (manifests,) = [t for lang, t in section_blocks("Kubernetes") if lang == "yaml"]
    objs = {(o["kind"], o["metadata"]["name"]): o for o in yaml.safe_load_all(manifests)}
    assert set(objs) == {("Deployment", "stewart-scheduler"), ("Service", "stewart-scheduler"),
                         ("Deployment", "stewart-worker")}
    sched, service, workers = (objs["Deployment", "stewart-scheduler"], objs["Service", "stewart-scheduler"],
                               objs["Deployment", "stewart-worker"])
    for dep in (sched, workers):           # each deployment selects its own pods
        assert dep["spec"]["selector"]["matchLabels"] == dep["spec"]["template"]["metadata"]["labels"]
    (s_box,), (w_box,) = (d["spec"]["template"]["spec"]["containers"] for d in (sched, workers))
    assert service["spec"]["selector"] == sched["spec"]["template"]["metadata"]["labels"]
    assert s_box["image"] == w_box["image"]
    comm = next(p for p in service["spec"]["ports"] if p["name"] == "comm")
    s_args, w_args = s_box["args"], w_box["args"]
    assert str(comm["targetPort"]) == s_args[s_args.index("--port") + 1]
    assert {"containerPort": comm["targetPort"]} in s_box["ports"]
    assert w_args[0] == f"tcp://{service['metadata']['name']}:{comm['port']}"   # the service's DNS name and port
    assert w_args[w_args.index("--nthreads") + 1] == "1" and w_box["resources"]["limits"]["cpu"] == "1"
    assert s_box["command"] == ["dask", "scheduler"] and w_box["command"] == ["dask", "worker"]

    # the containers' commands as processes here: `dask` is the image's entry point of `python -m dask`;
    # the scheduler on a free port (8786 may be taken here) and writing its address, the worker given it
    file = tmp_path / "scheduler.json"
    argv = [sys.executable, "-m", "dask", *s_box["command"][1:], *s_args]
    argv[argv.index("--port") + 1] = "0"
    argv[argv.index("--dashboard-address") + 1] = "127.0.0.1:0"
    scheduler, address = start_scheduler([*argv, "--scheduler-file", str(file)], file)
    worker = subprocess.Popen([sys.executable, "-m", "dask", *w_box["command"][1:], address, *w_args[1:]],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        (info,) = study_on(address, tmp_path, fmu, worker)
        assert info["nthreads"] == 1 and info["memory_limit"] == 2 * 2 ** 30
    finally:
        stop(worker, scheduler)
