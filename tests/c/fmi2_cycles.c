/* Instantiate/free cycles of an FMI 2.0 co-simulation FMU, for running under valgrind.
 *
 * usage: fmi2_cycles LIBRARY GUID CYCLES VR_T_ACC
 * Each cycle: instantiate, set up, initialise, 10 steps, terminate, free. Every 100th
 * cycle sets t_acc = 5 s (invalid) and expects fmi2ExitInitializationMode to fail.
 * Exit status 0 when every call returned what was expected.
 */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi2Functions.h"

static int errors_logged = 0;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env;
    (void)name;
    (void)category;
    (void)message;
    if (status == fmi2Error) {
        errors_logged++;
    }
}

/* POSIX's way to take a function from dlsym without an object-to-function cast */
#define LOAD(T, name) \
    T *name;          \
    *(void **)(&name) = dlsym(lib, #name)

int main(int argc, char **argv)
{
    void *lib;
    int cycles, k, n, bad = 0;
    fmi2ValueReference vr_t_acc;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    if (argc != 5) {
        fprintf(stderr, "usage: %s LIBRARY GUID CYCLES VR_T_ACC\n", argv[0]);
        return 2;
    }
    cycles = atoi(argv[3]);
    vr_t_acc = (fmi2ValueReference)atoi(argv[4]);
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "%s\n", dlerror());
        return 2;
    }
    {
        LOAD(fmi2InstantiateTYPE, fmi2Instantiate);
        LOAD(fmi2SetupExperimentTYPE, fmi2SetupExperiment);
        LOAD(fmi2EnterInitializationModeTYPE, fmi2EnterInitializationMode);
        LOAD(fmi2ExitInitializationModeTYPE, fmi2ExitInitializationMode);
        LOAD(fmi2DoStepTYPE, fmi2DoStep);
        LOAD(fmi2SetRealTYPE, fmi2SetReal);
        LOAD(fmi2TerminateTYPE, fmi2Terminate);
        LOAD(fmi2FreeInstanceTYPE, fmi2FreeInstance);
        LOAD(fmi2GetFMUstateTYPE, fmi2GetFMUstate);
        LOAD(fmi2FreeFMUstateTYPE, fmi2FreeFMUstate);
        for (k = 0; k < cycles; k++) {
            fmi2FMUstate state = NULL;
            const int invalid = k % 100 == 99;
            fmi2Component c = fmi2Instantiate("cycle", fmi2CoSimulation, argv[2], "", &cb,
                                              fmi2False, fmi2False);
            if (c == NULL) {
                fprintf(stderr, "cycle %d: instantiate failed\n", k);
                return 1;
            }
            fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
            fmi2EnterInitializationMode(c);
            if (invalid) {
                const fmi2Real t_acc = 5.0;
                fmi2SetReal(c, &vr_t_acc, 1, &t_acc);
            }
            if ((fmi2ExitInitializationMode(c) == fmi2OK) == invalid) {
                fprintf(stderr, "cycle %d: unexpected initialisation status\n", k);
                bad = 1;
            }
            if (!invalid) {
                for (n = 0; n < 10; n++) {
                    if (fmi2DoStep(c, n * 1e-3, 1e-3, fmi2True) != fmi2OK) {
                        bad = 1;
                    }
                }
                fmi2GetFMUstate(c, &state);
                fmi2FreeFMUstate(c, &state);
                fmi2Terminate(c);
            }
            fmi2FreeInstance(c);
        }
    }
    dlclose(lib);
    if (errors_logged != cycles / 100) {
        fprintf(stderr, "%d errors logged, expected %d\n", errors_logged, cycles / 100);
        bad = 1;
    }
    return bad;
}
