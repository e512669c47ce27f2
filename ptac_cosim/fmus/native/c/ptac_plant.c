/* ptac_plant.c - see ptac_plant.h: the paper's plants (ptac_cosim/core/plants.py), the plant step
 * (ptac_cosim/core/stepping.py::plant_step) and the plant FMU's doStep (plants/ptac_plant.py,
 * PtacPlant.step and _Guarded), in C99 without allocation or mutable globals.
 *
 * The integrator (ptac_dop853.c, moved there unchanged) is a port of DOP853 (E. Hairer, G. Wanner: Solving Ordinary Differential
 * Equations I, Springer 1993; the code dop853.f, and SciPy's C translation of it in
 * scipy/integrate/src/dop.c) as scipy.integrate.ode(...).set_integrator("dop853") runs it:
 * scalar tolerances (itol = 0), no dense output (iout = 0), nsteps = nmax = 1e6, and SciPy's
 * defaults safe = 0.9, fac1 = dfactor = 0.3, fac2 = ifactor = 6, beta = 0, hmax = xend - x,
 * the initial step from HINIT, nstiff = 1000. The arithmetic is written in the order of the
 * original, so that the same decisions (accept, reject, the next h) are taken and the results
 * agree with SciPy's to the last bits when the same libm is used.
 *
 * SciPy >= 1.17 runs its C translation (dop.c), which differs from dop853.f in two places:
 * a rejected step takes h / min(1/fac1, (1/fac1) / safe) (dop853.f: h / min(1/fac1, fac11 / safe),
 * fac11 = err**(1/8)), and uround = 2.220446049250313e-16 (dop853.f: 2.3e-16). This file follows
 * the SciPy that the Python FMUs run here (1.17); define PTAC_DOP853_FORTRAN to get dop853.f
 * (SciPy < 1.17).
 */
#include "ptac_plant.h"

#include <math.h>

#include "ptac_dop853.h"
#include <string.h>

#define PTAC_PLANT_PI 3.141592653589793   /* math.pi */
#define PTAC_PLANT_2P53 9007199254740992.0 /* 2.0**53 */
#define PTAC_PLANT_RTOL 1e-12             /* plant_step's rtol */
#define PTAC_PLANT_NSTEPS 1000000L        /* plant_step's nsteps */

/* ------------------------------------------------------------------ the plants' data */
/* Benchmark and WingRock (core/plants.py): field names and defaults in declaration order. */
static const char *const BENCHMARK_NAMES[9] = {"theta0", "a_cos", "w_cos", "a_sin", "a_sgn",
                                               "w_sgn",  "b0",    "b_amp", "b_omega"};
static const double BENCHMARK_DEFAULTS[9] = {1.0, 0.6, 40.0, 0.2, 0.2, 20.0, 1.4, 0.2, 10.0};
static const char *const WING_ROCK_NAMES[6] = {"theta1", "theta2", "a_theta", "omega", "b0", "b_amp"};
static const double WING_ROCK_DEFAULTS[6] = {-26.6667, 0.67485, 0.2, 3.0, 2.0, 0.2};

/* Benchmark.n, WingRock.n */
int ptac_plant_n(int kind) {
    return kind == PTAC_PLANT_BENCHMARK ? 3 : kind == PTAC_PLANT_WING_ROCK ? 2 : 0;
}

/* len(dataclasses.fields(cls)) */
int ptac_plant_ndata(int kind) {
    return kind == PTAC_PLANT_BENCHMARK ? 9 : kind == PTAC_PLANT_WING_ROCK ? 6 : 0;
}

/* dataclasses.fields(cls)[i].name */
const char *ptac_plant_data_name(int kind, int i) {
    if (i < 0 || i >= ptac_plant_ndata(kind)) return NULL;
    return kind == PTAC_PLANT_BENCHMARK ? BENCHMARK_NAMES[i] : WING_ROCK_NAMES[i];
}

/* cls() : the dataclass defaults (the paper's data); unused slots 0. */
void ptac_plant_defaults(PtacPlant *p, int kind) {
    int i, nd = ptac_plant_ndata(kind);
    p->kind = kind;
    for (i = 0; i < PTAC_PLANT_MAX_DATA; ++i)
        p->data[i] = i >= nd ? 0.0 : kind == PTAC_PLANT_BENCHMARK ? BENCHMARK_DEFAULTS[i] : WING_ROCK_DEFAULTS[i];
}

/* PlantModel.__post_init__ (gains.check_finite on each field, in order): the first non-finite
 * field raises ParameterError(name, value, "must be finite"). */
