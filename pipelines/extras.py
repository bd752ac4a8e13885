"""The optional parts of the install (pyproject.toml's extras) and the modules each one provides.

The default install is what `stewart run`, `check`, `replay` and `view` need.  A command that needs
more asks :func:`require_extra` first, so a missing extra is one line naming the pip command, not
an ImportError halfway through a study.  tests/test_packaging.py checks this table against
pyproject.toml.
"""

from __future__ import annotations

import importlib.util

from .errors import UserError

#: extra -> (what it is for, the top-level modules it installs)
EXTRAS: dict[str, tuple[str, tuple[str, ...]]] = {
    "sweep": ("studies on Dask with their plots", ("distributed", "dask", "matplotlib")),
    "cross": ("the win64 and darwin64 binaries, cross-compiled with zig", ("ziglang",)),
    "pythonfmu": ("the pythonfmu build of the FMU", ("pythonfmu",)),
    "system": ("the co-simulation engines of stewart system run", ("libcosimpy", "ecospy")),
}


def missing_modules(extra: str) -> list[str]:
    """The modules of ``extra`` this environment cannot import."""
    missing = []
    for module in EXTRAS[extra][1]:
        try:
            found = importlib.util.find_spec(module) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            missing.append(module)
    return missing


def require_extra(extra: str) -> None:
    """UserError naming the pip command unless every module of ``extra`` is importable (the caller
    prefixes the command's name)."""
    missing = missing_modules(extra)
    if missing:
        purpose = EXTRAS[extra][0]
        raise UserError(f"needs the [{extra}] extra ({purpose}; missing {', '.join(missing)}): "
                        f"pip install -e '.[{extra}]'")
