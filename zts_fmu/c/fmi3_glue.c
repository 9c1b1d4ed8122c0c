/* FMI 3.0 co-simulation: the standard's names and types over the shared glue (fmu_glue.c).
 *
 * The instance is one calloc at instantiation; nothing is allocated afterwards. Arrays
 * (the shaper's A and t) are FMI 3 arrays: one value reference for the whole array.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmu_glue.h"

typedef struct {
    zg_instance z; /* first: a zg_instance pointer is an Instance pointer */
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback logger;
} Instance;

#define Z(inst) ((inst) ? &((Instance *)(inst))->z : NULL)
#define ST(x) ((fmi3Status)(x))
#define UNSUPPORTED(fn, why) return ST(zg_fail(Z(instance), fn, why))

static void emit(const zg_instance *z, zg_status status, const char *category, const char *text)
{
    const Instance *c = (const Instance *)z;
    if (c->logger != NULL) {
        c->logger(c->env, (fmi3Status)status, category, text);
    }
}

/* ---- inquiry, logging, creation ------------------------------------------------------ */

const char *fmi3GetVersion(void)
{
    return fmi3Version;
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    return ST(zg_set_debug_logging(Z(instance), "fmi3SetDebugLogging", loggingOn, nCategories,
                                   categories));
}

static fmi3Instance refuse(fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                           const char *text)
{
    if (log != NULL) {
        log(env, fmi3Error, "logStatusError", text);
    }
    return NULL;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
#ifdef FMU_ME
    Instance *c;
    (void)resourcePath;
    (void)visible;
    if (instantiationToken == NULL || strcmp(instantiationToken, INSTANTIATION_TOKEN) != 0) {
        return refuse(instanceEnvironment, logMessage,
                      "fmi3InstantiateModelExchange: instantiationToken does not match this "
                      "binary's " INSTANTIATION_TOKEN);
    }
    c = (Instance *)calloc(1, sizeof(Instance)); /* the one allocation of its life */
    if (c == NULL) {
        return refuse(instanceEnvironment, logMessage,
                      "fmi3InstantiateModelExchange: out of memory");
    }
    c->env = instanceEnvironment;
    c->logger = logMessage;
    zg_init(&c->z, instanceName, loggingOn, 1, MODE_ANY, emit);
    return c;
#else
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    return refuse(instanceEnvironment, logMessage,
                  "fmi3InstantiateModelExchange: this FMU supports co-simulation only");
#endif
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
#ifdef FMU_ME
    return refuse(instanceEnvironment, logMessage,
                  "fmi3InstantiateCoSimulation: this FMU supports model exchange only");
#endif
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    if (instantiationToken == NULL || strcmp(instantiationToken, INSTANTIATION_TOKEN) != 0) {
        return refuse(instanceEnvironment, logMessage,
                      "fmi3InstantiateCoSimulation: instantiationToken does not match this "
                      "binary's " INSTANTIATION_TOKEN);
    }
    c = (Instance *)calloc(1, sizeof(Instance)); /* the one allocation of its life */
    if (c == NULL) {
        return refuse(instanceEnvironment, logMessage,
                      "fmi3InstantiateCoSimulation: out of memory");
    }
    c->env = instanceEnvironment;
    c->logger = logMessage;
    zg_init(&c->z, instanceName, loggingOn, eventModeUsed, MODE_ANY, emit);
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
    return refuse(instanceEnvironment, logMessage,
                  "fmi3InstantiateScheduledExecution: this FMU supports co-simulation only");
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
    zg_status st;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    st = zg_setup(Z(instance), "fmi3EnterInitializationMode", startTime);
    return st != ZG_OK ? ST(st) : ST(zg_enter_init(Z(instance), "fmi3EnterInitializationMode"));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    return ST(zg_exit_init(Z(instance), "fmi3ExitInitializationMode"));
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    zg_instance *z = Z(instance);
#ifdef FMU_ME
    return ST(zg_me_enter_event_mode(z, "fmi3EnterEventMode"));
#endif
    if (!zg_check_mode(z, "fmi3EnterEventMode", MODE_STEP | MODE_EVENT)) {
        return fmi3Error;
    }
    if (!z->event_mode_used) {
        return ST(zg_fail(z, "fmi3EnterEventMode", "instantiated with eventModeUsed = false"));
    }
    z->g.mode = MODE_EVENT;
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime)
{
#ifdef FMU_ME
    {
        int more = 0, terminate = 0, defined = 0;
        double next = 0.0;
        zg_status st = zg_me_update_discrete(Z(instance), "fmi3UpdateDiscreteStates", &more,
                                             &terminate, &defined, &next);
        if (st == ZG_OK) {
            if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = more != 0;
            if (terminateSimulation) *terminateSimulation = terminate != 0;
            if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
            if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = fmi3True;
            if (nextEventTimeDefined) *nextEventTimeDefined = defined != 0;
            if (nextEventTime) *nextEventTime = next;
        }
        return ST(st);
    }
#endif
    if (!zg_check_mode(Z(instance), "fmi3UpdateDiscreteStates", MODE_EVENT)) {
        return fmi3Error;
    }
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
    zg_instance *z = Z(instance);
    if (!zg_check_mode(z, "fmi3EnterStepMode", MODE_EVENT)) {
        return fmi3Error;
    }
    z->g.mode = MODE_STEP;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    return ST(zg_terminate(Z(instance), "fmi3Terminate"));
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    return ST(zg_reset(Z(instance), "fmi3Reset"));
}

