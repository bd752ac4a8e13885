"""Benchmark of the forward dynamics: one forward-dynamics evaluation against one inverse-dynamics evaluation.

    python benchmarks/bench_forward.py [--repeat 11] [--samples 5000] [--calls 5000]

Prints, from one run on one pinned core (median and best over the chunks; the paths alternate every
CHUNK samples, so that they see the same machine load):

* pure C timing loops over the same samples: ``sk_evaluate`` (the inverse dynamics), ``sk_forward_dynamics``
  (M from the pose_ddot columns of the exact Jacobian, h from one evaluation, the LU solve), and the
  alternative it was chosen over, written in the loop file for this comparison only: M from 7 evaluations
  (h = F(q, q', 0), M e_k = F(q, q', e_k) - h) and the same sk_solve6; compiled with the kernel sources
  (``cc -O2 -ffp-contract=off``, the extension's and the native FMU's flags), called through ctypes;
* the same through the Python API: ``inverse_dynamics`` against ``forward_dynamics``;
* how many digits the 7-evaluation difference loses against the exact M (max relative entry error).

No target: the figures go to docs/performance.md.  Needs a C compiler (``cc``, or $CC).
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
from bench_jacobian import CHUNK, cpu_model, row, samples  # noqa: E402

import stewart_core as sc  # noqa: E402
from stewart_core import kernel  # noqa: E402

C_LOOPS = r"""
#include <string.h>
#include <time.h>
#include "sk_internal.h"

static double ns_since(const struct timespec *t0) {
    struct timespec t1;
    clock_gettime(CLOCK_MONOTONIC, &t1);
    return (double)(t1.tv_sec - t0->tv_sec) * 1e9 + (double)(t1.tv_nsec - t0->tv_nsec);
}

