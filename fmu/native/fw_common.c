/*
 * fw_common.c: the core of both FMI frameworks (fmu_framework.c for FMI 2.0, fmu_framework3.c for
 * FMI 3.0), in what names no FMI version: the instance and its state machine, logging with
 * categories, the checks and the tuning transaction of a set, FMU states (their byte format,
 * fw_state_*, with its FNV-1a 64 checksum, and the Get/Set/Serialize calls), Python-style number
 * text for messages (fw_repr, a service for the model too, fmu_model.h), and the joining of a
 * resource folder and a file name into a local path (fw_join_resource).  A framework converts its
 * FMI version's types and calls these (fw_common.h); what differs, it says in its fw_version.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_model.h"
#include "fw_common.h"

const char *fw_repr(char *buf, double x) {
    if (isnan(x)) return strcpy(buf, "nan");
    if (isinf(x)) return strcpy(buf, x > 0 ? "inf" : "-inf");
    if (x == 0.0) return strcpy(buf, signbit(x) ? "-0.0" : "0.0");
    char digits[40];
    int prec = 1;
    for (; prec < 17; prec++) { /* shortest %.Ne that reads back exactly */
        snprintf(digits, sizeof digits, "%.*e", prec - 1, x);
        if (strtod(digits, NULL) == x) break;
    }
    snprintf(digits, sizeof digits, "%.*e", prec - 1, x);
    /* digits = [-]d[.ddd]e[+-]XX: split into sign, mantissa digits and exponent */
    const char *p = digits;
    int neg = (*p == '-');
    if (neg) p++;
    char mant[24];
    int nm = 0;
    for (; *p && *p != 'e'; p++)
        if (*p != '.') mant[nm++] = *p;
    mant[nm] = '\0';
    int exp10 = atoi(p + 1);
    char *o = buf;
    if (neg) *o++ = '-';
    if (exp10 < -4 || exp10 >= 16) { /* Python's repr switches to exponent notation here */
        *o++ = mant[0];
        if (nm > 1) { *o++ = '.'; memcpy(o, mant + 1, (size_t)(nm - 1)); o += nm - 1; }
        sprintf(o, "e%c%02d", exp10 < 0 ? '-' : '+', exp10 < 0 ? -exp10 : exp10);
    } else if (exp10 < 0) {
        *o++ = '0'; *o++ = '.';
        for (int i = 0; i < -exp10 - 1; i++) *o++ = '0';
        memcpy(o, mant, (size_t)nm); o += nm;
        *o = '\0';
    } else {
        int int_digits = exp10 + 1;
        for (int i = 0; i < int_digits; i++) *o++ = i < nm ? mant[i] : '0';
        *o++ = '.';
        if (nm > int_digits) { memcpy(o, mant + int_digits, (size_t)(nm - int_digits)); o += nm - int_digits; }
        else *o++ = '0';
        *o = '\0';
    }
    return buf;
}

uint64_t fw_fnv1a64(const unsigned char *p, size_t n) {
    uint64_t h = 0xcbf29ce484222325ull; /* FNV-1a 64 offset basis */
    for (size_t i = 0; i < n; i++) {
        h ^= p[i];
        h *= 0x100000001b3ull; /* FNV-1a 64 prime */
    }
    return h;
}

static int hex_digit(char c) {
    return c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1;
}

const char *fw_join_resource(const char *location, int is_uri, const char *file, char *buf, size_t n) {
    size_t j = 0;
    const char *p = location;
    if (!location || !*location || !file || n == 0) return NULL;
    if (is_uri) { /* FMI 2.0: a file URI, "file:///C:/x/resources", "file:/x/resources", "file://localhost/x" */
        if (strncmp(p, "file:", 5) != 0) return NULL;
        p += 5;
        if (strncmp(p, "//", 2) == 0) {
            p += 2;
            if (strncmp(p, "localhost/", 10) == 0) p += 9;
            else if (*p != '/') return NULL; /* another host: not a local file */
        }
        if (p[0] == '/' && p[1] && p[2] == ':') p++; /* "/C:/..." -> "C:/..." */
    }
    for (; *p && j + 1 < n; p++) {
        int hi, lo;
        if (is_uri && *p == '%' && (hi = hex_digit(p[1])) >= 0 && (lo = hex_digit(p[2])) >= 0) {
            buf[j++] = (char)(hi * 16 + lo);
            p += 2;
        } else {
            buf[j++] = *p;
        }
    }
    if (j > 0 && buf[j - 1] != '/' && buf[j - 1] != '\\' && j + 1 < n) buf[j++] = '/';
    if (j + strlen(file) + 1 > n) return NULL;
    strcpy(buf + j, file);
    return buf;
}

