/*
 * stewart_kernel.c: inverse kinematics (paper eqs 1-26) and Newton-Euler inverse dynamics
 * (eqs 27-38) of a 6-UPS Stewart platform, one sample per call (see stewart_kernel.h).
 *
 * The readable reference is the Python model in stewart_core (kinematics.py, dynamics.py); this
 * file follows it block by block, with the same names, and must agree with it to 1e-12.
 * Corrections to the printed paper (docs/model.md, "Corrections") used here:
 *   - eq 20: the last term of eq 17 is w_u w_v (c_i x l_i n_i), i.e. alpha_i . c_i = w_u w_v;
 *   - eq 27: the accelerations L'' (not the velocities) of eqs 25-26 enter Euler's equation;
 *   - eqs 25-26: d = lower part (fixed distance e_d from b_i), u = upper part (at l_i - e_u);
 *   - Euler's equation of a part about b_i uses the inertia about the part's own centre of mass,
 *     I_cm alpha + omega x I_cm omega + m L x L'': the appendix's parallel-axis shift combined
 *     with eq 27's m L x L'' would count the transport term twice;
 *   - the appendix closed forms (Q_i, V_i, S_i) are replaced by a direct evaluation of eqs 27-36
 *     leg by leg, followed by the 6x6 platform equations 37-38.
 *
 * Degenerate samples (one rule, identical in the Python reference):
 *   - a leg is degenerate when !(s_i >= SK_UJOINT_DEGENERATE_SIN), s_i = |n_i x u_i| (this
 *     includes a zero-length leg, whose direction n_i is 0/0 = NaN): the forces (actuator,
 *     S-joint, U-joint) of every leg are NaN, because the platform equations couple all legs;
 *     the kinematics (lengths, rates, accelerations, joint positions) and the Jacobian's
 *     condition number do not depend on the U joint and are returned as computed;
 *   - the condition number is +inf when the Jacobian is singular or not finite;
 *   - SK_STATUS_NON_FINITE: finite inputs, but an output is inf/NaN that the rule above does not
 *     explain (explained: the forces of a sample with a degenerate leg; the rate, acceleration and
 *     condition number of a zero-length leg), i.e. an overflow or an exactly singular Jacobian.
 *
 * Floating point: plain IEEE double, no -ffast-math and no contraction into FMA (the pragma
 * below for clang; gcc builds pass -ffp-contract=off), so results are deterministic and a batch
 * is bitwise identical to single calls.
 */
#include "sk_internal.h" /* stewart_kernel.h, vec3, the intermediate structs */

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

static void fill_nan(double *a, int n) {
    int i;
    for (i = 0; i < n; ++i) a[i] = NAN;
}

/* ------------------------------------------------------------------------------------------ */
/* platform motion (appendix) */

void sk_platform_motion(const double pose[6], const double pd[6], const double pdd[6], motion *m) {
    const double cx = cos(pose[3]), sx = sin(pose[3]);
    const double cy = cos(pose[4]), sy = sin(pose[4]);
    const double cz = cos(pose[5]), sz = sin(pose[5]);
    vec3 e0, e1, de0, de1;
    /* appendix: R = Rz(yaw) Ry(pitch) Rx(roll) */
    m->r[0] = cz * cy;
    m->r[1] = -sz * cx + cz * sy * sx;
    m->r[2] = sz * sx + cz * sy * cx;
    m->r[3] = sz * cy;
    m->r[4] = cz * cx + sz * sy * sx;
    m->r[5] = -cz * sx + sz * sy * cx;
    m->r[6] = -sy;
    m->r[7] = cy * sx;
    m->r[8] = cy * cx;
    m->x = v3_load(pose);
    m->xd = v3_load(pd);
    m->xdd = v3_load(pdd);
    /* omega = E [roll', pitch', yaw'] with the columns of E: e0 = Rz Ry e_x, e1 = Rz e_y, e_z;
     * alpha = E [roll'', pitch'', yaw''] + E' [roll', pitch', yaw'] */
    e0 = v3(cz * cy, sz * cy, -sy);
    e1 = v3(-sz, cz, 0.0);
    de0 = v3(-sz * pd[5] * cy - cz * sy * pd[4], cz * pd[5] * cy - sz * sy * pd[4], -cy * pd[4]);
    de1 = v3(-cz * pd[5], -sz * pd[5], 0.0);
    m->w = add(add(scale(pd[3], e0), scale(pd[4], e1)), v3(0.0, 0.0, pd[5]));
    m->al = add(add(add(scale(pdd[3], e0), scale(pdd[4], e1)), v3(0.0, 0.0, pdd[5])),
                add(scale(pd[3], de0), scale(pd[4], de1)));
    m->e0 = e0, m->e1 = e1, m->de0 = de0, m->de1 = de1;
}

