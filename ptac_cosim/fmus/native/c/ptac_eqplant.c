/* ptac_eqplant.c - see ptac_eqplant.h: core/equations.py's step_with_events in C99, without
 * allocation or mutable globals, over the generated ptac_eqplant_model.c.
 *
 * The algorithm is the Python one, step for step: the signs in force at the step's start (a zero
 * resolved by one Euler step of 1e-9 (t_end - t) ahead); DOP853 with the signs frozen, the
 * switching arguments checked after each accepted step (solout); where s_k g_k < 0 the crossing
 * is bracketed between the last two accepted points and narrowed to 4 eps |t| by Illinois regula
 * falsi (each trial point integrated from the bracket's left end; an interval within 1e3 rounding
 * units of t takes one explicit Euler step); the integration restarts on the crossed side with the
 * sign flipped. The right-hand side goes through the evaluation budget of plants/ptac_plant.py's
 * _Guarded (NaN past it, and NaN where the C result is not finite for finite arguments).
 */
#include "ptac_eqplant.h"

#include <float.h>
#include <math.h>
#include <string.h>

#include "ptac_dop853.h"

#define EQ_RTOL 1e-12
#define EQ_NSTEPS 1000000L
#define EQ_MAX_BISECT 200
#define EQ_MAX_STUCK PTAC_EQ_MAX_STUCK             /* ptac_shared.h: equations.MAX_STUCK */
#define EQ_CHECKS_PER_STEP PTAC_EQ_CHECKS_PER_STEP /* ptac_shared.h: equations.CHECKS_PER_STEP (steps <= h / 8) */

typedef struct {
    const double *p;
    double u;
    double s[PTAC_EQ_NS_ARRAY];
    long left;  /* the evaluation budget left */
    int failed; /* an evaluation gave a non-finite value */
} EqRhs;

static void eq_rhs(void *ctx, int n, double t, const double *y, double *f) {
    EqRhs *r = (EqRhs *)ctx;
    int i;
    if (r->left <= 0) {
        for (i = 0; i < n; ++i) f[i] = NAN;
        return;
    }
    r->left -= 1;
    ptac_eq_rhs(t, y, r->u, r->p, r->s, f);
    for (i = 0; i < n; ++i) {
        if (!isfinite(f[i])) r->failed = 1;
    }
}

static double sgn(double v) { return (double)((v > 0.0) - (v < 0.0)); }

/* initial_signs of core/equations.py */
static void initial_signs(EqRhs *r, double t, const double *x, double t_end) {
    double g[PTAC_EQ_NS_ARRAY], f[PTAC_EQ_N], ahead[PTAC_EQ_N], eta;
    int k, i, zero = 0;
    ptac_eq_signs(t, x, r->u, r->p, r->s);
    for (k = 0; k < PTAC_EQ_NS; ++k) zero |= r->s[k] == 0.0;
    if (!zero) return;
    eta = 1e-9 * (t_end - t > 0.0 ? t_end - t : 0.0);
    if (eta == 0.0) eta = 1e-300;
    eq_rhs(r, PTAC_EQ_N, t, x, f);
    for (i = 0; i < PTAC_EQ_N; ++i) ahead[i] = x[i] + eta * f[i];
    ptac_eq_switches(t + eta, ahead, r->u, r->p, r->s, g);
    for (k = 0; k < PTAC_EQ_NS; ++k)
        if (r->s[k] == 0.0) r->s[k] = sgn(g[k]);
}

/* _integrate: DOP853 from (a, y) to b, y in place; *reached the end. 0, or the DOP853 status. */
static int integrate(EqRhs *r, double a, double b, double *y, double atol, PtacDopSolout solout, void *sctx,
                     double hmax, double *reached) {
    double x = a, f[PTAC_EQ_N];
    int i, idid;
    if (b - a <= 1e3 * DBL_EPSILON * (fabs(a) > fabs(b) ? fabs(a) : fabs(b))) { /* one Euler step */
        eq_rhs(r, PTAC_EQ_N, a, y, f);
        for (i = 0; i < PTAC_EQ_N; ++i) y[i] = y[i] + (b - a) * f[i];
        *reached = b;
        for (i = 0; i < PTAC_EQ_N; ++i)
            if (!isfinite(y[i])) return 1;
        return 0;
    }
    idid = ptac_dop853_h0(eq_rhs, r, PTAC_EQ_N, &x, y, b, EQ_RTOL, atol, EQ_NSTEPS, solout, sctx,
                          hmax > 0.0 && hmax < b - a ? hmax : b - a, hmax);
    *reached = x;
    if (idid < 0) return idid;
    for (i = 0; i < PTAC_EQ_N; ++i)
        if (!isfinite(y[i])) return idid;
    return 0;
}

