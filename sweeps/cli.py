"""``stewart-sweep`` (also ``python -m sweeps``): run a study (the C kernel or the FMU), or a workspace map.

Exit status: 0 done, every case ok; 1 done with failed cases (recorded in the table and the report),
or the FMU/cluster failed; 2 bad command line or sweep file (one line, nothing run); 130 interrupted
(the finished cases are kept: the same command resumes).
"""

# ruff: noqa: E402 -- the BLAS threads are set before the imports below load numpy
from __future__ import annotations

from pipelines.blas_threads import single_threaded_blas

single_threaded_blas()

import argparse
import contextlib
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import NoReturn

from pipelines.errors import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, run_command

from . import SCHEDULER_TIMEOUT_S

ENGINES = ("kernel", "fmu")   # sweeps.case.ENGINES (not imported here: --help stays fast)

#: What ``out of memory`` means for a study (the error policy: :func:`pipelines.errors.run_command`).
TOO_LARGE = "the study is too large for this machine: fewer or shorter cases, or a larger step_size"

DESCRIPTION = """\
Run a parameter/trajectory study of the Stewart platform on Dask: every case of the sweep file is
evaluated by the C kernel's batch (default; several cases per Dask task, a sample cross-checked
bitwise on the FMU) or co-simulated on the FMU (--engine fmu), and summarised per leg: peak and RMS
force, push/pull, peak power and speed, the force-speed front, and the limits (stroke, singularity,
conditioning) on every commanded step, flagged when violated. Results go to OUT/results.parquet (a
row per case), PNG plots and OUT/report.md (violations first, factors without effect, main effects,
Pareto front, the designs an --actuator fits). Every finished case is kept in OUT/cases/, so an
interrupted study resumes where it stopped when the same command is run again.

With --workspace, FILE is a workspace file instead: the inverse-dynamics kernel (no FMU) is evaluated
over a grid of poses with velocity/acceleration envelopes, giving maps of the required actuator
force, stroke use, singularity margin and Jacobian condition number.

Sweep and workspace file format, metrics and units: docs/sweeps.md; examples:
examples/sweep_payload.toml, examples/workspace_reference.toml."""

