/*
 * fmu_model.h: the contract between the FMI 2.0 framework (fmu_framework.c) and a model file
 * (stewart_model.c, or nothing_model.c for the benchmark's do-nothing FMU).
 *
 * The framework owns everything FMI: the instance and its state machine, argument and
 * value-reference checks against sp_variables.h, logging with categories, and FMU states
 * (get/set/serialize/deserialize with a versioned, checksummed byte format).  The model owns the
 * values of the variables and what they mean: evaluation, stepping, parameter validation.
 *
 * A model keeps two blocks of memory that the framework allocates per instance:
 *   state: plain data (no pointers), starting with `double values[SP_N_VARIABLES]` indexed by value
 *          reference (Integer and Boolean values stored as exact doubles).  An FMU state is a byte
 *          copy of it, so it must hold everything that determines future outputs.
 *   work:  data derived from the state (e.g. the kernel's sk_model), rebuilt by model_restore.
 * No global mutable state anywhere: many instances may live in one process and in threads.
 */
#ifndef FMU_MODEL_H
#define FMU_MODEL_H

#include <stddef.h>

#include "fmi2Functions.h"
#include "sp_variables.h"

/* Instance states of the FMI 2.0 co-simulation state machine (as far as this FMU distinguishes
 * them).  FW_INVALID: fmi2ExitInitializationMode rejected the parameters (the spec's "error"
 * state: only gets, fmi2Terminate, fmi2Reset, FMU states and fmi2FreeInstance are allowed). */
typedef enum {
    FW_INSTANTIATED = 0,
    FW_INITIALIZATION = 1,
    FW_STEPPING = 2,
    FW_TERMINATED = 3,
    FW_INVALID = 4
} fw_mode;
#define FW_N_MODES 5

typedef struct fw_instance fw_instance;

/* ---- services of the framework for the model ---- */

/* Log a message (printf-style).  Messages with status >= fmi2Warning explain a non-OK return value
 * and always reach the host's logger; others only with logging on and their category enabled.
 * The category follows from the status (logStatusWarning, ...) unless `category` is given
 * (e.g. "logEvents").  Formats into a fixed buffer: no allocation, no leak. */
void fw_log(const fw_instance *fw, fmi2Status status, const char *category, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;

/* A notice: a message with status fmi2OK in category logStatusWarning that reaches the logger also
 * with logging off (unless the host switched that category off with fmi2SetDebugLogging), for what
 * a user must see although the call succeeds: the start and the end of a run of held steps. */
void fw_notice(const fw_instance *fw, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

/* The shortest text that reads back as the same double, as Python's repr prints it ("0.01",
 * "-1.0", "1e-05", "nan", "inf"), so both builds name values alike.  buf: >= 32 chars. */
const char *fw_repr(char *buf, double x);

/* ---- provided by the model file ---- */

extern const size_t model_state_size; /* bytes of the serialized per-instance state */
extern const size_t model_work_size;  /* bytes of the derived per-instance data */

/* Put start values into every variable; time 0; no valid outputs yet. */
void model_start(void *state, void *work);

/* fmi2SetupExperiment: the start time [s]. */
void model_setup(void *state, double start_time);

/* Store one value that the framework has checked to be settable now (type, causality, mode).
 * Integer/Boolean values arrive as exact doubles. */
void model_set(void *state, void *work, fmi2ValueReference vr, double value);

/* Make the outputs current for a get of outputs (lazy evaluation after input changes), in
 * initialization, stepping or terminated mode.  fmi2OK, also when the evaluation gives no valid
 * outputs (the outputs then hold finite values and `status` says why: FMI 2.0 allows fmi2Discard in
 * Co-Simulation only from fmi2DoStep, the setters and the status getters); fmi2Error when there is
 * no model to evaluate (invalid parameters in initialization mode). */
fmi2Status model_refresh(fw_instance *fw, void *state, void *work, fw_mode mode);

/* fmi2ExitInitializationMode: validate the parameters and build derived data; fmi2OK or fmi2Error
 * (with a message naming the parameter and its value). */
fmi2Status model_exit_initialization(fw_instance *fw, void *state, void *work);

/* Tunable parameters were set while stepping (into a copy of the state, after model_set): validate
 * the parameters and rebuild `work`.  fmi2OK, or fmi2Error with a message naming the parameter and
 * its value (the framework then keeps the state from before the call). */
fmi2Status model_tune(fw_instance *fw, void *state, void *work);

/* fmi2DoStep in FW_STEPPING: check the communication point, evaluate, advance time. */
fmi2Status model_do_step(fw_instance *fw, void *state, void *work, double t, double h);

/* The current communication point [s] (fmi2LastSuccessfulTime). */
double model_time(const void *state);

/* Check a restored `state` (bytes from an FMU state, already size- and checksum-checked) for
 * consistency with `mode` and rebuild `work` from it.  Returns 0 if usable; otherwise 1 and a
 * reason in why[why_len].  Must not touch anything but `state` and `work`. */
int model_restore(const void *state, void *work, fw_mode mode, char *why, size_t why_len);

/* fmi2GetDirectionalDerivative in initialization, stepping or terminated mode, after the framework
 * checked the arguments (every unknown[k] a Real output, every known[j] a Real input, the arrays
 * non-NULL, n_unknown > 0): evaluate at the current inputs and parameters as a get of outputs would
 * (model_refresh) and set dv_unknown = J dv_known, J = d unknown / d known.  fmi2OK with
 * dv_unknown = 0 and a logStatusWarning message when the evaluation has no valid outputs (the held
 * outputs do not depend on the inputs); fmi2Error, with a message, when there is no model to
 * evaluate or a derivative is not finite (never fmi2OK with a non-finite dv_unknown). */
fmi2Status model_directional_derivative(fw_instance *fw, void *state, void *work, fw_mode mode,
                                        const fmi2ValueReference unknown[], size_t n_unknown,
                                        const fmi2ValueReference known[], size_t n_known, const double dv_known[],
                                        double dv_unknown[]);

#endif /* FMU_MODEL_H */
