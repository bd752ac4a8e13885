"""`stewart sweep` is the same study runner as `stewart-sweep`: the subcommand parses the same options,
validates the file and reports bad input in one line with exit 2."""

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _stewart(*args):
    code = "import sys; from pipelines.cli import main; sys.exit(main())"
    return subprocess.run([sys.executable, "-c", code, *args], cwd=REPO, capture_output=True, text=True,
                          timeout=120)


def test_stewart_sweep_dry_run_lists_the_cases_of_the_example():
    r = _stewart("sweep", "--dry-run", "examples/sweep_payload.toml")
    assert r.returncode == 0, r.stderr
    assert "36 cases" in r.stdout.splitlines()[0]
    assert len([ln for ln in r.stdout.splitlines()[1:] if "platform.mass = " in ln]) == 36


def test_stewart_sweep_bad_file_is_one_line_and_exit_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[study]\nname = "x"\nplatform = "reference"\n[trajectory]\nspec = "p2p"\n'
                   '[factors]\n"platform.nope" = [1.0, 2.0]\n')
    r = _stewart("sweep", "--dry-run", str(bad))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "platform.nope" in lines[0], r.stderr


def test_a_file_that_is_no_fmu_fails_the_sweep_before_any_case(tmp_path):
    """A junk --fmu is one error, exit 1, before the study starts (it used to fail every case)."""
    junk = tmp_path / "junk.fmu"
    junk.write_bytes(b"not a zip archive")
    out = tmp_path / "study"
    r = _stewart("sweep", "examples/sweep_payload.toml", "--fmu", str(junk), "--out", str(out), "-q")
    assert r.returncode == 1, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "junk.fmu failed: BadZipFile" in lines[0], r.stderr
    assert not out.exists()
