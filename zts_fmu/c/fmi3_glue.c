/* FMI 3.0 co-simulation glue shared by every zts FMU (model interface: fmu_model.h).
 *
 * One allocation at instantiation holds the model state and a fixed pool of FMU-state
 * snapshots, so nothing is allocated afterwards. Time is an integer step count:
 * t = t0 + n h, never accumulated. Arrays (the shaper's A and t) are FMI 3 arrays.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmu_model.h"
#include "fmu_state.h"

#define FMU_GRID_TOL 1e-6
#define FMU_SERIAL_MAGIC 0x5A545333u /* "ZTS3" */

typedef enum {
    MODE_INSTANTIATED = 1,
    MODE_INIT = 2,
    MODE_EVENT = 4,
    MODE_STEP = 8,
    MODE_TERMINATED = 16,
    MODE_ERROR = 32
} Mode;

#define MODE_ANY (MODE_INSTANTIATED | MODE_INIT | MODE_EVENT | MODE_STEP | MODE_TERMINATED | MODE_ERROR)

typedef struct {
    ModelState s;
    StatePool pool; /* FMU-state snapshots */
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback logger;
    char name[64];
    int logging_on;
    int event_mode_used;
    int mode;
    int dirty;
} Instance;

static const char *mode_name(int mode)
{
    switch (mode) {
    case MODE_INSTANTIATED: return "instantiated";
    case MODE_INIT: return "initialization mode";
    case MODE_EVENT: return "event mode";
    case MODE_STEP: return "step mode";
    case MODE_TERMINATED: return "terminated";
    default: return "error";
    }
}

static void log_msg(const Instance *c, fmi3Status status, const char *category, const char *text)
{
    if (c == NULL || c->logger == NULL) {
        return;
    }
    if (status == fmi3OK && !c->logging_on) {
        return;
    }
    c->logger(c->env, status, category, text);
}

static fmi3Status fail(Instance *c, const char *fn, const char *what)
{
    char buf[512];
    snprintf(buf, sizeof buf, "%s: %s", fn, what);
    log_msg(c, fmi3Error, "logStatusError", buf);
    return fmi3Error;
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

#define CHECK(c, fn, allowed)                  \
    do {                                       \
        if (!check_mode((c), (fn), (allowed))) \
            return fmi3Error;                  \
    } while (0)

#define UNSUPPORTED(fn, why) return fail((Instance *)instance, fn, why)

static double current_time(const Instance *c)
{
    return c->s.t0 + (double)c->s.n * model_step_size(&c->s);
}

static void refresh(Instance *c)
{
    if (c->dirty && (c->mode & (MODE_EVENT | MODE_STEP))) { /* valid once initialised */
        model_update_outputs(&c->s);
        c->dirty = 0;
    }
}

static void load_start_values(Instance *c)
{
    double t0 = c->s.t0;
    memset(&c->s, 0, sizeof c->s);
    set_start_values(&c->s.v);
    c->s.t0 = t0;
    c->dirty = 1;
}

/* ---- inquiry, logging, creation ------------------------------------------------------ */

const char *fmi3GetVersion(void)
{
    return fmi3Version;
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    Instance *c = (Instance *)instance;
    size_t i;
    if (c == NULL) {
        return fmi3Error;
    }
    for (i = 0; i < nCategories; i++) {
        if (strcmp(categories[i], "logEvents") != 0 &&
            strcmp(categories[i], "logStatusWarning") != 0 &&
            strcmp(categories[i], "logStatusError") != 0) {
            char buf[160];
            snprintf(buf, sizeof buf, "unknown log category \"%.100s\"", categories[i]);
            return fail(c, "fmi3SetDebugLogging", buf);
        }
    }
    c->logging_on = loggingOn ? 1 : 0;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    if (logMessage != NULL) {
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateModelExchange: this FMU supports co-simulation only");
    }
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    Instance *c;
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    if (instantiationToken == NULL || strcmp(instantiationToken, INSTANTIATION_TOKEN) != 0) {
        if (logMessage != NULL) {
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: instantiationToken does not match this "
                       "binary's " INSTANTIATION_TOKEN);
        }
        return NULL;
    }
    /* the one allocation of the instance's life */
    c = (Instance *)calloc(1, sizeof(Instance));
    if (c == NULL) {
        if (logMessage != NULL) {
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: out of memory");
        }
        return NULL;
    }
    c->env = instanceEnvironment;
    c->logger = logMessage;
    snprintf(c->name, sizeof c->name, "%s", instanceName ? instanceName : "");
    c->logging_on = loggingOn ? 1 : 0;
    c->event_mode_used = eventModeUsed ? 1 : 0;
    c->mode = MODE_INSTANTIATED;
    load_start_values(c);
    return c;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    if (logMessage != NULL) {
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: this FMU supports co-simulation only");
    }
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    free(instance);
}

