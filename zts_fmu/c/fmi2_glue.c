/* FMI 2.0 co-simulation glue shared by every zts FMU (model interface: fmu_model.h).
 *
 * One allocation at instantiation holds the model state and a fixed pool of FMU-state
 * snapshots, so nothing is allocated afterwards. Time is an integer step count:
 * t = t0 + n h, never accumulated.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_model.h"
#include "fmu_state.h"

/* FMU-state snapshots one instance can hold at once (fmi2GetFMUstate without a free). */

/* Slack when checking a communication point or step against the grid [steps]. */
#define FMU_GRID_TOL 1e-6

typedef enum {
    MODE_INSTANTIATED = 1,
    MODE_INIT = 2,
    MODE_STEP = 4,
    MODE_TERMINATED = 8,
    MODE_ERROR = 16
} Mode;

typedef struct {
    ModelState s;
    StatePool pool; /* FMU-state snapshots */
    fmi2CallbackFunctions cb;
    char name[64];
    int logging_on;
    int mode;
    int dirty; /* inputs set since the outputs were computed */
} Instance;

/* Serialised state: a magic word, the state size, then the state itself. */
#define FMU_SERIAL_MAGIC 0x5A545332u /* "ZTS2" */

static const char *mode_name(int mode)
{
    switch (mode) {
    case MODE_INSTANTIATED: return "instantiated";
    case MODE_INIT: return "initialization mode";
    case MODE_STEP: return "step mode";
    case MODE_TERMINATED: return "terminated";
    default: return "error";
    }
}

/* The importer's logger takes a printf format; a '%' in our text would read as one. */
static void log_msg(const Instance *c, fmi2Status status, const char *category, const char *text)
{
    char buf[512];
    size_t i;
    if (c == NULL || c->cb.logger == NULL) {
        return;
    }
    if (status == fmi2OK && !c->logging_on) {
        return;
    }
    snprintf(buf, sizeof buf, "%s", text);
    for (i = 0; buf[i] != '\0'; i++) {
        if (buf[i] == '%') {
            buf[i] = '#';
        }
    }
    c->cb.logger(c->cb.componentEnvironment, c->name, status, category, buf);
}

static fmi2Status fail(Instance *c, const char *fn, const char *what)
{
    char buf[512];
    snprintf(buf, sizeof buf, "%s: %s", fn, what);
    log_msg(c, fmi2Error, "logStatusError", buf);
    return fmi2Error;
}

static int check_mode(Instance *c, const char *fn, int allowed)
{
    char buf[160];
    if (c == NULL) {
        return 0;
    }
    if (c->mode & allowed) {
        return 1;
    }
    snprintf(buf, sizeof buf, "not allowed in %s", mode_name(c->mode));
    fail(c, fn, buf);
    return 0;
}

#define CHECK(c, fn, allowed)                 \
    do {                                      \
        if (!check_mode((c), (fn), (allowed))) \
            return fmi2Error;                 \
    } while (0)

static double current_time(const Instance *c)
{
    return c->s.t0 + (double)c->s.n * model_step_size(&c->s);
}

static void refresh(Instance *c)
{
    if (c->dirty && c->mode == MODE_STEP) { /* a model is valid once initialised */
        model_update_outputs(&c->s);
        c->dirty = 0;
    }
}

static void load_start_values(Instance *c)
{
    memset(&c->s, 0, sizeof c->s);
    set_start_values(&c->s.v);
    c->dirty = 1;
}

/* ---- inquiry, logging, creation ------------------------------------------------------ */

const char *fmi2GetTypesPlatform(void)
{
    return fmi2TypesPlatform;
}

const char *fmi2GetVersion(void)
{
    return fmi2Version;
}

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    Instance *c = (Instance *)comp;
    size_t i;
    if (c == NULL) {
        return fmi2Error;
    }
    for (i = 0; i < nCategories; i++) {
        if (strcmp(categories[i], "logEvents") != 0 &&
            strcmp(categories[i], "logStatusWarning") != 0 &&
            strcmp(categories[i], "logStatusError") != 0) {
            char buf[160];
            snprintf(buf, sizeof buf, "unknown log category \"%.100s\"", categories[i]);
            return fail(c, "fmi2SetDebugLogging", buf);
        }
    }
    c->logging_on = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    Instance *c;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL || functions->allocateMemory == NULL || functions->freeMemory == NULL) {
        return NULL; /* no way to allocate nor to report */
    }
    c = (Instance *)functions->allocateMemory(1, sizeof(Instance));
    if (c == NULL) {
        return NULL;
    }
    memset(c, 0, sizeof *c);
    c->cb = *functions;
    snprintf(c->name, sizeof c->name, "%s", instanceName ? instanceName : "");
    c->logging_on = loggingOn ? 1 : 0;
    c->mode = MODE_INSTANTIATED;
    if (fmuType != fmi2CoSimulation) {
        fail(c, "fmi2Instantiate", "this FMU supports co-simulation only");
        functions->freeMemory(c);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, INSTANTIATION_TOKEN) != 0) {
        char buf[200];
        snprintf(buf, sizeof buf, "GUID \"%.80s\" does not match this binary's %s",
                 fmuGUID ? fmuGUID : "(null)", INSTANTIATION_TOKEN);
        fail(c, "fmi2Instantiate", buf);
        functions->freeMemory(c);
        return NULL;
    }
    load_start_values(c);
    return c;
}