int ptac_plant_check(const PtacPlant *p, char *msg, size_t len) {
    int i, nd = ptac_plant_ndata(p->kind);
    char v[32];
    if (nd == 0) {
        ptac_msg(msg, len, "plant kind = %d: unknown plant (known: benchmark, wing-rock)", p->kind);
        return -1;
    }
    for (i = 0; i < nd; ++i) {
        if (!isfinite(p->data[i])) {
            ptac_msg(msg, len, "%s = %s: must be finite", ptac_plant_data_name(p->kind, i), ptac_repr(p->data[i], v));
            return -1;
        }
    }
    if (len > 0) msg[0] = '\0';
    return 0;
}

/* PlantModel.switch_omega: Benchmark.w_sgn, WingRock.omega. */
double ptac_plant_switch_omega(const PtacPlant *p) {
    return p->kind == PTAC_PLANT_BENCHMARK ? p->data[5] : p->data[3];
}

/* ------------------------------------------------------------------ the right-hand sides */
/* Python's math.sin / math.cos raise ValueError("math domain error") where the C result is NaN
 * for a non-NaN argument (an infinite one): *bad records it. */
PTAC_STATIC double py_sin(double a, int *bad) {
    double r = sin(a);
    if (isnan(r) && !isnan(a)) *bad = 1;
    return r;
}

PTAC_STATIC double py_cos(double a, int *bad) {
    double r = cos(a);
    if (isnan(r) && !isnan(a)) *bad = 1;
    return r;
}

/* Benchmark.dynamics_point and WingRock.dynamics_point, in their order of operations (the sign
 * as _sgn_point gives it: the branch, or sgn(sin(omega t)) for branch = NaN). 1 if the
 * Python would have raised (math.sin/cos of an infinite argument), 0 otherwise. */
PTAC_STATIC int dynamics(const PtacPlant *p, double t, const double *x, double u, double branch, double *dx) {
    const double *d = p->data;
    int bad = 0;
    if (p->kind == PTAC_PLANT_BENCHMARK) {
        double x1 = x[0], x2 = x[1], x3 = x[2], sgn, th;
        if (isnan(branch)) { /* _sgn_point calls math.sin */
            double v = py_sin(d[5] * t, &bad);
            sgn = (double)((v > 0) - (v < 0));
        } else {
            sgn = branch;
        }
        th = d[0] + d[1] * py_cos(d[2] * x1 * t, &bad) + d[3] * py_sin(x3 * x3 * t, &bad) + d[4] * sgn;
        dx[0] = x2 + th * x1;
        dx[1] = x3;
        dx[2] = (d[6] + d[7] * py_cos(d[8] * t, &bad)) * u;
    } else {
        double x1 = x[0], x2 = x[1], sgn, scale, b;
        if (isnan(branch)) {
            double v = py_sin(d[3] * t, &bad);
            sgn = (double)((v > 0) - (v < 0));
        } else {
            sgn = branch;
        }
        scale = 1.0 + d[2] * sgn;
        b = d[4] + d[5] * sgn * py_cos(t, &bad);
        dx[0] = x2;
        dx[1] = b * u + d[0] * scale * x1 + d[1] * scale * x2;
    }
    return bad;
}

/* PlantModel.dynamics_point (the C values; where the Python raises, the C result has NaN;
 * dx is left as it is for an unknown kind). */
void ptac_plant_dynamics(const PtacPlant *p, double t, const double *x, double u, double branch, double *dx) {
    if (p->kind == PTAC_PLANT_BENCHMARK || p->kind == PTAC_PLANT_WING_ROCK) {
        (void)dynamics(p, t, x, u, branch, dx);
    }
}

/* The right-hand side handed to the integrator: plant_step's lambda through _Guarded
 * (plants/ptac_plant.py): every evaluation past the budget, and every one the Python would have
 * raised on, gives NaN (which makes DOP853 reject the step); the budget counts across a doStep. */
typedef struct {
    const PtacPlant *plant;
    double u, branch;
    long left;          /* _Guarded.left */
    long calls;         /* evaluations called (past the budget included) */
    int failed;         /* _Guarded.failure != "" ("ValueError: math domain error") */
} Rhs;

static void rhs_eval(Rhs *r, int n, double t, const double *y, double *f) {
    int i;
    r->calls += 1;
    if (r->left <= 0) {
        for (i = 0; i < n; ++i) f[i] = NAN;
        return;
    }
    r->left -= 1;
    if (dynamics(r->plant, t, y, r->u, r->branch, f)) {
        r->failed = 1;
        for (i = 0; i < n; ++i) f[i] = NAN;
    }
}

