/* ptac_host3.c - a plain C FMI 3.0 Co-Simulation host for the native ptac-cosim FMI 3.0 FMUs.
 *
 * The FMI 3.0 twin of ptac_host.c (which see): it loads the FMUs' shared libraries (dlopen /
 * LoadLibrary, binaries/x86_64-linux or binaries/x86_64-windows), resolves every fmi3 function
 * and drives them through fmi3 calls alone. C99, the C library, <dlfcn.h> (or <windows.h>), the
 * FMI 3.0 headers and ptac_host_common.h (what it shares with ptac_host.c); nothing else. The same
 * CONFIG file (tests/native_host.py host_config):
 *
 *   ptac_host3 loop CONFIG     the closed loop: with 'fixed h' a fixed-step importer (every
 *                              step asks for h; with 'early_return 1' the instances are
 *                              created with earlyReturnAllowed and the plant steps to each
 *                              lastSuccessfulTime of the controller), else the tau grid of
 *                              ptac_host.c (no early return)
 *   ptac_host3 fuzz CONFIG     random fmi3 call sequences on each FMU of CONFIG
 *   ptac_host3 exports CONFIG  resolve every fmi3 function of every FMU, and stop
 *
 * Types (var lines): Float64, Int32, Enumeration (read and written with fmi3Get/SetInt64),
 * Boolean, String; 'istart' sets an Int32 or an Enumeration by its var line's type.
 *
 * loop prints 'key value' lines (a fixed-step loop accepts fmi3Warning, e.g. the fixed-step guard's): norm_x0, norm_at_1e-6 (at the first communication point at or
 * after T(1 - 1e-6)), time_at_1e-6, ratio_at_1e-6, norm_end, steps, early_returns, max_abs_u,
 * logged_errors, logged_warnings, failures; exit status 1 on a status other than fmi3OK, a
 * logged Error or Fatal, or a non-finite value. fuzz: as ptac_host.c, over the fmi3 functions;
 * exit status 1 on a Fatal, a status that is not an fmi3Status or a non-finite output read OK.
 */
#if !defined(_WIN32) && !defined(_POSIX_C_SOURCE)
#define _POSIX_C_SOURCE 200809L
#endif

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#ifdef _WIN32
#include <windows.h>
#else
#include <dlfcn.h>
#endif

#include "fmi3FunctionTypes.h"

/* ------------------------------------------------------------------------------- the fmi3 API */
#define FMI3_FUNCTIONS(X)                                                                                     \
    X(GetVersion) X(SetDebugLogging) X(InstantiateModelExchange) X(InstantiateCoSimulation)                  \
    X(InstantiateScheduledExecution) X(FreeInstance) X(EnterInitializationMode) X(ExitInitializationMode)    \
    X(EnterEventMode) X(Terminate) X(Reset) X(GetFloat32) X(GetFloat64) X(GetInt8) X(GetUInt8) X(GetInt16)  \
    X(GetUInt16) X(GetInt32) X(GetUInt32) X(GetInt64) X(GetUInt64) X(GetBoolean) X(GetString) X(GetBinary)   \
    X(GetClock) X(SetFloat32) X(SetFloat64) X(SetInt8) X(SetUInt8) X(SetInt16) X(SetUInt16) X(SetInt32)     \
    X(SetUInt32) X(SetInt64) X(SetUInt64) X(SetBoolean) X(SetString) X(SetBinary) X(SetClock)                \
    X(GetNumberOfVariableDependencies) X(GetVariableDependencies) X(GetFMUState) X(SetFMUState)              \
    X(FreeFMUState) X(SerializedFMUStateSize) X(SerializeFMUState) X(DeserializeFMUState)                    \
    X(GetDirectionalDerivative) X(GetAdjointDerivative) X(EnterConfigurationMode) X(ExitConfigurationMode)   \
    X(GetIntervalDecimal) X(GetIntervalFraction) X(GetShiftDecimal) X(GetShiftFraction)                      \
    X(SetIntervalDecimal) X(SetIntervalFraction) X(SetShiftDecimal) X(SetShiftFraction)                      \
    X(EvaluateDiscreteStates) X(UpdateDiscreteStates) X(EnterContinuousTimeMode) X(CompletedIntegratorStep)  \
    X(SetTime) X(SetContinuousStates) X(GetContinuousStateDerivatives) X(GetEventIndicators)                 \
    X(GetContinuousStates) X(GetNominalsOfContinuousStates) X(GetNumberOfEventIndicators)                    \
    X(GetNumberOfContinuousStates) X(EnterStepMode) X(GetOutputDerivatives) X(DoStep)                        \
    X(ActivateModelPartition)

#define ENUM_ENTRY(name) FN_##name,
enum { FMI3_FUNCTIONS(ENUM_ENTRY) FN_COUNT };
#define NAME_ENTRY(name) "fmi3" #name,
static const char *const FN_NAMES[FN_COUNT] = {FMI3_FUNCTIONS(NAME_ENTRY)};

typedef fmi3ValueReference HostVr;
#define HOST_NAME "ptac_host3"
#define HOST_FMU_FIELDS fmi3Instance c;
#define HOST_CONFIG_FIELDS double fixed; int early_return;
#include "ptac_host_common.h"

enum { VT_REAL, VT_INTEGER, VT_BOOLEAN, VT_STRING, VT_ENUM, VT_COUNT };

#define CALL(f, name) ((fmi3##name##TYPE *)(f)->fn[FN_##name])

static const char *const STATUS_NAMES[] = {"OK", "Warning", "Discard", "Error", "Fatal"};

static const char *status_name(fmi3Status s) { return ((int)s >= 0 && (int)s <= 4) ? STATUS_NAMES[s] : "(not a status)"; }

