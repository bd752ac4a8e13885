"""Benchmark of the closed loop (issue 23): communication steps per second of the 4-FMU system
(pose source, inverse dynamics, controller, plant) on libcosim and on Ecos, side by side in one run.

    python benchmarks/bench_system.py [--steps 6000] [--repeat 5]

Both engines load the same SSP package (systems.build.write_package of the shipped loop: the
reference platform, the point-to-point move, h = 0.5 ms) and run ``--steps`` fixed steps, without
recording (``systems.engines.run_system(record=False)``: the engine and the FMUs only), then with
the recording a ``stewart system run`` does.  The engines alternate within each repetition, so they
see the same machine load; the figures are the best of the repetitions, with the median beside.
Prints steps per second per engine and the libcosim / Ecos ratio.  No target: docs/system.md.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from systems.build import ensure_fmus, shipped_loop, write_package  # noqa: E402
from systems.engines import ENGINES, run_system  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=6000, help="communication steps per run (default 6000: the 3 s move)")
    ap.add_argument("--repeat", type=int, default=5, help="repetitions (default 5)")
    args = ap.parse_args(argv)
    loop = shipped_loop()
    fmus = ensure_fmus(log=lambda m: print(m, file=sys.stderr))
    stop = args.steps * loop.step_s
    with tempfile.TemporaryDirectory(prefix="bench-system-") as tmp:
        package = write_package(loop, fmus, Path(tmp) / "closed_loop.ssp")
        times = {(e, rec): [] for e in ENGINES for rec in (False, True)}
        for e in ENGINES:                                  # warm-up: FMU extraction, library loading
            run_system(package, e, stop_s=10 * loop.step_s, record=False)
        for _ in range(args.repeat):
            for rec in (False, True):
                for e in ENGINES:
                    t0 = time.perf_counter()
                    out = run_system(package, e, stop_s=stop, record=rec)
                    times[(e, rec)].append(time.perf_counter() - t0)
                    steps = out if not rec else out.n - 1
                    assert steps == args.steps, (e, rec, steps)
    print(f"closed loop, 4 FMUs, {args.steps} steps of {loop.step_s * 1e3:g} ms, best (median) of {args.repeat}; "
          f"{platform.processor() or platform.machine()}, Python {platform.python_version()}")
    print(f"{'engine':10} {'recording':10} {'steps/s':>12} {'(median)':>12} {'us/step':>9}")
    best = {}
    for rec in (False, True):
        for e in ENGINES:
            b, m = min(times[(e, rec)]), statistics.median(times[(e, rec)])
            best[(e, rec)] = args.steps / b
            print(f"{e:10} {'yes' if rec else 'no':10} {args.steps / b:12.0f} {args.steps / m:12.0f} "
                  f"{b / args.steps * 1e6:9.1f}")
    for rec in (False, True):
        print(f"libcosim / Ecos steps per second ({'with' if rec else 'without'} recording): "
              f"{best[('libcosim', rec)] / best[('ecos', rec)]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