/* ------------------------------------------------------------------ DOP853 (ptac_dop853.c) */
static void rhs_cb(void *ctx, int n, double t, const double *y, double *f) { rhs_eval((Rhs *)ctx, n, t, y, f); }

static int dop853(Rhs *r, int n, double *x, double *y, double xend, double rtoli, double atoli, long nmax) {
    return ptac_dop853(rhs_cb, r, n, x, y, xend, rtoli, atoli, nmax, NULL, NULL);
}

/* ------------------------------------------------------------------ switching and stepping */
/* _switches(omega, t0, t1) of core/plants.py: the candidates m * period, m = m0, m0 + 1, ..., m1
 * (np.arange(m0, m1 + 1) * period, period = pi / |omega|), of which those strictly inside (t0, t1)
 * are the instants. 1 with *m0, *m1, *period set; 0 if there is none (omega = 0 or t1 <= t0);
 * -1 if m0 or m1 is beyond 2**53 (m + 1 not exact; ptac_plant_step refuses such steps before). */
PTAC_STATIC int switch_range(double omega, double t0, double t1, double *m0, double *m1, double *period) {
    if (omega == 0 || t1 <= t0) return 0;
    *period = PTAC_PLANT_PI / fabs(omega);
    *m0 = floor(t0 / *period) + 1.0;
    *m1 = ceil(t1 / *period) - 1.0;
    if (!(fabs(*m0) < PTAC_PLANT_2P53 && fabs(*m1) < PTAC_PLANT_2P53)) return -1; /* m not exact */
    return 1;
}

/* PlantModel.switching_times */
int ptac_plant_switching_times(const PtacPlant *p, double t0, double t1, double *ts, int max_ts) {
    double m, m0, m1, period, s;
    int k = 0, status = switch_range(ptac_plant_switch_omega(p), t0, t1, &m0, &m1, &period);
    if (status <= 0) return status;
    for (m = m0; m <= m1; m += 1.0) {
        s = m * period;
        if (s > t0 && s < t1) {
            if (k >= max_ts) return -1;
            ts[k++] = s;
        }
    }
    return k;
}

/* PlantModel.branch: float(np.sign(np.sin(switch_omega * 0.5 * (t0 + t1)))) */
double ptac_plant_branch(const PtacPlant *p, double t0, double t1) {
    double v = sin(ptac_plant_switch_omega(p) * 0.5 * (t0 + t1));
    if (isnan(v)) return NAN;
    return (double)((v > 0) - (v < 0));
}

/* One smooth piece [a, b] of plant_step: atol = rtol * max(||x||_inf, 1e-300) of the state at a,
 * DOP853 (ode(...).set_integrator("dop853", rtol, atol, nsteps=1e6)) with the branch frozen.
 * 0, or the DOP853 status (IDID, 1 with a non-finite y) of a failed piece; x advanced on success. */
static int plant_piece(Rhs *r, int n, double a, double b, double *x) {
    double y[PTAC_PLANT_MAX_N] = {0.0}, xa = a, m = 0.0, atol;
    int i, idid;
    r->branch = ptac_plant_branch(r->plant, a, b);
    for (i = 0; i < n; i++) {
        if (fabs(x[i]) > m) m = fabs(x[i]); /* np.max(np.abs(x)) */
        y[i] = x[i];
    }
    atol = PTAC_PLANT_RTOL * (1e-300 > m ? 1e-300 : m);
    idid = dop853(r, n, &xa, y, b, PTAC_PLANT_RTOL, atol, PTAC_PLANT_NSTEPS);
    if (idid < 0) return idid; /* not solver.successful() */
    for (i = 0; i < n; i++)
        if (!isfinite(y[i])) return idid;
    for (i = 0; i < n; i++) x[i] = y[i];
    return 0;
}

/* stepping.plant_step: [t, t + h] split at the switching instants inside it, each piece with
 * b > a integrated by plant_piece. 0 with x advanced, or the failed piece's status, [*fa, *fb]. */
static int plant_step(Rhs *r, double t, double h, double *x, double *fa, double *fb) {
    const int n = ptac_plant_n(r->plant->kind);
    const double t_end = t + h;
    double m, m0 = 0.0, m1 = -1.0, period = 0.0, s, a = t;
    int status;
    if (switch_range(ptac_plant_switch_omega(r->plant), t, t_end, &m0, &m1, &period) < 0) {
        *fa = t, *fb = t_end;
        return -1; /* not reached from ptac_plant_step_ex (|omega t| < 2**53) */
    }
    for (m = m0; m <= m1; m += 1.0) {
        s = m * period;
        if (!(s > t && s < t_end)) continue; /* ts[(ts > t0) & (ts < t1)] */
        if (s > a) {
            status = plant_piece(r, n, a, s, x);
            if (status) {
                *fa = a, *fb = s;
                return status;
            }
        }
        a = s;
    }
    if (t_end > a) {
        status = plant_piece(r, n, a, t_end, x);
        if (status) {
            *fa = a, *fb = t_end;
            return status;
        }
    }
    return 0;
}

