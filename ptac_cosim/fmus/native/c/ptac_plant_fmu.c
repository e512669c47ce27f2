/* ptac_plant_fmu.c - the plant FMU's model (ptac_model.h) over ptac_plant.h: the map from the
 * FMU's variables to the plant of plants/ptac_plant.py, with its messages.
 *
 * Variables (the generated table): parameters x0[i] and the plant data (PtacPlantParams), the
 * input u (index 0), the outputs x1..xn (index i). Before initialization, and in an instance
 * refused at exitInitializationMode, x_i reads x0[i] (as the pythonfmu FMU).
 */
#include <math.h>
#include <string.h>

#include "ptac_fmu_config.h"
#include "ptac_model.h"
#include "ptac_plant_fmu.h"

typedef struct {
    PtacPlantParams p;
    double x[PTAC_PLANT_MAX_N];
    double u;
    int running; /* initialized with valid parameters */
} PlantModel;

size_t ptac_model_size(void) { return sizeof(PlantModel); }

void *ptac_model_params(void *m) { return &((PlantModel *)m)->p; }

void ptac_model_reset(void *m) {
    PlantModel *pm = (PlantModel *)m;
    int i;
    pm->p.plant.kind = PTAC_PLANT_KIND;
    for (i = 0; i < PTAC_PLANT_MAX_N; ++i) pm->x[i] = pm->p.x0[i];
    pm->u = 0.0;
    pm->running = 0;
}

int ptac_model_exit_init(void *m, double t0, PtacFmu *log, char *msg, size_t len) {
    PlantModel *pm = (PlantModel *)m;
    char why[PTAC_MSG_LEN], r[32];
    int i, n = ptac_plant_n(PTAC_PLANT_KIND);
    (void)t0, (void)log;
    for (i = 0; i < n; ++i) {
        if (!isfinite(pm->p.x0[i])) {
            ptac_msg(msg, len, "invalid parameter: x0[%d] = %s: must be finite", i + 1, ptac_repr(pm->p.x0[i], r));
            return PTAC_ERROR;
        }
    }
    if (ptac_plant_check(&pm->p.plant, why, sizeof why) != 0) {
        ptac_msg(msg, len, "invalid parameter: %s", why);
        return PTAC_ERROR;
    }
    for (i = 0; i < n; ++i) pm->x[i] = pm->p.x0[i];
    pm->running = 1;
    return PTAC_OK;
}

double ptac_model_get_input(const void *m, int index) {
    (void)index; /* u is the only input */
    return ((const PlantModel *)m)->u;
}

void ptac_model_set_input(void *m, int index, double value) {
    (void)index;
    ((PlantModel *)m)->u = value;
}

int ptac_model_get_output(void *m, int index, const char *name, double *value, PtacFmu *log) {
    const PlantModel *pm = (const PlantModel *)m;
    (void)name, (void)log;
    *value = pm->running ? pm->x[index] : pm->p.x0[index];
    return PTAC_OK;
}

int ptac_model_step(void *m, double t, double h, PtacFmu *log) {
    PlantModel *pm = (PlantModel *)m;
    char msg[PTAC_MSG_LEN];
    if (ptac_plant_step(&pm->p.plant, t, h, pm->u, pm->x, msg, sizeof msg) != 0) {
        ptac_log(log, PTAC_ERROR, "doStep refused: %s", msg);
        return PTAC_DISCARD;
    }
    return PTAC_OK;
}

int ptac_model_check_state(const void *m, int running, char *msg, size_t len) {
    const PlantModel *pm = (const PlantModel *)m;
    char why[PTAC_MSG_LEN], r[32];
    int i, n = ptac_plant_n(PTAC_PLANT_KIND);
    if (pm->p.plant.kind != PTAC_PLANT_KIND) return ptac_msg(msg, len, "the state of another plant"), -1;
    if (pm->running != running) return ptac_msg(msg, len, "running = %d with this lifecycle", pm->running), -1;
    if (!running) return 0;
    for (i = 0; i < n; ++i)
        if (!isfinite(pm->x[i])) return ptac_msg(msg, len, "x%d = %s: must be finite", i + 1, ptac_repr(pm->x[i], r)), -1;
    if (ptac_plant_check(&pm->p.plant, why, sizeof why) != 0) return ptac_msg(msg, len, "%s", why), -1;
    return 0;
}

/* A plant takes any step (its integrator controls its own error): no early return. */
int ptac_model_step_end(void *m, double t, double *end, PtacFmu *log) {
    (void)m, (void)t, (void)log;
    *end = HUGE_VAL;
    return PTAC_OK;
}
