/* ptac_fmi2.c - the FMI 2.0 Co-Simulation interface of the native FMUs, over ptac_model.h.
 *
 * Generic: what a variable means is the glue's (ptac_ctrl_fmu.c, ptac_plant_fmu.c); the
 * value references, types and causalities are the generated table's (ptac_vars.c). This file
 * owns the state machine, the status codes, the logger and the FMU state, with ptac_layer.c
 * (what it shares with the FMI 3.0 layer, ptac_fmi3.c).
 *
 * Status codes (the pythonfmu FMUs log the same messages but cannot return them):
 *   fmi2Error    a call in the wrong state (ignored, nothing changes), an unknown value
 *                reference or one of another type, a fixed parameter set after initialization,
 *                a set after terminate, invalid setupExperiment or doStep arguments, an
 *                invalid parameter at exitInitializationMode (every later doStep is then
 *                refused), a garbled or foreign FMU state (refused, nothing changes), an
 *                unsupported function (derivatives, asynchronous steps);
 *   fmi2Discard  a doStep the model refuses (a non-finite input, a plant step over its work
 *                limit) or one of a refused instance;
 *   fmi2Warning  a warning was logged, or a read was refused and reads 0 (e.g. u for a
 *                non-finite x: the refusal comes, with Discard, at the doStep).
 * Messages are logged with the pythonfmu FMUs' statuses and words; each message's '%' is
 * doubled (the FMI logger takes a printf format). Error messages are logged even with
 * logging off (they explain the status); the others only with logging on and their category
 * (logStatusWarning, logStatusDiscard, logStatusError, logStatusFatal, or logAll) enabled.
 *
 * FMU state: a header (magic, version, sizes, the GUID, an FNV-1a checksum of the rest), this
 * layer's plain-data part and the model block. A state whose header, checksum, lifecycle,
 * enumeration or Boolean values or model (ptac_model_check_state) does not fit is refused.
 *
 * No mutable globals: every instance is independent. Only the fmi2 functions are exported
 * (FMI2_Export; build with -fvisibility=hidden).
 */
#include <fenv.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "ptac_layer.h"
#include "ptac_model.h"

static const char *const TYPE_NAMES[] = {"Real", "Integer", "Boolean", "Integer"};

struct PtacFmu {
    fmi2CallbackFunctions cb;
    char *name;
    int logging_on;
    unsigned categories; /* bit i: PTAC_CATEGORIES[i] enabled */
    PtacInstance in; /* the version-neutral part (ptac_layer.h) */
};

static const PtacStateKind STATE_KIND = {"PTACFMU", "ptac-cosim FMU state", "GUID"};

/* ------------------------------------------------------------------------ memory, logging */
static void *mem_alloc(const fmi2CallbackFunctions *cb, size_t size) {
    void *p = cb->allocateMemory != NULL ? cb->allocateMemory(1, size) : calloc(1, size);
    if (p != NULL) memset(p, 0, size);
    return p;
}

static void mem_free(const fmi2CallbackFunctions *cb, void *p) {
    if (p == NULL) return;
    if (cb->freeMemory != NULL)
        cb->freeMemory(p);
    else
        free(p);
}

static void emit(const fmi2CallbackFunctions *cb, const char *name, int logging_on, unsigned categories,
                 int status, const char *text) {
    char out[2 * PTAC_MSG_LEN];
    size_t j = 0;
    if (cb == NULL || cb->logger == NULL) return;
    if (!ptac_layer_logs(logging_on, categories, status)) return;
    for (; *text && j + 2 < sizeof out; ++text) { /* the logger takes a printf format: '%' -> '%%' */
        if (*text == '%') out[j++] = '%';
        out[j++] = *text;
    }
    out[j] = '\0';
    cb->logger(cb->componentEnvironment, name, (fmi2Status)status, ptac_layer_category(status), out);
}

void ptac_log(PtacFmu *fmu, int status, const char *fmt, ...) {
    char text[PTAC_MSG_LEN];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    emit(&fmu->cb, fmu->name, fmu->logging_on, fmu->categories, status, text);
}

static fmi2Status worst(fmi2Status a, int b) { return (int)a >= b ? a : (fmi2Status)b; }

/* ------------------------------------------------------------------------ the table */
PtacInstance *ptac_instance(PtacFmu *f) { return &f->in; }

