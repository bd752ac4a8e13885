"""The committed expectation (compat/expected.toml) and the comparison that makes a change of
behaviour a failure: per host and policy whether the run reaches the stop time, and for every run
with rows the invariants (forces within the tolerance of stewart_core at the feasible rows, held
rows equal to the last valid ones, status equal to the core's, the policy read back)."""

from __future__ import annotations

import tomllib
from pathlib import Path

from compat.matrix import HostReport, Row

EXPECTED = Path(__file__).with_name("expected.toml")


def load(path: Path = EXPECTED) -> dict:
    with open(path, "rb") as f:
        return tomllib.load(f)


def _policy_key(row: Row) -> str:
    return row.policy.split()[0]            # "0 discard" -> "0", "default" -> "default"


def problems(reports: list[HostReport], expected: dict) -> list[str]:
    """Every difference between the runs and the expectation, one sentence each (empty: as expected)."""
    out = []
    for report in reports:
        want = expected.get("reaches_stop", {}).get(report.name)
        if want is None:
            out.append(f"{report.name}: no expectation in compat/expected.toml")
            continue
        if report.info is None:
            if not want.get("unavailable", False):      # expected for a host without FMI 3.0
                out.append(f"{report.name}: unavailable: {report.reason}")
            continue
        tol = expected.get("force_rel_tol", {}).get(report.name, expected["force_rel_tol"]["default"])
        for row in report.rows:
            key = _policy_key(row)
            where = f"{report.name} policy {row.policy}"
            if row.policy == "n/a":                      # a static check: it passes or not
                if (row.result == "passed") != want.get(key, True):
                    out.append(f"{where}: {row.result} ({row.message})")
                continue
            must_reach = want.get(key)
            if must_reach is None:
                out.append(f"{where}: no expectation")
            elif must_reach and not (row.result == "completed"):
                out.append(f"{where}: {row.result} at t = {row.time_reached_s} ({row.message}); expected to "
                           "reach the stop time")
            elif not must_reach and row.result == "completed":
                out.append(f"{where}: now reaches the stop time (expected to stop): update compat/expected.toml "
                           "if that is meant")
            if row.rows is None:
                continue
            if row.max_force_rel_diff is None or row.max_force_rel_diff > tol:
                out.append(f"{where}: max relative force difference {row.max_force_rel_diff} > {tol}")
            if row.held_rows_wrong:
                out.append(f"{where}: {row.held_rows_wrong} infeasible rows do not hold the last valid forces")
            if row.status_mismatches:
                out.append(f"{where}: {row.status_mismatches} rows with a status other than stewart_core's")
            seen = str(expected["default_policy"]) if key == "default" else key
            if row.policy_seen != seen:
                out.append(f"{where}: the FMU read back infeasible_pose_policy = {row.policy_seen}, expected {seen}")
            if row.result == "completed" and not row.infeasible_rows:
                out.append(f"{where}: completed without crossing an infeasible step")
    return out
