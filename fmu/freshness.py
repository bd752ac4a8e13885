"""A built FMU's freshness record: the quick answer to "is this FMU still the build of the current
sources?" for every command that starts with that question (``stewart run``, ``stewart-sweep``).

:func:`fmu.build.is_stale` answers it in full: it hashes every input of the build (the interface
and build tooling, the C sources, the compilers' versions) into the GUID a build would get and
compares it with the FMU's.  That reads tens of files, runs ``cc --version`` (for an all-platform
FMU, ``python -m ziglang version``) and imports the build tooling: 25 ms of the payload study's 0.4 s.

When it finds the FMU fresh it writes this record next to it (``<fmu>.fresh.json``): the size and
modification time [ns] of each file it read, of the folders it found them in (a file added or
removed changes its folder's time), of the compiler executables, of the FMU itself, and the
environment that picks the compiler (``CC``, ``PATH``).  :func:`still_fresh` compares those with
``os.stat`` (stdlib only, no import of the build tooling); if nothing changed, the full check would
hash the same bytes and give the same answer.  Any difference, or no record, means "ask
:func:`fmu.build.is_stale`" -- the record is a cache of that answer, never a second opinion.
Like ``make``, it trusts modification times: a file rewritten with other bytes of the same size
within one timestamp tick (nanoseconds here) would go unseen.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path

#: The record's file: next to the FMU it describes.
SUFFIX = ".fresh.json"
#: The environment variables that choose the host's compiler (fmu.native_build.host_cc).
ENVIRONMENT = ("CC", "PATH")
#: The record's layout version: a record of another layout is no record.
LAYOUT = 1


def record_path(fmu: str | Path) -> Path:
    fmu = Path(fmu)
    return fmu.with_name(fmu.name + SUFFIX)


def _stat(path: str | Path) -> list[int]:
    st = os.stat(path)
    return [st.st_size, st.st_mtime_ns]


def check_name(kind: str, model: str, fmi_tag: str) -> str:
    """The name of a full check in a record: which build the FMU is (``fmi_tag``: the FMI version's
    ``digest_tag``, empty for FMI 2.0)."""
    return " ".join(x for x in (kind, model, fmi_tag.strip()) if x)


#: The project's FMU (the default of :func:`fmu.build.fmu_path`) and the name of its full check:
#: known here, so that a command's quick check imports nothing of the build tooling.
DEFAULT_FMU = Path(__file__).resolve().parent / "build" / "StewartPlatform.fmu"
DEFAULT_CHECK = check_name("native", "stewart", "")


def record(fmu: str | Path, check: str, platforms: str, files: Iterable[Path], executables: Iterable[Path]) -> None:
    """Remember that ``fmu`` (holding the binaries of ``platforms``) was found fresh by the full
    check ``check`` (:func:`check_name`) from ``files`` (every file it read) and ``executables`` (the
    compilers it asked).  A failure to write is ignored: the next command checks in full."""
    files = sorted({Path(f).resolve() for f in files})
    folders = sorted({f.parent for f in files})
    try:
        doc = {"layout": LAYOUT, "check": check, "platforms": platforms, "fmu": _stat(fmu),
               "files": {str(f): _stat(f) for f in [*files, *(Path(e).resolve() for e in executables)]},
               "folders": {str(d): os.stat(d).st_mtime_ns for d in folders},
               "environment": {k: os.environ.get(k) for k in ENVIRONMENT}}
        path = record_path(fmu)
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(doc, indent=0))
        tmp.replace(path)              # atomic: a reader never sees half a record
    except OSError:
        pass


def forget(fmu: str | Path) -> None:
    """Drop the record of ``fmu`` (it was found stale)."""
    try:
        record_path(fmu).unlink()
    except OSError:
        pass


def still_fresh(fmu: str | Path, check: str, platforms: str | None = None) -> bool:
    """True if ``fmu`` was found fresh by the full check ``check`` (holding ``platforms``, or any
    set if None) and nothing that check read has changed since; False means "unknown: check in full"."""
    try:
        doc = json.loads(record_path(fmu).read_text())
        if doc.get("layout") != LAYOUT or doc.get("check") != check:
            return False
        if platforms is not None and doc.get("platforms") != platforms:
            return False
        if _stat(fmu) != doc["fmu"]:
            return False
        if any(os.environ.get(k) != v for k, v in doc["environment"].items()):
            return False
        if any(_stat(f) != list(v) for f, v in doc["files"].items()):
            return False
        return all(os.stat(d).st_mtime_ns == v for d, v in doc["folders"].items())
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return False