/* ------------------------------------------------------------------ FMU states */

#define FW_STATE_ID_FIELD 40u
#define FW_STATE_BOM 0x01020304u

size_t fw_state_bytes(size_t state_size) { return FW_STATE_HEADER_SIZE + state_size + 8u; }

void fw_state_write(const fw_state_format *f, int mode, const void *state, size_t state_size, unsigned char *buf) {
    size_t n = fw_state_bytes(state_size), id_len = strlen(f->id);
    memset(buf, 0, FW_STATE_HEADER_SIZE);
    memcpy(buf, f->magic, strlen(f->magic) + 1);
    uint32_t version = f->version, bom = FW_STATE_BOM;
    uint64_t size = n;
    int32_t mode32 = (int32_t)mode;
    memcpy(buf + 8, &version, 4);
    memcpy(buf + 12, &bom, 4);
    memcpy(buf + 16, &size, 8);
    memcpy(buf + 24, f->id, id_len < FW_STATE_ID_FIELD ? id_len : FW_STATE_ID_FIELD - 1);
    memcpy(buf + 64, &mode32, 4);
    memcpy(buf + FW_STATE_HEADER_SIZE, state, state_size);
    uint64_t sum = fw_fnv1a64(buf, n - 8);
    memcpy(buf + n - 8, &sum, 8);
}

int fw_state_read(const fw_state_format *f, const unsigned char *buf, size_t size, int n_modes, void *scratch,
                  size_t state_size, int *mode, char *why, size_t why_len) {
    size_t n = fw_state_bytes(state_size);
    if (!buf) {
        snprintf(why, why_len, "the state is NULL");
        return 1;
    }
    if (size < FW_STATE_HEADER_SIZE) {
        snprintf(why, why_len, "%zu bytes is shorter than the %u-byte header", size, FW_STATE_HEADER_SIZE);
        return 1;
    }
    if (memcmp(buf, f->magic, strlen(f->magic) + 1) != 0) {
        snprintf(why, why_len, "not %s (bad magic)", f->what);
        return 1;
    }
    uint32_t version, bom;
    uint64_t stored_size, sum;
    int32_t mode32;
    char id[FW_STATE_ID_FIELD + 1] = {0};
    memcpy(&version, buf + 8, 4);
    memcpy(&bom, buf + 12, 4);
    memcpy(&stored_size, buf + 16, 8);
    memcpy(id, buf + 24, FW_STATE_ID_FIELD);
    memcpy(&mode32, buf + 64, 4);
    if (version != f->version)
        snprintf(why, why_len, "format version %u, this FMU reads version %u", version, f->version);
    else if (bom != FW_STATE_BOM) snprintf(why, why_len, "written on a machine with another byte order");
    else if (stored_size != n || size != n)
        snprintf(why, why_len, "size %zu (header says %llu), expected %zu", size, (unsigned long long)stored_size, n);
    else if (strcmp(id, f->id) != 0)
        snprintf(why, why_len, "written by another FMU (%s %.40s, this FMU is %s)", f->id_name, id, f->id);
    else if (memcpy(&sum, buf + n - 8, 8), sum != fw_fnv1a64(buf, n - 8))
        snprintf(why, why_len, "checksum mismatch (corrupted bytes)");
    else if (mode32 < 0 || mode32 >= n_modes) snprintf(why, why_len, "invalid instance state %d", (int)mode32);
    else {
        memcpy(scratch, buf + FW_STATE_HEADER_SIZE, state_size);
        *mode = (int)mode32;
        return 0;
    }
    return 1;
}

/* ------------------------------------------------------------------ logging */

static const char *const category_names[FW_N_CATEGORIES] = {
    "logStatusError", "logStatusDiscard", "logStatusWarning", "logStatusFatal", "logEvents", "logCalls"};

