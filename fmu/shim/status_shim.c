/*
 * FMI 2.0 co-simulation entry point of the StewartPlatform FMU: forwards every call to pythonfmu's
 * library (shipped next to this one as <modelIdentifier>_pythonfmu.so) and returns the worst of
 * the forwarded call's status and the statuses the model logged during the call.
 *
 * Why: pythonfmu 0.7 can only report fmi2OK, fmi2Discard (do_step returning False) or fmi2Fatal
 * (a Python exception, which also destroys the Python instance).  The slave therefore never raises;
 * it logs fmi2Error / fmi2Discard messages instead, and this shim turns them into the call's
 * return value (fmi2Error from fmi2ExitInitializationMode for invalid parameters, fmi2Discard from
 * fmi2DoStep for an infeasible pose under the discard policy, ...).
 *
 * Logging: pythonfmu only forwards messages when its debug logging is on, so the shim always turns
 * it on and filters itself: messages with status >= fmi2Warning (they explain a non-OK return
 * value) and notices (fmi2OK in category logStatusWarning: where a run of held steps begins and
 * ends) always reach the host's logger, the others only with loggingOn and an enabled category.
 *
 * Also works around two pythonfmu defects a wrapper can fix:
 *  - pythonfmu decodes only "%20" in fmuResourceLocation, so a host unzipping the FMU under a folder
 *    whose name has "(", "+", "%" or a non-ASCII letter (percent-encoded in the URI) crashed it.  The
 *    shim decodes the whole URI and hands pythonfmu "file://" + the path with only spaces encoded,
 *    and refuses (fmi2Error, NULL instance) a location without the slave's resources instead of
 *    letting pythonfmu crash.  A path containing the literal text "%20" remains a limit.
 *  - pythonfmu reports fmi2Terminated = true after any fmi2Discard, which ends fmpy's and fmusim's
 *    simulations at the first infeasible pose; the shim answers fmi2Terminated itself: false.
 *
 * Compiled by fmu/shim.py with the standard FMI 2.0 headers (fmu/native/fmi2).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "fmi2Functions.h"

#ifndef INNER_SUFFIX
#define INNER_SUFFIX "_pythonfmu.so"
#endif

typedef struct {
    fmi2Component inner;
    fmi2CallbackFunctions host;  /* the host's callbacks */
    fmi2CallbackFunctions mine;  /* handed to pythonfmu; it keeps the pointer, so it lives here */
    fmi2Boolean logging_on;
    size_t n_categories;         /* 0: all categories */
    char **categories;
    char *instance_name;
    char *guid;                  /* fmuGUID given to fmi2Instantiate: serialized states must carry it */
    fmi2Status worst;            /* worst status logged since the current call started */
} Shim;

/* pythonfmu's API, resolved once per process */
static struct {
    void *lib;
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2TerminateTYPE *Terminate;
    fmi2ResetTYPE *Reset;
    fmi2GetRealTYPE *GetReal;
    fmi2GetIntegerTYPE *GetInteger;
    fmi2GetBooleanTYPE *GetBoolean;
    fmi2GetStringTYPE *GetString;
    fmi2SetRealTYPE *SetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2SetBooleanTYPE *SetBoolean;
    fmi2SetStringTYPE *SetString;
    fmi2GetFMUstateTYPE *GetFMUstate;
    fmi2SetFMUstateTYPE *SetFMUstate;
    fmi2FreeFMUstateTYPE *FreeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *SerializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *SerializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *DeSerializeFMUstate;
    fmi2GetDirectionalDerivativeTYPE *GetDirectionalDerivative;
    fmi2SetRealInputDerivativesTYPE *SetRealInputDerivatives;
    fmi2GetRealOutputDerivativesTYPE *GetRealOutputDerivatives;
    fmi2DoStepTYPE *DoStep;
    fmi2CancelStepTYPE *CancelStep;
    fmi2GetStatusTYPE *GetStatus;
    fmi2GetRealStatusTYPE *GetRealStatus;
    fmi2GetIntegerStatusTYPE *GetIntegerStatus;
    fmi2GetBooleanStatusTYPE *GetBooleanStatus;
    fmi2GetStringStatusTYPE *GetStringStatus;
} api;

static int category_enabled(const Shim *s, fmi2String category) {
    if (s->n_categories == 0) return 1;
    for (size_t i = 0; i < s->n_categories; i++)
        if (category && strcmp(s->categories[i], category) == 0) return 1;
    return 0;
}

