"""``stewart replay RUN``: re-run a recorded run from its run.mcap alone and compare every output.

Everything comes out of the MCAP, so the replay works on any machine with this package (not the
same checkout): the FMU is the attached ``StewartPlatform.fmu`` (its SHA-256 checked against the
``attachments`` metadata), the platform parameters are the ``parameters`` metadata (the flat
names of stewart_core.flatten_params), step size, variant, ``estimate_derivatives``, the
``infeasible_pose_policy`` and the ``parameter_changes`` (each set again before its step, as the
runner did) come from ``stewart.run``, and the inputs of step k are the logged ``/inputs`` message
k (so the replay checks the FMU and its parameters, not the trajectory code).  A recording made
before runs named their policy replays with the attached FMU's own default.  Each step k is stepped at
t_k = k h exactly as the runner does; every output -- the 60 ``/legs`` values, ``/status``'s
flags, Jacobian condition, fmi2DoStep status and discarded flag -- must be bit-identical (NaN
equal to NaN).
"""

from __future__ import annotations

import hashlib
import json
import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import stewart_core as sc

from . import record as rec
from . import schemas
from .errors import FmuError, UserError, first_line
from .tuning import ParamChange, ParameterChangeError, policy_code

FMU_ATTACHMENT = "StewartPlatform.fmu"
#: Steps per FMU batch of the replay.
BATCH = 10_000


@dataclass
class Recorded:
    """What a run.mcap holds for a replay: metadata, attachments and per-step arrays (by step)."""

    run: dict[str, str]
    attachments: dict[str, bytes]
    step: np.ndarray          # (n,) step indices 0..n-1
    inputs: np.ndarray        # (n, 24) see record.INPUT_NAMES
    outputs: np.ndarray       # (n, 61) see record.OUTPUT_NAMES (the scalar outputs from /status)
    status: np.ndarray        # (n,) FMU status flags
    fmi_status: np.ndarray    # (n,) fmi2DoStep status
    discarded: np.ndarray     # (n,) bool


@dataclass
class ReplayResult:
    steps: int
    mismatches: list[str] = field(default_factory=list)   # one line per differing output (first step)

    @property
    def identical(self) -> bool:
        return not self.mismatches


