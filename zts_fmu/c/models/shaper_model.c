/* The zero-time-delay shaper FMU over the C core (variables: zts_fmu/fmu_build.py).
 *
 * A move starts at the communication point t_n0 where start is true and was false at the
 * previous one; before the first step start counts as false, so start = true at t = 0
 * (its default) starts the move at t = 0. The output at t_n0 + j h is S_j:
 *   built-in profile (1, 2): the exact rule; outputs depend on the state only (S_0 is the
 *     rest value 0, so the edge at t_n0 changes nothing there);
 *   external planner (0): the streaming rule as the clock-driven block does it. At each
 *     t_n the importer reads tau_request (state only), evaluates the planner there and sets
 *     s_planner, s_dot_planner; s, s_dot, s_ddot and done then follow from that sample at
 *     the same t_n (direct feedthrough), and doStep commits it.
 */
#include <string.h>

#include "fmu_model.h"

static void copy_outputs(ModelState *s)
{
    const ztd_output *o = &s->priv.core.out;
    s->v.s = o->s;
    s->v.s_dot = o->s_dot;
    s->v.s_ddot = o->s_ddot;
    s->v.tau_request = o->tau_request;
    s->v.done = o->done;
}

int model_initialize(ModelState *s, char *msg, size_t size)
{
    ModelVars *v = &s->v;
    ztd_params p;
    int i;
    memset(&p, 0, sizeof p);
    p.step_size = v->step_size;
    p.t_acc = v->t_acc;
    p.move_duration = v->move_duration;
    p.ramp_fraction = v->ramp_fraction;
    p.profile = v->profile;
    p.n_impulses = v->n_impulses;
    for (i = 0; i < ZTD_MAX_IMPULSES; i++) {
        p.A[i] = v->A[i];
        p.t[i] = v->t[i];
    }
    if (ztd_init(&s->priv.core, &p, msg, size) != ZTD_OK) {
        return -1;
    }
    /* at rest: the built-in profiles start at 0, an external planner where it stands now */
    ztd_reset(&s->priv.core, p.profile == ZTD_PROFILE_EXTERNAL ? v->s_planner : 0.0);
    s->priv.prev_start = 0;
    s->priv.edge_taken = 0;
    model_update_outputs(s);
    return 0;
}

double model_step_size(const ModelState *s)
{
    return s->priv.core.p.step_size;
}

void model_update_outputs(ModelState *s)
{
    ztd_core *c = &s->priv.core;
    if (s->v.start && !s->priv.prev_start && !s->priv.edge_taken) {
        ztd_start(c);
        s->priv.edge_taken = 1;
    }
    ztd_sample(c, s->v.s_planner, s->v.s_dot_planner); /* streaming form only */
    copy_outputs(s);
}

void model_do_step(ModelState *s)
{
    model_update_outputs(s); /* the edge and the sample of t_n, from the held inputs */
    s->priv.prev_start = s->v.start != 0;
    s->priv.edge_taken = 0;
    ztd_step(&s->priv.core, s->v.s_planner, s->v.s_dot_planner);
    copy_outputs(s); /* streaming: s is refreshed from the next sample when it is read */
}
