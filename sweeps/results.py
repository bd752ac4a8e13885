"""A study's results: one Parquet table, the PNG plots a designer looks at, and a Markdown report.

The table is written in row groups (:class:`TableWriter`: a study of any size in bounded memory),
the charts are drawn by :mod:`sweeps.raster` (Pillow).

* ``results.parquet``: a row per case (case order), the factors then the metrics as columns
  (:func:`sweeps.case.result_columns`; failed cases have ``ok = false``, ``error`` and null metrics);
* ``peak_force_vs_<factor>.png``: peak |actuator force| of each leg against each factor (every case
  a point; the line is the worst case over the other factors at each level);
* ``actuator_requirements.png``: what the actuators must deliver over the whole study, per leg:
  force (peak and RMS), peak power, and the stroke used against the available one;
* ``report.md``: the study, the worst cases, the failed cases, and links to the plots.
"""

from __future__ import annotations

import contextlib
import json
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import stewart_core as sc

from .case import N_LEGS, result_columns
from .design import Study

LEG_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b")
#: More distinct levels than this and a factor is plotted as a cloud, without the worst-case line.
MAX_LINE_LEVELS = 25
_UNITS = {s.name: s.unit for s in sc.PARAM_SPECS}


def factor_unit(name: str) -> str:
    """Unit of a factor for axis labels ('' when it has none or it is not known)."""
    if name.startswith("f_ext."):
        return "N"
    if name.startswith("m_ext."):
        return "N.m"
    return _UNITS.get(name.replace("leg[*].", "leg[1].", 1), "")


def _cell(value: Any) -> Any:
    """Table cell: scalars as they are, anything else (a pose given as a list) as text."""
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return str(value)


def table_columns(study: Study) -> list[str]:
    """Column order: case, case_id, the factors, the metrics (:func:`sweeps.case.result_columns`)."""
    rest = [c for c in result_columns() if c not in ("case", "case_id")]
    return ["case", "case_id", *(f.name for f in study.factors), *rest]


def table_rows(study: Study, rows: list[dict[str, Any]]) -> tuple[list[str], list[dict[str, Any]]]:
    """Column order and the rows with every column present (a pose-valued factor as text)."""
    columns = table_columns(study)
    kept = {c for c in columns if c.endswith(".force_speed")}    # a list of (speed, force) points stays one
    return columns, [{c: (r.get(c) if c in kept else _cell(r.get(c))) for c in columns} for r in rows]


#: Column kinds (:mod:`sweeps.arrow`) of the table's fixed columns; the other metrics are float64.
_KINDS = {**dict.fromkeys(("case", "status_flags", "steps", "valid_steps", "discarded_steps", "violating_steps"),
                          "int64"),
          **dict.fromkeys(("ok", "violation"), "bool"),
          **dict.fromkeys(("case_id", "error", "infeasible_pose_policy", "engine", "worker", "record_dir"), "string")}


def column_kinds(study: Study) -> dict[str, str]:
    """Each column's kind, fixed by the study (not by the rows: every row group of a table streamed in
    parts has the same schema).  A factor: int64 when every level is a whole number, float64 for
    numbers and distributions, else text."""
    factors = {f.name: f for f in study.factors}
    kinds = {}
    for c in table_columns(study):
        if c in factors:
            levels = factors[c].levels
            if not levels:
                kinds[c] = "float64"
            elif all(isinstance(v, int) and not isinstance(v, bool) for v in levels):
                kinds[c] = "int64"
            elif all(isinstance(v, int | float) and not isinstance(v, bool) for v in levels):
                kinds[c] = "float64"
            else:
                kinds[c] = "string"
        else:
            kinds[c] = "pairs" if c.endswith(".force_speed") else _KINDS.get(c, "float64")
    return kinds


#: Rows per Parquet row group when a table is streamed (bounded memory, whatever the number of cases).
ROW_GROUP = 2000


@dataclass(frozen=True)
class TableSpec:
    """What a study's table holds: each column's kind (:func:`column_kinds`), the factors' units and
    the provenance (JSON, :func:`sweeps.schema.provenance`).  Made from the study by
    :func:`table_spec`; small and picklable, so another process (the study's second one) can write
    the table from it without the study."""

    kinds: dict[str, str]
    units: dict[str, str]
    provenance: str


