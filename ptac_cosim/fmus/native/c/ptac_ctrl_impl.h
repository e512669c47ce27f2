/* ptac_ctrl_impl.h - struct PtacCtrl: the native controller's complete state, plain data.
 *
 * No pointers and no allocation: memcpy of a PtacCtrl is a complete FMU state, and every
 * array is sized at compile time by PTAC_N / PTAC_Q of the generated ptac_law.h. The layout
 * is private to ptac_ctrl.c (and to tests that want it); the FMU sees only ptac_ctrl.h.
 *
 * The fields mirror, group by group:
 *   - the parameters as given (PtacCtrlParams), kept so that a restored state can be
 *     re-validated (the pythonfmu FMU rebuilds its controller from the state's parameters);
 *   - what ControllerParams, GainFunction and the law derive from them at init (gain rate,
 *     the full q x q Gamma, ||K|| of the linear law, the Theorem 2 filter polynomials);
 *   - SampledController's attributes (time, x, est, anchor, steps, followed, guard_t,
 *     known_step, gain_pred, gain_meas, warnings, _version and the output cache with its
 *     _step_model).
 * None in Python is a has_* flag beside its value.
 */
#ifndef PTAC_CTRL_IMPL_H
#define PTAC_CTRL_IMPL_H

#include "ptac_ctrl.h"

#define PTAC_NEST (PTAC_Q + 2) /* [theta_hat, delta_hat, rho_hat] */

/* Highest derivative order of mu and eps the law needs (AdaptiveLaw.mu_order). */
#if PTAC_FORM == PTAC_FORM_NORMAL
#define PTAC_CTRL_MU_ORDER (PTAC_N > 1 ? PTAC_N - 1 : 0) /* FilterCoefficients.order */
#elif PTAC_FORM == PTAC_FORM_LINEAR
#define PTAC_CTRL_MU_ORDER 0
#else
#define PTAC_CTRL_MU_ORDER PTAC_MU_ORDER
#endif

/* Queued warnings: at most the n + 3 ConditionWarnings of check_theorem and the guard's one. */
#define PTAC_CTRL_MAX_WARNINGS (PTAC_N + 4)
#define PTAC_CTRL_WARNING_LEN 512

/* SampledController._step_model: (r measured now, h, w, g u) of the cached output, or None
 * (present = 0); has_m = 0 is its r = None, has_h = 0 its (r, None, None, None). */
typedef struct {
    int present, has_m, has_h;
    double m, h, w, gu;
} PtacStepModel;

#if PTAC_FORM == PTAC_FORM_NORMAL
/* FilterCoefficients: polynomials in (mu, mu', mu'', ...) as insertion-ordered lists of
 * monomials (the Python dicts, in their iteration order). Every polynomial of the recursion is
 * homogeneous in the weight (mu^(j) weighs j + 1) of at most n, so it has at most p(n)
 * (partitions of n) terms. */
#define PTAC_FC_WIDTH (PTAC_N + 1)
#if PTAC_N <= 1
#define PTAC_FC_TERMS 1
#elif PTAC_N == 2
#define PTAC_FC_TERMS 2
#elif PTAC_N == 3
#define PTAC_FC_TERMS 3
#elif PTAC_N == 4
#define PTAC_FC_TERMS 5
#elif PTAC_N == 5
#define PTAC_FC_TERMS 7
#elif PTAC_N == 6
#define PTAC_FC_TERMS 11
#elif PTAC_N == 7
#define PTAC_FC_TERMS 15
#elif PTAC_N == 8
#define PTAC_FC_TERMS 22
#elif PTAC_N == 9
#define PTAC_FC_TERMS 30
#elif PTAC_N == 10
#define PTAC_FC_TERMS 42
#elif PTAC_N == 11
#define PTAC_FC_TERMS 56
#elif PTAC_N == 12
#define PTAC_FC_TERMS 77
#else /* p(n) grows fast: the state and init's scratch (on the stack) would too */
#error "the native normal-form controller supports n <= 12"
#endif

typedef struct {
    int nterms;
    double coeff[PTAC_FC_TERMS];
    unsigned char exps[PTAC_FC_TERMS][PTAC_FC_WIDTH]; /* exponents of (mu, mu', ..., mu^(n)) */
} PtacPoly;
#endif

struct PtacCtrl {
    /* ---- the parameters and what init derives from them (never changed afterwards) */
    PtacCtrlParams p;
    double rate;                    /* GainFunction.rate (DEFAULT_RATE for prescribed/asymptotic) */
    double Gamma[PTAC_Q][PTAC_Q];   /* ControllerParams.Gamma: the full matrix, diag(p.Gamma) */
    double k_norm;                  /* LinearFeedbackLaw._norm = ||K||_2 */
    double b_ratio;                 /* ControllerParams.b_ratio */
    int vector_raises;              /* the law's numpy fallback raises too (ptac_ctrl.c: law_raises) */
    int staged;                     /* the staged law is evaluated (implicit strict-feedback: AdaptiveLaw.staged) */
    double stage_c;                 /* SamplingParams.stage_c = 1 - exp(-stage_dtau) */
    double gamma_norm;              /* AdaptiveLaw.gamma_norm = ||Gamma||_inf */
#if PTAC_FORM == PTAC_FORM_NORMAL
    PtacPoly fc_c[PTAC_N];          /* FilterCoefficients.c */
    PtacPoly fc_cdot[PTAC_N];       /* FilterCoefficients.cdot */
#endif
    /* ---- SampledController */
    double time;
    double x[PTAC_N];
    double est[PTAC_NEST];          /* emulation: est at time; implicit: est at the anchor sample */
    int has_anchor;
    double anchor_t;
    double anchor_x[PTAC_N];
    int has_h_prev, has_h_last;     /* steps = (h_prev, h_last) */
    double h_prev, h_last;
    int followed;
    int has_guard;
    double guard_t;
    int has_known;
    double known_step;
    int has_gain_pred;              /* implicit: gain_pred = [t_end, w, g u] of the step in progress */
    double gain_pred[3];
    int has_gain_meas;              /* implicit: gain_meas, r = |b|/b_lower over the last completed step */
    double gain_meas;
    unsigned long long version;     /* _version */
    int cache_valid;                /* _cache_key is not None */
    unsigned long long cache_version;
    double cache_time;
    PtacCtrlOut cache;              /* _cache (without its .point) */
    PtacStepModel step_model;       /* _step_model: of the last compute (the cached output's) */
    int n_warnings;                 /* warnings: oldest first */
    char warnings[PTAC_CTRL_MAX_WARNINGS][PTAC_CTRL_WARNING_LEN];
};

#endif
