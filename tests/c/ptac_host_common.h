/* ptac_host_common.h - what the two C test hosts (ptac_host.c: FMI 2.0, ptac_host3.c: FMI 3.0)
 * share: the config file and its types, the error exit, the clock, the random numbers and values
 * of the fuzzers, the garbling of FMU-state bytes. Static functions, compiled into each host (a
 * host is one C file: tests/native_host.py compiles it alone, and this header is found beside it).
 *
 * Before including it, a host defines what differs by FMI version:
 *   HOST_NAME            its program name, in error messages ("ptac_host", "ptac_host3")
 *   HostVr               its FMI version's value-reference type
 *   FN_COUNT             the number of FMI functions it resolves (Fmu.fn)
 *   HOST_FMU_FIELDS      the fields its Fmu has beyond these (e.g. FMI 2.0's callbacks)
 *   HOST_CONFIG_FIELDS   the directives' fields its Config has beyond these
 * and after it defines the config's hooks, declared here:
 *   host_var_type        a 'var' line's type name -> VT_* (die on an unknown one)
 *   host_defaults        its own directives' defaults
 *   host_directive       a 'key <number>' directive of its own: 1, or 0 if it knows none such
 */
#ifndef PTAC_HOST_COMMON_H
#define PTAC_HOST_COMMON_H

typedef void (*GenericFn)(void);

#define MAX_VARS 256
#define MAX_N 16
#define MAX_STATES 4
#define PATH_LEN 4096

typedef struct {
    int type; /* VT_* */
    HostVr vr;
    char causality[32];
    char name[64];
} Var;

typedef struct {
    HostVr vr;
    double value;
    int integer; /* 1: an Integer (Int32) or Enumeration start value */
} Start;

/* What an instance logged: counted by status, the last message kept. */
typedef struct {
    const char *role;
    int verbose;
    long count[6];
    char last[512];
} Env;

typedef struct {
    char role[32], id[256], guid[256], dir[PATH_LEN];
    void *lib;
    GenericFn fn[FN_COUNT];
    Var vars[MAX_VARS];
    int nvars;
    Start starts[MAX_VARS];
    int nstarts;
    Env env;
    HOST_FMU_FIELDS
} Fmu;

typedef struct {
    Fmu fmu[2];
    int nfmu;
    HostVr x_ctrl[MAX_N], x_plant[MAX_N], u_ctrl, u_plant;
    int n, have_u;
    double T, dtau, h_max, end;
    long sequences, only;
    unsigned long seed;
    int ops, verbose;
    double max_step;
    HOST_CONFIG_FIELDS
} Config;

static int host_var_type(const char *s);
static void host_defaults(Config *cfg);
static int host_directive(Config *cfg, const char *key, double value);

static void die(const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    fputs(HOST_NAME ": ", stderr);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
    exit(2);
}

/* ------------------------------------------------------------------------------- clock */
static double now_seconds(void) {
#ifdef _WIN32
    LARGE_INTEGER f, t;
    QueryPerformanceFrequency(&f);
    QueryPerformanceCounter(&t);
    return (double)t.QuadPart / (double)f.QuadPart;
#else
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
#endif
}

/* ------------------------------------------------------------------------------- config */
static void copy_text(char *dst, size_t cap, const char *src) {
    size_t n = strlen(src);
    if (n >= cap) n = cap - 1;
    memcpy(dst, src, n);
    dst[n] = '\0';
}

static char *trim(char *s) {
    char *e;
    while (*s == ' ' || *s == '\t') s++;
    e = s + strlen(s);
    while (e > s && (e[-1] == '\n' || e[-1] == '\r' || e[-1] == ' ' || e[-1] == '\t')) *--e = '\0';
    return s;
}

static Fmu *fmu_by_role(Config *cfg, const char *role) {
    int i;
    for (i = 0; i < cfg->nfmu; i++)
        if (strcmp(cfg->fmu[i].role, role) == 0) return &cfg->fmu[i];
    die("no 'fmu %s ...' line before its first use", role);
    return NULL;
}

