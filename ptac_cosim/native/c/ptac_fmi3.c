/* ptac_fmi3.c - the FMI 3.0 Co-Simulation interface of the native FMUs, over ptac_model.h.
 *
 * The FMI 3.0 twin of ptac_fmi2.c, over the same glue and the same generated table: the same
 * variables (a Real is a Float64, an Integer an Int32, an Enumeration is read and written with
 * fmi3GetInt64/fmi3SetInt64, a Boolean a Boolean), the same checks, messages, statuses, log
 * categories and FMU state (magic "PTACFM3": a state of the FMI 2.0 build is refused). What
 * FMI 3.0 changes:
 *
 *   lifecycle    fmi3InstantiateCoSimulation -> fmi3EnterInitializationMode(tolerance,
 *                startTime, stopTime) -> fmi3ExitInitializationMode -> step mode ->
 *                fmi3Terminate; fmi3Reset from any state. No event mode (hasEventMode =
 *                false: eventModeUsed is refused at instantiation), no configuration mode
 *                (no structural parameter), no Model Exchange or Scheduled Execution (those
 *                instantiations return NULL, their functions fmi3Error).
 *   early return fmi3InstantiateCoSimulation(earlyReturnAllowed = true): a doStep whose end
 *                lies beyond what the model can take now (ptac_model_step_end: the
 *                controller's step hint h_next, landing on T(1 - delta) and T; a plant: no
 *                limit) steps only that far, sets *earlyReturn and returns fmi3OK with
 *                *lastSuccessfulTime the point reached; the importer continues from there.
 *                Without permission a doStep takes the whole step, as the FMI 2.0 FMU does
 *                (the fixed-step guard included).
 *   doStep       *lastSuccessfulTime: the end of the step (or the early-return point); after
 *                a Discard the communication point it started at (nothing changed);
 *                *eventHandlingNeeded and *terminateSimulation are always false.
 *   time         the independent variable has valueReference ptac_nvars (the one after the
 *                table's); fmi3GetFloat64 reads the end of the last doStep (the start time
 *                before the first), fmi3SetFloat64 refuses it.
 *   arrays       every variable is a scalar: nValues must equal nValueReferences.
 *   logging      the message reaches the logger as is (FMI 3.0 takes no printf format).
 *
 * No mutable globals: every instance is independent. Only the fmi3 functions are exported
 * (FMI3_Export; build with -fvisibility=hidden).
 */
#include <fenv.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "ptac_model.h"

#define PTAC_STATE_VERSION 1u
#define LC_INSTANTIATED 0
#define LC_INIT 1
#define LC_STEPPING 2
#define LC_TERMINATED 3

static const char *const WHERE[] = {"before initialization", "in initialization mode", "after initialization",
                                    "after terminate"};
static const char *const CATEGORIES[] = {"logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal",
                                         "logAll"};
#define N_CATEGORIES 5
#define CAT_ALL (1u << 4)
static const char *const TYPE_NAMES[] = {"Float64", "Int32", "Boolean", "Enumeration"};

/* The layer's part of an instance's state (plain data). */
typedef struct {
    int lifecycle;             /* LC_* */
    int refused;               /* 1: every doStep is refused with reason */
    double start_time;         /* enterInitializationMode's startTime */
    double time;               /* the end of the last successful doStep */
    char reason[PTAC_MSG_LEN]; /* why doStep is refused */
} PtacCore;

struct PtacFmu {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback logger;
    char *name;
    int logging_on;
    int early_return; /* the importer allowed early return */
    unsigned categories; /* bit i: CATEGORIES[i] enabled */
    PtacCore core;
    void *model;
};

typedef struct {
    char magic[8];
    uint32_t version, core_size, model_size, reserved;
    char guid[64];
    uint64_t checksum; /* FNV-1a of the bytes after the header */
} PtacStateHeader;

static const char STATE_MAGIC[8] = "PTACFM3";

/* ------------------------------------------------------------------------ memory, logging */
static void *mem_alloc(size_t size) { return calloc(1, size); }

static void emit(fmi3LogMessageCallback logger, fmi3InstanceEnvironment env, int logging_on, unsigned categories,
                 int status, const char *text) {
    if (logger == NULL) return;
    if (status < PTAC_ERROR) {
        unsigned bit = status == PTAC_OK ? CAT_ALL : 1u << (status - 1);
        if (!logging_on || !(categories & (bit | CAT_ALL))) return;
    }
    logger(env, (fmi3Status)status, status == PTAC_OK ? CATEGORIES[4] : CATEGORIES[status - 1], text);
}

void ptac_log(PtacFmu *fmu, int status, const char *fmt, ...) {
    char text[PTAC_MSG_LEN];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    emit(fmu->logger, fmu->env, fmu->logging_on, fmu->categories, status, text);
}

static fmi3Status worst(fmi3Status a, int b) { return (int)a >= b ? a : (fmi3Status)b; }

/* ------------------------------------------------------------------------ the table */
static void *param_ptr(PtacFmu *f, const PtacVar *v) { return (char *)ptac_model_params(f->model) + v->offset; }

