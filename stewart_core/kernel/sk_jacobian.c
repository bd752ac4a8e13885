/*
 * sk_jacobian.c: sk_evaluate_jacobian, one sample and the exact derivatives of every real output
 * w.r.t. the 24 inputs (stewart_kernel.h states the layout of `jac`).
 *
 * Forward mode, written by hand: sk_evaluate_parts runs the sample (so `out` is sk_evaluate's, bit
 * for bit) and keeps its intermediate quantities; then, for each input direction, the tangent of
 * every quantity follows the same steps as the forward pass: platform motion, leg kinematics
 * (eqs 1-24), leg dynamics (eqs 25-33), platform wrench (eqs 34-38) and the 6x6 solve
 * A f = wrench, whose tangent is df = A^-1 (dwrench - dA f) with the A^-1 the solve computed.
 *
 * The structure of the model keeps this cheap (benchmarks/bench_jacobian.py measures it):
 *   - f_ext, m_ext enter only the right-hand side of the solve: df = A^-1 [R df_ext; R dm_ext / L_c];
 *   - pose_ddot (the force is affine in it) moves only L'' and what is linear in it: no geometry,
 *     no velocities (LEVEL_ACCEL);
 *   - pose_dot (quadratic) moves velocities and accelerations, not the geometry (LEVEL_RATE);
 *   - only the 6 pose directions go through the geometry: n, l, the U-joint frame, A (LEVEL_TRANSLATE:
 *     x, y, z, which move nothing else; LEVEL_ROTATE: roll, pitch, yaw, which also turn q_i and E);
 *     and a leg's tangent is linear in those of L_i, L_i', L_i'' (and omega), so a rotation's
 *     geometry part is a combination of the three translations' (tangent_column).
 * Rotations: dR = [dphi]x R with dphi = E dtheta (E: omega = E theta', sk_internal.h), so a rotated
 * vector a = R a_P has da = dphi x a, and R^T a has d(R^T a) = R^T (da - dphi x a).
 *
 * jacobian_cond = ||A||_1 ||A^-1||_1: d||A||_1 = sum_i sign(A_ij) dA_ij over the column j that
 * attains the norm, and d(A^-1) = -A^-1 dA A^-1, so d||A^-1||_1 = -sum_i sign(A^-1_ik)
 * (A^-1 dA A^-1 e_k)_i over the column k of A^-1 that attains its norm.  At a tie of column sums
 * the column is the first maximal one (the kernel's max), i.e. a one-sided derivative.
 */
#include <math.h>
#include <string.h>

#include "sk_internal.h"

/* the rows are the doubles of sk_result in order: the real fields come first, contiguous (C99: a
 * negative array size if the generated layout ever breaks that) */
#define SK_REAL_BYTES(field) +sizeof(((sk_result *)0)->field)
typedef char sk_jac_rows_are_the_real_fields[(0 SK_FOR_EACH_RESULT_REAL(SK_REAL_BYTES)) ==
                                                     SK_JAC_ROWS * sizeof(double) &&
                                                     offsetof(sk_result, jacobian_cond) ==
                                                         (SK_JAC_ROWS - 1) * sizeof(double)
                                                 ? 1
                                                 : -1];
#undef SK_REAL_BYTES
#define ROW(field) ((int)(offsetof(sk_result, field) / sizeof(double)))

enum { COL_POSE = 0, COL_POSE_DOT = 6, COL_POSE_DDOT = 12, COL_F_EXT = 18, COL_M_EXT = 21 };

/* What a direction moves (see the file comment): a translation of the pose only the geometry; a
 * rotation the geometry and the platform's rates; pose_dot the rates; pose_ddot the accelerations. */
enum { LEVEL_TRANSLATE, LEVEL_ROTATE, LEVEL_RATE, LEVEL_ACCEL };

#if defined(__GNUC__)
#define SK_ALWAYS_INLINE __attribute__((always_inline)) inline
#else
#define SK_ALWAYS_INLINE inline
#endif

/* Tangent of the platform motion: dR = [dphi]x R; the rest are the tangents of the motion fields. */
typedef struct {
    vec3 dphi, dx, dxd, dxdd, dw, dal;
} motion_t;

