/*
 * sk_params.c: validation of the kernel's flat parameters (sk_params_validate), with the rules,
 * the order and the message texts of stewart_core.params (unflatten_params -> make_params), so
 * the native FMU reports exactly what the Python API reports, e.g.
 *     invalid parameter platform.mass = -5.0: mass must be positive
 * Scalars are printed like Python's repr(float); vectors and tensors as [a, b, c] of those (as
 * params._fmt prints them).  Nothing here is a rule of its own: the per-row bounds are the table
 * sk_row_rules and the messages of the checks across rows the SK_RULE_* formats, both generated
 * into sk_param_layout.h from params.FIELDS and vocabulary.PARAM_RULES; this file only computes
 * what those rules test (norms, distances, eigenvalues, the legs at the home pose).
 * tests/test_kernel_layout.py compares both implementations on random parameter sets.
 */
#define SK_PARAM_LAYOUT_DEFINE_NAMES /* this translation unit defines sk_param_names and sk_row_rules */
#include "stewart_kernel.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* the tolerances SK_TRIANGLE_RTOL, SK_UNIT_TOL, SK_COINCIDENT_M, SK_HOME_MIN_SIN are those of
 * stewart_core/vocabulary.py (generated into sk_param_layout.h) */

/* Python's repr(float): the shortest digits that round-trip, fixed notation for exponents in
 * [-4, 16) (with ".0" when there is no fraction), otherwise d.ddde+XX. */
static void fmt_repr(double x, char *buf, size_t len) {
    char tmp[40], digits[20];
    int prec, exp10, nd = 0, pos = 0;
    const char *p;
    if (isnan(x)) {
        snprintf(buf, len, "nan");
        return;
    }
    if (isinf(x)) {
        snprintf(buf, len, x < 0 ? "-inf" : "inf");
        return;
    }
    if (x == 0.0) {
        snprintf(buf, len, signbit(x) ? "-0.0" : "0.0");
        return;
    }
    for (prec = 1; prec <= 17; ++prec) {
        snprintf(tmp, sizeof tmp, "%.*e", prec - 1, x);
        if (strtod(tmp, NULL) == x) break;
    }
    /* tmp = [-]d[.ddd]e[+-]XX */
    p = tmp;
    if (*p == '-') {
        buf[pos++] = '-';
        ++p;
    }
    for (; *p != 'e'; ++p)
        if (*p != '.') digits[nd++] = *p;
    digits[nd] = '\0';
    exp10 = atoi(p + 1);
    if (exp10 >= -4 && exp10 < 16) {
        char out[64];
        int o = 0, i;
        if (exp10 < 0) {
            out[o++] = '0';
            out[o++] = '.';
            for (i = 0; i < -exp10 - 1; ++i) out[o++] = '0';
            for (i = 0; i < nd; ++i) out[o++] = digits[i];
        } else {
            for (i = 0; i <= exp10; ++i) out[o++] = i < nd ? digits[i] : '0';
            out[o++] = '.';
            if (nd > exp10 + 1)
                for (i = exp10 + 1; i < nd; ++i) out[o++] = digits[i];
            else
                out[o++] = '0';
        }
        out[o] = '\0';
        snprintf(buf + pos, len - (size_t)pos, "%s", out);
    } else if (nd == 1) {
        snprintf(buf + pos, len - (size_t)pos, "%ce%c%02d", digits[0], exp10 < 0 ? '-' : '+', abs(exp10));
    } else {
        snprintf(buf + pos, len - (size_t)pos, "%c.%se%c%02d", digits[0], digits + 1, exp10 < 0 ? '-' : '+',
                 abs(exp10));
    }
}

/* "[a, b, c]" of n values (reprs) */
static void fmt_list(const double *v, int n, char *buf, size_t len) {
    size_t used = 0;
    int i;
    char one[40];
    used += (size_t)snprintf(buf, len, "[");
    for (i = 0; i < n && used < len; ++i) {
        fmt_repr(v[i], one, sizeof one);
        used += (size_t)snprintf(buf + used, len - used, "%s%s", i ? ", " : "", one);
    }
    if (used < len) snprintf(buf + used, len - used, "]");
}

/* the full 3x3 of a symmetric tensor stored xx yy zz xy xz yz, as nested lists */
static void fmt_tensor(const double *i6, char *buf, size_t len) {
    double rows[3][3];
    char r[3][128];
    int i;
    rows[0][0] = i6[0], rows[0][1] = i6[3], rows[0][2] = i6[4];
    rows[1][0] = i6[3], rows[1][1] = i6[1], rows[1][2] = i6[5];
    rows[2][0] = i6[4], rows[2][1] = i6[5], rows[2][2] = i6[2];
    for (i = 0; i < 3; ++i) fmt_list(rows[i], 3, r[i], sizeof r[i]);
    snprintf(buf, len, "[%s, %s, %s]", r[0], r[1], r[2]);
}