static void apply_starts(PtacFmu *f) {
    unsigned i;
    for (i = 0; i < ptac_nvars; ++i) {
        const PtacVar *v = &ptac_vars[i];
        if (v->causality != PTAC_C_PARAMETER) continue;
        if (v->type == PTAC_T_REAL)
            *(double *)param_ptr(f, v) = v->start;
        else
            *(int *)param_ptr(f, v) = (int)v->start;
    }
}

static void reset_instance(PtacFmu *f) {
    memset(&f->core, 0, sizeof f->core);
    memset(f->model, 0, ptac_model_size());
    apply_starts(f);
    ptac_model_reset(f->model);
}

/* The variable of a value reference if it has the type (else NULL, logged). */
static const PtacVar *lookup(PtacFmu *f, const char *call, fmi3ValueReference vr, int type, const char *suffix) {
    const PtacVar *v;
    if (vr == ptac_nvars) {
        ptac_log(f, PTAC_ERROR, "%s: valueReference %u: variable 'time' is not a%s %s%s", call, (unsigned)vr,
                 strchr("AEIOU", TYPE_NAMES[type][0]) != NULL ? "n" : "", TYPE_NAMES[type], suffix);
        return NULL;
    }
    if (vr > ptac_nvars) {
        ptac_log(f, PTAC_ERROR, "%s: valueReference %u: no variable%s", call, (unsigned)vr, suffix);
        return NULL;
    }
    v = &ptac_vars[vr];
    if (v->type != type) {
        ptac_log(f, PTAC_ERROR, "%s: valueReference %u: variable '%s' is not a%s %s%s", call, (unsigned)vr, v->name,
                 strchr("AEIOU", TYPE_NAMES[type][0]) != NULL ? "n" : "", TYPE_NAMES[type], suffix);
        return NULL;
    }
    return v;
}

/* Whether a variable may be set now (logged if not). */
static int settable(PtacFmu *f, const char *call, const PtacVar *v) {
    if (f->core.lifecycle == LC_TERMINATED) {
        ptac_log(f, PTAC_ERROR, "%s(%s): not allowed after terminate (ignored)", call, v->name);
        return 0;
    }
    if (v->causality == PTAC_C_OUTPUT) {
        ptac_log(f, PTAC_ERROR, "%s: %s is not settable (causality output) (ignored)", call, v->name);
        return 0;
    }
    if (v->causality == PTAC_C_PARAMETER && f->core.lifecycle >= LC_STEPPING) {
        ptac_log(f, PTAC_ERROR, "%s: parameter (variability fixed) cannot be set after initialization (ignored)",
                 v->name);
        return 0;
    }
    return 1;
}

/* Whether a call may run in the current state (logged if not). */
static int allowed(PtacFmu *f, const char *call, int state) {
    if (f->core.lifecycle == state) return 1;
    ptac_log(f, PTAC_ERROR, "%s: not allowed %s (ignored)", call, WHERE[f->core.lifecycle]);
    return 0;
}

/* The common argument check of the get/set functions: no NULL arrays, scalars only. */
static int args_ok(PtacFmu *f, const char *call, const void *vr, size_t nvr, const void *value, size_t nvalues) {
    if (nvr > 0 && (vr == NULL || value == NULL)) return 0;
    if (nvalues != nvr) {
        ptac_log(f, PTAC_ERROR, "%s: nValues = %lu: must be nValueReferences = %lu (every variable is a scalar)", call,
                 (unsigned long)nvalues, (unsigned long)nvr);
        return 0;
    }
    return 1;
}