/* FMI 3.0's logger takes the message as it is (no printf format). */
static void logger(fmi3InstanceEnvironment ie, fmi3Status status, fmi3String category, fmi3String message) {
    Env *env = (Env *)ie;
    const char *text = message ? message : "(null)";
    if (env == NULL) {
        fprintf(stderr, "[%s] (no environment): %s\n", status_name(status), text);
        return;
    }
    if ((int)status >= 0 && (int)status <= 4) env->count[status]++;
    snprintf(env->last, sizeof env->last, "%s", text);
    if (env->verbose > 0 || (status >= fmi3Error && env->verbose == 0))
        fprintf(stderr, "[%s] %s (%s): %s\n", status_name(status), env->role, category ? category : "", text);
}

/* ------------------------------------------------------------------------------- config */
static void host_defaults(Config *cfg) { (void)cfg; }

static int host_directive(Config *cfg, const char *key, double value) {
    if (strcmp(key, "fixed") == 0) cfg->fixed = value;
    else if (strcmp(key, "early_return") == 0) cfg->early_return = (int)value;
    else if (strcmp(key, "repeat") == 0 || strcmp(key, "profile") == 0) return 1; /* ptac_host.c's */
    else return 0;
    return 1;
}

static int host_var_type(const char *s) {
    if (strcmp(s, "Float64") == 0) return VT_REAL;
    if (strcmp(s, "Int32") == 0) return VT_INTEGER;
    if (strcmp(s, "Enumeration") == 0) return VT_ENUM;
    if (strcmp(s, "Boolean") == 0) return VT_BOOLEAN;
    if (strcmp(s, "String") == 0) return VT_STRING;
    die("unknown FMI 3.0 variable type '%s'", s);
    return -1;
}

static const Var *var_of(const Fmu *m, fmi3ValueReference vr) {
    int i;
    for (i = 0; i < m->nvars; i++)
        if (m->vars[i].vr == vr) return &m->vars[i];
    return NULL;
}

/* ------------------------------------------------------------------------------- loading */
static void load(Fmu *m) {
    char path[PATH_LEN + 512];
    int i, missing = 0;
#ifdef _WIN32
    snprintf(path, sizeof path, "%s\\binaries\\x86_64-windows\\%s.dll", m->dir, m->id);
    m->lib = (void *)LoadLibraryA(path);
    if (!m->lib) die("LoadLibrary(%s) failed: error %lu", path, (unsigned long)GetLastError());
    for (i = 0; i < FN_COUNT; i++) m->fn[i] = (GenericFn)GetProcAddress((HMODULE)m->lib, FN_NAMES[i]);
#else
    snprintf(path, sizeof path, "%s/binaries/x86_64-linux/%s.so", m->dir, m->id);
    m->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!m->lib) die("dlopen failed: %s", dlerror());
    for (i = 0; i < FN_COUNT; i++) {
        void *sym = dlsym(m->lib, FN_NAMES[i]);
        GenericFn fn = NULL;
        if (sym) memcpy(&fn, &sym, sizeof fn < sizeof sym ? sizeof fn : sizeof sym); /* POSIX: same size */
        m->fn[i] = fn;
    }
#endif
    for (i = 0; i < FN_COUNT; i++)
        if (!m->fn[i]) {
            fprintf(stderr, "ptac_host3: %s (%s): %s not exported\n", m->role, m->id, FN_NAMES[i]);
            missing++;
        }
    if (missing) die("%s: %d fmi3 functions missing from %s", m->role, missing, path);
    if (strncmp(CALL(m, GetVersion)(), "3.", 2) != 0)
        die("%s: fmi3GetVersion() = %s, not 3.x", m->role, CALL(m, GetVersion)());
}

static fmi3Instance instantiate(Fmu *m, const char *name, int verbose, int early_return) {
    char res[PATH_LEN + 64];
    snprintf(res, sizeof res, "%s/resources/", m->dir);
    memset(&m->env, 0, sizeof m->env);
    m->env.role = m->role;
    m->env.verbose = verbose;
    m->c = CALL(m, InstantiateCoSimulation)(name, m->guid, res, fmi3False, fmi3True, fmi3False,
                                            early_return ? fmi3True : fmi3False, NULL, 0, &m->env, logger, NULL);
    return m->c;
}

/* ------------------------------------------------------------------------------- the loop */
static int failures = 0;
static int allow_warning = 0; /* the fixed-step loop: a warning (the fixed-step guard's) is logged, not a failure */

static void check(fmi3Status s, const Fmu *m, const char *call, double t) {
    if (s != fmi3OK && !(allow_warning && s == fmi3Warning)) {
        fprintf(stderr, "ptac_host3: %s %s at t = %.17g: %s (last message: %s)\n", m->role, call, t, status_name(s),
                m->env.last);
        failures++;
    }
}

static void set_start(Fmu *m, const Start *s) {
    const Var *v = var_of(m, s->vr);
    if (!s->integer) {
        check(CALL(m, SetFloat64)(m->c, &s->vr, 1, &s->value, 1), m, "fmi3SetFloat64 (start value)", 0.0);
    } else if (v != NULL && v->type == VT_ENUM) {
        fmi3Int64 k = (fmi3Int64)s->value;
        check(CALL(m, SetInt64)(m->c, &s->vr, 1, &k, 1), m, "fmi3SetInt64 (start value)", 0.0);
    } else {
        fmi3Int32 k = (fmi3Int32)s->value;
        check(CALL(m, SetInt32)(m->c, &s->vr, 1, &k, 1), m, "fmi3SetInt32 (start value)", 0.0);
    }
}

static void setup_instance(Fmu *m, const char *name, int verbose, int early_return, double stop) {
    int i;
    if (!instantiate(m, name, verbose, early_return))
        die("%s: fmi3InstantiateCoSimulation returned NULL (%s)", m->role, m->env.last);
    check(CALL(m, EnterInitializationMode)(m->c, fmi3False, 0.0, 0.0, fmi3True, stop), m,
          "fmi3EnterInitializationMode", 0.0);
    for (i = 0; i < m->nstarts; i++) set_start(m, &m->starts[i]);
    check(CALL(m, ExitInitializationMode)(m->c), m, "fmi3ExitInitializationMode", 0.0);
}

