"""Independent reference formulation of the 6-UPS inverse dynamics (test helper, not a test file).

This module re-derives the inverse dynamics of the Stewart platform from first principles, without
using :mod:`stewart_core.kinematics` or :mod:`stewart_core.dynamics`; only the parameter dataclass
(:class:`stewart_core.PlatformParams`) and the conventions documented in :mod:`stewart_core.params`
are shared.  It exists so that the library's Newton-Euler implementation can be checked against a
formulation that has no code and no derivation steps in common with it.

Method
------
*Exact time derivatives by truncated Taylor arithmetic.*  :class:`Jet` carries an array value together
with its first and second time derivatives (any numpy shape) and propagates them exactly through
``+ - * / @``, ``sqrt``, ``sin``, ``cos``, ``cross`` and stacking (Leibniz rule for products,
Faa di Bruno to second order for the scalar functions).  Seeding the six pose coordinates with
``(pose, pose_dot, pose_ddot)`` and evaluating the *position-level* kinematics of every body
therefore yields velocities and accelerations without any hand-derived velocity or acceleration
formula:

* platform: ``R = Rz(yaw) Ry(pitch) Rx(roll)``, origin ``X``, centre of mass ``X + R r_o``;
* leg i: ``L_i = X + R p_i - b_i``, ``l_i = |L_i|``, ``n_i = L_i / l_i``,
  ``v_i = n_i x u_i / |n_i x u_i|``, ``c'_i = n_i x v_i``, leg frame ``T_i = [n_i v_i c'_i]``;
  cylinder centre of mass ``b_i + e_d n_i``, piston centre of mass ``b_i + (l_i - e_u) n_i``.

For any body with rotation-matrix jet ``Q`` the angular velocity is ``omega = vee(dQ/dt Q^T)`` and the
angular acceleration is the time derivative of that jet (so the legs' spin about their own axis,
implied by the universal joint, is included automatically).

*Kane's method (principle of virtual power).*  The pose ``q`` (6 numbers) is a set of independent
generalized coordinates of the closed-chain mechanism.  The partial velocities of a body,
``dv/dq_dot_k`` and ``domega/dq_dot_k``, equal the first-order directional derivatives of the
position/rotation kinematics along the unit pose direction ``e_k``; they are obtained from first-order
jets seeded with ``(pose, e_k)``.  The same jets give the leg-length Jacobian ``J_q = dl/dq`` (6 x 6).
The actuators do virtual power ``sum_i F_i dl_i/dt``, so Kane's equations read

    J_q^T F_act = sum_bodies [ m (a - g) . dv/dq_dot + (I alpha + omega x I omega) . domega/dq_dot ]
                  - Q_friction - Q_external

with the world inertia ``I = Q I_body Q^T``, and the generalized friction and external forces

* universal joint:  ``Q_k = -C_u  omega_i . domega_i/dq_dot_k``
* spherical joint:  ``Q_k = -C_s (omega_i - omega_p) . (domega_i/dq_dot_k - domega_p/dq_dot_k)``
* prismatic joint:  ``Q_k = -C_p  l_dot_i  J_q[i, k]``
* external wrench:  ``Q_k = (R F_ext) . dX_dot/dq_dot_k + (R M_ext) . domega_p/dq_dot_k``.

Joint reactions never appear (they do no virtual power), which is what makes this formulation
independent of the library's body-by-body Newton-Euler recursion.

The module also provides independent *checks* used by the tests: the mechanical energy and its exact
time derivative (power balance), a Cartesian-wrench statics solution, a per-leg Newton-Euler
reconstruction of the spherical-joint reaction forces, and the platform's Newton-Euler residual.

Body numbering used throughout: 0 = platform, 1..6 = lower parts (cylinders) of legs 1..6,
7..12 = upper parts (pistons) of legs 1..6.  All quantities are SI and expressed in the world frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from stewart_core.params import PlatformParams

N_LEGS = 6
N_BODIES = 1 + 2 * N_LEGS
PLATFORM = 0
LOWER = slice(1, 1 + N_LEGS)
UPPER = slice(1 + N_LEGS, 1 + 2 * N_LEGS)


# ---------------------------------------------------------------------------------------------
# truncated Taylor arithmetic


class Jet:
    """An array-valued quantity with its time derivatives up to ``order`` (0, 1 or 2).

    ``derivs[k]`` is the k-th time derivative (not the Taylor coefficient), all of the same shape.
    Binary operations with plain numbers/arrays treat those as constants; with another jet the result
    has the lower of the two orders.  :meth:`derivative` drops one order (a jet of x of order 2 gives
    the jet of dx/dt of order 1).
    """

    __array_ufunc__ = None  # make numpy defer to our reflected operators (array @ Jet etc.)

    def __init__(self, derivs: Sequence[np.ndarray]):
        if not 1 <= len(derivs) <= 3:
            raise ValueError("Jet supports orders 0 to 2")
        self.derivs = tuple(np.asarray(d, dtype=float) for d in derivs)

    # -- construction / access
    @classmethod
    def constant(cls, value, order: int) -> Jet:
        """A jet of a time-invariant quantity."""
        value = np.asarray(value, dtype=float)
        return cls([value] + [np.zeros_like(value)] * order)

    @property
    def order(self) -> int:
        return len(self.derivs) - 1

    @property
    def value(self) -> np.ndarray:
        return self.derivs[0]

    @property
    def shape(self) -> tuple[int, ...]:
        return self.derivs[0].shape

    def derivative(self) -> Jet:
        """The jet of the time derivative (one order lower)."""
        if self.order == 0:
            raise ValueError("cannot differentiate an order-0 jet")
        return Jet(self.derivs[1:])

    def _lift(self, other) -> Jet:
        return other if isinstance(other, Jet) else Jet.constant(other, self.order)

    # -- linear operations
    def __add__(self, other) -> Jet:
        other = self._lift(other)
        n = min(self.order, other.order)
        return Jet([self.derivs[k] + other.derivs[k] for k in range(n + 1)])

    __radd__ = __add__

    def __neg__(self) -> Jet:
        return Jet([-d for d in self.derivs])

    def __sub__(self, other) -> Jet:
        return self + (-self._lift(other))

    def __rsub__(self, other) -> Jet:
        return self._lift(other) - self

    def __getitem__(self, index) -> Jet:
        return Jet([d[index] for d in self.derivs])

    @property
    def T(self) -> Jet:  # noqa: N802 (numpy naming)
        """Swap the last two axes (matrix transpose, batched)."""
        return Jet([np.swapaxes(d, -1, -2) for d in self.derivs])

    def sum(self, axis=None) -> Jet:
        return Jet([d.sum(axis=axis) for d in self.derivs])

    # -- bilinear operations (Leibniz rule)
    def _leibniz(self, other: Jet, op) -> Jet:
        n = min(self.order, other.order)
        return Jet([sum(math.comb(m, k) * op(self.derivs[k], other.derivs[m - k]) for k in range(m + 1))
                    for m in range(n + 1)])

    def __mul__(self, other) -> Jet:
        return self._leibniz(self._lift(other), np.multiply)

    __rmul__ = __mul__

    def __matmul__(self, other) -> Jet:
        return self._leibniz(self._lift(other), np.matmul)

    def __rmatmul__(self, other) -> Jet:
        return self._lift(other)._leibniz(self, np.matmul)

    def __truediv__(self, other) -> Jet:
        if isinstance(other, Jet):
            return self * other.reciprocal()
        return Jet([d / other for d in self.derivs])

    def __rtruediv__(self, other) -> Jet:
        return self.reciprocal() * other

    # -- elementwise scalar functions (chain rule to second order)
    def _chain(self, f0: np.ndarray, f1: np.ndarray, f2: np.ndarray) -> Jet:
        """Jet of f(self) given f, f', f'' evaluated at the value."""
        out = [f0]
        if self.order >= 1:
            out.append(f1 * self.derivs[1])
        if self.order >= 2:
            out.append(f2 * self.derivs[1] ** 2 + f1 * self.derivs[2])
        return Jet(out)

    def reciprocal(self) -> Jet:
        x = self.value
        return self._chain(1.0 / x, -1.0 / x**2, 2.0 / x**3)

    def sqrt(self) -> Jet:
        s = np.sqrt(self.value)
        return self._chain(s, 0.5 / s, -0.25 / (s * self.value))

    def sin(self) -> Jet:
        x = self.value
        return self._chain(np.sin(x), np.cos(x), -np.sin(x))

    def cos(self) -> Jet:
        x = self.value
        return self._chain(np.cos(x), -np.sin(x), -np.cos(x))