/* Tangents of what one leg contributes to the outputs and to the platform equations. */
typedef struct {
    vec3 dq, dn, dc, dw, df_perp;
    double dl, dld, dldd, dm_i, dh;
} leg_t;

/* What the platform's wrench tangent needs of the forward pass (computed once per sample). */
typedef struct {
    vec3 r, wr, inertial, w_p, a_p, iw_p, euler_w, rf, rm;
} platform_fwd;

static vec3 e_axis(int j) { return v3(j == 0, j == 1, j == 2); }
static double v3_at(vec3 a, int j) { return j == 0 ? a.x : j == 1 ? a.y : a.z; }

/* cos and sin of pitch and yaw (E depends on them, not on roll) */
typedef struct {
    double cy, sy, cz, sz;
} pitch_yaw;

/* ------------------------------------------------------------------------------------------ */
/* the platform motion's tangent for input direction col (0-17) */

static void motion_tangent(const motion *m, const pitch_yaw *py, const double pd[6], const double pdd[6], int col,
                           motion_t *t) {
    const double cy = py->cy, sy = py->sy, cz = py->cz, sz = py->sz;
    memset(t, 0, sizeof *t);
    if (col < 3) {
        t->dx = e_axis(col);
    } else if (col == 3) { /* roll: E does not depend on it */
        t->dphi = m->e0;
    } else if (col == 4) { /* pitch: e0 and its rate depend on it */
        const vec3 e0_y = v3(-cz * sy, -sz * sy, -cy);
        const vec3 de0_y = v3(sz * sy * pd[5] - cz * cy * pd[4], -cz * sy * pd[5] - sz * cy * pd[4], sy * pd[4]);
        t->dphi = m->e1;
        t->dw = scale(pd[3], e0_y);
        t->dal = add(scale(pdd[3], e0_y), scale(pd[3], de0_y));
    } else if (col == 5) { /* yaw: every column of E turns about e_z */
        const vec3 ez = v3(0.0, 0.0, 1.0);
        t->dphi = ez;
        t->dw = cross(ez, m->w);
        t->dal = cross(ez, m->al);
    } else if (col < 9) {
        t->dxd = e_axis(col - 6);
    } else if (col == 9) { /* roll': omega = E theta', alpha = ... + roll' e0' */
        t->dw = m->e0;
        t->dal = m->de0;
    } else if (col == 10) { /* pitch': also in e0' = d e0 / dt */
        t->dw = m->e1;
        t->dal = add(m->de1, scale(pd[3], v3(-cz * sy, -sz * sy, -cy)));
    } else if (col == 11) { /* yaw': in e0' and e1' */
        t->dw = v3(0.0, 0.0, 1.0);
        t->dal = add(scale(pd[3], v3(-sz * cy, cz * cy, 0.0)), scale(pd[4], v3(-cz, -sz, 0.0)));
    } else if (col < 15) {
        t->dxdd = e_axis(col - 12);
    } else {
        t->dal = col == 15 ? m->e0 : col == 16 ? m->e1 : v3(0.0, 0.0, 1.0);
    }
}

/* ------------------------------------------------------------------------------------------ */
/* one leg's tangent: sk_leg_kinematics and sk_leg_dynamics differentiated */

/* A leg's quantities depend on the motion only through L_i, L_i', L_i'' and, in the friction, the
 * platform's omega; the leg's tangent is linear in their tangents (dL, dLd, dLdd, dw).  It is
 * computed for three kinds of them (LEG_GEOMETRY: dL only; LEG_RATE: dLd, dLdd, dw; LEG_ACCEL:
 * dLdd only) and the terms that vanish for a kind are not computed (G: the geometry moves, V: the
 * velocities move, S: the rates and accelerations are driven): without -ffast-math the compiler
 * may not drop a product with a zero tangent itself.  Called with a constant kind, so each kind
 * gets its own copy with the branches resolved. */
enum { LEG_GEOMETRY, LEG_RATE, LEG_ACCEL };