/* The next point of the tau grid of ptac_host.c after t (phase 1 in h_max steps while the tau rule
 * allows them, then tau-uniform onto T(1 - 1e-6) and T(1 - 1e-9), T, then steps <= h_max). */
static double tau_next(const Config *cfg, double t, long *i, double *ts, int *phase, long *j, long *J, double *span,
                       double end) {
    const double T = cfg->T, m6 = T * (1.0 - 1e-6), m9 = T * (1.0 - 1e-9);
    if (*phase == 1) {
        double next = (double)(*i + 1) * cfg->h_max;
        if (T - t >= cfg->h_max / -expm1(-cfg->dtau) && next < m6 - 1e-3 * cfg->h_max) {
            ++*i;
            return next;
        }
        *phase = 2;
        *ts = t;
        *span = log((T - t) / (T - m6));
        *J = (long)ceil(*span / cfg->dtau - 1e-12);
        if (*J < 1) *J = 1;
        *j = 0;
    }
    if (*phase == 2 || *phase == 3) {
        double mark = *phase == 2 ? m6 : m9;
        ++*j;
        if (*j < *J) return T - (T - *ts) * exp(-(double)*j * (*span / (double)*J));
        if (*phase == 2) {
            *phase = 3;
            *ts = m6;
            *span = log((T - m6) / (T - m9));
            *J = (long)ceil(*span / cfg->dtau - 1e-12);
            if (*J < 1) *J = 1;
            *j = 0;
        } else {
            *phase = 4;
        }
        return mark;
    }
    if (t < T) return T;
    {
        long m = (long)ceil((end - T) / cfg->h_max - 1e-9);
        double h = (end - T) / (double)(m < 1 ? 1 : m), next = t + h;
        return end - next < 1e-9 * h ? end : next;
    }
}

static int run_loop(Config *cfg) {
    Fmu *ctrl = fmu_by_role(cfg, "controller"), *plant = fmu_by_role(cfg, "plant");
    const int n = cfg->n;
    const double m6 = cfg->T * (1.0 - 1e-6);
    double end = cfg->end > 0 ? cfg->end : cfg->T * (1.0 - 1e-9);
    double x[MAX_N], x0n, n6 = -1.0, t6 = -1.0, nend, u = 0, umax = 0, t = 0.0, ts = 0.0, span = 0.0, start;
    long steps = 0, early = 0, i = 0, j = 0, J = 0, logged_errors, warnings;
    int phase = 1;
    const int er = cfg->fixed > 0 && cfg->early_return;
    if (n == 0 || !cfg->have_u) die("loop needs 'x' and 'u' lines");
    if (!(cfg->T > 0 && cfg->dtau > 0 && cfg->h_max > 0)) die("loop needs T, dtau, h_max > 0");
    allow_warning = cfg->fixed > 0;
    load(ctrl);
    load(plant);
    setup_instance(ctrl, "controller", cfg->verbose, er, end);
    setup_instance(plant, "plant", cfg->verbose, er, end);
    check(CALL(plant, GetFloat64)(plant->c, cfg->x_plant, (size_t)n, x, (size_t)n), plant, "fmi3GetFloat64(x)", 0.0);
    x0n = norm(x, n);
    start = now_seconds();
    while (t < end && !failures) {
        fmi3Boolean event = fmi3False, terminate = fmi3False, returned_early = fmi3False;
        fmi3Float64 last = t;
        double target = cfg->fixed > 0 ? (end - t < cfg->fixed * (1.0 + 1e-9) ? end : t + cfg->fixed)
                                       : tau_next(cfg, t, &i, &ts, &phase, &j, &J, &span, end);
        double reached;
        if (target > end) target = end;
        check(CALL(plant, GetFloat64)(plant->c, cfg->x_plant, (size_t)n, x, (size_t)n), plant, "fmi3GetFloat64(x)",
              t);
        check(CALL(ctrl, SetFloat64)(ctrl->c, cfg->x_ctrl, (size_t)n, x, (size_t)n), ctrl, "fmi3SetFloat64(x)", t);
        check(CALL(ctrl, GetFloat64)(ctrl->c, &cfg->u_ctrl, 1, &u, 1), ctrl, "fmi3GetFloat64(u)", t);
        check(CALL(plant, SetFloat64)(plant->c, &cfg->u_plant, 1, &u, 1), plant, "fmi3SetFloat64(u)", t);
        check(CALL(ctrl, DoStep)(ctrl->c, t, target - t, fmi3True, &event, &terminate, &returned_early, &last), ctrl,
              "fmi3DoStep", t);
        reached = returned_early ? last : target;
        if (returned_early) {
            early++;
            if (!(last > t && last < target)) {
                fprintf(stderr, "ptac_host3: early return at %.17g, outside (%.17g, %.17g)\n", last, t, target);
                failures++;
            }
        } else if (last != target) {
            fprintf(stderr, "ptac_host3: lastSuccessfulTime %.17g after a whole step to %.17g\n", last, target);
            failures++;
        }
        check(CALL(plant, DoStep)(plant->c, t, reached - t, fmi3True, &event, &terminate, &returned_early, &last),
              plant, "fmi3DoStep", t);
        if (fabs(u) > umax || !isfinite(u)) umax = fabs(u);
        t = reached;
        steps++;
        if (t6 < 0 && t >= m6) {
            check(CALL(plant, GetFloat64)(plant->c, cfg->x_plant, (size_t)n, x, (size_t)n), plant,
                  "fmi3GetFloat64(x)", t);
            n6 = norm(x, n);
            t6 = t;
        }
    }
    check(CALL(plant, GetFloat64)(plant->c, cfg->x_plant, (size_t)n, x, (size_t)n), plant, "fmi3GetFloat64(x)", end);
    nend = norm(x, n);
    for (i = 0; i < n; i++)
        if (!isfinite(x[i])) failures++;
    if (!isfinite(umax)) failures++;
    logged_errors = ctrl->env.count[fmi3Error] + ctrl->env.count[fmi3Fatal] + plant->env.count[fmi3Error] +
                    plant->env.count[fmi3Fatal];
    warnings = ctrl->env.count[fmi3Warning] + plant->env.count[fmi3Warning];
    check(CALL(ctrl, Terminate)(ctrl->c), ctrl, "fmi3Terminate", end);
    check(CALL(plant, Terminate)(plant->c), plant, "fmi3Terminate", end);
    CALL(ctrl, FreeInstance)(ctrl->c);
    CALL(plant, FreeInstance)(plant->c);
    unload(ctrl);
    unload(plant);
    printf("T %.17g\nend %.17g\nfixed %.17g\nearly_return %d\n", cfg->T, end, cfg->fixed, er);
    printf("steps %ld\nearly_returns %ld\nloop_seconds %.9g\n", steps, early, now_seconds() - start);
    printf("norm_x0 %.17g\ntime_at_1e-6 %.17g\nnorm_at_1e-6 %.17g\nnorm_end %.17g\n", x0n, t6, n6, nend);
    printf("ratio_at_1e-6 %.17g\nmax_abs_u %.17g\n", x0n > 0 ? n6 / x0n : n6, umax);
    printf("logged_errors %ld\nlogged_warnings %ld\nlast_message %s\nfailures %d\n", logged_errors, warnings,
           ctrl->env.last[0] ? ctrl->env.last : "-", failures);
    return failures || logged_errors ? 1 : 0;
}

