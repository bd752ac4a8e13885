"""``python -m compat``: run the native FMU in every importer that can be installed or built here
and write the compatibility matrix (docs/compatibility.md)."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from compat import expectations, hosts, loop, models, report
from compat.matrix import run_matrix
from compat.toolchain import DEFAULT_CACHE, Cache, progress

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "compatibility.md"

DESCRIPTION = """\
Run the StewartPlatform FMU (native build) in every host that can be installed or built here, each
with infeasible_pose_policy 0, 1, 2 and its default, over one scenario (compat/scenario.py), and
compare the forces with stewart_core; then the FMI 3.0 FMU (fmu/build3.py) in the hosts that load
FMI 3.0 (fmpy, fmusim), the others one row each saying why not; then the closed loop's SSP package
(docs/system.md, compat/loop.py) on the selected engines that load SSP (libcosim, ecos, omsimulator);
then the closed loop's three FMUs (plant, controller, pose source; compat/models.py) on the selected
checkers among fmusim, fmuchecker, vdmcheck2 (and VDMCheck3) and wine, FMI 2.0 and FMI 3.0.

Hosts: fmpy, libcosim (libcosimpy), ecos (ecospy): pip; fmusim (Reference-FMUs + CVODE), fmuchecker
(FMU Compliance Checker + FMI Library), omsimulator: built from source; vdmcheck2: Maven; wine: the
win64 DLL through a small cross-compiled host.  Sources come from /work/.mirror (the fetched GitHub
repositories); tools are built once in the cache directory, with nice and two jobs (the first full
run takes about an hour, mostly OMSimulator).  A host that cannot be had is a row with the reason.
"""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m compat", description=DESCRIPTION,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--hosts", default="pip",
                        help="pip (the pip-installable hosts, default), all, or host names separated by commas")
    parser.add_argument("--cache", type=Path, default=DEFAULT_CACHE,
                        help=f"where the tools are built and the runs kept (default {DEFAULT_CACHE})")
    parser.add_argument("--fmu", type=Path, default=None,
                        help="the FMU to run (default: built from the current sources into the cache)")
    parser.add_argument("--fmu3", type=Path, default=None,
                        help="the FMI 3.0 FMU to run in the hosts that load FMI 3.0 (default: built from the current "
                             "sources into the cache)")
    parser.add_argument("--no-fmi3", action="store_true", help="run the FMI 2.0 FMU only")
    parser.add_argument("--report", type=Path, default=None,
                        help=f"write the matrix there (default with --hosts all: {DOC.relative_to(ROOT)}; "
                             "otherwise none)")
    parser.add_argument("--check", action="store_true",
                        help="exit 1 when a run differs from compat/expected.toml")
    args = parser.parse_args(argv)
    try:
        adapters = hosts.select(args.hosts)
    except ValueError as exc:
        parser.error(str(exc))
    cache = Cache(args.cache)
    fmu = args.fmu
    if fmu is None:
        from fmu.build import build_fmu
        progress("building the native FMU from the current sources")
        fmu = build_fmu(cache.root / "fmu", platforms="all")   # the wine host runs the win64 binary
    elif not fmu.is_file():
        parser.error(f"--fmu {fmu}: no such file")
    else:
        from fmpy import read_model_description
        try:
            read_model_description(str(fmu), validate=False)
        except Exception as exc:        # fmpy raises zip, XML and its own errors alike
            parser.error(f"--fmu {fmu}: not an FMU ({type(exc).__name__}: {exc})")
    fmu = fmu.resolve()
    fmu3 = None if args.no_fmi3 else args.fmu3
    if fmu3 is None and not args.no_fmi3:
        from fmu.build3 import build_fmu3
        progress("building the FMI 3.0 FMU from the current sources")
        fmu3 = build_fmu3(cache.root / "fmu")
    elif fmu3 is not None and not fmu3.is_file():
        parser.error(f"--fmu3 {fmu3}: no such file")
    fmu3 = fmu3.resolve() if fmu3 is not None else None
    reports = run_matrix(adapters, cache, fmu, fmu3)
    expected = expectations.load()
    found = expectations.problems(reports, expected)
    # the closed loop's SSP package on the selected engines that load SSP (compat/loop.py)
    loop_rows = loop.run_loop(cache, [a.NAME for a in adapters])
    found += loop.problems(loop_rows, expected)
    # the closed loop's three FMUs on the checkers (compat/models.py)
    model_rows = []
    if any(a.NAME in models.HOSTS for a in adapters):
        progress("building the plant, controller and pose source FMUs (FMI 2.0 all platforms, FMI 3.0)")
        model_rows = models.run_models(cache, adapters, models.model_fmus(cache, fmi3=False),
                                       None if args.no_fmi3 else models.model_fmus(cache, fmi3=True))
        found += models.problems(model_rows, expected)
    for rep in reports:
        if rep.info is None:
            print(f"{rep.name:12} unavailable: {rep.reason}")
        for r in rep.rows:
            print(f"{r.host:12} {r.policy:10} {report._result(r):28} rows {r.rows} ({r.expected_rows}) "
                  f"dup {r.duplicated_times} force {report._num(r.max_force_rel_diff, '{:.2g}')} {r.message[:80]}")
    for r in loop_rows:
        print(f"{'loop ' + r.engine:16} {r.case:10} {r.result:10} points {r.points} ({r.expected_points}) "
              f"{report._num(r.max_position_error_mm, '{:.3g}')} mm {report._num(r.max_angle_error_deg, '{:.3g}')} deg "
              f"vs libcosim {report._num(r.max_diff_vs_libcosim, '{:.2g}')} {r.message[:60]}")
    for r in model_rows:
        print(f"{r.model:12} {r.host:20} {r.result:12} rows {r.rows} ({r.expected_rows}) "
              f"diff {report._num(r.max_diff, '{:.2g}')} {r.message[:60]}")
    for p in found:
        print(f"differs from compat/expected.toml: {p}")
    out = args.report or (DOC if args.hosts == "all" else None)
    if out is not None:
        command = "python -m compat " + " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
        report.write(out, reports, fmu, command.strip(), found, fmu3, loop_rows, model_rows)
        progress(f"wrote {out}")
    return 1 if args.check and found else 0


if __name__ == "__main__":
    sys.exit(main())
