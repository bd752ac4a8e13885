/*
 * fw_common.c: what both FMI frameworks (fmu_framework.c for FMI 2.0, fmu_framework3.c for FMI
 * 3.0) share and that names no FMI version: Python-style number text for messages (fw_repr, a
 * service for the model too, fmu_model.h), the FNV-1a 64 checksum of serialized FMU states, and
 * the joining of a resource folder and a file name into a local path (fw_join_resource).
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

static int hex_digit(char c) {
    return c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1;
}

const char *fw_join_resource(const char *location, int is_uri, const char *file, char *buf, size_t n) {
    size_t j = 0;
    const char *p = location;
    if (!location || !*location || !file || n == 0) return NULL;
    if (is_uri) { /* FMI 2.0: a file URI, "file:///C:/x/resources", "file:/x/resources", "file://localhost/x" */
        if (strncmp(p, "file:", 5) != 0) return NULL;
        p += 5;
        if (strncmp(p, "//", 2) == 0) {
            p += 2;
            if (strncmp(p, "localhost/", 10) == 0) p += 9;
            else if (*p != '/') return NULL; /* another host: not a local file */
        }
        if (p[0] == '/' && p[1] && p[2] == ':') p++; /* "/C:/..." -> "C:/..." */
    }
    for (; *p && j + 1 < n; p++) {
        int hi, lo;
        if (is_uri && *p == '%' && (hi = hex_digit(p[1])) >= 0 && (lo = hex_digit(p[2])) >= 0) {
            buf[j++] = (char)(hi * 16 + lo);
            p += 2;
        } else {
            buf[j++] = *p;
        }
    }
    if (j > 0 && buf[j - 1] != '/' && buf[j - 1] != '\\' && j + 1 < n) buf[j++] = '/';
    if (j + strlen(file) + 1 > n) return NULL;
    strcpy(buf + j, file);
    return buf;
}
