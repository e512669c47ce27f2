/* ptac_host.c - a plain C FMI 2.0 Co-Simulation host for the native ptac-cosim FMUs.
 *
 * The proof that a native FMU needs no Python: this program loads the FMUs' shared libraries
 * (dlopen / LoadLibrary), resolves every fmi2 function, and drives them through fmi2 calls
 * alone. C99, the C library, <dlfcn.h> (or <windows.h>), the FMI 2.0 headers and ptac_host_common.h
 * (what it shares with the FMI 3.0 host, ptac_host3.c); nothing else.
 *
 *   ptac_host loop CONFIG     the closed loop (controller + plant, Gauss-Seidel) on a tau grid
 *   ptac_host fuzz CONFIG     random FMI call sequences on each FMU of CONFIG (see fuzz_one)
 *   ptac_host exports CONFIG  resolve every fmi2 function of every FMU of CONFIG, and stop
 *
 * CONFIG is a text file, one directive a line ('#' starts a comment), written by
 * tests/test_native_host.py (or by hand) from the model descriptions:
 *
 *   fmu <role> <modelIdentifier> <guid> <unzipped FMU directory (rest of the line)>
 *   var <role> <Real|Integer|Boolean|String|Enumeration> <valueReference> <causality> <name>
 *   start <role> <valueReference> <real value>        (setReal before initialization)
 *   istart <role> <valueReference> <integer value>    (setInteger before initialization)
 *   x <controller input vr> <plant output vr>         (one line per state, x1 first)
 *   u <controller output vr> <plant input vr>
 *   T <prescribed time>      dtau <delta tau>      h_max <largest step>
 *   end <stop time>          (default T(1 - 1e-9); past it: one step onto T, then steps <= h_max)
 *   repeat <n>               (loop: run the whole loop n times, report the best per-step time)
 *   profile <0|1>            (loop: n more runs with a clock read around each FMU's calls: the
 *                            per-step time of the controller's calls and of the plant's)
 *   sequences <n>  seed <s>  ops <max calls a sequence>  only <sequence index>  verbose <0|1>
 *   max_step <h>             (fuzz: a finite step longer than h, or a communication point
 *                            farther than h from the instance's time, becomes h / that time;
 *                            default 10, the Python grammar's longest step; 0: no limit. A
 *                            controller step's RK4 sub-steps grow with h / 1e-3 outside the
 *                            prescribed mode: h = 1e9 is 1e12 sub-steps, i.e. a hang)
 *
 * loop: the grid is counter-based, as ptac_cosim.cosim.schedules.TauUniform: t_i = i h_max while
 * (T - t)(1 - e^-dtau) >= h_max, then t_j = T - (T - t_s) e^(-j dtau') in tau-uniform segments
 * that land exactly on T(1 - 1e-6) and on T(1 - 1e-9) (dtau' <= dtau), then T and on to 'end'.
 * Each step: plant x -> controller inputs, controller u -> plant input, doStep controller,
 * doStep plant. Prints 'key value' lines (norm_x0, norm_at_1e-6, norm_at_1e-9, norm_end,
 * steps, loop_seconds, per_step_us, ...). Exit status 1 on any status other than fmi2OK, on
 * any logged Error or Fatal, and on a non-finite value.
 *
 * fuzz: for sequence i (seed s) a fresh instance of FMU i mod (number of FMUs) gets up to
 * 'ops' random calls: every fmi2 function, odd and non-finite values, unknown value
 * references, calls in the wrong state, FMU states saved, restored, freed, serialized and
 * deserialized with garbled bytes. After each call every output is read; a read that returns
 * fmi2OK or fmi2Warning must give finite values. Prints counts; exit status 1 on any Fatal or
 * non-finite output (a crash is the sanitizer's or the kernel's to report).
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

#include "fmi2FunctionTypes.h"

/* ------------------------------------------------------------------------------- the fmi2 API */
#define FMI2_FUNCTIONS(X)                                                                          \
    X(GetTypesPlatform) X(GetVersion) X(SetDebugLogging) X(Instantiate) X(FreeInstance)           \
    X(SetupExperiment) X(EnterInitializationMode) X(ExitInitializationMode) X(Terminate) X(Reset) \
    X(GetReal) X(GetInteger) X(GetBoolean) X(GetString) X(SetReal) X(SetInteger) X(SetBoolean)    \
    X(SetString) X(GetFMUstate) X(SetFMUstate) X(FreeFMUstate) X(SerializedFMUstateSize)          \
    X(SerializeFMUstate) X(DeSerializeFMUstate) X(GetDirectionalDerivative)                       \
    X(SetRealInputDerivatives) X(GetRealOutputDerivatives) X(DoStep) X(CancelStep) X(GetStatus)  \
    X(GetRealStatus) X(GetIntegerStatus) X(GetBooleanStatus) X(GetStringStatus)