def table_spec(study: Study, fmu_sha256: str = "") -> TableSpec:
    from .schema import provenance

    spec, options = study.base["trajectory"]
    inputs = {"sweep_file": study.path, "platform_file": study.platform,
              "trajectory_file": spec if str(spec).lower().endswith((".toml", ".csv")) else None,
              "trajectory_csv": options.get("path") or (spec[4:] if str(spec).startswith("csv:") else None)}
    extra = {"study": study.name, "design": study.design, "seed": study.seed, "cases": len(study.cases),
             "factors": [f.name for f in study.factors], "digest": study.digest, "fmu_sha256": fmu_sha256,
             "infeasible_pose_policy": study.base["infeasible_pose_policy"]}
    return TableSpec(column_kinds(study), {f.name: factor_unit(f.name) for f in study.factors},
                     provenance("results", inputs, extra))


class TableWriter:
    """``results.parquet`` written in row groups (:data:`ROW_GROUP` rows each), atomically (a reader
    never sees half a file): SQL-friendly column names, each column's unit and description, the
    provenance (:mod:`sweeps.schema`).  The columns are built without pandas (:mod:`sweeps.arrow`)."""

    def __init__(self, spec: TableSpec, path: Path):
        import pyarrow.parquet as pq

        from .arrow import arrow_type
        from .schema import documented_schema

        self.path = Path(path)
        self.kinds = spec.kinds
        self.schema = documented_schema(list(self.kinds), [arrow_type(k) for k in self.kinds.values()], spec.units,
                                        spec.provenance)
        self.tmp = self.path.with_name(self.path.name + ".tmp")
        self.writer = pq.ParquetWriter(self.tmp, self.schema)
        self.rows = 0

    def write(self, rows: list[dict[str, Any]]) -> None:
        """Append rows (one row group)."""
        import pyarrow as pa

        from .arrow import column

        if not rows:
            return
        arrays = [column([r.get(c) if kind == "pairs" else _cell(r.get(c)) for r in rows], kind)
                  for c, kind in self.kinds.items()]
        self.writer.write_batch(pa.RecordBatch.from_arrays(arrays, schema=self.schema))
        self.rows += len(rows)

    def close(self) -> Path:
        self.writer.close()
        self.tmp.replace(self.path)
        return self.path

    def abort(self) -> None:
        self.writer.close()
        self.tmp.unlink(missing_ok=True)


def load_table_writer() -> None:
    """Import what :class:`TableWriter` needs (pyarrow's Parquet writer, 40-55 ms) ahead of the table:
    a study's second process does it while the cases still run (:func:`sweeps.cluster._run_here`),
    so that writing the table is a short job once the last case is done, not the end of the command."""
    import pyarrow.parquet  # noqa: F401

    from . import arrow, schema  # noqa: F401


def write_parquet(study: Study, rows, path: Path, fmu_sha256: str = "") -> Path:
    """The results table from ``rows`` (a list of rows, or an iterable of lists of rows, each a row
    group: the table streamed from disk in bounded memory)."""
    return write_table(table_spec(study, fmu_sha256), rows, path)


def write_table(spec: TableSpec, rows, path: Path) -> Path:
    """:func:`write_parquet` from the study's :class:`TableSpec`."""
    writer = TableWriter(spec, path)
    try:
        if isinstance(rows, list) and (not rows or isinstance(rows[0], Mapping)):
            for i in range(0, len(rows), ROW_GROUP):
                writer.write(rows[i:i + ROW_GROUP])
        else:
            for chunk in rows:
                writer.write(chunk)
    except BaseException:
        writer.abort()
        raise
    return writer.close()


def read_parquet(path: Path) -> list[dict[str, Any]]:
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


# --------------------------------------------------------------------------------------------
# plots


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_")


