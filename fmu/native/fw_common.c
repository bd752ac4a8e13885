/*
 * fw_common.c: what both FMI frameworks (fmu_framework.c for FMI 2.0, fmu_framework3.c for FMI
 * 3.0) share and that names no FMI version: Python-style number text for messages (fw_repr, a
 * service for the model too, fmu_model.h), the byte format of FMU states (fw_state_*, with its
 * FNV-1a 64 checksum), and the joining of a resource folder and a file name into a local path
 * (fw_join_resource).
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

/* ------------------------------------------------------------------ FMU states */

#define FW_STATE_ID_FIELD 40u
#define FW_STATE_BOM 0x01020304u

size_t fw_state_bytes(size_t state_size) { return FW_STATE_HEADER_SIZE + state_size + 8u; }

void fw_state_write(const fw_state_format *f, int mode, const void *state, size_t state_size, unsigned char *buf) {
    size_t n = fw_state_bytes(state_size), id_len = strlen(f->id);
    memset(buf, 0, FW_STATE_HEADER_SIZE);
    memcpy(buf, f->magic, strlen(f->magic) + 1);
    uint32_t version = f->version, bom = FW_STATE_BOM;
    uint64_t size = n;
    int32_t mode32 = (int32_t)mode;
    memcpy(buf + 8, &version, 4);
    memcpy(buf + 12, &bom, 4);
    memcpy(buf + 16, &size, 8);
    memcpy(buf + 24, f->id, id_len < FW_STATE_ID_FIELD ? id_len : FW_STATE_ID_FIELD - 1);
    memcpy(buf + 64, &mode32, 4);
    memcpy(buf + FW_STATE_HEADER_SIZE, state, state_size);
    uint64_t sum = fw_fnv1a64(buf, n - 8);
    memcpy(buf + n - 8, &sum, 8);
}

int fw_state_read(const fw_state_format *f, const unsigned char *buf, size_t size, int n_modes, void *scratch,
                  size_t state_size, int *mode, char *why, size_t why_len) {
    size_t n = fw_state_bytes(state_size);
    if (!buf) {
        snprintf(why, why_len, "the state is NULL");
        return 1;
    }
    if (size < FW_STATE_HEADER_SIZE) {
        snprintf(why, why_len, "%zu bytes is shorter than the %u-byte header", size, FW_STATE_HEADER_SIZE);
        return 1;
    }
    if (memcmp(buf, f->magic, strlen(f->magic) + 1) != 0) {
        snprintf(why, why_len, "not %s (bad magic)", f->what);
        return 1;
    }
    uint32_t version, bom;
    uint64_t stored_size, sum;
    int32_t mode32;
    char id[FW_STATE_ID_FIELD + 1] = {0};
    memcpy(&version, buf + 8, 4);
    memcpy(&bom, buf + 12, 4);
    memcpy(&stored_size, buf + 16, 8);
    memcpy(id, buf + 24, FW_STATE_ID_FIELD);
    memcpy(&mode32, buf + 64, 4);
    if (version != f->version)
        snprintf(why, why_len, "format version %u, this FMU reads version %u", version, f->version);
    else if (bom != FW_STATE_BOM) snprintf(why, why_len, "written on a machine with another byte order");
    else if (stored_size != n || size != n)
        snprintf(why, why_len, "size %zu (header says %llu), expected %zu", size, (unsigned long long)stored_size, n);
    else if (strcmp(id, f->id) != 0)
        snprintf(why, why_len, "written by another FMU (%s %.40s, this FMU is %s)", f->id_name, id, f->id);
    else if (memcpy(&sum, buf + n - 8, 8), sum != fw_fnv1a64(buf, n - 8))
        snprintf(why, why_len, "checksum mismatch (corrupted bytes)");
    else if (mode32 < 0 || mode32 >= n_modes) snprintf(why, why_len, "invalid instance state %d", (int)mode32);
    else {
        memcpy(scratch, buf + FW_STATE_HEADER_SIZE, state_size);
        *mode = (int)mode32;
        return 0;
    }
    return 1;
}
