/*
 * pose_source_model.c: the StewartPoseSource model behind the FMI framework (fmu_model.h): the
 * runner's trajectory kinds (pipelines/trajectories.py) as an FMU without inputs, its outputs pose,
 * pose_dot, pose_ddot at the current communication point (fmu/pose_source_interface.py).
 *
 *   p2p  (trajectory = 0): PointToPoint: start -> end along a straight line in pose space with the
 *        trapezoidal profile of trapezoid_profile (accel_fraction of the move accelerating, as much
 *        decelerating), at rest for `hold` before and after;
 *   sine (trajectory = 1): Sine: center + amplitude sin(2 pi frequency t + phase) per axis;
 *   csv  (trajectory = 2): CsvTrajectory: the runner's interpolant of a CSV file as a table of
 *        polynomials per segment (resources/trajectory.csv, fmu/pose_source_interface.py
 *        trajectory_table), read at initialization into the state; before the first and after the
 *        last sample the pose is held with zero derivatives, as the runner does.
 * The formulas are the runner's, in the same order of operations, so the samples agree with
 * pipelines.trajectories to rounding (tests/test_pose_source_fmu.py: 1e-12).
 * The parameters of the chosen kind are checked as the runner checks them, with a message naming
 * the parameter and its value.
 */
#define SP_DEFINE_VARIABLE_TABLE /* this file defines sp_variables[] (sp_variables.h) */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_model.h"
#include "sp_variables.h"

/* the csv kind's polynomials: segment i covers [breaks[i], breaks[i + 1]], axis a's value there is
 * sum_k coef[i][a][k] (t - breaks[i])^(degree - k) */
typedef struct {
    int32_t loaded, n_seg, degree, padding_;
    double breaks[SP_MAX_SEGMENTS + 1];
    double coef[SP_MAX_SEGMENTS][6][SP_MAX_DEGREE + 1];
} ps_table;

typedef struct {
    double values[SP_N_VARIABLES]; /* by value reference (fmu_model.h) */
    double time;                   /* current communication point [s] */
    double last_start;             /* start of the last accepted step [s], -inf if none */
    int32_t dirty;                 /* outputs stale w.r.t. time or parameters */
    int32_t padding_;
    ps_table table;                /* plain data in the state: an FMU state needs no file to restore */
} ps_state;

const size_t model_state_size = sizeof(ps_state);
const size_t model_work_size = 1;

void model_start(void *state, void *work) {
    ps_state *st = (ps_state *)state;
    (void)work;
    memset(st, 0, sizeof *st);
    fw_start_values(st->values, 0.0);
    st->last_start = -INFINITY;
    st->dirty = 1;
}

void model_setup(void *state, double start_time) {
    ((ps_state *)state)->time = start_time;
    ((ps_state *)state)->dirty = 1;
}

double model_time(const void *state) { return ((const ps_state *)state)->time; }

void model_set(void *state, void *work, fw_vr vr, double value) {
    ps_state *st = (ps_state *)state;
    (void)work;
    st->values[vr] = value;
    st->dirty = 1;
}

/* ------------------------------------------------------------------ parameters */

static int invalid(char *err, size_t n, int vr, double x, const char *rule) {
    char b[32];
    if (sp_variables[vr].type == SP_INTEGER) snprintf(b, sizeof b, "%.0f", x); /* an Integer reads as one */
    else fw_repr(b, x);
    snprintf(err, n, "invalid parameter %s = %s: %s", sp_variables[vr].name, b, rule);
    return 0;
}

