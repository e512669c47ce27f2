/* ptac_util.c - see ptac_util.h. */
#include "ptac_util.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

char *ptac_repr(double v, char *buf) {
    if (isnan(v)) { strcpy(buf, "nan"); return buf; }
    if (isinf(v)) { strcpy(buf, v > 0 ? "inf" : "-inf"); return buf; }
    if (v == 0.0) { strcpy(buf, signbit(v) ? "-0.0" : "0.0"); return buf; }
    char tmp[40];
    int prec;
    for (prec = 1; prec <= 17; ++prec) { /* shortest round trip, as Python's repr */
        snprintf(tmp, sizeof tmp, "%.*e", prec - 1, v);
        if (strtod(tmp, NULL) == v) break;
    }
    /* tmp = [-]d[.ddd]e[+-]XX: split the digits and the decimal exponent */
    char digits[24];
    int nd = 0, neg = 0;
    const char *p = tmp;
    if (*p == '-') { neg = 1; ++p; }
    for (; *p && *p != 'e'; ++p)
        if (*p != '.') digits[nd++] = *p;
    while (nd > 1 && digits[nd - 1] == '0') --nd; /* trailing zeros of the mantissa */
    digits[nd] = '\0';
    int e = atoi(p + 1);
    char *o = buf;
    if (neg) *o++ = '-';
    if (e < -4 || e >= 16) { /* exponent form: d[.ddd]e[+-]XX */
        *o++ = digits[0];
        if (nd > 1) { *o++ = '.'; memcpy(o, digits + 1, (size_t)(nd - 1)); o += nd - 1; }
        sprintf(o, "e%c%02d", e < 0 ? '-' : '+', e < 0 ? -e : e);
    } else if (e < 0) { /* 0.000ddd */
        *o++ = '0'; *o++ = '.';
        for (int i = 0; i < -e - 1; ++i) *o++ = '0';
        memcpy(o, digits, (size_t)nd); o += nd; *o = '\0';
    } else { /* ddd.ddd, at least one digit after the point */
        int i;
        for (i = 0; i <= e; ++i) *o++ = i < nd ? digits[i] : '0';
        *o++ = '.';
        if (nd > e + 1) { memcpy(o, digits + e + 1, (size_t)(nd - e - 1)); o += nd - e - 1; }
        else *o++ = '0';
        *o = '\0';
    }
    return buf;
}

char *ptac_fmt_g(double v, int prec, char *buf) {
    if (isnan(v)) { strcpy(buf, "nan"); return buf; }
    if (isinf(v)) { strcpy(buf, v > 0 ? "inf" : "-inf"); return buf; }
    snprintf(buf, 40, "%.*g", prec, v); /* C's %g is Python's 'g' for finite values */
    return buf;
}

char *ptac_msg(char *buf, size_t len, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, len, fmt, ap);
    va_end(ap);
    return buf;
}
