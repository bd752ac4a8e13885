"""Print the FMU interface:  ``python -m fmu.interface [--markdown]``.

Reads the same table (:mod:`fmu.stewart_platform_interface`) the slave registers and the build
writes into modelDescription.xml.  The interface table in ``docs/fmu.md`` is the output of
``--markdown --collapse``; ``tests/test_docs.py`` fails when it is stale.
"""

from __future__ import annotations

import argparse
import re
import sys

from .stewart_platform_interface import variables


def _collapse(vs):
    """Merge runs of variables that differ only in a leg index into one row, e.g.
    ``leg[1..6].lower.mass``, so the docs table stays readable (174 parameters)."""
    rows: dict[str, tuple[str, object, str]] = {}
    for v in vs:
        pattern = re.sub(r"\[\d\]", "[i]", v.name)
        desc = re.sub(r"\b(leg |b_|p_|u_)\d", lambda m: m.group(1) + "i", v.description)
        rows.setdefault(pattern, (pattern, v, desc))      # first leg's row stands for all six
    return list(rows.values())


def markdown_table(collapse: bool = False) -> str:
    """The interface as a markdown table: name, causality, variability, type, unit, start, meaning."""
    lines = ["| name | causality | variability | type | unit | start | meaning |", "|---|---|---|---|---|---|---|"]
    vs = variables()
    rows = _collapse(vs) if collapse else [(v.name, v, v.description) for v in vs]
    for name, v, desc in rows:
        start = "" if v.start is None else (str(v.start).lower() if isinstance(v.start, bool) else f"{v.start:g}")
        if collapse and "[i]" in name:
            name = name.replace("[i]", "[1..6]")
            start = "" if v.causality != "input" else start
            start = "per leg" if v.causality == "parameter" else start
        lines.append(f"| `{name}` | {v.causality} | {v.variability} | {v.type} | {v.unit or ''} | {start} | {desc} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fmu.interface", description=__doc__.splitlines()[0])
    parser.add_argument("--markdown", action="store_true", help="markdown table (default: plain list)")
    parser.add_argument("--collapse", action="store_true",
                        help="one row per per-leg group (leg[1..6]) instead of one per variable")
    args = parser.parse_args(argv)
    if args.markdown:
        sys.stdout.write(markdown_table(collapse=args.collapse))
    else:
        for vr, v in enumerate(variables()):
            print(f"{vr:4d} {v.name:40s} {v.causality:9s} {v.variability:10s} {v.type:11s} {v.unit or '':10s} "
                  f"{v.description}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
