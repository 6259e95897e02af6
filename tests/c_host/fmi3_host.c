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
 * x86_64-windows binaries under wine.
 */
#ifdef _WIN32
#include <windows.h>
#define open_library(path) ((void *)LoadLibraryA(path))
#define library_symbol(library, name) ((void *)GetProcAddress((HMODULE)(library), (name)))
#define close_library(library) FreeLibrary((HMODULE)(library))
static const char *library_error(void) { return "LoadLibrary failed"; }
#else
#include <dlfcn.h>
#define open_library(path) dlopen((path), RTLD_NOW | RTLD_LOCAL)
#define library_symbol(library, name) dlsym((library), (name))
#define close_library(library) dlclose(library)
static const char *library_error(void) { return dlerror(); }
#endif
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3FunctionTypes.h"

#define MAX_VARS 64

static void host_logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env;
    fprintf(stderr, "[%d|%s] %s\n", (int)status, category ? category : "", message);
}

static int parse_vrs(const char *text, fmi3ValueReference *vrs)
{
    int n = 0;
    const char *p = text;
    if (strcmp(text, "-") == 0) return 0;
    while (*p && n < MAX_VARS) {
        char *end;
        unsigned long value = strtoul(p, &end, 10);
        if (end == p) return -1;
        vrs[n++] = (fmi3ValueReference)value;
        p = (*end == ',') ? end + 1 : end;
    }
    return n;
}

static void *symbol(void *library, const char *name)
{
    void *address = library_symbol(library, name);
    if (address == NULL) {
        fprintf(stderr, "fmi3_host: missing symbol %s\n", name);
        exit(3);
    }
    return address;
}

#define CHECK(call)                                                          \
    do {                                                                     \
        fmi3Status status_ = (call);                                         \
        if (status_ > fmi3Warning) {                                         \
            fprintf(stderr, "fmi3_host: %s returned %d\n", #call, status_); \
            return 3;                                                        \
        }                                                                    \
    } while (0)

int main(int argc, char **argv)
{
    fmi3ValueReference in_vrs[MAX_VARS], out_vrs[MAX_VARS];
    fmi3Float64 in_values[MAX_VARS], out_values[MAX_VARS];
    char line[4096];
    if (argc != 7) {
        fprintf(stderr, "usage: fmi3_host LIBRARY RESOURCE_PATH INSTANTIATION_TOKEN STEP_SIZE INPUT_VRS OUTPUT_VRS "
                "< inputs\n");
        return 2;
    }
    double h = strtod(argv[4], NULL);
    int n_in = parse_vrs(argv[5], in_vrs);
    int n_out = parse_vrs(argv[6], out_vrs);
    if (h <= 0 || n_in < 0 || n_out < 0) {
        fprintf(stderr, "fmi3_host: bad STEP_SIZE or value references\n");
        return 2;
    }

    void *library = open_library(argv[1]);
    if (library == NULL) {
        fprintf(stderr, "fmi3_host: %s\n", library_error());
        return 3;
    }
    fmi3InstantiateCoSimulationTYPE *instantiate = symbol(library, "fmi3InstantiateCoSimulation");
    fmi3EnterInitializationModeTYPE *enter_init = symbol(library, "fmi3EnterInitializationMode");
    fmi3ExitInitializationModeTYPE *exit_init = symbol(library, "fmi3ExitInitializationMode");
    fmi3SetFloat64TYPE *set_float64 = symbol(library, "fmi3SetFloat64");
    fmi3GetFloat64TYPE *get_float64 = symbol(library, "fmi3GetFloat64");
    fmi3DoStepTYPE *do_step = symbol(library, "fmi3DoStep");
    fmi3TerminateTYPE *terminate = symbol(library, "fmi3Terminate");
    fmi3FreeInstanceTYPE *free_instance = symbol(library, "fmi3FreeInstance");

    fmi3Instance instance = instantiate("host", argv[3], argv[2], fmi3False, fmi3True, fmi3False, fmi3False, NULL, 0,
                                        NULL, host_logger, NULL);
    if (instance == NULL) {
        fprintf(stderr, "fmi3_host: fmi3InstantiateCoSimulation returned NULL\n");
        return 3;
    }
    double t = 0.0;
    CHECK(enter_init(instance, fmi3False, 0.0, t, fmi3False, 0.0));
    CHECK(exit_init(instance));
    for (long k = 0;; k++) {
        CHECK(get_float64(instance, out_vrs, (size_t)n_out, out_values, (size_t)n_out));
        printf("%.17g", t);
        for (int i = 0; i < n_out; i++) printf(" %.17g", out_values[i]);
        putchar('\n');
        if (fgets(line, sizeof line, stdin) == NULL) break;
        char *p = line;
        for (int i = 0; i < n_in; i++) {
            char *end;
            in_values[i] = strtod(p, &end);
            if (end == p) {
                fprintf(stderr, "fmi3_host: line %ld needs %d input values\n", k + 1, n_in);
                return 2;
            }
            p = end;
        }
        if (n_in > 0) CHECK(set_float64(instance, in_vrs, (size_t)n_in, in_values, (size_t)n_in));
        fmi3Boolean event_needed, terminate_requested, early_return;
        fmi3Float64 reached;
        CHECK(do_step(instance, t, h, fmi3True, &event_needed, &terminate_requested, &early_return, &reached));
        if (early_return || event_needed || terminate_requested || reached != t + h) {
            fprintf(stderr, "fmi3_host: the step from %.17g s by %g s ended at %.17g s\n", t, h, reached);
            return 3;
        }
        t = (double)(k + 1) * h;
    }
    CHECK(terminate(instance));
    free_instance(instance);
    fflush(stdout);
    close_library(library);
    return 0;
}
