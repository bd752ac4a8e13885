/*
 * sk_params.c: validation of the kernel's flat parameters (sk_params_validate), with the rules,
 * the order and the message texts of stewart_core.params (unflatten_params -> make_params), so
 * the native FMU reports exactly what the Python API reports, e.g.
 *     invalid parameter platform.mass = -5.0: mass must be positive
 * Scalars are printed like Python's repr(float); vectors and tensors as [a, b, c] of those (as
 * params._fmt prints them).  Nothing here is a rule of its own: which value is checked against
 * what, in which order, with which message, is the list sk_checks, generated into
 * sk_param_layout.h from the parameter table (params.CHECKS: the rows' own bounds and tensors of
 * params.FIELDS and the rules across rows of params.CROSS_RULES); this file only computes what
 * each kind of check tests (norms, distances, eigenvalues, the legs at the home pose), as
 * params._Checking does.  tests/test_kernel_layout.py compares both on random parameter sets.
 */
#define SK_PARAM_LAYOUT_DEFINE_NAMES /* this translation unit defines sk_param_names and sk_checks */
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

static double norm3(const double *a) { return sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]); }

/* the leg from b to p at the home pose (eqs 1-4: L = X + R p - b), its length and direction */
static double home_leg(const double *home, const double *b, const double *p, double n[3]) {
    const double cx = cos(home[3]), sx = sin(home[3]), cy = cos(home[4]), sy = sin(home[4]);
    const double cz = cos(home[5]), sz = sin(home[5]);
    const double r[9] = {cz * cy, -sz * cx + cz * sy * sx, sz * sx + cz * sy * cx,
                         sz * cy, cz * cx + sz * sy * sx,  -cz * sx + sz * sy * cx,
                         -sy,     cy * sx,                 cy * cx};
    double L[3], length;
    int j;
    for (j = 0; j < 3; ++j) L[j] = home[j] + (r[3 * j] * p[0] + r[3 * j + 1] * p[1] + r[3 * j + 2] * p[2]) - b[j];
    length = norm3(L);
    for (j = 0; j < 3; ++j) n[j] = L[j] / length;
    return length;
}

/* one check of sk_checks (params._Checking, method of the same name): -1 if it holds, else its
 * index with the message in err */
static int run_check(const sk_check *c, const double prm[SK_N_PARAMS], char *err, size_t err_len) {
    const double *v = prm + c->index;
    char value[400], arg[128], arg2[40];
    double eig[3], n[3], length;
    switch (c->kind) {
    case SK_CHECK_BOUND:
        if (c->min_exclusive ? v[0] > c->min : v[0] >= c->min) return -1;
        fmt_repr(v[0], value, sizeof value);
        return fail(c->index, err, err_len, c->field, value, "%s", c->message);
    case SK_CHECK_INERTIA_DEFINITE:
    case SK_CHECK_INERTIA_TRIANGLE:
        sym_eigenvalues(v, eig);
        if (c->kind == SK_CHECK_INERTIA_DEFINITE ? eig[0] > 0.0
                                                 : !(eig[0] + eig[1] < eig[2] - SK_TRIANGLE_RTOL * (eig[0] + eig[1] + eig[2])))
            return -1;
        fmt_tensor(v, value, sizeof value);
        fmt_list(eig, 3, arg, sizeof arg);
        return fail(c->index, err, err_len, c->field, value, c->message, arg);
    case SK_CHECK_UNIT_NORM:
        length = norm3(v);
        if (!(fabs(length - 1.0) > SK_UNIT_TOL)) return -1;
        fmt_list(v, 3, value, sizeof value);
        return fail(c->index, err, err_len, c->field, value, c->message, length);
    case SK_CHECK_DISTINCT: {
        const double *w = prm + c->against[0];
        const double d[3] = {v[0] - w[0], v[1] - w[1], v[2] - w[2]};
        if (!(norm3(d) < SK_COINCIDENT_M)) return -1;
        fmt_list(v, 3, value, sizeof value);
        return fail(c->index, err, err_len, c->field, value, c->message, c->other);
    }
    case SK_CHECK_GREATER:
    case SK_CHECK_AT_MOST:
        if (c->kind == SK_CHECK_GREATER ? v[0] > prm[c->against[0]] : !(v[0] > prm[c->against[0]])) return -1;
        fmt_repr(v[0], value, sizeof value);
        fmt_repr(prm[c->against[0]], arg, sizeof arg);
        return fail(c->index, err, err_len, c->field, value, c->message, arg);
    case SK_CHECK_HOME_IN_STROKE: {
        const double lmin = prm[c->against[2]], lmax = prm[c->against[3]];
        length = home_leg(v, prm + c->against[0], prm + c->against[1], n);
        if (lmin <= length && length <= lmax) return -1;
        fmt_list(v, 6, value, sizeof value);
        fmt_repr(lmin, arg, sizeof arg);
        fmt_repr(lmax, arg2, sizeof arg2);
        return fail(c->index, err, err_len, c->field, value, c->message, c->leg + 1, length, arg, arg2);
    }
    case SK_CHECK_HOME_OFF_SINGULARITY: {
        double cross[3];
        home_leg(prm + c->against[0], prm + c->against[1], prm + c->against[2], n);
        cross[0] = n[1] * v[2] - n[2] * v[1];
        cross[1] = n[2] * v[0] - n[0] * v[2];
        cross[2] = n[0] * v[1] - n[1] * v[0];
        if (!(norm3(cross) < SK_HOME_MIN_SIN)) return -1;
        fmt_list(v, 3, value, sizeof value);
        return fail(c->index, err, err_len, c->field, value, c->message);
    }
    }
    return fail(c->index, err, err_len, c->field, "?", "unknown check kind %d", (int)c->kind);
}

int sk_params_validate(const double prm[SK_N_PARAMS], char *err, size_t err_len) {
    char value[40];
    int k;
    if (err != NULL && err_len > 0) err[0] = '\0';
    /* unflatten_params: every value a finite number */
    for (k = 0; k < SK_N_PARAMS; ++k)
        if (!isfinite(prm[k])) {
            fmt_repr(prm[k], value, sizeof value);
            return fail(k, err, err_len, sk_param_names[k], value, SK_RULE_FINITE);
        }
    /* then the checks of the parameter table, in make_params' order */
    for (k = 0; k < SK_N_CHECKS; ++k) {
        const int bad = run_check(&sk_checks[k], prm, err, err_len);
        if (bad >= 0) return bad;
    }
    return -1;
}