void fmi2FreeInstance(fmi2Component comp)
{
    Instance *c = (Instance *)comp;
    if (c != NULL) {
        c->cb.freeMemory(c);
    }
}

/* ---- initialisation, termination ------------------------------------------------------ */

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Instance *c = (Instance *)comp;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    CHECK(c, "fmi2SetupExperiment", MODE_INSTANTIATED);
    if (!isfinite(startTime)) {
        return fail(c, "fmi2SetupExperiment", "startTime is not finite");
    }
    c->s.t0 = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp)
{
    Instance *c = (Instance *)comp;
    CHECK(c, "fmi2EnterInitializationMode", MODE_INSTANTIATED);
    c->mode = MODE_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp)
{
    Instance *c = (Instance *)comp;
    char msg[FMU_MESSAGE_SIZE];
    CHECK(c, "fmi2ExitInitializationMode", MODE_INIT);
    msg[0] = '\0';
    if (model_initialize(&c->s, msg, sizeof msg) != 0) {
        c->mode = MODE_ERROR;
        return fail(c, "fmi2ExitInitializationMode", msg);
    }
    c->s.n = 0;
    c->dirty = 1;
    refresh(c);
    c->mode = MODE_STEP;
    log_msg(c, fmi2OK, "logEvents", "initialised");
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp)
{
    Instance *c = (Instance *)comp;
    CHECK(c, "fmi2Terminate", MODE_STEP | MODE_ERROR);
    c->mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp)
{
    Instance *c = (Instance *)comp;
    CHECK(c, "fmi2Reset",
          MODE_INSTANTIATED | MODE_INIT | MODE_STEP | MODE_TERMINATED | MODE_ERROR);
    load_start_values(c);
    c->mode = MODE_INSTANTIATED;
    return fmi2OK;
}

/* ---- getting and setting variables ---------------------------------------------------- */

static const zv_info *lookup(Instance *c, const char *fn, fmi2ValueReference vr, zv_type type,
                             unsigned int *elem)
{
    static const char *type_names[] = {"Real", "Integer", "Boolean"};
    char buf[160];
    const zv_info *v;
    if (vr > MAX_VR || VR_INDEX[vr] < 0) {
        snprintf(buf, sizeof buf, "unknown value reference %u", (unsigned int)vr);
        fail(c, fn, buf);
        return NULL;
    }
    v = &VARIABLES[VR_INDEX[vr]];
    if (v->type != type) {
        snprintf(buf, sizeof buf, "value reference %u (%s) is not of type %s", (unsigned int)vr,
                 v->name, type_names[type]);
        fail(c, fn, buf);
        return NULL;
    }
    *elem = (unsigned int)(vr - v->vr);
    return v;
}

static fmi2Status get_values(Instance *c, const char *fn, const fmi2ValueReference vr[],
                             size_t nvr, zv_type type, void *values)
{
    size_t i;
    CHECK(c, fn, MODE_INSTANTIATED | MODE_INIT | MODE_STEP | MODE_TERMINATED | MODE_ERROR);
    refresh(c);
    for (i = 0; i < nvr; i++) {
        unsigned int e;
        const zv_info *v = lookup(c, fn, vr[i], type, &e);
        const char *base;
        if (v == NULL) {
            return fmi2Error;
        }
        base = (const char *)&c->s.v + v->offset;
        if (v->causality == ZV_INDEPENDENT) {
            ((fmi2Real *)values)[i] = c->mode & (MODE_STEP | MODE_TERMINATED)
                                          ? current_time(c)
                                          : c->s.t0;
        } else if (type == ZV_FLOAT64) {
            ((fmi2Real *)values)[i] = ((const double *)base)[e];
        } else if (type == ZV_INT32) {
            ((fmi2Integer *)values)[i] = ((const int *)base)[e];
        } else {
            ((fmi2Boolean *)values)[i] = ((const int *)base)[e] != 0;
        }
    }
    return fmi2OK;
}

