/* ptac_plant.h - the paper's plants in C (the native target): the mirror of
 * ptac_cosim.core.plants (Benchmark, WingRock: dynamics_point, switching_times, branch),
 * ptac_cosim.core.stepping.plant_step (pieces between switching instants, DOP853 at rtol 1e-12,
 * atol = rtol * max(|x|_inf, 1e-300) at each piece's start) and the checks and messages of
 * plants/ptac_plant.py (MAX_SWITCHES, the 2**53 bound, MAX_EVALS right-hand-side evaluations).
 *
 * PtacPlant is plain data (no pointers): memcpy of it is part of a complete FMU state.
 */
#ifndef PTAC_PLANT_H
#define PTAC_PLANT_H

#include <stddef.h>

#include "ptac_util.h"

#define PTAC_PLANT_BENCHMARK 0
#define PTAC_PLANT_WING_ROCK 1
#define PTAC_PLANT_MAX_N 3
#define PTAC_PLANT_MAX_DATA 9

#define PTAC_PLANT_MAX_SWITCHES 10000
#define PTAC_PLANT_MAX_EVALS 200000

typedef struct {
    int kind;                          /* PTAC_PLANT_* */
    double data[PTAC_PLANT_MAX_DATA];  /* the dataclass fields of the plant, in declaration order */
} PtacPlant;

int ptac_plant_n(int kind);                       /* 3 or 2 */
int ptac_plant_ndata(int kind);                   /* 9 or 6 */
const char *ptac_plant_data_name(int kind, int i); /* "theta0", ... (field names) */
/* The defaults of the dataclass (the paper's data). */
void ptac_plant_defaults(PtacPlant *p, int kind);
/* PlantModel.__post_init__: 0, or -1 with msg = str(ParameterError) ("b0 = inf: must be finite"). */
int ptac_plant_check(const PtacPlant *p, char *msg, size_t len);
/* f(t, x, u) with the sign of sgn(sin(omega t)) given (branch = +-1, 0) or computed (branch = NAN). */
void ptac_plant_dynamics(const PtacPlant *p, double t, const double *x, double u, double branch, double *dx);
/* doStep: PtacPlant.step of plants/ptac_plant.py with u held. 0 with x advanced to t + h, or
 * -1 (x unchanged) with msg = the text the pythonfmu FMU logs after "doStep refused: ", e.g.
 * "u = nan: input must be finite" or
 * "plant needs more than 200000 right-hand-side evaluations (take smaller steps) over [0.1, 0.1 + 0.01]". */
int ptac_plant_step(const PtacPlant *p, double t, double h, double u, double *x, char *msg, size_t len);

/* Added (ptac_plant.c): the pieces of a step, for tests and hosts.
 * The signed omega of sgn(sin(omega t)) (PlantModel.switch_omega: w_sgn or omega). */
double ptac_plant_switch_omega(const PtacPlant *p);
/* PlantModel.switching_times: the instants m pi/|omega| strictly inside (t0, t1), ascending, into
 * ts[0..max_ts); their number, or -1 if there are more than max_ts (or m is beyond 2**53). */
int ptac_plant_switching_times(const PtacPlant *p, double t0, double t1, double *ts, int max_ts);
/* PlantModel.branch: sgn(sin(omega (t0 + t1) / 2)), the sign in force on a switch-free (t0, t1). */
double ptac_plant_branch(const PtacPlant *p, double t0, double t1);
/* ptac_plant_step with a budget of max_evals right-hand-side evaluations (ptac_plant_step:
 * PTAC_PLANT_MAX_EVALS) and, if evals is not NULL, the number of evaluations called in *evals
 * (those past the budget, which return NaN, included). */
int ptac_plant_step_ex(const PtacPlant *p, double t, double h, double u, double *x, long max_evals, long *evals,
                       char *msg, size_t len);

#endif
