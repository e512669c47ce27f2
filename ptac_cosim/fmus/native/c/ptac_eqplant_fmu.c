/* ptac_eqplant_fmu.c - the FMU model (ptac_model.h) of a plant from equations, over ptac_eqplant.h:
 * the map from the FMU's variables to plants/ptac_plant.py's PtacPlant for a plant from equations.
 *
 * Variables (the generated table): parameters x0[i] and the plant's parameters (PtacEqPlantParams),
 * the input (index 0), the outputs (index: the state they output). Before initialization, and in an
 * instance refused at exitInitializationMode, an output reads its x0 (as the pythonfmu FMU).
 */
#include <math.h>
#include <string.h>

#include "ptac_eqplant.h"
#include "ptac_fmu_config.h"
#include "ptac_model.h"

typedef struct {
    PtacEqPlantParams p;
    double x[PTAC_EQ_N];
    double u;
    int running; /* initialized with valid parameters */
} EqPlantModel;

size_t ptac_model_size(void) { return sizeof(EqPlantModel); }

void *ptac_model_params(void *m) { return &((EqPlantModel *)m)->p; }

void ptac_model_reset(void *m) {
    EqPlantModel *pm = (EqPlantModel *)m;
    int i;
    for (i = 0; i < PTAC_EQ_N; ++i) pm->x[i] = pm->p.x0[i];
    pm->u = 0.0;
    pm->running = 0;
}

int ptac_model_exit_init(void *m, double t0, PtacFmu *log, char *msg, size_t len) {
    EqPlantModel *pm = (EqPlantModel *)m;
    char why[PTAC_MSG_LEN], r[32];
    int i;
    (void)t0, (void)log;
    for (i = 0; i < PTAC_EQ_N; ++i) {
        if (!isfinite(pm->p.x0[i])) {
            ptac_msg(msg, len, "invalid parameter: x0[%d] = %s: must be finite", i + 1, ptac_repr(pm->p.x0[i], r));
            return PTAC_ERROR;
        }
    }
    if (ptac_eqplant_check(pm->p.data, why, sizeof why) != 0) {
        ptac_msg(msg, len, "invalid parameter: %s", why);
        return PTAC_ERROR;
    }
    for (i = 0; i < PTAC_EQ_N; ++i) pm->x[i] = pm->p.x0[i];
    pm->running = 1;
    return PTAC_OK;
}

double ptac_model_get_input(const void *m, int index) {
    (void)index; /* the one input */
    return ((const EqPlantModel *)m)->u;
}

void ptac_model_set_input(void *m, int index, double value) {
    (void)index;
    ((EqPlantModel *)m)->u = value;
}

int ptac_model_get_output(void *m, int index, const char *name, double *value, PtacFmu *log) {
    const EqPlantModel *pm = (const EqPlantModel *)m;
    (void)name, (void)log;
    *value = pm->running ? pm->x[index] : pm->p.x0[index];
    return PTAC_OK;
}

int ptac_model_step(void *m, double t, double h, PtacFmu *log) {
    EqPlantModel *pm = (EqPlantModel *)m;
    char msg[PTAC_MSG_LEN];
    if (ptac_eqplant_step(pm->p.data, t, h, pm->u, pm->x, PTAC_EQPLANT_MAX_EVALS, msg, sizeof msg) != 0) {
        ptac_log(log, PTAC_ERROR, "doStep refused: %s", msg);
        return PTAC_DISCARD;
    }
    return PTAC_OK;
}

int ptac_model_check_state(const void *m, int running, char *msg, size_t len) {
    const EqPlantModel *pm = (const EqPlantModel *)m;
    char why[PTAC_MSG_LEN], r[32];
    int i;
    if (pm->running != running) return ptac_msg(msg, len, "running = %d with this lifecycle", pm->running), -1;
    if (!running) return 0;
    for (i = 0; i < PTAC_EQ_N; ++i)
        if (!isfinite(pm->x[i])) return ptac_msg(msg, len, "x%d = %s: must be finite", i + 1, ptac_repr(pm->x[i], r)), -1;
    if (ptac_eqplant_check(pm->p.data, why, sizeof why) != 0) return ptac_msg(msg, len, "%s", why), -1;
    return 0;
}

/* A plant takes any step (its integrator controls its own error): no early return (FMI 3.0). */
int ptac_model_step_end(void *m, double t, double *end, PtacFmu *log) {
    (void)m, (void)t, (void)log;
    *end = HUGE_VAL;
    return PTAC_OK;
}