/* ---- initialisation, events, termination ---------------------------------------------- */

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    Instance *c = (Instance *)instance;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    CHECK(c, "fmi3EnterInitializationMode", MODE_INSTANTIATED);
    if (!isfinite(startTime)) {
        return fail(c, "fmi3EnterInitializationMode", "startTime is not finite");
    }
    c->s.t0 = startTime;
    c->mode = MODE_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    Instance *c = (Instance *)instance;
    char msg[FMU_MESSAGE_SIZE];
    CHECK(c, "fmi3ExitInitializationMode", MODE_INIT);
    msg[0] = '\0';
    if (model_initialize(&c->s, msg, sizeof msg) != 0) {
        c->mode = MODE_ERROR;
        return fail(c, "fmi3ExitInitializationMode", msg);
    }
    c->s.n = 0;
    c->dirty = 1;
    c->mode = c->event_mode_used ? MODE_EVENT : MODE_STEP;
    refresh(c);
    log_msg(c, fmi3OK, "logEvents", "initialised");
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    Instance *c = (Instance *)instance;
    CHECK(c, "fmi3EnterEventMode", MODE_STEP | MODE_EVENT);
    if (!c->event_mode_used) {
        return fail(c, "fmi3EnterEventMode", "instantiated with eventModeUsed = false");
    }
    c->mode = MODE_EVENT;
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime)
{
    Instance *c = (Instance *)instance;
    CHECK(c, "fmi3UpdateDiscreteStates", MODE_EVENT);
    /* the model has no events: every state change happens in doStep */
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
    if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = fmi3False;
    if (nextEventTimeDefined) *nextEventTimeDefined = fmi3False;
    if (nextEventTime) *nextEventTime = 0.0;
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    Instance *c = (Instance *)instance;
    CHECK(c, "fmi3EnterStepMode", MODE_EVENT);
    c->mode = MODE_STEP;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    Instance *c = (Instance *)instance;
    CHECK(c, "fmi3Terminate", MODE_EVENT | MODE_STEP | MODE_ERROR);
    c->mode = MODE_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    Instance *c = (Instance *)instance;
    CHECK(c, "fmi3Reset", MODE_ANY);
    c->s.t0 = 0.0;
    load_start_values(c);
    c->mode = MODE_INSTANTIATED;
    return fmi3OK;
}

/* ---- getting and setting variables ---------------------------------------------------- */

static const char *type_name(zv_type t)
{
    return t == ZV_FLOAT64 ? "Float64" : t == ZV_INT32 ? "Int32" : "Boolean";
}

static const zv_info *lookup(Instance *c, const char *fn, fmi3ValueReference vr, zv_type type)
{
    char buf[160];
    const zv_info *v;
    if (vr > MAX_VR || VR_INDEX[vr] < 0 || VARIABLES[VR_INDEX[vr]].vr != vr) {
        snprintf(buf, sizeof buf, "unknown value reference %u", (unsigned int)vr);
        fail(c, fn, buf);
        return NULL;
    }
    v = &VARIABLES[VR_INDEX[vr]];
    if (v->type != type) {
        snprintf(buf, sizeof buf, "value reference %u (%s) is not of type %s", (unsigned int)vr,
                 v->name, type_name(type));
        fail(c, fn, buf);
        return NULL;
    }
    return v;
}

