/* FMI 2.0 co-simulation: the standard's names and types over the shared glue (fmu_glue.c).
 *
 * The instance is one allocation through the importer's allocateMemory; nothing is
 * allocated afterwards.
 */
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_glue.h"

#ifdef FMU_ME
#define MODES_FMI2 (MODE_INSTANTIATED | MODE_INIT | MODE_EVENT | MODE_CONTINUOUS | \
                    MODE_TERMINATED | MODE_ERROR)
#define FMU_TYPE fmi2ModelExchange
#define FMU_TYPE_TEXT "model exchange"
#else
#define MODES_FMI2 (MODE_INSTANTIATED | MODE_INIT | MODE_STEP | MODE_TERMINATED | MODE_ERROR)
#define FMU_TYPE fmi2CoSimulation
#define FMU_TYPE_TEXT "co-simulation"
#endif

typedef struct {
    zg_instance z; /* first: a zg_instance pointer is an Instance pointer */
    fmi2CallbackFunctions cb;
} Instance;

#define Z(comp) ((comp) ? &((Instance *)(comp))->z : NULL)
#define ST(x) ((fmi2Status)(x))

/* The importer's logger takes a printf format; a '%' in our text would read as one. */
static void emit(const zg_instance *z, zg_status status, const char *category, const char *text)
{
    const Instance *c = (const Instance *)z;
    char buf[512];
    size_t i;
    if (c->cb.logger == NULL) {
        return;
    }
    snprintf(buf, sizeof buf, "%s", text);
    for (i = 0; buf[i] != '\0'; i++) {
        if (buf[i] == '%') {
            buf[i] = '#';
        }
    }
    c->cb.logger(c->cb.componentEnvironment, z->name, (fmi2Status)status, category, buf);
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
    return ST(zg_set_debug_logging(Z(comp), "fmi2SetDebugLogging", loggingOn, nCategories,
                                   categories));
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
    zg_init(&c->z, instanceName, loggingOn, FMU_TYPE == fmi2ModelExchange, MODES_FMI2, emit);
    if (fmuType != FMU_TYPE) {
        zg_fail(&c->z, "fmi2Instantiate", "this FMU supports " FMU_TYPE_TEXT " only");
        functions->freeMemory(c);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, INSTANTIATION_TOKEN) != 0) {
        char buf[200];
        snprintf(buf, sizeof buf, "GUID \"%.80s\" does not match this binary's %s",
                 fmuGUID ? fmuGUID : "(null)", INSTANTIATION_TOKEN);
        zg_fail(&c->z, "fmi2Instantiate", buf);
        functions->freeMemory(c);
        return NULL;
    }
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
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    return ST(zg_setup(Z(comp), "fmi2SetupExperiment", startTime));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp)
{
    return ST(zg_enter_init(Z(comp), "fmi2EnterInitializationMode"));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp)
{
    return ST(zg_exit_init(Z(comp), "fmi2ExitInitializationMode"));
}

fmi2Status fmi2Terminate(fmi2Component comp)
{
    return ST(zg_terminate(Z(comp), "fmi2Terminate"));
}

fmi2Status fmi2Reset(fmi2Component comp)
{
    return ST(zg_reset(Z(comp), "fmi2Reset"));
}

/* ---- getting and setting variables: one scalar per value reference -------------------- */

#define GETSET(NAME, OP, CONST, CTYPE, ZTYPE)                                                 \
    fmi2Status NAME(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,            \
                    CONST CTYPE value[])                                                      \
    {                                                                                         \
        return ST(OP(Z(comp), #NAME, vr, nvr, ZTYPE, value, nvr, 0, ZG_BOOL_INT));            \
    }

GETSET(fmi2GetReal, zg_get, , fmi2Real, ZV_FLOAT64)
GETSET(fmi2GetInteger, zg_get, , fmi2Integer, ZV_INT32)
GETSET(fmi2GetBoolean, zg_get, , fmi2Boolean, ZV_BOOLEAN)
GETSET(fmi2SetReal, zg_set, const, fmi2Real, ZV_FLOAT64)
GETSET(fmi2SetInteger, zg_set, const, fmi2Integer, ZV_INT32)
GETSET(fmi2SetBoolean, zg_set, const, fmi2Boolean, ZV_BOOLEAN)

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    (void)vr;
    (void)value;
    if (comp == NULL) {
        return fmi2Error;
    }
    return nvr == 0 ? fmi2OK : ST(zg_fail(Z(comp), "fmi2GetString", "this FMU has no String variables"));
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    (void)vr;
    (void)value;
    if (comp == NULL) {
        return fmi2Error;
    }
    return nvr == 0 ? fmi2OK : ST(zg_fail(Z(comp), "fmi2SetString", "this FMU has no String variables"));
}

/* ---- FMU state ------------------------------------------------------------------------ */

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate)
{
    return ST(zg_get_state(Z(comp), "fmi2GetFMUstate", (void **)FMUstate));
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate)
{
    return ST(zg_set_state(Z(comp), "fmi2SetFMUstate", FMUstate));
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate)
{
    return ST(zg_free_state(Z(comp), "fmi2FreeFMUstate", (void **)FMUstate));
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size)
{
    return ST(zg_serialized_size(Z(comp), "fmi2SerializedFMUstateSize", FMUstate, size));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size)
{
    return ST(zg_serialize(Z(comp), "fmi2SerializeFMUstate", FMUstate,
                           (unsigned char *)serializedState, size));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate)
{
    return ST(zg_deserialize(Z(comp), "fmi2DeSerializeFMUstate",
                             (const unsigned char *)serializedState, size, (void **)FMUstate));
}

