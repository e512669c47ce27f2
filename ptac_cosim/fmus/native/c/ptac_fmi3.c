/* ptac_fmi3.c - the FMI 3.0 Co-Simulation interface of the native FMUs, over ptac_model.h.
 *
 * The FMI 3.0 twin of ptac_fmi2.c, over the same glue, the same generated table and the same
 * shared part (ptac_layer.c: lifecycle, parameters, set checks, log categories, FMU state): the same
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
#include "ptac_layer.h"
#include "ptac_model.h"

static const char *const TYPE_NAMES[] = {"Float64", "Int32", "Boolean", "Enumeration"};

struct PtacFmu {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback logger;
    char *name;
    int logging_on;
    int early_return; /* the importer allowed early return */
    unsigned categories; /* bit i: PTAC_CATEGORIES[i] enabled */
    PtacInstance in; /* the version-neutral part (ptac_layer.h) */
};

static const PtacStateKind STATE_KIND = {"PTACFM3", "ptac-cosim FMI 3.0 FMU state", "instantiation token"};

/* ------------------------------------------------------------------------ memory, logging */
static void *mem_alloc(size_t size) { return calloc(1, size); }

static void emit(fmi3LogMessageCallback logger, fmi3InstanceEnvironment env, int logging_on, unsigned categories,
                 int status, const char *text) {
    if (logger == NULL || !ptac_layer_logs(logging_on, categories, status)) return;
    logger(env, (fmi3Status)status, ptac_layer_category(status), text);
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
PtacInstance *ptac_instance(PtacFmu *f) { return &f->in; }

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
    unsigned mask;
    if (f == NULL || (nCategories > 0 && categories == NULL)) return fmi3Error;
    if (ptac_layer_categories(f, nCategories, categories, &mask) != 0) return fmi3Error;
    f->logging_on = loggingOn != fmi3False;
    f->categories = mask;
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
    f->in.model = mem_alloc(ptac_model_size());
    if (f->name == NULL || f->in.model == NULL) {
        emit(logMessage, instanceEnvironment, 1, ~0u, PTAC_ERROR, "fmi3InstantiateCoSimulation: out of memory");
        free(f->name);
        free(f->in.model);
        free(f);
        return NULL;
    }
    strcpy(f->name, name);
    f->logging_on = loggingOn != fmi3False;
    f->early_return = earlyReturnAllowed != fmi3False;
    f->categories = (1u << PTAC_N_CATEGORIES) - 1;
    ptac_layer_reset(f);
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
    free(f->in.model);
    free(f->name);
    free(f);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    PtacFmu *f = (PtacFmu *)instance;
    char r[32];
    if (f == NULL) return fmi3Error;
    if (!ptac_layer_allowed(f, "enterInitializationMode", LC_INSTANTIATED)) return fmi3Error;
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
    f->in.core.start_time = f->in.core.time = startTime;
    f->in.core.lifecycle = LC_INIT;
    return fmi3OK;
}

