/*
 * stewart_kernel.h: the compiled inverse-dynamics kernel of stewart_core (C99, libm only).
 *
 * Inverse kinematics (paper eqs 1-26) and Newton-Euler inverse dynamics (eqs 27-38) of a 6-UPS
 * Stewart platform, after Pedrammehr & Mahboubkhah, with the corrections of docs/model.md.
 * The Python implementation in stewart_core is the readable reference; this kernel must agree
 * with it to 1e-12 relative on every output field and give the identical status.
 *
 * No Python API, no global state, no allocation: the Python extension (_kernelmodule.c) and the
 * native FMU (fmu/native/) compile this same file.  Thread-safe: every function works only on
 * the structs it is given.
 *
 * Conventions (SI units throughout: m, rad, s, kg, kg m^2, N, N m):
 *   pose      = (x, y, z, roll, pitch, yaw): platform origin in {W}, R = Rz(yaw) Ry(pitch) Rx(roll)
 *   pose_dot  = time derivatives of those six numbers (Euler-angle rates, not angular velocity)
 *   pose_ddot = second time derivatives
 *   f_ext, m_ext: external force [N] and moment [N m] on the platform at its origin, platform frame
 */
#ifndef STEWART_KERNEL_H
#define STEWART_KERNEL_H

#include <stddef.h>
#include <stdint.h>

/* generated from stewart_core's PARAM_SPECS and vocabulary.py: SK_N_PARAMS, SK_P_* offsets, names,
 * sk_variant (SK_VARIANT_*), SK_STATUS_* flags and the thresholds SK_UJOINT_MIN_SIN,
 * SK_UJOINT_DEGENERATE_SIN, SK_JACOBIAN_MAX_COND */
#include "sk_param_layout.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Derived, per-(parameters, variant) model data, built once by sk_model_init.  Treat as opaque:
 * its fields may change; only its size is part of the interface (callers embed it, no malloc). */
typedef struct sk_model {
    double params[SK_N_PARAMS]; /* the validated flat parameters, PARAM_SPECS order */
    int variant;                /* sk_variant */
    /* derived data (filled by sk_model_init; kernel-private layout) */
    double b[SK_N_LEGS][3], u[SK_N_LEGS][3], p[SK_N_LEGS][3];
    double m_d[SK_N_LEGS], m_u[SK_N_LEGS], e_d[SK_N_LEGS], e_u[SK_N_LEGS];
    double leg_inertia[SK_N_LEGS][6]; /* lower + upper about their own COMs, leg frame: xx yy zz xy xz yz */
    double m_p, r_o[3], inertia_p[6], g[3];
    double c_u, c_s, c_p;
    double l_c;                        /* mean |p_i|: scales the Jacobian's rotational columns */
    double l_min, l_max;
} sk_model;

/* sk_result, every output of one sample (the fields of stewart_core.InverseDynamicsResult, vectors
 * in {W}), is generated from stewart_core.results.RESULT_FIELDS into sk_result_layout.h, with the
 * X-macros SK_FOR_EACH_RESULT_FIELD / SK_FOR_EACH_RESULT_REAL that walk its fields. */
#include "sk_result_layout.h"

/* Validate `params` (SK_N_PARAMS values in PARAM_SPECS order, see sk_param_layout.h) and the
 * variant, and build `model`.  Returns -1 on success; otherwise the index of the offending
 * parameter (SK_N_PARAMS for the variant) and writes a message such as
 *   "invalid parameter platform.mass = -5: mass must be positive"
 * into err (always NUL-terminated when err_len > 0; err may be NULL).  The rules are those of
 * stewart_core.params.make_params. */
int sk_model_init(sk_model *model, const double params[SK_N_PARAMS], int variant, char *err, size_t err_len);

/* Only the validation of sk_model_init (sk_params.c): returns -1 if `params` are valid, else
 * the index of the offending parameter (the first component of a vector or tensor) with the
 * message in err.  Exposed for tests and for hosts that check parameters before building. */
int sk_params_validate(const double params[SK_N_PARAMS], char *err, size_t err_len);

/* Evaluate one sample.  Fills every field of `out` and returns out->status.  Never fails: NaN/inf
 * inputs give SK_STATUS_INVALID_INPUT with NaN outputs; degenerate legs give NaN forces. */
int32_t sk_evaluate(const sk_model *model, const double pose[6], const double pose_dot[6],
                    const double pose_ddot[6], const double f_ext[3], const double m_ext[3], sk_result *out);

/* Evaluate n samples: pose, pose_dot, pose_ddot are n x 6 row-major, f_ext and m_ext n x 3
 * (or 3 values used for every sample when the corresponding *_stride is 0; stride in doubles).
 * Bitwise identical to n calls of sk_evaluate. */
void sk_evaluate_batch(const sk_model *model, size_t n, const double *pose, const double *pose_dot,
                       const double *pose_ddot, const double *f_ext, size_t f_ext_stride,
                       const double *m_ext, size_t m_ext_stride, sk_result *out);