static fmi3Status get_values(Instance *c, const char *fn, const fmi3ValueReference vr[],
                             size_t nvr, zv_type type, void *values, size_t nValues)
{
    size_t i, k = 0;
    unsigned int e;
    CHECK(c, fn, MODE_ANY);
    refresh(c);
    for (i = 0; i < nvr; i++) {
        const zv_info *v = lookup(c, fn, vr[i], type);
        const char *base;
        if (v == NULL) {
            return fmi3Error;
        }
        if (k + v->count > nValues) {
            return fail(c, fn, "nValues is smaller than the total size of the variables");
        }
        base = (const char *)&c->s.v + v->offset;
        for (e = 0; e < v->count; e++, k++) {
            if (v->causality == ZV_INDEPENDENT) {
                ((fmi3Float64 *)values)[k] =
                    c->mode & (MODE_EVENT | MODE_STEP | MODE_TERMINATED) ? current_time(c)
                                                                          : c->s.t0;
            } else if (type == ZV_FLOAT64) {
                ((fmi3Float64 *)values)[k] = ((const double *)base)[e];
            } else if (type == ZV_INT32) {
                ((fmi3Int32 *)values)[k] = ((const int *)base)[e];
            } else {
                ((fmi3Boolean *)values)[k] = ((const int *)base)[e] != 0;
            }
        }
    }
    if (k != nValues) {
        return fail(c, fn, "nValues is larger than the total size of the variables");
    }
    return fmi3OK;
}

static fmi3Status set_values(Instance *c, const char *fn, const fmi3ValueReference vr[],
                             size_t nvr, zv_type type, const void *values, size_t nValues)
{
    size_t i, k = 0;
    unsigned int e;
    CHECK(c, fn, MODE_INSTANTIATED | MODE_INIT | MODE_EVENT | MODE_STEP);
    for (i = 0; i < nvr; i++) {
        const zv_info *v = lookup(c, fn, vr[i], type);
        char *base;
        char buf[200];
        if (v == NULL) {
            return fmi3Error;
        }
        if (v->causality != ZV_PARAMETER && v->causality != ZV_INPUT) {
            snprintf(buf, sizeof buf, "%s is not a parameter or an input: it cannot be set",
                     v->name);
            return fail(c, fn, buf);
        }
        if (v->causality == ZV_PARAMETER && v->variability == ZV_FIXED &&
            !(c->mode & (MODE_INSTANTIATED | MODE_INIT))) {
            snprintf(buf, sizeof buf,
                     "%s is a fixed parameter: set it before fmi3ExitInitializationMode",
                     v->name);
            return fail(c, fn, buf);
        }
        if (k + v->count > nValues) {
            return fail(c, fn, "nValues is smaller than the total size of the variables");
        }
        base = (char *)&c->s.v + v->offset;
        for (e = 0; e < v->count; e++, k++) {
            if (type == ZV_FLOAT64) {
                ((double *)base)[e] = ((const fmi3Float64 *)values)[k];
            } else if (type == ZV_INT32) {
                ((int *)base)[e] = ((const fmi3Int32 *)values)[k];
            } else {
                ((int *)base)[e] = ((const fmi3Boolean *)values)[k] ? 1 : 0;
            }
        }
    }
    if (k != nValues) {
        return fail(c, fn, "nValues is larger than the total size of the variables");
    }
    c->dirty = 1;
    c->s.inputs_set = 1;
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues)
{
    return get_values((Instance *)instance, "fmi3GetFloat64", valueReferences, nValueReferences,
                      ZV_FLOAT64, values, nValues);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Int32 values[], size_t nValues)
{
    return get_values((Instance *)instance, "fmi3GetInt32", valueReferences, nValueReferences,
                      ZV_INT32, values, nValues);
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Boolean values[], size_t nValues)
{
    return get_values((Instance *)instance, "fmi3GetBoolean", valueReferences, nValueReferences,
                      ZV_BOOLEAN, values, nValues);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues)
{
    return set_values((Instance *)instance, "fmi3SetFloat64", valueReferences, nValueReferences,
                      ZV_FLOAT64, values, nValues);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Int32 values[], size_t nValues)
{
    return set_values((Instance *)instance, "fmi3SetInt32", valueReferences, nValueReferences,
                      ZV_INT32, values, nValues);
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Boolean values[], size_t nValues)
{
    return set_values((Instance *)instance, "fmi3SetBoolean", valueReferences, nValueReferences,
                      ZV_BOOLEAN, values, nValues);
}