/* ------------------------------------------------------------------------ common functions */
const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    PtacFmu *f = (PtacFmu *)instance;
    unsigned mask = 0;
    size_t i;
    int k;
    if (f == NULL || (nCategories > 0 && categories == NULL)) return fmi3Error;
    for (i = 0; i < nCategories; ++i) {
        for (k = 0; k < N_CATEGORIES; ++k)
            if (categories[i] != NULL && strcmp(categories[i], CATEGORIES[k]) == 0) break;
        if (k == N_CATEGORIES) {
            ptac_log(f, PTAC_ERROR,
                     "setDebugLogging: unknown log category '%s' (known: logStatusWarning, logStatusDiscard, "
                     "logStatusError, logStatusFatal, logAll) (ignored)",
                     categories[i] != NULL ? categories[i] : "");
            return fmi3Error;
        }
        mask |= 1u << k;
    }
    f->logging_on = loggingOn != fmi3False;
    f->categories = nCategories == 0 ? (1u << N_CATEGORIES) - 1 : mask;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    PtacFmu *f;
    const char *name = instanceName != NULL ? instanceName : "";
    const char *why = NULL;
    char msg[PTAC_MSG_LEN];
    (void)resourcePath; /* the native FMUs need no resources */
    (void)visible, (void)requiredIntermediateVariables, (void)intermediateUpdate;
    if (name[0] == '\0') {
        why = "fmi3InstantiateCoSimulation: instanceName must not be empty";
    } else if (instantiationToken == NULL || strcmp(instantiationToken, ptac_guid) != 0) {
        ptac_msg(msg, sizeof msg, "fmi3InstantiateCoSimulation: instantiationToken %s is not this FMU's (%s)",
                 instantiationToken ? instantiationToken : "(null)", ptac_guid);
        why = msg;
    } else if (eventModeUsed) {
        why = "fmi3InstantiateCoSimulation: eventModeUsed = true: this FMU has no event mode (hasEventMode = false)";
    } else if (nRequiredIntermediateVariables > 0) {
        why = "fmi3InstantiateCoSimulation: requiredIntermediateVariables: this FMU provides no intermediate update";
    }
    if (why != NULL) {
        emit(logMessage, instanceEnvironment, 1, ~0u, PTAC_ERROR, why);
        return NULL;
    }
    f = (PtacFmu *)mem_alloc(sizeof *f);
    if (f == NULL) return NULL;
    f->env = instanceEnvironment;
    f->logger = logMessage;
    f->name = (char *)mem_alloc(strlen(name) + 1);
    f->model = mem_alloc(ptac_model_size());
    if (f->name == NULL || f->model == NULL) {
        emit(logMessage, instanceEnvironment, 1, ~0u, PTAC_ERROR, "fmi3InstantiateCoSimulation: out of memory");
        free(f->name);
        free(f->model);
        free(f);
        return NULL;
    }
    strcpy(f->name, name);
    f->logging_on = loggingOn != fmi3False;
    f->early_return = earlyReturnAllowed != fmi3False;
    f->categories = (1u << N_CATEGORIES) - 1;
    reset_instance(f);
    return f;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn;
    emit(logMessage, instanceEnvironment, 1, ~0u, PTAC_ERROR,
         "fmi3InstantiateModelExchange: this FMU supports Co-Simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn;
    (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    emit(logMessage, instanceEnvironment, 1, ~0u, PTAC_ERROR,
         "fmi3InstantiateScheduledExecution: this FMU supports Co-Simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    PtacFmu *f = (PtacFmu *)instance;
    if (f == NULL) return;
    free(f->model);
    free(f->name);
    free(f);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    PtacFmu *f = (PtacFmu *)instance;
    char r[32];
    if (f == NULL) return fmi3Error;
    if (!allowed(f, "enterInitializationMode", LC_INSTANTIATED)) return fmi3Error;
    if (!isfinite(startTime)) {
        ptac_log(f, PTAC_ERROR, "enterInitializationMode: startTime = %s: must be finite (ignored)",
                 ptac_repr(startTime, r));
        return fmi3Error;
    }
    if (stopTimeDefined && !(stopTime >= startTime)) {
        ptac_log(f, PTAC_ERROR, "enterInitializationMode: stopTime = %s: must be >= startTime (ignored)",
                 ptac_repr(stopTime, r));
        return fmi3Error;
    }
    if (toleranceDefined && !(isfinite(tolerance) && tolerance > 0)) {
        ptac_log(f, PTAC_ERROR, "enterInitializationMode: tolerance = %s: must be > 0 (ignored)",
                 ptac_repr(tolerance, r));
        return fmi3Error;
    }
    /* stopTime is only checked: it never overrides the controller's T */
    f->core.start_time = f->core.time = startTime;
    f->core.lifecycle = LC_INIT;
    return fmi3OK;
}

static fmi3Status exitInitializationMode_work(fmi3Instance instance) {
    PtacFmu *f = (PtacFmu *)instance;
    char msg[PTAC_MSG_LEN];
    int status;
    if (f == NULL) return fmi3Error;
    if (!allowed(f, "exitInitializationMode", LC_INIT)) return fmi3Error;
    f->core.lifecycle = LC_STEPPING; /* no event mode: straight into step mode */
    msg[0] = '\0';
    status = ptac_model_exit_init(f->model, f->core.start_time, f, msg, sizeof msg);
    if (status >= PTAC_ERROR) {
        f->core.refused = 1;
        ptac_msg(f->core.reason, sizeof f->core.reason, "%s", msg);
        ptac_log(f, PTAC_ERROR, "%s", msg);
        return fmi3Error;
    }
    return (fmi3Status)status;
}

static fmi3Status unsupported(fmi3Instance instance, const char *call, const char *why) {
    PtacFmu *f = (PtacFmu *)instance;
    if (f == NULL) return fmi3Error;
    ptac_log(f, PTAC_ERROR, "%s: not supported (%s)", call, why);
    return fmi3Error;
}

#define NO_EVENTS "hasEventMode = false: the FMU has no event mode"
#define CS_ONLY "a Co-Simulation FMU only"
#define NO_CLOCKS "the FMU has no clock"

fmi3Status fmi3EnterEventMode(fmi3Instance instance) { return unsupported(instance, "enterEventMode", NO_EVENTS); }

fmi3Status fmi3Terminate(fmi3Instance instance) {
    PtacFmu *f = (PtacFmu *)instance;
    if (f == NULL) return fmi3Error;
    if (!allowed(f, "terminate", LC_STEPPING)) return fmi3Error;
    f->core.lifecycle = LC_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    PtacFmu *f = (PtacFmu *)instance;
    if (f == NULL) return fmi3Error;
    reset_instance(f);
    return fmi3OK;
}

/* ------------------------------------------------------------------------ get / set */
static fmi3Status getFloat64_work(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 value[], size_t nValues) {
    PtacFmu *f = (PtacFmu *)instance;
    fmi3Status status = fmi3OK;
    char r[32];
    size_t i;
    if (f == NULL || !args_ok(f, "getFloat64", vr, nvr, value, nValues)) return fmi3Error;
    for (i = 0; i < nvr; ++i) {
        const PtacVar *v = vr[i] == ptac_nvars ? NULL : lookup(f, "getFloat64", vr[i], PTAC_T_REAL, "");
        double x = 0.0;
        if (vr[i] == ptac_nvars) {
            x = f->core.time; /* the independent variable: valueReference ptac_nvars */
        } else if (v == NULL) {
            status = worst(status, PTAC_ERROR);
        } else if (v->causality == PTAC_C_PARAMETER) {
            x = *(const double *)param_ptr(f, v);
        } else if (v->causality == PTAC_C_INPUT) {
            x = ptac_model_get_input(f->model, v->index);
        } else {
            status = worst(status, ptac_model_get_output(f->model, v->index, v->name, &x, f));
            if (!isfinite(x)) {
                ptac_log(f, PTAC_ERROR, "getFloat64(%s) = %s: non-finite value refused (reads 0)", v->name,
                         ptac_repr(x, r));
                x = 0.0;
                status = worst(status, PTAC_WARNING);
            }
        }
        value[i] = x;
    }
    return status;
}

/* An Int32 (PTAC_T_INTEGER) or an Enumeration (PTAC_T_ENUM, through the Int64 functions): only
 * parameters have these types. */
static fmi3Status get_int(PtacFmu *f, const char *call, int type, const fmi3ValueReference vr[], size_t nvr,
                          int64_t *out64, int32_t *out32) {
    fmi3Status status = fmi3OK;
    size_t i;
    for (i = 0; i < nvr; ++i) {
        const PtacVar *v = lookup(f, call, vr[i], type, "");
        int k = 0;
        if (v == NULL)
            status = worst(status, PTAC_ERROR);
        else
            k = *(const int *)param_ptr(f, v);
        if (out64 != NULL) out64[i] = k;
        if (out32 != NULL) out32[i] = k;
    }
    return status;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 value[],
                        size_t nValues) {
    PtacFmu *f = (PtacFmu *)instance;
    if (f == NULL || !args_ok(f, "getInt32", vr, nvr, value, nValues)) return fmi3Error;
    return get_int(f, "getInt32", PTAC_T_INTEGER, vr, nvr, NULL, value);
}

fmi3Status fmi3GetInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int64 value[],
                        size_t nValues) {
    PtacFmu *f = (PtacFmu *)instance;
    if (f == NULL || !args_ok(f, "getInt64", vr, nvr, value, nValues)) return fmi3Error;
    return get_int(f, "getInt64", PTAC_T_ENUM, vr, nvr, value, NULL);
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean value[],
                          size_t nValues) {
    PtacFmu *f = (PtacFmu *)instance;
    fmi3Status status = fmi3OK;
    size_t i;
    if (f == NULL || !args_ok(f, "getBoolean", vr, nvr, value, nValues)) return fmi3Error;
    for (i = 0; i < nvr; ++i) {
        const PtacVar *v = lookup(f, "getBoolean", vr[i], PTAC_T_BOOLEAN, "");
        value[i] = fmi3False;
        if (v == NULL)
            status = worst(status, PTAC_ERROR);
        else
            value[i] = *(const int *)param_ptr(f, v) ? fmi3True : fmi3False;
    }
    return status;
}

/* A value reference of a type the FMU has no variable of: every one is refused. */
static fmi3Status no_type(PtacFmu *f, const char *call, const char *type, const fmi3ValueReference vr[], size_t nvr,
                          const char *suffix) {
    size_t i;
    if (nvr > 0 && vr == NULL) return fmi3Error;
    for (i = 0; i < nvr; ++i) {
        if (vr[i] > ptac_nvars)
            ptac_log(f, PTAC_ERROR, "%s: valueReference %u: no variable%s", call, (unsigned)vr[i], suffix);
        else
            ptac_log(f, PTAC_ERROR, "%s: valueReference %u: variable '%s' is not a%s %s%s", call, (unsigned)vr[i],
                     vr[i] == ptac_nvars ? "time" : ptac_vars[vr[i]].name, strchr("AEIOU", type[0]) != NULL ? "n" : "",
                     type, suffix);
    }
    return nvr > 0 ? fmi3Error : fmi3OK;
}

/* The getters and setters of the types the FMU has no variable of (zeroed reads). */
#define NO_GET(Type, CType, Zero)                                                                                   \
    fmi3Status fmi3Get##Type(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, CType value[],      \
                             size_t nValues) {                                                                     \
        PtacFmu *f = (PtacFmu *)instance;                                                                          \
        size_t i;                                                                                                  \
        if (f == NULL || !args_ok(f, "get" #Type, vr, nvr, value, nValues)) return fmi3Error;                      \
        for (i = 0; i < nvr; ++i) value[i] = Zero;                                                                 \
        return no_type(f, "get" #Type, #Type, vr, nvr, "");                                                        \
    }
#define NO_SET(Type, CType)                                                                                         \
    fmi3Status fmi3Set##Type(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,                     \
                             const CType value[], size_t nValues) {                                                \
        PtacFmu *f = (PtacFmu *)instance;                                                                          \
        if (f == NULL || !args_ok(f, "set" #Type, vr, nvr, value, nValues)) return fmi3Error;                      \
        return no_type(f, "set" #Type, #Type, vr, nvr, " (ignored)");                                              \
    }
NO_GET(Float32, fmi3Float32, 0.0f)
NO_GET(Int8, fmi3Int8, 0)
NO_GET(UInt8, fmi3UInt8, 0)
NO_GET(Int16, fmi3Int16, 0)
NO_GET(UInt16, fmi3UInt16, 0)
NO_GET(UInt32, fmi3UInt32, 0)
NO_GET(UInt64, fmi3UInt64, 0)
NO_GET(String, fmi3String, "")
NO_SET(Float32, fmi3Float32)
NO_SET(Int8, fmi3Int8)
NO_SET(UInt8, fmi3UInt8)
NO_SET(Int16, fmi3Int16)
NO_SET(UInt16, fmi3UInt16)
NO_SET(UInt32, fmi3UInt32)
NO_SET(UInt64, fmi3UInt64)
NO_SET(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues) {
    PtacFmu *f = (PtacFmu *)instance;
    size_t i;
    if (f == NULL || !args_ok(f, "getBinary", vr, nvr, values, nValues) || (nvr > 0 && valueSizes == NULL))
        return fmi3Error;
    for (i = 0; i < nvr; ++i) {
        valueSizes[i] = 0;
        values[i] = NULL;
    }
    return no_type(f, "getBinary", "Binary", vr, nvr, "");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    PtacFmu *f = (PtacFmu *)instance;
    (void)valueSizes;
    if (f == NULL || !args_ok(f, "setBinary", vr, nvr, values, nValues)) return fmi3Error;
    return no_type(f, "setBinary", "Binary", vr, nvr, " (ignored)");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    PtacFmu *f = (PtacFmu *)instance;
    size_t i;
    if (f == NULL || (nvr > 0 && (vr == NULL || values == NULL))) return fmi3Error;
    for (i = 0; i < nvr; ++i) values[i] = fmi3ClockInactive;
    return no_type(f, "getClock", "Clock", vr, nvr, "");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    PtacFmu *f = (PtacFmu *)instance;
    if (f == NULL || (nvr > 0 && (vr == NULL || values == NULL))) return fmi3Error;
    return no_type(f, "setClock", "Clock", vr, nvr, " (ignored)");
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 value[], size_t nValues) {
    PtacFmu *f = (PtacFmu *)instance;
    fmi3Status status = fmi3OK;
    size_t i;
    if (f == NULL || !args_ok(f, "setFloat64", vr, nvr, value, nValues)) return fmi3Error;
    for (i = 0; i < nvr; ++i) {
        const PtacVar *v = vr[i] == ptac_nvars ? NULL : lookup(f, "setFloat64", vr[i], PTAC_T_REAL, " (ignored)");
        if (vr[i] == ptac_nvars) {
            ptac_log(f, PTAC_ERROR, "setFloat64: time is the independent variable: it cannot be set (ignored)");
            status = worst(status, PTAC_ERROR);
        } else if (v == NULL || !settable(f, "setFloat64", v)) {
            status = worst(status, PTAC_ERROR);
        } else if (v->causality == PTAC_C_PARAMETER) {
            *(double *)param_ptr(f, v) = value[i];
        } else {
            ptac_model_set_input(f->model, v->index, value[i]);
        }
    }
    return status;
}

static fmi3Status set_int(PtacFmu *f, const char *call, int type, const fmi3ValueReference vr[], size_t nvr,
                          const int64_t *in64, const int32_t *in32) {
    fmi3Status status = fmi3OK;
    size_t i;
    for (i = 0; i < nvr; ++i) {
        const PtacVar *v = lookup(f, call, vr[i], type, " (ignored)");
        int64_t k = in64 != NULL ? in64[i] : in32[i];
        if (v == NULL || !settable(f, call, v)) {
            status = worst(status, PTAC_ERROR);
        } else if (type == PTAC_T_ENUM && (k < 0 || k >= v->nitems)) {
            ptac_log(f, PTAC_ERROR, "%s(%s = %lld): not an item of its Enumeration (0 .. %d) (ignored)", call,
                     v->name, (long long)k, v->nitems - 1);
            status = worst(status, PTAC_ERROR);
        } else {
            *(int *)param_ptr(f, v) = (int)k;
        }
    }
    return status;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 value[],
                        size_t nValues) {
    PtacFmu *f = (PtacFmu *)instance;
    if (f == NULL || !args_ok(f, "setInt32", vr, nvr, value, nValues)) return fmi3Error;
    return set_int(f, "setInt32", PTAC_T_INTEGER, vr, nvr, NULL, value);
}

fmi3Status fmi3SetInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int64 value[],
                        size_t nValues) {
    PtacFmu *f = (PtacFmu *)instance;
    if (f == NULL || !args_ok(f, "setInt64", vr, nvr, value, nValues)) return fmi3Error;
    return set_int(f, "setInt64", PTAC_T_ENUM, vr, nvr, value, NULL);
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean value[], size_t nValues) {
    PtacFmu *f = (PtacFmu *)instance;
    fmi3Status status = fmi3OK;
    size_t i;
    if (f == NULL || !args_ok(f, "setBoolean", vr, nvr, value, nValues)) return fmi3Error;
    for (i = 0; i < nvr; ++i) {
        const PtacVar *v = lookup(f, "setBoolean", vr[i], PTAC_T_BOOLEAN, " (ignored)");
        if (v == NULL || !settable(f, "setBoolean", v))
            status = worst(status, PTAC_ERROR);
        else
            *(int *)param_ptr(f, v) = value[i] != fmi3False;
    }
    return status;
}

/* ------------------------------------------------------------------------ dependencies */
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference, (void)nDependencies;
    return unsupported(instance, "getNumberOfVariableDependencies",
                       "providesPerElementDependencies = false: the dependencies are in the model description");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent, (void)elementIndicesOfDependent, (void)independents, (void)elementIndicesOfIndependents;
    (void)dependencyKinds, (void)nDependencies;
    return unsupported(instance, "getVariableDependencies",
                       "providesPerElementDependencies = false: the dependencies are in the model description");
}

/* ------------------------------------------------------------------------ FMU state */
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

static void fill_state(PtacFmu *f, unsigned char *blob) {
    PtacStateHeader h;
    memset(blob, 0, state_size());
    memcpy(blob + CORE_AT, &f->core, sizeof f->core);
    memcpy(blob + MODEL_AT, f->model, ptac_model_size());
    memset(&h, 0, sizeof h);
    memcpy(h.magic, STATE_MAGIC, 8);
    h.version = PTAC_STATE_VERSION;
    h.core_size = (uint32_t)sizeof(PtacCore);
    h.model_size = (uint32_t)ptac_model_size();
    ptac_msg(h.guid, sizeof h.guid, "%s", ptac_guid);
    h.checksum = fnv1a(blob + CORE_AT, state_size() - CORE_AT);
    memcpy(blob, &h, sizeof h);
}

/* Whether bytes[0..size) are a state of this FMU: 0, or -1 with why in msg. */
static int check_state(PtacFmu *f, const unsigned char *bytes, size_t size, char *msg, size_t len) {
    PtacStateHeader h;
    PtacCore core;
    const unsigned char *params;
    unsigned i;
    if (bytes == NULL || size < sizeof h) return ptac_msg(msg, len, "too short"), -1;
    memcpy(&h, bytes, sizeof h);
    if (memcmp(h.magic, STATE_MAGIC, 8) != 0) return ptac_msg(msg, len, "no ptac-cosim FMI 3.0 FMU state"), -1;
    if (h.version != PTAC_STATE_VERSION)
        return ptac_msg(msg, len, "version %u, this FMU's is %u", (unsigned)h.version, PTAC_STATE_VERSION), -1;
    h.guid[sizeof h.guid - 1] = '\0';
    if (strcmp(h.guid, ptac_guid) != 0) {
        /* the GUID as printable ASCII only: a garbled state's bytes must not reach the log */
        for (i = 0; h.guid[i] != '\0'; ++i)
            if (h.guid[i] < 0x20 || h.guid[i] > 0x7e) h.guid[i] = '?';
        return ptac_msg(msg, len, "the state of another FMU (instantiation token %s)", h.guid), -1;
    }
    if (h.core_size != sizeof(PtacCore) || h.model_size != ptac_model_size() || size != state_size())
        return ptac_msg(msg, len, "size %lu, expected %lu", (unsigned long)size, (unsigned long)state_size()), -1;
    if (fnv1a(bytes + CORE_AT, size - CORE_AT) != h.checksum) return ptac_msg(msg, len, "checksum mismatch"), -1;
    memcpy(&core, bytes + CORE_AT, sizeof core);
    if (core.lifecycle < LC_INSTANTIATED || core.lifecycle > LC_TERMINATED || (core.refused != 0 && core.refused != 1)
        || memchr(core.reason, '\0', sizeof core.reason) == NULL || !isfinite(core.start_time) || !isfinite(core.time))
        return ptac_msg(msg, len, "an invalid lifecycle state"), -1;
    /* the parameter block sits at the same place in any model block of this FMU */
    params = bytes + MODEL_AT + ((const char *)ptac_model_params(f->model) - (const char *)f->model);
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

/* Whether a state object is one of this FMU's (not merely of a ptac-cosim FMU: its size is this FMU's). */
static int is_state(const void *state) {
    const PtacStateHeader *h = (const PtacStateHeader *)state;
    return h != NULL && memcmp(h->magic, STATE_MAGIC, 8) == 0 && h->version == PTAC_STATE_VERSION
           && h->core_size == sizeof(PtacCore) && h->model_size == ptac_model_size()
           && strncmp(h->guid, ptac_guid, sizeof h->guid) == 0;
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    PtacFmu *f = (PtacFmu *)instance;
    unsigned char *blob;
    if (f == NULL || FMUState == NULL) return fmi3Error;
    blob = is_state(*FMUState) ? (unsigned char *)*FMUState : (unsigned char *)mem_alloc(state_size());
    if (blob == NULL) {
        ptac_log(f, PTAC_ERROR, "getFMUState: out of memory");
        return fmi3Error;
    }
    fill_state(f, blob);
    *FMUState = blob;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    PtacFmu *f = (PtacFmu *)instance;
    char why[PTAC_MSG_LEN];
    const unsigned char *bytes = (const unsigned char *)FMUState;
    if (f == NULL) return fmi3Error;
    if (!is_state(FMUState)) {
        ptac_log(f, PTAC_ERROR, "setFMUState: not a state of this FMU (ignored)");
        return fmi3Error;
    }
    if (check_state(f, bytes, state_size(), why, sizeof why) != 0) {
        ptac_log(f, PTAC_ERROR, "setFMUState: not a state of this FMU (%s) (state unchanged)", why);
        return fmi3Error;
    }
    memcpy(&f->core, bytes + CORE_AT, sizeof f->core);
    memcpy(f->model, bytes + MODEL_AT, ptac_model_size());
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    PtacFmu *f = (PtacFmu *)instance;
    if (f == NULL || FMUState == NULL) return fmi3Error;
    free(*FMUState);
    *FMUState = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    PtacFmu *f = (PtacFmu *)instance;
    if (f == NULL || size == NULL) return fmi3Error;
    if (!is_state(FMUState)) {
        ptac_log(f, PTAC_ERROR, "serializedFMUStateSize: not a state of this FMU (ignored)");
        return fmi3Error;
    }
    *size = state_size();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    PtacFmu *f = (PtacFmu *)instance;
    if (f == NULL || serializedState == NULL) return fmi3Error;
    if (!is_state(FMUState)) {
        ptac_log(f, PTAC_ERROR, "serializeFMUState: not a state of this FMU (ignored)");
        return fmi3Error;
    }
    if (size < state_size()) {
        ptac_log(f, PTAC_ERROR, "serializeFMUState: size %lu: must be >= %lu (ignored)", (unsigned long)size,
                 (unsigned long)state_size());
        return fmi3Error;
    }
    memcpy(serializedState, FMUState, state_size());
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    PtacFmu *f = (PtacFmu *)instance;
    char why[PTAC_MSG_LEN];
    unsigned char *copy;
    if (f == NULL || FMUState == NULL) return fmi3Error;
    if (serializedState == NULL || size != state_size()) {
        ptac_msg(why, sizeof why, "size %lu, expected %lu", (unsigned long)size, (unsigned long)state_size());
    } else {
        copy = (unsigned char *)mem_alloc(state_size()); /* aligned, for the model's check */
        if (copy == NULL) {
            ptac_log(f, PTAC_ERROR, "deserializeFMUState: out of memory");
            return fmi3Error;
        }
        memcpy(copy, serializedState, size);
        if (check_state(f, copy, size, why, sizeof why) == 0) {
            if (is_state(*FMUState)) { /* reuse the importer's state object */
                memcpy(*FMUState, copy, size);
                free(copy);
            } else {
                *FMUState = copy;
            }
            return fmi3OK;
        }
        free(copy);
    }
    ptac_log(f, PTAC_ERROR, "deserializeFMUState: not a state of this FMU (%s) (ignored)", why);
    return fmi3Error;
}

/* ------------------------------------------------------------------------ what the FMU does not provide */
#define NO_DERIVATIVES "providesDirectionalDerivatives = providesAdjointDerivatives = false"

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed, (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "getDirectionalDerivative", NO_DERIVATIVES);
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed, (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "getAdjointDerivative", NO_DERIVATIVES);
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "enterConfigurationMode", "the FMU has no structural parameter");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "exitConfigurationMode", "the FMU has no structural parameter");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr, (void)nvr, (void)intervals, (void)qualifiers;
    return unsupported(instance, "getIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions, (void)qualifiers;
    return unsupported(instance, "getIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[]) {
    (void)vr, (void)nvr, (void)shifts;
    return unsupported(instance, "getShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    return unsupported(instance, "getShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[]) {
    (void)vr, (void)nvr, (void)intervals;
    return unsupported(instance, "setIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    return unsupported(instance, "setIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    (void)vr, (void)nvr, (void)shifts;
    return unsupported(instance, "setShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr, (void)nvr, (void)counters, (void)resolutions;
    return unsupported(instance, "setShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return unsupported(instance, "evaluateDiscreteStates", NO_EVENTS);
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    (void)discreteStatesNeedUpdate, (void)terminateSimulation, (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged, (void)nextEventTimeDefined, (void)nextEventTime;
    return unsupported(instance, "updateDiscreteStates", NO_EVENTS);
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    return unsupported(instance, "enterContinuousTimeMode", CS_ONLY);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint, (void)enterEventMode, (void)terminateSimulation;
    return unsupported(instance, "completedIntegratorStep", CS_ONLY);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    return unsupported(instance, "setTime", CS_ONLY);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates, (void)nContinuousStates;
    return unsupported(instance, "setContinuousStates", CS_ONLY);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    (void)derivatives, (void)nContinuousStates;
    return unsupported(instance, "getContinuousStateDerivatives", CS_ONLY);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    (void)eventIndicators, (void)nEventIndicators;
    return unsupported(instance, "getEventIndicators", CS_ONLY);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    (void)continuousStates, (void)nContinuousStates;
    return unsupported(instance, "getContinuousStates", CS_ONLY);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    (void)nominals, (void)nContinuousStates;
    return unsupported(instance, "getNominalsOfContinuousStates", CS_ONLY);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    (void)nEventIndicators;
    return unsupported(instance, "getNumberOfEventIndicators", CS_ONLY);
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    (void)nContinuousStates;
    return unsupported(instance, "getNumberOfContinuousStates", CS_ONLY);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference, (void)activationTime;
    return unsupported(instance, "activateModelPartition", CS_ONLY);
}

/* ------------------------------------------------------------------------ co-simulation */
fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    return unsupported(instance, "enterStepMode", "step mode follows exitInitializationMode: no event mode");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    size_t i;
    (void)vr, (void)orders;
    for (i = 0; values != NULL && i < nvr && i < nValues; ++i) values[i] = 0.0;
    return unsupported(instance, "getOutputDerivatives", "maxOutputDerivativeOrder = 0");
}

static fmi3Status doStep_work(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h, fmi3Boolean *earlyReturn,
                              fmi3Float64 *lastSuccessfulTime) {
    PtacFmu *f = (PtacFmu *)instance;
    double end = HUGE_VAL, t_reached = t + h;
    char rt[32], rh[32];
    int status = PTAC_OK, early = 0;
    if (f->core.lifecycle == LC_TERMINATED) {
        ptac_log(f, PTAC_ERROR, "doStep: not allowed after terminate");
        return fmi3Error;
    }
    if (f->core.lifecycle != LC_STEPPING) {
        ptac_log(f, PTAC_ERROR, "doStep before initialization (call exitInitializationMode first)");
        return fmi3Error;
    }
    if (f->core.refused) {
        ptac_log(f, PTAC_ERROR, "doStep refused: %s", f->core.reason);
        return fmi3Discard;
    }
    if (!(isfinite(t) && isfinite(h) && h >= 0)) {
        ptac_log(f, PTAC_ERROR, "doStep(t = %s, h = %s): t and h must be finite, h >= 0", ptac_repr(t, rt),
                 ptac_repr(h, rh));
        return fmi3Error;
    }
    if (f->early_return) {
        status = ptac_model_step_end(f->model, t, &end, f);
        /* short of t + h by more than 1e-9 of the step: a step the importer computed as t_next - t
         * from the model's own hint is taken whole */
        if (end > t && h - (end - t) > 1e-9 * h) {
            early = 1;
            h = end - t;
            t_reached = end;
        }
    }
    status = status > PTAC_OK ? status : PTAC_OK;
    {
        int s = ptac_model_step(f->model, t, h, f);
        status = s > status ? s : status;
    }
    if (status >= PTAC_DISCARD) return (fmi3Status)status; /* nothing changed: still at t */
    f->core.time = t_reached;
    *earlyReturn = early ? fmi3True : fmi3False;
    *lastSuccessfulTime = t_reached;
    return (fmi3Status)status;
}

/* fmi3ExitInitializationMode: the model's arithmetic runs between a save and a restore of the host's
 * floating-point exception flags (an overflow or an invalid comparison inside the law never reaches the host). */
fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    fexcept_t flags;
    fmi3Status status;
    fegetexceptflag(&flags, FE_ALL_EXCEPT);
    status = exitInitializationMode_work(instance);
    fesetexceptflag(&flags, FE_ALL_EXCEPT);
    return status;
}

/* fmi3GetFloat64: the same save and restore of the host's floating-point exception flags. */
fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 value[],
                          size_t nValues) {
    fexcept_t flags;
    fmi3Status status;
    fegetexceptflag(&flags, FE_ALL_EXCEPT);
    status = getFloat64_work(instance, vr, nvr, value, nValues);
    fesetexceptflag(&flags, FE_ALL_EXCEPT);
    return status;
}

/* fmi3DoStep: the same save and restore of the host's floating-point exception flags. */
fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    fexcept_t flags;
    fmi3Status status;
    fmi3Boolean early = fmi3False;
    fmi3Float64 last = currentCommunicationPoint;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (instance == NULL) return fmi3Error;
    fegetexceptflag(&flags, FE_ALL_EXCEPT);
    status = doStep_work(instance, currentCommunicationPoint, communicationStepSize, &early, &last);
    fesetexceptflag(&flags, FE_ALL_EXCEPT);
    if (eventHandlingNeeded != NULL) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation != NULL) *terminateSimulation = fmi3False;
    if (earlyReturn != NULL) *earlyReturn = early;
    if (lastSuccessfulTime != NULL) *lastSuccessfulTime = last;
    return status;
}
