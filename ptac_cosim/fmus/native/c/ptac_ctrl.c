/* ptac_ctrl.c - the controller between communication points, in C (see ptac_ctrl.h).
 *
 * A line-by-line port of ptac_cosim.core: params.ControllerParams (validation, theorem
 * conditions), gains.GainFunction (mu_point, eps_point), the point laws (law.AdaptiveLaw.
 * evaluate_point; normal_form.NormalFormLaw and FilterCoefficients, Theorem 2; strict_feedback
 * StrictFeedbackLaw / HuaLaw, Theorem 1, through the generated ptac_law_evaluate; linear.
 * LinearFeedbackLaw), stepping (estimator_step, _rk4, recommended_step,
 * fixed_step_guard_trips), sampling.SamplingParams, sampled.SampledController and implicit
 * (implicit_control, step_aware_u, contraction_hint). Every function's Python twin and the test
 * that pins them: ptac_cosim/fmus/native/manifest.py (checked by tests/test_c_mirror.py).
 *
 * Parity rules (the Python sources are the reference):
 *   - the same operations in the same order on IEEE doubles (Python's float arithmetic; a**b
 *     is pow, math.exp/log1p/expm1/sqrt are the C functions; sum(...) adds left to right from
 *     0.0); the build must not contract a*b + c into an fma (-ffp-contract=off, the default
 *     of GCC in ISO C mode and of x86-64 without -mfma);
 *   - grids from counters (s0 + j*ds), never s += ds;
 *   - where Python's float point path raises (ArithmeticError, ValueError) the C code
 *     computes on with IEEE values and records that it "raised": the py_* helpers below say
 *     where CPython raises (float division by 0, float ** overflowing, math.exp/expm1
 *     overflowing, math.sqrt/log1p domain errors); around the generated law unit the
 *     floating-point exception flags (FE_OVERFLOW | FE_DIVBYZERO | FE_INVALID) say it
 *     (ptac_law_api.h). The callers then do what the Python except clause does (the law's
 *     vector-path fallback: the same IEEE values with psi = ff = NaN; the implicit law: the
 *     emulated u).
 *
 * Python 3.11's sum() adds left to right (3.12 compensates: last-bit differences there). The
 * law's own fallback (numpy's vector path) evaluates mu^(j) of the prescribed mode as mu**(j+1)
 * where the point path multiplies: the same to an ulp, where both are finite.
 */
#include "ptac_ctrl.h"
#include "ptac_ctrl_impl.h"

#include <fenv.h>
#include <math.h>
#include <string.h>

/* PTAC_TAU_CAP, PTAC_GAIN_*, PTAC_HINT_*, PTAC_H_SUB, PTAC_MAX_ESTIMATOR_SUBSTEPS and the bounds and
 * enumerations: ptac_shared.h, printed from the Python constants (cshared.py). */
#define PTAC_LAW_FLAGS (FE_OVERFLOW | FE_DIVBYZERO | FE_INVALID)
#define PTAC_DIM_MAX (PTAC_N > PTAC_NEST ? PTAC_N : PTAC_NEST)

#if PTAC_FORM == PTAC_FORM_NORMAL || PTAC_FORM == PTAC_FORM_STRICT_FEEDBACK
#define PTAC_STEP_AWARE 1 /* AdaptiveLaw.step_aware */
#else
#define PTAC_STEP_AWARE 0
#endif
#if PTAC_FORM == PTAC_FORM_NORMAL || PTAC_FORM == PTAC_FORM_STRICT_FEEDBACK
#define PTAC_ADAPTS_RHO 1 /* AdaptiveLaw.adapts_rho */
#else
#define PTAC_ADAPTS_RHO 0
#endif

#if PTAC_FORM == PTAC_FORM_STRICT_FEEDBACK
#define PTAC_FORM_NAME "strict-feedback"
#elif PTAC_FORM == PTAC_FORM_NORMAL
#define PTAC_FORM_NAME "normal"
#elif PTAC_FORM == PTAC_FORM_HUA
#define PTAC_FORM_NAME "hua"
#elif PTAC_FORM == PTAC_FORM_LINEAR
#define PTAC_FORM_NAME "linear"
#else
#error "unknown PTAC_FORM"
#endif

/* ============================================================== Python float semantics */

/* Python's min(a, b) / max(a, b) of two floats: the first unless the second is smaller/larger
 * (so a NaN first argument is kept, a NaN second one ignored). */
PTAC_STATIC double py_min(double a, double b) { return b < a ? b : a; }
PTAC_STATIC double py_max(double a, double b) { return b > a ? b : a; }

/* float.__truediv__: ZeroDivisionError whenever b == 0 (numpy gives +-inf or nan). */
PTAC_STATIC double py_div(double a, double b, int *raised)
{
    if (b == 0.0) *raised = 1;
    return a / b;
}

/* float.__pow__(a, float(e)) for an integer e >= 0 (CPython float_pow): 1 for e = 0, no error
 * for a non-finite base, OverflowError when a finite base gives inf (underflow is no error). */
PTAC_STATIC double py_powi(double a, int e, int *raised)
{
    double r;
    if (e == 0) return 1.0;
    if (!isfinite(a)) return pow(a, (double)e);
    r = pow(a, (double)e);
    if (isinf(r)) *raised = 1;
    return r;
}

/* CPython's math_1: a math function raises (OverflowError or ValueError) when a finite x gives
 * inf, or a non-NaN x gives NaN. */
PTAC_STATIC double py_math(double r, double x, int *raised)
{
    if ((isinf(r) && isfinite(x)) || (isnan(r) && !isnan(x))) *raised = 1;
    return r;
}
PTAC_STATIC double py_exp(double x, int *raised) { return py_math(exp(x), x, raised); }
PTAC_STATIC double py_log1p(double x, int *raised) { return py_math(log1p(x), x, raised); }
#if PTAC_STEP_AWARE
PTAC_STATIC double py_expm1(double x, int *raised) { return py_math(expm1(x), x, raised); }
PTAC_STATIC double py_sqrt(double x, int *raised) { return py_math(sqrt(x), x, raised); }
#endif

/* Around a call of the generated law unit: its FE flags say where the Python point function
 * raises (ptac_law_api.h). The caller's flags are saved and put back, so the host's sticky
 * flags are the same after the controller ran. (The hardware raises FE_OVERFLOW on a product
 * that overflows, where Python's float multiplication does not raise: the flags may call a
 * point "raised" that Python computes on - only where an intermediate overflows.)
 * fetestexcept is cheap, saving and restoring the flags is not (glibc stores and reloads the
 * x87 environment: it was three quarters of a controller step), so the common case - no flag
 * set before, none raised - only tests them. */
#if PTAC_HAS_EVALUATE || PTAC_FORM == PTAC_FORM_NORMAL || PTAC_FORM == PTAC_FORM_STRICT_FEEDBACK
typedef struct {
    fexcept_t flags;
    int had; /* the caller had some of PTAC_LAW_FLAGS set (then saved in flags) */
} LawFlags;

static void law_flags_begin(LawFlags *saved)
{
    saved->had = fetestexcept(PTAC_LAW_FLAGS) != 0;
    if (saved->had) {
        fegetexceptflag(&saved->flags, PTAC_LAW_FLAGS);
        feclearexcept(PTAC_LAW_FLAGS);
    }
}

static void law_flags_end(const LawFlags *saved, int *raised)
{
    if (fetestexcept(PTAC_LAW_FLAGS)) {
        *raised = 1;
        feclearexcept(PTAC_LAW_FLAGS);
    }
    if (saved->had) fesetexceptflag(&saved->flags, PTAC_LAW_FLAGS);
}
#endif

static int all_finite(const double *v, int n)
{
    int i;
    for (i = 0; i < n; ++i)
        if (!isfinite(v[i])) return 0;
    return 1;
}

static void copy(double *dst, const double *src, int n) { memcpy(dst, src, (size_t)n * sizeof *dst); }

/* The ArithmeticErrors the Python core lets out of SampledController.output()/step() (the
 * pythonfmu FMU then refuses the output or the step, naming the exception): */
#define PY_OK 0
#define PY_POW_OVERFLOW 1  /* float ** overflowing in the law's numpy fallback too (law_raises) */
#define PY_CEIL_INF 2      /* math.ceil(inf) in estimator_step: a sub-step count beyond any int */

/* str(exc) as the pythonfmu base's _describe gives it: "Type: message" */
static const char *py_exc_text(int code)
{
    return code == PY_POW_OVERFLOW ? "OverflowError: (34, 'Numerical result out of range')"
                                   : "OverflowError: cannot convert float infinity to integer";
}

/* ============================================================== gains.GainFunction */

static int is_prescribed(const PtacCtrl *c) { return c->p.mode == PTAC_MODE_PRESCRIBED; }

/* GainFunction.horizon: T for the prescribed-time mode, inf otherwise. */
PTAC_STATIC double horizon(const PtacCtrl *c) { return is_prescribed(c) ? c->p.T : HUGE_VAL; }

/* Whether AdaptiveLaw.evaluate_point raises at t: its fallback, the vector path, computes
 * rate**j (mu_derivatives, exponential mode) and (-eps_decay)**j (eps_derivatives) in Python
 * floats as well, so where one of those overflows (a parameter-only condition, vector_raises)
 * both paths raise and the OverflowError leaves evaluate_point whenever the law is active. */
static int law_raises(const PtacCtrl *c, double t) { return c->vector_raises && t < horizon(c); }

/* GainFunction.mu_point: mu^(0..order)(t) into out. */
PTAC_STATIC void mu_point(const PtacCtrl *c, double t, int order, double *out, int *raised)
{
    int j;
    if (c->p.mode == PTAC_MODE_PRESCRIBED) {
        double mu = py_div(1.0, c->p.T - t, raised), fact = 1.0, power = mu;
        for (j = 0; j <= order; ++j) {
            out[j] = fact * power;
            fact *= (double)(j + 1);
            power *= mu;
        }
    } else if (c->p.mode == PTAC_MODE_EXPONENTIAL) {
        double mu = py_exp(c->rate * t, raised);
        for (j = 0; j <= order; ++j) out[j] = py_powi(c->rate, j, raised) * mu;
    } else if (c->p.mode == PTAC_MODE_SUPER_EXPONENTIAL) {
        /* mu^(j) = P_j(g) mu with g = e^{ct}, P_0 = 1, P_{j+1}(g) = c g (P_j'(g) + P_j(g)) */
        double cr = c->rate, g = py_exp(cr * t, raised), mu = py_exp(g, raised);
        double poly[PTAC_CTRL_MU_ORDER + 2], summed[PTAC_CTRL_MU_ORDER + 2];
        int len = 1, i;
        poly[0] = 1.0;
        for (j = 0; j <= order; ++j) {
            double value = 0.0;
            for (i = len - 1; i >= 0; --i) value = value * g + poly[i];
            out[j] = value * mu;
            for (i = 0; i < len; ++i) /* deriv[i] = (i + 1) poly[i + 1]; summed = poly + deriv */
                summed[i] = poly[i] + (i < len - 1 ? (double)(i + 1) * poly[i + 1] : 0.0);
            poly[0] = 0.0;
            for (i = 0; i < len; ++i) poly[i + 1] = cr * summed[i];
            ++len;
        }
    } else { /* asymptotic */
        out[0] = 1.0;
        for (j = 1; j <= order; ++j) out[j] = 0.0;
    }
}

