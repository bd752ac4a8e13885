/*
 * Minimal non-Python FMI 2.0 co-simulation host for the FMU tests.
 *
 * usage: fmu_host UNZIPPED_FMU_DIR MODEL_IDENTIFIER GUID VR_POSE_Z VR_POSE_ROLL VR_FORCE1 VR_STATUS N_STEPS
 *
 * Loads binaries/linux64/<MODEL_IDENTIFIER>.so with dlopen, passes the resources folder as a
 * percent-encoded file: URI (RFC 3986, as fmpy and other importers do), steps N_STEPS communication steps of
 * variable size while setting pose.z and pose.roll, and prints one CSV line per communication
 * point:  t,pose_z,pose_roll,force1..force6,status,fmi_status_of_getReal.  A final step feeds a NaN
 * input and prints the status codes of fmi2GetReal and fmi2DoStep.  The FMU's log messages go to
 * stderr.  Exit status 0 on success.
 *
 * Compiled by tests/test_fmu_c_host.py with the standard FMI 2.0 headers (fmu/native/fmi2).
 */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s][%d][%s] ", instance, (int)status, category ? category : "");
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
}

/* "file://" + path with every byte but unreserved characters and '/' percent-encoded */
static void file_uri(char *out, size_t n, const char *path) {
    static const char hex[] = "0123456789ABCDEF";
    size_t j = (size_t)snprintf(out, n, "file://");
    for (const unsigned char *p = (const unsigned char *)path; *p && j + 4 < n; p++) {
        if ((*p >= 'A' && *p <= 'Z') || (*p >= 'a' && *p <= 'z') || (*p >= '0' && *p <= '9') ||
            strchr("-._~/", *p)) {
            out[j++] = (char)*p;
        } else {
            out[j++] = '%';
            out[j++] = hex[*p >> 4];
            out[j++] = hex[*p & 15];
        }
    }
    out[j] = '\0';
}

#define LOAD(name)                                                            \
    name##TYPE *name = (name##TYPE *)dlsym(lib, #name);                       \
    if (!name) { fprintf(stderr, "missing %s\n", #name); return 2; }

#define CHECK(call)                                                           \
    do { fmi2Status st_ = (call); if (st_ != fmi2OK) {                        \
        fprintf(stderr, "%s returned %d\n", #call, (int)st_); return 3; } } while (0)

int main(int argc, char **argv) {
    if (argc != 9) { fprintf(stderr, "usage: see source\n"); return 1; }
    const char *dir = argv[1], *model = argv[2], *guid = argv[3];
    fmi2ValueReference vr_z = (fmi2ValueReference)atoi(argv[4]);
    fmi2ValueReference vr_roll = (fmi2ValueReference)atoi(argv[5]);
    fmi2ValueReference vr_f1 = (fmi2ValueReference)atoi(argv[6]);
    fmi2ValueReference vr_status = (fmi2ValueReference)atoi(argv[7]);
    int n_steps = atoi(argv[8]);

    char path[4096], resources[4096], uri[12288];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, model);
    snprintf(resources, sizeof resources, "%s/resources", dir);
    file_uri(uri, sizeof uri, resources);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 2; }

    LOAD(fmi2Instantiate) LOAD(fmi2FreeInstance) LOAD(fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationMode) LOAD(fmi2ExitInitializationMode) LOAD(fmi2Terminate)
    LOAD(fmi2SetReal) LOAD(fmi2GetReal) LOAD(fmi2GetInteger) LOAD(fmi2DoStep)

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("c_host", fmi2CoSimulation, guid, uri, &cb, fmi2False, fmi2True);
    if (!c) { fprintf(stderr, "fmi2Instantiate failed\n"); return 3; }
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK(fmi2EnterInitializationMode(c));
    CHECK(fmi2ExitInitializationMode(c));

    fmi2ValueReference in_vr[2] = {vr_z, vr_roll};
    fmi2ValueReference out_vr[6];
    for (int i = 0; i < 6; i++) out_vr[i] = vr_f1 + (fmi2ValueReference)i;
    double t = 0.0;
    for (int k = 0; k <= n_steps; k++) {
        double u[2] = {0.75 + 0.05 * sin(3.0 * t), 0.1 * cos(2.0 * t)};
        double f[6];
        fmi2Integer status = -1;
        CHECK(fmi2SetReal(c, in_vr, 2, u));
        fmi2Status st = fmi2GetReal(c, out_vr, 6, f);
        CHECK(fmi2GetInteger(c, &vr_status, 1, &status));
        printf("%.17g,%.17g,%.17g", t, u[0], u[1]);
        for (int i = 0; i < 6; i++) printf(",%.17g", f[i]);
        printf(",%d,%d\n", (int)status, (int)st);
        double h = 0.001 + 0.004 * (k % 3);   /* variable communication steps */
        if (k < n_steps) {
            CHECK(fmi2DoStep(c, t, h, fmi2True));
            t += h;
        }
    }
    double bad[2] = {NAN, 0.0};
    double f[6];
    CHECK(fmi2SetReal(c, in_vr, 2, bad));
    fmi2Status st_get = fmi2GetReal(c, out_vr, 6, f);
    fmi2Status st_step = fmi2DoStep(c, t, 0.001, fmi2True);
    printf("nan,%d,%d\n", (int)st_get, (int)st_step);
    CHECK(fmi2Terminate(c));
    fmi2FreeInstance(c);
    dlclose(lib);
    return 0;
}
