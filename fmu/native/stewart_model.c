/*
 * stewart_model.c: the StewartPlatform model behind the FMI framework (fmu_model.h): maps the
 * FMU's variables (sp_variables.h) to the stewart_core kernel (stewart_core/kernel/stewart_kernel.h).
 *
 * Behaviour (the same as the pythonfmu build's slave, fmu/stewart_platform_fmu.py; README "The FMU"):
 *  - direct feedthrough with lazy evaluation: setting an input marks the outputs stale; the next
 *    get of an output evaluates (also in initialization mode: outputs are initial unknowns);
 *  - an evaluation without valid outputs (non-finite input, pose outside the stroke, near-singular
 *    or ill-conditioned, non-finite result from finite inputs) keeps the last valid outputs (before
 *    any valid evaluation: the static solution at the home pose) and sets `status`; the getters
 *    return FW_OK (FMI 2.0 allows FW_DISCARD in Co-Simulation only from fmi2DoStep, the setters
 *    and the status getters); fmi2DoStep reports it per `infeasible_pose_policy`: FW_DISCARD (0),
 *    FW_WARNING (1) or FW_OK (2, "hold", the default: for hosts that stop at any non-OK status,
 *    with one message at the start and one at the end of each infeasible segment), naming the
 *    inputs and the offending quantity;
 *  - tunable parameters (payload, friction, gravity, stroke, variant, policy) may change while
 *    stepping: model_tune validates the new set before the framework applies it;
 *  - `estimate_derivatives`: pose_dot/pose_ddot from the pose at the last accepted communication
 *    points (variable-step backward differences, README "Derivative estimation");
 *  - a doStep repeated from the last accepted communication point (a master retrying a step that
 *    another FMU discarded) is accepted: the derivative history is rolled back one point;
 *  - a doStep repeated from a point this FMU discarded is accepted with the outputs held only if no
 *    input or parameter changed since the discard (the discard was the report); new values are
 *    evaluated and reported anew.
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

/* The outputs the interface table names are exactly the sk_result fields it lists (C99: a negative
 * array size if the generated SP_FOR_EACH_REAL_OUTPUT and SP_N_REAL_OUTPUTS disagree). */
#define SP_OUTPUT_BYTES(field) +sizeof(((sk_result *)0)->field)
typedef char sp_outputs_match_the_table[(0 SP_FOR_EACH_REAL_OUTPUT(SP_OUTPUT_BYTES)) ==
                                                SP_N_REAL_OUTPUTS * sizeof(double) ? 1 : -1];
#undef SP_OUTPUT_BYTES

#if SK_N_PARAMS != SP_N_PLATFORM_PARAMS
#error "the kernel's parameter layout (sk_param_layout.h) and the FMU's interface table disagree"
#endif

#define HISTORY 3       /* accepted points kept: two for the estimate, one more for a rollback */
#define MESSAGE_LEN 1536

typedef struct {
    double values[SP_N_VARIABLES]; /* by value reference (fmu_model.h) */
    double time;                   /* current communication point [s]: where the inputs apply */
    double hist_t[HISTORY];        /* accepted communication points [s], oldest first */
    double hist_pose[HISTORY][6];  /* the pose at each of them */
    int32_t n_hist;
    int32_t last_pushed;           /* did the last accepted step add a history point? */
    double last_start;             /* start of the last accepted step [s], -inf if none */
    double discarded_at;           /* point of the last discarded step, NaN if none or if an input or
                                      parameter changed since (then a repeat is evaluated anew) */
    double segment_start;          /* point where the current run of held steps began, NaN if none */
    int32_t segment_steps;         /* steps accepted with held outputs since segment_start */
    int32_t dirty;                 /* outputs stale w.r.t. inputs, time or parameters */
    int32_t eval_ok;               /* did the last evaluation give valid outputs? */
    int32_t have_valid;            /* do the outputs hold a valid evaluation (else the home solution)? */
    char message[MESSAGE_LEN];     /* why the last evaluation failed */
} sp_state;

