"""``python -m systems.plot``: docs/images/system_tracking.png, the figure of docs/system.md -- the
shipped loop on libcosim, with feedforward and with feedback alone, on the point-to-point move and
the 1 Hz six-axis sine: the position and angle tracking errors over time, and leg 1's force split
into its feedforward and feedback parts.  Needs matplotlib (the [sweep] extra)."""

from __future__ import annotations

import math
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "images" / "system_tracking.png"
CASES = (("p2p", {}, None, "point-to-point move (default)"),
         ("sine", {"frequency": "1,1,1,1,1,1"}, 2.0, "1 Hz sine in all six axes"))


def runs(package: Path) -> dict:
    import stewart_core as sc
    from systems.engines import run_system
    from systems.loop import trajectory_overrides

    out = {}
    for spec, options, stop, _ in CASES:
        source, initial, duration = trajectory_overrides(sc.builtin_params("reference"), spec, options)
        for ff in (True, False):
            changes = {"source": source, "plant": initial}
            if not ff:
                changes["controller"] = {"feedforward_gain": 0.0}
            out[(spec, ff)] = run_system(package, "libcosim", stop_s=stop or duration, changes=changes)
    return out


def plot(results: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 2, figsize=(12, 10), constrained_layout=True)
    for col, (spec, _, _, title) in enumerate(CASES):
        for ff, colour, label in ((True, "tab:blue", "feedforward + PD"), (False, "tab:orange", "PD alone")):
            r = results[(spec, ff)]
            axes[0, col].semilogy(r.time_s, np.maximum(r.position_error_m * 1e3, 1e-6), colour,
                                  label=f"{label}: max {r.max_position_error_mm():.3g} mm")
            axes[1, col].semilogy(r.time_s, np.maximum(np.degrees(r.angle_error_rad), 1e-7), colour,
                                  label=f"{label}: max {r.max_angle_error_deg():.3g} deg")
        r = results[(spec, True)]
        axes[2, col].plot(r.time_s, r.force_total[:, 0], "k", lw=1.2, label="applied (controller output)")
        axes[2, col].plot(r.time_s, r.force_feedforward[:, 0], "tab:blue", lw=1, label="feedforward (inverse FMU)")
        axes[2, col].plot(r.time_s, r.force_feedback[:, 0], "tab:red", lw=1, label="feedback (PD)")
        axes[0, col].axhline(1.0, color="grey", ls=":", lw=1)
        axes[1, col].axhline(0.05, color="grey", ls=":", lw=1)
        axes[0, col].set_title(f"{title}: position error |p_plant - p_ref| [mm]")
        axes[1, col].set_title("angle error max(|roll|, |pitch|, |yaw| differences) [deg]")
        axes[2, col].set_title("leg 1 force with feedforward [N]")
        for ax in axes[:, col]:
            ax.set_xlabel("t [s]")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=8, loc="lower right" if ax in axes[:2, col] else "best")
        axes[0, col].set_ylim(1e-4, 30)
        axes[1, col].set_ylim(1e-5, 2)
    step = results[("p2p", True)].step_s
    fig.suptitle(f"Closed loop on libcosim, reference platform, h = {step * 1e3:g} ms, kp = 5e4 N/m, kd = 4e3 N s/m "
                 "(dotted: the 1 mm and 0.05 deg bounds)")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    return path


def main() -> int:
    from systems.build import ensure_fmus, shipped_loop, write_package

    fmus = ensure_fmus(log=lambda m: print(m, file=sys.stderr))
    with tempfile.TemporaryDirectory(prefix="system-plot-") as tmp:
        results = runs(write_package(shipped_loop(), fmus, Path(tmp) / "closed_loop.ssp"))
    for (spec, ff), r in results.items():
        print(f"{spec:5} {'feedforward' if ff else 'feedback alone':15} max position error "
              f"{r.max_position_error_mm():.4f} mm, max angle error {r.max_angle_error_deg():.5f} deg")
    print(plot(results, OUT))
    return 0 if all(math.isfinite(r.max_position_error_mm()) for r in results.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
