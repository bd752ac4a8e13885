"""The StewartPlatformPlant FMU (forward dynamics + RK4, fmu/native/plant/plant_model.c; docs/plant.md).

Checked against formulations of its own: an RK4 written here over ``stewart_core.forward_dynamics``;
the inverse-dynamics FMU (FD(ID) = identity through the two FMUs); an energy balance whose kinetic
and potential energies and friction power are computed here from the bodies' positions and
velocities (platform, and each leg's lower and upper part with its own mass and inertia), not from
the kernel's dynamics.
"""

from __future__ import annotations

import numpy as np
import pytest
from model_fmu_support import ModelSlave, built_model_fmu, built_model_fmu3, run_compliance_checker

import stewart_core as sc
from stewart_core.vocabulary import POSE_AXES

P = sc.builtin_params("reference")
HOME = np.asarray(P.home_pose, dtype=float)
POSE = [f"pose.{k}" for k in POSE_AXES]
POSE_DOT = [f"pose_dot.{k}" for k in POSE_AXES]
POSE_DDOT = [f"pose_ddot.{k}" for k in POSE_AXES]
FORCE = [f"actuator_force[{i}]" for i in range(1, 7)]
LEG_LENGTH = [f"leg_length[{i}]" for i in range(1, 7)]
STATIC_FORCE = sc.inverse_dynamics(P, HOME, np.zeros(6), np.zeros(6)).actuator_force_N


def initial(q, qd) -> dict:
    return {**{f"initial_pose.{k}": x for k, x in zip(POSE_AXES, q, strict=True)},
            **{f"initial_pose_dot.{k}": x for k, x in zip(POSE_AXES, qd, strict=True)}}


def forces(f) -> dict:
    return dict(zip(FORCE, (float(x) for x in f), strict=True))


@pytest.fixture
def plant():
    slaves = []

    def make(**kw):
        s = ModelSlave("plant", **kw)
        slaves.append(s)
        return s

    yield make
    for s in slaves:
        s.free()


def state(s) -> tuple[np.ndarray, np.ndarray]:
    return np.array(s.get(*POSE)), np.array(s.get(*POSE_DOT))


# ------------------------------------------------------------------------ (a) one RK4 step


def python_rk4(q, qd, force, h, n):
    """n classical RK4 steps of h/n of y' = (q', FD(q, q', F)), written here over sc.forward_dynamics."""
    y = np.concatenate([q, qd])
    dt = h / n

    def f(y):
        return np.concatenate([y[6:], sc.forward_dynamics(P, y[:6], y[6:], force).pose_ddot])

    for _ in range(n):
        k1 = f(y)
        k2 = f(y + 0.5 * dt * k1)
        k3 = f(y + 0.5 * dt * k2)
        k4 = f(y + dt * k3)
        y = y + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return y[:6], y[6:]


@pytest.mark.parametrize(("h", "max_substep", "n"), [(0.004, 0.004, 1), (0.01, 0.004, 3)])
def test_a_step_is_classical_rk4_over_the_forward_dynamics(plant, h, max_substep, n):
    rng = np.random.default_rng(7)
    q0 = HOME + rng.normal(0.0, [0.02, 0.02, 0.02, 0.03, 0.03, 0.05])
    qd0 = rng.normal(0.0, [0.1, 0.1, 0.1, 0.3, 0.3, 0.4])
    force = STATIC_FORCE + rng.normal(0.0, 80.0, 6)
    s = plant()
    assert s.init(**initial(q0, qd0), max_substep=max_substep) == 0
    s.set(**forces(force))
    assert s.step(0.0, h) == 0
    q, qd = state(s)
    q_ref, qd_ref = python_rk4(q0, qd0, force, h, n)
    assert np.max(np.abs(q - q_ref)) <= 1e-12 * np.max(np.abs(q_ref))
    assert np.max(np.abs(qd - qd_ref)) <= 1e-12 * np.max(np.abs(qd_ref))
    # ceil(h / max_substep) sub-steps, not fewer: one RK4 step of h is another (worse) answer
    if n > 1:
        q_one, _ = python_rk4(q0, qd0, force, h, 1)
        assert np.max(np.abs(q - q_one)) > 1e3 * np.max(np.abs(q - q_ref))


