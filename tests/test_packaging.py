"""What pyproject.toml promises an install: the packages whose internals the code relies on are held
below their next minor release."""

from __future__ import annotations

import tomllib
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement
from packaging.version import Version

REPO = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())

#: used beyond their documented API, or breaking it in minor releases: fmpy (FMU2Slave.dll's typed
#: functions, defaultCallbacks), pythonfmu (FmuBuilder; fmu/shim wraps its 0.7 library), rerun-sdk
#: (blueprint and viewer flags), foxglove-sdk (the MCAP writer's channels)
PINNED_BELOW_NEXT_MINOR = ("fmpy", "pythonfmu", "rerun-sdk", "foxglove-sdk")


def requirements() -> dict[str, list[Requirement]]:
    """{package name: its requirements} over the default dependencies and every extra."""
    project = PYPROJECT["project"]
    found: dict[str, list[Requirement]] = {}
    for text in [*project["dependencies"], *(r for extra in project["optional-dependencies"].values() for r in extra)]:
        req = Requirement(text)
        found.setdefault(req.name.lower(), []).append(req)
    return found


def test_packages_used_beyond_their_api_are_held_below_the_next_minor_release():
    reqs = requirements()
    for name in PINNED_BELOW_NEXT_MINOR:
        assert name in reqs, f"{name} is not a requirement any more: drop it from PINNED_BELOW_NEXT_MINOR"
        installed = Version(metadata.version(name))
        next_minor = Version(f"{installed.major}.{installed.minor + 1}.0")
        for req in reqs[name]:
            assert installed in req.specifier, f"{req}: the installed {name} {installed} is outside it"
            assert next_minor not in req.specifier, f"{req}: admits {next_minor}, which the suite never ran with"
