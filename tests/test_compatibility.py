"""The pip-installable part of the compatibility matrix (compat/, docs/compatibility.md): fmpy,
libcosim and ecos run the native FMU built from the current sources through the shared scenario,
and every run must match compat/expected.toml (reach the stop time or not, forces equal to
stewart_core at the feasible rows, held rows, status, the policy read back).  Also: the evaluation
itself catches wrong forces, broken holds and repeated time stamps, and the pose-source FMU
(tests/c_host/pose_source.c, the input of libcosim, ecos and OMSimulator) moves exactly as the
scenario's Python formula (the input of fmpy and of the table hosts)."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import simulate_fmu
from test_fmu_support import built_fmu

import stewart_core as sc
from compat import expectations, hosts, scenario
from compat.matrix import run_matrix
from compat.pose_source import PARAMETERS, SCENARIO_PARAMETERS, pose_source_fmu
from compat.toolchain import Cache


@pytest.fixture(scope="module")
def pip_reports(tmp_path_factory):
    cache = Cache(tmp_path_factory.mktemp("compat_cache"))
    return run_matrix(hosts.select("pip"), cache, built_fmu("native"))


def test_the_pip_hosts_behave_as_compat_expected_toml_says(pip_reports):
    assert [r.name for r in pip_reports] == ["fmpy", "libcosim", "ecos"]
    problems = expectations.problems(pip_reports, expectations.load())
    assert problems == [], "\n".join(problems)


def test_hold_runs_have_one_row_per_step_and_cross_the_whole_infeasible_segment(pip_reports):
    """With hold (explicit and default) no host repeats a step: one row per communication point, and
    the 328 infeasible points of the scenario are all there, each held."""
    for report in pip_reports:
        for row in report.rows:
            if row.policy in ("2 hold", "default"):
                assert (row.rows, row.duplicated_times) == (row.expected_rows, 0), (report.name, row)
                assert row.infeasible_rows == 328 and row.held_rows_wrong == 0, (report.name, row)


def _core_table(step_s: float) -> dict[str, np.ndarray]:
    """What a perfect host records: the scenario's inputs, and the core's forces held over the
    infeasible points."""
    t, q = scenario.input_rows(step_s)
    r = sc.inverse_dynamics_batch(scenario.params(), q[:, :6], q[:, 6:12], q[:, 12:])
    forces, status = np.array(r.actuator_force_N), np.asarray(r.status).astype(int)
    for i in range(1, len(t)):
        if status[i]:
            forces[i] = forces[i - 1]
    table = {"time": t, scenario.STATUS: status.astype(float), scenario.POLICY_PARAMETER: np.full(len(t), 2.0)}
    table.update({n: q[:, i] for i, n in enumerate(scenario.INPUTS)})
    table.update({n: forces[:, i] for i, n in enumerate(scenario.FORCES)})
    return table


def test_the_evaluation_flags_a_wrong_force_a_broken_hold_and_a_repeated_time():
    step = 0.01
    good = scenario.evaluate(_core_table(step), step)
    assert (good.max_force_rel_diff, good.held_rows_wrong, good.duplicated_times, good.status_mismatches) == \
        (0.0, 0, 0, 0)
    assert good.rows == good.expected_rows == 101 and good.infeasible_rows > 0

    table = _core_table(step)
    feasible = int(np.flatnonzero(table[scenario.STATUS] == 0)[5])
    table[scenario.FORCES[2]][feasible] *= 1 + 1e-9
    assert scenario.evaluate(table, step).max_force_rel_diff == pytest.approx(1e-9, rel=1e-3)

    table = _core_table(step)
    held = int(np.flatnonzero(table[scenario.STATUS] != 0)[3])
    table[scenario.FORCES[0]][held] += 1.0
    assert scenario.evaluate(table, step).held_rows_wrong == 1

    table = {k: np.insert(v, 10, v[10]) for k, v in _core_table(step).items()}
    repeated = scenario.evaluate(table, step)
    assert (repeated.duplicated_times, repeated.rows, repeated.expected_rows) == (1, 102, 101)


def test_the_pose_source_fmu_moves_as_the_scenario_formula(tmp_path):
    """Two implementations of one motion (C for the co-simulation hosts, numpy for the table hosts):
    equal to rounding."""
    fmu = pose_source_fmu(tmp_path)
    result = simulate_fmu(str(fmu), stop_time=scenario.STOP_S, step_size=0.01, output_interval=0.01,
                          start_values=SCENARIO_PARAMETERS, output=list(scenario.INPUTS))
    pose, pose_dot, pose_ddot = scenario.motion(result["time"])
    expected = np.hstack([pose, pose_dot, pose_ddot])
    got = np.column_stack([result[n] for n in scenario.INPUTS])
    np.testing.assert_allclose(got, expected, rtol=1e-13, atol=1e-15)
    assert set(SCENARIO_PARAMETERS) == set(PARAMETERS)