/* The runner's checks of the chosen kind (PointToPoint.__init__, Sine.__init__).  1 if valid. */
static int check(const ps_state *st, char *err, size_t n) {
    const double *v = st->values;
    const double kind = v[SP_VR_TRAJECTORY];
    if (!(kind >= 0 && kind < SP_N_KINDS && kind == floor(kind)))
        return invalid(err, n, SP_VR_TRAJECTORY, kind, "must be one of " SP_KIND_CHOICES);
    if ((int)kind == SP_KIND_P2P) {
        for (int vr = SP_VR_P2P_START_X; vr <= SP_VR_P2P_HOLD; vr++)
            if (!isfinite(v[vr])) return invalid(err, n, vr, v[vr], "must be finite");
        const double move = v[SP_VR_P2P_MOVE], af = v[SP_VR_P2P_ACCEL_FRACTION], hold = v[SP_VR_P2P_HOLD];
        if (!(move > 0.0)) return invalid(err, n, SP_VR_P2P_MOVE, move, "must be > 0 s");
        if (!(af > 0.0 && af <= 0.5)) return invalid(err, n, SP_VR_P2P_ACCEL_FRACTION, af, "must be in (0, 0.5]");
        if (!(hold >= 0.0)) return invalid(err, n, SP_VR_P2P_HOLD, hold, "must be >= 0 s");
        /* the peak acceleration of the profile times the largest excursion must not overflow */
        double denom = af * (1.0 - af) * move * move, peak = denom > 0.0 ? 1.0 / denom : INFINITY, dmax = 1.0;
        for (int k = 0; k < 6; k++) { /* max(1, |end - start|), as np.max(..., initial=1.0) */
            double d = fabs(v[SP_VR_P2P_END_X + k] - v[SP_VR_P2P_START_X + k]);
            if (d > dmax) dmax = d;
        }
        if (!isfinite(peak * dmax))
            return invalid(err, n, SP_VR_P2P_MOVE, move, "is too short: the acceleration overflows");
    } else if ((int)kind == SP_KIND_SINE) {
        for (int vr = SP_VR_SINE_CENTER_X; vr <= SP_VR_SINE_PHASE_YAW; vr++)
            if (!isfinite(v[vr])) return invalid(err, n, vr, v[vr], "must be finite");
        for (int k = 0; k < 6; k++)
            if (!(v[SP_VR_SINE_FREQUENCY_X + k] >= 0.0))
                return invalid(err, n, SP_VR_SINE_FREQUENCY_X + k, v[SP_VR_SINE_FREQUENCY_X + k], "must be >= 0 Hz");
    }
    return 1;
}

/* 1 if `t` is a valid table (finite, increasing breakpoints, finite coefficients, sizes in range) */
static int table_ok(const ps_table *t) {
    if (t->n_seg < 1 || t->n_seg > SP_MAX_SEGMENTS || t->degree < 0 || t->degree > SP_MAX_DEGREE) return 0;
    for (int i = 0; i <= t->n_seg; i++)
        if (!isfinite(t->breaks[i]) || (i > 0 && !(t->breaks[i] > t->breaks[i - 1]))) return 0;
    for (int i = 0; i < t->n_seg; i++)
        for (int a = 0; a < 6; a++)
            for (int k = 0; k <= t->degree; k++)
                if (!isfinite(t->coef[i][a][k])) return 0;
    return 1;
}

/* Read resources/trajectory.csv into st->table.  1 if read; else 0 and a message naming the file (and
 * line).  Format (fmu/pose_source_interface.py, trajectory_table): '#' comment lines, "degree,K", one row
 * per segment (start, 6 (K + 1) coefficients), the end time alone on the last row. */
