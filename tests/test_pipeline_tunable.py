"""`stewart run --set TIME:NAME=VALUE` (and a TOML trajectory's [[set]] tables) change tunable FMU
parameters during a run, `--policy` chooses the infeasible-pose policy: the forces follow the
parameters in effect at each step, both log files and summary.json record the policy and every
change, `stewart replay` reproduces them, and every mistake is one line and exit 2 before the run."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import stewart_core as sc
from pipelines.checks import read_mcap_topic
from pipelines.schemas import leg_values

REPO = Path(__file__).resolve().parents[1]
CHANGE_T = 0.5            # s
STEP = 1e-3               # s
NEW_MASS = 120.0          # kg
#: Up and down beyond both stroke ends and back (legs longer than 1.05 m from about 0.28 to 0.72 s,
#: shorter than 0.68 m from about 1.21 to 1.79 s): 2000 steps.
OUT_OF_STROKE = ["-t", "sine", "-o", "amplitude=0,0,0.3,0,0,0", "-o", "frequency=0.5,0.5,0.5,0.5,0.5,0.5",
                 "--duration", "2"]
N_OUT = 2000
#: What fmi2DoStep returns for an infeasible step under each policy (FMI 2.0 status codes:
#: fmi2OK 0, fmi2Warning 1, fmi2Discard 2), as docs/fmu.md states the policies.
INFEASIBLE_FMI_STATUS = {"discard": 2, "warning": 1, "hold": 0}


def stewart(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipelines.cli", *args], cwd=cwd or REPO, capture_output=True,
                          text=True, timeout=240, env=dict(os.environ))


@pytest.fixture(scope="module")
def fmu_file() -> Path:
    from pipelines.runner import ensure_fmu

    return ensure_fmu(None, lambda m: None)


@pytest.fixture(scope="module")
def payload_run(tmp_path_factory, fmu_file) -> Path:
    """A sine run whose payload goes from the reference platform's 80 kg to 120 kg at 0.5 s."""
    out = tmp_path_factory.mktemp("payload") / "run"
    proc = stewart("run", "-t", "sine", "--duration", "1.2", "--set", f"{CHANGE_T}:platform.mass={NEW_MASS:g}",
                   "--fmu", str(fmu_file), "--out", str(out), "-q")
    assert proc.returncode == 0, proc.stderr
    return out


def _mcap_meta(path: Path) -> dict[str, dict[str, str]]:
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        return {m.name: dict(m.metadata) for m in make_reader(fh).iter_metadata()}


def _rrd(path: Path) -> tuple[dict[str, dict], list[tuple[int, str]]]:
    """The rrd's recording properties (entity -> field -> value) and its /events rows (step, text)."""
    from rerun.chunk import RrdReader

    props: dict[str, dict] = {}
    events: list[tuple[int, str]] = []
    for ch in RrdReader(path).stream().to_chunks():
        rb = ch.to_record_batch()
        names = rb.schema.names
        if str(ch.entity_path).startswith("/__properties"):
            for name in names[1:]:
                props.setdefault(str(ch.entity_path), {})[name] = rb.column(name).to_pylist()[0][0]
        elif str(ch.entity_path) == "/events":
            steps = rb.column(names.index("step")).to_pylist()
            texts = rb.column(names.index("TextLog:text")).to_pylist()
            events += [(s, t[0]) for s, t in zip(steps, texts, strict=True)]
    return props, events


def _legs(path: Path) -> np.ndarray:
    """(n, 6) actuator force [N] of every step in run.mcap."""
    return np.array([leg_values(m, "actuator_force") for _, m in read_mcap_topic(path, "/legs")])


def _inputs(path: Path) -> dict[str, np.ndarray]:
    msgs = [m for _, m in read_mcap_topic(path, "/inputs")]
    return {g: np.array([getattr(m, g) for m in msgs]) for g in ("pose", "pose_dot", "pose_ddot", "f_ext", "m_ext")}


def _platform(mass_kg: float) -> sc.PlatformParams:
    flat = sc.flatten_params(sc.builtin_params("reference"))
    flat["platform.mass"] = mass_kg
    return sc.unflatten_params(flat, name=f"reference, {mass_kg:g} kg")


# --------------------------------------------------------------------------------------------
# the forces follow the parameters in effect


