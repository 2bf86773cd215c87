/*
 * CascadePPI - one motor axis of the ABB IRC5-style cascade P/PI controller
 * of the Gantry-Tau, seed 001 (d42facd41745c8d8) section 2.2: "a standard
 * cascade P/PI-controller consisting of an inner velocity and an outer
 * position loop", no inverse-dynamics feed-forward.
 *
 * At each sample k (Ts = 4 ms, the communication step; the step size the
 * master passes is used, so another rate works too):
 *
 *     v_ref = Kp (q_ref - q) + qd_ff               outer P loop, rad/s
 *     e_v   = v_ref - qd                           velocity error, rad/s
 *     u     = Kv (e_v + I / Ti)                    inner PI loop, N m
 *     torque = clamp(u, -tau_max, tau_max)
 *     I    += dt * e_v   unless the anti-windup clamp holds it (below)
 *
 * Anti-windup by clamping (conditional integration): while u is saturated
 * and e_v would drive it further into saturation, I is held. anti_windup = 0
 * disables it (for comparison only).
 *
 * Optional reference delay: ref_delay = d > 0 delays q_ref and qd_ff by d
 * samples, so a scenario can reproduce the nk = 5 sample delay of the
 * identified models of eq. (3) (communication delay). Default 0.
 *
 * Default gains: on a rigid motor+cart load J = 5e-3 kg m^2 (motor side),
 * viscous friction 1e-3 N m s/rad, they give a q_ref -> q closed loop whose
 * least-squares first-order fit at Ts = 4 ms has the pole 0.9665 and gain
 * 0.0338 (seed 001 eq. (3): 0.9647..0.9728, 0.0275..0.0353). See README.md.
 */
#include <math.h>
#include <stddef.h>

#include "ilc_model.h"

#define MAX_DELAY 64

typedef struct {
    /* parameters */
    double Kp;          /* 1/s */
    double Kv;          /* N m s/rad */
    double Ti;          /* s */
    double tau_max;     /* N m */
    double anti_windup; /* 1 on, 0 off */
    double ref_delay;   /* samples, integer */
    /* inputs */
    double q_ref; /* rad */
    double qd_ff; /* rad/s */
    double q;     /* rad */
    double qd;    /* rad/s */
    /* outputs */
    double torque; /* N m */
    /* locals */
    double v_ref;    /* rad/s */
    double e_v;      /* rad/s */
    double integral; /* rad, integral of e_v */
    /* state: delay line of past (q_ref, qd_ff), newest at head - 1 */
    double q_ref_buf[MAX_DELAY];
    double qd_ff_buf[MAX_DELAY];
    size_t head;
    size_t delay;
} ppi_data;

static const ilc_variable variables[] = {
    {"Kp", ILC_PARAMETER, ILC_FIXED, "1/s", 9.0, "Outer position-loop gain", offsetof(ppi_data, Kp), NULL},
    {"Kv", ILC_PARAMETER, ILC_FIXED, "N.m.s/rad", 0.3, "Inner velocity-loop PI gain", offsetof(ppi_data, Kv),
     NULL},
    {"Ti", ILC_PARAMETER, ILC_FIXED, "s", 0.1, "Integral time of the velocity-loop PI", offsetof(ppi_data, Ti),
     NULL},
    {"tau_max", ILC_PARAMETER, ILC_FIXED, "N.m", 4.0, "Motor torque limit", offsetof(ppi_data, tau_max), NULL},
    {"anti_windup", ILC_PARAMETER, ILC_FIXED, "1", 1.0,
     "1: hold the integrator while the torque saturates (clamping); 0: off", offsetof(ppi_data, anti_windup), NULL},
    {"ref_delay", ILC_PARAMETER, ILC_FIXED, "1", 0.0, "Delay of q_ref and qd_ff in samples (integer 0..63)",
     offsetof(ppi_data, ref_delay), NULL},
    {"q_ref", ILC_INPUT, ILC_CONTINUOUS, "rad", 0.0, "Motor angle reference", offsetof(ppi_data, q_ref), NULL},
    {"qd_ff", ILC_INPUT, ILC_CONTINUOUS, "rad/s", 0.0, "Motor velocity feed-forward reference",
     offsetof(ppi_data, qd_ff), NULL},
    {"q", ILC_INPUT, ILC_CONTINUOUS, "rad", 0.0, "Measured motor angle", offsetof(ppi_data, q), NULL},
    {"qd", ILC_INPUT, ILC_CONTINUOUS, "rad/s", 0.0, "Measured motor velocity", offsetof(ppi_data, qd), NULL},
    {"torque", ILC_OUTPUT, ILC_DISCRETE, "N.m", 0.0, "Motor torque command, limited to tau_max",
     offsetof(ppi_data, torque), "q_ref qd_ff q qd"},
    {"v_ref", ILC_LOCAL, ILC_DISCRETE, "rad/s", 0.0, "Velocity reference of the inner loop",
     offsetof(ppi_data, v_ref), NULL},
    {"e_v", ILC_LOCAL, ILC_DISCRETE, "rad/s", 0.0, "Velocity error", offsetof(ppi_data, e_v), NULL},
    {"integral", ILC_LOCAL, ILC_DISCRETE, "rad", 0.0, "Integrator state of the velocity PI",
     offsetof(ppi_data, integral), NULL},
};

