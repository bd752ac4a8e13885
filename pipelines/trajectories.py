"""Platform pose trajectories: pose, pose_dot and pose_ddot at any time, vectorised.

A pose is ``(x, y, z, roll, pitch, yaw)`` [m, m, m, rad, rad, rad] of the platform origin in the
world frame with R = Rz(yaw) Ry(pitch) Rx(roll) (the stewart_core convention); ``pose_dot`` and
``pose_ddot`` are the plain time derivatives of those six numbers [m/s, rad/s; m/s^2, rad/s^2].

Three kinds (``stewart trajectories`` lists them with their options):

* ``p2p``  -- straight-line move in pose space between two poses with a trapezoidal velocity
  profile (constant acceleration, cruise, constant deceleration), optional dwell before and after.
* ``sine`` -- independent sinusoids per axis around a centre pose (default: the home pose).
* ``csv``  -- samples from a CSV file, interpolated by a spline (see :class:`CsvTrajectory`).

A trajectory is chosen with a *spec* (:func:`make_trajectory`): ``p2p``, ``sine``, ``csv:PATH``,
``PATH.csv`` or ``PATH.toml`` (a TOML file with ``type = "p2p" | "sine" | "csv"`` and options), plus
``KEY=VALUE`` option overrides.  Pose-valued options take six comma-separated numbers (radians for
the angles, or a number with a ``deg`` suffix, e.g. ``0,0,0.8,2deg,0,10deg``).
"""

from __future__ import annotations

import csv
import io
import math
from abc import ABC, abstractmethod
from array import array
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stewart_core import vocabulary

from .errors import TrajectoryError
from .tomlfile import read_toml
from .tuning import set_requests_from_table

AXES = vocabulary.POSE_AXES

Samples = tuple[np.ndarray, np.ndarray, np.ndarray]


class Trajectory(ABC):
    """A pose trajectory.  Subclasses give pose, pose_dot, pose_ddot analytically."""

    kind: str = ""
    #: parameter changes during the run (tuning.SetRequest), from a TOML trajectory's [[set]] tables
    set_requests: tuple = ()

    @property
    @abstractmethod
    def duration_s(self) -> float:
        """Natural run length [s] (``stewart run`` uses it unless ``--duration`` is given)."""

    @abstractmethod
    def sample(self, t: np.ndarray) -> Samples:
        """Pose, pose_dot, pose_ddot at times ``t`` [s] (shape (N,)), each of shape (N, 6)."""

    @abstractmethod
    def describe(self) -> dict[str, Any]:
        """JSON-serialisable description (kind and every option) for logs and metadata."""


# --------------------------------------------------------------------------------------------
# option parsing shared by the CLI (strings) and TOML files (typed values)


@dataclass(frozen=True)
class Option:
    """One trajectory option: ``kind`` is ``float``, ``pose`` (6 numbers), ``str`` or ``path``."""

    name: str
    kind: str
    default: Any
    help: str


