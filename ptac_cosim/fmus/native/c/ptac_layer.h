/* ptac_layer.h - what the two FMI layers (ptac_fmi2.c, ptac_fmi3.c) share: the instance's life
 * cycle, the logger, get/set by value reference, the checks of a set, the doStep and the FMU
 * state, in FMI-neutral C (statuses PTAC_OK .. PTAC_ERROR, which are the fmi2Status and the
 * fmi3Status values).
 *
 * Each FMI layer keeps only what differs by FMI version: its types, function names and
 * signatures, its callbacks and logger, the argument checks of its own (FMI 3.0's nValues), early
 * return and FMI 3.0's extra calls. It defines the hooks below and one PtacVersion (the words and
 * the FMU-state magic its messages and states differ by), and forwards each FMI call to the
 * ptac_layer_* function of the same name, whose messages it names with the call's FMI words
 * (`call`: "getReal" or "getFloat64", ...).
 *
 * Every ptac_layer_* function that stands for an FMI call takes f == NULL (PTAC_ERROR, nothing
 * logged). The functions that run the model's arithmetic (exit_init, get_real, step) run it
 * between a save and a restore of the host's floating-point exception flags (an overflow or an
 * invalid comparison inside the law never reaches the host).
 */
#ifndef PTAC_LAYER_H
#define PTAC_LAYER_H

#include <stddef.h>

#include "ptac_model.h"

#define LC_INSTANTIATED 0
#define LC_INIT 1
#define LC_STEPPING 2
#define LC_TERMINATED 3

/* The layer's part of an instance's state (plain data: it is the FMU state's core). */
typedef struct {
    int lifecycle;             /* LC_* */
    int refused;               /* 1: every doStep is refused with reason */
    double start_time;         /* the experiment's start time */
    double time;               /* the end of the last successful doStep */
    char reason[PTAC_MSG_LEN]; /* why doStep is refused */
} PtacCore;

/* The version-neutral part of an instance. */
typedef struct {
    PtacCore core;
    void *model;         /* ptac_model_size() bytes */
    char *name;          /* the instance name (a copy) */
    int logging_on;      /* setDebugLogging's loggingOn (or the instantiation's) */
    unsigned categories; /* bit i: log category i (ptac_layer.c) enabled */
} PtacInstance;

/* What the shared code's messages and FMU states differ by, one for each FMI version. */
typedef struct {
    char magic[8];             /* the FMU state's: "PTACFMU" (FMI 2.0), "PTACFM3" (FMI 3.0) */
    const char *state_what;    /* a foreign state is "no <state_what>" */
    const char *token;         /* "GUID" or "instantiation token" */
    const char *type_names[4]; /* by PTAC_T_*: the type a wrong-type message names */
    int article;               /* 1: "an" before a vowel (an Int32), 0: always "a" (a Integer) */
    int has_time;              /* 1: valueReference ptac_nvars is the independent variable 'time' */
} PtacVersion;

/* ---- defined by each FMI layer ------------------------------------------------------ */
extern const PtacVersion ptac_version;
/* The instance's neutral part. */
PtacInstance *ptac_instance(PtacFmu *f);
/* Zeroed memory from the importer's allocator (NULL if there is none left); freeing (NULL: nothing). */
void *ptac_alloc(PtacFmu *f, size_t size);
void ptac_free(PtacFmu *f, void *p);
/* A message that passed the log filter, as is, to the importer's logger (if it gave one). */
void ptac_emit(PtacFmu *f, int status, const char *category, const char *text);

/* ---- the instance -------------------------------------------------------------------- */
/* The log category of a status (PTAC_OK: logAll). */
const char *ptac_layer_category(int status);
/* Allocate the name and the model block, set the logging, reset (a fresh instance): 0, or -1 (out of
 * memory, nothing logged: the layer logs it, then ptac_layer_close and frees f). */
int ptac_layer_open(PtacFmu *f, const char *name, int logging_on);
/* Free what ptac_layer_open allocated (not f). */
void ptac_layer_close(PtacFmu *f);
/* setDebugLogging: an unknown category is refused (logged), nothing changes. */
int ptac_layer_debug_logging(PtacFmu *f, int logging_on, size_t n, const char *const categories[]);
/* Back to the state after instantiation: zeroed, the parameters at their start values. */
int ptac_layer_reset(PtacFmu *f);
/* A call allowed only in lifecycle state `from` that moves the instance to `to`. */
int ptac_layer_enter(PtacFmu *f, const char *call, int from, int to);
/* The experiment (FMI 2.0 setupExperiment, FMI 3.0 enterInitializationMode), allowed only
 * before initialization: checked, the start time set, the instance then in lifecycle state `to`. */
int ptac_layer_setup(PtacFmu *f, const char *call, int to, int tolerance_defined, double tolerance,
                     double start_time, int stop_time_defined, double stop_time);
/* exitInitializationMode: the model validates its parameters; an invalid one is logged and
 * refuses every later doStep. */
int ptac_layer_exit_init(PtacFmu *f);
/* doStep from t to t + h; with early_return (FMI 3.0, allowed by the importer) only as far as the
 * model can take now. *reached: where the instance is now (t after a refusal), *early: 1 if that
 * is short of t + h. */
int ptac_layer_step(PtacFmu *f, double t, double h, int early_return, double *reached, int *early);
/* A call the FMU does not provide: "<call>: not supported (<why>)". */
int ptac_layer_unsupported(PtacFmu *f, const char *call, const char *why);

/* ---- get / set by value reference (the arguments checked by the FMI layer: vr[] and value[]
 * hold nvr entries). Reals are double in both versions: whole arrays; the others one at a time. */
int ptac_layer_get_real(PtacFmu *f, const char *call, const unsigned vr[], size_t nvr, double value[]);
int ptac_layer_set_real(PtacFmu *f, const char *call, const unsigned vr[], size_t nvr, const double value[]);
/* An Integer, Enumeration or Boolean variable (of type `type` or `type2`) as an int (0 when refused). */
int ptac_layer_get_int(PtacFmu *f, const char *call, unsigned vr, int type, int type2, int *value);
/* Set one (an Enumeration's value checked against its items; a Boolean's 0 or 1). */
int ptac_layer_set_int(PtacFmu *f, const char *call, unsigned vr, int type, int type2, long long value);
/* A type the FMU has no variable of: every value reference is refused (PTAC_ERROR if nvr > 0). */
int ptac_layer_no_type(PtacFmu *f, const char *call, const char *type, const unsigned vr[], size_t nvr,
                       const char *suffix);

/* ---- the FMU state: a header (magic, version, sizes, the GUID, an FNV-1a checksum of the rest),
 * the PtacCore and the model block. A state whose header, checksum, lifecycle, enumeration or
 * Boolean values or model (ptac_model_check_state) does not fit is refused. ---------------------- */
int ptac_layer_state_get(PtacFmu *f, const char *call, void **state);
int ptac_layer_state_set(PtacFmu *f, const char *call, const void *state);
int ptac_layer_state_free(PtacFmu *f, void **state);
int ptac_layer_state_size(PtacFmu *f, const char *call, const void *state, size_t *size);
int ptac_layer_state_serialize(PtacFmu *f, const char *call, const void *state, void *bytes, size_t size);
int ptac_layer_state_deserialize(PtacFmu *f, const char *call, const void *bytes, size_t size, void **state);

#endif
