"""The closed loop's three FMUs (plant, controller, pose source; docs/plant.md) in the matrix: the
checkers the inverse FMU passes, run on each of them, FMI 2.0 and, where the host loads it, FMI 3.0.

Each model has one :class:`Case`: smooth inputs on a grid of communication points (none for the pose
source), the outputs recorded, and the reference its rows are compared with -- independent of every
host: the controller's PD law evaluated on the inputs the FMU saw (recorded by the host), the pose
source's trajectory from ``pipelines.trajectories`` at the host's time stamps, and for the plant (a
state integrated inside the FMU) fmpy's run of the same FMU with the same inputs, at equal time
stamps.  A host adapter runs a case with ``run_case(info, fmu, case, work)`` (the static checkers
with their ``run``); its table has the FMI 2.0 names (:func:`to_scalars` for an FMI 3.0 host).
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from compat.hosts.base import Outcome
from compat.toolchain import Cache, ToolUnavailable, progress

#: the hosts that run the models, in the report's order (compat/hosts modules' NAME); fmpy is the plant's baseline
HOSTS = ("fmusim", "fmuchecker", "vdmcheck2", "wine")
COLUMNS = ("model", "host", "version", "FMI", "OS/arch", "step", "result", "time reached (s)", "rows (expected)",
           "max abs diff vs reference", "message")


@dataclass(frozen=True)
class Case:
    model: str                                      #: fmu.models name
    stop_s: float
    step_s: float
    inputs: tuple[str, ...]                         #: Real inputs set at every point (FMI 2.0 names)
    signal: Callable[[np.ndarray], np.ndarray]      #: times (n,) -> input values (n, len(inputs))
    outputs: tuple[str, ...]                        #: Real outputs recorded and compared
    integers: tuple[str, ...]                       #: Integer outputs recorded (must stay 0)
    reference: str                                  #: what the rows are compared with (the report says it)

    def times(self) -> np.ndarray:
        return np.arange(round(self.stop_s / self.step_s) + 1) * self.step_s

    @property
    def reals(self) -> tuple[str, ...]:
        """Every Real recorded: the inputs the FMU saw, then its outputs."""
        return (*self.inputs, *self.outputs)


def _legs(name: str) -> tuple[str, ...]:
    return tuple(f"{name}[{i}]" for i in range(1, 7))


def _xyz(name: str) -> tuple[str, ...]:
    return tuple(f"{name}.{a}" for a in "xyz")


def _axes(name: str) -> tuple[str, ...]:
    from stewart_core.vocabulary import POSE_AXES
    return tuple(f"{name}.{a}" for a in POSE_AXES)


def _plant_forces(t: np.ndarray) -> np.ndarray:
    """The forces that hold the reference platform at home, plus a 2 % sine per leg (phases apart); no
    external wrench (set to 0, so that every input has a value)."""
    import stewart_core as sc

    p = sc.builtin_params("reference")
    hold = np.asarray(sc.inverse_dynamics(p, p.home_pose, np.zeros(6), np.zeros(6)).actuator_force_N)
    phase = np.arange(6) * np.pi / 3
    return np.hstack([hold * (1 + 0.02 * np.sin(2 * np.pi * 1.5 * t[:, None] + phase)), np.zeros((len(t), 6))])


def _controller_inputs(t: np.ndarray) -> np.ndarray:
    """feedforward [N], length refs [m], rate refs [m/s], lengths [m], rates [m/s]: sines around 0.9 m."""
    k = np.arange(6)
    w = 2 * np.pi * (1 + 0.1 * k)
    tt = t[:, None]
    return np.hstack([1000 + 200 * np.sin(w * tt), 0.9 + 0.01 * np.sin(w * tt), 0.01 * w * np.cos(w * tt),
                      0.9 + 0.01 * np.sin(w * tt + 0.1), 0.01 * w * np.cos(w * tt + 0.1)])


CASES: dict[str, Case] = {
    "plant": Case("plant", 1.0, 0.01, (*_legs("actuator_force"), *_xyz("f_ext"), *_xyz("m_ext")), _plant_forces,
                  (*_axes("pose"), *_axes("pose_dot"), *_legs("leg_length"), *_legs("leg_rate")), ("status",),
                  "fmpy's run of the same FMI 2.0 FMU, same inputs, equal time stamps"),
    "controller": Case("controller", 1.0, 0.01,
                       (*_legs("feedforward_force"), *_legs("leg_length_ref"), *_legs("leg_rate_ref"),
                        *_legs("leg_length"), *_legs("leg_rate")), _controller_inputs,
                       (*_legs("actuator_force"), *_legs("feedback_force")), ("status",),
                       "the PD law (default gains) on the inputs the FMU saw"),
    # 7 ms: no communication point on the default move's acceleration jumps (0.5, 1.5, 2 s)
    "pose_source": Case("pose_source", 2.52, 0.007, (), lambda t: np.zeros((len(t), 0)),
                        (*_axes("pose"), *_axes("pose_dot"), *_axes("pose_ddot")), (),
                        "pipelines.trajectories' default p2p move at the host's time stamps"),
}


# --- FMI 3.0: the same variables as arrays (fmu/fmi3 builds: one array per group of scalars) ---------------

def array_of(name: str) -> str:
    """``actuator_force[3]`` -> ``actuator_force``, ``pose.x`` -> ``pose``; a scalar is itself."""
    if name.endswith("]"):
        return name[:name.index("[")]
    return name.rsplit(".", 1)[0] if "." in name else name


def arrays(names: tuple[str, ...]) -> dict[str, list[str]]:
    """array -> its elements' FMI 2.0 names, in order."""
    out: dict[str, list[str]] = {}
    for n in names:
        out.setdefault(array_of(n), []).append(n)
    return out


