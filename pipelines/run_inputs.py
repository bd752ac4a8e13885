"""What a run and a study both resolve before they start: the FMU file (built when missing or
stale), the platform, and the most steps a run may take.  Its own module, light to import, so that
``stewart sweep`` gets these without the runner's sinks, scene and URDF (pipelines.runner uses
them from here)."""

from __future__ import annotations

import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import stewart_core as sc

from .errors import FmuError, UserError, first_line

#: Most steps per run: 10^8 steps are a day of sim time at 1 kHz and ~50 GB of logs; more is a typo.
MAX_STEPS = 100_000_000


def load_platform(spec: str) -> sc.PlatformParams:
    """A built-in platform name (``reference``, ``irregular``) or a TOML file path."""
    if spec in sc.BUILTIN_PLATFORMS:
        return sc.builtin_params(spec)
    if spec.endswith(".toml") or Path(spec).exists():
        path = Path(spec)
        if path.is_dir():
            raise UserError(f"--platform {spec}: is a directory, not a platform TOML file")
        try:
            return sc.load_params(path)
        except sc.ParameterError:
            raise        # names the file and what is wrong (also an unreadable or non-UTF-8 file)
        except (TypeError, KeyError, AttributeError, ValueError, RecursionError) as exc:
            # a safety net: a structure the parameter checks do not name (they name a non-table
            # where a table belongs, a missing key, a value that is not a number)
            raise UserError(f"--platform {spec}: not a valid platform file ({type(exc).__name__}: {exc}; see "
                            "stewart_core/platforms/reference.toml for the layout)") from None
    raise UserError(f"unknown platform {spec!r}: use one of {', '.join(sc.BUILTIN_PLATFORMS)} or a .toml file")


def default_fmu_path() -> Path:
    from fmu.build import fmu_path

    return fmu_path()


def ensure_fmu(path: Path | None, log: Callable[[str], None], force: bool = False,
               platforms: str | None = None) -> Path:
    """The FMU to run.  The default one is (re)built when missing or stale (sources changed since
    its build, per ``fmu.build.is_stale``; with ``platforms``, also when it holds other binaries);
    a user-given path is used as it is."""
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise UserError(f"no FMU at {path}")
        return path
    from fmu import freshness

    if not force and freshness.still_fresh(freshness.DEFAULT_FMU, freshness.DEFAULT_CHECK, platforms):
        return freshness.DEFAULT_FMU      # found fresh before, and nothing it was built from changed since
    from fmu import build

    target = build.fmu_path()
    # a fresh FMU is kept whichever binaries it holds (an --all-platforms build too); a rebuild makes
    # this machine's binary only (seconds; zig's cross-compilation is `stewart build-fmu --all-platforms`)
    if force or build.is_stale(target, platforms=platforms):
        why = "forced" if force else ("missing" if not target.exists() else "stale: sources changed")
        log(f"building the FMU ({why}) -> {target} ...")
        t0 = time.perf_counter()
        try:
            target = build.build_fmu(platforms=platforms or "host")
        except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
            # the build shells out to pythonfmu and compilers: report their failure in one line;
            # anything else is a bug in the build and keeps its traceback
            raise FmuError(f"building the FMU failed: {first_line(exc)}") from exc
        log(f"built {target} in {time.perf_counter() - t0:.1f} s; {build.describe_platforms(target)}")
    return target
