/* ptac_law_api.h - the contract of a generated law unit (ptac_law.h + ptac_law.c).
 *
 * ptac_cosim.synthesis prints, from the same synthesis graph as the Python law module, a C
 * header ptac_law.h and a source ptac_law.c for one controller spec. The header defines
 *
 *   #define PTAC_N          n                (system order)
 *   #define PTAC_Q          q                (regressor size)
 *   #define PTAC_FORM       PTAC_FORM_...    (one of the codes below)
 *   #define PTAC_MU_ORDER   m                (MU_ORDER of the Python module; 0 for normal/linear)
 *   #define PTAC_SPEC_HASH  "..."            (SPEC_HASH of the Python module)
 *   #define PTAC_HAS_EVALUATE 0|1            (1 for strict-feedback and hua)
 *   #define PTAC_HAS_STAGED   0|1            (1 for strict-feedback)
 *
 * and declares (defined in ptac_law.c, which includes only <math.h> and ptac_law.h):
 *
 *   void ptac_law_regressors(const double x[PTAC_N], double phi[PTAC_N][PTAC_Q]);
 *       phi[i][a] = phi_{i+1,a+1}(x): regressors_point(x) of the Python module.
 *
 *   #if PTAC_HAS_EVALUATE
 *   void ptac_law_evaluate(const double x[PTAC_N], const double theta_hat[PTAC_Q], double delta_hat,
 *                          const double mu[PTAC_MU_ORDER + 1], const double eps[PTAC_MU_ORDER + 1],
 *                          const double k[PTAC_N], const double Gamma[PTAC_Q][PTAC_Q], double gamma_delta,
 *                          double z[PTAC_N], double *ubar, double *gain, double theta_hat_dot[PTAC_Q],
 *                          double *delta_hat_dot, double *Psi, double *wnwn);
 *       evaluate_point of the Python module: the same outputs, in the same order.
 *   #endif
 *
 *   #if PTAC_HAS_STAGED
 *   void ptac_law_evaluate_staged(<the inputs of ptac_law_evaluate>, double stage_c,
 *                                 <its outputs>, double *wsum);
 *       evaluate_point_staged of the Python module: the staged law of the step-aware sampled
 *       controller (the intermediate stages' damping gains implicit over a tau-step), and the
 *       regressor energy wsum = sum_i w_i'w_i.
 *   #endif
 *
 * IEEE arithmetic throughout: where the Python point function raises (OverflowError,
 * ZeroDivisionError, a math domain error), the C function returns inf/nan as numpy would and
 * raises the floating-point exception flags; the caller tests them with fetestexcept().
 */
#ifndef PTAC_LAW_API_H
#define PTAC_LAW_API_H

#define PTAC_FORM_STRICT_FEEDBACK 0
#define PTAC_FORM_NORMAL 1
#define PTAC_FORM_HUA 2
#define PTAC_FORM_LINEAR 3

#endif
