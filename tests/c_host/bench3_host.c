/*
 * C-host timing loop for benchmarks/bench_fmu3.py: the FMI 3.0 counterpart of bench_host.c, the
 * same inputs and steps: set the five input arrays (one fmi3SetFloat64 of 24 values), fmi3DoStep,
 * get the seven Float64 outputs (one fmi3GetFloat64 of 61 values) and status (fmi3GetInt32).
 *
 * usage: bench3_host UNZIPPED_FMU_DIR MODEL_IDENTIFIER INSTANTIATION_TOKEN N_STEPS
 * Prints the microseconds per step.
 */
#define _POSIX_C_SOURCE 199309L
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "fmi3Functions.h"

#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name); if (!name) return 2;

int main(int argc, char **argv) {
    if (argc != 5) { fprintf(stderr, "usage: see source\n"); return 1; }
    char path[4096];
    snprintf(path, sizeof path, "%s/binaries/x86_64-linux/%s.so", argv[1], argv[2]);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 2; }
    LOAD(fmi3InstantiateCoSimulation) LOAD(fmi3FreeInstance) LOAD(fmi3EnterInitializationMode)
    LOAD(fmi3ExitInitializationMode) LOAD(fmi3SetFloat64) LOAD(fmi3GetFloat64) LOAD(fmi3GetInt32) LOAD(fmi3DoStep)
    int n = atoi(argv[4]);
    fmi3Instance c = fmi3InstantiateCoSimulation("bench", argv[3], NULL, fmi3False, fmi3False, fmi3False, fmi3False,
                                                 NULL, 0, NULL, NULL, NULL);
    if (!c) return 3;
    fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0);
    fmi3ExitInitializationMode(c);
    const fmi3ValueReference in_vr[5] = {0, 6, 12, 18, 21}, out_vr[7] = {201, 207, 213, 219, 225, 243, 261};
    const fmi3ValueReference status_vr = 262;
    double u[24] = {0}, y[61];
    fmi3Int32 status;
    fmi3Boolean event, terminate, early;
    fmi3Float64 last;
    struct timespec a, b;
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (int k = 0; k < n; k++) {
        double t = k * 1e-3;
        u[0] = 0.02 * sin(2.6 * t); u[1] = -0.015 * sin(1.8 * t); u[2] = 0.75 + 0.03 * sin(4.2 * t);
        u[3] = 0.05 * sin(3.4 * t); u[4] = -0.04 * sin(2.2 * t); u[5] = 0.1 * sin(1.4 * t);
        u[6] = 0.052 * cos(2.6 * t); u[8] = 0.126 * cos(4.2 * t); u[14] = -0.53 * sin(4.2 * t);
        fmi3SetFloat64(c, in_vr, 5, u, 24);
        fmi3DoStep(c, t, 1e-3, fmi3True, &event, &terminate, &early, &last);
        fmi3GetFloat64(c, out_vr, 7, y, 61);
        fmi3GetInt32(c, &status_vr, 1, &status, 1);
    }
    clock_gettime(CLOCK_MONOTONIC, &b);
    printf("%.4f\n", ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / n / 1e3);
    fmi3FreeInstance(c);
    return 0;
}
