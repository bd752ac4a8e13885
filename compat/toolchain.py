"""Getting the importers: sources cloned from the local mirrors, built once in the cache directory.

Every tool is built under ``<cache>/`` (sources in ``src/``, build trees in ``build/``, installs in
``install/``, each command's output in ``logs/``), never inside the repository, with ``nice -n 10`` and
two jobs: the machine is shared.  A tool already installed there is reused.  Anything that goes wrong
raises :class:`ToolUnavailable` with a one-line reason, which the matrix reports as that host's row.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

#: where the fetched GitHub repositories are (bare git dirs: <owner>+<name>/repo)
MIRROR_ROOT = Path(os.environ.get("STEWART_COMPAT_MIRROR", "/work/.mirror"))
DEFAULT_CACHE = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "stewart-fmu" / "compat"
JOBS = "2"
NICE = ["nice", "-n", "10"]


class ToolUnavailable(Exception):
    """A host that cannot be installed, built or started here; the message is the reason."""


def progress(message: str) -> None:
    """One progress line on stderr (builds take minutes: say what is happening)."""
    print(f"[compat] {message}", file=sys.stderr, flush=True)


class Cache:
    """The cache directory's layout."""

    def __init__(self, root: Path):
        self.root = Path(root).expanduser().resolve()
        for sub in ("src", "build", "install", "logs", "runs"):
            (self.root / sub).mkdir(parents=True, exist_ok=True)

    def src(self, name: str) -> Path:
        return self.root / "src" / name

    def build(self, name: str) -> Path:
        return self.root / "build" / name

    def install(self, name: str) -> Path:
        return self.root / "install" / name

    def log(self, name: str) -> Path:
        return self.root / "logs" / f"{name}.log"

    def runs(self, name: str) -> Path:
        path = self.root / "runs" / name
        path.mkdir(parents=True, exist_ok=True)
        return path


def run_logged(cmd: list[str], log: Path, cwd: Path | None = None, env: dict | None = None,
               timeout_s: float = 3 * 3600, heartbeat_s: float = 60.0) -> None:
    """Run a build command niced, appending its output to ``log``, with a progress line every
    ``heartbeat_s`` (the log's last line); a failure names the log's tail."""
    with open(log, "a") as out:
        out.write(f"\n$ {' '.join(map(str, cmd))}\n")
        out.flush()
        try:
            proc = subprocess.Popen(NICE + [str(c) for c in cmd], cwd=cwd, stdout=out, stderr=subprocess.STDOUT,
                                    env={**os.environ, **(env or {})})
        except OSError as exc:
            raise ToolUnavailable(f"{cmd[0]} failed: {exc} (log {log})") from exc
        waited = 0.0
        while True:
            try:
                proc.wait(timeout=heartbeat_s)
                break
            except subprocess.TimeoutExpired:
                waited += heartbeat_s
                if waited >= timeout_s:
                    proc.kill()
                    proc.wait()
                    raise ToolUnavailable(f"`{' '.join(map(str, cmd[:3]))} ...` took over {timeout_s:.0f} s "
                                          f"(log {log})") from None
                progress(f"  ... {Path(str(cmd[0])).name} running {waited / 60:.0f} min: {_last_log_line(log)}")
    if proc.returncode != 0:
        tail = [ln.strip() for ln in log.read_text(errors="replace").splitlines() if ln.strip()][-3:]
        raise ToolUnavailable(f"`{' '.join(map(str, cmd[:3]))} ...` exited {proc.returncode}: "
                              f"{' | '.join(tail)[-300:]} (log {log})")


def _last_log_line(log: Path) -> str:
    with open(log, "rb") as f:
        f.seek(0, os.SEEK_END)
        f.seek(max(0, f.tell() - 400))
        lines = [ln.strip() for ln in f.read().decode(errors="replace").splitlines() if ln.strip()]
    return lines[-1][:120] if lines else ""


def checkout(cache: Cache, repo: str, ref: str, name: str | None = None, exclude: tuple[str, ...] = ()) -> Path:
    """Clone GitHub repository ``owner/name`` from its mirror into the cache at ``ref`` (once).

    ``exclude``: top-level folders left out of the checkout (a sparse checkout), for repositories
    whose large test files the mirror does not hold.
    """
    dest = cache.src(name or repo.split("/")[1])
    stamp = dest / ".compat-ref"
    if stamp.exists() and stamp.read_text() == ref:
        return dest
    mirror = MIRROR_ROOT / repo.replace("/", "+") / "repo"
    if not mirror.is_dir():
        raise ToolUnavailable(f"no source: {mirror} is missing (fetch github:{repo} into the mirror first)")
    progress(f"checking out {repo} {ref} into {dest}")
    log = cache.log(f"checkout-{dest.name}")
    if dest.exists():
        shutil.rmtree(dest)
    run_logged(["git", "clone", "-q", "--no-checkout", str(mirror), str(dest)], log)
    if exclude:
        run_logged(["git", "sparse-checkout", "set", "--no-cone", "/*", *(f"!/{e}/" for e in exclude)], log, cwd=dest)
    run_logged(["git", "checkout", "-q", ref], log, cwd=dest)
    stamp.write_text(ref)
    return dest


def commit_of(path: Path) -> str:
    """The checked-out commit of a source tree (short hash), for the versions table."""
    try:
        return subprocess.run(["git", "rev-parse", "--short=10", "HEAD"], cwd=path, capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "?"


#: CMake 4 refuses projects declaring compatibility with CMake < 3.5 (several of these tools and their
#: bundled dependencies do); the variable, as an environment variable, also reaches try_compile projects.
CMAKE_ENV = {"CMAKE_POLICY_VERSION_MINIMUM": "3.5"}


def cmake_build(cache: Cache, name: str, src: Path, options: list[str], target: str = "install",
                build: Path | None = None, cmake: str = "cmake") -> Path:
    """Configure, build and install one CMake project into ``install/<name>``; returns the install dir.
    ``cmake``: the CMake to use (a project that needs policies CMake 4 removed names an older one)."""
    build = build or cache.build(name)
    install = cache.install(name)
    log = cache.log(name)
    progress(f"building {name} (cmake, -j{JOBS}; log {log})")
    run_logged([cmake, "-S", str(src), "-B", str(build), "-DCMAKE_BUILD_TYPE=Release",
                f"-DCMAKE_INSTALL_PREFIX={install}", "-DCMAKE_INSTALL_LIBDIR=lib", *options], log, env=CMAKE_ENV)
    run_logged([cmake, "--build", str(build), "-j", JOBS, "--target", target], log, env=CMAKE_ENV)
    return install
