"""Benchmark of stewart_core: single-pose latency and batch throughput on one core.

    python benchmarks/bench_core.py [--repeat 7] [--batch 200000]

Prints the median and best single-pose time of ``inverse_dynamics`` (targets: <= 100 us) and the
batch throughput of ``inverse_dynamics_batch`` (target: >= 200,000 poses/s on one core), plus the
ratio of the batch path to a Python loop over the single-pose path, measured in the same run.
The process is pinned to one CPU and BLAS threads are limited to one, so "one core" is literal.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

import stewart_core as sc  # noqa: E402


def motion(params: sc.PlatformParams, n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    poses = params.home_pose + rng.normal(scale=[0.02, 0.02, 0.02, 0.03, 0.03, 0.1], size=(n, 6))
    return poses, rng.normal(scale=0.2, size=(n, 6)), rng.normal(scale=2.0, size=(n, 6))


def bench_single(params, repeat: int, calls: int = 2000) -> list[float]:
    poses, dots, ddots = motion(params, calls)
    poses_l, dots_l, ddots_l = poses.tolist(), dots.tolist(), ddots.tolist()
    per_call = []
    for _ in range(repeat):
        start = time.perf_counter()
        for k in range(calls):
            sc.inverse_dynamics(params, poses_l[k], dots_l[k], ddots_l[k])
        per_call.append((time.perf_counter() - start) / calls)
    return per_call


def bench_batch(params, repeat: int, n: int) -> list[float]:
    poses, dots, ddots = motion(params, n, seed=1)
    rates = []
    for _ in range(repeat):
        start = time.perf_counter()
        sc.inverse_dynamics_batch(params, poses, dots, ddots)
        rates.append(n / (time.perf_counter() - start))
    return rates


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=7, help="repetitions; the median and best are reported")
    ap.add_argument("--batch", type=int, default=200_000, help="poses per batch call")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    params = sc.builtin_params("reference")
    sc.inverse_dynamics_batch(params, *motion(params, 100))  # warm caches
    single = bench_single(params, args.repeat)
    batch = bench_batch(params, args.repeat, args.batch)
    single_med = statistics.median(single)
    batch_med = statistics.median(batch)
    print(f"platform: {params.name}; numpy {np.__version__}; one core, {args.repeat} repetitions")
    print(f"single pose  inverse_dynamics       median {single_med * 1e6:7.1f} us   best {min(single) * 1e6:7.1f} us"
          f"   (target <= 100 us)")
    print(f"batch        inverse_dynamics_batch median {batch_med:9.0f} poses/s   best {max(batch):9.0f} poses/s"
          f"   (target >= 200000 poses/s, N = {args.batch})")
    print(f"batch / single-pose loop throughput ratio: {batch_med * single_med:.0f}x")


if __name__ == "__main__":
    main()