/* PtacPlant.step of plants/ptac_plant.py (u held; the refusals of step and _too_much, the
 * budget of _Guarded), with the budget max_evals instead of MAX_EVALS. */
int ptac_plant_step_ex(const PtacPlant *p, double t, double h, double u, double *x, long max_evals, long *evals,
                       char *msg, size_t len) {
    const int n = ptac_plant_n(p->kind);
    const char *name = p->kind == PTAC_PLANT_BENCHMARK ? "w_sgn" : "omega"; /* SWITCH_PARAM */
    double omega, tmax, count, xs[PTAC_PLANT_MAX_N] = {0.0}, fa = 0.0, fb = 0.0;
    char r1[32], r2[32], r3[32], why[PTAC_MSG_LEN];
    Rhs r;
    int i, status;
    if (evals) *evals = 0;
    if (len > 0) msg[0] = '\0';
    if (n == 0) {
        ptac_msg(msg, len, "plant kind = %d: unknown plant (known: benchmark, wing-rock)", p->kind);
        return -1;
    }
    if (!isfinite(u)) {
        ptac_msg(msg, len, "u = %s: input must be finite", ptac_repr(u, r1));
        return -1;
    }
    if (!(isfinite(t) && isfinite(h) && h >= 0)) { /* SafeSlave.do_step refuses these before step */
        ptac_msg(msg, len, "t = %s, h = %s: t and h must be finite, h >= 0", ptac_repr(t, r1), ptac_repr(h, r2));
        return -1;
    }
    /* _too_much */
    omega = fabs(ptac_plant_switch_omega(p));
    tmax = fabs(t + h) > fabs(t) ? fabs(t + h) : fabs(t);
    if (omega * tmax >= PTAC_PLANT_2P53) {
        ptac_msg(msg, len, "t = %s: must keep |%s t| < 2**53 (%s = %s) to resolve the switching instants",
                 ptac_repr(t, r1), name, name, ptac_repr(omega, r2));
        return -1;
    }
    count = omega * h / PTAC_PLANT_PI;
    if (count > PTAC_PLANT_MAX_SWITCHES) {
        ptac_msg(msg, len,
                 "h = %s: must hold at most %d switching instants of sgn(sin(%s t)) (%s = %s: %s in this step; "
                 "take smaller steps)",
                 ptac_repr(h, r1), PTAC_PLANT_MAX_SWITCHES, name, name, ptac_repr(omega, r2), ptac_fmt_g(count, 3, r3));
        return -1;
    }
    /* model = _Guarded(self._model, MAX_EVALS); x = plant_step(model, t, h, x, u) */
    r.plant = p;
    r.u = u;
    r.branch = NAN;
    r.left = max_evals;
    r.calls = 0;
    r.failed = 0;
    for (i = 0; i < n; i++) xs[i] = x[i];
    status = plant_step(&r, t, h, xs, &fa, &fb);
    if (evals) *evals = r.calls;
    if (status) {
        if (r.left <= 0) {
            ptac_msg(why, sizeof why, "needs more than %ld right-hand-side evaluations (take smaller steps)", max_evals);
        } else if (r.failed) {
            ptac_msg(why, sizeof why,
                     "integration failed: the right-hand side cannot be evaluated (ValueError: math domain error)");
        } else {
            ptac_msg(why, sizeof why, "integration failed on [%s, %s] (DOP853 status %d)", ptac_repr(fa, r1),
                     ptac_repr(fb, r2), status);
        }
        ptac_msg(msg, len, "plant %s over [%s, %s + %s]", why, ptac_repr(t, r1), ptac_repr(t, r2), ptac_repr(h, r3));
        return -1;
    }
    for (i = 0; i < n; i++) x[i] = xs[i];
    return 0;
}

/* PtacPlant.step of plants/ptac_plant.py: doStep with u held, MAX_EVALS evaluations at most. */
int ptac_plant_step(const PtacPlant *p, double t, double h, double u, double *x, char *msg, size_t len) {
    return ptac_plant_step_ex(p, t, h, u, x, PTAC_PLANT_MAX_EVALS, NULL, msg, len);
}
