/* The FMI glue shared by FMI 2.0 and 3.0 (interface and time rules: fmu_glue.h). */
#include "fmu_glue.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* Largest grid index a communication step may reach: int64 step counts stay exact. */
#define FMU_MAX_STEPS 1e15

static const char *mode_name(int mode)
{
    switch (mode) {
    case MODE_INSTANTIATED: return "instantiated";
    case MODE_INIT: return "initialization mode";
    case MODE_EVENT: return "event mode";
    case MODE_STEP: return "step mode";
    case MODE_TERMINATED: return "terminated";
    case MODE_CONTINUOUS: return "continuous-time mode";
    default: return "error";
    }
}

/* ---- logging and checks ---------------------------------------------------------------- */

void zg_log(const zg_instance *c, zg_status status, const char *category, const char *text)
{
    if (c == NULL || c->emit == NULL || (status == ZG_OK && !c->logging_on)) {
        return;
    }
    c->emit(c, status, category, text);
}

zg_status zg_fail(zg_instance *c, const char *fn, const char *what)
{
    char buf[512];
    snprintf(buf, sizeof buf, "%s: %s", fn, what);
    zg_log(c, ZG_ERROR, "logStatusError", buf);
    return ZG_ERROR;
}

int zg_check_mode(zg_instance *c, const char *fn, int allowed)
{
    char buf[160];
    if (c == NULL) {
        return 0;
    }
    if (c->g.mode & allowed) {
        return 1;
    }
    snprintf(buf, sizeof buf, "not allowed in %s", mode_name(c->g.mode));
    zg_fail(c, fn, buf);
    return 0;
}

#define CHECK(c, fn, allowed)                    \
    do {                                         \
        if (!zg_check_mode((c), (fn), (allowed))) \
            return ZG_ERROR;                     \
    } while (0)

zg_status zg_set_debug_logging(zg_instance *c, const char *fn, int on, size_t n,
                               const char *const categories[])
{
    size_t i;
    if (c == NULL) {
        return ZG_ERROR;
    }
    if (n > 0 && categories == NULL) {
        return zg_fail(c, fn, "categories is NULL");
    }
    for (i = 0; i < n; i++) {
        if (categories[i] == NULL || (strcmp(categories[i], "logEvents") != 0 &&
                                      strcmp(categories[i], "logStatusWarning") != 0 &&
                                      strcmp(categories[i], "logStatusError") != 0)) {
            char buf[160];
            snprintf(buf, sizeof buf, "unknown log category \"%.100s\"",
                     categories[i] ? categories[i] : "(null)");
            return zg_fail(c, fn, buf);
        }
    }
    c->logging_on = on ? 1 : 0;
    return ZG_OK;
}

/* ---- life cycle ------------------------------------------------------------------------ */

static void load_start_values(zg_instance *c, double t0)
{
    memset(&c->g, 0, sizeof c->g);
    set_start_values(&c->g.m.v);
    c->g.m.t0 = t0;
    c->g.dirty = 1;
    c->g.mode = MODE_INSTANTIATED;
}

void zg_init(zg_instance *c, const char *name, int logging_on, int event_mode_used,
             int modes_allowed, zg_emit emit)
{
    snprintf(c->name, sizeof c->name, "%s", name ? name : "");
    c->logging_on = logging_on ? 1 : 0;
    c->event_mode_used = event_mode_used ? 1 : 0;
    c->modes_allowed = modes_allowed;
    c->emit = emit;
    load_start_values(c, 0.0);
}

double zg_time(const zg_instance *c)
{
    if (!c->g.initialised) {
        return c->g.m.t0;
    }
#ifdef FMU_ME
    return c->g.m.time;
#endif
    if (c->g.ahead) {
        return c->g.t_comm;
    }
    return c->g.m.t0 + (double)c->g.m.n * model_step_size(&c->g.m);
}

/* Feedthrough outputs follow the inputs at a grid point once the model is initialised. */
static void refresh(zg_instance *c)
{
    if (c->g.dirty && (c->g.mode & (MODE_EVENT | MODE_STEP | MODE_CONTINUOUS)) && !c->g.ahead) {
        model_update_outputs(&c->g.m);
        c->g.dirty = 0;
    }
}

zg_status zg_setup(zg_instance *c, const char *fn, double start_time)
{
    CHECK(c, fn, MODE_INSTANTIATED);
    if (!isfinite(start_time)) {
        return zg_fail(c, fn, "startTime is not finite");
    }
    c->g.m.t0 = start_time;
    c->g.m.time = start_time;
    return ZG_OK;
}

