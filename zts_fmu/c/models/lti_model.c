/* The discrete linear plant FMU (matrices compiled in; header: lti_model.h). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmu_model.h"

static void outputs(ModelState *s)
{
    int i, j;
    for (i = 0; i < LTI_NY; i++) {
        double y = 0.0;
        for (j = 0; j < LTI_NX; j++) {
            y += LTI_CD[i * LTI_NX + j] * s->priv.x[j];
        }
        for (j = 0; j < LTI_NU; j++) {
            y += LTI_DD[i * LTI_NU + j] * s->v.u[j];
        }
        s->v.y[i] = y;
    }
}

int model_initialize(ModelState *s, char *msg, size_t size)
{
    if (!(isfinite(s->v.step_size) && s->v.step_size > 0.0)) {
        snprintf(msg, size, "step_size = %g s: it must be finite and > 0", s->v.step_size);
        return -1;
    }
#if LTI_NX > 0 /* without states the table has no x0 member */
    int i;
    for (i = 0; i < LTI_NX; i++) {
        if (!isfinite(s->v.x0[i])) {
            snprintf(msg, size, "initial state x0[%d] = %g: it must be finite", i, s->v.x0[i]);
            return -1;
        }
        s->priv.x[i] = s->v.x0[i];
    }
#endif
    outputs(s);
    return 0;
}

double model_step_size(const ModelState *s)
{
    return s->v.step_size;
}

void model_do_step(ModelState *s)
{
    int i, j;
    for (i = 0; i < LTI_NX; i++) {
        double x = 0.0;
        for (j = 0; j < LTI_NX; j++) {
            x += LTI_AD[i * LTI_NX + j] * s->priv.x[j];
        }
        for (j = 0; j < LTI_NU; j++) {
            x += LTI_BD[i * LTI_NU + j] * s->v.u[j];
        }
        s->priv.xn[i] = x;
    }
    for (i = 0; i < LTI_NX; i++) {
        s->priv.x[i] = s->priv.xn[i];
    }
    outputs(s);
}

void model_update_outputs(ModelState *s)
{
    outputs(s);
}

/* The name of output j (the table lists the outputs in order). */
static const char *output_name(int j)
{
    int k, seen = 0;
    for (k = 0; k < N_VARIABLES; k++) {
        if (VARIABLES[k].causality == ZV_OUTPUT && seen++ == j) {
            return VARIABLES[k].name;
        }
    }
    return "?";
}

/* Steps a deserialised state is run ahead, inputs held, to see its outputs stay in range:
 * more than the plant's order, so the observable part of the state is bounded too. */
#define LTI_CHECK_STEPS (LTI_NX + 200)

/* The outputs of state x with inputs u, each within its range; 0 or -1 with msg. */
static int check_outputs(const double *x, const double *u, const double *y_shown, int k,
                         char *msg, size_t size)
{
    int i, j;
    for (i = 0; i < LTI_NY; i++) {
        double y = 0.0;
        for (j = 0; j < LTI_NX; j++) {
            y += LTI_CD[i * LTI_NX + j] * x[j];
        }
        for (j = 0; j < LTI_NU; j++) {
            y += LTI_DD[i * LTI_NU + j] * u[j];
        }
        if (y_shown != NULL) {
            y = y_shown[i];
        }
        if (!(isfinite(y) && fabs(y) <= LTI_Y_MAX[i])) {
            snprintf(msg, size, "output %s = %.6g %s is outside the model's physical range "
                     "|%s| <= %.6g (field %s)", output_name(i), y,
                     y_shown != NULL ? "as stored" : k == 0 ? "from the state x" :
                     "a few steps on, inputs held,", output_name(i), LTI_Y_MAX[i],
                     y_shown != NULL ? "y" : "x");
            (void)k;
            return -1;
        }
    }
    return 0;
}

int model_check_state(const ModelState *s, int initialised, ModelState *scratch, char *msg,
                      size_t size)
{
    int i, j, k;
    if (!initialised) {
        return 0;
    }
    memset(scratch, 0, sizeof *scratch);
    scratch->v = s->v;
    if (model_initialize(scratch, msg, size) != 0) {
        return -1;
    }
    for (i = 0; i < LTI_NU; i++) {
        if (!(isfinite(s->v.u[i]) && fabs(s->v.u[i]) <= LTI_U_MAX[i])) {
            snprintf(msg, size, "input u[%d] = %.6g is not finite or outside the model's "
                     "physical range |u| <= %.6g (field u[%d])", i, s->v.u[i], LTI_U_MAX[i], i);
            return -1;
        }
    }
    for (i = 0; i < LTI_NX; i++) {
        if (!isfinite(s->priv.x[i])) {
            snprintf(msg, size, "state x[%d] is not finite (field x[%d])", i, i);
            return -1;
        }
        scratch->priv.x[i] = s->priv.x[i];
    }
    if (check_outputs(s->priv.x, s->v.u, s->v.y, 0, msg, size) != 0) {
        return -1; /* the outputs as they will be read until the next step */
    }
    /* the state run ahead with the inputs held: its outputs stay within range */
    for (k = 0; k < LTI_CHECK_STEPS; k++) {
        if (check_outputs(scratch->priv.x, s->v.u, NULL, k, msg, size) != 0) {
            return -1;
        }
        for (i = 0; i < LTI_NX; i++) {
            double x = 0.0;
            for (j = 0; j < LTI_NX; j++) {
                x += LTI_AD[i * LTI_NX + j] * scratch->priv.x[j];
            }
            for (j = 0; j < LTI_NU; j++) {
                x += LTI_BD[i * LTI_NU + j] * s->v.u[j];
            }
            scratch->priv.xn[i] = x;
        }
        for (i = 0; i < LTI_NX; i++) {
            scratch->priv.x[i] = scratch->priv.xn[i];
        }
    }
    return 0;
}