def jet_cross(a, b) -> Jet:
    """Cross product along the last axis (bilinear, hence Leibniz)."""
    a = a if isinstance(a, Jet) else Jet.constant(a, b.order)
    b = b if isinstance(b, Jet) else Jet.constant(b, a.order)
    return a._leibniz(b, lambda x, y: np.cross(x, y))


def jet_dot(a: Jet, b) -> Jet:
    """Dot product along the last axis."""
    return (a * b).sum(axis=-1)


def jet_norm(a: Jet) -> Jet:
    """Euclidean norm along the last axis."""
    return jet_dot(a, a).sqrt()


def jet_stack(items: Sequence, axis: int = 0) -> Jet:
    """``np.stack`` for a mixture of jets and constants (constants get zero derivatives)."""
    order = min(it.order for it in items if isinstance(it, Jet))
    lifted = [it if isinstance(it, Jet) else Jet.constant(it, order) for it in items]
    return Jet([np.stack([it.derivs[k] for it in lifted], axis=axis) for k in range(order + 1)])


def vee(skew: np.ndarray) -> np.ndarray:
    """Axial vector of the antisymmetric part of a (batch of) 3x3 matrix: vee([w]x) = w."""
    return 0.5 * np.stack([skew[..., 2, 1] - skew[..., 1, 2],
                           skew[..., 0, 2] - skew[..., 2, 0],
                           skew[..., 1, 0] - skew[..., 0, 1]], axis=-1)


