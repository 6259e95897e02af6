/* Non-Python host: dlopen the FMU binary, run 100 steps, free, unload, exit.
 * Usage: c_host LIBRARY RESOURCE_URI   (libpython preloaded, as pythonfmu's README says) */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment e, fmi2String name, fmi2Status s, fmi2String c, fmi2String m, ...)
{
    (void)e; (void)c;
    fprintf(stderr, "[%s %d] %s\n", name, (int)s, m);
}

#define LOAD(type, name) type *name = (type *)dlsym(lib, #name)

int main(int argc, char **argv)
{
    if (argc != 3) return 2;
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) { fprintf(stderr, "%s\n", dlerror()); return 3; }
    LOAD(fmi2InstantiateTYPE, fmi2Instantiate);
    LOAD(fmi2SetupExperimentTYPE, fmi2SetupExperiment);
    LOAD(fmi2EnterInitializationModeTYPE, fmi2EnterInitializationMode);
    LOAD(fmi2ExitInitializationModeTYPE, fmi2ExitInitializationMode);
    LOAD(fmi2DoStepTYPE, fmi2DoStep);
    LOAD(fmi2TerminateTYPE, fmi2Terminate);
    LOAD(fmi2FreeInstanceTYPE, fmi2FreeInstance);
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("repro", fmi2CoSimulation, "", argv[2], &callbacks, fmi2False, fmi2False);
    if (c == NULL) return 3;
    fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    fmi2EnterInitializationMode(c);
    fmi2ExitInitializationMode(c);
    for (int k = 0; k < 100; k++) fmi2DoStep(c, k * 1e-3, 1e-3, fmi2True);
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    dlclose(lib);
    puts("c_host: simulation done, returning from main");
    return 0;
}
