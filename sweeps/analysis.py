"""Answers from a study's rows: what each factor does, the trade-offs, and which designs an actuator fits.

* :func:`main_effects`: per factor, the objective's mean and worst value at each level (for a factor
  with many distinct values, at each of :data:`BINS` equal-count bins), the spread of those means,
  the first-order share of the variance it explains (the correlation ratio Var(E[Y | X_i]) / Var(Y):
  for a full factorial, the main-effect share of the variance), and a flag when it has **no effect**:
  its level means differ by less than :data:`NO_EFFECT_REL` of the objective's scale;
* :func:`sobol_indices`: the Sobol' first-order and total indices with confidence intervals, through
  SALib, for a study of ``design = "saltelli"`` (the sample SALib's estimator needs);
* :func:`pareto_front`: the cases no other case beats in every objective (all minimised);
* :func:`study_force_speed`: per leg, the force-speed front over the whole study (the staircase an
  actuator's force-speed curve must lie above);
* :func:`passes`: whether a case fits an actuator rated (force, speed): every leg's peak |force| and
  peak speed within the rating, and no limit violated.

Only cases that ran (``ok``) count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .metrics import N_LEGS, force_speed_front

#: Bins of a factor with more distinct values than this (sampled designs).
BINS = 5
#: A factor whose level means differ by less than this share of max |objective| has no effect.
NO_EFFECT_REL = 1e-9
#: Objectives of the Pareto view unless the command names others.
DEFAULT_OBJECTIVES = ("peak_force_max_N", "peak_power_max_W")


@dataclass
class MainEffect:
    factor: str
    levels: list[Any]          # level (or bin's [low, high]) labels
    means: list[float]
    worst: list[float]
    spread: float              # max - min of the level means
    share: float               # Var(E[Y | X]) / Var(Y), 0 ... 1
    no_effect: bool


def _ok(rows: list[dict[str, Any]], objective: str) -> list[dict[str, Any]]:
    return [r for r in rows if r.get("ok") and isinstance(r.get(objective), int | float)
            and math.isfinite(r[objective])]


def _groups(values: list[Any]) -> tuple[list[Any], np.ndarray]:
    """(labels, group index per value): the distinct values, or BINS equal-count bins of numbers."""
    distinct = list(dict.fromkeys(str(v) if isinstance(v, list) else v for v in values))
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in distinct)
    if len(distinct) <= max(BINS, 12) or not numeric:
        keys = [str(v) if isinstance(v, list) else v for v in values]
        if numeric:
            distinct = sorted(distinct)
        return distinct, np.array([distinct.index(k) for k in keys])
    x = np.asarray(values, dtype=float)
    edges = np.quantile(x, np.linspace(0.0, 1.0, BINS + 1))
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, BINS - 1)
    return [[float(edges[b]), float(edges[b + 1])] for b in range(BINS)], idx


def main_effects(factors: list[str], rows: list[dict[str, Any]], objective: str) -> list[MainEffect]:
    ok = _ok(rows, objective)
    if not ok:
        return []
    y = np.array([r[objective] for r in ok], dtype=float)
    scale = float(np.max(np.abs(y))) or 1.0
    var = float(np.var(y))
    out = []
    for name in factors:
        labels, idx = _groups([r.get(name) for r in ok])
        means, worst, weights = [], [], []
        for g in range(len(labels)):
            sel = y[idx == g]
            means.append(float(sel.mean()) if len(sel) else math.nan)
            worst.append(float(sel.max()) if len(sel) else math.nan)
            weights.append(len(sel))
        m = np.array(means)
        present = np.isfinite(m)
        spread = float(np.max(m[present]) - np.min(m[present])) if present.any() else 0.0
        w = np.array(weights, dtype=float)[present]
        share = float(np.sum(w * (m[present] - y.mean()) ** 2) / w.sum() / var) if var > 0 else 0.0
        out.append(MainEffect(name, labels, means, worst, spread, min(max(share, 0.0), 1.0),
                              spread <= NO_EFFECT_REL * scale))
    return out


def sobol_indices(study, rows: list[dict[str, Any]], objective: str) -> dict[str, dict[str, float]] | None:
    """{factor: {S1, S1_conf, ST, ST_conf}} from SALib's Sobol' estimator (``design = "saltelli"``,
    every case ok), else None."""
    if study.design != "saltelli" or len(rows) != len(study.cases):
        return None
    by_case = {r["case"]: r for r in rows}
    y = np.array([by_case[i].get(objective, math.nan) if by_case.get(i, {}).get("ok") else math.nan
                  for i in range(len(study.cases))], dtype=float)
    if not np.all(np.isfinite(y)):
        return None
    from SALib.analyze import sobol

    names = [f.name for f in study.factors]
    problem = {"num_vars": len(names), "names": names, "bounds": [[0.0, 1.0]] * len(names)}
    res = sobol.analyze(problem, y, calc_second_order=False, print_to_console=False, seed=study.seed)
    return {n: {k: float(res[k][j]) for k in ("S1", "S1_conf", "ST", "ST_conf")} for j, n in enumerate(names)}


def pareto_front(rows: list[dict[str, Any]], objectives: tuple[str, ...]) -> list[dict[str, Any]]:
    """The ok, non-violating cases no other such case beats in every objective (all minimised), in case
    order; a case equal to another in every objective is kept with it."""
    cand = [r for r in rows if r.get("ok") and not r.get("violation")
            and all(isinstance(r.get(o), int | float) and math.isfinite(r[o]) for o in objectives)]
    if not cand:
        return []
    y = np.array([[r[o] for o in objectives] for r in cand], dtype=float)
    if len(objectives) == 2:
        # sorted by the first objective (ties: the second), a case is dominated exactly when an earlier
        # case has a smaller second objective, or the same second and a smaller first: O(n log n)
        order = np.lexsort((y[:, 1], y[:, 0]))
        keep_idx, best, best_first = [], np.inf, np.inf
        for k in order:
            a, b = y[k]
            if b < best or (b == best and a == best_first):
                keep_idx.append(k)
                if b < best:
                    best, best_first = b, a
        return [cand[k] for k in sorted(keep_idx)]
    keep = []
    for k in range(len(cand)):
        dominated = np.any(np.all(y <= y[k], axis=1) & np.any(y < y[k], axis=1))
        if not dominated:
            keep.append(cand[k])
    return keep


def study_force_speed(rows: list[dict[str, Any]]) -> list[np.ndarray]:
    """Per leg, the force-speed front over every ok case, (k, 2) [m/s, N] by rising speed."""
    out = []
    for i in range(N_LEGS):
        pts = [np.asarray(r[f"leg{i + 1}.force_speed"], dtype=float).reshape(-1, 2)
               for r in rows if r.get("ok") and r.get(f"leg{i + 1}.force_speed") is not None]
        out.append(force_speed_front(np.vstack(pts)) if pts else np.zeros((0, 2)))
    return out


def passes(row: dict[str, Any], force_N: float, speed_m_s: float) -> bool:
    """The case fits an actuator rated ``force_N`` up to ``speed_m_s``: it ran, violates no limit, and
    every leg's peak |force| and peak speed are within the rating."""
    if not row.get("ok") or row.get("violation"):
        return False
    return all(row[f"leg{i + 1}.peak_force_N"] <= force_N and row[f"leg{i + 1}.peak_speed_m_s"] <= speed_m_s
               for i in range(N_LEGS))
