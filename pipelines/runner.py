"""The main job: step the StewartPlatform FMU along a trajectory and log every step.

Three roles, one function each: planning (:func:`plan_run`: the options resolved and checked into a
:class:`RunPlan`, nothing opened), the step loop (:func:`_step_loop`: the FMU stepped batch by
batch, each batch handed to the sinks and the summary) and finalising (:func:`_finalise`: sinks
closed with the result, summary.json, the output directory committed, the result or the failure).

:func:`run` builds the FMU if it is missing or stale, instantiates it through fmpy, and steps it at
t_k = k h for k = 0 .. N-1 (exact multiples of h, no accumulated rounding), in batches of at most
one second of sim time: the batch's inputs come from one vectorised trajectory call, the FMU is
stepped row by row (:class:`~pipelines.fmu_session.FmuSession`), and the batch -- numpy arrays --
goes to the sinks (MCAP, rrd), which encode and flush it as a whole, and to the summary.

Ctrl-C (SIGINT) and SIGTERM only set a flag that the step loop polls, so the FMU is never
interrupted inside a call; the run stops at the next step, and the sinks are finalised either way.
Further signals are ignored until the logs are finalised (a second Ctrl-C cannot lose them).

The output directory is claimed through :class:`~pipelines.outdir.OutputDir`: locked against a
second run, an earlier run refused unless ``replace``, and replaced only after this run succeeded.

Error policy: bad options and files raise :class:`UserError` (exit 2), output failures
:class:`OutputError` (exit 2), FMU failures :class:`FmuError` (exit 1); anything else is a bug and
propagates with its traceback.
"""

from __future__ import annotations

import hashlib
import math
import os
import shlex
import sys
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np

import stewart_core as sc

from . import record as rec
from .errors import FmuError, OutputError, TrajectoryError, UserError, first_line
from .fmu_session import FmuSession, remove_stale_extractions
from .leg_events import LegStrokeDetector
from .outdir import OutputDir
from .provenance import project_revision
from .record import MCAP_COMPRESSIONS, EventDetector, RunInfo, StepBatch, machine_free
from .run_inputs import MAX_STEPS, ensure_fmu, load_platform
from .scene import SCALE_SAMPLES, PlatformDrawing, RunScales, run_scales, scene_batch
from .sink_host import SinkSetup, make_host, prestart_writers, uses_process
from .stopflag import StopFlag, handling, stop_if_asked
from .summary import Summary, format_table, write_json
from .trajectories import DEFAULT_TRAJECTORY, Trajectory, make_trajectory
from .tuning import DEFAULT_POLICY, POLICY_NAMES, VARIANT_NAMES, Schedule, parse_set_option, plan_changes, policy_code

SINKS = ("mcap", "rrd")
#: Longest batch [s of sim time]: the sinks flush once per batch, so this bounds what a crash loses.
MAX_BATCH_SECONDS = 1.0
#: Most steps per batch (bounds memory when the step is tiny).
MAX_BATCH_STEPS = 20_000
#: The last batch's worth of steps goes in this many smaller batches: the log writers are a batch
#: behind the FMU, so their work after the last step (the run's tail) is one of these.
TAIL_SPLIT = 4


@dataclass
class RunConfig:
    """Options of ``stewart run``.  Units: seconds, newtons, newton-metres."""

    trajectory: str = DEFAULT_TRAJECTORY
    traj_options: dict[str, Any] = field(default_factory=dict)
    platform: str = "reference"          # built-in name or a TOML file
    step_size: float = 1e-3              # communication step h [s]
    duration: float | None = None        # [s]; None: the trajectory's natural duration
    out_dir: Path | None = None          # None: logs/<UTC timestamp>-<trajectory>/
    sinks: tuple[str, ...] = SINKS
    mcap_compression: str = MCAP_COMPRESSIONS[0]
    quiet: bool = False
    progress: bool | None = None         # None: when stderr is a terminal and not quiet
    fmu_path: Path | None = None         # None: fmu/build/StewartPlatform.fmu, built when missing or stale
    variant: str = "full"
    estimate_derivatives: bool = False
    policy: str | None = None            # infeasible_pose_policy by name; None: the FMU's default (hold)
    changes: tuple[str, ...] = ()        # --set TIME:NAME=VALUE, applied with the trajectory file's [[set]]
    f_ext: tuple[float, float, float] = (0.0, 0.0, 0.0)   # [N], platform frame
    m_ext: tuple[float, float, float] = (0.0, 0.0, 0.0)   # [N m], platform frame
    batch_seconds: float = MAX_BATCH_SECONDS
    sink_process: bool | None = None     # sinks in a child process; None: where fork exists
    command: str = ""
    replace: bool = False                # replace a finished run in out_dir (only once this one has finished)


