"""What pyproject.toml promises an install: a wheel holds every file the commands read (a `pip install .`
builds the FMU and runs), the packages whose internals the code relies on are held
below their next minor release."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from importlib import metadata
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.version import Version
from system_tools import require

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


# --------------------------------------------------------------------------------------------
# a wheel (a non-editable `pip install .`) holds every file the commands read, not only modules


def _tracked(*args: str) -> list[str]:
    out = subprocess.run(["git", "-C", str(REPO), "ls-files", *args], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout.splitlines()


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel `pip wheel .` builds from the committed files (copied out, so the build's own
    build/ and egg-info never land in the tree), as a user's `pip install .` does: in an isolated
    build environment with pyproject.toml's build requirements (from PyPI, or pip's cache)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    for name in _tracked():
        path = REPO / name
        if path.is_file():
            (src / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, src / name)
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "-q", "-w", str(tmp / "dist")],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    (whl,) = (tmp / "dist").glob("stewart_fmu-*.whl")
    return whl


def test_the_wheel_holds_every_committed_file_of_the_packages(wheel):
    """The FMU build reads fmu/native (framework, model, FMI headers) and the kernel's C sources,
    the pythonfmu build fmu/shim, stewart run the Foxglove layout: none is a module, each must be
    package data (without it a `pip install .` could not build the FMU)."""
    packages = tuple(f"{p.removesuffix('*')}/" for p in PYPROJECT["tool"]["setuptools"]["packages"]["find"]["include"])
    with zipfile.ZipFile(wheel) as zf:
        held = set(zf.namelist())
    committed = [n for n in _tracked() if n.startswith(packages)]
    assert any(n.startswith("fmu/native/fmi2/") for n in committed)      # the listing is what it should be
    assert [n for n in committed if n not in held] == []
    # and nothing built in the tree: a stale FMU in fmu/build must not ship
    assert [n for n in held if n.startswith(("fmu/build/", "tests/", "logs/"))] == []


def test_stewart_run_works_from_an_installed_wheel(wheel, tmp_path):
    """`pip install .` into a new venv, then `stewart run`: it builds the FMU from the installed
    sources (site-packages/fmu/native, stewart_core/kernel) and runs it.  The venv sees the system's
    packages (--system-site-packages, --no-deps: no network); the project itself is the wheel's."""
    require("cc")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)], check=True, timeout=300)
    py = venv / "bin" / "python"
    proc = subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--ignore-installed", str(wheel)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    where = subprocess.run([str(py), "-c", "import fmu; print(fmu.__file__)"], capture_output=True, text=True,
                           cwd=tmp_path, env=env, timeout=120)
    assert where.stdout.startswith(str(venv)), where.stdout + where.stderr      # the wheel's, not the tree's
    run = subprocess.run([str(venv / "bin" / "stewart"), "run", "--duration", "0.05", "-q", "--out",
                          str(tmp_path / "run")], capture_output=True, text=True, cwd=tmp_path, env=env, timeout=900)
    assert run.returncode == 0, run.stderr
    assert (venv / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages" / "fmu"
            / "build" / "StewartPlatform.fmu").is_file()
    assert (tmp_path / "run" / "summary.json").is_file()


@pytest.mark.parametrize(("script", "args", "message"), [
    ("stewart", ["check", "no-such-run-dir"], "stewart check: error: no-such-run-dir: no such file or directory"),
    ("stewart-sweep", ["no-such-study.toml"], "stewart-sweep: error: no-such-study.toml: no such sweep file"),
])
def test_each_script_ends_its_process_with_the_commands_status(script, args, message, tmp_path):
    """The console scripts' functions (what pip writes into bin/) end the process with the command's
    exit status and its one-line error, as ``sys.exit(main())`` did (pipelines.errors.exit_process)."""
    module, func = PYPROJECT["project"]["scripts"][script].split(":")
    code = f"import sys; sys.argv = [{script!r}, *{args!r}]; from {module} import {func}; {func}()"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines() == [message]


def test_exit_process_runs_the_exit_handlers_and_flushes_before_it_ends(tmp_path):
    """exit_process ends the process without the interpreter's teardown, but as sys.exit would for a
    user: the status, the exit handlers (in reverse order of registration), every buffered byte of
    stdout and stderr; with a thread still running it waits for it (the interpreter's own exit)."""
    code = ("import atexit, sys, threading, time\n"
            "from pipelines.errors import exit_process\n"
            "atexit.register(lambda: print('handler 1', flush=False))\n"
            "atexit.register(lambda: sys.stderr.write('handler 2\\n'))\n"
            "sys.stdout.write('buffered ' * 1000)\n"
            "if sys.argv[1] == 'thread':\n"
            "    threading.Thread(target=lambda: (time.sleep(0.2), print('thread done'))).start()\n"
            "exit_process(7)\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}     # stdout is block-buffered
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])
    for mode in ("alone", "thread"):
        proc = subprocess.run([sys.executable, "-c", code, mode], cwd=tmp_path, env=env, capture_output=True,
                              text=True, timeout=300)
        assert proc.returncode == 7, proc.stderr
        assert proc.stdout.startswith("buffered " * 1000) and proc.stdout.rstrip().endswith("handler 1")
        assert proc.stderr == "handler 2\n"
        assert ("thread done" in proc.stdout) == (mode == "thread")
