/*
 * controller_model.c: the StewartController model behind the FMI framework (fmu_model.h): leg-space
 * PD feedback plus feedforward, the same gains for every leg (fmu/controller_interface.py):
 *     feedback_force[i] = kp (leg_length_ref[i] - leg_length[i]) + kd (leg_rate_ref[i] - leg_rate[i])
 *     actuator_force[i] = feedforward_gain feedforward_force[i] + feedback_force[i]
 * Direct feedthrough with lazy evaluation (a get of an output after a set of an input sees that input);
 * no state besides the time.  A non-finite input (or an overflow) gives no valid outputs: they hold
 * their last valid values (0 before any), `status` says why and one notice names the input; the
 * getters return FW_OK (FMI 2.0 allows no Discard from them) and fmi2DoStep accepts the step.
 */
#define SP_DEFINE_VARIABLE_TABLE /* this file defines sp_variables[] (sp_variables.h) */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "fmu_model.h"
#include "sp_variables.h"

#define N_LEGS 6
#define N_INPUTS (SP_VR_KP) /* the inputs come first: 5 groups of 6 */
#define MESSAGE_LEN 512

typedef struct {
    double values[SP_N_VARIABLES]; /* by value reference (fmu_model.h) */
    double time;                   /* current communication point [s] */
    double last_start;             /* start of the last accepted step [s], -inf if none */
    int32_t dirty;                 /* outputs stale w.r.t. inputs or parameters */
    int32_t held;                  /* the last evaluation gave no valid outputs (notice given once) */
    char message[MESSAGE_LEN];     /* why the outputs are held */
} ctl_state;

const size_t model_state_size = sizeof(ctl_state);
const size_t model_work_size = 1;

void model_start(void *state, void *work) {
    ctl_state *st = (ctl_state *)state;
    (void)work;
    memset(st, 0, sizeof *st); /* padding too: FMU states are checksummed bytewise */
    fw_start_values(st->values, 0.0);
    st->last_start = -INFINITY;
    st->dirty = 1;
}

void model_setup(void *state, double start_time) { ((ctl_state *)state)->time = start_time; }

double model_time(const void *state) { return ((const ctl_state *)state)->time; }

void model_set(void *state, void *work, fw_vr vr, double value) {
    ctl_state *st = (ctl_state *)state;
    (void)work;
    st->values[vr] = value;
    st->dirty = 1;
}

/* 1 if the gains are valid, else 0 and a message naming the parameter and its value */
static int check_gains(const ctl_state *st, char *err, size_t n) {
    static const struct { int vr; int nonneg; } gains[] = {{SP_VR_KP, 1}, {SP_VR_KD, 1}, {SP_VR_FEEDFORWARD_GAIN, 0}};
    char b[32];
    for (size_t k = 0; k < sizeof gains / sizeof gains[0]; k++) {
        double x = st->values[gains[k].vr];
        if (!isfinite(x) || (gains[k].nonneg && !(x >= 0.0))) {
            snprintf(err, n, "invalid parameter %s = %s: must be a finite number%s", sp_variables[gains[k].vr].name,
                     fw_repr(b, x), gains[k].nonneg ? " >= 0" : "");
            return 0;
        }
    }
    return 1;
}

fw_status model_exit_initialization(fw_instance *fw, void *state, void *work) {
    char err[256];
    (void)work;
    if (!check_gains((ctl_state *)state, err, sizeof err)) return fw_invalid(fw, err);
    ((ctl_state *)state)->dirty = 1;
    return FW_OK;
}

fw_status model_tune(fw_instance *fw, void *state, void *work) {
    char err[256];
    (void)work;
    if (!check_gains((ctl_state *)state, err, sizeof err)) return fw_tune_rejected(fw, err);
    ((ctl_state *)state)->dirty = 1;
    return FW_OK;
}

