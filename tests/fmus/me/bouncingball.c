/* A ball falling onto the ground, h' = v, v' = g, bouncing with v := -e v where h crosses
 * 0 going down (a state event), at rest once a bounce leaves it slower than v_min. */
#include "fmu_model.h"

static void evaluate(ModelState *s)
{
    s->v.der_h = s->v.v;
    s->v.der_v = s->v.resting ? 0.0 : s->v.g;
    s->v.z = s->v.h; /* the event indicator: the height */
}

int model_initialize(ModelState *s, char *msg, size_t size)
{
    (void)msg;
    (void)size;
    s->v.h = s->v.h0;
    s->v.v = 0.0;
    s->v.resting = 0;
    evaluate(s);
    return 0;
}

void model_update_outputs(ModelState *s) { evaluate(s); }

void model_get_states(const ModelState *s, double x[])
{
    x[0] = s->v.h;
    x[1] = s->v.v;
}

void model_set_states(ModelState *s, const double x[])
{
    s->v.h = x[0];
    s->v.v = x[1];
}

void model_derivatives(ModelState *s, double dx[])
{
    evaluate(s);
    dx[0] = s->v.der_h;
    dx[1] = s->v.der_v;
}

void model_event_indicators(ModelState *s, double z[])
{
    evaluate(s);
    z[0] = s->v.resting ? 1.0 : s->v.z;
}

void model_event_update(ModelState *s, int *terminate, int *next_defined, double *next_time)
{
    (void)next_time;
    if (!s->v.resting && s->v.h <= 0.0 && s->v.v < 0.0) {
        s->v.h = 0.0;
        s->v.v = -s->v.e * s->v.v;
        if (s->v.v < s->v.v_min) { /* too slow to bounce again: it rests on the ground */
            s->v.v = 0.0;
            s->v.resting = 1;
        }
    }
    evaluate(s);
    *terminate = 0;
    *next_defined = 0;
}
