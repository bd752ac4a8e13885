"""Running the matrix: every selected host, every policy, one :class:`Row` per run.  A host whose
tool cannot be had, or whose adapter fails, is a row saying why, never a crash of the matrix."""

from __future__ import annotations

import platform
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from compat import scenario
from compat.hosts.base import HostInfo, Outcome
from compat.toolchain import Cache, ToolUnavailable, progress


@dataclass
class Row:
    host: str
    version: str
    fmi: str
    os_arch: str
    policy: str                     #: the requested policy label ("0 discard", ..., "default", "n/a")
    step_s: float | None
    result: str                     #: completed | stopped | failed | unavailable | passed (static)
    time_reached_s: float | None
    rows: int | None
    expected_rows: int | None
    duplicated_times: int | None
    infeasible_rows: int | None
    held_rows_wrong: int | None
    status_mismatches: int | None
    max_force_rel_diff: float | None
    policy_seen: str
    message: str
    wall_s: float = 0.0

    @property
    def reached_stop(self) -> bool:
        return self.time_reached_s is not None and self.time_reached_s >= scenario.STOP_S - 1e-9 * scenario.STOP_S - (
            self.step_s or 0) / 2


@dataclass
class HostReport:
    name: str
    info: HostInfo | None
    reason: str                     #: why the host is unavailable ("" when it ran)
    rows: list[Row]
    how: str                        #: how the adapter drives the host (its module docstring)


def os_arch(host: str) -> str:
    here = f"{platform.system()} {platform.machine()}"
    return f"win64 under wine ({here})" if host == "wine" else here


def _fmi_version(fmu: Path) -> str:
    from fmpy import read_model_description
    try:
        return read_model_description(str(fmu), validate=False).fmiVersion
    except Exception:               # an unreadable FMU: every run will say so
        return "?"


def _row(name: str, info: HostInfo, fmi: str, policy: int | None, outcome: Outcome, wall_s: float) -> Row:
    label = scenario.policy_label(policy)
    if outcome.table is None:
        return Row(name, info.version, fmi, os_arch(name), label, info.step_s, "failed", outcome.time_reached_s,
                   None, None, None, None, None, None, None, "?", outcome.message, wall_s)
    ev = scenario.evaluate(outcome.table, info.step_s)
    reached = outcome.time_reached_s if outcome.time_reached_s is not None else ev.time_reached_s
    row = Row(name, info.version, fmi, os_arch(name), label, info.step_s, "", reached, ev.rows, ev.expected_rows,
              ev.duplicated_times, ev.infeasible_rows, ev.held_rows_wrong, ev.status_mismatches,
              ev.max_force_rel_diff, ev.policy_seen, outcome.message, wall_s)
    row.result = "completed" if outcome.host_ok and row.reached_stop else "stopped"
    return row


def report_name(adapter, fmi3: bool) -> str:
    """A host's name in the matrix: ``fmpy``, and ``fmpy (FMI 3.0)`` for its runs of the FMI 3.0 FMU."""
    return f"{getattr(adapter, 'FMI3_NAME', adapter.NAME)} (FMI 3.0)" if fmi3 else adapter.NAME


def run_host(adapter, cache: Cache, fmu: Path, policies=scenario.POLICIES) -> HostReport:
    how = " ".join((adapter.__doc__ or "").split())
    fmi = _fmi_version(fmu)
    name = report_name(adapter, fmi.startswith("3"))
    if fmi.startswith("3") and getattr(adapter, "FMI3", False) is not True:
        reason = getattr(adapter, "FMI3", False) or "does not load FMI 3.0"
        return HostReport(name, None, f"no FMI 3.0: {reason}", [], how)
    progress(f"{name}: preparing")
    try:
        info = adapter.prepare(cache)
    except ToolUnavailable as exc:
        progress(f"{name}: unavailable: {exc}")
        return HostReport(name, None, str(exc), [], how)
    except Exception as exc:        # an adapter bug: reported as the host's row, the matrix goes on
        reason = f"{type(exc).__name__} while preparing: {exc}"
        progress(f"{name}: {reason}\n{traceback.format_exc()}")
        return HostReport(name, None, reason, [], how)
    rows = []
    slug = name.replace(" (FMI 3.0)", "-fmi3")
    for policy in ((None,) if getattr(adapter, "STATIC", False) else policies):
        work = cache.runs(f"{slug}-{scenario.policy_label(policy).replace(' ', '-')}")
        start = time.perf_counter()
        try:
            outcome = adapter.run(info, fmu, policy, work)
        except Exception as exc:
            outcome = Outcome.failed(f"{type(exc).__name__}: {exc}")
            progress(traceback.format_exc())
        wall = time.perf_counter() - start
        if getattr(adapter, "STATIC", False):
            row = Row(name, info.version, fmi, os_arch(name), "n/a", None,
                      "passed" if outcome.host_ok else "failed", None, None, None, None, None, None, None, None,
                      "n/a", outcome.message, wall)
        else:
            row = _row(name, info, fmi, policy, outcome, wall)
        progress(f"{name} policy {row.policy}: {row.result} (t = {row.time_reached_s}, {wall:.1f} s)")
        rows.append(row)
    return HostReport(name, info, "", rows, how)


def run_matrix(adapters, cache: Cache, fmu: Path, fmu3: Path | None = None) -> list[HostReport]:
    """Every host with the FMI 2.0 FMU, then, given ``fmu3``, every host again with the FMI 3.0 FMU
    (a host that does not load FMI 3.0 is one row saying so)."""
    reports = [run_host(a, cache, fmu) for a in adapters]
    if fmu3 is not None:
        reports += [run_host(a, cache, fmu3) for a in adapters]
    return reports
