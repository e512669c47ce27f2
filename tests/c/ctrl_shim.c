/* ctrl_shim.c - flat entry points over ptac_ctrl.h for tests/test_native_ctrl.py (ctypes).
 *
 * The controller lives in a caller-owned buffer of shim_size() bytes (ctypes need not know the
 * struct layout); parameters come in as two flat arrays (see shim_init), outputs go out as one
 * flat array [u, mu, gain, h_next, diag[NDIAG], est[Q + 2]].
 */
#include <math.h>
#include <string.h>

#include "ptac_ctrl.h"
#include "ptac_ctrl_impl.h"

#define SHIM_NOUT (4 + PTAC_NDIAG + PTAC_Q + 2)

void shim_dims(int *dims)
{
    dims[0] = PTAC_N;
    dims[1] = PTAC_Q;
    dims[2] = PTAC_NDIAG;
    dims[3] = PTAC_FORM;
    dims[4] = SHIM_NOUT;
}

size_t shim_size(void) { return ptac_ctrl_size(); }

/* reals: T, k[N], Gamma[Q], theta_hat0[Q], gamma_delta, gamma_rho, eps0, eps_decay,
 *        rate_exponential, rate_super_exponential, delta_hat0, rho_hat0, b_lower, b_upper,
 *        dtau, h_max, gain_factor, guard_dtau, rho_max, stage_dtau, adapt_norm
 * ints:  mode, b_sign, check_conditions, discretisation, substeps, fixed_step_guard, chain_substeps,
 *        hint_levels */
int shim_init(void *mem, const double *r, const int *i, double t0, char *msg, size_t len)
{
    PtacCtrlParams p;
    int j, at = 0;
    memset(&p, 0, sizeof p);
    p.T = r[at++];
    for (j = 0; j < PTAC_N; ++j) p.k[j] = r[at++];
    for (j = 0; j < PTAC_Q; ++j) p.Gamma[j] = r[at++];
    for (j = 0; j < PTAC_Q; ++j) p.theta_hat0[j] = r[at++];
    p.gamma_delta = r[at++];
    p.gamma_rho = r[at++];
    p.eps0 = r[at++];
    p.eps_decay = r[at++];
    p.rate_exponential = r[at++];
    p.rate_super_exponential = r[at++];
    p.delta_hat0 = r[at++];
    p.rho_hat0 = r[at++];
    p.b_lower = r[at++];
    p.b_upper = r[at++];
    p.dtau = r[at++];
    p.h_max = r[at++];
    p.gain_factor = r[at++];
    p.guard_dtau = r[at++];
    p.rho_max = r[at++];
    p.stage_dtau = r[at++];
    p.adapt_norm = r[at++];
    p.mode = i[0];
    p.b_sign = i[1];
    p.check_conditions = i[2];
    p.discretisation = i[3];
    p.substeps = i[4];
    p.fixed_step_guard = i[5];
    p.chain_substeps = i[6];
    p.hint_levels = i[7];
    return ptac_ctrl_init((PtacCtrl *)mem, &p, t0, msg, len);
}

static void flatten(const PtacCtrlOut *o, double *out)
{
    int j, at = 0;
    out[at++] = o->u;
    out[at++] = o->mu;
    out[at++] = o->gain;
    out[at++] = o->h_next;
    for (j = 0; j < PTAC_NDIAG; ++j) out[at++] = o->diag[j];
    for (j = 0; j < PTAC_Q + 2; ++j) out[at++] = o->est[j];
}

/* the *_exc calls: 0, or -1 with msg = the exception Python raises there */
int shim_output(void *mem, double *out, char *msg, size_t len)
{
    PtacCtrlOut o;
    int rc = ptac_ctrl_output_exc((PtacCtrl *)mem, &o, msg, len);
    flatten(&o, out);
    return rc;
}

int shim_oracle_output(void *mem, double h, double *out, char *msg, size_t len)
{
    PtacCtrlOut o;
    int rc = ptac_ctrl_oracle_output_exc((PtacCtrl *)mem, h, &o, msg, len);
    flatten(&o, out);
    return rc;
}

/* the plain calls (no exception report) */
void shim_output_plain(void *mem, double *out)
{
    PtacCtrlOut o;
    ptac_ctrl_output((PtacCtrl *)mem, &o);
    flatten(&o, out);
}

/* the refusal of the current output (SampleOutput.refusal: '' if none); 0, or -1 where
 * Python raises out of output() (msg then that exception) */
int shim_refusal(void *mem, char *msg, size_t len)
{
    PtacCtrlOut o;
    int rc = ptac_ctrl_output_exc((PtacCtrl *)mem, &o, msg, len);
    if (rc == 0) ptac_msg(msg, len, "%s", o.refusal);
    return rc;
}

void shim_estimates_plain(void *mem, double *est) { ptac_ctrl_estimates((PtacCtrl *)mem, est); }

