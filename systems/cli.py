"""``stewart system build`` and ``stewart system run``: the closed loop's files and its runs on the
co-simulation engines (docs/system.md).  Wired into the ``stewart`` command by pipelines/cli.py."""

from __future__ import annotations

import argparse
import datetime
import importlib.util
import json
import sys
from pathlib import Path

from pipelines.errors import EXIT_FAILED, EXIT_OK, FmuError, UserError
from pipelines.extras import EXTRAS

DESCRIPTION = """\
The closed loop of docs/system.md: a pose source, the inverse-dynamics FMU as feedforward, a leg-space
PD controller and the forward-dynamics plant, as an SSP 1.0 package and an OSP system structure, run
on existing co-simulation engines (libcosim through libcosimpy, Ecos through ecospy)."""

RUN_EPILOG = """\
examples:
  stewart system build
  stewart system run examples/closed_loop.ssp
  stewart system run examples/closed_loop.ssp --engine libcosim,ecos --trajectory sine \
      --traj-opt frequency=1,1,1,1,1,1 --stop 2
  stewart system run examples/closed_loop_osp --feedback-only
FILE: an .ssp package, its unpacked directory (SystemStructure.ssd), an OspSystemStructure.xml or its
directory (libcosim only).  Exit status: 0 done (also when the pose left the workspace: the status
segments say where), 1 an engine ended the run early, 2 a usage or input error."""

#: engine -> the module of the [system] extra it needs
ENGINE_MODULES = {"libcosim": "libcosimpy", "ecos": "ecospy"}


