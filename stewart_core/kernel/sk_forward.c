/*
 * sk_forward.c: the forward dynamics of the same model, pose_ddot from the actuator forces
 * (stewart_kernel.h: sk_mass_matrix_bias, sk_forward_dynamics, sk_forward_dynamics_batch).
 *
 * The inverse dynamics (eqs 1-38, sk_evaluate) is affine in the accelerations:
 *     F = M(q, variant) q'' + h(q, q', f_ext, m_ext),
 * q = pose, q'' = pose_ddot (time derivatives of x, y, z, roll, pitch, yaw), F the six actuator forces.
 * Every term that carries q'' (the platform's and the legs' accelerations, eqs 8, 17-26, 36) is linear
 * in it; everything else (gravity, Coriolis and centripetal terms, friction, the external wrench) is h.
 *
 *   h = F(q, q', 0): one sk_evaluate_parts at pose_ddot = 0 (exactly h, no difference taken);
 *   M = dF/dq'': the six pose_ddot columns of the exact Jacobian (sk_jacobian.c, forward-mode tangents
 *       through the sample kept by that evaluation), exact because F is affine in q''.
 * Why not 7 evaluations (h = F(0), M e_k = F(e_k) - h): 7x the cost of one evaluation where this is
 * about 2.5x (benchmarks/bench_forward.py measures both), and the difference loses the digits of h
 * (gravity, hundreds of N) against M e_k (a few kg times 1 m/s^2).
 *
 * The solve: M D z = F - h with D = diag(1, 1, 1, 1/L_c, 1/L_c, 1/L_c) (every entry of M D in kg, so that
 * its condition number is dimensionless; L_c the mean platform joint radius, as for the Jacobian of
 * eqs 37-38) by LU with partial pivoting (sk_solve6, the kernel's 6x6 solve), q'' = D z.
 * Status: the inverse dynamics' flags at (q, q', 0) plus SK_STATUS_MASS_MATRIX_SINGULAR when
 * !(cond_1(M D) <= SK_MASS_MATRIX_MAX_COND) (+inf for an exactly singular M, e.g. pitch = +-90 deg,
 * where the Euler-angle rates do not determine the angular velocity).
 *
 * No allocation, no global state (thread-safe); about 25 kB of stack (the Jacobian's scratch).
 */
#include <math.h>
#include <string.h>

#include "sk_internal.h"

static int finite_n(const double *a, int n) {
    int i;
    for (i = 0; i < n; ++i)
        if (!isfinite(a[i])) return 0;
    return 1;
}

static void nan_n(double *a, int n) {
    int i;
    for (i = 0; i < n; ++i) a[i] = NAN;
}

/* M, h, the condition number and the status at (q, q', wrench); with `force` != NULL also
 * q'' = M^-1 (force - h), else pose_ddot is NaN */
static int32_t forward(const sk_model *md, const double pose[6], const double pose_dot[6], const double *force,
                       const double f_ext[3], const double m_ext[3], sk_forward_result *out) {
    static const double zero[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    sk_parts parts;
    sk_result id;
    sk_solve_info info;
    double scaled[6][6], rhs[6], z[6];
    const double inv_lc = 1.0 / md->l_c;
    int32_t status;
    int i, k;

    memset(out, 0, sizeof *out); /* the padding too: a batch is bitwise equal to single calls */
    nan_n(out->pose_ddot, 6);
    nan_n(&out->mass_matrix[0][0], 36);
    nan_n(out->bias_force_N, 6);
    out->mass_matrix_cond = NAN;
    /* h: the inverse dynamics at pose_ddot = 0 (its status is the inverse's flags) */
    status = sk_evaluate_parts(md, pose, pose_dot, zero, f_ext, m_ext, &id, &parts);
    if (!parts.valid || (force != NULL && !finite_n(force, 6))) {
        out->status = SK_STATUS_INVALID_INPUT; /* every output NaN, as sk_evaluate's */
        return out->status;
    }
    if (!finite_n(id.actuator_force_N, 6)) {
        /* a degenerate leg (NEAR_SINGULAR: the forces are NaN) or an overflow (NON_FINITE): M and q''
         * are undefined as the forces are, and the inverse's status says why */
        out->status = status;
        return status;
    }
    memcpy(out->bias_force_N, id.actuator_force_N, sizeof out->bias_force_N);
    sk_mass_matrix_columns(md, &parts, out->mass_matrix);
    if (!finite_n(&out->mass_matrix[0][0], 36)) {
        nan_n(&out->mass_matrix[0][0], 36);
        out->status = status | SK_STATUS_NON_FINITE;
        return out->status;
    }
    for (i = 0; i < 6; ++i) {
        for (k = 0; k < 6; ++k) scaled[i][k] = k < 3 ? out->mass_matrix[i][k] : out->mass_matrix[i][k] * inv_lc;
        rhs[i] = force != NULL ? force[i] - out->bias_force_N[i] : 0.0;
    }
    out->mass_matrix_cond = sk_solve6((const double(*)[6])scaled, rhs, z, &info);
    if (!(out->mass_matrix_cond <= SK_MASS_MATRIX_MAX_COND)) status |= SK_STATUS_MASS_MATRIX_SINGULAR;
    if (force != NULL) {
        for (k = 0; k < 6; ++k) out->pose_ddot[k] = k < 3 ? z[k] : z[k] * inv_lc;
        /* finite inputs, a finite M with a finite condition number, and yet no finite q'': an overflow */
        if (isfinite(out->mass_matrix_cond) && !finite_n(out->pose_ddot, 6)) status |= SK_STATUS_NON_FINITE;
    }
    out->status = status;
    return status;
}

int32_t sk_mass_matrix_bias(const sk_model *model, const double pose[6], const double pose_dot[6],
                            const double f_ext[3], const double m_ext[3], sk_forward_result *out) {
    return forward(model, pose, pose_dot, NULL, f_ext, m_ext, out);
}

int32_t sk_forward_dynamics(const sk_model *model, const double pose[6], const double pose_dot[6],
                            const double actuator_force[6], const double f_ext[3], const double m_ext[3],
                            sk_forward_result *out) {
    return forward(model, pose, pose_dot, actuator_force, f_ext, m_ext, out);
}

void sk_forward_dynamics_batch(const sk_model *model, size_t n, const double *pose, const double *pose_dot,
                               const double *actuator_force, const double *f_ext, size_t f_ext_stride,
                               const double *m_ext, size_t m_ext_stride, sk_forward_result *out) {
    size_t s;
    for (s = 0; s < n; ++s)
        forward(model, pose + 6 * s, pose_dot + 6 * s, actuator_force != NULL ? actuator_force + 6 * s : NULL,
                f_ext + f_ext_stride * s, m_ext + m_ext_stride * s, out + s);
}
