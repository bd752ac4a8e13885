/*
 * plant_model.c: the StewartPlatformPlant model behind the FMI framework (fmu_model.h): the forward
 * dynamics of the stewart_core kernel (sk_forward.c: F = M(q) q'' + h(q, q', wrench) solved for q''),
 * integrated with the classical fixed-step RK4 (docs/plant.md).
 *
 * State y = (q, q', W, D): the pose q and its rate q' (the integrator's state), and the actuators'
 * work W = int F . l' dt and the friction loss D = int F_fric . l' dt, integrated with them so that
 * both are exact to the integrator's order.  F_fric = h(q, q') - h_0(q, q'), the part of the actuator
 * forces that the viscous friction terms make (h_0: the same model with the friction coefficients
 * set to 0; the inverse dynamics is linear in them and M does not depend on them), so F_fric . l' is
 * the power the joints dissipate.
 *
 * fmi2DoStep(t, h): n = ceil(h / max_substep) RK4 steps of h / n with the inputs (actuator forces,
 * external wrench) held, or following their Taylor polynomial if the master gave their derivatives
 * (fmi2SetRealInputDerivatives, orders 1..3, canInterpolateInputs; cleared after the step); no direct feedthrough to the state outputs (pose, pose_dot, leg lengths
 * and rates, energies), so a controller fed from them closes no algebraic loop; pose_ddot and status
 * are evaluated at the current state with the current inputs (lazily, on a get).
 * A stage that cannot be evaluated (a non-finite input or acceleration, a degenerate leg, a singular
 * mass matrix) fails the step, which follows `infeasible_state_policy`: discard (the state stays
 * at the start of the step; the same step repeated with nothing changed is accepted, held), warning
 * or hold (the default: accepted with the state held).  Stroke, near-singular and ill-conditioned
 * poses are flags of `status` only: the integration goes on.  No getter ever returns a non-finite
 * value: what cannot be evaluated holds its last valid value (0 before any) and `status` says why.
 */
#define SP_DEFINE_VARIABLE_TABLE /* this file defines sp_variables[] (sp_variables.h) */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "fmu_model.h"
#include "sp_variables.h"
#include "stewart_kernel.h"

#if SK_N_PARAMS != SP_N_PLATFORM_PARAMS
#error "the kernel's parameter layout (sk_param_layout.h) and the plant's interface table disagree"
#endif

#define NY 14           /* q[6], q'[6], W, D */
#define MESSAGE_LEN 1024
/* a stage with these flags cannot be integrated (the others are reported and the integration goes on) */
#define BLOCKING (SK_STATUS_INVALID_INPUT | SK_STATUS_NON_FINITE | SK_STATUS_MASS_MATRIX_SINGULAR)

typedef struct {
    double values[SP_N_VARIABLES]; /* by value reference (fmu_model.h) */
    double time;                   /* current communication point [s]: where y is */
    double y[NY];                  /* the integrator's state at `time` */
    double last_start;             /* start of the last accepted step [s], -inf if none */
    double discarded_at;           /* start of the last discarded step, NaN if none or if a value changed since */
    double segment_start;          /* where the current run of held steps began, NaN if none */
    int32_t step_flags;            /* flags of the last step if it could not be integrated, else 0 */
    int32_t started;               /* y is the integrator's (after ExitInitializationMode), else the initial state */
    int32_t dirty;                 /* outputs stale w.r.t. state, inputs or parameters */
    int32_t padding_;
    double input_derivative[SP_MAX_INPUT_DERIVATIVE_ORDER][12]; /* of the inputs at `time`, for the next step */
    char message[MESSAGE_LEN];     /* why the last step could not be integrated */
} plant_state;

typedef struct {
    sk_model model;    /* the parameters' model */
    sk_model model_0;  /* the same without friction: h - h_0 are the friction forces */
    int built;
} plant_work;

const size_t model_state_size = sizeof(plant_state);
const size_t model_work_size = sizeof(plant_work);

static const char *const pose_keys[6] = SP_POSE_AXES;
static const double zero6[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};

/* ------------------------------------------------------------------ start, set */

void model_start(void *state, void *work) {
    plant_state *st = (plant_state *)state;
    memset(st, 0, sizeof *st); /* padding too: FMU states are checksummed bytewise */
    memset(work, 0, sizeof(plant_work));
    fw_start_values(st->values, 0.0);
    st->last_start = -INFINITY;
    st->discarded_at = NAN;
    st->segment_start = NAN;
    st->dirty = 1;
}

