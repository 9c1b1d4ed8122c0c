/* The Van der Pol oscillator x0' = x1, x1' = mu (1 - x0^2) x1 - x0. */
#include "fmu_model.h"

static void derivatives(ModelState *s)
{
    s->v.der_x0 = s->v.x1;
    s->v.der_x1 = s->v.mu * (1.0 - s->v.x0 * s->v.x0) * s->v.x1 - s->v.x0;
}

int model_initialize(ModelState *s, char *msg, size_t size)
{
    (void)msg;
    (void)size;
    s->v.x0 = s->v.x0_start;
    s->v.x1 = s->v.x1_start;
    derivatives(s);
    return 0;
}

void model_update_outputs(ModelState *s) { derivatives(s); }

void model_get_states(const ModelState *s, double x[])
{
    x[0] = s->v.x0;
    x[1] = s->v.x1;
}

void model_set_states(ModelState *s, const double x[])
{
    s->v.x0 = x[0];
    s->v.x1 = x[1];
}

void model_derivatives(ModelState *s, double dx[])
{
    derivatives(s);
    dx[0] = s->v.der_x0;
    dx[1] = s->v.der_x1;
}

void model_event_indicators(ModelState *s, double z[])
{
    (void)s;
    (void)z;
}

void model_event_update(ModelState *s, int *terminate, int *next_defined, double *next_time)
{
    (void)s;
    (void)next_time;
    *terminate = 0;
    *next_defined = 0;
}