def plot_factor(study: Study, rows: list[dict[str, Any]], factor: str, path: Path) -> Path:
    """Peak |F| of each leg against one factor (numeric axis, or categories in their order)."""
    from .raster import Chart, colour, limits

    ok = [r for r in rows if r.get("ok")]
    spec = next(f for f in study.factors if f.name == factor)
    values = [_cell(r[factor]) for r in ok]
    numeric = spec.numeric and all(isinstance(v, int | float) for v in values)
    if numeric:
        x = np.array(values, dtype=float)
        ticks = None
        xlim = limits(x)
    else:
        cats = list(dict.fromkeys(_cell(v) for v in (spec.levels or values)))
        x = np.array([cats.index(v) for v in values], dtype=float)
        ticks = [(float(k), str(t)) for k, t in enumerate(cats)]
        xlim = (-0.5, len(cats) - 0.5)
    levels = np.array(sorted(set(x.tolist())), dtype=float)   # np.unique would import numpy.ma (40 ms)
    jitter = 0.0 if numeric else 0.1
    ys = [np.array([r[f"leg{i + 1}.peak_force_N"] for r in ok], dtype=float) for i in range(N_LEGS)]
    others = len(study.factors) - 1
    mark = "line" if numeric else "bar"
    what = f"; {mark}: worst case over the other {others} factor(s)" if others and len(levels) <= MAX_LINE_LEVELS \
        else ""
    unit = factor_unit(factor)
    chart = Chart(880, 550, f"{study.name}: peak actuator force per leg vs {factor}\n({len(ok)} cases{what})")
    ax = chart.panel((80, 56, 860, 490), xlim, limits(np.concatenate(ys) if ok else []),
                     xlabel=f"{factor} [{unit}]" if unit else factor, ylabel="peak |actuator force| [N]", xticks=ticks)
    for i, y in enumerate(ys):
        rgb = colour(LEG_COLOURS[i])
        ax.points(x + jitter * (i - 2.5), y, rgb, 2.2)
        if len(levels) <= MAX_LINE_LEVELS:
            worst = [np.nanmax(y[x == lv]) for lv in levels]
            if numeric:
                ax.line(levels, worst, rgb, 1.5, label=f"leg {i + 1}")
            else:   # categories: the worst case as a bar over each leg's column of points
                ax.points(levels + jitter * (i - 2.5), worst, rgb, 3.0, label=f"leg {i + 1}", marker="_")
        else:
            ax.points([], [], rgb, label=f"leg {i + 1}")
    ax.legend("upper left", columns=3)
    return chart.save(path)


def requirements(rows: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """Per leg, over the finished cases: required force (max peak), max RMS, max peak power,
    shortest and longest length [m]."""
    ok = [r for r in rows if r.get("ok")]

    def col(metric: str, fn) -> np.ndarray:
        return np.array([fn([r[f"leg{i + 1}.{metric}"] for r in ok]) if ok else math.nan
                         for i in range(N_LEGS)], dtype=float)

    return {"peak_force_N": col("peak_force_N", np.nanmax), "rms_force_N": col("rms_force_N", np.nanmax),
            "peak_power_W": col("peak_power_W", np.nanmax), "min_length_m": col("min_length_m", np.nanmin),
            "max_length_m": col("max_length_m", np.nanmax)}


def plot_requirements(study: Study, rows: list[dict[str, Any]], path: Path) -> Path:
    """Force, power and stroke the actuators need over the study, per leg."""
    from .raster import Chart, colour, limits

    req = requirements(rows)
    legs = np.arange(1, N_LEGS + 1, dtype=float)
    ticks = [(float(k), str(k)) for k in range(1, N_LEGS + 1)]
    xlim = (0.4, N_LEGS + 0.6)
    n_ok = sum(bool(r.get("ok")) for r in rows)
    # bars, grid lines and horizontal levels only: drawn at its own size (nothing to anti-alias)
    chart = Chart(1430, 495, f"{study.name}: actuator requirements over {n_ok} cases", supersample=1)
    a1 = chart.panel((80, 60, 470, 440), xlim, limits([*req["peak_force_N"], *req["rms_force_N"]], zero=True),
                     "required actuator force", "leg", "actuator force [N]", ticks)
    a1.bars(legs - 0.2, req["peak_force_N"], 0.4, colour("#d62728"), label="peak |F| (worst case)")
    a1.bars(legs + 0.2, req["rms_force_N"], 0.4, colour("#1f77b4"), label="RMS F (worst case)")
    a1.legend("upper left")
    a2 = chart.panel((560, 60, 940, 440), xlim, limits(req["peak_power_W"], zero=True), "required actuator power",
                     "leg", "peak |F * dl/dt| [W]", ticks)
    a2.bars(legs, req["peak_power_W"], 0.6, colour("#9467bd"))
    lo, hi = study.base["params"]["stroke.min_length"], study.base["params"]["stroke.max_length"]
    a3 = chart.panel((1030, 60, 1410, 440), xlim, (lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo)),
                     "required stroke (min to max length over all cases)", "leg", "leg length [m]", ticks)
    a3.bars(legs, req["max_length_m"] - req["min_length_m"], 0.6, colour("#2ca02c"), bottoms=req["min_length_m"],
            label="length range used")
    for level in (lo, hi):
        a3.line(list(xlim), [level, level], (0, 0, 0), 1.0, dashed=True,
                label=f"stroke limits [{lo:.3g}, {hi:.3g}] m" if level == lo else "")
    a3.legend("lower right")
    return chart.save(path)