#define ENUM_ENTRY(name) FN_##name,
enum { FMI2_FUNCTIONS(ENUM_ENTRY) FN_COUNT };
#define NAME_ENTRY(name) "fmi2" #name,
static const char *const FN_NAMES[FN_COUNT] = {FMI2_FUNCTIONS(NAME_ENTRY)};

typedef fmi2ValueReference HostVr;
#define HOST_NAME "ptac_host"
#define HOST_FMU_FIELDS fmi2CallbackFunctions callbacks; fmi2Component c;
#define HOST_CONFIG_FIELDS int repeat, profile;
#include "ptac_host_common.h"

enum { VT_REAL, VT_INTEGER, VT_BOOLEAN, VT_STRING };

#define CALL(f, name) ((fmi2##name##TYPE *)(f)->fn[FN_##name])

static const char *const STATUS_NAMES[] = {"OK", "Warning", "Discard", "Error", "Fatal", "Pending"};

static const char *status_name(fmi2Status s) {
    return (s >= 0 && s <= 5) ? STATUS_NAMES[s] : "(not a status)";
}

/* ------------------------------------------------------------------------------- callbacks */
static void logger(fmi2ComponentEnvironment ce, fmi2String instance, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    Env *env = (Env *)ce;
    char text[512];
    va_list ap;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message ? message : "(null)", ap);
    va_end(ap);
    if (env == NULL) {
        fprintf(stderr, "[%s] (no environment) %s: %s\n", status_name(status), instance ? instance : "?", text);
        return;
    }
    if (status >= 0 && status <= 5) env->count[status]++;
    memcpy(env->last, text, sizeof env->last);
    if (env->verbose > 0 || (status >= fmi2Error && env->verbose == 0))
        fprintf(stderr, "[%s] %s %s (%s): %s\n", status_name(status), env->role, instance ? instance : "?",
                category ? category : "", text);
}

static void *allocate(size_t n, size_t size) { return calloc(n, size); }

/* ------------------------------------------------------------------------------- config */
static void host_defaults(Config *cfg) { cfg->repeat = 1; }

static int host_directive(Config *cfg, const char *key, double value) {
    if (strcmp(key, "repeat") == 0) cfg->repeat = (int)value;
    else if (strcmp(key, "profile") == 0) cfg->profile = (int)value;
    else return 0;
    return 1;
}

static int host_var_type(const char *s) {
    if (strcmp(s, "Real") == 0) return VT_REAL;
    if (strcmp(s, "Integer") == 0 || strcmp(s, "Enumeration") == 0) return VT_INTEGER;
    if (strcmp(s, "Boolean") == 0) return VT_BOOLEAN;
    if (strcmp(s, "String") == 0) return VT_STRING;
    die("unknown variable type '%s'", s);
    return -1;
}

/* ------------------------------------------------------------------------------- loading */
static void load(Fmu *m) {
    char path[PATH_LEN + 512];
    int i, missing = 0;
#ifdef _WIN32
    snprintf(path, sizeof path, "%s\\binaries\\win64\\%s.dll", m->dir, m->id);
    m->lib = (void *)LoadLibraryA(path);
    if (!m->lib) die("LoadLibrary(%s) failed: error %lu", path, (unsigned long)GetLastError());
    for (i = 0; i < FN_COUNT; i++) m->fn[i] = (GenericFn)GetProcAddress((HMODULE)m->lib, FN_NAMES[i]);
#else
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", m->dir, m->id);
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
            fprintf(stderr, "ptac_host: %s (%s): %s not exported\n", m->role, m->id, FN_NAMES[i]);
            missing++;
        }
    if (missing) die("%s: %d fmi2 functions missing from %s", m->role, missing, path);
    if (strcmp(CALL(m, GetTypesPlatform)(), fmi2TypesPlatform) != 0)
        die("%s: fmi2GetTypesPlatform() = %s, not %s", m->role, CALL(m, GetTypesPlatform)(), fmi2TypesPlatform);
    if (strcmp(CALL(m, GetVersion)(), "2.0") != 0)
        die("%s: fmi2GetVersion() = %s, not 2.0", m->role, CALL(m, GetVersion)());
}

static fmi2Component instantiate(Fmu *m, const char *name, int verbose) {
    char uri[PATH_LEN + 64];
    char *p;
#ifdef _WIN32
    snprintf(uri, sizeof uri, "file:///%s/resources", m->dir);
#else
    snprintf(uri, sizeof uri, "file://%s/resources", m->dir);
#endif
    for (p = uri; *p; p++)
        if (*p == '\\') *p = '/';
    memset(&m->env, 0, sizeof m->env);
    m->env.role = m->role;
    m->env.verbose = verbose;
    m->callbacks.logger = logger;
    m->callbacks.allocateMemory = allocate;
    m->callbacks.freeMemory = free;
    m->callbacks.stepFinished = NULL;
    m->callbacks.componentEnvironment = &m->env;
    m->c = CALL(m, Instantiate)(name, fmi2CoSimulation, m->guid, uri, &m->callbacks, fmi2False, fmi2True);
    return m->c;
}