zg_status zg_enter_init(zg_instance *c, const char *fn)
{
    CHECK(c, fn, MODE_INSTANTIATED);
    c->g.mode = MODE_INIT;
    return ZG_OK;
}

zg_status zg_exit_init(zg_instance *c, const char *fn)
{
    char msg[FMU_MESSAGE_SIZE];
    zg_status result = ZG_OK;
    CHECK(c, fn, MODE_INIT);
    msg[0] = '\0';
    c->g.m.step_status = FMU_STEP_OK;
    c->g.m.step_message[0] = '\0';
    if (model_initialize(&c->g.m, msg, sizeof msg) != 0) {
        c->g.mode = MODE_ERROR;
        return zg_fail(c, fn, msg);
    }
    if (c->g.m.step_status == FMU_STEP_WARNING) { /* initialised with a correction */
        char buf[512];
        snprintf(buf, sizeof buf, "%s: %s", fn, c->g.m.step_message);
        zg_log(c, ZG_WARNING, "logStatusWarning", buf);
        result = ZG_WARNING;
    }
    c->g.m.step_status = FMU_STEP_OK;
    c->g.m.step_message[0] = '\0';
    c->g.m.n = 0;
    c->g.m.time = c->g.m.t0;
    c->g.ahead = 0;
    c->g.dirty = 1;
    c->g.initialised = 1;
    c->g.mode = c->event_mode_used ? MODE_EVENT : MODE_STEP;
    refresh(c);
    zg_log(c, ZG_OK, "logEvents", "initialised");
    return result;
}

zg_status zg_terminate(zg_instance *c, const char *fn)
{
    CHECK(c, fn, MODE_EVENT | MODE_STEP | MODE_CONTINUOUS | MODE_ERROR);
    c->g.mode = MODE_TERMINATED;
    return ZG_OK;
}

zg_status zg_reset(zg_instance *c, const char *fn)
{
    CHECK(c, fn, MODE_ANY);
    load_start_values(c, 0.0);
    return ZG_OK;
}

/* ---- variables ------------------------------------------------------------------------- */

static const char *type_name(zv_type t)
{
    return t == ZV_FLOAT64 ? "Float64 (Real)" : t == ZV_INT32 ? "Int32 (Integer)" : "Boolean";
}

static const zv_info *lookup(zg_instance *c, const char *fn, unsigned int vr, zv_type type,
                             int whole_arrays, unsigned int *elem)
{
    char buf[200];
    const zv_info *v;
    if (vr > MAX_VR || VR_INDEX[vr] < 0 || (whole_arrays && VARIABLES[VR_INDEX[vr]].vr != vr)) {
        snprintf(buf, sizeof buf, "unknown value reference %u", vr);
        zg_fail(c, fn, buf);
        return NULL;
    }
    v = &VARIABLES[VR_INDEX[vr]];
    if (v->type != type) {
        snprintf(buf, sizeof buf, "value reference %u (%s) is not of type %s", vr, v->name,
                 type_name(type));
        zg_fail(c, fn, buf);
        return NULL;
    }
    *elem = vr - v->vr;
    return v;
}

zg_status zg_get(zg_instance *c, const char *fn, const unsigned int vr[], size_t nvr,
                 zv_type type, void *values, size_t n_values, int whole_arrays,
                 zg_bool_repr bools)
{
    size_t i, k = 0;
    CHECK(c, fn, MODE_ANY);
    if (nvr > 0 && (vr == NULL || values == NULL)) {
        return zg_fail(c, fn, "valueReferences or values is NULL");
    }
    refresh(c);
    for (i = 0; i < nvr; i++) {
        unsigned int e0, e, count;
        const zv_info *v = lookup(c, fn, vr[i], type, whole_arrays, &e0);
        const char *base;
        if (v == NULL) {
            return ZG_ERROR;
        }
        count = whole_arrays ? v->count : 1;
        if (k + count > n_values) {
            return zg_fail(c, fn, "nValues is smaller than the total size of the variables");
        }
        base = (const char *)&c->g.m.v + v->offset;
        for (e = e0; e < e0 + count; e++, k++) {
            if (v->causality == ZV_INDEPENDENT) {
                ((double *)values)[k] = zg_time(c);
            } else if (type == ZV_FLOAT64) {
                ((double *)values)[k] = ((const double *)base)[e];
            } else if (type == ZV_INT32) {
                ((int *)values)[k] = ((const int *)base)[e];
            } else if (bools == ZG_BOOL_CHAR) {
                ((unsigned char *)values)[k] = ((const int *)base)[e] != 0;
            } else {
                ((int *)values)[k] = ((const int *)base)[e] != 0;
            }
        }
    }
    if (k != n_values) {
        return zg_fail(c, fn, "nValues is larger than the total size of the variables");
    }
    return ZG_OK;
}