# --------------------------------------------------------------------------------------------
# report


def _fmt(x: Any, spec: str = ".4g") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return format(x, spec) if isinstance(x, int | float) else str(x)


def violation_line(violating: list[dict[str, Any]]) -> str:
    """One line on the cases whose commanded motion violates a limit, worst stroke margin first."""
    worst = min(violating, key=lambda r: r["stroke_margin_m"] if _finite(r.get("stroke_margin_m")) else math.inf)
    flags = 0
    for r in violating:
        flags |= int(r.get("status_flags") or 0)
    what = sc.vocabulary.status_labels(flags) if flags else "limits"
    n = len(violating)
    return (f"{n} {'case violates' if n == 1 else 'cases violate'} the limits ({what}): worst stroke margin "
            f"{_fmt(worst.get('stroke_margin_m'), '+.4f')} m (case {worst['case']}, "
            f"{worst.get('violating_steps')} of {worst.get('steps')} steps, first at t = "
            f"{_fmt(worst.get('first_violation_s'), '.4g')} s)")


def _finite(x: Any) -> bool:
    return isinstance(x, int | float) and math.isfinite(x)


def write_report(study: Study, rows: list[dict[str, Any]], out_dir: Path, files: dict[str, Path],
                 run_note: str = "", head: list[str] | None = None, body: list[str] | None = None) -> Path:
    """``report.md``: what was run, the worst case per leg, failed cases, the plots."""
    ok = [r for r in rows if r.get("ok")]
    failed = [r for r in rows if not r.get("ok")]
    req = requirements(rows)
    violating = [r for r in ok if r.get("violation")]
    verdict = (f"**{violation_line(violating)}.** {'Its' if len(violating) == 1 else 'Their'} loads cover the steps "
               "inside the limits only; "
               "see [Limit violations](#limit-violations)." if violating else
               f"No case violates a limit: every commanded step of the {len(ok)} finished cases is inside the "
               f"stroke, at least {sc.UJOINT_MIN_SIN} from a U-joint singularity and conditioned below "
               f"{sc.JACOBIAN_MAX_COND:g}.")
    lines = [f"# Study `{study.name}`", "", verdict, "", *(x for h in (head or []) for x in (h, "")),
             f"Sweep file `{study.path}`; design `{study.design}`, seed {study.seed}; platform `{study.platform}`; "
             f"infeasible_pose_policy `{study.base['infeasible_pose_policy']}`.",
             f"{len(rows)} of {len(study.cases)} cases finished: {len(ok)} ok, {len(failed)} failed. "
             f"{run_note}".rstrip(),
             "", "## Factors", "", "| factor | levels |", "|---|---|"]
    for f in study.factors:
        if f.levels:
            shown = ", ".join(_fmt(v) for v in f.levels[:12]) + (" ..." if len(f.levels) > 12 else "")
        else:
            d, a, b = f.distribution or ("?", 0, 0)
            shown = f"{d}({a:g}, {b:g}), one draw per case"
        unit = factor_unit(f.name)
        lines.append(f"| `{f.name}`{f' [{unit}]' if unit else ''} | {shown} |")
    lines += ["", "## Actuator requirements (worst case over the study)", "",
              "| leg | peak \\|F\\| [N] | worst case | RMS F [N] | peak power [W] | length range [m] |",
              "|---|---|---|---|---|---|"]
    for i in range(N_LEGS):
        key = f"leg{i + 1}.peak_force_N"
        worst = max(ok, key=lambda r, k=key: r[k] if r[k] is not None and math.isfinite(r[k]) else -1.0) \
            if ok else None
        where = ", ".join(f"{f.name} = {_fmt(worst[f.name])}" for f in study.factors) if worst else "-"
        lines.append(f"| {i + 1} | {_fmt(req['peak_force_N'][i], '.1f')} | case {worst['case'] if worst else '-'}: "
                     f"{where} | {_fmt(req['rms_force_N'][i], '.1f')} | {_fmt(req['peak_power_W'][i], '.1f')} | "
                     f"{_fmt(req['min_length_m'][i], '.4f')} - {_fmt(req['max_length_m'][i], '.4f')} |")
    if violating:
        lines += ["", "## Limit violations", "",
                  "Cases whose commanded motion leaves the stroke, comes near a U-joint singularity or is "
                  "ill-conditioned on some step (checked on every commanded step, including those the FMU "
                  "discards or holds), worst stroke margin first:", "",
                  "| case | factors | stroke margin [m] | singularity margin | cond max | violating steps | "
                  "first at [s] | flags |", "|---|---|---|---|---|---|---|---|"]
        for r in sorted(violating, key=lambda r: r["stroke_margin_m"] if _finite(r["stroke_margin_m"])
                        else math.inf)[:30]:
            fac = ", ".join(f"{f.name} = {_fmt(r.get(f.name))}" for f in study.factors)
            lines.append(f"| {r['case']} | {fac} | {_fmt(r['stroke_margin_m'], '+.4f')} | "
                         f"{_fmt(r['singularity_margin_min'], '.3g')} | {_fmt(r['jacobian_cond_max'], '.4g')} | "
                         f"{r['violating_steps']} of {r['steps']} | {_fmt(r['first_violation_s'], '.4g')} | "
                         f"{sc.vocabulary.status_labels(int(r.get('status_flags') or 0))} |")
        if len(violating) > 30:
            lines.append(f"| ... | {len(violating) - 30} more in the table (`violation = true`) | | | | | | |")
    lines += body or []
    if failed:
        lines += ["", "## Failed cases", "", "| case | factors | error |", "|---|---|---|"]
        for r in failed[:50]:
            fac = ", ".join(f"{f.name} = {_fmt(r.get(f.name))}" for f in study.factors)
            lines.append(f"| {r['case']} | {fac} | {str(r.get('error', '')).replace('|', '/')[:300]} |")
        if len(failed) > 50:
            lines.append(f"| ... | {len(failed) - 50} more in the table (`ok = false`) | |")
    lines += ["", "## Files", ""]
    for label, p in files.items():
        lines.append(f"* {label}: [`{p.name}`]({p.name})")
    lines += [""]
    for label, p in files.items():
        if p.suffix == ".png":
            lines += [f"![{label}]({p.name})", ""]
    lines += ["Load the table with `pandas.read_parquet(\"results.parquet\")`, or query it with DuckDB: "
              "`SELECT case_index, leg1_peak_force_N FROM 'results.parquet' WHERE NOT violation`; every column's "
              "unit and description are in the file's schema (docs/sweeps.md, \"Reading the tables\").", ""]
    path = out_dir / "report.md"
    path.write_text("\n".join(lines))
    return path