/* ------------------------------------------------------------------------------- fuzzing */
struct Tally {
    long calls, status[5], bad_status, nonfinite, fatal, sequences, slow, early, bad_early;
    long per_fn[FN_COUNT][5];
};

static void fz_count(Fuzz *z, int fn, fmi3Status s) {
    z->tally->calls++;
    if ((int)s >= 0 && (int)s <= 4) {
        z->tally->status[s]++;
        z->tally->per_fn[fn][s]++;
    } else {
        z->tally->bad_status++;
        fprintf(stderr, "sequence %ld op %d: %s returned %d, not an fmi3Status\n", z->seq, z->op, FN_NAMES[fn], (int)s);
    }
    if (s == fmi3Fatal) {
        z->tally->fatal++;
        fprintf(stderr, "sequence %ld op %d (%s): %s returned fmi3Fatal: %s\n", z->seq, z->op, z->what, FN_NAMES[fn],
                z->m->env.last);
    }
    if (z->verbose) fprintf(stderr, "  #%d %s %s -> %s\n", z->op, FN_NAMES[fn], z->what, status_name(s));
}

/* every Float64 output, read after each call: finite whenever the read says OK or Warning */
static void fz_outputs(Fuzz *z) {
    fmi3ValueReference vrs[MAX_VARS];
    double values[MAX_VARS];
    int i, n = 0;
    fmi3Status s;
    for (i = 0; i < z->m->nvars; i++)
        if (z->m->vars[i].type == VT_REAL && strcmp(z->m->vars[i].causality, "output") == 0)
            vrs[n++] = z->m->vars[i].vr;
    if (n == 0) return;
    for (i = 0; i < n; i++) values[i] = 12345.0;
    z->what = "(outputs)";
    s = CALL(z->m, GetFloat64)(z->m->c, vrs, (size_t)n, values, (size_t)n);
    fz_count(z, FN_GetFloat64, s);
    if (s <= fmi3Warning)
        for (i = 0; i < n; i++)
            if (!isfinite(values[i])) {
                z->tally->nonfinite++;
                fprintf(stderr, "sequence %ld op %d: output vr %u = %g after a read with status %s\n", z->seq, z->op,
                        vrs[i], values[i], status_name(s));
            }
}

static void fz_deserialize(Fuzz *z, const fmi3Byte *buf, size_t size) {
    fmi3FMUState copy = NULL;
    fmi3Status s;
    z->what = "(deserialize)";
    s = CALL(z->m, DeserializeFMUState)(z->m->c, buf, size, &copy);
    fz_count(z, FN_DeserializeFMUState, s);
    if (s <= fmi3Warning && copy) {
        z->what = "(deserialized state)";
        fz_count(z, FN_SetFMUState, CALL(z->m, SetFMUState)(z->m->c, copy));
        fz_count(z, FN_FreeFMUState, CALL(z->m, FreeFMUState)(z->m->c, &copy));
    }
}

static void fz_serialize(Fuzz *z, int garble) {
    fmi3FMUState st = z->states[rng_int(&z->rng, 0, MAX_STATES - 1)];
    size_t size = 0, n;
    fmi3Byte *buf;
    fmi3Status s;
    if (!st) return;
    z->what = "(size)";
    s = CALL(z->m, SerializedFMUStateSize)(z->m->c, st, &size);
    fz_count(z, FN_SerializedFMUStateSize, s);
    if (s > fmi3Warning || size > (size_t)1 << 26) return;
    buf = (fmi3Byte *)malloc(size + 64);
    if (!buf) die("out of memory");
    z->what = "(serialize)";
    s = CALL(z->m, SerializeFMUState)(z->m->c, st, buf, size);
    fz_count(z, FN_SerializeFMUState, s);
    if (s <= fmi3Warning) {
        n = size;
        if (garble) n = mangle_state(&z->rng, (unsigned char *)buf, size, "PTACFM3");
        fz_deserialize(z, buf, n);
    }
    free(buf);
}

