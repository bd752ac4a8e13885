"""The payload command (``python -m sweeps examples/sweep_payload.toml --fresh -q``) two or more ways,
in turns, many rounds: for a change whose effect is smaller than the machine's drift between runs.

    python benchmarks/bench_sweep_ab.py --old-rev 9c9e77a          # that revision against this tree
    python benchmarks/bench_sweep_ab.py --options "--crosscheck 0" # the default against these options
    python benchmarks/bench_sweep_ab.py --pauses 0,1               # started at once against after 1 s idle
    python benchmarks/bench_sweep_ab.py --old-rev af644f5 --cpu    # and the CPU time of all its processes

Each command runs in a fresh process with the project's bytecode cached (as ``bench_sweep.py``); the
ways take turns (the order swapped every round), each after ``--pause`` seconds of idle (the one
thing ``--pauses`` varies).  Printed: each way's shortest and median wall time, and the ratio of
the medians to the first way's; with ``--cpu``, also the CPU time of the command and every process it
started (``perf stat -e task-clock``; perf must be installed), which a machine's scheduling moves
less than the wall time.  The old revision is exported with ``git archive`` and its
extensions built in a temporary directory (``bench_sweep.old_tree``); the warm-up round builds its
FMU.
"""

from __future__ import annotations

import argparse
import shlex
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_sweep import REPO, bytecode_env, old_tree

EXAMPLE = ["examples/sweep_payload.toml", "--fresh", "-q"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    way = ap.add_mutually_exclusive_group(required=True)
    way.add_argument("--old-rev", help="a revision to compare this tree with")
    way.add_argument("--options", help="command-line options to compare the default with (one string)")
    way.add_argument("--pauses", help="idle seconds before each command, comma list (e.g. 0,1)")
    ap.add_argument("--rounds", type=int, default=16, help="rounds after the warm-up (default 16)")
    ap.add_argument("--pause", type=float, default=1.0, help="idle seconds before each command (default 1)")
    ap.add_argument("--cpu", action="store_true", help="also the CPU time of all the command's processes (perf stat)")
    args = ap.parse_args()
    if args.cpu and shutil.which("perf") is None:
        ap.error("--cpu needs perf (Debian: apt-get install linux-perf)")

    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        env = bytecode_env(tmp)

        def cmd(k: int, extra: list[str] | tuple[str, ...] = ()) -> list[str]:
            return [sys.executable, "-m", "sweeps", *EXAMPLE, "--out", str(tmp / f"out{k}"), *extra]

        if args.old_rev:
            ways = [(args.old_rev, old_tree(args.old_rev, tmp / "old"), cmd(0), args.pause),
                    ("this tree", REPO, cmd(1), args.pause)]
        elif args.options:
            ways = [("default", REPO, cmd(0), args.pause),
                    (args.options, REPO, cmd(1, shlex.split(args.options)), args.pause)]
        else:
            pauses = [float(p) for p in args.pauses.split(",")]
            ways = [(f"after {p:g} s idle", REPO, cmd(k), p) for k, p in enumerate(pauses)]
        for _label, cwd, command, _pause in ways:             # warm-up: bytecode, the old tree's FMU
            subprocess.run(command, cwd=cwd, env=env, check=True)
        walls: dict[str, list[float]] = {label: [] for label, *_ in ways}
        cpus: dict[str, list[float]] = {label: [] for label, *_ in ways}
        stat = tmp / "perf-stat.csv"
        for r in range(args.rounds):
            for label, cwd, command, pause in (ways if r % 2 == 0 else ways[::-1]):
                time.sleep(pause)
                prefix = ["perf", "stat", "-x", ",", "-e", "task-clock", "-o", str(stat), "--"] if args.cpu else []
                t0 = time.perf_counter()
                subprocess.run([*prefix, *command], cwd=cwd, env=env, check=True)
                walls[label].append(time.perf_counter() - t0)
                if args.cpu:
                    cpus[label].append(_task_clock_ms(stat))
    first = statistics.median(walls[ways[0][0]])
    print(f"payload command, {args.rounds} rounds in turns" + (" (under perf stat):" if args.cpu else ":"))
    for label, w in walls.items():
        med = statistics.median(w)
        print(f"  {label:<24} shortest {1000 * min(w):6.0f} ms   median {1000 * med:6.0f} ms   "
              f"median / first {med / first:.3f}")
    if args.cpu:
        first_cpu = statistics.median(cpus[ways[0][0]])
        print("CPU time of all the command's processes:")
        for label, c in cpus.items():
            med = statistics.median(c)
            print(f"  {label:<24} least    {min(c):6.0f} ms   median {med:6.0f} ms   "
                  f"median / first {med / first_cpu:.3f}")
    return 0


def _task_clock_ms(path: Path) -> float:
    """The task-clock [ms] that ``perf stat -x ,`` wrote into ``path`` (the first field of its line)."""
    for line in path.read_text().splitlines():
        if "task-clock" in line:
            return float(line.split(",")[0])
    raise RuntimeError(f"no task-clock in {path}")


if __name__ == "__main__":
    sys.exit(main())
