/* What every test ME model shares: no doStep, no FMU states (canGetAndSetFMUstate false). */
#include <stdio.h>

#include "fmu_model.h"

double model_step_size(const ModelState *s)
{
    (void)s;
    return ME_OUTPUT_INTERVAL;
}

void model_do_step(ModelState *s)
{
    s->step_status = FMU_STEP_ERROR;
    snprintf(s->step_message, sizeof s->step_message, "a Model Exchange FMU takes no doStep");
}

int model_check_state(const ModelState *s, int initialised, ModelState *scratch, char *msg,
                      size_t size)
{
    (void)s;
    (void)initialised;
    (void)scratch;
    snprintf(msg, size, "this Model Exchange FMU has no FMU states");
    return -1;
}
