/*
 * The master's stepping loop in C: the calls of one communication point after another, without
 * a Python call per FMU call.
 *
 * cosim.master plans the run in Python (which outputs are read in which order, which inputs
 * are set from which slots, which component is due at which phase of the rates' period) and
 * hands the plan over as a Plan structure built with ctypes; run() then makes exactly the calls
 * the plan lists, each straight to the FMU's fmi2GetReal, fmi2SetReal or fmi2DoStep, with the
 * GIL held (a Python FMU takes it without a switch, as under ctypes.PyDLL).
 *
 * It stops at the first call that returns fmi2Error or worse, leaving the step and the call in
 * the plan for the master to name; at a full block of recorded rows (the master writes it out
 * and calls again); at the end of the given range; and on a pending signal (Ctrl-C, SIGTERM),
 * whose Python exception it raises.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <stddef.h>

#ifdef _WIN32
#include <windows.h>
static double seconds_now(void)
{
    LARGE_INTEGER count, frequency;
    QueryPerformanceCounter(&count);
    QueryPerformanceFrequency(&frequency);
    return (double)count.QuadPart / (double)frequency.QuadPart;
}
#else
#include <time.h>
static double seconds_now(void)
{
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (double)now.tv_sec + 1e-9 * (double)now.tv_nsec;
}
#endif

typedef int (*GetReal)(void *, const unsigned int *, size_t, double *);
typedef int (*SetReal)(void *, const unsigned int *, size_t, const double *);
typedef int (*DoStep)(void *, double, double, int);

enum { GET = 0, SET = 1, DO_STEP = 2 };
#define RECORD (-1)          /* in a schedule: record a row here; no advance after the last point */
#define SIGNAL_CHECK 1024    /* communication points between two looks at pending signals */

/* One FMU call; the layout matches cosim.master._Call. */
typedef struct {
    int kind;                     /* GET, SET or DO_STEP */
    int count;                    /* values got or set */
    void *function;               /* the FMU's fmi2GetReal, fmi2SetReal or fmi2DoStep */
    void *component;
    const unsigned int *vrs;
    double *buffer;               /* GET: the slots it fills; SET: what it sends */
    const long long *sources;     /* SET: the slots gathered into buffer first, or NULL */
    const double *factors;        /* SET: buffer = factor * slot + offset, or NULL (a copy) */
    const double *offsets;
    double step;                  /* DO_STEP: this component's step (s) */
    double seconds;               /* time inside the call, summed when timing */
} Call;

/* The run; the layout matches cosim.master._Plan. */
typedef struct {
    Call *calls;
    const int *schedule;          /* per phase: call indices, RECORD, call indices */
    const long long *phase_start; /* phase p: schedule[phase_start[p] .. phase_start[p + 1]) */
    long long period;
    double start_time, step;      /* communication point k is start_time + k * step */
    long long last;               /* the last communication point */
    const double *values;         /* the slots */
    const long long *columns;     /* the recorded slots */
    long long column_count, interval;
    double *rows;                 /* the block of recorded rows */
    long long row_capacity, recorded;
    int with_time;                /* a row starts with its time */
    int timing;
    long long calls_made;
    int status;                   /* the refused call's status, 0 while none */
    long long failed_point;
    int failed_call;
} Plan;

static int make_call(Call *call, const double *values, double t)
{
    int i;
    switch (call->kind) {
    case GET:
        return ((GetReal)call->function)(call->component, call->vrs, (size_t)call->count, call->buffer);
    case SET:
        if (call->sources) {
            if (call->factors) {
                for (i = 0; i < call->count; i++)
                    call->buffer[i] = values[call->sources[i]] * call->factors[i] + call->offsets[i];
            } else {
                for (i = 0; i < call->count; i++)
                    call->buffer[i] = values[call->sources[i]];
            }
        }
        return ((SetReal)call->function)(call->component, call->vrs, (size_t)call->count, call->buffer);
    default:
        return ((DoStep)call->function)(call->component, t, call->step, 1 /* fmi2True */);
    }
}

static void record(Plan *plan, double t)
{
    double *row = plan->rows + plan->recorded * (plan->column_count + plan->with_time);
    long long j;
    if (plan->with_time)
        *row++ = t;
    for (j = 0; j < plan->column_count; j++)
        row[j] = plan->values[plan->columns[j]];
    plan->recorded++;
}

/* run(plan address, first point, end point) -> the next point to run */
static PyObject *run(PyObject *self, PyObject *args)
{
    unsigned long long address;
    long long k, end;
    Plan *plan;
    (void)self;
    if (!PyArg_ParseTuple(args, "KLL", &address, &k, &end))
        return NULL;
    plan = (Plan *)(uintptr_t)address;
    for (; k < end; k++) {
        const double t = plan->start_time + (double)k * plan->step;
        const long long phase = k % plan->period;
        const int *entry = plan->schedule + plan->phase_start[phase];
        const int *after = plan->schedule + plan->phase_start[phase + 1];
        const int recording = k % plan->interval == 0;
        if (recording && plan->recorded == plan->row_capacity)
            break;
        if (k % SIGNAL_CHECK == 0 && PyErr_CheckSignals() < 0)
            return NULL;
        for (; entry < after; entry++) {
            Call *call;
            int status;
            if (*entry == RECORD) {
                if (recording)
                    record(plan, t);
                if (k == plan->last)
                    break;
                continue;
            }
            call = plan->calls + *entry;
            if (plan->timing) {
                double started = seconds_now();
                status = make_call(call, plan->values, t);
                call->seconds += seconds_now() - started;
            } else {
                status = make_call(call, plan->values, t);
            }
            plan->calls_made++;
            if (status > 1) { /* fmi2Error, fmi2Fatal (a warning goes on) */
                plan->status = status;
                plan->failed_point = k;
                plan->failed_call = *entry;
                return PyLong_FromLongLong(k);
            }
        }
    }
    return PyLong_FromLongLong(k);
}

static PyObject *layout(PyObject *self, PyObject *args)
{
    (void)self;
    (void)args;
    /* for the master to check its ctypes mirror of the two structures */
    return Py_BuildValue("(nn)", (Py_ssize_t)sizeof(Call), (Py_ssize_t)sizeof(Plan));
}

static PyMethodDef methods[] = {
    {"run", run, METH_VARARGS,
     "run(plan_address, first, end) -> next: make the plan's calls at communication points "
     "first .. end - 1; stops early at a refused call or a full block of rows."},
    {"layout", layout, METH_NOARGS, "layout() -> (sizeof Call, sizeof Plan) in bytes."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_stepping",
                                    "The master's stepping loop in C (cosim.master).", -1, methods};

PyMODINIT_FUNC PyInit__stepping(void) { return PyModule_Create(&module); }