@dataclass
class RunResult:
    """Outcome of :func:`run`: the summary document, files written, and how the run ended."""

    summary: dict[str, Any]
    out_dir: Path
    files: dict[str, Path]
    interrupted: bool
    steps: int
    wall_s: float
    note: str = ""                       # e.g. where a failed replacement left its logs


def package_versions() -> dict[str, str]:
    from importlib import metadata  # here, not at the top: 9 ms of every study's start (sweeps imports this module)

    out = {"python": sys.version.split()[0]}
    for name in ("stewart-fmu", "fmpy", "numpy", "scipy", "mcap", "mcap-protobuf-support",
                 "foxglove-schemas-protobuf", "protobuf", "rerun-sdk", "pythonfmu"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _fmu_info(session: FmuSession) -> dict[str, Any]:
    md = session.model_description
    digest = _sha256(session.fmu_path)
    return {"path": machine_free(str(session.fmu_path)), "sha256": digest, "guid": md.guid,
            "fmi_version": md.fmiVersion,
            "model_name": md.modelName, "version": md.version or "", "generation_tool": md.generationTool or "",
            "generation_date": md.generationDateAndTime or ""}


def default_out_dir(trajectory: Trajectory, now: datetime) -> Path:
    stamp = now.strftime("%Y%m%dT%H%M%SZ")
    base = Path("logs") / f"{stamp}-{trajectory.kind}"
    out, k = base, 1
    while out.exists():          # two runs in the same second
        k += 1
        out = base.with_name(f"{base.name}-{k}")
    return out


def _progress(cfg: RunConfig, total: int):
    enabled = cfg.progress if cfg.progress is not None else (not cfg.quiet and sys.stderr.isatty())
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="step", unit_scale=True, file=sys.stderr, mininterval=0.5, dynamic_ncols=True,
                desc="stepping FMU")


def plan_steps(step_size: float, duration: float) -> int:
    """Number of steps N = round(duration / h), checked: both positive and finite, 1 <= N <=
    :data:`MAX_STEPS`.  Raises :class:`UserError` naming the values."""
    h = float(step_size)
    if not (h > 0.0 and math.isfinite(h)):
        raise UserError(f"--step must be a positive number of seconds, got {step_size}")
    if not (duration > 0.0 and math.isfinite(duration)):
        raise UserError(f"--duration must be a positive number of seconds, got {duration}")
    ratio = duration / h
    if not ratio <= MAX_STEPS:            # also catches inf (e.g. --step 5e-324)
        raise UserError(f"{duration:g} s at --step {h:g} s would be {ratio:.3g} steps; a run has at most "
                        f"{MAX_STEPS:,} steps (use a larger --step or a shorter --duration)")
    n_steps = int(round(ratio))
    if n_steps < 1:
        raise UserError(f"--duration {duration} s is shorter than one step of {h} s")
    return n_steps


def _check_inputs(t: np.ndarray, inputs: np.ndarray) -> None:
    """The trajectory's samples must be finite (an extreme option or file value can overflow)."""
    bad = ~np.isfinite(inputs)
    if bad.any():
        k, j = (int(i[0]) for i in np.nonzero(bad))
        raise TrajectoryError(f"the trajectory gives a non-finite {rec.INPUT_NAMES[j]} = {inputs[k, j]} at "
                              f"t = {t[k]:.6g} s (are its options or samples too large?)")


def _nonfinite_messages(batch_steps: np.ndarray, outputs: np.ndarray, rows: np.ndarray) -> list[tuple[int, str]]:
    """Why a step the FMU called fine counts as discarded: its first non-finite output."""
    out = []
    for k in rows:
        j = int(np.argmax(~np.isfinite(outputs[k])))
        out.append((int(batch_steps[k]), f"the FMU returned fmi2OK with a non-finite output "
                                          f"{rec.OUTPUT_NAMES[j]} = {outputs[k, j]}; step counted as discarded"))
    return out