static void read_config(const char *path, Config *cfg) {
    FILE *f = fopen(path, "r");
    char line[PATH_LEN + 512];
    int lineno = 0;
    if (!f) die("cannot open %s", path);
    memset(cfg, 0, sizeof *cfg);
    cfg->T = 1.0;
    cfg->dtau = 0.05;
    cfg->h_max = 0.01;
    cfg->end = -1.0;
    cfg->sequences = 100;
    cfg->only = -1;
    cfg->ops = 30;
    cfg->max_step = 10.0;
    host_defaults(cfg);
    while (fgets(line, sizeof line, f)) {
        char key[32], a[256], b[256], c[256], d[256];
        char *s = trim(line);
        int off = 0;
        lineno++;
        if (*s == '#' || *s == '\0') continue;
        if (sscanf(s, "%31s%n", key, &off) != 1) continue;
        if (strcmp(key, "fmu") == 0) {
            Fmu *m;
            int o2 = 0;
            if (cfg->nfmu == 2) die("%s:%d: at most two FMUs", path, lineno);
            if (sscanf(s + off, "%255s %255s %255s %n", a, b, c, &o2) != 3 || s[off + o2] == '\0')
                die("%s:%d: fmu <role> <modelIdentifier> <guid> <directory>", path, lineno);
            m = &cfg->fmu[cfg->nfmu++];
            copy_text(m->role, sizeof m->role, a);
            copy_text(m->id, sizeof m->id, b);
            copy_text(m->guid, sizeof m->guid, c);
            copy_text(m->dir, sizeof m->dir, s + off + o2);
        } else if (strcmp(key, "var") == 0) {
            Fmu *m;
            unsigned long vr;
            Var *v;
            d[0] = '\0';
            if (sscanf(s + off, "%255s %255s %lu %255s %255s", a, b, &vr, c, d) < 4)
                die("%s:%d: var <role> <type> <vr> <causality> [name]", path, lineno);
            m = fmu_by_role(cfg, a);
            if (m->nvars == MAX_VARS) die("%s:%d: too many variables", path, lineno);
            v = &m->vars[m->nvars++];
            v->type = host_var_type(b);
            v->vr = (HostVr)vr;
            copy_text(v->causality, sizeof v->causality, c);
            copy_text(v->name, sizeof v->name, d);
        } else if (strcmp(key, "start") == 0 || strcmp(key, "istart") == 0) {
            Fmu *m;
            unsigned long vr;
            double value;
            if (sscanf(s + off, "%255s %lu %lf", a, &vr, &value) != 3)
                die("%s:%d: %s <role> <vr> <value>", path, lineno, key);
            m = fmu_by_role(cfg, a);
            if (m->nstarts == MAX_VARS) die("%s:%d: too many start values", path, lineno);
            m->starts[m->nstarts].vr = (HostVr)vr;
            m->starts[m->nstarts].value = value;
            m->starts[m->nstarts].integer = key[0] == 'i';
            m->nstarts++;
        } else if (strcmp(key, "x") == 0) {
            unsigned long cv, pv;
            if (cfg->n == MAX_N) die("%s:%d: too many states", path, lineno);
            if (sscanf(s + off, "%lu %lu", &cv, &pv) != 2) die("%s:%d: x <controller vr> <plant vr>", path, lineno);
            cfg->x_ctrl[cfg->n] = (HostVr)cv;
            cfg->x_plant[cfg->n] = (HostVr)pv;
            cfg->n++;
        } else if (strcmp(key, "u") == 0) {
            unsigned long cv, pv;
            if (sscanf(s + off, "%lu %lu", &cv, &pv) != 2) die("%s:%d: u <controller vr> <plant vr>", path, lineno);
            cfg->u_ctrl = (HostVr)cv;
            cfg->u_plant = (HostVr)pv;
            cfg->have_u = 1;
        } else {
            double value;
            if (sscanf(s + off, "%lf", &value) != 1) die("%s:%d: %s <number>", path, lineno, key);
            if (strcmp(key, "T") == 0) cfg->T = value;
            else if (strcmp(key, "dtau") == 0) cfg->dtau = value;
            else if (strcmp(key, "h_max") == 0) cfg->h_max = value;
            else if (strcmp(key, "end") == 0) cfg->end = value;
            else if (strcmp(key, "sequences") == 0) cfg->sequences = (long)value;
            else if (strcmp(key, "seed") == 0) cfg->seed = (unsigned long)value;
            else if (strcmp(key, "ops") == 0) cfg->ops = (int)value;
            else if (strcmp(key, "only") == 0) cfg->only = (long)value;
            else if (strcmp(key, "verbose") == 0) cfg->verbose = (int)value;
            else if (strcmp(key, "max_step") == 0) cfg->max_step = value;
            else if (!host_directive(cfg, key, value)) die("%s:%d: unknown directive '%s'", path, lineno, key);
        }
    }
    fclose(f);
    if (cfg->nfmu == 0) die("%s: no 'fmu' line", path);
}