static void fz_set_parameter(Fuzz *z, double p_special) {
    const Var *v = fz_var(z, -1, "parameter");
    if (!v) return;
    z->what = v->name;
    if (v->type == VT_REAL) {
        double value = real_value(&z->rng, p_special);
        fz_count(z, FN_SetFloat64, CALL(z->m, SetFloat64)(z->m->c, &v->vr, 1, &value, 1));
    } else if (v->type == VT_INTEGER) {
        fmi3Int32 value = (fmi3Int32)rng_int(&z->rng, -2, 5);
        fz_count(z, FN_SetInt32, CALL(z->m, SetInt32)(z->m->c, &v->vr, 1, &value, 1));
    } else if (v->type == VT_ENUM) {
        fmi3Int64 value = (fmi3Int64)rng_int(&z->rng, -2, 5);
        fz_count(z, FN_SetInt64, CALL(z->m, SetInt64)(z->m->c, &v->vr, 1, &value, 1));
    } else if (v->type == VT_BOOLEAN) {
        fmi3Boolean value = rng_chance(&z->rng, 0.5);
        fz_count(z, FN_SetBoolean, CALL(z->m, SetBoolean)(z->m->c, &v->vr, 1, &value, 1));
    }
}

static void fz_init(Fuzz *z, double p_special) {
    double t0 = rng_chance(&z->rng, 0.85) ? 0.0 : special(&z->rng);
    fmi3Boolean stop_defined = rng_chance(&z->rng, 0.3);
    double stop = stop_defined ? real_value(&z->rng, 0.3) : 0.0;
    int k, nset = rng_chance(&z->rng, 0.5) ? (int)rng_int(&z->rng, 1, 4) : 0;
    z->what = "(init)";
    fz_count(z, FN_EnterInitializationMode,
             CALL(z->m, EnterInitializationMode)(z->m->c, rng_chance(&z->rng, 0.2), real_value(&z->rng, 0.5), t0,
                                                 stop_defined, stop));
    z->time = t0;
    for (k = 0; k < nset; k++) fz_set_parameter(z, p_special);
    z->what = "(init)";
    fz_count(z, FN_ExitInitializationMode, CALL(z->m, ExitInitializationMode)(z->m->c));
}

