"""The per-step record: which FMU variables the runner sets and reads, and a batch of steps.

The variable names and their columns are read from the one interface table,
:mod:`fmu.stewart_platform_interface` (an output added there appears here with no edit).

Every step k at communication point t_k = k * h [s] stores the inputs set before
``fmi2DoStep(t_k, h)`` and the outputs read right after it.  The FMU is algebraic (inverse
dynamics of the pose it is given), so those outputs are the actuator forces and joint loads *of
the pose at t_k*: the record is time-stamped t_k, not t_k + h.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from fmu import stewart_platform_interface as interface
from stewart_core import vocabulary

#: Compressions of run.mcap's chunks (``stewart run --mcap-compression``), the default first: lz4
#: costs the MCAP writer about a quarter less CPU than zstd level 1, for about a fifth more bytes
#: (docs/performance.md, docs/logs.md).
MCAP_COMPRESSIONS = ("lz4", "zstd")

N_LEGS = 6
AXES = vocabulary.POSE_AXES

_VARIABLES = interface.variables()

#: Real inputs in the order of a row of :attr:`StepBatch.inputs` (the interface's input variables,
#: in value-reference order).
INPUT_NAMES: tuple[str, ...] = tuple(v.name for v in _VARIABLES if v.causality == "input")

#: Real outputs in the order of a row of :attr:`StepBatch.outputs` (the interface's Real output
#: variables, in value-reference order: the groups of ``interface.OUTPUTS``).
OUTPUT_NAMES: tuple[str, ...] = tuple(v.name for v in _VARIABLES if v.causality == "output" and v.type == "Real")


def _group_columns(names: tuple[str, ...]) -> dict[str, slice]:
    """Group name (``pose_dot``, ``joint_force``) -> its columns in ``names`` (each group is contiguous)."""
    cols: dict[str, slice] = {}
    for j, name in enumerate(names):
        group = interface.input_group(name)
        start = cols[group].start if group in cols else j
        if group in cols and cols[group].stop != j:
            raise AssertionError(f"the variables of {group} are not contiguous in the interface table")
        cols[group] = slice(start, j + 1)
    return cols


#: Input group -> its columns of StepBatch.inputs.
INPUT_COLUMNS: dict[str, slice] = _group_columns(INPUT_NAMES)
#: Output name (``interface.OUTPUTS``) -> its columns of StepBatch.outputs: a slice for a per-leg
#: output (``leg``: leg 1..6; ``leg_xyz``: leg-major x, y, z of leg 1..6), an int for a scalar one.
OUTPUT_COLUMNS: dict[str, slice | int] = {
    name: (cols.start if o.shape == "scalar" else cols)
    for (name, cols), o in zip(_group_columns(OUTPUT_NAMES).items(), interface.OUTPUTS, strict=True)}


def _leg_columns() -> tuple[tuple[str, slice], ...]:
    out: list[tuple[str, slice]] = []
    for o in interface.OUTPUTS:
        cols = OUTPUT_COLUMNS[o.name]
        if o.shape == "leg":
            out.append((o.name, cols))
        elif o.shape == "leg_xyz":
            out += [(f"{o.name}_{ax}", slice(cols.start + j, cols.stop, 3)) for j, ax in enumerate(interface.XYZ)]
    return tuple(out)


#: Per-leg output fields, (field name, columns of StepBatch.outputs giving legs 1..6): ``name`` for a
#: ``leg`` output, ``name_x``/``_y``/``_z`` for a ``leg_xyz`` one, in interface order.  These are the
#: fields of the MCAP's stewart.LegStates message.
LEG_COLUMNS: tuple[tuple[str, slice], ...] = _leg_columns()

#: Scalar Real outputs, (name, column of StepBatch.outputs), in interface order: the fields of the
#: MCAP's stewart.PlatformStatus after ``status`` (schemas.STATUS_FIELDS).
SCALAR_COLUMNS: tuple[tuple[str, int], ...] = tuple(
    (o.name, OUTPUT_COLUMNS[o.name]) for o in interface.OUTPUTS if o.shape == "scalar")

# the columns the pipelines use by name
FORCE = OUTPUT_COLUMNS["actuator_force"]          # [N], positive extends the leg
LENGTH = OUTPUT_COLUMNS["leg_length"]             # [m]
RATE = OUTPUT_COLUMNS["leg_rate"]                 # [m/s]
ACCEL = OUTPUT_COLUMNS["leg_accel"]               # [m/s^2]
JOINT_FORCE = OUTPUT_COLUMNS["joint_force"]       # joint_force[i].x|y|z [N], world frame, leg-major
UJOINT_MOMENT = OUTPUT_COLUMNS["ujoint_moment"]   # ujoint_moment[i].x|y|z [N m], world frame, leg-major
COND = OUTPUT_COLUMNS["jacobian_cond"]            # jacobian_cond [1]

#: The per-leg outputs the viewers plot (run.rrd's blueprint and the Foxglove layout), top to bottom,
#: as (output name, plot title "<Name> [<unit>]" from the interface table).
PLOTS: tuple[tuple[str, str], ...] = tuple(
    (o.name, f"{o.name.replace('_', ' ').capitalize()} [{o.unit}]")
    for name in ("actuator_force", "leg_length", "leg_rate") for o in interface.OUTPUTS if o.name == name)

POSE = INPUT_COLUMNS["pose"]
POSE_DOT = INPUT_COLUMNS["pose_dot"]
POSE_DDOT = INPUT_COLUMNS["pose_ddot"]
F_EXT = INPUT_COLUMNS["f_ext"]
M_EXT = INPUT_COLUMNS["m_ext"]

#: fmi2Status values.
FMI_OK, FMI_WARNING, FMI_DISCARD, FMI_ERROR, FMI_FATAL = 0, 1, 2, 3, 4

def status_text(status: int) -> str:
    """Human-readable flags of the FMU's ``status`` output, e.g. ``"stroke limit + near singular"``; ``"ok"``
    for 0 (the labels of stewart_core's vocabulary, the one list of the flags)."""
    return vocabulary.status_labels(status)


@dataclass
class StepBatch:
    """``n`` consecutive steps, as numpy arrays (the unit the sinks and the summary consume).

    step: (n,) int64 step index k; t: (n,) sim time t_k [s]; inputs: (n, 24) see INPUT_NAMES;
    outputs: (n, 61) see OUTPUT_NAMES (both widths are the interface's); status: (n,) int32 FMU status
    flags; fmi_status: (n,) int8 return value of fmi2DoStep; messages: FMU log messages of the batch
    as (step index, text).
    """

    step: np.ndarray
    t: np.ndarray
    inputs: np.ndarray
    outputs: np.ndarray
    status: np.ndarray
    fmi_status: np.ndarray
    messages: list[tuple[int, str]]

    @property
    def n(self) -> int:
        return int(self.t.shape[0])

    @cached_property
    def valid(self) -> np.ndarray:
        """(n,) bool: the step's outputs belong to its pose (:func:`valid_steps`)."""
        return valid_steps(self.fmi_status, self.status, self.outputs)

    def nonfinite_ok_steps(self) -> np.ndarray:
        """Row indices of steps the FMU called fine (fmi2OK/Warning) whose outputs are not finite."""
        return np.nonzero((self.fmi_status <= FMI_WARNING) & ~np.isfinite(self.outputs).all(axis=1))[0]


def valid_steps(fmi_status: np.ndarray, status: np.ndarray, outputs: np.ndarray) -> np.ndarray:
    """(n,) bool: which steps have outputs of their own pose -- fmi2DoStep returned fmi2OK or
    fmi2Warning, the ``status`` output is 0 and every output is finite.  Otherwise the FMU kept its
    last valid outputs, whatever the infeasible-pose policy (``discard``: fmi2Discard; ``warning``:
    fmi2Warning; ``hold``: fmi2OK, only ``status`` tells).  A non-finite output is never a result,
    whatever status came with it.  Such a step counts as *discarded* everywhere (summary, status
    events, the logs' ``discarded`` flag, a study's metrics): its outputs are not this pose's."""
    return (fmi_status <= FMI_WARNING) & (status == 0) & np.isfinite(outputs).all(axis=1)


_LEADING_TIME = re.compile(r"^\s*t\s*=\s*[-+0-9.eE]+\s*s?\s*:\s*")


@dataclass(frozen=True)
class StatusEvent:
    """A change of the FMU's status between consecutive steps (including the first non-ok step).

    t: sim time [s] of the first step with the new state; step: its index; status: new flags;
    previous: flags before; discarded: whether the new state's steps are fmi2Discard; message: what
    the FMU logged for that step ('' if nothing).
    """

    t: float
    step: int
    status: int
    previous: int
    discarded: bool
    message: str

    #: the Log message's ``name`` in run.mcap's /events
    origin = "stewart.fmu"

    @property
    def level(self) -> str:
        """Log level of the event: INFO for a return to ok, WARN otherwise."""
        return "INFO" if self.status == 0 and not self.discarded else "WARN"

    @property
    def text(self) -> str:
        if self.status == 0 and not self.discarded:
            return f"t = {self.t:.4f} s: status back to ok (was {status_text(self.previous)})"
        what = "no valid outputs, the last valid ones held" if self.discarded else "outputs valid"
        # the FMU's message starts with its own "t = 1.264: "; the event names the time once
        message = _LEADING_TIME.sub("", self.message, count=1)
        detail = f": {message}" if message else ""
        return f"t = {self.t:.4f} s: {status_text(self.status)} ({what}){detail}"

    def as_dict(self) -> dict:
        return {"t_s": self.t, "step": self.step, "status": self.status, "flags": status_text(self.status),
                "previous": self.previous, "discarded": self.discarded, "message": self.message}


class EventDetector:
    """Turns per-step status into :class:`StatusEvent` s, carrying state across batches."""

    def __init__(self) -> None:
        self._state = (0, False)

    def detect(self, batch: StepBatch) -> list[StatusEvent]:
        state = np.stack([batch.status.astype(np.int64), (~batch.valid).astype(np.int64)], axis=1)
        prev = np.vstack([np.array(self._state, dtype=np.int64)[None], state[:-1]])
        changed = np.nonzero(np.any(state != prev, axis=1))[0]
        msgs: dict[int, str] = {}
        for step, text in batch.messages:
            msgs.setdefault(step, text)
        events = [StatusEvent(float(batch.t[k]), int(batch.step[k]), int(state[k, 0]), int(prev[k, 0]),
                              bool(state[k, 1]), msgs.get(int(batch.step[k]), "")) for k in changed]
        if batch.n:
            self._state = (int(state[-1, 0]), bool(state[-1, 1]))
        return events


@dataclass(frozen=True)
class RunInfo:
    """What a sink needs to know about the run before the first step."""

    run_id: str
    start_ns: int                 # run start, Unix epoch [ns]: log time of sim time 0
    step_size: float              # [s]
    n_steps: int                  # planned number of steps
    platform: str
    params: dict                  # flat parameters (stewart_core.flatten_params)
    trajectory: dict              # Trajectory.describe()
    fmu: dict                     # path, guid, version info
    variant: str
    estimate_derivatives: bool
    versions: dict                # package versions
    command: str                  # the command line
    start_utc: str = ""           # start_ns as ISO 8601 UTC (the same instant, for people)
    project: dict = field(default_factory=dict)       # revision (git commit) and dirty flag of stewart-fmu
    #: files kept in the MCAP as attachments, name -> path: the FMU, the platform file and the
    #: trajectory source (CSV/TOML) when it is a file
    attachments: dict = field(default_factory=dict)
    attachment_sha256: dict = field(default_factory=dict)   # name -> SHA-256 (hex) of each attachment
    force_scale_N: float = 0.0    # leg colour saturation force (scene.RunScales.force_N)
    policy: str = ""              # infeasible_pose_policy at the start, by name (tuning.POLICY_NAMES)
    #: the planned parameter changes (tuning.ParamChange.as_dict), in step order
    changes: list = field(default_factory=list)
    #: the platform's URDF (pipelines/urdf.py): the MCAP's platform.urdf and /robot_description
    robot_description: str = ""

    def sim_ns(self, step: np.ndarray) -> np.ndarray:
        """Sim time of steps ``step`` as integer nanoseconds, from the step index (the one rule
        both files use; never from float seconds, which truncate 1.025 s to 1024999999 ns)."""
        return sim_ns(step, self.step_size)

    def time_ns(self, step: np.ndarray) -> np.ndarray:
        """Log time [ns since the Unix epoch] of steps ``step``: ``start_ns`` + :meth:`sim_ns`."""
        return self.start_ns + self.sim_ns(step)


def sim_ns(step: np.ndarray, step_size: float) -> np.ndarray:
    """(n,) int64 sim time [ns] of step indices k at step size h [s]: k * round(h 1e9) when h is a
    whole number of nanoseconds (to 1e-9 relative: 1e-3 is 1000000 ns), else round(k h 1e9)."""
    k = np.asarray(step, dtype=np.int64)
    h_ns = step_size * 1e9
    whole = round(h_ns)
    if whole > 0 and abs(h_ns - whole) <= 1e-9 * whole:
        return k * np.int64(whole)
    return np.round(k.astype(np.float64) * h_ns).astype(np.int64)


#: An absolute path in a text: POSIX (``/a/b/c``, not preceded by a word character, so ``1/2`` is
#: no path) or Windows (``C:\\a\\b``); group 1 is its last component.
_ABSOLUTE_PATH = re.compile(r"(?:(?<![\w.~])/|\b[A-Za-z]:[\\/])(?:[^\s/\\'\"=,:]+[/\\])*([^\s/\\'\"=,:]*)")


def machine_free(text: str) -> str:
    """``text`` with every absolute path of the writing machine replaced by its last component
    (``/home/me/runs/x`` -> ``x``): the logs name files, never where they were on that machine
    (the files a run needs are attachments).  For the command line, the FMU and trajectory paths."""
    return _ABSOLUTE_PATH.sub(lambda m: m.group(1) or ".", text)


def run_metadata(info: RunInfo) -> dict[str, str]:
    """The run's description as name -> text (JSON for anything structured): the MCAP's
    ``stewart.run`` metadata record and the rrd's ``run`` properties carry exactly these fields."""
    return {
        "run_id": info.run_id,
        "start_time_ns": str(info.start_ns),
        "start_time_utc": info.start_utc,
        "command": info.command,
        "project_revision": str(info.project.get("revision", "unknown")),
        "project_dirty": json.dumps(info.project.get("dirty")),
        "fmu_guid": str(info.fmu.get("guid", "")),
        "fmu": json.dumps(info.fmu),
        "platform": info.platform,
        "parameters": json.dumps(info.params),
        "trajectory": json.dumps(info.trajectory),
        "step_size_s": repr(info.step_size),
        "planned_steps": str(info.n_steps),
        "variant": info.variant,
        "infeasible_pose_policy": info.policy,
        "parameter_changes": json.dumps(info.changes),
        "estimate_derivatives": json.dumps(info.estimate_derivatives),
        "versions": json.dumps(info.versions),
        "force_color_scale_N": repr(info.force_scale_N),
        "attachments": json.dumps(info.attachment_sha256),
    }


def result_metadata(result: dict) -> dict[str, str]:
    """How the run ended, as name -> JSON text (``failed`` is ``""`` when the run did not fail): the
    MCAP's ``stewart.result`` record and the rrd's ``result`` properties."""
    return {k: json.dumps(v) for k, v in result.items()}
