/* ptac_layer.c - what the two FMI layers share (ptac_layer.h). */
#include <fenv.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "ptac_layer.h"

#define PTAC_STATE_VERSION 1u

/* The log categories, in the order of the status they log (Warning .. Fatal), then logAll. */
#define N_CATEGORIES 5
#define CAT_ALL (1u << 4)
static const char *const CATEGORIES[N_CATEGORIES] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                                     "logStatusFatal", "logAll"};
static const char *const WHERE[] = {"before initialization", "in initialization mode", "after initialization",
                                    "after terminate"};

/* status = call, run between a save and a restore of the host's floating-point exception flags. */
#define FP_GUARDED(status, call)                                                                                      \
    do {                                                                                                              \
        fexcept_t flags_;                                                                                             \
        fegetexceptflag(&flags_, FE_ALL_EXCEPT);                                                                      \
        (status) = (call);                                                                                            \
        fesetexceptflag(&flags_, FE_ALL_EXCEPT);                                                                      \
    } while (0)

static int worst(int a, int b) { return a >= b ? a : b; }

/* ------------------------------------------------------------------------ logging */
static int logs(const PtacInstance *in, int status) {
    unsigned bit;
    if (status >= PTAC_ERROR) return 1;
    bit = status == PTAC_OK ? CAT_ALL : 1u << (status - 1);
    return in->logging_on && (in->categories & (bit | CAT_ALL)) != 0;
}

const char *ptac_layer_category(int status) { return status == PTAC_OK ? CATEGORIES[4] : CATEGORIES[status - 1]; }

void ptac_log(PtacFmu *fmu, int status, const char *fmt, ...) {
    char text[PTAC_MSG_LEN];
    va_list ap;
    if (!logs(ptac_instance(fmu), status)) return;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    ptac_emit(fmu, status, ptac_layer_category(status), text);
}

int ptac_layer_debug_logging(PtacFmu *f, int logging_on, size_t n, const char *const categories[]) {
    unsigned mask = 0;
    size_t i;
    int k;
    if (f == NULL || (n > 0 && categories == NULL)) return PTAC_ERROR;
    for (i = 0; i < n; ++i) {
        for (k = 0; k < N_CATEGORIES; ++k)
            if (categories[i] != NULL && strcmp(categories[i], CATEGORIES[k]) == 0) break;
        if (k == N_CATEGORIES) {
            ptac_log(f, PTAC_ERROR,
                     "setDebugLogging: unknown log category '%s' (known: logStatusWarning, logStatusDiscard, "
                     "logStatusError, logStatusFatal, logAll) (ignored)",
                     categories[i] != NULL ? categories[i] : "");
            return PTAC_ERROR;
        }
        mask |= 1u << k;
    }
    ptac_instance(f)->logging_on = logging_on != 0;
    ptac_instance(f)->categories = n == 0 ? (1u << N_CATEGORIES) - 1 : mask;
    return PTAC_OK;
}

/* ------------------------------------------------------------------------ the life cycle */
/* The parameter a table variable is (its place in the parameter block). */
static void *param(PtacFmu *f, const PtacVar *v) {
    return (char *)ptac_model_params(ptac_instance(f)->model) + v->offset;
}

static void reset(PtacFmu *f) {
    PtacInstance *in = ptac_instance(f);
    unsigned i;
    memset(&in->core, 0, sizeof in->core);
    memset(in->model, 0, ptac_model_size());
    for (i = 0; i < ptac_nvars; ++i) {
        const PtacVar *v = &ptac_vars[i];
        if (v->causality != PTAC_C_PARAMETER) continue;
        if (v->type == PTAC_T_REAL)
            *(double *)param(f, v) = v->start;
        else
            *(int *)param(f, v) = (int)v->start;
    }
    ptac_model_reset(in->model);
}

int ptac_layer_open(PtacFmu *f, const char *name, int logging_on) {
    PtacInstance *in = ptac_instance(f);
    in->name = (char *)ptac_alloc(f, strlen(name) + 1);
    in->model = ptac_alloc(f, ptac_model_size());
    if (in->name == NULL || in->model == NULL) return -1;
    strcpy(in->name, name);
    in->logging_on = logging_on != 0;
    in->categories = (1u << N_CATEGORIES) - 1;
    reset(f);
    return 0;
}