/* The variable of a value reference if it has one of the types (else NULL, logged). */
static const PtacVar *lookup(PtacFmu *f, const char *call, fmi2ValueReference vr, int type, int type2,
                             const char *suffix) {
    const PtacVar *v;
    if (vr >= ptac_nvars) {
        ptac_log(f, PTAC_ERROR, "%s: valueReference %u: no variable%s", call, (unsigned)vr, suffix);
        return NULL;
    }
    v = &ptac_vars[vr];
    if (v->type != type && v->type != type2) {
        ptac_log(f, PTAC_ERROR, "%s: valueReference %u: variable '%s' is not a %s%s", call, (unsigned)vr, v->name,
                 TYPE_NAMES[type], suffix);
        return NULL;
    }
    return v;
}

/* ------------------------------------------------------------------------ common functions */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    PtacFmu *f = (PtacFmu *)c;
    unsigned mask;
    if (f == NULL || (nCategories > 0 && categories == NULL)) return fmi2Error;
    if (ptac_layer_categories(f, nCategories, categories, &mask) != 0) return fmi2Error;
    f->logging_on = loggingOn != fmi2False;
    f->categories = mask;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    PtacFmu *f;
    const char *name = instanceName != NULL ? instanceName : "";
    (void)fmuResourceLocation; /* the native FMUs need no resources */
    (void)visible;
    if (functions == NULL) return NULL;
    if (name[0] == '\0') {
        emit(functions, name, 1, ~0u, PTAC_ERROR, "fmi2Instantiate: instanceName must not be empty");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        emit(functions, name, 1, ~0u, PTAC_ERROR, "fmi2Instantiate: this FMU supports Co-Simulation only");
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, ptac_guid) != 0) {
        char msg[PTAC_MSG_LEN];
        ptac_msg(msg, sizeof msg, "fmi2Instantiate: GUID %s is not this FMU's (%s)", fmuGUID ? fmuGUID : "(null)",
                 ptac_guid);
        emit(functions, name, 1, ~0u, PTAC_ERROR, msg);
        return NULL;
    }
    f = (PtacFmu *)mem_alloc(functions, sizeof *f);
    if (f == NULL) return NULL;
    f->cb = *functions;
    f->name = (char *)mem_alloc(functions, strlen(name) + 1);
    f->in.model = mem_alloc(functions, ptac_model_size());
    if (f->name == NULL || f->in.model == NULL) {
        emit(functions, name, 1, ~0u, PTAC_ERROR, "fmi2Instantiate: out of memory");
        mem_free(functions, f->name);
        mem_free(functions, f->in.model);
        mem_free(functions, f);
        return NULL;
    }
    strcpy(f->name, name);
    f->logging_on = loggingOn != fmi2False;
    f->categories = (1u << PTAC_N_CATEGORIES) - 1;
    ptac_layer_reset(f);
    return f;
}

void fmi2FreeInstance(fmi2Component c) {
    PtacFmu *f = (PtacFmu *)c;
    fmi2CallbackFunctions cb;
    if (f == NULL) return;
    cb = f->cb;
    mem_free(&cb, f->in.model);
    mem_free(&cb, f->name);
    mem_free(&cb, f);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    PtacFmu *f = (PtacFmu *)c;
    char r[32];
    if (f == NULL) return fmi2Error;
    if (!ptac_layer_allowed(f, "setupExperiment", LC_INSTANTIATED)) return fmi2Error;
    if (!isfinite(startTime)) {
        ptac_log(f, PTAC_ERROR, "setupExperiment: startTime = %s: must be finite (ignored)", ptac_repr(startTime, r));
        return fmi2Error;
    }
    if (stopTimeDefined && !(stopTime >= startTime)) {
        ptac_log(f, PTAC_ERROR, "setupExperiment: stopTime = %s: must be >= startTime (ignored)",
                 ptac_repr(stopTime, r));
        return fmi2Error;
    }
    if (toleranceDefined && !(isfinite(tolerance) && tolerance > 0)) {
        ptac_log(f, PTAC_ERROR, "setupExperiment: tolerance = %s: must be > 0 (ignored)", ptac_repr(tolerance, r));
        return fmi2Error;
    }
    /* stopTime is only checked: it never overrides the controller's T */
    f->in.core.start_time = f->in.core.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    PtacFmu *f = (PtacFmu *)c;
    if (f == NULL) return fmi2Error;
    if (!ptac_layer_allowed(f, "enterInitializationMode", LC_INSTANTIATED)) return fmi2Error;
    f->in.core.lifecycle = LC_INIT;
    return fmi2OK;
}

