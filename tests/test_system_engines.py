"""The closed loop on the engines (issue 23, items 4 and 5): libcosim and Ecos give the same results
at the same step; the loop is the documented Jacobi co-simulation (checked against a master written
here over stewart_core); with feedforward it tracks the point-to-point move and the 1 Hz six-axis
sine to 1 mm and 0.05 deg, feedback alone is at least 10 times worse; a pose beyond the stroke does
not crash the loop and the status says where."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from model_fmu_support import session_fmu_dir

import stewart_core as sc
from pipelines.trajectories import make_trajectory
from systems.build import ensure_fmus, write_osp_dir, write_package
from systems.engines import run_system
from systems.loop import KD, KP, make_loop

SINE_1HZ = {"frequency": "1,1,1,1,1,1"}
#: beyond the stroke: 25 cm up takes every leg past stroke.max_length = 1.05 m (0.84 m at home)
BEYOND = {"end": "0,0,1.0,0,0,0", "move": "1.0", "hold": "0.25"}


@pytest.fixture(scope="module")
def fmus():
    # one folder per test session, shared by the test_system_* modules: each FMU built once
    return ensure_fmus(log=lambda m: None, out_dir=session_fmu_dir())


@pytest.fixture(scope="module")
def package(fmus, tmp_path_factory):
    return write_package(make_loop(), fmus, tmp_path_factory.mktemp("ssp") / "closed_loop.ssp")


def _trajectory_changes(spec, options):
    from systems.loop import trajectory_overrides

    source, initial, duration = trajectory_overrides(sc.builtin_params("reference"), spec, options)
    return {"source": source, "plant": initial}, duration


def _run(package, engine="libcosim", spec="p2p", options=None, stop=None, feedback_only=False):
    changes, duration = _trajectory_changes(spec, options or {})
    if feedback_only:
        changes["controller"] = {"feedforward_gain": 0.0}
    return run_system(package, engine, stop_s=stop or duration, changes=changes)


FIELDS = ("time_s", "pose_ref", "pose_ref_dot", "pose_plant", "pose_plant_dot", "leg_length_ref",
          "leg_length_plant", "force_feedforward", "force_feedback", "force_total", "status_inverse", "status_plant")


#: the point-to-point move with its phase boundaries between communication points (hold 0.50025 s)
P2P_OFF_GRID = {"hold": "0.50025"}


def _max_diff(a, b):
    """name -> max |a - b| / max(1, max |a|) over every array of the result."""
    return {name: float(np.max(np.abs(getattr(a, name) - getattr(b, name))))
            / max(1.0, float(np.max(np.abs(getattr(a, name))))) for name in FIELDS}


@pytest.mark.parametrize("spec,options", [("sine", SINE_1HZ), ("p2p", P2P_OFF_GRID)])
def test_libcosim_and_ecos_agree_at_the_same_step(package, spec, options):
    a = _run(package, "libcosim", spec, options, stop=1.0)
    b = _run(package, "ecos", spec, options, stop=1.0)
    assert a.n == b.n == 2001 and not a.message and not b.message
    diff = _max_diff(a, b)
    assert max(diff.values()) <= 1e-9, diff
    # and the loop moved: the comparison is not of two constant runs
    assert np.ptp(a.pose_plant[:, 2]) > 0.005 and np.ptp(a.force_total) > 10.0


def test_the_default_move_differs_between_engines_only_at_its_acceleration_jumps(package):
    """Ecos sums the step in floating point (t = h + h + ...), libcosim counts integer nanoseconds: at a
    communication point where the trapezoid's acceleration jumps (0.5, 1, 2, 2.5 s on the default move)
    the two sample opposite sides of the jump for one step.  Away from the jumps they agree to 1e-9."""
    a = _run(package, "libcosim", "p2p", None)
    b = _run(package, "ecos", "p2p", None)
    jumps = [round(t / a.step_s) for t in (0.5, 1.0, 2.0, 2.5)]
    d = np.max(np.abs(a.pose_ref_dot - b.pose_ref_dot), axis=1)
    assert np.max(np.delete(d, jumps)) <= 1e-9 and np.max(np.abs(a.pose_ref - b.pose_ref)) <= 1e-9
    assert np.max(np.abs(a.pose_plant - b.pose_plant)) < 1e-5      # one step of a different acceleration
    assert np.max(np.abs(a.time_s - b.time_s)) < 1e-12


def _reference_loop(spec, options, n, h, kp=KP, kd=KD, gain=1.0):
    """The loop as a Jacobi fixed-step master over stewart_core, written from the engines' documented
    algorithm: every component steps from t_k with the inputs handed over at t_k, then every output
    at t_k+1 is handed to the inputs; the plant integrates one RK4 step per communication step
    (max_substep = h) with its input force held.  Returns the plant's pose at every point."""
    p = sc.builtin_params("reference")
    traj = make_trajectory(spec, p.home_pose, options or {})
    t = np.arange(n + 1) * h
    P, V, A = traj.sample(t)
    q, qd = P[0].copy(), V[0].copy()

    def legs(q, qd):
        r = sc.inverse_dynamics(p, q, qd, np.zeros(6))
        return r.leg_length_m, r.leg_rate_m_s

    def control(inv, plant):
        return gain * inv.actuator_force_N + kp * (inv.leg_length_m - plant[0]) + kd * (inv.leg_rate_m_s - plant[1])

    inv = sc.inverse_dynamics(p, P[0], V[0], A[0])          # t0: the initialisation settles every output
    plant = legs(q, qd)
    force = control(inv, plant)

    def acc(q, qd, f):
        return sc.forward_dynamics(p, q, qd, f).pose_ddot

    out = [q]
    for k in range(n):
        f = force
        k1v, k1a = qd, acc(q, qd, f)
        k2v, k2a = qd + h / 2 * k1a, acc(q + h / 2 * k1v, qd + h / 2 * k1a, f)
        k3v, k3a = qd + h / 2 * k2a, acc(q + h / 2 * k2v, qd + h / 2 * k2a, f)
        k4v, k4a = qd + h * k3a, acc(q + h * k3v, qd + h * k3a, f)
        q = q + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        qd = qd + h / 6 * (k1a + 2 * k2a + 2 * k3a + k4a)
        force = control(inv, plant)                         # the controller stepped on the values of t_k
        inv = sc.inverse_dynamics(p, P[k], V[k], A[k])      # the inverse stepped on the source's t_k
        plant = legs(q, qd)
        out.append(q)
    return np.array(out)


