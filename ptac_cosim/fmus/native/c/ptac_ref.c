/* ptac_ref.c - see ptac_ref.h: the closed loop's right-hand side for the monolithic reference.
 *
 * The gains are GainFunction.mu_point / eps_point of ptac_cosim/core/gains.py (the same
 * operations in the same order), but for the prescribed mode mu = 1 / (T - t) takes the
 * remaining time T - t from the clock: T e^(-tau) on the tau axis, T - s on the t axis. The law
 * is the generated ptac_law_evaluate (ptac_law_api.h) with u = rho_hat ubar and
 * rho_hat' = -gamma_rho sgn(b) z_n ubar (law.AdaptiveLaw.evaluate_point); the plant is
 * ptac_plant_dynamics (ptac_plant.h) or the generated ptac_eq_rhs (ptac_eqplant_model.h).
 * C99, no allocation, no globals; built with -ffp-contract=off like the FMUs.
 */
#include "ptac_ref.h"

#include <math.h>
#include <string.h>

#include "ptac_shared.h"

#include "ptac_law.h"
#ifdef PTAC_REF_EQUATIONS
#include "ptac_eqplant_model.h"
#define PTAC_REF_PLANT_N PTAC_EQ_N
#define PTAC_REF_NPLANT PTAC_EQ_NP_ARRAY
#define PTAC_REF_NSIGNS PTAC_EQ_NS_ARRAY
#else
#include "ptac_plant.h"
#ifndef PTAC_REF_PLANT_KIND
#error "define PTAC_REF_PLANT_KIND (PTAC_PLANT_BENCHMARK, PTAC_PLANT_WING_ROCK) for a shipped plant"
#endif
#define PTAC_REF_PLANT_N PTAC_N
#define PTAC_REF_NPLANT PTAC_PLANT_MAX_DATA
#define PTAC_REF_NSIGNS 1
#endif

#if !PTAC_HAS_EVALUATE
#error "ptac_ref.c needs a law unit with ptac_law_evaluate (forms strict-feedback and hua)"
#endif
#if PTAC_REF_PLANT_N != PTAC_N
#error "the plant's order is not the law's"
#endif

#define NEST (PTAC_Q + 2)
#define DIM (PTAC_N + NEST)
#define NOUT (3 + PTAC_N)
#define OFF_GAMMA (PTAC_REF_K + PTAC_N)
#define OFF_PLANT (OFF_GAMMA + PTAC_Q * PTAC_Q)
#define OFF_SIGNS (OFF_PLANT + PTAC_REF_NPLANT)
#define CTX_LEN (OFF_SIGNS + PTAC_REF_NSIGNS)

#define MODE_PRESCRIBED PTAC_MODE_PRESCRIBED /* ptac_shared.h: gains.MODES */
#define MODE_EXPONENTIAL PTAC_MODE_EXPONENTIAL
#define MODE_SUPER_EXPONENTIAL PTAC_MODE_SUPER_EXPONENTIAL

int ptac_ref_layout(int *out)
{
    out[PTAC_REF_LAYOUT_N] = PTAC_N;
    out[PTAC_REF_LAYOUT_Q] = PTAC_Q;
    out[PTAC_REF_LAYOUT_DIM] = DIM;
    out[PTAC_REF_LAYOUT_NOUT] = NOUT;
    out[PTAC_REF_LAYOUT_GAMMA] = OFF_GAMMA;
    out[PTAC_REF_LAYOUT_PLANT] = OFF_PLANT;
    out[PTAC_REF_LAYOUT_NPLANT] = PTAC_REF_NPLANT;
    out[PTAC_REF_LAYOUT_SIGNS] = OFF_SIGNS;
    out[PTAC_REF_LAYOUT_NSIGNS] = PTAC_REF_NSIGNS;
    out[PTAC_REF_LAYOUT_LEN] = CTX_LEN;
#ifdef PTAC_REF_EQUATIONS
    out[PTAC_REF_LAYOUT_EQUATIONS] = 1;
#else
    out[PTAC_REF_LAYOUT_EQUATIONS] = 0;
#endif
    return PTAC_REF_LAYOUT_SIZE;
}

const char *ptac_ref_spec_hash(void) { return PTAC_SPEC_HASH; }

/* t and dt/ds of the integration variable s (the clock of core/clock.py: time_of, dt_dtau) and
 * the remaining time T - t, exact on the tau axis. */
static void clock(const double *ctx, double s, double *t, double *dt_ds, double *rest)
{
    double T = ctx[PTAC_REF_T];
    if (ctx[PTAC_REF_CLOCK] != 0.0) {
        *t = -T * expm1(-s);
        *rest = T * exp(-s);
        *dt_ds = *rest;
    } else {
        *t = s;
        *rest = T - s;
        *dt_ds = 1.0;
    }
}