/* The solout of a piece: the last accepted point, and the first one where a sign changed. */
typedef struct {
    EqRhs *r;
    double a;
    double tl, yl[PTAC_EQ_N]; /* the last accepted point before the crossing */
    double tr, yr[PTAC_EQ_N]; /* the first one after it */
    int hit[PTAC_EQ_NS_ARRAY];
    int any;
} Watch;

static int crossed(EqRhs *r, double t, const double *y, int *hit) {
    double g[PTAC_EQ_NS_ARRAY];
    int k, any = 0;
    ptac_eq_switches(t, y, r->u, r->p, r->s, g);
    for (k = 0; k < PTAC_EQ_NS; ++k) {
        hit[k] = r->s[k] * g[k] < 0 || (r->s[k] == 0.0 && g[k] != 0.0);
        any |= hit[k];
    }
    return any;
}

static int watch(void *ctx, double t, const double *y) {
    Watch *w = (Watch *)ctx;
    if (t <= w->a) return 0;
    if (crossed(w->r, t, y, w->hit)) {
        w->any = 1;
        w->tr = t;
        memcpy(w->yr, y, sizeof w->yr);
        return 1;
    }
    w->tl = t;
    memcpy(w->yl, y, sizeof w->yl);
    return 0;
}

/* _locate: narrow the crossing of g_k in (tl, tr] (Illinois); the right end in *t, *y. */
static int locate(EqRhs *r, int k, const Watch *w, double atol, double *t_out, double *y_out) {
    double tl = w->tl, tr = w->tr, yl[PTAC_EQ_N], yr[PTAC_EQ_N], ym[PTAC_EQ_N], g[PTAC_EQ_NS_ARRAY];
    double sk = r->s[k] != 0.0 ? r->s[k] : 1.0, gl, gr, gm, tm, width, reached, scale;
    int it, side = 0, status;
    memcpy(yl, w->yl, sizeof yl);
    memcpy(yr, w->yr, sizeof yr);
    ptac_eq_switches(tl, yl, r->u, r->p, r->s, g);
    gl = sk * g[k];
    ptac_eq_switches(tr, yr, r->u, r->p, r->s, g);
    gr = sk * g[k];
    if (r->s[k] == 0.0) {
        gl = 0.0;
        gr = -fabs(gr);
    }
    for (it = 0; it < EQ_MAX_BISECT; ++it) {
        width = tr - tl;
        scale = fabs(tl) > fabs(tr) ? fabs(tl) : fabs(tr);
        if (scale < 1e-300) scale = 1e-300;
        if (width <= 4.0 * DBL_EPSILON * scale) break;
        tm = gl != gr ? tr - gr * width / (gr - gl) : 0.5 * (tl + tr);
        if (!(tl < tm && tm < tr)) tm = 0.5 * (tl + tr);
        memcpy(ym, yl, sizeof ym);
        status = integrate(r, tl, tm, ym, atol, NULL, NULL, 0.0, &reached);
        if (status) return status;
        ptac_eq_switches(tm, ym, r->u, r->p, r->s, g);
        gm = sk * g[k];
        if (r->s[k] == 0.0) gm = gm != 0.0 ? -fabs(gm) : 0.0;
        if (gm < 0) {
            tr = tm, gr = gm;
            memcpy(yr, ym, sizeof yr);
            if (side == -1) gl *= 0.5;
            side = -1;
        } else {
            tl = tm, gl = gm;
            memcpy(yl, ym, sizeof yl);
            if (side == 1) gr *= 0.5;
            side = 1;
        }
    }
    *t_out = tr;
    memcpy(y_out, yr, sizeof yr);
    return 0;
}

int ptac_eqplant_check(const double *p, char *msg, size_t len) {
    char v[32];
    int j;
    for (j = 0; j < PTAC_EQ_NP; ++j) {
        if (!isfinite(p[j])) {
            ptac_msg(msg, len, "%s = %s: must be finite", ptac_eq_param_names[j], ptac_repr(p[j], v));
            return -1;
        }
    }
    if (len > 0) msg[0] = '\0';
    return 0;
}