static int status_category(fw_status status) {
    switch (status) {
    case FW_WARNING: return FW_CAT_WARNING;
    case FW_DISCARD: return FW_CAT_DISCARD;
    case FW_ERROR: return FW_CAT_ERROR;
    case FW_FATAL: return FW_CAT_FATAL;
    default: return FW_CAT_EVENTS;
    }
}

static void vlog(const fw_instance *fw, fw_status status, int category, int notice, const char *fmt, va_list ap) {
    if (!fw || !fw->has_logger) return;
    if (notice ? !fw->category_on[category]
               : status < FW_WARNING && !(fw->logging_on && fw->category_on[category]))
        return;
    char text[FW_MESSAGE_LEN];
    vsnprintf(text, sizeof text, fmt, ap);
    fw->version->emit(fw, status, category_names[category], text);
}

void fw_log(const fw_instance *fw, fw_status status, const char *category, const char *fmt, ...) {
    int cat = status_category(status);
    if (category)
        for (int i = 0; i < FW_N_CATEGORIES; i++)
            if (strcmp(category, category_names[i]) == 0) cat = i;
    va_list ap;
    va_start(ap, fmt);
    vlog(fw, status, cat, 0, fmt, ap);
    va_end(ap);
}

void fw_notice(const fw_instance *fw, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(fw, FW_OK, FW_CAT_WARNING, 1, fmt, ap);
    va_end(ap);
}

const char *fw_prefix(const fw_instance *fw) { return fw->version->prefix; }

const char *fw_resource_path(const fw_instance *fw, const char *file, char *buf, size_t n) {
    return fw_join_resource(fw->resources, fw->version->resource_is_uri, file, buf, n);
}

/* ------------------------------------------------------------------ instance and state machine */

static size_t round_up(size_t n) { return (n + 15u) & ~(size_t)15u; }

size_t fw_instance_bytes(size_t head_size) {
    return round_up(head_size) + 2 * (round_up(model_state_size) + round_up(model_work_size));
}

void fw_instance_init(fw_instance *fw, size_t head_size, const fw_version *version, const char *name,
                      const char *resources, int has_logger, int logging_on) {
    size_t a = round_up(head_size), s = round_up(model_state_size), w = round_up(model_work_size);
    unsigned char *mem = (unsigned char *)fw;
    memset(mem, 0, fw_instance_bytes(head_size));
    fw->magic = version->magic;
    fw->version = version;
    snprintf(fw->name, sizeof fw->name, "%s", name ? name : "");
    if (resources && strlen(resources) < sizeof fw->resources) strcpy(fw->resources, resources);
    fw->has_logger = has_logger;
    fw->logging_on = logging_on ? 1 : 0;
    memset(fw->category_on, 1, sizeof fw->category_on);
    fw->state = mem + a;
    fw->work = mem + a + s;
    fw->scratch_state = mem + a + s + w;
    fw->scratch_work = mem + a + 2 * s + w;
    fw->mode = FW_INSTANTIATED;
    model_start(fw->state, fw->work);
}

static fw_instance *alive(const fw_version *version, void *instance) {
    fw_instance *fw = (fw_instance *)instance;
    return fw && fw->magic == version->magic ? fw : NULL;
}

void fw_instance_free(const fw_version *version, void *instance) {
    fw_instance *fw = alive(version, instance);
    if (!fw) return;
    fw->magic = 0;
    version->release(fw, fw);
}

fw_instance *fw_enter(const fw_version *version, void *instance, const char *call, unsigned allowed) {
    fw_instance *fw = alive(version, instance);
    if (!fw) return NULL;
    const char *const *names = version->mode_names;
    fw_log(fw, FW_OK, "logCalls", "%s (instance state '%s')", call, names[fw->mode]);
    if (!(allowed & FW_M(fw->mode))) {
        fw_log(fw, FW_ERROR, NULL, "%s called in state '%s': not allowed there%s%s%s", call, names[fw->mode],
               fw->mode == FW_INVALID ? " (the parameters are invalid; " : "",
               fw->mode == FW_INVALID ? version->prefix : "", fw->mode == FW_INVALID ? "Reset to start over)" : "");
        return NULL;
    }
    return fw;
}

