"""The FMU's generationDateAndTime does not depend on commits that do not change the build: it is
the time of the last commit that changed fmu/ or stewart_core/ (a commit of docs or tests landing
during a test run changed HEAD's time, and a rebuild's bytes with it), looked up once per process."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
STAMP = "from fmu import build; print(build._generation_time(), build._generation_time())"


def _git(clone: Path, *args: str, when: str = "") -> None:
    env = {**os.environ, "GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t", "GIT_COMMITTER_NAME": "t",
           "GIT_COMMITTER_EMAIL": "t@t"} | ({"GIT_COMMITTER_DATE": when, "GIT_AUTHOR_DATE": when} if when else {})
    subprocess.run(["git", "-C", str(clone), *args], check=True, capture_output=True, env=env, timeout=120)


def _stamps(clone: Path) -> list[str]:
    env = {k: v for k, v in os.environ.items() if k != "SOURCE_DATE_EPOCH"} | {"PYTHONPATH": str(clone)}
    out = subprocess.run([sys.executable, "-c", STAMP], capture_output=True, text=True, cwd=clone, env=env,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.split()


def test_the_stamp_is_the_last_commit_of_the_build_inputs_not_head(tmp_path):
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", "--no-hardlinks", str(REPO), str(clone)], check=True, timeout=300)
    for package in ("fmu", "stewart_core"):          # the code under test is the working tree's
        for path in (REPO / package).rglob("*.py"):
            if "build" not in path.relative_to(REPO).parts[1:2]:
                (clone / path.relative_to(REPO)).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(path, clone / path.relative_to(REPO))
    _git(clone, "add", "fmu", "stewart_core")
    _git(clone, "commit", "-q", "--allow-empty", "-m", "inputs", when="2031-02-03T04:05:06+00:00")
    (clone / "fmu" / "stamp_probe.py").write_text("# a build input\n")
    _git(clone, "add", "fmu/stamp_probe.py")
    _git(clone, "commit", "-q", "-m", "an input changes", when="2032-03-04T05:06:07+00:00")
    assert _stamps(clone) == ["2032-03-04T05:06:07Z"] * 2
    # a later commit of something else (docs, tests) moves HEAD, not the stamp
    (clone / "docs" / "stamp_probe.md").write_text("a note\n")
    _git(clone, "add", "docs/stamp_probe.md")
    _git(clone, "commit", "-q", "-m", "docs", when="2033-04-05T06:07:08+00:00")
    assert _stamps(clone) == ["2032-03-04T05:06:07Z"] * 2


def test_the_stamp_is_looked_up_once_per_process(monkeypatch):
    """A commit landing between two builds of one process (a session's FMU and its rebuild in
    tests/test_fmu_build.py) leaves the stamp as it was."""
    from fmu import build

    monkeypatch.delenv("SOURCE_DATE_EPOCH", raising=False)
    first = build._generation_time()
    calls = []
    monkeypatch.setattr(build.subprocess, "run", lambda *a, **k: calls.append(a) or (_ for _ in ()).throw(OSError))
    assert build._generation_time() == first and calls == []
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")          # the reproducible-builds override still wins
    assert build._generation_time() == "2023-11-14T22:13:20Z"