static fmi2Status exitInitializationMode_work(fmi2Component c) {
    PtacFmu *f = (PtacFmu *)c;
    char msg[PTAC_MSG_LEN];
    int status;
    if (f == NULL) return fmi2Error;
    if (!ptac_layer_allowed(f, "exitInitializationMode", LC_INIT)) return fmi2Error;
    f->in.core.lifecycle = LC_STEPPING;
    msg[0] = '\0';
    status = ptac_model_exit_init(f->in.model, f->in.core.start_time, f, msg, sizeof msg);
    if (status >= PTAC_ERROR) {
        f->in.core.refused = 1;
        ptac_msg(f->in.core.reason, sizeof f->in.core.reason, "%s", msg);
        ptac_log(f, PTAC_ERROR, "%s", msg);
        return fmi2Error;
    }
    return (fmi2Status)status;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    PtacFmu *f = (PtacFmu *)c;
    if (f == NULL) return fmi2Error;
    if (!ptac_layer_allowed(f, "terminate", LC_STEPPING)) return fmi2Error;
    f->in.core.lifecycle = LC_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    PtacFmu *f = (PtacFmu *)c;
    if (f == NULL) return fmi2Error;
    ptac_layer_reset(f);
    return fmi2OK;
}

/* ------------------------------------------------------------------------ get / set */
static fmi2Status getReal_work(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    PtacFmu *f = (PtacFmu *)c;
    fmi2Status status = fmi2OK;
    size_t i;
    char r[32];
    if (f == NULL || (nvr > 0 && (vr == NULL || value == NULL))) return fmi2Error;
    for (i = 0; i < nvr; ++i) {
        const PtacVar *v = lookup(f, "getReal", vr[i], PTAC_T_REAL, PTAC_T_REAL, "");
        double x = 0.0;
        if (v == NULL) {
            status = worst(status, PTAC_ERROR);
        } else if (v->causality == PTAC_C_PARAMETER) {
            x = *(const double *)ptac_layer_param(f, v);
        } else if (v->causality == PTAC_C_INPUT) {
            x = ptac_model_get_input(f->in.model, v->index);
        } else {
            status = worst(status, ptac_model_get_output(f->in.model, v->index, v->name, &x, f));
            if (!isfinite(x)) {
                ptac_log(f, PTAC_ERROR, "getReal(%s) = %s: non-finite value refused (reads 0)", v->name,
                         ptac_repr(x, r));
                x = 0.0;
                status = worst(status, PTAC_WARNING);
            }
        }
        value[i] = x;
    }
    return status;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    PtacFmu *f = (PtacFmu *)c;
    fmi2Status status = fmi2OK;
    size_t i;
    if (f == NULL || (nvr > 0 && (vr == NULL || value == NULL))) return fmi2Error;
    for (i = 0; i < nvr; ++i) {
        const PtacVar *v = lookup(f, "getInteger", vr[i], PTAC_T_INTEGER, PTAC_T_ENUM, "");
        value[i] = 0;
        if (v == NULL)
            status = worst(status, PTAC_ERROR);
        else
            value[i] = *(const int *)ptac_layer_param(f, v); /* only parameters are Integers or Enumerations */
    }
    return status;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    PtacFmu *f = (PtacFmu *)c;
    fmi2Status status = fmi2OK;
    size_t i;
    if (f == NULL || (nvr > 0 && (vr == NULL || value == NULL))) return fmi2Error;
    for (i = 0; i < nvr; ++i) {
        const PtacVar *v = lookup(f, "getBoolean", vr[i], PTAC_T_BOOLEAN, PTAC_T_BOOLEAN, "");
        value[i] = fmi2False;
        if (v == NULL)
            status = worst(status, PTAC_ERROR);
        else
            value[i] = *(const int *)ptac_layer_param(f, v) ? fmi2True : fmi2False;
    }
    return status;
}