/* ------------------------------------------------------------------------------- the loop */
static int failures = 0;

static void check(fmi2Status s, const Fmu *m, const char *call, double t) {
    if (s != fmi2OK) {
        fprintf(stderr, "ptac_host: %s %s at t = %.17g: %s (last message: %s)\n", m->role, call, t, status_name(s),
                m->env.last);
        failures++;
    }
}

typedef struct {
    double *t;
    size_t n, cap;
    size_t mark6, mark9; /* indices of T(1 - 1e-6) and T(1 - 1e-9) */
} Grid;

static void grid_push(Grid *g, double t) {
    if (g->n == g->cap) {
        g->cap = g->cap ? 2 * g->cap : 1024;
        g->t = (double *)realloc(g->t, g->cap * sizeof *g->t);
        if (!g->t) die("out of memory");
    }
    g->t[g->n++] = t;
}

/* tau-uniform points from t_s (exclusive) to 'mark' (inclusive, exactly), steps dtau' <= dtau */
static void grid_segment(Grid *g, double T, double ts, double mark, double dtau) {
    double span = log((T - ts) / (T - mark));
    long J = (long)ceil(span / dtau - 1e-12), j;
    if (J < 1) J = 1;
    for (j = 1; j < J; j++) grid_push(g, T - (T - ts) * exp(-(double)j * (span / (double)J)));
    grid_push(g, mark);
}

static void make_grid(Grid *g, double T, double dtau, double h_max, double end) {
    const double m6 = T * (1.0 - 1e-6), m9 = T * (1.0 - 1e-9);
    const double switch_distance = h_max / -expm1(-dtau);
    double t = 0.0;
    long i = 0;
    memset(g, 0, sizeof *g);
    grid_push(g, 0.0);
    /* phase 1: t_i = i h_max while the tau rule allows h_max */
    while (T - t >= switch_distance) {
        double next = (double)(i + 1) * h_max;
        if (next >= m6 - 1e-3 * h_max) break;
        i++;
        t = next;
        grid_push(g, t);
    }
    /* phase 2: tau-uniform, landing on T(1 - 1e-6), then on T(1 - 1e-9) */
    grid_segment(g, T, t, m6, dtau);
    g->mark6 = g->n - 1;
    grid_segment(g, T, m6, m9, dtau);
    g->mark9 = g->n - 1;
    /* the non-stop phase: one step onto T, then equal steps <= h_max landing on 'end' */
    if (end > m9) {
        grid_push(g, T);
        if (end > T) {
            long m = (long)ceil((end - T) / h_max - 1e-9), k;
            if (m < 1) m = 1;
            for (k = 1; k < m; k++) grid_push(g, T + (double)k * ((end - T) / (double)m));
            grid_push(g, end);
        }
    }
}

static void setup_instance(Fmu *m, const char *name, int verbose) {
    int i;
    if (!instantiate(m, name, verbose)) die("%s: fmi2Instantiate returned NULL (%s)", m->role, m->env.last);
    check(CALL(m, SetupExperiment)(m->c, fmi2False, 0.0, 0.0, fmi2False, 0.0), m, "fmi2SetupExperiment", 0.0);
    for (i = 0; i < m->nstarts; i++) {
        const Start *s = &m->starts[i];
        if (s->integer) {
            fmi2Integer v = (fmi2Integer)s->value;
            check(CALL(m, SetInteger)(m->c, &s->vr, 1, &v), m, "fmi2SetInteger (start value)", 0.0);
        } else {
            check(CALL(m, SetReal)(m->c, &s->vr, 1, &s->value), m, "fmi2SetReal (start value)", 0.0);
        }
    }
    check(CALL(m, EnterInitializationMode)(m->c), m, "fmi2EnterInitializationMode", 0.0);
    check(CALL(m, ExitInitializationMode)(m->c), m, "fmi2ExitInitializationMode", 0.0);
}

static int finite_all(const double *x, int n) {
    int i;
    for (i = 0; i < n; i++)
        if (!isfinite(x[i])) return 0;
    return 1;
}