def to_scalars(table: dict[str, np.ndarray], names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Array columns ((n, size) values) -> the columns of their elements under the FMI 2.0 names."""
    out = {"time": np.asarray(table["time"], float).reshape(-1)}
    for array, elements in arrays(names).items():
        values = np.asarray(table[array], float).reshape(len(out["time"]), -1)
        for k, element in enumerate(elements):
            out[element] = values[:, k]
    return out


# --- the references ------------------------------------------------------------------------------------------

def _controller_reference(table: dict[str, np.ndarray]) -> np.ndarray:
    from fmu.controller_interface import interface

    start = {v.name: v.start for v in interface().variables if v.name in ("kp", "kd", "feedforward_gain")}
    col = {n: np.column_stack([table[e] for e in _legs(n)]) for n in
           ("feedforward_force", "leg_length_ref", "leg_rate_ref", "leg_length", "leg_rate")}
    feedback = start["kp"] * (col["leg_length_ref"] - col["leg_length"]) + \
        start["kd"] * (col["leg_rate_ref"] - col["leg_rate"])
    return np.hstack([start["feedforward_gain"] * col["feedforward_force"] + feedback, feedback])


def _pose_source_reference(t: np.ndarray) -> np.ndarray:
    import stewart_core as sc
    from pipelines.trajectories import make_trajectory

    return np.hstack(make_trajectory("p2p", np.asarray(sc.builtin_params("reference").home_pose)).sample(t))


def _fmpy_table(fmu: Path, case: Case) -> dict[str, np.ndarray]:
    from fmpy import simulate_fmu

    t = case.times()
    signal = np.zeros(len(t), dtype=[("time", float)] + [(n, float) for n in case.inputs])
    signal["time"] = t
    for i, n in enumerate(case.inputs):
        signal[n] = case.signal(t)[:, i]
    result = simulate_fmu(str(fmu), stop_time=case.stop_s, step_size=case.step_s, output_interval=case.step_s,
                          input=signal, output=list(case.outputs))
    return {n: np.asarray(result[n], float) for n in ("time", *case.outputs)}


def max_diff(case: Case, table: dict[str, np.ndarray], baseline: dict[str, np.ndarray] | None) -> float | None:
    """The largest |host - reference| over the rows and recorded outputs (None: nothing to compare)."""
    t = np.asarray(table["time"], float)
    got = np.column_stack([table[n] for n in case.outputs])
    if case.model == "controller":
        want = _controller_reference(table)
    elif case.model == "pose_source":
        want = _pose_source_reference(t)
    else:
        if baseline is None:
            return None
        # equal time stamps (to a nanosecond: hosts count or add steps)
        index = {round(float(x) * 1e9): i for i, x in enumerate(baseline["time"])}
        rows = [(i, index[round(float(x) * 1e9)]) for i, x in enumerate(t) if round(float(x) * 1e9) in index]
        if not rows:
            return None
        mine, theirs = (np.array(r) for r in zip(*rows, strict=True))
        got = got[mine]
        want = np.column_stack([baseline[n] for n in case.outputs])[theirs]
    return float(np.max(np.abs(got - want))) if len(got) else None


# --- the rows ------------------------------------------------------------------------------------------------

@dataclass
class ModelRow:
    model: str
    host: str
    version: str
    fmi: str
    os_arch: str
    step_s: float | None
    result: str                     #: completed | stopped | failed | unavailable | passed (static)
    time_reached_s: float | None
    rows: int | None
    expected_rows: int | None
    max_diff: float | None
    message: str
    wall_s: float = 0.0


def model_fmus(cache: Cache, fmi3: bool) -> dict[str, Path]:
    """Every model's FMU built from the current sources into the cache (FMI 2.0: all platforms, for wine)."""
    from fmu import models

    out = cache.root / "fmu"
    if fmi3:
        return {m: models.build_model_fmu3(m, out_dir=out) for m in CASES}
    return {m: models.build_model_fmu(m, all_platforms=True, out_dir=out) for m in CASES}


def run_models(cache: Cache, adapters, fmus: dict[str, Path], fmus3: dict[str, Path] | None = None,
               work: Path | None = None) -> list[ModelRow]:
    """One row per model, host (of :data:`HOSTS` among ``adapters``) and FMI version; a host that cannot run
    a version, or cannot be had, is one row saying why.  The runs' files go to the cache's ``runs/``, or
    under ``work``."""
    from compat.matrix import os_arch, report_name

    chosen = [a for a in adapters if a.NAME in HOSTS]
    baselines = {m: _fmpy_table(fmu, CASES[m]) for m, fmu in fmus.items() if m == "plant"}
    rows: list[ModelRow] = []
    for adapter in chosen:
        for fmi3, files in ((False, fmus), (True, fmus3 or {})):
            if fmi3 and not files:
                continue
            name, fmi = report_name(adapter, fmi3), "3.0" if fmi3 else "2.0"
            if fmi3 and getattr(adapter, "FMI3", False) is not True:
                reason = f"no FMI 3.0: {getattr(adapter, 'FMI3', False) or 'does not load FMI 3.0'}"
                rows += [ModelRow(m, name, "–", fmi, "–", None, "unavailable", None, None, None, None, reason)
                         for m in files]
                continue
            try:
                info = adapter.prepare(cache)
            except ToolUnavailable as exc:
                rows += [ModelRow(m, name, "–", fmi, "–", None, "unavailable", None, None, None, None, str(exc))
                         for m in files]
                continue
            for model, fmu in files.items():
                case = CASES[model]
                slug = f"model-{model}-{name.replace(' (FMI 3.0)', '-fmi3')}"
                folder = cache.runs(slug) if work is None else work / slug
                folder.mkdir(parents=True, exist_ok=True)
                start = time.perf_counter()
                try:
                    outcome = (adapter.run(info, fmu, None, folder) if getattr(adapter, "STATIC", False)
                               else adapter.run_case(info, fmu, case, folder))
                except Exception as exc:        # an adapter bug is the row's message, the matrix goes on
                    outcome = Outcome.failed(f"{type(exc).__name__}: {exc}")
                    progress(traceback.format_exc())
                wall = time.perf_counter() - start
                rows.append(_row(case, name, info.version, fmi, os_arch(adapter.NAME), outcome,
                                 baselines.get(model), wall, getattr(adapter, "STATIC", False)))
                progress(f"{model} on {name}: {rows[-1].result} ({wall:.1f} s)")
    return rows


def _row(case: Case, host: str, version: str, fmi: str, os_arch: str, outcome: Outcome, baseline, wall: float,
         static: bool) -> ModelRow:
    if static:
        return ModelRow(case.model, host, version, fmi, os_arch, None, "passed" if outcome.host_ok else "failed",
                        None, None, None, None, outcome.message, wall)
    expected = len(case.times())
    if outcome.table is None:
        return ModelRow(case.model, host, version, fmi, os_arch, case.step_s, "failed", None, None, expected, None,
                        outcome.message, wall)
    table = outcome.table
    t = np.asarray(table["time"], float)
    reached = outcome.time_reached_s if outcome.time_reached_s is not None else (float(t[-1]) if len(t) else None)
    message = outcome.message
    bad = [n for n in case.integers if np.any(np.asarray(table[n]) != 0)]
    if bad:                         # the inputs are feasible: a status other than 0 is a finding
        message = "; ".join(filter(None, [message, f"{', '.join(bad)} not 0"]))
    done = outcome.host_ok and not bad and reached is not None and reached >= case.stop_s - case.step_s / 2
    return ModelRow(case.model, host, version, fmi, os_arch, case.step_s, "completed" if done else "stopped", reached,
                    len(t), expected, max_diff(case, table, baseline), message, wall)


def problems(rows: list[ModelRow], expected: dict) -> list[str]:
    """Every model row that differs from compat/expected.toml's [models], one sentence each."""
    want = expected.get("models", {})
    out = []
    for r in rows:
        where = f"{r.model} on {r.host}"
        expect = want.get("hosts", {}).get(r.host)
        if expect is None:
            out.append(f"{where}: no expectation in compat/expected.toml [models.hosts]")
            continue
        if r.result == "unavailable":
            if not expect.get("unavailable", False):
                out.append(f"{where}: unavailable: {r.message}")
            continue
        if r.step_s is None:                # a static check
            if r.result != "passed":
                out.append(f"{where}: {r.result} ({r.message})")
            continue
        if r.result != "completed" or r.rows != r.expected_rows:
            out.append(f"{where}: {r.result}, {r.rows} rows of {r.expected_rows} ({r.message})")
            continue
        tol = want.get("max_diff", {}).get(r.model)
        if r.max_diff is None or r.max_diff > tol:
            out.append(f"{where}: differs from its reference by {r.max_diff} (> {tol})")
    return out


def table(rows: list[ModelRow]) -> list[str]:
    """The report's table of the model rows (markdown lines)."""
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for r in rows:
        cells = [r.model, r.host, r.version, r.fmi, r.os_arch, "–" if r.step_s is None else f"{r.step_s * 1e3:g} ms",
                 r.result, "–" if r.time_reached_s is None else f"{r.time_reached_s:.6g}",
                 "–" if r.rows is None else f"{r.rows} ({r.expected_rows})",
                 "–" if r.max_diff is None else f"{r.max_diff:.2g}", r.message[:200]]
        lines.append("| " + " | ".join(str(c).replace("|", "\\|").replace("\n", " ") for c in cells) + " |")
    return lines
