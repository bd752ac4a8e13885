/*
 * table_host: a small FMI 2.0 co-simulation host for the compatibility matrix (compat/hosts/wine_host.py
 * cross-compiles it for win64 with zig and runs it under wine; it builds with gcc on Linux too).
 *
 * It reads a plan (text, whitespace separated) from the file named by its only argument:
 *   LIBRARY_PATH GUID RESOURCE_URI
 *   STEP_S N_STEPS
 *   N_IN  VR...          Real inputs, set at every communication point
 *   N_OUT VR...          Real variables recorded (the inputs read back, outputs)
 *   N_INT VR...          Integer variables recorded
 *   N_PAR (VR VALUE)...  Integer parameters set before initialization
 *   then N_STEPS + 1 rows of N_IN input values, one per communication point t_k = k STEP_S
 * and prints one CSV row per point, "t,real...,int...", the outputs taken after setting the inputs
 * of t_k and before doStep(t_k, STEP_S).  A strict host: it stops at the first call that returns
 * neither fmi2OK nor fmi2Warning, with "stopped at t = ...: <call> returned <status>" on stderr and
 * exit status 4.  The FMU's log messages go to stderr.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi2Functions.h"

#ifdef _WIN32
#include <windows.h>
#define OPEN_LIBRARY(path) ((void *)LoadLibraryA(path))
#define SYMBOL(lib, name) ((void *)GetProcAddress((HMODULE)(lib), name))
#else
#include <dlfcn.h>
#define OPEN_LIBRARY(path) dlopen(path, RTLD_NOW | RTLD_LOCAL)
#define SYMBOL(lib, name) dlsym(lib, name)
#endif

enum { MAX_VARS = 256 };
static const char *STATUS_NAMES[] = {"fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending"};

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    fprintf(stderr, "[%s][%s][%s] ", instance ? instance : "", status <= fmi2Pending ? STATUS_NAMES[status] : "?",
            category ? category : "");
    va_list args;
    va_start(args, message);
    vfprintf(stderr, message, args);     /* FMI 2.0: the message is a printf format */
    va_end(args);
    fputc('\n', stderr);
}

static int read_vrs(FILE *plan, size_t *n, fmi2ValueReference vr[]) {
    if (fscanf(plan, "%zu", n) != 1 || *n > MAX_VARS) return 0;
    for (size_t i = 0; i < *n; i++) {
        unsigned v;
        if (fscanf(plan, "%u", &v) != 1) return 0;
        vr[i] = v;
    }
    return 1;
}

static int failed(fmi2Status s) { return s != fmi2OK && s != fmi2Warning; }

#define LOAD(name) name##TYPE *name = (name##TYPE *)SYMBOL(lib, #name); \
    if (!name) { fprintf(stderr, "the library does not export %s\n", #name); return 2; }
#define STOP_IF_FAILED(call, t) do { fmi2Status s_ = (call); if (failed(s_)) { \
    fprintf(stderr, "stopped at t = %.17g: %s returned %s\n", (t), #call, STATUS_NAMES[s_ <= fmi2Pending ? s_ : 5]); \
    return 4; } } while (0)

int main(int argc, char **argv) {
    if (argc != 2) { fprintf(stderr, "usage: table_host PLAN_FILE (format: see the source)\n"); return 1; }
    FILE *plan = fopen(argv[1], "r");
    if (!plan) { fprintf(stderr, "cannot open the plan %s\n", argv[1]); return 1; }
    static char library[4096], guid[256], resources[4096];
    double step_s;
    long n_steps;
    size_t n_in, n_out, n_int, n_par;
    static fmi2ValueReference in_vr[MAX_VARS], out_vr[MAX_VARS], int_vr[MAX_VARS], par_vr[MAX_VARS];
    static fmi2Integer par_value[MAX_VARS];
    if (fscanf(plan, "%4095s %255s %4095s %lf %ld", library, guid, resources, &step_s, &n_steps) != 5 ||
        !read_vrs(plan, &n_in, in_vr) || !read_vrs(plan, &n_out, out_vr) || !read_vrs(plan, &n_int, int_vr) ||
        fscanf(plan, "%zu", &n_par) != 1 || n_par > MAX_VARS) {
        fprintf(stderr, "malformed plan header\n");
        return 1;
    }
    for (size_t i = 0; i < n_par; i++) {
        unsigned v;
        int value;
        if (fscanf(plan, "%u %d", &v, &value) != 2) { fprintf(stderr, "malformed parameter\n"); return 1; }
        par_vr[i] = v;
        par_value[i] = value;
    }
    void *lib = OPEN_LIBRARY(library);
    if (!lib) { fprintf(stderr, "cannot load %s\n", library); return 2; }
    LOAD(fmi2Instantiate) LOAD(fmi2FreeInstance) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2SetReal) LOAD(fmi2GetReal) LOAD(fmi2GetInteger) LOAD(fmi2SetInteger)
    LOAD(fmi2DoStep) LOAD(fmi2Terminate)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("table_host", fmi2CoSimulation, guid, resources, &cb, fmi2False, fmi2False);
    if (!c) { fprintf(stderr, "fmi2Instantiate failed\n"); return 3; }
    STOP_IF_FAILED(fmi2SetInteger(c, par_vr, n_par, par_value), 0.0);
    STOP_IF_FAILED(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, n_steps * step_s), 0.0);
    STOP_IF_FAILED(fmi2EnterInitializationMode(c), 0.0);
    STOP_IF_FAILED(fmi2ExitInitializationMode(c), 0.0);
    static double in[MAX_VARS], out[MAX_VARS];
    static fmi2Integer ints[MAX_VARS];
    for (long k = 0; k <= n_steps; k++) {
        double t = k * step_s;
        for (size_t i = 0; i < n_in; i++)
            if (fscanf(plan, "%lf", &in[i]) != 1) { fprintf(stderr, "plan ends at row %ld\n", k); return 1; }
        STOP_IF_FAILED(fmi2SetReal(c, in_vr, n_in, in), t);
        STOP_IF_FAILED(fmi2GetReal(c, out_vr, n_out, out), t);
        STOP_IF_FAILED(fmi2GetInteger(c, int_vr, n_int, ints), t);
        printf("%.17g", t);
        for (size_t i = 0; i < n_out; i++) printf(",%.17g", out[i]);
        for (size_t i = 0; i < n_int; i++) printf(",%d", (int)ints[i]);
        printf("\n");
        fflush(stdout);
        if (k < n_steps) STOP_IF_FAILED(fmi2DoStep(c, t, step_s, fmi2True), t);
    }
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    fclose(plan);
    return 0;
}