def _number(text: Any, where: str) -> float:
    """A float from a TOML number or a string; a ``deg`` suffix converts degrees to radians."""
    if isinstance(text, bool):
        raise TrajectoryError(f"{where}: expected a number, got {text!r}")
    if isinstance(text, int | float):
        value = float(text)
    else:
        s = str(text).strip()
        scale = 1.0
        if s.lower().endswith("deg"):
            s, scale = s[:-3].strip(), math.pi / 180.0
        try:
            value = float(s) * scale
        except ValueError:
            raise TrajectoryError(f"{where}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise TrajectoryError(f"{where}: {text!r} must be finite")
    return value


def _vector6(value: Any, where: str) -> np.ndarray:
    items = value.split(",") if isinstance(value, str) else value
    if not isinstance(items, list | tuple | np.ndarray) or len(items) != 6:
        raise TrajectoryError(f"{where}: expected 6 values ({', '.join(AXES)}), got {value!r}")
    return np.array([_number(x, f"{where} [{AXES[i]}]") for i, x in enumerate(items)])


def _parse_options(kind: str, specs: tuple[Option, ...], raw: dict[str, Any], where: str) -> dict[str, Any]:
    """Typed option values from ``raw`` (strings or TOML values), defaults filled in.

    Pose options also accept per-axis keys, e.g. ``amplitude.z=0.04``.
    """
    by_name = {o.name: o for o in specs}
    out: dict[str, Any] = {o.name: o.default for o in specs}
    per_axis: list[tuple[str, int, Any]] = []
    for key, value in raw.items():
        base, _, axis = key.partition(".")
        opt = by_name.get(base)
        if opt is None or (axis and (opt.kind != "pose" or axis not in AXES)):
            known = ", ".join(o.name for o in specs)
            raise TrajectoryError(f"{where}: unknown option {key!r} for trajectory {kind!r} (options: {known})")
        label = f"{where}: option {key}"
        if axis:
            per_axis.append((base, AXES.index(axis), _number(value, label)))
        elif opt.kind == "float":
            out[base] = _number(value, label)
        elif opt.kind == "pose":
            out[base] = _vector6(value, label)
        elif isinstance(value, str):
            out[base] = value
        else:                                # a TOML number, boolean, list or table
            raise TrajectoryError(f"{label}: expected a text (a TOML string), got {value!r}")
    for base, idx, value in per_axis:
        vec = np.array(out[base], dtype=float) if out[base] is not None else None
        if vec is None:
            raise TrajectoryError(f"{where}: option {base}.{AXES[idx]} needs {base} to have a default")
        vec[idx] = value
        out[base] = vec
    return out


# --------------------------------------------------------------------------------------------
# point-to-point move with a trapezoidal velocity profile


def trapezoid_profile(tau: np.ndarray, move_s: float, accel_fraction: float) -> Samples:
    """Normalised trapezoidal profile s(tau) from 0 to 1 over ``move_s`` seconds.

    The acceleration phase lasts ``accel_fraction * move_s`` (0 < accel_fraction <= 0.5; 0.5 is
    the triangular profile), then the velocity is constant, then symmetric deceleration.  Returns
    (s [1], ds/dt [1/s], d2s/dt2 [1/s^2]); before 0 s = 0 and after ``move_s`` s = 1, at rest.
    """
    ta = accel_fraction * move_s
    v_max = 1.0 / (move_s - ta)           # area under the trapezoid is 1
    acc = v_max / ta
    tau = np.clip(tau, 0.0, move_s)
    rem = move_s - tau
    s = np.where(tau < ta, 0.5 * acc * tau**2,
                 np.where(rem < ta, 1.0 - 0.5 * acc * rem**2, 0.5 * acc * ta**2 + v_max * (tau - ta)))
    sd = np.where(tau < ta, acc * tau, np.where(rem < ta, acc * rem, v_max))
    sdd = np.where(tau < ta, acc, np.where(rem < ta, -acc, 0.0))
    # exactly at rest outside the move (np.clip would otherwise keep the boundary accelerations)
    outside = (tau <= 0.0) | (tau >= move_s)
    sd = np.where(outside, 0.0, sd)
    sdd = np.where(outside, 0.0, sdd)
    return s, sd, sdd


#: Default end pose of ``p2p`` relative to the home pose: 5 cm forward, 3 cm sideways, 8 cm up,
#: 4 deg roll, -3 deg pitch, 10 deg yaw -- a typical motion-cue excursion that keeps every leg of
#: the reference platform inside its stroke (leg lengths 0.84 m at home, at most 0.95 m on the way).
DEFAULT_P2P_OFFSET = np.array([0.05, -0.03, 0.08, math.radians(4.0), math.radians(-3.0), math.radians(10.0)])


class PointToPoint(Trajectory):
    """Move from ``start`` to ``end`` along a straight line in pose space.

    All six components follow the same trapezoidal profile (:func:`trapezoid_profile`), so the
    motion is synchronised and starts and ends at rest.  The platform dwells ``hold`` seconds at
    the start and at the end (static load before and after the move).

    start, end: poses [m, rad]; move: duration of the move [s]; accel_fraction: share of the move
    spent accelerating (and as much decelerating), in (0, 0.5]; hold: dwell before and after [s].
    """

    kind = "p2p"
    OPTIONS = (
        Option("start", "pose", None, "start pose [m, rad] (default: the platform's home pose)"),
        Option("end", "pose", None, "end pose [m, rad] (default: home + (0.05, -0.03, 0.08 m, 4, -3, 10 deg))"),
        Option("move", "float", 2.0, "duration of the move [s]"),
        Option("accel_fraction", "float", 0.25, "share of the move spent accelerating, in (0, 0.5]"),
        Option("hold", "float", 0.5, "dwell at the start and at the end [s]"),
    )

    def __init__(self, start: np.ndarray, end: np.ndarray, move: float = 2.0, accel_fraction: float = 0.25,
                 hold: float = 0.5):
        if not move > 0.0:
            raise TrajectoryError(f"p2p: move must be > 0 s, got {move}")
        if not 0.0 < accel_fraction <= 0.5:
            raise TrajectoryError(f"p2p: accel_fraction must be in (0, 0.5], got {accel_fraction}")
        if hold < 0.0:
            raise TrajectoryError(f"p2p: hold must be >= 0 s, got {hold}")
        denom = accel_fraction * (1.0 - accel_fraction) * move * move
        peak_accel = 1.0 / denom if denom > 0.0 else math.inf          # of s(t) [1/s^2]
        if not math.isfinite(peak_accel * float(np.max(np.abs(
                np.asarray(end, dtype=float) - np.asarray(start, dtype=float)), initial=1.0))):
            raise TrajectoryError(f"p2p: move = {move} s is too short: the acceleration overflows")
        self.start = np.asarray(start, dtype=float)
        self.end = np.asarray(end, dtype=float)
        self.move = float(move)
        self.accel_fraction = float(accel_fraction)
        self.hold = float(hold)

    @property
    def duration_s(self) -> float:
        return 2.0 * self.hold + self.move

    def sample(self, t: np.ndarray) -> Samples:
        s, sd, sdd = trapezoid_profile(np.asarray(t, dtype=float) - self.hold, self.move, self.accel_fraction)
        delta = self.end - self.start
        return (self.start + s[:, None] * delta, sd[:, None] * delta, sdd[:, None] * delta)

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "start": self.start.tolist(), "end": self.end.tolist(), "move_s": self.move,
                "accel_fraction": self.accel_fraction, "hold_s": self.hold, "duration_s": self.duration_s}


