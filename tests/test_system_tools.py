"""Tools come from the install, not PATH (issue 20, item 3): the rerun binary is the installed
rerun-sdk's; a missing system tool skips a test with one reason, and fails it under CI=true."""

from __future__ import annotations

from pathlib import Path

import pytest
import system_tools
from system_tools import TOOLS, missing_reason, require

from pipelines import checks, tools


def test_rerun_is_the_installed_rerun_sdks_binary_whatever_path_holds(monkeypatch, tmp_path):
    import rerun_cli

    fake = tmp_path / "rerun"                       # a rerun on PATH that would fail
    fake.write_text("#!/bin/sh\nexit 3\n")
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", str(tmp_path))
    assert Path(tools.rerun_exe()).parent == Path(rerun_cli.__file__).parent
    good, last = checks._rerun("--version")      # its last line names the video features
    assert good and last, last


@pytest.fixture
def absent_tool(monkeypatch):
    """Every tool looks absent."""
    monkeypatch.setattr(system_tools, "find", lambda name: None)


@pytest.mark.parametrize("name", list(TOOLS))
def test_a_missing_tool_skips_with_its_one_reason(absent_tool, monkeypatch, name):
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match=r"^needs .+ \((Debian: apt-get install|cargo install) .+\)$"):
        require(name)


@pytest.mark.parametrize("name", [n for n, t in TOOLS.items() if t.ci_installs])
def test_under_ci_a_missing_tool_that_ci_installs_fails_the_test(absent_tool, monkeypatch, name):
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception) as failed:
        require(name)
    assert str(failed.value) == f"CI=true: {missing_reason(name)}; .ci/run installs it"


def test_under_ci_an_optional_reader_still_only_skips(absent_tool, monkeypatch):
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.skip.Exception):
        require("rcodesign")


def test_ci_run_sets_ci_true_and_installs_every_tool_it_promises():
    script = (Path(__file__).resolve().parents[1] / ".ci" / "run").read_text()
    assert "export CI=true" in script
    for name, tool in TOOLS.items():
        package = tool.install.removeprefix("Debian: apt-get install ").split()
        if tool.ci_installs:
            assert all(p in script for p in package), (name, package)


def test_a_present_tool_is_its_command(monkeypatch):
    monkeypatch.setenv("CC", "my-cc --flag")
    assert require("cc") == ["my-cc", "--flag"]