static SK_ALWAYS_INLINE void leg_tangent(const sk_model *md, int i, const motion *m, const leg_kin *k, const leg_dyn *d,
                                         int spin, int kind, vec3 dL, vec3 dLd, vec3 dLdd, vec3 dw_platform, leg_t *t) {
    const int G = kind == LEG_GEOMETRY, V = kind != LEG_ACCEL, S = kind != LEG_GEOMETRY;
    const vec3 u = v3_load(md->u[i]), g = v3_load(md->g);
    const double *I = md->leg_inertia[i];
    const double m_u = md->m_u[i], inv_l = k->inv_l, inv_s = k->inv_s, c_us = md->c_u + md->c_s;
    vec3 dn = v3_zero(), dv = v3_zero(), dc = v3_zero(), dcp = v3_zero();
    vec3 dnd = v3_zero(), dwl = v3_zero(), dw_nd = v3_zero(), dr, da_perp, dal, dndd;
    vec3 da_loc, dh_loc, dh_world, dt, dN, dP, df;
    double dl = 0.0, ds = 0.0, dld = 0.0, dw_u = 0.0, dw_v = 0.0, dldd = 0.0, dQ, dh;

    /* geometry, eqs (1)-(4) and the U-joint frame */
    if (G) {
        vec3 dwv;
        dl = dot(k->n, dL);                                 /* l = |L| */
        dn = scale(inv_l, sub(dL, scale(dl, k->n)));        /* n = L / l */
        dwv = cross(dn, u);                                 /* n x u = s v */
        ds = dot(k->v, dwv);
        dv = scale(inv_s, sub(dwv, scale(ds, k->v)));
        dc = cross(u, dv);
        dcp = add(cross(dn, k->v), cross(k->n, dv));
    }
    /* velocities, eqs (7), (11)-(16) */
    if (V) {
        vec3 dw_perp, rhs = v3_zero();
        if (S) dld = dot(k->n, dLd);
        if (G) dld = dot(dn, k->Ld);
        if (S) rhs = sub(dLd, scale(dld, k->n));            /* n' = (L' - l' n) / l */
        if (G) rhs = sub(scale(-dld, k->n), add(scale(k->ld, dn), scale(dl, k->nd)));
        dnd = scale(inv_l, rhs);
        if (S) rhs = cross(k->n, dLd);                      /* w_perp = n x L' / l */
        if (G) rhs = sub(cross(dn, k->Ld), scale(dl, k->w_perp));
        dw_perp = scale(inv_l, rhs);
        dwl = dw_perp;
        if (spin) { /* omega_i = w_perp - spin_w n, spin_w = (w_perp . c) / s */
            double dspin = dot(dw_perp, k->c);
            if (G) dspin += dot(k->w_perp, dc) - k->spin_w * ds;
            dwl = sub(dw_perp, scale(dspin * inv_s, k->n));
            if (G) dwl = sub(dwl, scale(k->spin_w, dn));
        }
        dw_u = dot(dwl, u);
        dw_v = dot(dwl, k->v);
        if (G) dw_v += dot(k->w, dv);
    }
    /* accelerations, eqs (8), (17)-(24) */
    if (S) dldd = dot(k->n, dLdd);                          /* l'' = n . L'' + l |n'|^2 */
    if (V) dldd += 2.0 * k->l * dot(k->nd, dnd);
    if (G) dldd += dot(dn, k->Ldd) + dl * dot(k->nd, k->nd);
    dr = S ? dLdd : v3_zero();                              /* r_perp = L'' - 2 l' n' - l omega_i x n' */
    if (V) {
        dw_nd = add(cross(dwl, k->nd), cross(k->w, dnd)); /* d(omega_i x n') */
        dr = sub(dr, add(scale(2.0, add(scale(dld, k->nd), scale(k->ld, dnd))), scale(k->l, dw_nd)));
    }
    if (G) dr = sub(dr, scale(dl, k->w_nd));
    {
        vec3 rhs = cross(k->n, dr);                         /* a_perp = n x r_perp / l */
        if (G) rhs = add(rhs, sub(cross(dn, k->r_perp), scale(dl, k->a_perp)));
        da_perp = scale(inv_l, rhs);
    }
    dal = da_perp;
    if (spin) { /* alpha_i = a_perp + spin_a n, spin_a = (w_u w_v - a_perp . c) / s */
        double dspin = -dot(da_perp, k->c);
        if (V) dspin += dw_u * k->w_v + k->w_u * dw_v;
        if (G) dspin -= dot(k->a_perp, dc) + k->spin_a * ds;
        dal = add(da_perp, scale(dspin * inv_s, k->n));
        if (G) dal = add(dal, scale(k->spin_a, dn));
    }
    dndd = cross(dal, k->n);                                /* n'' = alpha_i x n + omega_i x n' */
    if (V) dndd = add(dndd, dw_nd);
    if (G) dndd = add(dndd, cross(k->al, dn));

    /* leg dynamics: Euler's equation in the leg frame T = [n v c'], h = I a + w x I w */
    da_loc = v3(dot(k->n, dal), dot(k->v, dal), dot(k->cp, dal));
    if (G) da_loc = add(da_loc, v3(dot(dn, k->al), dot(dv, k->al), dot(dcp, k->al)));
    dh_loc = sym_mul(I, da_loc);
    if (V) {
        vec3 dw_loc = v3(dot(k->n, dwl), dot(k->v, dwl), dot(k->cp, dwl));
        if (G) dw_loc = add(dw_loc, v3(dot(dn, k->w), dot(dv, k->w), dot(dcp, k->w)));
        dh_loc = add(dh_loc, add(cross(dw_loc, d->iw_loc), cross(d->w_loc, sym_mul(I, dw_loc))));
    }
    dh_world = add(add(scale(dh_loc.x, k->n), scale(dh_loc.y, k->v)), scale(dh_loc.z, k->cp));
    if (G) dh_world = add(dh_world, add(add(scale(d->h_loc.x, dn), scale(d->h_loc.y, dv)), scale(d->h_loc.z, dcp)));
    /* t = transport n'' + coriolis n' - first_moment G, with lu = l - e_u */
    dt = scale(d->transport, dndd);
    if (V) dt = add(dt, add(scale(2.0 * m_u * d->lu * dld, k->nd), scale(d->coriolis, dnd)));
    if (G)
        dt = add(dt, sub(add(scale(2.0 * m_u * d->lu * dl, k->ndd), scale(2.0 * m_u * dl * k->ld, k->nd)),
                         scale(m_u * dl, g)));
    /* N = h_world + n x t + (C_u + C_s) omega_i - C_s omega */
    dN = add(dh_world, cross(k->n, dt));
    if (V) dN = add(dN, scale(c_us, dwl));
    if (S && V) dN = sub(dN, scale(md->c_s, dw_platform));
    if (G) dN = add(dN, cross(dn, d->t));
    /* m_i = Q / s, Q = h_loc.x + (C_u + C_s) n . omega_i - C_s n . omega */
    dQ = dh_loc.x;
    if (V) dQ += c_us * dot(k->n, dwl);
    if (S && V) dQ -= md->c_s * dot(k->n, dw_platform);
    if (G) dQ += c_us * dot(dn, k->w) - md->c_s * dot(dn, m->w) - d->m_i * ds;
    t->dm_i = dQ * inv_s;
    /* f_perp = P x n / l, P = N - m_i c */
    dP = sub(dN, scale(t->dm_i, k->c));
    if (G) dP = sub(dP, scale(d->m_i, dc));
    df = cross(dP, k->n);
    if (G) df = add(df, sub(cross(d->P, dn), scale(dl, d->f_perp)));
    t->df_perp = scale(inv_l, df);
    /* h = m_u (l'' - lu |n'|^2 - n . G) + C_p l' */
    dh = dldd;
    if (V) dh -= 2.0 * d->lu * dot(k->nd, dnd);
    if (G) dh -= dl * dot(k->nd, k->nd) + dot(dn, g);
    t->dh = m_u * dh + md->c_p * dld;
    t->dq = v3_zero(), t->dn = dn, t->dc = dc, t->dw = dwl;
    t->dl = dl, t->dld = dld, t->dldd = dldd;
}

