/* ptac_ctrl_fmu.h - the controller FMU's outputs (ptac_ctrl_fmu.c), for the generated
 * variable table (ptac_vars.c): PtacVar.index of an output is one of these codes. The
 * parameter block is PtacCtrlParams (ptac_ctrl.h). */
#ifndef PTAC_CTRL_FMU_H
#define PTAC_CTRL_FMU_H

#include "ptac_ctrl.h"

#define PTAC_OUT_U 0
#define PTAC_OUT_MU 1
#define PTAC_OUT_GAIN 2
#define PTAC_OUT_H_NEXT 3
#define PTAC_OUT_EST 100  /* + j: theta_hat_{j+1} (j < q), delta_hat (j = q), rho_hat (j = q + 1) */
#define PTAC_OUT_DIAG 200 /* + d: the law's diagnostic d (s, v, or z_{d+1}) */

/* Early return (FMI 3.0, ptac_model_step_end): the longest step the controller takes when the
 * importer allowed early return is PTAC_EARLY_RETURN_FACTOR * h_next, and its grid lands on
 * T(1 - PTAC_EARLY_RETURN_DELTA) and then on T (ptac_cosim.fmus.native.EARLY_RETURN_* in Python). */
#define PTAC_EARLY_RETURN_FACTOR 1.0
#define PTAC_EARLY_RETURN_DELTA 1e-6

#endif