/* "invalid parameter <field> = <value>: <reason...>" into err; returns index */
static int fail(int index, char *err, size_t err_len, const char *field, const char *value, const char *reason_fmt,
                ...) {
    if (err != NULL && err_len > 0) {
        char reason[400];
        va_list ap;
        va_start(ap, reason_fmt);
        vsnprintf(reason, sizeof reason, reason_fmt, ap);
        va_end(ap);
        snprintf(err, err_len, "invalid parameter %s = %s: %s", field, value, reason);
    }
    return index;
}

/* Eigenvalues (ascending) of a symmetric 3x3 (xx yy zz xy xz yz) by cyclic Jacobi rotations,
 * which are accurate to rounding (a diagonal tensor gives its diagonal exactly). */
static void sym_eigenvalues(const double *i6, double eig[3]) {
    double a[3][3];
    int sweep, p, q, r, i, j;
    a[0][0] = i6[0], a[1][1] = i6[1], a[2][2] = i6[2];
    a[0][1] = a[1][0] = i6[3];
    a[0][2] = a[2][0] = i6[4];
    a[1][2] = a[2][1] = i6[5];
    for (sweep = 0; sweep < 50; ++sweep) {
        const double off = fabs(a[0][1]) + fabs(a[0][2]) + fabs(a[1][2]);
        if (off == 0.0) break;
        for (p = 0; p < 2; ++p)
            for (q = p + 1; q < 3; ++q) {
                double theta, t, c, s;
                if (a[p][q] == 0.0) continue;
                theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                t = (theta >= 0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(theta * theta + 1.0));
                c = 1.0 / sqrt(t * t + 1.0);
                s = t * c;
                for (r = 0; r < 3; ++r) { /* A <- A J (columns p, q) */
                    const double arp = a[r][p], arq = a[r][q];
                    a[r][p] = c * arp - s * arq;
                    a[r][q] = s * arp + c * arq;
                }
                for (r = 0; r < 3; ++r) { /* A <- J^T A (rows p, q) */
                    const double apr = a[p][r], aqr = a[q][r];
                    a[p][r] = c * apr - s * aqr;
                    a[q][r] = s * apr + c * aqr;
                }
                a[p][q] = a[q][p] = 0.0;
            }
    }
    for (i = 0; i < 3; ++i) eig[i] = a[i][i];
    for (i = 0; i < 2; ++i) /* sort ascending */
        for (j = 0; j < 2 - i; ++j)
            if (eig[j] > eig[j + 1]) {
                const double t = eig[j];
                eig[j] = eig[j + 1];
                eig[j + 1] = t;
            }
}

/* params._check_inertia: positive definite, principal moments satisfy I1 + I2 >= I3 */
static int check_inertia(int index, const char *field, const double *i6, char *err, size_t err_len) {
    double eig[3];
    char value[400], moments[128];
    sym_eigenvalues(i6, eig);
    if (eig[0] > 0.0 && !(eig[0] + eig[1] < eig[2] - SK_TRIANGLE_RTOL * (eig[0] + eig[1] + eig[2]))) return -1;
    fmt_tensor(i6, value, sizeof value);
    fmt_list(eig, 3, moments, sizeof moments);
    if (!(eig[0] > 0.0)) return fail(index, err, err_len, field, value, SK_RULE_INERTIA_DEFINITE, moments);
    return fail(index, err, err_len, field, value, SK_RULE_INERTIA_TRIANGLE, moments);
}

static double norm3(const double *a) { return sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]); }