/* a += s b, field by field (the rotation's geometry part from the translations' tangents) */
static void leg_t_axpy(leg_t *a, double s, const leg_t *b) {
    a->dn = add(a->dn, scale(s, b->dn)), a->dc = add(a->dc, scale(s, b->dc)), a->dw = add(a->dw, scale(s, b->dw));
    a->df_perp = add(a->df_perp, scale(s, b->df_perp));
    a->dl += s * b->dl, a->dld += s * b->dld, a->dldd += s * b->dldd, a->dm_i += s * b->dm_i, a->dh += s * b->dh;
}

/* ------------------------------------------------------------------------------------------ */
/* the platform's wrench: sk_platform_wrench and its tangent */

static void platform_forward(const sk_model *md, const motion *m, const double f_ext[3], const double m_ext[3],
                             platform_fwd *p) {
    vec3 a_g;
    p->r = rotate(m->r, v3_load(md->r_o));
    p->wr = cross(m->w, p->r);
    a_g = add(add(m->xdd, cross(m->al, p->r)), cross(m->w, p->wr));
    p->inertial = scale(md->m_p, sub(v3_load(md->g), a_g));
    p->w_p = rotate_t(m->r, m->w);
    p->a_p = rotate_t(m->r, m->al);
    p->iw_p = sym_mul(md->inertia_p, p->w_p);
    p->euler_w = rotate(m->r, add(sym_mul(md->inertia_p, p->a_p), cross(p->w_p, p->iw_p)));
    p->rf = rotate(m->r, v3_load(f_ext));
    p->rm = rotate(m->r, v3_load(m_ext));
}

