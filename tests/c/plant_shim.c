/* plant_shim.c - flat-argument entry points into ptac_plant.c for tests/test_native_plant.py
 * (ctypes): the plant is given as (kind, data[]) instead of a PtacPlant. */
#include <string.h>

#include "ptac_plant.h"

static PtacPlant make(int kind, const double *data) {
    PtacPlant p;
    int i;
    ptac_plant_defaults(&p, kind);
    if (data)
        for (i = 0; i < ptac_plant_ndata(kind); ++i) p.data[i] = data[i];
    return p;
}

size_t shim_sizeof_plant(void) { return sizeof(PtacPlant); }

void shim_defaults(int kind, double *data) {
    PtacPlant p;
    ptac_plant_defaults(&p, kind);
    memcpy(data, p.data, sizeof p.data);
}

int shim_check(int kind, const double *data, char *msg, size_t len) {
    PtacPlant p = make(kind, data);
    return ptac_plant_check(&p, msg, len);
}

void shim_dynamics(int kind, const double *data, double t, const double *x, double u, double branch, double *dx) {
    PtacPlant p = make(kind, data);
    ptac_plant_dynamics(&p, t, x, u, branch, dx);
}

int shim_switching_times(int kind, const double *data, double t0, double t1, double *ts, int max_ts) {
    PtacPlant p = make(kind, data);
    return ptac_plant_switching_times(&p, t0, t1, ts, max_ts);
}

double shim_branch(int kind, const double *data, double t0, double t1) {
    PtacPlant p = make(kind, data);
    return ptac_plant_branch(&p, t0, t1);
}

int shim_step(int kind, const double *data, double t, double h, double u, double *x, char *msg, size_t len) {
    PtacPlant p = make(kind, data);
    return ptac_plant_step(&p, t, h, u, x, msg, len);
}

int shim_step_ex(int kind, const double *data, double t, double h, double u, double *x, long max_evals, long *evals,
                 char *msg, size_t len) {
    PtacPlant p = make(kind, data);
    return ptac_plant_step_ex(&p, t, h, u, x, max_evals, evals, msg, len);
}
