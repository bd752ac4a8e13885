"""Benchmark of ``stewart sweep``, measured side by side in one run:

    python benchmarks/bench_sweep.py                 # everything below, best of 3 rounds
    python benchmarks/bench_sweep.py --repeat 1 --json --memory-cases 10000
    python benchmarks/bench_sweep.py --parts payload --repeat 5   # only the payload commands

1. **The payload example** (``examples/sweep_payload.toml``, 36 cases), the whole command
   ``python -m sweeps examples/sweep_payload.toml --fresh -q`` as a user runs it (a fresh process:
   imports, study, table, PNGs, report; the project's bytecode cached, as in an installed package),
   three ways that take turns for ``--repeat`` rounds after a warm-up round; each figure is the best round:

   * **as filed**: the project at ``--old-rev`` (default ``c6e6d9a^``, the revision issue 18 was
     filed against: one FMU co-simulation per case on a local cluster, matplotlib plots), exported
     with ``git archive`` and its extensions built in a temporary directory;
   * **FMU engine**: today's ``--engine fmu --cases-per-task 1 --workers 2 --crosscheck 0`` (one FMU
     co-simulation per Dask task, as the issue describes the baseline);
   * **default**: the kernel engine; a study this small runs without Dask, in the command's process
     and a forked second one (which runs the cross-check's 2 cases on the FMU first), the charts
     drawn in a forked child while the table is written (docs/sweeps.md);
   * **floor**: Python's start, the default's imports and its exit, nothing else: what no change to the
     study can remove (and "10x of as filed", the issue's target, beside it).

   Then the cases alone on one running 2-worker cluster, FMU one per task against kernel batched
   (bitwise equal rows asserted, fronts included).
2. **Cases/s with 1 and 2 workers**: a sampled study of ``--cases`` cases (payload mass, centre of
   mass, move time; the example's 2 s p2p yaw move at h = 2 ms, 1000 steps a case), kernel engine,
   each worker warmed up first.  Scheduling, shipping the cases, the kernel, returning and persisting
   every row are in the figure.
3. **Planning 100,000 cases** (``load_study`` with its progress bar) in a fresh process, its wall
   time and peak RSS, for the p2p TOML trajectory and for the CSV trajectory ``examples/heave_yaw.csv``.
4. **The client's memory**: the whole command (``--workers 2``) on sampled studies of
   ``--memory-cases`` short cases (0.2 s, 100 steps), its peak RSS (the client process: planning,
   the local scheduler, the summaries, the table streamed from the case files, plots, report), and
   the memory per case beyond the smallest study.
5. **The workspace mode**: ``examples/workspace_reference.toml`` on 1 and 2 workers.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import platform
import re
import subprocess
import sys
import tarfile
import tempfile
import textwrap
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

SAMPLED = """
[study]
name = "bench"
design = "sampled"
samples = {n}
seed = 3
step_size = 0.002
[trajectory]
spec = "{repo}/examples/p2p_yaw.toml"
[factors]
"platform.mass" = {{ uniform = [30.0, 90.0] }}
"platform.com.z" = {{ uniform = [0.0, 0.2] }}
"trajectory.move" = [1.0, 1.5]
"""

PLAN_CSV = """
[study]
name = "plan_csv"
design = "sampled"
samples = {n}
step_size = 0.002
[trajectory]
spec = "{repo}/examples/heave_yaw.csv"
angles = "deg"
[factors]
"platform.mass" = {{ uniform = [30.0, 90.0] }}
"platform.com.z" = {{ uniform = [0.0, 0.2] }}
"""

MEMORY = """
[study]
name = "memory"
design = "sampled"
samples = {n}
seed = 5
step_size = 0.002
duration = 0.2
[trajectory]
spec = "{repo}/examples/p2p_yaw.toml"
move = 0.15
hold = 0.025
[factors]
"platform.mass" = {{ uniform = [30.0, 90.0] }}
"platform.com.z" = {{ uniform = [0.0, 0.2] }}
"""

#: The process's peak resident set (VmHWM of its own address space: getrusage's ru_maxrss would
#: start from the forking parent's, which is kept across exec).
PEAK_RSS = """
def peak_rss_MB():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
"""

COMMAND_CHILD = PEAK_RSS + """
import json, sys, time
if __name__ == "__main__":          # not again in a spawned worker
    t0 = time.perf_counter()
    from sweeps.cli import main
    rc = main(sys.argv[1:])
    print(json.dumps({"rc": rc, "wall_s": time.perf_counter() - t0, "peak_rss_MB": peak_rss_MB()}))
