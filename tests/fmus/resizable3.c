/* "resizable": an FMI 3.0 co-simulation FMU whose arrays a structural parameter sizes,
 * written from the FMI 3.0 standard (2.4.7.1 structural parameters, 3.3 Configuration
 * Mode) to test importers, independent of the project's FMU glue.
 *
 *   n      UInt64 structuralParameter, 1 <= n <= 8 (start 3), set in Configuration Mode
 *   gain   Float64[n] parameter        y_i = gain_i * x_i
 *   u      Float64[n] input            x_i' = u_i, integrated exactly over each doStep
 *   y      Float64[n] output
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#define N_MAX 8
enum { VR_TIME = 0, VR_N = 1, VR_GAIN = 2, VR_U = 3, VR_Y = 4 };
enum { M_INSTANTIATED, M_CONFIGURATION, M_INIT, M_STEP, M_TERMINATED };

typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    int mode;
    uint64_t n;
    double gain[N_MAX], u[N_MAX], x[N_MAX], t;
} Inst;

static fmi3Status fail(Inst *s, const char *fmt, ...)
{
    char buf[256];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    if (s && s->log) s->log(s->env, fmi3Error, "logStatusError", buf);
    return fmi3Error;
}

static void defaults(Inst *s)
{
    uint64_t i;
    s->n = 3;
    for (i = 0; i < N_MAX; i++) {
        s->gain[i] = (double)(i + 1);
        s->u[i] = 0.0;
        s->x[i] = 0.0;
    }
    s->t = 0.0;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean on, size_t n,
                               const fmi3String c[])
{
    (void)on; (void)n; (void)c;
    return instance ? fmi3OK : fmi3Error;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference required[], size_t nRequired,
    fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
    fmi3IntermediateUpdateCallback update)
{
    Inst tmp, *s;
    (void)instanceName; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)earlyReturnAllowed; (void)required; (void)nRequired; (void)update;
    memset(&tmp, 0, sizeof tmp);
    tmp.env = env;
    tmp.log = log;
    if (!instantiationToken || strcmp(instantiationToken, "{resizable-3-0000-0000-00000000003}")) {
        fail(&tmp, "instantiation token is not this FMU's");
        return NULL;
    }
    if (eventModeUsed) {
        fail(&tmp, "this FMU has no event mode");
        return NULL;
    }
    s = calloc(1, sizeof *s);
    if (!s) return NULL;
    *s = tmp;
    defaults(s);
    s->mode = M_INSTANTIATED;
    return s;
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    Inst *s = instance;
    if (!s || s->mode != M_INSTANTIATED) return fail(s, "fmi3EnterConfigurationMode: only after instantiation");
    s->mode = M_CONFIGURATION;
    return fmi3OK;
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    Inst *s = instance;
    if (!s || s->mode != M_CONFIGURATION) return fail(s, "fmi3ExitConfigurationMode: not in Configuration Mode");
    s->mode = M_INSTANTIATED;
    return fmi3OK;
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean tolDefined,
                                       fmi3Float64 tol, fmi3Float64 start,
                                       fmi3Boolean stopDefined, fmi3Float64 stop)
{
    Inst *s = instance;
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    if (!s || s->mode != M_INSTANTIATED) return fail(s, "fmi3EnterInitializationMode: not instantiated");
    s->t = start;
    s->mode = M_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    Inst *s = instance;
    if (!s || s->mode != M_INIT) return fail(s, "fmi3ExitInitializationMode: not initialising");
    s->mode = M_STEP;
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) { return fail(instance, "no event mode"); }
fmi3Status fmi3Terminate(fmi3Instance instance)
{
    Inst *s = instance;
    if (!s) return fmi3Error;
    s->mode = M_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    Inst *s = instance;
    if (!s) return fmi3Error;
    defaults(s);
    s->mode = M_INSTANTIATED;
    return fmi3OK;
}

fmi3Status fmi3GetUInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         fmi3UInt64 v[], size_t nv)
{
    Inst *s = instance;
    if (!s) return fmi3Error;
    if (nvr != nv || (nvr == 1 && vr[0] != VR_N) || nvr > 1) return fail(s, "fmi3GetUInt64: only n, once");
    if (nvr == 1) v[0] = s->n;
    return fmi3OK;
}

fmi3Status fmi3SetUInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const fmi3UInt64 v[], size_t nv)
{
    Inst *s = instance;
    if (!s) return fmi3Error;
    if (nvr != nv || nvr > 1 || (nvr == 1 && vr[0] != VR_N)) return fail(s, "fmi3SetUInt64: only n, once");
    if (nvr == 0) return fmi3OK;
    if (s->mode != M_CONFIGURATION) return fail(s, "n is a structural parameter: set it in Configuration Mode");
    if (v[0] < 1 || v[0] > N_MAX) return fail(s, "n = %llu: it must be in 1..%d", (unsigned long long)v[0], N_MAX);
    s->n = v[0];
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 v[], size_t nv)
{
    Inst *s = instance;
    size_t i, k = 0;
    uint64_t j;
    if (!s) return fmi3Error;
    for (i = 0; i < nvr; i++) {
        const double *src = vr[i] == VR_GAIN ? s->gain : vr[i] == VR_U ? s->u : NULL;
        if (vr[i] == VR_TIME) {
            if (k >= nv) return fail(s, "fmi3GetFloat64: nValues too small");
            v[k++] = s->t;
            continue;
        }
        if (vr[i] != VR_GAIN && vr[i] != VR_U && vr[i] != VR_Y) return fail(s, "fmi3GetFloat64: unknown value reference %u", vr[i]);
        if (k + s->n > nv) return fail(s, "fmi3GetFloat64: nValues = %zu is smaller than the arrays (n = %llu)", nv, (unsigned long long)s->n);
        for (j = 0; j < s->n; j++) v[k++] = src ? src[j] : s->gain[j] * s->x[j];
    }
    if (k != nv) return fail(s, "fmi3GetFloat64: nValues = %zu, the arrays hold %zu", nv, k);
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 v[], size_t nv)
{
    Inst *s = instance;
    size_t i, k = 0;
    uint64_t j;
    if (!s) return fmi3Error;
    for (i = 0; i < nvr; i++) {
        double *dst = vr[i] == VR_GAIN ? s->gain : vr[i] == VR_U ? s->u : NULL;
        if (!dst) return fail(s, "fmi3SetFloat64: value reference %u cannot be set", vr[i]);
        if (vr[i] == VR_GAIN && s->mode != M_INSTANTIATED && s->mode != M_INIT) return fail(s, "gain is fixed: set it before initialisation ends");
        if (k + s->n > nv) return fail(s, "fmi3SetFloat64: nValues = %zu is smaller than the arrays (n = %llu)", nv, (unsigned long long)s->n);
        for (j = 0; j < s->n; j++) dst[j] = v[k++];
    }
    if (k != nv) return fail(s, "fmi3SetFloat64: nValues = %zu, the arrays hold %zu", nv, k);
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h,
                      fmi3Boolean noSetPrior, fmi3Boolean *eventNeeded, fmi3Boolean *terminate,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastTime)
{
    Inst *s = instance;
    uint64_t j;
    (void)noSetPrior;
    if (!s || s->mode != M_STEP) return fail(s, "fmi3DoStep: not in Step Mode");
    if (fabs(t - s->t) > 1e-9 * (1.0 + fabs(t))) return fail(s, "fmi3DoStep: the FMU is at %g s, not %g s", s->t, t);
    for (j = 0; j < s->n; j++) s->x[j] += h * s->u[j];
    s->t = t + h;
    if (eventNeeded) *eventNeeded = fmi3False;
    if (terminate) *terminate = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastTime) *lastTime = s->t;
    return fmi3OK;
}