/* GainFunction.eps_point: eps^(0..order)(t) = (-lambda)^j eps0 exp(-lambda t). */
PTAC_STATIC void eps_point(const PtacCtrl *c, double t, int order, double *out, int *raised)
{
    double eps = c->p.eps0 * py_exp(-c->p.eps_decay * t, raised), lam = -c->p.eps_decay;
    int j;
    for (j = 0; j <= order; ++j) out[j] = py_powi(lam, j, raised) * eps;
}

/* ============================================================== the laws at one point */

/* law.PointOutput */
typedef struct {
    double u, ubar, gain, mu;
    double diag[PTAC_NDIAG];
    double est_dot[PTAC_NEST];
    int active;
    double psi, ff;
    double wsum; /* PointOutput.wsum: the staged law's regressor energy, 0 elsewhere */
} PtacPoint;

#if PTAC_FORM == PTAC_FORM_NORMAL
/* ---- normal_form.FilterCoefficients (Lemma [lemma-s]): the dict operations, order kept */

PTAC_STATIC int poly_find(const PtacPoly *p, const unsigned char *m)
{
    int i;
    for (i = 0; i < p->nterms; ++i)
        if (memcmp(p->exps[i], m, PTAC_FC_WIDTH) == 0) return i;
    return -1;
}

/* out[m] = out.get(m, 0.0) + v (a new key goes last, as in a dict) */
PTAC_STATIC void poly_accumulate(PtacPoly *out, const unsigned char *m, double v)
{
    int i = poly_find(out, m);
    if (i >= 0) {
        out->coeff[i] = out->coeff[i] + v;
    } else if (out->nterms < PTAC_FC_TERMS) { /* always: a homogeneous polynomial has <= p(n) terms */
        i = out->nterms++;
        memcpy(out->exps[i], m, PTAC_FC_WIDTH);
        out->coeff[i] = 0.0 + v;
    }
}

/* {m: c for m, c in p.items() if c != 0.0} */
PTAC_STATIC void poly_drop_zeros(PtacPoly *p)
{
    int i, k = 0;
    for (i = 0; i < p->nterms; ++i) {
        if (p->coeff[i] != 0.0) {
            if (k != i) {
                p->coeff[k] = p->coeff[i];
                memcpy(p->exps[k], p->exps[i], PTAC_FC_WIDTH);
            }
            ++k;
        }
    }
    for (i = k; i < p->nterms; ++i) { /* keep the unused slots zero (states compare bytewise) */
        p->coeff[i] = 0.0;
        memset(p->exps[i], 0, PTAC_FC_WIDTH);
    }
    p->nterms = k;
}

/* normal_form._add */
PTAC_STATIC void poly_add(PtacPoly *out, const PtacPoly *a, const PtacPoly *b)
{
    int i;
    *out = *a;
    for (i = 0; i < b->nterms; ++i) poly_accumulate(out, b->exps[i], b->coeff[i]);
    poly_drop_zeros(out);
}

/* normal_form._scale_mu: k mu p */
PTAC_STATIC void poly_scale_mu(PtacPoly *out, const PtacPoly *p, double k)
{
    int i;
    memset(out, 0, sizeof *out);
    for (i = 0; i < p->nterms; ++i) {
        memcpy(out->exps[i], p->exps[i], PTAC_FC_WIDTH);
        out->exps[i][0] = (unsigned char)(out->exps[i][0] + 1);
        out->coeff[i] = k * p->coeff[i];
    }
    out->nterms = p->nterms;
}

/* normal_form._ddt: d/dt p with d/dt mu^(j) = mu^(j+1) */
PTAC_STATIC void poly_ddt(PtacPoly *out, const PtacPoly *p)
{
    int i, j;
    memset(out, 0, sizeof *out);
    for (i = 0; i < p->nterms; ++i) {
        for (j = 0; j < PTAC_FC_WIDTH; ++j) {
            unsigned char m[PTAC_FC_WIDTH];
            int e = p->exps[i][j];
            if (e == 0 || j + 1 >= PTAC_FC_WIDTH) continue; /* (Python raises for the latter: never reached) */
            memcpy(m, p->exps[i], PTAC_FC_WIDTH);
            m[j] = (unsigned char)(m[j] - 1);
            m[j + 1] = (unsigned char)(m[j + 1] + 1);
            poly_accumulate(out, m, p->coeff[i] * (double)e);
        }
    }
    poly_drop_zeros(out);
}

/* FilterCoefficients.__init__: c^{(i+1)}_j = k_i mu c^{(i)}_j + d/dt c^{(i)}_j + c^{(i)}_{j-1} */
PTAC_STATIC void filter_build(PtacCtrl *c)
{
    PtacPoly coeffs[PTAC_N], next[PTAC_N], scaled, ddt, term;
    int i, j;
    memset(coeffs, 0, sizeof coeffs);
    coeffs[0].nterms = 1;
    coeffs[0].coeff[0] = 1.0;
    for (i = 1; i < PTAC_N; ++i) {
        for (j = 0; j < PTAC_N; ++j) {
            poly_scale_mu(&scaled, &coeffs[j], c->p.k[i - 1]);
            poly_ddt(&ddt, &coeffs[j]);
            poly_add(&term, &scaled, &ddt);
            if (j > 0) poly_add(&next[j], &term, &coeffs[j - 1]);
            else next[j] = term;
        }
        for (j = 0; j < PTAC_N; ++j) coeffs[j] = next[j];
    }
    for (j = 0; j < PTAC_N; ++j) {
        c->fc_c[j] = coeffs[j];
        poly_ddt(&c->fc_cdot[j], &coeffs[j]);
    }
}

/* FilterCoefficients._eval_point */
PTAC_STATIC double poly_eval(const PtacPoly *p, const double *mu, int *raised)
{
    double out = 0.0;
    int i, j;
    for (i = 0; i < p->nterms; ++i) {
        double term = p->coeff[i];
        for (j = 0; j < PTAC_FC_WIDTH; ++j)
            if (p->exps[i][j]) term *= py_powi(j <= PTAC_CTRL_MU_ORDER ? mu[j] : NAN, p->exps[i][j], raised);
        out += term;
    }
    return out;
}
#endif /* PTAC_FORM_NORMAL */

#if PTAC_STEP_AWARE
/* The generated regressors phi[i][a] = phi_{i+1,a+1}(x), raising as regressors_point would. */
static void regressors(const double *x, double phi[PTAC_N][PTAC_Q], int *raised)
{
    LawFlags saved;
    law_flags_begin(&saved);
    ptac_law_regressors(x, phi);
    law_flags_end(&saved, raised);
}
#endif

/* The form's _evaluate_point: (ubar, gain, diag, theta_hat_dot, delta_hat_dot, psi, ff). */
static void form_point(const PtacCtrl *c, const double *x, const double *theta_hat, double delta_hat,
                       const double *mu, const double *eps, PtacPoint *o, int *raised)
{
#if PTAC_FORM == PTAC_FORM_NORMAL
    /* NormalFormLaw._evaluate_point: Theorem 2, [u-normal], [update-normal] */
    double cj[PTAC_N], cdot[PTAC_N], phi_all[PTAC_N][PTAC_Q];
    const double *phi;
    double s = 0.0, psi0a = 0.0, psi0b = 0.0, ff = 0.0, pth = 0.0, psi, e, n_phi, gain;
    int j, a, b;
    for (j = 0; j < PTAC_N; ++j) cj[j] = poly_eval(&c->fc_c[j], mu, raised);
    for (j = 0; j < PTAC_N; ++j) cdot[j] = poly_eval(&c->fc_cdot[j], mu, raised);
    for (j = 0; j < PTAC_N; ++j) s += cj[j] * x[j];
    for (j = 0; j < PTAC_N; ++j) psi0a += cdot[j] * x[j];
    for (j = 0; j < PTAC_N - 1; ++j) psi0b += cj[j] * x[j + 1];
    regressors(x, phi_all, raised);
    phi = phi_all[PTAC_N - 1];
    for (a = 0; a < PTAC_Q; ++a) ff += phi[a] * phi[a];
    for (a = 0; a < PTAC_Q; ++a) pth += phi[a] * theta_hat[a];
    psi = (psi0a + psi0b) + pth;
    e = eps[0];
    n_phi = py_sqrt(s * s * ff + e * e, raised);
    gain = c->p.k[PTAC_N - 1] * mu[0] + py_div(delta_hat * ff, n_phi, raised)
         + py_div(psi * psi, py_sqrt(s * s * psi * psi + e * e, raised), raised);
    o->ubar = -gain * s;
    o->gain = gain;
    o->diag[0] = s;
    for (a = 0; a < PTAC_Q; ++a) {
        double row = 0.0;
        for (b = 0; b < PTAC_Q; ++b) row += c->Gamma[a][b] * phi[b];
        o->est_dot[a] = row * s;
    }
    o->est_dot[PTAC_Q] = py_div(c->p.gamma_delta * s * s * ff, n_phi, raised);
    o->psi = psi;
    o->ff = ff;
    o->wsum = 0.0; /* Theorem 2: s does not depend on the estimates */
#elif PTAC_FORM == PTAC_FORM_LINEAR
    /* LinearFeedbackLaw._evaluate_point: u = -rho_hat0 K x (no adaptation) */
    double v = 0.0;
    int j;
    (void)theta_hat; (void)delta_hat; (void)mu; (void)eps; (void)raised;
    for (j = 0; j < PTAC_N; ++j) v += c->p.k[j] * x[j];
    o->ubar = -v;
    o->gain = c->k_norm;
    o->diag[0] = v;
    for (j = 0; j < PTAC_Q; ++j) o->est_dot[j] = 0.0;
    o->est_dot[PTAC_Q] = 0.0;
    o->psi = NAN;
    o->ff = NAN;
    o->wsum = 0.0;
#else
    /* StrictFeedbackLaw._evaluate_point (Theorem 1, TABLE I: [alpha-i], [Psi], [K], [d_theta],
     * [update law of delta]; HuaLaw the same, its reduction): the generated evaluate_point, with
     * Gamma as the full q x q matrix. */
    double ubar, gain, delta_dot, psi, wnwn, wsum = 0.0;
    LawFlags saved;
    law_flags_begin(&saved);
#if PTAC_HAS_STAGED
    if (c->staged) /* StagedStrictFeedbackLaw._evaluate_point: evaluate_point_staged */
        ptac_law_evaluate_staged(x, theta_hat, delta_hat, mu, eps, c->p.k, (const double (*)[PTAC_Q])c->Gamma,
                                 c->p.gamma_delta, c->stage_c, o->diag, &ubar, &gain, o->est_dot, &delta_dot, &psi,
                                 &wnwn, &wsum);
    else
#endif
        ptac_law_evaluate(x, theta_hat, delta_hat, mu, eps, c->p.k, (const double (*)[PTAC_Q])c->Gamma,
                          c->p.gamma_delta, o->diag, &ubar, &gain, o->est_dot, &delta_dot, &psi, &wnwn);
    law_flags_end(&saved, raised);
    o->wsum = wsum;
    o->ubar = ubar;
    o->gain = gain;
    o->est_dot[PTAC_Q] = delta_dot;
    o->psi = psi;
    o->ff = wnwn;
#endif
}

/* AdaptiveLaw.evaluate_point: u = rho_hat ubar and [theta_hat', delta_hat', rho_hat'] at
 * (t, x, est), with rho_hat' = -gamma_rho sgn(b) e ubar ([d_rho], [update-normal]); off
 * (zeros) from the horizon on (the non-stop implementation, [new controller]). Where the
 * Python float path raises, the values are the IEEE ones (the vector path's) and psi = ff = NaN. */