def add_arguments(sub) -> None:
    """The ``system`` subcommand's own subcommands, added to ``stewart``'s subparsers."""
    p = sub.add_parser("system", help="the closed loop as SSP/OSP files, run on libcosim or Ecos (docs/system.md)",
                       description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    ssub = p.add_subparsers(dest="system_command", metavar="SUBCOMMAND")
    b = ssub.add_parser("build", help="(re)generate the shipped SSP and OSP files from the current FMUs",
                        description="Build the four FMUs when stale and write examples/closed_loop.ssp, "
                                    "examples/closed_loop_ssp/ (SystemStructure.ssd + resources/) and "
                                    "examples/closed_loop_osp/ (OspSystemStructure.xml + the FMUs).")
    b.add_argument("--force", action="store_true", help="rebuild the FMUs even if up to date")
    b.set_defaults(func=cmd_system_build)
    r = ssub.add_parser("run", help="run a system file on libcosim (default) or Ecos and log it",
                        description="Run the closed loop of FILE on a co-simulation engine, fixed step, record "
                                    "every signal at every communication point, write the logs and print the "
                                    "tracking table.", epilog=RUN_EPILOG,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    r.add_argument("file", type=Path, metavar="FILE", help="the system file (see below)")
    r.add_argument("--engine", default="libcosim", metavar="NAMES",
                   help="libcosim, ecos, or both separated by a comma (each run is logged; default: %(default)s)")
    r.add_argument("--step", type=float, default=None, metavar="S",
                   help="communication step [s] (default: the file's base step)")
    r.add_argument("--stop", type=float, default=None, metavar="T",
                   help="stop time [s] (default: the file's, or the --trajectory's duration)")
    r.add_argument("--trajectory", default=None, metavar="SPEC",
                   help="replace the file's trajectory: p2p | sine | csv:PATH | PATH.csv | PATH.toml, as for "
                        "`stewart run -t` (a CSV table goes into a copy of the pose-source FMU; the plant starts on "
                        "the new trajectory; default: the file's)")
    r.add_argument("--traj-opt", action="append", default=[], metavar="KEY=VALUE",
                   help="a --trajectory option, repeatable, as for `stewart run -o` (e.g. frequency=1,1,1,1,1,1)")
    r.add_argument("--feedback-only", action="store_true", help="feedforward_gain = 0: the PD feedback alone")
    r.add_argument("--kp", type=float, default=None, metavar="N/m", help="proportional gain (default: the file's)")
    r.add_argument("--kd", type=float, default=None, metavar="N.s/m", help="derivative gain (default: the file's)")
    r.add_argument("-o", "--out", type=Path, default=None, metavar="OUTDIR",
                   help="output directory (default: logs/<UTC timestamp>-system-<trajectory>/; with two engines "
                        "one subdirectory each)")
    r.set_defaults(func=cmd_system_run)
    p.set_defaults(func=lambda args: _no_subcommand(p))


def _no_subcommand(parser) -> int:
    parser.print_help()
    return 2


def _engines(text: str) -> list[str]:
    from systems.engines import ENGINES

    names = [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise UserError("--engine: give libcosim, ecos or both")
    for n in names:
        if n not in ENGINES:
            raise UserError(f"--engine: unknown engine {n!r} (choose from {', '.join(ENGINES)})")
        if importlib.util.find_spec(ENGINE_MODULES[n]) is None:
            raise UserError(f"--engine {n} needs the [system] extra ({EXTRAS['system'][0]}; missing "
                            f"{ENGINE_MODULES[n]}): pip install -e '.[system]'")
    return list(dict.fromkeys(names))


def _positive(name: str, value: float | None) -> None:
    import math

    if value is not None and not (value > 0 and math.isfinite(value)):
        raise UserError(f"--{name}: must be a finite number > 0, got {value}")


def changes_for(system, args) -> tuple[dict, float | None, dict]:
    """(instance -> name -> value over the file's, the stop time, instance -> FMU replacement) for the
    run's options."""
    import numpy as np

    from pipelines.trajectories import make_trajectory, parse_overrides
    from systems.loop import TRAJECTORY_CODES, csv_source_fmu, initial_state, trajectory_parameters

    changes: dict[str, dict] = {}
    replace: dict = {}
    stop = args.stop
    if args.traj_opt and args.trajectory is None:
        raise UserError("--traj-opt needs --trajectory (the file's trajectory is given by its parameters)")
    if args.trajectory is not None:
        traj = make_trajectory(args.trajectory, np.asarray(system.loop.platform.home_pose, dtype=float),
                               parse_overrides(args.traj_opt))
        if traj.kind not in TRAJECTORY_CODES:
            raise UserError(f"--trajectory {args.trajectory}: the pose-source FMU plays "
                            f"{', '.join(TRAJECTORY_CODES)}, not {traj.kind}")
        changes["source"] = trajectory_parameters(traj)
        changes["plant"] = initial_state(traj)
        if traj.kind == "csv":
            replace["source"] = lambda base, dest: csv_source_fmu(traj, base, dest)
        stop = stop if stop is not None else float(traj.duration_s)
    controller = {}
    if args.feedback_only:
        controller["feedforward_gain"] = 0.0
    for name in ("kp", "kd"):
        value = getattr(args, name)
        if value is not None:
            if not value >= 0:
                raise UserError(f"--{name}: must be >= 0, got {value}")
            controller[name] = float(value)
    if controller:
        changes["controller"] = controller
    return changes, stop, replace


def tracking_table(results) -> str:
    lines = [f"{'engine':10} {'points':>7} {'max position error':>20} {'max angle error':>17}  status",
             f"{'':10} {'':>7} {'[mm]':>20} {'[deg]':>17}"]
    for r in results:
        segs = r.status_segments()
        status = "ok" if not segs and not r.message else "; ".join(
            f"{s['component']} {s['start_s']:.4g}-{s['end_s']:.4g} s: {', '.join(s['flags'])}"
            + (f" (legs {', '.join(map(str, s['legs_outside_stroke']))})" if s["legs_outside_stroke"] else "")
            for s in segs[:4]) + (f"; ... {len(segs) - 4} more" if len(segs) > 4 else "")
        if r.message:
            status = f"ended at t = {r.time_s[-1]:.6g} s" + (f"; {status}" if segs else "")
        lines.append(f"{r.engine:10} {r.n:7d} {r.max_position_error_mm():20.4f} {r.max_angle_error_deg():17.5f}  "
                     f"{status}")
        if r.message:
            lines.append(f"{'':10} {r.message}")
    return "\n".join(lines)


def summary(result) -> dict:
    """summary.json's content when pipelines.system_log is not there to write the logs."""
    return {"engine": result.engine, "step_s": result.step_s, "system_file": result.system_file,
            "points": result.n, "end_time_s": float(result.time_s[-1]), "message": result.message,
            "tracking": result.tracking(), "status_segments": result.status_segments(),
            "controller": result.parameters.get("controller", {}), "fmus": result.fmu_paths}


def write_logs(result, out: Path) -> dict:
    """The run's logs through pipelines.system_log (run.mcap, run.rrd, summary.json), or summary.json
    alone where that module is not installed."""
    if importlib.util.find_spec("pipelines.system_log") is not None:
        from pipelines.system_log import write_system_logs

        return write_system_logs(result, out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot create {out}: {exc.strerror or exc}") from None
    path = out / "summary.json"
    path.write_text(json.dumps(summary(result), indent=2) + "\n")
    return {"summary": str(path)}


def _build_shipped_if_needed(path: Path) -> None:
    """The shipped examples' binaries are written by `stewart system build`, not committed: a first
    `stewart system run examples/closed_loop.ssp` on a fresh clone builds them, as `stewart run` builds
    its FMU (and again when an FMU is stale, so the run never uses FMUs older than the sources)."""
    from systems import build

    try:
        target = path.resolve()
    except OSError:
        return
    shipped = {build.SSP_FILE, build.SSP_DIR, build.SSP_DIR / "SystemStructure.ssd", build.OSP_DIR,
               build.OSP_DIR / "OspSystemStructure.xml"}
    if target not in {p.resolve() for p in shipped}:
        return
    if build.is_built():
        return
    print("building the shipped closed loop (stewart system build) ...", file=sys.stderr, flush=True)
    build.build(log=lambda *a: print(*a, file=sys.stderr, flush=True))


def cmd_system_run(args: argparse.Namespace) -> int:
    from systems.engines import EngineUnavailable, SystemFileError, open_system, run_system

    engines = _engines(args.engine)
    _positive("step", args.step)
    _positive("stop", args.stop)
    _build_shipped_if_needed(Path(args.file))
    try:
        system = open_system(args.file)
        changes, stop, replace = changes_for(system, args)
    except SystemFileError as exc:
        raise UserError(str(exc)) from None
    kind = Path(args.trajectory.removeprefix("csv:")).stem if args.trajectory else "file"
    out = args.out or Path("logs") / (datetime.datetime.now(datetime.UTC).strftime("%Y%m%dT%H%M%SZ")
                                      + f"-system-{kind}")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise UserError(f"-o {out}: exists and is not an empty directory (a run is never written over another)")
    results = []
    for engine in engines:
        try:
            result = run_system(args.file, engine, step_s=args.step, stop_s=stop, changes=changes, replace=replace)
        except SystemFileError as exc:
            raise UserError(str(exc)) from None
        except EngineUnavailable as exc:
            raise UserError(f"--engine {engine}: {exc}") from None
        results.append(result)
        write_logs(result, out / engine if len(engines) > 1 else out)
    print(tracking_table(results))
    print(f"logs: {out}")
    failed = [r for r in results if r.message]
    if failed:
        raise FmuError("; ".join(r.message for r in failed))
    return EXIT_OK


def cmd_system_build(args: argparse.Namespace) -> int:
    from systems.build import build

    try:
        written = build(log=lambda m: print(m, file=sys.stderr), force=args.force)
    except (OSError, RuntimeError) as exc:
        raise FmuError(f"building the system files failed: {exc}") from exc
    for path in written.values():
        print(path)
    return EXIT_OK if written else EXIT_FAILED