void ptac_layer_close(PtacFmu *f) {
    ptac_free(f, ptac_instance(f)->model);
    ptac_free(f, ptac_instance(f)->name);
}

int ptac_layer_reset(PtacFmu *f) {
    if (f == NULL) return PTAC_ERROR;
    reset(f);
    return PTAC_OK;
}

/* Whether a call may run in the lifecycle state (logged if not). */
static int allowed(PtacFmu *f, const char *call, int state) {
    int lifecycle = ptac_instance(f)->core.lifecycle;
    if (lifecycle == state) return 1;
    ptac_log(f, PTAC_ERROR, "%s: not allowed %s (ignored)", call, WHERE[lifecycle]);
    return 0;
}

int ptac_layer_enter(PtacFmu *f, const char *call, int from, int to) {
    if (f == NULL || !allowed(f, call, from)) return PTAC_ERROR;
    ptac_instance(f)->core.lifecycle = to;
    return PTAC_OK;
}

int ptac_layer_setup(PtacFmu *f, const char *call, int to, int tolerance_defined, double tolerance,
                     double start_time, int stop_time_defined, double stop_time) {
    PtacCore *core;
    char r[32];
    if (f == NULL || !allowed(f, call, LC_INSTANTIATED)) return PTAC_ERROR;
    if (!isfinite(start_time)) {
        ptac_log(f, PTAC_ERROR, "%s: startTime = %s: must be finite (ignored)", call, ptac_repr(start_time, r));
        return PTAC_ERROR;
    }
    if (stop_time_defined && !(stop_time >= start_time)) {
        ptac_log(f, PTAC_ERROR, "%s: stopTime = %s: must be >= startTime (ignored)", call, ptac_repr(stop_time, r));
        return PTAC_ERROR;
    }
    if (tolerance_defined && !(isfinite(tolerance) && tolerance > 0)) {
        ptac_log(f, PTAC_ERROR, "%s: tolerance = %s: must be > 0 (ignored)", call, ptac_repr(tolerance, r));
        return PTAC_ERROR;
    }
    /* stopTime is only checked: it never overrides the controller's T */
    core = &ptac_instance(f)->core;
    core->start_time = core->time = start_time;
    core->lifecycle = to;
    return PTAC_OK;
}

static int exit_init(PtacFmu *f) {
    PtacInstance *in = ptac_instance(f);
    char msg[PTAC_MSG_LEN];
    int status;
    if (!allowed(f, "exitInitializationMode", LC_INIT)) return PTAC_ERROR;
    in->core.lifecycle = LC_STEPPING; /* FMI 3.0: no event mode, straight into step mode */
    msg[0] = '\0';
    status = ptac_model_exit_init(in->model, in->core.start_time, f, msg, sizeof msg);
    if (status >= PTAC_ERROR) {
        in->core.refused = 1;
        ptac_msg(in->core.reason, sizeof in->core.reason, "%s", msg);
        ptac_log(f, PTAC_ERROR, "%s", msg);
        return PTAC_ERROR;
    }
    return status;
}

int ptac_layer_exit_init(PtacFmu *f) {
    int status;
    if (f == NULL) return PTAC_ERROR;
    FP_GUARDED(status, exit_init(f));
    return status;
}

static int step(PtacFmu *f, double t, double h, int early_return, double *reached, int *early) {
    PtacInstance *in = ptac_instance(f);
    double end = HUGE_VAL, t_reached = t + h;
    char rt[32], rh[32];
    int status = PTAC_OK, cut = 0;
    if (in->core.lifecycle == LC_TERMINATED) {
        ptac_log(f, PTAC_ERROR, "doStep: not allowed after terminate");
        return PTAC_ERROR;
    }
    if (in->core.lifecycle != LC_STEPPING) {
        ptac_log(f, PTAC_ERROR, "doStep before initialization (call exitInitializationMode first)");
        return PTAC_ERROR;
    }
    if (in->core.refused) {
        ptac_log(f, PTAC_ERROR, "doStep refused: %s", in->core.reason);
        return PTAC_DISCARD;
    }
    if (!(isfinite(t) && isfinite(h) && h >= 0)) {
        ptac_log(f, PTAC_ERROR, "doStep(t = %s, h = %s): t and h must be finite, h >= 0", ptac_repr(t, rt),
                 ptac_repr(h, rh));
        return PTAC_ERROR;
    }
    if (early_return) {
        status = worst(ptac_model_step_end(in->model, t, &end, f), PTAC_OK);
        /* short of t + h by more than 1e-9 of the step: a step the importer computed as t_next - t
         * from the model's own hint is taken whole */
        if (end > t && h - (end - t) > 1e-9 * h) {
            cut = 1;
            h = end - t;
            t_reached = end;
        }
    }
    status = worst(status, ptac_model_step(in->model, t, h, f));
    if (status >= PTAC_DISCARD) return status; /* nothing changed: still at t */
    in->core.time = t_reached;
    *early = cut;
    *reached = t_reached;
    return status;
}

