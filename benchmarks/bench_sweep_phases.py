"""Where the payload command's time goes: a timeline of its phases, in the command's process and in
the processes it forks (docs/sweeps.md, "Measured").

    python benchmarks/bench_sweep_phases.py                 # 7 runs, the best (shortest) of each phase
    python benchmarks/bench_sweep_phases.py --runs 15 --json

Each run is ``python -m sweeps examples/sweep_payload.toml --fresh -q`` in a fresh interpreter
(bytecode cached, as an installed package has it), with the command's functions wrapped to print a
wall-clock time stamp as they start and end (in every process: a forked child inherits the wrappers)
and the exit measured from the last exit handler to the end of the process, seen by this script:

* start: from this script's spawn to the child's first line (Python's start and site);
* imports: until ``sweeps.cli`` is imported; then the command's own imports until planning begins;
* planning (``load_study``), the FMU's staleness check (``ensure_fmu``);
* cases: ``run_cases`` (both processes), with the second process's cross-check FMU runs inside it;
* table (``write_table``: written by the study's second process, or by this one when there is none)
  beside the charts (``_saved_charts``: a forked child's share of them, and this process's);
* report; exit (the exit handlers' end to the process's end: ``pipelines.errors.exit_process``).

A phase's figure is its shortest over the runs (the machine's load only lengthens them); the total is
the shortest whole run.  The wrappers add a few microseconds a call.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

CHILD = r"""
import atexit, functools, importlib, os, sys, time
def mark(what):   # one write of a whole line: the processes' lines never interleave
    os.write(2, f"MARK {time.time():.6f} {os.getpid()} {what}\n".encode())
mark("first line")
atexit.register(lambda: mark("exit handlers done"))      # registered first: runs last
import sweeps.cli as cli
mark("imported sweeps.cli")
def wrap(module, name):
    m = importlib.import_module(module)
    f = getattr(m, name)
    @functools.wraps(f)
    def timed(*a, **k):
        mark(f"> {name}")
        try:
            return f(*a, **k)
        finally:
            mark(f"< {name}")
    setattr(m, name, timed)
for spec in ("sweeps.design.load_study", "pipelines.run_inputs.ensure_fmu", "sweeps.cluster.run_cases",
             "sweeps.cluster._fmu_rows", "sweeps.results.write_table", "sweeps.results._saved_charts",
             "sweeps.results.write_report"):
    wrap(*spec.rsplit(".", 1))
from pipelines.errors import exit_process
exit_process(cli.main(sys.argv[1:]))
"""


def one_run(out: Path, env: dict[str, str]) -> dict[str, float]:
    """The phases of one command [s]."""
    t0 = time.time()
    proc = subprocess.run([sys.executable, "-c", CHILD, "examples/sweep_payload.toml", "--fresh", "-q",
                           "--out", str(out)], cwd=REPO, env=env, capture_output=True, text=True, check=True)
    t_end = time.time()
    marks: dict[str, float] = {}
    parent = None
    for line in proc.stderr.splitlines():
        if line.startswith("MARK "):
            _, stamp, pid, what = line.split(" ", 3)
            parent = parent or pid
            key = what if pid == parent else f"child {what}"
            marks.setdefault(key, float(stamp))        # the first of each (the wrappers nest once)

    def span(a: str, b: str) -> float:
        return marks[b] - marks[a]

    return {"start": marks["first line"] - t0,
            "imports to sweeps.cli": span("first line", "imported sweeps.cli"),
            "the command's imports": span("imported sweeps.cli", "> load_study"),
            "planning": span("> load_study", "< load_study"),
            "FMU staleness check (its freshness record)": span("> ensure_fmu", "< ensure_fmu"),
            "cases and cross-check (both cores)": span("> run_cases", "< run_cases"),
            "  of which: cross-check FMU runs (second process)": span("child > _fmu_rows", "child < _fmu_rows"),
            "table (the second process)" if "child > write_table" in marks else "table (this process)":
                span("child > write_table", "child < write_table") if "child > write_table" in marks
                else span("> write_table", "< write_table"),
            "charts, the forked child's share": span("child > _saved_charts", "child < _saved_charts"),
            "charts, this process's share": span("> _saved_charts", "< _saved_charts"),
            "report": span("> write_report", "< write_report"),
            "exit": t_end - marks["exit handlers done"],
            "total": t_end - t0}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=7, help="runs of the command (default 7)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args(argv)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONDONTWRITEBYTECODE", "PYTHONPATH")}
    with tempfile.TemporaryDirectory() as tmp:
        env["PYTHONPYCACHEPREFIX"] = str(Path(tmp) / "pycache")
        one_run(Path(tmp) / "warm", env)                  # bytecode, the FMU (built if stale), page cache
        runs = [one_run(Path(tmp) / f"r{k}", env) for k in range(args.runs)]
    best = {k: min(r[k] for r in runs) for k in runs[0]}
    if args.json:
        print(json.dumps({"runs": args.runs, "load_avg_1min": os.getloadavg()[0], "best_s": best}, indent=2))
        return 0
    print(f"payload command, {args.runs} runs, load average {os.getloadavg()[0]:.2f}; shortest of each phase:")
    for k, v in best.items():
        print(f"  {k:<52} {1000 * v:7.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