zg_status zg_set(zg_instance *c, const char *fn, const unsigned int vr[], size_t nvr,
                 zv_type type, const void *values, size_t n_values, int whole_arrays,
                 zg_bool_repr bools)
{
    size_t i, k = 0;
    CHECK(c, fn, MODE_INSTANTIATED | MODE_INIT | MODE_EVENT | MODE_STEP | MODE_CONTINUOUS);
    if (nvr > 0 && (vr == NULL || values == NULL)) {
        return zg_fail(c, fn, "valueReferences or values is NULL");
    }
    for (i = 0; i < nvr; i++) {
        unsigned int e0, e, count;
        const zv_info *v = lookup(c, fn, vr[i], type, whole_arrays, &e0);
        char *base;
        char buf[200];
        if (v == NULL) {
            return ZG_ERROR;
        }
        if (v->causality != ZV_PARAMETER && v->causality != ZV_INPUT) {
            snprintf(buf, sizeof buf, "%s is not a parameter or an input: it cannot be set",
                     v->name);
            return zg_fail(c, fn, buf);
        }
        if (v->causality == ZV_PARAMETER && v->variability == ZV_FIXED &&
            !(c->g.mode & (MODE_INSTANTIATED | MODE_INIT))) {
            snprintf(buf, sizeof buf,
                     "%s is a fixed parameter: set it before the end of initialisation",
                     v->name);
            return zg_fail(c, fn, buf);
        }
        count = whole_arrays ? v->count : 1;
        if (k + count > n_values) {
            return zg_fail(c, fn, "nValues is smaller than the total size of the variables");
        }
        base = (char *)&c->g.m.v + v->offset;
        for (e = e0; e < e0 + count; e++, k++) {
            if (type == ZV_FLOAT64) {
                ((double *)base)[e] = ((const double *)values)[k];
            } else if (type == ZV_INT32) {
                ((int *)base)[e] = ((const int *)values)[k];
            } else if (bools == ZG_BOOL_CHAR) {
                ((int *)base)[e] = ((const unsigned char *)values)[k] ? 1 : 0;
            } else {
                ((int *)base)[e] = ((const int *)values)[k] ? 1 : 0;
            }
        }
    }
    if (k != n_values) {
        return zg_fail(c, fn, "nValues is larger than the total size of the variables");
    }
    c->g.dirty = 1;
    c->g.m.inputs_set = 1;
    return ZG_OK;
}

/* ---- FMU state ------------------------------------------------------------------------- */

zg_status zg_get_state(zg_instance *c, const char *fn, void **state)
{
    int i;
    CHECK(c, fn, MODE_ANY & ~MODE_ERROR);
    if (state == NULL) {
        return zg_fail(c, fn, "the FMU-state pointer is NULL");
    }
    refresh(c);
    i = *state != NULL ? pool_index(&c->pool, *state) : pool_free(&c->pool);
    if (i < 0) {
        return zg_fail(c, fn, *state != NULL
                                  ? "the given FMU state does not belong to this instance"
                                  : "all FMU-state slots are in use: free one first");
    }
    c->pool.snap[i] = c->g;
    c->pool.used[i] = 1;
    *state = &c->pool.snap[i];
    return ZG_OK;
}

zg_status zg_set_state(zg_instance *c, const char *fn, void *state)
{
    int i;
    CHECK(c, fn, MODE_ANY & ~MODE_ERROR);
    i = pool_index(&c->pool, state);
    if (i < 0) {
        return zg_fail(c, fn, "the given FMU state does not belong to this instance");
    }
    /* the whole glue state, the mode included: a state taken right after instantiation
     * brings the instance back to instantiated, one of a running instance lets a fresh
     * one resume stepping */
    c->g = c->pool.snap[i];
    c->g.dirty = 1;
    return ZG_OK;
}