typedef struct {
    sk_model model; /* built from the parameters by sk_model_init */
    int built;
} sp_work;

const size_t model_state_size = sizeof(sp_state);
const size_t model_work_size = sizeof(sp_work);

static const char *const pose_keys[6] = SP_POSE_AXES;

/* ------------------------------------------------------------------ start, set */

void model_start(void *state, void *work) {
    sp_state *st = (sp_state *)state;
    memset(st, 0, sizeof *st); /* padding too: FMU states are compared and checksummed bytewise */
    memset(work, 0, sizeof(sp_work));
    fw_start_values(st->values, NAN);
    st->values[SP_VR_STATUS] = 0.0;
    st->last_start = -INFINITY;
    st->discarded_at = NAN;
    st->segment_start = NAN;
    st->dirty = 1;
}

void model_setup(void *state, double start_time) { ((sp_state *)state)->time = start_time; }

double model_time(const void *state) { return ((const sp_state *)state)->time; }

void model_set(void *state, void *work, fw_vr vr, double value) {
    sp_state *st = (sp_state *)state;
    /* a master that sets the same values again and repeats a discarded step gets it accepted; any
     * new value (bitwise) is evaluated and reported anew */
    if (memcmp(&st->values[vr], &value, sizeof value) != 0) st->discarded_at = NAN;
    st->values[vr] = value;
    st->dirty = 1;
    if (sp_variables[vr].causality == SP_PARAMETER) ((sp_work *)work)->built = 0;
}

/* ------------------------------------------------------------------ parameters */

static int policy(const sp_state *st) { return (int)st->values[SP_VR_INFEASIBLE_POSE_POLICY]; }

/* Build the kernel model from the parameters.  Returns 1 if valid; else 0 and a message. */
static int build_model(const sp_state *st, sp_work *w, char *err, size_t n) {
    char b[32];
    double variant = st->values[SP_VR_VARIANT], pol = st->values[SP_VR_INFEASIBLE_POSE_POLICY];
    w->built = 0;
    if (!(variant >= 0 && variant < SP_N_VARIANT_VALUES)) {
        snprintf(err, n, "invalid parameter variant = %s: must be one of " SP_VARIANT_CHOICES, fw_repr(b, variant));
        return 0;
    }
    if (!(pol >= 0 && pol < SP_N_POLICY_VALUES)) {
        snprintf(err, n, "invalid parameter infeasible_pose_policy = %s: must be one of " SP_POLICY_CHOICES,
                 fw_repr(b, pol));
        return 0;
    }
    char kernel_err[512];
    int bad = sk_model_init(&w->model, &st->values[SP_VR_PARAMS], (int)variant, kernel_err, sizeof kernel_err);
    if (bad >= 0) {
        fw_kernel_error(err, n, kernel_err, bad, SP_VR_PARAMS, SP_N_PLATFORM_PARAMS, st->values);
        return 0;
    }
    w->built = 1;
    return 1;
}

static int ensure_model(fw_instance *fw, const sp_state *st, sp_work *w) {
    char err[768];
    if (w->built || build_model(st, w, err, sizeof err)) return 1;
    fw_invalid(fw, err);
    return 0;
}

fw_status model_tune(fw_instance *fw, void *state, void *work) {
    sp_state *st = (sp_state *)state;
    char err[768];
    if (!build_model(st, (sp_work *)work, err, sizeof err)) return fw_tune_rejected(fw, err);
    st->dirty = 1;
    return FW_OK;
}

fw_status model_exit_initialization(fw_instance *fw, void *state, void *work) {
    sp_state *st = (sp_state *)state;
    sp_work *w = (sp_work *)work;
    w->built = 0; /* re-validate: the message must come from this call */
    if (!ensure_model(fw, st, w)) return FW_ERROR;
    st->dirty = 1; /* evaluated lazily at the first get: an invalid start pose is then a discard */
    return FW_OK;
}

/* ------------------------------------------------------------------ derivative estimation */

/* pose_dot, pose_ddot at t0 for pose q0 from the last two history points: the derivatives of the
 * quadratic through the three points (README, "Derivative estimation"). */