int sk_params_validate(const double prm[SK_N_PARAMS], char *err, size_t err_len) {
    char field[64], value[400], other[64];
    int i, j, k;
    double lmin, lmax;
    if (err != NULL && err_len > 0) err[0] = '\0';
    /* unflatten_params: every value a finite number */
    for (k = 0; k < SK_N_PARAMS; ++k)
        if (!isfinite(prm[k])) {
            fmt_repr(prm[k], value, sizeof value);
            return fail(k, err, err_len, sk_param_names[k], value, SK_RULE_FINITE);
        }
    /* make_params: unit U-joint axes */
    for (i = 0; i < SK_N_LEGS; ++i) {
        const double *u = prm + SK_P_LEG(i, SK_LEG_BASE_AXIS_X);
        const double norm = norm3(u);
        if (fabs(norm - 1.0) > SK_UNIT_TOL) {
            snprintf(field, sizeof field, "leg[%d].base_axis", i + 1);
            fmt_list(u, 3, value, sizeof value);
            return fail(SK_P_LEG(i, SK_LEG_BASE_AXIS_X), err, err_len, field, value, SK_RULE_UNIT_AXIS, norm);
        }
    }
    /* no two base joints, no two platform joints coincide */
    for (k = 0; k < 2; ++k) {
        const int off = k == 0 ? SK_LEG_BASE_JOINT_X : SK_LEG_PLATFORM_JOINT_X;
        const char *label = k == 0 ? "base_joint" : "platform_joint";
        for (i = 0; i < SK_N_LEGS; ++i)
            for (j = 0; j < i; ++j) {
                const double *a = prm + SK_P_LEG(i, off), *b = prm + SK_P_LEG(j, off);
                const double d[3] = {a[0] - b[0], a[1] - b[1], a[2] - b[2]};
                if (norm3(d) < SK_COINCIDENT_M) {
                    snprintf(field, sizeof field, "leg[%d].%s", i + 1, label);
                    snprintf(other, sizeof other, "leg[%d].%s", j + 1, label);
                    fmt_list(a, 3, value, sizeof value);
                    return fail(SK_P_LEG(i, off), err, err_len, field, value, SK_RULE_COINCIDENT, other);
                }
            }
    }
    /* the table's own rules, row by row in make_params' order (params.ROW_RULES, generated) */
    for (k = 0; k < SK_N_ROW_RULES; ++k) {
        const sk_row_rule *rule = &sk_row_rules[k];
        const double x = prm[rule->index];
        if (rule->kind == SK_ROW_INERTIA) {
            const int bad = check_inertia(rule->index, rule->field, prm + rule->index, err, err_len);
            if (bad >= 0) return bad;
        } else if (rule->min_exclusive ? !(x > rule->min) : x < rule->min) {
            fmt_repr(x, value, sizeof value);
            return fail(rule->index, err, err_len, rule->field, value, "%s", rule->reason);
        }
    }
    /* the checks across rows */
    lmin = prm[SK_P_STROKE_MIN_LENGTH];
    lmax = prm[SK_P_STROKE_MAX_LENGTH];
    if (!(lmax > lmin)) {
        fmt_repr(lmax, value, sizeof value);
        fmt_repr(lmin, other, sizeof other);
        return fail(SK_P_STROKE_MAX_LENGTH, err, err_len, "stroke.max_length", value, SK_RULE_STROKE_ORDER, other);
    }
    fmt_repr(lmax, other, sizeof other);
    for (i = 0; i < SK_N_LEGS; ++i)
        for (k = 0; k < 2; ++k) {
            const int com = SK_P_LEG(i, k == 0 ? SK_LEG_LOWER_COM_DISTANCE : SK_LEG_UPPER_COM_DISTANCE);
            if (prm[com] > lmax) {
                snprintf(field, sizeof field, "leg[%d].%s.com_distance", i + 1, k == 0 ? "lower" : "upper");
                fmt_repr(prm[com], value, sizeof value);
                return fail(com, err, err_len, field, value, SK_RULE_COM_IN_STROKE, other);
            }
        }
    /* params._check_home: every leg within the stroke and off its U-joint singularity at home */
    {
        const double *home = prm + SK_P_HOME_X;
        const double cx = cos(home[3]), sx = sin(home[3]), cy = cos(home[4]), sy = sin(home[4]);
        const double cz = cos(home[5]), sz = sin(home[5]);
        const double r[9] = {cz * cy, -sz * cx + cz * sy * sx, sz * sx + cz * sy * cx,
                             sz * cy, cz * cx + sz * sy * sx,  -cz * sx + sz * sy * cx,
                             -sy,     cy * sx,                 cy * cx};
        char smin[40];
        fmt_repr(lmin, smin, sizeof smin);
        for (i = 0; i < SK_N_LEGS; ++i) {
            const double *b = prm + SK_P_LEG(i, SK_LEG_BASE_JOINT_X), *u = prm + SK_P_LEG(i, SK_LEG_BASE_AXIS_X);
            const double *p = prm + SK_P_LEG(i, SK_LEG_PLATFORM_JOINT_X);
            double L[3], n[3], c[3], length;
            for (j = 0; j < 3; ++j) L[j] = home[j] + (r[3 * j] * p[0] + r[3 * j + 1] * p[1] + r[3 * j + 2] * p[2]) - b[j];
            length = norm3(L);
            if (!(lmin <= length && length <= lmax)) {
                fmt_list(home, 6, value, sizeof value);
                return fail(SK_P_HOME_X, err, err_len, "home", value, SK_RULE_HOME_IN_STROKE, i + 1, length, smin,
                            other);
            }
            for (j = 0; j < 3; ++j) n[j] = L[j] / length;
            c[0] = n[1] * u[2] - n[2] * u[1];
            c[1] = n[2] * u[0] - n[0] * u[2];
            c[2] = n[0] * u[1] - n[1] * u[0];
            if (norm3(c) < SK_HOME_MIN_SIN) {
                snprintf(field, sizeof field, "leg[%d].base_axis", i + 1);
                fmt_list(u, 3, value, sizeof value);
                return fail(SK_P_LEG(i, SK_LEG_BASE_AXIS_X), err, err_len, field, value, SK_RULE_HOME_OFF_SINGULARITY);
            }
        }
    }
    return -1;
}
