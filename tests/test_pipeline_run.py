"""End-to-end: `stewart run` writes MCAP + rrd whose every step matches the FMU's own outputs,
both files pass the rerun CLI checks, and interruptions / user mistakes end cleanly."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import stewart_core as sc
from pipelines.checks import check_mcap, read_mcap_topic, read_rrd_scalars
from pipelines.schemas import leg_values
from pipelines.tools import rerun_exe

REPO = Path(__file__).resolve().parents[1]
RERUN = rerun_exe()   # the installed rerun-sdk's binary (not a rerun on PATH)


def stewart(*args: str, cwd: Path | None = None, timeout: float = 120, env: dict | None = None):
    """Run the CLI as a user would (a separate process), return the CompletedProcess."""
    return subprocess.run([sys.executable, "-m", "pipelines.cli", *args], cwd=cwd or REPO, capture_output=True,
                          text=True, timeout=timeout, env={**os.environ, **(env or {})})


@pytest.fixture(scope="module")
def fmu_file() -> Path:
    from pipelines.runner import ensure_fmu

    return ensure_fmu(None, lambda m: None)


@pytest.fixture(scope="module")
def default_run(tmp_path_factory, fmu_file) -> Path:
    """`stewart run` with no options at all, in an empty working directory."""
    cwd = tmp_path_factory.mktemp("cwd")
    proc = stewart("run", cwd=cwd)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    runs = list((cwd / "logs").iterdir())
    assert len(runs) == 1 and runs[0].name.endswith("-p2p")
    assert "peak F [N]" in proc.stdout and "run.rrd" in proc.stdout
    return runs[0]


def _reference_forces(fmu: Path, inputs: np.ndarray, h: float) -> np.ndarray:
    """Step the FMU independently with fmpy's high-level API and the logged inputs."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    flat = sc.flatten_params(sc.builtin_params("reference"))
    axes = ("x", "y", "z", "roll", "pitch", "yaw")
    in_vr = [vr[f"{g}.{a}"] for g in ("pose", "pose_dot", "pose_ddot") for a in axes]
    in_vr += [vr[f"{g}.{a}"] for g in ("f_ext", "m_ext") for a in "xyz"]
    out_vr = [vr[f"actuator_force[{i}]"] for i in range(1, 7)]
    unzip = extract(str(fmu))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="check")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.setReal([vr[k] for k in flat], list(flat.values()))
    slave.setReal(in_vr, list(inputs[0]))
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    out = np.empty((len(inputs), 6))
    for k, row in enumerate(inputs):
        slave.setReal(in_vr, list(row))
        slave.doStep(k * h, h)
        out[k] = slave.getReal(out_vr)
    slave.terminate()
    slave.freeInstance()
    shutil.rmtree(unzip, ignore_errors=True)
    return out


def test_every_step_in_both_logs_matches_the_fmu(default_run, fmu_file):
    summary = json.loads((default_run / "summary.json").read_text())
    n = summary["run"]["steps_planned"]
    h = summary["run"]["step_size_s"]
    assert n == 3000 and summary["run"]["steps_done"] == n and not summary["run"]["interrupted"]
    mcap = default_run / "run.mcap"
    assert check_mcap(mcap) == []
    legs = read_mcap_topic(mcap, "/legs")
    inputs = read_mcap_topic(mcap, "/inputs")
    assert len(legs) == len(inputs) == n
    start = int(summary["run"].get("start_time_ns", 0)) or legs[0][0]
    times = np.array([t for t, _ in legs])
    np.testing.assert_array_equal(times - times[0], np.round(np.arange(n) * h * 1e9).astype(np.int64))
    assert times[0] >= start
    for t, m in legs[:5]:
        assert m.timestamp.ToNanoseconds() == t
    logged = np.array([leg_values(m, "actuator_force") for _, m in legs])
    rows = np.array([[*m.pose, *m.pose_dot, *m.pose_ddot, *m.f_ext, *m.m_ext] for _, m in inputs])
    reference = _reference_forces(fmu_file, rows, h)
    np.testing.assert_array_equal(logged, reference)
    # the inputs are the trajectory's, sampled at t_k = k h
    from pipelines.trajectories import make_trajectory

    traj = make_trajectory("p2p", sc.builtin_params("reference").home_pose)
    pose, _, pdd = traj.sample(np.arange(n) * h)
    np.testing.assert_allclose(rows[:, :6], pose, atol=1e-15)
    np.testing.assert_allclose(rows[:, 12:18], pdd, atol=1e-12)
    steps, values = read_rrd_scalars(default_run / "run.rrd", "/plots/actuator_force")
    np.testing.assert_array_equal(steps, np.arange(n))
    np.testing.assert_array_equal(values, reference)
    # summary table numbers come from the same data
    leg1 = summary["legs"][0]
    assert leg1["peak_abs_force_N"] == pytest.approx(np.abs(reference[:, 0]).max())
    assert leg1["rms_force_N"] == pytest.approx(np.sqrt(np.mean(reference[:, 0] ** 2)))


