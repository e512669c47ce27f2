/* ptac_ctrl_fmu.c - the controller FMU's model (ptac_model.h) over ptac_ctrl.h: the map from
 * the FMU's variables to the sampled controller, with the messages of fmu_src/ptac_controller.py.
 *
 * Variables (the generated table): the parameters (PtacCtrlParams), the inputs x1..xn (index
 * i), the outputs (PTAC_OUT_* codes of ptac_ctrl_fmu.h). Before initialization, and in an
 * instance refused at exitInitializationMode, the estimates read their initial values, h_next
 * reads h_max and the other outputs 0. A read of u (or of any output but the estimates) with a
 * non-finite input is refused, logged, and reads 0; the doStep then refuses the step. A read
 * the Python core would end with an ArithmeticError (an overflow) is refused the same way. Where
 * the controller refuses its output (a non-finite stage, estimate or chain prediction, named:
 * PtacCtrlOut.refusal), a read of u logs that reason as an Error and reads 0, the other outputs
 * read their values (a non-finite one is refused and reads 0), and the doStep is refused
 * (Discard) with the same text. No output ever reads a non-finite value.
 *
 * The model block: this file's head (parameters, the inputs before initialization) and, 16-byte
 * aligned after it, the controller (PtacCtrl, plain data of ptac_ctrl_size() bytes).
 */
#include <math.h>
#include <string.h>

#include "ptac_ctrl_fmu.h"
#include "ptac_model.h"

typedef struct {
    PtacCtrlParams p;
    double x[PTAC_N]; /* the inputs before initialization (afterwards the controller's) */
    int running;      /* initialized with valid parameters: the controller is set up */
} CtrlHead;

#define CTRL_AT ((sizeof(CtrlHead) + 15u) & ~(size_t)15u)

static PtacCtrl *ctrl_of(void *m) { return (PtacCtrl *)((char *)m + CTRL_AT); }
static const PtacCtrl *cctrl_of(const void *m) { return (const PtacCtrl *)((const char *)m + CTRL_AT); }

size_t ptac_model_size(void) { return CTRL_AT + ptac_ctrl_size(); }

void *ptac_model_params(void *m) { return &((CtrlHead *)m)->p; }

void ptac_model_reset(void *m) {
    CtrlHead *h = (CtrlHead *)m;
    int i;
    for (i = 0; i < PTAC_N; ++i) h->x[i] = 0.0;
    h->running = 0;
}

/* Log the controller's queued warnings (the guard, ConditionWarning); PTAC_WARNING if any. */
static int flush_warnings(void *m, PtacFmu *log) {
    char msg[PTAC_MSG_LEN];
    int status = PTAC_OK;
    while (ptac_ctrl_pop_warning(ctrl_of(m), msg, sizeof msg) == 0) {
        ptac_log(log, PTAC_WARNING, "%s", msg);
        status = PTAC_WARNING;
    }
    return status;
}

int ptac_model_exit_init(void *m, double t0, PtacFmu *log, char *msg, size_t len) {
    CtrlHead *h = (CtrlHead *)m;
    char why[PTAC_MSG_LEN];
    int i;
    if (ptac_ctrl_init(ctrl_of(m), &h->p, t0, why, sizeof why) != 0) {
        ptac_msg(msg, len, "invalid parameter: %s", why);
        return PTAC_ERROR;
    }
    for (i = 0; i < PTAC_N; ++i) ptac_ctrl_set_input(ctrl_of(m), i, h->x[i]);
    h->running = 1;
    return flush_warnings(m, log); /* violated theorem conditions with check_conditions = false */
}

double ptac_model_get_input(const void *m, int index) {
    const CtrlHead *h = (const CtrlHead *)m;
    return h->running ? ptac_ctrl_get_input(cctrl_of(m), index) : h->x[index];
}

void ptac_model_set_input(void *m, int index, double value) {
    CtrlHead *h = (CtrlHead *)m;
    if (h->running)
        ptac_ctrl_set_input(ctrl_of(m), index, value);
    else
        h->x[index] = value;
}

/* An output before the controller runs: the start values. */
static double start_output(const CtrlHead *h, int index) {
    int j = index - PTAC_OUT_EST;
    if (index == PTAC_OUT_H_NEXT) return h->p.h_max;
    if (j >= 0 && j < PTAC_Q) return h->p.theta_hat0[j];
    if (j == PTAC_Q) return h->p.delta_hat0;
    if (j == PTAC_Q + 1) return h->p.rho_hat0;
    return 0.0;
}

/* A read where the Python core raises an ArithmeticError (msg: "OverflowError: ..."): refused,
 * logged as the pythonfmu FMU's base class logs it, reads 0. */
static int arithmetic_error(const char *name, const char *msg, PtacFmu *log) {
    ptac_log(log, PTAC_ERROR, "getReal(%s) = %s: non-finite value refused (reads 0.0)", name, msg);
    return PTAC_WARNING;
}