static int run_loop(Config *cfg) {
    Fmu *ctrl = fmu_by_role(cfg, "controller"), *plant = fmu_by_role(cfg, "plant");
    const int n = cfg->n;
    double end = cfg->end > 0 ? cfg->end : cfg->T * (1.0 - 1e-9);
    double x[MAX_N], x0n = 0, n6 = 0, n9 = 0, nend = 0, u = 0, umax = 0, best = HUGE_VAL, total = 0;
    long logged_errors = 0, warnings = 0;
    Grid g;
    int rep;
    size_t k;
    if (n == 0 || !cfg->have_u) die("loop needs 'x' and 'u' lines");
    if (!(cfg->T > 0 && cfg->dtau > 0 && cfg->h_max > 0)) die("loop needs T, dtau, h_max > 0");
    make_grid(&g, cfg->T, cfg->dtau, cfg->h_max, end);
    load(ctrl);
    load(plant);
    const int nrep = cfg->repeat > 0 ? cfg->repeat : 1;
    double best_ctrl = HUGE_VAL, best_plant = HUGE_VAL;
    for (rep = 0; rep < nrep * (cfg->profile ? 2 : 1); rep++) {
        const int prof = rep >= nrep; /* the profiled runs come after the plain ones */
        double start, seconds, tc = 0.0, tp = 0.0, a = 0.0, b;
        setup_instance(ctrl, "controller", cfg->verbose);
        setup_instance(plant, "plant", cfg->verbose);
        check(CALL(plant, GetReal)(plant->c, cfg->x_plant, (size_t)n, x), plant, "fmi2GetReal(x)", 0.0);
        x0n = norm(x, n);
        umax = 0.0;
        start = now_seconds();
        for (k = 0; k + 1 < g.n; k++) {
            const double t = g.t[k], h = g.t[k + 1] - g.t[k];
#define LAP(acc)                 \
    if (prof) {                  \
        b = now_seconds();       \
        acc += b - a;            \
        a = b;                   \
    }
            if (prof) a = now_seconds();
            check(CALL(plant, GetReal)(plant->c, cfg->x_plant, (size_t)n, x), plant, "fmi2GetReal(x)", t);
            LAP(tp)
            check(CALL(ctrl, SetReal)(ctrl->c, cfg->x_ctrl, (size_t)n, x), ctrl, "fmi2SetReal(x)", t);
            check(CALL(ctrl, GetReal)(ctrl->c, &cfg->u_ctrl, 1, &u), ctrl, "fmi2GetReal(u)", t);
            LAP(tc)
            check(CALL(plant, SetReal)(plant->c, &cfg->u_plant, 1, &u), plant, "fmi2SetReal(u)", t);
            LAP(tp)
            check(CALL(ctrl, DoStep)(ctrl->c, t, h, fmi2True), ctrl, "fmi2DoStep", t);
            LAP(tc)
            check(CALL(plant, DoStep)(plant->c, t, h, fmi2True), plant, "fmi2DoStep", t);
            LAP(tp)
#undef LAP
            if (fabs(u) > umax || !isfinite(u)) umax = fabs(u);
            if (failures) break;
            if (k + 1 == g.mark6 || k + 1 == g.mark9) {
                check(CALL(plant, GetReal)(plant->c, cfg->x_plant, (size_t)n, x), plant, "fmi2GetReal(x)", g.t[k + 1]);
                if (k + 1 == g.mark6) n6 = norm(x, n);
                else n9 = norm(x, n);
            }
        }
        seconds = now_seconds() - start;
        check(CALL(plant, GetReal)(plant->c, cfg->x_plant, (size_t)n, x), plant, "fmi2GetReal(x)", end);
        nend = norm(x, n);
        if (!finite_all(x, n) || !isfinite(umax)) {
            fprintf(stderr, "ptac_host: non-finite state or control\n");
            failures++;
        }
        logged_errors += ctrl->env.count[fmi2Error] + ctrl->env.count[fmi2Fatal] + plant->env.count[fmi2Error] +
                         plant->env.count[fmi2Fatal];
        warnings += ctrl->env.count[fmi2Warning] + plant->env.count[fmi2Warning];
        check(CALL(ctrl, Terminate)(ctrl->c), ctrl, "fmi2Terminate", end);
        check(CALL(plant, Terminate)(plant->c), plant, "fmi2Terminate", end);
        CALL(ctrl, FreeInstance)(ctrl->c);
        CALL(plant, FreeInstance)(plant->c);
        if (prof) {
            if (tc < best_ctrl) best_ctrl = tc;
            if (tp < best_plant) best_plant = tp;
        } else {
            total += seconds;
            if (seconds < best) best = seconds;
        }
        if (failures) break;
    }
    unload(ctrl);
    unload(plant);
    printf("T %.17g\ndtau %.17g\nh_max %.17g\nend %.17g\n", cfg->T, cfg->dtau, cfg->h_max, end);
    printf("grid_points %lu\nmark_1e-6 %.17g\nmark_1e-9 %.17g\n", (unsigned long)g.n, g.t[g.mark6], g.t[g.mark9]);
    printf("steps %lu\nsteps_to_1e-6 %lu\nsteps_to_1e-9 %lu\n", (unsigned long)(g.n - 1), (unsigned long)g.mark6,
           (unsigned long)g.mark9);
    printf("norm_x0 %.17g\nnorm_at_1e-6 %.17g\nnorm_at_1e-9 %.17g\nnorm_end %.17g\n", x0n, n6, n9, nend);
    printf("ratio_at_1e-6 %.17g\nmax_abs_u %.17g\n", x0n > 0 ? n6 / x0n : n6, umax);
    printf("repeat %d\nloop_seconds %.9g\nper_step_us %.6g\nper_step_us_mean %.6g\n", nrep, best,
           1e6 * best / (double)(g.n - 1), 1e6 * total / (double)nrep / (double)(g.n - 1));
    if (cfg->profile)
        printf("ctrl_us_per_step %.6g\nplant_us_per_step %.6g\n", 1e6 * best_ctrl / (double)(g.n - 1),
               1e6 * best_plant / (double)(g.n - 1));
    printf("logged_errors %ld\nlogged_warnings %ld\nfailures %d\n", logged_errors, warnings, failures);
    free(g.t);
    return failures || logged_errors ? 1 : 0;
}

