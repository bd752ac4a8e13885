"""The closed loop (issue 23) in the matrix: the SSP package of the four FMUs (systems.build.write_package
of the shipped loop, FMUs built from the current sources into the cache) run by every selected engine
that loads SSP -- libcosim and Ecos through systems.engines, OMSimulator (its cached build) through a
Lua script that imports the package -- on the point-to-point move and the 1 Hz six-axis sine.  A row
gives what the engine reached, the tracking errors, and the largest difference of the plant's pose
from libcosim's run at the same step.  compat/expected.toml's [closed_loop] holds the bounds."""

from __future__ import annotations

import csv
import math
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from compat.toolchain import Cache, ToolUnavailable, progress

#: the engines of the matrix that run the loop, in the report's order
ENGINES = ("libcosim", "ecos", "omsimulator")
#: case -> (trajectory spec, options, stop time [s])
CASES = {"p2p": ("p2p", {}, None), "sine 1 Hz": ("sine", {"frequency": "1,1,1,1,1,1"}, 2.0)}
COLUMNS = ("engine", "version", "case", "step", "result", "time reached (s)", "points (expected)",
           "max position error (mm)", "max angle error (deg)", "max pose diff vs libcosim (m, rad)", "message")


@dataclass
class LoopRow:
    engine: str
    version: str
    case: str
    step_s: float
    result: str                         #: completed | stopped | failed | unavailable
    time_reached_s: float | None
    points: int | None
    expected_points: int | None
    max_position_error_mm: float | None
    max_angle_error_deg: float | None
    max_diff_vs_libcosim: float | None
    message: str
    wall_s: float = 0.0


def _package(cache: Cache) -> Path:
    from systems.build import ensure_fmus, shipped_loop, write_package

    out = cache.root / "loop"
    fmus = ensure_fmus(log=progress, out_dir=out)           # rebuilt when the sources changed
    return write_package(shipped_loop(), fmus, out / "closed_loop.ssp")


def _changes(spec: str, options: dict):
    import stewart_core as sc
    from systems.loop import trajectory_overrides

    source, initial, duration = trajectory_overrides(sc.builtin_params("reference"), spec, options)
    return {"source": source, "plant": initial}, duration


def _omsimulator_run(exe: str, package: Path, changes: dict, step: float, stop: float, work: Path):
    """(time, pose_ref (n, 6), pose_plant (n, 6), ok, message) from OMSimulator's CSV result."""
    from stewart_core.vocabulary import POSE_AXES

    work.mkdir(parents=True, exist_ok=True)
    result = work / "result.csv"
    result.unlink(missing_ok=True)
    lines = ['oms_setCommandLineOption("--emitEvents=false")', 'oms_setTempDirectory("./tmp")',
             f'model = oms_importFile("{package}")', 'print("compat: model " .. model)']
    for instance, values in changes.items():
        for name, value in values.items():
            setter = "oms_setInteger" if isinstance(value, int) else "oms_setReal"
            lines.append(f'{setter}(model .. ".closed_loop.{instance}.{name}", {value!r})')
    lines += ['oms_setResultFile(model, "result.csv")', 'oms_addSignalsToResults(model, ".*")',
              f"oms_setStopTime(model, {stop!r})", f'oms_setFixedStepSize(model .. ".closed_loop", {step!r})',
              f"oms_setLoggingInterval(model, {step!r})", "oms_instantiate(model)",
              'status = oms_initialize(model)', 'print("compat: initialize status " .. status)',
              'status = oms_simulate(model)', 'print("compat: simulate status " .. status)',
              "oms_terminate(model)", "oms_delete(model)"]
    (work / "run.lua").write_text("\n".join(lines) + "\n")
    proc = subprocess.run([exe, "run.lua"], cwd=work, capture_output=True, text=True, timeout=900)
    out = proc.stdout + proc.stderr
    (work / "omsimulator.log").write_text(out)
    statuses = [ln for ln in out.splitlines() if ln.startswith("compat:") and "status" in ln]
    ok = proc.returncode == 0 and len(statuses) == 2 and all(ln.endswith(" 0") for ln in statuses)
    errors = sorted({ln.strip() for ln in out.splitlines() if ln.startswith("error:")})
    message = "; ".join(errors[:3]) or ("" if ok else (out.strip().splitlines() or ["no output"])[-1])
    if not result.exists() or result.stat().st_size == 0:
        return None, None, None, False, message or f"exit {proc.returncode}, no result file"
    with open(result, newline="") as f:
        rows = list(csv.reader(f))
    header = [h.strip().strip('"') for h in rows[0]]

    def col(suffix: str) -> int:
        hits = [i for i, h in enumerate(header) if h.endswith(suffix)]
        if not hits:
            raise KeyError(suffix)
        return hits[0]

    data = np.array([[float(x) for x in r] for r in rows[1:]], dtype=float)
    t = data[:, col("time")] if "time" in header else data[:, 0]
    # OMSimulator writes the stop time's row twice: a repeated time stamp keeps its last row
    keep = np.r_[np.diff(t) > 0, True]
    if not keep.all():
        message = "; ".join(filter(None, [message, f"{int((~keep).sum())} repeated time stamps dropped"]))
    data, t = data[keep], t[keep]
    ref = np.column_stack([data[:, col(f".source.pose.{k}")] for k in POSE_AXES])
    plant = np.column_stack([data[:, col(f".plant.pose.{k}")] for k in POSE_AXES])
    return t, ref, plant, ok, message


def _errors(ref: np.ndarray, plant: np.ndarray) -> tuple[float, float]:
    pos = float(np.max(np.linalg.norm(plant[:, :3] - ref[:, :3], axis=1))) * 1e3
    ang = math.degrees(float(np.max(np.abs(plant[:, 3:] - ref[:, 3:]))))
    return pos, ang