static void estimate(const sp_state *st, const double q0[6], double vel[6], double acc[6]) {
    int n = st->n_hist;
    if (n == 0) {
        for (int k = 0; k < 6; k++) vel[k] = acc[k] = 0.0;
        return;
    }
    double t0 = st->time, t1 = st->hist_t[n - 1];
    const double *q1 = st->hist_pose[n - 1];
    double h1 = t0 - t1;
    if (n == 1) {
        for (int k = 0; k < 6; k++) {
            vel[k] = (q0[k] - q1[k]) / h1;
            acc[k] = 0.0;
        }
        return;
    }
    double t2 = st->hist_t[n - 2];
    const double *q2 = st->hist_pose[n - 2];
    double h2 = t1 - t2, s = h1 + h2;
    double c0 = (2.0 * h1 + h2) / (h1 * s), c1 = s / (h1 * h2), c2 = h1 / (h2 * s);
    double d0 = 2.0 / (h1 * s), d1 = 2.0 / (h1 * h2), d2 = 2.0 / (h2 * s);
    for (int k = 0; k < 6; k++) {
        vel[k] = c0 * q0[k] - c1 * q1[k] + c2 * q2[k];
        acc[k] = d0 * q0[k] - d1 * q1[k] + d2 * q2[k];
    }
}

static void push_history(sp_state *st, double t, const double q[6]) {
    if (st->n_hist == HISTORY) {
        memmove(st->hist_t, st->hist_t + 1, (HISTORY - 1) * sizeof st->hist_t[0]);
        memmove(st->hist_pose, st->hist_pose + 1, (HISTORY - 1) * sizeof st->hist_pose[0]);
        st->n_hist--;
    }
    st->hist_t[st->n_hist] = t;
    memcpy(st->hist_pose[st->n_hist], q, 6 * sizeof(double));
    st->n_hist++;
}

/* ------------------------------------------------------------------ evaluation */

/* Append printf-style text to buf (length n, current length *len), truncating safely. */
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

static void append_pose(char *buf, size_t n, size_t *len, const double *pose) {
    char b[32];
    append(buf, n, len, " at ");
    for (int k = 0; k < 6; k++)
        append(buf, n, len, "%spose.%s = %s", k ? ", " : "", pose_keys[k], fw_repr(b, pose[k]));
}

/* |n_i x u_i| of the leg nearest its universal-joint singularity (message detail). */
static void singular_leg(const sp_state *st, const sk_result *r, char *buf, size_t n, size_t *len) {
    const double *p = &st->values[SP_VR_PARAMS];
    double worst = INFINITY;
    int worst_i = 0;
    for (int i = 0; i < SK_N_LEGS; i++) {
        const double *b = p + i * SP_P_LEG_STRIDE + SP_P_LEG1_BASE_JOINT_X;
        const double *u = p + i * SP_P_LEG_STRIDE + SP_P_LEG1_BASE_AXIS_X;
        double d[3] = {r->platform_joints_m[i][0] - b[0], r->platform_joints_m[i][1] - b[1],
                       r->platform_joints_m[i][2] - b[2]};
        double len_d = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        if (len_d == 0.0) len_d = 1.0;
        double c[3] = {d[1] * u[2] - d[2] * u[1], d[2] * u[0] - d[0] * u[2], d[0] * u[1] - d[1] * u[0]};
        double s = sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]) / len_d;
        if (s < worst) {
            worst = s;
            worst_i = i;
        }
    }
    append(buf, n, len, "leg %d: |n x u| = %.6g (universal-joint singularity, limit %g)", worst_i + 1, worst,
           SK_UJOINT_MIN_SIN);
}

/* Why the sample is invalid, naming the inputs and the offending quantity (same text as the
 * pythonfmu slave's). */