/* The functions of the other interfaces and modes: each must refuse cleanly. */
static void fz_unsupported(Fuzz *z) {
    Fmu *m = z->m;
    fmi3Instance c = m->c;
    fmi3ValueReference a = fz_vr(z, VT_REAL), b = fz_vr(z, VT_REAL);
    double seed = 1.0, out[4] = {0, 0, 0, 0};
    fmi3UInt64 u64[2] = {0, 0};
    fmi3IntervalQualifier q = fmi3IntervalNotYetKnown;
    fmi3Boolean f1, f2, f3, f4, f5;
    fmi3Int32 order = (fmi3Int32)rng_int(&z->rng, 0, 2);
    size_t nd = 0, ei = 0;
    fmi3ValueReference ind = 0;
    fmi3DependencyKind dk = fmi3Dependent;
    z->what = "(unsupported)";
    switch (rng_int(&z->rng, 0, 11)) {
    case 0:
        fz_count(z, FN_GetDirectionalDerivative, CALL(m, GetDirectionalDerivative)(c, &a, 1, &b, 1, &seed, 1, out, 1));
        fz_count(z, FN_GetAdjointDerivative, CALL(m, GetAdjointDerivative)(c, &a, 1, &b, 1, &seed, 1, out, 1));
        break;
    case 1: fz_count(z, FN_GetOutputDerivatives, CALL(m, GetOutputDerivatives)(c, &b, 1, &order, out, 1)); break;
    case 2:
        fz_count(z, FN_EnterEventMode, CALL(m, EnterEventMode)(c));
        fz_count(z, FN_EnterStepMode, CALL(m, EnterStepMode)(c));
        break;
    case 3:
        fz_count(z, FN_EnterConfigurationMode, CALL(m, EnterConfigurationMode)(c));
        fz_count(z, FN_ExitConfigurationMode, CALL(m, ExitConfigurationMode)(c));
        break;
    case 4:
        fz_count(z, FN_GetNumberOfVariableDependencies, CALL(m, GetNumberOfVariableDependencies)(c, a, &nd));
        fz_count(z, FN_GetVariableDependencies, CALL(m, GetVariableDependencies)(c, a, &ei, &ind, &ei, &dk, 1));
        break;
    case 5:
        fz_count(z, FN_GetIntervalDecimal, CALL(m, GetIntervalDecimal)(c, &a, 1, out, &q));
        fz_count(z, FN_GetIntervalFraction, CALL(m, GetIntervalFraction)(c, &a, 1, u64, u64 + 1, &q));
        fz_count(z, FN_GetShiftDecimal, CALL(m, GetShiftDecimal)(c, &a, 1, out));
        fz_count(z, FN_GetShiftFraction, CALL(m, GetShiftFraction)(c, &a, 1, u64, u64 + 1));
        break;
    case 6:
        fz_count(z, FN_SetIntervalDecimal, CALL(m, SetIntervalDecimal)(c, &a, 1, out));
        fz_count(z, FN_SetIntervalFraction, CALL(m, SetIntervalFraction)(c, &a, 1, u64, u64 + 1));
        fz_count(z, FN_SetShiftDecimal, CALL(m, SetShiftDecimal)(c, &a, 1, out));
        fz_count(z, FN_SetShiftFraction, CALL(m, SetShiftFraction)(c, &a, 1, u64, u64 + 1));
        break;
    case 7:
        fz_count(z, FN_EvaluateDiscreteStates, CALL(m, EvaluateDiscreteStates)(c));
        fz_count(z, FN_UpdateDiscreteStates, CALL(m, UpdateDiscreteStates)(c, &f1, &f2, &f3, &f4, &f5, out));
        break;
    case 8:
        fz_count(z, FN_EnterContinuousTimeMode, CALL(m, EnterContinuousTimeMode)(c));
        fz_count(z, FN_CompletedIntegratorStep, CALL(m, CompletedIntegratorStep)(c, fmi3True, &f1, &f2));
        fz_count(z, FN_SetTime, CALL(m, SetTime)(c, special(&z->rng)));
        break;
    case 9:
        fz_count(z, FN_SetContinuousStates, CALL(m, SetContinuousStates)(c, out, 2));
        fz_count(z, FN_GetContinuousStateDerivatives, CALL(m, GetContinuousStateDerivatives)(c, out, 2));
        fz_count(z, FN_GetEventIndicators, CALL(m, GetEventIndicators)(c, out, 2));
        fz_count(z, FN_GetContinuousStates, CALL(m, GetContinuousStates)(c, out, 2));
        fz_count(z, FN_GetNominalsOfContinuousStates, CALL(m, GetNominalsOfContinuousStates)(c, out, 2));
        break;
    case 10:
        fz_count(z, FN_GetNumberOfEventIndicators, CALL(m, GetNumberOfEventIndicators)(c, &nd));
        fz_count(z, FN_GetNumberOfContinuousStates, CALL(m, GetNumberOfContinuousStates)(c, &nd));
        fz_count(z, FN_ActivateModelPartition, CALL(m, ActivateModelPartition)(c, a, 0.0));
        break;
    default: { /* the types the FMU has no variable of */
        fmi3ValueReference vrs[2] = {a, b};
        float f32[2];
        fmi3Int8 i8[2];
        fmi3UInt8 u8[2];
        fmi3Int16 i16[2];
        fmi3UInt16 u16[2];
        fmi3UInt32 u32[2];
        fmi3String str[2];
        fmi3Binary bin[2];
        size_t sizes[2];
        fmi3Clock clk[2];
        fz_count(z, FN_GetFloat32, CALL(m, GetFloat32)(c, vrs, 2, f32, 2));
        fz_count(z, FN_GetInt8, CALL(m, GetInt8)(c, vrs, 2, i8, 2));
        fz_count(z, FN_GetUInt8, CALL(m, GetUInt8)(c, vrs, 2, u8, 2));
        fz_count(z, FN_GetInt16, CALL(m, GetInt16)(c, vrs, 2, i16, 2));
        fz_count(z, FN_GetUInt16, CALL(m, GetUInt16)(c, vrs, 2, u16, 2));
        fz_count(z, FN_GetUInt32, CALL(m, GetUInt32)(c, vrs, 2, u32, 2));
        fz_count(z, FN_GetUInt64, CALL(m, GetUInt64)(c, vrs, 2, u64, 2));
        fz_count(z, FN_GetString, CALL(m, GetString)(c, vrs, 2, str, 2));
        fz_count(z, FN_GetBinary, CALL(m, GetBinary)(c, vrs, 2, sizes, bin, 2));
        fz_count(z, FN_GetClock, CALL(m, GetClock)(c, vrs, 2, clk));
        fz_count(z, FN_SetFloat32, CALL(m, SetFloat32)(c, vrs, 2, f32, 2));
        fz_count(z, FN_SetInt8, CALL(m, SetInt8)(c, vrs, 2, i8, 2));
        fz_count(z, FN_SetUInt8, CALL(m, SetUInt8)(c, vrs, 2, u8, 2));
        fz_count(z, FN_SetInt16, CALL(m, SetInt16)(c, vrs, 2, i16, 2));
        fz_count(z, FN_SetUInt16, CALL(m, SetUInt16)(c, vrs, 2, u16, 2));
        fz_count(z, FN_SetUInt32, CALL(m, SetUInt32)(c, vrs, 2, u32, 2));
        fz_count(z, FN_SetUInt64, CALL(m, SetUInt64)(c, vrs, 2, u64, 2));
        str[0] = "prescribed";
        str[1] = "";
        fz_count(z, FN_SetString, CALL(m, SetString)(c, vrs, 2, str, 2));
        sizes[0] = sizes[1] = 0;
        bin[0] = bin[1] = NULL;
        fz_count(z, FN_SetBinary, CALL(m, SetBinary)(c, vrs, 2, sizes, bin, 2));
        clk[0] = clk[1] = fmi3ClockInactive;
        fz_count(z, FN_SetClock, CALL(m, SetClock)(c, vrs, 2, clk));
    }
    }
}

