"""End-of-run summary: per-leg statistics accumulated batch by batch, printed and saved as JSON.

Per leg: peak |actuator force| [N] with its sign and time [s], RMS actuator force [N], min/max leg
length [m] -- over the steps whose outputs are valid (record.valid_steps; a discarded or held step
keeps the previous outputs, which would count twice) -- and the leg's status events: how many times
the *commanded* pose took that leg out of its stroke (the stroke in effect at that step: a stroke
change mid-run moves the limits) or to its U-joint singularity (|n x u| < 0.02), with the number
of steps it stayed there.  The run-level part lists every status change of the FMU; the parameter
changes applied are collected in :attr:`Summary.changes` (the runner writes them into ``run``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from stewart_core import vocabulary

from . import record as rec
from .errors import UserError
from .leg_events import LegStrokeEvent
from .record import StatusEvent, StepBatch
from .scene import N_LEGS, SceneBatch

#: |n_i x u_i| below which a leg counts as at its U-joint singularity (the kernel's NEAR_SINGULAR threshold).
UJOINT_MIN_SIN = vocabulary.UJOINT_MIN_SIN


class Summary:
    """Streaming statistics of a run (memory independent of its length)."""

    def __init__(self, stroke: tuple[float, float]):
        self.stroke = stroke
        self.steps = 0
        self.valid_steps = 0
        self.discarded_steps = 0
        self.peak_abs = np.full(N_LEGS, -1.0)
        self.peak_signed = np.full(N_LEGS, math.nan)
        self.peak_t = np.full(N_LEGS, math.nan)
        # RMS without overflow for any finite force: sum of (f / scale)^2 with scale = the largest
        # |f| so far (rescaled when it grows), RMS = scale * sqrt(sum / n)
        self.rms_scale = np.zeros(N_LEGS)
        self.sum_sq_scaled = np.zeros(N_LEGS)
        self.min_len = np.full(N_LEGS, math.inf)
        self.max_len = np.full(N_LEGS, -math.inf)
        self.leg_events = np.zeros(N_LEGS, dtype=np.int64)
        self.leg_event_steps = np.zeros(N_LEGS, dtype=np.int64)
        self._leg_out = np.zeros(N_LEGS, dtype=bool)
        self.status_steps: dict[str, int] = {}
        self.events: list[StatusEvent] = []
        #: the parameter changes applied (tuning.ParamChange), in step order
        self.changes: list[Any] = []
        self.t_end = 0.0

    def update(self, batch: StepBatch, scene: SceneBatch, events: list) -> None:
        """Add a batch; ``events``: its status events and parameter changes (tuning.ParamChange)."""
        self.changes.extend(e for e in events if not isinstance(e, (StatusEvent, LegStrokeEvent)))
        events = [e for e in events if isinstance(e, StatusEvent)]   # the legs' own: counted below
        if batch.n == 0:
            return
        self.steps += batch.n
        self.t_end = float(batch.t[-1])
        valid = batch.valid
        self.valid_steps += int(valid.sum())
        self.discarded_steps += int((~valid).sum())
        if valid.any():
            force = batch.outputs[valid, rec.FORCE]
            t = batch.t[valid]
            absf = np.abs(force)
            k = np.argmax(absf, axis=0)
            peak = absf[k, np.arange(N_LEGS)]
            better = peak > self.peak_abs
            self.peak_abs = np.where(better, peak, self.peak_abs)
            self.peak_signed = np.where(better, force[k, np.arange(N_LEGS)], self.peak_signed)
            self.peak_t = np.where(better, t[k], self.peak_t)
            scale = np.maximum(self.rms_scale, peak)
            safe = np.where(scale > 0.0, scale, 1.0)
            self.sum_sq_scaled = self.sum_sq_scaled * (self.rms_scale / safe) ** 2 \
                + np.sum((force / safe) ** 2, axis=0)
            self.rms_scale = scale
            length = batch.outputs[valid, rec.LENGTH]
            self.min_len = np.minimum(self.min_len, length.min(axis=0))
            self.max_len = np.maximum(self.max_len, length.max(axis=0))
        lo, hi = self.stroke
        out = (scene.leg_length < lo) | (scene.leg_length > hi) | (scene.ujoint_sin < UJOINT_MIN_SIN)
        prev = np.vstack([self._leg_out[None], out[:-1]])
        self.leg_events += np.sum(out & ~prev, axis=0)
        self.leg_event_steps += np.sum(out, axis=0)
        self._leg_out = out[-1]
        for value, count in zip(*np.unique(batch.status, return_counts=True), strict=True):
            if value:
                key = rec.status_text(int(value))
                self.status_steps[key] = self.status_steps.get(key, 0) + int(count)
        self.events.extend(events)

    def legs(self) -> list[dict[str, Any]]:
        rms = (self.rms_scale * np.sqrt(self.sum_sq_scaled / self.valid_steps) if self.valid_steps
               else np.full(N_LEGS, math.nan))
        out = []
        for i in range(N_LEGS):
            have = self.valid_steps > 0
            out.append({
                "leg": i + 1,
                "peak_force_N": float(self.peak_signed[i]) if have else None,
                "peak_abs_force_N": float(self.peak_abs[i]) if have else None,
                "t_peak_s": float(self.peak_t[i]) if have else None,
                "rms_force_N": float(rms[i]) if have else None,
                "min_length_m": float(self.min_len[i]) if have else None,
                "max_length_m": float(self.max_len[i]) if have else None,
                "status_events": int(self.leg_events[i]),
                "status_event_steps": int(self.leg_event_steps[i]),
            })
        return out

    def as_dict(self, run: dict[str, Any]) -> dict[str, Any]:
        """The summary.json document: ``run`` (caller's facts) + legs + status."""
        return {
            "run": run,
            "legs": self.legs(),
            "status": {
                "steps": self.steps,
                "valid_steps": self.valid_steps,
                "discarded_steps": self.discarded_steps,
                "steps_by_flags": self.status_steps,
                "events": [e.as_dict() for e in self.events[:1000]],
                "events_total": len(self.events),
            },
        }


def format_table(doc: dict[str, Any]) -> str:
    """The per-leg table and status lines of a summary document, for the terminal."""
    def num(x, fmt):
        return "-" if x is None else format(x, fmt)

    lines = [f"{'leg':>3} {'peak F [N]':>11} {'t peak [s]':>10} {'RMS F [N]':>10} {'min L [m]':>9} "
             f"{'max L [m]':>9} {'events':>6} {'steps':>6}"]
    for leg in doc["legs"]:
        lines.append(f"{leg['leg']:>3} {num(leg['peak_force_N'], '11.2f')} {num(leg['t_peak_s'], '10.4f')} "
                     f"{num(leg['rms_force_N'], '10.2f')} {num(leg['min_length_m'], '9.4f')} "
                     f"{num(leg['max_length_m'], '9.4f')} {leg['status_events']:>6} "
                     f"{leg['status_event_steps']:>6}")
    st = doc["status"]
    run = doc["run"]
    policy = f", policy {run['infeasible_pose_policy']}" if run.get("infeasible_pose_policy") else ""
    lines.append(f"steps: {st['steps']} ({st['valid_steps']} valid, {st['discarded_steps']} without valid outputs: "
                 f"discarded or held by the FMU{policy})")
    changes = run.get("parameter_changes") or []
    if changes:
        lines.append(f"parameter changes: {len(changes)}")
        for c in changes[:10]:
            unit = f" {c['unit']}" if c.get("unit") else ""
            lines.append(f"  t = {c['t_s']:.4f} s: {c['name']} {c['old']} -> {c['new']}{unit}")
        if len(changes) > 10:
            lines.append(f"  ... {len(changes) - 10} more in summary.json")
    short = {k: v for k, v in doc["run"].get("steps_logged", {}).items() if v != st["steps"]}
    if short:
        lines.append("logged: " + ", ".join(f"run.{k} holds only {v} of the {st['steps']} steps"
                                            for k, v in short.items()))
    if st["steps_by_flags"]:
        flags = ", ".join(f"{k}: {v} steps" for k, v in st["steps_by_flags"].items())
        lines.append(f"status flags: {flags}")
    for ev in st["events"][:10]:
        lines.append("  " + StatusEvent(ev["t_s"], ev["step"], ev["status"], ev["previous"], ev["discarded"],
                                        ev["message"]).text)
    if st["events_total"] > 10:
        lines.append(f"  ... {st['events_total'] - 10} more status events in summary.json / the logs")
    lines.append("events/steps: times a leg left its stroke or reached its U-joint singularity, and steps spent "
                 "there (commanded pose)")
    return "\n".join(lines)


def write_json(doc: dict[str, Any], path: Path) -> None:
    """Write ``doc`` to ``path`` atomically (a reader never sees half a file).  A non-finite
    number (which strict JSON cannot hold) is written as null."""
    tmp = path.with_suffix(".json.tmp")
    try:
        tmp.write_text(json.dumps(_finite(doc), indent=2, allow_nan=False, default=_jsonable) + "\n")
        tmp.replace(path)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise


def _finite(x: Any) -> Any:
    if isinstance(x, float | np.floating):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    return x


class SummaryError(UserError):
    """summary.json is missing, unreadable or not a summary document."""


#: Keys :func:`format_table` and ``stewart check`` read, with their types.
_RUN_KEYS = {"steps_done": int, "steps_planned": int, "step_size_s": (int, float)}
_STATUS_KEYS = {"steps": int, "valid_steps": int, "discarded_steps": int, "steps_by_flags": dict,
                "events": list, "events_total": int}
_LEG_KEYS = {"leg": int, "status_events": int, "status_event_steps": int}
_LEG_NUMBERS = ("peak_force_N", "t_peak_s", "rms_force_N", "min_length_m", "max_length_m")


def read_summary(path: Path) -> dict[str, Any]:
    """Load and check a summary.json; raises :class:`SummaryError` with a one-line reason."""
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SummaryError(f"{path}: no such file (the run did not finish?)") from None
    except IsADirectoryError:
        raise SummaryError(f"{path}: is a directory") from None
    except OSError as exc:
        raise SummaryError(f"cannot read {path}: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise SummaryError(f"{path}: not a valid JSON document ({exc})") from None

    def need(obj: Any, keys: dict[str, Any], where: str) -> None:
        if not isinstance(obj, dict):
            raise SummaryError(f"{path}: {where} is not an object")
        for key, typ in keys.items():
            value = obj.get(key)
            if not isinstance(value, typ) or (isinstance(value, bool) and typ is not bool):
                raise SummaryError(f"{path}: {where}.{key} is missing or not a {getattr(typ, '__name__', 'number')}")

    need(doc, {"run": dict, "legs": list, "status": dict}, "the document")
    need(doc["run"], _RUN_KEYS, "run")
    need(doc["status"], _STATUS_KEYS, "status")
    if len(doc["legs"]) != N_LEGS:
        raise SummaryError(f"{path}: legs has {len(doc['legs'])} entries, expected {N_LEGS}")
    for i, leg in enumerate(doc["legs"]):
        need(leg, _LEG_KEYS, f"legs[{i}]")
        for key in _LEG_NUMBERS:
            if leg.get(key) is not None and (not isinstance(leg.get(key), int | float) or isinstance(leg[key], bool)):
                raise SummaryError(f"{path}: legs[{i}].{key} is not a number")
    for k, ev in enumerate(doc["status"]["events"]):
        need(ev, {"t_s": (int, float), "step": int, "status": int, "previous": int, "discarded": bool,
                  "message": str}, f"status.events[{k}]")
    for k, c in enumerate(doc["run"].get("parameter_changes", [])):
        need(c, {"t_s": (int, float), "step": int, "name": str, "unit": str}, f"run.parameter_changes[{k}]")
    logged = doc["run"].get("steps_logged", {})
    if not isinstance(logged, dict) or not all(isinstance(v, int) for v in logged.values()):
        raise SummaryError(f"{path}: run.steps_logged is not an object of step counts")
    return doc


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)
