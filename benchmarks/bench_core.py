"""Benchmark of stewart_core: the C kernel through the Python API against a plain C loop of it.

    python benchmarks/bench_core.py [--repeat 7] [--batch 20000] [--calls 20000]

Prints, from one run on one pinned core, side by side (median and best of --repeat interleaved
repetitions, so that every path sees the same machine load):

* ``inverse_dynamics`` (one pose per Python call, backend "c");
* ``inverse_dynamics_batch`` per pose (backend "c");
* a pure C timing loop of ``sk_evaluate`` over the batch's samples, timed in C: the benchmark
  compiles it with the kernel sources (``cc -O2 -ffp-contract=off``, the flags of the extension)
  into a temporary folder and calls each pass once through ctypes;
* the Python reference (``backend="python"``), one pose per call and batch per pose;

and the two ratios against their targets: one pose through the Python API <= 5x the C loop's
per-pose time, batch per pose <= 1.3x.  Needs a C compiler (``cc``, or $CC).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import ctypes  # noqa: E402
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
#include <time.h>
#include "stewart_kernel.h"

/* n samples of 24 doubles (pose, pose_dot, pose_ddot, f_ext, m_ext): ns per pose of sk_evaluate
 * over one pass, timed here in C; *checksum keeps the compiler from dropping the work */
double sk_bench_loop(const sk_model *model, size_t n, const double *x, double *checksum) {
    struct timespec t0, t1;
    sk_result out;
    size_t s;
    double sum = 0.0;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (s = 0; s < n; ++s) {
        const double *row = x + 24 * s;
        sk_evaluate(model, row, row + 6, row + 12, row + 18, row + 21, &out);
        sum += out.actuator_force_N[0];
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    *checksum = sum;
    return ((double)(t1.tv_sec - t0.tv_sec) * 1e9 + (double)(t1.tv_nsec - t0.tv_nsec)) / (double)n;
}
"""


class CLoop:
    """The pure C timing loop: C_LOOP and the kernel sources compiled with ``cc -O2`` into a
    temporary folder (as a small shared library, so its passes interleave with the Python ones
    under the same machine load); each pass is timed inside C."""

    def __init__(self, params: sc.PlatformParams, poses, dots, ddots, tmp: Path):
        cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
        if cc is None:
            raise SystemExit("bench_core: needs a C compiler (cc or $CC) for the C timing loop")
        (tmp / "loop.c").write_text(C_LOOP)
        lib = tmp / "libloop.so"
        subprocess.run([cc, "-std=c99", "-D_POSIX_C_SOURCE=199309L", "-O2", "-ffp-contract=off", "-fPIC", "-shared",
                        f"-I{kernel.KERNEL_DIR}", str(tmp / "loop.c"), str(kernel.KERNEL_DIR / "stewart_kernel.c"),
                        str(kernel.KERNEL_DIR / "sk_params.c"), "-lm", "-o", str(lib)], check=True)
        self.lib = ctypes.CDLL(str(lib))
        self.lib.sk_bench_loop.restype = ctypes.c_double
        self.lib.sk_bench_loop.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p,
                                           ctypes.POINTER(ctypes.c_double)]
        self.lib.sk_model_init.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p,
                                           ctypes.c_size_t]
        flat = np.array([sc.flatten_params(params)[s.name] for s in sc.PARAM_SPECS])
        self.model = ctypes.create_string_buffer(1 << 14)   # >= sizeof(sk_model)
        err = ctypes.create_string_buffer(512)
        if self.lib.sk_model_init(self.model, flat.ctypes.data, 0, err, len(err)) >= 0:
            raise SystemExit(f"bench_core: sk_model_init: {err.value.decode()}")
        self.samples = np.ascontiguousarray(np.concatenate([poses, dots, ddots, np.zeros((len(poses), 6))], axis=1))
        self.checksum = ctypes.c_double()

    def pass_ns(self) -> float:
        return self.lib.sk_bench_loop(self.model, len(self.samples), self.samples.ctypes.data,
                                      ctypes.byref(self.checksum))