/* ------------------------------------------------------------------------------- fuzzing */
struct Tally {
    long calls, status[6], bad_status, nonfinite, fatal, sequences, slow;
    long per_fn[FN_COUNT][6];
};

static void fz_count(Fuzz *z, int fn, fmi2Status s) {
    z->tally->calls++;
    if (s >= 0 && s <= 5) {
        z->tally->status[s]++;
        z->tally->per_fn[fn][s]++;
    } else {
        z->tally->bad_status++;
        fprintf(stderr, "sequence %ld op %d: %s returned %d, not an fmi2Status\n", z->seq, z->op, FN_NAMES[fn], (int)s);
    }
    if (s == fmi2Fatal) {
        z->tally->fatal++;
        fprintf(stderr, "sequence %ld op %d (%s): %s returned fmi2Fatal: %s\n", z->seq, z->op, z->what, FN_NAMES[fn],
                z->m->env.last);
    }
    if (z->verbose) fprintf(stderr, "  #%d %s %s -> %s\n", z->op, FN_NAMES[fn], z->what, status_name(s));
}

/* every Real output, read after each call: finite whenever the read says OK or Warning */
static void fz_outputs(Fuzz *z) {
    fmi2ValueReference vrs[MAX_VARS];
    double values[MAX_VARS];
    int i, n = 0;
    fmi2Status s;
    for (i = 0; i < z->m->nvars; i++)
        if (z->m->vars[i].type == VT_REAL && strcmp(z->m->vars[i].causality, "output") == 0)
            vrs[n++] = z->m->vars[i].vr;
    if (n == 0) return;
    for (i = 0; i < n; i++) values[i] = 12345.0;
    z->what = "(outputs)";
    s = CALL(z->m, GetReal)(z->m->c, vrs, (size_t)n, values);
    fz_count(z, FN_GetReal, s);
    if (s <= fmi2Warning)
        for (i = 0; i < n; i++)
            if (!isfinite(values[i])) {
                z->tally->nonfinite++;
                fprintf(stderr, "sequence %ld op %d: output vr %u = %g after a read with status %s\n", z->seq, z->op,
                        vrs[i], values[i], status_name(s));
            }
}

static void fz_deserialize(Fuzz *z, const fmi2Byte *buf, size_t size) {
    fmi2FMUstate copy = NULL;
    fmi2Status s;
    z->what = "(deserialize)";
    s = CALL(z->m, DeSerializeFMUstate)(z->m->c, buf, size, &copy);
    fz_count(z, FN_DeSerializeFMUstate, s);
    if (s <= fmi2Warning && copy) {
        z->what = "(deserialized state)";
        fz_count(z, FN_SetFMUstate, CALL(z->m, SetFMUstate)(z->m->c, copy));
        fz_count(z, FN_FreeFMUstate, CALL(z->m, FreeFMUstate)(z->m->c, &copy));
    }
}

static void fz_serialize(Fuzz *z, int garble) {
    fmi2FMUstate st = z->states[rng_int(&z->rng, 0, MAX_STATES - 1)];
    size_t size = 0, n;
    fmi2Byte *buf;
    fmi2Status s;
    if (!st) return;
    z->what = "(size)";
    s = CALL(z->m, SerializedFMUstateSize)(z->m->c, st, &size);
    fz_count(z, FN_SerializedFMUstateSize, s);
    if (s > fmi2Warning || size > (size_t)1 << 26) return;
    buf = (fmi2Byte *)malloc(size + 64);
    if (!buf) die("out of memory");
    z->what = "(serialize)";
    s = CALL(z->m, SerializeFMUstate)(z->m->c, st, buf, size);
    fz_count(z, FN_SerializeFMUstate, s);
    if (s <= fmi2Warning) {
        n = size;
        if (garble) n = mangle_state(&z->rng, (unsigned char *)buf, size, "PTACFMU");
        fz_deserialize(z, buf, n);
    }
    free(buf);
}