def jet_vee(skew: Jet) -> Jet:
    """:func:`vee` applied to every derivative (vee is linear)."""
    return Jet([vee(d) for d in skew.derivs])


def angular_velocity_jet(rotation: Jet) -> Jet:
    """World-frame angular velocity ``omega = vee(dQ/dt Q^T)`` of a rotation-matrix jet ``Q`` (one
    order lower: an order-2 rotation jet gives (omega, alpha))."""
    return jet_vee(rotation.derivative() @ rotation.T)


# ---------------------------------------------------------------------------------------------
# position-level kinematics on jets


@dataclass(frozen=True)
class MechanismJets:
    """Positions and orientations of all bodies as jets (world frame).

    origin_m (3,): platform origin X; rotation (3, 3): platform R; platform_com_m (3,);
    platform_joints_m (6, 3): S centres a_i; leg_length_m (6,): l_i; leg_axis (6, 3): n_i;
    leg_frame (6, 3, 3): T_i = [n_i v_i c'_i] (columns); lower_com_m, upper_com_m (6, 3).
    """

    origin_m: Jet
    rotation: Jet
    platform_com_m: Jet
    platform_joints_m: Jet
    leg_length_m: Jet
    leg_axis: Jet
    leg_frame: Jet
    lower_com_m: Jet
    upper_com_m: Jet


def rotation_zyx(roll: Jet, pitch: Jet, yaw: Jet) -> Jet:
    """R = Rz(yaw) Ry(pitch) Rx(roll) built element by element from sin/cos jets."""
    order = roll.order
    one, zero = Jet.constant(1.0, order), Jet.constant(0.0, order)
    cr, sr, cp, sp, cy, sy = roll.cos(), roll.sin(), pitch.cos(), pitch.sin(), yaw.cos(), yaw.sin()

    def mat(rows):
        return jet_stack([jet_stack(row) for row in rows])

    rx = mat([[one, zero, zero], [zero, cr, -sr], [zero, sr, cr]])
    ry = mat([[cp, zero, sp], [zero, one, zero], [-sp, zero, cp]])
    rz = mat([[cy, -sy, zero], [sy, cy, zero], [zero, zero, one]])
    return rz @ ry @ rx