void model_setup(void *state, double start_time) { ((plant_state *)state)->time = start_time; }

double model_time(const void *state) { return ((const plant_state *)state)->time; }

void model_set(void *state, void *work, fw_vr vr, double value) {
    plant_state *st = (plant_state *)state;
    if (memcmp(&st->values[vr], &value, sizeof value) != 0) st->discarded_at = NAN; /* a new value: evaluate anew */
    st->values[vr] = value;
    st->dirty = 1;
    if (sp_variables[vr].causality == SP_PARAMETER) ((plant_work *)work)->built = 0;
}

void model_set_input_derivative(void *state, fw_vr vr, int order, double value) {
    plant_state *st = (plant_state *)state;
    if (memcmp(&st->input_derivative[order - 1][vr], &value, sizeof value) != 0) st->discarded_at = NAN;
    st->input_derivative[order - 1][vr] = value; /* inputs are value references 0..11 */
}

/* The inputs tau [s] after the step's start: their Taylor polynomial of the given derivatives (0 if none). */
static void inputs_at(const plant_state *st, double tau, double in[12]) {
    const double *d1 = st->input_derivative[0], *d2 = st->input_derivative[1], *d3 = st->input_derivative[2];
    for (int k = 0; k < 12; k++) in[k] = st->values[k] + tau * (d1[k] + tau * (d2[k] / 2.0 + tau * (d3[k] / 6.0)));
}

/* ------------------------------------------------------------------ parameters */

static int policy(const plant_state *st) { return (int)st->values[SP_VR_INFEASIBLE_STATE_POLICY]; }

/* Validate the parameters and build both kernel models.  1 if valid; else 0 and a message. */
static int build_model(const plant_state *st, plant_work *w, char *err, size_t n) {
    char b[32];
    const double *v = st->values;
    double variant = v[SP_VR_VARIANT], pol = v[SP_VR_INFEASIBLE_STATE_POLICY], ms = v[SP_VR_MAX_SUBSTEP];
    double p0[SK_N_PARAMS];
    w->built = 0;
    if (!(variant >= 0 && variant < SP_N_VARIANT_VALUES)) {
        snprintf(err, n, "invalid parameter variant = %.0f: must be one of " SP_VARIANT_CHOICES, variant);
        return 0;
    }
    if (!(pol >= 0 && pol < SP_N_POLICY_VALUES)) {
        snprintf(err, n, "invalid parameter infeasible_state_policy = %.0f: must be one of " SP_POLICY_CHOICES, pol);
        return 0;
    }
    if (!(ms > 0.0 && isfinite(ms))) {
        snprintf(err, n, "invalid parameter max_substep = %s: must be a finite number > 0 [s]", fw_repr(b, ms));
        return 0;
    }
    for (int vr = SP_VR_INITIAL_POSE_X; vr < SP_VR_INITIAL_POSE_X + 12; vr++)
        if (!isfinite(v[vr])) {
            snprintf(err, n, "invalid parameter %s = %s: must be finite", sp_variables[vr].name, fw_repr(b, v[vr]));
            return 0;
        }
    char kernel_err[512];
    int bad = sk_model_init(&w->model, &v[SP_VR_PARAMS], (int)variant, kernel_err, sizeof kernel_err);
    if (bad >= 0) {
        fw_kernel_error(err, n, kernel_err, bad, SP_VR_PARAMS, SP_N_PLATFORM_PARAMS, v);
        return 0;
    }
    memcpy(p0, &v[SP_VR_PARAMS], sizeof p0);
    p0[SP_P_FRICTION_UNIVERSAL] = p0[SP_P_FRICTION_SPHERICAL] = p0[SP_P_FRICTION_PRISMATIC] = 0.0;
    if (sk_model_init(&w->model_0, p0, (int)variant, kernel_err, sizeof kernel_err) >= 0) {
        snprintf(err, n, "the parameters without friction are invalid: %s", kernel_err);
        return 0;
    }
    w->built = 1;
    return 1;
}

static int ensure_model(fw_instance *fw, const plant_state *st, plant_work *w) {
    char err[768];
    if (w->built || build_model(st, w, err, sizeof err)) return 1;
    fw_invalid(fw, err);
    return 0;
}

/* ------------------------------------------------------------------ dynamics */

#if defined(__GNUC__)
__attribute__((format(printf, 4, 5)))
#endif
static void append(char *buf, size_t n, size_t *len, const char *fmt, ...) {
    if (*len + 1 >= n) return;
    va_list ap;
    va_start(ap, fmt);
    int k = vsnprintf(buf + *len, n - *len, fmt, ap);
    va_end(ap);
    if (k > 0) *len = (*len + (size_t)k < n) ? *len + (size_t)k : n - 1;
}