static void evaluate(fw_instance *fw, ctl_state *st) {
    double *v = st->values;
    double fb[N_LEGS], act[N_LEGS];
    char b[32];
    int32_t status = 0;
    st->dirty = 0;
    for (int vr = 0; vr < N_INPUTS && !status; vr++)
        if (!isfinite(v[vr])) {
            snprintf(st->message, MESSAGE_LEN, "input %s = %s is not a finite number", sp_variables[vr].name,
                     fw_repr(b, v[vr]));
            status = SP_INVALID_INPUT;
        }
    if (!status) {
        const double kp = v[SP_VR_KP], kd = v[SP_VR_KD], gain = v[SP_VR_FEEDFORWARD_GAIN];
        for (int i = 0; i < N_LEGS; i++) {
            fb[i] = kp * (v[SP_VR_LEG_LENGTH_REF1 + i] - v[SP_VR_LEG_LENGTH1 + i]) +
                    kd * (v[SP_VR_LEG_RATE_REF1 + i] - v[SP_VR_LEG_RATE1 + i]);
            act[i] = gain * v[SP_VR_FEEDFORWARD_FORCE1 + i] + fb[i];
            if (!isfinite(fb[i]) || !isfinite(act[i])) {
                snprintf(st->message, MESSAGE_LEN, "%s = %s from finite inputs (an overflow)",
                         sp_variables[(isfinite(fb[i]) ? SP_VR_ACTUATOR_FORCE1 : SP_VR_FEEDBACK_FORCE1) + i].name,
                         fw_repr(b, isfinite(fb[i]) ? act[i] : fb[i]));
                status = SP_NON_FINITE;
                break;
            }
        }
    }
    v[SP_VR_STATUS] = (double)status;
    if (status) { /* hold the last valid outputs: never a non-finite value with FW_OK */
        if (!st->held)
            fw_notice(fw, "t = %s: the outputs hold their last valid values, status = %d: %s", fw_repr(b, st->time),
                      (int)status, st->message);
        st->held = 1;
        return;
    }
    if (st->held) fw_notice(fw, "t = %s: valid outputs again", fw_repr(b, st->time));
    st->held = 0;
    for (int i = 0; i < N_LEGS; i++) {
        v[SP_VR_FEEDBACK_FORCE1 + i] = fb[i];
        v[SP_VR_ACTUATOR_FORCE1 + i] = act[i];
    }
}

fw_status model_refresh(fw_instance *fw, void *state, void *work, fw_mode mode) {
    ctl_state *st = (ctl_state *)state;
    char err[256];
    (void)work;
    (void)mode;
    if (!st->dirty) return FW_OK;
    /* in initialization mode, with the parameters set so far */
    if (!check_gains(st, err, sizeof err)) return fw_invalid(fw, err);
    evaluate(fw, st);
    return FW_OK;
}

fw_status model_do_step(fw_instance *fw, void *state, void *work, double t, double h) {
    ctl_state *st = (ctl_state *)state;
    (void)work;
    if (!fw_step_ok(fw, t, h, st->last_start, 0)) return FW_ERROR;
    if (st->dirty) evaluate(fw, st); /* the outputs of this step's inputs (a notice if held) */
    st->last_start = t;
    st->time = t + h;
    return FW_OK;
}

int model_restore(const void *state, void *work, fw_mode mode, char *why, size_t why_len) {
    const ctl_state *st = (const ctl_state *)state;
    char b[32];
    (void)work;
    if (!isfinite(st->time) || isnan(st->last_start) || st->last_start == INFINITY || (st->dirty & ~1) ||
        (st->held & ~1) || memchr(st->message, '\0', MESSAGE_LEN) == NULL) {
        snprintf(why, why_len, "inconsistent time or flags");
        return 1;
    }
    for (int vr = SP_VR_ACTUATOR_FORCE1; vr < SP_VR_STATUS; vr++)
        if (!isfinite(st->values[vr])) {
            snprintf(why, why_len, "output %s = %s is not a finite number", sp_variables[vr].name,
                     fw_repr(b, st->values[vr]));
            return 1;
        }
    {
        double s = st->values[SP_VR_STATUS];
        if (!(s == 0.0 || s == SP_INVALID_INPUT || s == SP_NON_FINITE)) {
            snprintf(why, why_len, "status = %s is not a status of this FMU", fw_repr(b, s));
            return 1;
        }
    }
    if (mode == FW_STEPPING || mode == FW_TERMINATED) {
        char err[256];
        if (!check_gains(st, err, sizeof err)) {
            snprintf(why, why_len, "%s", err);
            return 1;
        }
    }
    return 0;
}

FW_MODEL_WITHOUT_DIRECTIONAL_DERIVATIVE
