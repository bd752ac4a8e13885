"""One adapter module per host.  Each has ``NAME``, ``PIP`` (installable with pip, so CI runs it),
``prepare(cache) -> HostInfo`` (install or build the tool, or raise ToolUnavailable with the reason)
and ``run(info, fmu, policy, work) -> Outcome``; ``STATIC = True`` marks a checker that runs nothing
(one row, no policy)."""

from __future__ import annotations

import importlib

#: the matrix's hosts, in the report's order: module names under compat.hosts
MODULES = ("fmpy_host", "libcosim_host", "ecos_host", "fmusim_host", "fmuchecker_host", "vdmcheck_host",
           "omsimulator_host", "wine_host")


def load(module: str):
    return importlib.import_module(f"compat.hosts.{module}")


def all_hosts() -> dict:
    """name -> adapter module."""
    hosts = {}
    for m in MODULES:
        adapter = load(m)
        hosts[adapter.NAME] = adapter
    return hosts


def select(spec: str) -> list:
    """``pip``, ``all`` or a comma-separated list of host names -> adapter modules (ValueError names
    an unknown one)."""
    hosts = all_hosts()
    if spec == "all":
        return list(hosts.values())
    if spec == "pip":
        return [h for h in hosts.values() if h.PIP]
    chosen = []
    for name in (s.strip() for s in spec.split(",") if s.strip()):
        if name not in hosts:
            raise ValueError(f"unknown host {name!r}: choose from pip, all, {', '.join(hosts)}")
        chosen.append(hosts[name])
    return chosen
