"""pipelines.provenance: the package versions a table records, read from the dist-info directory
names, agree with importlib.metadata (the standard library's reading of the same metadata)."""

from __future__ import annotations

import sys
from importlib import metadata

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