fw_instance *fw_enter_step(const fw_version *version, void *instance, const char *call, double t, double h) {
    fw_instance *fw = alive(version, instance);
    if (!fw) return NULL;
    fw_log(fw, FW_OK, "logCalls", "%s (instance state '%s')", call, version->mode_names[fw->mode]);
    if (fw->mode != FW_STEPPING) {
        char b1[32], b2[32], why[160];
        if (fw->mode == FW_INVALID) snprintf(why, sizeof why, "the parameters are invalid");
        else if (fw->mode == FW_TERMINATED)
            snprintf(why, sizeof why, "the FMU is in state 'terminated'; call %sReset first", version->prefix);
        else snprintf(why, sizeof why, "the FMU is not initialized; call %s first", version->exit_initialization);
        fw_log(fw, FW_ERROR, NULL, "doStep(currentCommunicationPoint=%s, communicationStepSize=%s) rejected: %s",
               fw_repr(b1, t), fw_repr(b2, h), why);
        return NULL;
    }
    return fw;
}

void fw_set_mode(fw_instance *fw, fw_mode mode) {
    if (fw->mode != mode)
        fw_log(fw, FW_OK, "logEvents", "state '%s' -> '%s'", fw->version->mode_names[fw->mode],
               fw->version->mode_names[mode]);
    fw->mode = mode;
}

fw_status fw_refuse(fw_instance *fw, const char *call, const char *why) {
    fw_log(fw, FW_ERROR, NULL, "%s: %s", call, why);
    return FW_ERROR;
}

/* ------------------------------------------------------------------ life cycle */

fw_status fw_set_debug_logging(fw_instance *fw, const char *call, int logging_on, size_t n_categories,
                               const char *const categories[]) {
    fw->logging_on = logging_on ? 1 : 0;
    if (n_categories == 0) {
        memset(fw->category_on, 1, sizeof fw->category_on);
        return FW_OK;
    }
    if (!categories) {
        fw_log(fw, FW_ERROR, NULL, "%s: nCategories = %zu but categories is NULL", call, n_categories);
        return FW_ERROR;
    }
    unsigned char on[FW_N_CATEGORIES] = {0};
    for (size_t i = 0; i < n_categories; i++) {
        int found = -1;
        for (int k = 0; k < FW_N_CATEGORIES; k++)
            if (categories[i] && strcmp(categories[i], category_names[k]) == 0) found = k;
        if (found < 0) {
            fw_log(fw, FW_ERROR, NULL, "%s: unknown log category '%s'", call, categories[i] ? categories[i] : "(null)");
            return FW_ERROR;
        }
        on[found] = 1;
    }
    memcpy(fw->category_on, on, sizeof on);
    return FW_OK;
}

fw_status fw_setup(fw_instance *fw, const char *call, double start_time) {
    if (!isfinite(start_time)) {
        char b[32];
        fw_log(fw, FW_ERROR, NULL, "%s: startTime = %s must be finite", call, fw_repr(b, start_time));
        return FW_ERROR;
    }
    model_setup(fw->state, start_time);
    return FW_OK;
}

fw_status fw_exit_initialization(fw_instance *fw) {
    fw_status st = model_exit_initialization(fw, fw->state, fw->work);
    fw_set_mode(fw, st <= FW_WARNING ? FW_STEPPING : FW_INVALID); /* no event mode: straight to stepping */
    return st;
}

fw_status fw_reset(fw_instance *fw) {
    model_start(fw->state, fw->work);
    fw_set_mode(fw, FW_INSTANTIATED);
    return FW_OK;
}

/* ------------------------------------------------------------------ get / set */

fw_status fw_refresh_outputs(fw_instance *fw, const char *call, int any_output) {
    if (!any_output) return FW_OK;
    if (fw->mode == FW_INVALID) {
        /* no model to evaluate: an output would be NaN or stale, never returned as OK */
        fw_log(fw, FW_ERROR, NULL, "%s: outputs are not available, the parameters are invalid (%sReset to start "
               "over)", call, fw->version->prefix);
        return FW_ERROR;
    }
    return model_refresh(fw, fw->state, fw->work, fw->mode);
}

