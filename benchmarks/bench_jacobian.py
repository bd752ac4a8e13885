"""Benchmark of the exact Jacobian: one evaluation against one full Jacobian, side by side.

    python benchmarks/bench_jacobian.py [--repeat 11] [--samples 5000] [--calls 5000]

Prints, from one run on one pinned core (median and best over the chunks of --repeat repetitions;
the two paths of each pair alternate every CHUNK samples, so that both see the same machine load):

* a pure C timing loop of ``sk_evaluate`` and one of ``sk_evaluate_jacobian`` (every real output,
  79 rows, w.r.t. all 24 inputs) over the same samples, alternating every CHUNK samples and timed
  in C: compiled with the kernel sources (``cc -O2 -ffp-contract=off``, the flags of the extension
  and of the native FMU) into a temporary folder and called once per pass through ctypes;
* the same through the Python API: ``inverse_dynamics`` against ``inverse_dynamics_jacobian``;

and the ratios (the median over all chunks of each chunk's ratio, and the ratio of the best chunks)
against the target: a full Jacobian <= 10x one evaluation (issue 17; the FMU's 61
Real outputs are a subset of the 79 rows, so its full Jacobian costs the same).  Needs a C compiler
(``cc``, or $CC).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import ctypes  # noqa: E402
import platform  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import stewart_core as sc  # noqa: E402
from stewart_core import kernel  # noqa: E402

TARGET_RATIO = 10.0
#: Samples per chunk: sk_evaluate and sk_evaluate_jacobian alternate every CHUNK samples (tens of
#: microseconds and a few hundred: short against a time slice, so that a chunk interrupted by another
#: process is rare and the median over the chunks ignores it).
CHUNK = 20

C_LOOPS = r"""
#include <time.h>
#include "stewart_kernel.h"

static double ns_since(const struct timespec *t0) {
    struct timespec t1;
    clock_gettime(CLOCK_MONOTONIC, &t1);
    return (double)(t1.tv_sec - t0->tv_sec) * 1e9 + (double)(t1.tv_nsec - t0->tv_nsec);
}

/* n samples of 24 doubles, in chunks: each chunk through sk_evaluate, then the same chunk through
 * sk_evaluate_jacobian, so that both see the same machine load; ns per sample of chunk c into
 * ns_eval[c] and ns_jac[c]; *checksum keeps the compiler from dropping the work */