/* ------------------------------------------------------------------------------------------ */
/* leg kinematics: eqs (1)-(24) */

void sk_leg_kinematics(const motion *m, vec3 b, vec3 u, vec3 p, int spin, leg_kin *k) {
    vec3 L, Ld, Ldd, wq, wv, w_perp, a_perp;
    double inv_l, inv_s, w_u, w_v;
    /* appendix: q_i = R p_i; eqs (1), (2), (6): L_i = X + q_i - b_i; (3) l_i = |L_i|; (4) n_i */
    k->q = rotate(m->r, p);
    L = sub(add(m->x, k->q), b);
    k->l = sqrt(dot(L, L));
    inv_l = 1.0 / k->l;
    k->n = v3(L.x / k->l, L.y / k->l, L.z / k->l); /* divided, as in the reference: see below */
    /* velocity and acceleration of a_i: L' = X' + w x q, L'' = X'' + alpha x q + w x (w x q) */
    wq = cross(m->w, k->q);
    Ld = add(m->xd, wq);
    Ldd = add(add(m->xdd, cross(m->al, k->q)), cross(m->w, wq));
    /* eq (7): l' = n . L';  n' = (L' - l' n) / l (L = l n differentiated once) */
    k->ld = dot(k->n, Ld);
    k->nd = scale(inv_l, sub(Ld, scale(k->ld, k->n)));
    /* eq (8), from L = l n differentiated twice: l'' = n . L'' + l |n'|^2 */
    k->ldd = dot(k->n, Ldd) + k->l * dot(k->nd, k->nd);
    /* universal-joint frame: v = n x u / |n x u|, c = u x v, c' = n x v; n . c = |n x u| = s.
     * Near the singularity the direction of n x u (of two almost parallel vectors) carries the
     * rounding of n amplified by 1/s, and the forces scale like 1/s^2: n and v are computed with
     * exactly the operations of the Python reference, so both backends round them identically. */
    wv = cross(k->n, u);
    k->s = sqrt(dot(wv, wv));
    inv_s = 1.0 / k->s;
    k->v = v3(wv.x / k->s, wv.y / k->s, wv.z / k->s);
    k->c = cross(u, k->v);
    k->cp = cross(k->n, k->v);
    /* eq (15): the angular velocity perpendicular to the leg, n x L' / l */
    w_perp = scale(inv_l, cross(k->n, Ld));
    /* eqs (14), (16): the spin about n is fixed by omega_i . c_i = 0 (U joint: omega_i in
     * span(u_i, v_i)); the no-spin variant drops it */
    k->spin_w = spin ? dot(w_perp, k->c) * inv_s : 0.0;
    k->w = spin ? add(w_perp, scale(-k->spin_w, k->n)) : w_perp;
    /* eqs (11)-(13): omega_i = w_u u_i + w_v v_i */
    w_u = dot(k->w, u);
    w_v = dot(k->w, k->v);
    /* eq (22): alpha_perp = n x (L'' - 2 l' n' - l omega_i x n') / l */
    k->w_nd = cross(k->w, k->nd);
    k->r_perp = sub(Ldd, add(scale(2.0 * k->ld, k->nd), scale(k->l, k->w_nd)));
    a_perp = scale(inv_l, cross(k->n, k->r_perp));
    /* eqs (17), (21), (23), (24) with the eq-20 correction: alpha_i . c_i = w_u w_v fixes the
     * axial part */
    k->spin_a = spin ? (w_u * w_v - dot(a_perp, k->c)) * inv_s : 0.0;
    k->al = spin ? add(a_perp, scale(k->spin_a, k->n)) : a_perp;
    /* n'' = alpha_i x n_i + omega_i x n' */
    k->ndd = add(cross(k->al, k->n), cross(k->w, k->nd));
    k->inv_l = inv_l, k->inv_s = inv_s, k->wq = wq, k->Ld = Ld, k->Ldd = Ldd;
    k->w_perp = w_perp, k->a_perp = a_perp, k->w_u = w_u, k->w_v = w_v;
}