zg_status zg_free_state(zg_instance *c, const char *fn, void **state)
{
    int i;
    if (c == NULL) {
        return ZG_ERROR;
    }
    if (state == NULL) {
        return zg_fail(c, fn, "the FMU-state pointer is NULL");
    }
    if (*state == NULL) {
        return ZG_OK;
    }
    i = pool_index(&c->pool, *state);
    if (i < 0) {
        return zg_fail(c, fn, "the given FMU state does not belong to this instance");
    }
    c->pool.used[i] = 0;
    *state = NULL;
    return ZG_OK;
}

zg_status zg_serialized_size(zg_instance *c, const char *fn, void *state, size_t *size)
{
    if (c == NULL) {
        return ZG_ERROR;
    }
    if (size == NULL) {
        return zg_fail(c, fn, "size is NULL");
    }
    if (pool_index(&c->pool, state) < 0) {
        return zg_fail(c, fn, "the given FMU state does not belong to this instance");
    }
    *size = pool_serial_size();
    return ZG_OK;
}

static void put(unsigned char **p, const void *src, size_t n)
{
    memcpy(*p, src, n);
    *p += n;
}

zg_status zg_serialize(zg_instance *c, const char *fn, void *state, unsigned char *out,
                       size_t size)
{
    int i;
    uint32_t u32;
    uint64_t u64;
    char token[FMU_TOKEN_SIZE];
    unsigned char *p = out;
    if (c == NULL) {
        return ZG_ERROR;
    }
    i = pool_index(&c->pool, state);
    if (i < 0) {
        return zg_fail(c, fn, "the given FMU state does not belong to this instance");
    }
    if (out == NULL || size < pool_serial_size()) {
        return zg_fail(c, fn, "the buffer is smaller than the serialized size");
    }
    u32 = FMU_STATE_MAGIC;
    put(&p, &u32, 4);
    u32 = FMU_STATE_VERSION;
    put(&p, &u32, 4);
    u64 = sizeof(GlueState);
    put(&p, &u64, 8);
    memset(token, 0, sizeof token);
    snprintf(token, sizeof token, "%s", INSTANTIATION_TOKEN);
    put(&p, token, sizeof token);
    u64 = state_checksum((const unsigned char *)&c->pool.snap[i], sizeof(GlueState));
    put(&p, &u64, 8);
    put(&p, &c->pool.snap[i], sizeof(GlueState));
    return ZG_OK;
}

static int is_flag(int v)
{
    return v == 0 || v == 1;
}

/* The glue's own fields of a state from outside; NULL, or what is wrong (into buf). */
static const char *check_glue_state(const zg_instance *c, const GlueState *g, char *buf,
                                    size_t size)
{
    const ModelState *m = &g->m;
    int k;
    if (!(g->mode & c->modes_allowed & ~MODE_ERROR) || (g->mode & (g->mode - 1)) != 0) {
        snprintf(buf, size, "mode = %d is not a mode an FMU state is taken in", g->mode);
        return buf;
    }
    if (!is_flag(g->dirty) || !is_flag(g->ahead) || !is_flag(m->inputs_set) ||
        !is_flag(g->initialised)) {
        return "a flag (dirty, ahead, inputs_set, initialised) is neither 0 nor 1";
    }
    if (g->initialised != ((g->mode & (MODE_EVENT | MODE_STEP | MODE_CONTINUOUS)) != 0) &&
        !(g->mode == MODE_TERMINATED)) {
        snprintf(buf, size, "mode %s with initialised = %d", mode_name(g->mode),
                 g->initialised);
        return buf;
    }
    if (!isfinite(m->t0)) {
        return "the start time t0 is not finite";
    }
    if (m->n < 0 || (double)m->n > FMU_MAX_STEPS) {
        snprintf(buf, size, "step count n = %lld is out of range", (long long)m->n);
        return buf;
    }
    if (m->n != 0 && !g->initialised) {
        return "a state before initialisation has taken steps";
    }
    if (m->step_status < FMU_STEP_OK || m->step_status > FMU_STEP_ERROR) {
        snprintf(buf, size, "the step status (field step_status) = %d is not OK, warning or "
                 "error", m->step_status);
        return buf;
    }
    if (memchr(m->step_message, '\0', sizeof m->step_message) == NULL) {
        return "the step message is not terminated";
    }
    for (k = 0; k < N_VARIABLES; k++) { /* Booleans are stored as 0 or 1 */
        const zv_info *v = &VARIABLES[k];
        unsigned int e;
        if (v->type != ZV_BOOLEAN) {
            continue;
        }
        for (e = 0; e < v->count; e++) {
            int a = ((const int *)((const char *)&m->v + v->offset))[e];
            int b = ((const int *)((const char *)&g->ahead_v + v->offset))[e];
            if (!is_flag(a) || !is_flag(b)) {
                snprintf(buf, size, "Boolean %s = %d is neither 0 nor 1", v->name, a);
                return buf;
            }
        }
    }
    return NULL;
}