# ------------------------------------------------------------------------ (b) FD(ID) through the FMUs

OMEGA = np.array([2.1, 1.7, 3.3, 2.9, 1.3, 4.1])
AMP = np.array([0.03, -0.02, 0.04, 0.08, -0.06, 0.25])
PHASE = np.array([0.3, 1.1, -0.4, 0.8, 2.0, -1.2])


def motion(t):
    """A known motion: q = home + A sin(w t + phi), with its exact rates and accelerations."""
    arg = OMEGA * t + PHASE
    return HOME + AMP * np.sin(arg), AMP * OMEGA * np.cos(arg), -AMP * OMEGA**2 * np.sin(arg)


def inverse_forces(inv, t):
    q, qd, qdd = motion(t)
    inv.set(**{f"pose.{k}": x for k, x in zip(POSE_AXES, q, strict=True)},
            **{f"pose_dot.{k}": x for k, x in zip(POSE_AXES, qd, strict=True)},
            **{f"pose_ddot.{k}": x for k, x in zip(POSE_AXES, qdd, strict=True)})
    return np.array(inv.get(*FORCE))


def test_b_forward_of_inverse_is_the_identity_through_the_fmus(plant):
    inv = ModelSlave("inverse")
    try:
        assert inv.init() == 0
        for t in (0.0, 0.37, 0.81, 1.4):
            q, qd, qdd = motion(t)
            s = plant()
            assert s.init(**initial(q, qd)) == 0
            s.set(**forces(inverse_forces(inv, t)))
            got = np.array(s.get(*POSE_DDOT))
            assert np.max(np.abs(got - qdd)) <= 1e-9 * np.max(np.abs(qdd)), t
            assert s.get("status") == [0]
    finally:
        inv.free()


DELTA = 1e-3   # the time step of the derivative stencils [s]


def force_derivatives(inv, t):
    """The inverse FMU's forces for the motion at t and their time derivatives 1..3 (central differences of
    its outputs at t +- DELTA, t +- 2 DELTA: errors O(DELTA^4), O(DELTA^4), O(DELTA^2))."""
    f = {k: inverse_forces(inv, t + k * DELTA) for k in (-2, -1, 0, 1, 2)}
    d1 = (-f[2] + 8 * f[1] - 8 * f[-1] + f[-2]) / (12 * DELTA)
    d2 = (-f[2] + 16 * f[1] - 30 * f[0] + 16 * f[-1] - f[-2]) / (12 * DELTA**2)
    d3 = (f[2] - 2 * f[1] + 2 * f[-1] - f[-2]) / (2 * DELTA**3)
    return f[0], (d1, d2, d3)


def track_error(plant, inv, h, order, t_end=0.4):
    """Drive the plant from the motion's state at 0 with the inverse FMU's forces at each communication point
    and their derivatives up to ``order`` (fmi2SetRealInputDerivatives: the plant follows their Taylor
    polynomial over the step), one RK4 step per communication step h; the pose error at t_end."""
    q0, qd0, _ = motion(0.0)
    s = plant()
    assert s.init(**initial(q0, qd0), max_substep=h) == 0
    vr = [s.vr[name] for name in FORCE]
    n = round(t_end / h)
    for k in range(n):
        f, ders = force_derivatives(inv, k * h)
        s.set(**forces(f))
        for o, d in enumerate(ders[:order], start=1):
            s.fmu.setRealInputDerivatives(vr, [o] * 6, list(d))
        assert s.step(k * h, h) == 0
    q, _ = state(s)
    return np.max(np.abs(q - motion(n * h)[0]))


@pytest.mark.parametrize("order", [0, 1, 2, 3])
def test_b_plant_reproduces_the_motion_of_the_inverse_fmus_forces(plant, order):
    """FD(ID) through the FMUs over a run: with the forces' derivatives up to 3 the error falls as h^4 (RK4's
    order); with fewer the held input's order (h^(order + 1)) limits it, as it must."""
    inv = ModelSlave("inverse")
    try:
        assert inv.init() == 0
        errors = [track_error(plant, inv, h, order) for h in (0.02, 0.01, 0.005)]
    finally:
        inv.free()
    rate = 2.0 ** min(order + 1, 4)
    for coarse, fine in zip(errors, errors[1:], strict=False):
        assert 0.85 * rate < coarse / fine < 1.15 * rate, errors
    if order == 3:
        assert errors[-1] < 1e-8           # the motion reproduced to a nanometre


