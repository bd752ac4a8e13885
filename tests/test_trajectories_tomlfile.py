"""One TOML reader (pipelines.tomlfile) for trajectory, sweep and workspace files: each defect of a
file gives the same one-line message whichever kind of file it is, starting with the path, with the
line and column of a syntax error, and as the caller's own UserError subclass."""

from __future__ import annotations

import numpy as np
import pytest

from pipelines.errors import TrajectoryError, UserError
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


@pytest.mark.parametrize(("body", "message"), [
    ('type = "csv"\npath = 5\n', "option path: expected a text (a TOML string), got 5"),
    ('type = "csv"\npath = ["a.csv"]\n', "option path: expected a text (a TOML string), got ['a.csv']"),
    ('type = "csv"\npath = "a.csv"\nspline = 5\n', "option spline: expected a text (a TOML string), got 5"),
    ('type = "csv"\npath = "a.csv"\nangles = true\n', "option angles: expected a text (a TOML string), got True"),
    ('type = "p2p"\nmove = true\n', "option move: expected a number, got True"),
    ('type = "p2p"\nspeed = 2.0\n', "unknown option 'speed' for trajectory 'p2p'"),
    ('type = "sine"\n[amplitude]\nw = 0.1\n', "unknown option 'amplitude.w' for trajectory 'sine'"),
    ('type = "p2p"\n[[set]]\nt = 0.1\nname = "platform.mass"\nvalue = 5.0\nwhen = 1\n', "set[1]: unknown key when"),
])
def test_wrong_types_and_unknown_keys_in_a_trajectory_file_name_the_key(tmp_path, body, message):
    path = tmp_path / "t.toml"
    path.write_text(body)
    with pytest.raises(UserError) as info:        # TrajectoryError, or tuning's error for [[set]]
        make_trajectory(str(path), HOME)
    text = str(info.value)
    assert text.startswith(f"{path}: {message}"), text
    assert "\n" not in text


def test_a_csv_path_in_a_trajectory_file_is_relative_to_that_file(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "m.csv").write_text("t,x,y,z,roll,pitch,yaw\n0,0,0,0.75,0,0,0\n1,0,0,0.76,0,0,0\n")
    (tmp_path / "sub" / "t.toml").write_text('type = "csv"\npath = "m.csv"\n')
    traj = make_trajectory(str(tmp_path / "sub" / "t.toml"), HOME)
    assert traj.path == tmp_path / "sub" / "m.csv" and traj.duration_s == 1.0