static void shim_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                        fmi2String category, fmi2String message, ...) {
    Shim *s = (Shim *)env;
    if (status > s->worst) s->worst = status;
    if (!s->host.logger) return;
    /* a notice (fmi2OK in logStatusWarning: a run of held steps begins or ends) reaches the host
     * also with logging off, as the native build's fw_notice */
    int notice = status == fmi2OK && category && strcmp(category, "logStatusWarning") == 0;
    if (status >= fmi2Warning || ((s->logging_on || notice) && category_enabled(s, category)))
        /* forwarded unchanged: the slave escapes '%' (the message is a printf format per FMI 2.0),
           and hosts such as fmpy display the format string without formatting it */
        s->host.logger(s->host.componentEnvironment, instance, status, category, message);
}

static void host_log(const fmi2CallbackFunctions *f, fmi2String instance, fmi2Status status,
                     const char *message) {
    if (f && f->logger) f->logger(f->componentEnvironment, instance, status, "logStatusError", message);
}

static int load_api(const fmi2CallbackFunctions *f, fmi2String instance) {
    if (api.lib) return 1;
    Dl_info info;
    if (!dladdr((void *)&load_api, &info) || !info.dli_fname) {
        host_log(f, instance, fmi2Fatal, "status shim: cannot locate its own shared library");
        return 0;
    }
    /* <dir>/<modelIdentifier>.so -> <dir>/<modelIdentifier>_pythonfmu.so */
    size_t n = strlen(info.dli_fname);
    char *path = malloc(n + sizeof INNER_SUFFIX);
    if (!path) return 0;
    memcpy(path, info.dli_fname, n + 1);
    char *dot = strrchr(path, '.');
    strcpy(dot && dot > strrchr(path, '/') ? dot : path + n, INNER_SUFFIX);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        const char *err = dlerror();
        size_t m = strlen(path) + (err ? strlen(err) : 0) + 64;
        char *msg = malloc(m);
        if (msg) {
            strcpy(msg, "status shim: cannot load ");
            strcat(msg, path);
            strcat(msg, ": ");
            strcat(msg, err ? err : "?");
            host_log(f, instance, fmi2Fatal, msg);
            free(msg);
        }
        free(path);
        return 0;
    }
    free(path);
#define RESOLVE(name) api.name = (fmi2##name##TYPE *)dlsym(lib, "fmi2" #name)
    RESOLVE(Instantiate); RESOLVE(FreeInstance); RESOLVE(SetupExperiment);
    RESOLVE(EnterInitializationMode); RESOLVE(ExitInitializationMode); RESOLVE(Terminate);
    RESOLVE(Reset); RESOLVE(GetReal); RESOLVE(GetInteger); RESOLVE(GetBoolean); RESOLVE(GetString);
    RESOLVE(SetReal); RESOLVE(SetInteger); RESOLVE(SetBoolean); RESOLVE(SetString);
    RESOLVE(GetFMUstate); RESOLVE(SetFMUstate); RESOLVE(FreeFMUstate); RESOLVE(SerializedFMUstateSize);
    RESOLVE(SerializeFMUstate); RESOLVE(DeSerializeFMUstate); RESOLVE(GetDirectionalDerivative);
    RESOLVE(SetRealInputDerivatives); RESOLVE(GetRealOutputDerivatives); RESOLVE(DoStep);
    RESOLVE(CancelStep); RESOLVE(GetStatus); RESOLVE(GetRealStatus); RESOLVE(GetIntegerStatus);
    RESOLVE(GetBooleanStatus); RESOLVE(GetStringStatus);
#undef RESOLVE
    if (!api.Instantiate || !api.FreeInstance) {
        host_log(f, instance, fmi2Fatal, "status shim: pythonfmu library lacks fmi2Instantiate");
        dlclose(lib);
        return 0;
    }
    api.lib = lib;
    return 1;
}

static fmi2Status merge(Shim *s, fmi2Status st) { return s->worst > st ? s->worst : st; }

