"""Install size of each set of requirements in pyproject.toml: the default install, each extra, [test].

    python benchmarks/bench_install.py [PYPROJECT]      # e.g. <(git show REV:pyproject.toml)

Resolves each set's requirements through the distributions installed in this environment (every
one is, after `pip install -e ".[test]"`: the closure over their own requirements, markers
evaluated) and sums the sizes their RECORD files list.  Prints, per set, the number of packages and
their size on disk, and what the set adds to the default install.  The project itself is left out
(its own size is the same in every set).
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from importlib import metadata
from pathlib import Path

from packaging.markers import default_environment
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

REPO = Path(__file__).resolve().parents[1]


def closure(requirements: list[str], project: str) -> dict[str, int]:
    """{distribution: bytes} of every distribution the requirements pull in, transitively."""
    env = default_environment()
    found: dict[str, int] = {}
    todo = [(Requirement(r), "") for r in requirements]
    while todo:
        req, extra = todo.pop()
        if req.marker is not None and not req.marker.evaluate({**env, "extra": extra}):
            continue
        name = canonicalize_name(req.name)
        if name == project:   # the project's own extras: their requirements, not the project
            for r in own_extras(req.extras):
                todo.append((Requirement(r), ""))
            continue
        try:
            dist = metadata.distribution(req.name)
        except metadata.PackageNotFoundError:
            print(f"not installed here: {req.name}", file=sys.stderr)
            continue
        for wanted in ("", *sorted(req.extras)):
            key = name if not wanted else f"{name}[{wanted}]"
            if key in found:
                continue
            found[key] = 0 if wanted else sum((f.size or 0) for f in (dist.files or ()))
            todo += [(Requirement(r), wanted) for r in (dist.requires or ())]
    return {k: v for k, v in found.items() if "[" not in k}


_PYPROJECT: dict = {}


def own_extras(extras: set[str]) -> list[str]:
    optional = _PYPROJECT["project"].get("optional-dependencies", {})
    return [r for e in sorted(extras) for r in optional.get(e, [])]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pyproject", nargs="?", default=str(REPO / "pyproject.toml"))
    args = parser.parse_args(argv)
    _PYPROJECT.update(tomllib.loads(Path(args.pyproject).read_text()))
    project = canonicalize_name(_PYPROJECT["project"]["name"])
    sets = {"default": _PYPROJECT["project"]["dependencies"]}
    for extra, reqs in _PYPROJECT["project"].get("optional-dependencies", {}).items():
        sets[f"default + [{extra}]"] = [*sets["default"], *reqs]
    base = closure(sets["default"], project)
    print(f"{'set':<28} {'packages':>8} {'MB':>8}  {'adds to default':>15}")
    for label, reqs in sets.items():
        dists = closure(reqs, project)
        extra_mb = sum(v for k, v in dists.items() if k not in base) / 1e6
        print(f"{label:<28} {len(dists):>8} {sum(dists.values()) / 1e6:>8.0f}  {extra_mb:>12.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
