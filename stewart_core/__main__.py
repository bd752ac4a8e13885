"""Demo of the core: ``python -m stewart_core [--platform NAME|FILE.toml] [--duration S] [--rate HZ]``.

Runs a default trajectory (a combined heave, sway and fast yaw oscillation about the home pose)
through the batch inverse dynamics and prints, per leg, the peak actuator force of the full model
and how far the earlier literature's no-spin model and a massless-leg model deviate from it.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from . import ParameterError, Status, Variant, builtin_params, inverse_dynamics_batch, load_params

#: default demo motion: amplitude [m, rad] and frequency [Hz] per pose axis (x y z roll pitch yaw)
AMPLITUDE = np.array([0.04, 0.03, 0.05, 0.06, 0.05, 0.30])
FREQUENCY_HZ = np.array([0.5, 0.7, 0.9, 0.6, 0.8, 1.2])


def demo_motion(home: np.ndarray, times_s: np.ndarray):
    """Sinusoid per axis about ``home``: poses, rates and accelerations, (N, 6) each."""
    w = 2 * np.pi * FREQUENCY_HZ
    arg = np.outer(times_s, w)
    return home + AMPLITUDE * np.sin(arg), AMPLITUDE * w * np.cos(arg), -AMPLITUDE * w**2 * np.sin(arg)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m stewart_core", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--platform", default="reference",
                    help="built-in platform name (reference, irregular) or a TOML parameter file")
    ap.add_argument("--duration", type=float, default=5.0, help="trajectory duration [s] (default 5)")
    ap.add_argument("--rate", type=float, default=1000.0, help="sample rate [Hz] (default 1000)")
    args = ap.parse_args(argv)
    try:
        params = load_params(args.platform) if args.platform.endswith(".toml") else builtin_params(args.platform)
    except ParameterError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if not (args.duration > 0 and args.rate > 0):
        print(f"error: --duration ({args.duration}) and --rate ({args.rate}) must be positive", file=sys.stderr)
        return 2
    t = np.arange(0.0, args.duration, 1.0 / args.rate)
    poses, dots, ddots = demo_motion(params.home_pose, t)
    start = time.perf_counter()
    results = {v: inverse_dynamics_batch(params, poses, dots, ddots, variant=v) for v in Variant}
    elapsed = time.perf_counter() - start
    full = results[Variant.FULL].actuator_force_N
    print(f"platform {params.name!r}: {len(t)} samples over {args.duration} s, "
          f"3 model variants in {elapsed * 1e3:.0f} ms")
    print(f"{'leg':>3} {'peak |F| full [N]':>18} {'at t [s]':>9} {'max |no_spin - full| [N]':>25} "
          f"{'max |massless - full| [N]':>26}")
    for i in range(6):
        k = int(np.argmax(np.abs(full[:, i])))
        d_ns = np.max(np.abs(results[Variant.NO_SPIN].actuator_force_N[:, i] - full[:, i]))
        d_ml = np.max(np.abs(results[Variant.MASSLESS_LEGS].actuator_force_N[:, i] - full[:, i]))
        print(f"{i + 1:>3} {abs(full[k, i]):>18.2f} {t[k]:>9.3f} {d_ns:>25.4f} {d_ml:>26.2f}")
    status = results[Variant.FULL].status
    flagged = np.count_nonzero(status)
    if flagged:
        kinds = sorted({f.name for s in np.unique(status) for f in Status if f and s & f})
        print(f"warning: {flagged} samples flagged: {', '.join(kinds)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