/* The model has only Float64, Int32 and Boolean variables: any value reference passed to
 * another type's accessor is an error; an empty call is fine. */
#define NO_SUCH_TYPE(NAME, CTYPE, CONST)                                                      \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[],        \
                    size_t nValueReferences, CONST CTYPE values[], size_t nValues)            \
    {                                                                                         \
        (void)valueReferences;                                                                \
        (void)values;                                                                         \
        (void)nValues;                                                                        \
        if (instance == NULL) {                                                               \
            return fmi3Error;                                                                 \
        }                                                                                     \
        if (nValueReferences == 0) {                                                          \
            return fmi3OK;                                                                    \
        }                                                                                     \
        return fail((Instance *)instance, #NAME, "this FMU has no variables of that type");   \
    }

NO_SUCH_TYPE(fmi3GetFloat32, fmi3Float32, )
NO_SUCH_TYPE(fmi3GetInt8, fmi3Int8, )
NO_SUCH_TYPE(fmi3GetUInt8, fmi3UInt8, )
NO_SUCH_TYPE(fmi3GetInt16, fmi3Int16, )
NO_SUCH_TYPE(fmi3GetUInt16, fmi3UInt16, )
NO_SUCH_TYPE(fmi3GetUInt32, fmi3UInt32, )
NO_SUCH_TYPE(fmi3GetInt64, fmi3Int64, )
NO_SUCH_TYPE(fmi3GetUInt64, fmi3UInt64, )
NO_SUCH_TYPE(fmi3GetString, fmi3String, )
NO_SUCH_TYPE(fmi3SetFloat32, fmi3Float32, const)
NO_SUCH_TYPE(fmi3SetInt8, fmi3Int8, const)
NO_SUCH_TYPE(fmi3SetUInt8, fmi3UInt8, const)
NO_SUCH_TYPE(fmi3SetInt16, fmi3Int16, const)
NO_SUCH_TYPE(fmi3SetUInt16, fmi3UInt16, const)
NO_SUCH_TYPE(fmi3SetUInt32, fmi3UInt32, const)
NO_SUCH_TYPE(fmi3SetInt64, fmi3Int64, const)
NO_SUCH_TYPE(fmi3SetUInt64, fmi3UInt64, const)
NO_SUCH_TYPE(fmi3SetString, fmi3String, const)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[],
                         size_t nValues)
{
    (void)valueReferences;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    if (nValueReferences == 0) {
        return instance ? fmi3OK : fmi3Error;
    }
    UNSUPPORTED("fmi3GetBinary", "this FMU has no Binary variables");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues)
{
    (void)valueReferences;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    if (nValueReferences == 0) {
        return instance ? fmi3OK : fmi3Error;
    }
    UNSUPPORTED("fmi3SetBinary", "this FMU has no Binary variables");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)values;
    UNSUPPORTED("fmi3GetClock", "this FMU has no clocks");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)values;
    UNSUPPORTED("fmi3SetClock", "this FMU has no clocks");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    (void)valueReference;
    (void)nDependencies;
    UNSUPPORTED("fmi3GetNumberOfVariableDependencies",
                "dependencies are given in modelDescription.xml only");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t nDependencies)
{
    (void)dependent;
    (void)elementIndicesOfDependent;
    (void)independents;
    (void)elementIndicesOfIndependents;
    (void)dependencyKinds;
    (void)nDependencies;
    UNSUPPORTED("fmi3GetVariableDependencies",
                "dependencies are given in modelDescription.xml only");
}

