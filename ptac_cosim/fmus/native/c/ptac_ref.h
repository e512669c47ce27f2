/* ptac_ref.h - the closed loop's right-hand side for the monolithic reference, in C.
 *
 * ptac_cosim.engines.reference_rhs compiles this file with the generated law unit of a controller spec
 * (ptac_law.h / ptac_law.c, ptac_law_api.h) and the plant (the shipped plants of ptac_plant.c,
 * or the generated unit of a plant from equations, ptac_eqplant_model.c, with
 * -DPTAC_REF_EQUATIONS) into one shared library that python-control's right-hand side calls
 * through ctypes. It computes what ptac_cosim.engines.reference's pure-Python right-hand side computes
 * from core (the plant's dynamics_point, the law's _evaluate_point, u = rho_hat ubar and
 * rho_hat' = -gamma_rho sgn(b) z_n ubar of law.AdaptiveLaw), the same operations on IEEE
 * doubles, with one difference that matters: on the tau axis (the prescribed-time phase) the
 * gain mu^(j) = j! / (T - t)^(j+1) is computed from the remaining time T - t = T e^(-tau),
 * exact to rounding, not from t (T - t computed from t near T(1 - 1e-9) carries a relative
 * error of eps T / (T - t) ~ 1e-7).
 *
 * Everything the functions need is one block of doubles, the context, laid out as
 * ptac_ref_layout reports (no globals, no allocation):
 *
 *   [PTAC_REF_CLOCK]  0: s is t, 1: s is tau = ln T - ln(T - t) (t = T (1 - e^-tau), dt/dtau = T - t)
 *   [PTAC_REF_ON]     1: the law is on; 0: u = 0 and the estimators frozen (t >= T, non-stop phase)
 *   [PTAC_REF_T] .. [PTAC_REF_B_SIGN]: T, mode (gains.MODES order), rate, eps0, eps_decay,
 *                     gamma_delta, gamma_rho, b_sign
 *   k[N], Gamma[Q][Q] (row-major), the plant's data, its signs:
 *     shipped plant:  data[PTAC_PLANT_MAX_DATA] (its kind: -DPTAC_REF_PLANT_KIND); one sign, the branch
 *                     (NaN: sgn(sin(omega t)))
 *     from equations: p[PTAC_EQ_NP_ARRAY]; s[PTAC_EQ_NS_ARRAY], the frozen signs of the switching arguments
 */
#ifndef PTAC_REF_H
#define PTAC_REF_H

#if defined(__GNUC__)
#define PTAC_REF_API __attribute__((visibility("default")))
#else
#define PTAC_REF_API
#endif

#define PTAC_REF_CLOCK 0
#define PTAC_REF_ON 1
#define PTAC_REF_T 2
#define PTAC_REF_MODE 3
#define PTAC_REF_RATE 4
#define PTAC_REF_EPS0 5
#define PTAC_REF_EPS_DECAY 6
#define PTAC_REF_GAMMA_DELTA 7
#define PTAC_REF_GAMMA_RHO 8
#define PTAC_REF_B_SIGN 9
#define PTAC_REF_K 10 /* k[N] starts here */

/* What ptac_ref_layout writes, by index. */
#define PTAC_REF_LAYOUT_N 0        /* n */
#define PTAC_REF_LAYOUT_Q 1        /* q */
#define PTAC_REF_LAYOUT_DIM 2      /* states of the closed loop: n + q + 2 */
#define PTAC_REF_LAYOUT_NOUT 3     /* outputs of ptac_ref_rhs: u, mu, gain, z[n] */
#define PTAC_REF_LAYOUT_GAMMA 4    /* offset of Gamma */
#define PTAC_REF_LAYOUT_PLANT 5    /* offset of the plant's data */
#define PTAC_REF_LAYOUT_NPLANT 6   /* its length */
#define PTAC_REF_LAYOUT_SIGNS 7    /* offset of the signs */
#define PTAC_REF_LAYOUT_NSIGNS 8   /* their number (the array's length: at least 1) */
#define PTAC_REF_LAYOUT_LEN 9      /* length of the context */
#define PTAC_REF_LAYOUT_EQUATIONS 10 /* 1: a plant from equations, 0: a shipped plant */
#define PTAC_REF_LAYOUT_SIZE 11

/* The context's layout into out[0 .. PTAC_REF_LAYOUT_SIZE); returns PTAC_REF_LAYOUT_SIZE. */
PTAC_REF_API int ptac_ref_layout(int *out);

/* The spec hash of the law unit compiled in (PTAC_SPEC_HASH). */
PTAC_REF_API const char *ptac_ref_spec_hash(void);

/* dX/ds of the closed loop X = [x, theta_hat, delta_hat, rho_hat] at s, into dX[dim]; out
 * (NULL: not wanted) = [u, mu, gain, z_1..z_n] (zeros where the law is off). Returns 0 when
 * every value is finite, 1 otherwise (the IEEE values are written all the same). */
PTAC_REF_API int ptac_ref_rhs(const double *ctx, double s, const double *X, double *dX, double *out);

/* A plant from equations: its switching arguments g_k at (s, X), the signs frozen at the
 * context's (ptac_eq_switches, with u from the law). A shipped plant: nothing (returns 0). */
PTAC_REF_API int ptac_ref_switches(const double *ctx, double s, const double *X, double *g);

#endif