def mechanism_kinematics(params: PlatformParams, pose: Jet) -> MechanismJets:
    """Every body's position/orientation jet from a pose jet (x, y, z, roll, pitch, yaw)."""
    origin = pose[0:3]
    rotation = rotation_zyx(pose[3], pose[4], pose[5])
    platform_com = origin + rotation @ params.platform_com_m
    # a_i = X + R p_i for all legs at once: rows p_i^T R^T
    joints = origin + params.platform_joints_m @ rotation.T
    leg_vec = joints - params.base_joints_m
    length = jet_norm(leg_vec)
    axis = leg_vec / jet_stack([length] * 3, axis=-1)
    n_cross_u = jet_cross(axis, params.base_axes)
    second_axis = n_cross_u / jet_stack([jet_norm(n_cross_u)] * 3, axis=-1)
    third_axis = jet_cross(axis, second_axis)
    frame = jet_stack([axis, second_axis, third_axis], axis=-1)
    e_lower = np.array([part.com_distance_m for part in params.lower])[:, None]
    e_upper = np.array([part.com_distance_m for part in params.upper])[:, None]
    lower_com = params.base_joints_m + axis * e_lower
    upper_com = params.base_joints_m + axis * (jet_stack([length] * 3, axis=-1) - e_upper)
    return MechanismJets(origin, rotation, platform_com, joints, length, axis, frame, lower_com, upper_com)


def body_com_jets(kin: MechanismJets) -> Jet:
    """(13, 3) centre-of-mass jets in body order (platform, cylinders, pistons)."""
    return Jet([np.concatenate([kin.platform_com_m.derivs[k][None], kin.lower_com_m.derivs[k],
                                kin.upper_com_m.derivs[k]]) for k in range(kin.rotation.order + 1)])


def body_rotation_jets(kin: MechanismJets) -> Jet:
    """(13, 3, 3) rotation-matrix jets in body order (both parts of a leg turn with T_i)."""
    return Jet([np.concatenate([kin.rotation.derivs[k][None], kin.leg_frame.derivs[k],
                                kin.leg_frame.derivs[k]]) for k in range(kin.rotation.order + 1)])


# ---------------------------------------------------------------------------------------------
# body states


@dataclass(frozen=True)
class BodyStates:
    """State of the 13 rigid bodies at one instant (world frame, body order as in the module doc).

    mass_kg (13,), com_m / velocity_m_s / acceleration_m_s2 (13, 3), omega_rad_s / alpha_rad_s2
    (13, 3), rotation (13, 3, 3), inertia_world_kg_m2 (13, 3, 3) about each centre of mass.
    """

    mass_kg: np.ndarray
    com_m: np.ndarray
    velocity_m_s: np.ndarray
    acceleration_m_s2: np.ndarray
    omega_rad_s: np.ndarray
    alpha_rad_s2: np.ndarray
    rotation: np.ndarray
    inertia_world_kg_m2: np.ndarray


def body_mass_properties(params: PlatformParams, massless_legs: bool) -> tuple[np.ndarray, np.ndarray]:
    """Masses (13,) and inertias about the centres of mass in body axes (13, 3, 3)."""
    leg_scale = 0.0 if massless_legs else 1.0
    masses = np.array([params.platform_mass_kg]
                      + [leg_scale * part.mass_kg for part in params.lower]
                      + [leg_scale * part.mass_kg for part in params.upper])
    inertias = np.stack([params.platform_inertia_kg_m2]
                        + [leg_scale * part.inertia_kg_m2 for part in params.lower]
                        + [leg_scale * part.inertia_kg_m2 for part in params.upper])
    return masses, inertias