/* A state's time rules, once the model's step size is known to be valid. */
static const char *check_state_time(const GlueState *g, char *buf, size_t size)
{
    double h = model_step_size(&g->m), tn;
    if (!g->initialised) {
        return g->ahead ? "a state before initialisation is ahead of the grid" : NULL;
    }
    if (!(isfinite(h) && h > 0.0)) {
        return "the step size is not finite and > 0";
    }
    tn = g->m.t0 + (double)g->m.n * h;
    if (g->ahead && !(g->m.n >= 1 && isfinite(g->t_comm) && g->t_comm < tn &&
                      g->t_comm > tn - h)) {
        snprintf(buf, size, "communication time %.17g s is not within the step before the "
                 "model's grid point %.17g s", g->t_comm, tn);
        return buf;
    }
    return NULL;
}

static void get(const unsigned char **p, void *dst, size_t n)
{
    memcpy(dst, *p, n);
    *p += n;
}

zg_status zg_deserialize(zg_instance *c, const char *fn, const unsigned char *in, size_t size,
                         void **state)
{
    const unsigned char *p = in;
    uint32_t magic, version;
    uint64_t payload, sum;
    char token[FMU_TOKEN_SIZE], own[FMU_TOKEN_SIZE], buf[FMU_MESSAGE_SIZE + 64];
    char msg[FMU_MESSAGE_SIZE];
    const char *err;
    GlueState *g;
    int i;
    if (c == NULL) {
        return ZG_ERROR;
    }
    g = &c->scratch;
    if (state == NULL) {
        return zg_fail(c, fn, "the FMU-state pointer is NULL");
    }
    if (in == NULL || size < FMU_STATE_HEADER) {
        snprintf(buf, sizeof buf, "serialized state of %lu bytes: shorter than its header",
                 (unsigned long)size);
        return zg_fail(c, fn, buf);
    }
    get(&p, &magic, 4);
    get(&p, &version, 4);
    get(&p, &payload, 8);
    get(&p, token, sizeof token);
    get(&p, &sum, 8);
    if (magic != FMU_STATE_MAGIC) {
        return zg_fail(c, fn, "serialized state: not a zts FMU state (magic word)");
    }
    if (version != FMU_STATE_VERSION) {
        snprintf(buf, sizeof buf, "serialized state: format version %u, this FMU reads %u",
                 (unsigned)version, FMU_STATE_VERSION);
        return zg_fail(c, fn, buf);
    }
    if (payload != sizeof(GlueState) || size != pool_serial_size()) {
        snprintf(buf, sizeof buf, "serialized state: %lu bytes with a payload of %llu, this "
                 "FMU's states are %lu bytes", (unsigned long)size,
                 (unsigned long long)payload, (unsigned long)pool_serial_size());
        return zg_fail(c, fn, buf);
    }
    memset(own, 0, sizeof own);
    snprintf(own, sizeof own, "%s", INSTANTIATION_TOKEN);
    if (memcmp(token, own, sizeof own) != 0) {
        return zg_fail(c, fn, "serialized state: taken from another FMU or another build "
                              "of it (instantiation token)");
    }
    if (state_checksum(p, sizeof(GlueState)) != sum) {
        return zg_fail(c, fn, "serialized state: checksum mismatch (the bytes were changed)");
    }
    i = *state != NULL ? pool_index(&c->pool, *state) : pool_free(&c->pool);
    if (i < 0) {
        return zg_fail(c, fn, *state != NULL
                                  ? "the given FMU state does not belong to this instance"
                                  : "all FMU-state slots are in use: free one first");
    }
    memcpy(g, p, sizeof(GlueState));
    err = check_glue_state(c, g, buf, sizeof buf);
    if (err == NULL) {
        msg[0] = '\0';
        if (model_check_state(&g->m, g->initialised, &c->check, msg, sizeof msg) != 0) {
            snprintf(buf, sizeof buf, "serialized state: %s", msg);
            err = buf;
        } else {
            err = check_state_time(g, buf, sizeof buf);
        }
        if (err == NULL && g->ahead) {
            /* ahead of the grid, the variables of the grid point are shown once the
             * communication time gets there: they are checked as the model's too */
            c->ahead = g->m;
            c->ahead.v = g->ahead_v;
            if (model_check_state(&c->ahead, 1, &c->check, msg, sizeof msg) != 0) {
                snprintf(buf, sizeof buf, "serialized state: at the grid point ahead, %s", msg);
                err = buf;
            }
        }
    }
    if (err != NULL) {
        char full[FMU_MESSAGE_SIZE + 96];
        snprintf(full, sizeof full, "%s%s", strncmp(err, "serialized", 10) == 0 ? "" :
                 "serialized state: ", err);
        return zg_fail(c, fn, full);
    }
    c->pool.snap[i] = *g;
    c->pool.used[i] = 1;
    *state = &c->pool.snap[i];
    return ZG_OK;
}