def motion(params: sc.PlatformParams, n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    poses = params.home_pose + rng.normal(scale=[0.02, 0.02, 0.02, 0.03, 0.03, 0.1], size=(n, 6))
    return poses, rng.normal(scale=0.2, size=(n, 6)), rng.normal(scale=2.0, size=(n, 6))


def single_ns(params, poses, dots, ddots, backend: str) -> float:
    """ns per call of inverse_dynamics over the samples (lists of floats, as a host passes them)."""
    p_l, d_l, dd_l = (a.tolist() for a in (poses, dots, ddots))
    f = sc.inverse_dynamics
    start = time.perf_counter()
    for k in range(len(p_l)):
        f(params, p_l[k], d_l[k], dd_l[k], backend=backend)
    return (time.perf_counter() - start) / len(p_l) * 1e9


def batch_ns(params, poses, dots, ddots, backend: str) -> float:
    start = time.perf_counter()
    sc.inverse_dynamics_batch(params, poses, dots, ddots, backend=backend)
    return (time.perf_counter() - start) / len(poses) * 1e9


def row(label: str, ns: list[float], c_med: float) -> str:
    med = statistics.median(ns)
    return f"{label:<52} {med / 1e3:10.3f} us {min(ns) / 1e3:10.3f} us {med / c_med:9.2f}x"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=11, help="repetitions; the median and best are reported")
    ap.add_argument("--batch", type=int, default=20_000, help="poses per batch call (and per C-loop pass)")
    ap.add_argument("--calls", type=int, default=20_000, help="single-pose calls per repetition")
    ap.add_argument("--reference-calls", type=int, default=200, help="single-pose calls of the Python reference")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    params = sc.builtin_params("reference")
    poses, dots, ddots = motion(params, max(args.batch, args.calls))
    poses_b, dots_b, ddots_b = poses[:args.batch], dots[:args.batch], ddots[:args.batch]
    k, r = args.calls, args.reference_calls
    times: dict[str, list[float]] = {name: [] for name in ("c", "single", "batch", "ref_single", "ref_batch")}
    with tempfile.TemporaryDirectory(prefix="bench_core_") as tmp:
        loop = CLoop(params, poses_b, dots_b, ddots_b, Path(tmp))
        sc.inverse_dynamics_batch(params, poses_b[:100], dots_b[:100], ddots_b[:100])  # warm caches
        sc.inverse_dynamics(params, poses[0], dots[0], ddots[0], backend="python")
        for rep in range(args.repeat):  # interleaved: every path sees the same machine load
            times["c"].append(loop.pass_ns())
            times["single"].append(single_ns(params, poses[:k], dots[:k], ddots[:k], "c"))
            times["batch"].append(batch_ns(params, poses_b, dots_b, ddots_b, "c"))
            if rep < 3:
                times["ref_single"].append(single_ns(params, poses[:r], dots[:r], ddots[:r], "python"))
                times["ref_batch"].append(batch_ns(params, poses[:20 * r], dots[:20 * r], ddots[:20 * r], "python"))
    c_med = statistics.median(times["c"])
    print(f"platform {params.name}; {platform.machine()}, {os.cpu_count()} CPUs, Python {sys.version.split()[0]}, "
          f"numpy {np.__version__}, {kernel.version()}; one pinned core, {args.repeat} interleaved repetitions")
    print(f"{'path (per pose)':<52} {'median':>13} {'best':>13} {'vs C loop':>10}")
    print(row("pure C loop of sk_evaluate (cc -O2)", times["c"], c_med))
    print(row("inverse_dynamics, backend c (one pose per call)", times["single"], c_med))
    print(row(f"inverse_dynamics_batch, backend c (N={args.batch})", times["batch"], c_med))
    print(row("inverse_dynamics, backend python (reference)", times["ref_single"], c_med))
    print(row(f"inverse_dynamics_batch, backend python (N={20 * r})", times["ref_batch"], c_med))
    c_best = min(times["c"])
    for label, key, target in (("one pose via the Python API / C loop", "single", TARGET_SINGLE_RATIO),
                               ("batch per pose / C loop", "batch", TARGET_BATCH_RATIO)):
        med, best = statistics.median(times[key]) / c_med, min(times[key]) / c_best
        print(f"{label + ':':<38} median {med:.2f}x, best {best:.2f}x (target <= {target}x): "
              f"{'met' if med <= target else 'NOT met'}")

if __name__ == "__main__":
    main()
