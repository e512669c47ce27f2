/* ptac_layer.c - what the two FMI layers share (ptac_layer.h). */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "ptac_layer.h"

#define PTAC_STATE_VERSION 1u
#define CAT_ALL (1u << 4)

const char *const PTAC_CATEGORIES[PTAC_N_CATEGORIES] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                                        "logStatusFatal", "logAll"};
static const char *const WHERE[] = {"before initialization", "in initialization mode", "after initialization",
                                    "after terminate"};

/* ------------------------------------------------------------------------ logging */
int ptac_layer_logs(int logging_on, unsigned categories, int status) {
    unsigned bit;
    if (status >= PTAC_ERROR) return 1;
    bit = status == PTAC_OK ? CAT_ALL : 1u << (status - 1);
    return logging_on && (categories & (bit | CAT_ALL)) != 0;
}

const char *ptac_layer_category(int status) { return status == PTAC_OK ? PTAC_CATEGORIES[4] : PTAC_CATEGORIES[status - 1]; }

int ptac_layer_categories(PtacFmu *f, size_t n, const char *const names[], unsigned *mask) {
    size_t i;
    int k;
    *mask = 0;
    for (i = 0; i < n; ++i) {
        for (k = 0; k < PTAC_N_CATEGORIES; ++k)
            if (names[i] != NULL && strcmp(names[i], PTAC_CATEGORIES[k]) == 0) break;
        if (k == PTAC_N_CATEGORIES) {
            ptac_log(f, PTAC_ERROR,
                     "setDebugLogging: unknown log category '%s' (known: logStatusWarning, logStatusDiscard, "
                     "logStatusError, logStatusFatal, logAll) (ignored)",
                     names[i] != NULL ? names[i] : "");
            return -1;
        }
        *mask |= 1u << k;
    }
    if (n == 0) *mask = (1u << PTAC_N_CATEGORIES) - 1;
    return 0;
}

/* ------------------------------------------------------------------------ the table */
void *ptac_layer_param(PtacFmu *f, const PtacVar *v) {
    return (char *)ptac_model_params(ptac_instance(f)->model) + v->offset;
}

void ptac_layer_reset(PtacFmu *f) {
    PtacInstance *in = ptac_instance(f);
    unsigned i;
    memset(&in->core, 0, sizeof in->core);
    memset(in->model, 0, ptac_model_size());
    for (i = 0; i < ptac_nvars; ++i) {
        const PtacVar *v = &ptac_vars[i];
        if (v->causality != PTAC_C_PARAMETER) continue;
        if (v->type == PTAC_T_REAL)
            *(double *)ptac_layer_param(f, v) = v->start;
        else
            *(int *)ptac_layer_param(f, v) = (int)v->start;
    }
    ptac_model_reset(in->model);
}

int ptac_layer_settable(PtacFmu *f, const char *call, const PtacVar *v) {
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

int ptac_layer_allowed(PtacFmu *f, const char *call, int state) {
    int lifecycle = ptac_instance(f)->core.lifecycle;
    if (lifecycle == state) return 1;
    ptac_log(f, PTAC_ERROR, "%s: not allowed %s (ignored)", call, WHERE[lifecycle]);
    return 0;
}

/* ------------------------------------------------------------------------ FMU state */
typedef struct {
    char magic[8];
    uint32_t version, core_size, model_size, reserved;
    char guid[64];
    uint64_t checksum; /* FNV-1a of the bytes after the header */
} PtacStateHeader;

#define ALIGN16(n) (((n) + 15u) & ~(size_t)15u)
#define CORE_AT ALIGN16(sizeof(PtacStateHeader))
#define MODEL_AT (CORE_AT + ALIGN16(sizeof(PtacCore)))

size_t ptac_state_size(void) { return MODEL_AT + ptac_model_size(); }

static uint64_t fnv1a(const unsigned char *p, size_t n) {
    uint64_t h = 14695981039346656037ull;
    size_t i;
    for (i = 0; i < n; ++i) {
        h ^= p[i];
        h *= 1099511628211ull;
    }
    return h;
}

void ptac_state_fill(PtacFmu *f, const PtacStateKind *kind, unsigned char *blob) {
    PtacInstance *in = ptac_instance(f);
    PtacStateHeader h;
    memset(blob, 0, ptac_state_size());
    memcpy(blob + CORE_AT, &in->core, sizeof in->core);
    memcpy(blob + MODEL_AT, in->model, ptac_model_size());
    memset(&h, 0, sizeof h);
    memcpy(h.magic, kind->magic, 8);
    h.version = PTAC_STATE_VERSION;
    h.core_size = (uint32_t)sizeof(PtacCore);
    h.model_size = (uint32_t)ptac_model_size();
    ptac_msg(h.guid, sizeof h.guid, "%s", ptac_guid);
    h.checksum = fnv1a(blob + CORE_AT, ptac_state_size() - CORE_AT);
    memcpy(blob, &h, sizeof h);
}

int ptac_state_check(PtacFmu *f, const PtacStateKind *kind, const unsigned char *bytes, size_t size, char *msg,
                     size_t len) {
    PtacInstance *in = ptac_instance(f);
    PtacStateHeader h;
    PtacCore core;
    const unsigned char *params;
    unsigned i;
    if (bytes == NULL || size < sizeof h) return ptac_msg(msg, len, "too short"), -1;
    memcpy(&h, bytes, sizeof h);
    if (memcmp(h.magic, kind->magic, 8) != 0) return ptac_msg(msg, len, "no %s", kind->what), -1;
    if (h.version != PTAC_STATE_VERSION)
        return ptac_msg(msg, len, "version %u, this FMU's is %u", (unsigned)h.version, PTAC_STATE_VERSION), -1;
    h.guid[sizeof h.guid - 1] = '\0';
    if (strcmp(h.guid, ptac_guid) != 0) {
        /* the GUID as printable ASCII only: a garbled state's bytes must not reach the log */
        for (i = 0; h.guid[i] != '\0'; ++i)
            if (h.guid[i] < 0x20 || h.guid[i] > 0x7e) h.guid[i] = '?';
        return ptac_msg(msg, len, "the state of another FMU (%s %s)", kind->token, h.guid), -1;
    }
    if (h.core_size != sizeof(PtacCore) || h.model_size != ptac_model_size() || size != ptac_state_size())
        return ptac_msg(msg, len, "size %lu, expected %lu", (unsigned long)size, (unsigned long)ptac_state_size()), -1;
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

int ptac_state_is(const PtacStateKind *kind, const void *state) {
    const PtacStateHeader *h = (const PtacStateHeader *)state;
    return h != NULL && memcmp(h->magic, kind->magic, 8) == 0 && h->version == PTAC_STATE_VERSION
           && h->core_size == sizeof(PtacCore) && h->model_size == ptac_model_size()
           && strncmp(h->guid, ptac_guid, sizeof h->guid) == 0;
}

void ptac_state_restore(PtacFmu *f, const unsigned char *bytes) {
    PtacInstance *in = ptac_instance(f);
    memcpy(&in->core, bytes + CORE_AT, sizeof in->core);
    memcpy(in->model, bytes + MODEL_AT, ptac_model_size());
}
