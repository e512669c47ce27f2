/* ptac_layer.h - what the two FMI layers (ptac_fmi2.c, ptac_fmi3.c) share: the lifecycle, the
 * table's parameter block, the checks of a set, the log categories and the FMU state.
 *
 * Each layer keeps its API, its logger and its messages' call names; the version-neutral part
 * of an instance is a PtacInstance inside the layer's PtacFmu, which the layer hands out with
 * ptac_instance(). Messages logged here read the same for both versions (the FMU state's, with
 * the words of its PtacStateKind).
 */
#ifndef PTAC_LAYER_H
#define PTAC_LAYER_H

#include <stddef.h>

#include "ptac_model.h"

#define LC_INSTANTIATED 0
#define LC_INIT 1
#define LC_STEPPING 2
#define LC_TERMINATED 3

/* The log categories, in the order of the status they log (Warning .. Fatal), then logAll. */
#define PTAC_N_CATEGORIES 5
extern const char *const PTAC_CATEGORIES[PTAC_N_CATEGORIES];

/* The layer's part of an instance's state (plain data). */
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
    void *model; /* ptac_model_size() bytes */
} PtacInstance;

/* The layer's instance's neutral part (defined by each layer). */
PtacInstance *ptac_instance(PtacFmu *f);

/* Whether a message of status PTAC_OK .. PTAC_ERROR is logged (an Error always is), and its category. */
int ptac_layer_logs(int logging_on, unsigned categories, int status);
const char *ptac_layer_category(int status);
/* setDebugLogging's categories into *mask (all of them for n = 0): 0, or -1 with the unknown one logged. */
int ptac_layer_categories(PtacFmu *f, size_t n, const char *const names[], unsigned *mask);

/* The parameter a table variable is (its place in the parameter block). */
void *ptac_layer_param(PtacFmu *f, const PtacVar *v);
/* Back to the state after instantiation: zeroed, the parameters at their start values. */
void ptac_layer_reset(PtacFmu *f);
/* Whether a variable may be set now, and whether a call may run in the lifecycle state (logged if not). */
int ptac_layer_settable(PtacFmu *f, const char *call, const PtacVar *v);
int ptac_layer_allowed(PtacFmu *f, const char *call, int state);

/* The FMU state: a header (magic, version, sizes, the GUID, an FNV-1a checksum of the rest), the
 * PtacCore and the model block. The kind tells the two versions' states apart. */
typedef struct {
    char magic[8];     /* "PTACFMU" (FMI 2.0) or "PTACFM3" (FMI 3.0) */
    const char *what;  /* "ptac-cosim FMU state" ... (for "no <what>") */
    const char *token; /* "GUID" or "instantiation token" */
} PtacStateKind;

size_t ptac_state_size(void);
/* The instance's state into blob (ptac_state_size() bytes). */
void ptac_state_fill(PtacFmu *f, const PtacStateKind *kind, unsigned char *blob);
/* Whether bytes[0..size) are a state of this FMU: 0, or -1 with why in msg. */
int ptac_state_check(PtacFmu *f, const PtacStateKind *kind, const unsigned char *bytes, size_t size, char *msg,
                     size_t len);
/* Whether a state object is one of this FMU's (its header: magic, version, sizes, GUID). */
int ptac_state_is(const PtacStateKind *kind, const void *state);
/* Bring the instance to a state that passed ptac_state_check. */
void ptac_state_restore(PtacFmu *f, const unsigned char *bytes);

#endif