static int load_table(fw_instance *fw, ps_state *st, char *err, size_t n) {
    char path[4096], line[8192];
    ps_table *t = &st->table;
    if (!fw_resource_path(fw, SP_TABLE_FILE, path, sizeof path)) {
        snprintf(err, n, "trajectory = 2 (csv) needs the table resources/" SP_TABLE_FILE ", but the host gave no "
                 "local resource location");
        return 0;
    }
    FILE *f = fopen(path, "r");
    if (!f) {
        snprintf(err, n, "trajectory = 2 (csv): cannot open %s (write it with fmu.models.pose_source_with_trajectory)",
                 path);
        return 0;
    }
    memset(t, 0, sizeof *t);
    int lineno = 0, ended = 0, ok = 1;
    t->degree = -1;
    while (ok && fgets(line, sizeof line, f)) {
        lineno++;
        if (!strchr(line, '\n') && !feof(f)) {
            snprintf(err, n, "%s, line %d: longer than %zu characters", path, lineno, sizeof line - 1);
            ok = 0;
            break;
        }
        if (line[0] == '#' || line[0] == '\n' || line[0] == '\r' || line[0] == '\0') continue;
        if (t->degree < 0) {
            if (sscanf(line, "degree,%d", &t->degree) != 1 || t->degree < 0 || t->degree > SP_MAX_DEGREE) {
                snprintf(err, n, "%s, line %d: expected degree,K with K in 0..%d", path, lineno, SP_MAX_DEGREE);
                ok = 0;
            }
            continue;
        }
        if (ended) {
            snprintf(err, n, "%s, line %d: a row after the end time", path, lineno);
            ok = 0;
            break;
        }
        double x[1 + 6 * (SP_MAX_DEGREE + 1)];
        int count = 0, want = 1 + 6 * (t->degree + 1);
        char *p = line, *end;
        for (;;) {
            double v = strtod(p, &end);
            if (end == p || count == want) break;
            x[count++] = v;
            p = end;
            while (*p == ' ' || *p == '\t') p++;
            if (*p != ',') break;
            p++;
        }
        while (*p == ' ' || *p == '\t' || *p == '\r' || *p == '\n') p++;
        if (*p != '\0' || (count != want && count != 1)) {
            snprintf(err, n, "%s, line %d: expected %d numbers (a segment) or 1 (the end time)", path, lineno, want);
            ok = 0;
            break;
        }
        if (count == 1) {
            ended = 1;
        } else if (t->n_seg == SP_MAX_SEGMENTS) {
            snprintf(err, n, "%s, line %d: more than %d segments", path, lineno, SP_MAX_SEGMENTS);
            ok = 0;
            break;
        } else {
            for (int a = 0; a < 6; a++)
                for (int k = 0; k <= t->degree; k++) t->coef[t->n_seg][a][k] = x[1 + a * (t->degree + 1) + k];
        }
        t->breaks[t->n_seg] = x[0];
        if (!ended) t->n_seg++;
    }
    fclose(f);
    if (ok && !ended) {
        snprintf(err, n, "%s: no end time (the last row: one number)", path);
        ok = 0;
    }
    if (ok && !table_ok(t)) {
        snprintf(err, n, "%s: the segment times must increase and every number be finite", path);
        ok = 0;
    }
    t->loaded = ok;
    return ok;
}

/* The parameters checked, and the csv table read if that kind is chosen.  FW_OK or FW_ERROR (logged). */
static fw_status ensure_ready(fw_instance *fw, ps_state *st) {
    char err[8400];
    if (!check(st, err, sizeof err)) return fw_invalid(fw, err);
    if ((int)st->values[SP_VR_TRAJECTORY] == SP_KIND_CSV && !st->table.loaded && !load_table(fw, st, err, sizeof err))
        return fw_invalid(fw, err);
    return FW_OK;
}

fw_status model_exit_initialization(fw_instance *fw, void *state, void *work) {
    ps_state *st = (ps_state *)state;
    (void)work;
    st->table.loaded = 0; /* read anew: the message must come from this call */
    if (ensure_ready(fw, st) != FW_OK) return FW_ERROR;
    st->dirty = 1;
    return FW_OK;
}

fw_status model_tune(fw_instance *fw, void *state, void *work) {
    (void)fw; (void)state; (void)work;
    return FW_OK; /* no tunable parameters */
}

/* ------------------------------------------------------------------ samples */

/* pipelines.trajectories.trapezoid_profile at one time, same operations */
static void trapezoid(double tau, double move, double af, double *s, double *sd, double *sdd) {
    const double ta = af * move;
    const double v_max = 1.0 / (move - ta);
    const double acc = v_max / ta;
    tau = tau < 0.0 ? 0.0 : tau > move ? move : tau;
    const double rem = move - tau;
    if (tau < ta) {
        *s = 0.5 * acc * (tau * tau);
        *sd = acc * tau;
        *sdd = acc;
    } else if (rem < ta) {
        *s = 1.0 - 0.5 * acc * (rem * rem);
        *sd = acc * rem;
        *sdd = -acc;
    } else {
        *s = 0.5 * acc * (ta * ta) + v_max * (tau - ta);
        *sd = v_max;
        *sdd = 0.0;
    }
    if (tau <= 0.0 || tau >= move) *sd = *sdd = 0.0; /* exactly at rest outside the move */
}

