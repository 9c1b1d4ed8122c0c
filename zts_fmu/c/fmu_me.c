/* Model Exchange over the shared glue (interface: fmu_glue.h, FMU_ME). The importer owns
 * time and the continuous states; the glue keeps the FMI 2.0 / 3.0 mode rules (FMI 2.0.4
 * 3.2.3, FMI 3.0 3.2) and hands derivatives, event indicators and event updates to the
 * model. Nothing is allocated. */
#include "fmu_glue.h"

#include <math.h>
#include <stdio.h>

#define CHECK(c, fn, allowed)                     \
    do {                                          \
        if (!zg_check_mode((c), (fn), (allowed))) \
            return ZG_ERROR;                      \
    } while (0)

/* Outputs and derivatives follow time, states and inputs: recompute them when read. */
static void changed(zg_instance *c)
{
    c->g.dirty = 1;
}

static zg_status count_check(zg_instance *c, const char *fn, const void *p, size_t n,
                             size_t want, const char *what)
{
    char buf[160];
    if (n > 0 && p == NULL) {
        return zg_fail(c, fn, "the array is NULL");
    }
    if (n != want) {
        snprintf(buf, sizeof buf, "%s: %lu given, this model has %lu", what,
                 (unsigned long)n, (unsigned long)want);
        return zg_fail(c, fn, buf);
    }
    return ZG_OK;
}

zg_status zg_me_set_time(zg_instance *c, const char *fn, double t)
{
    CHECK(c, fn, MODE_EVENT | MODE_CONTINUOUS);
    if (!isfinite(t)) {
        return zg_fail(c, fn, "time is not finite");
    }
    c->g.m.time = t;
    changed(c);
    return ZG_OK;
}

zg_status zg_me_states(zg_instance *c, const char *fn, double x[], size_t nx, int set)
{
    size_t i;
    CHECK(c, fn, set ? (MODE_EVENT | MODE_CONTINUOUS)
                     : (MODE_INIT | MODE_EVENT | MODE_CONTINUOUS | MODE_TERMINATED));
    if (count_check(c, fn, x, nx, N_STATES, "nx") != ZG_OK) {
        return ZG_ERROR;
    }
    if (set) {
        for (i = 0; i < nx; i++) {
            if (!isfinite(x[i])) {
                return zg_fail(c, fn, "a continuous state is not finite");
            }
        }
        model_set_states(&c->g.m, x);
        changed(c);
    } else {
        model_get_states(&c->g.m, x);
    }
    return ZG_OK;
}

zg_status zg_me_derivatives(zg_instance *c, const char *fn, double dx[], size_t nx)
{
    CHECK(c, fn, MODE_INIT | MODE_EVENT | MODE_CONTINUOUS | MODE_TERMINATED);
    if (count_check(c, fn, dx, nx, N_STATES, "nx") != ZG_OK) {
        return ZG_ERROR;
    }
    model_derivatives(&c->g.m, dx);
    return ZG_OK;
}

zg_status zg_me_event_indicators(zg_instance *c, const char *fn, double z[], size_t nz)
{
    CHECK(c, fn, MODE_INIT | MODE_EVENT | MODE_CONTINUOUS | MODE_TERMINATED);
    if (count_check(c, fn, z, nz, N_EVENT_INDICATORS, "nz") != ZG_OK) {
        return ZG_ERROR;
    }
    if (nz > 0) {
        model_event_indicators(&c->g.m, z);
    }
    return ZG_OK;
}

zg_status zg_me_nominals(zg_instance *c, const char *fn, double x[], size_t nx)
{
    size_t i;
    CHECK(c, fn, MODE_ANY & ~MODE_ERROR);
    if (count_check(c, fn, x, nx, N_STATES, "nx") != ZG_OK) {
        return ZG_ERROR;
    }
    for (i = 0; i < nx; i++) {
        x[i] = 1.0;
    }
    return ZG_OK;
}

zg_status zg_me_enter_event_mode(zg_instance *c, const char *fn)
{
    CHECK(c, fn, MODE_EVENT | MODE_CONTINUOUS);
    c->g.mode = MODE_EVENT;
    return ZG_OK;
}

zg_status zg_me_update_discrete(zg_instance *c, const char *fn, int *more, int *terminate,
                                int *next_defined, double *next_time)
{
    int term = 0, defined = 0;
    double next = 0.0;
    CHECK(c, fn, MODE_EVENT);
    model_event_update(&c->g.m, &term, &defined, &next);
    changed(c);
    if (more) *more = 0;
    if (terminate) *terminate = term;
    if (next_defined) *next_defined = defined;
    if (next_time) *next_time = defined ? next : 0.0;
    return ZG_OK;
}

zg_status zg_me_enter_continuous(zg_instance *c, const char *fn)
{
    CHECK(c, fn, MODE_EVENT);
    c->g.mode = MODE_CONTINUOUS;
    return ZG_OK;
}

zg_status zg_me_completed_step(zg_instance *c, const char *fn, int *enter_event,
                               int *terminate)
{
    CHECK(c, fn, MODE_CONTINUOUS);
    if (enter_event) *enter_event = 0;
    if (terminate) *terminate = 0;
    return ZG_OK;
}