static void fz_op(Fuzz *z, double p_special) {
    Fmu *m = z->m;
    fmi3Instance c = m->c;
    fmi3ValueReference vrs[8];
    int r = (int)rng_int(&z->rng, 0, 99), k, nvr = (int)rng_int(&z->rng, 0, 4);
    size_t nvalues = (size_t)nvr;
    fmi3Status s;
    z->what = "";
    if (rng_chance(&z->rng, 0.03)) nvalues = (size_t)rng_int(&z->rng, 0, 8); /* a wrong nValues */
    if (nvalues > 8) nvalues = 8;
    if (r < 30) { /* doStep */
        double t = rng_chance(&z->rng, 0.06) ? special(&z->rng) : z->time, h;
        int how = (int)rng_int(&z->rng, 0, 19);
        fmi3Boolean event = fmi3True, terminate = fmi3True, early = fmi3True;
        fmi3Float64 last = -1.0;
        if (how < 12) h = STEPS[rng_int(&z->rng, 0, 11)];
        else if (how < 16) h = pow(10.0, rng_unit(&z->rng) * 16.0 - 15.0);
        else if (how < 18) h = fabs(plausible(&z->rng));
        else h = special(&z->rng);
        if (z->max_step > 0 && isfinite(h) && h > z->max_step && h < 1e300) h = z->max_step;
        if (z->max_step > 0 && isfinite(t) && fabs(t - z->time) > z->max_step && fabs(t) < 1e300) t = z->time;
        z->what = "(step)";
        s = CALL(m, DoStep)(c, t, h, rng_chance(&z->rng, 0.9), &event, &terminate, &early, &last);
        fz_count(z, FN_DoStep, s);
        if (s == fmi3OK && early) {
            z->tally->early++;
            if (!(last > t && last < t + h)) {
                z->tally->bad_early++;
                fprintf(stderr, "sequence %ld op %d: early return at %.17g, outside (%.17g, %.17g)\n", z->seq, z->op,
                        last, t, t + h);
            }
        }
        if (s == fmi3OK && t == z->time) z->time = early ? last : t + h;
    } else if (r < 50) { /* setFloat64 of an input (or anything) */
        const Var *v = fz_var(z, VT_REAL, rng_chance(&z->rng, 0.8) ? "input" : NULL);
        double values[8];
        int nv = 1;
        vrs[0] = v ? v->vr : 0u;
        if (rng_chance(&z->rng, 0.15)) {
            nv = (int)rng_int(&z->rng, 0, 8);
            for (k = 0; k < nv; k++) vrs[k] = fz_vr(z, VT_REAL);
        }
        for (k = 0; k < nv; k++) values[k] = real_value(&z->rng, p_special);
        z->what = "(setFloat64)";
        fz_count(z, FN_SetFloat64, CALL(m, SetFloat64)(c, vrs, (size_t)nv, values, (size_t)nv));
    } else if (r < 58) { /* setters of the other types, any variable */
        int which = (int)rng_int(&z->rng, 0, 2);
        for (k = 0; k < nvr; k++) vrs[k] = fz_vr(z, which == 0 ? VT_INTEGER : which == 1 ? VT_ENUM : VT_BOOLEAN);
        z->what = "(set)";
        if (which == 0) {
            fmi3Int32 v[8];
            for (k = 0; k < 8; k++) v[k] = (fmi3Int32)(rng_chance(&z->rng, 0.7) ? rng_int(&z->rng, -1, 4)
                                                                               : (long)(rng_next(&z->rng) & 0x7fffffff));
            fz_count(z, FN_SetInt32, CALL(m, SetInt32)(c, vrs, (size_t)nvr, v, nvalues));
        } else if (which == 1) {
            fmi3Int64 v[8];
            for (k = 0; k < 8; k++) v[k] = rng_chance(&z->rng, 0.7) ? rng_int(&z->rng, -1, 4) : (fmi3Int64)rng_next(&z->rng);
            fz_count(z, FN_SetInt64, CALL(m, SetInt64)(c, vrs, (size_t)nvr, v, nvalues));
        } else {
            fmi3Boolean v[8];
            for (k = 0; k < 8; k++) v[k] = rng_chance(&z->rng, 0.5);
            fz_count(z, FN_SetBoolean, CALL(m, SetBoolean)(c, vrs, (size_t)nvr, v, nvalues));
        }
    } else if (r < 68) { /* getters, known and unknown references */
        int which = (int)rng_int(&z->rng, 0, 3);
        for (k = 0; k < nvr; k++) vrs[k] = fz_vr(z, which == 0 ? VT_REAL : which == 1 ? VT_INTEGER : which == 2 ? VT_ENUM : VT_BOOLEAN);
        z->what = "(get)";
        if (which == 0) {
            double v[8];
            fz_count(z, FN_GetFloat64, CALL(m, GetFloat64)(c, vrs, (size_t)nvr, v, nvalues));
        } else if (which == 1) {
            fmi3Int32 v[8];
            fz_count(z, FN_GetInt32, CALL(m, GetInt32)(c, vrs, (size_t)nvr, v, nvalues));
        } else if (which == 2) {
            fmi3Int64 v[8];
            fz_count(z, FN_GetInt64, CALL(m, GetInt64)(c, vrs, (size_t)nvr, v, nvalues));
        } else {
            fmi3Boolean v[8];
            fz_count(z, FN_GetBoolean, CALL(m, GetBoolean)(c, vrs, (size_t)nvr, v, nvalues));
        }
    } else if (r < 73) { /* lifecycle in any order */
        int which = (int)rng_int(&z->rng, 0, 4);
        z->what = "(lifecycle)";
        if (which == 0)
            fz_count(z, FN_EnterInitializationMode,
                     CALL(m, EnterInitializationMode)(c, fmi3False, 0.0, rng_chance(&z->rng, 0.5) ? 0.0 : special(&z->rng),
                                                      fmi3False, 0.0));
        else if (which == 1) fz_count(z, FN_ExitInitializationMode, CALL(m, ExitInitializationMode)(c));
        else if (which == 2) fz_count(z, FN_Terminate, CALL(m, Terminate)(c));
        else if (which == 3) {
            fz_count(z, FN_Reset, CALL(m, Reset)(c));
            if (rng_chance(&z->rng, 0.7)) fz_init(z, p_special);
        } else {
            static const char *cats[] = {"logAll", "logStatusError", "nonsense", ""};
            fmi3String v[4];
            for (k = 0; k < nvr && k < 4; k++) v[k] = cats[rng_int(&z->rng, 0, 3)];
            fz_count(z, FN_SetDebugLogging, CALL(m, SetDebugLogging)(c, rng_chance(&z->rng, 0.5), (size_t)(nvr < 4 ? nvr : 4), v));
        }
    } else if (r < 80) {
        int slot = (int)rng_int(&z->rng, 0, MAX_STATES - 1);
        z->what = "(save)";
        fz_count(z, FN_GetFMUState, CALL(m, GetFMUState)(c, &z->states[slot]));
    } else if (r < 85) {
        fmi3FMUState st = z->states[rng_int(&z->rng, 0, MAX_STATES - 1)];
        z->what = "(restore)";
        if (st) fz_count(z, FN_SetFMUState, CALL(m, SetFMUState)(c, st));
    } else if (r < 87) {
        int slot = (int)rng_int(&z->rng, 0, MAX_STATES - 1);
        z->what = "(free state)";
        if (z->states[slot]) {
            fz_count(z, FN_FreeFMUState, CALL(m, FreeFMUState)(c, &z->states[slot]));
            z->states[slot] = NULL;
        }
    } else if (r < 90) {
        fz_serialize(z, 0);
    } else if (r < 95) {
        fz_serialize(z, 1);
    } else if (r < 96) {
        size_t n = (size_t)rng_int(&z->rng, 0, 4096), i;
        fmi3Byte *buf = (fmi3Byte *)malloc(n + 1);
        if (!buf) die("out of memory");
        for (i = 0; i < n; i++) buf[i] = (fmi3Byte)(rng_next(&z->rng) & 0xff);
        fz_deserialize(z, buf, n);
        free(buf);
    } else if (r < 99) {
        fz_unsupported(z);
    } else { /* a parameter after initialization, an output set, an unknown reference */
        const Var *v = fz_var(z, VT_REAL, rng_chance(&z->rng, 0.5) ? "parameter" : "output");
        double value = real_value(&z->rng, p_special);
        vrs[0] = v ? v->vr : 4294967295u;
        z->what = "(odd setFloat64)";
        fz_count(z, FN_SetFloat64, CALL(m, SetFloat64)(c, vrs, 1, &value, 1));
    }
}

