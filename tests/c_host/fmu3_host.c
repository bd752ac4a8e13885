/*
 * Minimal non-Python FMI 3.0 co-simulation host for the FMU tests (the FMI 3.0 counterpart of
 * fmu_host.c).
 *
 * usage: fmu3_host UNZIPPED_FMU_DIR MODEL_IDENTIFIER INSTANTIATION_TOKEN N_STEPS
 *
 * Loads binaries/x86_64-linux/<MODEL_IDENTIFIER>.so with dlopen, passes the resources folder as a
 * native path (FMI 3.0), sets all five input arrays (pose[6], pose_dot[6], pose_ddot[6], f_ext[3],
 * m_ext[3]) in one fmi3SetFloat64 call per communication point, gets every Float64 output array in
 * one fmi3GetFloat64 call and status with fmi3GetInt32, and prints one CSV line per point:
 *     t, the 24 inputs, the 61 outputs, status, fmi3Status of the get
 * (%.17g: every double read back exactly).  Then a discard check: infeasible_pose_policy = 0
 * (tunable), an out-of-stroke pose, the outputs, fmi3DoStep, the outputs and time again; it prints
 *     discard,<status of doStep>,<outputs unchanged 1/0>,<lastSuccessfulTime == t 1/0>,<time unchanged 1/0>
 * The FMU's log messages go to stderr.  Exit status 0 on success.
 *
 * Compiled by tests/test_fmu3.py with the FMI 3.0 headers (fmu/native/fmi3).
 */
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#define N_IN 24
#define N_OUT 61

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env;
    fprintf(stderr, "[%d][%s] %s\n", (int)status, category ? category : "", message);
}

#define LOAD(name)                                                            \
    name##TYPE *name = (name##TYPE *)dlsym(lib, #name);                       \
    if (!name) { fprintf(stderr, "missing %s\n", #name); return 2; }

#define CHECK(call)                                                           \
    do { fmi3Status st_ = (call); if (st_ != fmi3OK) {                        \
        fprintf(stderr, "%s returned %d\n", #call, (int)st_); return 3; } } while (0)

int main(int argc, char **argv) {
    if (argc != 5) { fprintf(stderr, "usage: see source\n"); return 1; }
    const char *dir = argv[1], *model = argv[2], *token = argv[3];
    int n_steps = atoi(argv[4]);

    char path[4096], resources[4096];
    snprintf(path, sizeof path, "%s/binaries/x86_64-linux/%s.so", dir, model);
    snprintf(resources, sizeof resources, "%s/resources/", dir);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 2; }

    LOAD(fmi3InstantiateCoSimulation) LOAD(fmi3FreeInstance) LOAD(fmi3EnterInitializationMode)
    LOAD(fmi3ExitInitializationMode) LOAD(fmi3Terminate) LOAD(fmi3SetFloat64) LOAD(fmi3GetFloat64)
    LOAD(fmi3GetInt32) LOAD(fmi3SetInt32) LOAD(fmi3DoStep)

    fmi3Instance c = fmi3InstantiateCoSimulation("c_host", token, resources, fmi3False, fmi3True, fmi3False,
                                                 fmi3False, NULL, 0, NULL, logger, NULL);
    if (!c) { fprintf(stderr, "fmi3InstantiateCoSimulation failed\n"); return 3; }
    CHECK(fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0));
    CHECK(fmi3ExitInitializationMode(c));

    /* the arrays: pose, pose_dot, pose_ddot, f_ext, m_ext; the outputs, then jacobian_cond */
    const fmi3ValueReference in_vr[5] = {0, 6, 12, 18, 21};
    const fmi3ValueReference out_vr[7] = {201, 207, 213, 219, 225, 243, 261};
    const fmi3ValueReference status_vr = 262, time_vr = 263, policy_vr = 200;
    double t = 0.0, u[N_IN], y[N_OUT];
    for (int k = 0; k <= n_steps; k++) {
        for (int i = 0; i < N_IN; i++) u[i] = 0.01 * sin(1.3 * t + i) * (i < 18 ? 1.0 : 500.0);
        u[2] += 0.75;
        fmi3Int32 status = -1;
        CHECK(fmi3SetFloat64(c, in_vr, 5, u, N_IN));
        fmi3Status st = fmi3GetFloat64(c, out_vr, 7, y, N_OUT);
        CHECK(fmi3GetInt32(c, &status_vr, 1, &status, 1));
        printf("%.17g", t);
        for (int i = 0; i < N_IN; i++) printf(",%.17g", u[i]);
        for (int i = 0; i < N_OUT; i++) printf(",%.17g", y[i]);
        printf(",%d,%d\n", (int)status, (int)st);
        double h = 0.001 + 0.004 * (k % 3); /* variable communication steps */
        if (k < n_steps) {
            fmi3Boolean event, terminate, early;
            fmi3Float64 last;
            CHECK(fmi3DoStep(c, t, h, fmi3True, &event, &terminate, &early, &last));
            if (event || terminate || early || last != t + h) { fprintf(stderr, "doStep flags\n"); return 4; }
            t += h;
        }
    }
    /* fmi3Discard: the FMU is as before the call */
    fmi3Int32 discard = 0;
    CHECK(fmi3SetInt32(c, &policy_vr, 1, &discard, 1));
    u[2] = 2.0; /* every leg far beyond the stroke */
    CHECK(fmi3SetFloat64(c, in_vr, 5, u, N_IN));
    double before[N_OUT], after[N_OUT], time_before, time_after;
    CHECK(fmi3GetFloat64(c, out_vr, 7, before, N_OUT));
    CHECK(fmi3GetFloat64(c, &time_vr, 1, &time_before, 1));
    fmi3Boolean event, terminate, early;
    fmi3Float64 last = -1.0;
    fmi3Status st_step = fmi3DoStep(c, t, 0.001, fmi3True, &event, &terminate, &early, &last);
    CHECK(fmi3GetFloat64(c, out_vr, 7, after, N_OUT));
    CHECK(fmi3GetFloat64(c, &time_vr, 1, &time_after, 1));
    printf("discard,%d,%d,%d,%d\n", (int)st_step, memcmp(before, after, sizeof before) == 0, last == t,
           time_before == t && time_after == t);
    CHECK(fmi3Terminate(c));
    fmi3FreeInstance(c);
    dlclose(lib);
    return 0;
}
