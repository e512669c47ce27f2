/* ptac_fmi3.c - the FMI 3.0 Co-Simulation interface of the native FMUs, over ptac_model.h.
 *
 * The FMI 3.0 twin of ptac_fmi2.c, over the same glue, the same generated table and the same
 * shared part (ptac_layer.c: life cycle, logger, get/set, set checks, doStep, FMU state): the same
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
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "ptac_layer.h"
#include "ptac_model.h"

struct PtacFmu {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback logger;
    int early_return; /* the importer allowed early return */
    PtacInstance in;  /* the version-neutral part (ptac_layer.h) */
};

const PtacVersion ptac_version = {
    "PTACFM3", "ptac-cosim FMI 3.0 FMU state", "instantiation token", {"Float64", "Int32", "Boolean", "Enumeration"},
    1, 1,
};

/* ------------------------------------------------------------------------ the layer's hooks */
PtacInstance *ptac_instance(PtacFmu *f) { return &f->in; }

void *ptac_alloc(PtacFmu *f, size_t size) {
    (void)f;
    return calloc(1, size);
}

void ptac_free(PtacFmu *f, void *p) {
    (void)f;
    free(p);
}

static void emit(fmi3LogMessageCallback logger, fmi3InstanceEnvironment env, int status, const char *text) {
    if (logger != NULL) logger(env, (fmi3Status)status, ptac_layer_category(status), text);
}

void ptac_emit(PtacFmu *f, int status, const char *category, const char *text) {
    if (f->logger != NULL) f->logger(f->env, (fmi3Status)status, category, text);
}

/* The common argument check of the get/set functions: no NULL instance or arrays, scalars only. */
static int args_ok(PtacFmu *f, const char *call, const void *vr, size_t nvr, const void *value, size_t nvalues) {
    if (f == NULL || (nvr > 0 && (vr == NULL || value == NULL))) return 0;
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
    return (fmi3Status)ptac_layer_debug_logging((PtacFmu *)instance, loggingOn != fmi3False, nCategories, categories);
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
        emit(logMessage, instanceEnvironment, PTAC_ERROR, why);
        return NULL;
    }
    f = (PtacFmu *)calloc(1, sizeof *f);
    if (f == NULL) return NULL;
    f->env = instanceEnvironment;
    f->logger = logMessage;
    f->early_return = earlyReturnAllowed != fmi3False;
    if (ptac_layer_open(f, name, loggingOn != fmi3False) != 0) {
        emit(logMessage, instanceEnvironment, PTAC_ERROR, "fmi3InstantiateCoSimulation: out of memory");
        ptac_layer_close(f);
        free(f);
        return NULL;
    }
    return f;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn;
    emit(logMessage, instanceEnvironment, PTAC_ERROR,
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
    emit(logMessage, instanceEnvironment, PTAC_ERROR,
         "fmi3InstantiateScheduledExecution: this FMU supports Co-Simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    PtacFmu *f = (PtacFmu *)instance;
    if (f == NULL) return;
    ptac_layer_close(f);
    free(f);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    return (fmi3Status)ptac_layer_setup((PtacFmu *)instance, "enterInitializationMode", LC_INIT, toleranceDefined,
                                        tolerance, startTime, stopTimeDefined, stopTime);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    return (fmi3Status)ptac_layer_exit_init((PtacFmu *)instance);
}

static fmi3Status unsupported(fmi3Instance instance, const char *call, const char *why) {
    return (fmi3Status)ptac_layer_unsupported((PtacFmu *)instance, call, why);
}

#define NO_EVENTS "hasEventMode = false: the FMU has no event mode"
#define CS_ONLY "a Co-Simulation FMU only"
#define NO_CLOCKS "the FMU has no clock"

fmi3Status fmi3EnterEventMode(fmi3Instance instance) { return unsupported(instance, "enterEventMode", NO_EVENTS); }

fmi3Status fmi3Terminate(fmi3Instance instance) {
    return (fmi3Status)ptac_layer_enter((PtacFmu *)instance, "terminate", LC_STEPPING, LC_TERMINATED);
}

fmi3Status fmi3Reset(fmi3Instance instance) { return (fmi3Status)ptac_layer_reset((PtacFmu *)instance); }

/* ------------------------------------------------------------------------ get / set */
fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 value[],
                          size_t nValues) {
    PtacFmu *f = (PtacFmu *)instance;
    if (!args_ok(f, "getFloat64", vr, nvr, value, nValues)) return fmi3Error;
    return (fmi3Status)ptac_layer_get_real(f, "getFloat64", vr, nvr, value);
}