/* Forward a call with the status tracking; the first macro argument names the API member. */
#define FORWARD(name, ...)                                                                    \
    Shim *s = (Shim *)c;                                                                      \
    if (!s) return fmi2Error;                                                                 \
    if (!api.name) {                                                                          \
        host_log(&s->host, s->instance_name, fmi2Error, "fmi2" #name " is not supported");    \
        return fmi2Error;                                                                     \
    }                                                                                         \
    s->worst = fmi2OK;                                                                        \
    return merge(s, api.name(s->inner, __VA_ARGS__))

#define FORWARD0(name)                                                                        \
    Shim *s = (Shim *)c;                                                                      \
    if (!s) return fmi2Error;                                                                 \
    if (!api.name) return fmi2Error;                                                          \
    s->worst = fmi2OK;                                                                        \
    return merge(s, api.name(s->inner))

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

static void free_categories(Shim *s) {
    for (size_t i = 0; i < s->n_categories; i++) free(s->categories[i]);
    free(s->categories);
    s->categories = NULL;
    s->n_categories = 0;
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Shim *s = (Shim *)c;
    if (!s) return fmi2Error;
    free_categories(s);
    s->logging_on = loggingOn;
    if (nCategories > 0 && categories) {
        s->categories = calloc(nCategories, sizeof(char *));
        if (!s->categories) return fmi2Error;
        for (size_t i = 0; i < nCategories; i++) s->categories[i] = strdup(categories[i] ? categories[i] : "");
        s->n_categories = nCategories;
    }
    return fmi2OK;
}

static int hex_value(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* "file:///a%28b/resources" or "file:/a(b/resources" -> "/a(b/resources" (malloc'd); NULL if not a
 * file URI. */
static char *uri_to_path(const char *uri) {
    if (!uri || strncmp(uri, "file:", 5) != 0) return NULL;
    const char *p = uri + 5;
    if (strncmp(p, "///", 3) == 0) p += 2;           /* file:///path */
    else if (strncmp(p, "//localhost/", 12) == 0) p += 11;
    else if (strncmp(p, "//", 2) == 0) return NULL;  /* a remote host */
    char *out = malloc(strlen(p) + 1), *o = out;
    if (!out) return NULL;
    for (; *p; p++) {
        int hi, lo;
        if (*p == '%' && (hi = hex_value(p[1])) >= 0 && (lo = hex_value(p[2])) >= 0) {
            *o++ = (char)(hi * 16 + lo);
            p += 2;
        } else {
            *o++ = *p;
        }
    }
    *o = '\0';
    return out;
}

/* The URI pythonfmu decodes back to `path`: "file://" + path with spaces as "%20". */
static char *pythonfmu_uri(const char *path) {
    size_t n = strlen(path), spaces = 0;
    for (size_t i = 0; i < n; i++) spaces += path[i] == ' ';
    char *out = malloc(7 + n + 2 * spaces + 1), *o = out;
    if (!out) return NULL;
    memcpy(o, "file://", 7);
    o += 7;
    for (size_t i = 0; i < n; i++) {
        if (path[i] == ' ') { memcpy(o, "%20", 3); o += 3; }
        else *o++ = path[i];
    }
    *o = '\0';
    return out;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    if (!load_api(functions, instanceName)) return NULL;
    char *path = uri_to_path(fmuResourceLocation);
    char *check = path ? malloc(strlen(path) + 32) : NULL;
    struct stat sb;
    if (check) sprintf(check, "%s/slavemodule.txt", path);
    if (!check || stat(check, &sb) != 0) {
        char msg[640];
        snprintf(msg, sizeof msg, "fmi2Instantiate: fmuResourceLocation %.400s is not a file: URI of this FMU's "
                 "resources folder (no slavemodule.txt there)", fmuResourceLocation ? fmuResourceLocation : "(null)");
        host_log(functions, instanceName, fmi2Error, msg);
        free(path);
        free(check);
        return NULL;
    }
    free(check);
    char *uri = pythonfmu_uri(path);
    free(path);
    if (!uri) return NULL;
    if (fmuType != fmi2CoSimulation) {
        host_log(functions, instanceName, fmi2Error, "StewartPlatform supports co-simulation only");
        free(uri);
        return NULL;
    }
    Shim *s = calloc(1, sizeof(Shim));
    if (!s) {
        free(uri);
        return NULL;
    }
    if (functions) s->host = *functions;
    s->mine = s->host;
    s->mine.logger = shim_logger;
    s->mine.componentEnvironment = s;
    s->logging_on = loggingOn;
    s->instance_name = strdup(instanceName ? instanceName : "");
    s->guid = strdup(fmuGUID ? fmuGUID : "");
    /* debug logging always on inside: the shim needs every message to know the call's status */
    s->inner = api.Instantiate(instanceName, fmuType, fmuGUID, uri, &s->mine, visible, fmi2True);
    free(uri);
    if (!s->inner) {
        free(s->instance_name);
        free(s->guid);
        free(s);
        return NULL;
    }
    return s;
}

void fmi2FreeInstance(fmi2Component c) {
    Shim *s = (Shim *)c;
    if (!s) return;
    api.FreeInstance(s->inner);
    free_categories(s);
    free(s->instance_name);
    free(s->guid);
    free(s);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    FORWARD(SetupExperiment, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime);
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { FORWARD0(EnterInitializationMode); }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { FORWARD0(ExitInitializationMode); }
fmi2Status fmi2Terminate(fmi2Component c) { FORWARD0(Terminate); }
fmi2Status fmi2Reset(fmi2Component c) { FORWARD0(Reset); }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    FORWARD(GetReal, vr, nvr, value);
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    FORWARD(GetInteger, vr, nvr, value);
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    FORWARD(GetBoolean, vr, nvr, value);
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    FORWARD(GetString, vr, nvr, value);
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    FORWARD(SetReal, vr, nvr, value);
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    FORWARD(SetInteger, vr, nvr, value);
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    FORWARD(SetBoolean, vr, nvr, value);
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    FORWARD(SetString, vr, nvr, value);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) { FORWARD(GetFMUstate, FMUstate); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) { FORWARD(SetFMUstate, FMUstate); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) { FORWARD(FreeFMUstate, FMUstate); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    FORWARD(SerializedFMUstateSize, FMUstate, size);
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    FORWARD(SerializeFMUstate, FMUstate, serializedState, size);
}
#define STATE_MAGIC "stewart-fmu pythonfmu state 1\n"

/* Check the header the slave writes (fmu/stewart_platform_fmu.py: magic line, GUID line, FNV-1a 64
 * of the body as 16 hex digits): NULL if the bytes may be handed to pythonfmu, else why not. */
static const char *state_problem(const Shim *s, const fmi2Byte *data, size_t size) {
    size_t m = strlen(STATE_MAGIC), g = strlen(s->guid);
    if (!data || size < m || memcmp(data, STATE_MAGIC, m) != 0) return "not a StewartPlatform FMU state (bad magic)";
    if (size < m + g + 18 || memcmp(data + m, s->guid, g) != 0 || data[m + g] != '\n')
        return "written by another FMU (GUID differs) or truncated";
    const char *digest = data + m + g + 1;
    if (digest[16] != '\n') return "malformed header";
    unsigned long long h = 0xcbf29ce484222325ull;
    for (size_t i = m + g + 18; i < size; i++) {
        h ^= (unsigned char)data[i];
        h *= 0x100000001b3ull;
    }
    char hex[17];
    snprintf(hex, sizeof hex, "%016llx", h);
    if (memcmp(hex, digest, 16) != 0) return "checksum mismatch (corrupted or truncated bytes)";
    return NULL;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    Shim *sh = (Shim *)c;
    const char *why = sh ? state_problem(sh, serializedState, size) : NULL;
    if (why) {
        char msg[256];
        snprintf(msg, sizeof msg, "fmi2DeSerializeFMUstate: rejected FMU state: %s", why);
        host_log(&sh->host, sh->instance_name, fmi2Error, msg);
        return fmi2Error;
    }
    FORWARD(DeSerializeFMUstate, serializedState, size, FMUstate);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    FORWARD(GetDirectionalDerivative, vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown);
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    FORWARD(SetRealInputDerivatives, vr, nvr, order, value);
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    FORWARD(GetRealOutputDerivatives, vr, nvr, order, value);
}
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    FORWARD(DoStep, currentCommunicationPoint, communicationStepSize, noSetFMUStatePriorToCurrentPoint);
}
fmi2Status fmi2CancelStep(fmi2Component c) { FORWARD0(CancelStep); }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *value) {
    FORWARD(GetStatus, k, value);
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *value) {
    FORWARD(GetRealStatus, k, value);
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *value) {
    FORWARD(GetIntegerStatus, k, value);
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *value) {
    if (c && k == fmi2Terminated && value) {
        *value = fmi2False; /* a discarded step never ends the simulation (pythonfmu says true) */
        return fmi2OK;
    }
    FORWARD(GetBooleanStatus, k, value);
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *value) {
    FORWARD(GetStringStatus, k, value);
}
