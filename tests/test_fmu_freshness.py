"""fmu.freshness: the record of a fresh FMU answers "still fresh" only while nothing the full check
(fmu.build.is_stale) read has changed, and every command's quick check imports no build tooling."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from fmu import build, freshness, native_build

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def recorded(tmp_path):
    """An FMU-like file, two input files in a folder, a compiler-like executable, and their record."""
    src = tmp_path / "src"
    src.mkdir()
    inputs = [src / "a.c", src / "b.py"]
    for i, f in enumerate(inputs):
        f.write_text(f"input {i}\n")
    cc = tmp_path / "cc"
    cc.write_text("#!/bin/sh\n")
    fmu = tmp_path / "X.fmu"
    fmu.write_bytes(b"PK fmu bytes")
    freshness.record(fmu, "native stewart", "host", inputs, [cc])
    assert freshness.still_fresh(fmu, "native stewart", "host")
    return fmu, inputs, cc


def _later(path: Path) -> None:
    st = path.stat()
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))


def test_a_changed_input_file_is_seen(recorded):
    fmu, (a, _), _ = recorded
    a.write_text("input 0 changed\n")              # other bytes, other size
    assert not freshness.still_fresh(fmu, "native stewart")


def test_an_input_rewritten_with_the_same_size_is_seen_by_its_time(recorded):
    fmu, (a, _), _ = recorded
    a.write_text("input 9\n")
    _later(a)
    assert not freshness.still_fresh(fmu, "native stewart")


def test_a_file_added_next_to_the_inputs_is_seen(recorded):
    fmu, (a, _), _ = recorded
    (a.parent / "new.py").write_text("x = 1\n")    # a new fmu/*.py would be read by the full check
    assert not freshness.still_fresh(fmu, "native stewart")


def test_an_upgraded_compiler_is_seen(recorded):
    fmu, _, cc = recorded
    cc.write_text("#!/bin/sh\n# version 2\n")
    assert not freshness.still_fresh(fmu, "native stewart")


def test_another_compiler_choice_is_seen(recorded, monkeypatch):
    fmu, _, _ = recorded
    monkeypatch.setenv("CC", "clang")
    assert not freshness.still_fresh(fmu, "native stewart")


def test_a_rebuilt_fmu_is_seen(recorded):
    fmu, _, _ = recorded
    fmu.write_bytes(b"PK other fmu bytes")
    assert not freshness.still_fresh(fmu, "native stewart")


def test_the_record_answers_only_its_own_check(recorded):
    fmu, _, _ = recorded
    assert freshness.still_fresh(fmu, "native stewart", None)
    assert not freshness.still_fresh(fmu, "native stewart", "all")     # the FMU holds the host binary only
    assert not freshness.still_fresh(fmu, "native nothing")              # another model's check
    assert not freshness.still_fresh(fmu, "native stewart fmi3")         # another FMI version's


def test_no_record_or_a_broken_one_means_check_in_full(recorded, tmp_path):
    fmu, _, _ = recorded
    assert not freshness.still_fresh(tmp_path / "other.fmu", "native stewart")
    freshness.record_path(fmu).write_text("{not json")
    assert not freshness.still_fresh(fmu, "native stewart")
    freshness.record_path(fmu).write_text(json.dumps({"layout": 99}))
    assert not freshness.still_fresh(fmu, "native stewart")
    freshness.forget(fmu)
    assert not freshness.record_path(fmu).exists()


@pytest.fixture
def fresh_copy(tmp_path):
    """A copy of this checkout's FMU (fresh: built if stale), without a record."""
    src = build.fmu_path()
    if build.is_stale(src):
        build.build_fmu()
    fmu = tmp_path / src.name
    shutil.copyfile(src, fmu)
    assert not freshness.record_path(fmu).exists()
    return fmu


def test_is_stale_records_what_it_read_and_falls_back_to_the_full_check(fresh_copy):
    fmu = fresh_copy
    assert not build.is_stale(fmu)                               # the full check: fresh, recorded
    doc = json.loads(freshness.record_path(fmu).read_text())
    read = {str(p.resolve()) for p in build.input_files()}
    assert read and read <= set(doc["files"]) and doc["check"] == "native stewart"
    compilers = {str(p.resolve()) for p in native_build.toolchain_executables(doc["platforms"])}
    assert compilers and compilers <= set(doc["files"])         # the compilers are in the record
    # a record whose stats no longer match (a source changed since): the full check answers again
    first = next(iter(doc["files"]))
    doc["files"][first][1] += 1
    freshness.record_path(fmu).write_text(json.dumps(doc))
    assert not freshness.still_fresh(fmu, "native stewart")
    assert not build.is_stale(fmu)                               # still fresh in full, and recorded again
    assert freshness.still_fresh(fmu, "native stewart")


def test_a_record_never_hides_a_stale_fmu(fresh_copy):
    """An FMU of other sources (here: its modelDescription's GUID changed) is stale whatever record
    lies next to it: the record's stats of the FMU no longer match the file."""
    import zipfile

    fmu = fresh_copy
    assert not build.is_stale(fmu)
    with zipfile.ZipFile(fmu) as zf:
        entries = {n: zf.read(n) for n in zf.namelist()}
    md = entries["modelDescription.xml"].decode()
    guid = build.built_guid(fmu)
    entries["modelDescription.xml"] = md.replace(guid, "{00000000-0000-0000-0000-000000000000}").encode()
    with zipfile.ZipFile(fmu, "w") as zf:
        for n, data in entries.items():
            zf.writestr(n, data)
    assert build.is_stale(fmu)
    assert not freshness.record_path(fmu).exists()              # the stale answer dropped the record


def test_the_commands_quick_check_imports_no_build_tooling(tmp_path):
    assert build.fmu_path() == freshness.DEFAULT_FMU
    assert freshness.DEFAULT_CHECK == freshness.check_name("native", "stewart", build.FMI2.digest_tag)
    if build.is_stale():                                         # fresh and recorded before the command
        build.build_fmu()
        assert not build.is_stale()
    code = ("import sys\n"
            "from pipelines.run_inputs import ensure_fmu\n"
            "print(ensure_fmu(None, print), 'fmu.build' in sys.modules, 'lxml' in sys.modules)\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=300, check=True).stdout.split()
    assert out == [str(build.fmu_path()), "False", "False"]
