/* A counter that rises by one at every full second (time events) and asks to end the
 * simulation once it reaches stop_at. Its one continuous state is a clock, x' = 1. */
#include <math.h>

#include "fmu_model.h"

int model_initialize(ModelState *s, char *msg, size_t size)
{
    (void)msg;
    (void)size;
    s->v.counter = 0;
    s->v.clock = 0.0;
    s->v.der_clock = 1.0;
    s->priv.next_event = s->t0 + 1.0;
    return 0;
}

void model_update_outputs(ModelState *s) { s->v.der_clock = 1.0; }
void model_get_states(const ModelState *s, double x[]) { x[0] = s->v.clock; }
void model_set_states(ModelState *s, const double x[]) { s->v.clock = x[0]; }

void model_derivatives(ModelState *s, double dx[])
{
    (void)s;
    dx[0] = 1.0;
}

void model_event_indicators(ModelState *s, double z[])
{
    (void)s;
    (void)z;
}

void model_event_update(ModelState *s, int *terminate, int *next_defined, double *next_time)
{
    if (s->time >= s->priv.next_event - 1e-9) {
        s->v.counter += 1;
        s->priv.next_event += 1.0;
    }
    *terminate = s->v.counter >= s->v.stop_at;
    *next_defined = 1;
    *next_time = s->priv.next_event;
}