void bench_pair(const sk_model *model, size_t n, const double *x, size_t chunk, double *ns_eval, double *ns_jac,
                double *checksum) {
    struct timespec t0;
    sk_result out;
    double jac[SK_JAC_ROWS * SK_JAC_COLS], sum = 0.0;
    for (size_t start = 0, c = 0; start < n; start += chunk, ++c) {
        size_t end = start + chunk < n ? start + chunk : n;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (size_t s = start; s < end; ++s) {
            const double *row = x + 24 * s;
            sk_evaluate(model, row, row + 6, row + 12, row + 18, row + 21, &out);
            sum += out.actuator_force_N[0];
        }
        ns_eval[c] = ns_since(&t0) / (double)(end - start);
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (size_t s = start; s < end; ++s) {
            const double *row = x + 24 * s;
            sk_evaluate_jacobian(model, row, row + 6, row + 12, row + 18, row + 21, &out, jac);
            sum += out.actuator_force_N[0] + jac[s % (SK_JAC_ROWS * SK_JAC_COLS)];
        }
        ns_jac[c] = ns_since(&t0) / (double)(end - start);
    }
    *checksum = sum;
}
"""


class CLoops:
    """C_LOOPS and the kernel sources compiled with ``cc -O2`` as a small shared library."""

    def __init__(self, params: sc.PlatformParams, samples: np.ndarray, tmp: Path):
        cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
        if cc is None:
            raise SystemExit("bench_jacobian: needs a C compiler (cc or $CC) for the C timing loops")
        (tmp / "loops.c").write_text(C_LOOPS)
        lib = tmp / "libloops.so"
        sources = [kernel.KERNEL_DIR / n for n in ("stewart_kernel.c", "sk_jacobian.c", "sk_params.c")]
        subprocess.run([cc, "-std=c99", "-D_POSIX_C_SOURCE=199309L", "-O2", "-ffp-contract=off", "-fPIC", "-shared",
                        f"-I{kernel.KERNEL_DIR}", str(tmp / "loops.c"), *map(str, sources), "-lm", "-o", str(lib)],
                       check=True)
        self.lib = ctypes.CDLL(str(lib))
        self.lib.bench_pair.restype = None
        self.lib.bench_pair.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p, ctypes.c_size_t,
                                        ctypes.c_void_p, ctypes.c_void_p, ctypes.POINTER(ctypes.c_double)]
        self.lib.sk_model_init.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p,
                                           ctypes.c_size_t]
        flat = np.array([sc.flatten_params(params)[s.name] for s in sc.PARAM_SPECS])
        self.model = ctypes.create_string_buffer(1 << 14)   # >= sizeof(sk_model)
        err = ctypes.create_string_buffer(512)
        if self.lib.sk_model_init(self.model, flat.ctypes.data, 0, err, len(err)) >= 0:
            raise SystemExit(f"bench_jacobian: sk_model_init: {err.value.decode()}")
        self.samples = np.ascontiguousarray(samples)
        self.checksum = ctypes.c_double()

    def pass_ns(self, chunk: int = CHUNK) -> tuple[np.ndarray, np.ndarray]:
        """ns per sample of sk_evaluate and of sk_evaluate_jacobian in each chunk of one pass."""
        chunks = -(-len(self.samples) // chunk)
        ev, jac = np.zeros(chunks), np.zeros(chunks)
        self.lib.bench_pair(self.model, len(self.samples), self.samples.ctypes.data, chunk, ev.ctypes.data,
                            jac.ctypes.data, ctypes.byref(self.checksum))
        return ev, jac


def samples(params: sc.PlatformParams, n: int, seed: int = 0) -> np.ndarray:
    """n x 24 feasible inputs: poses near home, random rates, accelerations and external wrenches."""
    rng = np.random.default_rng(seed)
    poses = params.home_pose + rng.normal(scale=[0.02, 0.02, 0.02, 0.03, 0.03, 0.1], size=(n, 6))
    return np.concatenate([poses, rng.normal(scale=0.2, size=(n, 6)), rng.normal(scale=2.0, size=(n, 6)),
                           rng.normal(scale=20.0, size=(n, 6))], axis=1)


def api_pair_ns(params, x: np.ndarray, chunk: int = CHUNK) -> tuple[np.ndarray, np.ndarray]:
    """ns per call of inverse_dynamics and of inverse_dynamics_jacobian (lists of floats, as a host
    passes them) in each chunk, alternating every ``chunk`` samples like the C loops."""
    rows = [(r[:6], r[6:12], r[12:18], r[18:21], r[21:]) for r in x.tolist()]
    ev, jac = sc.inverse_dynamics, sc.inverse_dynamics_jacobian
    ns_ev, ns_jac = [], []
    for start in range(0, len(rows), chunk):
        part = rows[start:start + chunk]
        t0 = time.perf_counter_ns()
        for args in part:
            ev(params, *args)
        t1 = time.perf_counter_ns()
        for args in part:
            jac(params, *args)
        ns_ev.append((t1 - t0) / len(part))
        ns_jac.append((time.perf_counter_ns() - t1) / len(part))
    return np.array(ns_ev), np.array(ns_jac)


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def row(label: str, ns: np.ndarray) -> str:
    return f"{label:<58} {np.median(ns) / 1e3:10.3f} us {np.min(ns) / 1e3:10.3f} us"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=11, help="repetitions; the median and best are reported")
    ap.add_argument("--samples", type=int, default=5_000, help="samples per C pass")
    ap.add_argument("--calls", type=int, default=5_000, help="Python API calls per repetition and path")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    params = sc.builtin_params("reference")
    x = samples(params, max(args.samples, args.calls))
    keys = ("c_eval", "c_jac", "py_eval", "py_jac")
    chunks: dict[str, list[np.ndarray]] = {k: [] for k in keys}   # ns per sample of every chunk
    with tempfile.TemporaryDirectory(prefix="bench_jacobian_") as tmp:
        loops = CLoops(params, x[:args.samples], Path(tmp))
        api_pair_ns(params, x[:100])  # warm caches (the kernel model, numpy)
        for _ in range(args.repeat):  # interleaved: every path sees the same machine load
            for keys_pair, pair in ((("c_eval", "c_jac"), loops.pass_ns()),
                                    (("py_eval", "py_jac"), api_pair_ns(params, x[:args.calls]))):
                for key, ns in zip(keys_pair, pair, strict=True):
                    chunks[key].append(ns)
    times = {k: np.concatenate(v) for k, v in chunks.items()}
    print(f"platform {params.name}; {platform.machine()} ({cpu_model()}), {os.cpu_count()} CPUs, "
          f"Python {sys.version.split()[0]}, numpy {np.__version__}, {kernel.version()}; one pinned core, "
          f"{args.repeat} interleaved repetitions, chunks of {CHUNK} samples")
    print(f"{'path (per sample, over the chunks)':<58} {'median':>13} {'best':>13}")
    print(row("C: sk_evaluate (one evaluation)", times["c_eval"]))
    print(row(f"C: sk_evaluate_jacobian ({kernel.JAC_ROWS} x {kernel.JAC_COLS} and the evaluation)", times["c_jac"]))
    print(row("Python API: inverse_dynamics", times["py_eval"]))
    print(row("Python API: inverse_dynamics_jacobian", times["py_jac"]))
    for label, ev, jac in (("C", "c_eval", "c_jac"), ("Python API", "py_eval", "py_jac")):
        med = float(np.median(times[jac] / times[ev]))          # each chunk's ratio, side by side
        best = float(np.min(times[jac]) / np.min(times[ev]))
        print(f"{label + ': full Jacobian / one evaluation:':<46} median {med:.2f}x, best {best:.2f}x "
              f"(target <= {TARGET_RATIO:g}x): {'met' if med <= TARGET_RATIO else 'NOT met'}")


if __name__ == "__main__":
    main()