/* "<flag texts> at pose.x = ..., ..." */
static void explain(int32_t flags, const double q[6], char *buf, size_t n, size_t *len) {
    static const struct { int32_t flag; const char *text; } flag_text[SP_N_STATUS_FLAGS] = SP_STATUS_FLAG_TEXTS;
    char b[32];
    int first = 1;
    for (int k = 0; k < SP_N_STATUS_FLAGS; k++)
        if (flags & flag_text[k].flag) {
            append(buf, n, len, "%s%s", first ? "" : "; ", flag_text[k].text);
            first = 0;
        }
    append(buf, n, len, " at");
    for (int k = 0; k < 6; k++) append(buf, n, len, "%s pose.%s = %s", k ? "," : "", pose_keys[k], fw_repr(b, q[k]));
}

/* The first non-finite input (value reference), -1 if none. */
static int bad_input(const plant_state *st) {
    for (int vr = 0; vr < SP_VR_PARAMS; vr++)
        if (!isfinite(st->values[vr])) return vr;
    return -1;
}

/* dy/dt at y with the inputs `in` (actuator_force[6], f_ext[3], m_ext[3]): the flags of the forward
 * dynamics, with SK_STATUS_NON_FINITE added when a derivative is not finite. */
static int32_t derivative(const plant_work *w, const double y[NY], const double in[12], double dy[NY]) {
    sk_forward_result fr;
    sk_result r0;
    int32_t flags = sk_forward_dynamics(&w->model, y, y + 6, in, in + 6, in + 9, &fr);
    sk_evaluate(&w->model_0, y, y + 6, zero6, in + 6, in + 9, &r0); /* h_0 and the leg rates l' */
    double power = 0.0, loss = 0.0;
    for (int i = 0; i < 6; i++) {
        power += in[i] * r0.leg_rate_m_s[i];
        loss += (fr.bias_force_N[i] - r0.actuator_force_N[i]) * r0.leg_rate_m_s[i];
    }
    for (int k = 0; k < 6; k++) {
        dy[k] = y[6 + k];
        dy[6 + k] = fr.pose_ddot[k];
    }
    dy[12] = power;
    dy[13] = loss;
    for (int k = 0; k < NY; k++)
        if (!isfinite(dy[k])) {
            flags |= SK_STATUS_NON_FINITE;
            break;
        }
    return flags;
}

/* The initial state from the parameters. */
static void initial_state(const plant_state *st, double y[NY]) {
    memcpy(y, &st->values[SP_VR_INITIAL_POSE_X], 12 * sizeof(double));
    y[12] = y[13] = 0.0;
}

/* R = Rz(yaw) Ry(pitch) Rx(roll) times v (the kernel's convention, stewart_kernel.h) */
static void rotate(const double q[6], const double v[3], double out[3]) {
    double cr = cos(q[3]), sr = sin(q[3]), cp = cos(q[4]), sp = sin(q[4]), cy = cos(q[5]), sy = sin(q[5]);
    double R[3][3] = {{cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr},
                      {sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr},
                      {-sp, cp * sr, cp * cr}};
    for (int i = 0; i < 3; i++) out[i] = R[i][0] * v[0] + R[i][1] * v[1] + R[i][2] * v[2];
}

/* Gravitational potential energy: -g . (sum of mass times centre of mass) over the platform (centre
 * X + R r_o) and every leg part (lower: b + e_d n, upper: a - e_u n; a the S joint, n the leg axis). */
static double potential_energy(const sk_model *md, const double q[6], const sk_result *kin) {
    double r[3], moment[3];
    rotate(q, md->r_o, r);
    for (int j = 0; j < 3; j++) moment[j] = md->m_p * (q[j] + r[j]);
    for (int i = 0; i < 6; i++) {
        const double *a = kin->platform_joints_m[i];
        double l = kin->leg_length_m[i];
        for (int j = 0; j < 3; j++) {
            double n = (a[j] - md->b[i][j]) / l;
            moment[j] += md->m_d[i] * (md->b[i][j] + md->e_d[i] * n) + md->m_u[i] * (a[j] - md->e_u[i] * n);
        }
    }
    return -(md->g[0] * moment[0] + md->g[1] * moment[1] + md->g[2] * moment[2]);
}

