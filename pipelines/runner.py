"""The main job: step the StewartPlatform FMU along a trajectory and log every step.

:func:`run` builds the FMU if it is missing or stale, instantiates it through fmpy, and steps it at
t_k = k h for k = 0 .. N-1 (exact multiples of h, no accumulated rounding), in batches of at most
one second of sim time: the batch's inputs come from one vectorised trajectory call, the FMU is
stepped row by row (:class:`~pipelines.fmu_session.FmuSession`), and the batch -- numpy arrays --
goes to the sinks (MCAP, rrd), which encode and flush it as a whole, and to the summary.

Ctrl-C (SIGINT) and SIGTERM only set a flag that the step loop polls, so the FMU is never
interrupted inside a call; the run stops at the next step, and the sinks are finalised in a
``finally`` either way.
"""

from __future__ import annotations

import hashlib
import shlex
import signal
import sys
import threading
import time
import uuid
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

import stewart_core as sc

from . import record as rec
from .errors import FmuError, OutputError, UserError
from .fmu_session import FmuSession
from .record import EventDetector, RunInfo, StepBatch
from .scene import PlatformDrawing, force_scale, scene_batch
from .sink_host import make_host
from .summary import Summary, format_table, write_json
from .trajectories import DEFAULT_TRAJECTORY, Trajectory, make_trajectory

SINKS = ("mcap", "rrd")
#: Longest batch [s of sim time]: the sinks flush once per batch, so this bounds what a crash loses.
MAX_BATCH_SECONDS = 1.0
#: Most steps per batch (bounds memory when the step is tiny).
MAX_BATCH_STEPS = 20_000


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
    quiet: bool = False
    progress: bool | None = None         # None: when stderr is a terminal and not quiet
    fmu_path: Path | None = None         # None: fmu/build/StewartPlatform.fmu, built when missing or stale
    variant: str = "full"
    estimate_derivatives: bool = False
    f_ext: tuple[float, float, float] = (0.0, 0.0, 0.0)   # [N], platform frame
    m_ext: tuple[float, float, float] = (0.0, 0.0, 0.0)   # [N m], platform frame
    batch_seconds: float = MAX_BATCH_SECONDS
    sink_process: bool | None = None     # sinks in a child process; None: where fork exists
    command: str = ""


@dataclass
class RunResult:
    """Outcome of :func:`run`: the summary document, files written, and how the run ended."""

    summary: dict[str, Any]
    out_dir: Path
    files: dict[str, Path]
    interrupted: bool
    steps: int
    wall_s: float


def load_platform(spec: str) -> sc.PlatformParams:
    """A built-in platform name (``reference``, ``irregular``) or a TOML file path."""
    if spec in sc.BUILTIN_PLATFORMS:
        return sc.builtin_params(spec)
    if spec.endswith(".toml") or Path(spec).exists():
        return sc.load_params(spec)
    raise UserError(f"unknown platform {spec!r}: use one of {', '.join(sc.BUILTIN_PLATFORMS)} or a .toml file")


def default_fmu_path() -> Path:
    from fmu.build import fmu_path

    return fmu_path()


def ensure_fmu(path: Path | None, log: Callable[[str], None], force: bool = False) -> Path:
    """The FMU to run.  The default one is (re)built when missing or stale (sources changed since
    its build, per ``fmu.build.is_stale``); a user-given path is used as it is."""
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise UserError(f"no FMU at {path}")
        return path
    from fmu import build

    target = build.fmu_path()
    if force or build.is_stale(target):
        why = "forced" if force else ("missing" if not target.exists() else "stale: sources changed")
        log(f"building the FMU ({why}) -> {target} ...")
        t0 = time.perf_counter()
        try:
            target = build.build_fmu()
        except Exception as exc:  # the build shells out to pythonfmu and compilers; report, don't trace
            raise FmuError(f"building the FMU failed: {exc}") from exc
        log(f"built {target} in {time.perf_counter() - t0:.1f} s")
    return target


