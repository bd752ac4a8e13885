"""Designs a designer uses: a Latin hypercube stratifies every factor, a scrambled Sobol' sequence is
balanced and extends without redrawing, and a study extended with more samples or more levels runs
only the new cases (the finished ones are kept)."""

from __future__ import annotations

import textwrap
from collections import Counter
from pathlib import Path

import numpy as np

from sweeps.cluster import run_cases
from sweeps.design import load_study

STUDY = """
[study]
name = "qmc"
step_size = 0.005
design = "{design}"
samples = {n}
seed = 4
[trajectory]
type = "p2p"
move = 0.1
hold = 0.0
[factors]
"platform.mass" = {{ uniform = [20.0, 80.0] }}
"friction.prismatic" = {{ loguniform = [1.0, 100.0] }}
"variant" = ["full", "no_spin", "massless_legs"]
"""


def study(tmp_path: Path, design: str, n: int, name: str = "s.toml", factors: str | None = None):
    text = textwrap.dedent(STUDY.format(design=design, n=n))
    if factors is not None:
        text = text[:text.index("[factors]")] + "[factors]\n" + factors
    path = tmp_path / name
    path.write_text(text)
    return load_study(path)


def strata(values, lo, hi, n, log=False):
    x = np.log(values) if log else np.asarray(values)
    lo, hi = (np.log(lo), np.log(hi)) if log else (lo, hi)
    return np.floor((x - lo) / (hi - lo) * n).astype(int)


def test_latin_hypercube_puts_one_case_in_every_stratum_of_every_factor(tmp_path):
    s = study(tmp_path, "latin_hypercube", 21)
    mass = [c.factors["platform.mass"] for c in s.cases]
    friction = [c.factors["friction.prismatic"] for c in s.cases]
    assert sorted(strata(mass, 20.0, 80.0, 21)) == list(range(21))
    assert sorted(strata(friction, 1.0, 100.0, 21, log=True)) == list(range(21))
    assert Counter(c.factors["variant"] for c in s.cases) == {"full": 7, "no_spin": 7, "massless_legs": 7}
    again = study(tmp_path, "latin_hypercube", 21, "again.toml")
    assert [c.case_id for c in again.cases] == [c.case_id for c in s.cases]           # seeded


def test_sobol_is_balanced_and_a_larger_study_starts_with_the_same_cases(tmp_path):
    small, large = study(tmp_path, "sobol", 16, "a.toml"), study(tmp_path, "sobol", 32, "b.toml")
    for n, s in ((16, small), (32, large)):
        mass = [c.factors["platform.mass"] for c in s.cases]
        assert sorted(strata(mass, 20.0, 80.0, n)) == list(range(n))   # a (0, m, 1)-net in each factor
    assert [c.case_id for c in large.cases[:16]] == [c.case_id for c in small.cases]
    assert [c.factors for c in large.cases[:16]] == [c.factors for c in small.cases]


def test_random_designs_extend_factor_by_factor(tmp_path):
    small, large = study(tmp_path, "sampled", 5, "a.toml"), study(tmp_path, "sampled", 9, "b.toml")
    assert [c.factors for c in large.cases[:5]] == [c.factors for c in small.cases]
    for name in ("platform.mass", "friction.prismatic"):
        assert len({c.factors[name] for c in large.cases}) == 9


def test_an_extended_study_runs_only_the_new_cases(tmp_path):
    out = tmp_path / "out"
    first = run_cases(None, study(tmp_path, "sobol", 8, "s.toml"), None, out)
    assert first.evaluated == 8 and first.failed == 0
    more = run_cases(None, study(tmp_path, "sobol", 12, "s.toml"), None, out)   # the same file, edited
    assert more.skipped == 8 and more.evaluated == 4 and len(more.rows) == 12
    levels = '"platform.mass" = [30.0, 60.0]\n"variant" = ["full", "no_spin"]\n'
    ff = tmp_path / "ff"
    base = study(tmp_path, "sobol", 1, "f.toml", factors=levels)
    text = (tmp_path / "f.toml").read_text().replace('design = "sobol"\nsamples = 1\n', "")
    (tmp_path / "f.toml").write_text(text)
    del base
    run_cases(None, load_study(tmp_path / "f.toml"), None, ff)
    (tmp_path / "f.toml").write_text(text.replace("[30.0, 60.0]", "[30.0, 60.0, 90.0]"))
    extended = run_cases(None, load_study(tmp_path / "f.toml"), None, ff)
    assert extended.skipped == 4 and extended.evaluated == 2                   # only the new level's cases
