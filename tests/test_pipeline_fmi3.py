"""`stewart run --fmu StewartPlatform-fmi3.fmu`: the runner, replay and sweeps take the FMI 3.0 FMU
(pipelines/fmu3_api.py), and the logs are those of the FMI 2.0 FMU apart from the FMU's identity.

The oracle is the FMI 2.0 run of the same command: summary.json, every MCAP message of every topic
(timestamps relative to the run's start: a run starts at its wall-clock time) and the rrd plots
are equal, with discarded steps, held segments and tunable changes in the run.
"""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

from fmu import build3
from pipelines.checks import read_mcap_topic, read_rrd_scalars

REPO = Path(__file__).resolve().parents[1]
TOPICS = ("/events", "/inputs", "/legs", "/scene", "/status", "/tf")
#: what names the FMU or the run itself (its id, wall-clock start, speed)
IDENTITY = {"run_id", "start_time_utc", "start_time_ns", "fmu", "steps_per_s", "wall_s", "fmu_guid", "attachments",
            "command"}


def stewart(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipelines.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300, env={**os.environ})


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    from pipelines.runner import ensure_fmu

    root = tmp_path_factory.mktemp("fmi3_runs")
    fmus = {"fmi2": ensure_fmu(None, lambda m: None), "fmi3": build3.build_fmu3(root)}
    out = {}
    for name, fmu in fmus.items():
        proc = stewart("run", "--fmu", str(fmu), "--out", str(root / name), "--policy", "discard", "-t", "sine",
                       "-o", "amplitude.z=0.4", "--duration", "0.4", "--set", "0.1:platform.mass=95",
                       "--set", "0.3:infeasible_pose_policy=2", "-q", cwd=root)
        assert proc.returncode == 0, proc.stderr
        out[name] = root / name
    return out


def _without_identity(doc):
    if isinstance(doc, dict):
        return {k: _without_identity(v) for k, v in doc.items() if k not in IDENTITY}
    if isinstance(doc, list):
        return [_without_identity(v) for v in doc]
    return doc


def test_summary_is_the_fmi2_runs_apart_from_the_fmu_identity(runs):
    a, b = (json.loads((runs[k] / "summary.json").read_text()) for k in ("fmi2", "fmi3"))
    assert _without_identity(a) == _without_identity(b)
    assert a["run"]["fmu"]["fmi_version"] == "2.0" and b["run"]["fmu"]["fmi_version"] == "3.0"
    assert b["run"]["fmu"]["guid"] == build3.built_token3(runs["fmi3"].parent / build3.FMU_NAME)
    assert a["run"]["fmu"]["guid"] != b["run"]["fmu"]["guid"]


def _relative(message, start_ns: int):
    """The message with every google.protobuf.Timestamp made relative to the run's start."""
    for field, value in message.ListFields():
        if field.message_type is None:
            continue
        items = list(value) if hasattr(value, "append") else [value]      # a repeated field or one message
        for item in items:
            if field.message_type.full_name == "google.protobuf.Timestamp":
                ns = item.seconds * 10**9 + item.nanos - start_ns
                item.seconds, item.nanos = divmod(ns, 10**9)
            else:
                _relative(item, start_ns)
    return message.SerializeToString(deterministic=True)


def test_every_mcap_message_and_rrd_plot_is_the_fmi2_runs(runs):
    starts = {k: int(json.loads((runs[k] / "summary.json").read_text())["run"]["start_time_ns"]) for k in runs}
    for topic in TOPICS:
        a, b = (read_mcap_topic(runs[k] / "run.mcap", topic) for k in ("fmi2", "fmi3"))
        assert len(a) == len(b) and a, topic
        for (ta, ma), (tb, mb) in zip(a, b, strict=True):
            assert ta - starts["fmi2"] == tb - starts["fmi3"], topic
            assert _relative(ma, starts["fmi2"]) == _relative(mb, starts["fmi3"]), topic
    events = [m.message for _, m in read_mcap_topic(runs["fmi3"] / "run.mcap", "/events")]
    assert any("discarded" in e for e in events)
    for entity in ("/plots/actuator_force", "/plots/leg_length", "/plots/leg_rate", "/plots/status"):
        (sa, va), (sb, vb) = (read_rrd_scalars(runs[k] / "run.rrd", entity) for k in ("fmi2", "fmi3"))
        assert len(sa) and (sa == sb).all() and va.tobytes() == vb.tobytes(), entity


def test_replay_of_the_fmi3_run_is_bit_identical(runs):
    proc = stewart("replay", str(runs["fmi3"]), cwd=runs["fmi3"].parent)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "bit-identical" in proc.stdout


def test_a_sweep_case_on_the_fmi3_fmu_gives_the_fmi2_fmus_metrics(runs):
    """The sweep workers' FmuSession (sweeps/case.py) on both FMUs: the same metrics, case by case,
    with one instance reset between cases."""
    from pipelines.runner import ensure_fmu
    from sweeps.case import WorkerFmu
    from sweeps.design import load_study

    study = load_study(REPO / "examples" / "sweep_payload.toml")
    cases = [study.cases[0], study.cases[-1]]
    workers = [WorkerFmu(ensure_fmu(None, lambda m: None)), WorkerFmu(runs["fmi3"].parent / build3.FMU_NAME)]
    try:
        for case in cases:
            a, b = (w.simulate(case) for w in workers)
            assert a.keys() == b.keys() and a
            for key in a:
                assert pickle.dumps(a[key]) == pickle.dumps(b[key]), (case.case_id, key)     # bit for bit
        assert workers[1].resets == 1
    finally:
        for w in workers:
            w.close()