@dataclass(frozen=True)
class RunPlan:
    """What a run will do, resolved and checked from its :class:`RunConfig` before anything is
    opened: the platform, the trajectory, the step grid, the batch size, the constant external
    wrench, the start time and the output directory.  Building it has no side effects."""

    cfg: RunConfig
    params: sc.PlatformParams
    traj: Trajectory
    step_size_s: float
    duration_s: float
    n_steps: int
    batch_steps: int              # steps per batch (at most one second of sim time, MAX_BATCH_STEPS)
    wrench: np.ndarray            # (6,) f_ext [N] then m_ext [N m], platform frame, every step
    start: datetime               # the run's one start time (summary, MCAP and rrd)
    out_dir: Path                 # where the run's files end up
    policy: int = DEFAULT_POLICY   # infeasible_pose_policy at the start (code)
    schedule: Schedule = Schedule()          # the parameter changes, checked (tuning.plan_changes)

    def inputs_at(self, steps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sim times t_k = k h [s] and FMU input rows (INPUT_NAMES order) of step indices ``steps``;
        raises :class:`TrajectoryError` naming a non-finite sample."""
        t = steps * self.step_size_s
        with np.errstate(all="ignore"):           # an overflow is caught just below, with its time and input
            pose, pose_dot, pose_ddot = self.traj.sample(t)
        # each input group of the interface table from its source (a new input needs a source here)
        source = {"pose": pose, "pose_dot": pose_dot, "pose_ddot": pose_ddot,
                  "f_ext": self.wrench[:3], "m_ext": self.wrench[3:]}
        inputs = np.empty((len(t), len(rec.INPUT_NAMES)))
        for group, cols in rec.INPUT_COLUMNS.items():
            inputs[:, cols] = source[group]
        _check_inputs(t, inputs)
        return t, inputs


@dataclass
class LoopOutcome:
    """How the step loop ended: steps stepped and logged, the failure that stopped it (None if it
    ran to the end or was interrupted) and its wall-clock time [s]."""

    steps_done: int
    failure: BaseException | None
    wall_s: float


def resolve_policy(name: str | None) -> int:
    """The infeasible_pose_policy code of ``--policy NAME``.  None: the FMU's default (the start
    value of the interface table, hold), which the runner still sets explicitly, so that the logs
    name the policy that ran whatever FMU file it is."""
    return DEFAULT_POLICY if name is None else policy_code(name, "--policy")


def plan_run(cfg: RunConfig) -> RunPlan:
    """Planning: resolve and check every option (platform, trajectory, step grid, sinks, external
    wrench, output directory).  Raises :class:`UserError` naming the bad value; opens nothing."""
    params = load_platform(cfg.platform)
    traj = make_trajectory(cfg.trajectory, params.home_pose, cfg.traj_options)
    h = float(cfg.step_size)
    duration = traj.duration_s if cfg.duration is None else float(cfg.duration)
    n_steps = plan_steps(h, duration)
    unknown = [s for s in cfg.sinks if s not in SINKS]
    if unknown:
        raise UserError(f"unknown sink {unknown[0]!r}: choose from {', '.join(SINKS)}")
    if cfg.mcap_compression not in MCAP_COMPRESSIONS:
        raise UserError(f"unknown MCAP compression {cfg.mcap_compression!r}: choose from "
                        f"{', '.join(MCAP_COMPRESSIONS)}")
    batch_steps = int(max(1, min(MAX_BATCH_STEPS, np.floor(min(cfg.batch_seconds, MAX_BATCH_SECONDS) / h + 1e-9))))
    wrench = np.array([*cfg.f_ext, *cfg.m_ext], dtype=float)
    if wrench.shape != (6,) or not np.all(np.isfinite(wrench)):
        raise UserError("--f-ext and --m-ext need 3 finite numbers each")
    if cfg.variant not in VARIANT_NAMES:
        raise UserError(f"unknown variant {cfg.variant!r}: choose from {', '.join(VARIANT_NAMES)}")
    policy = resolve_policy(cfg.policy)
    requests = [*traj.set_requests, *(parse_set_option(text) for text in cfg.changes)]
    schedule = plan_changes(requests, params, cfg.variant, policy, h, n_steps)
    now = datetime.now(UTC)
    out_dir = Path(cfg.out_dir) if cfg.out_dir is not None else default_out_dir(traj, now)
    return RunPlan(cfg, params, traj, h, duration, n_steps, batch_steps, wrench, now, out_dir, policy, schedule)


def run(cfg: RunConfig, log: Callable[[str], None] | None = None) -> RunResult:
    """Run one simulation (see the module docstring): :func:`plan_run`, then claim the output
    directory, open the FMU and the sinks, :func:`_step_loop`, :func:`_finalise`.  Raises
    :class:`UserError` for bad options or files (before any stepping) and :class:`FmuError` if the
    FMU fails; in both cases every file already opened is finalised first."""
    if log is None:
        def log(msg: str) -> None:
            if not cfg.quiet:
                print(msg, file=sys.stderr)
    stop_if_asked()                   # a Ctrl-C while the process started: nothing made yet
    if uses_process(cfg.sinks, cfg.sink_process):
        prestart_writers(cfg.sinks)   # their imports overlap with the planning and the FMU check below
    plan = plan_run(cfg)
    stop_if_asked()
    claim = OutputDir(plan.out_dir, cfg.replace)
    try:
        return _open_and_run(plan, claim, log)
    finally:
        claim.release()


def _open_and_run(plan: RunPlan, claim: OutputDir, log: Callable[[str], None]) -> RunResult:
    """Resolve (build) the FMU, compute the colour scale, start the sinks and the FMU session, then
    step and finalise.  Whatever fails after a file is opened closes it first."""
    cfg = plan.cfg
    try:
        fmu_file = ensure_fmu(cfg.fmu_path, log)
    except FmuError:
        stop_if_asked()               # a Ctrl-C reaches the compilers too: their failure is not the news
        raise
    stop_if_asked()
    remove_stale_extractions()        # of runs that were killed or crashed (they cannot clean up)
    _, first = plan.inputs_at(np.arange(1))
    drawing = PlatformDrawing.of(plan.params)
    # colour scale from the run itself: inverse dynamics at steps spread over the whole run (a
    # trajectory that overflows somewhere fails at that step later, with its own message)
    scale_steps = np.unique(np.linspace(0, plan.n_steps - 1, min(plan.n_steps, SCALE_SAMPLES)).astype(np.int64))
    try:
        _, scale_inputs = plan.inputs_at(scale_steps)
    except TrajectoryError:
        scale_steps, scale_inputs = np.zeros(1, dtype=np.int64), first
    scale = _scales(plan, scale_steps, scale_inputs)
    names = {kind: f"run.{kind}" for kind in SINKS if kind in cfg.sinks}
    names["summary"] = "summary.json"
    written = {k: claim.write_dir / v for k, v in names.items()}    # where the files are written now
    files = {k: claim.final / v for k, v in names.items()}          # where they are once the run is over
    flag = StopFlag()
    with handling(flag):
        # the log writers start first (they were forked before the FMU's library is loaded) and
        # prepare their files while the FMU loads
        run_id = str(uuid.uuid4())
        sinks = make_host([(k, p) for k, p in written.items() if k != "summary"], drawing, scale,
                          SinkSetup(run_id, cfg.mcap_compression), cfg.sink_process)
        try:
            session = FmuSession(fmu_file, plan.params, plan.step_size_s, variant=cfg.variant,
                                 estimate_derivatives=cfg.estimate_derivatives,
                                 stop_time=plan.n_steps * plan.step_size_s, first_inputs=first[0],
                                 policy=plan.policy)
        except BaseException:
            sinks.close(None)
            claim.abandon()
            raise
        try:
            _check_tunable(session, plan.schedule)
            info = _run_info(plan, session, scale.force_N, run_id)
        except BaseException:
            session.close()
            sinks.close(None)
            claim.abandon()
            raise
        summary = Summary((plan.params.stroke_min_m, plan.params.stroke_max_m))
        outcome = _step_loop(plan, info, session, sinks, drawing, summary, claim.write_dir, flag)
        interrupted = flag() and outcome.steps_done < plan.n_steps
        return _finalise(plan, claim, info, sinks, summary, outcome, interrupted, files, written)


def _check_tunable(session: FmuSession, schedule: Schedule) -> None:
    """Every parameter the run changes is tunable in *this* FMU's modelDescription (a ``--fmu`` of
    an older build may have them fixed): a UserError naming the first one, before any step."""
    variables = {v.name: v for v in session.model_description.modelVariables}
    for change in schedule.changes:
        if variables[change.name].variability != "tunable":
            raise UserError(f"{change.source}: the FMU {session.fmu_path} does not let {change.name} change during a "
                            f"run (variability \"{variables[change.name].variability}\" in its modelDescription; an "
                            "older build? rebuild it with `stewart build-fmu`)")


def _scales(plan: RunPlan, steps: np.ndarray, inputs: np.ndarray) -> RunScales:
    """The drawing's scales (:func:`~pipelines.scene.run_scales`) over the run's sample ``steps``
    and their ``inputs``, each span between parameter changes with the parameters and variant in
    effect there (a heavier payload after a change needs its forces on the scale too)."""
    parts = []
    for a, b, point in plan.schedule.spans(plan.n_steps):
        sel = (steps >= a) & (steps < b)
        if sel.any():
            params = plan.params if point is None else point.params      # validated once, by plan_changes
            parts.append(run_scales(params, inputs[sel], plan.cfg.variant if point is None else point.variant))
    if len(parts) == 1:
        return parts[0]
    ranges: dict[str, tuple[float, float]] = {}
    for part in parts:
        for key, (lo, hi) in part.plot_ranges.items():
            old = ranges.get(key, (lo, hi))
            ranges[key] = (min(old[0], lo), max(old[1], hi))
    return RunScales(max(p.force_N for p in parts), ranges)


def _machine_free_paths(described: dict[str, Any]) -> dict[str, Any]:
    """A trajectory's description with its file path (a CSV trajectory's) as the file's name."""
    return {k: machine_free(v) if k == "path" and isinstance(v, str) else v for k, v in described.items()}


