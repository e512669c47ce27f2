/* ptac_eqplant.h - a plant from equations in C (the native target): the mirror of
 * ptac_cosim.core.equations.step_with_events over the generated unit ptac_eqplant_model.c
 * (ptac_cosim.synthesis.plant_codegen): DOP853 at rtol 1e-12 with the signs of the switching
 * arguments frozen, each sign change located as an event (Illinois regula falsi on the frozen
 * solution) and the integration restarted there with that sign flipped.
 */
#ifndef PTAC_EQPLANT_H
#define PTAC_EQPLANT_H

#include <stddef.h>

#include "ptac_eqplant_model.h"
#include "ptac_shared.h"
#include "ptac_util.h"

#define PTAC_EQPLANT_MAX_EVENTS PTAC_EQ_MAX_EVENTS /* ptac_shared.h: equations.MAX_EVENTS */
#define PTAC_EQPLANT_MAX_EVALS 200000 /* plants/ptac_plant.py MAX_EVALS */

/* The parameter block of the FMU: x0[i] and the plant's parameters (in the order of p). */
typedef struct {
    double x0[PTAC_EQ_N];
    double data[PTAC_EQ_NP_ARRAY];
} PtacEqPlantParams;

/* 0, or -1 with msg naming the first non-finite parameter ("b0 = inf: must be finite"). */
int ptac_eqplant_check(const double *p, char *msg, size_t len);
/* doStep with u held: 0 with x advanced to t + h, or -1 (x unchanged) with msg = the text the
 * pythonfmu FMU logs after "doStep refused: ". At most max_evals right-hand-side evaluations. */
int ptac_eqplant_step(const double *p, double t, double h, double u, double *x, long max_evals, char *msg,
                      size_t len);

#endif