def test_a_payload_change_gives_the_forces_of_the_new_mass_from_its_communication_point(payload_run):
    """Before 0.5 s the forces are stewart_core's for 80 kg, from 0.5 s on for 120 kg (1e-12 relative),
    at the inputs the MCAP logged."""
    force = _legs(payload_run / "run.mcap")
    x = _inputs(payload_run / "run.mcap")
    k = round(CHANGE_T / STEP)
    assert force.shape == (1200, 6)
    old_mass = sc.builtin_params("reference").platform_mass_kg
    assert old_mass != NEW_MASS
    expected = {}
    for mass in (old_mass, NEW_MASS):
        r = sc.inverse_dynamics_batch(_platform(mass), x["pose"], x["pose_dot"], x["pose_ddot"], f_ext=x["f_ext"],
                                      m_ext=x["m_ext"])
        assert np.all(r.status == 0)
        expected[mass] = r.actuator_force_N
    np.testing.assert_allclose(force[:k], expected[old_mass][:k], rtol=1e-12)
    np.testing.assert_allclose(force[k:], expected[NEW_MASS][k:], rtol=1e-12)
    # the two masses give clearly different forces, so the split at step k is what the test sees
    assert np.min(np.abs(expected[NEW_MASS] - expected[old_mass])) > 10.0


def test_after_the_change_the_run_equals_a_run_with_that_mass_from_the_start(payload_run, fmu_file, tmp_path):
    heavy = tmp_path / "heavy.toml"
    sc.save_params(_platform(NEW_MASS), heavy)
    out = tmp_path / "heavy"
    proc = stewart("run", "-t", "sine", "--duration", "1.2", "-p", str(heavy), "--fmu", str(fmu_file),
                   "--sinks", "mcap", "--out", str(out), "-q")
    assert proc.returncode == 0, proc.stderr
    k = round(CHANGE_T / STEP)
    changed, from_start = _legs(payload_run / "run.mcap"), _legs(out / "run.mcap")
    np.testing.assert_array_equal(changed[k:], from_start[k:])
    assert np.all(changed[:k] != from_start[:k])


def test_a_toml_trajectory_set_table_is_the_same_change_as_the_option(payload_run, fmu_file, tmp_path):
    traj = tmp_path / "heavier.toml"
    traj.write_text(f'type = "sine"\n\n[[set]]\nt = {CHANGE_T}\nname = "platform.mass"\nvalue = {NEW_MASS}\n')
    out = tmp_path / "toml"
    proc = stewart("run", "-t", str(traj), "--duration", "1.2", "--fmu", str(fmu_file), "--sinks", "mcap",
                   "--out", str(out), "-q")
    assert proc.returncode == 0, proc.stderr
    np.testing.assert_array_equal(_legs(out / "run.mcap"), _legs(payload_run / "run.mcap"))
    (change,) = json.loads(_mcap_meta(out / "run.mcap")["stewart.run"]["parameter_changes"])
    assert change["source"] == f"{traj}: set[1]" and change["step"] == round(CHANGE_T / STEP)


# --------------------------------------------------------------------------------------------
# the logs record the change, and the replay applies it


def test_the_change_is_in_the_metadata_the_events_of_both_files_and_the_summary(payload_run):
    k = round(CHANGE_T / STEP)
    old_mass = sc.builtin_params("reference").platform_mass_kg
    run = _mcap_meta(payload_run / "run.mcap")["stewart.run"]
    (change,) = json.loads(run["parameter_changes"])
    assert {key: change[key] for key in ("step", "t_s", "name", "old", "new", "unit")} == {
        "step": k, "t_s": CHANGE_T, "name": "platform.mass", "old": old_mass, "new": NEW_MASS, "unit": "kg"}
    props, rrd_events = _rrd(payload_run / "run.rrd")
    assert props["/__properties/run"]["parameter_changes"] == run["parameter_changes"]
    text = f"platform.mass {old_mass!r} -> {NEW_MASS!r} kg"
    start = int(run["start_time_ns"])
    mcap_events = [(t, m) for t, m in read_mcap_topic(payload_run / "run.mcap", "/events")
                   if m.name == "stewart.parameters"]
    assert [(t - start, text in m.message) for t, m in mcap_events] == [(k * 1_000_000, True)]
    assert [(s, text in t) for s, t in rrd_events] == [(k, True)]
    summary = json.loads((payload_run / "summary.json").read_text())
    assert summary["run"]["parameter_changes"] == [change]
    assert summary["run"]["infeasible_pose_policy"] == run["infeasible_pose_policy"] \
        == props["/__properties/run"]["infeasible_pose_policy"] == "hold"