def _run_info(plan: RunPlan, session: FmuSession, force_scale_N: float, run_id: str) -> RunInfo:
    """What the sinks record about the run before its first step."""
    from .urdf import ROBOT_DESCRIPTION_ATTACHMENT, urdf  # here: xml.sax imports urllib and ssl (15 ms a study)

    cfg = plan.cfg
    attached = _attachments(cfg, plan.traj, session.fmu_path)
    robot = urdf(plan.params)
    digests = {k: _sha256(Path(p)) for k, p in attached.items()}
    digests[ROBOT_DESCRIPTION_ATTACHMENT] = hashlib.sha256(robot.encode()).hexdigest()
    return RunInfo(
        run_id=run_id, start_ns=_epoch_ns(plan.start), step_size=plan.step_size_s,
        n_steps=plan.n_steps, platform=plan.params.name, params=sc.flatten_params(plan.params),
        trajectory=_machine_free_paths(plan.traj.describe()), fmu=_fmu_info(session), variant=cfg.variant,
        estimate_derivatives=cfg.estimate_derivatives, versions=package_versions(),
        command=machine_free(cfg.command or shlex.join(sys.argv)), start_utc=plan.start.isoformat(),
        project=project_revision(),
        attachments=attached, attachment_sha256=digests, robot_description=robot,
        force_scale_N=force_scale_N, policy=POLICY_NAMES[session.policy], changes=plan.schedule.as_list())


