/*
 * sk_internal.h: what the kernel's two evaluation files share (not part of the kernel's interface):
 * the three-vector helpers, the intermediate quantities of one sample (platform motion, leg
 * kinematics and dynamics, the 6x6 solve) and the evaluation that keeps them.
 *
 *   stewart_kernel.c  sk_evaluate: one sample (sk_eval_parts), the model, the batch;
 *   sk_jacobian.c     sk_evaluate_jacobian: the same sample and its derivatives, by forward-mode
 *                     tangents through the intermediate quantities kept in sk_parts.
 *
 * The intermediate structs hold everything the forward pass computes on the way (e.g. L', w_perp),
 * so the tangents need not recompute them; storing them does not change any rounding.
 */
#ifndef SK_INTERNAL_H
#define SK_INTERNAL_H

#include "stewart_kernel.h"

#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

/* ------------------------------------------------------------------------------------------ */
/* three-vectors */

typedef struct {
    double x, y, z;
} vec3;

static inline vec3 v3(double x, double y, double z) {
    vec3 r;
    r.x = x;
    r.y = y;
    r.z = z;
    return r;
}
static inline vec3 v3_load(const double a[3]) { return v3(a[0], a[1], a[2]); }
static inline void v3_store(vec3 a, double out[3]) {
    out[0] = a.x;
    out[1] = a.y;
    out[2] = a.z;
}
static inline vec3 add(vec3 a, vec3 b) { return v3(a.x + b.x, a.y + b.y, a.z + b.z); }
static inline vec3 sub(vec3 a, vec3 b) { return v3(a.x - b.x, a.y - b.y, a.z - b.z); }
static inline vec3 scale(double s, vec3 a) { return v3(s * a.x, s * a.y, s * a.z); }
static inline double dot(vec3 a, vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
static inline vec3 cross(vec3 a, vec3 b) {
    return v3(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
}
/* R a and R^T a, R row-major 3x3 */
static inline vec3 rotate(const double r[9], vec3 a) {
    return v3(r[0] * a.x + r[1] * a.y + r[2] * a.z, r[3] * a.x + r[4] * a.y + r[5] * a.z,
              r[6] * a.x + r[7] * a.y + r[8] * a.z);
}
static inline vec3 rotate_t(const double r[9], vec3 a) {
    return v3(r[0] * a.x + r[3] * a.y + r[6] * a.z, r[1] * a.x + r[4] * a.y + r[7] * a.z,
              r[2] * a.x + r[5] * a.y + r[8] * a.z);
}
/* I a for a symmetric I stored as xx yy zz xy xz yz */
static inline vec3 sym_mul(const double i6[6], vec3 a) {
    return v3(i6[0] * a.x + i6[3] * a.y + i6[4] * a.z, i6[3] * a.x + i6[1] * a.y + i6[5] * a.z,
              i6[4] * a.x + i6[5] * a.y + i6[2] * a.z);
}

static inline vec3 v3_zero(void) { return v3(0.0, 0.0, 0.0); }

/* ------------------------------------------------------------------------------------------ */
/* platform motion (appendix) */

typedef struct {
    double r[9]; /* R = Rz(yaw) Ry(pitch) Rx(roll), {P} -> {W}, row-major */
    vec3 x, xd, xdd; /* platform origin, its velocity and acceleration in {W} */
    vec3 w, al;      /* platform angular velocity and acceleration in {W} */
    vec3 e0, e1;     /* omega = E [roll', pitch', yaw']: E's columns Rz Ry e_x, Rz e_y (e_z is the third) */
    vec3 de0, de1;   /* their time derivatives */
} motion;

void sk_platform_motion(const double pose[6], const double pd[6], const double pdd[6], motion *m);

/* ------------------------------------------------------------------------------------------ */
/* leg kinematics: eqs (1)-(24) */

typedef struct {
    vec3 q;        /* R p_i [m] */
    vec3 n;        /* unit leg vector                                   eq (4) */
    double l;      /* leg length [m]                                    eq (3) */
    double ld;     /* leg length rate [m/s]                             eq (7) */
    double ldd;    /* leg length acceleration [m/s^2]                   eq (8) */
    vec3 nd, ndd;  /* dn/dt, d2n/dt2 */
    vec3 v, c, cp; /* second U axis v_i, c_i = u_i x v_i, c'_i = n_i x v_i */
    double s;      /* |n_i x u_i| = n_i . c_i */
    vec3 w, al;    /* leg angular velocity and acceleration             eqs (11)-(24) */
    /* on the way (kept for the tangents of sk_jacobian.c) */
    double inv_l, inv_s; /* 1 / l, 1 / s */
    vec3 wq, Ld, Ldd;    /* omega x q, L', L'' */
    vec3 w_perp, r_perp, a_perp; /* eq (15); L'' - 2 l' n' - l omega_i x n'; eq (22) */
    vec3 w_nd;                   /* omega_i x n' */
    double spin_w, spin_a;       /* the axial parts: omega_i = w_perp - spin_w n, alpha_i = a_perp + spin_a n */
    double w_u, w_v;             /* omega_i . u_i, omega_i . v_i */
} leg_kin;

void sk_leg_kinematics(const motion *m, vec3 b, vec3 u, vec3 p, int spin, leg_kin *k);

/* ------------------------------------------------------------------------------------------ */
/* leg dynamics: eqs (25)-(33) */

typedef struct {
    vec3 f_perp;  /* component of F_i (platform on leg) perpendicular to the leg [N]  eq (32) */
    double m_i;   /* U-joint moment about c_i [N m]                                    eq (31) */
    double h;     /* F_act,i + n_i . F_i: the part of eq (33) known from the motion [N] */
    /* on the way (kept for the tangents) */
    vec3 w_loc, a_loc, iw_loc, h_loc; /* leg frame: omega, alpha, I omega, I alpha + omega x I omega */
    double lu, transport, coriolis;   /* l - e_u, m_d e_d^2 + m_u lu^2, 2 m_u lu l' */
    vec3 t, N, P;                     /* n x t is the transport part of N; P = N - m_i c */
} leg_dyn;

void sk_leg_dynamics(const sk_model *md, int i, const motion *m, const leg_kin *k, leg_dyn *d);

/* ------------------------------------------------------------------------------------------ */
/* platform: eqs (34)-(38) */

void sk_platform_wrench(const sk_model *md, const motion *m, vec3 f_ext, vec3 m_ext, vec3 *force, vec3 *moment);

/* What the 6x6 solve leaves for the derivatives: A^-1 (NaN if A is singular or not finite) and the
 * columns of A and of A^-1 whose absolute sums are the 1-norms (the first maximal column). */
typedef struct {
    double inv[6][6];
    int a_col, inv_col;
} sk_solve_info;

double sk_solve6(const double a_in[6][6], const double rhs[6], double x[6], sk_solve_info *info);

/* ------------------------------------------------------------------------------------------ */
/* one sample with its intermediate quantities */

typedef struct {
    motion m;
    leg_kin k[SK_N_LEGS];
    leg_dyn d[SK_N_LEGS];
    double A[6][6];      /* eqs (37), (38): column i = [n_i; q_i x n_i / L_c] */
    double f_axial[6];   /* n_i . F_i, the solution of A f = wrench */
    sk_solve_info solve;
    int valid;           /* 0: the inputs were not finite (nothing else is filled) */
} sk_parts;

/* sk_evaluate, keeping the intermediate quantities in *parts (sk_evaluate is this with a local one) */
int32_t sk_evaluate_parts(const sk_model *model, const double pose[6], const double pose_dot[6],
                          const double pose_ddot[6], const double f_ext[3], const double m_ext[3], sk_result *out,
                          sk_parts *parts);

/* sk_jacobian.c, for sk_forward.c: the mass matrix M[i][k] = d actuator_force_N[i] / d pose_ddot[k] of the
 * sample in *parts (valid), exact: the pose_ddot columns of sk_evaluate_jacobian */
void sk_mass_matrix_columns(const sk_model *model, const sk_parts *parts, double (*M)[6]);

#endif /* SK_INTERNAL_H */
