/*
 * Minimal Windows FMI 2.0 co-simulation host (run under wine by tests/test_fmu_native.py):
 * loads binaries/win64/<MODEL_IDENTIFIER>.dll with LoadLibrary, steps N_STEPS communication steps
 * of 1 ms with pose.z = 0.75 + 0.05 sin(3 t) and prints "t,pose_z,force1..force6,status" per step.
 *
 * usage: win_host UNZIPPED_FMU_DIR MODEL_IDENTIFIER GUID VR_POSE_Z VR_FORCE1 VR_STATUS N_STEPS
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <windows.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment e, fmi2String inst, fmi2Status s, fmi2String c, fmi2String m, ...) {
    (void)e;
    fprintf(stderr, "[%s][%d][%s] %s\n", inst, (int)s, c ? c : "", m);
}

#define LOAD(name) name##TYPE *name = (name##TYPE *)(void *)GetProcAddress(lib, #name); \
    if (!name) { fprintf(stderr, "missing %s\n", #name); return 2; }

int main(int argc, char **argv) {
    if (argc != 8) { fprintf(stderr, "usage: see source\n"); return 1; }
    char path[4096];
    snprintf(path, sizeof path, "%s\\binaries\\win64\\%s.dll", argv[1], argv[2]);
    HMODULE lib = LoadLibraryA(path);
    if (!lib) { fprintf(stderr, "LoadLibrary %s failed: %lu\n", path, GetLastError()); return 2; }
    LOAD(fmi2Instantiate) LOAD(fmi2FreeInstance) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2SetReal) LOAD(fmi2GetReal) LOAD(fmi2GetInteger) LOAD(fmi2DoStep)
    fmi2ValueReference vr_z = (fmi2ValueReference)atoi(argv[4]), vr_f1 = (fmi2ValueReference)atoi(argv[5]);
    fmi2ValueReference vr_status = (fmi2ValueReference)atoi(argv[6]);
    int n = atoi(argv[7]);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("win", fmi2CoSimulation, argv[3], "file:///C:/", &cb, fmi2False, fmi2False);
    if (!c) { fprintf(stderr, "fmi2Instantiate failed\n"); return 3; }
    fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    fmi2EnterInitializationMode(c);
    if (fmi2ExitInitializationMode(c) != fmi2OK) return 3;
    fmi2ValueReference out_vr[6];
    for (int i = 0; i < 6; i++) out_vr[i] = vr_f1 + (fmi2ValueReference)i;
    for (int k = 0; k < n; k++) {
        double t = k * 1e-3, z = 0.75 + 0.05 * sin(3.0 * t), f[6];
        fmi2Integer status = -1;
        fmi2SetReal(c, &vr_z, 1, &z);
        if (fmi2GetReal(c, out_vr, 6, f) != fmi2OK) return 4;
        fmi2GetInteger(c, &vr_status, 1, &status);
        printf("%.17g,%.17g", t, z);
        for (int i = 0; i < 6; i++) printf(",%.17g", f[i]);
        printf(",%d\n", (int)status);
        if (fmi2DoStep(c, t, 1e-3, fmi2True) != fmi2OK) return 5;
    }
    fmi2FreeInstance(c);
    FreeLibrary(lib);
    return 0;
}
