/* Dahlquist's test equation x' = -k x. */
#include "fmu_model.h"

int model_initialize(ModelState *s, char *msg, size_t size)
{
    (void)msg;
    (void)size;
    s->v.x = s->v.x0;
    s->v.der_x = -s->v.k * s->v.x;
    return 0;
}

void model_update_outputs(ModelState *s) { s->v.der_x = -s->v.k * s->v.x; }
void model_get_states(const ModelState *s, double x[]) { x[0] = s->v.x; }
void model_set_states(ModelState *s, const double x[]) { s->v.x = x[0]; }

void model_derivatives(ModelState *s, double dx[])
{
    model_update_outputs(s);
    dx[0] = s->v.der_x;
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