def test_input_derivatives_are_checked(plant):
    s = plant()
    assert s.init() == 0
    st, _ = s.call(s.fmu.setRealInputDerivatives, [s.vr["actuator_force[2]"]], [4], [1.0])
    assert st == 3 and any("order 4" in m and "actuator_force[2]" in m for m in s.errors())
    st, _ = s.call(s.fmu.setRealInputDerivatives, [s.vr["pose.x"]], [1], [1.0])
    assert st == 3 and any("is not a Real input" in m for m in s.errors())
    st, _ = s.call(s.fmu.setRealInputDerivatives, [s.vr["f_ext.z"]], [1], [float("nan")])
    assert st == 3 and any("= nan of f_ext.z" in m for m in s.errors())
    # a derivative is the next step's only: after it, the inputs are held again
    s.set(**forces(STATIC_FORCE))
    assert s.call(s.fmu.setRealInputDerivatives, [s.vr["actuator_force[1]"]], [1], [1000.0])[0] == 0
    assert s.step(0.0, 0.01) == 0
    saved = s.fmu.getFMUState()
    assert s.step(0.01, 0.01) == 0
    once = state(s)
    s.fmu.setFMUState(saved)
    assert s.call(s.fmu.setRealInputDerivatives, [s.vr["actuator_force[1]"]], [1], [0.0])[0] == 0
    assert s.step(0.01, 0.01) == 0
    assert all(np.array_equal(a, b) for a, b in zip(once, state(s), strict=True))
    s.fmu.freeFMUState(saved)


def test_b_plant_converges_at_rk4s_order_to_the_exact_motion_under_held_forces(plant):
    """With forces that are really constant (FMI 2.0 holds inputs over a step) the plant's motion converges to
    the exact solution at the integrator's order: against scipy's DOP853 at 1e-13 over sc.forward_dynamics."""
    from scipy.integrate import solve_ivp

    q0 = HOME + [0.01, 0.0, -0.01, 0.02, 0.0, 0.03]
    qd0 = np.array([0.05, -0.02, 0.03, 0.2, -0.1, 0.3])
    force = STATIC_FORCE + np.array([40.0, -25.0, 10.0, 30.0, -35.0, 5.0])
    t_end, h = 0.3, 0.03
    exact = solve_ivp(lambda t, y: np.concatenate([y[6:], sc.forward_dynamics(P, y[:6], y[6:], force).pose_ddot]),
                      (0.0, t_end), np.concatenate([q0, qd0]), method="DOP853", rtol=1e-13, atol=1e-15).y[:6, -1]
    errors = []
    for n in (1, 2, 4):
        s = plant()
        assert s.init(**initial(q0, qd0), max_substep=h / n) == 0
        s.set(**forces(force))
        for k in range(round(t_end / h)):
            assert s.step(k * h, h) == 0
        errors.append(np.max(np.abs(state(s)[0] - exact)))
    assert errors[-1] < 1e-8
    for coarse, fine in zip(errors, errors[1:], strict=False):
        assert 12.0 < coarse / fine < 20.0, errors     # 2^4 per halving of the sub-step


# ------------------------------------------------------------------------ (c) energy balance

EPS = 1e-30   # complex step: exact first derivatives (no cancellation)


def rotation(q):
    r, p, y = q[3], q[4], q[5]
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def bodies(params, q):
    """Every rigid body at pose q: (mass, inertia about its centre of mass in its own axes, centre of mass,
    orientation).  The platform; per leg the lower part (centre b + e_d n) and the upper part (centre
    a - e_u n), both turning with the leg frame [n, v, n x v] of the universal joint (v = n x u / |n x u|,
    the joint's second axis, fixed in the leg).  Complex-safe (for the complex step)."""
    R, X = rotation(q), q[:3]
    out = [(params.platform_mass_kg, params.platform_inertia_kg_m2, X + R @ params.platform_com_m, R)]
    for i in range(6):
        b, u = params.base_joints_m[i], params.base_axes[i]
        a = X + R @ params.platform_joints_m[i]
        L = a - b
        n = L / np.sqrt(L @ L)
        nu = np.cross(n, u)
        v = nu / np.sqrt(nu @ nu)
        T = np.stack([n, v, np.cross(n, v)], axis=1)
        lo, up = params.lower[i], params.upper[i]
        out += [(lo.mass_kg, lo.inertia_kg_m2, b + lo.com_distance_m * n, T),
                (up.mass_kg, up.inertia_kg_m2, a - up.com_distance_m * n, T)]
    return out