def run_loop(cache: Cache, engines: list[str]) -> list[LoopRow]:
    """One row per engine and case (an engine that cannot be had: one row saying why)."""
    from systems.engines import run_system
    from systems.loop import STEP_S

    engines = [e for e in ENGINES if e in engines]
    if not engines:
        return []
    progress("closed loop: building the four FMUs and the SSP package")
    try:
        package = _package(cache)
    except Exception as exc:            # a build failure is every loop row's reason, never a crash
        return [LoopRow(e, "–", "all", STEP_S, "failed", None, None, None, None, None, None,
                        f"building the package: {type(exc).__name__}: {exc}") for e in engines]
    rows: list[LoopRow] = []
    baseline: dict[str, np.ndarray] = {}
    versions = {}
    for engine in engines:
        try:
            versions[engine] = _version(engine, cache)
        except ToolUnavailable as exc:
            rows.append(LoopRow(engine, "–", "all", STEP_S, "unavailable", None, None, None, None, None, None,
                                str(exc)))
            continue
        for case, (spec, options, stop) in CASES.items():
            changes, duration = _changes(spec, options)
            stop = stop or duration
            expected = round(stop / STEP_S) + 1
            start = time.perf_counter()
            try:
                if engine == "omsimulator":
                    t, ref, plant, ok, message = _omsimulator_run(versions[engine][1], package, changes, STEP_S, stop,
                                                                  cache.runs(f"loop-omsimulator-{spec}"))
                    if t is None:
                        rows.append(LoopRow(engine, versions[engine][0], case, STEP_S, "failed", None, None, expected,
                                            None, None, None, message))
                        continue
                else:
                    r = run_system(package, engine, stop_s=stop, changes=changes)
                    t, ref, plant, ok, message = r.time_s, r.pose_ref, r.pose_plant, not r.message, r.message
            except Exception as exc:
                rows.append(LoopRow(engine, versions[engine][0], case, STEP_S, "failed", None, None, expected, None,
                                    None, None, f"{type(exc).__name__}: {exc}"))
                continue
            wall = time.perf_counter() - start
            pos, ang = _errors(ref, plant)
            if engine == "libcosim":
                baseline[case] = plant
            diff = None
            if case in baseline and baseline[case].shape == plant.shape:
                diff = float(np.max(np.abs(plant - baseline[case])))
            reached = float(t[-1]) if len(t) else None
            result = "completed" if ok and reached is not None and reached >= stop - STEP_S / 2 else "stopped"
            rows.append(LoopRow(engine, versions[engine][0], case, STEP_S, result, reached, len(t), expected, pos, ang,
                                diff, message, wall))
            progress(f"closed loop {engine} {case}: {result}, {pos:.3g} mm, {ang:.3g} deg ({wall:.1f} s)")
    return rows


def _version(engine: str, cache: Cache) -> tuple[str, str]:
    if engine == "libcosim":
        from compat.hosts import libcosim_host as h
    elif engine == "ecos":
        from compat.hosts import ecos_host as h
    else:
        from compat.hosts import omsimulator_host as h
    info = h.prepare(cache)
    return info.version, info.extra.get("exe", "")


def _num(x, fmt: str) -> str:
    return "–" if x is None else fmt.format(x)


def table(rows: list[LoopRow]) -> list[str]:
    """The report's table of the loop rows (markdown lines)."""
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for r in rows:
        cells = [r.engine, r.version, r.case, f"{r.step_s * 1e3:g} ms", r.result, _num(r.time_reached_s, "{:.6g}"),
                 "–" if r.points is None else f"{r.points} ({r.expected_points})",
                 _num(r.max_position_error_mm, "{:.4f}"), _num(r.max_angle_error_deg, "{:.5f}"),
                 _num(r.max_diff_vs_libcosim, "{:.2g}"), r.message[:160]]
        lines.append("| " + " | ".join(str(c).replace("|", "\\|").replace("\n", " ") for c in cells) + " |")
    return lines


def problems(rows: list[LoopRow], expected: dict) -> list[str]:
    """Every loop row that differs from compat/expected.toml's [closed_loop], one sentence each."""
    want = expected.get("closed_loop", {})
    out = []
    for r in rows:
        where = f"closed loop {r.engine} {r.case}"
        engine = want.get("engines", {}).get(r.engine)
        if engine is None:
            out.append(f"{where}: no expectation in compat/expected.toml [closed_loop.engines]")
            continue
        if r.result == "unavailable":
            if not engine.get("unavailable", False):
                out.append(f"{where}: unavailable: {r.message}")
            continue
        if r.result != "completed" or r.points != r.expected_points:
            if engine.get("completes", True):
                out.append(f"{where}: {r.result}, {r.points} points of {r.expected_points} ({r.message})")
            continue
        pos_bound, ang_bound = want["max_position_error_mm"], want["max_angle_error_deg"]
        if r.max_position_error_mm > pos_bound or r.max_angle_error_deg > ang_bound:
            out.append(f"{where}: tracks to {r.max_position_error_mm:.4f} mm, {r.max_angle_error_deg:.5f} deg "
                       f"(bounds {pos_bound} mm, {ang_bound} deg)")
        tol = engine.get("max_diff_vs_libcosim")
        if isinstance(tol, dict):
            tol = tol.get(r.case)
        if tol is not None and (r.max_diff_vs_libcosim is None or r.max_diff_vs_libcosim > tol):
            out.append(f"{where}: differs from libcosim by {r.max_diff_vs_libcosim} (> {tol})")
    return out
