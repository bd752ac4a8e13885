"""Benchmark of stewart_core: the C kernel through the Python API against a plain C loop of it.

    python benchmarks/bench_core.py [--repeat 7] [--batch 100000] [--calls 20000]

Prints, from one run on one pinned core, side by side (median and best of --repeat runs):

* ``inverse_dynamics`` (one pose per Python call, backend "c");
* ``inverse_dynamics_batch`` per pose (backend "c");
* a pure C timing loop of ``sk_evaluate`` over the same samples: the benchmark compiles a tiny C
  program against the kernel sources (``cc -O2 -ffp-contract=off``, into a temporary folder) and
  runs it;
* the Python reference (``backend="python"``), one pose per call and batch per pose;

and the two ratios against their targets: one pose through the Python API <= 5x the C loop's
per-pose time, batch per pose <= 1.3x.  Needs a C compiler (``cc``, or $CC).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import platform  # noqa: E402
import shutil  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import stewart_core as sc  # noqa: E402
from stewart_core import kernel  # noqa: E402

TARGET_SINGLE_RATIO = 5.0
TARGET_BATCH_RATIO = 1.3

C_LOOP = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "stewart_kernel.h"

/* usage: loop DATA REPEAT -> prints the best and median ns per pose over REPEAT passes */
static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}
int main(int argc, char **argv) {
    FILE *f = fopen(argv[1], "rb");
    int repeat = atoi(argv[2]), r;
    double params[SK_N_PARAMS], n_d, checksum = 0.0, *data, *times;
    size_t n, s;
    sk_model model;
    sk_result out;
    char err[256];
    if (f == NULL || fread(params, sizeof(double), SK_N_PARAMS, f) != SK_N_PARAMS || fread(&n_d, 8, 1, f) != 1)
        return 2;
    n = (size_t)n_d;
    data = malloc(sizeof(double) * 24 * n);
    times = malloc(sizeof(double) * (size_t)repeat);
    if (fread(data, sizeof(double), 24 * n, f) != 24 * n) return 2;
    fclose(f);
    if (sk_model_init(&model, params, SK_VARIANT_FULL, err, sizeof err) >= 0) {
        fprintf(stderr, "%s\n", err);
        return 3;
    }
    for (r = 0; r < repeat; ++r) {
        struct timespec t0, t1;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (s = 0; s < n; ++s) {
            const double *x = data + 24 * s;
            sk_evaluate(&model, x, x + 6, x + 12, x + 18, x + 21, &out);
            checksum += out.actuator_force_N[0];
        }
        clock_gettime(CLOCK_MONOTONIC, &t1);
        times[r] = ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / (double)n;
    }
    qsort(times, (size_t)repeat, sizeof(double), cmp);
    printf("%.3f %.3f %.6g\n", times[0], times[repeat / 2], checksum);
    return 0;
}
"""


