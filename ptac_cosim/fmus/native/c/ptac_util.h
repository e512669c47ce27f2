/* ptac_util.h - small helpers shared by the native FMUs' C sources (no allocation, no globals).
 *
 * Messages of the native FMUs are the pythonfmu FMUs' messages, character for character, so
 * the numbers in them are formatted the way Python formats them: ptac_repr() is Python's
 * repr(float) (the shortest string that reads back to the same double), ptac_fmt_g() is
 * Python's format(v, ".<p>g").
 */
#ifndef PTAC_UTIL_H
#define PTAC_UTIL_H

#include <stddef.h>

#define PTAC_MSG_LEN 1024

/* The storage class of the numerics' helpers a test calls one by one: static in every build,
 * external under -DPTAC_EXPOSE_STATIC (tests/test_c_statics.py, through ctypes). */
#ifdef PTAC_EXPOSE_STATIC
#define PTAC_STATIC
#else
#define PTAC_STATIC static
#endif

/* repr(v) of a Python float into buf (at least 32 bytes): '0.1', '1e-05', '100.0', 'inf', 'nan'. */
char *ptac_repr(double v, char *buf);
/* format(v, '.<prec>g') of a Python float into buf (at least 40 bytes). */
char *ptac_fmt_g(double v, int prec, char *buf);
/* snprintf into a fixed buffer, always NUL-terminated; returns buf. */
char *ptac_msg(char *buf, size_t len, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

#endif