int ptac_layer_step(PtacFmu *f, double t, double h, int early_return, double *reached, int *early) {
    int status;
    *reached = t;
    *early = 0;
    if (f == NULL) return PTAC_ERROR;
    FP_GUARDED(status, step(f, t, h, early_return, reached, early));
    return status;
}

int ptac_layer_unsupported(PtacFmu *f, const char *call, const char *why) {
    if (f == NULL) return PTAC_ERROR;
    ptac_log(f, PTAC_ERROR, "%s: not supported (%s)", call, why);
    return PTAC_ERROR;
}

/* ------------------------------------------------------------------------ get / set */
/* "n" where the version says "an" before a type name's vowel. */
static const char *article(const char *type) {
    return ptac_version.article && strchr("AEIOU", type[0]) != NULL ? "n" : "";
}

/* Whether a value reference is the independent variable (FMI 3.0's time). */
static int is_time(unsigned vr) { return ptac_version.has_time && vr == ptac_nvars; }

/* The variable of a value reference if it has one of the types (else NULL, logged). */
static const PtacVar *lookup(PtacFmu *f, const char *call, unsigned vr, int type, int type2, const char *suffix) {
    const char *want = ptac_version.type_names[type];
    const PtacVar *v;
    if (is_time(vr)) {
        ptac_log(f, PTAC_ERROR, "%s: valueReference %u: variable 'time' is not a%s %s%s", call, vr, article(want),
                 want, suffix);
        return NULL;
    }
    if (vr >= ptac_nvars) {
        ptac_log(f, PTAC_ERROR, "%s: valueReference %u: no variable%s", call, vr, suffix);
        return NULL;
    }
    v = &ptac_vars[vr];
    if (v->type != type && v->type != type2) {
        ptac_log(f, PTAC_ERROR, "%s: valueReference %u: variable '%s' is not a%s %s%s", call, vr, v->name,
                 article(want), want, suffix);
        return NULL;
    }
    return v;
}

/* Whether a variable may be set now (logged if not). */
static int settable(PtacFmu *f, const char *call, const PtacVar *v) {
    int lifecycle = ptac_instance(f)->core.lifecycle;
    if (lifecycle == LC_TERMINATED) {
        ptac_log(f, PTAC_ERROR, "%s(%s): not allowed after terminate (ignored)", call, v->name);
        return 0;
    }
    if (v->causality == PTAC_C_OUTPUT) {
        ptac_log(f, PTAC_ERROR, "%s: %s is not settable (causality output) (ignored)", call, v->name);
        return 0;
    }
    if (v->causality == PTAC_C_PARAMETER && lifecycle >= LC_STEPPING) {
        ptac_log(f, PTAC_ERROR, "%s: parameter (variability fixed) cannot be set after initialization (ignored)",
                 v->name);
        return 0;
    }
    return 1;
}

static int get_real(PtacFmu *f, const char *call, const unsigned vr[], size_t nvr, double value[]) {
    PtacInstance *in = ptac_instance(f);
    int status = PTAC_OK;
    char r[32];
    size_t i;
    for (i = 0; i < nvr; ++i) {
        const PtacVar *v = is_time(vr[i]) ? NULL : lookup(f, call, vr[i], PTAC_T_REAL, PTAC_T_REAL, "");
        double x = 0.0;
        if (is_time(vr[i])) {
            x = in->core.time;
        } else if (v == NULL) {
            status = worst(status, PTAC_ERROR);
        } else if (v->causality == PTAC_C_PARAMETER) {
            x = *(const double *)param(f, v);
        } else if (v->causality == PTAC_C_INPUT) {
            x = ptac_model_get_input(in->model, v->index);
        } else {
            status = worst(status, ptac_model_get_output(in->model, v->index, v->name, &x, f));
            if (!isfinite(x)) {
                ptac_log(f, PTAC_ERROR, "%s(%s) = %s: non-finite value refused (reads 0)", call, v->name,
                         ptac_repr(x, r));
                x = 0.0;
                status = worst(status, PTAC_WARNING);
            }
        }
        value[i] = x;
    }
    return status;
}

