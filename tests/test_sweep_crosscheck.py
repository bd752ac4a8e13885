"""The cross-check of the kernel engine: a seeded sample of the run's cases is run on the FMU too
(in the command's process: in a forked process while the kernel runs), and every metric must be
bitwise equal -- a difference is found and named, on both paths."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from sweeps import cluster
from sweeps.case import FmuBlob
from sweeps.design import load_study

REPO = Path(__file__).resolve().parents[1]

STUDY = """
[study]
name = "check"
step_size = 0.01
seed = 4
[trajectory]
spec = "{repo}/examples/p2p_yaw.toml"
hold = 0.1
[factors]
"platform.mass" = [30.0, 60.0, 90.0]
"variant" = ["full", "massless_legs"]
"""


@pytest.fixture(scope="module")
def blob() -> FmuBlob:
    from pipelines.runner import ensure_fmu

    return FmuBlob.read(ensure_fmu(None, lambda m: None))


@pytest.fixture
def study(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(textwrap.dedent(STUDY.format(repo=REPO)))
    return load_study(path)


def test_the_sample_runs_on_the_fmu_and_agrees_bitwise(study, blob, tmp_path):
    run = cluster.run_cases(None, study, blob, tmp_path / "out", crosscheck=2)
    assert run.crosscheck is not None and run.crosscheck.mismatches == []
    assert len(run.crosscheck.cases) == 2 and set(run.crosscheck.cases) <= set(range(6))
    # seeded: the same cases again
    again = cluster.run_cases(None, study, blob, tmp_path / "again", crosscheck=2)
    assert again.crosscheck.cases == run.crosscheck.cases


def test_a_difference_on_the_fmu_is_found_and_named(study, blob, tmp_path, monkeypatch):
    """An FMU row one ulp off in one leg's peak force, the sample run here (its rows from the study's
    second process go through the same comparison: tests/test_sweep_forked.py)."""
    from sweeps import forked
    real = cluster.run_batch

    def off_by_one_ulp(cases, blob_, record_root=None, engine="kernel"):
        rows = real(cases, blob_, record_root, engine)
        if engine == "fmu":
            import math

            for r in rows:
                r["leg2.peak_force_N"] = math.nextafter(r["leg2.peak_force_N"], math.inf)
        return rows

    monkeypatch.setattr(cluster, "run_batch", off_by_one_ulp)
    monkeypatch.setattr(forked, "can_fork", lambda: False)
    run = cluster.run_cases(None, study, blob, tmp_path / "out", crosscheck=2)
    assert {(case, col) for case, col, _, _ in run.crosscheck.mismatches} == {
        (c, "leg2.peak_force_N") for c in run.crosscheck.cases}
    assert len(run.crosscheck.cases) == 2
