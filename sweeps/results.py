"""A study's results: one Parquet table, the PNG plots a designer looks at, and a Markdown report.

* ``results.parquet``: a row per case (case order), the factors then the metrics as columns
  (:func:`sweeps.case.result_columns`; failed cases have ``ok = false``, ``error`` and null metrics);
* ``peak_force_vs_<factor>.png``: peak |actuator force| of each leg against each factor (every case
  a point; the line is the worst case over the other factors at each level);
* ``actuator_requirements.png``: what the actuators must deliver over the whole study, per leg:
  force (peak and RMS), peak power, and the stroke used against the available one;
* ``report.md``: the study, the worst cases, the failed cases, and links to the plots.
"""

from __future__ import annotations

import json
import math
import re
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


def table_rows(study: Study, rows: list[dict[str, Any]]) -> tuple[list[str], list[dict[str, Any]]]:
    """Column order (case, case_id, factors, metrics) and the rows with every column present."""
    factors = [f.name for f in study.factors]
    rest = [c for c in result_columns() if c not in ("case", "case_id")]
    columns = ["case", "case_id", *factors, *rest]
    kept = {c for c in columns if c.endswith(".force_speed")}    # a list of (speed, force) points stays one
    return columns, [{c: (r.get(c) if c in kept else _cell(r.get(c))) for c in columns} for r in rows]