/* The native FMUs have no String variable: every value reference is refused. */
static fmi2Status no_string(PtacFmu *f, const char *call, const fmi2ValueReference vr[], size_t nvr,
                            const char *suffix) {
    size_t i;
    for (i = 0; i < nvr; ++i) {
        if (vr[i] >= ptac_nvars)
            ptac_log(f, PTAC_ERROR, "%s: valueReference %u: no variable%s", call, (unsigned)vr[i], suffix);
        else
            ptac_log(f, PTAC_ERROR, "%s: valueReference %u: variable '%s' is not a String%s", call, (unsigned)vr[i],
                     ptac_vars[vr[i]].name, suffix);
    }
    return nvr > 0 ? fmi2Error : fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    PtacFmu *f = (PtacFmu *)c;
    size_t i;
    if (f == NULL || (nvr > 0 && (vr == NULL || value == NULL))) return fmi2Error;
    for (i = 0; i < nvr; ++i) value[i] = "";
    return no_string(f, "getString", vr, nvr, "");
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    PtacFmu *f = (PtacFmu *)c;
    fmi2Status status = fmi2OK;
    size_t i;
    if (f == NULL || (nvr > 0 && (vr == NULL || value == NULL))) return fmi2Error;
    for (i = 0; i < nvr; ++i) {
        const PtacVar *v = lookup(f, "setReal", vr[i], PTAC_T_REAL, PTAC_T_REAL, " (ignored)");
        if (v == NULL || !ptac_layer_settable(f, "setReal", v)) {
            status = worst(status, PTAC_ERROR);
        } else if (v->causality == PTAC_C_PARAMETER) {
            *(double *)ptac_layer_param(f, v) = value[i];
        } else {
            ptac_model_set_input(f->in.model, v->index, value[i]);
        }
    }
    return status;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    PtacFmu *f = (PtacFmu *)c;
    fmi2Status status = fmi2OK;
    size_t i;
    if (f == NULL || (nvr > 0 && (vr == NULL || value == NULL))) return fmi2Error;
    for (i = 0; i < nvr; ++i) {
        const PtacVar *v = lookup(f, "setInteger", vr[i], PTAC_T_INTEGER, PTAC_T_ENUM, " (ignored)");
        if (v == NULL || !ptac_layer_settable(f, "setInteger", v)) {
            status = worst(status, PTAC_ERROR);
        } else if (v->type == PTAC_T_ENUM && (value[i] < 0 || value[i] >= v->nitems)) {
            ptac_log(f, PTAC_ERROR, "setInteger(%s = %d): not an item of its Enumeration (0 .. %d) (ignored)", v->name,
                     (int)value[i], v->nitems - 1);
            status = worst(status, PTAC_ERROR);
        } else {
            *(int *)ptac_layer_param(f, v) = (int)value[i];
        }
    }
    return status;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    PtacFmu *f = (PtacFmu *)c;
    fmi2Status status = fmi2OK;
    size_t i;
    if (f == NULL || (nvr > 0 && (vr == NULL || value == NULL))) return fmi2Error;
    for (i = 0; i < nvr; ++i) {
        const PtacVar *v = lookup(f, "setBoolean", vr[i], PTAC_T_BOOLEAN, PTAC_T_BOOLEAN, " (ignored)");
        if (v == NULL || !ptac_layer_settable(f, "setBoolean", v))
            status = worst(status, PTAC_ERROR);
        else
            *(int *)ptac_layer_param(f, v) = value[i] != fmi2False;
    }
    return status;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    PtacFmu *f = (PtacFmu *)c;
    if (f == NULL || (nvr > 0 && (vr == NULL || value == NULL))) return fmi2Error;
    return no_string(f, "setString", vr, nvr, " (ignored)");
}

/* ------------------------------------------------------------------------ FMU state (ptac_layer.c) */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    PtacFmu *f = (PtacFmu *)c;
    unsigned char *blob;
    if (f == NULL || FMUstate == NULL) return fmi2Error;
    blob = ptac_state_is(&STATE_KIND, *FMUstate) ? (unsigned char *)*FMUstate : (unsigned char *)mem_alloc(&f->cb, ptac_state_size());
    if (blob == NULL) {
        ptac_log(f, PTAC_ERROR, "getFMUstate: out of memory");
        return fmi2Error;
    }
    ptac_state_fill(f, &STATE_KIND, blob);
    *FMUstate = blob;
    return fmi2OK;
}