static void law_point(const PtacCtrl *c, double t, const double *x, const double *est, PtacPoint *o)
{
    double mu[PTAC_CTRL_MU_ORDER + 1], eps[PTAC_CTRL_MU_ORDER + 1];
    int raised = 0;
    if (!(t < horizon(c))) {
        memset(o, 0, sizeof *o);
        o->active = 0;
        o->psi = NAN;
        o->ff = NAN;
        return;
    }
    mu_point(c, t, PTAC_CTRL_MU_ORDER, mu, &raised);
    eps_point(c, t, PTAC_CTRL_MU_ORDER, eps, &raised);
    form_point(c, x, est, est[PTAC_Q], mu, eps, o, &raised);
    o->est_dot[PTAC_Q + 1] = -c->p.gamma_rho * (double)c->p.b_sign * o->diag[PTAC_NDIAG - 1] * o->ubar;
    o->u = est[PTAC_Q + 1] * o->ubar;
    o->mu = mu[0];
    o->active = 1;
    if (raised) { /* the vector path's PointOutput has no damping factors (nor wsum) */
        o->psi = NAN;
        o->ff = NAN;
        o->wsum = 0.0;
    }
}

#if PTAC_STEP_AWARE
/* drift_point: xdot of the design model with u = 0 and theta = theta_hat (the nominal chain).
 * NormalFormLaw: [x_2..x_n, phi_n' theta_hat]; StrictFeedbackLaw: [phi_i' theta_hat + x_{i+1}]. */
static void drift_point(const double *x, const double *theta_hat, double *d, int *raised)
{
    double phi[PTAC_N][PTAC_Q];
    int i, a;
    regressors(x, phi, raised);
#if PTAC_FORM == PTAC_FORM_NORMAL
    for (i = 0; i < PTAC_N - 1; ++i) d[i] = x[i + 1];
    d[PTAC_N - 1] = 0.0;
    for (a = 0; a < PTAC_Q; ++a) d[PTAC_N - 1] += phi[PTAC_N - 1][a] * theta_hat[a];
#else
    for (i = 0; i < PTAC_N; ++i) {
        double sum = 0.0;
        for (a = 0; a < PTAC_Q; ++a) sum += phi[i][a] * theta_hat[a];
        d[i] = sum + (i < PTAC_N - 1 ? x[i + 1] : 0.0);
    }
#endif
}
#endif

/* ============================================================== stepping */

/* A right-hand side for rk4: dy = f(s, y); *raised set where the Python f would raise. */
typedef void (*PtacRhs)(const PtacCtrl *c, const void *ctx, double s, const double *y, double *dy, int *raised);