/* ---- FMU state ------------------------------------------------------------------------ */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    Instance *c = (Instance *)instance;
    int i;
    CHECK(c, "fmi3GetFMUState", MODE_ANY & ~MODE_ERROR);
    if (FMUState == NULL) {
        return fail(c, "fmi3GetFMUState", "FMUState pointer is NULL");
    }
    refresh(c);
    i = *FMUState != NULL ? pool_index(&c->pool, *FMUState) : pool_free(&c->pool);
    if (i < 0) {
        return fail(c, "fmi3GetFMUState",
                    *FMUState != NULL ? "the given FMUState does not belong to this instance"
                                      : "all FMU-state slots are in use: free one first");
    }
    c->pool.snap[i] = c->s;
    c->pool.used[i] = 1;
    *FMUState = (fmi3FMUState)&c->pool.snap[i];
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    Instance *c = (Instance *)instance;
    int i;
    CHECK(c, "fmi3SetFMUState", MODE_ANY & ~MODE_ERROR);
    i = pool_index(&c->pool, FMUState);
    if (i < 0) {
        return fail(c, "fmi3SetFMUState", "the given FMUState does not belong to this instance");
    }
    c->s = c->pool.snap[i];
    c->dirty = 1;
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    Instance *c = (Instance *)instance;
    int i;
    if (c == NULL || FMUState == NULL) {
        return fmi3Error;
    }
    if (*FMUState == NULL) {
        return fmi3OK;
    }
    i = pool_index(&c->pool, *FMUState);
    if (i < 0) {
        return fail(c, "fmi3FreeFMUState", "the given FMUState does not belong to this instance");
    }
    c->pool.used[i] = 0;
    *FMUState = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    Instance *c = (Instance *)instance;
    if (c == NULL || size == NULL) {
        return fmi3Error;
    }
    if (pool_index(&c->pool, FMUState) < 0) {
        return fail(c, "fmi3SerializedFMUStateSize", "unknown FMUState");
    }
    *size = pool_serial_size();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size)
{
    Instance *c = (Instance *)instance;
    const char *err;
    int i;
    if (c == NULL) {
        return fmi3Error;
    }
    i = pool_index(&c->pool, FMUState);
    if (i < 0) {
        return fail(c, "fmi3SerializeFMUState", "unknown FMUState");
    }
    err = pool_serialize(&c->pool, i, FMU_SERIAL_MAGIC, serializedState, size);
    if (err != NULL) {
        return fail(c, "fmi3SerializeFMUState", err);
    }
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState)
{
    Instance *c = (Instance *)instance;
    const char *err;
    int i;
    if (c == NULL || FMUState == NULL) {
        return fmi3Error;
    }
    err = pool_check_serial(FMU_SERIAL_MAGIC, serializedState, size);
    if (err != NULL) {
        return fail(c, "fmi3DeserializeFMUState", err);
    }
    i = *FMUState != NULL ? pool_index(&c->pool, *FMUState) : pool_free(&c->pool);
    if (i < 0) {
        return fail(c, "fmi3DeserializeFMUState", "no free FMU-state slot");
    }
    pool_deserialize(&c->pool, i, serializedState);
    *FMUState = (fmi3FMUState)&c->pool.snap[i];
    return fmi3OK;
}

/* ---- not provided (capability flags in modelDescription.xml say so) ------------------- */

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    UNSUPPORTED("fmi3GetDirectionalDerivative", "not provided");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    UNSUPPORTED("fmi3GetAdjointDerivative", "not provided");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    UNSUPPORTED("fmi3EnterConfigurationMode", "this FMU has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    UNSUPPORTED("fmi3ExitConfigurationMode", "this FMU has no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)intervals;
    (void)qualifiers;
    UNSUPPORTED("fmi3GetIntervalDecimal", "this FMU has no clocks");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    (void)qualifiers;
    UNSUPPORTED("fmi3GetIntervalFraction", "this FMU has no clocks");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)shifts;
    UNSUPPORTED("fmi3GetShiftDecimal", "this FMU has no clocks");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    UNSUPPORTED("fmi3GetShiftFraction", "this FMU has no clocks");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)intervals;
    UNSUPPORTED("fmi3SetIntervalDecimal", "this FMU has no clocks");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    UNSUPPORTED("fmi3SetIntervalFraction", "this FMU has no clocks");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)shifts;
    UNSUPPORTED("fmi3SetShiftDecimal", "this FMU has no clocks");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    UNSUPPORTED("fmi3SetShiftFraction", "this FMU has no clocks");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    UNSUPPORTED("fmi3EvaluateDiscreteStates", "providesEvaluateDiscreteStates = false");
}

