"""The closed loop in the compatibility matrix (compat/loop.py): the pip engines run the SSP package as
compat/expected.toml's [closed_loop] says, and a row that breaks a bound is named."""

from __future__ import annotations

import dataclasses
import shutil

import pytest
from model_fmu_support import session_fmu_dir

from compat import expectations, loop
from compat.toolchain import Cache
from systems.build import ensure_fmus


@pytest.fixture(scope="module")
def rows(tmp_path_factory):
    cache = Cache(tmp_path_factory.mktemp("compat-cache"))
    # the session's FMUs (built once, shared with the test_system_* modules) seed the loop's folder, which
    # run_loop's staleness check (systems.build.ensure_fmus) then reuses instead of building them again
    (cache.root / "loop").mkdir()
    for fmu in ensure_fmus(log=lambda m: None, out_dir=session_fmu_dir()).values():
        shutil.copyfile(fmu, cache.root / "loop" / fmu.name)
    return loop.run_loop(cache, ["libcosim", "ecos"])


def test_the_pip_engines_run_the_loop_as_expected(rows):
    assert [(r.engine, r.case) for r in rows] == [(e, c) for e in ("libcosim", "ecos") for c in loop.CASES]
    assert loop.problems(rows, expectations.load()) == []
    for r in rows:
        assert r.result == "completed" and r.points == r.expected_points
        assert r.max_diff_vs_libcosim is not None          # compared with libcosim's run of the same case
        assert 0.0 < r.max_position_error_mm and 0.0 < r.max_angle_error_deg   # a delayed loop never tracks exactly
    by = {(r.engine, r.case): r for r in rows}
    for case in loop.CASES:                                # the same loop on both: the same errors
        a, b = by[("libcosim", case)], by[("ecos", case)]
        assert abs(a.max_position_error_mm - b.max_position_error_mm) < 1e-5
        assert a.max_diff_vs_libcosim == 0.0 and b.max_diff_vs_libcosim > 0.0
    table = "\n".join(loop.table(rows))
    assert table.count("| completed |") == 4


def test_a_row_out_of_bounds_is_named(rows):
    expected = expectations.load()
    ecos_sine = next(r for r in rows if r.engine == "ecos" and r.case == "sine 1 Hz")
    bad = [dataclasses.replace(ecos_sine, max_position_error_mm=1.5),
           dataclasses.replace(ecos_sine, max_diff_vs_libcosim=1e-6),
           dataclasses.replace(ecos_sine, result="stopped", points=10),
           dataclasses.replace(ecos_sine, engine="cosim")]
    found = loop.problems(bad, expected)
    assert len(found) == 4
    assert "tracks to 1.5000 mm" in found[0] and "differs from libcosim by 1e-06" in found[1]
    assert "stopped, 10 points of 4001" in found[2] and "no expectation" in found[3]
