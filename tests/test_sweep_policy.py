"""A study chooses the FMU's infeasible-pose policy (``[study] infeasible_pose_policy``): each case runs
with it, its table records it, and the metrics leave out the steps without valid outputs whatever the
policy; a bad policy and a trajectory with parameter changes are refused before anything runs."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

import stewart_core as sc
from sweeps import results
from sweeps.case import FmuBlob, run_case
from sweeps.design import SweepError, load_study

#: A move beyond the stroke's upper end (the legs are longer than 1.05 m for its last part).
OUT_OF_STROKE = """
[study]
step_size = 0.002
{policy}
[trajectory]
type = "p2p"
end = [0.0, 0.0, 1.2, 0.0, 0.0, 0.0]
move = 0.2
hold = 0.0
[factors]
"platform.mass" = [50.0]
"""
#: What fmi2DoStep returns for an infeasible step under each policy (fmi2OK 0, fmi2Warning 1, fmi2Discard 2).
INFEASIBLE_FMI_STATUS = {"discard": 2, "warning": 1, "hold": 0}


@pytest.fixture(scope="module")
def blob() -> FmuBlob:
    from pipelines.runner import ensure_fmu

    return FmuBlob.read(ensure_fmu(None, lambda m: None))


def _study(tmp_path: Path, policy_line: str):
    path = tmp_path / "study.toml"
    path.write_text(textwrap.dedent(OUT_OF_STROKE.format(policy=policy_line)))
    return load_study(path)


@pytest.mark.parametrize("policy", list(INFEASIBLE_FMI_STATUS))
def test_each_policy_gives_the_same_metrics_of_the_feasible_steps_and_the_table_names_it(policy, blob, tmp_path):
    study = _study(tmp_path, f'infeasible_pose_policy = "{policy}"')
    (case,) = study.cases
    row = run_case(case, blob)
    assert row["ok"], row["error"]
    assert row["infeasible_pose_policy"] == policy
    t = np.arange(case.n_steps) * case.step_size_s
    pose, dot, ddot = case.trajectory.sample(t)
    r = sc.inverse_dynamics_batch(sc.unflatten_params(case.params), pose, dot, ddot)
    feasible = r.status == 0
    assert 0 < feasible.sum() < case.n_steps
    assert row["discarded_steps"] == case.n_steps - feasible.sum() and row["valid_steps"] == feasible.sum()
    np.testing.assert_allclose([row[f"leg{i + 1}.peak_force_N"] for i in range(6)],
                               np.abs(r.actuator_force_N[feasible]).max(0), rtol=1e-9)
    columns, cells = results.table_rows(study, [row])
    assert "infeasible_pose_policy" in columns and cells[0]["infeasible_pose_policy"] == policy
    out = tmp_path / "out"
    out.mkdir()
    results.write_parquet(study, [row], out / "results.parquet")
    assert results.read_parquet(out / "results.parquet")[0]["infeasible_pose_policy"] == policy


def test_the_policy_reaches_the_fmu(blob, tmp_path):
    """The case's FMU session steps with the study's policy: the doStep statuses say so."""
    from sweeps.case import worker_fmu

    for policy, fmi in INFEASIBLE_FMI_STATUS.items():
        (case,) = _study(tmp_path, f'infeasible_pose_policy = "{policy}"').cases
        fmu = worker_fmu(blob)
        captured = []
        real = fmu.session.step_batch

        def spy(first, t, inputs, outputs, status, fmi_status, stop=None, _real=real, _out=captured):
            k = _real(first, t, inputs, outputs, status, fmi_status, stop)
            _out.append(fmi_status[:k].copy())
            return k

        fmu.session.step_batch = spy
        try:
            fmu.simulate(case)
        finally:
            del fmu.session.step_batch
        got = np.concatenate(captured)
        assert set(np.unique(got).tolist()) == {0, fmi}, (policy, np.unique(got))


def test_the_default_policy_is_the_fmus_and_enters_the_case_id(tmp_path):
    from fmu import stewart_platform_interface as interface

    default = _study(tmp_path, "")
    named = _study(tmp_path, f'infeasible_pose_policy = "{interface.POLICIES[interface.DEFAULT_POLICY][0]}"')
    other = _study(tmp_path, 'infeasible_pose_policy = "discard"' if interface.DEFAULT_POLICY != 0
                   else 'infeasible_pose_policy = "hold"')
    assert default.cases[0].policy == interface.DEFAULT_POLICY
    assert default.cases[0].case_id == named.cases[0].case_id != other.cases[0].case_id


def test_a_bad_policy_is_refused_naming_the_key(tmp_path):
    with pytest.raises(SweepError, match=r"study\.infeasible_pose_policy: 'stop' is no infeasible_pose_policy"):
        _study(tmp_path, 'infeasible_pose_policy = "stop"')


def test_a_trajectory_with_parameter_changes_is_refused(tmp_path):
    traj = tmp_path / "changing.toml"
    traj.write_text('type = "p2p"\n[[set]]\nt = 0.5\nname = "platform.mass"\nvalue = 90\n')
    path = tmp_path / "study.toml"
    path.write_text(f'[trajectory]\nspec = "{traj.name}"\n[factors]\n"platform.mass" = [50.0]\n')
    with pytest.raises(SweepError, match=r"changing.toml: parameter changes during a run \(\[\[set\]\]\) are for "):
        load_study(path)


def test_the_violation_line_counts_one_case_in_the_singular():
    row = {"case": 4, "stroke_margin_m": -0.0123, "status_flags": int(sc.Status.STROKE_LIMIT),
           "violating_steps": 7, "steps": 100, "first_violation_s": 0.5}
    one = results.violation_line([row])
    assert one.startswith("1 case violates the limits (stroke limit): worst stroke margin -0.0123 m (case 4, "
                          "7 of 100 steps, first at t = 0.5 s)")
    assert results.violation_line([row, {**row, "case": 5}]).startswith("2 cases violate the limits")