/* (a translation of the pose moves none of it; only a rotation turns R: R = level == LEVEL_ROTATE) */
static SK_ALWAYS_INLINE void platform_tangent(const sk_model *md, const motion *m, const platform_fwd *p,
                                              const motion_t *dm, int level, vec3 *dforce, vec3 *dmoment) {
    const int R = level == LEVEL_ROTATE, V = level != LEVEL_ACCEL;
    vec3 da_g, dinertial, dw_p = v3_zero(), da_p, deuler_p, dr = v3_zero();
    if (level == LEVEL_TRANSLATE) {
        *dforce = *dmoment = v3_zero();
        return;
    }
    da_g = add(dm->dxdd, cross(dm->dal, p->r));
    if (R) dr = cross(dm->dphi, p->r);
    if (V) da_g = add(da_g, add(cross(dm->dw, p->wr), cross(m->w, cross(dm->dw, p->r))));
    if (R) da_g = add(da_g, add(cross(m->al, dr), cross(m->w, cross(m->w, dr))));
    dinertial = scale(-md->m_p, da_g);
    if (V) dw_p = rotate_t(m->r, R ? sub(dm->dw, cross(dm->dphi, m->w)) : dm->dw);
    da_p = rotate_t(m->r, R ? sub(dm->dal, cross(dm->dphi, m->al)) : dm->dal);
    deuler_p = sym_mul(md->inertia_p, da_p);
    if (V) deuler_p = add(deuler_p, add(cross(dw_p, p->iw_p), cross(p->w_p, sym_mul(md->inertia_p, dw_p))));
    *dforce = dinertial;
    *dmoment = sub(cross(p->r, dinertial), rotate(m->r, deuler_p));
    if (R) {
        *dforce = add(*dforce, cross(dm->dphi, p->rf));
        *dmoment = add(*dmoment, sub(add(cross(dr, p->inertial), cross(dm->dphi, p->rm)), cross(dm->dphi, p->euler_w)));
    }
}

/* ------------------------------------------------------------------------------------------ */

static void mat_vec6(const double a[6][6], const double x[6], double y[6]) {
    int i, j;
    for (i = 0; i < 6; ++i) {
        double sum = 0.0;
        for (j = 0; j < 6; ++j) sum += a[i][j] * x[j];
        y[i] = sum;
    }
}

static double sign(double x) { return x > 0.0 ? 1.0 : x < 0.0 ? -1.0 : 0.0; }