static void fuzz_one(Config *cfg, Tally *tally, long seq) {
    Fuzz z;
    Fmu *m = &cfg->fmu[seq % cfg->nfmu];
    char name[64];
    int k, nops, early;
    double p_special;
    memset(&z, 0, sizeof z);
    z.m = m;
    z.tally = tally;
    z.seq = seq;
    z.verbose = cfg->verbose;
    z.max_step = cfg->max_step;
    z.rng.s = 0x5eedULL * (cfg->seed + 1) ^ (0x9E3779B97F4A7C15ULL * (unsigned long long)(seq + 1));
    rng_next(&z.rng);
    snprintf(name, sizeof name, "%s-%ld", m->role, seq);
    early = rng_chance(&z.rng, 0.5);
    if (z.verbose) fprintf(stderr, "sequence %ld on %s (%s), earlyReturnAllowed %d\n", seq, m->role, m->id, early);
    if (!instantiate(m, name, z.verbose ? 1 : -1, early)) die("%s: fmi3InstantiateCoSimulation returned NULL", m->role);
    p_special = (double[]){0.0, 0.1, 0.5}[rng_int(&z.rng, 0, 2)];
    if (rng_chance(&z.rng, 0.9)) fz_init(&z, p_special);
    nops = (int)rng_int(&z.rng, 1, cfg->ops > 0 ? cfg->ops : 1);
    for (k = 0; k < nops; k++) {
        z.op = k;
        fz_op(&z, p_special);
        fz_outputs(&z);
    }
    for (k = 0; k < MAX_STATES; k++)
        if (z.states[k]) CALL(m, FreeFMUState)(m->c, &z.states[k]);
    if (rng_chance(&z.rng, 0.5)) CALL(m, Terminate)(m->c);
    CALL(m, FreeInstance)(m->c);
    m->c = NULL;
    tally->sequences++;
}

static int run_fuzz(Config *cfg) {
    Tally *tally = (Tally *)calloc(1, sizeof(Tally));
    long i;
    int f, s;
    double start = now_seconds();
    if (!tally) die("out of memory");
    for (f = 0; f < cfg->nfmu; f++) load(&cfg->fmu[f]);
    for (i = 0; i < cfg->sequences; i++)
        if (cfg->only < 0 || cfg->only == i) {
            double t0 = now_seconds(), dt;
            fuzz_one(cfg, tally, i);
            dt = now_seconds() - t0;
            if (dt > 1.0) {
                tally->slow++;
                fprintf(stderr, "sequence %ld (%s) took %.1f s\n", i, cfg->fmu[i % cfg->nfmu].role, dt);
            }
        }
    for (f = 0; f < cfg->nfmu; f++) unload(&cfg->fmu[f]);
    printf("sequences %ld\ncalls %ld\n", tally->sequences, tally->calls);
    for (s = 0; s < 5; s++) printf("status_%s %ld\n", STATUS_NAMES[s], tally->status[s]);
    printf("not_a_status %ld\nfatal %ld\nnonfinite_outputs %ld\nearly_returns %ld\nbad_early_returns %ld\n",
           tally->bad_status, tally->fatal, tally->nonfinite, tally->early, tally->bad_early);
    printf("slow_sequences %ld\nseconds %.3f\n", tally->slow, now_seconds() - start);
    for (f = 0; f < FN_COUNT; f++)
        printf("calls_%s %ld %ld %ld %ld %ld\n", FN_NAMES[f], tally->per_fn[f][0], tally->per_fn[f][1],
               tally->per_fn[f][2], tally->per_fn[f][3], tally->per_fn[f][4]);
    s = tally->fatal || tally->nonfinite || tally->bad_status || tally->bad_early;
    free(tally);
    return s ? 1 : 0;
}

static int run_exports(Config *cfg) {
    int f;
    for (f = 0; f < cfg->nfmu; f++) {
        load(&cfg->fmu[f]); /* dies naming any missing function */
        printf("exports %s %s %d fmi3 functions, %s\n", cfg->fmu[f].role, cfg->fmu[f].id, FN_COUNT,
               CALL(&cfg->fmu[f], GetVersion)());
        unload(&cfg->fmu[f]);
    }
    return 0;
}

int main(int argc, char **argv) {
    static Config cfg;
    if (argc != 3) {
        fprintf(stderr, "usage: %s loop|fuzz|exports CONFIG\n", argv[0]);
        return 2;
    }
    read_config(argv[2], &cfg);
    if (strcmp(argv[1], "loop") == 0) return run_loop(&cfg);
    if (strcmp(argv[1], "fuzz") == 0) return run_fuzz(&cfg);
    if (strcmp(argv[1], "exports") == 0) return run_exports(&cfg);
    fprintf(stderr, "unknown command %s\n", argv[1]);
    return 2;
}