#: Objectives whose main effects the report gives (a factor with no effect on all is flagged).
EFFECT_OBJECTIVES = ("peak_force_max_N", "rms_force_max_N", "peak_power_max_W", "peak_speed_max_m_s")


def plot_pareto(rows: list[dict[str, Any]], objectives: tuple[str, str], front: list[dict[str, Any]],
                path: Path) -> Path:
    from .raster import Chart, colour, limits

    a, b = objectives
    ok = [r for r in rows if r.get("ok") and not r.get("violation")]
    chart = Chart(700, 500, f"{len(front)} of {len(ok)} cases on the Pareto front (both minimised)")
    ax = chart.panel((90, 40, 680, 440), limits([r[a] for r in ok]), limits([r[b] for r in ok]),
                     xlabel=a, ylabel=b)
    ax.points([r[a] for r in ok], [r[b] for r in ok], (158, 158, 158), 2.5, label="cases")
    pts = sorted((r[a], r[b]) for r in front)
    red = colour("#d62728")
    ax.line([p[0] for p in pts], [p[1] for p in pts], red, 1.5)
    ax.points([p[0] for p in pts], [p[1] for p in pts], red, 3.5, label="Pareto front")
    ax.legend("upper right")
    return chart.save(path)


def plot_force_speed(rows: list[dict[str, Any]], actuators: list[tuple[float, float]], path: Path,
                     fronts: list[np.ndarray] | None = None) -> Path:
    """Per leg, the study's force-speed front (what an actuator's force-speed curve must cover) and the
    rating boxes of the actuators asked about.  fronts: the study's fronts per leg, if already merged
    (:attr:`sweeps.cluster.StudyRun.fronts`); else from the rows' ``leg{i}.force_speed``."""
    from .analysis import study_force_speed
    from .raster import Chart, colour, limits

    fronts = study_force_speed(rows) if fronts is None else fronts
    chart = Chart(700, 500, "force-speed demand per leg over the study (steps inside the limits)")
    speeds = [v for f in fronts for v in f[:, 0]] + [s for _, s in actuators]
    forces = [v for f in fronts for v in f[:, 1]] + [f for f, _ in actuators]
    ax = chart.panel((90, 40, 680, 440), limits(speeds, zero=True), limits(forces, zero=True),
                     xlabel="|leg rate| [m/s]", ylabel="|actuator force| [N]")
    for i, front in enumerate(fronts):
        if len(front):
            # the staircase: up to each point's speed, at least its force is needed
            v = np.concatenate([[0.0], np.repeat(front[:, 0], 2)])
            f = np.concatenate([np.repeat(front[:, 1], 2), [0.0]])
            ax.line(v, f, colour(LEG_COLOURS[i]), 1.5, label=f"leg {i + 1}")
    for force, speed in actuators:
        ax.line([0, speed, speed], [force, force, 0], (0, 0, 0), 1.0, dashed=True)
        ax.annotate(speed, force, f"{force:g} N, {speed:g} m/s")
    ax.legend("upper right", columns=2)
    return chart.save(path)