def test_replay_applies_the_recorded_change_bit_identically(payload_run, monkeypatch):
    proc = stewart("replay", str(payload_run))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "replayed 1200 steps" in proc.stdout and "every output bit-identical" in proc.stdout
    # with the changes not set, the replay differs from the change's step on: it really applies them
    from pipelines.fmu_session import FmuSession
    from pipelines.replay import replay

    monkeypatch.setattr(FmuSession, "set_parameters", lambda self, changes: None)
    result = replay(payload_run)
    assert any(line.startswith(f"actuator_force[1] differs at step {round(CHANGE_T / STEP)}:")
               for line in result.mismatches), result.mismatches


def test_stewart_check_passes_on_a_run_with_changes(payload_run):
    proc = stewart("check", str(payload_run))
    assert proc.returncode == 0, proc.stdout + proc.stderr


# --------------------------------------------------------------------------------------------
# the policies


@pytest.fixture(scope="module")
def policy_runs(tmp_path_factory, fmu_file) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("policies")
    runs = {}
    for name in INFEASIBLE_FMI_STATUS:
        out = root / name
        proc = stewart("run", *OUT_OF_STROKE, "--policy", name, "--fmu", str(fmu_file), "--out", str(out), "-q")
        assert proc.returncode == 0, proc.stderr
        runs[name] = out
    return runs


