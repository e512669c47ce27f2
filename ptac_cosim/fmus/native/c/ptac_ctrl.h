/* ptac_ctrl.h - the controller between communication points, in C (the native target).
 *
 * The C mirror of ptac_cosim.core (params.ControllerParams, gains.GainFunction, the laws of
 * law/normal_form/strict_feedback/linear, stepping.estimator_step/recommended_step/
 * fixed_step_guard_trips and sampled.SampledController): the same algorithms in the same
 * order of operations, so that the native controller FMU gives the pythonfmu FMU's u,
 * estimates, diagnostics and h_next to 1e-9 relative on the same inputs, and the same
 * refusal messages character for character.
 *
 * PtacCtrl is plain data (no pointers): memcpy of it is a complete FMU state.
 * Compiled once per FMU, beside the generated ptac_law.h / ptac_law.c (ptac_law_api.h).
 */
#ifndef PTAC_CTRL_H
#define PTAC_CTRL_H

#include <stddef.h>

#include "ptac_law.h"
#include "ptac_law_api.h"
#include "ptac_shared.h" /* PTAC_MODE_*, PTAC_DISC_*: gains.MODES, sampling.DISCRETISATIONS */
#include "ptac_util.h"

#if PTAC_FORM == PTAC_FORM_NORMAL || PTAC_FORM == PTAC_FORM_LINEAR
#define PTAC_NDIAG 1 /* s, or v = K x */
#else
#define PTAC_NDIAG PTAC_N /* z1..zn */
#endif

/* The controller FMU's parameters (FMI names), as ControllerParams + SamplingParams take them. */
typedef struct {
    int mode;                      /* "mode" */
    double T;                      /* "T" */
    double k[PTAC_N];              /* "k[i]" */
    double Gamma[PTAC_Q];          /* "Gamma[j]": the diagonal of Gamma */
    double theta_hat0[PTAC_Q];     /* "theta_hat0[j]" */
    double gamma_delta, gamma_rho, eps0, eps_decay;
    double rate_exponential, rate_super_exponential; /* rate = the one of the mode (others ignored) */
    double delta_hat0, rho_hat0, b_lower, b_upper;
    int b_sign;
    int check_conditions;          /* Boolean */
    int discretisation;            /* "discretisation" */
    double dtau, h_max, gain_factor;
    int substeps;
    int fixed_step_guard;          /* Boolean */
    double guard_dtau, rho_max;
    int chain_substeps;
    double stage_dtau, adapt_norm; /* the implicit law's staged stages and estimator normalisation */
    int hint_levels;               /* halvings of the implicit law's contraction hint */
} PtacCtrlParams;

#define PTAC_REFUSAL_LEN 512

/* What the controller outputs at a communication point (SampleOutput). */
typedef struct {
    double u, mu, gain, h_next;
    double diag[PTAC_NDIAG];
    double est[PTAC_Q + 2]; /* [theta_hat, delta_hat, rho_hat] */
    /* SampleOutput.refusal: "" or why no finite control exists here ("at t = ...: stage 2: ..."):
     * u is then 0 and the next doStep is refused with this text */
    char refusal[PTAC_REFUSAL_LEN];
} PtacCtrlOut;

typedef struct PtacCtrl PtacCtrl; /* defined in ptac_ctrl_impl.h (plain data) */

/* Size of PtacCtrl in bytes (for the FMU state). */
size_t ptac_ctrl_size(void);

/* Validate p (ControllerParams, the law's check_theorem, SamplingParams, SampledController)
 * and set c up at time t0. Returns 0, or -1 with msg = str(ParameterError) as Python words it,
 * e.g. "k[2] = 0.5: Theorem condition k_2 > 1 violated". With check_conditions = 0 a violated
 * theorem condition is queued as the warning "ConditionWarning: <message>" instead. */
int ptac_ctrl_init(PtacCtrl *c, const PtacCtrlParams *p, double t0, char *msg, size_t len);

void ptac_ctrl_set_input(PtacCtrl *c, int i, double value); /* x_{i+1}, 0-based i */
double ptac_ctrl_get_input(const PtacCtrl *c, int i);
double ptac_ctrl_time(const PtacCtrl *c);
/* SampledController.x_error: 0 if every input is finite, else -1 and msg ("x1 = nan: input must be finite"). */
int ptac_ctrl_x_error(const PtacCtrl *c, char *msg, size_t len);
/* SampledController.estimates(). */
void ptac_ctrl_estimates(PtacCtrl *c, double est[PTAC_Q + 2]);
/* SampledController.output() (cached until the inputs, time or state change); finite inputs only. */
void ptac_ctrl_output(PtacCtrl *c, PtacCtrlOut *out);
/* SampledController.oracle_output(h). */
void ptac_ctrl_oracle_output(PtacCtrl *c, double h, PtacCtrlOut *out);
/* SampledController.step(t, h): 0, or -1 with the refusal reason in msg (Python's words). */
int ptac_ctrl_step(PtacCtrl *c, double t, double h, char *msg, size_t len);
/* The three calls above where the Python core raises an ArithmeticError out of them (the
 * pythonfmu FMU then reads the output as refused: "getReal(u) = <msg>: non-finite value
 * refused (reads 0.0)"): 0, or -1 with msg = the exception as the pythonfmu base describes it,
 * "OverflowError: (34, 'Numerical result out of range')" (the law's numpy fallback overflows
 * too, e.g. (-eps_decay)**2 for eps_decay = 1.8e308). Otherwise the same as the calls above;
 * on -1 the values are IEEE values nothing is cached from. (Added with the port: the
 * ptac_ctrl_step refusal of such a step is "the step became non-finite over [t, +h] (<msg>)".) */
int ptac_ctrl_output_exc(PtacCtrl *c, PtacCtrlOut *out, char *msg, size_t len);
int ptac_ctrl_oracle_output_exc(PtacCtrl *c, double h, PtacCtrlOut *out, char *msg, size_t len);
int ptac_ctrl_estimates_exc(PtacCtrl *c, double est[PTAC_Q + 2], char *msg, size_t len);
/* Pop the oldest queued warning (guard trip, ConditionWarning) into msg; 0 if there was one, -1 if none. */
int ptac_ctrl_pop_warning(PtacCtrl *c, char *msg, size_t len);
/* SampledController.set_state consistency checks on a state copied in by memcpy:
 * 0 if it is a state this controller could be in, else -1 and msg. */
int ptac_ctrl_check_state(const PtacCtrl *c, char *msg, size_t len);

#endif
