/*
 * fmu_model.h: the contract between an FMI framework (fmu_framework.c for FMI 2.0,
 * fmu_framework3.c for FMI 3.0) and a model file (stewart_model.c, or nothing_model.c for the
 * benchmark's do-nothing FMU).  It names no FMI version: its status codes and value references are
 * its own (fw_status, fw_vr), which each framework maps onto its FMI version's.
 *
 * The framework owns everything FMI: the instance and its state machine, argument and
 * value-reference checks against sp_variables.h, logging with categories, and FMU states
 * (get/set/serialize/deserialize with a versioned, checksummed byte format).  The model owns the
 * values of the variables and what they mean: evaluation, stepping, parameter validation.
 * Value references here are the model's scalar indices (sp_variables.h, the FMI 2.0 value
 * references); the FMI 3.0 framework maps its array variables onto them (sp_arrays.h).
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

#include "sp_variables.h"

/* The status of a call, with the meanings FMI 2.0 and FMI 3.0 give their OK, Warning, Discard,
 * Error and Fatal (the same codes in both: fmi2Status and fmi3Status 0..4). */
typedef enum { FW_OK = 0, FW_WARNING = 1, FW_DISCARD = 2, FW_ERROR = 3, FW_FATAL = 4 } fw_status;

/* A scalar variable's index in sp_variables[] (its FMI 2.0 value reference). */
typedef unsigned int fw_vr;

/* Instance states of the co-simulation state machine (as far as this FMU distinguishes them; FMI
 * 3.0's are the same for an FMU without event mode and clocks).  FW_INVALID: ExitInitializationMode
 * rejected the parameters (the spec's "error" state: only gets, Terminate, Reset, FMU states and
 * FreeInstance are allowed). */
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

/* Log a message (printf-style).  Messages with status >= FW_WARNING explain a non-OK return value
 * and always reach the host's logger; others only with logging on and their category enabled.
 * The category follows from the status (logStatusWarning, ...) unless `category` is given
 * (e.g. "logEvents").  Formats into a fixed buffer: no allocation, no leak. */