/* ------------------------------------------------------------------------------------------ */
/* leg dynamics: eqs (25)-(33) */

void sk_leg_dynamics(const sk_model *md, int i, const motion *m, const leg_kin *k, leg_dyn *d) {
    const double *I = md->leg_inertia[i];
    const double m_d = md->m_d[i], m_u = md->m_u[i], e_d = md->e_d[i];
    const vec3 g = v3_load(md->g);
    vec3 w_loc, a_loc, h_loc, h_world, t, N;
    double lu, transport, coriolis, first_moment;
    /* Euler's equation of both parts about their own centres of mass, in the leg frame
     * T = [n v c'] where the inertias are constant: h = I alpha + omega x I omega */
    w_loc = v3(dot(k->n, k->w), dot(k->v, k->w), dot(k->cp, k->w));
    a_loc = v3(dot(k->n, k->al), dot(k->v, k->al), dot(k->cp, k->al));
    d->iw_loc = sym_mul(I, w_loc);
    h_loc = add(sym_mul(I, a_loc), cross(w_loc, d->iw_loc));
    h_world = add(add(scale(h_loc.x, k->n), scale(h_loc.y, k->v)), scale(h_loc.z, k->cp));
    /* eqs (25), (26): centres of mass on the leg axis, L_d = e_d n, L_u = (l - e_u) n, hence
     * L_d x L_d'' = e_d^2 n x n'' and L_u x L_u'' = (l - e_u) [(l - e_u) n x n'' + 2 l' n x n'] */
    lu = k->l - md->e_u[i];
    transport = m_d * e_d * e_d + m_u * lu * lu;
    coriolis = 2.0 * m_u * lu * k->ld;
    first_moment = m_u * lu + m_d * e_d;
    t = sub(add(scale(transport, k->ndd), scale(coriolis, k->nd)), scale(first_moment, g));
    /* eqs (27)-(30): N_i, everything in the leg's Euler equation about b_i except the joint
     * reactions (inertia, transport, Coriolis, gravity, U- and S-joint friction) */
    N = add(add(h_world, cross(k->n, t)), sub(scale(md->c_u + md->c_s, k->w), scale(md->c_s, m->w)));
    /* eq (31): the U joint carries a moment only along c_i; n . (N - m_i c) = 0, c . n = s.
     * n . N is taken term by term: n . h_world = h_loc.x (T orthonormal) and n . (n x t) = 0, which
     * avoids the cancellation of projecting the large transport terms near the singularity */
    d->m_i = (h_loc.x + (md->c_u + md->c_s) * dot(k->n, k->w) - md->c_s * dot(k->n, m->w)) / k->s;
    /* eq (32): F_perp = (N - m_i c) x n / l */
    d->P = sub(N, scale(d->m_i, k->c));
    d->f_perp = scale(1.0 / k->l, cross(d->P, k->n));
    /* eq (33): F_act = -(n . F_i) + m_u n . (L_u'' - G) + C_p l', n . L_u'' = l'' - (l - e_u)|n'|^2 */
    d->h = m_u * (k->ldd - lu * dot(k->nd, k->nd) - dot(k->n, g)) + md->c_p * k->ld;
    d->w_loc = w_loc, d->a_loc = a_loc, d->h_loc = h_loc;
    d->lu = lu, d->transport = transport, d->coriolis = coriolis, d->t = t, d->N = N;
}

