"""Answers, not only tables: a factor without effect is flagged (the issue's case: the payload's
centre-of-mass height under heave and yaw), main effects and Sobol' indices (SALib) say which factor
matters, the Pareto front is the non-dominated set, each leg's push/pull split and force-speed front
come from the kernel's samples, and --actuator lists the designs a rating fits."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

import stewart_core as sc
from sweeps import analysis, results
from sweeps.case import run_case
from sweeps.cluster import run_cases
from sweeps.design import load_study

REPO = Path(__file__).resolve().parents[1]

HEAVE_YAW = """
[study]
name = "answers"
step_size = 0.01
{design}
[trajectory]
spec = "{repo}/examples/p2p_yaw.toml"
hold = 0.1
[factors]
{factors}
"""


def write(tmp_path, factors: str, design: str = "", name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(HEAVE_YAW.format(design=design, repo=REPO, factors=factors)))
    return path


def test_a_factor_without_effect_is_flagged_and_main_effects_say_what_matters(tmp_path):
    path = write(tmp_path, '"platform.mass" = [30.0, 60.0, 90.0]\n"platform.com.z" = [0.0, 0.1, 0.2]\n'
                           '"trajectory.move" = [1.0, 2.0]\n')
    study = load_study(path)
    run = run_cases(None, study, None, tmp_path / "out")
    effects = {e.factor: e for e in analysis.main_effects([f.name for f in study.factors], run.rows,
                                                          "peak_force_max_N")}
    y = np.array([r["peak_force_max_N"] for r in run.rows])
    for name, levels in (("platform.mass", [30.0, 60.0, 90.0]), ("platform.com.z", [0.0, 0.1, 0.2])):
        x = np.array([r[name] for r in run.rows])
        means = [y[x == v].mean() for v in levels]
        np.testing.assert_allclose(effects[name].means, means, rtol=1e-12)
        share = np.mean([(y[x == v].mean() - y.mean()) ** 2 for v in levels]) / y.var()
        assert effects[name].share == np.float64(share) or abs(effects[name].share - share) < 1e-12
    assert effects["platform.com.z"].no_effect and effects["platform.com.z"].spread == 0.0
    assert not effects["platform.mass"].no_effect and effects["platform.mass"].share > 0.9
    report = results.write_all(study, run.rows, tmp_path / "out", fronts=run.fronts,
                               table=run.table())["report"].read_text().splitlines()
    flagged = [ln for ln in report[:8] if ln.startswith("**No effect**")]
    assert len(flagged) == 1 and "`platform.com.z`" in flagged[0] and "mass" not in flagged[0]


def test_sobol_indices_through_salib(tmp_path):
    path = write(tmp_path, '"platform.mass" = { uniform = [30.0, 90.0] }\n'
                           '"platform.com.z" = { uniform = [0.0, 0.2] }\n', 'design = "saltelli"\nsamples = 16')
    study = load_study(path)
    assert len(study.cases) == 16 * (2 + 2)                          # SALib's N (D + 2) sample
    run = run_cases(None, study, None, tmp_path / "out")
    s = analysis.sobol_indices(study, run.rows, "peak_force_max_N")
    assert s["platform.mass"]["S1"] > 0.5 and s["platform.mass"]["ST"] > 0.5
    assert abs(s["platform.com.z"]["ST"]) < 0.01
    report = results.write_all(study, run.rows, tmp_path / "out", fronts=run.fronts,
                               table=run.table())["report"].read_text()
    assert "## Sobol' indices of `peak_force_max_N` (SALib)" in report


def test_pareto_front_is_the_non_dominated_set():
    def row(i, a, b, violation=False):
        return {"case": i, "ok": True, "violation": violation, "peak_force_max_N": a, "peak_power_max_W": b}

    rows = [row(0, 1, 5), row(1, 2, 2), row(2, 5, 1), row(3, 3, 3), row(4, 6, 6), row(5, 0.5, 0.5, True),
            row(6, 2, 2), {"case": 7, "ok": False}]
    front = analysis.pareto_front(rows, ("peak_force_max_N", "peak_power_max_W"))
    assert [r["case"] for r in front] == [0, 1, 2, 6]                 # a violating case is no design
    rng = np.random.default_rng(2)                                    # ties and duplicates: brute force
    for _ in range(100):
        y = rng.integers(0, 6, (int(rng.integers(1, 30)), 2)).astype(float)
        rows = [row(i, a, b) for i, (a, b) in enumerate(y)]
        expected = [i for i in range(len(y)) if not np.any(np.all(y <= y[i], axis=1) & np.any(y < y[i], axis=1))]
        assert [r["case"] for r in analysis.pareto_front(rows, ("peak_force_max_N", "peak_power_max_W"))] == expected


def test_push_pull_and_force_speed_front_from_the_kernel(tmp_path):
    study = load_study(write(tmp_path, '"platform.mass" = [60.0]\n"platform.com.x" = [0.1]\n'))
    case = study.cases[0]
    row = run_case(case, None)
    t = np.arange(case.n_steps) * case.step_size_s
    r = sc.inverse_dynamics_batch(sc.unflatten_params(case.params), *case.trajectory.sample(t))
    f, v = r.actuator_force_N, r.leg_rate_m_s
    for i in range(6):
        assert row[f"leg{i + 1}.max_push_N"] == max(f[:, i].max(), 0.0)
        assert row[f"leg{i + 1}.max_pull_N"] == max((-f[:, i]).max(), 0.0)
        pts = np.column_stack([np.abs(v[:, i]), np.abs(f[:, i])])
        dominated = [np.any(np.all(pts >= p, axis=1) & np.any(pts > p, axis=1)) for p in pts]
        exact = np.array(sorted({tuple(p) for p, d in zip(pts, dominated, strict=True) if not d}))
        got = np.array(row[f"leg{i + 1}.force_speed"])
        assert got.tolist() == sorted(got.tolist()) and 1 <= len(got) <= 16
        if len(exact) <= 16:
            assert got.tolist() == exact.tolist()
        else:   # coarsened, never below the front: each exact point under a kept corner of data values
            assert all(np.any((got[:, 0] >= p[0]) & (got[:, 1] >= p[1])) for p in exact)
            assert set(got[:, 0]) <= set(exact[:, 0]) and set(got[:, 1]) <= set(exact[:, 1])


def test_the_actuator_filter_lists_the_designs_a_rating_fits(tmp_path):
    path = write(tmp_path, '"platform.mass" = [30.0, 60.0, 90.0]\n"trajectory.move" = [0.6, 1.0, 2.0]\n')
    proc = subprocess.run([sys.executable, "-m", "sweeps", str(path), "--out", str(tmp_path / "out"),
                           "--actuator", "150:0.2", "--crosscheck", "0"], cwd=REPO, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    table = pq.read_table(tmp_path / "out" / "results.parquet").to_pylist()
    fit = [r["case_index"] for r in table if r["ok"] and not r["violation"]
           and all(r[f"leg{i}_peak_force_N"] <= 150 and r[f"leg{i}_peak_speed_m_s"] <= 0.2 for i in range(1, 7))]
    assert 0 < len(fit) < len(table)
    assert f"{len(fit)} of {len(table)} designs fit a 150 N, 0.2 m/s actuator" in proc.stdout
    report = (tmp_path / "out" / "report.md").read_text()
    assert f"cases {', '.join(map(str, fit))}." in report
    assert (tmp_path / "out" / "force_speed.png").stat().st_size > 10_000
    assert (tmp_path / "out" / "pareto.png").stat().st_size > 10_000
    proc = subprocess.run([sys.executable, "-m", "sweeps", str(path), "--dry-run", "--actuator", "150"], cwd=REPO,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "FORCE_N:SPEED_M_S" in proc.stderr
