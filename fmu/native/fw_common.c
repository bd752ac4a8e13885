/*
 * fw_common.c: what both FMI frameworks (fmu_framework.c for FMI 2.0, fmu_framework3.c for FMI
 * 3.0) share and that names no FMI version: Python-style number text for messages (fw_repr, a
 * service for the model too, fmu_model.h) and the FNV-1a 64 checksum of serialized FMU states.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_model.h"
#include "fw_common.h"

const char *fw_repr(char *buf, double x) {
    if (isnan(x)) return strcpy(buf, "nan");
    if (isinf(x)) return strcpy(buf, x > 0 ? "inf" : "-inf");
    if (x == 0.0) return strcpy(buf, signbit(x) ? "-0.0" : "0.0");
    char digits[40];
    int prec = 1;
    for (; prec < 17; prec++) { /* shortest %.Ne that reads back exactly */
        snprintf(digits, sizeof digits, "%.*e", prec - 1, x);
        if (strtod(digits, NULL) == x) break;
    }
    snprintf(digits, sizeof digits, "%.*e", prec - 1, x);
    /* digits = [-]d[.ddd]e[+-]XX: split into sign, mantissa digits and exponent */
    const char *p = digits;
    int neg = (*p == '-');
    if (neg) p++;
    char mant[24];
    int nm = 0;
    for (; *p && *p != 'e'; p++)
        if (*p != '.') mant[nm++] = *p;
    mant[nm] = '\0';
    int exp10 = atoi(p + 1);
    char *o = buf;
    if (neg) *o++ = '-';
    if (exp10 < -4 || exp10 >= 16) { /* Python's repr switches to exponent notation here */
        *o++ = mant[0];
        if (nm > 1) { *o++ = '.'; memcpy(o, mant + 1, (size_t)(nm - 1)); o += nm - 1; }
        sprintf(o, "e%c%02d", exp10 < 0 ? '-' : '+', exp10 < 0 ? -exp10 : exp10);
    } else if (exp10 < 0) {
        *o++ = '0'; *o++ = '.';
        for (int i = 0; i < -exp10 - 1; i++) *o++ = '0';
        memcpy(o, mant, (size_t)nm); o += nm;
        *o = '\0';
    } else {
        int int_digits = exp10 + 1;
        for (int i = 0; i < int_digits; i++) *o++ = i < nm ? mant[i] : '0';
        *o++ = '.';
        if (nm > int_digits) { memcpy(o, mant + int_digits, (size_t)(nm - int_digits)); o += nm - int_digits; }
        else *o++ = '0';
        *o = '\0';
    }
    return buf;
}

uint64_t fw_fnv1a64(const unsigned char *p, size_t n) {
    uint64_t h = 0xcbf29ce484222325ull; /* FNV-1a 64 offset basis */
    for (size_t i = 0; i < n; i++) {
        h ^= p[i];
        h *= 0x100000001b3ull; /* FNV-1a 64 prime */
    }
    return h;
}