static fmi2Status restore(PtacFmu *f, const char *call, const unsigned char *bytes, size_t size) {
    char why[PTAC_MSG_LEN];
    if (ptac_state_check(f, &STATE_KIND, bytes, size, why, sizeof why) != 0) {
        ptac_log(f, PTAC_ERROR, "%s: not a state of this FMU (%s) (state unchanged)", call, why);
        return fmi2Error;
    }
    ptac_state_restore(f, bytes);
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    PtacFmu *f = (PtacFmu *)c;
    if (f == NULL) return fmi2Error;
    if (!ptac_state_is(&STATE_KIND, FMUstate)) {
        ptac_log(f, PTAC_ERROR, "setFMUstate: not a state of this FMU (ignored)");
        return fmi2Error;
    }
    return restore(f, "setFMUstate", (const unsigned char *)FMUstate, ptac_state_size());
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    PtacFmu *f = (PtacFmu *)c;
    if (f == NULL || FMUstate == NULL) return fmi2Error;
    mem_free(&f->cb, *FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    PtacFmu *f = (PtacFmu *)c;
    if (f == NULL || size == NULL) return fmi2Error;
    if (!ptac_state_is(&STATE_KIND, FMUstate)) {
        ptac_log(f, PTAC_ERROR, "serializedFMUstateSize: not a state of this FMU (ignored)");
        return fmi2Error;
    }
    *size = ptac_state_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    PtacFmu *f = (PtacFmu *)c;
    if (f == NULL || serializedState == NULL) return fmi2Error;
    if (!ptac_state_is(&STATE_KIND, FMUstate)) {
        ptac_log(f, PTAC_ERROR, "serializeFMUstate: not a state of this FMU (ignored)");
        return fmi2Error;
    }
    if (size < ptac_state_size()) {
        ptac_log(f, PTAC_ERROR, "serializeFMUstate: size %lu: must be >= %lu (ignored)", (unsigned long)size,
                 (unsigned long)ptac_state_size());
        return fmi2Error;
    }
    memcpy(serializedState, FMUstate, ptac_state_size());
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    PtacFmu *f = (PtacFmu *)c;
    char why[PTAC_MSG_LEN];
    unsigned char *copy;
    if (f == NULL || FMUstate == NULL) return fmi2Error;
    if (serializedState == NULL || size != ptac_state_size()) {
        ptac_msg(why, sizeof why, "size %lu, expected %lu", (unsigned long)size, (unsigned long)ptac_state_size());
    } else {
        copy = (unsigned char *)mem_alloc(&f->cb, ptac_state_size()); /* aligned, for the model's check */
        if (copy == NULL) {
            ptac_log(f, PTAC_ERROR, "deSerializeFMUstate: out of memory");
            return fmi2Error;
        }
        memcpy(copy, serializedState, size);
        if (ptac_state_check(f, &STATE_KIND, copy, size, why, sizeof why) == 0) {
            if (ptac_state_is(&STATE_KIND, *FMUstate)) { /* reuse the importer's state object */
                memcpy(*FMUstate, copy, size);
                mem_free(&f->cb, copy);
            } else {
                *FMUstate = copy;
            }
            return fmi2OK;
        }
        mem_free(&f->cb, copy);
    }
    ptac_log(f, PTAC_ERROR, "deSerializeFMUstate: not a state of this FMU (%s) (ignored)", why);
    return fmi2Error;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    PtacFmu *f = (PtacFmu *)c;
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    if (f == NULL) return fmi2Error;
    ptac_log(f, PTAC_ERROR, "getDirectionalDerivative: not supported (providesDirectionalDerivative = false)");
    return fmi2Error;
}

/* ------------------------------------------------------------------------ co-simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    PtacFmu *f = (PtacFmu *)c;
    (void)vr, (void)nvr, (void)order, (void)value;
    if (f == NULL) return fmi2Error;
    ptac_log(f, PTAC_ERROR, "setRealInputDerivatives: not supported (canInterpolateInputs = false: inputs are held)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    PtacFmu *f = (PtacFmu *)c;
    size_t i;
    (void)vr, (void)order;
    if (f == NULL) return fmi2Error;
    for (i = 0; value != NULL && i < nvr; ++i) value[i] = 0.0;
    ptac_log(f, PTAC_ERROR, "getRealOutputDerivatives: not supported (maxOutputDerivativeOrder = 0)");
    return fmi2Error;
}

static fmi2Status doStep_work(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    PtacFmu *f = (PtacFmu *)c;
    double t = currentCommunicationPoint, h = communicationStepSize;
    char rt[32], rh[32];
    int status;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (f == NULL) return fmi2Error;
    if (f->in.core.lifecycle == LC_TERMINATED) {
        ptac_log(f, PTAC_ERROR, "doStep: not allowed after terminate");
        return fmi2Error;
    }
    if (f->in.core.lifecycle != LC_STEPPING) {
        ptac_log(f, PTAC_ERROR, "doStep before initialization (call exitInitializationMode first)");
        return fmi2Error;
    }
    if (f->in.core.refused) {
        ptac_log(f, PTAC_ERROR, "doStep refused: %s", f->in.core.reason);
        return fmi2Discard;
    }
    if (!(isfinite(t) && isfinite(h) && h >= 0)) {
        ptac_log(f, PTAC_ERROR, "doStep(t = %s, h = %s): t and h must be finite, h >= 0", ptac_repr(t, rt),
                 ptac_repr(h, rh));
        return fmi2Error;
    }
    status = ptac_model_step(f->in.model, t, h, f);
    if (status <= PTAC_WARNING) f->in.core.time = t + h;
    return (fmi2Status)status;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    PtacFmu *f = (PtacFmu *)c;
    if (f == NULL) return fmi2Error;
    ptac_log(f, PTAC_ERROR, "cancelStep: not supported (canRunAsynchronuously = false: no doStep is ever pending)");
    return fmi2Error;
}

static fmi2Status no_status(PtacFmu *f, const char *call, int kind) {
    ptac_log(f, PTAC_ERROR, "%s(%d): not supported (doStep never returns fmi2Pending)", call, kind);
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    PtacFmu *f = (PtacFmu *)c;
    if (f == NULL) return fmi2Error;
    (void)value;
    return no_status(f, "getStatus", (int)s);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    PtacFmu *f = (PtacFmu *)c;
    if (f == NULL || value == NULL) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) {
        *value = f->in.core.time;
        return fmi2OK;
    }
    return no_status(f, "getRealStatus", (int)s);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    PtacFmu *f = (PtacFmu *)c;
    if (f == NULL) return fmi2Error;
    (void)value;
    return no_status(f, "getIntegerStatus", (int)s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    PtacFmu *f = (PtacFmu *)c;
    if (f == NULL || value == NULL) return fmi2Error;
    if (s == fmi2Terminated) { /* the FMU never asks to end the simulation: a refused step may be retried */
        *value = fmi2False;
        return fmi2OK;
    }
    return no_status(f, "getBooleanStatus", (int)s);
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    PtacFmu *f = (PtacFmu *)c;
    if (f == NULL) return fmi2Error;
    if (value != NULL) *value = "";
    return no_status(f, "getStringStatus", (int)s);
}