/* step_with_events of core/equations.py, with the refusals of PtacPlant.step. */
int ptac_eqplant_step(const double *p, double t, double h, double u, double *x, long max_evals, char *msg,
                      size_t len) {
    double xs[PTAC_EQ_N], y[PTAC_EQ_N], f0[PTAC_EQ_N], a = t, t_end = t + h, m, atol, reached;
    double tk[PTAC_EQ_NS_ARRAY] = {0.0}, yk[PTAC_EQ_NS_ARRAY][PTAC_EQ_N] = {{0.0}}, g[PTAC_EQ_NS_ARRAY] = {0.0};
    char r1[32], r2[32], r3[32], why[PTAC_MSG_LEN];
    EqRhs r;
    Watch w;
    int i, k, status = 0, events = 0, stuck = 0, first;
    double last_event = -HUGE_VAL;
    if (len > 0) msg[0] = '\0';
    if (!isfinite(u)) {
        ptac_msg(msg, len, "u = %s: input must be finite", ptac_repr(u, r1));
        return -1;
    }
    if (!(isfinite(t) && isfinite(h) && h >= 0)) {
        ptac_msg(msg, len, "t = %s, h = %s: t and h must be finite, h >= 0", ptac_repr(t, r1), ptac_repr(h, r2));
        return -1;
    }
    memset(&r, 0, sizeof r);
    r.p = p;
    r.u = u;
    r.left = max_evals;
    memcpy(xs, x, sizeof xs);
    if (h <= 0) return 0;
    initial_signs(&r, t, xs, t_end);
    why[0] = '\0';
    while (a < t_end) {
        m = 0.0; /* max(||x||_inf, (t_end - a) ||x'||_inf) (the finite entries), as step_with_events */
        for (i = 0; i < PTAC_EQ_N; ++i)
            if (fabs(xs[i]) > m) m = fabs(xs[i]);
        ptac_eq_rhs(a, xs, u, p, r.s, f0);
        for (i = 0; i < PTAC_EQ_N; ++i)
            if (isfinite(f0[i]) && (t_end - a) * fabs(f0[i]) > m) m = (t_end - a) * fabs(f0[i]);
        atol = EQ_RTOL * (m > 1e-300 ? m : 1e-300);
        memcpy(y, xs, sizeof y);
        if (PTAC_EQ_NS == 0) {
            status = integrate(&r, a, t_end, y, atol, NULL, NULL, 0.0, &reached);
            if (!status) memcpy(xs, y, sizeof xs);
            break;
        }
        memset(&w, 0, sizeof w);
        w.r = &r;
        w.a = a;
        w.tl = a;
        memcpy(w.yl, xs, sizeof w.yl);
        status = integrate(&r, a, t_end, y, atol, watch, &w, h / EQ_CHECKS_PER_STEP, &reached);
        if (status == 2) status = 0; /* interrupted by the watch: a sign changed */
        if (status) break;
        if (!w.any) {
            memcpy(xs, y, sizeof xs);
            break;
        }
        first = -1;
        for (k = 0; k < PTAC_EQ_NS && !status; ++k) {
            if (!w.hit[k]) continue;
            status = locate(&r, k, &w, atol, &tk[k], yk[k]);
            if (!status && (first < 0 || tk[k] < tk[first])) first = k;
        }
        if (status) break;
        a = tk[first];
        memcpy(xs, yk[first], sizeof xs);
        for (k = 0; k < PTAC_EQ_NS; ++k) { /* every argument whose crossing is the first one flips */
            if (!w.hit[k] || tk[k] != a) continue;
            if (r.s[k] != 0.0) {
                r.s[k] = -r.s[k];
            } else {
                ptac_eq_switches(a, xs, u, p, r.s, g);
                r.s[k] = sgn(g[k]);
            }
        }
        stuck = a - last_event <= 1e3 * DBL_EPSILON * (fabs(a) > 1e-300 ? fabs(a) : 1e-300) ? stuck + 1 : 0;
        last_event = a;
        if (stuck > EQ_MAX_STUCK) {
            ptac_msg(why, sizeof why,
                     "integration at t = %s: the switching arguments change sign again at once, %d times (a sliding "
                     "mode: the plant has no solution with a sign frozen there)",
                     ptac_repr(a, r1), EQ_MAX_STUCK);
            status = -1;
            break;
        }
        if (++events > PTAC_EQPLANT_MAX_EVENTS) {
            ptac_msg(why, sizeof why,
                     "integration on [%s, %s]: more than %d sign changes of its switching arguments (a sliding mode or "
                     "chattering; take smaller steps)",
                     ptac_repr(t, r1), ptac_repr(t_end, r2), PTAC_EQPLANT_MAX_EVENTS);
            status = -1;
            break;
        }
    }
    if (status) {
        if (r.left <= 0) {
            ptac_msg(why, sizeof why, "needs more than %ld right-hand-side evaluations (take smaller steps)", max_evals);
        } else if (why[0] == '\0' && r.failed) {
            ptac_msg(why, sizeof why, "integration failed: the right-hand side cannot be evaluated (not finite)");
        } else if (why[0] == '\0') {
            ptac_msg(why, sizeof why, "integration failed (DOP853 status %d)", status);
        }
        ptac_msg(msg, len, "plant %s over [%s, %s + %s]", why, ptac_repr(t, r1), ptac_repr(t, r2), ptac_repr(h, r3));
        return -1;
    }
    memcpy(x, xs, sizeof xs);
    return 0;
}