/* ------------------------------------------------------------------------------------------ */
/* platform: eqs (34)-(38) */

/* The wrench (about the platform origin, {W}) the legs must supply, from the platform's inertia,
 * gravity and the external wrench, before the legs' perpendicular forces and S-joint friction. */
void sk_platform_wrench(const sk_model *md, const motion *m, vec3 f_ext, vec3 m_ext, vec3 *force, vec3 *moment) {
    const vec3 r = rotate(m->r, v3_load(md->r_o)); /* appendix: r = R r_o */
    /* eq (36): acceleration of the platform's centre of mass */
    const vec3 xg_dd = add(add(m->xdd, cross(m->al, r)), cross(m->w, cross(m->w, r)));
    const vec3 inertial = scale(md->m_p, sub(v3_load(md->g), xg_dd)); /* m_p (G - X_g'') */
    /* Euler's equation in {P}, where I_p is constant */
    const vec3 w_p = rotate_t(m->r, m->w), a_p = rotate_t(m->r, m->al);
    const vec3 euler_p = add(sym_mul(md->inertia_p, a_p), cross(w_p, sym_mul(md->inertia_p, w_p)));
    *force = add(inertial, rotate(m->r, f_ext));                                       /* eq (37) */
    *moment = sub(add(cross(r, inertial), rotate(m->r, m_ext)), rotate(m->r, euler_p)); /* eq (38) */
}

/* Solve A x = rhs (6x6, row-major) by LU with partial pivoting and return the 1-norm condition
 * number ||A||_1 ||A^-1||_1 (+inf if A is singular or not finite; x and info->inv are then NaN).
 * *info gets A^-1 and the columns whose absolute sums are the two norms (sk_internal.h). */
double sk_solve6(const double a_in[6][6], const double rhs[6], double x[6], sk_solve_info *info) {
    double lu[6][6], a_norm = 0.0, inv_norm = 0.0, cond;
    double(*inv)[6] = info->inv;
    int perm[6], i, j, k, c;
    info->a_col = info->inv_col = 0;
    memcpy(lu, a_in, sizeof lu);
    for (j = 0; j < 6; ++j) {
        double col = 0.0;
        for (i = 0; i < 6; ++i) col += fabs(a_in[i][j]);
        if (!(col <= a_norm)) a_norm = col, info->a_col = j; /* NaN-propagating max */
        perm[j] = j;
    }
    for (k = 0; k < 6; ++k) {
        int piv = k;
        double best = fabs(lu[k][k]);
        for (i = k + 1; i < 6; ++i)
            if (fabs(lu[i][k]) > best) best = fabs(lu[i][k]), piv = i;
        if (best == 0.0 || !isfinite(best) || !isfinite(a_norm)) {
            fill_nan(&inv[0][0], 36);
            for (i = 0; i < 6; ++i) x[i] = NAN;
            return INFINITY;
        }
        if (piv != k) {
            double tmp[6];
            int tp = perm[k];
            memcpy(tmp, lu[k], sizeof tmp);
            memcpy(lu[k], lu[piv], sizeof tmp);
            memcpy(lu[piv], tmp, sizeof tmp);
            perm[k] = perm[piv];
            perm[piv] = tp;
        }
        for (i = k + 1; i < 6; ++i) {
            const double f = lu[i][k] / lu[k][k];
            lu[i][k] = f;
            for (j = k + 1; j < 6; ++j) lu[i][j] -= f * lu[k][j];
        }
    }
    /* x and the columns of A^-1: forward and back substitution of P rhs and of P e_c, the seven
     * right-hand sides side by side (column 0: rhs, column 1 + c: e_c).  Each element sees the
     * operations of a substitution of its own column alone, in the same order (so the same bits),
     * but the seven dependency chains interleave instead of running one after another: the
     * substitutions took most of this function's time, waiting on each subtraction's latency. */
    {
        double y[6][7];
        for (i = 0; i < 6; ++i) {
            y[i][0] = rhs[perm[i]];
            for (c = 0; c < 6; ++c) y[i][1 + c] = perm[i] == c ? 1.0 : 0.0;
            for (j = 0; j < i; ++j)
                for (c = 0; c < 7; ++c) y[i][c] -= lu[i][j] * y[j][c];
        }
        for (i = 5; i >= 0; --i) {
            for (j = i + 1; j < 6; ++j)
                for (c = 0; c < 7; ++c) y[i][c] -= lu[i][j] * y[j][c];
            for (c = 0; c < 7; ++c) y[i][c] /= lu[i][i];
        }
        for (i = 0; i < 6; ++i) {
            x[i] = y[i][0];
            for (c = 0; c < 6; ++c) inv[i][c] = y[i][1 + c];
        }
    }
    for (j = 0; j < 6; ++j) {
        double col = 0.0;
        for (i = 0; i < 6; ++i) col += fabs(inv[i][j]);
        if (!(col <= inv_norm)) inv_norm = col, info->inv_col = j;
    }
    cond = a_norm * inv_norm;
    return cond <= DBL_MAX ? cond : INFINITY;
}

