"""The ``stewart`` command line.

Subcommands: ``run`` (the main job), ``build-fmu``, ``validate-fmu``, ``trajectories``,
``platforms``, ``view``, ``check`` and ``summary``; each has ``--help``.

Exit codes: 0 done (also when the trajectory left the workspace: those steps are status events),
1 the FMU or a tool failed (also: the FMU's library crashed), or ``check`` found a problem, 2 a
usage or input error (bad option, file, output directory, full disk), 130 interrupted (Ctrl-C;
the logs are finalised up to that step).  Errors are one line; a traceback means a bug.
"""

# ruff: noqa: E402 -- the signal flag is installed before the other imports (numpy takes ~0.3 s)
from __future__ import annotations

from . import stopflag
from .blas_threads import single_threaded_blas

stopflag.install_early()         # a Ctrl-C during the imports below is kept, not a traceback
single_threaded_blas()           # before numpy is loaded (pipelines.blas_threads)

import argparse
import contextlib
import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path
from typing import NoReturn

import stewart_core as sc

from .errors import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE, UserError, run_command
from .record import MCAP_COMPRESSIONS
from .trajectories import DEFAULT_TRAJECTORY, parse_overrides, trajectory_help
from .tuning import DEFAULT_POLICY, POLICY_NAMES


def _triple(text: str) -> tuple[float, float, float]:
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected 3 comma-separated numbers, got {text!r}") from None
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"expected 3 comma-separated numbers, got {text!r}")
    return values  # type: ignore[return-value]


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stewart", description="Step the Stewart platform inverse-dynamics FMU along a trajectory and log "
                                    "every step to MCAP (Foxglove) and rerun (.rrd).",
        epilog="Run `stewart run` for the default job (point-to-point move on the reference platform).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("run", help="run a simulation and write run.mcap, run.rrd and summary.json",
                       description="Build the FMU if missing or stale, step it through fmpy along a trajectory "
                                   "and log every step.", formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="examples:\n  stewart run\n  stewart run --trajectory sine --duration 20\n"
                              "  stewart run -t p2p -o end=0.05,0,0.85,0,0,10deg -o move=1.5\n"
                              "  stewart run --trajectory csv:moves.csv --platform my_platform.toml --step 0.002\n"
                              "  stewart run -t sine --set 0.5:platform.mass=120 --set 2:variant=no_spin\n"
                              "See `stewart trajectories` for the trajectory kinds, options and the CSV format.")
    p.add_argument("-t", "--trajectory", default=DEFAULT_TRAJECTORY, metavar="SPEC",
                   help="p2p | sine | csv:PATH | PATH.csv | PATH.toml (default: %(default)s)")
    p.add_argument("-o", "--traj-opt", action="append", metavar="KEY=VALUE", default=[],
                   help="trajectory option, repeatable (e.g. move=1.5, end=0,0,0.8,0,0,5deg, amplitude.z=0.05)")
    p.add_argument("-p", "--platform", default="reference", metavar="NAME|FILE.toml",
                   help=f"built-in platform ({', '.join(sc.BUILTIN_PLATFORMS)}) or a parameter file "
                        "(default: %(default)s)")
    p.add_argument("--step", type=_positive, default=1e-3, metavar="S",
                   help="communication step size [s] (default: %(default)s)")
    p.add_argument("--duration", type=_positive, default=None, metavar="S",
                   help="simulated time [s] (default: the trajectory's own duration)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output directory (default: logs/<UTC timestamp>-<trajectory>/); an existing run there is "
                        "refused unless --replace is given")
    p.add_argument("--replace", action="store_true",
                   help="replace the run in --out, but only once the new run has finished (the new run is written "
                        "beside it in DIR.replacing; a failed or interrupted run leaves the old one untouched)")
    p.add_argument("--sinks", default="mcap,rrd", metavar="LIST",
                   help="comma-separated sinks to write: mcap, rrd, or none (default: %(default)s)")
    p.add_argument("--mcap-compression", choices=MCAP_COMPRESSIONS, default=MCAP_COMPRESSIONS[0],
                   help="compression of run.mcap's chunks: lz4 (default: about a quarter less log-writer CPU) or "
                        "zstd (about a fifth smaller files); every MCAP reader reads both")
    p.add_argument("--no-mcap", action="store_true", help="do not write run.mcap")
    p.add_argument("--no-rrd", action="store_true", help="do not write run.rrd")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no table (errors only)")
    p.add_argument("--progress", action="store_true", help="show the progress bar even when stderr is not a terminal")
    p.add_argument("--fmu", type=Path, default=None, metavar="FILE",
                   help="use this FMU as it is (default: fmu/build/StewartPlatform.fmu, rebuilt when stale)")
    p.add_argument("--variant", choices=tuple(v.name for v in sc.vocabulary.VARIANTS), default="full",
                   help="model variant (default: %(default)s)")
    p.add_argument("--estimate-derivatives", action="store_true",
                   help="let the FMU estimate pose_dot/pose_ddot from past poses instead of the trajectory's")
    p.add_argument("--policy", choices=POLICY_NAMES, default=None,
                   help="the FMU's infeasible_pose_policy: what a step without valid outputs (pose outside the "
                        "stroke, near-singular, ...) returns -- discard: fmi2Discard (the runner repeats the step, "
                        "which the FMU accepts with its outputs held), warning: fmi2Warning, hold: fmi2OK with "
                        f"the status output set (default: the FMU's, {POLICY_NAMES[DEFAULT_POLICY]})")
    p.add_argument("--set", action="append", default=[], metavar="TIME:NAME=VALUE", dest="set_changes",
                   help="change a tunable FMU parameter during the run, repeatable: from the first communication "
                        "point at or after TIME [s of sim time], e.g. 0.5:platform.mass=120, 1:friction.prismatic=50,"
                        " 2:variant=no_spin, 2:infeasible_pose_policy=discard (see docs/runner.md)")
    p.add_argument("--f-ext", type=_triple, default=(0.0, 0.0, 0.0), metavar="FX,FY,FZ",
                   help="constant external force on the platform [N], platform frame")
    p.add_argument("--m-ext", type=_triple, default=(0.0, 0.0, 0.0), metavar="MX,MY,MZ",
                   help="constant external moment on the platform [N m], platform frame")
    p.add_argument("--flush-every", type=_positive, default=1.0, metavar="S",
                   help="flush the logs every S seconds of sim time, at most 1 (default: %(default)s)")
    p.add_argument("--in-process-sinks", action="store_true",
                   help="write the logs in the runner's process instead of a parallel log-writer process")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("build-fmu", help="build fmu/build/StewartPlatform.fmu",
                       description="Build the native FMU unless it is up to date, and say which platforms' "
                                   "binaries it holds: this machine's only (what `stewart run` needs, seconds), "
                                   "or with --all-platforms linux64, win64 and darwin64 (the FMU to hand on).")
    p.add_argument("--force", action="store_true", help="rebuild even if up to date")
    p.add_argument("--check", action="store_true", help="only report whether it is stale (exit 1 if so)")
    p.add_argument("--all-platforms", action="store_true",
                   help="every platform's binary, cross-compiled with zig (pip install -e '.[cross]'); an FMU "
                        "with this machine's binary only is then stale")
    p.add_argument("--model", choices=("plant", "controller", "pose_source", "all"), default=None,
                   help="build a closed-loop FMU instead (fmu/build/StewartPlatformPlant.fmu, StewartController.fmu, "
                        "StewartPoseSource.fmu; docs/plant.md); all: those three and the inverse FMU "
                        "(default: the inverse FMU only)")
    p.set_defaults(func=cmd_build_fmu)

    p = sub.add_parser("validate-fmu", help="validate the built FMU with fmpy",
                       description="Run fmpy's validation of the FMU's modelDescription and check that it "
                                   "has every variable the runner needs; then instantiate it and do one step.")
    p.add_argument("--fmu", type=Path, default=None, metavar="FILE", help="FMU to validate (default: the built one)")
    p.set_defaults(func=cmd_validate_fmu)

    p = sub.add_parser("trajectories", help="list the trajectory kinds, their options and the CSV format",
                       description="List the trajectory kinds, their options and the CSV format.")
    p.set_defaults(func=cmd_trajectories)

    p = sub.add_parser("platforms", help="list the built-in platforms (or show one's parameters)",
                       description="List the built-in platforms; with a name or TOML file, print its flat parameters.")
    p.add_argument("name", nargs="?", help="built-in platform or TOML file to show")
    p.set_defaults(func=cmd_platforms)

    p = sub.add_parser("export", help="write a platform's description: export urdf [-p PLATFORM] [-o FILE]",
                       description="Write the URDF of a platform (generated from its parameters: base, legs as "
                                   "lower and upper parts, platform, the U and S joints as frames named as in /tf).")
    p.add_argument("what", choices=["urdf"], help="what to write")
    p.add_argument("-p", "--platform", default="reference", help="built-in platform or TOML file (default reference)")
    p.add_argument("-o", "--output", type=Path, default=None, help="file to write (default: standard output)")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("view", help="open a run's .rrd in rerun (prints the command without a display)",
                       description="Open a run in the rerun viewer.  Without a display, print the commands to "
                                   "use elsewhere instead.")
    p.add_argument("path", nargs="?", type=Path, default=None,
                   help="run directory or .rrd file (default: the newest run under logs/)")
    p.add_argument("--web", action="store_true", help="serve the web viewer instead (rerun --web-viewer)")
    p.add_argument("--print", action="store_true", dest="print_only", help="only print the command")
    p.add_argument("--screenshot", type=Path, metavar="FILE.png", default=None,
                   help="render the run's stored layout headless into FILE.png instead (no display or GPU "
                        "needed: Mesa's CPU Vulkan driver, Debian package mesa-vulkan-drivers)")
    p.add_argument("--at", type=float, metavar="T", default=None,
                   help="with --screenshot: the sim time to show [s] (default: the end of the run)")
    p.add_argument("--size", default="1600x1100", metavar="WxH",
                   help="with --screenshot: window and PNG size in pixels (default: 1600x1100)")
    p.set_defaults(func=cmd_view)

    p = sub.add_parser("check", help="verify a run's files (MCAP CRCs and indexes, rerun mcap check, rrd verify)",
                       description="Read run.mcap back with CRC validation, run `rerun mcap check` and "
                                   "`rerun rrd verify` on the run's files.")
    p.add_argument("path", nargs="?", type=Path, default=None, help="run directory (default: the newest under logs/)")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("replay", help="re-run a recorded run from its run.mcap alone and compare every output",
                       description="Re-run a run from its run.mcap alone (the attached FMU, the recorded "
                                   "parameters, step size, variant, infeasible-pose policy, parameter changes and "
                                   "per-step inputs), on this or any other "
                                   "machine, and report whether every output (/legs, /status) is bit-identical. "
                                   "Exit status: 0 identical, 1 a difference (each named with its first step), "
                                   "2 unusable file.")
    p.add_argument("path", nargs="?", type=Path, default=None,
                   help="run directory or run.mcap (default: the newest run under logs/)")
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser("summary", help="print the per-leg table of a finished run",
                       description="Print the per-leg table from a run's summary.json.")
    p.add_argument("path", nargs="?", type=Path, default=None, help="run directory (default: the newest under logs/)")
    p.add_argument("--json", action="store_true", help="print the JSON document instead")
    p.set_defaults(func=cmd_summary)

    # the study runner lives in the sweeps package (also installed as `stewart-sweep`)
    from sweeps.cli import DESCRIPTION as SWEEP_DESCRIPTION
    from sweeps.cli import EPILOG as SWEEP_EPILOG
    from sweeps.cli import TOO_LARGE as SWEEP_TOO_LARGE
    from sweeps.cli import add_arguments as add_sweep_arguments
    from sweeps.cli import cmd_sweep

    p = sub.add_parser("sweep", help="parameter and trajectory studies, or workspace maps, on Dask (docs/sweeps.md)",
                       description=SWEEP_DESCRIPTION, epilog=SWEEP_EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_sweep_arguments(p)
    p.set_defaults(func=cmd_sweep, too_large=SWEEP_TOO_LARGE)

    # the closed loop on co-simulation engines lives in the systems package (docs/system.md)
    from systems.cli import add_arguments as add_system_arguments

    add_system_arguments(sub)
    return parser


# --------------------------------------------------------------------------------------------


def cmd_run(args: argparse.Namespace) -> int:
    from .runner import SINKS, RunConfig, report, run

    sinks = [] if args.sinks.strip() in ("", "none") else [s.strip() for s in args.sinks.split(",") if s.strip()]
    for s in sinks:
        if s not in SINKS:
            raise UserError(f"--sinks: unknown sink {s!r} (choose from {', '.join(SINKS)}, or none)")
    if args.no_mcap and "mcap" in sinks:
        sinks.remove("mcap")
    if args.no_rrd and "rrd" in sinks:
        sinks.remove("rrd")
    cfg = RunConfig(trajectory=args.trajectory, traj_options=parse_overrides(args.traj_opt), platform=args.platform,
                    step_size=args.step, duration=args.duration, out_dir=args.out, sinks=tuple(sinks),
                    mcap_compression=args.mcap_compression,
                    quiet=args.quiet, progress=True if args.progress else None, fmu_path=args.fmu,
                    variant=args.variant, estimate_derivatives=args.estimate_derivatives, policy=args.policy,
                    changes=tuple(args.set_changes), f_ext=args.f_ext,
                    m_ext=args.m_ext, batch_seconds=min(args.flush_every, 1.0),
                    sink_process=False if args.in_process_sinks else None,
                    command="stewart " + " ".join(sys.argv[1:]), replace=args.replace)
    result = run(cfg)
    if not args.quiet:
        print(report(result))
    elif result.summary["status"]["discarded_steps"]:
        print(f"note: {result.summary['status']['discarded_steps']} steps without valid outputs, discarded or held "
              f"by the FMU (status events in {result.out_dir})", file=sys.stderr)
    if result.interrupted:
        print(f"stewart: interrupted; logs finalised in {result.out_dir}"
              + (f" ({result.note})" if result.note else ""), file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_OK


def _build_model_fmus(args: argparse.Namespace) -> int:
    """``build-fmu --model``: the closed loop's FMUs (fmu.models), each reused when up to date."""
    from fmu import build, models

    names = models.MODEL_NAMES if args.model == "all" else (args.model,)
    stale_any = False
    for name in names:
        target = models.model_fmu_path(name)
        all_platforms = True if args.all_platforms else None
        stale = models.is_model_stale(name, target, all_platforms)
        if args.check:
            stale_any |= stale
            print(f"{target}: {'stale or missing' if stale else 'up to date'}"
                  + ("" if stale else f"; {build.describe_platforms(target)}"))
            continue
        if not args.force and not stale:
            print(f"{target} is up to date (guid {build.built_guid(target)}; --force rebuilds); "
                  f"{build.describe_platforms(target)}")
            continue
        try:
            path = models.build_model_fmu(name, all_platforms=bool(args.all_platforms), force=True)
        except RuntimeError as exc:
            raise UserError(f"building {target.name} failed: {exc}") from None
        print(f"{path} (guid {build.built_guid(path)}); {build.describe_platforms(path)}")
    return EXIT_FAILED if stale_any else EXIT_OK


def cmd_build_fmu(args: argparse.Namespace) -> int:
    if args.model is not None:
        status = _build_model_fmus(args)
        return status if args.model != "all" else max(status, _build_inverse_fmu(args))
    return _build_inverse_fmu(args)


def _build_inverse_fmu(args: argparse.Namespace) -> int:
    from fmu import build

    target = build.fmu_path()
    platforms = "all" if args.all_platforms else None     # None: whichever binaries a fresh FMU holds
    if args.check:
        stale = build.is_stale(target, platforms=platforms)
        print(f"{target}: {'stale or missing' if stale else 'up to date'}"
              + ("" if stale else f"; {build.describe_platforms(target)}"))
        return EXIT_FAILED if stale else EXIT_OK
    if not args.force and not build.is_stale(target, platforms=platforms):
        print(f"{target} is up to date (guid {build.built_guid(target)}; --force rebuilds); "
              f"{build.describe_platforms(target)}")
        return EXIT_OK
    from .run_inputs import ensure_fmu

    path = ensure_fmu(None, lambda m: print(m, file=sys.stderr), force=True, platforms=platforms or "host")
    print(f"{path} (guid {build.built_guid(path)}); {build.describe_platforms(path)}")
    return EXIT_OK


def cmd_validate_fmu(args: argparse.Namespace) -> int:
    from fmpy.validation import validate_fmu

    from .run_inputs import default_fmu_path

    path = args.fmu or default_fmu_path()
    if not Path(path).is_file():
        raise UserError(f"no FMU at {path} (build it with `stewart build-fmu`)")
    problems = validate_fmu(str(path))
    if problems:
        print(f"{path}: {len(problems)} problem(s) found by fmpy's validation:")
        for prob in problems:
            print(f"  - {prob}")
        return EXIT_FAILED
    from fmu.build import describe_platforms

    print(f"{path}: fmpy validation passed; {describe_platforms(path)}")
    # the runner's contract: every variable it sets and reads exists, and one step works
    import numpy as np

    from . import record
    from .fmu_session import FmuSession

    params = sc.builtin_params("reference")
    # the widths come from the interface table (an output added there is one more column here)
    home = np.zeros(len(record.INPUT_NAMES))
    home[record.POSE] = params.home_pose
    with FmuSession(Path(path), params, 1e-3, first_inputs=home) as session:
        out = np.zeros((1, len(record.OUTPUT_NAMES)))
        st, fs = np.zeros(1, np.int32), np.zeros(1, np.int8)
        session.step_batch(0, np.zeros(1), home[None], out, st, fs)
        print(f"instantiated and stepped once: guid {session.guid}, status {int(st[0])}, "
              f"actuator forces at home {np.round(out[0, record.FORCE], 2).tolist()} N")
    return EXIT_OK


def cmd_trajectories(args: argparse.Namespace) -> int:
    print(trajectory_help())
    return EXIT_OK


def cmd_platforms(args: argparse.Namespace) -> int:
    if args.name is None:
        for name in sc.BUILTIN_PLATFORMS:
            p = sc.builtin_params(name)
            print(f"{name}: {p.description}")
        print("\nA TOML parameter file works too: --platform FILE.toml (see stewart_core/platforms/reference.toml).")
        return EXIT_OK
    from .run_inputs import load_platform

    p = load_platform(args.name)
    specs = {s.name: s for s in sc.PARAM_SPECS}
    for key, value in sc.flatten_params(p).items():
        print(f"{key:<36} {value:>14.6g} {specs[key].unit}")
    return EXIT_OK


def cmd_export(args: argparse.Namespace) -> int:
    from .run_inputs import load_platform
    from .urdf import urdf

    text = urdf(load_platform(args.platform))
    if args.output is None:
        sys.stdout.write(text)
        return EXIT_OK
    try:
        args.output.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise UserError(f"{args.output}: cannot write the URDF ({exc.strerror or exc})") from None
    print(f"{args.output}: URDF of platform {args.platform}")
    return EXIT_OK


def _latest_run(path: Path | None) -> Path:
    if path is not None:
        if not path.exists():
            raise UserError(f"{path}: no such file or directory")
        return path
    runs = sorted((p for p in Path("logs").glob("*") if p.is_dir() and (p / "summary.json").exists()),
                  key=lambda p: p.stat().st_mtime)
    if not runs:
        raise UserError("no runs under logs/ (run `stewart run` first, or give a path)")
    return runs[-1]


def cmd_view(args: argparse.Namespace) -> int:
    target = _latest_run(args.path)
    rrd = target / "run.rrd" if target.is_dir() else target
    if not rrd.exists():
        raise UserError(f"{rrd}: no such file (was the run made with --no-rrd?)")
    if args.screenshot is not None:
        from .screenshot import screenshot

        if not re.fullmatch(r"\d+x\d+", args.size):
            raise UserError(f"--size must look like 1600x1100, got {args.size!r}")
        from .system_log import is_system_rrd

        drawn = screenshot(rrd, args.screenshot, args.at, args.size)
        kind = " (a system run: the plant solid, the commanded pose as a ghost)" if is_system_rrd(rrd) else ""
        print(f"{args.screenshot}: {rrd} at sim time {drawn:.3f} s{kind}")
        return EXIT_OK
    if args.at is not None:
        raise UserError("--at needs --screenshot")
    cmd = ["rerun", str(rrd)] + (["--web-viewer"] if args.web else [])
    has_display = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or sys.platform in (
        "darwin", "win32")
    mcap = rrd.with_suffix(".mcap")
    if args.print_only or (not has_display and not args.web):
        if not args.print_only:
            print("no display here; on a machine with one, run:")
        print(" ".join(cmd))
        if mcap.exists():
            print(f"or open {mcap} in Foxglove (app.foxglove.dev or the desktop app)")
        return EXIT_OK
    from .tools import rerun_exe  # the installed rerun-sdk's viewer, not a rerun on PATH

    return subprocess.call([rerun_exe(), *cmd[1:]])


def cmd_check(args: argparse.Namespace) -> int:
    from .checks import check_run

    target = _latest_run(args.path)
    ok = check_run(target if target.is_dir() else target.parent, print)
    return EXIT_OK if ok else EXIT_FAILED


def cmd_replay(args: argparse.Namespace) -> int:
    from .replay import replay

    target = _latest_run(args.path)
    result = replay(target)
    if result.identical:
        print(f"{target}: replayed {result.steps} steps with the attached FMU: every output bit-identical")
        return EXIT_OK
    print(f"{target}: replayed {result.steps} steps: outputs DIFFER")
    for line in result.mismatches:
        print(f"  {line}")
    return EXIT_FAILED


def cmd_summary(args: argparse.Namespace) -> int:
    from .summary import format_table, read_summary

    target = _latest_run(args.path)
    doc = read_summary(target / "summary.json" if target.is_dir() else target)
    print(json.dumps(doc, indent=2) if args.json else format_table(doc))
    return EXIT_OK


def _dispatch(args: argparse.Namespace) -> int:
    """Run the subcommand under the commands' error policy (:func:`pipelines.errors.run_command`):
    usage and input errors one line and exit 2, FMU failures one line and exit 1; anything else is
    a bug and keeps its traceback."""
    def command() -> int:
        if args.command not in FLAG_COMMANDS:
            stopflag.restore_defaults()       # Ctrl-C: KeyboardInterrupt again (and now, if one came)
        return args.func(args)

    return run_command(f"stewart {args.command}", command, too_large=getattr(args, "too_large", TOO_LARGE))


#: Subcommands that stop on a flag set by SIGINT/SIGTERM (pipelines.stopflag) rather than by
#: KeyboardInterrupt: a run finalises its logs, whenever the signal comes.
FLAG_COMMANDS = ("run",)


#: What ``out of memory`` means for a run (the sweep subcommand has its own: sweeps.cli.TOO_LARGE).
TOO_LARGE = "an input file or the run is too large for this machine: use a shorter trajectory or a larger --step"


#: Subcommands that load the FMU's native library: run in a child process (see :func:`_isolated`).
ISOLATED = ("run", "validate-fmu", "replay", "system")


def _isolated(args: argparse.Namespace) -> int:
    """Run the subcommand in a forked worker process, so that a crash in native code -- the FMU's
    library dying with SIGSEGV or SIGBUS on a broken FMU file -- ends with one line and exit 1
    instead of killing ``stewart`` with no message.

    This process only waits: it forwards SIGINT/SIGTERM to the worker, and the worker gets
    SIGTERM from the kernel if this process dies, whatever kills it (Linux ``PR_SET_PDEATHSIG``),
    which stops the run at the next step with its logs finalised.  After a crash it removes the
    worker's FMU extraction directory.  Without fork (or with ``STEWART_NO_ISOLATION`` set) the
    subcommand runs in this process."""
    if not hasattr(os, "fork") or os.environ.get("STEWART_NO_ISOLATION"):
        return _dispatch(args)
    sys.stdout.flush()
    sys.stderr.flush()
    supervisor = os.getpid()
    held_at_fork = stopflag.EARLY.signal          # the worker inherits a signal that came before
    done_r, done_w = os.pipe()                    # the worker's exit code, written by our code only
    pid = os.fork()
    if pid == 0:                                  # the worker
        os.close(done_r)
        code = EXIT_FAILED
        try:
            _die_with_parent(signal.SIGTERM)
            if os.getppid() != supervisor:       # the supervisor died before prctl took effect
                os.kill(os.getpid(), signal.SIGTERM)
            code = _dispatch(args)
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else EXIT_FAILED
        except BaseException:                     # a bug: keep its traceback
            import traceback

            traceback.print_exc()
        finally:
            try:
                sys.stdout.flush()
                sys.stderr.flush()
            finally:
                with contextlib.suppress(OSError):
                    os.write(done_w, str(code).encode())
                os._exit(code)

    def forward(signum, _frame):
        try:
            os.kill(pid, signum)
        except ProcessLookupError:
            pass

    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, forward)
    if stopflag.EARLY.signal is not None and held_at_fork is None:   # came between the fork and now
        forward(stopflag.EARLY.signal, None)
    os.close(done_w)
    _, status = os.waitpid(pid, 0)
    # the worker is done: a late Ctrl-C (the second of a double Ctrl-C that the worker's quick
    # finalising outran) must not kill this process during its exit and turn exit 130 into death
    # by SIGINT -- at interpreter shutdown Python's own handler is gone
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, signal.SIG_IGN)
    os.set_blocking(done_r, False)
    try:
        reported = os.read(done_r, 16)
    except BlockingIOError:                       # a log writer the worker forked still holds the pipe
        reported = b""
    finally:
        os.close(done_r)
    if os.WIFSIGNALED(status) or not reported:
        # the worker did not end through our code: killed by a signal, or ended by native code
        # (ld.so's exit 127 on a damaged library); its FMU extraction directory is left to remove
        from .fmu_session import loader_message, remove_stale_extractions

        loader = loader_message(pid)
        remove_stale_extractions(pid)
        if os.WIFSIGNALED(status):
            sig = os.WTERMSIG(status)
            how = f"died from {signal.Signals(sig).name if sig in signal.Signals._value2member_map_ else sig}"
        else:
            how = f"was ended with exit status {os.WEXITSTATUS(status)}"
        print(f"stewart {args.command}: FMU error: the process stepping the FMU {how} (a crash in native "
              f"code, most likely the FMU's library{': ' + loader if loader else ''}: is the FMU file complete "
              "and built for this machine?); the logs written so far were finalised by the log writer",
              file=sys.stderr)
        return EXIT_FAILED
    return os.WEXITSTATUS(status)


def _die_with_parent(sig: int) -> None:
    """Linux: ask the kernel to send ``sig`` to this process when its parent dies."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, int(sig), 0, 0, 0)   # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    return _isolated(args) if args.command in ISOLATED else _dispatch(args)


def console() -> NoReturn:
    """The ``stewart`` script and ``python -m``: :func:`main`, its status the process's
    (:func:`pipelines.errors.exit_process`)."""
    from pipelines.errors import exit_process

    exit_process(main())


if __name__ == "__main__":
    console()