def body_states(params: PlatformParams, kin: MechanismJets, massless_legs: bool = False) -> BodyStates:
    """Velocities, accelerations, angular velocities/accelerations of all bodies from order-2 jets."""
    if kin.rotation.order < 2:
        raise ValueError("body states need second-order jets")
    com = body_com_jets(kin)
    rot = body_rotation_jets(kin)
    omega = angular_velocity_jet(rot)
    masses, inertias_body = body_mass_properties(params, massless_legs)
    q = rot.value
    inertia_world = q @ inertias_body @ np.swapaxes(q, -1, -2)
    return BodyStates(masses, com.derivs[0], com.derivs[1], com.derivs[2], omega.derivs[0], omega.derivs[1],
                      q, inertia_world)


@dataclass(frozen=True)
class PartialVelocities:
    """Partial velocities with respect to the six pose rates (index k first).

    linear_m (6, 13, 3): d v_com / d q_dot_k; angular (6, 13, 3): d omega / d q_dot_k;
    origin_m (6, 3): d X_dot / d q_dot_k; leg_length_jacobian (6, 6): J_q[i, k] = d l_i / d q_k.
    """

    linear_m: np.ndarray
    angular: np.ndarray
    origin_m: np.ndarray
    leg_length_jacobian: np.ndarray


def partial_velocities(params: PlatformParams, pose: np.ndarray) -> PartialVelocities:
    """Partial velocities from six first-order jets seeded with the unit pose directions e_k."""
    lin, ang, orig, jac = [], [], [], []
    rot0 = None
    for k in range(6):
        seed = Jet([np.asarray(pose, dtype=float), np.eye(6)[k]])
        kin = mechanism_kinematics(params, seed)
        com = body_com_jets(kin)
        rot = body_rotation_jets(kin)
        rot0 = rot.value
        lin.append(com.derivs[1])
        ang.append(vee(rot.derivs[1] @ np.swapaxes(rot0, -1, -2)))
        orig.append(kin.origin_m.derivs[1])
        jac.append(kin.leg_length_m.derivs[1])
    return PartialVelocities(np.array(lin), np.array(ang), np.array(orig), np.array(jac).T)


# ---------------------------------------------------------------------------------------------
# inverse dynamics by Kane's method


@dataclass(frozen=True)
class ReferenceSolution:
    """Result of :func:`reference_inverse_dynamics`.

    actuator_force_N (6,); leg_length_m, leg_rate_m_s, leg_accel_m_s2 (6,); platform_joints_m (6, 3);
    leg_frame (6, 3, 3); states: :class:`BodyStates`; partials: :class:`PartialVelocities`;
    generalized_inertia_N (6,): the inertia-and-gravity part of the right-hand side (for diagnosis).
    """

    actuator_force_N: np.ndarray
    leg_length_m: np.ndarray
    leg_rate_m_s: np.ndarray
    leg_accel_m_s2: np.ndarray
    platform_joints_m: np.ndarray
    leg_frame: np.ndarray
    states: BodyStates
    partials: PartialVelocities
    generalized_inertia_N: np.ndarray


def pose_jet(pose, pose_dot, pose_ddot) -> Jet:
    """Second-order jet of the six pose coordinates."""
    return Jet([np.asarray(pose, float), np.asarray(pose_dot, float), np.asarray(pose_ddot, float)])