static fmi2Status set_values(Instance *c, const char *fn, const fmi2ValueReference vr[],
                             size_t nvr, zv_type type, const void *values)
{
    size_t i;
    CHECK(c, fn, MODE_INSTANTIATED | MODE_INIT | MODE_STEP);
    for (i = 0; i < nvr; i++) {
        unsigned int e;
        const zv_info *v = lookup(c, fn, vr[i], type, &e);
        char *base;
        char buf[200];
        if (v == NULL) {
            return fmi2Error;
        }
        if (v->causality != ZV_PARAMETER && v->causality != ZV_INPUT) {
            snprintf(buf, sizeof buf, "%s is not a parameter or an input: it cannot be set",
                     v->name);
            return fail(c, fn, buf);
        }
        if (v->causality == ZV_PARAMETER && v->variability == ZV_FIXED &&
            !(c->mode & (MODE_INSTANTIATED | MODE_INIT))) {
            snprintf(buf, sizeof buf,
                     "%s is a fixed parameter: set it before fmi2ExitInitializationMode",
                     v->name);
            return fail(c, fn, buf);
        }
        base = (char *)&c->s.v + v->offset;
        if (type == ZV_FLOAT64) {
            ((double *)base)[e] = ((const fmi2Real *)values)[i];
        } else if (type == ZV_INT32) {
            ((int *)base)[e] = ((const fmi2Integer *)values)[i];
        } else {
            ((int *)base)[e] = ((const fmi2Boolean *)values)[i] ? 1 : 0;
        }
    }
    c->dirty = 1;
    c->s.inputs_set = 1;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    return get_values((Instance *)comp, "fmi2GetReal", vr, nvr, ZV_FLOAT64, value);
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    return get_values((Instance *)comp, "fmi2GetInteger", vr, nvr, ZV_INT32, value);
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    return get_values((Instance *)comp, "fmi2GetBoolean", vr, nvr, ZV_BOOLEAN, value);
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    Instance *c = (Instance *)comp;
    (void)vr;
    (void)value;
    if (nvr == 0) {
        return fmi2OK;
    }
    return fail(c, "fmi2GetString", "this FMU has no String variables");
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    return set_values((Instance *)comp, "fmi2SetReal", vr, nvr, ZV_FLOAT64, value);
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    return set_values((Instance *)comp, "fmi2SetInteger", vr, nvr, ZV_INT32, value);
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    return set_values((Instance *)comp, "fmi2SetBoolean", vr, nvr, ZV_BOOLEAN, value);
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    Instance *c = (Instance *)comp;
    (void)vr;
    (void)value;
    if (nvr == 0) {
        return fmi2OK;
    }
    return fail(c, "fmi2SetString", "this FMU has no String variables");
}

/* ---- FMU state ------------------------------------------------------------------------ */

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate)
{
    Instance *c = (Instance *)comp;
    int i;
    CHECK(c, "fmi2GetFMUstate", MODE_INSTANTIATED | MODE_INIT | MODE_STEP | MODE_TERMINATED);
    if (FMUstate == NULL) {
        return fail(c, "fmi2GetFMUstate", "FMUstate pointer is NULL");
    }
    refresh(c);
    if (*FMUstate != NULL) {
        i = pool_index(&c->pool, *FMUstate);
        if (i < 0) {
            return fail(c, "fmi2GetFMUstate", "the given FMUstate does not belong to this instance");
        }
    } else {
        i = pool_free(&c->pool);
        if (i < 0) {
            return fail(c, "fmi2GetFMUstate",
                        "all FMU-state slots are in use: free one with fmi2FreeFMUstate");
        }
    }
    c->pool.snap[i] = c->s;
    c->pool.used[i] = 1;
    *FMUstate = (fmi2FMUstate)&c->pool.snap[i];
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate)
{
    Instance *c = (Instance *)comp;
    int i;
    CHECK(c, "fmi2SetFMUstate", MODE_INSTANTIATED | MODE_INIT | MODE_STEP | MODE_TERMINATED);
    i = pool_index(&c->pool, FMUstate);
    if (i < 0) {
        return fail(c, "fmi2SetFMUstate", "the given FMUstate does not belong to this instance");
    }
    c->s = c->pool.snap[i];
    c->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate)
{
    Instance *c = (Instance *)comp;
    int i;
    if (c == NULL || FMUstate == NULL) {
        return fmi2Error;
    }
    if (*FMUstate == NULL) {
        return fmi2OK;
    }
    i = pool_index(&c->pool, *FMUstate);
    if (i < 0) {
        return fail(c, "fmi2FreeFMUstate", "the given FMUstate does not belong to this instance");
    }
    c->pool.used[i] = 0;
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size)
{
    Instance *c = (Instance *)comp;
    if (c == NULL || size == NULL) {
        return fmi2Error;
    }
    if (pool_index(&c->pool, FMUstate) < 0) {
        return fail(c, "fmi2SerializedFMUstateSize", "unknown FMUstate");
    }
    *size = pool_serial_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size)
{
    Instance *c = (Instance *)comp;
    const char *err;
    int i;
    if (c == NULL) {
        return fmi2Error;
    }
    i = pool_index(&c->pool, FMUstate);
    if (i < 0) {
        return fail(c, "fmi2SerializeFMUstate", "unknown FMUstate");
    }
    err = pool_serialize(&c->pool, i, FMU_SERIAL_MAGIC, serializedState, size);
    if (err != NULL) {
        return fail(c, "fmi2SerializeFMUstate", err);
    }
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate)
{
    Instance *c = (Instance *)comp;
    const char *err;
    int i;
    if (c == NULL || FMUstate == NULL) {
        return fmi2Error;
    }
    err = pool_check_serial(FMU_SERIAL_MAGIC, serializedState, size);
    if (err != NULL) {
        return fail(c, "fmi2DeSerializeFMUstate", err);
    }
    i = *FMUstate != NULL ? pool_index(&c->pool, *FMUstate) : pool_free(&c->pool);
    if (i < 0) {
        return fail(c, "fmi2DeSerializeFMUstate", "no free FMU-state slot");
    }
    pool_deserialize(&c->pool, i, serializedState);
    *FMUstate = (fmi2FMUstate)&c->pool.snap[i];
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return fail((Instance *)comp, "fmi2GetDirectionalDerivative",
                "not provided (providesDirectionalDerivative = false)");
}