def energies(params, q, qd):
    """(kinetic, potential energy [J], friction power [W]) from the bodies' velocities: v = d(centre)/dt and
    omega from dR/dt R^T, both by complex step along q'; friction c_p l'^2 + c_u |w_i|^2 + c_s |w_i - w|^2."""
    q, qd = np.asarray(q, float), np.asarray(qd, float)
    now, moved = bodies(params, q), bodies(params, q + 1j * EPS * qd)
    ke = pe = 0.0
    omegas = []
    for (m, inertia, c, R), (_, _, c_moved, R_moved) in zip(now, moved, strict=True):
        v = c_moved.imag / EPS
        W = (R_moved.imag / EPS) @ R.T
        w = np.array([W[2, 1], W[0, 2], W[1, 0]])
        omegas.append(w)
        ke += 0.5 * m * v @ v + 0.5 * w @ (R @ inertia @ R.T) @ w
        pe -= m * params.gravity_m_s2 @ c
    qc = q + 1j * EPS * qd
    Rc = rotation(qc)
    ld = np.array([np.sqrt(L @ L).imag / EPS for L in
                   (qc[:3] + Rc @ params.platform_joints_m[i] - params.base_joints_m[i] for i in range(6))])
    loss = params.friction_prismatic_N_s_m * ld @ ld
    for i in range(6):
        w_leg = omegas[1 + 2 * i]
        loss += (params.friction_universal_N_m_s * w_leg @ w_leg
                 + params.friction_spherical_N_m_s * (w_leg - omegas[0]) @ (w_leg - omegas[0]))
    return ke, pe, loss


def leg_lengths(q):
    R = rotation(q)
    return np.array([np.linalg.norm(q[:3] + R @ P.platform_joints_m[i] - P.base_joints_m[i]) for i in range(6)])


def energy_run(plant, substeps, h=0.02, n_steps=25):
    """Run the plant under forces held over each step (static forces + sinusoids per leg); per
    communication point the state and the plant's energy outputs, and the actuators' work computed
    here: with F constant over a step, its work is F . (l(t + h) - l(t)), exactly."""
    s = plant()
    assert s.init(max_substep=h / substeps) == 0
    rows = []
    work = 0.0
    q, qd = state(s)
    for k in range(n_steps + 1):
        out = dict(zip(("ke", "pe", "work", "loss"),
                       s.get("kinetic_energy", "potential_energy", "actuator_work", "friction_loss"), strict=True))
        rows.append({"q": q, "qd": qd, "work_here": work, **out})
        if k == n_steps:
            break
        f = STATIC_FORCE + 60.0 * np.sin(2.0 * np.pi * 1.5 * k * h + np.arange(6))
        s.set(**forces(f))
        assert s.step(k * h, h) == 0
        q_new, qd = state(s)
        work += f @ (leg_lengths(q_new) - leg_lengths(q))
        q = q_new
    return rows


def balance_residual(rows):
    e0, e1 = energies(P, rows[0]["q"], rows[0]["qd"]), energies(P, rows[-1]["q"], rows[-1]["qd"])
    return rows[-1]["work_here"] - (e1[0] - e0[0]) - (e1[1] - e0[1]) - rows[-1]["loss"]


def test_c_energy_balance_converges_at_the_integrators_order(plant):
    runs = [energy_run(plant, n) for n in (1, 2, 4)]
    residuals = [abs(balance_residual(r)) for r in runs]
    work = abs(runs[-1][-1]["work_here"])
    assert work > 1.0                     # the forces did real work (J) ...
    assert residuals[-1] < 1e-6 * work    # ... balanced by kinetic + potential energy and friction
    for coarse, fine in zip(residuals, residuals[1:], strict=False):
        assert 12.0 < coarse / fine < 20.0, residuals   # RK4: 2^4 per halving