def _step_loop(plan: RunPlan, info: RunInfo, session: FmuSession, sinks, drawing: PlatformDrawing,
               summary: Summary, write_dir: Path, flag: StopFlag) -> LoopOutcome:
    """The step loop: open the sinks, then batch by batch sample the inputs, step the FMU, and hand
    the batch (with its scene, status events and parameter changes) to the sinks and the summary,
    until the last step, a stop signal or a failure.  A batch never spans a parameter change: the
    change point's changes are set just before the batch that starts there.  Never raises: the
    failure is returned; the FMU session is closed on the way out."""
    n_steps, batch_steps = plan.n_steps, plan.batch_steps
    detector = EventDetector()
    leg_detector = LegStrokeDetector()
    # per-batch buffers, reused: the step loop writes into them in place
    outputs = np.zeros((batch_steps, len(rec.OUTPUT_NAMES)))
    status = np.zeros(batch_steps, dtype=np.int32)
    fmi_status = np.zeros(batch_steps, dtype=np.int8)
    done = 0
    failure: BaseException | None = None
    pbar = None
    wall0 = time.perf_counter()
    dir_id = _dir_identity(write_dir)
    try:
        sinks.open(info)
        pbar = _progress(plan.cfg, n_steps)
        tail_steps = -(-batch_steps // TAIL_SPLIT)
        while done < n_steps and not flag():
            left = n_steps - done
            size = min(left, tail_steps) if left <= batch_steps else batch_steps
            following = plan.schedule.next_step(done)
            if following is not None:
                size = min(size, following - done)
            steps = np.arange(done, done + size, dtype=np.int64)
            t, inputs = plan.inputs_at(steps)
            n = len(steps)
            point = plan.schedule.at(done)
            changes: list = []
            try:
                if point is not None:
                    session.set_parameters(point.changes)   # checked by plan_changes: the FMU accepts them
                    changes = list(point.changes)
                    summary.stroke = (point.params.stroke_min_m, point.params.stroke_max_m)
                k = session.step_batch(done, t, inputs, outputs[:n], status[:n], fmi_status[:n], stop=flag)
            except FmuError as exc:
                failure = exc
                # the rows before the failing step (none if the FMU refused the changes: the
                # buffer holds no fmi2Error then)
                k = int(np.argmax(fmi_status[:n] >= rec.FMI_ERROR)) if n else 0
            messages = session.take_messages()
            batch = StepBatch(steps[:k], t[:k], inputs[:k], outputs[:k].copy(), status[:k].copy(),
                              fmi_status[:k].copy(), messages)
            bad = batch.nonfinite_ok_steps()
            if bad.size:
                messages.extend(_nonfinite_messages(batch.step, batch.outputs, bad))
            scene = scene_batch(drawing, batch.inputs[:, rec.POSE])
            events = [*changes, *detector.detect(batch), *leg_detector.detect(batch, scene, summary.stroke)]
            _check_dir(write_dir, dir_id)
            sinks.write(batch, scene, events)
            summary.update(batch, scene, events)
            done += k
            if pbar is not None:
                pbar.update(k)
            if failure is not None:
                break
    except BaseException as exc:
        failure = failure or exc
    finally:
        if pbar is not None:
            pbar.close()
        wall = time.perf_counter() - wall0
        session.close()
    return LoopOutcome(done, failure, wall)


def _finalise(plan: RunPlan, claim: OutputDir, info: RunInfo, sinks, summary: Summary, outcome: LoopOutcome,
              interrupted: bool, files: dict[str, Path], written: dict[str, Path]) -> RunResult:
    """Finalising: close the sinks with the run's result, write summary.json, commit (or abandon)
    the output directory, then return the :class:`RunResult` or raise the run's failure (an
    output failure joined with the close errors it caused)."""
    cfg, h = plan.cfg, plan.step_size_s
    done, failure, wall = outcome.steps_done, outcome.failure, outcome.wall_s
    result = {"steps_done": done, "steps_planned": plan.n_steps, "interrupted": interrupted,
              "failed": first_line(failure) if failure is not None else "", "wall_s": round(wall, 3),
              "discarded_steps": summary.discarded_steps}
    close_errors = sinks.close(result)
    run_doc = {"run_id": info.run_id, "start_time_utc": info.start_utc, "start_time_ns": info.start_ns,
               "project": info.project, "platform": plan.params.name,
               "trajectory": info.trajectory, "step_size_s": h, "duration_s": plan.duration_s,
               "sim_time_done_s": done * h, "fmu": info.fmu, "variant": cfg.variant,
               "infeasible_pose_policy": info.policy,
               "parameter_changes": [c.as_dict() for c in summary.changes],
               # names in the run directory: no absolute path of this machine in the files
               "files": {k: Path(v).name for k, v in files.items()}, "versions": info.versions,
               "steps_per_s": round(done / wall, 1) if wall > 0 else None, **result,
               "steps_logged": dict(sinks.logged_steps)}
    doc = summary.as_dict(run_doc)
    try:
        write_json(doc, written["summary"])
    except OSError as exc:
        close_errors.append(f"writing {written['summary']} failed: {exc.strerror or exc}")
    success = failure is None and not close_errors and not interrupted
    note = claim.commit(success)
    if claim.write_dir != claim.final:       # a failed replacement: the files stay where they were written
        files = dict(written)
    if close_errors and (failure is None or isinstance(failure, OutputError)):
        failure = OutputError(_output_failure(failure, close_errors))
    if failure is not None:
        if note and isinstance(failure, UserError | FmuError):
            failure = type(failure)(f"{failure} ({note})")
        elif note:
            print(f"stewart: {note}", file=sys.stderr)
        raise failure
    return RunResult(doc, claim.write_dir, files, interrupted, done, wall, note)


def _epoch_ns(now: datetime) -> int:
    """``now`` [aware datetime] as integer ns since the Unix epoch (exact: microsecond arithmetic)."""
    return (now - datetime(1970, 1, 1, tzinfo=UTC)) // timedelta(microseconds=1) * 1000


def _attachments(cfg: RunConfig, traj: Trajectory, fmu_path: Path) -> dict[str, str]:
    """Files the MCAP keeps (name -> absolute path): the FMU, the platform file and the
    trajectory source when it is a file (a TOML trajectory and the CSV it names both)."""
    out = {"StewartPlatform.fmu": str(Path(fmu_path).resolve())}
    if cfg.platform in sc.BUILTIN_PLATFORMS:
        from importlib import resources

        out["platform.toml"] = str(resources.files("stewart_core").joinpath("platforms", f"{cfg.platform}.toml"))
    else:
        out["platform.toml"] = str(Path(cfg.platform).resolve())
    if cfg.trajectory.lower().endswith(".toml"):
        out["trajectory.toml"] = str(Path(cfg.trajectory).resolve())
    csv = traj.describe().get("path")
    if csv:
        out["trajectory.csv"] = str(Path(csv).resolve())
    return out


def _dir_identity(path: Path) -> tuple[int, int]:
    st = os.stat(path)
    return st.st_dev, st.st_ino


def _check_dir(path: Path, identity: tuple[int, int]) -> None:
    """Stop the run if its output directory was removed or replaced: the open files would still
    take the records (Linux keeps unlinked files alive) and all of it would be lost at the end."""
    try:
        same = _dir_identity(path) == identity
    except OSError:
        same = False
    if not same:
        raise OutputError(f"the output directory {path} vanished during the run (removed or replaced)")


def _output_failure(failure: BaseException | None, close_errors: list[str]) -> str:
    """One line for an output failure and the close errors it causes: the first cause first,
    then what could not be finalised because of it."""
    first = str(failure) if failure is not None else close_errors[0]
    rest = [e for e in close_errors if e != first]
    return first + (f"; also: {'; '.join(dict.fromkeys(rest))}" if rest else "")


def report(result: RunResult) -> str:
    """What ``stewart run`` prints at the end: the per-leg table, the files and how to open them."""
    doc = result.summary
    lines = [format_table(doc)]
    st = doc["status"]
    if st["discarded_steps"]:
        policy = doc["run"].get("infeasible_pose_policy") or "unknown"
        lines.append(f"note: the trajectory left the FMU's valid range: {st['discarded_steps']} steps without valid "
                     f"outputs, for which the FMU held its last valid ones (infeasible_pose_policy {policy}; a step it "
                     "discarded the runner repeated once, accepted held); they are logged as status events and left "
                     "out of the statistics; the run continued.")
    if result.interrupted:
        lines.append(f"interrupted after {result.steps} of {doc['run']['steps_planned']} steps "
                     f"(t = {result.steps * doc['run']['step_size_s']:.3f} s); the logs are complete up to there.")
    lines.append(f"{result.steps} steps in {result.wall_s:.2f} s ({result.steps / max(result.wall_s, 1e-9):,.0f} "
                 "steps/s)")
    for key, path in result.files.items():
        lines.append(f"  {key:<8} {path}")
    if "rrd" in result.files:
        lines.append(f"open: rerun {result.files['rrd']}   (or: stewart view {result.out_dir})")
    if "mcap" in result.files:
        lines.append(f"      Foxglove: open {result.files['mcap']} (3D panel: /scene + /tf; plots: /legs)")
    return "\n".join(lines)