int ptac_layer_get_real(PtacFmu *f, const char *call, const unsigned vr[], size_t nvr, double value[]) {
    int status;
    if (f == NULL) return PTAC_ERROR;
    FP_GUARDED(status, get_real(f, call, vr, nvr, value));
    return status;
}

int ptac_layer_set_real(PtacFmu *f, const char *call, const unsigned vr[], size_t nvr, const double value[]) {
    int status = PTAC_OK;
    size_t i;
    if (f == NULL) return PTAC_ERROR;
    for (i = 0; i < nvr; ++i) {
        const PtacVar *v = is_time(vr[i]) ? NULL : lookup(f, call, vr[i], PTAC_T_REAL, PTAC_T_REAL, " (ignored)");
        if (is_time(vr[i])) {
            ptac_log(f, PTAC_ERROR, "%s: time is the independent variable: it cannot be set (ignored)", call);
            status = worst(status, PTAC_ERROR);
        } else if (v == NULL || !settable(f, call, v)) {
            status = worst(status, PTAC_ERROR);
        } else if (v->causality == PTAC_C_PARAMETER) {
            *(double *)param(f, v) = value[i];
        } else {
            ptac_model_set_input(ptac_instance(f)->model, v->index, value[i]);
        }
    }
    return status;
}

int ptac_layer_get_int(PtacFmu *f, const char *call, unsigned vr, int type, int type2, int *value) {
    const PtacVar *v;
    *value = 0;
    if (f == NULL) return PTAC_ERROR;
    v = lookup(f, call, vr, type, type2, "");
    if (v == NULL) return PTAC_ERROR;
    *value = *(const int *)param(f, v); /* only parameters are Integers, Enumerations or Booleans */
    return PTAC_OK;
}

int ptac_layer_set_int(PtacFmu *f, const char *call, unsigned vr, int type, int type2, long long value) {
    const PtacVar *v;
    if (f == NULL) return PTAC_ERROR;
    v = lookup(f, call, vr, type, type2, " (ignored)");
    if (v == NULL || !settable(f, call, v)) return PTAC_ERROR;
    if (v->type == PTAC_T_ENUM && (value < 0 || value >= v->nitems)) {
        ptac_log(f, PTAC_ERROR, "%s(%s = %lld): not an item of its Enumeration (0 .. %d) (ignored)", call, v->name,
                 value, v->nitems - 1);
        return PTAC_ERROR;
    }
    *(int *)param(f, v) = (int)value;
    return PTAC_OK;
}

int ptac_layer_no_type(PtacFmu *f, const char *call, const char *type, const unsigned vr[], size_t nvr,
                       const char *suffix) {
    size_t i;
    if (f == NULL || (nvr > 0 && vr == NULL)) return PTAC_ERROR;
    for (i = 0; i < nvr; ++i) {
        if (vr[i] >= ptac_nvars && !is_time(vr[i]))
            ptac_log(f, PTAC_ERROR, "%s: valueReference %u: no variable%s", call, vr[i], suffix);
        else
            ptac_log(f, PTAC_ERROR, "%s: valueReference %u: variable '%s' is not a%s %s%s", call, vr[i],
                     is_time(vr[i]) ? "time" : ptac_vars[vr[i]].name, article(type), type, suffix);
    }
    return nvr > 0 ? PTAC_ERROR : PTAC_OK;
}

/* ------------------------------------------------------------------------ FMU state: its bytes */
typedef struct {
    char magic[8];
    uint32_t version, core_size, model_size, reserved;
    char guid[64];
    uint64_t checksum; /* FNV-1a of the bytes after the header */
} PtacStateHeader;

#define ALIGN16(n) (((n) + 15u) & ~(size_t)15u)
#define CORE_AT ALIGN16(sizeof(PtacStateHeader))
#define MODEL_AT (CORE_AT + ALIGN16(sizeof(PtacCore)))

static size_t state_size(void) { return MODEL_AT + ptac_model_size(); }