def test_c_energy_outputs_are_the_bodies_energies(plant):
    h = 0.005
    rows = energy_run(plant, 4, h=h, n_steps=100)
    scale = max(abs(r["work_here"]) for r in rows)
    for row in rows:
        ke, pe, _ = energies(P, row["q"], row["qd"])
        assert row["ke"] == pytest.approx(ke, rel=1e-9, abs=1e-12)
        assert row["pe"] == pytest.approx(pe, rel=1e-12)
        # the plant integrates F . l' with the state: the exact work of the held forces, to RK4's error
        assert row["work"] == pytest.approx(row["work_here"], abs=1e-8 * scale)
    assert rows[-1]["ke"] > 0.1
    # the friction loss is the integral of the joints' dissipation (trapezoid rule here: second order)
    powers = [energies(P, r["q"], r["qd"])[2] for r in rows]
    loss = sum(0.5 * (a + b) * h for a, b in zip(powers, powers[1:], strict=False))
    assert rows[-1]["loss"] > 0.0
    assert rows[-1]["loss"] == pytest.approx(loss, rel=1e-3)


# ------------------------------------------------------------------------ (d) FMU states


def test_d_state_save_restore_is_bitwise(plant):
    s = plant()
    assert s.init(max_substep=0.002) == 0
    s.set(**forces(STATIC_FORCE + 40.0))
    for k in range(5):
        assert s.step(k * 0.01, 0.01) == 0
    saved = s.fmu.getFMUState()
    blob = s.fmu.serializeFMUState(saved)
    names = [v.name for v in s.md.modelVariables if v.causality == "output" and v.type == "Real"]

    def run_on():
        for k in range(5, 10):
            s.set(**forces(STATIC_FORCE - 30.0 * k))
            assert s.step(k * 0.01, 0.01) == 0
        return np.array(s.get(*names))

    first = run_on()
    s.fmu.setFMUState(saved)
    again = run_on()
    assert first.tobytes() == again.tobytes()
    restored = s.fmu.deserializeFMUState(blob)
    assert bytes(s.fmu.serializeFMUState(restored)) == bytes(blob)
    s.fmu.setFMUState(restored)
    assert run_on().tobytes() == first.tobytes()
    s.fmu.freeFMUState(saved)
    s.fmu.freeFMUState(restored)


# ------------------------------------------------------------------------ errors, infeasible states


@pytest.mark.parametrize(("name", "value", "text"), [
    ("max_substep", 0.0, "max_substep = 0.0"),
    ("initial_pose.z", float("nan"), "initial_pose.z = nan"),
    ("platform.mass", -5.0, "platform.mass = -5.0"),
    ("variant", 7, "variant = 7: must be one of 0 (full)"),
    ("infeasible_state_policy", 3, "infeasible_state_policy = 3: must be one of 0 (discard)"),
    ("initial_pose.pitch", np.pi / 2, "singular or ill-conditioned mass matrix"),
])
def test_bad_parameters_are_an_error_naming_the_value(plant, name, value, text):
    s = plant()
    assert s.init(**{name: value}) == 3
    assert any(text in m for m in s.errors()), s.errors()
    assert s.step(0.0, 0.01) == 3                       # no stepping with invalid parameters


def test_a_tunable_parameter_is_checked_and_a_rejected_change_keeps_the_old_value(plant):
    s = plant()
    assert s.init() == 0
    assert s.set(**{"platform.mass": -1.0}) == 3
    assert any("platform.mass = -1.0" in m for m in s.errors())
    assert s.get("platform.mass") == [P.platform_mass_kg]
    assert s.set(**{"platform.mass": 2 * P.platform_mass_kg}) == 0


def test_too_many_substeps_are_refused_not_run(plant):
    s = plant()
    assert s.init(max_substep=1e-9) == 0
    assert s.step(0.0, 10.0) == 3
    assert any("more than 1000000" in m for m in s.errors())