static void explain(const sp_state *st, const sk_result *r, int32_t flags, const double *out, int first_bad_output,
                    char *buf, size_t n) {
    static const struct { int32_t flag; const char *text; } flag_text[SP_N_STATUS_FLAGS] = SP_STATUS_FLAG_TEXTS;
    size_t len = 0;
    buf[0] = '\0';
    int first = 1;
    for (size_t k = 0; k < sizeof flag_text / sizeof flag_text[0]; k++)
        if (flags & flag_text[k].flag) {
            append(buf, n, &len, "%s%s", first ? "" : "; ", flag_text[k].text);
            first = 0;
        }
    append(buf, n, &len, ": ");
    const char *sep = "";
    const double *p = &st->values[SP_VR_PARAMS];
    if (flags & SK_STATUS_STROKE_LIMIT) {
        double lo = p[SP_P_STROKE_MIN_LENGTH], hi = p[SP_P_STROKE_MAX_LENGTH];
        for (int i = 0; i < SK_N_LEGS; i++) {
            double l = r->leg_length_m[i];
            if (!(lo <= l && l <= hi)) {
                append(buf, n, &len, "%sleg_length[%d] = %.9g m outside the stroke [%g, %g] m", sep, i + 1, l, lo, hi);
                sep = "; ";
            }
        }
    }
    if (flags & SK_STATUS_NEAR_SINGULAR) {
        append(buf, n, &len, "%s", sep);
        singular_leg(st, r, buf, n, &len);
        sep = "; ";
    }
    if (flags & SK_STATUS_ILL_CONDITIONED) {
        append(buf, n, &len, "%sjacobian_cond = %.6g > %g (near a singular pose)", sep, r->jacobian_cond,
               SK_JACOBIAN_MAX_COND);
        sep = "; ";
    }
    if (flags & SK_STATUS_NON_FINITE) {
        char b[32];
        if (first_bad_output >= 0)
            append(buf, n, &len, "%s%s = %s from finite inputs", sep, sp_variables[first_bad_output].name,
                   fw_repr(b, out[first_bad_output - SP_VR_OUTPUTS]));
        else
            append(buf, n, &len, "%sa result overflowed", sep);
        sep = "; ";
    }
    append_pose(buf, n, &len, &st->values[SP_VR_POSE]);
    if (flags & SK_STATUS_NON_FINITE) /* the other inputs may be the cause: name the non-zero ones */
        for (int vr = SP_VR_POSE_DOT; vr < SP_N_INPUTS; vr++)
            if (st->values[vr] != 0.0) {
                char b[32];
                append(buf, n, &len, ", %s = %s", sp_variables[vr].name, fw_repr(b, st->values[vr]));
            }
}

/* The outputs to hold before any valid evaluation: the static solution at the home pose (zero
 * rates, no external wrench), which the parameter validation keeps inside the stroke; a component
 * that is not finite there (a singular home pose) holds 0.  Never NaN: a getter returns FW_OK. */
