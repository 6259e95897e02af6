/*
 * A minimal FMI 3.0 co-simulation host with no Python of its own: fmi2_host.c's twin for the FMI 3.0
 * archives, with the same usage and output so that the tests compare the two.
 *
 * Usage:
 *   fmi3_host LIBRARY RESOURCE_PATH INSTANTIATION_TOKEN STEP_SIZE INPUT_VRS OUTPUT_VRS < inputs
 * INPUT_VRS and OUTPUT_VRS are comma-separated Float64 value references ("-" for none). Each line
 * on stdin holds the input values for one communication step; the host sets them at t_k, steps to
 * t_k + h and prints the outputs at t_k + h as "t y1 y2 ..." with 17 significant digits. The first
 * printed line is the outputs at the start time, after initialisation.
 *
 * Exit status: 0 on success, 2 on bad usage, 3 when the FMU refuses a call.
 *
 * It builds for Linux (dlopen) and, with mingw-w64, for Windows (LoadLibrary), where it runs the
 * x86_64-windows binaries under wine. What it shares with fmi2_host.c is in host.h.
 */
#include "fmi3FunctionTypes.h"

#define HOST_NAME "fmi3_host"
typedef fmi3ValueReference HostValueReference;
#include "host.h"

static void host_logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env;
    fprintf(stderr, "[%d|%s] %s\n", (int)status, category ? category : "", message);
}

int main(int argc, char **argv)
{
    HostArguments a;
    fmi3Float64 in_values[MAX_VARS], out_values[MAX_VARS];
    parse_arguments(argc, argv, "LIBRARY RESOURCE_PATH INSTANTIATION_TOKEN", &a);

    void *library = load_library(a.library);
    fmi3InstantiateCoSimulationTYPE *instantiate = symbol(library, "fmi3InstantiateCoSimulation");
    fmi3EnterInitializationModeTYPE *enter_init = symbol(library, "fmi3EnterInitializationMode");
    fmi3ExitInitializationModeTYPE *exit_init = symbol(library, "fmi3ExitInitializationMode");
    fmi3SetFloat64TYPE *set_float64 = symbol(library, "fmi3SetFloat64");
    fmi3GetFloat64TYPE *get_float64 = symbol(library, "fmi3GetFloat64");
    fmi3DoStepTYPE *do_step = symbol(library, "fmi3DoStep");
    fmi3TerminateTYPE *terminate = symbol(library, "fmi3Terminate");
    fmi3FreeInstanceTYPE *free_instance = symbol(library, "fmi3FreeInstance");

    fmi3Instance instance = instantiate("host", a.token, a.resources, fmi3False, fmi3True, fmi3False, fmi3False, NULL,
                                        0, NULL, host_logger, NULL);
    if (instance == NULL) {
        fprintf(stderr, "fmi3_host: fmi3InstantiateCoSimulation returned NULL\n");
        return 3;
    }
    double t = 0.0;
    CHECK(enter_init(instance, fmi3False, 0.0, t, fmi3False, 0.0));
    CHECK(exit_init(instance));
    for (long k = 0;; k++) {
        CHECK(get_float64(instance, a.out_vrs, (size_t)a.n_out, out_values, (size_t)a.n_out));
        print_line(t, out_values, a.n_out);
        if (!read_inputs(k, a.n_in, in_values)) break;
        if (a.n_in > 0) CHECK(set_float64(instance, a.in_vrs, (size_t)a.n_in, in_values, (size_t)a.n_in));
        fmi3Boolean event_needed, terminate_requested, early_return;
        fmi3Float64 reached;
        CHECK(do_step(instance, t, a.h, fmi3True, &event_needed, &terminate_requested, &early_return, &reached));
        if (early_return || event_needed || terminate_requested || reached != t + a.h) {
            fprintf(stderr, "fmi3_host: the step from %.17g s by %g s ended at %.17g s\n", t, a.h, reached);
            return 3;
        }
        t = (double)(k + 1) * a.h;
    }
    CHECK(terminate(instance));
    free_instance(instance);
    fflush(stdout);
    close_library(library);
    return 0;
}
