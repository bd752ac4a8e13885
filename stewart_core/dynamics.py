"""Newton-Euler inverse dynamics of the 6-UPS platform, paper eqs (25)-(38) (Python reference).

The readable reference of the C kernel (``kernel/stewart_kernel.c``): numpy vector algebra, one
function per equation group, all legs of N samples at once.  :func:`assemble` is the one place
where the groups are put together; one pose and a batch both go through it.

Per leg (both rigid parts together), Euler's equation about the fixed U-joint centre b_i gives the
universal-joint moment m_i c_i and the force F_i of the platform on the leg up to its component
along the leg (eqs 27-32); the piston's equation along the leg links that component to the
actuator force (eq 33); the platform's Newton and Euler equations (eqs 34-38) then give the six
axial components from a 6x6 linear system whose matrix is the transposed leg Jacobian.

Corrections to the printed paper (``docs/model.md``): Euler's equation of a
part about b_i is written with the inertia about the part's own centre of mass,
I_cm alpha + omega x I_cm omega + m L x L'' (the appendix's parallel-axis shift combined with
eq 27's m L x L'' would count the transport term twice); eq 27 means the accelerations L'' of
eqs 25-26; d is the lower part, u the upper part; the appendix closed forms are replaced by a
direct evaluation of eqs 27-36 followed by eqs 37-38.

Sign conventions: the actuator force is positive when it pushes the platform away from the base
(extends the leg).  ``joint_force_N`` is the force of the platform on leg i at its S joint, and
``ujoint_moment_N_m`` the moment m_i c_i of the base on leg i through its U joint, both in {W}.
The external force and moment act on the platform at its origin and are given in {P}.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .kinematics import LegKinematics, PlatformMotion, cross, dot, float_array, leg_kinematics, platform_motion, rotate
from .params import PlatformParams
from .results import RESULT_FIELDS, InverseDynamicsResult, Status, Variant
from .vocabulary import JACOBIAN_MAX_COND, UJOINT_DEGENERATE_SIN, UJOINT_MIN_SIN


@dataclass(frozen=True)
class ModelData:
    """Everything an evaluation needs, derived once per (params, variant) (the C ``sk_model``)."""

    b: np.ndarray            # (6, 3) U-joint centres {W}
    u: np.ndarray            # (6, 3) U-joint axes {W}
    p: np.ndarray            # (6, 3) S-joint centres {P}
    m_d: np.ndarray          # (6,) lower-part masses [kg] (0 for massless legs)
    m_u: np.ndarray          # (6,) upper-part masses [kg]
    e_d: np.ndarray          # (6,) lower COM distance from b_i [m]
    e_u: np.ndarray          # (6,) upper COM distance from the S joint [m]
    leg_inertia: np.ndarray  # (6, 3, 3) I_d + I_u about their own COMs, leg frame [n v c']
    spin: bool
    m_p: float
    r_o: np.ndarray          # (3,) platform COM in {P}
    inertia_p: np.ndarray    # (3, 3) platform inertia about its COM, {P}
    g: np.ndarray            # (3,) gravity {W}
    c_u: float
    c_s: float
    c_p: float
    l_c: float               # characteristic length scaling the Jacobian's rotational rows
    l_min: float
    l_max: float


@lru_cache(maxsize=64)
def model_data(params: PlatformParams, variant: Variant) -> ModelData:
    k = 0.0 if variant is Variant.MASSLESS_LEGS else 1.0  # massless legs: no mass, no inertia
    return ModelData(
        b=params.base_joints_m, u=params.base_axes, p=params.platform_joints_m,
        m_d=k * np.array([part.mass_kg for part in params.lower]),
        m_u=k * np.array([part.mass_kg for part in params.upper]),
        e_d=np.array([part.com_distance_m for part in params.lower]),
        e_u=np.array([part.com_distance_m for part in params.upper]),
        leg_inertia=k * np.array([lo.inertia_kg_m2 + up.inertia_kg_m2 for lo, up in zip(params.lower, params.upper,
                                                                                       strict=True)]),
        spin=variant is not Variant.NO_SPIN, m_p=params.platform_mass_kg, r_o=params.platform_com_m,
        inertia_p=params.platform_inertia_kg_m2, g=params.gravity_m_s2,
        c_u=params.friction_universal_N_m_s, c_s=params.friction_spherical_N_m_s,
        c_p=params.friction_prismatic_N_s_m, l_c=params.characteristic_length_m,
        l_min=params.stroke_min_m, l_max=params.stroke_max_m)


# ---------------------------------------------------------------------------------------------
# the legs: eqs (25)-(33)


def leg_com_accelerations(md: ModelData, k: LegKinematics):
    """Eqs (25), (26): the parts' centres of mass on the leg axis relative to b_i,
    L_d = e_d n (lower part), L_u = (l - e_u) n (upper part), and their accelerations
    L_d'' = e_d n'',  L_u'' = l'' n + 2 l' n' + (l - e_u) n''."""
    lu = (k.l - md.e_u)[..., None]
    L_d = md.e_d[:, None] * k.n
    L_u = lu * k.n
    L_d_dd = md.e_d[:, None] * k.ndd
    L_u_dd = k.ldd[..., None] * k.n + 2.0 * k.ld[..., None] * k.nd + lu * k.ndd
    return L_d, L_u, L_d_dd, L_u_dd


def leg_euler_equation(md: ModelData, k: LegKinematics) -> np.ndarray:
    """Euler's equation of both leg parts about their own centres of mass, in the leg frame
    T = [n v c'] where their inertia I_leg is constant: h = I a + w x I w, with w = T^T omega_i and
    a = T^T alpha_i (model notes: the inertia about the own centres of mass, not shifted to b_i).
    Returns h in leg-frame components (h . n, h . v, h . c')."""
    def to_leg(x):
        return np.stack([dot(k.n, x), dot(k.v, x), dot(k.cp, x)], axis=-1)

    def inertia_times(x):
        return rotate_legs(md.leg_inertia, x)

    w, a = to_leg(k.w_leg), to_leg(k.a_leg)
    return inertia_times(a) + cross(w, inertia_times(w))


def rotate_legs(M: np.ndarray, x: np.ndarray) -> np.ndarray:
    """M_i x_i for per-leg 3x3 matrices M (6, 3, 3) and vectors x (N, 6, 3) (rows dotted with x)."""
    return np.stack([dot(M[:, i, :], x) for i in range(3)], axis=-1)


def leg_moment_balance(md: ModelData, m: PlatformMotion, k: LegKinematics, h_leg, L_d, L_u, L_d_dd, L_u_dd):
    """Eqs (27)-(30): N_i, everything in leg i's Euler equation about b_i except the joint
    reactions (L_i x F_i + m_i c_i = N_i):
    N_i = T h + m_d L_d x L_d'' + m_u L_u x L_u'' - (m_d L_d + m_u L_u) x G + C_u omega_i + C_s (omega_i - omega),
    with h from :func:`leg_euler_equation`.

    Returns N_i and its axial component n_i . N_i = h . n + C_u n_i . omega_i + C_s n_i . (omega_i - omega),
    taken term by term (the n x (...) terms have none): projecting the whole N_i would cancel large
    transport terms near the U-joint singularity."""
    h_world = h_leg[..., 0, None] * k.n + h_leg[..., 1, None] * k.v + h_leg[..., 2, None] * k.cp
    transport = md.m_d[:, None] * cross(L_d, L_d_dd) + md.m_u[:, None] * cross(L_u, L_u_dd)
    gravity = cross(md.m_d[:, None] * L_d + md.m_u[:, None] * L_u, md.g)
    friction = md.c_u * k.w_leg + md.c_s * (k.w_leg - m.w[:, None])
    N_axial = h_leg[..., 0] + (md.c_u + md.c_s) * dot(k.n, k.w_leg) - md.c_s * dot(k.n, m.w[:, None])
    return h_world + transport - gravity + friction, N_axial


def ujoint_moment(k: LegKinematics, N_axial: np.ndarray) -> np.ndarray:
    """Eq (31): the U joint carries a moment only along c_i; n_i . (L_i x F_i) = 0, so
    m_i = n_i . N_i / (n_i . c_i) = n_i . N_i / s_i."""
    return N_axial / k.s


def perpendicular_joint_force(k: LegKinematics, N: np.ndarray, m_i: np.ndarray) -> np.ndarray:
    """Eq (32): from l n x F = N - m_i c, the part of F_i perpendicular to the leg,
    F_perp = (N - m_i c) x n / l."""
    return cross(N - m_i[..., None] * k.c, k.n) / k.l[..., None]


def actuator_force_known_part(md: ModelData, k: LegKinematics, L_u_dd: np.ndarray) -> np.ndarray:
    """Eq (33), the piston along the leg: F_act = -(n . F_i) + m_u n . (L_u'' - G) + C_p l'.
    Returns everything but -(n . F_i), which the platform equations give."""
    return md.m_u * dot(k.n, L_u_dd - md.g) + md.c_p * k.ld


# ---------------------------------------------------------------------------------------------
# the platform: eqs (34)-(38)


def platform_wrench(md: ModelData, m: PlatformMotion, f_ext: np.ndarray, m_ext: np.ndarray):
    """Eqs (34)-(38) before the legs' terms: the force and moment (about the platform origin, {W})
    that the legs must supply, from the platform's inertia, gravity and the external wrench:
    force  = m_p (G - X_g'') + R F_ext,
    moment = r x m_p (G - X_g'') + R M_ext - R (I_p alpha_p + omega_p x I_p omega_p),
    with r = R r_o, eq (36) X_g'' = X'' + alpha x r + omega x (omega x r), and Euler's equation
    in {P} (omega_p = R^T omega, alpha_p = R^T alpha) where I_p is constant."""
    r = rotate(m.R, np.broadcast_to(md.r_o, m.X.shape))
    xg_dd = m.Xdd + cross(m.al, r) + cross(m.w, cross(m.w, r))
    inertial = md.m_p * (md.g - xg_dd)
    R_T = np.swapaxes(m.R, -1, -2)
    w_p, a_p = rotate(R_T, m.w), rotate(R_T, m.al)
    # I_p a as explicit dot products (rotate), not a matmul: numpy's matmul rounds differently with
    # the number of rows, and a batch must be bitwise N single calls
    inertia = np.broadcast_to(md.inertia_p, m.R.shape)
    euler_p = rotate(inertia, a_p) + cross(w_p, rotate(inertia, w_p))
    force = inertial + rotate(m.R, f_ext)
    moment = cross(r, inertial) + rotate(m.R, m_ext) - rotate(m.R, euler_p)
    return force, moment


def jacobian_transposed(md: ModelData, k: LegKinematics) -> np.ndarray:
    """The matrix of eqs (37), (38) (the transposed leg Jacobian): column i = [n_i; q_i x n_i / L_c]
    (rows scaled by L_c so that the matrix, and its condition number, are dimensionless)."""
    return np.concatenate([k.n, cross(k.q, k.n) / md.l_c], axis=-1).swapaxes(-1, -2)   # (N, 6, 6)


def solve_axial_forces(A: np.ndarray, wrench: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eqs (37), (38): sum_i f_i [n_i; q_i x n_i / L_c] = wrench for f_i = n_i . F_i, and the 1-norm
    condition number ||A||_1 ||A^-1||_1 (+inf when A is singular or not finite; f is then NaN)."""
    f = np.full(wrench.shape, np.nan, dtype=np.result_type(A, wrench))  # complex for a complex step
    cond = np.full(len(A), np.inf)
    for s in range(len(A)):  # per sample: a singular matrix must not spoil the others
        try:
            A_inv = np.linalg.inv(A[s])
        except np.linalg.LinAlgError:
            continue
        f[s] = np.linalg.solve(A[s], wrench[s])
        c = np.linalg.norm(A[s], 1) * np.linalg.norm(A_inv, 1)
        cond[s] = c if c <= np.finfo(float).max else np.inf
    return f, cond


# ---------------------------------------------------------------------------------------------
# the assembler


def assemble(md: ModelData, pose, pose_dot, pose_ddot, f_ext, m_ext) -> InverseDynamicsResult:
    """Every output for N samples ((N, 6) poses and rates, (N, 3) external wrench): eqs (1)-(38),
    then the status rules.  The one place where the equation groups are put together; the C
    kernel's sk_evaluate does the same steps in the same order.

    Status and degenerate samples (the same rule in the C kernel):

    * INVALID_INPUT: a NaN/inf input; every output of that sample is NaN;
    * STROKE_LIMIT: some l_i < stroke_min or l_i > stroke_max;
    * NEAR_SINGULAR: some !(s_i >= UJOINT_MIN_SIN), s_i = |n_i x u_i|;
    * a leg is *degenerate* when !(s_i >= UJOINT_DEGENERATE_SIN) (a zero-length leg included: its
      n_i is 0/0).  Then the forces (actuator, S joint, U joint) of every leg are NaN (they grow
      like 1/s^2 and the platform equations couple the legs) and NEAR_SINGULAR is set; the
      kinematics and the condition number, which do not depend on the U joint, are kept;
    * ILL_CONDITIONED: !(cond <= JACOBIAN_MAX_COND); cond is +inf for a singular or non-finite
      Jacobian;
    * NON_FINITE: finite inputs, and yet an output is inf/NaN that the rules above do not explain
      (explained: the forces of a sample with a degenerate leg; the rate, acceleration and
      condition number of a zero-length leg): an overflow, e.g. pose_dot = 1e154 or
      m_ext = 1e308, or an exactly singular Jacobian.
    """
    pose, pose_dot, pose_ddot, f_ext, m_ext = (float_array(a) for a in (pose, pose_dot, pose_ddot, f_ext, m_ext))
    with np.errstate(all="ignore"):  # non-finite values are reported through the status
        m = platform_motion(pose, pose_dot, pose_ddot)
        k = leg_kinematics(m, md.b, md.u, md.p, md.spin)
        L_d, L_u, L_d_dd, L_u_dd = leg_com_accelerations(md, k)
        h_leg = leg_euler_equation(md, k)
        N, N_axial = leg_moment_balance(md, m, k, h_leg, L_d, L_u, L_d_dd, L_u_dd)
        m_i = ujoint_moment(k, N_axial)
        f_perp = perpendicular_joint_force(k, N, m_i)
        h = actuator_force_known_part(md, k, L_u_dd)
        force, moment = platform_wrench(md, m, f_ext, m_ext)
        # eqs (37), (38): minus each leg's perpendicular force and its moment about the origin,
        # plus the reaction C_s (omega_i - omega) of the S-joint friction torque on the leg
        force = force - f_perp.sum(axis=1)
        moment = moment - cross(k.q, f_perp).sum(axis=1) + md.c_s * (k.w_leg - m.w[:, None]).sum(axis=1)
        A = jacobian_transposed(md, k)
        f_axial, cond = solve_axial_forces(A, np.concatenate([force, moment / md.l_c], axis=-1))
        result = InverseDynamicsResult(
            actuator_force_N=h - f_axial,                                   # eq (33)
            leg_length_m=k.l, leg_rate_m_s=k.ld, leg_accel_m_s2=k.ldd,
            joint_force_N=f_axial[..., None] * k.n + f_perp,                # eq (32)
            ujoint_moment_N_m=m_i[..., None] * k.c,                         # eqs (28), (31)
            platform_joints_m=m.X[:, None] + k.q,                           # eq (2)
            jacobian_cond=cond, status=np.zeros(len(pose), dtype=np.int32))
    return _apply_status_rules(md, k, result, pose, pose_dot, pose_ddot, f_ext, m_ext)


def _apply_status_rules(md: ModelData, k: LegKinematics, r: InverseDynamicsResult, *inputs) -> InverseDynamicsResult:
    """The status rules of :func:`assemble` (in place on r's arrays)."""
    status = r.status
    l, s = k.l.real, k.s.real  # (the values themselves for real inputs; complex ones are a complex step)
    status[np.any((l < md.l_min) | (l > md.l_max), axis=1)] |= Status.STROKE_LIMIT
    status[~np.all(s >= UJOINT_MIN_SIN, axis=1)] |= Status.NEAR_SINGULAR
    status[~(r.jacobian_cond <= JACOBIAN_MAX_COND)] |= Status.ILL_CONDITIONED
    degenerate = ~np.all(s >= UJOINT_DEGENERATE_SIN, axis=1)
    for field in (r.actuator_force_N, r.joint_force_N, r.ujoint_moment_N_m):
        field[degenerate] = np.nan
    # NON_FINITE: a non-finite output not explained by the rule above (explained: the forces of a
    # degenerate sample; the rate, acceleration and condition number of a zero-length leg)
    zero_leg = k.l == 0.0
    unexplained = (~np.isfinite(r.leg_length_m).all(axis=1) | ~np.isfinite(r.platform_joints_m).all(axis=(1, 2))
                   | ~(np.isfinite(r.leg_rate_m_s) & np.isfinite(r.leg_accel_m_s2) | zero_leg).all(axis=1)
                   | ~(np.isfinite(r.jacobian_cond) | zero_leg.any(axis=1))
                   | ~degenerate & ~(np.isfinite(r.actuator_force_N).all(axis=1)
                                     & np.isfinite(r.joint_force_N).all(axis=(1, 2))
                                     & np.isfinite(r.ujoint_moment_N_m).all(axis=(1, 2))))
    status[unexplained] |= Status.NON_FINITE
    fields = [v for f, v in zip(RESULT_FIELDS, r, strict=True) if f.dtype == "float64"]  # all but the status
    invalid = np.zeros(len(status), dtype=bool)
    for a in inputs:
        invalid |= ~np.isfinite(a).reshape(len(status), -1).all(axis=1) if a.ndim == 2 else ~np.all(np.isfinite(a))
    if invalid.any():
        for field in fields:
            field[invalid] = np.nan
        status[invalid] = Status.INVALID_INPUT
    return r


__all__ = ["ModelData", "actuator_force_known_part", "assemble", "jacobian_transposed", "leg_com_accelerations",
           "leg_euler_equation", "leg_moment_balance", "model_data", "perpendicular_joint_force", "platform_wrench",
           "solve_axial_forces", "ujoint_moment"]
