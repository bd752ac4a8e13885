"""Sweep files: expansion into cases, seeded sampling, and one-line errors for every bad factor
(through the real command, in a subprocess: exit 2, no traceback, the field and value named)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import stewart_core as sc
from sweeps.design import SweepError, load_study

REPO = Path(__file__).resolve().parents[1]

BASE = """
[study]
name = "t"
step_size = 0.002
{study}
[trajectory]
type = "p2p"
move = 0.2
hold = 0.0
[factors]
{factors}
"""


def write(tmp_path: Path, factors: str, study: str = "", name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(BASE.format(study=study, factors=factors)))
    return path


def test_full_factorial_expands_every_combination(tmp_path):
    path = write(tmp_path, '"platform.mass" = [20.0, 40.0]\n'
                           '"friction.prismatic" = { from = 0.0, to = 100.0, num = 3 }\n'
                           '"variant" = ["full", "no_spin"]\n')
    study = load_study(path)
    assert len(study.cases) == 2 * 3 * 2
    combos = {(c.factors["platform.mass"], c.factors["friction.prismatic"], c.variant) for c in study.cases}
    assert combos == {(m, f, v) for m in (20.0, 40.0) for f in (0.0, 50.0, 100.0) for v in ("full", "no_spin")}
    case = next(c for c in study.cases if c.factors == {"platform.mass": 40.0, "friction.prismatic": 50.0,
                                                        "variant": "no_spin"})
    assert case.params["platform.mass"] == 40.0 and case.params["friction.prismatic"] == 50.0
    # untouched parameters keep the base platform's values
    ref = sc.flatten_params(sc.builtin_params("reference"))
    assert case.params["leg[3].upper.mass"] == ref["leg[3].upper.mass"]
    assert len({c.case_id for c in study.cases}) == len(study.cases)
    assert [c.case_id for c in load_study(path).cases] == [c.case_id for c in study.cases]   # stable: resume key


def test_step_range_wildcard_legs_and_trajectory_factor(tmp_path):
    path = write(tmp_path, '"leg[*].lower.mass" = { from = 1.0, to = 2.0, step = 0.5 }\n'
                           '"trajectory.move" = [0.1, 0.3]\n')
    study = load_study(path)
    assert sorted({c.factors["leg[*].lower.mass"] for c in study.cases}) == [1.0, 1.5, 2.0]
    c = next(c for c in study.cases if c.factors["leg[*].lower.mass"] == 1.5 and c.factors["trajectory.move"] == 0.3)
    assert all(c.params[f"leg[{i}].lower.mass"] == 1.5 for i in range(1, 7))
    assert c.trajectory.duration_s == pytest.approx(0.3) and c.n_steps == 150


def test_a_list_valued_trajectory_factor_builds_each_cases_trajectory(tmp_path):
    """A pose as a factor level (a list: the trajectory cache's key must still be hashable)."""
    path = write(tmp_path, '"trajectory.end" = [[0.0, 0.0, 0.85, 0.0, 0.0, 0.0], [0.0, 0.0, 1.2, 0.0, 0.0, 0.0]]\n')
    study = load_study(path)
    ends = [c.trajectory.sample(np.array([c.trajectory.duration_s]))[0][0, 2] for c in study.cases]
    assert ends == pytest.approx([0.85, 1.2]) and all(c.n_steps == 100 for c in study.cases)


def test_sampled_design_is_seeded_and_within_bounds(tmp_path):
    factors = '"platform.mass" = { uniform = [20.0, 80.0] }\n"variant" = ["full", "massless_legs"]\n'
    a = load_study(write(tmp_path, factors, 'design = "sampled"\nsamples = 12\nseed = 3', "a.toml"))
    b = load_study(write(tmp_path, factors, 'design = "sampled"\nsamples = 12\nseed = 3', "b.toml"))
    c = load_study(write(tmp_path, factors, 'design = "sampled"\nsamples = 12\nseed = 4', "c.toml"))
    masses = [x.factors["platform.mass"] for x in a.cases]
    assert len(masses) == 12 and all(20.0 <= m <= 80.0 for m in masses) and len(set(masses)) == 12
    assert masses == [x.factors["platform.mass"] for x in b.cases]
    assert masses != [x.factors["platform.mass"] for x in c.cases]
    assert {x.variant for x in a.cases} == {"full", "massless_legs"}


def test_random_levels_in_a_full_factorial(tmp_path):
    study = load_study(write(tmp_path, '"platform.com.z" = { normal = [0.05, 0.01], count = 4 }', "seed = 11"))
    values = [c.factors["platform.com.z"] for c in study.cases]
    # each factor its own stream: seeded by the study's seed and the first 8 bytes of the name's SHA-256
    import hashlib

    key = int.from_bytes(hashlib.sha256(b"platform.com.z").digest()[:8], "little")
    expected = np.random.default_rng([11, key]).normal(0.05, 0.01, 4)
    assert values == pytest.approx(expected, rel=0, abs=0)


@pytest.mark.parametrize(("factors", "study", "needle"), [
    ('"platform.masss" = [1.0]', "", "'platform.masss'"),
    ('"platform.mass" = [20.0, -5.0]', "", "invalid parameter platform.mass = -5.0"),
    ('"stroke.max_length" = [0.5]', "", "stroke.max_length"),
    ('"friction.prismatic" = { from = 10.0, to = 10.0, num = 3 }', "", "empty range"),
    ('"friction.prismatic" = { from = 10.0, to = 0.0, step = 1.0 }', "", "empty range"),
    ('"platform.mass" = []', "", "platform.mass = []"),
    ('"platform.mass" = { uniform = [80.0, 20.0], count = 2 }', "", "empty range"),
    ('"platform.mass" = [20.0]', "seed = -1", "study.seed = -1"),
    ('"platform.mass" = [20.0]', 'seed = "abc"', "study.seed = 'abc'"),
    ('"variant" = ["full", "fast"]', "", "unknown variant 'fast'"),
    ('"trajectory.speed" = [1.0]', "", "unknown option 'speed'"),
    ('"trajectory.move" = [0.0]', "", "move must be > 0"),
    ('"platform.mass" = [20.0]', 'design = "sampled"', "study.samples = None"),
    ('"platform.mass" = [20.0', "", "not valid TOML"),
])
def test_bad_sweep_file_is_one_line_exit_2(tmp_path, factors, study, needle):
    path = write(tmp_path, factors, study)
    with pytest.raises(SweepError):
        load_study(path)
    proc = subprocess.run([sys.executable, "-m", "sweeps", str(path), "--dry-run"], cwd=REPO, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("stewart-sweep: error: "), proc.stderr
    assert needle in lines[0]
    assert proc.stdout == ""


def test_bad_workspace_file_and_missing_file_are_one_line(tmp_path):
    ws = tmp_path / "w.toml"
    ws.write_text('[workspace]\n[workspace.grid]\nx = { from = 0.1, to = -0.1, num = 5 }\n')
    missing = tmp_path / "none.toml"
    for args, needle in ((["--workspace", str(ws)], "grid.x: empty range"), ([str(missing)], "no such sweep file")):
        proc = subprocess.run([sys.executable, "-m", "sweeps", *args, "--dry-run"], cwd=REPO, capture_output=True,
                              text=True, timeout=120)
        assert proc.returncode == 2 and "Traceback" not in proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1 and needle in proc.stderr, proc.stderr


def test_sweep_file_that_is_not_utf8_is_one_line(tmp_path):
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(b'[study]\nname = "\xff\xfe"\n')
    proc = subprocess.run([sys.executable, "-m", "sweeps", str(bad), "--dry-run"], cwd=REPO, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "not UTF-8" in proc.stderr, proc.stderr


def test_examples_are_valid():
    study = load_study(REPO / "examples" / "sweep_payload.toml")
    assert len(study.cases) == 36 and all(c.n_steps > 0 for c in study.cases)
    from sweeps.workspace import load_workspace

    assert load_workspace(REPO / "examples" / "workspace_reference.toml").n_poses == 61 * 61 * 5 * 5


def test_help_explains_the_command():
    proc = subprocess.run([sys.executable, "-m", "sweeps", "--help"], cwd=REPO, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0
    for word in ("--scheduler", "--workspace", "--workers", "resume", "docs/sweeps.md"):
        assert word in proc.stdout