void fw_log(const fw_instance *fw, fw_status status, const char *category, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;

/* A notice: a message with status FW_OK in category logStatusWarning that reaches the logger also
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

/* "fmi2" or "fmi3": the prefix of the FMI functions this framework exports, for messages that name
 * the call ("fmi3GetDirectionalDerivative at t = ..."). */
const char *fw_prefix(const fw_instance *fw);

/* The local path of the file `file` in the FMU's resources folder (fmuResourceLocation of
 * fmi2Instantiate, resourcePath of fmi3InstantiateCoSimulation) into buf[n]; NULL if the host gave
 * no (local) resource location.  For a model that reads a resource (the pose source's table). */
const char *fw_resource_path(const fw_instance *fw, const char *file, char *buf, size_t n);

/* ---- helpers for what every model does alike (fw_common.c) ---- */

/* values[SP_N_VARIABLES] (by value reference): every variable's start value (sp_variables.h), and
 * `output` for the outputs, which have no value before the model's first evaluation. */
void fw_start_values(double values[], double output);

/* A doStep's communicationStepSize h must be a finite number > 0: 1, else 0 and an error naming h. */
int fw_step_size_ok(const fw_instance *fw, double h);

/* A doStep of a model whose communication points only go forward: h as fw_step_size_ok, then t
 * finite and not before last_start (the last accepted communication point, -inf before the first
 * step), and not `bad` (the model's own reason to refuse t).  1, else 0 and an error naming them. */
int fw_step_ok(const fw_instance *fw, double t, double h, double last_start, int bad);

/* model_tune's refusal: an error saying the parameters keep their values, and why (err); FW_ERROR. */
fw_status fw_tune_rejected(const fw_instance *fw, const char *err);

/* The model's refusal of its parameters or inputs (err, naming the value) as an error; FW_ERROR. */
fw_status fw_invalid(const fw_instance *fw, const char *err);

/* sk_model_init's refusal (kernel_err, and `bad`: the index of the parameter it names) as a message
 * into err[n]: "<kernel_err> [parameter <name> = <value>]" when that parameter is one of the n_named
 * variables from value reference `first` (values: the model's values by value reference). */
void fw_kernel_error(char *err, size_t n, const char *kernel_err, int bad, fw_vr first, int n_named,
                     const double *values);

/* Defines model_directional_derivative for a model without one (providesDirectionalDerivative =
 * false): FW_ERROR, with a message naming the call. */
fw_status fw_no_directional_derivative(const fw_instance *fw);
#define FW_MODEL_WITHOUT_DIRECTIONAL_DERIVATIVE                                                                     \
    fw_status model_directional_derivative(fw_instance *fw, void *state, void *work, fw_mode mode,                  \
                                            const fw_vr unknown[], size_t n_unknown, const fw_vr known[],            \
                                            size_t n_known, const double dv_known[], double dv_unknown[]) {          \
        (void)state; (void)work; (void)mode; (void)unknown; (void)n_unknown; (void)known; (void)n_known;           \
        (void)dv_known; (void)dv_unknown;                                                                           \
        return fw_no_directional_derivative(fw);                                                                    \
    }

/* ---- provided by the model file ---- */

extern const size_t model_state_size; /* bytes of the serialized per-instance state */
extern const size_t model_work_size;  /* bytes of the derived per-instance data */

/* Put start values into every variable; time 0; no valid outputs yet. */
void model_start(void *state, void *work);

/* SetupExperiment (FMI 2.0) or EnterInitializationMode (FMI 3.0): the start time [s]. */
void model_setup(void *state, double start_time);

/* Store one value that the framework has checked to be settable now (type, causality, mode).
 * Integer/Boolean values arrive as exact doubles. */
void model_set(void *state, void *work, fw_vr vr, double value);

/* Make the outputs current for a get of outputs (lazy evaluation after input changes), in
 * initialization, stepping or terminated mode.  FW_OK, also when the evaluation gives no valid
 * outputs (the outputs then hold finite values and `status` says why: FMI 2.0 allows FW_DISCARD in
 * Co-Simulation only from fmi2DoStep, the setters and the status getters); FW_ERROR when there is
 * no model to evaluate (invalid parameters in initialization mode). */
fw_status model_refresh(fw_instance *fw, void *state, void *work, fw_mode mode);

/* fmi2ExitInitializationMode: validate the parameters and build derived data; FW_OK or FW_ERROR
 * (with a message naming the parameter and its value). */
fw_status model_exit_initialization(fw_instance *fw, void *state, void *work);

/* Tunable parameters were set while stepping (into a copy of the state, after model_set): validate
 * the parameters and rebuild `work`.  FW_OK, or FW_ERROR with a message naming the parameter and
 * its value (the framework then keeps the state from before the call). */
fw_status model_tune(fw_instance *fw, void *state, void *work);

/* fmi2DoStep in FW_STEPPING: check the communication point, evaluate, advance time. */
fw_status model_do_step(fw_instance *fw, void *state, void *work, double t, double h);

/* Only for a model whose sp_variables.h defines SP_MAX_INPUT_DERIVATIVE_ORDER (it interpolates its inputs,
 * canInterpolateInputs; the FMI 2.0 framework then implements fmi2SetRealInputDerivatives): store the
 * derivative of order 1..SP_MAX_INPUT_DERIVATIVE_ORDER of Real input `vr` at the current communication
 * point, checked by the framework (a Real input, the order in range, the value finite), for the next step. */
void model_set_input_derivative(void *state, fw_vr vr, int order, double value);

/* The current communication point [s] (fmi2LastSuccessfulTime). */
double model_time(const void *state);

/* Check a restored `state` (bytes from an FMU state, already size- and checksum-checked) for
 * consistency with `mode` and rebuild `work` from it.  Returns 0 if usable; otherwise 1 and a
 * reason in why[why_len].  Must not touch anything but `state` and `work`. */
int model_restore(const void *state, void *work, fw_mode mode, char *why, size_t why_len);

/* fmi2GetDirectionalDerivative in initialization, stepping or terminated mode, after the framework
 * checked the arguments (every unknown[k] a Real output, every known[j] a Real input, the arrays
 * non-NULL, n_unknown > 0): evaluate at the current inputs and parameters as a get of outputs would
 * (model_refresh) and set dv_unknown = J dv_known, J = d unknown / d known.  FW_OK with
 * dv_unknown = 0 and a logStatusWarning message when the evaluation has no valid outputs (the held
 * outputs do not depend on the inputs); FW_ERROR, with a message, when there is no model to
 * evaluate or a derivative is not finite (never FW_OK with a non-finite dv_unknown). */
fw_status model_directional_derivative(fw_instance *fw, void *state, void *work, fw_mode mode,
                                        const fw_vr unknown[], size_t n_unknown,
                                        const fw_vr known[], size_t n_known, const double dv_known[],
                                        double dv_unknown[]);

#endif /* FMU_MODEL_H */