static void fz_junk(Fuzz *z) {
    static const char *texts[] = {"", "not a state", "[1, 2, 3]", "{\"x\": [NaN, Infinity], \"initialized\": true}",
                                  "{\"x\": [0.1, "};
    size_t n = (size_t)rng_int(&z->rng, 0, 4096), k;
    fmi2Byte *buf;
    if (rng_chance(&z->rng, 0.5)) {
        const char *t = texts[rng_int(&z->rng, 0, 4)];
        fz_deserialize(z, (const fmi2Byte *)t, strlen(t));
        return;
    }
    buf = (fmi2Byte *)malloc(n + 1);
    if (!buf) die("out of memory");
    for (k = 0; k < n; k++) buf[k] = (fmi2Byte)(rng_next(&z->rng) & 0xff);
    fz_deserialize(z, buf, n);
    free(buf);
}

static void fz_init(Fuzz *z, double p_special) {
    fmi2Status s;
    double t0 = rng_chance(&z->rng, 0.85) ? 0.0 : special(&z->rng);
    fmi2Boolean stop_defined = rng_chance(&z->rng, 0.3) ? fmi2True : fmi2False;
    double stop = stop_defined ? real_value(&z->rng, 0.3) : 0.0;
    z->what = "(init)";
    s = CALL(z->m, SetupExperiment)(z->m->c, rng_chance(&z->rng, 0.2), real_value(&z->rng, 0.5), t0, stop_defined,
                                    stop);
    fz_count(z, FN_SetupExperiment, s);
    z->time = t0;
    if (rng_chance(&z->rng, 0.5)) {
        int k, nset = (int)rng_int(&z->rng, 1, 4);
        for (k = 0; k < nset; k++) {
            const Var *v = fz_var(z, -1, "parameter");
            if (!v) break;
            z->what = v->name;
            if (v->type == VT_REAL) {
                double value = real_value(&z->rng, p_special);
                fz_count(z, FN_SetReal, CALL(z->m, SetReal)(z->m->c, &v->vr, 1, &value));
            } else if (v->type == VT_INTEGER) {
                fmi2Integer value = (fmi2Integer)rng_int(&z->rng, -2, 5);
                fz_count(z, FN_SetInteger, CALL(z->m, SetInteger)(z->m->c, &v->vr, 1, &value));
            } else if (v->type == VT_BOOLEAN) {
                fmi2Boolean value = (fmi2Boolean)rng_int(&z->rng, 0, 1);
                fz_count(z, FN_SetBoolean, CALL(z->m, SetBoolean)(z->m->c, &v->vr, 1, &value));
            }
        }
    }
    z->what = "(init)";
    fz_count(z, FN_EnterInitializationMode, CALL(z->m, EnterInitializationMode)(z->m->c));
    fz_count(z, FN_ExitInitializationMode, CALL(z->m, ExitInitializationMode)(z->m->c));
}