/* ------------------------------------------------------------------------------------------ */
/* the model: validated parameters and the per-(parameters, variant) data derived from them */

int sk_model_init(sk_model *md, const double params[SK_N_PARAMS], int variant, char *err, size_t err_len) {
    int i, j, bad;
    double k, l_sum = 0.0;
    bad = sk_params_validate(params, err, err_len);
    if (bad >= 0) return bad;
    if (variant < 0 || variant >= SK_N_VARIANTS) {
        if (err != NULL && err_len > 0)
            snprintf(err, err_len, "invalid parameter variant = %d: must be one of " SK_VARIANT_CHOICES, variant);
        return SK_N_PARAMS;
    }
    memset(md, 0, sizeof *md);
    memcpy(md->params, params, sizeof md->params);
    md->variant = variant;
    /* massless legs: no mass, no inertia (friction kept) */
    k = variant == SK_VARIANT_MASSLESS_LEGS ? 0.0 : 1.0;
    for (i = 0; i < SK_N_LEGS; ++i) {
        const double *leg = params + SK_P_LEG(i, 0);
        for (j = 0; j < 3; ++j) {
            md->b[i][j] = leg[SK_LEG_BASE_JOINT_X + j];
            md->u[i][j] = leg[SK_LEG_BASE_AXIS_X + j];
            md->p[i][j] = leg[SK_LEG_PLATFORM_JOINT_X + j];
        }
        md->m_d[i] = k * leg[SK_LEG_LOWER_MASS];
        md->m_u[i] = k * leg[SK_LEG_UPPER_MASS];
        md->e_d[i] = leg[SK_LEG_LOWER_COM_DISTANCE];
        md->e_u[i] = leg[SK_LEG_UPPER_COM_DISTANCE];
        for (j = 0; j < 6; ++j) /* both parts about their own centres of mass, leg frame */
            md->leg_inertia[i][j] = k * (leg[SK_LEG_LOWER_INERTIA_XX + j] + leg[SK_LEG_UPPER_INERTIA_XX + j]);
        l_sum += sqrt(md->p[i][0] * md->p[i][0] + md->p[i][1] * md->p[i][1] + md->p[i][2] * md->p[i][2]);
    }
    md->m_p = params[SK_P_PLATFORM_MASS];
    for (j = 0; j < 3; ++j) {
        md->r_o[j] = params[SK_P_PLATFORM_COM_X + j];
        md->g[j] = params[SK_P_GRAVITY_X + j];
    }
    for (j = 0; j < 6; ++j) md->inertia_p[j] = params[SK_P_PLATFORM_INERTIA_XX + j];
    md->c_u = params[SK_P_FRICTION_UNIVERSAL];
    md->c_s = params[SK_P_FRICTION_SPHERICAL];
    md->c_p = params[SK_P_FRICTION_PRISMATIC];
    md->l_c = l_sum / SK_N_LEGS; /* PlatformParams.characteristic_length_m */
    md->l_min = params[SK_P_STROKE_MIN_LENGTH];
    md->l_max = params[SK_P_STROKE_MAX_LENGTH];
    return -1;
}