/* ---- getting and setting variables: whole arrays per value reference ------------------ */

#define GETSET(NAME, OP, CONST, CTYPE, ZTYPE, BOOLS)                                          \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[],        \
                    size_t nValueReferences, CONST CTYPE values[], size_t nValues)            \
    {                                                                                         \
        return ST(OP(Z(instance), #NAME, valueReferences, nValueReferences, ZTYPE, values,    \
                     nValues, 1, BOOLS));                                                     \
    }

GETSET(fmi3GetFloat64, zg_get, , fmi3Float64, ZV_FLOAT64, ZG_BOOL_INT)
GETSET(fmi3GetInt32, zg_get, , fmi3Int32, ZV_INT32, ZG_BOOL_INT)
GETSET(fmi3GetBoolean, zg_get, , fmi3Boolean, ZV_BOOLEAN, ZG_BOOL_CHAR)
GETSET(fmi3SetFloat64, zg_set, const, fmi3Float64, ZV_FLOAT64, ZG_BOOL_INT)
GETSET(fmi3SetInt32, zg_set, const, fmi3Int32, ZV_INT32, ZG_BOOL_INT)
GETSET(fmi3SetBoolean, zg_set, const, fmi3Boolean, ZV_BOOLEAN, ZG_BOOL_CHAR)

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
        UNSUPPORTED(#NAME, "this FMU has no variables of that type");                         \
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

/* ---- clocks: none. One macro writes each stub: (void) its arguments, an error. -------- */

#define CLOCK_STUB(NAME, PARAMS, UNUSED)                                                      \
    fmi3Status NAME PARAMS                                                                    \
    {                                                                                         \
        UNUSED;                                                                               \
        UNSUPPORTED(#NAME, "this FMU has no clocks");                                         \
    }

CLOCK_STUB(fmi3GetClock,
           (fmi3Instance instance, const fmi3ValueReference valueReferences[],
            size_t nValueReferences, fmi3Clock values[]),
           (void)valueReferences; (void)nValueReferences; (void)values)
CLOCK_STUB(fmi3SetClock,
           (fmi3Instance instance, const fmi3ValueReference valueReferences[],
            size_t nValueReferences, const fmi3Clock values[]),
           (void)valueReferences; (void)nValueReferences; (void)values)
CLOCK_STUB(fmi3GetIntervalDecimal,
           (fmi3Instance instance, const fmi3ValueReference valueReferences[],
            size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]),
           (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers)
CLOCK_STUB(fmi3GetIntervalFraction,
           (fmi3Instance instance, const fmi3ValueReference valueReferences[],
            size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
            fmi3IntervalQualifier qualifiers[]),
           (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
           (void)qualifiers)
CLOCK_STUB(fmi3GetShiftDecimal,
           (fmi3Instance instance, const fmi3ValueReference valueReferences[],
            size_t nValueReferences, fmi3Float64 shifts[]),
           (void)valueReferences; (void)nValueReferences; (void)shifts)
CLOCK_STUB(fmi3GetShiftFraction,
           (fmi3Instance instance, const fmi3ValueReference valueReferences[],
            size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]),
           (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions)
CLOCK_STUB(fmi3SetIntervalDecimal,
           (fmi3Instance instance, const fmi3ValueReference valueReferences[],
            size_t nValueReferences, const fmi3Float64 intervals[]),
           (void)valueReferences; (void)nValueReferences; (void)intervals)
CLOCK_STUB(fmi3SetIntervalFraction,
           (fmi3Instance instance, const fmi3ValueReference valueReferences[],
            size_t nValueReferences, const fmi3UInt64 counters[],
            const fmi3UInt64 resolutions[]),
           (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions)
CLOCK_STUB(fmi3SetShiftDecimal,
           (fmi3Instance instance, const fmi3ValueReference valueReferences[],
            size_t nValueReferences, const fmi3Float64 shifts[]),
           (void)valueReferences; (void)nValueReferences; (void)shifts)
CLOCK_STUB(fmi3SetShiftFraction,
           (fmi3Instance instance, const fmi3ValueReference valueReferences[],
            size_t nValueReferences, const fmi3UInt64 counters[],
            const fmi3UInt64 resolutions[]),
           (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions)
CLOCK_STUB(fmi3ActivateModelPartition,
           (fmi3Instance instance, fmi3ValueReference clockReference,
            fmi3Float64 activationTime),
           (void)clockReference; (void)activationTime)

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
    return ST(zg_get_state(Z(instance), "fmi3GetFMUState", (void **)FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    return ST(zg_set_state(Z(instance), "fmi3SetFMUState", FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    return ST(zg_free_state(Z(instance), "fmi3FreeFMUState", (void **)FMUState));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    return ST(zg_serialized_size(Z(instance), "fmi3SerializedFMUStateSize", FMUState, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size)
{
    return ST(zg_serialize(Z(instance), "fmi3SerializeFMUState", FMUState, serializedState,
                           size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState)
{
    return ST(zg_deserialize(Z(instance), "fmi3DeserializeFMUState", serializedState, size,
                             (void **)FMUState));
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

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    UNSUPPORTED("fmi3EvaluateDiscreteStates", "providesEvaluateDiscreteStates = false");
}

#ifdef FMU_ME
/* ---- model exchange ------------------------------------------------------------------- */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    return ST(zg_me_enter_continuous(Z(instance), "fmi3EnterContinuousTimeMode"));
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    int event = 0, terminate = 0;
    zg_status st;
    (void)noSetFMUStatePriorToCurrentPoint;
    st = zg_me_completed_step(Z(instance), "fmi3CompletedIntegratorStep", &event, &terminate);
    if (enterEventMode) *enterEventMode = event != 0;
    if (terminateSimulation) *terminateSimulation = terminate != 0;
    return ST(st);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    return ST(zg_me_set_time(Z(instance), "fmi3SetTime", time));
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    return ST(zg_me_states(Z(instance), "fmi3SetContinuousStates",
                           (double *)continuousStates, nContinuousStates, 1));
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates)
{
    return ST(zg_me_derivatives(Z(instance), "fmi3GetContinuousStateDerivatives", derivatives,
                                nContinuousStates));
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators)
{
    return ST(zg_me_event_indicators(Z(instance), "fmi3GetEventIndicators", eventIndicators,
                                     nEventIndicators));
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    return ST(zg_me_states(Z(instance), "fmi3GetContinuousStates", continuousStates,
                           nContinuousStates, 0));
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates)
{
    return ST(zg_me_nominals(Z(instance), "fmi3GetNominalsOfContinuousStates", nominals,
                             nContinuousStates));
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    if (instance == NULL || nEventIndicators == NULL) {
        return fmi3Error;
    }
    *nEventIndicators = N_EVENT_INDICATORS;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    if (instance == NULL || nContinuousStates == NULL) {
        return fmi3Error;
    }
    *nContinuousStates = N_STATES;
    return fmi3OK;
}

#else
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

#endif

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
    zg_instance *z = Z(instance);
    zg_status st;
    (void)noSetFMUStatePriorToCurrentPoint;
    st = zg_do_step(z, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    if (z != NULL) {
        if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
        if (terminateSimulation) *terminateSimulation = fmi3False;
        if (earlyReturn) *earlyReturn = fmi3False;
        if (lastSuccessfulTime) *lastSuccessfulTime = zg_time(z);
    }
    return ST(st);
}