static uint64_t fnv1a(const unsigned char *p, size_t n) {
    uint64_t h = 14695981039346656037ull;
    size_t i;
    for (i = 0; i < n; ++i) {
        h ^= p[i];
        h *= 1099511628211ull;
    }
    return h;
}

static void state_fill(PtacFmu *f, unsigned char *blob) {
    PtacInstance *in = ptac_instance(f);
    PtacStateHeader h;
    memset(blob, 0, state_size());
    memcpy(blob + CORE_AT, &in->core, sizeof in->core);
    memcpy(blob + MODEL_AT, in->model, ptac_model_size());
    memset(&h, 0, sizeof h);
    memcpy(h.magic, ptac_version.magic, 8);
    h.version = PTAC_STATE_VERSION;
    h.core_size = (uint32_t)sizeof(PtacCore);
    h.model_size = (uint32_t)ptac_model_size();
    ptac_msg(h.guid, sizeof h.guid, "%s", ptac_guid);
    h.checksum = fnv1a(blob + CORE_AT, state_size() - CORE_AT);
    memcpy(blob, &h, sizeof h);
}

static int state_check(PtacFmu *f, const unsigned char *bytes, size_t size, char *msg, size_t len) {
    PtacInstance *in = ptac_instance(f);
    PtacStateHeader h;
    PtacCore core;
    const unsigned char *params;
    unsigned i;
    if (bytes == NULL || size < sizeof h) return ptac_msg(msg, len, "too short"), -1;
    memcpy(&h, bytes, sizeof h);
    if (memcmp(h.magic, ptac_version.magic, 8) != 0) return ptac_msg(msg, len, "no %s", ptac_version.state_what), -1;
    if (h.version != PTAC_STATE_VERSION)
        return ptac_msg(msg, len, "version %u, this FMU's is %u", (unsigned)h.version, PTAC_STATE_VERSION), -1;
    h.guid[sizeof h.guid - 1] = '\0';
    if (strcmp(h.guid, ptac_guid) != 0) {
        /* the GUID as printable ASCII only: a garbled state's bytes must not reach the log */
        for (i = 0; h.guid[i] != '\0'; ++i)
            if (h.guid[i] < 0x20 || h.guid[i] > 0x7e) h.guid[i] = '?';
        return ptac_msg(msg, len, "the state of another FMU (%s %s)", ptac_version.token, h.guid), -1;
    }
    if (h.core_size != sizeof(PtacCore) || h.model_size != ptac_model_size() || size != state_size())
        return ptac_msg(msg, len, "size %lu, expected %lu", (unsigned long)size, (unsigned long)state_size()), -1;
    if (fnv1a(bytes + CORE_AT, size - CORE_AT) != h.checksum) return ptac_msg(msg, len, "checksum mismatch"), -1;
    memcpy(&core, bytes + CORE_AT, sizeof core);
    if (core.lifecycle < LC_INSTANTIATED || core.lifecycle > LC_TERMINATED || (core.refused != 0 && core.refused != 1)
        || memchr(core.reason, '\0', sizeof core.reason) == NULL || !isfinite(core.start_time) || !isfinite(core.time))
        return ptac_msg(msg, len, "an invalid lifecycle state"), -1;
    /* the parameter block sits at the same place in any model block of this FMU */
    params = bytes + MODEL_AT + ((const char *)ptac_model_params(in->model) - (const char *)in->model);
    for (i = 0; i < ptac_nvars; ++i) {
        const PtacVar *v = &ptac_vars[i];
        int k;
        if (v->causality != PTAC_C_PARAMETER || v->type == PTAC_T_REAL || v->type == PTAC_T_INTEGER) continue;
        memcpy(&k, params + v->offset, sizeof k);
        if ((v->type == PTAC_T_BOOLEAN && k != 0 && k != 1) || (v->type == PTAC_T_ENUM && (k < 0 || k >= v->nitems)))
            return ptac_msg(msg, len, "%s = %d: not a value of its type", v->name, k), -1;
    }
    return ptac_model_check_state(bytes + MODEL_AT, core.lifecycle >= LC_STEPPING && !core.refused, msg, len);
}