/* fmi2ExitInitializationMode: the model's arithmetic runs between a save and a restore of the host's floating-point
 * exception flags (an overflow or an invalid comparison inside the law never reaches the host). */
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    fexcept_t flags;
    fmi2Status status;
    fegetexceptflag(&flags, FE_ALL_EXCEPT);
    status = exitInitializationMode_work(c);
    fesetexceptflag(&flags, FE_ALL_EXCEPT);
    return status;
}

/* fmi2GetReal: the model's arithmetic runs between a save and a restore of the host's floating-point
 * exception flags (an overflow or an invalid comparison inside the law never reaches the host). */
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    fexcept_t flags;
    fmi2Status status;
    fegetexceptflag(&flags, FE_ALL_EXCEPT);
    status = getReal_work(c, vr, nvr, value);
    fesetexceptflag(&flags, FE_ALL_EXCEPT);
    return status;
}

/* fmi2DoStep: the model's arithmetic runs between a save and a restore of the host's floating-point
 * exception flags (an overflow or an invalid comparison inside the law never reaches the host). */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    fexcept_t flags;
    fmi2Status status;
    fegetexceptflag(&flags, FE_ALL_EXCEPT);
    status = doStep_work(c, currentCommunicationPoint, communicationStepSize, noSetFMUStatePriorToCurrentPoint);
    fesetexceptflag(&flags, FE_ALL_EXCEPT);
    return status;
}
