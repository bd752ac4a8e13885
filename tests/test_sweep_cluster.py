"""Studies on a local Dask cluster of two worker processes: the results equal the cases run one by one
(and the kernel evaluated on the same samples), a failing case is recorded while the study goes on,
an interrupted study resumes without re-running finished cases, and each worker extracts the FMU
once and resets it between cases.  Also the workspace mode on the cluster and the command end to end."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import stewart_core as sc
from sweeps import results
from sweeps.case import RUN_COLUMNS, FmuBlob, run_case
from sweeps.cluster import run_cases
from sweeps.design import Study, load_study

REPO = Path(__file__).resolve().parents[1]

STUDY = """
[study]
name = "mini"
step_size = 0.002
duration = 0.16
[trajectory]
type = "p2p"
move = 0.16
hold = 0.0
[factors]
"platform.mass" = [30.0, 80.0]
"friction.prismatic" = [0.0, 150.0]
"variant" = ["full", "massless_legs"]
"""


@pytest.fixture(scope="module")
def client():
    from sweeps.cluster import connect

    with connect(None, workers=2) as c:
        yield c


@pytest.fixture(scope="module")
def blob() -> FmuBlob:
    from pipelines.runner import ensure_fmu

    return FmuBlob.read(ensure_fmu(None, lambda m: None))


@pytest.fixture
def study(tmp_path) -> Study:
    path = tmp_path / "mini.toml"
    path.write_text(textwrap.dedent(STUDY))
    return load_study(path)


def with_failing_case(study: Study) -> tuple[Study, str]:
    """The study plus one invalid case (it never passed the file's checks: a negative mass written
    straight into the case; its worker finds it)."""
    bad = dataclasses.replace(study.cases[0], index=len(study.cases), case_id="f" * 16,
                              factors={**study.cases[0].factors, "platform.mass": -5.0})
    return dataclasses.replace(study, cases=[*study.cases[:3], bad, *study.cases[3:]]), bad.case_id


def comparable(row: dict) -> dict:
    """A row without the columns on how it ran, NaN made equal to NaN (for a bitwise comparison)."""
    return {k: "nan" if isinstance(v, float) and v != v else v for k, v in row.items() if k not in RUN_COLUMNS}


def kernel_metrics(case) -> dict[str, np.ndarray]:
    """Peak/RMS force, peak power and length range straight from stewart_core on the case's samples."""
    t = np.arange(case.n_steps) * case.step_size_s
    pose, dot, ddot = case.trajectory.sample(t)
    r = sc.inverse_dynamics_batch(sc.unflatten_params(case.params), pose, dot, ddot, variant=case.variant)
    f, ld, length = r.actuator_force_N, r.leg_rate_m_s, r.leg_length_m
    return {"peak_force_N": np.abs(f).max(0), "rms_force_N": np.sqrt((f ** 2).mean(0)),
            "peak_power_W": np.abs(f * ld).max(0), "min_length_m": length.min(0), "max_length_m": length.max(0)}