static void fz_op(Fuzz *z, double p_special) {
    Fmu *m = z->m;
    fmi2Component c = m->c;
    fmi2ValueReference vrs[8];
    int r = (int)rng_int(&z->rng, 0, 99), k, nvr = (int)rng_int(&z->rng, 0, 4);
    fmi2Status s;
    z->what = "";
    if (r < 30) { /* doStep */
        double t = rng_chance(&z->rng, 0.06) ? special(&z->rng) : z->time, h;
        int how = (int)rng_int(&z->rng, 0, 19);
        if (how < 12) h = STEPS[rng_int(&z->rng, 0, 11)];
        else if (how < 16) h = pow(10.0, rng_unit(&z->rng) * 16.0 - 15.0);
        else if (how < 18) h = fabs(plausible(&z->rng));
        else h = special(&z->rng);
        /* a long step's work grows with its length (the controller's RK4 sub-steps): 'max_step' */
        if (z->max_step > 0 && isfinite(h) && h > z->max_step && h < 1e300) h = z->max_step;
        if (z->max_step > 0 && isfinite(t) && fabs(t - z->time) > z->max_step && fabs(t) < 1e300) t = z->time;
        z->what = "(step)";
        s = CALL(m, DoStep)(c, t, h, rng_chance(&z->rng, 0.9) ? fmi2True : fmi2False);
        fz_count(z, FN_DoStep, s);
        if (s == fmi2OK && t == z->time) z->time = t + h;
    } else if (r < 50) { /* setReal of an input (or anything) */
        const Var *v = fz_var(z, VT_REAL, rng_chance(&z->rng, 0.8) ? "input" : NULL);
        double values[8];
        int nv = 1;
        vrs[0] = v ? v->vr : 0u;
        if (rng_chance(&z->rng, 0.15)) {
            nv = (int)rng_int(&z->rng, 0, 8);
            for (k = 0; k < nv; k++) vrs[k] = fz_vr(z, VT_REAL);
        }
        for (k = 0; k < nv; k++) values[k] = real_value(&z->rng, p_special);
        z->what = "(setReal)";
        fz_count(z, FN_SetReal, CALL(m, SetReal)(c, vrs, (size_t)nv, values));
    } else if (r < 58) { /* setters of the other types, any variable */
        int which = (int)rng_int(&z->rng, 0, 2);
        for (k = 0; k < nvr; k++) vrs[k] = fz_vr(z, which == 0 ? VT_INTEGER : which == 1 ? VT_BOOLEAN : VT_STRING);
        z->what = "(set)";
        if (which == 0) {
            fmi2Integer v[8];
            for (k = 0; k < nvr; k++) v[k] = (fmi2Integer)(rng_chance(&z->rng, 0.7) ? rng_int(&z->rng, -1, 4)
                                                                                     : (long)(rng_next(&z->rng) & 0x7fffffff));
            fz_count(z, FN_SetInteger, CALL(m, SetInteger)(c, vrs, (size_t)nvr, v));
        } else if (which == 1) {
            fmi2Boolean v[8];
            for (k = 0; k < nvr; k++) v[k] = (fmi2Boolean)rng_int(&z->rng, -1, 2);
            fz_count(z, FN_SetBoolean, CALL(m, SetBoolean)(c, vrs, (size_t)nvr, v));
        } else {
            static char longtext[400];
            static const char *texts[] = {"", "prescribed", "emulation", "%s%s%n", "\xce\xb8\xcc\x82 \xe2\x88\x9e",
                                          longtext};
            fmi2String v[8];
            if (!longtext[0]) memset(longtext, 'x', sizeof longtext - 1);
            for (k = 0; k < nvr; k++) v[k] = texts[rng_int(&z->rng, 0, 5)];
            fz_count(z, FN_SetString, CALL(m, SetString)(c, vrs, (size_t)nvr, v));
        }
    } else if (r < 68) { /* getters, known and unknown references */
        int which = (int)rng_int(&z->rng, 0, 3);
        for (k = 0; k < nvr; k++) vrs[k] = fz_vr(z, which);
        z->what = "(get)";
        if (which == VT_REAL) {
            double v[8];
            fz_count(z, FN_GetReal, CALL(m, GetReal)(c, vrs, (size_t)nvr, v));
        } else if (which == VT_INTEGER) {
            fmi2Integer v[8];
            fz_count(z, FN_GetInteger, CALL(m, GetInteger)(c, vrs, (size_t)nvr, v));
        } else if (which == VT_BOOLEAN) {
            fmi2Boolean v[8];
            fz_count(z, FN_GetBoolean, CALL(m, GetBoolean)(c, vrs, (size_t)nvr, v));
        } else {
            fmi2String v[8];
            s = CALL(m, GetString)(c, vrs, (size_t)nvr, v);
            fz_count(z, FN_GetString, s);
            if (s <= fmi2Warning)
                for (k = 0; k < nvr; k++)
                    if (v[k]) (void)strlen(v[k]); /* a sanitizer sees a bad pointer here */
        }
    } else if (r < 73) { /* lifecycle in any order */
        int which = (int)rng_int(&z->rng, 0, 5);
        z->what = "(lifecycle)";
        if (which == 0) fz_count(z, FN_EnterInitializationMode, CALL(m, EnterInitializationMode)(c));
        else if (which == 1) fz_count(z, FN_ExitInitializationMode, CALL(m, ExitInitializationMode)(c));
        else if (which == 2) fz_count(z, FN_Terminate, CALL(m, Terminate)(c));
        else if (which == 3) {
            fz_count(z, FN_Reset, CALL(m, Reset)(c));
            if (rng_chance(&z->rng, 0.7)) fz_init(z, p_special);
        } else if (which == 4) {
            double t0 = rng_chance(&z->rng, 0.5) ? 0.0 : special(&z->rng);
            fz_count(z, FN_SetupExperiment, CALL(m, SetupExperiment)(c, fmi2False, 0.0, t0, fmi2False, 0.0));
        } else {
            static const char *cats[] = {"logAll", "logStatusError", "nonsense", ""};
            fmi2String v[4];
            for (k = 0; k < nvr && k < 4; k++) v[k] = cats[rng_int(&z->rng, 0, 3)];
            fz_count(z, FN_SetDebugLogging,
                     CALL(m, SetDebugLogging)(c, (fmi2Boolean)rng_int(&z->rng, 0, 1), (size_t)(nvr < 4 ? nvr : 4), v));
        }
    } else if (r < 80) { /* save a state */
        int slot = (int)rng_int(&z->rng, 0, MAX_STATES - 1);
        z->what = "(save)";
        fz_count(z, FN_GetFMUstate, CALL(m, GetFMUstate)(c, &z->states[slot])); /* updates it in place if set */
    } else if (r < 85) { /* restore one */
        fmi2FMUstate st = z->states[rng_int(&z->rng, 0, MAX_STATES - 1)];
        z->what = "(restore)";
        if (st) fz_count(z, FN_SetFMUstate, CALL(m, SetFMUstate)(c, st));
    } else if (r < 87) { /* free one */
        int slot = (int)rng_int(&z->rng, 0, MAX_STATES - 1);
        z->what = "(free state)";
        if (z->states[slot]) {
            fz_count(z, FN_FreeFMUstate, CALL(m, FreeFMUstate)(c, &z->states[slot]));
            z->states[slot] = NULL;
        }
    } else if (r < 90) {
        fz_serialize(z, 0);
    } else if (r < 95) {
        fz_serialize(z, 1);
    } else if (r < 96) {
        fz_junk(z);
    } else if (r < 97) {
        z->what = "(cancel)";
        fz_count(z, FN_CancelStep, CALL(m, CancelStep)(c));
    } else if (r < 98) { /* status inquiries */
        fmi2StatusKind kind = (fmi2StatusKind)rng_int(&z->rng, 0, 3);
        fmi2Status st_value;
        fmi2Real rv;
        fmi2Integer iv;
        fmi2Boolean bv;
        fmi2String sv = NULL;
        z->what = "(status)";
        fz_count(z, FN_GetStatus, CALL(m, GetStatus)(c, kind, &st_value));
        fz_count(z, FN_GetRealStatus, CALL(m, GetRealStatus)(c, kind, &rv));
        fz_count(z, FN_GetIntegerStatus, CALL(m, GetIntegerStatus)(c, kind, &iv));
        fz_count(z, FN_GetBooleanStatus, CALL(m, GetBooleanStatus)(c, kind, &bv));
        s = CALL(m, GetStringStatus)(c, kind, &sv);
        fz_count(z, FN_GetStringStatus, s);
        if (s <= fmi2Warning && sv) (void)strlen(sv);
    } else if (r < 99) { /* derivatives: not supported, must not crash */
        fmi2ValueReference a = fz_vr(z, VT_REAL), b = fz_vr(z, VT_REAL);
        fmi2Real seed = 1.0, out = 0.0;
        fmi2Integer order = (fmi2Integer)rng_int(&z->rng, 0, 2);
        z->what = "(derivatives)";
        fz_count(z, FN_GetDirectionalDerivative, CALL(m, GetDirectionalDerivative)(c, &a, 1, &b, 1, &seed, &out));
        fz_count(z, FN_SetRealInputDerivatives, CALL(m, SetRealInputDerivatives)(c, &a, 1, &order, &seed));
        fz_count(z, FN_GetRealOutputDerivatives, CALL(m, GetRealOutputDerivatives)(c, &b, 1, &order, &out));
    } else { /* a parameter after initialization, an output set, an unknown reference */
        const Var *v = fz_var(z, VT_REAL, rng_chance(&z->rng, 0.5) ? "parameter" : "output");
        double value = real_value(&z->rng, p_special);
        vrs[0] = v ? v->vr : 4294967295u;
        z->what = "(odd setReal)";
        fz_count(z, FN_SetReal, CALL(m, SetReal)(c, vrs, 1, &value));
    }
}