def test_the_loop_is_the_documented_jacobi_cosimulation(package):
    r = _run(package, "libcosim", "sine", SINE_1HZ, stop=0.25)
    ref = _reference_loop("sine", SINE_1HZ, r.n - 1, r.step_s)
    assert np.max(np.abs(r.pose_plant - ref)) < 1e-9
    # one step less of delay in the reference would be far off: the check sees the delay
    assert np.max(np.abs(r.pose_plant - r.pose_ref)) > 100 * np.max(np.abs(r.pose_plant - ref))


@pytest.mark.parametrize("spec,options", [("p2p", None), ("sine", SINE_1HZ)])
def test_feedforward_tracks_and_feedback_alone_is_ten_times_worse(package, spec, options):
    stop = 2.0 if spec == "sine" else None                  # two periods of the 1 Hz sine; the whole move
    ff = _run(package, "libcosim", spec, options, stop=stop)
    fb = _run(package, "libcosim", spec, options, stop=stop, feedback_only=True)
    # the errors from the arrays, not from the result's own methods
    ff_pos = np.max(np.linalg.norm(ff.pose_plant[:, :3] - ff.pose_ref[:, :3], axis=1)) * 1e3
    ff_ang = math.degrees(np.max(np.abs(ff.pose_plant[:, 3:] - ff.pose_ref[:, 3:])))
    fb_pos = np.max(np.linalg.norm(fb.pose_plant[:, :3] - fb.pose_ref[:, :3], axis=1)) * 1e3
    fb_ang = math.degrees(np.max(np.abs(fb.pose_plant[:, 3:] - fb.pose_ref[:, 3:])))
    assert ff_pos <= 1.0 and ff_ang <= 0.05, (ff_pos, ff_ang)
    assert fb_pos >= 10 * ff_pos and fb_ang >= 10 * ff_ang, (ff_pos, fb_pos, ff_ang, fb_ang)
    assert (ff.max_position_error_mm(), ff.max_angle_error_deg()) == pytest.approx((ff_pos, ff_ang), rel=1e-12)
    # feedback alone has no feedforward part, and the applied force is the sum of the parts
    assert np.all(fb.force_feedforward == 0.0)
    np.testing.assert_allclose(ff.force_feedforward + ff.force_feedback, ff.force_total, rtol=0, atol=1e-9)
    assert np.all(ff.status_inverse == 0) and np.all(ff.status_plant == 0)