# --------------------------------------------------------------------------------------------
# per-axis sinusoids


class Sine(Trajectory):
    """pose_j(t) = centre_j + amplitude_j sin(2 pi frequency_j t + phase_j) for each axis j.

    centre: pose [m, rad] (default home); amplitude [m, rad]; frequency [Hz]; phase [rad];
    duration [s].  The default is a gentle six-axis motion within the reference workspace.
    """

    kind = "sine"
    OPTIONS = (
        Option("center", "pose", None, "centre pose [m, rad] (default: the platform's home pose)"),
        Option("amplitude", "pose", np.array([0.03, 0.03, 0.04, math.radians(3.0), math.radians(3.0),
                                              math.radians(6.0)]), "amplitude per axis [m, rad]"),
        Option("frequency", "pose", np.array([0.25, 0.2, 0.5, 0.3, 0.4, 0.15]), "frequency per axis [Hz]"),
        Option("phase", "pose", np.array([0.0, math.pi / 2, 0.0, 0.0, math.pi / 2, 0.0]), "phase per axis [rad]"),
        Option("duration", "float", 10.0, "natural duration [s]"),
    )

    def __init__(self, center: np.ndarray, amplitude: np.ndarray, frequency: np.ndarray, phase: np.ndarray,
                 duration: float = 10.0):
        if not duration > 0.0:
            raise TrajectoryError(f"sine: duration must be > 0 s, got {duration}")
        if np.any(np.asarray(frequency) < 0.0):
            raise TrajectoryError(f"sine: frequencies must be >= 0 Hz, got {list(frequency)}")
        self.center = np.asarray(center, dtype=float)
        self.amplitude = np.asarray(amplitude, dtype=float)
        self.frequency = np.asarray(frequency, dtype=float)
        self.phase = np.asarray(phase, dtype=float)
        self.duration = float(duration)

    @property
    def duration_s(self) -> float:
        return self.duration

    def sample(self, t: np.ndarray) -> Samples:
        w = 2.0 * math.pi * self.frequency                     # [rad/s]
        arg = np.asarray(t, dtype=float)[:, None] * w + self.phase
        sin, cos = np.sin(arg), np.cos(arg)
        return (self.center + self.amplitude * sin, self.amplitude * w * cos, -self.amplitude * w * w * sin)

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "center": self.center.tolist(), "amplitude": self.amplitude.tolist(),
                "frequency_hz": self.frequency.tolist(), "phase_rad": self.phase.tolist(),
                "duration_s": self.duration}