def test_stroke_is_a_status_flag_and_the_integration_goes_on(plant):
    s = plant()
    q0 = HOME + [0, 0, 0.3, 0, 0, 0]                     # every leg beyond its stroke
    assert s.init(**initial(q0, np.zeros(6))) == 0
    s.set(**forces(STATIC_FORCE))
    assert s.step(0.0, 0.01) == 0
    assert s.get("status")[0] & 1
    assert s.get("pose_dot.z")[0] != 0.0                  # it moved


def test_a_non_finite_input_holds_the_state_without_a_nan(plant):
    s = plant()
    assert s.init() == 0
    s.set(**forces(STATIC_FORCE))
    assert s.step(0.0, 0.01) == 0
    q_before, qd_before = state(s)
    s.set(**{"actuator_force[3]": float("nan")})
    values = s.get(*POSE_DDOT, "kinetic_energy", *LEG_LENGTH)
    assert np.all(np.isfinite(values))                   # getters: fmi2OK and finite, never NaN
    assert s.get("status")[0] & 8
    assert s.step(0.01, 0.01) == 0                        # default policy: hold
    q, qd = state(s)
    assert np.array_equal(q, q_before) and np.array_equal(qd, qd_before)
    assert any("actuator_force[3] = nan" in m for _, _, m in s.messages)
    s.set(**forces(STATIC_FORCE))
    assert s.step(0.02, 0.01) == 0 and s.get("status") == [0]


def test_discard_policy_keeps_the_state_at_the_start_of_the_step(plant):
    s = plant()
    assert s.init(infeasible_state_policy=0) == 0
    s.set(**forces([float("inf")] * 6))
    assert s.step(0.0, 0.01) == 2                          # fmi2Discard
    assert any("actuator_force[1] = inf" in m for st, _, m in s.messages if st == 2)
    st, t = s.call(s.fmu.getRealStatus, 2)                # fmi2LastSuccessfulTime
    assert st == 0 and t == 0.0
    assert s.step(0.0, 0.01) == 0                          # the same step again: accepted, held
    s.set(**forces(STATIC_FORCE))
    assert s.step(0.01, 0.01) == 0


# ------------------------------------------------------------------------ (e) the checkers


def test_e_fmpy_validation_passes():
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(built_model_fmu("plant"))) == []


def test_e_fmu_compliance_checker_passes(tmp_path):
    run_compliance_checker(built_model_fmu("plant"), tmp_path, forces(STATIC_FORCE))


# ------------------------------------------------------------------------ the FMI 3.0 build


def test_fmi3_plant_steps_bitwise_like_the_fmi2_plant(plant):
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave
    from fmpy.validation import validate_fmu

    fmu3 = built_model_fmu3("plant")
    assert validate_fmu(str(fmu3)) == []
    md3 = read_model_description(str(fmu3))
    arrays = {v.name: v for v in md3.modelVariables}
    assert int(arrays["actuator_force"].dimensions[0].start) == 6 and arrays["pose"].valueReference == 201
    s3 = FMU3Slave(guid=md3.guid, unzipDirectory=extract(str(fmu3)), modelIdentifier="StewartPlatformPlant",
                   instanceName="fmi3")
    s3.instantiate()
    s2 = plant()
    q0 = HOME + [0.01, -0.02, 0.03, 0.02, -0.01, 0.05]
    params = {**initial(q0, np.zeros(6)), "max_substep": 0.004}
    assert s2.init(**params) == 0
    s3.enterInitializationMode(startTime=0.0)
    for name, value in params.items():
        s3.setFloat64([s2.vr[name]], [value])
    s3.exitInitializationMode()
    out2 = [s2.vr[n] for n in (*POSE, *POSE_DOT, *POSE_DDOT, *LEG_LENGTH, "kinetic_energy", "actuator_work")]
    rng = np.random.default_rng(11)
    for k in range(20):
        f = STATIC_FORCE + rng.normal(0.0, 30.0, 6)
        s2.set(**forces(f))
        s3.setFloat64([0], list(f))
        assert s2.step(k * 0.01, 0.01) == 0
        s3.doStep(k * 0.01, 0.01)
        a = np.array(s2.fmu.getReal(out2))
        b = np.array(s3.getFloat64([201, 207, 213, 219, 231, 233], nValues=len(out2)))
        assert a.tobytes() == b.tobytes()
    assert s3.getInt32([s2.vr["status"]]) == [0]
    s3.terminate()
    s3.freeInstance()