def write_parquet(study: Study, rows: list[dict[str, Any]], path: Path, fmu_sha256: str = "") -> Path:
    """The results table as Parquet (atomically: a reader never sees half a file): SQL-friendly
    column names, each column's unit and description, the provenance (:mod:`sweeps.schema`)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from .schema import provenance, with_docs

    columns, cells = table_rows(study, rows)
    data = {c: [r[c] for r in cells] for c in columns}
    for c in ("status_flags", "steps", "valid_steps", "discarded_steps", "violating_steps"):
        data[c] = pa.array(data[c], type=pa.int64())
    data["violation"] = pa.array(data["violation"], type=pa.bool_())
    table = pa.table({c: data[c] for c in columns})
    spec, options = study.base["trajectory"]
    inputs = {"sweep_file": study.path, "platform_file": study.platform,
              "trajectory_file": spec if str(spec).lower().endswith((".toml", ".csv")) else None,
              "trajectory_csv": options.get("path") or (spec[4:] if str(spec).startswith("csv:") else None)}
    extra = {"study": study.name, "design": study.design, "seed": study.seed, "cases": len(study.cases),
             "factors": [f.name for f in study.factors], "digest": study.digest, "fmu_sha256": fmu_sha256,
             "infeasible_pose_policy": study.base["infeasible_pose_policy"]}
    units = {f.name: factor_unit(f.name) for f in study.factors}
    table = with_docs(table, columns, units, provenance("results", inputs, extra))
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp)
    tmp.replace(path)
    return path


def read_parquet(path: Path) -> list[dict[str, Any]]:
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


# --------------------------------------------------------------------------------------------
# plots


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_factor(study: Study, rows: list[dict[str, Any]], factor: str, path: Path) -> Path:
    """Peak |F| of each leg against one factor (numeric axis, or categories in their order)."""
    plt = _pyplot()
    ok = [r for r in rows if r.get("ok")]
    spec = next(f for f in study.factors if f.name == factor)
    values = [_cell(r[factor]) for r in ok]
    numeric = spec.numeric and all(isinstance(v, int | float) for v in values)
    if numeric:
        x = np.array(values, dtype=float)
        ticks = None
    else:
        cats = list(dict.fromkeys(_cell(v) for v in (spec.levels or values)))
        x = np.array([cats.index(v) for v in values], dtype=float)
        ticks = cats
    fig, ax = plt.subplots(figsize=(8, 5), dpi=110)
    levels = np.unique(x)
    jitter = 0.0 if numeric else 0.1
    for i in range(N_LEGS):
        y = np.array([r[f"leg{i + 1}.peak_force_N"] for r in ok], dtype=float)
        ax.scatter(x + jitter * (i - 2.5), y, s=14, color=LEG_COLOURS[i], alpha=0.6)
        if len(levels) <= MAX_LINE_LEVELS:
            worst = [np.nanmax(y[x == lv]) for lv in levels]
            if numeric:
                ax.plot(levels, worst, color=LEG_COLOURS[i], lw=1.5, label=f"leg {i + 1}")
            else:   # categories: the worst case as a bar over each leg's column of points
                ax.scatter(levels + jitter * (i - 2.5), worst, marker="_", s=300, lw=2, color=LEG_COLOURS[i],
                           label=f"leg {i + 1}")
        else:
            ax.scatter([], [], color=LEG_COLOURS[i], label=f"leg {i + 1}")
    unit = factor_unit(factor)
    ax.set_xlabel(f"{factor} [{unit}]" if unit else factor)
    ax.set_ylabel("peak |actuator force| [N]")
    others = len(study.factors) - 1
    mark = "line" if numeric else "bar"
    what = f"; {mark}: worst case over the other {others} factor(s)" if others and len(levels) <= MAX_LINE_LEVELS \
        else ""
    ax.set_title(f"{study.name}: peak actuator force per leg vs {factor}\n({len(ok)} cases{what})", fontsize=10)
    if ticks is not None:
        ax.set_xticks(range(len(ticks)), [str(t) for t in ticks])
    ax.grid(True, alpha=0.3)
    ax.legend(ncol=3, fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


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
    plt = _pyplot()
    req = requirements(rows)
    legs = np.arange(1, N_LEGS + 1)
    fig, (a1, a2, a3) = plt.subplots(1, 3, figsize=(13, 4.5), dpi=110)
    a1.bar(legs - 0.2, req["peak_force_N"], 0.4, color="#d62728", label="peak |F| (worst case)")
    a1.bar(legs + 0.2, req["rms_force_N"], 0.4, color="#1f77b4", label="RMS F (worst case)")
    a1.set_ylabel("actuator force [N]")
    a1.set_title("required actuator force", fontsize=10)
    a1.legend(fontsize=8)
    a2.bar(legs, req["peak_power_W"], 0.6, color="#9467bd")
    a2.set_ylabel("peak |F * dl/dt| [W]")
    a2.set_title("required actuator power", fontsize=10)
    lo, hi = study.base["params"]["stroke.min_length"], study.base["params"]["stroke.max_length"]
    a3.bar(legs, req["max_length_m"] - req["min_length_m"], 0.6, bottom=req["min_length_m"], color="#2ca02c",
           label="length range used")
    a3.axhline(lo, color="k", ls="--", lw=1, label=f"stroke limits [{lo:.3g}, {hi:.3g}] m")
    a3.axhline(hi, color="k", ls="--", lw=1)
    a3.set_ylabel("leg length [m]")
    a3.set_title("required stroke (min to max length over all cases)", fontsize=10)
    a3.set_ylim(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo))
    a3.legend(fontsize=8, loc="lower right")
    for ax in (a1, a2, a3):
        ax.set_xlabel("leg")
        ax.set_xticks(legs)
        ax.grid(True, axis="y", alpha=0.3)
    n_ok = sum(bool(r.get("ok")) for r in rows)
    fig.suptitle(f"{study.name}: actuator requirements over {n_ok} cases", fontsize=11)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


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
    return (f"{len(violating)} cases violate the limits ({what}): worst stroke margin "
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
    verdict = (f"**{violation_line(violating)}.** Their loads cover the steps inside the limits only; "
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
    plt = _pyplot()
    a, b = objectives
    ok = [r for r in rows if r.get("ok") and not r.get("violation")]
    fig, ax = plt.subplots(figsize=(7, 5), dpi=100)
    ax.scatter([r[a] for r in ok], [r[b] for r in ok], s=12, color="#9e9e9e", label="cases")
    pts = sorted((r[a], r[b]) for r in front)
    ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", color="#d62728", ms=5, label="Pareto front")
    ax.set_xlabel(a)
    ax.set_ylabel(b)
    ax.set_title(f"{len(front)} of {len(ok)} cases on the Pareto front (both minimised)", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_force_speed(rows: list[dict[str, Any]], actuators: list[tuple[float, float]], path: Path) -> Path:
    """Per leg, the study's force-speed front (what an actuator's force-speed curve must cover) and the
    rating boxes of the actuators asked about."""
    from .analysis import study_force_speed

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 5), dpi=100)
    for i, front in enumerate(study_force_speed(rows)):
        if len(front):
            # the staircase: up to each point's speed, at least its force is needed
            v = np.concatenate([[0.0], np.repeat(front[:, 0], 2)])
            f = np.concatenate([np.repeat(front[:, 1], 2), [0.0]])
            ax.plot(v, f, color=LEG_COLOURS[i], lw=1.5, label=f"leg {i + 1}")
    for force, speed in actuators:
        ax.plot([0, speed, speed], [force, force, 0], "k--", lw=1)
        ax.annotate(f"{force:g} N, {speed:g} m/s", (speed, force), fontsize=8, ha="right", va="bottom")
    ax.set_xlabel("|leg rate| [m/s]")
    ax.set_ylabel("|actuator force| [N]")
    ax.set_title("force-speed demand per leg over the study (steps inside the limits)", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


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


def write_all(study: Study, rows: list[dict[str, Any]], out_dir: Path, run_note: str = "",
              objectives: tuple[str, ...] = (), actuators: list[tuple[float, float]] | None = None
              ) -> dict[str, Path]:
    """Table, plots and report of a study into ``out_dir``; returns the files by label.

    objectives: the two of the Pareto view (default :data:`sweeps.analysis.DEFAULT_OBJECTIVES`);
    actuators: (force [N], speed [m/s]) ratings to list the designs they fit."""
    from .analysis import DEFAULT_OBJECTIVES, pareto_front

    objectives = tuple(objectives) or DEFAULT_OBJECTIVES
    actuators = list(actuators or [])
    out_dir = Path(out_dir)
    try:
        fmu_sha256 = json.loads((out_dir / "study.json").read_text()).get("fmu_sha256", "")
    except (OSError, ValueError):
        fmu_sha256 = ""
    files = {"results table": write_parquet(study, rows, out_dir / "results.parquet", fmu_sha256)}
    if any(r.get("ok") for r in rows):
        files["actuator requirements"] = plot_requirements(study, rows, out_dir / "actuator_requirements.png")
        for f in study.factors:
            files[f"peak force vs {f.name}"] = plot_factor(study, rows, f.name,
                                                           out_dir / f"peak_force_vs_{_safe(f.name)}.png")
    if any(r.get("ok") for r in rows):
        files["force-speed demand"] = plot_force_speed(rows, actuators, out_dir / "force_speed.png")
        front = pareto_front(rows, objectives)
        if front and len(objectives) == 2:
            files["Pareto front"] = plot_pareto(rows, objectives, front, out_dir / "pareto.png")  # type: ignore[arg-type]
    head, body = answer_lines(study, rows, objectives, actuators)
    files["report"] = write_report(study, rows, out_dir, files, run_note, head, body)
    return files