static int bad(const ilc_logger *log, const char *name, double value, const char *valid)
{
    log->log(log->env, 2, "CascadePPI: parameter %s = %g is invalid (must be %s).", name, value, valid);
    return 1;
}

static int initialize(void *data, const ilc_logger *log)
{
    ppi_data *d = data;
    size_t i;
    int err = 0;
    if (!(d->Kp >= 0.0) || !isfinite(d->Kp)) err |= bad(log, "Kp", d->Kp, ">= 0");
    if (!(d->Kv > 0.0) || !isfinite(d->Kv)) err |= bad(log, "Kv", d->Kv, "> 0");
    if (!(d->Ti > 0.0) || !isfinite(d->Ti)) err |= bad(log, "Ti", d->Ti, "> 0");
    if (!(d->tau_max > 0.0) || !isfinite(d->tau_max)) err |= bad(log, "tau_max", d->tau_max, "> 0");
    if (d->anti_windup != 0.0 && d->anti_windup != 1.0) err |= bad(log, "anti_windup", d->anti_windup, "0 or 1");
    if (!(d->ref_delay >= 0.0 && d->ref_delay < MAX_DELAY) || d->ref_delay != floor(d->ref_delay))
        err |= bad(log, "ref_delay", d->ref_delay, "an integer 0..63");
    if (err) return 1;
    d->delay = (size_t)d->ref_delay;
    /* the axis is at rest at its initial reference before t0 */
    for (i = 0; i < MAX_DELAY; i++) {
        d->q_ref_buf[i] = d->q_ref;
        d->qd_ff_buf[i] = 0.0;
    }
    d->head = 0;
    d->integral = 0.0;
    return 0;
}

static double saturate(double u, double limit) { return u > limit ? limit : u < -limit ? -limit : u; }

static void outputs(void *data)
{
    ppi_data *d = data;
    double q_ref = d->q_ref, qd_ff = d->qd_ff, u;
    if (d->delay > 0) {
        size_t idx = (d->head + MAX_DELAY - d->delay) % MAX_DELAY;
        q_ref = d->q_ref_buf[idx];
        qd_ff = d->qd_ff_buf[idx];
    }
    d->v_ref = d->Kp * (q_ref - d->q) + qd_ff;
    d->e_v = d->v_ref - d->qd;
    u = d->Kv * (d->e_v + d->integral / d->Ti);
    d->torque = saturate(u, d->tau_max);
}

static int step(void *data, double t, double dt, const ilc_logger *log)
{
    ppi_data *d = data;
    double u;
    outputs(d); /* e_v and the unsaturated command at this sample */
    u = d->Kv * (d->e_v + d->integral / d->Ti);
    if (!(d->anti_windup != 0.0 && fabs(u) > d->tau_max && u * d->e_v > 0.0)) d->integral += dt * d->e_v;
    if (!isfinite(d->integral)) {
        log->log(log->env, 2, "CascadePPI: integrator became non-finite at t = %g s.", t);
        return 1;
    }
    d->q_ref_buf[d->head] = d->q_ref;
    d->qd_ff_buf[d->head] = d->qd_ff;
    d->head = (d->head + 1) % MAX_DELAY;
    return 0;
}

const ilc_model ILC_MODEL = {
    "CascadePPI",
    "IRC5-style cascade P/PI motor-axis controller, seed 001 section 2.2",
    sizeof(ppi_data),
    variables,
    sizeof variables / sizeof variables[0],
    0.004,
    initialize,
    outputs,
    step,
};
