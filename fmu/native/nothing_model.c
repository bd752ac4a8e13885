/*
 * nothing_model.c: a model that computes nothing, for benchmarks/bench_fmu.py.  Built with the
 * same framework (fmu_framework.c) and variables (sp_variables.h) as the StewartPlatform FMU, it
 * measures what the FMI calls themselves cost, so the real model's step can be compared with it.
 */
#define SP_DEFINE_VARIABLE_TABLE /* this file defines sp_variables[] (sp_variables.h) */
#include <math.h>
#include <string.h>

#include "fmu_model.h"
#include "sp_variables.h"

typedef struct {
    double values[SP_N_VARIABLES]; /* by value reference (fmu_model.h) */
    double time;
} nothing_state;

const size_t model_state_size = sizeof(nothing_state);
const size_t model_work_size = 1;

void model_start(void *state, void *work) {
    nothing_state *st = (nothing_state *)state;
    (void)work;
    memset(st, 0, sizeof *st);
    for (int vr = 0; vr < SP_N_VARIABLES; vr++) st->values[vr] = sp_variables[vr].start;
}

void model_setup(void *state, double start_time) { ((nothing_state *)state)->time = start_time; }

double model_time(const void *state) { return ((const nothing_state *)state)->time; }

void model_set(void *state, void *work, fw_vr vr, double value) {
    (void)work;
    ((nothing_state *)state)->values[vr] = value;
}

fw_status model_refresh(fw_instance *fw, void *state, void *work, fw_mode mode) {
    (void)fw; (void)state; (void)work; (void)mode;
    return FW_OK;
}

fw_status model_exit_initialization(fw_instance *fw, void *state, void *work) {
    (void)fw; (void)state; (void)work;
    return FW_OK;
}

fw_status model_tune(fw_instance *fw, void *state, void *work) {
    (void)fw; (void)state; (void)work;
    return FW_OK;
}

fw_status model_do_step(fw_instance *fw, void *state, void *work, double t, double h) {
    (void)fw; (void)work;
    ((nothing_state *)state)->time = t + h;
    return FW_OK;
}

int model_restore(const void *state, void *work, fw_mode mode, char *why, size_t why_len) {
    (void)state; (void)work; (void)mode; (void)why; (void)why_len;
    return 0;
}

fw_status model_directional_derivative(fw_instance *fw, void *state, void *work, fw_mode mode,
                                        const fw_vr unknown[], size_t n_unknown,
                                        const fw_vr known[], size_t n_known, const double dv_known[],
                                        double dv_unknown[]) {
    (void)fw; (void)state; (void)work; (void)mode; (void)unknown; (void)known; (void)n_known; (void)dv_known;
    for (size_t k = 0; k < n_unknown; k++) dv_unknown[k] = 0.0; /* nothing computed depends on anything */
    return FW_OK;
}