/* the alternative to sk_forward_dynamics, for this comparison: M from 7 inverse evaluations */
static void forward_seven(const sk_model *md, const double *row, const double *force, double qdd[6]) {
    static const double zero[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    sk_result h, r;
    sk_solve_info info;
    double M[6][6], rhs[6], e[6], z[6];
    int i, k;
    sk_evaluate(md, row, row + 6, zero, row + 18, row + 21, &h);
    for (k = 0; k < 6; ++k) {
        memset(e, 0, sizeof e);
        e[k] = 1.0;
        sk_evaluate(md, row, row + 6, e, row + 18, row + 21, &r);
        for (i = 0; i < 6; ++i)
            M[i][k] = (r.actuator_force_N[i] - h.actuator_force_N[i]) * (k < 3 ? 1.0 : 1.0 / md->l_c);
    }
    for (i = 0; i < 6; ++i) rhs[i] = force[i] - h.actuator_force_N[i];
    sk_solve6((const double(*)[6])M, rhs, z, &info);
    for (k = 0; k < 6; ++k) qdd[k] = k < 3 ? z[k] : z[k] / md->l_c;
}

/* n samples of 24 doubles (pose, pose_dot, pose_ddot, f_ext, m_ext) and n x 6 forces, in chunks: each
 * chunk through sk_evaluate, sk_forward_dynamics and forward_seven in turn; ns per sample of chunk c */
void bench_three(const sk_model *model, size_t n, const double *x, const double *forces, size_t chunk,
                 double *ns_eval, double *ns_fd, double *ns_seven, double *checksum) {
    struct timespec t0;
    sk_result out;
    sk_forward_result fd;
    double qdd[6], sum = 0.0;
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
            sk_forward_dynamics(model, row, row + 6, forces + 6 * s, row + 18, row + 21, &fd);
            sum += fd.pose_ddot[0];
        }
        ns_fd[c] = ns_since(&t0) / (double)(end - start);
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (size_t s = start; s < end; ++s) {
            forward_seven(model, x + 24 * s, forces + 6 * s, qdd);
            sum += qdd[0];
        }
        ns_seven[c] = ns_since(&t0) / (double)(end - start);
    }
    *checksum = sum;
}
"""


class CLoops:
    """C_LOOPS and the kernel sources compiled with ``cc -O2`` as a small shared library."""

    def __init__(self, params: sc.PlatformParams, x: np.ndarray, forces: np.ndarray, tmp: Path):
        cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
        if cc is None:
            raise SystemExit("bench_forward: needs a C compiler (cc or $CC) for the C timing loops")
        (tmp / "loops.c").write_text(C_LOOPS)
        lib = tmp / "libloops.so"
        sources = [kernel.KERNEL_DIR / n for n in ("stewart_kernel.c", "sk_jacobian.c", "sk_forward.c", "sk_params.c")]
        subprocess.run([cc, "-std=c99", "-D_POSIX_C_SOURCE=199309L", "-O2", "-ffp-contract=off", "-fPIC", "-shared",
                        f"-I{kernel.KERNEL_DIR}", str(tmp / "loops.c"), *map(str, sources), "-lm", "-o", str(lib)],
                       check=True)
        self.lib = ctypes.CDLL(str(lib))
        self.lib.bench_three.restype = None
        self.lib.bench_three.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p, ctypes.c_void_p,
                                         ctypes.c_size_t, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                                         ctypes.POINTER(ctypes.c_double)]
        self.lib.sk_model_init.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p,
                                           ctypes.c_size_t]
        flat = np.array([sc.flatten_params(params)[s.name] for s in sc.PARAM_SPECS])
        self.model = ctypes.create_string_buffer(1 << 14)   # >= sizeof(sk_model)
        err = ctypes.create_string_buffer(512)
        if self.lib.sk_model_init(self.model, flat.ctypes.data, 0, err, len(err)) >= 0:
            raise SystemExit(f"bench_forward: sk_model_init: {err.value.decode()}")
        self.x, self.forces = np.ascontiguousarray(x), np.ascontiguousarray(forces)
        self.checksum = ctypes.c_double()

    def pass_ns(self, chunk: int = CHUNK) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        chunks = -(-len(self.x) // chunk)
        ev, fd, seven = np.zeros(chunks), np.zeros(chunks), np.zeros(chunks)
        self.lib.bench_three(self.model, len(self.x), self.x.ctypes.data, self.forces.ctypes.data, chunk,
                             ev.ctypes.data, fd.ctypes.data, seven.ctypes.data, ctypes.byref(self.checksum))
        return ev, fd, seven


def api_pair_ns(params, x: np.ndarray, forces: np.ndarray, chunk: int = CHUNK) -> tuple[np.ndarray, np.ndarray]:
    """ns per call of inverse_dynamics and of forward_dynamics (lists of floats), alternating every chunk."""
    inv = [(r[:6], r[6:12], r[12:18], r[18:21], r[21:]) for r in x.tolist()]
    fwd = [(r[:6], r[6:12], f, r[18:21], r[21:]) for r, f in zip(x.tolist(), forces.tolist(), strict=True)]
    ns_inv, ns_fwd = [], []
    for start in range(0, len(inv), chunk):
        t0 = time.perf_counter_ns()
        for args in inv[start:start + chunk]:
            sc.inverse_dynamics(params, *args)
        t1 = time.perf_counter_ns()
        for args in fwd[start:start + chunk]:
            sc.forward_dynamics(params, *args)
        n = len(inv[start:start + chunk])
        ns_inv.append((t1 - t0) / n)
        ns_fwd.append((time.perf_counter_ns() - t1) / n)
    return np.array(ns_inv), np.array(ns_fwd)


def seven_evaluation_error(params, x: np.ndarray) -> float:
    """max over samples of max |M_7 - M| / max |M|, M_7 from F(e_k) - F(0) (7 inverse evaluations)."""
    worst = 0.0
    for r in x:
        exact = sc.mass_matrix(params, r[:6], r[6:12], r[18:21], r[21:]).mass_matrix
        h = sc.inverse_dynamics(params, r[:6], r[6:12], np.zeros(6), r[18:21], r[21:]).actuator_force_N
        diff = np.column_stack([sc.inverse_dynamics(params, r[:6], r[6:12], e, r[18:21], r[21:]).actuator_force_N - h
                                for e in np.eye(6)])
        worst = max(worst, float(np.max(np.abs(diff - exact)) / np.max(np.abs(exact))))
    return worst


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
    forces = sc.inverse_dynamics_batch(params, x[:, :6], x[:, 6:12], x[:, 12:18], x[:, 18:21],
                                       x[:, 21:]).actuator_force_N
    keys = ("c_eval", "c_fd", "c_seven", "py_eval", "py_fd")
    chunks: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    with tempfile.TemporaryDirectory(prefix="bench_forward_") as tmp:
        loops = CLoops(params, x[:args.samples], forces[:args.samples], Path(tmp))
        api_pair_ns(params, x[:100], forces[:100])  # warm caches (the kernel model, numpy)
        for _ in range(args.repeat):
            for group, result in ((keys[:3], loops.pass_ns()), (keys[3:], api_pair_ns(params, x[:args.calls],
                                                                                       forces[:args.calls]))):
                for key, ns in zip(group, result, strict=True):
                    chunks[key].append(ns)
    times = {k: np.concatenate(v) for k, v in chunks.items()}
    print(f"platform {params.name}; {platform.machine()} ({cpu_model()}), {os.cpu_count()} CPUs, "
          f"Python {sys.version.split()[0]}, numpy {np.__version__}, {kernel.version()}; one pinned core, "
          f"{args.repeat} interleaved repetitions, chunks of {CHUNK} samples")
    print(f"{'path (per sample, over the chunks)':<58} {'median':>13} {'best':>13}")
    print(row("C: sk_evaluate (one inverse dynamics)", times["c_eval"]))
    print(row("C: sk_forward_dynamics (Jacobian columns, chosen)", times["c_fd"]))
    print(row("C: forward dynamics from 7 sk_evaluate (alternative)", times["c_seven"]))
    print(row("Python API: inverse_dynamics", times["py_eval"]))
    print(row("Python API: forward_dynamics", times["py_fd"]))
    for label, num, den in (("C: forward / inverse", "c_fd", "c_eval"),
                            ("C: 7 evaluations / inverse", "c_seven", "c_eval"),
                            ("C: 7 evaluations / forward", "c_seven", "c_fd"),
                            ("Python API: forward / inverse", "py_fd", "py_eval")):
        med = float(np.median(times[num] / times[den]))
        best = float(np.min(times[num]) / np.min(times[den]))
        print(f"{label + ':':<46} median {med:.2f}x, best {best:.2f}x")
    print(f"7-evaluation M, max relative entry error against the exact M (200 samples): "
          f"{seven_evaluation_error(params, x[:200]):.1e}")


if __name__ == "__main__":
    main()