/* An Int32 (PTAC_T_INTEGER), an Enumeration (PTAC_T_ENUM, through the Int64 functions) or a Boolean. */
static fmi3Status get_int(PtacFmu *f, const char *call, int type, const fmi3ValueReference vr[], size_t nvr,
                          int64_t *out64, int32_t *out32, fmi3Boolean *outb) {
    int status = PTAC_OK, s, k;
    size_t i;
    for (i = 0; i < nvr; ++i) {
        if ((s = ptac_layer_get_int(f, call, vr[i], type, type, &k)) > status) status = s;
        if (out64 != NULL) out64[i] = k;
        if (out32 != NULL) out32[i] = k;
        if (outb != NULL) outb[i] = k ? fmi3True : fmi3False;
    }
    return (fmi3Status)status;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 value[],
                        size_t nValues) {
    PtacFmu *f = (PtacFmu *)instance;
    if (!args_ok(f, "getInt32", vr, nvr, value, nValues)) return fmi3Error;
    return get_int(f, "getInt32", PTAC_T_INTEGER, vr, nvr, NULL, value, NULL);
}

fmi3Status fmi3GetInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int64 value[],
                        size_t nValues) {
    PtacFmu *f = (PtacFmu *)instance;
    if (!args_ok(f, "getInt64", vr, nvr, value, nValues)) return fmi3Error;
    return get_int(f, "getInt64", PTAC_T_ENUM, vr, nvr, value, NULL, NULL);
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean value[],
                          size_t nValues) {
    PtacFmu *f = (PtacFmu *)instance;
    if (!args_ok(f, "getBoolean", vr, nvr, value, nValues)) return fmi3Error;
    return get_int(f, "getBoolean", PTAC_T_BOOLEAN, vr, nvr, NULL, NULL, value);
}