static int state_is(const void *state) {
    const PtacStateHeader *h = (const PtacStateHeader *)state;
    return h != NULL && memcmp(h->magic, ptac_version.magic, 8) == 0 && h->version == PTAC_STATE_VERSION
           && h->core_size == sizeof(PtacCore) && h->model_size == ptac_model_size()
           && strncmp(h->guid, ptac_guid, sizeof h->guid) == 0;
}

static void state_restore(PtacFmu *f, const unsigned char *bytes) {
    PtacInstance *in = ptac_instance(f);
    memcpy(&in->core, bytes + CORE_AT, sizeof in->core);
    memcpy(in->model, bytes + MODEL_AT, ptac_model_size());
}

/* ------------------------------------------------------------------------ FMU state: the calls */
int ptac_layer_state_get(PtacFmu *f, const char *call, void **state) {
    unsigned char *blob;
    if (f == NULL || state == NULL) return PTAC_ERROR;
    blob = state_is(*state) ? (unsigned char *)*state : (unsigned char *)ptac_alloc(f, state_size());
    if (blob == NULL) {
        ptac_log(f, PTAC_ERROR, "%s: out of memory", call);
        return PTAC_ERROR;
    }
    state_fill(f, blob);
    *state = blob;
    return PTAC_OK;
}

int ptac_layer_state_set(PtacFmu *f, const char *call, const void *state) {
    char why[PTAC_MSG_LEN];
    if (f == NULL) return PTAC_ERROR;
    if (!state_is(state)) {
        ptac_log(f, PTAC_ERROR, "%s: not a state of this FMU (ignored)", call);
        return PTAC_ERROR;
    }
    if (state_check(f, (const unsigned char *)state, state_size(), why, sizeof why) != 0) {
        ptac_log(f, PTAC_ERROR, "%s: not a state of this FMU (%s) (state unchanged)", call, why);
        return PTAC_ERROR;
    }
    state_restore(f, (const unsigned char *)state);
    return PTAC_OK;
}

int ptac_layer_state_free(PtacFmu *f, void **state) {
    if (f == NULL || state == NULL) return PTAC_ERROR;
    ptac_free(f, *state);
    *state = NULL;
    return PTAC_OK;
}

int ptac_layer_state_size(PtacFmu *f, const char *call, const void *state, size_t *size) {
    if (f == NULL || size == NULL) return PTAC_ERROR;
    if (!state_is(state)) {
        ptac_log(f, PTAC_ERROR, "%s: not a state of this FMU (ignored)", call);
        return PTAC_ERROR;
    }
    *size = state_size();
    return PTAC_OK;
}

int ptac_layer_state_serialize(PtacFmu *f, const char *call, const void *state, void *bytes, size_t size) {
    if (f == NULL || bytes == NULL) return PTAC_ERROR;
    if (!state_is(state)) {
        ptac_log(f, PTAC_ERROR, "%s: not a state of this FMU (ignored)", call);
        return PTAC_ERROR;
    }
    if (size < state_size()) {
        ptac_log(f, PTAC_ERROR, "%s: size %lu: must be >= %lu (ignored)", call, (unsigned long)size,
                 (unsigned long)state_size());
        return PTAC_ERROR;
    }
    memcpy(bytes, state, state_size());
    return PTAC_OK;
}

int ptac_layer_state_deserialize(PtacFmu *f, const char *call, const void *bytes, size_t size, void **state) {
    char why[PTAC_MSG_LEN];
    unsigned char *copy;
    if (f == NULL || state == NULL) return PTAC_ERROR;
    if (bytes == NULL || size != state_size()) {
        ptac_msg(why, sizeof why, "size %lu, expected %lu", (unsigned long)size, (unsigned long)state_size());
    } else {
        copy = (unsigned char *)ptac_alloc(f, state_size()); /* aligned, for the model's check */
        if (copy == NULL) {
            ptac_log(f, PTAC_ERROR, "%s: out of memory", call);
            return PTAC_ERROR;
        }
        memcpy(copy, bytes, size);
        if (state_check(f, copy, size, why, sizeof why) == 0) {
            if (state_is(*state)) { /* reuse the importer's state object */
                memcpy(*state, copy, size);
                ptac_free(f, copy);
            } else {
                *state = copy;
            }
            return PTAC_OK;
        }
        ptac_free(f, copy);
    }
    ptac_log(f, PTAC_ERROR, "%s: not a state of this FMU (%s) (ignored)", call, why);
    return PTAC_ERROR;
}