EPILOG = """\
examples:
  stewart-sweep examples/sweep_payload.toml                 local cluster, one worker per core
  stewart-sweep examples/sweep_payload.toml --workers 2 --out /tmp/payload
  stewart-sweep study.toml --scheduler tcp://head:8786      an existing cluster (dask scheduler/worker)
  stewart-sweep study.toml --dry-run                        validate and list the cases, run nothing
  stewart-sweep --workspace examples/workspace_reference.toml

outputs (DIR): results.parquet, *.png, report.md, cases/<case_id>.json (one per finished case)
exit status: 0 all cases ok; 1 finished with failed cases (see report.md), a cross-check difference,
             FMU/cluster failure, or with --fail-on-violation a limit violated;
             2 bad command line or file (nothing ran); 130 interrupted (rerun the command to resume)"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options (shared by ``stewart-sweep`` and a ``stewart sweep`` subcommand)."""
    p.add_argument("file", type=Path, metavar="FILE.toml", help="sweep file (or workspace file with --workspace)")
    p.add_argument("--workspace", action="store_true",
                   help="FILE is a workspace file: map the kernel over a pose grid (no FMU)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output directory (default: logs/sweep-<study name>, or logs/workspace-<name>)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                   help="run on this Dask scheduler instead of a local cluster (it must answer within "
                        f"{SCHEDULER_TIMEOUT_S:g} s, else one line and exit 2)")
    p.add_argument("--workers", type=_count, default=None, metavar="N",
                   help="local cluster: number of worker processes (default: the cores, at most 8)")
    p.add_argument("--fresh", action="store_true", help="discard the finished cases in DIR and start again")
    p.add_argument("--retry-failed", action="store_true", help="run the failed cases of DIR again (resume)")
    p.add_argument("--fmu", type=Path, default=None, metavar="FILE",
                   help="FMU to run (default: fmu/build/StewartPlatform.fmu, built when missing or stale)")
    p.add_argument("--engine", choices=ENGINES, default="kernel",
                   help="kernel: the C kernel's batch, several cases per Dask task (default); fmu: one FMU "
                        "co-simulation per case (cases with estimate_derivatives always run on the FMU)")
    p.add_argument("--crosscheck", type=_count0, default=2, metavar="N",
                   help="kernel engine: run N random cases of this run on the FMU too and require bitwise equal "
                        "metrics (default 2; 0: off)")
    p.add_argument("--cases-per-task", type=_count, default=None, metavar="N",
                   help="cases per Dask task (default: about 200 000 steps per task, >= 4 tasks per worker)")
    p.add_argument("--fail-on-violation", action="store_true",
                   help="exit 1 when a case's commanded motion violates a limit (stroke, singularity, conditioning)")
    p.add_argument("--objectives", type=_objectives, default=None, metavar="A,B",
                   help="the two columns of the report's Pareto view, both minimised (default "
                        "peak_force_max_N,peak_power_max_W)")
    p.add_argument("--actuator", type=_actuator, action="append", default=[], metavar="FORCE_N:SPEED_M_S",
                   help="list the designs an actuator rated FORCE_N up to SPEED_M_S fits (repeatable), e.g. 250:0.3")
    p.add_argument("--dry-run", action="store_true", help="validate the file and list the cases; run nothing")
    p.add_argument("--progress", action="store_true", help="progress bar even when stderr is not a terminal")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no summary (errors only)")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="stewart-sweep", description=DESCRIPTION, epilog=EPILOG,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    return p


def _actuator(text: str) -> tuple[float, float]:
    force, sep, speed = text.partition(":")
    try:
        rating = (float(force), float(speed))
    except ValueError:
        rating = (float("nan"), float("nan"))
    if not sep or not all(x > 0 and x < float("inf") for x in rating):
        raise argparse.ArgumentTypeError(f"expected FORCE_N:SPEED_M_S with two positive numbers, e.g. 250:0.3; "
                                         f"got {text!r}")
    return rating


def _objectives(text: str) -> tuple[str, str]:
    from .metrics import CASE_METRICS

    names = tuple(t.strip() for t in text.split(","))
    numeric = [m for m in CASE_METRICS if m.endswith(("_N", "_W", "_m", "_m_s", "_max", "_min"))]
    if len(names) != 2 or any(n not in numeric for n in names):
        raise argparse.ArgumentTypeError(f"expected two of {', '.join(numeric)} separated by a comma; got {text!r}")
    return names  # type: ignore[return-value]


def _count0(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"must be at least 0, got {n}")
    return n


def _count(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {n}")
    return n


def cmd_sweep(args: argparse.Namespace) -> int:
    """Run the command; raises :class:`UserError` for bad input (the caller prints it in one line)."""
    from pipelines.extras import require_extra

    require_extra("sweep")     # Dask and matplotlib are not in the default install
    if args.workspace:
        return _workspace(args)
    from pipelines.provenance import start_project_revision

    from .cluster import prestart_second_process

    if not args.dry_run:
        start_project_revision()     # for the table's provenance, found while the study starts
    # a study small enough to run without Dask (most of those run here) uses a second process: forked
    # now, it imports what the cross-check needs while this one plans the study and checks the FMU
    second = (prestart_second_process(crosscheck=args.crosscheck > 0)
              if not args.dry_run and args.scheduler is None and args.workers is None and args.engine == "kernel"
              else None)
    try:
        return _sweep(args, second)
    finally:
        if second is not None:
            second.close()           # it leaves by itself once its jobs are done; unused, it is killed


def _sweep(args: argparse.Namespace, second) -> int:
    """Plan the study, check its FMU, run it (``second``: its second process, or None)."""
    from .design import load_study

    progress = not args.quiet and (args.progress or sys.stderr.isatty())
    study = load_study(args.file, progress=progress and not args.dry_run)
    say = (lambda _m: None) if args.quiet else (lambda m: print(m, file=sys.stderr))
    if args.dry_run:
        print(f"{study.path}: {len(study.cases)} cases ({study.design}, seed {study.seed}), "
              f"factors: {', '.join(f.name for f in study.factors)}")
        for c in study.cases:
            print(f"  {c.index:>5} {c.case_id}  " + ", ".join(f"{k} = {v!r}" for k, v in c.factors.items())
                  + f"  ({c.n_steps} steps of {c.step_size_s:g} s, {c.variant})")
        return EXIT_OK
    from pipelines.errors import FmuError
    from pipelines.outdir import DirLock
    from pipelines.run_inputs import ensure_fmu

    from .case import FmuBlob

    out = args.out or Path("logs") / f"sweep-{study.name}"
    # the kernel engine needs the FMU only for the cross-check, recording and derivative estimation:
    # when the default FMU cannot be built, such a study runs without the cross-check (and says so)
    needs_fmu = args.engine == "fmu" or args.fmu is not None or any(
        c.record or c.estimate_derivatives for c in study.cases[:1])
    try:
        fmu_file = ensure_fmu(args.fmu, say)
        if needs_fmu:
            # a file that is no (or another) FMU: one error now, not one per case.  The default FMU of
            # a kernel study is this project's own build, checked fresh by ensure_fmu; its only use is
            # the cross-check, which reads it in its own process (fmpy is not imported here: 0.05 s)
            from pipelines.fmu_session import checked_model_description

            checked_model_description(fmu_file)
        blob = FmuBlob.read(fmu_file)
    except FmuError as exc:
        if needs_fmu:
            raise
        print(f"stewart-sweep: warning: no FMU, so no cross-check ({exc})".replace("\n", " "), file=sys.stderr)
        blob, args.crosscheck = None, 0
    with DirLock(out, "study"):        # one study at a time in OUT, as one run at a time in a run's --out
        return _run_study(args, study, blob, out, progress, say, second)


def _run_study(args: argparse.Namespace, study, blob, out: Path, progress: bool, say, second=None) -> int:
    """Run the cases (in this process or on Dask), write the table, plots and report, say the outcome."""
    from . import results
    from .cluster import IN_PROCESS_STEPS, connect, run_cases

    say(f"{study.name}: {len(study.cases)} cases -> {out} ({args.engine} engine)")
    t0 = time.perf_counter()
    here = (args.scheduler is None and args.workers is None and args.engine == "kernel"
            and _steps(study) <= IN_PROCESS_STEPS)
    cluster = None if here else (lambda: connect(args.scheduler, args.workers))
    if args.quiet and not here:
        import logging  # Dask's: a study run here has none

        logging.getLogger("distributed").setLevel(logging.ERROR)
    if second is not None and not here:
        second.close()               # on Dask: its workers are the other processes
        second = None
    run = run_cases(cluster, study, blob, out, fresh=args.fresh,
                    retry_failed=args.retry_failed, progress=progress, engine=args.engine,
                    cases_per_task=args.cases_per_task, crosscheck=args.crosscheck,
                    say=lambda m: print(m, file=sys.stderr), second=second)
    rate = run.evaluated / run.wall_s if run.wall_s > 0 and run.evaluated else 0.0
    where = _here(run.processes) if here else f"in {run.tasks} Dask tasks on {_workers(run.workers)}"
    note = (f"This run: {run.evaluated} cases ({args.engine} engine) {where} in {run.wall_s:.2f} s "
            f"({rate:.2f} cases/s); {run.skipped} were already done.")
    if run.resubmitted:
        note += f" {run.resubmitted} tasks were run again after their worker was lost."

    def run_note() -> str:
        # taken when the report is written: the cross-check's FMU runs may still be going on in the
        # study's second process while the table and the charts are made
        check = run.crosscheck
        if check is None or not check.cases:
            return note
        return note + (f" Cross-check: cases {', '.join(map(str, check.cases))} run on the FMU too: "
                       + ("every metric bitwise equal." if not check.mismatches else
                          f"{len(check.mismatches)} metrics differ."))

    with _output_errors(out):
        files = results.write_all(study, run.rows, Path(out), run_note, objectives=args.objectives or (),
                                  actuators=args.actuator, fronts=run.fronts,
                                  table=run.held_rows if run.held_rows is not None else run.table(),
                                  table_process=second.taking_jobs if second is not None else None)
    violating = run.violations
    if not args.quiet:
        print(f"{len(run.rows)} of {len(study.cases)} cases finished ({run.failed} failed); evaluated now: "
              f"{run.evaluated}, skipped (done before): {run.skipped}; {time.perf_counter() - t0:.1f} s, "
              f"{rate:.2f} cases/s {_here(run.processes) if here else 'in ' + _workers(run.workers)}")
        for label, path in files.items():
            print(f"  {label:<28} {path}")
        if run.failed:
            print(f"{run.failed} cases failed: see the report (errors per case) or rerun with --retry-failed")
        if violating:
            print(f"stewart-sweep: warning: {results.violation_line(violating)}", file=sys.stderr)
        from .analysis import passes

        for force, speed in args.actuator:
            fit = sum(passes(r, force, speed) for r in run.rows)
            print(f"{fit} of {sum(bool(r.get('ok')) for r in run.rows)} designs fit a {force:g} N, {speed:g} m/s "
                  "actuator (see the report)")
    check = run.crosscheck
    if check is not None and check.mismatches:
        case, col, k, f = check.mismatches[0]
        print(f"stewart-sweep: error: cross-check failed: case {case}: {col} = {k!r} (kernel) but {f!r} (FMU); "
              f"{len(check.mismatches)} metrics differ", file=sys.stderr)
        return EXIT_FAILED
    if run.interrupted:
        print(f"stewart-sweep: interrupted: {len(run.rows)} of {len(study.cases)} cases kept in {out}/cases; "
              "run the same command to resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    if run.failed:
        return EXIT_FAILED
    return EXIT_FAILED if violating and args.fail_on_violation else EXIT_OK


def _workspace(args: argparse.Namespace) -> int:
    from pipelines.outdir import DirLock

    from .workspace import load_workspace

    ws = load_workspace(args.file)
    if args.dry_run:
        print(f"{ws.path}: {ws.n_poses} poses x {ws.n_motions} motions per pose, {ws.n_tasks} tasks")
        return EXIT_OK
    out = args.out or Path("logs") / f"workspace-{ws.name}"
    with DirLock(out, "workspace map"):
        return _map_workspace(args, ws, out)


def _map_workspace(args: argparse.Namespace, ws, out: Path) -> int:
    from .cluster import connect
    from .workspace import (
        IN_PROCESS_EVALUATIONS,
        feasibility_line,
        run_workspace,
        workspace_table,
        write_workspace,
    )

    t0 = time.perf_counter()
    progress = not args.quiet and (args.progress or sys.stderr.isatty())
    if args.scheduler is None and args.workers is None and ws.n_poses * ws.n_motions <= IN_PROCESS_EVALUATIONS:
        result = run_workspace(None, ws)
    else:
        with connect(args.scheduler, args.workers) as client:
            result = run_workspace(client, ws, progress=progress)
    with _output_errors(out):
        files = write_workspace(ws, result, Path(out))
    wall = time.perf_counter() - t0
    if not args.quiet:
        where = f"{'on' if result.workers else 'in'} {_workers(result.workers)}"
        print(f"{ws.n_poses} poses ({ws.n_poses * ws.n_motions} kernel evaluations) in {result.wall_s:.2f} s: "
              f"{ws.n_poses / result.wall_s:,.0f} poses/s {where} ({wall:.1f} s in all)")
        print(feasibility_line(ws, workspace_table(ws, result)))
        for label, path in files.items():
            print(f"  {label:<28} {path}")
    return EXIT_OK


@contextlib.contextmanager
def _output_errors(out: Path) -> Iterator[None]:
    """A table or plot that cannot be written (a full disk: pyarrow, matplotlib and PIL raise
    OSError) is an output error, one line and exit 2; the finished cases stay in OUT/cases."""
    from pipelines.errors import OutputError

    try:
        yield
    except OSError as exc:
        raise OutputError(f"writing the results into {out} failed: {exc.strerror or exc}") from None


def _here(processes: int) -> str:
    return "in this process" if processes == 1 else f"in this process and {processes - 1} forked (no Dask)"


def _workers(n: int) -> str:
    return "this process" if n == 0 else f"{n} worker" if n == 1 else f"{n} workers"


def _steps(study) -> int:
    """The study's commanded steps, estimated from its first case (the cases' lengths rarely differ much)."""
    from pipelines.errors import UserError

    try:
        return len(study.cases) * study.cases[0].n_steps if len(study.cases) else 0
    except UserError:
        return 0


def main(argv: list[str] | None = None) -> int:
    """``stewart-sweep``: the same error policy as ``stewart`` (one implementation,
    :func:`pipelines.errors.run_command`): bad input one line and exit 2, FMU failure exit 1, a bug
    keeps its traceback."""
    args = build_parser().parse_args(argv)
    return run_command("stewart-sweep", lambda: cmd_sweep(args), too_large=TOO_LARGE)


def console() -> NoReturn:
    """The ``stewart-sweep`` script and ``python -m``: :func:`main`, its status the process's
    (:func:`pipelines.errors.exit_process`)."""
    from pipelines.errors import exit_process

    exit_process(main())


if __name__ == "__main__":
    console()