def _status(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(fmi_status, discarded) of every step in run.mcap."""
    msgs = [m for _, m in read_mcap_topic(path, "/status")]
    return np.array([m.fmi_status for m in msgs]), np.array([m.discarded for m in msgs])


def _infeasible(path: Path) -> np.ndarray:
    """Steps whose logged inputs the kernel flags (stroke, singularity, ...): computed independently."""
    x = _inputs(path)
    r = sc.inverse_dynamics_batch(sc.builtin_params("reference"), x["pose"], x["pose_dot"], x["pose_ddot"])
    return r.status != 0


@pytest.mark.parametrize("policy", list(INFEASIBLE_FMI_STATUS))
def test_each_policy_runs_an_out_of_stroke_move_to_the_end_and_the_logs_name_it(policy_runs, policy):
    out = policy_runs[policy]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["run"]["steps_done"] == summary["run"]["steps_planned"] == N_OUT
    fmi_status, discarded = _status(out / "run.mcap")
    infeasible = _infeasible(out / "run.mcap")
    assert len(fmi_status) == N_OUT and 200 < infeasible.sum() < N_OUT - 200
    np.testing.assert_array_equal(discarded, infeasible)
    np.testing.assert_array_equal(fmi_status, np.where(infeasible, INFEASIBLE_FMI_STATUS[policy], 0))
    assert summary["status"]["discarded_steps"] == infeasible.sum()
    # the outputs of an infeasible step are the last valid ones, held
    force = _legs(out / "run.mcap")
    last_valid = np.maximum.accumulate(np.where(infeasible, -1, np.arange(N_OUT)))
    np.testing.assert_array_equal(force[infeasible], force[last_valid[infeasible]])
    # the FMU accepted every infeasible step (with discard: the runner's repeat of it), so it counts
    # each segment's held steps when the pose is feasible again
    edges = np.flatnonzero(np.diff(infeasible.astype(int))) + 1          # first steps of the segments
    starts, ends = edges[infeasible[edges]], edges[~infeasible[edges]]
    assert len(starts) == len(ends) == 2
    back = {e["step"]: e["message"] for e in summary["status"]["events"] if e["status"] == 0}
    assert sorted(back) == ends.tolist()
    for a, b in zip(starts, ends, strict=True):
        assert f"feasible again after {b - a} held steps" in back[b], back[b]
    run = _mcap_meta(out / "run.mcap")["stewart.run"]
    props, _ = _rrd(out / "run.rrd")
    assert summary["run"]["infeasible_pose_policy"] == run["infeasible_pose_policy"] \
        == props["/__properties/run"]["infeasible_pose_policy"] == policy


@pytest.mark.parametrize("policy", list(INFEASIBLE_FMI_STATUS))
def test_each_policy_replays_bit_identically(policy_runs, policy):
    proc = stewart("replay", str(policy_runs[policy]))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "every output bit-identical" in proc.stdout


def test_the_default_policy_is_the_fmus(policy_runs, fmu_file, tmp_path):
    from fmu import stewart_platform_interface as interface

    out = tmp_path / "default"
    proc = stewart("run", *OUT_OF_STROKE, "--fmu", str(fmu_file), "--sinks", "mcap", "--out", str(out), "-q")
    assert proc.returncode == 0, proc.stderr
    name = interface.POLICIES[interface.DEFAULT_POLICY][0]
    assert _mcap_meta(out / "run.mcap")["stewart.run"]["infeasible_pose_policy"] == name
    np.testing.assert_array_equal(_status(out / "run.mcap")[0], _status(policy_runs[name] / "run.mcap")[0])


def test_the_policy_can_change_during_the_run(fmu_file, tmp_path):
    out = tmp_path / "switch"
    proc = stewart("run", *OUT_OF_STROKE, "--policy", "hold", "--set", "1:infeasible_pose_policy=discard",
                   "--fmu", str(fmu_file), "--sinks", "mcap", "--out", str(out), "-q")
    assert proc.returncode == 0, proc.stderr
    fmi_status, _ = _status(out / "run.mcap")
    infeasible = _infeasible(out / "run.mcap")
    after = np.arange(len(fmi_status)) >= 1000
    assert infeasible[~after].any() and infeasible[after].any()
    np.testing.assert_array_equal(fmi_status, np.where(infeasible & after, INFEASIBLE_FMI_STATUS["discard"], 0))
    proc = stewart("replay", str(out))
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_a_longer_stroke_makes_the_upper_excursion_feasible_for_the_fmu_and_the_summary(fmu_file, tmp_path):
    """stroke.max_length 1.05 -> 1.2 m at 0.1 s: the legs' excursion to ~1.12 m (0.28-0.72 s) is then
    inside the stroke, for the FMU (valid outputs) and for the summary's leg events; the one below
    0.68 m (1.21-1.79 s) is not."""
    out = tmp_path / "stroke"
    proc = stewart("run", *OUT_OF_STROKE, "--set", "0.1:stroke.max_length=1.2", "--fmu", str(fmu_file),
                   "--sinks", "mcap", "--out", str(out), "-q")
    assert proc.returncode == 0, proc.stderr
    x = _inputs(out / "run.mcap")
    flat = sc.flatten_params(sc.builtin_params("reference"))
    flat["stroke.max_length"] = 1.2
    longer = sc.inverse_dynamics_batch(sc.unflatten_params(flat), x["pose"], x["pose_dot"], x["pose_ddot"])
    _, discarded = _status(out / "run.mcap")
    np.testing.assert_array_equal(discarded, longer.status != 0)
    assert discarded.any() and (_infeasible(out / "run.mcap") & ~discarded).sum() > 200
    legs = json.loads((out / "summary.json").read_text())["legs"]
    assert [leg["status_events"] for leg in legs] == [1] * 6


# --------------------------------------------------------------------------------------------
# mistakes: one line, exit 2, before the run starts


@pytest.mark.parametrize("args, expected", [
    (["--set", "0.5:home.z=0.8"], "--set 0.5:home.z=0.8: parameter home.z is fixed"),
    (["--set", "0.5:leg[1].base_joint.x=0.5"], "parameter leg[1].base_joint.x is fixed"),
    (["--set", "0.5:estimate_derivatives=1"], "parameter estimate_derivatives is fixed"),
    (["--set", "0.5:platform.mas=100"], "unknown parameter 'platform.mas'"),
    (["--set", "0.5:platform.mass=-3"], "--set 0.5:platform.mass=-3: invalid parameter platform.mass = -3.0"),
    (["--set", "0.5:friction.prismatic=-1"], "invalid parameter friction.prismatic = -1.0"),
    (["--set", "0.5:platform.mass=heavy"], "platform.mass takes a number, got 'heavy'"),
    (["--set", "0.5:platform.mass=inf"], "must be a finite number"),
    (["--set", "0.5:stroke.max_length=0.7"], "outside the stroke"),
    (["--set", "0.5:variant=fast"], "'fast' is no variant"),
    (["--set", "0.5:infeasible_pose_policy=3"], "'3' is no infeasible_pose_policy"),
    (["--set", "3:platform.mass=100"], "the time 3 s is after the run's last communication point t = 2.999 s"),
    (["--set", "2.9995:platform.mass=100"], "the time 2.9995 s is after the run's last communication point"),
    (["--set=-0.5:platform.mass=100"], "the time -0.5 s is before the run starts"),
    (["--set", "soon:platform.mass=100"], "the time 'soon' is not a finite number"),
    (["--set", "0.5platform.mass=100"], "expected TIME:NAME=VALUE"),
    (["--set", "0.5:platform.mass=100", "--set", "0.4995:platform.mass=90"],
     "platform.mass is already set at the same communication point"),
    (["--policy", "ignore"], "invalid choice: 'ignore'"),
])
def test_a_bad_change_or_policy_is_one_line_and_exit_2_before_the_run(args, expected, fmu_file, tmp_path):
    out = tmp_path / "never"
    proc = stewart("run", *args, "--fmu", str(fmu_file), "--out", str(out))
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert expected in lines[-1], proc.stderr
    assert "Traceback" not in proc.stderr and not out.exists()
    if not args[0].startswith("--policy"):
        assert len(lines) == 1, proc.stderr


def test_an_fmu_that_keeps_the_parameter_fixed_is_refused_before_the_run(fmu_file, tmp_path):
    """A --fmu whose modelDescription says platform.mass is fixed (an older build): one line, exit 2."""
    import re
    import zipfile

    older = tmp_path / "older.fmu"
    with zipfile.ZipFile(fmu_file) as src, zipfile.ZipFile(older, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data, n = re.subn(rb'(name="platform\.mass"[^>]*variability=")tunable"', rb'\1fixed"', data)
                assert n == 1
            dst.writestr(item, data)
    out = tmp_path / "never"
    proc = stewart("run", "--set", "0.5:platform.mass=100", "--fmu", str(older), "--out", str(out))
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stderr.strip().splitlines() == [
        f"stewart run: error: --set 0.5:platform.mass=100: the FMU {older} does not let platform.mass change during "
        "a run (variability \"fixed\" in its modelDescription; an older build? rebuild it with `stewart build-fmu`)"]
    assert not out.exists()


@pytest.mark.parametrize("table, expected", [
    ('[[set]]\nt = 0.5\nname = "platform.mass"\n', "set[1]: missing value"),
    ('[[set]]\nt = 0.5\nname = "platform.mass"\nvalue = 1\nwhen = 2\n', "set[1]: unknown key when"),
    ('[[set]]\nt = 0.5\nname = "home.z"\nvalue = 0.8\n', "set[1]: parameter home.z is fixed"),
    ('[[set]]\nt = 0.1\nname = "variant"\nvalue = "no_spin"\n[[set]]\nt = 0.5\nname = "platform.mass"\n'
     'value = 0\n', "set[2]: invalid parameter platform.mass = 0.0"),
    ('set = 5\n', "set must be [[set]] tables"),
])
def test_a_bad_set_table_names_the_file_and_the_entry(table, expected, fmu_file, tmp_path):
    traj = tmp_path / "traj.toml"
    traj.write_text('type = "p2p"\n' + table)
    proc = stewart("run", "-t", str(traj), "--fmu", str(fmu_file), "--out", str(tmp_path / "never"))
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stderr.strip().splitlines() == [proc.stderr.strip()]
    assert f"{traj}" in proc.stderr and expected in proc.stderr, proc.stderr


def test_a_time_is_applied_at_the_first_communication_point_at_or_after_it():
    from pipelines.tuning import step_at

    h = 1e-3
    assert [step_at(t, h) for t in (0.0, 0.5, 0.3, 0.5004, 0.4999, 0.0005)] == [0, 500, 300, 501, 500, 1]
    assert step_at(0.5 + 1e-14, h) == 500        # within 1e-9 h of a point: that point
    assert [step_at(t, 0.002) for t in (0.001, 0.002, 0.0021)] == [1, 1, 2]
