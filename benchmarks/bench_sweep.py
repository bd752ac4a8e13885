"""Benchmark of ``stewart sweep``: cases/s with 1 and 2 Dask workers (and the scaling ratio), measured
side by side in one run, and poses/s of the workspace mode.

    python benchmarks/bench_sweep.py                 # 24 cases of 5 s at 1 kHz; the example workspace; best of 3
    python benchmarks/bench_sweep.py --cases 48 --duration 10 --json

Study: the ``sine`` trajectory on the reference platform, ``platform.mass`` swept over ``--cases``
levels, h = 1 ms.  Each round starts a ``LocalCluster`` of 1, then of 2 worker processes; a warm-up
case per worker (extracting and loading the FMU) is run first and not timed, so the figure is the
steady-state throughput: scheduling, shipping the case, stepping the FMU, returning and persisting
the row.  The configurations take turns for ``--repeat`` rounds and each figure is the best round
(on a shared machine the other load then hits every configuration alike).
``in-process`` is the same cases run by a plain loop over
``sweeps.case.run_case`` (no Dask), the ceiling of one worker.  The workspace figure is
``examples/workspace_reference.toml`` (93,025 poses, 20 kernel evaluations each) on 1 and 2 workers.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import textwrap
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def study_file(folder: Path, cases: int, duration: float) -> Path:
    path = folder / "bench.toml"
    path.write_text(textwrap.dedent(f"""
        [study]
        name = "bench"
        step_size = 0.001
        duration = {duration}
        [trajectory]
        type = "sine"
        duration = {duration}
        [factors]
        "platform.mass" = {{ from = 30.0, to = 90.0, num = {cases} }}
        """))
    return path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", type=int, default=24)
    ap.add_argument("--duration", type=float, default=5.0, help="simulated seconds per case (h = 1 ms)")
    ap.add_argument("--repeat", type=int, default=3, help="rounds; each figure is the best of them")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    from pipelines.runner import ensure_fmu
    from sweeps.case import FmuBlob, run_case
    from sweeps.cluster import connect, run_cases
    from sweeps.design import load_study
    from sweeps.workspace import load_workspace, run_workspace

    blob = FmuBlob.read(ensure_fmu(None, lambda m: print(m, file=sys.stderr)))
    out: dict = {"machine": {"cpus": os.cpu_count(), "machine": platform.machine(), "python": sys.version.split()[0],
                             "system": platform.platform(), "load_avg_1min": os.getloadavg()[0]},
                 "cases": args.cases, "steps_per_case": int(round(args.duration / 1e-3))}
    with tempfile.TemporaryDirectory() as tmp:
        study = load_study(study_file(Path(tmp), args.cases, args.duration))
        ws = load_workspace(REPO / "examples" / "workspace_reference.toml")
        out["evaluations_per_pose"] = ws.n_motions
        run_case(study.cases[0], blob)
        best: dict[str, float] = {}

        def keep(key: str, wall: float) -> None:
            best[key] = min(best.get(key, float("inf")), wall)

        # the configurations take turns, best of --repeat each: the machine's other load hits them alike;
        # one cluster at a time (an idle cluster still costs a few % of a core)
        for _round in range(args.repeat):
            t0 = time.perf_counter()
            for c in study.cases:
                row = run_case(c, blob)
                assert row["ok"], row["error"]
            keep("in-process", time.perf_counter() - t0)
            for n in (1, 2):
                with connect(None, n) as client:
                    client.gather([client.submit(run_case, study.cases[0], blob, None, pure=False, workers=[w])
                                   for w in client.scheduler_info()["workers"]])   # warm-up: extract, load
                    run_workspace(client, ws)                                   # warm-up: imports
                    run = run_cases(client, study, blob, Path(tmp) / f"out{n}", fresh=True)
                    assert run.evaluated == args.cases and run.failed == 0
                    keep(f"{n} worker(s)", run.wall_s)
                    keep(f"workspace {n} worker(s)", run_workspace(client, ws).wall_s)
        for key in ("in-process", "1 worker(s)", "2 worker(s)"):
            out[key] = {"wall_s": best[key], "cases_per_s": args.cases / best[key]}
        for n in (1, 2):
            wall = best[f"workspace {n} worker(s)"]
            out[f"workspace {n} worker(s)"] = {"poses": ws.n_poses, "wall_s": wall, "poses_per_s": ws.n_poses / wall}
    out["scaling_2_over_1"] = out["2 worker(s)"]["cases_per_s"] / out["1 worker(s)"]["cases_per_s"]
    out["workspace_scaling_2_over_1"] = (out["workspace 2 worker(s)"]["poses_per_s"]
                                         / out["workspace 1 worker(s)"]["poses_per_s"])
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    m = out["machine"]
    print(f"machine: {m['cpus']} CPUs ({m['machine']}), {m['system']}, Python {m['python']}, "
          f"load average {m['load_avg_1min']:.2f} at start")
    print(f"study: {args.cases} cases x {out['steps_per_case']} steps (sine, reference platform, h = 1 ms)")
    for key in ("in-process", "1 worker(s)", "2 worker(s)"):
        r = out[key]
        print(f"  {key:<14} {r['wall_s']:7.2f} s  {r['cases_per_s']:7.2f} cases/s  "
              f"{r['cases_per_s'] * out['steps_per_case']:>10,.0f} steps/s")
    print(f"  scaling 2 workers / 1 worker: {out['scaling_2_over_1']:.2f}x")
    for n in (1, 2):
        r = out[f"workspace {n} worker(s)"]
        print(f"workspace ({r['poses']} poses x {out['evaluations_per_pose']} evaluations), {n} worker(s): "
              f"{r['wall_s']:.2f} s, {r['poses_per_s']:,.0f} poses/s")
    print(f"  workspace scaling 2 / 1: {out['workspace_scaling_2_over_1']:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
