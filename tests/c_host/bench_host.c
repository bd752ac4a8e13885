/*
 * C-host timing loop for benchmarks/bench_fmu.py: the cost of one communication step of an FMU
 * called directly from C (no Python): set the 24 Real inputs, fmi2DoStep, get the 61 Real outputs
 * and the Integer status.
 *
 * usage: bench_host UNZIPPED_FMU_DIR MODEL_IDENTIFIER GUID N_STEPS
 * Value references: inputs 0..23, Real outputs FIRST_OUT..FIRST_OUT+60, status STATUS (arguments 5, 6).
 * Prints the microseconds per step.
 */
#define _POSIX_C_SOURCE 199309L
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment e, fmi2String i, fmi2Status s, fmi2String c, fmi2String m, ...) {
    (void)e; (void)i; (void)s; (void)c; (void)m;
}

#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name); if (!name) return 2;

int main(int argc, char **argv) {
    if (argc != 7) { fprintf(stderr, "usage: see source\n"); return 1; }
    char path[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", argv[1], argv[2]);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 2; }
    LOAD(fmi2Instantiate) LOAD(fmi2FreeInstance) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2SetReal) LOAD(fmi2GetReal) LOAD(fmi2GetInteger) LOAD(fmi2DoStep)
    int n = atoi(argv[4]);
    fmi2ValueReference first_out = (fmi2ValueReference)atoi(argv[5]), status_vr = (fmi2ValueReference)atoi(argv[6]);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("bench", fmi2CoSimulation, argv[3], "file:///", &cb, fmi2False, fmi2False);
    if (!c) return 3;
    fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    fmi2EnterInitializationMode(c);
    fmi2ExitInitializationMode(c);
    fmi2ValueReference in_vr[24], out_vr[61];
    for (int i = 0; i < 24; i++) in_vr[i] = (fmi2ValueReference)i;
    for (int i = 0; i < 61; i++) out_vr[i] = first_out + (fmi2ValueReference)i;
    double u[24] = {0}, y[61];
    fmi2Integer status;
    struct timespec a, b;
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (int k = 0; k < n; k++) {
        double t = k * 1e-3;
        u[0] = 0.02 * sin(2.6 * t); u[1] = -0.015 * sin(1.8 * t); u[2] = 0.75 + 0.03 * sin(4.2 * t);
        u[3] = 0.05 * sin(3.4 * t); u[4] = -0.04 * sin(2.2 * t); u[5] = 0.1 * sin(1.4 * t);
        u[6] = 0.052 * cos(2.6 * t); u[8] = 0.126 * cos(4.2 * t); u[14] = -0.53 * sin(4.2 * t);
        fmi2SetReal(c, in_vr, 24, u);
        fmi2DoStep(c, t, 1e-3, fmi2True);
        fmi2GetReal(c, out_vr, 61, y);
        fmi2GetInteger(c, &status_vr, 1, &status);
    }
    clock_gettime(CLOCK_MONOTONIC, &b);
    printf("%.4f\n", ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / n / 1e3);
    fmi2FreeInstance(c);
    return 0;
}