def answer_lines(study: Study, rows: list[dict[str, Any]], objectives: tuple[str, ...],
                 actuators: list[tuple[float, float]]) -> tuple[list[str], list[str]]:
    """(lines for the report's head, sections): factors without effect, main effects and Sobol' indices,
    the Pareto front, the designs each actuator fits."""
    from .analysis import main_effects, pareto_front, passes, sobol_indices

    names = [f.name for f in study.factors]
    effects = {o: main_effects(names, rows, o) for o in EFFECT_OBJECTIVES}
    head, body = [], []
    silent = [n for n in names if all(any(e.factor == n and e.no_effect for e in effects[o]) for o in effects
                                      if effects[o])]
    if silent and any(effects.values()):
        head.append(f"**No effect**: {', '.join(f'`{n}`' for n in silent)} leaves every objective "
                    f"({', '.join(EFFECT_OBJECTIVES)}) unchanged at all its levels: drop it or change the motion.")
    if effects["peak_force_max_N"]:
        body += ["", "## What the factors do", "",
                 "Mean of each objective at each level of a factor (over the other factors; a factor with many "
                 "values: equal-count bins), the spread of those means, and the share of the objective's "
                 "variance the factor explains alone (Var(E[Y|X]) / Var(Y)).", "",
                 "| factor | objective | level means | spread | variance share | |", "|---|---|---|---|---|---|"]
        for o in EFFECT_OBJECTIVES:
            for e in effects[o]:
                means = ", ".join(_fmt(m) for m in e.means[:8]) + (" ..." if len(e.means) > 8 else "")
                body.append(f"| `{e.factor}` | `{o}` | {means} | {_fmt(e.spread)} | {e.share:.3f} | "
                            f"{'**no effect**' if e.no_effect else ''} |")
    sobol = sobol_indices(study, rows, "peak_force_max_N")
    if sobol:
        body += ["", "## Sobol' indices of `peak_force_max_N` (SALib)", "",
                 "| factor | S1 | ± | ST | ± |", "|---|---|---|---|---|"]
        for n, s in sobol.items():
            body.append(f"| `{n}` | {s['S1']:.3f} | {s['S1_conf']:.3f} | {s['ST']:.3f} | {s['ST_conf']:.3f} |")
    front = pareto_front(rows, objectives)
    if front:
        body += ["", f"## Pareto front: {' and '.join(f'`{o}`' for o in objectives)} (minimised)", "",
                 f"{len(front)} cases (ok, no limit violated) that no other case beats in every objective:", "",
                 "| case | factors | " + " | ".join(objectives) + " |", "|---|---|" + "---|" * len(objectives)]
        for r in front[:30]:
            fac = ", ".join(f"{n} = {_fmt(r.get(n))}" for n in names)
            body.append(f"| {r['case']} | {fac} | " + " | ".join(_fmt(r[o]) for o in objectives) + " |")
    for force, speed in actuators:
        fit = [r for r in rows if passes(r, force, speed)]
        ran = sum(bool(r.get("ok")) for r in rows)
        line = (f"{len(fit)} of {ran} designs fit a {force:g} N, {speed:g} m/s actuator (every leg's peak "
                f"force and speed within the rating, no limit violated)")
        more = f" and {len(fit) - 20} more (`ok`, not `violation`, peaks within the rating)" if len(fit) > 20 else ""
        head.append(f"{line}: cases {', '.join(str(r['case']) for r in fit[:20])}{more}." if fit else f"{line}.")
    return head, body


