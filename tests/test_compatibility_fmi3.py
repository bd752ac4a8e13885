"""The FMI 3.0 FMU in the compatibility matrix (compat/fmi3.py, docs/compatibility.md): the
pip-installable hosts run it through the same scenario and evaluation as the FMI 2.0 FMU and must
match compat/expected.toml -- fmpy's FMU3Slave reaches the stop time except at a discard (where,
unlike its FMI 2.0 loop, it raises), with forces equal to stewart_core; a host that does not load
FMI 3.0 or its arrays is one row saying why."""

from __future__ import annotations

import pytest

from compat import expectations, hosts
from compat.matrix import run_host
from compat.toolchain import Cache
from fmu.build3 import build_fmu3


@pytest.fixture(scope="module")
def fmi3_reports(tmp_path_factory):
    root = tmp_path_factory.mktemp("compat3")
    fmu3 = build_fmu3(root / "fmu")
    return [run_host(a, Cache(root / "cache"), fmu3) for a in hosts.select("pip")]


def test_the_pip_hosts_run_the_fmi3_fmu_as_compat_expected_toml_says(fmi3_reports):
    assert [r.name for r in fmi3_reports] == ["fmpy (FMI 3.0)", "libcosim (FMI 3.0)", "ecos (FMI 3.0)"]
    problems = expectations.problems(fmi3_reports, expectations.load())
    assert problems == [], "\n".join(problems)
    fmpy = fmi3_reports[0]
    assert [r.fmi for r in fmpy.rows] == ["3.0"] * 4
    hold = next(r for r in fmpy.rows if r.policy == "2 hold")
    assert (hold.rows, hold.duplicated_times, hold.infeasible_rows, hold.held_rows_wrong) == (1001, 0, 328, 0)
    assert hold.max_force_rel_diff is not None and hold.max_force_rel_diff <= 1e-12
    assert all(r.info is None and r.reason.startswith("no FMI 3.0") for r in fmi3_reports[1:])