/* The outputs at the current state and inputs.  State outputs always (the state is finite: only
 * integrable states are accepted); pose_ddot and the kinetic energy where they can be evaluated, else
 * they keep their values; status = the flags here | those of a step that could not be integrated. */
static void evaluate(plant_state *st, const plant_work *w) {
    double *v = st->values, y[NY];
    sk_forward_result mb, fd;
    sk_result kin;
    st->dirty = 0;
    if (st->started) memcpy(y, st->y, sizeof y);
    else initial_state(st, y);
    memcpy(&v[SP_VR_POSE_X], y, 12 * sizeof(double));
    v[SP_VR_ACTUATOR_WORK] = y[12];
    v[SP_VR_FRICTION_LOSS] = y[13];
    sk_evaluate(&w->model_0, y, y + 6, zero6, zero6, zero6, &kin);
    int32_t flags = sk_mass_matrix_bias(&w->model, y, y + 6, zero6, zero6, &mb);
    int kin_ok = 1;
    for (int i = 0; i < 6; i++) kin_ok &= isfinite(kin.leg_length_m[i]) && isfinite(kin.leg_rate_m_s[i]);
    if (kin_ok) {
        memcpy(&v[SP_VR_LEG_LENGTH1], kin.leg_length_m, sizeof kin.leg_length_m);
        memcpy(&v[SP_VR_LEG_RATE1], kin.leg_rate_m_s, sizeof kin.leg_rate_m_s);
        double pe = potential_energy(&w->model, y, &kin);
        if (isfinite(pe)) v[SP_VR_POTENTIAL_ENERGY] = pe;
    }
    /* kinetic energy q'^T J_l^T M q' / 2 = l' . (M q') / 2 (J_l^T M: the symmetric mass matrix of the
     * Lagrangian in pose coordinates, stewart_core/forward.py) */
    double ke = 0.0;
    for (int i = 0; i < 6; i++) {
        double mq = 0.0;
        for (int k = 0; k < 6; k++) mq += mb.mass_matrix[i][k] * y[6 + k];
        ke += 0.5 * kin.leg_rate_m_s[i] * mq;
    }
    if (isfinite(ke)) v[SP_VR_KINETIC_ENERGY] = ke;
    else flags |= SK_STATUS_NON_FINITE;
    int in_bad = bad_input(st);
    if (in_bad >= 0) {
        flags |= SK_STATUS_INVALID_INPUT;
    } else {
        flags |= sk_forward_dynamics(&w->model, y, y + 6, &v[SP_VR_ACTUATOR_FORCE1], &v[SP_VR_F_EXT_X],
                                     &v[SP_VR_M_EXT_X], &fd);
        int finite = 1;
        for (int k = 0; k < 6; k++) finite &= isfinite(fd.pose_ddot[k]) != 0;
        if (finite && !(flags & BLOCKING)) memcpy(&v[SP_VR_POSE_DDOT_X], fd.pose_ddot, sizeof fd.pose_ddot);
        else if (!finite) flags |= SK_STATUS_NON_FINITE;
    }
    v[SP_VR_STATUS] = (double)(flags | st->step_flags);
}

fw_status model_refresh(fw_instance *fw, void *state, void *work, fw_mode mode) {
    plant_state *st = (plant_state *)state;
    plant_work *w = (plant_work *)work;
    (void)mode;
    if (!st->dirty) return FW_OK;
    if (!ensure_model(fw, st, w)) return FW_ERROR; /* in initialization mode, with the parameters set so far */
    evaluate(st, w);
    return FW_OK;
}

fw_status model_tune(fw_instance *fw, void *state, void *work) {
    plant_state *st = (plant_state *)state;
    char err[768];
    if (!build_model(st, (plant_work *)work, err, sizeof err)) return fw_tune_rejected(fw, err);
    st->dirty = 1;
    return FW_OK;
}

fw_status model_exit_initialization(fw_instance *fw, void *state, void *work) {
    plant_state *st = (plant_state *)state;
    plant_work *w = (plant_work *)work;
    double y[NY], dy[NY];
    w->built = 0; /* re-validate: the message must come from this call */
    if (!ensure_model(fw, st, w)) return FW_ERROR;
    initial_state(st, y);
    /* the initial state must be integrable (with no force: the inputs may change before the first step) */
    static const double no_input[12] = {0.0};
    int32_t flags = derivative(w, y, no_input, dy);
    if (flags & BLOCKING) {
        char msg[MESSAGE_LEN];
        size_t len = 0;
        append(msg, sizeof msg, &len, "invalid initial state (parameters initial_pose.*, initial_pose_dot.*): ");
        explain(flags, y, msg, sizeof msg, &len);
        fw_log(fw, FW_ERROR, NULL, "%s", msg);
        return FW_ERROR;
    }
    memcpy(st->y, y, sizeof y);
    st->started = 1;
    st->dirty = 1;
    return FW_OK;
}

