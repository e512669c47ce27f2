/* ptac_dop853.h - DOP853 (Hairer & Wanner) as scipy.integrate.ode(...).set_integrator("dop853")
 * runs it (ptac_dop853.c): the integrator of the shipped plants (ptac_plant.c) and of the plants
 * from equations (ptac_eqplant.c). C99, no allocation, no mutable globals.
 */
#ifndef PTAC_DOP853_H
#define PTAC_DOP853_H

/* The most states an integration may have (the fixed work arrays). */
#define PTAC_DOP_MAX_N 32

/* y' = f(t, y): f(ctx, n, t, y, out) writes out[0..n). */
typedef void (*PtacDopRhs)(void *ctx, int n, double t, const double *y, double *out);
/* Called after each accepted step with the new (t, y); nonzero stops the integration there. */
typedef int (*PtacDopSolout)(void *ctx, double t, const double *y);

/* Integrate y' = f(t, y) from *x to xend in place (n <= PTAC_DOP_MAX_N), rtol rtoli, atol atoli, at
 * most nmax steps; solout (or NULL) after each accepted step. Returns IDID: 1 (done, *x = xend),
 * 2 (interrupted by solout, *x the step's end), -2 (more than nmax steps), -3 (step size too small),
 * -4 (the problem seems to be stiff). */
int ptac_dop853(PtacDopRhs f, void *ctx, int n, double *x, double *y, double xend, double rtoli, double atoli,
                long nmax, PtacDopSolout solout, void *sctx);
/* The same with the first trial step h0 (SciPy's first_step; 0: HINIT's guess, as ptac_dop853) and
 * the largest step hmax (SciPy's max_step; 0: xend - x). */
int ptac_dop853_h0(PtacDopRhs f, void *ctx, int n, double *x, double *y, double xend, double rtoli, double atoli,
                   long nmax, PtacDopSolout solout, void *sctx, double h0, double hmax);

#endif