# --------------------------------------------------------------------------------------------
# CSV samples

_DOT = tuple(f"{a}_dot" for a in AXES)
_DDOT = tuple(f"{a}_ddot" for a in AXES)
_SPLINES = ("not-a-knot", "natural", "clamped")


class CsvTrajectory(Trajectory):
    """Samples from a CSV file, interpolated in time.

    Format: a header row, then one row per sample; ``#`` starts a comment line.  Required columns
    ``t`` [s] (strictly increasing, >= 0) and ``x, y, z`` [m], ``roll, pitch, yaw`` [rad, or
    degrees with ``angles=deg``]; optional ``x_dot ... yaw_dot`` and ``x_ddot ... yaw_ddot``
    (all six of a group or none).  Column order is free.

    Interpolation (scipy.interpolate):

    * pose only: a cubic spline per axis (``spline=not-a-knot`` by default; ``natural`` sets
      pose_ddot = 0 at both ends; ``clamped`` sets pose_dot = 0 at both ends, for a file that
      starts and ends at rest).  pose_dot and pose_ddot are the spline's exact derivatives, so
      pose_ddot is continuous and piecewise linear;
    * with ``*_dot`` columns: a piecewise cubic Hermite polynomial matching pose and pose_dot at
      every sample; with ``*_dot`` and ``*_ddot``: a piecewise quintic matching all three
      (``BPoly.from_derivatives``), so the given derivatives are reproduced exactly at the samples.

    Before the first sample and after the last the pose is held with zero derivatives.
    """

    kind = "csv"
    OPTIONS = (
        Option("path", "path", None, "CSV file (see `stewart trajectories` for the format)"),
        Option("spline", "str", "not-a-knot", "cubic spline end condition: not-a-knot | natural | clamped"),
        Option("angles", "str", "rad", "unit of the angle columns: rad | deg"),
    )

    def __init__(self, path: str | Path, spline: str = "not-a-knot", angles: str = "rad"):
        self.path = Path(path)
        if spline not in _SPLINES:
            raise TrajectoryError(f"csv: spline must be one of {', '.join(_SPLINES)}, got {spline!r}")
        if angles not in ("rad", "deg"):
            raise TrajectoryError(f"csv: angles must be rad or deg, got {angles!r}")
        self.spline = spline
        self.angles = angles
        t, pose, dot, ddot = read_trajectory_csv(self.path)
        if angles == "deg":
            for arr in (pose, dot, ddot):
                if arr is not None:
                    arr[:, 3:] = np.radians(arr[:, 3:])
        self.t = t
        self._build(pose, dot, ddot)

    def _build(self, pose: np.ndarray, dot: np.ndarray | None, ddot: np.ndarray | None) -> None:
        with np.errstate(over="ignore", invalid="ignore"):
            try:
                self._interpolate(pose, dot, ddot)
            except ValueError as exc:    # scipy refuses the non-finite values an overflow made
                raise TrajectoryError(f"{self.path}: the samples are too large to interpolate ({exc})") from None

    def _interpolate(self, pose: np.ndarray, dot: np.ndarray | None, ddot: np.ndarray | None) -> None:
        from scipy.interpolate import BPoly, CubicSpline

        if dot is None:
            bc = {"not-a-knot": "not-a-knot", "natural": "natural", "clamped": "clamped"}[self.spline]
            if len(self.t) < 4 and bc == "not-a-knot":
                bc = "natural"   # scipy's not-a-knot needs 4 samples; fewer would be a straight line
            poly = CubicSpline(self.t, pose, axis=0, bc_type=bc)
        else:
            derivs = [dot] if ddot is None else [dot, ddot]
            ys = np.stack([pose, *derivs], axis=1)              # (N, n_derivs + 1, 6)
            poly = BPoly.from_derivatives(self.t, ys)
        self._p, self._pd, self._pdd = poly, poly.derivative(1), poly.derivative(2)
        if not all(np.isfinite(p.c).all() for p in (self._p, self._pd, self._pdd)):
            raise TrajectoryError(f"{self.path}: the samples are too large to interpolate (the spline or its "
                                  "derivatives overflow); use values of sensible size (metres, radians)")
        self._first, self._last = pose[0].copy(), pose[-1].copy()

    @property
    def duration_s(self) -> float:
        return float(self.t[-1])

    @property
    def pose_interpolant(self):
        """The pose interpolant :meth:`sample` evaluates on [t[0], t[-1]] (and differentiates for pose_dot
        and pose_ddot): a scipy piecewise polynomial of t [s] (a ``CubicSpline``, or a ``BPoly`` when the file
        gives derivatives) whose value is the row x, y, z [m], roll, pitch, yaw [rad] (radians also for a file
        in degrees).  Outside that interval sample() holds the end pose with zero derivatives instead."""
        return self._p

    def sample(self, t: np.ndarray) -> Samples:
        t = np.asarray(t, dtype=float)
        tc = np.clip(t, self.t[0], self.t[-1])
        pose, pd, pdd = self._p(tc), self._pd(tc), self._pdd(tc)
        outside = ((t < self.t[0]) | (t > self.t[-1]))[:, None]
        pd = np.where(outside, 0.0, pd)
        pdd = np.where(outside, 0.0, pdd)
        return pose, pd, pdd

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "path": str(self.path), "samples": int(len(self.t)), "spline": self.spline,
                "angles": self.angles, "duration_s": self.duration_s}