int ptac_model_get_output(void *m, int index, const char *name, double *value, PtacFmu *log) {
    CtrlHead *h = (CtrlHead *)m;
    PtacCtrl *c = ctrl_of(m);
    PtacCtrlOut out;
    char msg[PTAC_MSG_LEN], rv[32], rt[32];
    int status;
    *value = 0.0;
    if (!h->running) {
        *value = start_output(h, index);
        return PTAC_OK;
    }
    if (index >= PTAC_OUT_EST && index < PTAC_OUT_DIAG) {
        double est[PTAC_Q + 2];
        if (ptac_ctrl_estimates_exc(c, est, msg, sizeof msg) != 0) return arithmetic_error(name, msg, log);
        *value = est[index - PTAC_OUT_EST];
        return flush_warnings(m, log);
    }
    if (ptac_ctrl_x_error(c, msg, sizeof msg) != 0) {
        ptac_log(log, PTAC_ERROR, "getReal(%s): %s (refused, reads 0)", name, msg);
        return PTAC_WARNING;
    }
    if (ptac_ctrl_output_exc(c, &out, msg, sizeof msg) != 0) return arithmetic_error(name, msg, log);
    status = flush_warnings(m, log);
    if (out.refusal[0] && index == PTAC_OUT_U) { /* no finite control here: u reads 0, the doStep is refused */
        ptac_log(log, PTAC_ERROR, "getReal(u): %s (refused, reads 0)", out.refusal);
        return PTAC_WARNING;
    }
    switch (index) {
    case PTAC_OUT_U: *value = out.u; break;
    case PTAC_OUT_MU: *value = out.mu; break;
    case PTAC_OUT_GAIN: *value = out.gain; break;
    case PTAC_OUT_H_NEXT: *value = out.h_next; break;
    default: *value = out.diag[index - PTAC_OUT_DIAG]; break;
    }
    if (!isfinite(*value)) {
        ptac_log(log, PTAC_ERROR, "getReal(%s) = %s at t = %s: non-finite value refused (reads 0)", name,
                 ptac_repr(*value, rv), ptac_repr(ptac_ctrl_time(c), rt));
        *value = 0.0;
        status = PTAC_WARNING;
    }
    return status;
}

int ptac_model_step(void *m, double t, double h, PtacFmu *log) {
    char msg[PTAC_MSG_LEN];
    int rc = ptac_ctrl_step(ctrl_of(m), t, h, msg, sizeof msg);
    int status = flush_warnings(m, log);
    if (rc != 0) {
        ptac_log(log, PTAC_ERROR, "doStep refused: %s", msg);
        return PTAC_DISCARD;
    }
    return status;
}

int ptac_model_check_state(const void *m, int running, char *msg, size_t len) {
    const CtrlHead *h = (const CtrlHead *)m;
    if (h->running != running) return ptac_msg(msg, len, "running = %d with this lifecycle", h->running), -1;
    return running ? ptac_ctrl_check_state(cctrl_of(m), msg, len) : 0;
}

/* Early return (ptac_model.h): the longest step the law can take from t is its own step hint,
 * PTAC_EARLY_RETURN_FACTOR * h_next (stepping.recommended_step: h_max, the tau rule
 * (T - t)(1 - e^-dtau) and the gain rule), and in the prescribed-time mode the grid lands
 * exactly on T(1 - PTAC_EARLY_RETURN_DELTA) (a step that would reach it, or come within 1e-3 of
 * the step before it, ends there) and then takes one step onto T, as the tau schedule does. Once
 * the law is off (mu = 0: at or after T, after the fixed-step guard, an instance that is not
 * running) or h_next cannot be computed (a non-finite input: the doStep refuses it) there is no
 * limit. */
int ptac_model_step_end(void *m, double t, double *end, PtacFmu *log) {
    CtrlHead *h = (CtrlHead *)m;
    PtacCtrl *c = ctrl_of(m);
    PtacCtrlOut out;
    char msg[PTAC_MSG_LEN];
    int status;
    *end = HUGE_VAL;
    if (!h->running || ptac_ctrl_x_error(c, msg, sizeof msg) != 0) return PTAC_OK;
    if (ptac_ctrl_output_exc(c, &out, msg, sizeof msg) != 0) return PTAC_OK;
    status = flush_warnings(m, log);
    if (!(out.mu != 0.0) || !(isfinite(out.h_next) && out.h_next > 0)) return status;
    *end = t + PTAC_EARLY_RETURN_FACTOR * out.h_next;
    if (h->p.mode == PTAC_MODE_PRESCRIBED) {
        double T = h->p.T, t_end = T * (1.0 - PTAC_EARLY_RETURN_DELTA);
        if (t >= T) {
            *end = HUGE_VAL;
        } else if (T - t <= (1.0 + 1e-9) * (T - t_end)) {
            *end = T; /* from T(1 - delta): one step onto T, where the law switches off */
        } else if (*end >= t_end || t_end - *end < 1e-3 * (*end - t)) {
            *end = t_end;
        }
    }
    return status;
}