static void fuzz_one(Config *cfg, Tally *tally, long seq) {
    Fuzz z;
    Fmu *m = &cfg->fmu[seq % cfg->nfmu];
    char name[64];
    int k, nops;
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
    if (z.verbose) fprintf(stderr, "sequence %ld on %s (%s)\n", seq, m->role, m->id);
    if (!instantiate(m, name, z.verbose ? 1 : -1)) die("%s: fmi2Instantiate returned NULL", m->role);
    p_special = (double[]){0.0, 0.1, 0.5}[rng_int(&z.rng, 0, 2)];
    if (rng_chance(&z.rng, 0.9)) fz_init(&z, p_special);
    nops = (int)rng_int(&z.rng, 1, cfg->ops > 0 ? cfg->ops : 1);
    for (k = 0; k < nops; k++) {
        z.op = k;
        fz_op(&z, p_special);
        fz_outputs(&z);
    }
    for (k = 0; k < MAX_STATES; k++)
        if (z.states[k]) CALL(m, FreeFMUstate)(m->c, &z.states[k]);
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
    printf("not_a_status %ld\nfatal %ld\nnonfinite_outputs %ld\nslow_sequences %ld\nseconds %.3f\n",
           tally->bad_status, tally->fatal, tally->nonfinite, tally->slow, now_seconds() - start);
    for (f = 0; f < FN_COUNT; f++)
        printf("calls_%s %ld %ld %ld %ld %ld\n", FN_NAMES[f], tally->per_fn[f][0], tally->per_fn[f][1],
               tally->per_fn[f][2], tally->per_fn[f][3], tally->per_fn[f][4]);
    s = tally->fatal || tally->nonfinite || tally->bad_status;
    free(tally);
    return s ? 1 : 0;
}

static int run_exports(Config *cfg) {
    int f;
    for (f = 0; f < cfg->nfmu; f++) {
        load(&cfg->fmu[f]); /* dies naming any missing function */
        printf("exports %s %s %d fmi2 functions, %s, %s\n", cfg->fmu[f].role, cfg->fmu[f].id, FN_COUNT,
               CALL(&cfg->fmu[f], GetTypesPlatform)(), CALL(&cfg->fmu[f], GetVersion)());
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