def test_cluster_equals_one_by_one_and_failure_is_recorded(client, blob, study, tmp_path):
    full, bad_id = with_failing_case(study)
    run = run_cases(client, full, blob, tmp_path / "out")
    assert run.evaluated == len(full.cases) == 9 and run.skipped == 0 and not run.interrupted
    assert run.failed == 1
    by_id = {r["case_id"]: r for r in run.full_rows()}        # the whole rows (fronts included), from disk
    bad = by_id[bad_id]
    assert bad["ok"] is False and "platform.mass" in bad["error"] and "-5" in bad["error"]
    assert len({r["worker"] for r in run.rows if "worker" in r}) == 2          # both workers took cases

    metric_keys = [k for k in by_id[study.cases[0].case_id] if k.startswith(("leg", "peak", "rms", "stroke"))]
    for case in study.cases:
        row = by_id[case.case_id]
        assert row["ok"], row["error"]
        assert row["discarded_steps"] == 0 and row["steps"] == 80
        direct = run_case(case, blob)                       # the same case, in this process
        assert {k: row[k] for k in metric_keys} == {k: direct[k] for k in metric_keys}
        ref = kernel_metrics(case)                          # independent of the FMU and of sweeps.case
        for name, values in ref.items():
            got = [row[f"leg{i + 1}.{name}"] for i in range(6)]
            np.testing.assert_allclose(got, values, rtol=1e-9, atol=1e-9, err_msg=name)
    # the factors really change the loads
    peaks = {(r["platform.mass"], r["variant"]): r["peak_force_max_N"] for r in run.rows if r["ok"]}
    assert peaks[(80.0, "full")] > peaks[(30.0, "full")] + 50.0

    # the FMU engine, one case per task, gives bitwise the same rows (besides how they ran)
    fmu_run = run_cases(client, full, blob, tmp_path / "fmu", engine="fmu", cases_per_task=1)
    assert fmu_run.tasks == len(full.cases) and run.tasks < len(full.cases)      # the kernel batched cases
    for k_row, f_row in zip(run.full_rows(), fmu_run.full_rows(), strict=True):
        assert f_row["engine"] == "fmu" and k_row["engine"] == "kernel"
        assert comparable(k_row) == comparable(f_row)

    # each worker extracted the FMU once, and every later case on it was a reset (or, after the failed
    # initialisation, a new instance from the same extraction)
    def counts():
        from sweeps.case import _WORKER_FMUS

        return os.getpid(), [(w.instances, w.resets, w.unzip_dir) for w in _WORKER_FMUS.values()]

    per_worker = [r["worker"].split(":")[1] for r in fmu_run.rows if r["ok"]]
    for pid, fmus in client.run(counts).values():
        assert len(fmus) == 1
        instances, resets, _ = fmus[0]
        assert instances + resets == per_worker.count(str(pid))
        assert instances == 1          # the invalid case never reached the FMU

    # the table: one row per case, factors and metrics as columns, the failure with its error
    files = results.write_all(full, run.rows, tmp_path / "out", fronts=run.fronts, table=run.table())
    table = results.read_parquet(files["results table"])
    assert [r["case_id"] for r in table] == [r["case_id"] for r in run.rows]
    # SQL-friendly names in the file (docs/sweeps.md, "Reading the tables")
    assert {"platform_mass", "friction_prismatic", "variant", "leg4_peak_force_N", "error"} <= set(table[0])
    assert [r["leg4_peak_force_N"] for r in table if r["ok"]] == [r["leg4.peak_force_N"] for r in run.rows if r["ok"]]
    report = files["report"].read_text()
    assert "Failed cases" in report and "platform.mass = -5" in report
    assert files["peak force vs variant"].stat().st_size > 10_000


def test_interrupted_study_resumes_and_skips_finished_cases(client, blob, study, tmp_path):
    out = tmp_path / "out"
    seen = []

    def stop_after_three(row):
        seen.append(row["case_id"])
        if len(seen) == 3:
            raise KeyboardInterrupt           # as Ctrl-C in the client's loop

    first = run_cases(client, study, blob, out, on_row=stop_after_three)
    assert first.interrupted and first.evaluated == 3 and len(first.rows) == 3
    assert len(list((out / "cases").glob("*.json"))) == 3

    second = run_cases(client, study, blob, out)
    assert not second.interrupted
    assert second.skipped == 3 and second.evaluated == len(study.cases) - 3
    assert len(second.rows) == len(study.cases)
    assert {r["case_id"] for r in second.rows} == {c.case_id for c in study.cases}

    third = run_cases(client, study, blob, out)
    assert third.evaluated == 0 and third.skipped == len(study.cases)

    # an edited study (another base) must not be mixed into these results
    edited = dataclasses.replace(study, base={**study.base, "step_size_s": 0.001})
    from pipelines.errors import UserError

    with pytest.raises(UserError, match="another study"):
        run_cases(client, edited, blob, out)
    # nor results of another FMU build
    rebuilt = FmuBlob(blob.name, "0" * 64, blob.data)
    with pytest.raises(UserError, match="another FMU build"):
        run_cases(client, study, rebuilt, out)