"""

#: The default command's imports and nothing else (its floor: Python's start, site, these modules).
FLOOR = ("import numpy, pyarrow.parquet, PIL.Image, PIL.ImageDraw, PIL.ImageFont, stewart_core, sweeps.cli, "
         "sweeps.design, sweeps.case, sweeps.cluster, sweeps.results, sweeps.metrics, sweeps.raster, sweeps.forked, "
         "pipelines.run_inputs, fmu.build; from pipelines.errors import exit_process; exit_process(0)")

PLAN_CHILD = PEAK_RSS + """
import json, sys, time
t0 = time.perf_counter()
from sweeps.design import load_study
study = load_study(sys.argv[1], progress=True)
wall = time.perf_counter() - t0
print(json.dumps({"cases": len(study.cases), "wall_s": wall, "peak_rss_MB": peak_rss_MB()}))
"""


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "?"


def plan(path: Path) -> dict:
    proc = subprocess.run([sys.executable, "-c", PLAN_CHILD, str(path)], cwd=REPO, capture_output=True, text=True,
                          check=True)
    out = json.loads(proc.stdout)
    out["progress_bar"] = "planning:" in proc.stderr            # tqdm's bar, drawn on stderr
    return out


def bytecode_env(tmp: Path) -> dict[str, str]:
    """The commands' environment: bytecode cached (under ``tmp``) as an installed package has it; a
    PYTHONDONTWRITEBYTECODE shell would compile every module of every run again (0.2 s here)."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONDONTWRITEBYTECODE", "PYTHONPATH")}
    env["PYTHONPYCACHEPREFIX"] = str(tmp / "pycache")
    return env


def old_tree(rev: str, dest: Path) -> Path:
    """The project at ``rev`` (git archive), its C extensions built in place."""
    data = subprocess.run(["git", "archive", rev], cwd=REPO, capture_output=True, check=True).stdout
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(dest, filter="data")
    subprocess.run([sys.executable, "setup.py", "-q", "build_ext", "--inplace"], cwd=dest, check=True,
                   capture_output=True)
    return dest


#: Pause before each timed command [s]: the previous command's exiting processes (a Dask cluster's
#: workers and nanny, which outlive the client's exit for a moment) would otherwise share the cores
#: with the next command.
SETTLE_S = 1.0


def timed(cmd: list[str], cwd: Path, env: dict[str, str]) -> float:
    time.sleep(SETTLE_S)
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=cwd, env=env, check=True)
    return time.perf_counter() - t0


def comparable(row: dict) -> dict:
    from sweeps.case import RUN_COLUMNS

    return {k: "nan" if isinstance(v, float) and v != v else v for k, v in row.items() if k not in RUN_COLUMNS}


def cases_alone(connect, run_cases, payload, blob, tmp: Path, out: dict, keep) -> None:
    """The payload's cases on one running 2-worker cluster: FMU one per task against kernel batched."""
    with connect(None, 2) as client:
        run_cases(client, payload, blob, tmp / "warm", fresh=True, engine="fmu")   # extract, load, import
        before = run_cases(client, payload, blob, tmp / "fmu", fresh=True, engine="fmu", cases_per_task=1)
        now = run_cases(client, payload, blob, tmp / "kernel", fresh=True)
        assert [comparable(r) for r in before.full_rows()] == [comparable(r) for r in now.full_rows()]
        keep("payload fmu, 1 case/task", before.wall_s)
        keep("payload kernel, batched", now.wall_s)
        out["payload_tasks"] = {"fmu": before.tasks, "kernel": now.tasks}


def results(out: dict, best: dict[str, float], ways: dict, payload, args, ws) -> None:
    """The best rounds' figures into ``out``."""
    if ways:
        out["payload command"] = {k: best[f"command {k}"] for k in ways}
        out["payload command study phase"] = {k: best[f"command {k} study"] for k in ways
                                              if f"command {k} study" in best}
        out["payload command speedup"] = {k: best[f"command {k}"] / best["command default"] for k in ways
                                          if k not in ("default", "floor")}
        out["payload"] = {"cases": len(payload.cases), "fmu_1_per_task_s": best["payload fmu, 1 case/task"],
                          "kernel_batched_s": best["payload kernel, batched"]}
        out["payload"]["speedup"] = out["payload"]["fmu_1_per_task_s"] / out["payload"]["kernel_batched_s"]
    for n in (1, 2):
        if f"{n} worker(s)" in best:
            out[f"{n} worker(s)"] = {"cases": args.cases, "wall_s": best[f"{n} worker(s)"],
                                     "cases_per_s": args.cases / best[f"{n} worker(s)"]}
        if f"workspace {n} worker(s)" in best:
            wall = best[f"workspace {n} worker(s)"]
            out[f"workspace {n} worker(s)"] = {"poses": ws.n_poses, "wall_s": wall, "poses_per_s": ws.n_poses / wall}
    if "2 worker(s)" in out:
        out["scaling_2_over_1"] = out["2 worker(s)"]["cases_per_s"] / out["1 worker(s)"]["cases_per_s"]