@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
def test_a_pose_beyond_the_stroke_does_not_crash_the_loop(package, engine):
    r = _run(package, engine, "p2p", BEYOND)
    assert r.n == round(1.5 / r.step_s) + 1 and not r.message and r.time_s[-1] == pytest.approx(1.5)
    assert np.all(np.isfinite(r.pose_plant)) and np.all(np.isfinite(r.force_total))
    # where the commanded pose leaves the stroke, from stewart_core on the trajectory
    p = sc.builtin_params("reference")
    zeros = np.zeros_like(r.pose_ref)
    lengths = sc.inverse_dynamics_batch(p, r.pose_ref, zeros, zeros).leg_length_m
    outside = np.any(lengths > p.stroke_max_m, axis=1)
    first = int(np.argmax(outside))
    segs = [s for s in r.status_segments() if s["component"] == "inverse"]
    assert len(segs) == 1
    s = segs[0]
    assert "leg length outside the stroke" in s["flags"] and s["status"] & 1
    # the inverse FMU sees the source's pose one step later: its status rises one point after
    assert s["start_s"] == pytest.approx(r.time_s[first + 1], abs=1e-12)
    assert s["end_s"] == pytest.approx(r.time_s[-1])
    assert s["legs_outside_stroke"] == [i + 1 for i in range(6) if np.any(lengths[:, i] > p.stroke_max_m)]
    # the references hold their last valid values, the leg rates too: the PD drives the plant past the held
    # lengths until kp e = kd l'_ref (docs/system.md), and the plant's status says so -- it settles, no runaway
    plant = [s for s in r.status_segments() if s["component"] == "plant"]
    assert plant and all("leg length outside the stroke" in s["flags"] for s in plant)
    held_rate = np.max(np.abs(r.leg_length_ref[first] - r.leg_length_ref[first - 1])) / r.step_s
    settle = KD * held_rate / KP
    assert np.max(r.leg_length_plant) < p.stroke_max_m + settle + 0.002
    assert np.max(np.abs(r.pose_plant_dot[-1])) < 0.01


def test_osp_and_ssp_give_the_same_run(fmus, package, tmp_path):
    xml = write_osp_dir(make_loop(), fmus, tmp_path / "osp")
    changes, _ = _trajectory_changes("sine", SINE_1HZ)
    a = run_system(package, "libcosim", stop_s=0.2, changes=changes)
    b = run_system(xml.parent, "libcosim", stop_s=0.2, changes=changes)
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert np.ptp(a.pose_plant[:, 0]) > 0.01                               # it moved
    # another step than the file's: libcosim reads the step from the OSP file, so a rewritten copy
    c = run_system(xml, "libcosim", stop_s=0.2, step_s=2.5e-4, changes=changes)
    assert c.n == 801 and c.step_s == 2.5e-4 and c.time_s[-1] == pytest.approx(0.2)
    gap = np.max(np.abs(c.pose_plant[::2] - a.pose_plant))
    assert 0 < gap < 1e-4                                                  # half the co-simulation delay


def test_an_engine_that_ends_the_run_early_returns_what_it_recorded(package):
    """With the inverse FMU's policy 0 (discard) libcosim's fixed-step algorithm ends the execution at
    the first step beyond the stroke ("Step not complete"); Ecos goes on.  Neither raises: the result
    holds every point up to there and the engine's message."""
    # the phase boundaries off the communication points: the engines then agree to 1e-9 (see above)
    changes, duration = _trajectory_changes("p2p", {**BEYOND, "hold": "0.25025"})
    changes["inverse"] = {"infeasible_pose_policy": 0}
    a = run_system(package, "libcosim", stop_s=duration, changes=changes)
    b = run_system(package, "ecos", stop_s=duration, changes=changes)
    assert "inverse" in a.message and "Step not complete" in a.message
    assert 1.0 < a.time_s[-1] < 1.25 and a.n == round(a.time_s[-1] / a.step_s) + 1
    assert all(len(getattr(a, name)) == a.n for name in FIELDS)
    assert not b.message and b.n == round(duration / b.step_s) + 1
    # up to where libcosim stopped, the two ran the same loop
    assert np.max(np.abs(a.pose_plant - b.pose_plant[:a.n])) < 1e-9


@pytest.mark.parametrize("engine", ["libcosim", "ecos"])
def test_a_csv_trajectory_plays_in_a_copy_of_the_pose_source(package, engine):
    from systems.loop import csv_source_fmu, initial_state, trajectory_parameters

    examples = Path(__file__).resolve().parents[1] / "examples"
    traj = make_trajectory(f"csv:{examples / 'heave_yaw.csv'}", sc.builtin_params("reference").home_pose,
                           {"angles": "deg"})
    changes = {"source": trajectory_parameters(traj), "plant": initial_state(traj)}
    r = run_system(package, engine, stop_s=1.0, changes=changes,
                   replace={"source": lambda base, dest: csv_source_fmu(traj, base, dest)})
    pose, dot, _ = traj.sample(r.time_s)
    assert np.max(np.abs(r.pose_ref - pose)) < 1e-12 and np.max(np.abs(r.pose_ref_dot - dot)) < 1e-9
    assert np.ptp(pose[:, 2]) > 0.01                                   # the file's heave moves
    assert r.max_position_error_mm() <= 1.0 and r.max_angle_error_deg() <= 0.05
