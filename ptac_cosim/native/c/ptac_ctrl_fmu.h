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

#endif