def client_memory(args, tmp: Path, env: dict[str, str], blob_path: Path) -> list[dict]:
    """Peak RSS of the whole command's process on studies of ``--memory-cases`` short cases."""
    memory: list[dict] = []
    for n in (int(x) for x in args.memory_cases.split(",") if x.strip()):
        path = tmp / f"memory{n}.toml"
        path.write_text(textwrap.dedent(MEMORY.format(n=n, repo=REPO)))
        proc = subprocess.run([sys.executable, "-c", COMMAND_CHILD, str(path), "--workers", "2", "-q",
                               "--crosscheck", "0", "--fmu", str(blob_path), "--out", str(tmp / f"mem{n}")],
                              cwd=REPO, env=env, capture_output=True, text=True, check=True)
        r = json.loads(proc.stdout.strip().splitlines()[-1])
        assert r["rc"] == 0, proc.stderr
        memory.append({"cases": n, **r, "MB_per_case": r["peak_rss_MB"] / n})
    for r in memory[1:]:
        r["MB_per_case_beyond_smallest"] = (r["peak_rss_MB"] - memory[0]["peak_rss_MB"]) / (r["cases"] -
                                                                                            memory[0]["cases"])
    return memory


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", type=int, default=2000, help="cases of the cases/s study")
    ap.add_argument("--plan", type=int, default=100_000, help="cases of the planning figure")
    ap.add_argument("--memory-cases", default="10000,100000", help="cases of the client-memory studies (comma list)")
    ap.add_argument("--old-rev", default="c6e6d9a^", help="the revision 'as filed' ('' to skip it)")
    ap.add_argument("--repeat", type=int, default=3, help="rounds; each figure is the best of them")
    ap.add_argument("--parts", default="payload,cases,planning,memory,workspace",
                    help="what to measure (comma list of payload, cases, planning, memory, workspace)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    parts = set(args.parts.split(","))

    from pipelines.runner import ensure_fmu
    from sweeps.case import FmuBlob
    from sweeps.cluster import connect, run_cases
    from sweeps.design import load_study
    from sweeps.workspace import load_workspace, run_workspace

    blob_path = ensure_fmu(None, lambda m: print(m, file=sys.stderr))
    blob = FmuBlob.read(blob_path)
    out: dict = {"machine": {"cpus": os.cpu_count(), "cpu": cpu_model(), "python": sys.version.split()[0],
                             "system": platform.platform(), "load_avg_1min": os.getloadavg()[0]}}
    best: dict[str, float] = {}

    def keep(key: str, wall: float) -> None:
        best[key] = min(best.get(key, float("inf")), wall)

    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        env = bytecode_env(tmp)
        payload = load_study(REPO / "examples" / "sweep_payload.toml")
        sampled_file = tmp / "sampled.toml"
        sampled_file.write_text(textwrap.dedent(SAMPLED.format(n=args.cases, repo=REPO)))
        sampled = load_study(sampled_file)
        ws = load_workspace(REPO / "examples" / "workspace_reference.toml")
        example = ["examples/sweep_payload.toml", "--fresh", "-q"]
        ways = {"fmu": (REPO, [sys.executable, "-m", "sweeps", *example, "--fmu", str(blob_path), "--out",
                               str(tmp / "cmd_fmu"), "--engine", "fmu", "--cases-per-task", "1", "--workers", "2",
                               "--crosscheck", "0"]),
                # as a user runs it: the project's FMU (built by the warm-up round if stale), not --fmu,
                # whose user-given file the command must first check with fmpy
                "default": (REPO, [sys.executable, "-m", "sweeps", *example, "--out", str(tmp / "cmd")]),
                # what no change to the study can remove: Python's start and the default's imports
                "floor": (REPO, [sys.executable, "-c", FLOOR])}
        if "payload" not in parts:
            ways = {}
        elif args.old_rev:
            old = old_tree(args.old_rev, tmp / "old")
            # the old tree builds its own FMU in the warm-up round (fmu/build of that tree)
            ways = {"as filed": (old, [sys.executable, "-m", "sweeps", *example, "--out", str(tmp / "cmd_old")]),
                    **ways}
        for cwd, cmd in ways.values():                 # warm-up: bytecode, the old tree's FMU, the page cache
            subprocess.run(cmd, cwd=cwd, env=env, check=True)
        for _round in range(args.repeat):
            for key, (cwd, cmd) in ways.items():
                keep(f"command {key}", timed(cmd, cwd, env))
                if "--out" not in cmd:
                    continue
                # the study phase (cluster start, cases, cross-check; not imports and plots), from the report
                report = (Path(cmd[cmd.index("--out") + 1]) / "report.md").read_text()
                found = re.search(r"This run: .*? in ([0-9.]+) s \(", report)
                if found:
                    keep(f"command {key} study", float(found.group(1)))
            if "payload" in parts:
                cases_alone(connect, run_cases, payload, blob, tmp, out, keep)
            for n in (1, 2) if parts & {"cases", "workspace"} else ():
                with connect(None, n) as client:
                    run_cases(client, payload, blob, tmp / "warm", fresh=True)                 # imports
                    if "cases" in parts:
                        run = run_cases(client, sampled, blob, tmp / f"s{n}", fresh=True)
                        assert run.evaluated == args.cases and run.failed == 0
                        keep(f"{n} worker(s)", run.wall_s)
                    if "workspace" in parts:
                        run_workspace(client, ws)
                        keep(f"workspace {n} worker(s)", run_workspace(client, ws).wall_s)
        results(out, best, ways, payload, args, ws)
        if "planning" in parts:
            plan_p2p = tmp / "plan.toml"
            plan_p2p.write_text(textwrap.dedent(SAMPLED.format(n=args.plan, repo=REPO)).replace(
                '"trajectory.move" = [1.0, 1.5]', '"trajectory.move" = { uniform = [1.0, 2.0] }'))
            plan_csv = tmp / "plan_csv.toml"
            plan_csv.write_text(textwrap.dedent(PLAN_CSV.format(n=args.plan, repo=REPO)))
            out["planning p2p"] = min((plan(plan_p2p) for _ in range(args.repeat)), key=lambda r: r["wall_s"])
            out["planning csv"] = min((plan(plan_csv) for _ in range(args.repeat)), key=lambda r: r["wall_s"])
        if "memory" in parts:
            out["client memory"] = client_memory(args, tmp, env, blob_path)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    m = out["machine"]
    print(f"machine: {m['cpus']} CPUs ({m['cpu']}), {m['system']}, Python {m['python']}, "
          f"load average {m['load_avg_1min']:.2f} at start")
    if "payload command" in out:
        pc, ph, sp = out["payload command"], out["payload command study phase"], out["payload command speedup"]
        print("payload example, the whole command (best of the rounds):")
        labels = {"as filed": f"as filed ({args.old_rev}: FMU per case, matplotlib)",
                  "fmu": "--engine fmu, 1 case/task, 2 workers", "default": "default (kernel)",
                  "floor": "floor: Python's start + the default's imports"}
        for key, wall in pc.items():
            ratio = f"  default is {sp[key]:.1f}x faster" if key in sp else ""
            phase = f"  (study phase {ph[key]:.2f} s)" if key in ph else ""
            print(f"  {labels[key]:<48} {wall:6.2f} s{phase}{ratio}")
        if "as filed" in pc:
            print(f"  10x of as filed would be {pc['as filed'] / 10:.2f} s")
        p = out["payload"]
        print(f"  the cases alone on a running 2-worker cluster ({p['cases']} cases): FMU 1 case/task "
              f"{p['fmu_1_per_task_s']:.2f} s ({out['payload_tasks']['fmu']} tasks), kernel batched "
              f"{p['kernel_batched_s']:.3f} s ({out['payload_tasks']['kernel']} tasks): {p['speedup']:.1f}x")
    if "1 worker(s)" in out:
        print(f"sampled study, {args.cases} cases x 1000 steps, kernel engine:")
        for n in (1, 2):
            r = out[f"{n} worker(s)"]
            print(f"  {n} worker(s) {r['wall_s']:7.2f} s  {r['cases_per_s']:8.1f} cases/s")
        print(f"  scaling 2 workers / 1 worker: {out['scaling_2_over_1']:.2f}x")
    for key in ("planning p2p", "planning csv"):
        if key in out:
            r = out[key]
            print(f"{key}: {r['cases']} cases in {r['wall_s']:.2f} s, peak RSS {r['peak_rss_MB']:.0f} MB, "
                  f"progress bar {'shown' if r['progress_bar'] else 'MISSING'}")
    for r in out.get("client memory", []):
        beyond = (f", {1024 * r['MB_per_case_beyond_smallest']:.2f} KB per case beyond the smallest"
                  if "MB_per_case_beyond_smallest" in r else "")
        print(f"client memory, {r['cases']} cases x 100 steps on 2 workers: peak RSS {r['peak_rss_MB']:.0f} MB "
              f"({r['MB_per_case']:.4f} MB per case{beyond}), {r['wall_s']:.1f} s")
    for n in (1, 2):
        if f"workspace {n} worker(s)" in out:
            r = out[f"workspace {n} worker(s)"]
            print(f"workspace ({r['poses']} poses), {n} worker(s): {r['wall_s']:.2f} s, "
                  f"{r['poses_per_s']:,.0f} poses/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