def write_all(study: Study, rows: list[dict[str, Any]], out_dir: Path, run_note: str | Callable[[], str] = "",
              objectives: tuple[str, ...] = (), actuators: list[tuple[float, float]] | None = None, *,
              fronts: list[np.ndarray] | None = None, table=None, table_process=None) -> dict[str, Path]:
    """Table, plots and report of a study into ``out_dir``; returns the files by label.

    rows: the finished cases (case order), whole or without their force-speed fronts (a
    :class:`sweeps.cluster.StudyRun`'s summaries); fronts: the study's force-speed front per leg
    when the rows do not carry theirs; table: the table's rows as an iterable of row groups (the
    whole rows read back from ``OUT/cases``), default ``rows``.  objectives: the two of the Pareto
    view (default :data:`sweeps.analysis.DEFAULT_OBJECTIVES`); actuators: (force [N], speed [m/s])
    ratings to list the designs they fit.  table_process: a forked process taking jobs (the study's
    second one, :class:`sweeps.forked.Waiting`, perhaps still at its first: the cross-check's FMU
    runs) that writes the table when ``table`` is a list of rows, while this one and a forked child
    draw the charts (its imports, pyarrow's 35-45 ms, leave this process's path); if it dies, the
    table is written here.  run_note: the report's note on the run, or a function giving it, called
    when the report is written (a cross-check finished by then: :attr:`sweeps.cluster.StudyRun.crosscheck`)."""
    from . import forked
    from .analysis import DEFAULT_OBJECTIVES

    objectives = tuple(objectives) or DEFAULT_OBJECTIVES
    actuators = list(actuators or [])
    out_dir = Path(out_dir)
    try:
        fmu_sha256 = json.loads((out_dir / "study.json").read_text()).get("fmu_sha256", "")
    except (OSError, ValueError):
        fmu_sha256 = ""
    table_rows = rows if table is None else table
    table_path = out_dir / "results.parquet"
    spec = table_spec(study, fmu_sha256)
    if table_process is not None and isinstance(table_rows, list):
        table_job = table_process.submit(write_table, spec, table_rows, table_path)
    else:
        table_process = None
    jobs = chart_jobs(study, rows, out_dir, objectives, actuators, fronts)
    # the charts (0.1 s for the payload example) are drawn by a forked process while this one writes
    # the table, then by both, each taking the next chart from a shared counter; where there is no
    # fork, or the child died, every chart it did not return is drawn here.  The child is forked
    # first and loads Pillow itself (15-20 ms) while this process imports pyarrow: this one loads
    # Pillow only if a chart is left for it when the table is written.  With a table_process, both
    # draw from the start, with Pillow loaded here before the fork
    next_chart = forked.job_numbers(len(jobs)) if jobs else None
    if next_chart is not None and table_process is not None:
        from .raster import load_pillow

        load_pillow()      # the table is written elsewhere: Pillow loaded once, for this process and the child
    try:
        with (forked.start(_charts_child, jobs, next_chart, what="the charts") if jobs else None
              ) or contextlib.nullcontext() as charts:
            if table_process is None:
                files = {"results table": write_table(spec, table_rows, table_path)}
            head, body = answer_lines(study, rows, objectives, actuators)
            drawn = _saved_charts(jobs, next_chart if charts is not None else None)
            try:
                drawn.update({} if charts is None else charts.result())
            except forked.ChildFailed:       # killed (out of memory?): its error is not the study's
                pass
            left = [job for job in jobs if job[0] not in drawn]
            if left:
                drawn.update(_saved_charts(left, None))
    except BaseException:
        if table_process is not None:    # let its table be finished or aborted, not killed half-written
            with contextlib.suppress(Exception):
                table_process.result(table_job)
        raise
    if next_chart is not None:
        next_chart.close()
    if table_process is not None:
        try:
            files = {"results table": table_process.result(table_job)}
        except forked.ChildFailed:       # killed: the table is written here
            files = {"results table": write_table(spec, table_rows, table_path)}
    files.update({label: drawn[label] for label, _ in jobs})      # in the order of the jobs
    note = run_note() if callable(run_note) else run_note
    files["report"] = write_report(study, rows, out_dir, files, note, head, body)
    return files