def reference_inverse_dynamics(params: PlatformParams, pose, pose_dot, pose_ddot, f_ext=(0.0, 0.0, 0.0),
                               m_ext=(0.0, 0.0, 0.0), massless_legs: bool = False) -> ReferenceSolution:
    """Actuator forces [N] from Kane's equations (see the module docstring for the formula).

    ``f_ext`` [N] and ``m_ext`` [N m] are given in the platform frame and act at the platform origin.
    ``massless_legs`` zeroes the leg parts' masses and inertias (friction is kept).
    """
    kin = mechanism_kinematics(params, pose_jet(pose, pose_dot, pose_ddot))
    st = body_states(params, kin, massless_legs)
    pv = partial_velocities(params, pose)
    gravity = np.asarray(params.gravity_m_s2)

    # inertia + gravity: m (a - g) . dv/dq_dot + (I alpha + omega x I omega) . domega/dq_dot
    inertial_force = st.mass_kg[:, None] * (st.acceleration_m_s2 - gravity)
    i_omega = np.einsum("bij,bj->bi", st.inertia_world_kg_m2, st.omega_rad_s)
    inertial_torque = (np.einsum("bij,bj->bi", st.inertia_world_kg_m2, st.alpha_rad_s2)
                       + np.cross(st.omega_rad_s, i_omega))
    q_inertia = (np.einsum("kbi,bi->k", pv.linear_m, inertial_force)
                 + np.einsum("kbi,bi->k", pv.angular, inertial_torque))

    # friction (generalized forces, these are "applied" so they enter with a minus sign)
    leg_rate = kin.leg_length_m.derivs[1]
    omega_leg = st.omega_rad_s[LOWER]
    omega_p = st.omega_rad_s[PLATFORM]
    relative = omega_leg - omega_p
    w_leg = pv.angular[:, LOWER]          # (6 coords, 6 legs, 3)
    w_p = pv.angular[:, PLATFORM]         # (6 coords, 3)
    q_friction = (-params.friction_universal_N_m_s * np.einsum("kli,li->k", w_leg, omega_leg)
                  - params.friction_spherical_N_m_s * np.einsum("kli,li->k", w_leg - w_p[:, None], relative)
                  - params.friction_prismatic_N_s_m * pv.leg_length_jacobian.T @ leg_rate)

    rot = kin.rotation.value
    force_world = rot @ np.asarray(f_ext, float)
    moment_world = rot @ np.asarray(m_ext, float)
    q_external = pv.origin_m @ force_world + w_p @ moment_world

    rhs = q_inertia - q_friction - q_external
    forces = np.linalg.solve(pv.leg_length_jacobian.T, rhs)
    return ReferenceSolution(forces, kin.leg_length_m.value, leg_rate, kin.leg_length_m.derivs[2],
                             kin.platform_joints_m.value, kin.leg_frame.value, st, pv, q_inertia)


# ---------------------------------------------------------------------------------------------
# independent checks


@dataclass(frozen=True)
class EnergyRates:
    """Kinetic energy T [J], potential energy V [J] and their time derivatives [W]."""

    kinetic_J: float
    kinetic_rate_W: float
    potential_J: float
    potential_rate_W: float


def mechanical_energy(params: PlatformParams, pose, pose_dot, pose_ddot,
                      massless_legs: bool = False) -> EnergyRates:
    """T = sum 1/2 m |v|^2 + 1/2 w_b . I_b w_b and V = -sum m g . c, with d/dt taken by the jets.

    The body-frame angular velocity ``w_b = vee(Q^T dQ/dt)`` is used with the constant body-axes
    inertia, so no world-inertia derivative is needed; ``T`` is itself an order-1 jet built from the
    order-1 velocity jets (``derivative()`` of the order-2 position jets).
    """
    kin = mechanism_kinematics(params, pose_jet(pose, pose_dot, pose_ddot))
    masses, inertias_body = body_mass_properties(params, massless_legs)
    com = body_com_jets(kin)
    rot = body_rotation_jets(kin)
    vel = com.derivative()
    omega_body = jet_vee(rot.T @ rot.derivative())  # Q^T dQ/dt, order 1
    i_w = Jet([np.einsum("bij,bj->bi", inertias_body, d) for d in omega_body.derivs])
    kinetic = (0.5 * masses * jet_dot(vel, vel) + 0.5 * jet_dot(omega_body, i_w)).sum()
    potential = (-masses * jet_dot(com, np.asarray(params.gravity_m_s2))).sum()
    return EnergyRates(float(kinetic.value), float(kinetic.derivs[1]), float(potential.value),
                       float(potential.derivs[1]))