/* The getters and setters of the types the FMU has no variable of (zeroed reads). */
#define NO_GET(Type, CType, Zero)                                                                                      \
    fmi3Status fmi3Get##Type(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, CType value[],          \
                             size_t nValues) {                                                                         \
        PtacFmu *f = (PtacFmu *)instance;                                                                              \
        size_t i;                                                                                                      \
        if (f == NULL || !args_ok(f, "get" #Type, vr, nvr, value, nValues)) return fmi3Error;                          \
        for (i = 0; i < nvr; ++i) value[i] = Zero;                                                                     \
        return (fmi3Status)ptac_layer_no_type(f, "get" #Type, #Type, vr, nvr, "");                                     \
    }
#define NO_SET(Type, CType)                                                                                            \
    fmi3Status fmi3Set##Type(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,                         \
                             const CType value[], size_t nValues) {                                                    \
        PtacFmu *f = (PtacFmu *)instance;                                                                              \
        if (f == NULL || !args_ok(f, "set" #Type, vr, nvr, value, nValues)) return fmi3Error;                          \
        return (fmi3Status)ptac_layer_no_type(f, "set" #Type, #Type, vr, nvr, " (ignored)");                           \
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
    return (fmi3Status)ptac_layer_no_type(f, "getBinary", "Binary", vr, nvr, "");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    PtacFmu *f = (PtacFmu *)instance;
    (void)valueSizes;
    if (f == NULL || !args_ok(f, "setBinary", vr, nvr, values, nValues)) return fmi3Error;
    return (fmi3Status)ptac_layer_no_type(f, "setBinary", "Binary", vr, nvr, " (ignored)");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    PtacFmu *f = (PtacFmu *)instance;
    size_t i;
    if (f == NULL || (nvr > 0 && (vr == NULL || values == NULL))) return fmi3Error;
    for (i = 0; i < nvr; ++i) values[i] = fmi3ClockInactive;
    return (fmi3Status)ptac_layer_no_type(f, "getClock", "Clock", vr, nvr, "");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    PtacFmu *f = (PtacFmu *)instance;
    if (f == NULL || (nvr > 0 && (vr == NULL || values == NULL))) return fmi3Error;
    return (fmi3Status)ptac_layer_no_type(f, "setClock", "Clock", vr, nvr, " (ignored)");
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 value[], size_t nValues) {
    PtacFmu *f = (PtacFmu *)instance;
    if (!args_ok(f, "setFloat64", vr, nvr, value, nValues)) return fmi3Error;
    return (fmi3Status)ptac_layer_set_real(f, "setFloat64", vr, nvr, value);
}

/* Set an Int32, an Enumeration (Int64) or a Boolean (one of in64, in32, inb). */
static fmi3Status set_int(PtacFmu *f, const char *call, int type, const fmi3ValueReference vr[], size_t nvr,
                          const int64_t *in64, const int32_t *in32, const fmi3Boolean *inb) {
    int status = PTAC_OK, s;
    size_t i;
    for (i = 0; i < nvr; ++i) {
        long long k = in64 != NULL ? in64[i] : in32 != NULL ? in32[i] : inb[i] != fmi3False;
        if ((s = ptac_layer_set_int(f, call, vr[i], type, type, k)) > status) status = s;
    }
    return (fmi3Status)status;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 value[],
                        size_t nValues) {
    PtacFmu *f = (PtacFmu *)instance;
    if (!args_ok(f, "setInt32", vr, nvr, value, nValues)) return fmi3Error;
    return set_int(f, "setInt32", PTAC_T_INTEGER, vr, nvr, NULL, value, NULL);
}

fmi3Status fmi3SetInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int64 value[],
                        size_t nValues) {
    PtacFmu *f = (PtacFmu *)instance;
    if (!args_ok(f, "setInt64", vr, nvr, value, nValues)) return fmi3Error;
    return set_int(f, "setInt64", PTAC_T_ENUM, vr, nvr, value, NULL, NULL);
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean value[], size_t nValues) {
    PtacFmu *f = (PtacFmu *)instance;
    if (!args_ok(f, "setBoolean", vr, nvr, value, nValues)) return fmi3Error;
    return set_int(f, "setBoolean", PTAC_T_BOOLEAN, vr, nvr, NULL, NULL, value);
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
    return (fmi3Status)ptac_layer_state_get((PtacFmu *)instance, "getFMUState", FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    return (fmi3Status)ptac_layer_state_set((PtacFmu *)instance, "setFMUState", FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    return (fmi3Status)ptac_layer_state_free((PtacFmu *)instance, FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    return (fmi3Status)ptac_layer_state_size((PtacFmu *)instance, "serializedFMUStateSize", FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    return (fmi3Status)ptac_layer_state_serialize((PtacFmu *)instance, "serializeFMUState", FMUState, serializedState,
                                                  size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    return (fmi3Status)ptac_layer_state_deserialize((PtacFmu *)instance, "deserializeFMUState", serializedState,
                                                    size, FMUState);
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

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    PtacFmu *f = (PtacFmu *)instance;
    fmi3Status status;
    double last;
    int early;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (f == NULL) return fmi3Error;
    status = (fmi3Status)ptac_layer_step(f, currentCommunicationPoint, communicationStepSize, f->early_return, &last,
                                         &early);
    if (eventHandlingNeeded != NULL) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation != NULL) *terminateSimulation = fmi3False;
    if (earlyReturn != NULL) *earlyReturn = early ? fmi3True : fmi3False;
    if (lastSuccessfulTime != NULL) *lastSuccessfulTime = last;
    return status;
}