def test_mcap_has_foxglove_schemas_metadata_and_scene(default_run):
    from mcap.reader import make_reader

    with open(default_run / "run.mcap", "rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        summ = reader.get_summary()
        schemas = {ch.topic: summ.schemas[ch.schema_id].name for ch in summ.channels.values()}
        assert schemas["/tf"] == "foxglove.FrameTransforms"
        assert schemas["/scene"] == "foxglove.SceneUpdate"
        # /events has a channel only once a message is on it (the writer declares channels lazily);
        # the default run never changes status, test_events_* cover a run that does
        assert "/events" not in schemas
        assert {schemas[t] for t in ("/legs", "/status", "/inputs")} == {
            "stewart.LegStates", "stewart.PlatformStatus", "stewart.PlatformInputs"}
        assert all(ci.compression == "lz4" and ci.message_index_offsets for ci in summ.chunk_indexes)   # the default
        assert len(summ.chunk_indexes) >= 3                 # one per second of sim time at least
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    run = meta["stewart.run"]
    assert run["fmu_guid"].startswith("{")
    assert json.loads(run["parameters"])["platform.mass"] == 80.0
    assert json.loads(run["trajectory"])["kind"] == "p2p"
    assert "rerun-sdk" in json.loads(run["versions"])
    assert meta["stewart.result"]["interrupted"] == "false"
    scene = read_mcap_topic(default_run / "run.mcap", "/scene")
    ids = {e.id for e in scene[0][1].entities}
    assert {"base", "platform", "leg1", "leg6_rod"} <= ids


def test_zstd_compression_keeps_every_message(tmp_path, fmu_file):
    """`--mcap-compression zstd` changes only how the chunks are compressed: the same messages on
    every topic at the same times after the start, the same leg states and inputs, and `stewart
    check` accepts both files (the messages' own stamps differ by the runs' start times)."""
    from mcap.reader import make_reader

    def read(path: Path) -> tuple[set[str], list[tuple[str, int]]]:
        with open(path, "rb") as fh:
            reader = make_reader(fh, validate_crcs=True)
            kinds = {ci.compression for ci in reader.get_summary().chunk_indexes}
            msgs = [(ch.topic, m.log_time) for _, ch, m in reader.iter_messages(log_time_order=True)]
        return kinds, [(topic, t - msgs[0][1]) for topic, t in msgs]

    files = {}
    for kind in ("lz4", "zstd"):
        out = tmp_path / kind
        proc = stewart("run", "--fmu", str(fmu_file), "-t", "sine", "--duration", "0.5", "-q", "--sinks", "mcap",
                       "--mcap-compression", kind, "--out", str(out))
        assert proc.returncode == 0, proc.stderr
        assert check_mcap(out / "run.mcap") == []
        files[kind] = out / "run.mcap"
    (lz4_kinds, lz4), (zstd_kinds, zstd) = read(files["lz4"]), read(files["zstd"])
    assert lz4_kinds == {"lz4"} and zstd_kinds == {"zstd"}
    assert len(lz4) > 4 * 500 and lz4 == zstd
    for topic in ("/legs", "/inputs"):
        a, b = read_mcap_topic(files["lz4"], topic), read_mcap_topic(files["zstd"], topic)
        assert len(a) == len(b) == 500
        for (_, ma), (_, mb) in zip(a, b, strict=True):   # classes of two files' schemas: compare the bytes
            ma.ClearField("timestamp")
            mb.ClearField("timestamp")
            assert ma.SerializeToString() == mb.SerializeToString()


def test_rerun_cli_checks_pass(default_run):
    proc = subprocess.run([RERUN, "mcap", "check", str(default_run / "run.mcap")], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    proc = subprocess.run([RERUN, "rrd", "verify", str(default_run / "run.rrd")], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    from rerun.chunk import RrdReader

    assert len(RrdReader(default_run / "run.rrd").blueprints()) == 1   # default blueprint stored


def test_check_and_summary_commands(default_run):
    proc = stewart("check", str(default_run))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    proc = stewart("summary", str(default_run))
    assert proc.returncode == 0 and "RMS F [N]" in proc.stdout
    proc = stewart("view", str(default_run), "--print")
    assert proc.returncode == 0 and "rerun " in proc.stdout


def test_help_on_every_subcommand():
    exe = shutil.which("stewart")
    cmd = [exe] if exe else [sys.executable, "-m", "pipelines.cli"]
    for sub in ("run", "build-fmu", "validate-fmu", "trajectories", "platforms", "view", "check", "summary"):
        proc = subprocess.run([*cmd, sub, "--help"], capture_output=True, text=True, timeout=60)
        assert proc.returncode == 0 and "usage:" in proc.stdout, sub
    proc = subprocess.run([*cmd, "trajectories"], capture_output=True, text=True, timeout=60)
    assert "p2p" in proc.stdout and "csv" in proc.stdout


def _wait_for_chunks(path: Path, min_bytes: int, proc: subprocess.Popen, timeout: float = 300) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if path.exists() and path.stat().st_size >= min_bytes:
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    raise AssertionError(f"{path} did not grow to {min_bytes} bytes")


def _popen(*args: str, env: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "pipelines.cli", *args], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, **(env or {})})


@pytest.mark.parametrize("in_process", [False, True], ids=["log-writer-process", "in-process"])
def test_ctrl_c_leaves_finalised_files(tmp_path, fmu_file, in_process):
    out = tmp_path / "run"
    args = ["run", "-t", "sine", "--duration", "120", "--out", str(out)]
    args += ["--in-process-sinks"] if in_process else []
    proc = _popen(*args)
    _wait_for_chunks(out / "run.mcap", 1_500_000, proc)       # a few one-second chunks are on disk
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "interrupted" in stdout + stderr
    assert check_mcap(out / "run.mcap") == []
    summary = json.loads((out / "summary.json").read_text())
    assert summary["run"]["interrupted"] and 0 < summary["run"]["steps_done"] < summary["run"]["steps_planned"]
    legs = read_mcap_topic(out / "run.mcap", "/legs")
    assert len(legs) == summary["run"]["steps_done"]
    verify = subprocess.run([RERUN, "rrd", "verify", str(out / "run.rrd")], capture_output=True, text=True,
                            timeout=300)
    assert verify.returncode == 0, verify.stdout + verify.stderr


def _stream_messages(path: Path) -> tuple[int, int]:
    """(messages, chunks) a stream reader recovers from a possibly truncated MCAP, CRCs checked."""
    from mcap.exceptions import EndOfFile
    from mcap.records import Chunk, Message
    from mcap.stream_reader import StreamReader

    counts = []
    for emit_chunks, kind in ((False, Message), (True, Chunk)):
        n = 0
        with open(path, "rb") as fh:
            try:
                for record in StreamReader(fh, validate_crcs=True, emit_chunks=emit_chunks).records:
                    n += isinstance(record, kind)
            except EndOfFile:   # the record being written when the process died is cut short
                pass
        counts.append(n)
    return counts[0], counts[1]


def test_sigkill_leaves_flushed_chunks_readable(tmp_path, fmu_file):
    out = tmp_path / "run"
    proc = _popen("run", "-t", "sine", "--duration", "120", "--out", str(out), "--in-process-sinks")
    _wait_for_chunks(out / "run.mcap", 2_000_000, proc)
    proc.kill()
    proc.communicate(timeout=300)
    messages, chunks = _stream_messages(out / "run.mcap")
    assert chunks >= 2 and messages >= 2 * 4000           # >= 2 s of sim time, 4 messages per step
    assert not (out / "summary.json").exists() or json.loads((out / "summary.json").read_text())


def test_sigkill_of_the_runner_lets_the_log_writer_finish(tmp_path, fmu_file):
    out = tmp_path / "run"
    proc = _popen("run", "-t", "sine", "--duration", "120", "--out", str(out))
    _wait_for_chunks(out / "run.mcap", 1_500_000, proc)
    proc.kill()
    proc.communicate(timeout=300)
    end = time.monotonic() + 300
    while time.monotonic() < end and check_mcap(out / "run.mcap"):
        time.sleep(0.2)
    assert check_mcap(out / "run.mcap") == []      # finalised by the orphaned writer on EOF


def test_trajectory_leaving_the_workspace_is_logged_and_the_run_continues(tmp_path, fmu_file):
    out = tmp_path / "run"
    proc = stewart("run", "-t", "p2p", "-o", "end=0,0,1.35,0,0,0", "-o", "move=1", "-o", "hold=0.2",
                   "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "discarded" in proc.stdout and "the run continued" in proc.stdout
    summary = json.loads((out / "summary.json").read_text())
    st = summary["status"]
    assert st["discarded_steps"] > 0 and st["valid_steps"] > 0
    assert summary["run"]["steps_done"] == summary["run"]["steps_planned"]
    assert any("stroke limit" in e["flags"] for e in st["events"])
    assert all(leg["status_events"] >= 1 for leg in summary["legs"])
    events = read_mcap_topic(out / "run.mcap", "/events")
    assert events and "stroke limit" in events[0][1].message
    status = read_mcap_topic(out / "run.mcap", "/status")
    assert sum(m.discarded for _, m in status) == st["discarded_steps"]


@pytest.mark.parametrize("args, expected", [
    (["-t", "csv:{tmp}/bad.csv"], r"bad.csv, line 3, column 4 \(z\)"),
    (["-t", "{tmp}/missing.csv"], "no such trajectory file"),
    (["-t", "spiral"], "unknown trajectory"),
    (["-o", "speed=3"], "unknown option 'speed'"),
    (["-p", "{tmp}/bad.toml"], "bad.toml"),
    (["-p", "hexapod"], "unknown platform"),
    (["--out", "{tmp}/afile/sub"], "cannot create the output directory"),
    (["--step", "0"], "must be > 0"),
    (["--sinks", "csv"], "unknown sink"),
    (["--mcap-compression", "gzip"], "invalid choice: 'gzip'"),
])
def test_user_mistakes_give_a_clear_message_and_exit_2(tmp_path, args, expected):
    (tmp_path / "bad.csv").write_text("t,x,y,z,roll,pitch,yaw\n0,0,0,0.75,0,0,0\n0.1,0,0,oops,0,0,0\n")
    (tmp_path / "bad.toml").write_text("name = 'x'\n[stroke]\nmin_length_m = 1\n")
    (tmp_path / "afile").write_text("not a directory")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in args]
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / "o")]
    proc = stewart("run", *argv)
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr
    import re

    assert re.search(expected, proc.stderr), proc.stderr