/* GainFunction.mu_point (the prescribed mode from the remaining time) and eps_point. */
static void gains(const double *ctx, double t, double rest, double *mu, double *eps)
{
    int mode = (int)ctx[PTAC_REF_MODE], j;
    double rate = ctx[PTAC_REF_RATE];
    if (mode == MODE_PRESCRIBED) {
        double m = 1.0 / rest, fact = 1.0, power = m;
        for (j = 0; j <= PTAC_MU_ORDER; ++j) {
            mu[j] = fact * power;
            fact *= (double)(j + 1);
            power *= m;
        }
    } else if (mode == MODE_EXPONENTIAL) {
        double m = exp(rate * t);
        for (j = 0; j <= PTAC_MU_ORDER; ++j) mu[j] = pow(rate, (double)j) * m;
    } else if (mode == MODE_SUPER_EXPONENTIAL) {
        /* mu^(j) = P_j(g) mu with g = e^{ct}, P_0 = 1, P_{j+1}(g) = c g (P_j'(g) + P_j(g)) */
        double g = exp(rate * t), m = exp(g), poly[PTAC_MU_ORDER + 2], summed[PTAC_MU_ORDER + 2];
        int len = 1, i;
        poly[0] = 1.0;
        for (j = 0; j <= PTAC_MU_ORDER; ++j) {
            double value = 0.0;
            for (i = len - 1; i >= 0; --i) value = value * g + poly[i];
            mu[j] = value * m;
            for (i = 0; i < len; ++i) summed[i] = poly[i] + (i < len - 1 ? (double)(i + 1) * poly[i + 1] : 0.0);
            poly[0] = 0.0;
            for (i = 0; i < len; ++i) poly[i + 1] = rate * summed[i];
            ++len;
        }
    } else { /* asymptotic */
        mu[0] = 1.0;
        for (j = 1; j <= PTAC_MU_ORDER; ++j) mu[j] = 0.0;
    }
    {
        double e = ctx[PTAC_REF_EPS0] * exp(-ctx[PTAC_REF_EPS_DECAY] * t), lam = -ctx[PTAC_REF_EPS_DECAY];
        for (j = 0; j <= PTAC_MU_ORDER; ++j) eps[j] = pow(lam, (double)j) * e;
    }
}

/* The law at (t, x, est): u and est' (zeros when off), out = [u, mu, gain, z]. */
static double law(const double *ctx, double t, double rest, const double *X, double *est_dot, double *out)
{
    double mu[PTAC_MU_ORDER + 1], eps[PTAC_MU_ORDER + 1], z[PTAC_N], ubar, gain, psi, wnwn, u;
    const double *est = X + PTAC_N;
    int i;
    if (ctx[PTAC_REF_ON] == 0.0) {
        for (i = 0; i < NEST; ++i) est_dot[i] = 0.0;
        if (out != NULL)
            for (i = 0; i < NOUT; ++i) out[i] = 0.0;
        return 0.0;
    }
    gains(ctx, t, rest, mu, eps);
    /* the binding of the generated law: its one call */
    ptac_law_evaluate(X, est, est[PTAC_Q], mu, eps, ctx + PTAC_REF_K, (const double(*)[PTAC_Q])(ctx + OFF_GAMMA),
                      ctx[PTAC_REF_GAMMA_DELTA], z, &ubar, &gain, est_dot, &est_dot[PTAC_Q], &psi, &wnwn);
    est_dot[PTAC_Q + 1] = -ctx[PTAC_REF_GAMMA_RHO] * ctx[PTAC_REF_B_SIGN] * z[PTAC_N - 1] * ubar;
    u = est[PTAC_Q + 1] * ubar;
    if (out != NULL) {
        out[0] = u;
        out[1] = mu[0];
        out[2] = gain;
        for (i = 0; i < PTAC_N; ++i) out[3 + i] = z[i];
    }
    return u;
}

static void plant(const double *ctx, double t, const double *x, double u, double *dx)
{
#ifdef PTAC_REF_EQUATIONS
    ptac_eq_rhs(t, x, u, ctx + OFF_PLANT, ctx + OFF_SIGNS, dx);
#else
    PtacPlant p;
    p.kind = PTAC_REF_PLANT_KIND;
    memcpy(p.data, ctx + OFF_PLANT, sizeof p.data);
    ptac_plant_dynamics(&p, t, x, u, ctx[OFF_SIGNS], dx);
#endif
}

int ptac_ref_rhs(const double *ctx, double s, const double *X, double *dX, double *out)
{
    double t, dt_ds, rest, u;
    int i, bad = 0;
    clock(ctx, s, &t, &dt_ds, &rest);
    u = law(ctx, t, rest, X, dX + PTAC_N, out);
    plant(ctx, t, X, u, dX);
    for (i = 0; i < DIM; ++i) {
        dX[i] *= dt_ds;
        bad |= !isfinite(dX[i]);
    }
    return bad;
}

int ptac_ref_switches(const double *ctx, double s, const double *X, double *g)
{
#ifdef PTAC_REF_EQUATIONS
    double t, dt_ds, rest, est_dot[NEST], u;
    int k, bad = 0;
    clock(ctx, s, &t, &dt_ds, &rest);
    u = law(ctx, t, rest, X, est_dot, NULL);
    ptac_eq_switches(t, X, u, ctx + OFF_PLANT, ctx + OFF_SIGNS, g);
    for (k = 0; k < PTAC_EQ_NS; ++k) bad |= !isfinite(g[k]);
    return bad;
#else
    (void)ctx, (void)s, (void)X, (void)g;
    return 0;
#endif
}
