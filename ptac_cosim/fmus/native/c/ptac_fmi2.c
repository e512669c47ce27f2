/* ptac_fmi2.c - the FMI 2.0 Co-Simulation interface of the native FMUs, over ptac_model.h.
 *
 * Generic: what a variable means is the glue's (ptac_ctrl_fmu.c, ptac_plant_fmu.c); the
 * value references, types and causalities are the generated table's (ptac_vars.c). The state
 * machine, the checks, the messages and the FMU state are ptac_layer.c's (what this file shares
 * with the FMI 3.0 layer, ptac_fmi3.c); this file holds what is FMI 2.0's own: the fmi2 types and
 * signatures, the importer's allocator and logger callbacks, setupExperiment, the getStatus
 * family, and each call's FMI 2.0 name in its messages.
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
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "ptac_layer.h"
#include "ptac_model.h"

struct PtacFmu {
    fmi2CallbackFunctions cb;
    PtacInstance in; /* the version-neutral part (ptac_layer.h) */
};

const PtacVersion ptac_version = {
    "PTACFMU", "ptac-cosim FMU state", "GUID", {"Real", "Integer", "Boolean", "Integer"}, 0, 0,
};

/* ------------------------------------------------------------------------ the layer's hooks */
PtacInstance *ptac_instance(PtacFmu *f) { return &f->in; }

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

void *ptac_alloc(PtacFmu *f, size_t size) { return mem_alloc(&f->cb, size); }

void ptac_free(PtacFmu *f, void *p) { mem_free(&f->cb, p); }

static void emit(const fmi2CallbackFunctions *cb, const char *name, int status, const char *category,
                 const char *text) {
    char out[2 * PTAC_MSG_LEN];
    size_t j = 0;
    if (cb == NULL || cb->logger == NULL) return;
    for (; *text && j + 2 < sizeof out; ++text) { /* the logger takes a printf format: '%' -> '%%' */
        if (*text == '%') out[j++] = '%';
        out[j++] = *text;
    }
    out[j] = '\0';
    cb->logger(cb->componentEnvironment, name, (fmi2Status)status, category, out);
}

void ptac_emit(PtacFmu *f, int status, const char *category, const char *text) {
    emit(&f->cb, f->in.name, status, category, text);
}

/* An instantiation's refusal, logged whatever the logging. */
static fmi2Component refuse(const fmi2CallbackFunctions *cb, const char *name, const char *text) {
    emit(cb, name, PTAC_ERROR, ptac_layer_category(PTAC_ERROR), text);
    return NULL;
}

/* ------------------------------------------------------------------------ common functions */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    return (fmi2Status)ptac_layer_debug_logging((PtacFmu *)c, loggingOn != fmi2False, nCategories, categories);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    PtacFmu *f;
    const char *name = instanceName != NULL ? instanceName : "";
    (void)fmuResourceLocation; /* the native FMUs need no resources */
    (void)visible;
    if (functions == NULL) return NULL;
    if (name[0] == '\0') return refuse(functions, name, "fmi2Instantiate: instanceName must not be empty");
    if (fmuType != fmi2CoSimulation)
        return refuse(functions, name, "fmi2Instantiate: this FMU supports Co-Simulation only");
    if (fmuGUID == NULL || strcmp(fmuGUID, ptac_guid) != 0) {
        char msg[PTAC_MSG_LEN];
        ptac_msg(msg, sizeof msg, "fmi2Instantiate: GUID %s is not this FMU's (%s)", fmuGUID ? fmuGUID : "(null)",
                 ptac_guid);
        return refuse(functions, name, msg);
    }
    f = (PtacFmu *)mem_alloc(functions, sizeof *f);
    if (f == NULL) return NULL;
    f->cb = *functions;
    if (ptac_layer_open(f, name, loggingOn != fmi2False) != 0) {
        refuse(functions, name, "fmi2Instantiate: out of memory");
        ptac_layer_close(f);
        mem_free(functions, f);
        return NULL;
    }
    return f;
}