/* ---- model exchange: not provided ---------------------------------------------------- */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    UNSUPPORTED("fmi3EnterContinuousTimeMode", "co-simulation only");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    (void)enterEventMode;
    (void)terminateSimulation;
    UNSUPPORTED("fmi3CompletedIntegratorStep", "co-simulation only");
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    (void)time;
    UNSUPPORTED("fmi3SetTime", "co-simulation only");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    (void)continuousStates;
    (void)nContinuousStates;
    UNSUPPORTED("fmi3SetContinuousStates", "co-simulation only");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates)
{
    (void)derivatives;
    (void)nContinuousStates;
    UNSUPPORTED("fmi3GetContinuousStateDerivatives", "co-simulation only");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators)
{
    (void)eventIndicators;
    (void)nEventIndicators;
    UNSUPPORTED("fmi3GetEventIndicators", "co-simulation only");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    (void)continuousStates;
    (void)nContinuousStates;
    UNSUPPORTED("fmi3GetContinuousStates", "co-simulation only");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates)
{
    (void)nominals;
    (void)nContinuousStates;
    UNSUPPORTED("fmi3GetNominalsOfContinuousStates", "co-simulation only");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    (void)nEventIndicators;
    UNSUPPORTED("fmi3GetNumberOfEventIndicators", "co-simulation only");
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    (void)nContinuousStates;
    UNSUPPORTED("fmi3GetNumberOfContinuousStates", "co-simulation only");
}

/* ---- co-simulation -------------------------------------------------------------------- */

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues)
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)orders;
    (void)values;
    (void)nValues;
    UNSUPPORTED("fmi3GetOutputDerivatives", "maxOutputDerivativeOrder = 0");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    Instance *c = (Instance *)instance;
    double h, t, q;
    long long steps, k;
    char buf[300];
    fmi3Status result = fmi3OK;
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(c, "fmi3DoStep", MODE_STEP);
    h = model_step_size(&c->s);
    t = current_time(c);
    if (!(fabs(currentCommunicationPoint - t) <= FMU_GRID_TOL * h)) {
        snprintf(buf, sizeof buf,
                 "currentCommunicationPoint = %.17g s, but the FMU is at t = %.17g s (step %lld)",
                 currentCommunicationPoint, t, (long long)c->s.n);
        return fail(c, "fmi3DoStep", buf);
    }
    q = communicationStepSize / h;
    /* range check first: converting NaN or a huge double to an integer is undefined */
    steps = q >= 0.5 && q < 1e15 ? (long long)floor(q + 0.5) : 0;
    if (!(steps >= 1 && fabs(q - (double)steps) <= FMU_GRID_TOL)) {
        snprintf(buf, sizeof buf,
                 "communicationStepSize = %.17g s is not a positive whole multiple of "
                 "step_size = %.17g s",
                 communicationStepSize, h);
        return fail(c, "fmi3DoStep", buf);
    }
    refresh(c);
    for (k = 0; k < steps; k++) {
        c->s.step_status = FMU_STEP_OK;
        c->s.step_message[0] = '\0';
        model_do_step(&c->s);
        c->s.n += 1;
        if (c->s.step_status == FMU_STEP_WARNING) {
            log_msg(c, fmi3Warning, "logStatusWarning", c->s.step_message);
            result = fmi3Warning;
        } else if (c->s.step_status != FMU_STEP_OK) {
            log_msg(c, fmi3Error, "logStatusError", c->s.step_message);
            /* the outputs keep the step's values for inspection (get is allowed in the
             * error state); only terminate, reset and free bring the instance back */
            c->mode = MODE_ERROR;
            result = fmi3Error;
            break;
        }
    }
    /* feedthrough outputs at t_{n+1} follow from the inputs held or set there */
    c->dirty = 1;
    c->s.inputs_set = 0;
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = current_time(c);
    return result;
}

/* ---- scheduled execution: not provided ----------------------------------------------- */

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    (void)clockReference;
    (void)activationTime;
    UNSUPPORTED("fmi3ActivateModelPartition", "co-simulation only");
}