/* The Jacobian of one sample (sk_jacobian.c): SK_JAC_ROWS x SK_JAC_COLS doubles, row-major,
 * jac[row * SK_JAC_COLS + col] = d out_row / d in_col, exact (forward-mode derivatives of the
 * kernel's own formulas, not differences).
 *   rows: the real fields of sk_result in order, each flattened row-major: row r is the r-th
 *         double of sk_result (r = offsetof(sk_result, field) / sizeof(double) + element):
 *         actuator_force_N 0-5, leg_length_m 6-11, leg_rate_m_s 12-17, leg_accel_m_s2 18-23,
 *         joint_force_N 24-41 (leg 1 x, y, z, leg 2 x, ...), ujoint_moment_N_m 42-59,
 *         platform_joints_m 60-77, jacobian_cond 78;
 *   cols: pose[6] 0-5, pose_dot[6] 6-11, pose_ddot[6] 12-17, f_ext[3] 18-20, m_ext[3] 21-23.
 * Entries outside the dependencies are exactly 0.0: leg_length, platform_joints and jacobian_cond
 * depend on the pose only, leg_rate on pose and pose_dot, leg_accel on pose, pose_dot and
 * pose_ddot, the forces and moments on all 24 inputs.
 * jacobian_cond = ||A||_1 ||A^-1||_1 is only piecewise smooth: its row is the derivative of the
 * column sums that attain the two norms (the first such column at a tie, the kernel's choice),
 * with d|a| = sign(a) da and sign(0) = 0; at a tie or at a zero entry it is that one-sided
 * derivative, which the other side need not share. */
#define SK_JAC_ROWS 79
#define SK_JAC_COLS 24

/* sk_evaluate and the Jacobian of every real output w.r.t. the 24 inputs.  `out` is bitwise
 * identical to sk_evaluate's and the return value is out->status.  `jac` (SK_JAC_ROWS x
 * SK_JAC_COLS) is always filled: with a NaN/inf input (SK_STATUS_INVALID_INPUT) every entry is
 * NaN; otherwise the rows of outputs that are not finite (the forces of a degenerate sample, the
 * condition number of a singular Jacobian, ...) are NaN in their dependency columns, and every
 * other row is the derivative, also when status flags a stroke limit or bad conditioning: the
 * caller decides from the status whether the sample (and so its derivative) is usable.
 * Thread-safe, no allocation (about 10 kB of stack). */
int32_t sk_evaluate_jacobian(const sk_model *model, const double pose[6], const double pose_dot[6],
                             const double pose_ddot[6], const double f_ext[3], const double m_ext[3], sk_result *out,
                             double *jac);

/* The forward dynamics (sk_forward.c): the inverse dynamics is affine in the accelerations,
 *     F = M(q) q'' + h(q, q', f_ext, m_ext),   q = pose, q'' = pose_ddot, F = actuator_force_N,
 * and sk_forward_dynamics solves it for q''.  One sample's result: */
typedef struct sk_forward_result {
    double pose_ddot[6];        /* q'': x'', y'', z'' [m/s^2], roll'', pitch'', yaw'' [rad/s^2] */
    double mass_matrix[6][6];   /* M[i][k] = d F_i / d q''_k: kg for k = x, y, z; kg m for roll, pitch, yaw */
    double bias_force_N[6];     /* h: the actuator forces at q'' = 0 (gravity, velocity terms, friction, wrench) */
    double mass_matrix_cond;    /* 1-norm condition number of M diag(1, 1, 1, 1/L_c, 1/L_c, 1/L_c) (+inf: singular) */
    int32_t status;             /* the inverse's SK_STATUS_* at (q, q', 0) | SK_STATUS_MASS_MATRIX_SINGULAR */
} sk_forward_result;

/* M and h at (pose, pose_dot, f_ext, m_ext), exactly (M: the pose_ddot columns of sk_evaluate_jacobian;
 * h: sk_evaluate at pose_ddot = 0), their condition number and status; pose_ddot is NaN.
 * Status: the inverse's flags, plus SK_STATUS_MASS_MATRIX_SINGULAR when !(mass_matrix_cond <=
 * SK_MASS_MATRIX_MAX_COND).  A NaN/inf input: SK_STATUS_INVALID_INPUT, every real field NaN; a
 * degenerate leg (the forces are NaN, SK_STATUS_NEAR_SINGULAR) or an overflow: M, h, q'' and the
 * condition number NaN.  Returns out->status.  Thread-safe, no allocation (~25 kB of stack). */
int32_t sk_mass_matrix_bias(const sk_model *model, const double pose[6], const double pose_dot[6],
                            const double f_ext[3], const double m_ext[3], sk_forward_result *out);

/* sk_mass_matrix_bias and q'' = M^-1 (actuator_force - h) by LU with partial pivoting (NaN when M is
 * exactly singular; SK_STATUS_NON_FINITE when it overflows).  sk_forward_dynamics(q, q', F(q, q', q''))
 * = q'' up to rounding times the condition number.  Returns out->status. */
int32_t sk_forward_dynamics(const sk_model *model, const double pose[6], const double pose_dot[6],
                            const double actuator_force[6], const double f_ext[3], const double m_ext[3],
                            sk_forward_result *out);

/* n samples: pose, pose_dot, actuator_force n x 6 row-major (actuator_force NULL: sk_mass_matrix_bias for
 * each), f_ext and m_ext n x 3 or one 3-vector for all (stride 0).  Bitwise identical to n single calls. */
void sk_forward_dynamics_batch(const sk_model *model, size_t n, const double *pose, const double *pose_dot,
                               const double *actuator_force, const double *f_ext, size_t f_ext_stride,
                               const double *m_ext, size_t m_ext_stride, sk_forward_result *out);

/* Kernel version string, e.g. "stewart_kernel 1.0". */
const char *sk_version(void);

#ifdef __cplusplus
}
#endif
#endif /* STEWART_KERNEL_H */
