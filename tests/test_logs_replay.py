"""Reproducible runs: the MCAP keeps the FMU, platform file and trajectory source; all three files
share one start time and the project revision; `stewart replay` re-runs from the MCAP alone."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


def stewart(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipelines.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=900, env=dict(os.environ))


@pytest.fixture(scope="module")
def csv_run(tmp_path_factory) -> Path:
    """A short run along a CSV trajectory given by a relative path."""
    work = tmp_path_factory.mktemp("work")
    t = np.linspace(0.0, 0.4, 9)
    rows = ["t,x,y,z,roll,pitch,yaw"] + [f"{v},0,0,{0.75 + 0.05 * v},0,0,{0.1 * v}" for v in t]
    (work / "moves.csv").write_text("\n".join(rows) + "\n")
    proc = stewart("run", "-t", "csv:moves.csv", "--out", "run", "-q", cwd=work)
    assert proc.returncode == 0, proc.stderr
    return work / "run"


def _mcap(path: Path):
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        r = make_reader(fh)
        meta = {m.name: dict(m.metadata) for m in r.iter_metadata()}
        att = {a.name: bytes(a.data) for a in r.iter_attachments()}
    return meta, att


def _rrd_properties(path: Path) -> dict[str, dict]:
    from rerun.chunk import RrdReader

    out: dict[str, dict] = {}
    for ch in RrdReader(path).stream().to_chunks():
        if str(ch.entity_path).startswith("/__properties"):
            rb = ch.to_record_batch()
            for name in rb.schema.names[1:]:
                out.setdefault(str(ch.entity_path), {})[name] = rb.column(name).to_pylist()[0][0]
    return out


def test_mcap_keeps_what_the_run_needs(csv_run):
    meta, att = _mcap(csv_run / "run.mcap")
    assert set(att) == {"StewartPlatform.fmu", "platform.toml", "trajectory.csv", "platform.urdf"}
    assert att["trajectory.csv"] == (csv_run.parent / "moves.csv").read_bytes()
    assert att["platform.toml"] == (REPO / "stewart_core" / "platforms" / "reference.toml").read_bytes()
    run = meta["stewart.run"]
    digests = json.loads(run["attachments"])
    assert {k: hashlib.sha256(v).hexdigest() for k, v in att.items()} == digests
    summary = json.loads((csv_run / "summary.json").read_text())["run"]
    assert digests["StewartPlatform.fmu"] == summary["fmu"]["sha256"]
    # the commit checked out when the run started: HEAD then, HEAD's ancestor now if commits have
    # landed in the working tree since (a test never depends on that)
    rev = run["project_revision"]
    assert rev == summary["project"]["revision"] and len(rev) == 40
    assert subprocess.run(["git", "-C", str(REPO), "merge-base", "--is-ancestor", rev, "HEAD"],
                          capture_output=True, timeout=60).returncode == 0, rev
    assert json.loads(run["project_dirty"]) in (True, False)


def test_one_start_time_in_all_three_files_and_rrd_properties_are_json(csv_run):
    meta, _ = _mcap(csv_run / "run.mcap")
    summary = json.loads((csv_run / "summary.json").read_text())["run"]
    props = _rrd_properties(csv_run / "run.rrd")
    start = int(meta["stewart.run"]["start_time_ns"])
    assert summary["start_time_ns"] == start
    assert props["/__properties"]["RecordingInfo:start_time"] == start
    assert props["/__properties/run"]["start_time_ns"] == str(start)
    from datetime import datetime

    utc = datetime.fromisoformat(summary["start_time_utc"])
    assert round(utc.timestamp() * 1e6) * 1000 == start
    # the rrd's run properties are the MCAP's stewart.run fields, JSON where structured
    assert props["/__properties/run"] == meta["stewart.run"]
    assert json.loads(props["/__properties/run"]["parameters"])["stroke.max_length"] == 1.05
    result = {k: json.loads(v) for k, v in props["/__properties/result"].items()}
    assert result["failed"] == "" and result["interrupted"] is False and result["steps_done"] == 400


def test_replay_from_the_mcap_alone_is_bit_identical(csv_run, tmp_path):
    """Only run.mcap, copied to an empty directory: the replay uses its attached FMU."""
    alone = tmp_path / "elsewhere"
    alone.mkdir()
    shutil.copy(csv_run / "run.mcap", alone / "run.mcap")
    proc = stewart("replay", str(alone / "run.mcap"), cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "replayed 400 steps" in proc.stdout and "every output bit-identical" in proc.stdout


def test_replay_names_an_output_that_differs_by_one_ulp(csv_run):
    from pipelines.replay import compare, read_recorded

    rec = read_recorded(csv_run / "run.mcap")
    outputs = rec.outputs.copy()
    assert compare(rec, outputs, rec.status, rec.fmi_status) == []
    outputs[123, 3] = np.nextafter(outputs[123, 3], np.inf)
    status = rec.status.copy()
    status[7] = 2
    lines = compare(rec, outputs, status, rec.fmi_status)
    assert len(lines) == 3
    assert lines[0].startswith("actuator_force[4] differs at step 123") and "in 1 steps" in lines[0]
    assert lines[1].startswith("status differs at step 7")
    assert lines[2].startswith("discarded differs at step 7")     # a step with status flags has no valid outputs


def test_replay_of_a_file_without_the_fmu_is_a_clear_error(tmp_path):
    bad = tmp_path / "run.mcap"
    bad.write_bytes(b"not an mcap")
    proc = stewart("replay", str(bad), cwd=tmp_path)
    assert proc.returncode in (1, 2) and "Traceback" not in proc.stderr


@pytest.mark.parametrize(("key", "text", "message"), [
    ("planned_steps", "x", r"stewart.run's planned_steps = 'x' is unusable \(invalid literal"),
    ("planned_steps", "3", r"planned_steps = '3' is unusable \(fewer than the 400 steps recorded\)"),
    ("estimate_derivatives", "maybe", r"estimate_derivatives = 'maybe' is unusable"),
    ("estimate_derivatives", "1", r"estimate_derivatives = '1' is unusable \(not true or false\)"),
    ("parameters", "not json", r"parameters = 'not json' is unusable \(Expecting value"),
    ("parameters", "[1, 2]", r"parameters = '\[1, 2\]' is unusable \(not a JSON object"),
    ("parameters", '{"platform.mass": 80}', r"parameters = .* is unusable \(invalid parameter .* missing"),
    ("parameters", None, r"stewart.run has no parameters"),
    ("variant", "fast", r"variant = 'fast' is unusable \(not one of full, no_spin, massless_legs\)"),
    ("infeasible_pose_policy", "ignore", r"infeasible_pose_policy = 'ignore' is unusable"),
    ("parameter_changes", "{", r"parameter_changes = '\{' is unusable"),
    ("step_size_s", "inf", r"lacks a valid start time or step size"),
    ("step_size_s", "-1", r"lacks a valid start time or step size"),
])
def test_replay_of_damaged_run_metadata_names_the_field(csv_run, monkeypatch, key, text, message):
    """The metadata of a damaged or hand-edited run.mcap is input: each bad field is one UserError
    naming it (exit 2, one line), never a traceback."""
    import mcap.reader

    from pipelines import replay as R
    from pipelines.errors import UserError

    make_reader = mcap.reader.make_reader

    class Damaged:                      # one stewart.run field changed (None: removed)
        def __init__(self, m):
            self.name, self.metadata = m.name, dict(m.metadata)
            if m.name == "stewart.run" and text is None:
                self.metadata.pop(key)
            elif m.name == "stewart.run":
                self.metadata[key] = text

    def reader(*args, **kwargs):
        r = make_reader(*args, **kwargs)
        metadata = r.iter_metadata
        r.iter_metadata = lambda: (Damaged(m) for m in metadata())
        return r

    monkeypatch.setattr(mcap.reader, "make_reader", reader)
    with pytest.raises(UserError, match=message) as info:
        R.replay(csv_run / "run.mcap")
    assert "\n" not in str(info.value) and str(csv_run / "run.mcap") in str(info.value)