/* ---- not provided (capability flags in modelDescription.xml say so) ------------------- */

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
    return ST(zg_fail(Z(comp), "fmi2GetDirectionalDerivative",
                      "not provided (providesDirectionalDerivative = false)"));
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return ST(zg_fail(Z(comp), "fmi2SetRealInputDerivatives",
                      "inputs are sampled and held (canInterpolateInputs = false)"));
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return ST(zg_fail(Z(comp), "fmi2GetRealOutputDerivatives",
                      "not provided (maxOutputDerivativeOrder = 0)"));
}

/* ---- co-simulation -------------------------------------------------------------------- */

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    return ST(zg_do_step(Z(comp), "fmi2DoStep", currentCommunicationPoint,
                         communicationStepSize));
}

fmi2Status fmi2CancelStep(fmi2Component comp)
{
    return ST(zg_fail(Z(comp), "fmi2CancelStep", "doStep never runs asynchronously"));
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s;
    (void)value;
    return comp == NULL ? fmi2Error : fmi2Discard; /* doStep is synchronous: nothing pending */
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value)
{
    if (comp == NULL) {
        return fmi2Error;
    }
    if (s == fmi2LastSuccessfulTime && value != NULL) {
        *value = zg_time(Z(comp));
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

#ifdef FMU_ME
/* ---- model exchange ------------------------------------------------------------------- */

fmi2Status fmi2EnterEventMode(fmi2Component comp)
{
    return ST(zg_me_enter_event_mode(Z(comp), "fmi2EnterEventMode"));
}

fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *info)
{
    int more = 0, terminate = 0, defined = 0;
    double next = 0.0;
    zg_status st = zg_me_update_discrete(Z(comp), "fmi2NewDiscreteStates", &more, &terminate,
                                         &defined, &next);
    if (st == ZG_OK && info != NULL) {
        info->newDiscreteStatesNeeded = more ? fmi2True : fmi2False;
        info->terminateSimulation = terminate ? fmi2True : fmi2False;
        info->nominalsOfContinuousStatesChanged = fmi2False;
        info->valuesOfContinuousStatesChanged = fmi2True;
        info->nextEventTimeDefined = defined ? fmi2True : fmi2False;
        info->nextEventTime = next;
    }
    return ST(st);
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp)
{
    return ST(zg_me_enter_continuous(Z(comp), "fmi2EnterContinuousTimeMode"));
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation)
{
    int event = 0, terminate = 0;
    zg_status st;
    (void)noSetFMUStatePriorToCurrentPoint;
    st = zg_me_completed_step(Z(comp), "fmi2CompletedIntegratorStep", &event, &terminate);
    if (enterEventMode) *enterEventMode = event ? fmi2True : fmi2False;
    if (terminateSimulation) *terminateSimulation = terminate ? fmi2True : fmi2False;
    return ST(st);
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time)
{
    return ST(zg_me_set_time(Z(comp), "fmi2SetTime", time));
}

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx)
{
    return ST(zg_me_states(Z(comp), "fmi2SetContinuousStates", (double *)x, nx, 1));
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real derivatives[], size_t nx)
{
    return ST(zg_me_derivatives(Z(comp), "fmi2GetDerivatives", derivatives, nx));
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real eventIndicators[], size_t ni)
{
    return ST(zg_me_event_indicators(Z(comp), "fmi2GetEventIndicators", eventIndicators, ni));
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx)
{
    return ST(zg_me_states(Z(comp), "fmi2GetContinuousStates", x, nx, 0));
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x_nominal[], size_t nx)
{
    return ST(zg_me_nominals(Z(comp), "fmi2GetNominalsOfContinuousStates", x_nominal, nx));
}
#endif
