/* The continuous linear plant, Model Exchange (header: lti_me_model.h). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmu_model.h"

/* dxs = A xs + B u and y = C xs + D u at the current states and inputs. */
static void evaluate(ModelState *s)
{
    int i, j;
    for (i = 0; i < LTI_NX; i++) {
        double d = 0.0;
        for (j = 0; j < LTI_NX; j++) {
            d += LTI_A[i * LTI_NX + j] * s->v.xs[j];
        }
        for (j = 0; j < LTI_NU; j++) {
            d += LTI_B[i * LTI_NU + j] * s->v.u[j];
        }
        s->v.dxs[i] = d;
    }
    for (i = 0; i < LTI_NY; i++) {
        double y = 0.0;
        for (j = 0; j < LTI_NX; j++) {
            y += LTI_C[i * LTI_NX + j] * s->v.xs[j];
        }
        for (j = 0; j < LTI_NU; j++) {
            y += LTI_D[i * LTI_NU + j] * s->v.u[j];
        }
        s->v.y[i] = y;
    }
}

int model_initialize(ModelState *s, char *msg, size_t size)
{
    int i;
    for (i = 0; i < LTI_NX; i++) {
        if (!isfinite(s->v.x0[i])) {
            snprintf(msg, size, "initial state x0[%d] = %g: it must be finite", i, s->v.x0[i]);
            return -1;
        }
        s->v.xs[i] = s->v.x0[i];
    }
    evaluate(s);
    return 0;
}

double model_step_size(const ModelState *s)
{
    (void)s;
    return LTI_ME_STEP; /* the default experiment's output interval; nothing steps on it */
}

void model_do_step(ModelState *s)
{
    s->step_status = FMU_STEP_ERROR;
    snprintf(s->step_message, sizeof s->step_message,
             "a Model Exchange FMU takes no doStep: the importer integrates it");
}

void model_update_outputs(ModelState *s)
{
    evaluate(s);
}

int model_check_state(const ModelState *s, int initialised, ModelState *scratch, char *msg,
                      size_t size)
{
    (void)s;
    (void)initialised;
    (void)scratch;
    snprintf(msg, size, "a Model Exchange plant has no FMU states (canGetAndSetFMUstate = "
             "false)");
    return -1;
}

void model_get_states(const ModelState *s, double x[])
{
    memcpy(x, s->v.xs, sizeof(double) * LTI_NX);
}

void model_set_states(ModelState *s, const double x[])
{
    memcpy(s->v.xs, x, sizeof(double) * LTI_NX);
}

void model_derivatives(ModelState *s, double dx[])
{
    evaluate(s);
    memcpy(dx, s->v.dxs, sizeof(double) * LTI_NX);
}

void model_event_indicators(ModelState *s, double z[])
{
    (void)s;
    (void)z; /* no events */
}

void model_event_update(ModelState *s, int *terminate, int *next_defined, double *next_time)
{
    (void)s;
    *terminate = 0;
    *next_defined = 0;
    *next_time = 0.0;
}