int fw_settable(fw_instance *fw, const char *call, fw_vr vr, const char *name, double value, int *any_parameter) {
    const sp_variable *v = &sp_variables[vr];
    char b[32];
    if (v->causality == SP_OUTPUT) {
        fw_log(fw, FW_ERROR, NULL, "%s: cannot set output %s", call, name);
        return 0;
    }
    if (v->causality == SP_PARAMETER && fw->mode == FW_STEPPING) {
        if (!v->tunable) {
            fw_log(fw, FW_ERROR, NULL, "%s: cannot set parameter %s = %s %s (variability fixed; only tunable "
                   "parameters may change during a run)", call, v->name, fw_repr(b, value), fw->version->in_stepping);
            return 0;
        }
        *any_parameter = 1;
    }
    return 1;
}

fw_status fw_store(fw_instance *fw, int any_parameter, void (*store)(void *state, void *work, const void *values),
                   const void *values) {
    if (!any_parameter) {
        store(fw->state, fw->work, values);
        return FW_OK;
    }
    memcpy(fw->scratch_state, fw->state, model_state_size);
    memcpy(fw->scratch_work, fw->work, model_work_size);
    store(fw->scratch_state, fw->scratch_work, values);
    if (model_tune(fw, fw->scratch_state, fw->scratch_work) != FW_OK) return FW_ERROR;
    memcpy(fw->state, fw->scratch_state, model_state_size);
    memcpy(fw->work, fw->scratch_work, model_work_size);
    return FW_OK;
}

/* ------------------------------------------------------------------ FMU state calls */

static size_t state_bytes(void) { return fw_state_bytes(model_state_size); }

/* a state this FMU wrote (its magic), for the calls that take one to overwrite or copy */
static int is_own_state(const fw_instance *fw, const void *state) {
    const char *magic = fw->version->state_format->magic;
    return memcmp(state, magic, strlen(magic) + 1) == 0;
}

/* Validate serialized bytes into the scratch state (the format's checks, then the model's); 0 and
 * the mode if usable, else an error message naming the problem and 1.  The live state is not touched. */
static int check_state(fw_instance *fw, const char *call, const unsigned char *buf, size_t size, fw_mode *mode_out) {
    char why[256];
    int mode;
    if (fw_state_read(fw->version->state_format, buf, size, FW_N_MODES, fw->scratch_state, model_state_size, &mode,
                      why, sizeof why) == 0 &&
        model_restore(fw->scratch_state, fw->scratch_work, (fw_mode)mode, why, sizeof why) == 0) {
        *mode_out = (fw_mode)mode;
        return 0;
    }
    fw_log(fw, FW_ERROR, NULL, "%s: rejected FMU state: %s; the instance is unchanged", call, why);
    return 1;
}

fw_status fw_get_state(fw_instance *fw, const char *call, void **state) {
    const char *arg = fw->version->state_arg;
    if (!state) {
        fw_log(fw, FW_ERROR, NULL, "%s: %s is NULL", call, arg);
        return FW_ERROR;
    }
    unsigned char *buf = (unsigned char *)*state;
    if (buf && !is_own_state(fw, buf)) {
        fw_log(fw, FW_ERROR, NULL, "%s: *%s is not NULL and not a state of this FMU", call, arg);
        return FW_ERROR;
    }
    if (!buf && !(buf = fw->version->alloc(fw, state_bytes()))) {
        fw_log(fw, FW_ERROR, NULL, "%s: out of memory", call);
        return FW_ERROR;
    }
    fw_state_write(fw->version->state_format, (int)fw->mode, fw->state, model_state_size, buf);
    *state = buf;
    return FW_OK;
}

fw_status fw_set_state(fw_instance *fw, const char *call, const void *state) {
    fw_mode mode;
    if (check_state(fw, call, (const unsigned char *)state, state ? state_bytes() : 0, &mode)) return FW_ERROR;
    memcpy(fw->state, fw->scratch_state, model_state_size);
    memcpy(fw->work, fw->scratch_work, model_work_size);
    fw_set_mode(fw, mode);
    return FW_OK;
}

fw_status fw_free_state(fw_instance *fw, void **state) {
    if (!state || !*state) return FW_OK;
    memset(*state, 0, FW_STATE_HEADER_SIZE); /* a freed state can no longer pass as valid */
    fw->version->release(fw, *state);
    *state = NULL;
    return FW_OK;
}