void shim_set_input(void *mem, int i, double v) { ptac_ctrl_set_input((PtacCtrl *)mem, i, v); }
double shim_get_input(void *mem, int i) { return ptac_ctrl_get_input((const PtacCtrl *)mem, i); }
double shim_time(void *mem) { return ptac_ctrl_time((const PtacCtrl *)mem); }
int shim_x_error(void *mem, char *msg, size_t len) { return ptac_ctrl_x_error((const PtacCtrl *)mem, msg, len); }
int shim_estimates(void *mem, double *est, char *msg, size_t len)
{
    return ptac_ctrl_estimates_exc((PtacCtrl *)mem, est, msg, len);
}
int shim_step(void *mem, double t, double h, char *msg, size_t len) { return ptac_ctrl_step((PtacCtrl *)mem, t, h, msg, len); }
int shim_pop_warning(void *mem, char *msg, size_t len) { return ptac_ctrl_pop_warning((PtacCtrl *)mem, msg, len); }
int shim_check_state(void *mem, char *msg, size_t len) { return ptac_ctrl_check_state((const PtacCtrl *)mem, msg, len); }

/* The measured lower bound of the input gain (implicit law): out = [has gain_meas, gain_meas,
 * has gain_pred, gain_pred[0..2]], absent values 0. */
void shim_gain(void *mem, double *out)
{
    const PtacCtrl *c = (const PtacCtrl *)mem;
    out[0] = c->has_gain_meas;
    out[1] = c->has_gain_meas ? c->gain_meas : 0.0;
    out[2] = c->has_gain_pred;
    out[3] = c->has_gain_pred ? c->gain_pred[0] : 0.0;
    out[4] = c->has_gain_pred ? c->gain_pred[1] : 0.0;
    out[5] = c->has_gain_pred ? c->gain_pred[2] : 0.0;
}

/* Corrupt one field of a state (for the check_state tests): 0 time, 1 est[0], 2 h_last (and
 * marks it present), 3 anchor_t (and marks it present), 4 guard_t (and marks it present),
 * 5 the has_anchor flag (value cast to int), 6 k[1] of the stored parameters, 7 the stored
 * rate (a derived value), 8 x[0], 9 gain_pred[1] = w (and marks it present), 10 gain_meas (and
 * marks it present), 11 the has_gain_pred flag (value cast to int). */
void shim_corrupt(void *mem, int which, double value)
{
    PtacCtrl *c = (PtacCtrl *)mem;
    switch (which) {
    case 0: c->time = value; break;
    case 1: c->est[0] = value; break;
    case 2: c->h_last = value; c->has_h_last = 1; break;
    case 3: c->anchor_t = value; c->has_anchor = 1; break;
    case 4: c->guard_t = value; c->has_guard = 1; break;
    case 5: c->has_anchor = (int)value; break;
    case 6: c->p.k[PTAC_N > 1 ? 1 : 0] = value; break;
    case 7: c->rate = value; break;
    case 8: c->x[0] = value; break;
    case 9: c->gain_pred[1] = value; c->has_gain_pred = 1; break;
    case 10: c->gain_meas = value; c->has_gain_meas = 1; break;
    case 11: c->has_gain_pred = (int)value; break;
    default: break;
    }
}

/* Setup entry points of tests/test_c_statics_ctrl.py (the statics called one by one on a
 * controller shim_init made). shim_set_history: the fields predicted_step reads (time,
 * steps = (h_prev, h_last) with their presence, followed, known_step with its presence). */
void shim_set_history(void *mem, double time, int has_prev, double h_prev, int has_last, double h_last, int followed,
                      int has_known, double known_step)
{
    PtacCtrl *c = (PtacCtrl *)mem;
    c->time = time;
    c->has_h_prev = has_prev;
    c->h_prev = has_prev ? h_prev : 0.0;
    c->has_h_last = has_last;
    c->h_last = has_last ? h_last : 0.0;
    c->followed = followed;
    c->has_known = has_known;
    c->known_step = has_known ? known_step : 0.0;
}

/* The fields gain_measurement and gain_interval read: gain_pred = [t_end, w, g u] (has_pred = 0:
 * None), gain_meas (has_meas = 0: None), and the sample (time, x, est). */
void shim_set_gain(void *mem, int has_pred, const double *pred, int has_meas, double meas, double time, const double *x,
                   const double *est)
{
    PtacCtrl *c = (PtacCtrl *)mem;
    int j;
    c->has_gain_pred = has_pred;
    for (j = 0; j < 3; ++j) c->gain_pred[j] = has_pred ? pred[j] : 0.0;
    c->has_gain_meas = has_meas;
    c->gain_meas = has_meas ? meas : 0.0;
    c->time = time;
    for (j = 0; j < PTAC_N; ++j) c->x[j] = x[j];
    for (j = 0; j < PTAC_NEST; ++j) c->est[j] = est[j];
}

#if PTAC_FORM == PTAC_FORM_NORMAL
/* FilterCoefficients.c[j] (dot = 0) or .cdot[j] (dot = 1) of the controller: its PtacPoly. */
const void *shim_filter(const void *mem, int j, int dot)
{
    const PtacCtrl *c = (const PtacCtrl *)mem;
    return dot ? (const void *)&c->fc_cdot[j] : (const void *)&c->fc_c[j];
}
#endif