/* stepping._rk4: classical RK4, m equal sub-steps from a counter (s = s0 + j ds). */
PTAC_STATIC void rk4(PtacRhs f, const PtacCtrl *c, const void *ctx, double s0, double s1, double *y, int dim,
                long long m, int *raised)
{
    double ds = (s1 - s0) / (double)m, half = 0.5 * ds, sixth = ds / 6.0;
    double k1[PTAC_DIM_MAX], k2[PTAC_DIM_MAX], k3[PTAC_DIM_MAX], k4[PTAC_DIM_MAX], tmp[PTAC_DIM_MAX];
    long long j;
    int i;
    for (j = 0; j < m; ++j) {
        double s = s0 + (double)j * ds;
        f(c, ctx, s, y, k1, raised);
        for (i = 0; i < dim; ++i) tmp[i] = y[i] + half * k1[i];
        f(c, ctx, s + half, tmp, k2, raised);
        for (i = 0; i < dim; ++i) tmp[i] = y[i] + half * k2[i];
        f(c, ctx, s + half, tmp, k3, raised);
        for (i = 0; i < dim; ++i) tmp[i] = y[i] + ds * k3[i];
        f(c, ctx, s + ds, tmp, k4, raised);
        for (i = 0; i < dim; ++i) y[i] = y[i] + sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
}

/* estimator_step's x_at and f */
typedef struct {
    const double *x;     /* held x, or the segment's start */
    double dx[PTAC_N];   /* x_end - x */
    int has_end;
    double t_start, h, T;
} PtacEstCtx;

static void est_x_at(const PtacEstCtx *e, double s, double *xs)
{
    int i;
    if (!e->has_end) {
        copy(xs, e->x, PTAC_N);
        return;
    }
    {
        double frac = (s - e->t_start) / e->h;
        for (i = 0; i < PTAC_N; ++i) xs[i] = e->x[i] + frac * e->dx[i];
    }
}

/* f(s, y) = evaluate_point(s, x_at(s), y).est_dot (t grid) */
static void est_rhs_t(const PtacCtrl *c, const void *ctx, double s, const double *y, double *dy, int *raised)
{
    const PtacEstCtx *e = (const PtacEstCtx *)ctx;
    double xs[PTAC_N];
    PtacPoint o;
    (void)raised;
    est_x_at(e, s, xs);
    law_point(c, s, xs, y, &o);
    copy(dy, o.est_dot, PTAC_NEST);
}

/* f(tau, y) = (T - t) est_dot at t = T (1 - e^{-tau}) (tau grid) */
static void est_rhs_tau(const PtacCtrl *c, const void *ctx, double tau, const double *y, double *dy, int *raised)
{
    const PtacEstCtx *e = (const PtacEstCtx *)ctx;
    double scale = e->T * exp(-tau); /* dt/dtau = T - t */
    double s = -e->T * expm1(-tau);
    double xs[PTAC_N];
    PtacPoint o;
    int i;
    (void)raised;
    est_x_at(e, s, xs);
    law_point(c, s, xs, y, &o);
    for (i = 0; i < PTAC_NEST; ++i) dy[i] = scale * o.est_dot[i];
}

/* max(substeps, math.ceil(v)); -1 where math.ceil raises (v = inf: OverflowError; v = NaN, a
 * ValueError, cannot follow from the checked parameters). Beyond 9e18 sub-steps Python loops
 * on as well. */
PTAC_STATIC long long substep_count(int substeps, double v)
{
    double m = ceil(v);
    if (isinf(m)) return -1;
    if (!(m <= 9.0e18)) return substeps;
    return m > (double)substeps ? (long long)m : (long long)substeps;
}

/* stepping.estimator_step: [theta_hat, delta_hat, rho_hat] over [t, t + h] with x held (or,
 * with x_end, on the straight line to it); RK4 on a counter-based sub-grid, uniform in
 * tau = ln T - ln(T - t) for the prescribed-time mode (dtau_sub), in t otherwise (h_sub); a
 * step that reaches T integrates up to tau + TAU_CAP. est is updated in place. */
PTAC_STATIC int estimator_step(const PtacCtrl *c, double t, double h, const double *x, double *est, int substeps,
                          double dtau_sub, double h_sub, const double *x_end)
{
    PtacEstCtx e;
    long long m;
    int raised = 0, i;
    e.x = x;
    e.has_end = x_end != NULL;
    e.t_start = t;
    e.h = h;
    e.T = c->p.T;
    if (x_end)
        for (i = 0; i < PTAC_N; ++i) e.dx[i] = x_end[i] - x[i];
    if (h <= 0) return PY_OK;
    if (is_prescribed(c)) {
        double T = c->p.T, tau0, tau1, remaining;
        if (t >= T) return PY_OK;
        tau0 = t > 0 ? -log1p(-t / T) : 0.0;
        remaining = T - t;
        tau1 = tau0 + (t + h >= T ? PTAC_TAU_CAP : -log1p(-h / remaining));
        m = substep_count(substeps, (tau1 - tau0) / dtau_sub);
        if (m < 0) return PY_CEIL_INF;
        if (law_raises(c, t)) return PY_POW_OVERFLOW; /* at the first sub-step (t < T) */
        rk4(est_rhs_tau, c, &e, tau0, tau1, est, PTAC_NEST, m, &raised);
        return PY_OK;
    }
    m = substep_count(substeps, h / h_sub);
    if (m < 0) return PY_CEIL_INF;
    if (law_raises(c, t)) return PY_POW_OVERFLOW;
    rk4(est_rhs_t, c, &e, t, t + h, est, PTAC_NEST, m, &raised);
    return PY_OK;
}

/* stepping.estimator_increment: [theta_hat, delta_hat, rho_hat] at t + h, the step-aware
 * discretisation's update over an elapsed step: the update laws' rates at the step-start
 * estimates est and x held, composite Simpson's rule on estimator_step's sub-grid (nodes
 * j = 0..2m, weights 1, 4, 2, ..., 4, 1 times ds/6), the theta_hat and delta_hat increments
 * divided by 1 + nu span ||Gamma||_inf W and 1 + nu span gamma_delta W (W = wsum at the last
 * node, span = min(h, T - t) in the prescribed-time mode, nu = adapt_norm). est in place (rho_hat
 * not projected). */
PTAC_STATIC int estimator_increment(const PtacCtrl *c, double t, double h, const double *x, double *est, int substeps,
                               double adapt_norm)
{
    double y0[PTAC_NEST], acc[PTAC_NEST], d[PTAC_NEST], s0, s1, ds, sixth, wsum = 0.0, T = c->p.T;
    const int prescribed = is_prescribed(c);
    PtacPoint o;
    long long m, j;
    int i;
    copy(y0, est, PTAC_NEST);
    if (!(h > 0)) return PY_OK;
    if (prescribed) {
        double tau0, tau1;
        if (t >= T) return PY_OK;
        tau0 = t > 0 ? -log1p(-t / T) : 0.0;
        tau1 = tau0 + (t + h >= T ? PTAC_TAU_CAP : -log1p(-h / (T - t)));
        m = substep_count(substeps, (tau1 - tau0) / 0.02);
        s0 = tau0;
        s1 = tau1;
    } else {
        m = substep_count(substeps, h / PTAC_H_SUB);
        s0 = t;
        s1 = t + h;
    }
    if (m < 0) return PY_CEIL_INF;
    if (law_raises(c, t)) return PY_POW_OVERFLOW; /* at the first node (t < T) */
    ds = (s1 - s0) / (double)m;
    for (i = 0; i < PTAC_NEST; ++i) acc[i] = 0.0;
    for (j = 0; j <= 2 * m; ++j) {
        const double weight = (j == 0 || j == 2 * m) ? 1.0 : (j % 2 ? 4.0 : 2.0);
        const double node = j < 2 * m ? s0 + ((double)j * 0.5) * ds : s1;
        double scale = 1.0, s = node;
        if (prescribed) { /* clock.dt_dtau, clock.time_of */
            scale = T * exp(-node);
            s = -T * expm1(-node);
        }
        law_point(c, s, x, y0, &o);
        for (i = 0; i < PTAC_NEST; ++i) acc[i] = acc[i] + weight * scale * o.est_dot[i];
        wsum = o.wsum;
    }
    sixth = ds / 6.0;
    for (i = 0; i < PTAC_NEST; ++i) d[i] = sixth * acc[i];
    if (adapt_norm > 0 && wsum > 0) {
        const double span = prescribed ? py_min(h, T - t) : h;
        const double nt = 1.0 + adapt_norm * span * c->gamma_norm * wsum;
        for (i = 0; i < PTAC_Q; ++i) d[i] = d[i] / nt;
        d[PTAC_Q] = d[PTAC_Q] / (1.0 + adapt_norm * span * c->p.gamma_delta * wsum);
    }
    for (i = 0; i < PTAC_NEST; ++i) est[i] = y0[i] + d[i];
    return PY_OK;
}

/* stepping.recommended_step: h_next = min(h_max, (T - t)(1 - e^{-dtau}), c/(b_lower |rho_hat| K)). */
PTAC_STATIC double recommended_step(const PtacCtrl *c, double t, double gain_value, double rho_hat)
{
    double h = c->p.h_max, loop;
    if (is_prescribed(c)) {
        if (t >= c->p.T) return c->p.h_max;
        h = py_min(h, (c->p.T - t) * -expm1(-c->p.dtau));
    }
    loop = gain_value * fabs(rho_hat) * c->p.b_lower;
    if (loop > 0 && isfinite(loop)) h = py_min(h, c->p.gain_factor / loop);
    return h;
}

/* stepping.fixed_step_guard_trips: the last two steps equal and a further one would be more
 * than dtau_limit in tau. */
PTAC_STATIC int fixed_step_guard_trips(double t, double T, int has_last, double h_last, int has_prev, double h_prev,
                                  double dtau_limit)
{
    if (!has_last || !has_prev || !(t < T) || h_last <= 0) return 0;
    if (fabs(h_last - h_prev) > 1e-9 * py_max(h_last, h_prev)) return 0;
    return h_last > (T - t) * -expm1(-dtau_limit);
}

/* ============================================================== sampled.SampledController */

static void push_warning(PtacCtrl *c, const char *text)
{
    if (c->n_warnings >= PTAC_CTRL_MAX_WARNINGS) return; /* never: n + 4 is the most there can be */
    ptac_msg(c->warnings[c->n_warnings], PTAC_CTRL_WARNING_LEN, "%s", text);
    ++c->n_warnings;
}

/* SampledController.law_on */
static int law_on(const PtacCtrl *c) { return !c->has_guard && c->time < horizon(c); }

/* SampledController._project: rho_hat onto [rho_hat0, rho_max] (b > 0) or [-rho_max, rho_hat0]. */
PTAC_STATIC void project(const PtacCtrl *c, double *est)
{
    double rho0 = c->p.rho_hat0, top = c->p.rho_max;
    double lo = c->p.b_sign > 0 ? rho0 : -top, hi = c->p.b_sign > 0 ? top : rho0;
    est[PTAC_NEST - 1] = py_min(py_max(est[PTAC_NEST - 1], lo), hi);
}

/* SampledController._x_at: x at t on the segment from the anchor sample to the current one. */
PTAC_STATIC void x_at(const PtacCtrl *c, double t, double t_a, const double *x_a, double *out)
{
    int i;
    if (t >= c->time) {
        copy(out, c->x, PTAC_N);
        return;
    }
    {
        double frac = (t - t_a) / (c->time - t_a);
        for (i = 0; i < PTAC_N; ++i) out[i] = x_a[i] + frac * (c->x[i] - x_a[i]);
    }
}

/* SampledController._current_estimates: the implicit law integrates the elapsed step from the
 * anchor to now (up to the guard's time) with x held at the later sample, then projects. */
static int current_estimates(const PtacCtrl *c, double *est)
{
    double h, end, xe[PTAC_N];
    int exc;
    copy(est, c->est, PTAC_NEST);
    if (c->p.discretisation != PTAC_DISC_IMPLICIT || !c->has_anchor) return PY_OK;
    h = c->time - c->anchor_t;
    if (h <= 0) return PY_OK;
    end = c->has_guard ? py_min(c->time, c->guard_t) : c->time;
    if (end <= c->anchor_t) return PY_OK;
    x_at(c, end, c->anchor_t, c->anchor_x, xe);
    exc = estimator_increment(c, c->anchor_t, end - c->anchor_t, xe, est, c->p.substeps, c->p.adapt_norm);
    if (exc) return exc;
    project(c, est);
    return PY_OK;
}

#if PTAC_STEP_AWARE
/* SampledController.predicted_step: the step the importer is expected to take next. */
PTAC_STATIC double predicted_step(const PtacCtrl *c, double h_next, int *raised)
{
    double t = c->time, T = c->p.T, h;
    int prescribed = is_prescribed(c);
    if (c->has_known) {
        h = c->known_step;
    } else if (c->followed) {
        h = h_next;
    } else if (!c->has_h_last) {
        h = c->p.h_max;
        if (prescribed) h = py_min(h, (T - t) * -py_expm1(-c->p.dtau, raised));
    } else if (c->has_h_prev && fabs(c->h_last - c->h_prev) <= 1e-9 * py_max(c->h_last, c->h_prev)) {
        h = c->h_last;
    } else if (prescribed && 0 < c->h_last && c->h_last < T - (t - c->h_last)) {
        double dtau_last = -py_log1p(py_div(-c->h_last, T - (t - c->h_last), raised), raised);
        h = (T - t) * -py_expm1(-dtau_last, raised);
    } else {
        h = c->h_last;
    }
    if (prescribed) h = py_min(h, (T - t) * -py_expm1(-PTAC_TAU_CAP, raised));
    return h;
}

/* _chain_end's f: autonomous, theta_hat frozen, b u held */
typedef struct {
    const double *theta_hat;
    double bu;
} PtacChainCtx;

static void chain_rhs(const PtacCtrl *c, const void *ctx, double s, const double *y, double *dy, int *raised)
{
    const PtacChainCtx *k = (const PtacChainCtx *)ctx;
    (void)c; (void)s;
    drift_point(y, k->theta_hat, dy, raised);
    dy[PTAC_N - 1] += k->bu;
}

/* implicit.chain_state: x at the end of a step h on the nominal chain from x0 with b u = bu
 * held (RK4, chain_substeps), into y. */
static void chain_state(const PtacCtrl *c, double h, const double *x0, const double *theta_hat, double bu, double *y,
                        int *raised)
{
    PtacChainCtx k;
    k.theta_hat = theta_hat;
    k.bu = bu;
    copy(y, x0, PTAC_N);
    rk4(chain_rhs, c, &k, 0.0, h, y, PTAC_N, c->p.chain_substeps, raised);
}

/* implicit.chain_end: e at t + h on the nominal chain from the current x with b u = bu held,
 * with the estimates est. */
static double chain_end(const PtacCtrl *c, double t, double h, const double *est, double bu, int *raised)
{
    PtacPoint o;
    double y[PTAC_N];
    chain_state(c, h, c->x, est, bu, y, raised);
    law_point(c, t + h, y, est, &o);
    return o.diag[PTAC_NDIAG - 1];
}

/* implicit._damping: D(e) = psi^2 e/sqrt(psi^2 e^2 + eps^2) + delta_hat F e/sqrt(F e^2 + eps^2), D'(e). */
PTAC_STATIC void damping(double e, double psi, double ff, double delta_hat, double eps, double *d, double *dd,
                    int *raised)
{
    double e2 = eps * eps, a2 = psi * psi, b = delta_hat * ff;
    double na = py_sqrt(a2 * e * e + e2, raised), nb = py_sqrt(ff * e * e + e2, raised);
    *d = py_div(a2 * e, na, raised) + py_div(b * e, nb, raised);
    *dd = py_div(a2 * e2, py_powi(na, 3, raised), raised) + py_div(b * e2, py_powi(nb, 3, raised), raised);
}

/* implicit.implicit_control: solve e+ (1 + g rho_hat k_mu) + g rho_hat D(e+) = w by Newton's
 * method kept inside the bracket [0, w/(1 + g rho_hat k_mu)] (bisection where a Newton step
 * leaves it), cap the removed share of w at reach; u = (e+ - w)/g. */
PTAC_STATIC double implicit_control(double w, double g, double rho_hat, double k_mu, double psi, double ff,
                               double delta_hat, double eps, double reach, int *raised)
{
    double G = g * rho_hat, a = 1.0 + G * k_mu, lo, hi, e;
    int it;
    if (w >= 0) {
        lo = 0.0;
        hi = py_div(w, a, raised);
    } else {
        lo = py_div(w, a, raised);
        hi = 0.0;
    }
    e = py_div(w, a, raised);
    if (*raised) return NAN;
    for (it = 0; it < 60; ++it) {
        double d, dd, f, step, next;
        damping(e, psi, ff, delta_hat, eps, &d, &dd, raised);
        if (*raised) return NAN;
        f = a * e + G * d - w;
        if (f > 0) hi = e;
        else if (f < 0) lo = e;
        else break;
        step = py_div(f, a + G * dd, raised);
        if (*raised) return NAN;
        next = e - step;
        if (!(lo < next && next < hi)) next = 0.5 * (lo + hi);
        if (fabs(next - e) <= 1e-15 * py_max(fabs(e), 1e-300)
            || hi - lo <= 1e-15 * py_max(py_max(fabs(lo), fabs(hi)), 1e-300)) {
            e = next;
            break;
        }
        e = next;
    }
    if (reach < 1.0 && fabs(w - e) > reach * fabs(w)) e = (1.0 - reach) * w; /* never remove more than reach of w */
    return py_div(e - w, g, raised);
}
#endif

#if PTAC_STEP_AWARE
/* SampledController._gain_measurement: r = |b|/b_lower measured over the step just completed,
 * r = (e - w)/(g u) with [t_end, w, g u] its prediction (gain_pred) and e the driven coordinate
 * at the new sample, evaluated with the estimates the prediction used (the anchor's, c->est).
 * 1 and *m, or 0 (None): no prediction, one ending elsewhere (exact float equality), a control
 * that moved the end value by less than GAIN_DOMINANCE |w|, a non-finite r, or where Python
 * raises (evaluate_point raises out only where law_raises; the point path's own raising falls
 * back to the IEEE values of the vector path, as law_point computes them). */
PTAC_STATIC int gain_measurement(const PtacCtrl *c, double *m)
{
    PtacPoint o;
    double w, gu, e, r;
    if (!c->has_gain_pred || c->gain_pred[0] != c->time) return 0;
    w = c->gain_pred[1];
    gu = c->gain_pred[2];
    if (gu == 0.0 || !(fabs(gu) >= PTAC_GAIN_DOMINANCE * fabs(w))) return 0;
    if (law_raises(c, c->time)) return 0;
    law_point(c, c->time, c->x, c->est, &o);
    e = o.diag[PTAC_NDIAG - 1];
    r = (e - w) / gu;
    if (!isfinite(r)) return 0;
    *m = r;
    return 1;
}

/* SampledController.gain_interval: [r_lo, r_hi] of r = |b|/b_lower for the coming step's reach:
 * the prior [1, b_ratio], its lower end raised to min/(1 + GAIN_MARGIN) (clamped into
 * [1, b_ratio]) when the last two measurements (gain_meas and m, now) both exist, agree to
 * GAIN_AGREEMENT and lie in [1/(1 + GAIN_AGREEMENT), b_ratio (1 + GAIN_AGREEMENT)]. */
PTAC_STATIC void gain_interval(const PtacCtrl *c, int has_m, double m, double *r_lo, double *r_hi)
{
    double rb = c->b_ratio, m0 = c->gain_meas, tol = PTAC_GAIN_AGREEMENT, a, b;
    *r_lo = 1.0;
    *r_hi = rb;
    if (!has_m || !c->has_gain_meas) return;
    a = py_min(m0, m);
    b = py_max(m0, m);
    if (!(b - a <= tol * a && a * (1.0 + tol) >= 1.0 && b <= rb * (1.0 + tol))) return;
    *r_lo = py_min(py_max(a / (1.0 + PTAC_GAIN_MARGIN), 1.0), rb);
}
#endif

/* (u, w, g) of a step-aware model (implicit.step_aware_u's result; has = 0: None) */
typedef struct {
    int has;
    double u, w, g;
} PtacModel;

#if PTAC_STEP_AWARE
/* step_aware_u's outcomes: its (u, w, g); None (the emulated u stands); or Python raises out of it */
#define SA_MODEL 0
#define SA_NONE 1
#define SA_RAISED 2

/* implicit.step_aware_u: u of the step-aware law for a step h from the sample (c->time, c->x),
 * with its model's w and g: e+ = w + g u predicted on the nominal chain, u from the law's decay at
 * the step's end (backward Euler) with mu averaged over the step (prescribed: k_mu = k_n dtau/h),
 * at most the fraction reach of w removed. SA_NONE where the chain's prediction raised or is not
 * finite, or u is not finite; SA_RAISED where Python raises out of it (mu-bar, eps at t + h,
 * implicit_control). */
static int step_aware_u(const PtacCtrl *c, double h, const PtacPoint *out, const double *est, double reach,
                        PtacModel *model)
{
    double t = c->time, k_mu, eps, bu, w, g, u_probe, u;
    double mu1[1], eps1[1];
    const double delta_hat = est[PTAC_Q], rho_hat = est[PTAC_Q + 1];
    int raised = 0;
    model->has = 0;
    if (is_prescribed(c)) {
        k_mu = py_div(c->p.k[PTAC_N - 1] * -py_log1p(py_div(-h, c->p.T - t, &raised), &raised), h, &raised);
    } else {
        mu_point(c, t + h, 0, mu1, &raised);
        k_mu = c->p.k[PTAC_N - 1] * mu1[0];
    }
    eps_point(c, t + h, 0, eps1, &raised);
    eps = eps1[0];
    if (raised) return SA_RAISED;
    bu = c->p.b_lower * (double)c->p.b_sign;
    w = chain_end(c, t, h, est, 0.0, &raised);
    u_probe = out->u != 0.0 ? out->u : 1.0;
    g = py_div(chain_end(c, t, h, est, bu * u_probe, &raised) - w, u_probe, &raised);
    if (raised) return SA_NONE;
    if (!isfinite(w)) return SA_NONE;
    if (!isfinite(g) || g * (double)c->p.b_sign <= 0) g = h * bu;
    u = implicit_control(w, g, rho_hat, k_mu, out->psi, out->ff, delta_hat, eps, reach, &raised);
    if (raised) return SA_RAISED;
    if (!isfinite(u)) return SA_NONE;
    model->has = 1;
    model->u = u;
    model->w = w;
    model->g = g;
    return SA_MODEL;
}

/* contraction's end(x0, v): e at t + h on the chain from x0 with b u = bu v held, in the next
 * sample's coordinates: the estimates the elapsed step would give at the chain's end state y
 * where e depends on them (strict feedback: SampledController._hint's estimates_at, projected),
 * else est. */
static double contraction_end(const PtacCtrl *c, double t, double h, const double *x0, const double *est, double bu,
                              int *raised)
{
    double y[PTAC_N], e1[PTAC_NEST];
    PtacPoint o;
    chain_state(c, h, x0, est, bu, y, raised);
    copy(e1, est, PTAC_NEST);
#if PTAC_FORM == PTAC_FORM_STRICT_FEEDBACK /* AdaptiveLaw.estimates_enter_e */
    if (estimator_increment(c, t, h, y, e1, c->p.substeps, c->p.adapt_norm) != PY_OK) *raised = 1;
    project(c, e1);
#endif
    law_point(c, t + h, y, e1, &o);
    return o.diag[PTAC_NDIAG - 1];
}

/* implicit.contraction: m(h) = |A| max_r |1 - r c| of a step h with u held, A = dw/dx_n (a
 * forward difference on the chain), c = (w - e+(u))/w the fraction of w the law removes, r in
 * [1, b_ratio]; inf where a prediction is not finite. *raised where Python raises out of it. */
static double contraction(const PtacCtrl *c, double h, const double *est, double u, double e0, int *raised)
{
    const double t = c->time, bu = c->p.b_lower * (double)c->p.b_sign;
    double w, d, xp[PTAC_N], growth, cf, m;
    w = contraction_end(c, t, h, c->x, est, bu * 0.0, raised);
    d = 1e-6 * py_max(py_max(fabs(c->x[PTAC_N - 1]), fabs(e0)), 1e-12);
    copy(xp, c->x, PTAC_N);
    xp[PTAC_N - 1] += d;
    growth = fabs((contraction_end(c, t, h, xp, est, bu * 0.0, raised) - w) / d);
    if (w == 0.0) return isfinite(growth) ? growth : HUGE_VAL;
    cf = (w - contraction_end(c, t, h, c->x, est, bu * u, raised)) / w;
    m = growth * py_max(fabs(1.0 - cf), fabs(1.0 - c->b_ratio * cf));
    return isfinite(m) ? m : HUGE_VAL;
}

/* contraction_hint's candidate(h): (m_h, model), (inf, None) where Python raises. */
static double hint_candidate(const PtacCtrl *c, double h, const PtacPoint *out, const double *est, double reach,
                             PtacModel *model)
{
    double u, m;
    int raised = 0;
    if (step_aware_u(c, h, out, est, reach, model) == SA_RAISED) {
        model->has = 0;
        return HUGE_VAL;
    }
    u = model->has ? model->u : out->u;
    m = contraction(c, h, est, u, out->diag[PTAC_NDIAG - 1], &raised);
    if (raised) {
        model->has = 0;
        return HUGE_VAL;
    }
    return m;
}

/* implicit.contraction_hint through SampledController._hint: h_next of the step-aware law, the
 * longest h_j = base 2^-j (j <= hint_levels) whose predicted one-step contraction m_j <= 1, or
 * m_j <= HINT_GROWTH and m_j <= (1 + HINT_SLACK) m_{j+1}^2; base = min(h_max, tau step) in the
 * prescribed-time mode (h_max otherwise). model: step_aware_u's for it with the prior gain
 * interval [1, b_ratio]. */
static double contraction_hint(const PtacCtrl *c, const PtacPoint *out, const double *est, PtacModel *model)
{
    const double reach = 2.0 / (1.0 + c->b_ratio);
    double h = c->p.h_max, m, m_half;
    PtacModel half;
    int level;
    if (is_prescribed(c)) h = py_min(h, (c->p.T - c->time) * -expm1(-c->p.dtau));
    m = hint_candidate(c, h, out, est, reach, model);
    for (level = 0; level < c->p.hint_levels; ++level) {
        if (m <= 1.0) return h;
        m_half = hint_candidate(c, 0.5 * h, out, est, reach, &half);
        if (m <= PTAC_HINT_GROWTH && m <= (1.0 + PTAC_HINT_SLACK) * m_half * m_half) return h;
        h = 0.5 * h;
        m = m_half;
        *model = half;
    }
    return h;
}
#endif

/* SampledController._implicit_u: the step-aware u (step_aware_u) over the predicted step, the
 * reach 2/(r_lo + r_hi) of the gain interval (m: this sample's measurement, has_m = 0: None); the
 * hint's model where the predicted step is the hint's h and the interval the prior. Whatever
 * Python raises in here (its except clause in _compute) gives the emulated u. Where the
 * step-aware u is used, c->step_model becomes (m, h, w, g u). */
static double implicit_u(PtacCtrl *c, const PtacPoint *out, const double *est, double h_next, int has_m, double m,
                         const PtacModel *hint)
{
#if PTAC_STEP_AWARE
    double h, r_lo, r_hi;
    PtacModel model;
    int raised = 0;
    if (!(isfinite(out->psi) && isfinite(out->ff) && isfinite(out->u))) return out->u;
    h = predicted_step(c, h_next, &raised);
    if (raised) return out->u;
    if (!(h > 0)) return out->u;
    /* the real input gain is r g with r = |b|/b_lower in [r_lo, r_hi]: the minimax cap */
    gain_interval(c, has_m, m, &r_lo, &r_hi);
    if (h_next == h && hint->has && r_lo == 1.0 && r_hi == c->b_ratio) {
        model = *hint;
    } else if (step_aware_u(c, h, out, est, 2.0 / (r_lo + r_hi), &model) == SA_RAISED) {
        return out->u;
    }
    if (!model.has) return out->u;
    c->step_model.has_h = 1;
    c->step_model.h = h;
    c->step_model.w = model.w;
    c->step_model.gu = model.g * model.u;
    return model.u;
#else
    (void)c; (void)est; (void)h_next; (void)has_m; (void)m; (void)hint;
    return out->u;
#endif
}

/* AdaptiveLaw.diagnostic_names[i] into buf */
static const char *diag_name(int i, char *buf, size_t len)
{
#if PTAC_FORM == PTAC_FORM_NORMAL
    (void)i;
    ptac_msg(buf, len, "s");
#elif PTAC_FORM == PTAC_FORM_LINEAR
    (void)i;
    ptac_msg(buf, len, "v");
#else
    ptac_msg(buf, len, "z%d", i + 1);
#endif
    return buf;
}

/* law.estimate_names(q)[i] into buf */
static const char *estimate_name(int i, char *buf, size_t len)
{
    if (i < PTAC_Q) ptac_msg(buf, len, "theta_hat_%d", i + 1);
    else ptac_msg(buf, len, "%s", i == PTAC_Q ? "delta_hat" : "rho_hat");
    return buf;
}

/* SampledController._refused: u = 0, h_next = h_max and the reason "at t = <t>: <why>"; mu, gain
 * and the diagnostics the law's at the sample (o, or zeros without it). */
static void refused(const PtacCtrl *c, PtacCtrlOut *res, const PtacPoint *o, const char *why)
{
    char rt[32];
    res->u = 0.0;
    res->mu = o ? o->mu : 0.0;
    res->gain = o ? o->gain : 0.0;
    if (o) copy(res->diag, o->diag, PTAC_NDIAG);
    res->h_next = c->p.h_max;
    ptac_msg(res->refusal, sizeof res->refusal, "at t = %s: %s", ptac_repr(c->time, rt), why);
}

/* SampledController._law_error: 0, or 1 with which part of the law at the sample is not finite
 * (the first stage that is not, the gain, u) in why. */
static int law_error(const PtacCtrl *c, const PtacPoint *o, char *why, size_t len)
{
    char name[16], rv[32], g[40];
    int i;
    for (i = 0; i < PTAC_NDIAG; ++i) {
        if (!isfinite(o->diag[i])) {
            double sq = 0.0;
            size_t used;
            int j;
            ptac_msg(why, len, "stage %d: %s = %s", i + 1, diag_name(i, name, sizeof name), ptac_repr(o->diag[i], rv));
            used = strlen(why);
            if (PTAC_NDIAG > 1 && i > 0)
                ptac_msg(why + used, len - used, " (the virtual control alpha%d is not finite)", i);
            for (j = 0; j < PTAC_N; ++j) sq += c->x[j] * c->x[j];
            used = strlen(why);
            ptac_msg(why + used, len - used, ", ||x|| = %s", ptac_fmt_g(sqrt(sq), 6, g));
            return 1;
        }
    }
    if (!isfinite(o->gain)) {
        ptac_msg(why, len, "stage %d: the gain K = %s is not finite", PTAC_NDIAG, ptac_repr(o->gain, rv));
        return 1;
    }
    if (!isfinite(o->u)) {
        ptac_msg(why, len, "u = rho_hat * ubar = %s is not finite", ptac_repr(o->u, rv));
        return 1;
    }
    return 0;
}

/* SampledController._compute (PY_* where Python raises out of it; res is then not its value) */
static int compute(PtacCtrl *c, PtacCtrlOut *res)
{
    PtacPoint o;
    double est[PTAC_NEST];
    char why[PTAC_REFUSAL_LEN];
    int i, exc;
    memset(&c->step_model, 0, sizeof c->step_model); /* _step_model = None */
    exc = current_estimates(c, est);
    copy(res->est, est, PTAC_NEST);
    res->u = res->mu = res->gain = 0.0;
    for (i = 0; i < PTAC_NDIAG; ++i) res->diag[i] = 0.0;
    res->h_next = c->p.h_max;
    memset(res->refusal, 0, sizeof res->refusal);
    if (exc) return exc;
    if (!law_on(c)) return PY_OK;
    if (!all_finite(est, PTAC_NEST)) { /* the estimators: theta_hat_1 = nan, ... over the elapsed step */
        char name[24], rv[32];
        size_t used;
        ptac_msg(why, sizeof why, "the estimators: ");
        for (i = 0; i < PTAC_NEST; ++i) {
            if (isfinite(est[i])) continue;
            used = strlen(why);
            ptac_msg(why + used, sizeof why - used, "%s%s = %s", used > 16 ? ", " : "",
                     estimate_name(i, name, sizeof name), ptac_repr(est[i], rv));
        }
        used = strlen(why);
        ptac_msg(why + used, sizeof why - used, " over the elapsed step");
        refused(c, res, NULL, why);
        return PY_OK;
    }
    if (law_raises(c, c->time)) return PY_POW_OVERFLOW;
    law_point(c, c->time, c->x, est, &o);
    if (!o.active) return PY_OK;
    if (law_error(c, &o, why, sizeof why)) {
        refused(c, res, &o, why);
        return PY_OK;
    }
    res->u = o.u;
    if (c->p.discretisation != PTAC_DISC_IMPLICIT) {
        res->h_next = recommended_step(c, c->time, o.gain, est[PTAC_NEST - 1]); /* SampledController._h_next */
    } else {
        PtacModel hint;
        double m = 0.0;
        int has_m = 0;
#if PTAC_STEP_AWARE
        res->h_next = contraction_hint(c, &o, est, &hint); /* SampledController._hint */
        has_m = gain_measurement(c, &m);
#else
        hint.has = 0;
#endif
        c->step_model.present = 1; /* (m, None, None, None) */
        c->step_model.has_m = has_m;
        c->step_model.m = m;
        res->u = implicit_u(c, &o, est, res->h_next, has_m, m, &hint);
        if (!isfinite(res->u)) {
            char rv[32];
            ptac_msg(why, sizeof why, "the chain prediction gives u = %s", ptac_repr(res->u, rv));
            refused(c, res, &o, why);
            return PY_OK;
        }
    }
    res->mu = o.mu;
    res->gain = o.gain;
    copy(res->diag, o.diag, PTAC_NDIAG);
    return PY_OK;
}

/* sampled._tau_schedule_limit */
PTAC_STATIC double tau_schedule_limit(double dtau)
{
    return dtau < log(2.0) ? -log(2.0 - exp(dtau)) : HUGE_VAL;
}

/* SampledController.x_error */
int ptac_ctrl_x_error(const PtacCtrl *c, char *msg, size_t len)
{
    char r[32];
    int i;
    for (i = 0; i < PTAC_N; ++i) {
        if (!isfinite(c->x[i])) {
            ptac_msg(msg, len, "x%d = %s: input must be finite", i + 1, ptac_repr(c->x[i], r));
            return -1;
        }
    }
    if (len) msg[0] = '\0';
    return 0;
}

static int x_ok(const PtacCtrl *c)
{
    return all_finite(c->x, PTAC_N);
}

/* SampledController._check_guard: end the prescribed-time phase early, once, if a fixed step
 * would now be too large (stepping.fixed_step_guard_trips). */
static int check_guard(PtacCtrl *c)
{
    double T = c->p.T, t = c->time, limit, residual = 0.0, dtau;
    char text[PTAC_CTRL_WARNING_LEN], rt[32], rh[32], rg[32], g1[40], g2[40], g3[40], g4[40];
    int i, raised = 0;
    if (c->has_guard || !c->p.fixed_step_guard || c->p.mode != PTAC_MODE_PRESCRIBED) return PY_OK;
    limit = py_max(c->p.guard_dtau, tau_schedule_limit(c->p.dtau));
    if (!fixed_step_guard_trips(t, T, c->has_h_last, c->h_last, c->has_h_prev, c->h_prev, limit)) return PY_OK;
    if (c->p.discretisation == PTAC_DISC_IMPLICIT && c->has_anchor) { /* the estimates up to here, then frozen */
        double est[PTAC_NEST];
        int exc = current_estimates(c, est);
        if (exc) return exc; /* raised before the guard changed anything */
        if (all_finite(est, PTAC_NEST) && x_ok(c)) {
            copy(c->est, est, PTAC_NEST);
            c->anchor_t = t;
            copy(c->anchor_x, c->x, PTAC_N);
            c->has_anchor = 1;
        }
    }
    c->has_guard = 1;
    c->guard_t = t;
    ++c->version;
    for (i = 0; i < PTAC_N; ++i) residual += c->x[i] * c->x[i];
    residual = sqrt(residual);
    dtau = c->h_last >= T - t ? HUGE_VAL : -py_log1p(-c->h_last / (T - t), &raised);
    ptac_msg(text, sizeof text,
             "fixed-step guard: at t = %s (T - t = %s) the importer's constant step h = %s is %s in tau, above the "
             "guard's limit %s (guard_dtau = %s): the prescribed-time phase ends here (u = 0, estimators frozen); "
             "residual ||x|| = %s (set fixed_step_guard = false to run on)",
             ptac_repr(t, rt), ptac_fmt_g(T - t, 6, g1), ptac_repr(c->h_last, rh), ptac_fmt_g(dtau, 3, g2),
             ptac_fmt_g(limit, 3, g3), ptac_repr(c->p.guard_dtau, rg), ptac_fmt_g(residual, 6, g4));
    push_warning(c, text);
    return PY_OK;
}

/* SampledController.output: cached until the inputs, the time or the state change. PY_* where
 * Python raises (nothing is cached then; out holds the IEEE values computed). */
static int output(PtacCtrl *c, PtacCtrlOut *out)
{
    int exc = check_guard(c);
    if (exc) { /* Python raises out of _check_guard: _compute (and its _step_model) never ran */
        PtacStepModel kept = c->step_model;
        compute(c, out);
        c->step_model = kept;
        return exc;
    }
    if (!(c->cache_valid && c->cache_version == c->version && c->cache_time == c->time)) {
        PtacCtrlOut fresh;
        exc = compute(c, &fresh);
        if (exc) {
            *out = fresh;
            return exc;
        }
        c->cache = fresh;
        c->cache_valid = 1;
        c->cache_version = c->version;
        c->cache_time = c->time;
    }
    *out = c->cache;
    return PY_OK;
}

static int exc_msg(int exc, char *msg, size_t len)
{
    if (!exc) {
        if (len) msg[0] = '\0';
        return 0;
    }
    ptac_msg(msg, len, "%s", py_exc_text(exc));
    return -1;
}

void ptac_ctrl_output(PtacCtrl *c, PtacCtrlOut *out) { (void)output(c, out); }

int ptac_ctrl_output_exc(PtacCtrl *c, PtacCtrlOut *out, char *msg, size_t len)
{
    return exc_msg(output(c, out), msg, len);
}

/* SampledController.oracle_output: output() with the coming step's length known. */
static int oracle_output(PtacCtrl *c, double h, PtacCtrlOut *out)
{
    c->has_known = 1;
    c->known_step = h;
    ++c->version;
    return output(c, out);
}

void ptac_ctrl_oracle_output(PtacCtrl *c, double h, PtacCtrlOut *out) { (void)oracle_output(c, h, out); }

int ptac_ctrl_oracle_output_exc(PtacCtrl *c, double h, PtacCtrlOut *out, char *msg, size_t len)
{
    return exc_msg(oracle_output(c, h, out), msg, len);
}

/* SampledController.estimates */
static int estimates(PtacCtrl *c, double *est)
{
    if (c->p.discretisation == PTAC_DISC_IMPLICIT && c->has_anchor && x_ok(c)) {
        PtacCtrlOut out;
        int exc = output(c, &out);
        copy(est, out.est, PTAC_NEST);
        return exc;
    }
    copy(est, c->est, PTAC_NEST);
    return PY_OK;
}

void ptac_ctrl_estimates(PtacCtrl *c, double est[PTAC_Q + 2]) { (void)estimates(c, est); }

int ptac_ctrl_estimates_exc(PtacCtrl *c, double est[PTAC_Q + 2], char *msg, size_t len)
{
    return exc_msg(estimates(c, est), msg, len);
}

/* SampledController.set_input */
void ptac_ctrl_set_input(PtacCtrl *c, int i, double value)
{
    if (i < 0 || i >= PTAC_N) return;
    c->x[i] = value;
    ++c->version;
}

double ptac_ctrl_get_input(const PtacCtrl *c, int i) { return i >= 0 && i < PTAC_N ? c->x[i] : NAN; }

double ptac_ctrl_time(const PtacCtrl *c) { return c->time; }

/* The pythonfmu base's refusal of a step the Python core raised an ArithmeticError out of. */
static int step_exc(int exc, double t, double h, char *msg, size_t len)
{
    char r1[32], r2[32];
    ptac_msg(msg, len, "the step became non-finite over [%s, +%s] (%s)", ptac_repr(t, r1), ptac_repr(h, r2),
             py_exc_text(exc));
    return -1;
}

/* SampledController.step: doStep(t, h). */
int ptac_ctrl_step(PtacCtrl *c, double t, double h, char *msg, size_t len)
{
    char r1[32], r2[32];
    PtacCtrlOut out;
    int exc;
    if (len) msg[0] = '\0';
    if (t < 0) {
        ptac_msg(msg, len, "t = %s: must be >= 0 (the law starts at t = 0)", ptac_repr(t, r1));
        return -1;
    }
    if (!isfinite(t + h)) {
        ptac_msg(msg, len, "t + h = %s + %s: must be finite", ptac_repr(t, r1), ptac_repr(h, r2));
        return -1;
    }
    if (ptac_ctrl_x_error(c, msg, len)) return -1;
    /* stepping.estimator_work_error: outside the prescribed-time mode ceil(h/H_SUB) RK4 sub-steps */
    if (c->p.mode != PTAC_MODE_PRESCRIBED && !(h / PTAC_H_SUB <= PTAC_MAX_ESTIMATOR_SUBSTEPS)) {
        ptac_msg(msg, len, "h = %s: the estimators would need more than %d RK4 sub-steps of %s s (take smaller steps)",
                 ptac_repr(h, r1), PTAC_MAX_ESTIMATOR_SUBSTEPS, ptac_repr(PTAC_H_SUB, r2));
        return -1;
    }
    if ((exc = check_guard(c)) != 0) return step_exc(exc, t, h, msg, len);
    if (law_on(c)) { /* a refused output refuses the step, with its reason */
        if ((exc = output(c, &out)) != 0) return step_exc(exc, t, h, msg, len);
        if (out.refusal[0]) {
            ptac_msg(msg, len, "%s", out.refusal);
            return -1;
        }
    }
    if (!c->has_guard) {
        double h_next;
        if ((exc = output(c, &out)) != 0) return step_exc(exc, t, h, msg, len);
        h_next = out.h_next;
        c->followed = fabs(h - h_next) <= 1e-12 * py_max(h, h_next);
    } else {
        c->followed = 0;
    }
    c->has_h_prev = c->has_h_last; /* steps = (steps[1], h) */
    c->h_prev = c->h_last;
    c->has_h_last = 1;
    c->h_last = h;
    c->has_known = 0;
    c->known_step = 0.0;
    if (c->p.discretisation == PTAC_DISC_IMPLICIT) {
        /* the elapsed step, integrated once for the outputs already */
        if ((exc = output(c, &out)) != 0) return step_exc(exc, t, h, msg, len);
        if (!all_finite(out.est, PTAC_NEST)) {
            ptac_msg(msg, len, "the estimates became non-finite over [%s, %s]", ptac_repr(c->anchor_t, r1),
                     ptac_repr(t, r2));
            return -1;
        }
        copy(c->est, out.est, PTAC_NEST);
        c->has_anchor = 1;
        c->anchor_t = t;
        copy(c->anchor_x, c->x, PTAC_N);
        /* the cached output's step model: gain_meas its r, gain_pred its prediction when this is
         * the predicted step (the law on); nothing was committed at output time */
        {
            const PtacStepModel *model = law_on(c) && c->step_model.present ? &c->step_model : NULL;
            c->has_gain_meas = model != NULL && model->has_m;
            c->gain_meas = c->has_gain_meas ? model->m : 0.0;
            c->has_gain_pred = 0;
            c->gain_pred[0] = c->gain_pred[1] = c->gain_pred[2] = 0.0;
            if (model != NULL && model->has_h && fabs(h - model->h) <= 1e-6 * h) {
                c->has_gain_pred = 1;
                c->gain_pred[0] = t + h;
                c->gain_pred[1] = model->w;
                c->gain_pred[2] = model->gu;
            }
        }
    } else if (!c->has_guard) {
        double est[PTAC_NEST];
        copy(est, c->est, PTAC_NEST);
        if ((exc = estimator_step(c, t, h, c->x, est, c->p.substeps, 0.02, PTAC_H_SUB, NULL)) != 0)
            return step_exc(exc, t, h, msg, len);
        if (!all_finite(est, PTAC_NEST)) {
            ptac_msg(msg, len, "the estimates became non-finite over [%s, +%s]", ptac_repr(t, r1), ptac_repr(h, r2));
            return -1;
        }
        copy(c->est, est, PTAC_NEST);
    }
    c->time = t + h;
    ++c->version;
    return 0;
}

int ptac_ctrl_pop_warning(PtacCtrl *c, char *msg, size_t len)
{
    int i;
    if (c->n_warnings <= 0 || c->n_warnings > PTAC_CTRL_MAX_WARNINGS) return -1;
    ptac_msg(msg, len, "%s", c->warnings[0]);
    for (i = 1; i < c->n_warnings; ++i) memcpy(c->warnings[i - 1], c->warnings[i], PTAC_CTRL_WARNING_LEN);
    --c->n_warnings;
    memset(c->warnings[c->n_warnings], 0, PTAC_CTRL_WARNING_LEN);
    return 0;
}

size_t ptac_ctrl_size(void) { return sizeof(PtacCtrl); }

/* ============================================================== validation and init */

/* repr of a Python list / tuple of floats: '[1.0, 2.0]', '(1.0, 2.0)', '(1.0,)' */
static char *repr_seq(const double *v, int n, int tuple, char *buf, size_t len)
{
    size_t used;
    char r[32];
    int i;
    ptac_msg(buf, len, "%s", tuple ? "(" : "[");
    for (i = 0; i < n; ++i) {
        used = strlen(buf);
        ptac_msg(buf + used, len - used, "%s%s", i ? ", " : "", ptac_repr(v[i], r));
    }
    used = strlen(buf);
    ptac_msg(buf + used, len - used, "%s", tuple ? (n == 1 ? ",)" : ")") : "]");
    return buf;
}

/* ParameterError(name, value, rule) with a float value: "name = repr(value): rule" */
static int perr(char *msg, size_t len, const char *name, double value, const char *rule)
{
    char r[32];
    ptac_msg(msg, len, "%s = %s: %s", name, ptac_repr(value, r), rule);
    return -1;
}

/* gains.check_finite for a float */
static int check_finite(char *msg, size_t len, const char *name, double v)
{
    return isfinite(v) ? 0 : perr(msg, len, name, v, "must be finite");
}

static const char mode_names[PTAC_N_MODES][PTAC_MODE_NAME_LEN] = PTAC_MODE_NAMES;

/* SamplingParams.__post_init__ */
static int check_sampling(const PtacCtrlParams *p, char *msg, size_t len)
{
    static const char names[6][12] = {"dtau", "h_max", "gain_factor", "guard_dtau", "rho_max", "stage_dtau"};
    double values[6];
    int i;
    values[0] = p->dtau; values[1] = p->h_max; values[2] = p->gain_factor;
    values[3] = p->guard_dtau; values[4] = p->rho_max; values[5] = p->stage_dtau;
    if (p->discretisation != PTAC_DISC_IMPLICIT && p->discretisation != PTAC_DISC_EMULATION) {
        /* (Python prints the string it was given; the C parameter is its index) */
        ptac_msg(msg, len, "discretisation = %d: must be one of " PTAC_DISCRETISATIONS_TEXT, p->discretisation);
        return -1;
    }
    for (i = 0; i < 6; ++i)
        if (!(isfinite(values[i]) && values[i] > 0)) return perr(msg, len, names[i], values[i], "must be finite and > 0");
    if (!(isfinite(p->adapt_norm) && p->adapt_norm >= 0))
        return perr(msg, len, "adapt_norm", p->adapt_norm, "must be finite and >= 0");
    if (!(1 <= p->substeps && p->substeps <= PTAC_SUBSTEPS_MAX)) {
        ptac_msg(msg, len, "substeps = %d: must be an integer in [1, %d]", p->substeps, PTAC_SUBSTEPS_MAX);
        return -1;
    }
    if (!(1 <= p->chain_substeps && p->chain_substeps <= PTAC_CHAIN_SUBSTEPS_MAX)) {
        ptac_msg(msg, len, "chain_substeps = %d: must be an integer in [1, %d]", p->chain_substeps,
                 PTAC_CHAIN_SUBSTEPS_MAX);
        return -1;
    }
    if (!(0 <= p->hint_levels && p->hint_levels <= PTAC_HINT_LEVELS_MAX)) {
        ptac_msg(msg, len, "hint_levels = %d: must be an integer in [0, %d]", p->hint_levels, PTAC_HINT_LEVELS_MAX);
        return -1;
    }
    return 0;
}

/* GainFunction.__post_init__ (rate: the FMU passes rate_exponential / rate_super_exponential
 * for those modes, None - the default 0 - for the others). */
static int check_gain(const PtacCtrlParams *p, double *rate, char *msg, size_t len)
{
    char rule[128];
    if (p->mode < 0 || p->mode >= PTAC_N_MODES) {
        ptac_msg(msg, len, "mode = %d: must be one of " PTAC_MODES_TEXT, p->mode);
        return -1;
    }
    if (check_finite(msg, len, "T", p->T)) return -1;
    if (p->T <= 0) return perr(msg, len, "T", p->T, "must be > 0");
    *rate = 0.0;
    if (p->mode == PTAC_MODE_EXPONENTIAL || p->mode == PTAC_MODE_SUPER_EXPONENTIAL) {
        *rate = p->mode == PTAC_MODE_EXPONENTIAL ? p->rate_exponential : p->rate_super_exponential;
        if (check_finite(msg, len, "rate", *rate)) return -1;
        if (*rate <= 0) {
            ptac_msg(rule, sizeof rule, "must be > 0 for mode '%s'", mode_names[p->mode]);
            return perr(msg, len, "rate", *rate, rule);
        }
    }
    if (check_finite(msg, len, "eps0", p->eps0)) return -1;
    if (p->eps0 <= 0) return perr(msg, len, "eps0", p->eps0, "must be > 0 (\xce\xb5 > 0)");
    if (check_finite(msg, len, "eps_decay", p->eps_decay)) return -1;
    if (p->eps_decay < 0) return perr(msg, len, "eps_decay", p->eps_decay, "must be >= 0");
    return 0;
}

/* ControllerParams.__post_init__ (with the FMU's Gamma: the list of its diagonal). */
static int check_params(const PtacCtrlParams *p, double *rate, char *msg, size_t len)
{
    char name[32], rule[160], r[32], seq[PTAC_Q * 34 + 8];
    static const char names[6][12] = {"gamma_delta", "gamma_rho", "delta_hat0", "rho_hat0", "b_lower", "b_upper"};
    double values[6];
    int i;
    for (i = 0; i < PTAC_N; ++i) {
        ptac_msg(name, sizeof name, "k[%d]", i + 1);
        if (check_finite(msg, len, name, p->k[i])) return -1;
    }
    for (i = 0; i < PTAC_Q; ++i) {
        ptac_msg(name, sizeof name, "theta_hat0[%d]", i + 1);
        if (check_finite(msg, len, name, p->theta_hat0[i])) return -1;
    }
    /* _gamma_matrix of a length-q vector: finite, symmetric (a diagonal is), positive definite
     * (the eigenvalues of a diagonal matrix are its entries) */
    for (i = 0; i < PTAC_Q; ++i) {
        if (!isfinite(p->Gamma[i])) {
            ptac_msg(msg, len, "Gamma = %s: must be finite", repr_seq(p->Gamma, PTAC_Q, 0, seq, sizeof seq));
            return -1;
        }
    }
    for (i = 0; i < PTAC_Q; ++i) {
        if (p->Gamma[i] <= 0) {
            ptac_msg(msg, len, "Gamma = %s: must be positive definite (\xce\x93 \xe2\x89\xbb 0)",
                     repr_seq(p->Gamma, PTAC_Q, 0, seq, sizeof seq));
            return -1;
        }
    }
    values[0] = p->gamma_delta; values[1] = p->gamma_rho; values[2] = p->delta_hat0;
    values[3] = p->rho_hat0; values[4] = p->b_lower; values[5] = p->b_upper;
    for (i = 0; i < 6; ++i)
        if (check_finite(msg, len, names[i], values[i])) return -1;
    if (p->gamma_delta < 0) return perr(msg, len, "gamma_delta", p->gamma_delta, "must be >= 0 (\xce\xb3_\xce\xb4 \xe2\x89\xa5 0)");
    if (p->gamma_rho < 0)
        return perr(msg, len, "gamma_rho", p->gamma_rho, "must be >= 0 (the theorems need \xce\xb3_\xcf\x81 > 0)");
    if (p->delta_hat0 < 0) return perr(msg, len, "delta_hat0", p->delta_hat0, "must be >= 0 (\xce\xb4\xcc\x82(0) \xe2\x89\xa5 0)");
    if (p->rho_hat0 == 0) return perr(msg, len, "rho_hat0", p->rho_hat0, "must be non-zero");
    if (p->b_lower <= 0) return perr(msg, len, "b_lower", p->b_lower, "must be > 0 (|b(t)| \xe2\x89\xa5 b_lower > 0)");
    if (p->b_upper != 0 && !(p->b_upper >= p->b_lower)) {
        ptac_msg(rule, sizeof rule, "must be >= b_lower = %s (or 0 for 2 b_lower)", ptac_repr(p->b_lower, r));
        return perr(msg, len, "b_upper", p->b_upper, rule);
    }
    if (p->b_sign != 1 && p->b_sign != -1) {
        ptac_msg(msg, len, "b_sign = %d: must be +1 or -1", p->b_sign);
        return -1;
    }
    return check_gain(p, rate, msg, len);
}

/* ControllerParams.theorem_violations + check_theorem's reporting: with check_conditions the
 * first violation is the error; otherwise each is queued as "ConditionWarning: <message>". */
#if PTAC_FORM == PTAC_FORM_LINEAR
static int check_theorem(PtacCtrl *c, char *msg, size_t len)
{
    (void)c; (void)msg; (void)len; /* "linear": no conditions (stability of A - BK is the designer's) */
    return 0;
}
#else
static int check_theorem(PtacCtrl *c, char *msg, size_t len)
{
    const PtacCtrlParams *p = &c->p;
    const int n = PTAC_N;
    char text[PTAC_CTRL_WARNING_LEN], name[32], rule[160], g[40];
    int i;
    for (i = 0; i < n; ++i) { /* a hard rule of the adaptive forms */
        if (p->k[i] <= 0) {
            ptac_msg(name, sizeof name, "k[%d]", i + 1);
            return perr(msg, len, name, p->k[i], "must be > 0 (form '" PTAC_FORM_NAME "')");
        }
    }
#define PTAC_VIOLATION(NAME, VALUE, RULE)                                                         \
    do {                                                                                          \
        perr(text, sizeof text, (NAME), (VALUE), (RULE));                                         \
        if (p->check_conditions) {                                                                \
            ptac_msg(msg, len, "%s", text);                                                       \
            return -1;                                                                            \
        } else {                                                                                  \
            char w_[PTAC_CTRL_WARNING_LEN];                                                       \
            ptac_msg(w_, sizeof w_, "ConditionWarning: %s", text);                                \
            push_warning(c, w_);                                                                  \
        }                                                                                         \
    } while (0)
    {
        const int last = PTAC_FORM == PTAC_FORM_STRICT_FEEDBACK ? n : n - 1;
        double scale, bound;
        for (i = 1; i <= last; ++i) {
            if (!(p->k[i - 1] > n - i + 1)) {
                ptac_msg(name, sizeof name, "k[%d]", i);
                ptac_msg(rule, sizeof rule, "Theorem condition k_%d > %d violated", i, n - i + 1);
                PTAC_VIOLATION(name, p->k[i - 1], rule);
            }
        }
        if (PTAC_FORM == PTAC_FORM_HUA && !(p->k[n - 1] > n)) {
            ptac_msg(name, sizeof name, "k[%d]", n);
            ptac_msg(rule, sizeof rule, "Hua et al. condition k_n > n = %d violated", n);
            PTAC_VIOLATION(name, p->k[n - 1], rule);
        }
        if (PTAC_FORM != PTAC_FORM_HUA && !(p->gamma_rho > 0))
            PTAC_VIOLATION("gamma_rho", p->gamma_rho, "Theorem condition gamma_rho > 0 violated");
        if (p->rho_hat0 * (double)p->b_sign <= 0) {
            ptac_msg(rule, sizeof rule, "Theorem condition sgn(rho_hat0) = sgn(b) = %+d violated", p->b_sign);
            PTAC_VIOLATION("rho_hat0", p->rho_hat0, rule);
        }
        scale = p->b_lower * fabs(p->rho_hat0); /* may underflow to 0 (b_lower = rho_hat0 = 1e-200) */
        bound = scale > 0 ? 1.0 / scale : HUGE_VAL;
        if (PTAC_FORM != PTAC_FORM_HUA && !(p->k[n - 1] > bound)) {
            ptac_msg(name, sizeof name, "k[%d]", n);
            ptac_msg(rule, sizeof rule, "Theorem condition k_n > 1/(b_lower*|rho_hat0|) = %s violated",
                     ptac_fmt_g(bound, 6, g));
            PTAC_VIOLATION(name, p->k[n - 1], rule);
        }
    }
    return 0;
#undef PTAC_VIOLATION
}
#endif

/* Everything init validates and derives, into c (zeroed first); 0 or -1 with msg. */
static int setup(PtacCtrl *c, const PtacCtrlParams *p, char *msg, size_t len)
{
    char r1[32], r2[32];
    int a, b;
    memset(c, 0, sizeof *c);
    c->p = *p;
    /* the FMU builds SamplingParams first, then ControllerParams, the law, the SampledController */
    if (check_sampling(p, msg, len)) return -1;
    if (check_params(p, &c->rate, msg, len)) return -1;
    for (a = 0; a < PTAC_Q; ++a)
        for (b = 0; b < PTAC_Q; ++b) c->Gamma[a][b] = a == b ? p->Gamma[a] : 0.0;
    c->b_ratio = p->b_upper != 0 ? p->b_upper / p->b_lower : 2.0;
    c->stage_c = -expm1(-p->stage_dtau); /* SamplingParams.stage_c */
    c->gamma_norm = 0.0;                 /* max(row sums of |Gamma|, default=0.0): Gamma is diagonal */
    for (a = 0; a < PTAC_Q; ++a) {
        double row = 0.0;
        for (b = 0; b < PTAC_Q; ++b) row += fabs(c->Gamma[a][b]);
        c->gamma_norm = a == 0 ? row : py_max(c->gamma_norm, row);
    }
    { /* law_raises: rate**j (exponential mode) or (-eps_decay)**j overflows for a j <= mu_order */
        int j, raised = 0;
        for (j = 0; j <= PTAC_CTRL_MU_ORDER; ++j) {
            if (p->mode == PTAC_MODE_EXPONENTIAL) (void)py_powi(c->rate, j, &raised);
            (void)py_powi(-p->eps_decay, j, &raised);
        }
        c->vector_raises = raised;
    }
#if !PTAC_ADAPTS_RHO /* AdaptiveLaw.__init__: b is known */
    if (p->gamma_rho != 0)
        return perr(msg, len, "gamma_rho", p->gamma_rho,
                    "must be 0 for form '" PTAC_FORM_NAME "' (b is known: u = rho_hat0 * ubar, rho_hat0 = 1/b fixed)");
#endif
    if (check_theorem(c, msg, len)) return -1;
#if PTAC_FORM == PTAC_FORM_NORMAL
    filter_build(c);
#elif PTAC_FORM == PTAC_FORM_LINEAR
    {
        double sq = 0.0;
        for (a = 0; a < PTAC_N; ++a) sq += p->k[a] * p->k[a];
        c->k_norm = sqrt(sq); /* np.linalg.norm (its dot may sum in another order: last-bit differences) */
    }
#endif
    /* SampledController.__init__ */
    if (p->discretisation == PTAC_DISC_IMPLICIT && !PTAC_STEP_AWARE) {
        ptac_msg(msg, len, "discretisation = 'implicit': needs the Theorem 1 or 2 law; form '%s' is emulated only",
                 PTAC_FORM_NAME);
        return -1;
    }
    if (p->rho_max <= fabs(p->rho_hat0)) {
        ptac_msg(msg, len, "rho_max = %s: must be > |rho_hat0| = %s", ptac_repr(p->rho_max, r1),
                 ptac_repr(fabs(p->rho_hat0), r2));
        return -1;
    }
    /* self.law = AdaptiveLaw.staged(SamplingParams.stage_c) for the step-aware discretisation */
    c->staged = PTAC_FORM == PTAC_FORM_STRICT_FEEDBACK && p->discretisation == PTAC_DISC_IMPLICIT;
    if (c->staged) {
#if !PTAC_HAS_STAGED
        ptac_msg(msg, len, "law module has no staged law (synthesised before it existed)");
        return -1;
#endif
        if (!(0.0 <= c->stage_c && c->stage_c < 1.0)) {
            ptac_msg(msg, len, "stage_c = %s: must be in [0, 1) (1 - exp(-stage_dtau))", ptac_repr(c->stage_c, r1));
            return -1;
        }
    }
    return 0;
}

int ptac_ctrl_init(PtacCtrl *c, const PtacCtrlParams *p, double t0, char *msg, size_t len)
{
    int i;
    if (len) msg[0] = '\0';
    if (setup(c, p, msg, len)) return -1;
    c->time = t0;
    for (i = 0; i < PTAC_N; ++i) c->x[i] = 0.0;
    for (i = 0; i < PTAC_Q; ++i) c->est[i] = p->theta_hat0[i];
    c->est[PTAC_Q] = p->delta_hat0;
    c->est[PTAC_Q + 1] = p->rho_hat0;
    return 0;
}

/* SampledController.set_state's checks, on a state copied in whole (memcpy): the parameters
 * must pass init's validation and give the same derived values (the pythonfmu FMU rebuilds its
 * controller from the state's parameters), the numbers must be finite (x may be NaN: a refused
 * input), the times consistent. */
int ptac_ctrl_check_state(const PtacCtrl *c, char *msg, size_t len)
{
    PtacCtrl fresh;
    double numbers[PTAC_NEST + 2 + 1 + PTAC_N + 1 + 1 + 3 + 1 + 1];
    int k = 0, i;
    if (len) msg[0] = '\0';
    if ((c->has_anchor != 0 && c->has_anchor != 1) || (c->has_h_prev != 0 && c->has_h_prev != 1)
        || (c->has_h_last != 0 && c->has_h_last != 1) || (c->followed != 0 && c->followed != 1)
        || (c->has_guard != 0 && c->has_guard != 1) || (c->has_known != 0 && c->has_known != 1)
        || (c->cache_valid != 0 && c->cache_valid != 1) || (c->has_gain_pred != 0 && c->has_gain_pred != 1)
        || (c->has_gain_meas != 0 && c->has_gain_meas != 1)
        || (c->step_model.present != 0 && c->step_model.present != 1)
        || (c->step_model.has_m != 0 && c->step_model.has_m != 1)
        || (c->step_model.has_h != 0 && c->step_model.has_h != 1) || c->n_warnings < 0
        || c->n_warnings > PTAC_CTRL_MAX_WARNINGS) {
        ptac_msg(msg, len, "the state's sizes are not this FMU's");
        return -1;
    }
    if (setup(&fresh, &c->p, msg, len)) return -1;
    if (memcmp(&fresh.rate, &c->rate, sizeof c->rate) || memcmp(fresh.Gamma, c->Gamma, sizeof c->Gamma)
        || memcmp(&fresh.k_norm, &c->k_norm, sizeof c->k_norm) || memcmp(&fresh.b_ratio, &c->b_ratio, sizeof c->b_ratio)
        || fresh.vector_raises != c->vector_raises || fresh.staged != c->staged
        || memcmp(&fresh.stage_c, &c->stage_c, sizeof c->stage_c)
        || memcmp(&fresh.gamma_norm, &c->gamma_norm, sizeof c->gamma_norm)
#if PTAC_FORM == PTAC_FORM_NORMAL
        || memcmp(fresh.fc_c, c->fc_c, sizeof c->fc_c) || memcmp(fresh.fc_cdot, c->fc_cdot, sizeof c->fc_cdot)
#endif
    ) {
        ptac_msg(msg, len, "the state's derived values are not its parameters'");
        return -1;
    }
    for (i = 0; i < PTAC_NEST; ++i) numbers[k++] = c->est[i];
    numbers[k++] = c->time;
    if (c->has_h_prev) numbers[k++] = c->h_prev;
    if (c->has_h_last) numbers[k++] = c->h_last;
    if (c->has_anchor) {
        numbers[k++] = c->anchor_t;
        for (i = 0; i < PTAC_N; ++i) numbers[k++] = c->anchor_x[i];
    }
    if (c->has_guard) numbers[k++] = c->guard_t;
    if (c->has_gain_pred)
        for (i = 0; i < 3; ++i) numbers[k++] = c->gain_pred[i];
    if (c->has_gain_meas) numbers[k++] = c->gain_meas;
    if (c->has_known) numbers[k++] = c->known_step; /* (not part of the Python state) */
    if (c->step_model.present && c->step_model.has_m) numbers[k++] = c->step_model.m; /* (nor is this) */
    if (!all_finite(numbers, k)) {
        ptac_msg(msg, len, "the state's values must be finite");
        return -1;
    }
    if ((c->has_h_prev && c->h_prev < 0) || (c->has_h_last && c->h_last < 0) || (c->has_anchor && c->anchor_t > c->time)) {
        ptac_msg(msg, len, "the state's times are inconsistent (steps >= 0, anchor sample <= time)");
        return -1;
    }
    return 0;
}