void fmi2FreeInstance(fmi2Component c) {
    PtacFmu *f = (PtacFmu *)c;
    fmi2CallbackFunctions cb;
    if (f == NULL) return;
    cb = f->cb;
    ptac_layer_close(f);
    mem_free(&cb, f);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    return (fmi2Status)ptac_layer_setup((PtacFmu *)c, "setupExperiment", LC_INSTANTIATED, toleranceDefined, tolerance,
                                        startTime, stopTimeDefined, stopTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    return (fmi2Status)ptac_layer_enter((PtacFmu *)c, "enterInitializationMode", LC_INSTANTIATED, LC_INIT);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return (fmi2Status)ptac_layer_exit_init((PtacFmu *)c); }

fmi2Status fmi2Terminate(fmi2Component c) {
    return (fmi2Status)ptac_layer_enter((PtacFmu *)c, "terminate", LC_STEPPING, LC_TERMINATED);
}

fmi2Status fmi2Reset(fmi2Component c) { return (fmi2Status)ptac_layer_reset((PtacFmu *)c); }

/* ------------------------------------------------------------------------ get / set */
/* The common argument check of the get/set functions: no NULL instance or arrays. */
#define ARGS_OK(f, vr, nvr, value) ((f) != NULL && ((nvr) == 0 || ((vr) != NULL && (value) != NULL)))

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    PtacFmu *f = (PtacFmu *)c;
    if (!ARGS_OK(f, vr, nvr, value)) return fmi2Error;
    return (fmi2Status)ptac_layer_get_real(f, "getReal", vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    PtacFmu *f = (PtacFmu *)c;
    int status = PTAC_OK, s;
    size_t i;
    if (!ARGS_OK(f, vr, nvr, value)) return fmi2Error;
    for (i = 0; i < nvr; ++i)
        if ((s = ptac_layer_get_int(f, "getInteger", vr[i], PTAC_T_INTEGER, PTAC_T_ENUM, &value[i])) > status)
            status = s;
    return (fmi2Status)status;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    PtacFmu *f = (PtacFmu *)c;
    int status = PTAC_OK, s, k;
    size_t i;
    if (!ARGS_OK(f, vr, nvr, value)) return fmi2Error;
    for (i = 0; i < nvr; ++i) {
        if ((s = ptac_layer_get_int(f, "getBoolean", vr[i], PTAC_T_BOOLEAN, PTAC_T_BOOLEAN, &k)) > status) status = s;
        value[i] = k ? fmi2True : fmi2False;
    }
    return (fmi2Status)status;
}

/* The native FMUs have no String variable: every value reference is refused. */
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    PtacFmu *f = (PtacFmu *)c;
    size_t i;
    if (!ARGS_OK(f, vr, nvr, value)) return fmi2Error;
    for (i = 0; i < nvr; ++i) value[i] = "";
    return (fmi2Status)ptac_layer_no_type(f, "getString", "String", vr, nvr, "");
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    PtacFmu *f = (PtacFmu *)c;
    if (!ARGS_OK(f, vr, nvr, value)) return fmi2Error;
    return (fmi2Status)ptac_layer_set_real(f, "setReal", vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    PtacFmu *f = (PtacFmu *)c;
    int status = PTAC_OK, s;
    size_t i;
    if (!ARGS_OK(f, vr, nvr, value)) return fmi2Error;
    for (i = 0; i < nvr; ++i)
        if ((s = ptac_layer_set_int(f, "setInteger", vr[i], PTAC_T_INTEGER, PTAC_T_ENUM, value[i])) > status)
            status = s;
    return (fmi2Status)status;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    PtacFmu *f = (PtacFmu *)c;
    int status = PTAC_OK, s;
    size_t i;
    if (!ARGS_OK(f, vr, nvr, value)) return fmi2Error;
    for (i = 0; i < nvr; ++i)
        if ((s = ptac_layer_set_int(f, "setBoolean", vr[i], PTAC_T_BOOLEAN, PTAC_T_BOOLEAN, value[i] != fmi2False))
            > status)
            status = s;
    return (fmi2Status)status;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    PtacFmu *f = (PtacFmu *)c;
    if (!ARGS_OK(f, vr, nvr, value)) return fmi2Error;
    return (fmi2Status)ptac_layer_no_type(f, "setString", "String", vr, nvr, " (ignored)");
}

/* ------------------------------------------------------------------------ FMU state (ptac_layer.c) */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    return (fmi2Status)ptac_layer_state_get((PtacFmu *)c, "getFMUstate", FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    return (fmi2Status)ptac_layer_state_set((PtacFmu *)c, "setFMUstate", FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    return (fmi2Status)ptac_layer_state_free((PtacFmu *)c, FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    return (fmi2Status)ptac_layer_state_size((PtacFmu *)c, "serializedFMUstateSize", FMUstate, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    return (fmi2Status)ptac_layer_state_serialize((PtacFmu *)c, "serializeFMUstate", FMUstate, serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    return (fmi2Status)ptac_layer_state_deserialize((PtacFmu *)c, "deSerializeFMUstate", serializedState, size,
                                                    FMUstate);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    return (fmi2Status)ptac_layer_unsupported((PtacFmu *)c, "getDirectionalDerivative",
                                              "providesDirectionalDerivative = false");
}

/* ------------------------------------------------------------------------ co-simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    return (fmi2Status)ptac_layer_unsupported((PtacFmu *)c, "setRealInputDerivatives",
                                              "canInterpolateInputs = false: inputs are held");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    size_t i;
    (void)vr, (void)order;
    if (c == NULL) return fmi2Error;
    for (i = 0; value != NULL && i < nvr; ++i) value[i] = 0.0;
    return (fmi2Status)ptac_layer_unsupported((PtacFmu *)c, "getRealOutputDerivatives",
                                              "maxOutputDerivativeOrder = 0");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    double reached;
    int early;
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)ptac_layer_step((PtacFmu *)c, currentCommunicationPoint, communicationStepSize, 0, &reached,
                                       &early);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    return (fmi2Status)ptac_layer_unsupported((PtacFmu *)c, "cancelStep",
                                              "canRunAsynchronuously = false: no doStep is ever pending");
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
