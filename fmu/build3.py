"""Build the FMI 3.0 FMU:  ``python -m fmu.build3 [--all-platforms] [--out-dir DIR] [--check]``
(also ``python -m fmu.build --fmi3``).

``fmu/build/StewartPlatform-fmi3.fmu``: the FMI 3.0 framework (``fmu/native/fmu_framework3.c``)
over the same model (``stewart_model.c``) and kernel as the FMI 2.0 FMU, its modelDescription from
the same interface table (:mod:`fmu.model_description3`), binaries in FMI 3.0 platform tuples,
``sources/`` with ``buildDescription.xml``.  The build is the FMI 2.0 one (:mod:`fmu.build`,
:mod:`fmu.native_build`) with the FMI 3.0 row of :mod:`fmu.fmi_versions`: written reproducibly like
the FMI 2.0 archive; the instantiationToken is a hash of every input, as the FMI 2.0 GUID is.
This module is that build's command and its FMI 3.0 names.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import build
from .fmi_versions import FMI3
from .stewart_platform_interface import MODEL_IDENTIFIER

FMU_NAME = f"{MODEL_IDENTIFIER}{FMI3.fmu_suffix}.fmu"


def fmu_path3(out_dir: str | Path = build.DEFAULT_OUT_DIR) -> Path:
    return build.fmu_path(out_dir, fmi=FMI3)


def expected_token3(model: str = "stewart", platforms: str = "host") -> str:
    """The instantiationToken a build of the current sources gets."""
    return build.expected_guid("native", model, platforms, FMI3)


def built_token3(fmu: str | Path) -> str | None:
    return build.built_guid(fmu, FMI3)


def is_stale3(fmu: str | Path | None = None) -> bool:
    """True if the FMI 3.0 FMU is missing or was built from other sources (host or all platforms)."""
    return build.is_stale(fmu_path3() if fmu is None else fmu, fmi=FMI3)


def build_fmu3(out_dir: str | Path = build.DEFAULT_OUT_DIR, model: str = "stewart", dest: str | Path | None = None,
               platforms: str = "host") -> Path:
    """Build the FMI 3.0 FMU into ``out_dir`` (or ``dest``); returns its path.  ``model="nothing"``
    builds the benchmark's do-nothing FMU with the same variables; ``plant`` (``controller``,
    ``pose_source``; with ``dest``) a closed-loop FMU (:func:`fmu.models.build_model_fmu3`)."""
    return build.build_fmu(out_dir, model=model, dest=dest, platforms=platforms, fmi=FMI3)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fmu.build3", description=__doc__.splitlines()[0])
    parser.add_argument("--out-dir", default=str(build.DEFAULT_OUT_DIR), help="output folder (default fmu/build)")
    parser.add_argument("--all-platforms", action="store_true",
                        help="binaries for x86_64/aarch64 Linux, x86_64 Windows, x86_64/aarch64 macOS (zig)")
    parser.add_argument("--check", action="store_true", help="exit status 1 if the FMU is stale")
    parser.add_argument("--model", choices=("plant", "controller", "pose_source"), default=None,
                        help="a closed-loop FMU instead -> OUT_DIR/<modelIdentifier>-fmi3.fmu (docs/plant.md)")
    args = parser.parse_args(argv)
    platforms = "all" if args.all_platforms else "host"
    if args.model is not None:
        from . import models

        target = models.model_fmu_path3(args.model, args.out_dir)
        return build.check_or_build(parser.prog, target, args.check, lambda: models.is_model_stale3(args.model, target),
                                    lambda: models.build_model_fmu3(args.model, args.all_platforms, args.out_dir,
                                                                    force=True), FMI3)
    target = fmu_path3(args.out_dir)
    return build.check_or_build(parser.prog, target, args.check, lambda: is_stale3(target),
                                lambda: build_fmu3(args.out_dir, platforms=platforms), FMI3)


if __name__ == "__main__":
    sys.exit(main())