def dissipated_power_W(params: PlatformParams, solution: ReferenceSolution) -> float:
    """Power lost in the viscous joints: C_u |w_i|^2 + C_s |w_i - w_p|^2 + C_p l_dot_i^2, summed."""
    st = solution.states
    omega_leg = st.omega_rad_s[LOWER]
    relative = omega_leg - st.omega_rad_s[PLATFORM]
    return float(params.friction_universal_N_m_s * np.sum(omega_leg**2)
                 + params.friction_spherical_N_m_s * np.sum(relative**2)
                 + params.friction_prismatic_N_s_m * np.sum(solution.leg_rate_m_s**2))


def external_power_W(solution: ReferenceSolution, pose_dot, f_ext, m_ext) -> float:
    """Power of the external wrench: (R F_ext) . X_dot + (R M_ext) . omega_p."""
    rot = solution.states.rotation[PLATFORM]
    return float((rot @ np.asarray(f_ext, float)) @ np.asarray(pose_dot, float)[:3]
                 + (rot @ np.asarray(m_ext, float)) @ solution.states.omega_rad_s[PLATFORM])


def rotation_matrix_zyx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Closed-form R = Rz(yaw) Ry(pitch) Rx(roll) (plain floats, used by the statics check)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def cartesian_jacobian(params: PlatformParams, pose) -> np.ndarray:
    """Leg-rate Jacobian in platform twist coordinates: l_dot_i = [n_i^T, (R p_i x n_i)^T] [X_dot; w].

    Built directly from vectors (no jets), so it is independent of :func:`partial_velocities`.
    """
    rot = rotation_matrix_zyx(*(float(c) for c in pose[3:6]))
    arm = params.platform_joints_m @ rot.T
    leg = np.asarray(pose[:3], float) + arm - params.base_joints_m
    axis = leg / np.linalg.norm(leg, axis=1, keepdims=True)
    return np.hstack([axis, np.cross(arm, axis)])