/* ---- co-simulation -------------------------------------------------------------------- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return fail((Instance *)comp, "fmi2SetRealInputDerivatives",
                "inputs are sampled and held (canInterpolateInputs = false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return fail((Instance *)comp, "fmi2GetRealOutputDerivatives",
                "not provided (maxOutputDerivativeOrder = 0)");
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Instance *c = (Instance *)comp;
    double h, t, q;
    long long steps, k;
    char buf[300];
    fmi2Status result = fmi2OK;
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(c, "fmi2DoStep", MODE_STEP);
    h = model_step_size(&c->s);
    t = current_time(c);
    if (!(fabs(currentCommunicationPoint - t) <= FMU_GRID_TOL * h)) {
        snprintf(buf, sizeof buf,
                 "currentCommunicationPoint = %.17g s, but the FMU is at t = %.17g s (step %lld)",
                 currentCommunicationPoint, t, (long long)c->s.n);
        return fail(c, "fmi2DoStep", buf);
    }
    q = communicationStepSize / h;
    /* range check first: converting NaN or a huge double to an integer is undefined */
    steps = q >= 0.5 && q < 1e15 ? (long long)floor(q + 0.5) : 0;
    if (!(steps >= 1 && fabs(q - (double)steps) <= FMU_GRID_TOL)) {
        snprintf(buf, sizeof buf,
                 "communicationStepSize = %.17g s is not a positive whole multiple of "
                 "step_size = %.17g s",
                 communicationStepSize, h);
        return fail(c, "fmi2DoStep", buf);
    }
    refresh(c);
    for (k = 0; k < steps; k++) {
        c->s.step_status = FMU_STEP_OK;
        c->s.step_message[0] = '\0';
        model_do_step(&c->s);
        c->s.n += 1;
        if (c->s.step_status == FMU_STEP_WARNING) {
            log_msg(c, fmi2Warning, "logStatusWarning", c->s.step_message);
            result = fmi2Warning;
        } else if (c->s.step_status != FMU_STEP_OK) {
            log_msg(c, fmi2Error, "logStatusError", c->s.step_message);
            /* the outputs keep the step's values for inspection (get is allowed in the
             * error state); only terminate, reset and free bring the instance back */
            c->mode = MODE_ERROR;
            result = fmi2Error;
            break;
        }
    }
    /* feedthrough outputs at t_{n+1} follow from the inputs held or set there */
    c->dirty = 1;
    c->s.inputs_set = 0;
    return result;
}

fmi2Status fmi2CancelStep(fmi2Component comp)
{
    return fail((Instance *)comp, "fmi2CancelStep", "doStep never runs asynchronously");
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value)
{
    Instance *c = (Instance *)comp;
    (void)s;
    (void)value;
    if (c == NULL) {
        return fmi2Error;
    }
    return fmi2Discard; /* doStep is synchronous: no pending status */
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value)
{
    Instance *c = (Instance *)comp;
    if (c == NULL) {
        return fmi2Error;
    }
    if (s == fmi2LastSuccessfulTime && value != NULL) {
        *value = current_time(c);
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    (void)value;
    return comp == NULL ? fmi2Error : fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value)
{
    if (comp == NULL) {
        return fmi2Error;
    }
    if (s == fmi2Terminated && value != NULL) {
        *value = fmi2False;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value)
{
    (void)s;
    (void)value;
    return comp == NULL ? fmi2Error : fmi2Discard;
}
