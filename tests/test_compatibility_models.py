"""The closed loop's three FMUs in the compatibility matrix (compat/models.py, docs/compatibility.md): the
references each host's run is compared with catch a wrong output, and the comparison a stop, a short run,
a failed static check and a host without an expectation.

The host runs themselves (fmusim in FMI 2.0 and 3.0, the FMU Compliance Checker, VDMCheck2/3, wine) need
tools built from fetched sources, which a CI machine cannot fetch: they run in the full matrix,
`python -m compat --hosts all --check`, whose result docs/compatibility.md records -- not here, where
they could only skip."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from compat import expectations, models


def _table(case: models.Case, outputs: np.ndarray) -> dict[str, np.ndarray]:
    t = case.times()
    table = {"time": t, **{n: case.signal(t)[:, i] for i, n in enumerate(case.inputs)}}
    table.update({n: outputs[:, i] for i, n in enumerate(case.outputs)})
    return table


def test_the_controller_reference_is_the_pd_law_and_catches_a_wrong_gain():
    case = models.CASES["controller"]
    u = case.signal(case.times())
    ff, lref, rref, length, rate = (u[:, 6 * k:6 * k + 6] for k in range(5))
    feedback = 1e5 * (lref - length) + 2e3 * (rref - rate)          # docs/plant.md, the default gains
    assert models.max_diff(case, _table(case, np.hstack([ff + feedback, feedback])), None) < 1e-9
    wrong = 1e5 * (lref - length) + 2.1e3 * (rref - rate)
    assert models.max_diff(case, _table(case, np.hstack([ff + wrong, wrong])), None) > 0.5      # 0.94 N


def test_the_pose_source_reference_is_the_default_move():
    case = models.CASES["pose_source"]
    t = case.times()
    home_z = 0.75
    got = models._pose_source_reference(t)
    assert got[0, 2] == pytest.approx(home_z) and got[-1, 0] == pytest.approx(0.05)      # p2p.end.x
    late = _table(case, models._pose_source_reference(t + 1e-3))
    assert models.max_diff(case, late, None) > 1e-5


def test_the_plant_is_compared_at_equal_time_stamps():
    case = models.CASES["plant"]
    t = case.times()
    out = np.outer(t, np.arange(1, len(case.outputs) + 1))
    base = {"time": t, **{n: out[:, i] for i, n in enumerate(case.outputs)}}
    shifted = _table(case, out)
    shifted["time"] = t + 1e-12                             # the same instants, written by another host
    assert models.max_diff(case, shifted, base) == 0.0
    off = _table(case, out + 1e-9 * (t[:, None] > 0.5))
    assert models.max_diff(case, off, base) == pytest.approx(1e-9)
    assert models.max_diff(case, _table(case, out), None) is None


def test_the_comparison_flags_a_stop_a_short_run_a_failed_check_and_an_unknown_host():
    expected = expectations.load()
    good = models.ModelRow("plant", "fmusim", "v", "2.0", "Linux", 0.01, "completed", 1.0, 101, 101, 1e-13, "")
    assert models.problems([good], expected) == []
    cases = {
        "stopped": dataclasses.replace(good, result="stopped", time_reached_s=0.5, message="status not 0"),
        "short": dataclasses.replace(good, rows=100),
        "far": dataclasses.replace(good, max_diff=1e-6),
        "static": dataclasses.replace(good, host="vdmcheck2", step_s=None, result="failed", rows=None,
                                      message="Errors found."),
        "unknown": dataclasses.replace(good, host="somehost"),
        "unavailable": dataclasses.replace(good, host="fmusim (FMI 3.0)", result="unavailable"),
    }
    for label, row in cases.items():
        assert len(models.problems([row], expected)) == 1, label
