/* The joint-map FMU: q(s) and dq/ds(s) by cubic Hermite interpolation of the sampled IK,
 * outputs q_ref = q(s) - q_start and v_ff = dq/ds(s) * s_dot (feedthrough, no state).
 * The tables come from the same path map and IK as the Python co-simulation, with the
 * slopes from the Jacobian, so the interpolation error is O(ds^4) in q and O(ds^3) in
 * dq/ds (ds = 1 / (JM_N - 1)). Outside [0, 1] s is clamped (the move is at rest there). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmu_model.h"

static void outputs(ModelState *s)
{
    ModelVars *v = &s->v;
    double x = v->s_in;
    if (x < 0.0) x = 0.0;
    if (x > 1.0) x = 1.0;
    const double ds = 1.0 / (JM_N - 1);
    int k = (int)(x / ds);
    if (k > JM_N - 2) k = JM_N - 2;
    const double t = (x - k * ds) / ds;
    const double t2 = t * t, t3 = t2 * t;
    /* Hermite basis and its derivative in t */
    const double h00 = 2 * t3 - 3 * t2 + 1, h10 = t3 - 2 * t2 + t;
    const double h01 = -2 * t3 + 3 * t2, h11 = t3 - t2;
    const double d00 = 6 * t2 - 6 * t, d10 = 3 * t2 - 4 * t + 1;
    const double d01 = -6 * t2 + 6 * t, d11 = 3 * t2 - 2 * t;
    for (int j = 0; j < JM_NQ; j++) {
        const double q0 = JM_Q[k * JM_NQ + j], q1 = JM_Q[(k + 1) * JM_NQ + j];
        const double m0 = JM_DQ[k * JM_NQ + j] * ds, m1 = JM_DQ[(k + 1) * JM_NQ + j] * ds;
        v->q_ref[j] = h00 * q0 + h10 * m0 + h01 * q1 + h11 * m1;
        const double dqds = (d00 * q0 + d10 * m0 + d01 * q1 + d11 * m1) / ds;
        v->v_ff[j] = dqds * v->s_dot_in;
    }
}

int model_initialize(ModelState *s, char *msg, size_t size)
{
    if (!(isfinite(s->v.step_size) && s->v.step_size > 0.0)) {
        snprintf(msg, size, "step_size = %g s: it must be finite and > 0", s->v.step_size);
        return -1;
    }
    outputs(s);
    return 0;
}

double model_step_size(const ModelState *s)
{
    return s->v.step_size;
}

void model_do_step(ModelState *s)
{
    outputs(s);
}

void model_update_outputs(ModelState *s)
{
    outputs(s);
}

int model_check_state(const ModelState *s, int initialised, ModelState *scratch, char *msg,
                      size_t size)
{
    /* no state of its own: the variables are the whole state, checked as at
     * initialisation, and the inputs must be numbers (the outputs follow from them) */
    if (!initialised) {
        return 0;
    }
    memset(scratch, 0, sizeof *scratch);
    scratch->v = s->v;
    if (model_initialize(scratch, msg, size) != 0) {
        return -1;
    }
    if (!isfinite(s->v.s_in) || !isfinite(s->v.s_dot_in)) {
        snprintf(msg, size, "state: inputs s = %g, s_dot = %g are not finite", s->v.s_in,
                 s->v.s_dot_in);
        return -1;
    }
    return 0;
}