/* ---- doStep ---------------------------------------------------------------------------- */

/* Copy the output variables of `from` into `to` (the rest of `to` stays). */
static void copy_outputs(ModelVars *to, const ModelVars *from)
{
    int k;
    for (k = 0; k < N_VARIABLES; k++) {
        const zv_info *v = &VARIABLES[k];
        if (v->causality == ZV_OUTPUT) {
            size_t n = v->count * (v->type == ZV_FLOAT64 ? sizeof(double) : sizeof(int));
            memcpy((char *)to + v->offset, (const char *)from + v->offset, n);
        }
    }
}

zg_status zg_do_step(zg_instance *c, const char *fn, double tc, double h_comm)
{
    GlueState *g;
    double h, t, q_start, q_end;
    long long target, k;
    int on_grid;
    char buf[320];
    ModelVars held;
    zg_status result = ZG_OK;
    CHECK(c, fn, MODE_STEP);
    g = &c->g;
    h = model_step_size(&g->m);
    t = zg_time(c);
    if (!(fabs(tc - t) <= FMU_GRID_TOL * h)) {
        snprintf(buf, sizeof buf,
                 "currentCommunicationPoint = %.17g s, but the FMU is at t = %.17g s",
                 tc, t);
        return zg_fail(c, fn, buf);
    }
    /* in grid units from t0; the FMU's own time, not the importer's sum, is the start */
    q_start = g->ahead ? (g->t_comm - g->m.t0) / h : (double)g->m.n;
    q_end = q_start + h_comm / h;
    if (!(h_comm > 0.0 && q_end < FMU_MAX_STEPS)) {
        snprintf(buf, sizeof buf,
                 "communicationStepSize = %.17g s: it must be > 0 and reach less than 1e15 "
                 "steps of %.17g s", h_comm, h);
        return zg_fail(c, fn, buf);
    }
    target = (long long)ceil(q_end - FMU_GRID_TOL);
    on_grid = fabs(q_end - floor(q_end + 0.5)) <= FMU_GRID_TOL;
    if (target < g->m.n) {
        target = g->m.n;
    }
    if (g->ahead) {
        if (target == g->m.n && !on_grid) { /* still before the model's grid point */
            g->t_comm = tc + h_comm;
            return ZG_OK;
        }
        copy_outputs(&g->m.v, &g->ahead_v); /* arrived: the grid point's outputs */
        g->ahead = 0;
        g->dirty = 1;
    }
    refresh(c);
    memset(&held, 0, sizeof held);
    for (k = g->m.n; k < target; k++) {
        int last_ahead = k == target - 1 && !on_grid;
        if (last_ahead) { /* the outputs of t_k hold until the communication time gets there */
            model_update_outputs(&g->m);
            held = g->m.v;
        }
        g->m.step_status = FMU_STEP_OK;
        g->m.step_message[0] = '\0';
        model_do_step(&g->m);
        g->m.n += 1;
        if (g->m.step_status == FMU_STEP_WARNING) {
            zg_log(c, ZG_WARNING, "logStatusWarning", g->m.step_message);
            result = ZG_WARNING;
        } else if (g->m.step_status != FMU_STEP_OK) {
            zg_log(c, ZG_ERROR, "logStatusError", g->m.step_message);
            /* the outputs keep the step's values for inspection (get is allowed in the
             * error state); only terminate, reset and free bring the instance back */
            g->mode = MODE_ERROR;
            result = ZG_ERROR;
            break;
        }
        if (last_ahead) {
            g->ahead_v = g->m.v;
            copy_outputs(&g->m.v, &held);
            g->ahead = 1;
            g->t_comm = tc + h_comm;
        }
    }
    /* feedthrough outputs at the new grid point follow from the inputs held or set there */
    g->dirty = 1;
    g->m.inputs_set = 0;
    return result;
}