/* d cond for a pose direction whose dA is given (see the file comment) */
static double cond_tangent(const sk_parts *pt, const double dA[6][6]) {
    const sk_solve_info *s = &pt->solve;
    double a_norm = 0.0, inv_norm = 0.0, da_norm = 0.0, dinv_norm = 0.0, y[6], z[6], col[6];
    int i;
    for (i = 0; i < 6; ++i) {
        a_norm += fabs(pt->A[i][s->a_col]);
        inv_norm += fabs(s->inv[i][s->inv_col]);
        da_norm += sign(pt->A[i][s->a_col]) * dA[i][s->a_col];
        col[i] = s->inv[i][s->inv_col];
    }
    mat_vec6(dA, col, y);
    mat_vec6((const double(*)[6])s->inv, y, z); /* A^-1 dA A^-1 e_k */
    for (i = 0; i < 6; ++i) dinv_norm -= sign(s->inv[i][s->inv_col]) * z[i];
    return da_norm * inv_norm + a_norm * dinv_norm;
}

#define J(r, c) jac[(r) * SK_JAC_COLS + (c)]

/* Column col (0-17) of the Jacobian: the tangent of the sample in that input's direction.  The
 * translations (cols 0-2, computed first) leave their legs' tangents in basis[col]: a rotation
 * moves L_i by dq_i = dphi x q_i, so its geometry part is sum_j dq_ij basis[j], and only what it
 * drives besides (L_i', L_i'', omega) is a new leg tangent, of the cheaper LEG_RATE kind. */
static SK_ALWAYS_INLINE void tangent_column(const sk_model *md, const sk_parts *pt, const platform_fwd *pf,
                                            const pitch_yaw *py, const double pd[6], const double pdd[6], int spin,
                                            int col, int level, leg_t basis[3][SK_N_LEGS], double *jac) {
    const int G = level <= LEVEL_ROTATE, V = level != LEVEL_ACCEL, S = level != LEVEL_TRANSLATE;
    const double inv_lc = 1.0 / md->l_c;
    const motion *m = &pt->m;
    const vec3 zero = v3_zero();
    motion_t dm;
    leg_t lt[SK_N_LEGS];
    vec3 dforce, dmoment;
    double dA[6][6], rhs[6], df[6];
    int i, j;
    motion_tangent(m, py, pd, pdd, col, &dm);
    platform_tangent(md, m, pf, &dm, level, &dforce, &dmoment);
    for (i = 0; i < SK_N_LEGS; ++i) {
        const leg_kin *k = &pt->k[i];
        const leg_dyn *d = &pt->d[i];
        /* the tangents of L_i = X + q_i - b_i, L_i' = X' + omega x q_i, L_i'' = X'' + alpha x q_i + omega x (omega x q_i) */
        if (level == LEVEL_TRANSLATE) {
            leg_tangent(md, i, m, k, d, spin, LEG_GEOMETRY, dm.dx, zero, zero, zero, &lt[i]);
            basis[col][i] = lt[i];
        } else if (level == LEVEL_ROTATE) {
            const vec3 dq = cross(dm.dphi, k->q), dwq = add(cross(dm.dw, k->q), cross(m->w, dq));
            const vec3 dLdd = add(add(cross(dm.dal, k->q), cross(m->al, dq)), add(cross(dm.dw, k->wq), cross(m->w, dwq)));
            leg_tangent(md, i, m, k, d, spin, LEG_RATE, zero, dwq, dLdd, dm.dw, &lt[i]);
            for (j = 0; j < 3; ++j) leg_t_axpy(&lt[i], v3_at(dq, j), &basis[j][i]);
            lt[i].dq = dq;
        } else if (level == LEVEL_RATE) {
            const vec3 dwq = cross(dm.dw, k->q);
            const vec3 dLdd = add(add(dm.dxdd, cross(dm.dal, k->q)), add(cross(dm.dw, k->wq), cross(m->w, dwq)));
            leg_tangent(md, i, m, k, d, spin, LEG_RATE, zero, add(dm.dxd, dwq), dLdd, dm.dw, &lt[i]);
        } else {
            leg_tangent(md, i, m, k, d, spin, LEG_ACCEL, zero, zero, add(dm.dxdd, cross(dm.dal, k->q)), zero, &lt[i]);
        }
        /* eqs (37), (38) as in sk_evaluate_parts */
        dforce = sub(dforce, lt[i].df_perp);
        dmoment = sub(dmoment, cross(k->q, lt[i].df_perp));
        if (V) dmoment = add(dmoment, scale(md->c_s, S ? sub(lt[i].dw, dm.dw) : lt[i].dw));
        if (G) { /* column i of A = [n_i; q_i x n_i / L_c] */
            vec3 dcm = cross(k->q, lt[i].dn);
            if (S) dcm = add(dcm, cross(lt[i].dq, k->n)), dmoment = sub(dmoment, cross(lt[i].dq, d->f_perp));
            dcm = scale(inv_lc, dcm);
            dA[0][i] = lt[i].dn.x, dA[1][i] = lt[i].dn.y, dA[2][i] = lt[i].dn.z;
            dA[3][i] = dcm.x, dA[4][i] = dcm.y, dA[5][i] = dcm.z;
        }
    }
    rhs[0] = dforce.x, rhs[1] = dforce.y, rhs[2] = dforce.z;
    rhs[3] = dmoment.x * inv_lc, rhs[4] = dmoment.y * inv_lc, rhs[5] = dmoment.z * inv_lc;
    if (G) { /* A f = wrench: A df = dwrench - dA f */
        double dAf[6];
        mat_vec6((const double(*)[6])dA, pt->f_axial, dAf);
        for (j = 0; j < 6; ++j) rhs[j] -= dAf[j];
    }
    mat_vec6((const double(*)[6])pt->solve.inv, rhs, df);
    for (i = 0; i < SK_N_LEGS; ++i) {
        const leg_t *t = &lt[i];
        const leg_kin *k = &pt->k[i];
        J(ROW(actuator_force_N) + i, col) = t->dh - df[i]; /* eq (33) */
        if (G) {
            J(ROW(leg_length_m) + i, col) = t->dl;
            for (j = 0; j < 3; ++j) /* a_i = X + q_i */
                J(ROW(platform_joints_m) + 3 * i + j, col) = v3_at(t->dq, j) + v3_at(dm.dx, j);
        }
        if (V) J(ROW(leg_rate_m_s) + i, col) = t->dld;
        J(ROW(leg_accel_m_s2) + i, col) = t->dldd;
        for (j = 0; j < 3; ++j) {
            /* eq (32): f n + f_perp; eqs (28), (31): m_i c */
            double djf = df[i] * v3_at(k->n, j) + v3_at(t->df_perp, j), dum = t->dm_i * v3_at(k->c, j);
            if (G) djf += pt->f_axial[i] * v3_at(t->dn, j), dum += pt->d[i].m_i * v3_at(t->dc, j);
            J(ROW(joint_force_N) + 3 * i + j, col) = djf;
            J(ROW(ujoint_moment_N_m) + 3 * i + j, col) = dum;
        }
    }
    if (G) J(ROW(jacobian_cond), col) = cond_tangent(pt, (const double(*)[6])dA);
}