static void evaluate(ps_state *st) {
    double *v = st->values;
    const double t = st->time;
    st->dirty = 0;
    if ((int)v[SP_VR_TRAJECTORY] == SP_KIND_P2P) {
        double s, sd, sdd;
        trapezoid(t - v[SP_VR_P2P_HOLD], v[SP_VR_P2P_MOVE], v[SP_VR_P2P_ACCEL_FRACTION], &s, &sd, &sdd);
        for (int k = 0; k < 6; k++) {
            const double start = v[SP_VR_P2P_START_X + k], delta = v[SP_VR_P2P_END_X + k] - start;
            v[SP_VR_POSE_X + k] = start + s * delta;
            v[SP_VR_POSE_DOT_X + k] = sd * delta;
            v[SP_VR_POSE_DDOT_X + k] = sdd * delta;
        }
    } else if ((int)v[SP_VR_TRAJECTORY] == SP_KIND_CSV) {
        const ps_table *tb = &st->table;
        const double first = tb->breaks[0], last = tb->breaks[tb->n_seg];
        const double tc = t < first ? first : t > last ? last : t;
        int lo = 0, hi = tb->n_seg - 1; /* the segment holding tc: the last one with breaks[i] <= tc */
        while (lo < hi) {
            int mid = (lo + hi + 1) / 2;
            if (tb->breaks[mid] <= tc) lo = mid;
            else hi = mid - 1;
        }
        const double x = tc - tb->breaks[lo];
        const int K = tb->degree, outside = t < first || t > last;
        for (int a = 0; a < 6; a++) {
            const double *c = tb->coef[lo][a];
            double p = 0.0, d1 = 0.0, d2 = 0.0; /* Horner for the value and its two derivatives */
            for (int k = 0; k <= K; k++) {
                d2 = d2 * x + 2.0 * d1;
                d1 = d1 * x + p;
                p = p * x + c[k];
            }
            v[SP_VR_POSE_X + a] = p;
            v[SP_VR_POSE_DOT_X + a] = outside ? 0.0 : d1;
            v[SP_VR_POSE_DDOT_X + a] = outside ? 0.0 : d2;
        }
    } else {
        const double two_pi = 2.0 * 3.14159265358979323846;
        for (int k = 0; k < 6; k++) {
            const double amp = v[SP_VR_SINE_AMPLITUDE_X + k], w = two_pi * v[SP_VR_SINE_FREQUENCY_X + k];
            const double arg = t * w + v[SP_VR_SINE_PHASE_X + k];
            const double sn = sin(arg), cs = cos(arg);
            v[SP_VR_POSE_X + k] = v[SP_VR_SINE_CENTER_X + k] + amp * sn;
            v[SP_VR_POSE_DOT_X + k] = amp * w * cs;
            v[SP_VR_POSE_DDOT_X + k] = -amp * w * w * sn;
        }
    }
}

fw_status model_refresh(fw_instance *fw, void *state, void *work, fw_mode mode) {
    ps_state *st = (ps_state *)state;
    (void)work;
    (void)mode;
    if (!st->dirty) return FW_OK;
    if (ensure_ready(fw, st) != FW_OK) return FW_ERROR; /* in initialization mode, with the parameters so far */
    evaluate(st);
    return FW_OK;
}

fw_status model_do_step(fw_instance *fw, void *state, void *work, double t, double h) {
    ps_state *st = (ps_state *)state;
    (void)work;
    if (!fw_step_ok(fw, t, h, st->last_start, !isfinite(t + h))) return FW_ERROR;
    st->last_start = t;
    st->time = t + h; /* the outputs at the new communication point, evaluated on the next get */
    st->dirty = 1;
    return FW_OK;
}

int model_restore(const void *state, void *work, fw_mode mode, char *why, size_t why_len) {
    const ps_state *st = (const ps_state *)state;
    char err[256];
    (void)work;
    if (!isfinite(st->time) || isnan(st->last_start) || st->last_start == INFINITY || (st->dirty & ~1)) {
        snprintf(why, why_len, "inconsistent time or flags");
        return 1;
    }
    for (int vr = SP_VR_POSE_X; vr < SP_N_VARIABLES; vr++)
        if (!isfinite(st->values[vr])) {
            snprintf(why, why_len, "output %s is not a finite number", sp_variables[vr].name);
            return 1;
        }
    if ((st->table.loaded & ~1) || (st->table.loaded && !table_ok(&st->table))) {
        snprintf(why, why_len, "the csv table is inconsistent");
        return 1;
    }
    if ((mode == FW_STEPPING || mode == FW_TERMINATED) && !check(st, err, sizeof err)) {
        snprintf(why, why_len, "%s", err);
        return 1;
    }
    if ((mode == FW_STEPPING || mode == FW_TERMINATED) && (int)st->values[SP_VR_TRAJECTORY] == SP_KIND_CSV &&
        !st->table.loaded) {
        snprintf(why, why_len, "a csv source without its table");
        return 1;
    }
    return 0;
}

FW_MODEL_WITHOUT_DIRECTIONAL_DERIVATIVE
