"""`stewart-sweep` and `stewart sweep` follow the commands' one error policy
(:func:`pipelines.errors.run_command`): bad input is one line and exit 2, an FMU failure one line and
exit 1, out of memory one line and exit 2, and a bug keeps its traceback.  Through the real commands,
in a subprocess; the faults that a file cannot cause are injected by a prelude that replaces one
function before the command runs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

#: the two ways to run a study: the `stewart-sweep` entry point and the `stewart sweep` subcommand
COMMANDS = {"stewart-sweep": ("sweeps.cli", []), "stewart sweep": ("pipelines.cli", ["sweep"])}


def run(command: str, *args: str, prelude: str = "") -> subprocess.CompletedProcess:
    module, sub = COMMANDS[command]
    code = f"{prelude}\nimport sys\nfrom {module} import main\nsys.exit(main())"
    return subprocess.run([sys.executable, "-c", code, *sub, *args], cwd=REPO, capture_output=True, text=True,
                          timeout=120)


def one_line(proc: subprocess.CompletedProcess, code: int) -> str:
    assert proc.returncode == code, proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    return lines[0]


def replace_load_study(raise_: str) -> str:
    """A prelude: ``sweeps.design.load_study`` raises ``raise_`` (the command imports it when run)."""
    return f"import sweeps.design as D\ndef broken(*a, **k): raise {raise_}\nD.load_study = broken"


@pytest.mark.parametrize("command", COMMANDS)
def test_bad_sweep_file_is_one_line_and_exit_2(tmp_path, command):
    bad = tmp_path / "bad.toml"
    bad.write_text('[study]\nname = "x"\n[trajectory]\ntype = "p2p"\n[factors]\n"platform.mass" = [20.0, -5.0]\n')
    line = one_line(run(command, str(bad), "--dry-run"), 2)
    assert line.startswith(f"{command}: error: {bad}") and "platform.mass = -5.0" in line, line


@pytest.mark.parametrize("command", COMMANDS)
def test_a_bug_keeps_its_traceback(tmp_path, command):
    proc = run(command, str(tmp_path / "any.toml"), "--dry-run",
               prelude=replace_load_study('ZeroDivisionError("injected bug")'))
    assert proc.returncode == 1, proc.stderr
    assert "Traceback (most recent call last)" in proc.stderr and "ZeroDivisionError: injected bug" in proc.stderr
    assert "error:" not in proc.stderr.splitlines()[0]          # not passed off as a user error


@pytest.mark.parametrize("command", COMMANDS)
def test_an_fmu_failure_is_one_line_and_exit_1(tmp_path, command):
    prelude = ("import pipelines.fmu_session as F\nfrom pipelines.errors import FmuError\n"
               "def broken(*a, **k): raise FmuError('injected: cannot load\\nsecond line')\n"
               "F.checked_model_description = broken")
    line = one_line(run(command, str(REPO / "examples" / "sweep_payload.toml"), "--out", str(tmp_path / "o"),
                        "--fmu", str(REPO / "pyproject.toml"), prelude=prelude), 1)
    assert line == f"{command}: FMU error: injected: cannot load"
    assert not (tmp_path / "o").exists()                         # nothing ran


@pytest.mark.parametrize("command", COMMANDS)
def test_out_of_memory_is_one_line_and_exit_2(tmp_path, command):
    line = one_line(run(command, str(tmp_path / "any.toml"), prelude=replace_load_study("MemoryError")), 2)
    assert line == (f"{command}: error: out of memory (the study is too large for this machine: fewer or "
                    "shorter cases, or a larger step_size)")


@pytest.mark.parametrize("command", COMMANDS)
def test_interrupt_is_one_line_and_exit_130(tmp_path, command):
    line = one_line(run(command, str(tmp_path / "any.toml"), prelude=replace_load_study("KeyboardInterrupt")), 130)
    assert line == f"{command}: interrupted"
