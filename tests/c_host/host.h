/*
 * What the minimal C hosts fmi2_host.c and fmi3_host.c share, so that the two run an FMU the same
 * way and the tests can compare them: the FMU's library opened, the command line, the input lines
 * read and the output lines printed.
 *
 * A host defines HOST_NAME (its name in messages) and the type HostValueReference (its FMI
 * version's value reference) before including this header.
 */
#ifndef SERVO_FMU_TEST_HOST_H
#define SERVO_FMU_TEST_HOST_H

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

#define MAX_VARS 64

/* Worse than a warning (fmi2Warning and fmi3Warning are both 1): the FMU refused the call. */
#define CHECK(call)                                                                \
    do {                                                                           \
        int status_ = (int)(call);                                                 \
        if (status_ > 1) {                                                         \
            fprintf(stderr, "%s: %s returned %d\n", HOST_NAME, #call, status_);    \
            exit(3);                                                               \
        }                                                                          \
    } while (0)

/* LIBRARY RESOURCES TOKEN STEP_SIZE INPUT_VRS OUTPUT_VRS: RESOURCES and TOKEN as the FMI version
 * names them (FMI 2.0: resource URI and GUID; FMI 3.0: resource path and instantiation token). */
typedef struct {
    const char *library, *resources, *token;
    double h;
    HostValueReference in_vrs[MAX_VARS], out_vrs[MAX_VARS];
    int n_in, n_out;
} HostArguments;

/* Comma-separated value references, "-" for none; -1 when the text is not that. */
static int parse_vrs(const char *text, HostValueReference *vrs)
{
    int n = 0;
    const char *p = text;
    if (strcmp(text, "-") == 0) return 0;
    while (*p && n < MAX_VARS) {
        char *end;
        unsigned long value = strtoul(p, &end, 10);
        if (end == p) return -1;
        vrs[n++] = (HostValueReference)value;
        p = (*end == ',') ? end + 1 : end;
    }
    return n;
}

/* The command line, or exit status 2 with the usage (usage: the version's names of argv[1..3]). */
static void parse_arguments(int argc, char **argv, const char *usage, HostArguments *arguments)
{
    if (argc != 7) {
        fprintf(stderr, "usage: %s %s STEP_SIZE INPUT_VRS OUTPUT_VRS < inputs\n", HOST_NAME, usage);
        exit(2);
    }
    arguments->library = argv[1];
    arguments->resources = argv[2];
    arguments->token = argv[3];
    arguments->h = strtod(argv[4], NULL);
    arguments->n_in = parse_vrs(argv[5], arguments->in_vrs);
    arguments->n_out = parse_vrs(argv[6], arguments->out_vrs);
    if (arguments->h <= 0 || arguments->n_in < 0 || arguments->n_out < 0) {
        fprintf(stderr, "%s: bad STEP_SIZE or value references\n", HOST_NAME);
        exit(2);
    }
}

static void *load_library(const char *path)
{
    void *library = open_library(path);
    if (library == NULL) {
        fprintf(stderr, "%s: %s\n", HOST_NAME, library_error());
        exit(3);
    }
    return library;
}

static void *symbol(void *library, const char *name)
{
    void *address = library_symbol(library, name);
    if (address == NULL) {
        fprintf(stderr, "%s: missing symbol %s\n", HOST_NAME, name);
        exit(3);
    }
    return address;
}

/* The n input values of step k's line of stdin (k from 0); 0 when the input has ended. A line
 * with fewer values is bad usage: exit status 2. */
static int read_inputs(long k, int n, double values[])
{
    char line[4096];
    if (fgets(line, sizeof line, stdin) == NULL) return 0;
    char *p = line;
    for (int i = 0; i < n; i++) {
        char *end;
        values[i] = strtod(p, &end);
        if (end == p) {
            fprintf(stderr, "%s: line %ld needs %d input values\n", HOST_NAME, k + 1, n);
            exit(2);
        }
        p = end;
    }
    return 1;
}

/* "t y1 y2 ..." with 17 significant digits. */
static void print_line(double t, const double values[], int n)
{
    printf("%.17g", t);
    for (int i = 0; i < n; i++) printf(" %.17g", values[i]);
    putchar('\n');
}

#endif
