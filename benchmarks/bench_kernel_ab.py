"""The C kernel of another revision against this tree's, side by side: its outputs bit for bit and
its time a pose.

    python benchmarks/bench_kernel_ab.py --old-rev 409dbdd^       # before the 6x6 solve's change
    python benchmarks/bench_kernel_ab.py --old-rev HEAD --rounds 9 --poses 50000

The revision is exported with ``git archive`` and its extension built in a temporary directory
(``bench_sweep.old_tree``).  Each tree evaluates ``inverse_dynamics_batch`` (backend c) of the
reference platform in its own fresh process, on the same seeded random poses, velocities,
accelerations and external loads (a tenth of the poses scaled far out: infeasible or singular), for
the three variants; the processes take turns for ``--rounds`` rounds.  Printed: each tree's best
time a pose, their ratio, and the outputs (forces, joint loads, U-joint moments, leg lengths,
condition number, status) that differ in any bit between the trees (none is the expected answer
of a change that keeps the arithmetic).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_sweep import old_tree  # noqa: E402

CHILD = r"""
import json, sys, time
import numpy as np
import stewart_core as sc
n, out = int(sys.argv[1]), sys.argv[2]
rng = np.random.default_rng(7)
ref = sc.builtin_params("reference")
pose = np.asarray(ref.home_pose, dtype=float) + rng.normal(0, 1, (n, 6)) * [0.05, 0.05, 0.05, 0.15, 0.15, 0.3]
pose[::10] *= 50
pose_dot, pose_ddot = rng.normal(0, 0.5, (n, 6)), rng.normal(0, 3, (n, 6))
f_ext, m_ext = rng.normal(0, 20, (n, 3)), rng.normal(0, 5, (n, 3))
fields = ("actuator_force_N", "joint_force_N", "ujoint_moment_N_m", "leg_length_m", "jacobian_cond", "status")
arrays, best = {}, float("inf")
for variant in ("full", "no_spin", "massless_legs"):
    t0 = time.perf_counter()
    r = sc.inverse_dynamics_batch(ref, pose, pose_dot, pose_ddot, f_ext, m_ext, variant=variant)
    best = min(best, time.perf_counter() - t0)
    arrays.update({f"{variant}.{f}": np.ascontiguousarray(getattr(r, f)) for f in fields})
np.savez(out, **arrays)
print(json.dumps({"s_per_pose": best / n}))
"""


def run(tree: Path, n: int, out: Path) -> float:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPATH"] = str(tree)
    env["OPENBLAS_NUM_THREADS"] = "1"
    proc = subprocess.run([sys.executable, "-c", CHILD, str(n), str(out)], cwd=tree, env=env,
                          capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.splitlines()[-1])["s_per_pose"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--old-rev", required=True, help="the revision to compare this tree with")
    ap.add_argument("--rounds", type=int, default=5, help="rounds in turns (default 5)")
    ap.add_argument("--poses", type=int, default=200_000, help="poses per variant (default 200000)")
    args = ap.parse_args(argv)

    import numpy as np

    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        trees = {args.old_rev: old_tree(args.old_rev, tmp / "old"), "this tree": REPO}
        best = {label: float("inf") for label in trees}
        for r in range(args.rounds):
            for label, tree in (trees.items() if r % 2 == 0 else reversed(trees.items())):
                best[label] = min(best[label], run(tree, args.poses, tmp / f"{r}-{label.replace(' ', '_')}.npz"))
        old = np.load(tmp / f"0-{args.old_rev}.npz")
        new = np.load(tmp / "0-this_tree.npz")
        differ = [k for k in old.files if old[k].shape != new[k].shape or old[k].tobytes() != new[k].tobytes()]

    print(f"inverse_dynamics_batch (backend c), {args.poses} poses x 3 variants, "
          f"best of {args.rounds} rounds in turns:")
    for label, s in best.items():
        print(f"  {label:<20} {1e6 * s:7.3f} us a pose")
    print(f"  this tree / {args.old_rev}: {best['this tree'] / best[args.old_rev]:.3f}x")
    print("outputs differing in any bit: " + (", ".join(differ) if differ else f"none (of {len(old.files)})"))
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
