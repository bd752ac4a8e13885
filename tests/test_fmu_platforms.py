"""Which binaries a native FMU holds (issue 20, item 2): `stewart run` builds this machine's only
(the host's cc, seconds), `--all-platforms` every platform (zig); the staleness check compares an
FMU with the build of the binaries inside it, and every build command says what the FMU holds."""

from __future__ import annotations

import sys
import zipfile
from pathlib import Path

import pytest
from model_fmu_support import built_inverse_fmu
from test_fmu_support import built_fmu

from fmu import build, freshness, native_build
from pipelines import runner

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the host build tested is linux64")
ALL = ("linux64", "win64", "darwin64")


@pytest.fixture(scope="module")
def host_fmu() -> Path:
    # the session's host build (build.build_fmu(..., platforms="host"), shared with the closed-loop tests)
    return built_inverse_fmu()


def binaries(fmu: Path) -> list[str]:
    with zipfile.ZipFile(fmu) as zf:
        return sorted(n for n in zf.namelist() if n.startswith("binaries/"))


def test_a_host_build_holds_this_machines_binary_only_compiled_without_zig(host_fmu):
    assert binaries(host_fmu) == ["binaries/linux64/StewartPlatform.so"]
    assert all("ziglang" not in part for tc in native_build.toolchains("host") for part in tc.command)
    assert build.built_platforms(host_fmu) == ("linux64",) and build.platform_set(host_fmu) == "host"


def test_an_all_platform_build_holds_every_platform():
    fmu = built_fmu("native")
    assert binaries(fmu) == ["binaries/darwin64/StewartPlatform.dylib", "binaries/linux64/StewartPlatform.so",
                             "binaries/win64/StewartPlatform.dll"]
    assert build.platform_set(fmu) == "all"
    assert build.describe_platforms(fmu) == "binaries: linux64, win64, darwin64 (every platform)"


def test_staleness_knows_which_binaries_are_inside(host_fmu, tmp_path):
    full = built_fmu("native")
    assert build.built_guid(host_fmu) != build.built_guid(full)      # other binaries, another GUID
    assert not build.is_stale(host_fmu) and not build.is_stale(full)
    assert build.is_stale(host_fmu, platforms="all") and not build.is_stale(full, platforms="all")
    # an all-platform FMU that lost a platform is neither build: stale, whatever its GUID says
    cut = tmp_path / "cut.fmu"
    with zipfile.ZipFile(full) as src, zipfile.ZipFile(cut, "w") as dst:
        for name in src.namelist():
            if not name.startswith("binaries/darwin64/"):
                dst.writestr(name, src.read(name))
    assert build.built_guid(cut) == build.built_guid(full)
    assert build.platform_set(cut) is None and build.is_stale(cut)
    assert build.describe_platforms(cut).startswith("binaries: linux64, win64 only -- no darwin64: ")


def test_the_build_command_says_what_the_fmu_holds(tmp_path, capsys):
    assert build.main(["--out-dir", str(tmp_path)]) == 0
    line = capsys.readouterr().out.strip()
    assert line.endswith("binaries: linux64 only -- no win64, darwin64: "
                         "`stewart build-fmu --all-platforms` builds the distributable FMU"), line
    assert build.main(["--out-dir", str(tmp_path), "--check"]) == 0
    assert build.main(["--out-dir", str(tmp_path), "--check", "--all-platforms"]) == 1   # lacks platforms


def test_all_platforms_without_zig_is_one_line_naming_the_extra(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(native_build, "zig_available", lambda: False)
    native_build.toolchains.cache_clear()
    build.source_digest.cache_clear()
    try:
        assert build.main(["--out-dir", str(tmp_path), "--all-platforms"]) == 2
        err = capsys.readouterr().err.strip()
        assert err.splitlines() == [err] and "pip install -e '.[cross]'" in err, err
        assert not list(tmp_path.iterdir())
    finally:
        native_build.toolchains.cache_clear()
        build.source_digest.cache_clear()


def test_stewart_run_keeps_a_fresh_fmu_whatever_it_holds_and_rebuilds_the_host_binary_only(tmp_path, monkeypatch):
    target = tmp_path / "StewartPlatform.fmu"
    target.write_bytes(built_fmu("native").read_bytes())
    calls = []
    monkeypatch.setattr(build, "fmu_path", lambda *a, **k: target)
    monkeypatch.setattr(freshness, "DEFAULT_FMU", target)     # the quick check's name of the same file
    monkeypatch.setattr(build, "build_fmu", lambda **kw: calls.append(kw) or target)
    logs: list[str] = []
    assert runner.ensure_fmu(None, logs.append) == target and calls == [] and logs == []
    with zipfile.ZipFile(built_fmu("native")) as src, zipfile.ZipFile(target, "w") as dst:   # another GUID: stale
        for name in src.namelist():
            data = src.read(name)
            if name == "modelDescription.xml":
                data = data.replace(build.built_guid(built_fmu("native")).encode(), b"{0}")
            dst.writestr(name, data)
    runner.ensure_fmu(None, logs.append)
    assert calls == [{"platforms": "host"}]
    assert logs[0].startswith(f"building the FMU (stale: sources changed) -> {target}"), logs