def package_versions() -> dict[str, str]:
    out = {"python": sys.version.split()[0]}
    for name in ("stewart-fmu", "fmpy", "numpy", "scipy", "mcap", "mcap-protobuf-support",
                 "foxglove-schemas-protobuf", "protobuf", "rerun-sdk", "pythonfmu"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _fmu_info(session: FmuSession) -> dict[str, Any]:
    md = session.model_description
    digest = hashlib.sha256(session.fmu_path.read_bytes()).hexdigest()
    return {"path": str(session.fmu_path), "sha256": digest, "guid": md.guid, "fmi_version": md.fmiVersion,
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


def _make_out_dir(path: Path) -> Path:
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the output directory {path}: {exc.strerror or exc}") from None
    probe = path / ".write-test"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise OutputError(f"the output directory {path} is not writable: {exc.strerror or exc}") from None
    return path


class StopFlag:
    """Set by SIGINT/SIGTERM; polled by the step loop.  A second Ctrl-C raises KeyboardInterrupt."""

    def __init__(self) -> None:
        self.signal: int | None = None

    def __call__(self) -> bool:
        return self.signal is not None

    def _handle(self, signum, _frame) -> None:
        if self.signal is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.signal = signum


@contextmanager
def _signals(flag: StopFlag):
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = {s: signal.signal(s, flag._handle) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in saved.items():
            signal.signal(s, h)


def _progress(cfg: RunConfig, total: int):
    enabled = cfg.progress if cfg.progress is not None else (not cfg.quiet and sys.stderr.isatty())
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="step", unit_scale=True, file=sys.stderr, mininterval=0.5, dynamic_ncols=True,
                desc="stepping FMU")


def run(cfg: RunConfig, log: Callable[[str], None] | None = None) -> RunResult:
    """Run one simulation (see the module docstring).  Raises :class:`UserError` for bad options
    or files (before any stepping) and :class:`FmuError` if the FMU fails; in both cases every file
    already opened is finalised first."""
    if log is None:
        def log(msg: str) -> None:
            if not cfg.quiet:
                print(msg, file=sys.stderr)
    params = load_platform(cfg.platform)
    traj = make_trajectory(cfg.trajectory, params.home_pose, cfg.traj_options)
    h = float(cfg.step_size)
    if not (h > 0.0 and np.isfinite(h)):
        raise UserError(f"--step must be a positive number of seconds, got {cfg.step_size}")
    duration = traj.duration_s if cfg.duration is None else float(cfg.duration)
    if not (duration > 0.0 and np.isfinite(duration)):
        raise UserError(f"--duration must be a positive number of seconds, got {duration}")
    n_steps = int(round(duration / h))
    if n_steps < 1:
        raise UserError(f"--duration {duration} s is shorter than one step of {h} s")
    unknown = [s for s in cfg.sinks if s not in SINKS]
    if unknown:
        raise UserError(f"unknown sink {unknown[0]!r}: choose from {', '.join(SINKS)}")
    batch_steps = int(max(1, min(MAX_BATCH_STEPS, np.floor(min(cfg.batch_seconds, MAX_BATCH_SECONDS) / h + 1e-9))))
    extra = np.array([*cfg.f_ext, *cfg.m_ext], dtype=float)
    if extra.shape != (6,) or not np.all(np.isfinite(extra)):
        raise UserError("--f-ext and --m-ext need 3 finite numbers each")

    now = datetime.now(UTC)
    out_dir = _make_out_dir(Path(cfg.out_dir) if cfg.out_dir is not None else default_out_dir(traj, now))
    fmu_file = ensure_fmu(cfg.fmu_path, log)

    def inputs_at(steps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = steps * h
        pose, pose_dot, pose_ddot = traj.sample(t)
        return t, np.hstack([pose, pose_dot, pose_ddot, np.broadcast_to(extra, (len(t), 6))])

    _, first = inputs_at(np.arange(1))
    drawing = PlatformDrawing.of(params)
    scale = force_scale(params)
    files = {kind: out_dir / f"run.{kind}" for kind in SINKS if kind in cfg.sinks}
    # the log writer starts first: it is forked before the FMU's library is loaded
    sinks = make_host(list(files.items()), drawing, scale, cfg.sink_process)
    files["summary"] = out_dir / "summary.json"
    try:
        session = FmuSession(fmu_file, params, h, variant=cfg.variant,
                             estimate_derivatives=cfg.estimate_derivatives, stop_time=n_steps * h,
                             first_inputs=first[0])
    except BaseException:
        sinks.close(None)
        for path in files.values():
            path.unlink(missing_ok=True)
        raise

    summary = Summary((params.stroke_min_m, params.stroke_max_m))
    detector = EventDetector()
    flag = StopFlag()
    info = RunInfo(
        run_id=str(uuid.uuid4()), start_ns=time.time_ns(), step_size=h, n_steps=n_steps, platform=params.name,
        params=sc.flatten_params(params), trajectory=traj.describe(), fmu=_fmu_info(session),
        variant=cfg.variant, estimate_derivatives=cfg.estimate_derivatives, versions=package_versions(),
        command=cfg.command or shlex.join(sys.argv))
    # per-batch buffers, reused: the step loop writes into them in place
    outputs = np.zeros((batch_steps, len(rec.OUTPUT_NAMES)))
    status = np.zeros(batch_steps, dtype=np.int32)
    fmi_status = np.zeros(batch_steps, dtype=np.int8)
    done = 0
    failure: BaseException | None = None
    pbar = None
    wall0 = time.perf_counter()
    try:
        sinks.open(info)
        pbar = _progress(cfg, n_steps)
        with _signals(flag):
            while done < n_steps and not flag():
                steps = np.arange(done, min(done + batch_steps, n_steps), dtype=np.int64)
                t, inputs = inputs_at(steps)
                n = len(steps)
                try:
                    k = session.step_batch(done, t, inputs, outputs[:n], status[:n], fmi_status[:n], stop=flag)
                except FmuError as exc:
                    failure = exc
                    k = int(np.argmax(fmi_status[:n] >= rec.FMI_ERROR)) if n else 0
                batch = StepBatch(steps[:k], t[:k], inputs[:k], outputs[:k].copy(), status[:k].copy(),
                                  fmi_status[:k].copy(), session.take_messages())
                scene = scene_batch(drawing, batch.inputs[:, rec.POSE])
                events = detector.detect(batch)
                sinks.write(batch, scene, events)
                summary.update(batch, scene, events)
                done += k
                if pbar is not None:
                    pbar.update(k)
                if failure is not None:
                    break
    except BaseException as exc:
        failure = failure or exc
        raise
    finally:
        if pbar is not None:
            pbar.close()
        wall = time.perf_counter() - wall0
        session.close()
        interrupted = flag() and done < n_steps
        result = {"steps_done": done, "steps_planned": n_steps, "interrupted": interrupted,
                  "failed": str(failure) if failure is not None else "", "wall_s": round(wall, 3),
                  "discarded_steps": summary.discarded_steps}
        close_errors = sinks.close(result)
        run_doc = {"run_id": info.run_id, "start_time_utc": now.isoformat(), "platform": params.name,
                   "trajectory": info.trajectory, "step_size_s": h, "duration_s": duration,
                   "sim_time_done_s": done * h, "fmu": info.fmu, "variant": cfg.variant,
                   "files": {k: str(v) for k, v in files.items()}, "versions": info.versions,
                   "steps_per_s": round(done / wall, 1) if wall > 0 else None, **result}
        doc = summary.as_dict(run_doc)
        try:
            write_json(doc, files["summary"])
        except OSError as exc:
            close_errors.append(f"{files['summary']}: {exc}")
    if close_errors:
        raise OutputError("finalising the logs failed: " + "; ".join(close_errors))
    if failure is not None:
        raise failure
    return RunResult(doc, out_dir, files, interrupted, done, wall)


def report(result: RunResult) -> str:
    """What ``stewart run`` prints at the end: the per-leg table, the files and how to open them."""
    doc = result.summary
    lines = [format_table(doc)]
    st = doc["status"]
    if st["discarded_steps"]:
        lines.append(f"note: the trajectory left the FMU's valid range: {st['discarded_steps']} steps were "
                     "discarded by the FMU (logged as status events); the run continued.")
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
