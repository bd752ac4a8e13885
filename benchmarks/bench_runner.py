"""Benchmark of the runner: steps/s of the FMU alone and with each sink, measured side by side.

    python benchmarks/bench_runner.py             # 10,000 steps at 1 kHz: FMU only, +mcap, +rrd, both
    python benchmarks/bench_runner.py --million   # also 1,000,000 steps with both sinks: peak RSS

Printed: the wall time of each case (best of --repeat), the ratio both sinks / FMU only of the
best runs and the median of that ratio round by round (target: both <= 1.5x), the runner's own
CPU time per step, and the log writers' CPU time per step of each case (user + system CPU of the
forked log-writer processes, one per sink, which serve one run after another: psutil on the live
ones plus getrusage(RUSAGE_CHILDREN) for ended ones, around the run, divided by the steps).  The
cases take turns, and a warm-up run first forks the writers and imports their libraries (~0.5 s,
once per process), as any process doing more than one run has.

Each case is a full ``pipelines.runner.run`` (FMU instantiation, stepping, encoding, flushing and
finalising the files) of the ``sine`` trajectory on the reference platform, timed wall-clock; the
FMU is built beforehand so no case pays for a build.  Target: both sinks <= 1.5x the FMU-only
run.  ``--million`` samples the process's RSS (psutil) every 0.2 s during the long run; with
streaming sinks it stays flat instead of growing with the run.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import tempfile
import threading
import time
from pathlib import Path

import psutil

from pipelines.runner import RunConfig, ensure_fmu, run

CASES = (("FMU only", ()), ("+mcap", ("mcap",)), ("+rrd", ("rrd",)), ("both", ("mcap", "rrd")))


def children_cpu_s() -> float:
    """User + system CPU [s] of this process's children: the ones that ended (getrusage) and the
    live ones (the log writers, which serve one run after another, psutil)."""
    ended = resource.getrusage(resource.RUSAGE_CHILDREN)
    live = 0.0
    for child in psutil.Process().children(recursive=True):
        try:
            t = child.cpu_times()
            live += t.user + t.system
        except psutil.NoSuchProcess:
            pass
    return ended.ru_utime + ended.ru_stime + live


def one_run(sinks: tuple[str, ...], steps: int, out: Path, fmu: Path) -> dict:
    cfg = RunConfig(trajectory="sine", traj_options={"duration": str(steps * 1e-3)}, step_size=1e-3,
                    out_dir=out, sinks=sinks, quiet=True, progress=False, fmu_path=fmu)
    before = children_cpu_s()
    self_before = time.process_time()
    t0 = time.perf_counter()
    result = run(cfg)
    wall = time.perf_counter() - t0
    runner_cpu = time.process_time() - self_before
    writer_cpu = children_cpu_s() - before
    assert result.steps == steps, result.steps
    return {"steps": steps, "wall_s": wall, "steps_per_s": steps / wall,
            "writer_cpu_us_per_step": writer_cpu / steps * 1e6, "runner_cpu_us_per_step": runner_cpu / steps * 1e6,
            "bytes": {k: p.stat().st_size for k, p in result.files.items() if p.exists()}}


def peak_rss_during(fn) -> tuple[object, int, list[int]]:
    proc = psutil.Process()
    samples: list[int] = []
    done = threading.Event()

    def sample() -> None:
        while not done.is_set():
            rss = proc.memory_info().rss
            for child in proc.children(recursive=True):   # the log-writer processes
                try:
                    rss += child.memory_info().rss
                except psutil.NoSuchProcess:
                    pass
            samples.append(rss)
            done.wait(0.2)

    th = threading.Thread(target=sample, daemon=True)
    th.start()
    try:
        out = fn()
    finally:
        done.set()
        th.join()
    return out, max(samples), samples


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=10_000)
    ap.add_argument("--repeat", type=int, default=15, help="runs per case (in turns); the best is reported")
    ap.add_argument("--million", action="store_true", help="also run 1,000,000 steps and report peak RSS")
    ap.add_argument("--json", type=Path, default=None, help="write the figures to this file")
    args = ap.parse_args()
    fmu = ensure_fmu(None, lambda m: print(m, file=sys.stderr))
    report: dict = {"steps": args.steps, "cases": {}}
    with tempfile.TemporaryDirectory(prefix="stewart_bench_") as tmp:
        one_run(("mcap", "rrd"), 500, Path(tmp) / "warmup", fmu)   # imports, page cache
        print(f"{args.steps} steps at 1 kHz (best of {args.repeat}):")
        print(f"{'case':<10} {'wall [s]':>9} {'steps/s':>9} {'runner CPU [us/step]':>21} "
              f"{'log writers CPU [us/step]':>26}")
        # the cases take turns (round after round), so a machine that slows down or speeds up
        # during the benchmark affects every case alike
        runs: dict[str, list[dict]] = {name: [] for name, _ in CASES}
        for i in range(args.repeat):
            for name, sinks in CASES:
                runs[name].append(one_run(sinks, args.steps, Path(tmp) / f"{name}-{i}", fmu))
        for name, sinks in CASES:
            best = min(runs[name], key=lambda r: r["wall_s"])
            report["cases"][name] = best
            cpu = f"{best['writer_cpu_us_per_step']:.1f}" if sinks else "-"
            print(f"{name:<10} {best['wall_s']:>9.3f} {best['steps_per_s']:>9.0f} "
                  f"{best['runner_cpu_us_per_step']:>21.1f} {cpu:>26}")
        ratio = report["cases"]["both"]["wall_s"] / report["cases"]["FMU only"]["wall_s"]
        # the same ratio round by round (the two runs of a round are seconds apart): its median
        # does not depend on one lucky run of either case
        per_round = sorted(b["wall_s"] / f["wall_s"] for b, f in zip(runs["both"], runs["FMU only"], strict=True))
        median = per_round[len(per_round) // 2] if len(per_round) % 2 else \
            (per_round[len(per_round) // 2 - 1] + per_round[len(per_round) // 2]) / 2
        report["ratio_both_to_fmu_only"] = ratio
        report["ratio_per_round"] = {"median": median, "min": per_round[0], "max": per_round[-1]}
        ok = ratio <= 1.5 and median <= 1.5
        print(f"both sinks / FMU only = {ratio:.2f}x of the best runs, {median:.2f}x median of the rounds "
              f"({per_round[0]:.2f}-{per_round[-1]:.2f}x) (target <= 1.5x, both) -> {'PASS' if ok else 'FAIL'}")
        if args.million:
            n = 1_000_000
            rss0 = psutil.Process().memory_info().rss
            res, peak, samples = peak_rss_during(lambda: one_run(("mcap", "rrd"), n, Path(tmp) / "million", fmu))
            early = max(samples[: max(1, len(samples) // 10)])
            report["million"] = {**res, "rss_before_MiB": rss0 / 2**20, "peak_rss_MiB": peak / 2**20,
                                 "peak_rss_first_10pct_MiB": early / 2**20}
            print(f"1,000,000 steps, both sinks: {res['wall_s']:.1f} s ({res['steps_per_s']:.0f} steps/s); "
                  f"RSS (runner + log writers) before {rss0 / 2**20:.0f} MiB, "
                  f"peak in the first 10% {early / 2**20:.0f} MiB, "
                  f"peak overall {peak / 2**20:.0f} MiB; files "
                  + ", ".join(f"{k} {v / 2**20:.0f} MiB" for k, v in res["bytes"].items()))
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