/* ------------------------------------------------------------------------------------------ */
/* one sample */

static int all_finite(const double *a, int n) {
    int i;
    for (i = 0; i < n; ++i)
        if (!isfinite(a[i])) return 0;
    return 1;
}

/* the forces (actuator, S joint, U joint) */
static void forces_nan(sk_result *out) {
    fill_nan(out->actuator_force_N, SK_N_LEGS);
    fill_nan(&out->joint_force_N[0][0], 3 * SK_N_LEGS);
    fill_nan(&out->ujoint_moment_N_m[0][0], 3 * SK_N_LEGS);
}

/* A non-finite output that the degenerate-leg rule does not explain (see the file comment):
 * explained are the forces of a sample with a degenerate leg, and the rate and acceleration of a
 * zero-length leg and the condition number of its (undefined) Jacobian. */
static int unexplained_non_finite(const sk_result *r, int degenerate) {
    int i, zero_leg = 0;
    for (i = 0; i < SK_N_LEGS; ++i) {
        if (r->leg_length_m[i] == 0.0)
            zero_leg = 1;
        else if (!isfinite(r->leg_rate_m_s[i]) || !isfinite(r->leg_accel_m_s2[i]))
            return 1;
    }
    if (!all_finite(r->leg_length_m, SK_N_LEGS) || !all_finite(&r->platform_joints_m[0][0], 3 * SK_N_LEGS))
        return 1;
    if (!zero_leg && !isfinite(r->jacobian_cond)) return 1;
    return !degenerate && !(all_finite(r->actuator_force_N, SK_N_LEGS) &&
                            all_finite(&r->joint_force_N[0][0], 3 * SK_N_LEGS) &&
                            all_finite(&r->ujoint_moment_N_m[0][0], 3 * SK_N_LEGS));
}

int32_t sk_evaluate(const sk_model *md, const double pose[6], const double pose_dot[6], const double pose_ddot[6],
                    const double f_ext[3], const double m_ext[3], sk_result *out) {
    sk_parts parts;
    return sk_evaluate_parts(md, pose, pose_dot, pose_ddot, f_ext, m_ext, out, &parts);
}