static void hold_home_solution(sp_state *st, const sp_work *w) {
    static const double zeros[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    sk_result r;
    double out[SP_N_REAL_OUTPUTS];
    double *o = out;
    sk_evaluate(&w->model, &st->values[SP_VR_PARAMS + SP_P_HOME_X], zeros, zeros, zeros, zeros, &r);
#define SP_COPY_OUTPUT(field) memcpy(o, &r.field, sizeof r.field), o += sizeof r.field / sizeof(double);
    SP_FOR_EACH_REAL_OUTPUT(SP_COPY_OUTPUT)
#undef SP_COPY_OUTPUT
    for (int k = 0; k < SP_N_REAL_OUTPUTS; k++) st->values[SP_VR_OUTPUTS + k] = isfinite(out[k]) ? out[k] : 0.0;
}

/* Record an evaluation without valid outputs: outputs keep their last valid values, `status` says
 * why; fmi2DoStep reports it (st->message) per policy. */
static void fail(sp_state *st, const sp_work *w, int32_t flags) {
    st->values[SP_VR_STATUS] = (double)flags;
    st->eval_ok = 0;
    if (!st->have_valid) hold_home_solution(st, w);
}

static void evaluate(sp_state *st, const sp_work *w) {
    double *v = st->values;
    char b[32];
    st->dirty = 0;
    int estimating = v[SP_VR_ESTIMATE_DERIVATIVES] != 0.0;
    /* with estimate_derivatives the pose_dot/pose_ddot inputs are ignored, so not checked */
    for (int vr = 0; vr < SP_N_INPUTS; vr++) {
        if (estimating && vr >= SP_VR_POSE_DOT && vr < SP_VR_F_EXT) continue;
        if (!isfinite(v[vr])) {
            snprintf(st->message, MESSAGE_LEN, "input %s = %s is not a finite number", sp_variables[vr].name,
                     fw_repr(b, v[vr]));
            return fail(st, w, SK_STATUS_INVALID_INPUT);
        }
    }
    double pose_dot[6], pose_ddot[6];
    if (estimating) {
        estimate(st, &v[SP_VR_POSE], pose_dot, pose_ddot);
        for (int k = 0; k < 12; k++) {
            double x = k < 6 ? pose_dot[k] : pose_ddot[k - 6];
            if (!isfinite(x)) {
                size_t len = (size_t)snprintf(st->message, MESSAGE_LEN,
                                              "estimated %s.%s = %s is not a finite number",
                                              k < 6 ? "pose_dot" : "pose_ddot", pose_keys[k % 6], fw_repr(b, x));
                append_pose(st->message, MESSAGE_LEN, &len, &v[SP_VR_POSE]);
                return fail(st, w, SK_STATUS_INVALID_INPUT);
            }
        }
    } else {
        memcpy(pose_dot, &v[SP_VR_POSE_DOT], sizeof pose_dot);
        memcpy(pose_ddot, &v[SP_VR_POSE_DDOT], sizeof pose_ddot);
    }
    sk_result r;
    int32_t flags = sk_evaluate(&w->model, &v[SP_VR_POSE], pose_dot, pose_ddot, &v[SP_VR_F_EXT], &v[SP_VR_M_EXT], &r);
    double out[SP_N_REAL_OUTPUTS];
    double *o = out;
    /* the sk_result fields in output order (generated from the interface table) */
#define SP_COPY_OUTPUT(field) memcpy(o, &r.field, sizeof r.field), o += sizeof r.field / sizeof(double);
    SP_FOR_EACH_REAL_OUTPUT(SP_COPY_OUTPUT)
#undef SP_COPY_OUTPUT
    /* never OK with a non-finite output, whatever the kernel's flags say */
    int first_bad = -1;
    for (int k = 0; k < SP_N_REAL_OUTPUTS; k++)
        if (!isfinite(out[k])) {
            first_bad = SP_VR_OUTPUTS + k;
            break;
        }
    if (first_bad >= 0 && flags == 0) flags = SK_STATUS_NON_FINITE;
    if (flags) {
        explain(st, &r, flags, out, first_bad, st->message, MESSAGE_LEN);
        fail(st, w, flags);
        return;
    }
    memcpy(&v[SP_VR_OUTPUTS], out, sizeof out);
    v[SP_VR_STATUS] = 0.0;
    st->eval_ok = 1;
    st->have_valid = 1;
}

fw_status model_refresh(fw_instance *fw, void *state, void *work, fw_mode mode) {
    sp_state *st = (sp_state *)state;
    sp_work *w = (sp_work *)work;
    (void)mode;
    if (!st->dirty) return FW_OK; /* a failed evaluation is reported once, until an input changes */
    /* in initialization mode, with the parameters set so far */
    if (!ensure_model(fw, st, w)) return FW_ERROR;
    evaluate(st, w);
    return FW_OK; /* also without valid outputs: see fmu_model.h */
}

/* ------------------------------------------------------------------ stepping */

fw_status model_do_step(fw_instance *fw, void *state, void *work, double t, double h) {
    sp_state *st = (sp_state *)state;
    sp_work *w = (sp_work *)work;
    char b1[32], b2[32];
    if (!fw_step_ok(fw, t, h, st->last_start, 0)) return FW_ERROR;
    if (t == st->last_start) {
        /* the master repeats the last accepted step (e.g. another FMU discarded it): roll back */
        if (st->last_pushed) st->n_hist--;
        st->last_pushed = 0;
        st->last_start = st->n_hist ? st->hist_t[st->n_hist - 1] : -INFINITY;
        fw_log(fw, FW_OK, "logEvents", "doStep repeated from t = %s: derivative history rolled back", fw_repr(b1, t));
        st->dirty = 1;
    }
    if (t != st->time) { /* a master may continue past a discarded step: inputs apply at t */
        st->time = t;
        st->dirty = 1;
    }
    if (!ensure_model(fw, st, w)) return FW_ERROR;
    if (st->dirty) evaluate(st, w);
    int estimating = st->values[SP_VR_ESTIMATE_DERIVATIVES] != 0.0;
    if (!st->eval_ok) {
        int pol = policy(st);
        /* Discard, unless the master repeats a step this FMU discarded with nothing changed: masters
         * that retry blindly would loop forever (fmpy's simulate_fmu) or, after a warning, stop
         * (fmusim), so that repeat is accepted with FW_OK and the outputs held; the discard was the
         * report. */
        int repeat = t == st->discarded_at;
        if (pol == SP_POLICY_DISCARD && !repeat) {
            fw_log(fw, FW_DISCARD, NULL, "doStep at t = %s discarded: %s", fw_repr(b1, t), st->message);
            st->discarded_at = t;
            return FW_DISCARD;
        }
        fw_status status = pol == SP_POLICY_WARNING ? FW_WARNING : FW_OK;
        if (status == FW_WARNING) /* every non-OK return carries its message */
            fw_log(fw, FW_WARNING, NULL, "doStep at t = %s accepted with the last valid outputs held: %s",
                   fw_repr(b1, t), st->message);
        else if (isnan(st->segment_start)) /* hold: one message where a segment begins */
            fw_notice(fw, "t = %s: infeasible from here, the outputs hold their last valid values and status = "
                      "%d until a feasible pose%s: %s", fw_repr(b1, t), (int)st->values[SP_VR_STATUS],
                      repeat ? " (the step was repeated after its discard)" : "", st->message);
        if (isnan(st->segment_start)) {
            st->segment_start = t;
            st->segment_steps = 0;
        }
        st->segment_steps++;
        st->discarded_at = NAN;
        st->last_start = t;
        st->last_pushed = 0; /* an invalid pose does not enter the derivative history */
        st->time = t + h;
        if (estimating) st->dirty = 1;
        return status;
    }
    if (!isnan(st->segment_start)) {
        fw_notice(fw, "t = %s: feasible again after %d held step%s from t = %s", fw_repr(b1, t),
                  (int)st->segment_steps, st->segment_steps == 1 ? "" : "s", fw_repr(b2, st->segment_start));
        st->segment_start = NAN;
        st->segment_steps = 0;
    }
    push_history(st, t, &st->values[SP_VR_POSE]);
    st->discarded_at = NAN;
    st->last_start = t;
    st->last_pushed = 1;
    st->time = t + h;
    if (estimating) st->dirty = 1; /* the estimates depend on the time and the history */
    return FW_OK;
}

/* ------------------------------------------------------------------ FMU states */

int model_restore(const void *state, void *work, fw_mode mode, char *why, size_t why_len) {
    const sp_state *st = (const sp_state *)state;
    sp_work *w = (sp_work *)work;
    memset(w, 0, sizeof *w);
    for (int vr = 0; vr < SP_N_VARIABLES; vr++) {
        double x = st->values[vr];
        int type = sp_variables[vr].type;
        if ((type == SP_INTEGER && !(x == floor(x) && fabs(x) <= 2147483647.0)) ||
            (type == SP_BOOLEAN && !(x == 0.0 || x == 1.0))) {
            char b[32];
            snprintf(why, why_len, "%s = %s is not a valid %s value", sp_variables[vr].name, fw_repr(b, x),
                     type == SP_INTEGER ? "Integer" : "Boolean");
            return 1;
        }
    }
    if (!isfinite(st->time) || st->n_hist < 0 || st->n_hist > HISTORY || (st->dirty & ~1) || (st->eval_ok & ~1) ||
        (st->have_valid & ~1) || (st->last_pushed & ~1) || isnan(st->last_start) || st->last_start == INFINITY ||
        isinf(st->discarded_at) || isinf(st->segment_start) || st->segment_steps < 0 ||
        (isnan(st->segment_start) != (st->segment_steps == 0)) || (st->eval_ok && !st->have_valid) ||
        memchr(st->message, '\0', MESSAGE_LEN) == NULL) {
        snprintf(why, why_len, "inconsistent time, history or flags");
        return 1;
    }
    /* the outputs are returned as they are unless they are stale (dirty) and never valid (then an
     * evaluation replaces them): a getter must never answer FW_OK with a non-finite value */
    if (!st->dirty || st->have_valid)
        for (int k = 0; k < SP_N_REAL_OUTPUTS; k++)
            if (!isfinite(st->values[SP_VR_OUTPUTS + k])) {
                char b[32];
                snprintf(why, why_len, "output %s = %s is not a finite number", sp_variables[SP_VR_OUTPUTS + k].name,
                         fw_repr(b, st->values[SP_VR_OUTPUTS + k]));
                return 1;
            }
    {
        double status = st->values[SP_VR_STATUS];
        int32_t all_flags = 0;
        static const struct { int32_t flag; const char *text; } flag_text[SP_N_STATUS_FLAGS] = SP_STATUS_FLAG_TEXTS;
        for (int k = 0; k < SP_N_STATUS_FLAGS; k++) all_flags |= flag_text[k].flag;
        if (!(status >= 0 && status <= all_flags && ((int32_t)status & ~all_flags) == 0) ||
            (st->eval_ok && !st->dirty && status != 0.0)) {
            char b[32];
            snprintf(why, why_len, "status = %s is not a valid combination of status flags for these outputs",
                     fw_repr(b, status));
            return 1;
        }
    }
    for (int k = 0; k < st->n_hist; k++)
        if (!isfinite(st->hist_t[k]) || (k > 0 && !(st->hist_t[k] > st->hist_t[k - 1])) ||
            !(st->hist_t[k] < st->time)) {
            snprintf(why, why_len, "derivative history is not increasing before the current time");
            return 1;
        }
    if (mode == FW_STEPPING || mode == FW_TERMINATED) {
        char err[768];
        if (!build_model(st, w, err, sizeof err)) {
            snprintf(why, why_len, "%s", err);
            return 1;
        }
    } else {
        char err[768];
        build_model(st, w, err, sizeof err); /* may be invalid before initialization ends */
    }
    return 0;
}

/* ------------------------------------------------------------------ directional derivatives */

/* The Real inputs are the kernel's 24 inputs in its column order (stewart_kernel.h), and output k
 * (value reference SP_VR_OUTPUTS + k) copies one double of sk_result, the kernel's Jacobian row. */
typedef char sp_inputs_are_the_kernels_columns[SP_VR_POSE == 0 && SP_VR_POSE_DOT == 6 && SP_VR_POSE_DDOT == 12 &&
                                                       SP_VR_F_EXT == 18 && SP_VR_M_EXT == 21 &&
                                                       SP_N_INPUTS == SK_JAC_COLS
                                                   ? 1
                                                   : -1];

static int output_row(int k) {
    int first = 0; /* the first output of the current field */
#define SP_OUTPUT_ROW(field)                                                                     \
    if (k < first + (int)(sizeof(((sk_result *)0)->field) / sizeof(double)))                     \
        return (int)(offsetof(sk_result, field) / sizeof(double)) + (k - first);                 \
    first += (int)(sizeof(((sk_result *)0)->field) / sizeof(double));
    SP_FOR_EACH_REAL_OUTPUT(SP_OUTPUT_ROW)
#undef SP_OUTPUT_ROW
    return -1;
}

/* d pose_dot / d pose and d pose_ddot / d pose of the estimate (the same for every component):
 * estimate() is linear in the current pose q0, so with the history poses set to 0 and q0 = 1 it
 * returns exactly its coefficients of q0 (c0 and d0; 1/h1 and 0 with one history point; 0 and 0
 * with none). */
static void estimate_weights(const sp_state *st, double *d_vel, double *d_acc) {
    sp_state copy = *st;
    static const double ones[6] = {1.0, 1.0, 1.0, 1.0, 1.0, 1.0};
    double vel[6], acc[6];
    memset(copy.hist_pose, 0, sizeof copy.hist_pose);
    estimate(&copy, ones, vel, acc);
    *d_vel = vel[0];
    *d_acc = acc[0];
}

fw_status model_directional_derivative(fw_instance *fw, void *state, void *work, fw_mode mode,
                                        const fw_vr unknown[], size_t n_unknown,
                                        const fw_vr known[], size_t n_known, const double dv_known[],
                                        double dv_unknown[]) {
    sp_state *st = (sp_state *)state;
    sp_work *w = (sp_work *)work;
    const double *v = st->values;
    double pose_dot[6], pose_ddot[6], jac[SK_JAC_ROWS * SK_JAC_COLS], dv[SK_JAC_COLS] = {0.0};
    sk_result r;
    char b[32];
    fw_status status = model_refresh(fw, state, work, mode); /* the outputs current, as a get would */
    if (status != FW_OK) return status;
    if (!st->eval_ok) {
        /* the outputs are held at their last valid values: they do not move with the inputs */
        for (size_t k = 0; k < n_unknown; k++) dv_unknown[k] = 0.0;
        fw_log(fw, FW_OK, "logStatusWarning",
               "%sGetDirectionalDerivative at t = %s: the outputs are held (status = %d: %s), so their "
               "derivatives are 0", fw_prefix(fw), fw_repr(b, st->time), (int)v[SP_VR_STATUS], st->message);
        return FW_OK;
    }
    /* the direction in the kernel's inputs; with estimate_derivatives pose_dot and pose_ddot follow
     * the pose (and the pose_dot/pose_ddot inputs are ignored) */
    for (size_t j = 0; j < n_known; j++) dv[known[j]] += dv_known[j];
    if (v[SP_VR_ESTIMATE_DERIVATIVES] != 0.0) {
        double d_vel, d_acc;
        estimate(st, &v[SP_VR_POSE], pose_dot, pose_ddot);
        estimate_weights(st, &d_vel, &d_acc);
        for (int k = 0; k < 6; k++) {
            dv[SP_VR_POSE_DOT + k] = d_vel * dv[SP_VR_POSE + k];
            dv[SP_VR_POSE_DDOT + k] = d_acc * dv[SP_VR_POSE + k];
        }
    } else {
        memcpy(pose_dot, &v[SP_VR_POSE_DOT], sizeof pose_dot);
        memcpy(pose_ddot, &v[SP_VR_POSE_DDOT], sizeof pose_ddot);
    }
    sk_evaluate_jacobian(&w->model, &v[SP_VR_POSE], pose_dot, pose_ddot, &v[SP_VR_F_EXT], &v[SP_VR_M_EXT], &r, jac);
    for (size_t k = 0; k < n_unknown; k++) {
        const double *row = jac + output_row((int)(unknown[k] - SP_VR_OUTPUTS)) * SK_JAC_COLS;
        double sum = 0.0;
        for (int j = 0; j < SK_JAC_COLS; j++)
            if (dv[j] != 0.0) sum += row[j] * dv[j]; /* (a zero direction adds nothing, not 0 * inf) */
        if (!isfinite(sum)) {
            fw_log(fw, FW_ERROR, NULL, "%sGetDirectionalDerivative at t = %s: the derivative of %s is %s",
                   fw_prefix(fw), fw_repr(b, st->time), sp_variables[unknown[k]].name, fw_repr(b, sum));
            return FW_ERROR;
        }
        dv_unknown[k] = sum;
    }
    return FW_OK;
}