def static_actuator_forces(params: PlatformParams, pose, f_ext=(0.0, 0.0, 0.0),
                           m_ext=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Massless-leg statics: solve J^T F = -(applied wrench on the platform about X).

    Applied wrench: weight m_p g at the centre of mass and (R F_ext, R M_ext) at X.  The legs push the
    platform with F_i n_i at a_i, whose wrench about X is J^T F (J from :func:`cartesian_jacobian`).
    """
    jac = cartesian_jacobian(params, pose)
    rot = rotation_matrix_zyx(*(float(c) for c in pose[3:6]))
    weight = params.platform_mass_kg * np.asarray(params.gravity_m_s2)
    force = weight + rot @ np.asarray(f_ext, float)
    moment = np.cross(rot @ params.platform_com_m, weight) + rot @ np.asarray(m_ext, float)
    return np.linalg.solve(jac.T, -np.concatenate([force, moment]))


def _leg_moment_about_base(params: PlatformParams, solution: ReferenceSolution) -> np.ndarray:
    """tau_i (6, 3): sum over both leg parts of (c - b_i) x m (a - g) + I alpha + w x I w, plus the
    friction torques C_u w_i + C_s (w_i - w_p) (moved to the inertial side)."""
    st = solution.states
    gravity = np.asarray(params.gravity_m_s2)
    forces_inertial = st.mass_kg[:, None] * (st.acceleration_m_s2 - gravity)
    torques_inertial = (np.einsum("bij,bj->bi", st.inertia_world_kg_m2, st.alpha_rad_s2)
                        + np.cross(st.omega_rad_s, np.einsum("bij,bj->bi", st.inertia_world_kg_m2,
                                                             st.omega_rad_s)))
    base = np.asarray(params.base_joints_m)
    omega_leg = st.omega_rad_s[LOWER]
    tau = np.zeros((N_LEGS, 3))
    for part in (LOWER, UPPER):
        tau += np.cross(st.com_m[part] - base, forces_inertial[part]) + torques_inertial[part]
    return tau + (params.friction_universal_N_m_s * omega_leg
                  + params.friction_spherical_N_m_s * (omega_leg - st.omega_rad_s[PLATFORM]))


def s_joint_forces_from_legs(params: PlatformParams, solution: ReferenceSolution) -> np.ndarray:
    """Force on each leg from the platform at its S joint (6, 3), from the legs' own Newton-Euler.

    * Piston, along n_i: m_u (a_u - g) . n = F . n + F_act - C_p l_dot (the cylinder's bearing
      reaction is perpendicular to n).
    * Whole leg, moments about b_i: tau = sum_parts [(c - b) x m (a - g) + I alpha + w x I w]
      + C_u w + C_s (w - w_p) = L x F + M_U, where the U joint's constraint moment M_U is along
      u x v, hence has no component along u or v.  Projecting on u gives F . v = -tau . u / (l |n x u|);
      projecting on v gives F . c' = -tau . v / l.
    """
    st = solution.states
    frame = solution.leg_frame
    n, v, c = frame[..., 0], frame[..., 1], frame[..., 2]
    u = np.asarray(params.base_axes)
    length = solution.leg_length_m
    tau = _leg_moment_about_base(params, solution)
    piston_inertial = st.mass_kg[UPPER, None] * (st.acceleration_m_s2[UPPER] - np.asarray(params.gravity_m_s2))
    axial = (np.sum(piston_inertial * n, axis=1) - solution.actuator_force_N
             + params.friction_prismatic_N_s_m * solution.leg_rate_m_s)
    sin_nu = np.linalg.norm(np.cross(n, u), axis=1)
    along_v = -np.sum(tau * u, axis=1) / (length * sin_nu)
    along_c = -np.sum(tau * v, axis=1) / length
    return axial[:, None] * n + along_v[:, None] * v + along_c[:, None] * c


def u_joint_constraint_moments(params: PlatformParams, solution: ReferenceSolution,
                               s_joint_forces_N: np.ndarray) -> np.ndarray:
    """Constraint moment M_U (6, 3) of the base on each leg at its U joint (friction excluded):
    M_U = tau - L x F from the whole-leg moment balance of :func:`s_joint_forces_from_legs`."""
    leg_vec = solution.platform_joints_m - np.asarray(params.base_joints_m)
    return _leg_moment_about_base(params, solution) - np.cross(leg_vec, s_joint_forces_N)


def platform_newton_euler_residual(params: PlatformParams, solution: ReferenceSolution,
                                   leg_forces_N: np.ndarray, f_ext=(0.0, 0.0, 0.0),
                                   m_ext=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Residual of the platform's Newton-Euler equations for given S-joint forces F_i (on the legs).

    Force [N]:   -sum F_i + m_p g + R F_ext - m_p a_c
    Moment [N m] about the centre of mass c:
        sum (a_i - c) x (-F_i) + (X - c) x R F_ext + R M_ext + C_s sum (w_i - w_p) - (I alpha + w x I w)
    """
    st = solution.states
    rot = st.rotation[PLATFORM]
    com = st.com_m[PLATFORM]
    origin = com - rot @ params.platform_com_m
    force_ext = rot @ np.asarray(f_ext, float)
    mass = st.mass_kg[PLATFORM]
    force_res = (-leg_forces_N.sum(axis=0) + mass * np.asarray(params.gravity_m_s2) + force_ext
                 - mass * st.acceleration_m_s2[PLATFORM])
    inertia = st.inertia_world_kg_m2[PLATFORM]
    omega = st.omega_rad_s[PLATFORM]
    euler = inertia @ st.alpha_rad_s2[PLATFORM] + np.cross(omega, inertia @ omega)
    friction = params.friction_spherical_N_m_s * np.sum(st.omega_rad_s[LOWER] - omega, axis=0)
    moment_res = (np.cross(solution.platform_joints_m - com, -leg_forces_N).sum(axis=0)
                  + np.cross(origin - com, force_ext) + rot @ np.asarray(m_ext, float) + friction - euler)
    return force_res, moment_res