def read_trajectory_csv(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Read and check a trajectory CSV.  Returns t (N,), pose (N, 6), pose_dot and pose_ddot (N, 6)
    or None.  Every problem raises :class:`TrajectoryError` naming the file, line and column."""
    try:
        text = path.read_text(encoding="utf-8-sig")   # -sig: tolerate a BOM from spreadsheet exports
    except FileNotFoundError:
        raise TrajectoryError(f"{path}: no such trajectory file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise TrajectoryError(f"{path}: cannot read trajectory file ({exc})") from None
    try:
        return _parse_trajectory_csv(path, text)
    except MemoryError:
        raise TrajectoryError(f"{path}: too large to load into memory ({len(text) / 1e6:.0f} MB of text); use fewer "
                              "samples") from None


def _parse_trajectory_csv(path: Path, text: str) -> tuple[np.ndarray, np.ndarray, np.ndarray | None,
                                                          np.ndarray | None]:
    header: list[str] | None = None
    header_line = 0
    flat = array("d")            # the samples row by row: 8 bytes a value (a list of lists takes ~5x more)
    n_rows = 0
    prev_t = -math.inf
    for lineno, fields in _csv_lines(text):
        if header is None:
            header = [f.strip() for f in fields]
            header_line = lineno
            _check_header(path, lineno, header)
            continue
        if len(fields) != len(header):
            raise TrajectoryError(f"{path}, line {lineno}: expected {len(header)} fields "
                                  f"({', '.join(header)}), got {len(fields)}")
        row = []
        for col, (name, field) in enumerate(zip(header, fields, strict=True), start=1):
            try:
                value = float(field)
            except ValueError:
                raise TrajectoryError(f"{path}, line {lineno}, column {col} ({name}): "
                                      f"{field.strip()!r} is not a number") from None
            if not math.isfinite(value):
                raise TrajectoryError(f"{path}, line {lineno}, column {col} ({name}): "
                                      f"{field.strip()!r} is not a finite number")
            row.append(value)
        t_col = header.index("t")
        if n_rows and row[t_col] <= prev_t:
            raise TrajectoryError(f"{path}, line {lineno}, column {t_col + 1} (t): time "
                                  f"{row[t_col]} is not after the previous sample's "
                                  f"{prev_t} (times must strictly increase)")
        flat.extend(row)
        n_rows += 1
        prev_t = row[t_col]
    if header is None:
        raise TrajectoryError(f"{path}: empty trajectory file (expected a header row: t, {', '.join(AXES)})")
    if n_rows < 2:
        raise TrajectoryError(f"{path}, line {header_line}: need at least 2 samples after the header, "
                              f"got {n_rows}")
    data = np.frombuffer(flat, dtype=float).reshape(n_rows, len(header)).copy()
    col = {name: i for i, name in enumerate(header)}
    t = data[:, col["t"]]
    if t[0] < 0.0:
        raise TrajectoryError(f"{path}, line {header_line + 1}, column {col['t'] + 1} (t): times must be >= 0, "
                              f"got {t[0]}")
    pose = data[:, [col[a] for a in AXES]]
    dot = data[:, [col[a] for a in _DOT]] if _DOT[0] in col else None
    ddot = data[:, [col[a] for a in _DDOT]] if _DDOT[0] in col else None
    return t, pose, dot, ddot


def _csv_lines(text: str):
    """(line number, fields) of every non-blank, non-comment line."""
    for lineno, line in enumerate(io.StringIO(text), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        yield lineno, next(csv.reader([line]))


def _check_header(path: Path, lineno: int, header: list[str]) -> None:
    known = ("t", *AXES, *_DOT, *_DDOT)
    for col, name in enumerate(header, start=1):
        if name not in known:
            raise TrajectoryError(f"{path}, line {lineno}, column {col}: unknown column {name!r} "
                                  f"(expected t, {', '.join(AXES)}, optional *_dot and *_ddot)")
        if header.index(name) != col - 1:
            raise TrajectoryError(f"{path}, line {lineno}, column {col}: duplicate column {name!r}")
    for name in ("t", *AXES):
        if name not in header:
            raise TrajectoryError(f"{path}, line {lineno}: missing column {name!r} "
                                  f"(required: t, {', '.join(AXES)})")
    for group, label in ((_DOT, "*_dot"), (_DDOT, "*_ddot")):
        present = [n for n in group if n in header]
        if present and len(present) != 6:
            missing = [n for n in group if n not in header]
            raise TrajectoryError(f"{path}, line {lineno}: {label} columns must all be given or none; "
                                  f"missing {', '.join(missing)}")
    if _DDOT[0] in header and _DOT[0] not in header:
        raise TrajectoryError(f"{path}, line {lineno}: *_ddot columns need the *_dot columns too")


# --------------------------------------------------------------------------------------------
# registry and specs

KINDS: dict[str, type[Trajectory]] = {"p2p": PointToPoint, "sine": Sine, "csv": CsvTrajectory}

#: The trajectory ``stewart run`` uses without ``--trajectory``.
DEFAULT_TRAJECTORY = "p2p"


def make_trajectory(spec: str, home_pose: np.ndarray, overrides: dict[str, Any] | None = None) -> Trajectory:
    """Build a trajectory from a spec and ``KEY=VALUE`` overrides.

    spec: ``p2p`` | ``sine`` | ``csv:PATH`` | ``PATH.csv`` | ``PATH.toml``.  ``home_pose`` (6,)
    [m, rad] gives the defaults of pose options.  Raises :class:`TrajectoryError`.
    """
    overrides = dict(overrides or {})
    raw: dict[str, Any] = {}
    where = "--trajectory"
    base_dir = Path.cwd()
    requests: tuple = ()
    if spec in KINDS:
        kind = spec
    elif spec.startswith("csv:"):
        kind, raw["path"] = "csv", spec[4:]
    elif spec.lower().endswith(".csv"):
        kind, raw["path"] = "csv", spec
    elif spec.lower().endswith(".toml"):
        kind, raw, where, requests = _load_toml(Path(spec))
        base_dir = Path(spec).parent
    else:
        raise TrajectoryError(f"unknown trajectory {spec!r}: use one of {', '.join(KINDS)}, csv:PATH, "
                              "a .csv file or a .toml file")
    cls = KINDS[kind]
    # --traj-opt wins over the TOML file; per-axis keys apply after whole-pose keys
    opts = _parse_options(kind, cls.OPTIONS, {**raw, **overrides}, where if not overrides else
                          f"{where} / --traj-opt")
    if where != "--trajectory" and "path" in raw and "path" not in overrides:
        opts["path"] = str(base_dir / opts["path"])   # a path inside a TOML file is relative to that file
    traj = _build(cls, opts, np.asarray(home_pose, dtype=float), where)
    traj.set_requests = requests
    return traj


def _build(cls: type[Trajectory], opts: dict[str, Any], home: np.ndarray, where: str) -> Trajectory:
    if cls is PointToPoint:
        start = home if opts["start"] is None else opts["start"]
        end = home + DEFAULT_P2P_OFFSET if opts["end"] is None else opts["end"]
        return PointToPoint(start, end, opts["move"], opts["accel_fraction"], opts["hold"])
    if cls is Sine:
        center = home if opts["center"] is None else opts["center"]
        return Sine(center, opts["amplitude"], opts["frequency"], opts["phase"], opts["duration"])
    if opts["path"] is None:
        raise TrajectoryError(f"{where}: the csv trajectory needs a path (csv:PATH or path=...)")
    return CsvTrajectory(Path(opts["path"]), opts["spline"], opts["angles"])


def _load_toml(path: Path) -> tuple[str, dict[str, Any], str, tuple]:
    """(kind, flat options, where, parameter changes) of a TOML trajectory; its ``[[set]]`` tables
    are parameter changes during the run (``t`` [s], ``name``, ``value``: tuning.SetRequest)."""
    doc = read_toml(path, "trajectory", TrajectoryError)
    requests = tuple(set_requests_from_table(doc.pop("set"), str(path))) if "set" in doc else ()
    kind = doc.pop("type", None)
    if kind not in KINDS:
        raise TrajectoryError(f"{path}: key 'type' must be one of {', '.join(KINDS)}, got {kind!r}")
    flat: dict[str, Any] = {}
    for key, value in doc.items():
        if isinstance(value, dict):          # [amplitude] z = 0.04  ==  amplitude.z = 0.04
            for sub, v in value.items():
                flat[f"{key}.{sub}"] = v
        else:
            flat[key] = value
    return kind, flat, str(path), requests


def parse_overrides(items: list[str] | None) -> dict[str, str]:
    """``["key=value", ...]`` from ``--traj-opt`` into a dict; malformed items raise."""
    out: dict[str, str] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise TrajectoryError(f"--traj-opt {item!r}: expected KEY=VALUE")
        out[key.strip()] = value.strip()
    return out


def trajectory_help() -> str:
    """Human-readable list of the trajectory kinds and their options (``stewart trajectories``)."""
    lines = []
    for kind, cls in KINDS.items():
        doc = (cls.__doc__ or "").strip().splitlines()[0]
        default = "  (default)" if kind == DEFAULT_TRAJECTORY else ""
        lines.append(f"{kind}{default}: {doc}")
        for opt in cls.OPTIONS:
            if isinstance(opt.default, np.ndarray):
                dflt = ",".join(f"{x:.4g}" for x in opt.default)
            else:
                dflt = "-" if opt.default is None else str(opt.default)
            lines.append(f"    {opt.name:<15} {opt.help}  [default: {dflt}]")
        lines.append("")
    lines += [
        "Select with --trajectory p2p | sine | csv:PATH | PATH.csv | PATH.toml and override options with",
        "--traj-opt KEY=VALUE (repeatable).  Poses are 6 comma-separated values x,y,z [m],roll,pitch,yaw [rad];",
        "a 'deg' suffix gives degrees (e.g. end=0.05,0,0.83,0,0,10deg); per-axis keys work too (amplitude.z=0.04).",
        "A TOML file holds type = \"p2p\" | \"sine\" | \"csv\" and the same options (lists for poses), and may",
        "change tunable FMU parameters during the run: [[set]] tables with t = TIME [s], name = \"platform.mass\",",
        "value = 120 (as stewart run --set TIME:NAME=VALUE).",
        "CSV: header row with t,x,y,z,roll,pitch,yaw [s, m, rad] and optionally all six *_dot and *_ddot;",
        "without derivative columns a cubic spline gives pose_dot and pose_ddot.",
    ]
    return "\n".join(lines)
