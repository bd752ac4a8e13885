"""Counts come from the tables (issue 20): no package module writes the interface's or the kernel's
sizes as a number (an output added to the table once crashed `stewart validate-fmu`, which had 61
written in it), and `stewart validate-fmu` is run on a built FMU."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import tokenize
from pathlib import Path

import numpy as np
from test_fmu_support import built_fmu

import stewart_core as sc
from fmu import stewart_platform_interface as spi
from pipelines import record
from stewart_core import kernel

REPO = Path(__file__).resolve().parents[1]
#: the code that must read the sizes from the tables (the generated build output excluded)
PACKAGES = ("stewart_core", "fmu", "pipelines", "sweeps", "compat", "benchmarks")


def table_counts() -> dict[int, str]:
    """The sizes a module could be tempted to write down, each read from its table."""
    counts = {
        len(record.OUTPUT_NAMES): "the FMU's Real outputs (record.OUTPUT_NAMES)",
        len(sc.PARAM_SPECS): "the platform parameters (stewart_core.PARAM_SPECS)",
        kernel.JAC_ROWS: "the Jacobian's rows (kernel.JAC_ROWS)",
        8 * kernel.RESULT_DOUBLES: "the bytes of one sk_result (kernel.RESULT_BYTES)",
        len(spi.variables()): "the FMU's variables",
    }
    # (the sk_result's 80 doubles are left out: 80 is a line length, a colour, ...)
    assert min(counts) > 24, "a count this small is a common number: the scan below would flag unrelated code"
    return counts


def literal_counts(source: str, counts: dict[int, str]) -> list[tuple[int, str]]:
    """(line, text) of every integer literal in ``source`` equal to one of ``counts`` (comments and
    strings are other tokens, so a comment may name a count)."""
    hits = []
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.NUMBER and tok.string.isdigit() and int(tok.string) in counts:
            hits.append((tok.start[0], tok.line.strip()))
    return hits


def test_the_scan_finds_a_count_written_as_a_number():
    counts = table_counts()
    n_out = len(record.OUTPUT_NAMES)
    assert literal_counts(f"out = np.zeros((1, {n_out}))  # {n_out} outputs\n", counts) == [
        (1, f"out = np.zeros((1, {n_out}))  # {n_out} outputs")]
    assert literal_counts(f"x = '{n_out}'  # {n_out}\ny = {n_out}.5\n", counts) == []


def test_no_package_module_writes_a_table_count_as_a_number():
    counts = table_counts()
    found = []
    for package in PACKAGES:
        for path in sorted((REPO / package).rglob("*.py")):
            if "build" in path.relative_to(REPO).parts:
                continue
            for line, text in literal_counts(path.read_text(), counts):
                found.append(f"{path.relative_to(REPO)}:{line}: {text}")
    assert found == [], "read these from the tables:\n" + "\n".join(found)


def test_stewart_validate_fmu_passes_on_a_built_fmu_and_steps_it_once():
    fmu = built_fmu("native")
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    r = subprocess.run([sys.executable, "-m", "pipelines.cli", "validate-fmu", "--fmu", str(fmu)],
                       capture_output=True, text=True, timeout=600, env=env, cwd=REPO)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == f"{fmu}: fmpy validation passed; binaries: linux64, win64, darwin64 (every platform)"
    assert lines[1].startswith("instantiated and stepped once: guid {"), lines
    # the six actuator forces at home are the reference model's (the FMU's first output block)
    p = sc.builtin_params("reference")
    expected = sc.inverse_dynamics(p, p.home_pose, np.zeros(6), np.zeros(6)).actuator_force_N
    printed = lines[1].split("actuator forces at home [", 1)[1].split("]", 1)[0]
    np.testing.assert_allclose([float(v) for v in printed.split(",")], expected, atol=0.006)
