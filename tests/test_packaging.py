"""What pyproject.toml promises an install: the packages whose internals the code relies on are held
below their next minor release."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement
from packaging.version import Version

REPO = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())

#: used beyond their documented API, or breaking it in minor releases: fmpy (FMU2Slave.dll's typed
#: functions, defaultCallbacks), pythonfmu (FmuBuilder; fmu/shim wraps its 0.7 library), rerun-sdk
#: (blueprint and viewer flags), foxglove-sdk (the MCAP writer's channels)
PINNED_BELOW_NEXT_MINOR = ("fmpy", "pythonfmu", "rerun-sdk", "foxglove-sdk")


def requirements() -> dict[str, list[Requirement]]:
    """{package name: its requirements} over the default dependencies and every extra."""
    project = PYPROJECT["project"]
    found: dict[str, list[Requirement]] = {}
    for text in [*project["dependencies"], *(r for extra in project["optional-dependencies"].values() for r in extra)]:
        req = Requirement(text)
        found.setdefault(req.name.lower(), []).append(req)
    return found


def test_packages_used_beyond_their_api_are_held_below_the_next_minor_release():
    reqs = requirements()
    for name in PINNED_BELOW_NEXT_MINOR:
        assert name in reqs, f"{name} is not a requirement any more: drop it from PINNED_BELOW_NEXT_MINOR"
        installed = Version(metadata.version(name))
        next_minor = Version(f"{installed.major}.{installed.minor + 1}.0")
        for req in reqs[name]:
            assert installed in req.specifier, f"{req}: the installed {name} {installed} is outside it"
            assert next_minor not in req.specifier, f"{req}: admits {next_minor}, which the suite never ran with"


# --------------------------------------------------------------------------------------------
# extras: the default install runs the main job; [test] pulls every extra


def test_every_extra_of_the_table_is_in_pyproject_and_test_pulls_them_all():
    from pipelines.extras import EXTRAS

    optional = PYPROJECT["project"]["optional-dependencies"]
    assert set(optional) == {*EXTRAS, "test"}
    pulled = [Requirement(r) for r in optional["test"] if Requirement(r).name == PYPROJECT["project"]["name"]]
    assert len(pulled) == 1 and pulled[0].extras == set(EXTRAS)


def test_the_default_install_holds_no_package_of_an_extra():
    default = {Requirement(r).name.lower() for r in PYPROJECT["project"]["dependencies"]}
    for extra, reqs in PYPROJECT["project"]["optional-dependencies"].items():
        names = {Requirement(r).name.lower() for r in reqs} - {PYPROJECT["project"]["name"]}
        assert not default & names, (extra, default & names)
    # what the issue measured as never imported by the main job (685 MB of 1.73 GB)
    assert not default & {"ziglang", "dask", "distributed", "matplotlib", "pythonfmu", "tomli-w", "salib"}


#: Python run before a command: every module of an extra (and of the test-only packages) cannot be
#: imported, as in an install made by the README's first command
LEAN = """
import sys
from pipelines.extras import EXTRAS
BLOCKED = {m for _, mods in EXTRAS.values() for m in mods} | {"tomli_w", "hypothesis", "lief", "libcosimpy", "ecospy"}
class _NotInstalled:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None
sys.meta_path.insert(0, _NotInstalled())
"""


def lean(*args: str, tmp_path: Path, module: str = "pipelines.cli") -> subprocess.CompletedProcess:
    code = (f"{LEAN}\nimport runpy\nsys.argv = ['{module}', *sys.argv[1:]]\n"
            f"runpy.run_module('{module}', run_name='__main__')")
    return subprocess.run([sys.executable, "-c", code, *args], cwd=tmp_path, capture_output=True, text=True,
                          timeout=900, env={**os.environ, "PYTHONPATH": str(REPO)})


def test_the_main_job_runs_checks_replays_and_views_without_any_extra(tmp_path):
    build = lean("--out-dir", str(tmp_path / "fmu"), tmp_path=tmp_path, module="fmu.build")
    assert build.returncode == 0, build.stderr
    assert "binaries: linux64 only" in build.stdout, build.stdout
    fmu = tmp_path / "fmu" / "StewartPlatform.fmu"
    out = tmp_path / "run"
    run = lean("run", "--fmu", str(fmu), "--duration", "0.2", "-q", "--out", str(out), tmp_path=tmp_path)
    assert run.returncode == 0, run.stderr
    csv = lean("run", "--fmu", str(fmu), "-t", f"csv:{REPO / 'examples' / 'heave_yaw.csv'}", "-q",
               "--out", str(tmp_path / "csv"), tmp_path=tmp_path)
    assert csv.returncode == 0, csv.stderr
    for args in (("check", str(out)), ("replay", str(out)), ("view", str(out), "--print")):
        proc = lean(*args, tmp_path=tmp_path)
        assert proc.returncode == 0, (args, proc.stdout, proc.stderr)
    assert "bit-identical" in lean("replay", str(out), tmp_path=tmp_path).stdout


def test_a_command_that_needs_an_extra_names_it_in_one_line(tmp_path):
    proc = lean("sweep", str(REPO / "examples" / "sweep_payload.toml"), "--out", str(tmp_path / "s"), tmp_path=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "stewart sweep: error: needs the [sweep] extra (studies on Dask with their plots; missing distributed, "
        "dask, matplotlib): pip install -e '.[sweep]'"], proc.stderr
    assert not (tmp_path / "s").exists()
    proc = lean("--pythonfmu", "--out-dir", str(tmp_path / "p"), tmp_path=tmp_path, module="fmu.build")
    assert proc.returncode == 2 and "pip install -e '.[pythonfmu]'" in proc.stderr, proc.stderr
    proc = lean("--all-platforms", "--out-dir", str(tmp_path / "a"), tmp_path=tmp_path, module="fmu.build")
    assert proc.returncode == 2 and "pip install -e '.[cross]'" in proc.stderr, proc.stderr