/* the number of leading columns a row depends on (the dependencies are always a prefix) */
static int dependency_cols(int row) {
    if (row >= ROW(leg_length_m) && row < ROW(leg_rate_m_s)) return COL_POSE_DOT;
    if (row >= ROW(leg_rate_m_s) && row < ROW(leg_accel_m_s2)) return COL_POSE_DDOT;
    if (row >= ROW(leg_accel_m_s2) && row < ROW(joint_force_N)) return COL_F_EXT;
    if (row >= ROW(platform_joints_m)) return COL_POSE_DOT; /* platform_joints_m, jacobian_cond */
    return SK_JAC_COLS;
}

int32_t sk_evaluate_jacobian(const sk_model *md, const double pose[6], const double pose_dot[6],
                             const double pose_ddot[6], const double f_ext[3], const double m_ext[3], sk_result *out,
                             double *jac) {
    sk_parts pt;
    platform_fwd pf;
    pitch_yaw py;
    leg_t basis[3][SK_N_LEGS]; /* the legs' tangents along x, y, z (cols 0-2), for the rotations */
    const int spin = md->variant != SK_VARIANT_NO_SPIN;
    const double inv_lc = 1.0 / md->l_c;
    const double *const outd = (const double *)out;
    int32_t status = sk_evaluate_parts(md, pose, pose_dot, pose_ddot, f_ext, m_ext, out, &pt);
    int col, i, j, row;
    if (!pt.valid) {
        for (row = 0; row < SK_JAC_ROWS * SK_JAC_COLS; ++row) jac[row] = NAN;
        return status;
    }
    memset(jac, 0, SK_JAC_ROWS * SK_JAC_COLS * sizeof(double));
    platform_forward(md, &pt.m, f_ext, m_ext, &pf);
    py.cy = cos(pose[4]), py.sy = sin(pose[4]), py.cz = cos(pose[5]), py.sz = sin(pose[5]);

    /* pose, pose_dot, pose_ddot: the tangents through the whole model, one copy per level */
    for (col = COL_POSE; col < COL_POSE + 3; ++col)
        tangent_column(md, &pt, &pf, &py, pose_dot, pose_ddot, spin, col, LEVEL_TRANSLATE, basis, jac);
    for (col = COL_POSE + 3; col < COL_POSE_DOT; ++col)
        tangent_column(md, &pt, &pf, &py, pose_dot, pose_ddot, spin, col, LEVEL_ROTATE, basis, jac);
    for (col = COL_POSE_DOT; col < COL_POSE_DDOT; ++col)
        tangent_column(md, &pt, &pf, &py, pose_dot, pose_ddot, spin, col, LEVEL_RATE, basis, jac);
    for (col = COL_POSE_DDOT; col < COL_F_EXT; ++col)
        tangent_column(md, &pt, &pf, &py, pose_dot, pose_ddot, spin, col, LEVEL_ACCEL, basis, jac);

    /* f_ext, m_ext: only the right-hand side [R f_ext; R m_ext / L_c] of the solve moves */
    for (col = COL_F_EXT; col < SK_JAC_COLS; ++col) {
        const vec3 ra = rotate(pt.m.r, e_axis((col - COL_F_EXT) % 3));
        double rhs[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0}, df[6];
        if (col < COL_M_EXT)
            rhs[0] = ra.x, rhs[1] = ra.y, rhs[2] = ra.z;
        else
            rhs[3] = ra.x * inv_lc, rhs[4] = ra.y * inv_lc, rhs[5] = ra.z * inv_lc;
        mat_vec6((const double(*)[6])pt.solve.inv, rhs, df);
        for (i = 0; i < SK_N_LEGS; ++i) {
            J(ROW(actuator_force_N) + i, col) = -df[i];
            for (j = 0; j < 3; ++j) J(ROW(joint_force_N) + 3 * i + j, col) = df[i] * v3_at(pt.k[i].n, j);
        }
    }

    /* an output that is not finite has no derivative: NaN over its dependencies */
    for (row = 0; row < SK_JAC_ROWS; ++row)
        if (!isfinite(outd[row]))
            for (col = 0; col < dependency_cols(row); ++col) J(row, col) = NAN;
    return status;
}
#undef J

