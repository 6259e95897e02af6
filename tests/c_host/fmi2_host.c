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
 * win64 binaries of the native FMUs under wine.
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
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAX_VARS 64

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

static int parse_vrs(const char *text, fmi2ValueReference *vrs)
{
    int n = 0;
    const char *p = text;
    if (strcmp(text, "-") == 0) return 0;
    while (*p && n < MAX_VARS) {
        char *end;
        unsigned long value = strtoul(p, &end, 10);
        if (end == p) return -1;
        vrs[n++] = (fmi2ValueReference)value;
        p = (*end == ',') ? end + 1 : end;
    }
    return n;
}

static void *symbol(void *library, const char *name)
{
    void *address = library_symbol(library, name);
    if (address == NULL) {
        fprintf(stderr, "fmi2_host: missing symbol %s\n", name);
        exit(3);
    }
    return address;
}

#define CHECK(call)                                                          \
    do {                                                                     \
        fmi2Status status_ = (call);                                         \
        if (status_ > fmi2Warning) {                                         \
            fprintf(stderr, "fmi2_host: %s returned %d\n", #call, status_); \
            exit(3);                                                         \
        }                                                                    \
    } while (0)

static void print_outputs(fmi2GetRealTYPE *get_real, fmi2Component c, double t,
                          const fmi2ValueReference *vrs, int n)
{
    fmi2Real values[MAX_VARS];
    CHECK(get_real(c, vrs, (size_t)n, values));
    printf("%.17g", t);
    for (int i = 0; i < n; i++) printf(" %.17g", values[i]);
    putchar('\n');
}

int main(int argc, char **argv)
{
    fmi2ValueReference in_vrs[MAX_VARS], out_vrs[MAX_VARS];
    fmi2Real in_values[MAX_VARS];
    char line[4096];
    if (argc != 7) {
        fprintf(stderr, "usage: fmi2_host LIBRARY RESOURCE_URI GUID STEP_SIZE INPUT_VRS OUTPUT_VRS < inputs\n");
        return 2;
    }
    double h = strtod(argv[4], NULL);
    int n_in = parse_vrs(argv[5], in_vrs);
    int n_out = parse_vrs(argv[6], out_vrs);
    if (h <= 0 || n_in < 0 || n_out < 0) {
        fprintf(stderr, "fmi2_host: bad STEP_SIZE or value references\n");
        return 2;
    }

    void *library = open_library(argv[1]);
    if (library == NULL) {
        fprintf(stderr, "fmi2_host: %s\n", library_error());
        return 3;
    }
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
    fmi2Component c = instantiate("host", fmi2CoSimulation, argv[3], argv[2],
                                  &callbacks, fmi2False, fmi2False);
    if (c == NULL) {
        fprintf(stderr, "fmi2_host: fmi2Instantiate returned NULL\n");
        return 3;
    }
    double t = 0.0;
    CHECK(setup(c, fmi2False, 0.0, t, fmi2False, 0.0));
    CHECK(enter_init(c));
    CHECK(exit_init(c));
    print_outputs(get_real, c, t, out_vrs, n_out);

    for (long k = 0; fgets(line, sizeof line, stdin) != NULL; k++) {
        char *p = line;
        for (int i = 0; i < n_in; i++) {
            char *end;
            in_values[i] = strtod(p, &end);
            if (end == p) {
                fprintf(stderr, "fmi2_host: line %ld needs %d input values\n", k + 1, n_in);
                return 2;
            }
            p = end;
        }
        if (n_in > 0) CHECK(set_real(c, in_vrs, (size_t)n_in, in_values));
        CHECK(do_step(c, t, h, fmi2True));
        t = (double)(k + 1) * h;
        print_outputs(get_real, c, t, out_vrs, n_out);
    }
    CHECK(terminate(c));
    free_instance(c);
    fflush(stdout);
    close_library(library);
    return 0;
}