/* ------------------------------------------------------------------ stepping */

/* n RK4 steps of dt from st->y into y_out; 0 if every stage could be evaluated, else the blocking
 * flags, with the reason in st->message. */
static int32_t integrate(plant_state *st, const plant_work *w, double t, long n, double dt, double y_out[NY]) {
    double in[12]; /* actuator_force[6], f_ext[3], m_ext[3] (value references 0..11) at the stage's time */
    double y[NY], k1[NY], k2[NY], k3[NY], k4[NY], tmp[NY];
    memcpy(y, st->y, sizeof y);
    inputs_at(st, 0.0, in);
    int32_t flags = derivative(w, y, in, k1);
    for (long s = 0; s < n && !(flags & BLOCKING); s++) {
        const double tau = (double)s * dt; /* the sub-step's start, from the step's */
        for (int k = 0; k < NY; k++) tmp[k] = y[k] + 0.5 * dt * k1[k];
        inputs_at(st, tau + 0.5 * dt, in);
        flags = derivative(w, tmp, in, k2);
        if (!(flags & BLOCKING)) {
            for (int k = 0; k < NY; k++) tmp[k] = y[k] + 0.5 * dt * k2[k];
            flags = derivative(w, tmp, in, k3);
        }
        if (!(flags & BLOCKING)) {
            for (int k = 0; k < NY; k++) tmp[k] = y[k] + dt * k3[k];
            inputs_at(st, tau + dt, in);
            flags = derivative(w, tmp, in, k4);
        }
        if (flags & BLOCKING) {
            char b1[32], b2[32];
            size_t len = (size_t)snprintf(st->message, MESSAGE_LEN, "RK4 sub-step %ld of %ld from t = %s (step t = %s): ",
                                          s + 1, n, fw_repr(b1, t + (double)s * dt), fw_repr(b2, t));
            explain(flags, tmp, st->message, MESSAGE_LEN, &len); /* tmp: the stage that failed */
            return flags & BLOCKING;
        }
        for (int k = 0; k < NY; k++) y[k] += dt / 6.0 * (k1[k] + 2.0 * k2[k] + 2.0 * k3[k] + k4[k]);
        flags = derivative(w, y, in, k1); /* the next sub-step's first stage (in: at tau + dt); after the last:
                                             the end state's check */
    }
    if (flags & BLOCKING) {
        size_t len = (size_t)snprintf(st->message, MESSAGE_LEN, "the state is not integrable: ");
        explain(flags, y, st->message, MESSAGE_LEN, &len);
        return flags & BLOCKING;
    }
    memcpy(y_out, y, sizeof y);
    return 0;
}