def motion(params: sc.PlatformParams, n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    poses = params.home_pose + rng.normal(scale=[0.02, 0.02, 0.02, 0.03, 0.03, 0.1], size=(n, 6))
    return poses, rng.normal(scale=0.2, size=(n, 6)), rng.normal(scale=2.0, size=(n, 6))


def c_loop_ns(params: sc.PlatformParams, poses, dots, ddots, repeat: int) -> tuple[float, float]:
    """(best, median) ns per pose of sk_evaluate in a plain C loop over the samples."""
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise SystemExit("bench_core: needs a C compiler (cc or $CC) for the C timing loop")
    flat = np.array([sc.flatten_params(params)[s.name] for s in sc.PARAM_SPECS])
    n = len(poses)
    samples = np.concatenate([poses, dots, ddots, np.zeros((n, 6))], axis=1)
    with tempfile.TemporaryDirectory(prefix="bench_core_") as tmp:
        tmp = Path(tmp)
        (tmp / "loop.c").write_text(C_LOOP)
        (tmp / "data.bin").write_bytes(np.concatenate([flat, [n], samples.ravel()]).astype("<f8").tobytes())
        exe = tmp / "loop"
        subprocess.run([cc, "-std=c99", "-D_POSIX_C_SOURCE=199309L", "-O2", "-ffp-contract=off",
                        f"-I{kernel.KERNEL_DIR}", str(tmp / "loop.c"), str(kernel.KERNEL_DIR / "stewart_kernel.c"),
                        str(kernel.KERNEL_DIR / "sk_params.c"), "-lm", "-o", str(exe)], check=True)
        out = subprocess.run([str(exe), str(tmp / "data.bin"), str(repeat)], check=True, capture_output=True,
                             text=True).stdout.split()
    return float(out[0]), float(out[1])


def single_ns(params, poses, dots, ddots, repeat: int, backend: str) -> list[float]:
    lists = [a.tolist() for a in (poses, dots, ddots)]
    f = sc.inverse_dynamics
    out = []
    for _ in range(repeat):
        p_l, d_l, dd_l = lists
        start = time.perf_counter()
        for k in range(len(p_l)):
            f(params, p_l[k], d_l[k], dd_l[k], backend=backend)
        out.append((time.perf_counter() - start) / len(p_l) * 1e9)
    return out


def batch_ns(params, poses, dots, ddots, repeat: int, backend: str) -> list[float]:
    out = []
    for _ in range(repeat):
        start = time.perf_counter()
        sc.inverse_dynamics_batch(params, poses, dots, ddots, backend=backend)
        out.append((time.perf_counter() - start) / len(poses) * 1e9)
    return out


def row(label: str, ns: list[float] | tuple[float, float], c_med: float) -> str:
    med, best = (statistics.median(ns), min(ns)) if isinstance(ns, list) else (ns[1], ns[0])
    return f"{label:<44} {med / 1e3:10.3f} us {best / 1e3:10.3f} us {med / c_med:9.2f}x"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=7, help="repetitions; the median and best are reported")
    ap.add_argument("--batch", type=int, default=100_000, help="poses per batch call")
    ap.add_argument("--calls", type=int, default=20_000, help="single-pose calls per repetition")
    ap.add_argument("--reference-calls", type=int, default=200, help="single-pose calls of the Python reference")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    params = sc.builtin_params("reference")
    poses, dots, ddots = motion(params, args.batch)
    sc.inverse_dynamics_batch(params, poses[:100], dots[:100], ddots[:100])  # warm caches
    sc.inverse_dynamics(params, poses[0], dots[0], ddots[0], backend="python")
    c = c_loop_ns(params, poses, dots, ddots, args.repeat)
    k = args.calls
    single = single_ns(params, poses[:k], dots[:k], ddots[:k], args.repeat, "c")
    batch = batch_ns(params, poses, dots, ddots, args.repeat, "c")
    r = args.reference_calls
    ref_single = single_ns(params, poses[:r], dots[:r], ddots[:r], 3, "python")
    ref_batch = batch_ns(params, poses[:20 * r], dots[:20 * r], ddots[:20 * r], 3, "python")
    c_med = c[1]
    print(f"platform {params.name}; {platform.processor() or platform.machine()}, Python "
          f"{sys.version.split()[0]}, numpy {np.__version__}, {kernel.version()}; one pinned core, "
          f"{args.repeat} repetitions")
    print(f"{'path (per pose)':<44} {'median':>13} {'best':>13} {'vs C loop':>10}")
    print(row("pure C loop of sk_evaluate (cc -O2)", c, c_med))
    print(row("inverse_dynamics, backend c (one pose)", single, c_med))
    print(row(f"inverse_dynamics_batch, backend c (N={args.batch})", batch, c_med))
    print(row("inverse_dynamics, backend python", ref_single, c_med))
    print(row(f"inverse_dynamics_batch, backend python (N={20 * r})", ref_batch, c_med))
    s_ratio, b_ratio = statistics.median(single) / c_med, statistics.median(batch) / c_med
    print(f"one pose via Python API / C loop: {s_ratio:.2f}x (target <= {TARGET_SINGLE_RATIO}x): "
          f"{'met' if s_ratio <= TARGET_SINGLE_RATIO else 'NOT met'}")
    print(f"batch per pose / C loop:          {b_ratio:.2f}x (target <= {TARGET_BATCH_RATIO}x): "
          f"{'met' if b_ratio <= TARGET_BATCH_RATIO else 'NOT met'}")


if __name__ == "__main__":
    main()
