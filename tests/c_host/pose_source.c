/*
 * PoseSource: a minimal FMI 2.0 co-simulation FMU for the co-simulation tests and the compatibility
 * matrix (compat/).  Outputs pose.x .. pose.yaw (value references 0..5) follow the reference
 * platform's home pose plus a small sine on each axis; pose_dot (7..12) and pose_ddot (13..18) are
 * their exact time derivatives.  Parameters: home_z (vr 6, 0.75 m); jump_m (vr 19, 0.5 m): pose.z is
 * that much higher between t = 0.1 s and 0.2 s (a step: not in the derivatives); lift_m (vr 20,
 * 0 m) and lift_period_s (vr 21, 1 s): pose.z += lift_m sin^2(pi t / lift_period_s), a smooth lift
 * (compat/scenario.py: jump_m = 0, lift_m = LIFT_M).  Compiled by tests/test_fmu_native.py and
 * compat/pose_source.py (not part of the project's FMU).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

enum { N_AXES = 6, VR_HOME_Z = 6, VR_POSE_DOT = 7, VR_POSE_DDOT = 13, VR_JUMP = 19, VR_LIFT = 20,
       VR_LIFT_PERIOD = 21 };
static const double PI = 3.14159265358979323846;
/* amplitude (m or rad) and angular frequency (rad/s) of each axis' sine: compat/scenario.py SINES */
static const double AMP[N_AXES] = {0.01, -0.01, 0.02, 0.02, -0.02, 0.05};
static const double OMEGA[N_AXES] = {3.0, 2.0, 5.0, 4.0, 3.5, 2.5};

typedef struct { double t, home_z, jump_m, lift_m, lift_period_s; fmi2CallbackFunctions cb; } Src;

/* pose, pose_dot and pose_ddot at time t: out[0..5], out[6..11], out[12..17] */
static void motion_at(const Src *s, double t, double out[3 * N_AXES]) {
    for (int i = 0; i < N_AXES; i++) {
        out[i] = AMP[i] * sin(OMEGA[i] * t);
        out[N_AXES + i] = AMP[i] * OMEGA[i] * cos(OMEGA[i] * t);
        out[2 * N_AXES + i] = -AMP[i] * OMEGA[i] * OMEGA[i] * sin(OMEGA[i] * t);
    }
    double k = PI / s->lift_period_s, sk = sin(k * t);
    out[2] += s->home_z + s->lift_m * sk * sk + ((t >= 0.1 - 1e-9 && t < 0.2 - 1e-9) ? s->jump_m : 0.0);
    out[N_AXES + 2] += s->lift_m * k * sin(2.0 * k * t);
    out[2 * N_AXES + 2] += 2.0 * s->lift_m * k * k * cos(2.0 * k * t);
}

/* the parameter behind value reference vr, or NULL */
static double *parameter(Src *s, fmi2ValueReference vr) {
    switch (vr) {
    case VR_HOME_Z: return &s->home_z;
    case VR_JUMP: return &s->jump_m;
    case VR_LIFT: return &s->lift_m;
    case VR_LIFT_PERIOD: return &s->lift_period_s;
    default: return NULL;
    }
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean l, size_t n, const fmi2String cat[]) {
    (void)c; (void)l; (void)n; (void)cat; return fmi2OK;
}
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean vis, fmi2Boolean log) {
    (void)name; (void)guid; (void)res; (void)vis; (void)log;
    if (type != fmi2CoSimulation) return NULL;
    Src *s = calloc(1, sizeof(Src));
    if (!s) return NULL;
    s->home_z = 0.75;
    s->jump_m = 0.5;
    s->lift_period_s = 1.0;
    if (cb) s->cb = *cb;
    return s;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd, fmi2Real t1) {
    (void)td; (void)tol; (void)sd; (void)t1; ((Src *)c)->t = t0; return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { ((Src *)c)->t = 0.0; return fmi2OK; }
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Src *s = (Src *)c;
    double m[3 * N_AXES];
    motion_at(s, s->t, m);
    for (size_t i = 0; i < n; i++) {
        const double *p = parameter(s, vr[i]);
        if (vr[i] < N_AXES) v[i] = m[vr[i]];
        else if (vr[i] >= VR_POSE_DOT && vr[i] < VR_JUMP) v[i] = m[N_AXES + (vr[i] - VR_POSE_DOT)];
        else if (p) v[i] = *p;
        else return fmi2Error;
    }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    for (size_t i = 0; i < n; i++) {
        double *p = parameter((Src *)c, vr[i]);
        if (!p || (vr[i] == VR_LIFT_PERIOD && !(v[i] > 0.0))) return fmi2Error;
        *p = v[i];
    }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    (void)c; (void)vr; (void)v; return n ? fmi2Error : fmi2OK;
}
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean nsp) {
    (void)nsp; ((Src *)c)->t = t + h; return fmi2OK;
}
/* not supported (capability flags false) */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { (void)c; (void)s; (void)n; return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)c; (void)s; (void)b; (void)n; return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)c; (void)s; (void)b; (void)n; return fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference k[], size_t nk, const fmi2Real dk[], fmi2Real du[]) {
    (void)c; (void)u; (void)nu; (void)k; (void)nk; (void)dk; (void)du; return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer o[], const fmi2Real v[]) {
    (void)c; (void)vr; (void)n; (void)o; (void)v; return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer o[], fmi2Real v[]) {
    (void)c; (void)vr; (void)n; (void)o; (void)v; return fmi2Error;
}
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) { (void)c; (void)k; (void)v; return fmi2Discard; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    if (k != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = ((Src *)c)->t; return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) { (void)c; (void)k; (void)v; return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    (void)c; if (k != fmi2Terminated) return fmi2Discard; *v = fmi2False; return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) { (void)c; (void)k; (void)v; return fmi2Discard; }
