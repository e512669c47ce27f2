/* ptac_model.h - the contract between the FMI CS layers (ptac_fmi2.c, ptac_fmi3.c), the model glue
 * (ptac_ctrl_fmu.c or ptac_plant_fmu.c) and the generated variable table (ptac_vars.c).
 *
 * The layer owns the FMI state machine, the value references, the checks that need only the
 * table (unknown value reference, wrong type, a fixed parameter set after initialization, a
 * set after terminate), the logger and the FMU state. The glue owns what the variables mean:
 * it is one plain-data block (no pointers, ptac_model_size() bytes, so memcpy of it is a
 * complete model state) whose parameter block (ptac_model_params) the layer reads and writes
 * through the table's byte offsets; inputs and outputs go through the glue's functions.
 *
 * Status codes are fmi2Status values, which are the fmi3Status values too (PTAC_OK ..
 * PTAC_ERROR); no file here needs the FMI headers but ptac_fmi2.c and ptac_fmi3.c (each FMU is
 * built with one of them: its FMI version).
 */
#ifndef PTAC_MODEL_H
#define PTAC_MODEL_H

#include <stddef.h>

#include "ptac_util.h"

#define PTAC_OK 0
#define PTAC_WARNING 1
#define PTAC_DISCARD 2
#define PTAC_ERROR 3

/* variable types (PtacVar.type) */
#define PTAC_T_REAL 0
#define PTAC_T_INTEGER 1
#define PTAC_T_BOOLEAN 2
#define PTAC_T_ENUM 3 /* an Enumeration: read and written as an Integer, values 0 .. nitems - 1 */
/* causalities (PtacVar.causality) */
#define PTAC_C_PARAMETER 0 /* variability fixed */
#define PTAC_C_INPUT 1
#define PTAC_C_OUTPUT 2

/* One variable of the table; its value reference is its index in ptac_vars. */
typedef struct {
    const char *name;
    int type;         /* PTAC_T_* */
    int causality;    /* PTAC_C_* */
    size_t offset;    /* parameter: byte offset of its value in the parameter block (double, or int) */
    int index;        /* input / output: the glue's index of it */
    double start;     /* parameter: the start value (an Integer, Boolean or Enumeration exactly) */
    int nitems;       /* Enumeration: its number of items */
} PtacVar;

/* The generated table (ptac_vars.c, printed by ptac_cosim.fmus.native.ctable from the FMU's variable table). */
extern const PtacVar ptac_vars[];
extern const unsigned ptac_nvars;
extern const char ptac_guid[];

/* Logging, for the glue: an instance of the layer (ptac_log in ptac_layer.c; each FMI layer emits). */
typedef struct PtacFmu PtacFmu;
/* Log a message (status PTAC_OK .. PTAC_ERROR) to the importer, formatted as printf does. */
void ptac_log(PtacFmu *fmu, int status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

/* ---- the glue (ptac_ctrl_fmu.c or ptac_plant_fmu.c) ---------------------------------- */
/* Size in bytes of the model block (the layer allocates it, zeroed, aligned as malloc does). */
size_t ptac_model_size(void);
/* The parameter block inside the model block (the table's offsets are relative to it). */
void *ptac_model_params(void *m);
/* The state after instantiation, the parameters already at their start values. */
void ptac_model_reset(void *m);
/* exitInitializationMode: validate the parameters, start at t0. PTAC_OK (or PTAC_WARNING if it
 * logged warnings), or PTAC_ERROR with the refusal ("invalid parameter: ...") in msg: the layer
 * logs it and refuses every later doStep with it. */
int ptac_model_exit_init(void *m, double t0, PtacFmu *log, char *msg, size_t len);
/* The value of input `index`, and setting it (after initialization, too). */
double ptac_model_get_input(const void *m, int index);
void ptac_model_set_input(void *m, int index, double value);
/* The value of output `index` into *value, logging why if it is refused (then *value = 0);
 * `name` is the variable's name (for the messages). PTAC_OK, or PTAC_WARNING if it logged. */
int ptac_model_get_output(void *m, int index, const char *name, double *value, PtacFmu *log);
/* doStep from t to t + h (t, h finite, h >= 0, the instance initialized and not refused):
 * PTAC_OK, PTAC_WARNING (warnings logged), or PTAC_DISCARD (refused, logged, nothing changed). */
int ptac_model_step(void *m, double t, double h, PtacFmu *log);
/* Whether a model block copied in from an FMU state is one this model could be in (running:
 * the layer's instance is initialized and not refused): 0, or -1 with why in msg. */
int ptac_model_check_state(const void *m, int running, char *msg, size_t len);
/* Early return (FMI 3.0 only, when the importer allowed it): the furthest communication point the
 * model can step to from t now, into *end (HUGE_VAL: no limit); the layer then steps to
 * min(t + h, *end) and reports an early return if that is short of t + h. Called before the doStep
 * of a running instance with finite inputs or not; PTAC_OK, or PTAC_WARNING if it logged. */
int ptac_model_step_end(void *m, double t, double *end, PtacFmu *log);

#endif