def read_recorded(path: Path) -> Recorded:
    """Read ``path`` (a run.mcap) for a replay.  Raises :class:`UserError` naming what is missing."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    try:
        fh = open(path, "rb")  # noqa: SIM115 -- closed below
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror or exc})") from None
    by_topic: dict[str, dict[int, object]] = {"/inputs": {}, "/legs": {}, "/status": {}}
    with fh:
        try:
            reader = make_reader(fh, validate_crcs=True, decoder_factories=[DecoderFactory()])
            meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            attachments = {a.name: bytes(a.data) for a in reader.iter_attachments()}
            for _s, ch, m, msg in reader.iter_decoded_messages(topics=list(by_topic), log_time_order=False):
                by_topic[ch.topic][m.log_time] = msg      # the step is in the time: start + k h
        except Exception as exc:  # noqa: BLE001 -- a damaged file makes the mcap reader raise anything
            text = str(exc).strip().splitlines()
            raise UserError(f"{path}: not a readable, finalised MCAP ({type(exc).__name__}: "
                            f"{text[0] if text else ''}; `stewart check` says more)") from None
    if "stewart.system" in meta:
        raise UserError(f"{path}: a system run (closed loop, pipelines/system_log.py): stewart replay re-runs the "
                        "inverse FMU of a `stewart run`; run the system again with `stewart system run`")
    if "stewart.run" not in meta:
        raise UserError(f"{path}: no stewart.run metadata (not a run.mcap of `stewart run`?)")
    if FMU_ATTACHMENT not in attachments:
        raise UserError(f"{path}: has no {FMU_ATTACHMENT} attachment (recorded before runs kept their FMU?)")
    n = len(by_topic["/status"])
    run = meta["stewart.run"]
    try:
        h = float(run["step_size_s"])
        if not (math.isfinite(h) and h > 0):
            raise ValueError(f"step size {h} is not a positive number")
        times = int(run["start_time_ns"]) + rec.sim_ns(np.arange(n), h)
    except (KeyError, ValueError, OverflowError) as exc:
        raise UserError(f"{path}: stewart.run metadata lacks a valid start time or step size ({exc})") from None
    if not all(set(d) == set(times.tolist()) for d in by_topic.values()):
        raise UserError(f"{path}: /inputs, /legs and /status do not hold the same steps 0..{n - 1}")
    by_topic = {topic: {k: d[t] for k, t in enumerate(times.tolist())} for topic, d in by_topic.items()}
    inputs = np.empty((n, len(rec.INPUT_NAMES)))
    outputs = np.empty((n, len(rec.OUTPUT_NAMES)))
    status = np.empty(n, dtype=np.int64)
    fmi_status = np.empty(n, dtype=np.int64)
    discarded = np.empty(n, dtype=bool)
    for k in range(n):
        i, legs, st = by_topic["/inputs"][k], by_topic["/legs"][k], by_topic["/status"][k]
        for group, cols in rec.INPUT_COLUMNS.items():
            inputs[k, cols] = getattr(i, group)
        for name, cols in rec.LEG_COLUMNS:
            outputs[k, cols] = schemas.leg_values(legs, name)
        for name, col in rec.SCALAR_COLUMNS:
            outputs[k, col] = getattr(st, name)
        status[k], fmi_status[k], discarded[k] = st.status, st.fmi_status, st.discarded
    return Recorded(meta["stewart.run"], attachments, np.arange(n, dtype=np.int64), inputs, outputs, status,
                    fmi_status, discarded)


def compare(recorded: Recorded, outputs: np.ndarray, status: np.ndarray, fmi_status: np.ndarray) -> list[str]:
    """One line per quantity that is not bit-identical (NaN equals NaN), naming its first step."""
    lines = []
    same = (outputs.view(np.uint64) == recorded.outputs.view(np.uint64)) | (np.isnan(outputs)
                                                                            & np.isnan(recorded.outputs))
    for j in np.nonzero(~same.all(axis=0))[0]:
        k = int(np.argmax(~same[:, j]))
        lines.append(f"{rec.OUTPUT_NAMES[j]} differs at step {k}: recorded {recorded.outputs[k, j]!r}, "
                     f"replayed {outputs[k, j]!r} (in {int((~same[:, j]).sum())} steps)")
    discarded = ~rec.valid_steps(fmi_status, status, outputs)
    for name, got, want in (("status", status, recorded.status), ("fmi_status", fmi_status, recorded.fmi_status),
                            ("discarded", discarded, recorded.discarded)):
        bad = np.nonzero(np.asarray(got) != np.asarray(want))[0]
        if bad.size:
            k = int(bad[0])
            lines.append(f"{name} differs at step {k}: recorded {want[k]}, replayed {got[k]} (in {bad.size} steps)")
    return lines


@dataclass
class _Settings:
    """What the replay takes from ``stewart.run`` besides the per-step data."""

    params: sc.PlatformParams
    variant: str
    estimate_derivatives: bool
    planned_steps: int
    policy: int | None          # None: the recording predates it, the FMU's own default
    changes: list[ParamChange]


def _recorded_settings(path: Path, run: dict[str, str], steps: int) -> _Settings:
    """The FMU settings of the recorded run, each checked: a missing or malformed field raises
    :class:`UserError` naming it (the metadata of a damaged or hand-edited file is input)."""
    def field(key: str, parse, default: str | None = None):
        text = run.get(key, default)
        if text is None:
            raise UserError(f"{path}: stewart.run has no {key}")
        try:
            return parse(text)
        except (sc.ParameterError, ParameterChangeError, KeyError, TypeError, ValueError,
                RecursionError) as exc:
            raise UserError(f"{path}: stewart.run's {key} = {text[:60]!r} is unusable ({first_line(exc)})") from None

    def boolean(text: str) -> bool:
        value = json.loads(text)
        if not isinstance(value, bool):
            raise ValueError("not true or false")
        return value

    def count(text: str) -> int:
        value = int(text)
        if value < steps:
            raise ValueError(f"fewer than the {steps} steps recorded")
        return value

    def params(text: str) -> sc.PlatformParams:
        flat = json.loads(text)
        if not isinstance(flat, dict):
            raise ValueError("not a JSON object of flat parameters")
        return sc.unflatten_params(flat, name=run.get("platform", "recorded"))

    def variant(text: str) -> str:
        names = [v.name for v in sc.vocabulary.VARIANTS]
        if text not in names:
            raise ValueError(f"not one of {', '.join(names)}")
        return text

    return _Settings(
        params=field("parameters", params),
        variant=field("variant", variant, "full"),
        estimate_derivatives=field("estimate_derivatives", boolean, "false"),
        planned_steps=field("planned_steps", count, str(steps)),
        policy=field("infeasible_pose_policy", lambda t: policy_code(t, "infeasible_pose_policy") if t else None, ""),
        changes=field("parameter_changes", lambda t: [ParamChange.from_dict(d) for d in json.loads(t)], "[]"))


def replay(path: Path) -> ReplayResult:
    """Re-run the run recorded in ``path`` (run.mcap, or a run directory) with its own FMU,
    parameters and inputs, and compare every output (see the module docstring)."""
    from .fmu_session import FmuSession

    path = Path(path)
    if path.is_dir():
        path = path / "run.mcap"
    recorded = read_recorded(path)
    run = recorded.run
    fmu_bytes = recorded.attachments[FMU_ATTACHMENT]
    want = json.loads(run.get("attachments", "{}")).get(FMU_ATTACHMENT)
    if want and hashlib.sha256(fmu_bytes).hexdigest() != want:
        raise UserError(f"{path}: the attached FMU does not match its recorded SHA-256 {want}")
    h = float(run["step_size_s"])            # read_recorded checked it
    n = len(recorded.step)
    settings = _recorded_settings(path, run, n)
    changes = settings.changes
    if n == 0:
        return ReplayResult(0)
    outputs = np.zeros_like(recorded.outputs)
    status = np.zeros(n, dtype=np.int32)
    fmi_status = np.zeros(n, dtype=np.int8)
    with tempfile.TemporaryDirectory(prefix="stewart-replay-") as tmp:
        fmu_file = Path(tmp) / FMU_ATTACHMENT
        fmu_file.write_bytes(fmu_bytes)
        with FmuSession(fmu_file, settings.params, h, variant=settings.variant,
                        estimate_derivatives=settings.estimate_derivatives,
                        stop_time=settings.planned_steps * h, first_inputs=recorded.inputs[0],
                        policy=settings.policy) as session:
            a = 0
            while a < n:
                # a batch ends where the next parameter change is set, as in the runner
                b = min([n, a + BATCH, *(c.step for c in changes if c.step > a)])
                steps = recorded.step[a:b]
                try:
                    due = [c for c in changes if c.step == a]
                    if due:
                        session.set_parameters(due)
                    session.step_batch(a, steps * h, recorded.inputs[a:b], outputs[a:b], status[a:b],
                                       fmi_status[a:b])
                except FmuError as exc:
                    return ReplayResult(n, [f"the replay failed: {exc}"])
                a = b
    return ReplayResult(n, compare(recorded, outputs, status.astype(np.int64), fmi_status.astype(np.int64)))