fw_status fw_state_size(fw_instance *fw, const char *call, const void *state, size_t *size) {
    if (!state || !size) {
        fw_log(fw, FW_ERROR, NULL, "%s: %s or size is NULL", call, fw->version->state_arg);
        return FW_ERROR;
    }
    *size = state_bytes();
    return FW_OK;
}

fw_status fw_serialize_state(fw_instance *fw, const char *call, const void *state, unsigned char *out, size_t size) {
    if (!state || !out || size < state_bytes()) {
        fw_log(fw, FW_ERROR, NULL, "%s: need a state and a buffer of %zu bytes (got %zu)", call, state_bytes(), size);
        return FW_ERROR;
    }
    if (!is_own_state(fw, state)) {
        fw_log(fw, FW_ERROR, NULL, "%s: not a state of this FMU", call);
        return FW_ERROR;
    }
    memcpy(out, state, state_bytes());
    return FW_OK;
}

fw_status fw_deserialize_state(fw_instance *fw, const char *call, const unsigned char *in, size_t size, void **state) {
    const char *arg = fw->version->state_arg;
    fw_mode mode;
    if (!state) {
        fw_log(fw, FW_ERROR, NULL, "%s: %s is NULL", call, arg);
        return FW_ERROR;
    }
    if (check_state(fw, call, in, size, &mode)) return FW_ERROR;
    unsigned char *buf = (unsigned char *)*state; /* non-NULL: overwrite that state */
    if (buf && !is_own_state(fw, buf)) {
        fw_log(fw, FW_ERROR, NULL, "%s: *%s is not NULL and not a state of this FMU", call, arg);
        return FW_ERROR;
    }
    if (!buf && !(buf = fw->version->alloc(fw, size))) {
        fw_log(fw, FW_ERROR, NULL, "%s: out of memory", call);
        return FW_ERROR;
    }
    memcpy(buf, in, size);
    *state = buf;
    return FW_OK;
}

/* ------------------------------------------------------------------ helpers for the models */

void fw_start_values(double values[], double output) {
    for (int vr = 0; vr < SP_N_VARIABLES; vr++)
        values[vr] = sp_variables[vr].causality == SP_OUTPUT ? output : sp_variables[vr].start;
}

int fw_step_size_ok(const fw_instance *fw, double h) {
    char b[32];
    if (h > 0.0 && isfinite(h)) return 1;
    fw_log(fw, FW_ERROR, NULL, "doStep rejected: communicationStepSize = %s must be a finite number > 0",
           fw_repr(b, h));
    return 0;
}

int fw_step_ok(const fw_instance *fw, double t, double h, double last_start, int bad) {
    char b1[32], b2[32];
    if (!fw_step_size_ok(fw, h)) return 0;
    if (!isfinite(t) || t < last_start || bad) {
        fw_log(fw, FW_ERROR, NULL,
               "doStep rejected: currentCommunicationPoint = %s does not follow the last accepted communication "
               "point %s", fw_repr(b1, t), isfinite(last_start) ? fw_repr(b2, last_start) : "None");
        return 0;
    }
    return 1;
}

fw_status fw_tune_rejected(const fw_instance *fw, const char *err) {
    fw_log(fw, FW_ERROR, NULL, "tunable parameter change rejected, the parameters keep their values: %s", err);
    return FW_ERROR;
}

fw_status fw_invalid(const fw_instance *fw, const char *err) {
    fw_log(fw, FW_ERROR, NULL, "%s", err);
    return FW_ERROR;
}

void fw_kernel_error(char *err, size_t n, const char *kernel_err, int bad, fw_vr first, int n_named,
                     const double *values) {
    char b[32];
    if (bad < n_named)
        snprintf(err, n, "%s [parameter %s = %s]", kernel_err, sp_variables[first + bad].name,
                 fw_repr(b, values[first + bad]));
    else
        snprintf(err, n, "%s", kernel_err);
}

fw_status fw_no_directional_derivative(const fw_instance *fw) {
    fw_log(fw, FW_ERROR, NULL, "%sGetDirectionalDerivative: not provided by this FMU "
           "(providesDirectionalDerivative=false)", fw_prefix(fw));
    return FW_ERROR;
}