fw_status model_do_step(fw_instance *fw, void *state, void *work, double t, double h) {
    plant_state *st = (plant_state *)state;
    plant_work *w = (plant_work *)work;
    char b1[32], b2[32], b3[32];
    if (!fw_step_size_ok(fw, h)) return FW_ERROR;
    /* the state is at st->time: a master's accumulated time may differ from it by rounding only */
    if (!isfinite(t) || fabs(t - st->time) > 1e-9 * fmax(1.0, fabs(t))) {
        fw_log(fw, FW_ERROR, NULL,
               "doStep rejected: currentCommunicationPoint = %s is not the plant's time %s (where its state is)",
               fw_repr(b1, t), fw_repr(b2, st->time));
        return FW_ERROR;
    }
    const double ms = st->values[SP_VR_MAX_SUBSTEP];
    const double nd = ceil(h / ms);
    if (!(nd <= SP_MAX_SUBSTEPS)) {
        fw_log(fw, FW_ERROR, NULL,
               "doStep rejected: communicationStepSize = %s needs ceil(h / max_substep) = %s RK4 sub-steps of "
               "max_substep = %s, more than %d", fw_repr(b1, h), fw_repr(b2, nd), fw_repr(b3, ms), SP_MAX_SUBSTEPS);
        return FW_ERROR;
    }
    if (!ensure_model(fw, st, w)) return FW_ERROR;
    const long n = nd < 1.0 ? 1 : (long)nd;
    double y[NY];
    int32_t flags;
    int in_bad = bad_input(st);
    if (in_bad >= 0) {
        snprintf(st->message, MESSAGE_LEN, "input %s = %s is not a finite number", sp_variables[in_bad].name,
                 fw_repr(b1, st->values[in_bad]));
        flags = SK_STATUS_INVALID_INPUT;
    } else {
        flags = integrate(st, w, t, n, h / (double)n, y);
    }
    st->time = t;
    if (flags) {
        int pol = policy(st);
        int repeat = t == st->discarded_at; /* the same step again with nothing changed: the discard was the report */
        st->step_flags = flags;
        st->dirty = 1;
        if (pol == SP_POLICY_DISCARD && !repeat) {
            fw_log(fw, FW_DISCARD, NULL, "doStep at t = %s discarded, the state stays at t = %s: %s", fw_repr(b1, t),
                   fw_repr(b2, t), st->message);
            st->discarded_at = t;
            return FW_DISCARD;
        }
        fw_status status = pol == SP_POLICY_WARNING ? FW_WARNING : FW_OK;
        if (status == FW_WARNING)
            fw_log(fw, FW_WARNING, NULL, "doStep at t = %s accepted with the state held: %s", fw_repr(b1, t),
                   st->message);
        else if (isnan(st->segment_start))
            fw_notice(fw, "t = %s: the state cannot be integrated from here, it is held and status = %d until it "
                      "can%s: %s", fw_repr(b1, t), (int)flags,
                      repeat ? " (the step was repeated after its discard)" : "", st->message);
        if (isnan(st->segment_start)) st->segment_start = t;
        st->discarded_at = NAN;
        st->last_start = t;
        st->time = t + h;
        memset(st->input_derivative, 0, sizeof st->input_derivative); /* they were the step's */
        return status;
    }
    if (!isnan(st->segment_start)) {
        fw_notice(fw, "t = %s: integrable again after the state was held from t = %s", fw_repr(b1, t),
                  fw_repr(b2, st->segment_start));
        st->segment_start = NAN;
    }
    memcpy(st->y, y, sizeof y);
    memset(st->input_derivative, 0, sizeof st->input_derivative); /* they were the step's */
    st->step_flags = 0;
    st->discarded_at = NAN;
    st->last_start = t;
    st->time = t + h;
    st->dirty = 1;
    return FW_OK;
}

/* ------------------------------------------------------------------ FMU states */

int model_restore(const void *state, void *work, fw_mode mode, char *why, size_t why_len) {
    const plant_state *st = (const plant_state *)state;
    plant_work *w = (plant_work *)work;
    char b[32];
    memset(w, 0, sizeof *w);
    for (int vr = 0; vr < SP_N_VARIABLES; vr++) {
        double x = st->values[vr];
        int type = sp_variables[vr].type;
        if ((type == SP_INTEGER && !(x == floor(x) && fabs(x) <= 2147483647.0)) ||
            (sp_variables[vr].causality == SP_OUTPUT && !isfinite(x))) {
            snprintf(why, why_len, "%s = %s is not a valid value", sp_variables[vr].name, fw_repr(b, x));
            return 1;
        }
    }
    for (int k = 0; k < SP_MAX_INPUT_DERIVATIVE_ORDER * 12; k++)
        if (!isfinite(st->input_derivative[k / 12][k % 12])) {
            snprintf(why, why_len, "an input derivative is not a finite number");
            return 1;
        }
    for (int k = 0; k < NY; k++)
        if (!isfinite(st->y[k])) {
            snprintf(why, why_len, "the integrator's state y[%d] = %s is not a finite number", k, fw_repr(b, st->y[k]));
            return 1;
        }
    if (!isfinite(st->time) || isnan(st->last_start) || st->last_start == INFINITY || isinf(st->discarded_at) ||
        isinf(st->segment_start) || (st->started & ~1) || (st->dirty & ~1) || (st->step_flags & ~BLOCKING) ||
        memchr(st->message, '\0', MESSAGE_LEN) == NULL) {
        snprintf(why, why_len, "inconsistent time or flags");
        return 1;
    }
    if (mode == FW_STEPPING || mode == FW_TERMINATED) {
        char err[768];
        if (!st->started || !build_model(st, w, err, sizeof err)) {
            snprintf(why, why_len, "%s", st->started ? err : "a stepping state that was never initialized");
            return 1;
        }
    } else {
        char err[768];
        build_model(st, w, err, sizeof err); /* may be invalid before initialization ends */
    }
    return 0;
}

FW_MODEL_WITHOUT_DIRECTIONAL_DERIVATIVE