int32_t sk_evaluate_parts(const sk_model *md, const double pose[6], const double pose_dot[6],
                          const double pose_ddot[6], const double f_ext[3], const double m_ext[3], sk_result *out,
                          sk_parts *parts) {
    motion *const m = &parts->m;
    leg_kin *const k = parts->k;
    leg_dyn *const d = parts->d;
    double(*const A)[6] = parts->A;
    double *const f_axial = parts->f_axial;
    vec3 force, moment;
    double wrench[6], inv_lc = 1.0 / md->l_c;
    int i, degenerate = 0;
    int32_t status = SK_STATUS_OK;
    const int spin = md->variant != SK_VARIANT_NO_SPIN;

    SK_RESULT_ZERO_PADDING(out);
    if (!(all_finite(pose, 6) && all_finite(pose_dot, 6) && all_finite(pose_ddot, 6) && all_finite(f_ext, 3) &&
          all_finite(m_ext, 3))) {
        /* every real output NaN (the list of fields is generated: a new field is covered too) */
#define SK_FILL_NAN(field) fill_nan((double *)&out->field, (int)(sizeof out->field / sizeof(double)));
        SK_FOR_EACH_RESULT_REAL(SK_FILL_NAN)
#undef SK_FILL_NAN
        out->status = SK_STATUS_INVALID_INPUT;
        parts->valid = 0;
        return out->status;
    }
    parts->valid = 1;
    sk_platform_motion(pose, pose_dot, pose_ddot, m);
    sk_platform_wrench(md, m, v3_load(f_ext), v3_load(m_ext), &force, &moment);
    for (i = 0; i < SK_N_LEGS; ++i) {
        vec3 cm;
        sk_leg_kinematics(m, v3_load(md->b[i]), v3_load(md->u[i]), v3_load(md->p[i]), spin, &k[i]);
        sk_leg_dynamics(md, i, m, &k[i], &d[i]);
        /* eqs (37), (38): subtract each leg's perpendicular force and moment, add its S-joint
         * friction torque C_s (omega_i - omega) (the reaction of the torque on the leg) */
        force = sub(force, d[i].f_perp);
        moment = add(sub(moment, cross(k[i].q, d[i].f_perp)), scale(md->c_s, sub(k[i].w, m->w)));
        /* the Jacobian (transposed): column i = [n_i; (q_i x n_i) / L_c], dimensionless rows */
        cm = scale(inv_lc, cross(k[i].q, k[i].n));
        A[0][i] = k[i].n.x, A[1][i] = k[i].n.y, A[2][i] = k[i].n.z;
        A[3][i] = cm.x, A[4][i] = cm.y, A[5][i] = cm.z;
        if (!(k[i].s >= SK_UJOINT_DEGENERATE_SIN)) degenerate = 1;
        if (!(k[i].s >= SK_UJOINT_MIN_SIN)) status |= SK_STATUS_NEAR_SINGULAR;
        if (k[i].l < md->l_min || k[i].l > md->l_max) status |= SK_STATUS_STROKE_LIMIT;
    }
    wrench[0] = force.x, wrench[1] = force.y, wrench[2] = force.z;
    wrench[3] = moment.x * inv_lc, wrench[4] = moment.y * inv_lc, wrench[5] = moment.z * inv_lc;
    /* eqs (37), (38): sum_i f_i [n_i; q_i x n_i / L_c] = wrench, f_i = n_i . F_i */
    out->jacobian_cond = sk_solve6((const double(*)[6])A, wrench, f_axial, &parts->solve);
    if (!(out->jacobian_cond <= SK_JACOBIAN_MAX_COND)) status |= SK_STATUS_ILL_CONDITIONED;
    for (i = 0; i < SK_N_LEGS; ++i) {
        out->leg_length_m[i] = k[i].l;
        out->leg_rate_m_s[i] = k[i].ld;
        out->leg_accel_m_s2[i] = k[i].ldd;
        v3_store(add(k[i].q, m->x), out->platform_joints_m[i]); /* eq (2): a_i = X + R p_i */
        out->actuator_force_N[i] = d[i].h - f_axial[i];        /* eq (33) */
        v3_store(add(scale(f_axial[i], k[i].n), d[i].f_perp), out->joint_force_N[i]); /* eq (32) */
        v3_store(scale(d[i].m_i, k[i].c), out->ujoint_moment_N_m[i]);                /* eqs (28), (31) */
    }
    if (degenerate) {
        /* the forces grow like 1/s^2 and are meaningless at the U-joint singularity: NaN */
        forces_nan(out);
        status |= SK_STATUS_NEAR_SINGULAR;
    }
    /* finite inputs, and yet a non-finite output not explained by a degenerate leg: an overflow
     * (or an exactly singular Jacobian); say so instead of returning it as if it were valid */
    if (unexplained_non_finite(out, degenerate)) status |= SK_STATUS_NON_FINITE;
    out->status = status;
    return status;
}

void sk_evaluate_batch(const sk_model *model, size_t n, const double *pose, const double *pose_dot,
                       const double *pose_ddot, const double *f_ext, size_t f_ext_stride, const double *m_ext,
                       size_t m_ext_stride, sk_result *out) {
    size_t s;
    for (s = 0; s < n; ++s)
        sk_evaluate(model, pose + 6 * s, pose_dot + 6 * s, pose_ddot + 6 * s, f_ext + f_ext_stride * s,
                    m_ext + m_ext_stride * s, out + s);
}

const char *sk_version(void) { return "stewart_kernel 1.0"; }
