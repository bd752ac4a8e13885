"""One TOML reader (pipelines.tomlfile) for trajectory, sweep and workspace files: each defect of a
file gives the same one-line message whichever kind of file it is, starting with the path, with the
line and column of a syntax error, and as the caller's own UserError subclass."""

from __future__ import annotations

import numpy as np
import pytest

from pipelines.errors import TrajectoryError
from pipelines.trajectories import make_trajectory
from sweeps.design import SweepError, load_study
from sweeps.workspace import load_workspace

HOME = np.array([0.0, 0.0, 0.75, 0.0, 0.0, 0.0])


def _broken(tmp_path, defect):
    path = tmp_path / "f.toml"
    if defect == "syntax":
        path.write_text('type = "p2p"\nmove = [1.0,\nhold = 0.5\n')          # the list is never closed
    elif defect == "latin-1":
        path.write_bytes(b'type = "p2p"\n# caf\xe9\n')
    elif defect == "directory":
        path.mkdir()
    return path


@pytest.mark.parametrize(("defect", "message"), [
    ("syntax", "not valid TOML (Invalid value (at line 3, column 1))"),
    ("latin-1", "not valid TOML (not UTF-8 text: 'utf-8' codec can't decode byte 0xe9 in position 18"),
    ("directory", "cannot read (Is a directory)"),
    ("missing", "no such {what} file"),
])
def test_each_kind_of_file_fails_alike(tmp_path, defect, message):
    path = _broken(tmp_path, defect)
    for what, error, load in (("trajectory", TrajectoryError, lambda: make_trajectory(str(path), HOME)),
                              ("sweep", SweepError, lambda: load_study(path)),
                              ("workspace", SweepError, lambda: load_workspace(path))):
        with pytest.raises(error) as info:
            load()
        text = str(info.value)
        assert text.startswith(f"{path}: " + message.format(what=what)), text
        assert "\n" not in text