/* ------------------------------------------------------------------------------- loading */
static void unload(Fmu *m) {
    if (!m->lib) return;
#ifdef _WIN32
    FreeLibrary((HMODULE)m->lib);
#else
    dlclose(m->lib);
#endif
    m->lib = NULL;
}

static double norm(const double *x, int n) {
    double s = 0.0;
    int i;
    for (i = 0; i < n; i++) s += x[i] * x[i];
    return sqrt(s);
}

/* ------------------------------------------------------------------------------- fuzz values */
typedef struct {
    unsigned long long s;
} Rng;

static unsigned long long rng_next(Rng *r) { /* splitmix64 */
    unsigned long long z = (r->s += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

static long rng_int(Rng *r, long lo, long hi) { /* [lo, hi] */
    return lo + (long)(rng_next(r) % (unsigned long long)(hi - lo + 1));
}

static double rng_unit(Rng *r) { return (double)(rng_next(r) >> 11) * (1.0 / 9007199254740992.0); }

static int rng_chance(Rng *r, double p) { return rng_unit(r) < p; }

static double special(Rng *r) {
    static const double values[] = {0.0, -0.0, 1e300, -1e300, 1e-300, -1e-300, 5e-324, 1.7976931348623157e308,
                                    -1.0, 1.0, 2.0, 0.5, 1e-9, 1e9};
    int k = (int)rng_int(r, 0, 16);
    if (k == 14) return nan("");
    if (k == 15) return HUGE_VAL;
    if (k == 16) return -HUGE_VAL;
    return values[k];
}

static double plausible(Rng *r) {
    switch (rng_int(r, 0, 3)) {
    case 0: return rng_unit(r) * 2.0 - 1.0;
    case 1: return (rng_chance(r, 0.5) ? -1.0 : 1.0) * pow(10.0, rng_unit(r) * 12.0 - 6.0);
    case 2: return 0.2 * (rng_unit(r) * 2.0 - 1.0);
    default: return special(r);
    }
}

static double real_value(Rng *r, double p_special) { return rng_chance(r, p_special) ? special(r) : plausible(r); }

static const double STEPS[] = {1e-15, 1e-12, 1e-9, 1e-6, 1e-4, 1e-3, 0.01, 0.05, 0.1, 0.5, 1.0, 10.0};

/* ------------------------------------------------------------------------------- fuzzing */
typedef struct Tally Tally; /* the host's counts */

/* One fuzzed sequence on one FMU instance. */
typedef struct {
    Fmu *m;
    Tally *tally;
    Rng rng;
    void *states[MAX_STATES]; /* the FMU states it holds (fmi2FMUstate, fmi3FMUState) */
    double time;
    long seq;
    int op, verbose;
    double max_step;
    const char *what;
} Fuzz;

/* A random variable of the type (any: type < 0) and causality (any: NULL), or NULL if none. */
static const Var *fz_var(Fuzz *z, int type, const char *causality) {
    int i, n = 0, pick;
    for (i = 0; i < z->m->nvars; i++)
        if ((type < 0 || z->m->vars[i].type == type) &&
            (causality == NULL || strcmp(z->m->vars[i].causality, causality) == 0))
            n++;
    if (n == 0) return NULL;
    pick = (int)rng_int(&z->rng, 0, n - 1);
    for (i = 0; i < z->m->nvars; i++)
        if ((type < 0 || z->m->vars[i].type == type) &&
            (causality == NULL || strcmp(z->m->vars[i].causality, causality) == 0) && pick-- == 0)
            return &z->m->vars[i];
    return NULL;
}


/* A value reference of a variable of the type (mostly), of any variable, or of none. */
static HostVr fz_vr(Fuzz *z, int type) {
    static const HostVr unknown[] = {9999u, 2147483647u, 4294967295u, 100000u};
    const Var *v;
    if (rng_chance(&z->rng, 0.12)) return unknown[rng_int(&z->rng, 0, 3)];
    v = fz_var(z, rng_chance(&z->rng, 0.85) ? type : -1, NULL);
    return v ? v->vr : 0u;
}


/* A serialized FMU state's bytes garbled (one of four ways). */
static void garble_bytes(Rng *r, unsigned char *buf, size_t size) {
    size_t k, flips = (size_t)rng_int(r, 1, 8);
    if (size == 0) return;
    switch (rng_int(r, 0, 3)) {
    case 0: /* random bytes flipped */
        for (k = 0; k < flips; k++) buf[rng_next(r) % size] ^= (unsigned char)(1 + rng_int(r, 0, 254));
        break;
    case 1: /* an aligned double replaced by an odd value */
        if (size >= sizeof(double)) {
            double v = special(r);
            size_t at = (size_t)(rng_next(r) % (size / sizeof(double))) * sizeof(double);
            memcpy(buf + at, &v, sizeof v);
        }
        break;
    case 2: /* an aligned int replaced */
        if (size >= sizeof(int)) {
            static const int ints[] = {-1, 0, 1, 2, 7, 1000, 2147483647, -2147483647 - 1, 65536};
            size_t at = (size_t)(rng_next(r) % (size / sizeof(int))) * sizeof(int);
            memcpy(buf + at, &ints[rng_int(r, 0, 8)], sizeof(int));
        }
        break;
    default: /* everything random */
        for (k = 0; k < size; k++) buf[k] = (unsigned char)(rng_next(r) & 0xff);
    }
}

/* The native FMU state's header (ptac_cosim/fmus/native/c/ptac_layer.c): the magic ("PTACFMU\0" or
 * "PTACFM3\0"), four uint32, the GUID (64 bytes), then at byte 88 the FNV-1a checksum of the bytes
 * from 96 on. Rewriting it for a garbled blob gets the garbage past the checksum to the state checks
 * (other layouts: untouched). */
static void reseal_state(unsigned char *buf, size_t size, const char *magic) {
    unsigned long long h = 14695981039346656037ULL;
    size_t i;
    if (size < 96 || memcmp(buf, magic, 8) != 0) return;
    for (i = 96; i < size; i++) {
        h ^= buf[i];
        h *= 1099511628211ULL;
    }
    memcpy(buf + 88, &h, sizeof h);
}

/* A serialized FMU state's size bytes in buf (room for 64 more) truncated, extended or garbled, then
 * (half the time) resealed for the magic's layout; the number of bytes to deserialize. */
static size_t mangle_state(Rng *r, unsigned char *buf, size_t size, const char *magic) {
    size_t n = size;
    int how = (int)rng_int(r, 0, 3);
    if (how == 0 && size > 0) n = (size_t)(rng_next(r) % size); /* truncated */
    else if (how == 1) {                                        /* extended */
        size_t k, extra = (size_t)rng_int(r, 1, 64);
        for (k = 0; k < extra; k++) buf[size + k] = (unsigned char)(rng_next(r) & 0xff);
        n = size + extra;
    } else
        garble_bytes(r, buf, size);
    if (rng_chance(r, 0.5)) reseal_state(buf, n, magic);
    return n;
}

#endif
