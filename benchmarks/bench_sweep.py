"""Benchmark of ``stewart sweep``, measured side by side in one run:

    python benchmarks/bench_sweep.py                 # everything below, best of 3 rounds
    python benchmarks/bench_sweep.py --repeat 1 --json

1. **The payload example** (``examples/sweep_payload.toml``, 36 cases), the whole command
   ``python -m sweeps examples/sweep_payload.toml --fresh -q`` as a user runs it: as before the kernel
   engine (``--engine fmu --cases-per-task 1 --workers 2 --crosscheck 0``: a local cluster of 2
   workers, one FMU co-simulation per Dask task) against the default (kernel engine; a study this
   small runs in the command's process, cross-check of 2 cases on the FMU included).  Then the cases
   alone on one running 2-worker cluster, FMU one per task against kernel batched (bitwise equal rows
   asserted).  They take turns for ``--repeat`` rounds; each figure is the best round.
2. **Cases/s with 1 and 2 workers**: a sampled study of ``--cases`` cases (payload mass, centre of
   mass, move time; the example's 2 s p2p yaw move at h = 2 ms, 1000 steps a case), kernel engine,
   each worker warmed up first.  Scheduling, shipping the cases, the kernel, returning and persisting
   every row are in the figure.
3. **Planning 100,000 cases** (``load_study``: drawing, case ids, validation) in a fresh process,
   its wall time and peak RSS, for the p2p TOML trajectory and for the CSV trajectory
   ``examples/heave_yaw.csv``.
4. **The workspace mode**: ``examples/workspace_reference.toml`` on 1 and 2 workers.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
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

PLAN_CHILD = """
import json, resource, sys, time
t0 = time.perf_counter()
from sweeps.design import load_study
study = load_study(sys.argv[1])
wall = time.perf_counter() - t0
print(json.dumps({"cases": len(study.cases), "wall_s": wall,
                  "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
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
    return json.loads(proc.stdout)


def comparable(row: dict) -> dict:
    from sweeps.case import RUN_COLUMNS

    return {k: "nan" if isinstance(v, float) and v != v else v for k, v in row.items() if k not in RUN_COLUMNS}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", type=int, default=2000, help="cases of the cases/s study")
    ap.add_argument("--plan", type=int, default=100_000, help="cases of the planning figure")
    ap.add_argument("--repeat", type=int, default=3, help="rounds; each figure is the best of them")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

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
        payload = load_study(REPO / "examples" / "sweep_payload.toml")
        sampled_file = tmp / "sampled.toml"
        sampled_file.write_text(textwrap.dedent(SAMPLED.format(n=args.cases, repo=REPO)))
        sampled = load_study(sampled_file)
        ws = load_workspace(REPO / "examples" / "workspace_reference.toml")
        command = [sys.executable, "-m", "sweeps", str(REPO / "examples" / "sweep_payload.toml"), "--fresh", "-q",
                   "--fmu", str(blob_path)]
        before_cmd = [*command, "--out", str(tmp / "cmd_fmu"), "--engine", "fmu", "--cases-per-task", "1",
                      "--workers", "2", "--crosscheck", "0"]
        for _round in range(args.repeat):
            for key, cmd in (("command fmu", before_cmd), ("command default", [*command, "--out", str(tmp / "cmd")])):
                t0 = time.perf_counter()
                subprocess.run(cmd, cwd=REPO, check=True)
                keep(key, time.perf_counter() - t0)
                # the study phase (cluster start, cases, cross-check; not imports and plots), from the report
                report = (Path(cmd[cmd.index("--out") + 1]) / "report.md").read_text()
                keep(f"{key} study", float(re.search(r"This run: .*? in ([0-9.]+) s \(", report).group(1)))
            with connect(None, 2) as client:
                run_cases(client, payload, blob, tmp / "warm", fresh=True, engine="fmu")   # extract, load, import
                before = run_cases(client, payload, blob, tmp / "fmu", fresh=True, engine="fmu", cases_per_task=1)
                now = run_cases(client, payload, blob, tmp / "kernel", fresh=True)
                assert [comparable(r) for r in before.rows] == [comparable(r) for r in now.rows]
                keep("payload fmu, 1 case/task", before.wall_s)
                keep("payload kernel, batched", now.wall_s)
                out["payload_tasks"] = {"fmu": before.tasks, "kernel": now.tasks}
            for n in (1, 2):
                with connect(None, n) as client:
                    run_cases(client, payload, blob, tmp / "warm", fresh=True)                 # imports
                    run = run_cases(client, sampled, blob, tmp / f"s{n}", fresh=True)
                    assert run.evaluated == args.cases and run.failed == 0
                    keep(f"{n} worker(s)", run.wall_s)
                    run_workspace(client, ws)
                    keep(f"workspace {n} worker(s)", run_workspace(client, ws).wall_s)
        out["payload command"] = {"before_s": best["command fmu"], "default_s": best["command default"],
                                  "speedup": best["command fmu"] / best["command default"],
                                  "study_before_s": best["command fmu study"],
                                  "study_default_s": best["command default study"],
                                  "study_speedup": best["command fmu study"] / best["command default study"]}
        out["payload"] = {"cases": len(payload.cases), "fmu_1_per_task_s": best["payload fmu, 1 case/task"],
                          "kernel_batched_s": best["payload kernel, batched"]}
        out["payload"]["speedup"] = out["payload"]["fmu_1_per_task_s"] / out["payload"]["kernel_batched_s"]
        for n in (1, 2):
            out[f"{n} worker(s)"] = {"cases": args.cases, "wall_s": best[f"{n} worker(s)"],
                                     "cases_per_s": args.cases / best[f"{n} worker(s)"]}
            wall = best[f"workspace {n} worker(s)"]
            out[f"workspace {n} worker(s)"] = {"poses": ws.n_poses, "wall_s": wall, "poses_per_s": ws.n_poses / wall}
        out["scaling_2_over_1"] = out["2 worker(s)"]["cases_per_s"] / out["1 worker(s)"]["cases_per_s"]
        plan_p2p = tmp / "plan.toml"
        plan_p2p.write_text(textwrap.dedent(SAMPLED.format(n=args.plan, repo=REPO))
                            .replace('"trajectory.move" = [1.0, 1.5]', '"trajectory.move" = { uniform = [1.0, 2.0] }'))
        plan_csv = tmp / "plan_csv.toml"
        plan_csv.write_text(textwrap.dedent(PLAN_CSV.format(n=args.plan, repo=REPO)))
        out["planning p2p"] = min((plan(plan_p2p) for _ in range(args.repeat)), key=lambda r: r["wall_s"])
        out["planning csv"] = min((plan(plan_csv) for _ in range(args.repeat)), key=lambda r: r["wall_s"])
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    m = out["machine"]
    print(f"machine: {m['cpus']} CPUs ({m['cpu']}), {m['system']}, Python {m['python']}, "
          f"load average {m['load_avg_1min']:.2f} at start")
    pc = out["payload command"]
    print(f"payload example, the whole command: before (FMU, 2 workers, 1 case/task) {pc['before_s']:.2f} s, "
          f"default {pc['default_s']:.2f} s: {pc['speedup']:.1f}x; its study phase (cluster start, cases, "
          f"cross-check) {pc['study_before_s']:.2f} s vs {pc['study_default_s']:.2f} s: {pc['study_speedup']:.1f}x")
    p = out["payload"]
    print(f"  the cases alone on a running 2-worker cluster ({p['cases']} cases): FMU 1 case/task "
          f"{p['fmu_1_per_task_s']:.2f} s "
          f"({out['payload_tasks']['fmu']} tasks), kernel batched {p['kernel_batched_s']:.3f} s "
          f"({out['payload_tasks']['kernel']} tasks): {p['speedup']:.1f}x")
    print(f"sampled study, {args.cases} cases x 1000 steps, kernel engine:")
    for n in (1, 2):
        r = out[f"{n} worker(s)"]
        print(f"  {n} worker(s) {r['wall_s']:7.2f} s  {r['cases_per_s']:8.1f} cases/s")
    print(f"  scaling 2 workers / 1 worker: {out['scaling_2_over_1']:.2f}x")
    for key in ("planning p2p", "planning csv"):
        r = out[key]
        print(f"{key}: {r['cases']} cases in {r['wall_s']:.2f} s, peak RSS {r['peak_rss_MB']:.0f} MB")
    for n in (1, 2):
        r = out[f"workspace {n} worker(s)"]
        print(f"workspace ({r['poses']} poses), {n} worker(s): {r['wall_s']:.2f} s, {r['poses_per_s']:,.0f} poses/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