/* ------------------------------------------------------------------------------------------ */
/* the mass matrix for the forward dynamics (sk_forward.c) */

/* M[i][k] = d actuator_force_N[i] / d pose_ddot[k], exactly: the pose_ddot columns (LEVEL_ACCEL) of
 * sk_evaluate_jacobian for the sample kept in *pt (valid, i.e. finite inputs).  The force is affine in
 * pose_ddot, so these columns do not depend on the pose_ddot of that sample. */
void sk_mass_matrix_columns(const sk_model *md, const sk_parts *pt, double (*M)[6]) {
    static const double zero[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    double jac[SK_JAC_ROWS * SK_JAC_COLS]; /* only the rows of these columns are written */
    leg_t basis[3][SK_N_LEGS];             /* read by the rotation columns only, not here */
    platform_fwd pf;
    pitch_yaw py = {0.0, 0.0, 0.0, 0.0}; /* read by the pose and pose_dot columns only */
    const int spin = md->variant != SK_VARIANT_NO_SPIN;
    int col, i;
    platform_forward(md, &pt->m, zero, zero, &pf); /* the wrench's f_ext, m_ext enter only R columns */
    for (col = COL_POSE_DDOT; col < COL_F_EXT; ++col)
        tangent_column(md, pt, &pf, &py, zero, zero, spin, col, LEVEL_ACCEL, basis, jac);
    for (i = 0; i < SK_N_LEGS; ++i)
        for (col = 0; col < 6; ++col) M[i][col] = jac[(ROW(actuator_force_N) + i) * SK_JAC_COLS + COL_POSE_DDOT + col];
}