def _charts_child(jobs: list[tuple[str, Callable[[], Path]]], next_chart: Any) -> dict[str, Path]:
    """The forked chart process of :func:`write_all`: Pillow and its fonts, then its share of the charts."""
    from .raster import load_pillow

    load_pillow()
    return _saved_charts(jobs, next_chart)


def _saved_charts(jobs: list[tuple[str, Callable[[], Path]]], next_chart: Any) -> dict[str, Path]:
    """The charts of ``jobs`` this process takes from the counter ``next_chart`` (all of them
    without one: :func:`sweeps.forked.claims`), each PNG written as it is drawn; by label."""
    from . import forked

    return {jobs[k][0]: jobs[k][1]() for k in forked.claims(next_chart, len(jobs))}


def chart_jobs(study: Study, rows, out_dir: Path, objectives: tuple[str, ...],
               actuators: list[tuple[float, float]], fronts) -> list[tuple[str, Callable[[], Path]]]:
    """The PNG charts of a study: (label, a function drawing it and returning its file), in report order."""
    from .analysis import pareto_front

    jobs: list[tuple[str, Callable[[], Path]]] = []
    if any(r.get("ok") for r in rows):
        jobs.append(("actuator requirements",
                     lambda: plot_requirements(study, rows, out_dir / "actuator_requirements.png")))
        for f in study.factors:
            jobs.append((f"peak force vs {f.name}",
                         lambda f=f: plot_factor(study, rows, f.name, out_dir / f"peak_force_vs_{_safe(f.name)}.png")))
        jobs.append(("force-speed demand", lambda: plot_force_speed(rows, actuators, out_dir / "force_speed.png",
                                                                    fronts)))
        front = pareto_front(rows, objectives)
        if front and len(objectives) == 2:
            jobs.append(("Pareto front", lambda: plot_pareto(rows, objectives, front,  # type: ignore[arg-type]
                                                             out_dir / "pareto.png")))
    return jobs
