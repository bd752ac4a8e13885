"""pipelines.provenance: the package versions a table records, read from the dist-info directory
names, agree with importlib.metadata (the standard library's reading of the same metadata); the
project's revision is git's, also when its git commands were started early."""

from __future__ import annotations

import subprocess
import sys
from importlib import metadata

from pipelines import provenance
from pipelines.provenance import package_versions, project_revision


def test_versions_agree_with_importlib_metadata():
    names = ["numpy", "pyarrow", "fmpy", "stewart-fmu", "Pillow"]
    got = package_versions(names)
    assert got == {n: metadata.version(n) for n in names}
    # names compare as the packaging specifications say; a distribution that is not installed: "-"
    assert package_versions(["Stewart_FMU", "no-such-distribution-xyz"]) == {
        "Stewart_FMU": metadata.version("stewart-fmu"), "no-such-distribution-xyz": "-"}


def test_the_first_distribution_on_the_path_wins(tmp_path, monkeypatch):
    (tmp_path / "numpy-0.0.1.dist-info").mkdir()
    (tmp_path / "numpy.egg-info").mkdir()                   # no version in its name: not a dist-info
    monkeypatch.setattr(sys, "path", [str(tmp_path / "missing"), str(tmp_path), *sys.path])
    assert package_versions(["numpy"]) == {"numpy": "0.0.1"}


def test_revision_of_this_checkout_and_of_a_folder_without_git(tmp_path):
    rev = project_revision()
    assert len(rev["revision"]) == 40 and int(rev["revision"], 16) >= 0 and rev["dirty"] in (True, False)
    assert project_revision(tmp_path) == {"revision": "unknown", "dirty": None}


def _git(repo, *args):
    return subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True, check=True).stdout.strip()


def test_a_started_revision_is_the_one_found_when_it_started(tmp_path):
    repo = tmp_path / "repo"
    repo.mkdir()
    _git(repo, "init", "-q")
    (repo / "a.txt").write_text("1")
    for args in (("add", "a.txt"), ("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "one")):
        _git(repo, *args)
    first = _git(repo, "rev-parse", "HEAD")
    provenance.start_project_revision(repo)
    _pid, *started = provenance._PENDING[repo]
    for p in started:
        p.wait(timeout=60)                     # both git commands have run (an event, not a duration)
    (repo / "a.txt").write_text("2")           # then the checkout changes: a second commit
    _git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qam", "two")
    # the started commands' answer (the checkout as it was when they ran), then a new one
    assert project_revision(repo) == {"revision": first, "dirty": False}
    assert project_revision(repo) == {"revision": _git(repo, "rev-parse", "HEAD"), "dirty": False}
    # started by another process (this one's parent, before a fork): not waited for, asked anew
    provenance.start_project_revision(repo)
    _pid, *started = provenance._PENDING[repo]
    for p in started:
        p.wait(timeout=60)                     # they found the checkout clean
    (repo / "a.txt").write_text("3")           # and now it is not
    provenance._PENDING[repo] = (_pid + 1, *started)
    assert project_revision(repo) == {"revision": _git(repo, "rev-parse", "HEAD"), "dirty": True}
    for p in started:
        p.communicate(timeout=60)
