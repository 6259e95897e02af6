/*
 * A minimal FMI 2.0 co-simulation host with no Python of its own.
 *
 * It stands for "another FMI tool": it dlopens an FMU's binary, runs one
 * instance through the whole life cycle with a given input sequence, prints
 * the outputs, frees the instance, unloads the library and returns from main,
 * so the process's exit handlers run exactly as in a real tool.
 *
 * Usage:
 *   fmi2_host LIBRARY RESOURCE_URI GUID STEP_SIZE INPUT_VRS OUTPUT_VRS < inputs
 * INPUT_VRS and OUTPUT_VRS are comma-separated Real value references ("-" for
 * none). Each line on stdin holds the input values for one communication
 * step; the host sets them at t_k, steps to t_k + h and prints the outputs at
 * t_k + h as "t y1 y2 ..." with 17 significant digits. The first printed line
 * is the outputs at the start time, after initialisation.
 *
 * Exit status: 0 on success, 2 on bad usage, 3 when the FMU refuses a call.
 *
 * It builds for Linux (dlopen) and, with mingw-w64, for Windows (LoadLibrary), where it runs the
 * win64 binaries of the native FMUs under wine. What it shares with fmi3_host.c is in host.h.
 */
#include <stdarg.h>

#include "fmi2Functions.h"

#define HOST_NAME "fmi2_host"
typedef fmi2ValueReference HostValueReference;
#include "host.h"

static void host_logger(fmi2ComponentEnvironment env, fmi2String instance_name,
                        fmi2Status status, fmi2String category,
                        fmi2String message, ...)
{
    va_list args;
    (void)env;
    fprintf(stderr, "[%s|%d|%s] ", instance_name ? instance_name : "?", (int)status,
            category ? category : "");
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

static void print_outputs(fmi2GetRealTYPE *get_real, fmi2Component c, double t,
                          const fmi2ValueReference *vrs, int n)
{
    fmi2Real values[MAX_VARS];
    CHECK(get_real(c, vrs, (size_t)n, values));
    print_line(t, values, n);
}

int main(int argc, char **argv)
{
    HostArguments a;
    fmi2Real in_values[MAX_VARS];
    parse_arguments(argc, argv, "LIBRARY RESOURCE_URI GUID", &a);

    void *library = load_library(a.library);
    fmi2InstantiateTYPE *instantiate = symbol(library, "fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = symbol(library, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter_init = symbol(library, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *exit_init = symbol(library, "fmi2ExitInitializationMode");
    fmi2SetRealTYPE *set_real = symbol(library, "fmi2SetReal");
    fmi2GetRealTYPE *get_real = symbol(library, "fmi2GetReal");
    fmi2DoStepTYPE *do_step = symbol(library, "fmi2DoStep");
    fmi2TerminateTYPE *terminate = symbol(library, "fmi2Terminate");
    fmi2FreeInstanceTYPE *free_instance = symbol(library, "fmi2FreeInstance");

    fmi2CallbackFunctions callbacks = {host_logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("host", fmi2CoSimulation, a.token, a.resources,
                                  &callbacks, fmi2False, fmi2False);
    if (c == NULL) {
        fprintf(stderr, "fmi2_host: fmi2Instantiate returned NULL\n");
        return 3;
    }
    double t = 0.0;
    CHECK(setup(c, fmi2False, 0.0, t, fmi2False, 0.0));
    CHECK(enter_init(c));
    CHECK(exit_init(c));
    print_outputs(get_real, c, t, a.out_vrs, a.n_out);

    for (long k = 0; read_inputs(k, a.n_in, in_values); k++) {
        if (a.n_in > 0) CHECK(set_real(c, a.in_vrs, (size_t)a.n_in, in_values));
        CHECK(do_step(c, t, a.h, fmi2True));
        t = (double)(k + 1) * a.h;
        print_outputs(get_real, c, t, a.out_vrs, a.n_out);
    }
    CHECK(terminate(c));
    free_instance(c);
    fflush(stdout);
    close_library(library);
    return 0;
}