def test_retry_failed_runs_only_the_failed_case(client, blob, study, tmp_path):
    full, bad_id = with_failing_case(study)
    out = tmp_path / "out"
    run_cases(client, full, blob, out)
    again = run_cases(client, full, blob, out, retry_failed=True)
    assert again.evaluated == 1 and again.skipped == len(full.cases) - 1


def test_workspace_on_the_cluster_equals_one_batch(client, tmp_path):
    from sweeps.workspace import evaluate_poses_exact, load_workspace, run_workspace, write_workspace

    path = tmp_path / "ws.toml"
    path.write_text(textwrap.dedent("""
        [workspace]
        name = "mini"
        poses_per_task = 23
        [workspace.grid]
        x = { from = -0.5, to = 0.5, num = 11 }
        y = { from = -0.1, to = 0.1, num = 5 }
        yaw = { from = "-5deg", to = "5deg", num = 2 }
        [workspace.envelope]
        velocity = [0.2, 0.2, 0.1, 0.3, 0.3, 0.5]
        acceleration = [2.0, 2.0, 1.0, 4.0, 4.0, 6.0]
        """))
    ws = load_workspace(path)
    res = run_workspace(client, ws)
    assert res.tasks == -(-110 // 23) and len(res.poses) == 110
    whole = evaluate_poses_exact(ws.params, ws.variant, ws.poses(), ws.velocity, ws.acceleration, ws.f_ext,
                                 ws.m_ext)                     # one task: the same bits as 5 tasks of 23 poses
    for key, value in whole.items():
        np.testing.assert_array_equal(res.values[key], value, err_msg=key)
    files = write_workspace(ws, res, tmp_path / "wsout")
    assert files["workspace maps"].stat().st_size > 10_000
    import pyarrow.parquet as pq

    table = pq.read_table(files["workspace table"])
    assert table.num_rows == 110
    feasible = np.array(table.column("feasible").to_pylist())
    assert feasible.any() and not feasible.all()            # x = +-0.5 m leaves the stroke


def test_command_end_to_end_with_recording_and_resume(tmp_path, blob):
    """`python -m sweeps` on its own local cluster; a second run skips everything; with record the
    runner's summary of a case agrees with the case's metrics."""
    path = tmp_path / "rec.toml"
    path.write_text(textwrap.dedent(STUDY).replace('"friction.prismatic" = [0.0, 150.0]\n', "")
                    .replace('"variant" = ["full", "massless_legs"]\n', "")
                    .replace('duration = 0.16\n', 'duration = 0.16\nrecord = ["mcap"]\n'))
    fmu = tmp_path / "x.fmu"
    fmu.write_bytes(blob.data)
    cmd = [sys.executable, "-m", "sweeps", str(path), "--workers", "1", "--out", str(tmp_path / "out"),
           "--fmu", str(fmu)]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "evaluated now: 2, skipped (done before): 0" in proc.stdout
    table = results.read_parquet(tmp_path / "out" / "results.parquet")
    for row in table:
        summary = json.loads((Path(row["record_dir"]) / "summary.json").read_text())
        assert (Path(row["record_dir"]) / "run.mcap").stat().st_size > 0
        for i, leg in enumerate(summary["legs"]):
            assert leg["peak_abs_force_N"] == pytest.approx(row[f"leg{i + 1}_peak_force_N"], rel=1e-12)
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "evaluated now: 0, skipped (done before): 2" in proc.stdout


OUT_OF_STROKE = """
[study]
step_size = 0.002
infeasible_pose_policy = "POLICY"
[trajectory]
type = "p2p"
end = [0.0, 0.0, 1.2, 0.0, 0.0, 0.0]
move = 0.2
hold = 0.0
[factors]
"platform.mass" = [50.0]
"""


@pytest.mark.parametrize("policy", ["hold", "discard", "warning"])
def test_every_commanded_step_counts_against_the_limits(blob, tmp_path, policy):
    """A heave far past the stroke: the stroke margin is the (negative) distance of the commanded legs
    past the end, from the reference kinematics on every commanded pose, whatever the FMU did with the
    steps; the loads cover exactly the feasible steps; both engines agree bitwise under every policy."""
    path = tmp_path / "out_of_stroke.toml"
    path.write_text(textwrap.dedent(OUT_OF_STROKE).replace("POLICY", policy))
    case = load_study(path).cases[0]
    rows = {engine: run_case(case, blob, engine=engine) for engine in ("kernel", "fmu")}
    assert comparable(rows["kernel"]) == comparable(rows["fmu"])
    row = rows["fmu"]
    assert row["ok"], row["error"]
    p = sc.unflatten_params(case.params)
    t = np.arange(case.n_steps) * case.step_size_s
    pose, dot, ddot = case.trajectory.sample(t)
    lengths = np.array([sc.leg_vectors(p, q)[0] for q in pose])            # numpy reference kinematics
    outside = ((lengths < p.stroke_min_m) | (lengths > p.stroke_max_m)).any(axis=1)
    margin = min(np.min(lengths - p.stroke_min_m), np.min(p.stroke_max_m - lengths))
    assert margin < -0.2                                                   # 1.2 m is far above the stroke
    assert row["stroke_margin_m"] == pytest.approx(margin, abs=1e-12)
    assert row["violation"] is True and row["violating_steps"] == outside.sum()
    assert row["first_violation_s"] == pytest.approx(t[np.argmax(outside)])
    np.testing.assert_allclose([row[f"leg{i + 1}.max_length_m"] for i in range(6)], lengths.max(0), rtol=1e-12)
    assert row["status_flags"] & int(sc.Status.STROKE_LIMIT)
    # the loads: the feasible steps only
    assert row["discarded_steps"] == outside.sum() and row["valid_steps"] == case.n_steps - outside.sum()
    r = sc.inverse_dynamics_batch(p, pose, dot, ddot)
    np.testing.assert_allclose([row[f"leg{i + 1}.peak_force_N"] for i in range(6)],
                               np.abs(r.actuator_force_N[~outside]).max(0), rtol=1e-9)


def test_violations_head_the_report_and_fail_on_request(tmp_path, blob):
    path = tmp_path / "oos.toml"
    path.write_text(textwrap.dedent(OUT_OF_STROKE).replace("POLICY", "hold")
                    .replace('[50.0]', '[50.0, 60.0]'))
    fmu = tmp_path / "x.fmu"
    fmu.write_bytes(blob.data)
    cmd = [sys.executable, "-m", "sweeps", str(path), "--out", str(tmp_path / "out"), "--fmu", str(fmu)]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr                      # violations are results, not failures
    assert "cases/s in this process" in proc.stdout                # a study this small needs no cluster
    assert "warning: 2 cases violate the limits (stroke limit)" in proc.stderr
    report = (tmp_path / "out" / "report.md").read_text().splitlines()
    assert report[2].startswith("**2 cases violate the limits (stroke limit): worst stroke margin -0.2")
    assert "Cross-check: cases 0, 1 run on the FMU too: every metric bitwise equal." in "\n".join(report)
    table = results.read_parquet(tmp_path / "out" / "results.parquet")
    assert [r["violation"] for r in table] == [True, True] and all(r["stroke_margin_m"] < -0.2 for r in table)
    proc = subprocess.run([*cmd, "--fail-on-violation", "-q", "--workers", "1"], cwd=REPO, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 1 and proc.stdout == "" and proc.stderr == "", (proc.stdout, proc.stderr)


def test_workspace_command(tmp_path):
    path = tmp_path / "ws.toml"
    path.write_text('[workspace]\nname = "cmd"\n[workspace.grid]\nx = { from = -0.1, to = 0.1, num = 5 }\n'
                    'y = { from = -0.1, to = 0.1, num = 4 }\n[workspace.envelope]\nvelocity = [0.1, 0, 0, 0, 0, 0]\n'
                    'acceleration = [1.0, 1.0, 1.0, 0, 0, 0]\n')
    proc = subprocess.run([sys.executable, "-m", "sweeps", "--workspace", str(path), "--workers", "1", "--out",
                           str(tmp_path / "out")], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "20 poses (" in proc.stdout and "poses/s on 1 worker " in proc.stdout
    for name in ("workspace.parquet", "workspace_maps.png", "workspace_force_per_leg.png", "workspace.md"):
        assert (tmp_path / "out" / name).stat().st_size > 0