static fmi3Status exitInitializationMode_work(fmi3Instance instance) {
    PtacFmu *f = (PtacFmu *)instance;
    char msg[PTAC_MSG_LEN];
    int status;
    if (f == NULL) return fmi3Error;
    if (!ptac_layer_allowed(f, "exitInitializationMode", LC_INIT)) return fmi3Error;
    f->in.core.lifecycle = LC_STEPPING; /* no event mode: straight into step mode */
    msg[0] = '\0';
    status = ptac_model_exit_init(f->in.model, f->in.core.start_time, f, msg, sizeof msg);
    if (status >= PTAC_ERROR) {
        f->in.core.refused = 1;
        ptac_msg(f->in.core.reason, sizeof f->in.core.reason, "%s", msg);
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
    if (!ptac_layer_allowed(f, "terminate", LC_STEPPING)) return fmi3Error;
    f->in.core.lifecycle = LC_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    PtacFmu *f = (PtacFmu *)instance;
    if (f == NULL) return fmi3Error;
    ptac_layer_reset(f);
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
            x = f->in.core.time; /* the independent variable: valueReference ptac_nvars */
        } else if (v == NULL) {
            status = worst(status, PTAC_ERROR);
        } else if (v->causality == PTAC_C_PARAMETER) {
            x = *(const double *)ptac_layer_param(f, v);
        } else if (v->causality == PTAC_C_INPUT) {
            x = ptac_model_get_input(f->in.model, v->index);
        } else {
            status = worst(status, ptac_model_get_output(f->in.model, v->index, v->name, &x, f));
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
            k = *(const int *)ptac_layer_param(f, v);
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
            value[i] = *(const int *)ptac_layer_param(f, v) ? fmi3True : fmi3False;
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
        } else if (v == NULL || !ptac_layer_settable(f, "setFloat64", v)) {
            status = worst(status, PTAC_ERROR);
        } else if (v->causality == PTAC_C_PARAMETER) {
            *(double *)ptac_layer_param(f, v) = value[i];
        } else {
            ptac_model_set_input(f->in.model, v->index, value[i]);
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
        if (v == NULL || !ptac_layer_settable(f, call, v)) {
            status = worst(status, PTAC_ERROR);
        } else if (type == PTAC_T_ENUM && (k < 0 || k >= v->nitems)) {
            ptac_log(f, PTAC_ERROR, "%s(%s = %lld): not an item of its Enumeration (0 .. %d) (ignored)", call,
                     v->name, (long long)k, v->nitems - 1);
            status = worst(status, PTAC_ERROR);
        } else {
            *(int *)ptac_layer_param(f, v) = (int)k;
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
        if (v == NULL || !ptac_layer_settable(f, "setBoolean", v))
            status = worst(status, PTAC_ERROR);
        else
            *(int *)ptac_layer_param(f, v) = value[i] != fmi3False;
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

/* ------------------------------------------------------------------------ FMU state (ptac_layer.c) */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    PtacFmu *f = (PtacFmu *)instance;
    unsigned char *blob;
    if (f == NULL || FMUState == NULL) return fmi3Error;
    blob = ptac_state_is(&STATE_KIND, *FMUState) ? (unsigned char *)*FMUState : (unsigned char *)mem_alloc(ptac_state_size());
    if (blob == NULL) {
        ptac_log(f, PTAC_ERROR, "getFMUState: out of memory");
        return fmi3Error;
    }
    ptac_state_fill(f, &STATE_KIND, blob);
    *FMUState = blob;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    PtacFmu *f = (PtacFmu *)instance;
    char why[PTAC_MSG_LEN];
    const unsigned char *bytes = (const unsigned char *)FMUState;
    if (f == NULL) return fmi3Error;
    if (!ptac_state_is(&STATE_KIND, FMUState)) {
        ptac_log(f, PTAC_ERROR, "setFMUState: not a state of this FMU (ignored)");
        return fmi3Error;
    }
    if (ptac_state_check(f, &STATE_KIND, bytes, ptac_state_size(), why, sizeof why) != 0) {
        ptac_log(f, PTAC_ERROR, "setFMUState: not a state of this FMU (%s) (state unchanged)", why);
        return fmi3Error;
    }
    ptac_state_restore(f, bytes);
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
    if (!ptac_state_is(&STATE_KIND, FMUState)) {
        ptac_log(f, PTAC_ERROR, "serializedFMUStateSize: not a state of this FMU (ignored)");
        return fmi3Error;
    }
    *size = ptac_state_size();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    PtacFmu *f = (PtacFmu *)instance;
    if (f == NULL || serializedState == NULL) return fmi3Error;
    if (!ptac_state_is(&STATE_KIND, FMUState)) {
        ptac_log(f, PTAC_ERROR, "serializeFMUState: not a state of this FMU (ignored)");
        return fmi3Error;
    }
    if (size < ptac_state_size()) {
        ptac_log(f, PTAC_ERROR, "serializeFMUState: size %lu: must be >= %lu (ignored)", (unsigned long)size,
                 (unsigned long)ptac_state_size());
        return fmi3Error;
    }
    memcpy(serializedState, FMUState, ptac_state_size());
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    PtacFmu *f = (PtacFmu *)instance;
    char why[PTAC_MSG_LEN];
    unsigned char *copy;
    if (f == NULL || FMUState == NULL) return fmi3Error;
    if (serializedState == NULL || size != ptac_state_size()) {
        ptac_msg(why, sizeof why, "size %lu, expected %lu", (unsigned long)size, (unsigned long)ptac_state_size());
    } else {
        copy = (unsigned char *)mem_alloc(ptac_state_size()); /* aligned, for the model's check */
        if (copy == NULL) {
            ptac_log(f, PTAC_ERROR, "deserializeFMUState: out of memory");
            return fmi3Error;
        }
        memcpy(copy, serializedState, size);
        if (ptac_state_check(f, &STATE_KIND, copy, size, why, sizeof why) == 0) {
            if (ptac_state_is(&STATE_KIND, *FMUState)) { /* reuse the importer's state object */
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
    if (f->in.core.lifecycle == LC_TERMINATED) {
        ptac_log(f, PTAC_ERROR, "doStep: not allowed after terminate");
        return fmi3Error;
    }
    if (f->in.core.lifecycle != LC_STEPPING) {
        ptac_log(f, PTAC_ERROR, "doStep before initialization (call exitInitializationMode first)");
        return fmi3Error;
    }
    if (f->in.core.refused) {
        ptac_log(f, PTAC_ERROR, "doStep refused: %s", f->in.core.reason);
        return fmi3Discard;
    }
    if (!(isfinite(t) && isfinite(h) && h >= 0)) {
        ptac_log(f, PTAC_ERROR, "doStep(t = %s, h = %s): t and h must be finite, h >= 0", ptac_repr(t, rt),
                 ptac_repr(h, rh));
        return fmi3Error;
    }
    if (f->early_return) {
        status = ptac_model_step_end(f->in.model, t, &end, f);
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
        int s = ptac_model_step(f->in.model, t, h, f);
        status = s > status ? s : status;
    }
    if (status >= PTAC_DISCARD) return (fmi3Status)status; /* nothing changed: still at t */
    f->in.core.time = t_reached;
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
