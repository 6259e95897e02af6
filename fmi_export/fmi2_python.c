/*
 * servo-fmu's FMI 2.0 co-simulation export layer: runs a pythonfmu model
 * (an Fmi2Slave subclass) inside the host's Python interpreter.
 *
 * It replaces pythonfmu's libpythonfmu-export.so, whose exit handlers release
 * a static std::shared_ptr twice and so write into freed heap memory in every
 * process that ran an FMU (see docs/pythonfmu-exit-defect.md). The rules that
 * keep this layer out of that class of defect:
 *   - no static objects with destructors, no library destructor, no thread:
 *     nothing of this library runs at dlclose or process exit;
 *   - the interpreter is never finalised (numpy and scipy cannot be imported
 *     again after Py_Finalize, and finalising from exit handlers races the
 *     other libraries' own teardown); a process that started it just exits;
 *   - no Python object refers to code in this library, so unloading it
 *     leaves no dangling pointer behind;
 *   - the library is not linked against libpython: every Python C-API function
 *     is looked up in the process at instantiation, so the FMU can say clearly
 *     what a host lacks instead of failing to load (see ensure_python()).
 *
 * Every Python exception becomes fmi2Error (fmi2Fatal where the instance's
 * state is lost) with its traceback sent to the FMI logger.
 *
 * Built by fmi_export/__init__.py with -DFMI_EXPORT_PYTHON_VERSION="3.11",
 * -DFMI_EXPORT_REQUIRED_MODULES="numpy,scipy" and -DFMI_EXPORT_LIBPYTHON=
 * "<path of the build interpreter's libpython>" and the generated
 * bridge_source.h (the text of bridge.py as BRIDGE_SOURCE).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* Python.h only supplies types and prototypes: no function of it is called
 * directly (the link uses -Wl,--no-undefined without libpython to prove it). */
#include <Python.h>

#include "fmi2Functions.h"
#include "bridge_source.h"

#if !defined(FMI_EXPORT_PYTHON_VERSION) || !defined(FMI_EXPORT_REQUIRED_MODULES) || !defined(FMI_EXPORT_LIBPYTHON)
#error "build with fmi_export.repair_fmu, which defines the host requirements"
#endif

/* ------------------------------------------------------------------------ */
/* The Python C-API, resolved from the process at run time                  */
/* ------------------------------------------------------------------------ */

#define PYTHON_API(X)                                                        \
    X(PyConfig_InitPythonConfig) X(PyConfig_SetBytesString) X(PyConfig_Clear) \
    X(Py_InitializeFromConfig) X(PyStatus_Exception) X(PyEval_SaveThread)    \
    X(PyGILState_Ensure) X(PyGILState_Release) X(Py_IncRef) X(Py_DecRef)     \
    X(Py_CompileStringExFlags) X(PyEval_EvalCode) X(PyDict_New)              \
    X(PyDict_GetItemString) X(PyDict_SetItemString) X(PyImport_ImportModule) \
    X(PyObject_GetAttrString) X(PyObject_CallObject) X(PyObject_Str)         \
    X(Py_BuildValue) X(PyErr_Occurred) X(PyErr_Fetch) X(PyErr_Clear)         \
    X(PyErr_NormalizeException) X(PyException_SetTraceback)                  \
    X(PyUnicode_AsUTF8)                                                      \
    X(PyUnicode_FromString) X(PyLong_FromUnsignedLong) X(PyLong_FromLong)    \
    X(PyLong_FromVoidPtr) X(PyLong_AsLong) X(PyFloat_FromDouble)             \
    X(PyFloat_AsDouble) X(PyBool_FromLong) X(PyObject_IsTrue) X(PyList_New)  \
    X(PyList_SetItem) X(PySequence_Size) X(PySequence_GetItem)               \
    X(PyArg_ParseTuple) X(PyBytes_FromStringAndSize)                         \
    X(PyBytes_AsStringAndSize) X(PyList_Size) X(PyList_GetItem)              \
    X(PyNumber_Float) X(PyObject_CallFunctionObjArgs) X(PyObject_GetAttr)    \
    X(PyUnicode_InternFromString)

#define DECLARE_API(name) __typeof__(&name) name;
static struct {
    __typeof__(&Py_IsInitialized) Py_IsInitialized;
    __typeof__(&Py_GetVersion) Py_GetVersion;
    int (*Py_IsFinalizing)(void); /* _Py_IsFinalizing in 3.11, optional */
    PyObject *None;               /* _Py_NoneStruct */
    PYTHON_API(DECLARE_API)
} py;

/* Namespace of bridge.py, alive while this library load has instances. */
static PyObject *bridge;
/* Attribute names used on every step, made once with the bridge (not from a C string per call). */
static PyObject *name_do_step, *name_log_queue;
static size_t live_instances;
static pthread_mutex_t start_lock = PTHREAD_MUTEX_INITIALIZER;

/* ------------------------------------------------------------------------ */
/* Instances and logging                                                    */
/* ------------------------------------------------------------------------ */

typedef struct {
    char *name;
    char *resource_location;
    fmi2Boolean visible;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment environment;
    fmi2Boolean logging_on;
    char **categories; /* enabled by fmi2SetDebugLogging; none = all */
    size_t n_categories;
    PyObject *slave;   /* NULL only after a failed fmi2Reset */
    PyObject *real_getters; /* list indexed by value reference: callable or None; NULL: none */
    PyObject *real_setters; /* the same for setters */
    char **strings;    /* fmi2GetString results, valid until the next call */
    size_t n_strings;
    fmi2Real last_successful_time;
} Instance;

static int category_enabled(const Instance *inst, const char *category)
{
    if (!inst->logging_on) return 0;
    if (inst->n_categories == 0) return 1;
    for (size_t i = 0; i < inst->n_categories; i++) {
        if (strcmp(inst->categories[i], category) == 0 || strcmp(inst->categories[i], "logAll") == 0) return 1;
    }
    return 0;
}

/* Warnings and worse always reach the host; fmi2OK messages only when debug
 * logging is on for their category. The logger's message is a printf format:
 * the text goes in with '%' doubled and no arguments, which reads right both
 * in hosts that format it (fmpy, most tools) and in hosts that print it as is
 * (apart from the doubled '%'). */
static void log_text(const Instance *inst, fmi2Status status, const char *category, const char *text)
{
    if (inst->logger == NULL) return;
    if (status == fmi2OK && !category_enabled(inst, category)) return;
    size_t length = strlen(text), percents = 0;
    for (size_t i = 0; i < length; i++) percents += text[i] == '%';
    char *format = malloc(length + percents + 1);
    if (format == NULL) return;
    char *out = format;
    for (size_t i = 0; i < length; i++) {
        *out++ = text[i];
        if (text[i] == '%') *out++ = '%';
    }
    *out = '\0';
    inst->logger(inst->environment, inst->name ? inst->name : "", status, category, format);
    free(format);
}

static const char *status_category(fmi2Status status)
{
    switch (status) {
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logAll";
    }
}

static void log_error(const Instance *inst, fmi2Status status, const char *format, ...)
    __attribute__((format(printf, 3, 4)));

static void log_error(const Instance *inst, fmi2Status status, const char *format, ...)
{
    char text[2048];
    va_list args;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    log_text(inst, status, status_category(status), text);
}

static void xdecref(PyObject *object)
{
    if (object != NULL) py.Py_DecRef(object);
}

/* bridge.<function>(*args); steals args. NULL without an exception when the
 * bridge is not loaded (only while fmi2Instantiate reports its failure). */
static PyObject *bridge_call(const char *function, PyObject *args)
{
    PyObject *callable = bridge != NULL ? py.PyDict_GetItemString(bridge, function) : NULL;
    PyObject *result = NULL;
    if (args != NULL && callable != NULL) result = py.PyObject_CallObject(callable, args);
    xdecref(args);
    return result;
}

/* Sends the slave's queued LogMsg(status, category, msg) to the FMI logger. */
static void forward_log(const Instance *inst)
{
    if (inst->slave == NULL) return;
    /* Most calls log nothing: look at the queue's length before calling into Python. */
    PyObject *queue = name_log_queue != NULL ? py.PyObject_GetAttr(inst->slave, name_log_queue) : NULL;
    Py_ssize_t queued = queue != NULL ? py.PySequence_Size(queue) : -1;
    xdecref(queue);
    if (queued == 0) return;
    py.PyErr_Clear();
    PyObject *messages = bridge_call("take_log", py.Py_BuildValue("(O)", inst->slave));
    if (messages == NULL) {
        py.PyErr_Clear();
        log_error(inst, fmi2Warning, "could not read the model's log_queue");
        return;
    }
    Py_ssize_t n = py.PySequence_Size(messages);
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *message = py.PySequence_GetItem(messages, i);
        int status;
        const char *category, *text;
        if (message != NULL && py.PyArg_ParseTuple(message, "iss", &status, &category, &text)) {
            if (status < fmi2OK || status > fmi2Fatal) status = fmi2Warning;
            log_text(inst, (fmi2Status)status, category[0] ? category : status_category(status), text);
        }
        xdecref(message);
    }
    py.PyErr_Clear();
    py.Py_DecRef(messages);
}

/* Turns the pending Python exception into a log message; returns status. */
static fmi2Status python_failure(const Instance *inst, fmi2Status status, const char *where)
{
    PyObject *type, *value, *traceback;
    py.PyErr_Fetch(&type, &value, &traceback);
    py.PyErr_NormalizeException(&type, &value, &traceback);
    if (value != NULL && traceback != NULL) py.PyException_SetTraceback(value, traceback);
    PyObject *text = value != NULL ? bridge_call("describe", py.Py_BuildValue("(O)", value)) : NULL;
    if (text == NULL && value != NULL) {
        py.PyErr_Clear();
        text = py.PyObject_Str(value); /* the bridge itself failed to load */
    }
    const char *utf8 = text != NULL ? py.PyUnicode_AsUTF8(text) : NULL;
    if (utf8 == NULL) py.PyErr_Clear();
    forward_log(inst);
    log_error(inst, status, "%s: %s", where, utf8 != NULL ? utf8 : "a Python error that could not be described");
    xdecref(text);
    xdecref(type);
    xdecref(value);
    xdecref(traceback);
    return status;
}

/* Consumes a call's result: fmi2OK, or the logged failure. */
static fmi2Status finish(const Instance *inst, PyObject *result, const char *where)
{
    if (result == NULL) return python_failure(inst, fmi2Error, where);
    py.Py_DecRef(result);
    forward_log(inst);
    return fmi2OK;
}

/* slave.<method>(*args); steals args (a tuple, NULL when building it failed). */
static PyObject *call_slave(const Instance *inst, const char *method, PyObject *args)
{
    PyObject *result = NULL;
    if (args != NULL) {
        PyObject *function = py.PyObject_GetAttrString(inst->slave, method);
        if (function != NULL) {
            result = py.PyObject_CallObject(function, args);
            py.Py_DecRef(function);
        }
        py.Py_DecRef(args);
    }
    return result;
}

/* ------------------------------------------------------------------------ */
/* Finding, checking and starting Python                                    */
/* ------------------------------------------------------------------------ */


#define RESOLVE_API(name)                                                            \
    if ((py.name = (__typeof__(py.name))dlsym(RTLD_DEFAULT, #name)) == NULL) missing = #name;

static int resolve_python(char *problem, size_t size)
{
    const char *missing = NULL;
    py.Py_IsInitialized = (__typeof__(py.Py_IsInitialized))dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    py.Py_GetVersion = (__typeof__(py.Py_GetVersion))dlsym(RTLD_DEFAULT, "Py_GetVersion");
    if (py.Py_IsInitialized == NULL || py.Py_GetVersion == NULL) {
        snprintf(problem, size,
                 "no Python runtime in this process. This FMU runs its model in Python " FMI_EXPORT_PYTHON_VERSION
                 " inside the host: a host that is not itself Python must load libpython"
                 FMI_EXPORT_PYTHON_VERSION " globally before loading the FMU, for example with "
                 "LD_PRELOAD=" FMI_EXPORT_LIBPYTHON " (see the README, 'What a host needs')");
        return 0;
    }
    const char *version = py.Py_GetVersion();
    size_t n = strlen(FMI_EXPORT_PYTHON_VERSION);
    if (strncmp(version, FMI_EXPORT_PYTHON_VERSION, n) != 0 || (version[n] >= '0' && version[n] <= '9')) {
        snprintf(problem, size,
                 "this FMU was built for Python " FMI_EXPORT_PYTHON_VERSION
                 " but the host process runs Python %.20s; run it from a Python "
                 FMI_EXPORT_PYTHON_VERSION " host (see the README, 'What a host needs')", version);
        return 0;
    }
    PYTHON_API(RESOLVE_API)
    py.None = (PyObject *)dlsym(RTLD_DEFAULT, "_Py_NoneStruct");
    if (py.None == NULL) missing = "_Py_NoneStruct";
    py.Py_IsFinalizing = (int (*)(void))dlsym(RTLD_DEFAULT, "_Py_IsFinalizing");
    if (missing != NULL) {
        snprintf(problem, size, "the host's Python %.20s lacks the C-API function %s", version, missing);
        return 0;
    }
    return 1;
}

/* A host without Python of its own: start the interpreter once, for good.
 * With a virtual environment active (VIRTUAL_ENV, as its activate script
 * sets) the interpreter is that environment's, packages included; otherwise
 * it is the installation libpython was built for (the program name then
 * matches no file, so Python falls back to libpython's own prefix). PYTHONHOME
 * and PYTHONPATH work as for any Python. */
static int start_interpreter(char *problem, size_t size)
{
    char program[4096] = "servo-fmu-embedded-python";
    const char *venv = getenv("VIRTUAL_ENV");
    if (venv != NULL && venv[0] != '\0') {
        char candidate[sizeof program];
        int n = snprintf(candidate, sizeof candidate, "%s/bin/python3", venv);
        if (n > 0 && (size_t)n < sizeof candidate && access(candidate, X_OK) == 0) strcpy(program, candidate);
    }
    PyConfig config;
    py.PyConfig_InitPythonConfig(&config);
    config.install_signal_handlers = 0; /* the host owns SIGINT */
    config.parse_argv = 0;
    PyStatus status = py.PyConfig_SetBytesString(&config, &config.program_name, program);
    if (!py.PyStatus_Exception(status)) status = py.Py_InitializeFromConfig(&config);
    py.PyConfig_Clear(&config);
    if (py.PyStatus_Exception(status)) {
        snprintf(problem, size, "could not start Python " FMI_EXPORT_PYTHON_VERSION ": %s%s%s",
                 status.func ? status.func : "", status.func ? ": " : "",
                 status.err_msg ? status.err_msg : "the interpreter asked to exit");
        return 0;
    }
    py.PyEval_SaveThread(); /* release the GIL; every FMI call takes it */
    return 1;
}

/* Makes the process's Python usable; on failure writes why into problem. */
static int ensure_python(char *problem, size_t size)
{
    pthread_mutex_lock(&start_lock);
    int ready = resolve_python(problem, size) && (py.Py_IsInitialized() || start_interpreter(problem, size));
    pthread_mutex_unlock(&start_lock);
    return ready;
}

static int python_alive(void)
{
    return py.Py_IsInitialized != NULL && py.Py_IsInitialized()
        && !(py.Py_IsFinalizing != NULL && py.Py_IsFinalizing());
}

static int load_bridge(void)
{
    PyObject *code = py.Py_CompileStringExFlags(BRIDGE_SOURCE, "<servo-fmu fmi_export bridge>", Py_file_input, NULL, -1);
    PyObject *namespace_ = py.PyDict_New();
    PyObject *builtins = py.PyImport_ImportModule("builtins");
    PyObject *name = py.PyUnicode_FromString("servo_fmu_fmi_export_bridge");
    PyObject *result = NULL;
    if (code && namespace_ && builtins && name
        && py.PyDict_SetItemString(namespace_, "__builtins__", builtins) == 0
        && py.PyDict_SetItemString(namespace_, "__name__", name) == 0) {
        result = py.PyEval_EvalCode(code, namespace_, namespace_);
    }
    xdecref(code);
    xdecref(builtins);
    xdecref(name);
    if (result == NULL) {
        xdecref(namespace_);
        return 0;
    }
    py.Py_DecRef(result);
    if (bridge == NULL) {
        PyObject *do_step = py.PyUnicode_InternFromString("do_step");
        PyObject *log_queue = py.PyUnicode_InternFromString("log_queue");
        if (do_step == NULL || log_queue == NULL) {
            xdecref(do_step);
            xdecref(log_queue);
            py.Py_DecRef(namespace_);
            return 0;
        }
        bridge = namespace_;
        name_do_step = do_step;
        name_log_queue = log_queue;
    } else {
        py.Py_DecRef(namespace_); /* another thread loaded it while imports released the GIL */
    }
    return 1;
}

static void release_bridge_if_unused(void)
{
    if (live_instances != 0 || bridge == NULL) return;
    /* Detached first: the flush runs Python code, which may let another
     * thread instantiate (and load a bridge of its own) meanwhile. */
    PyObject *namespace_ = bridge;
    bridge = NULL;
    xdecref(name_do_step);
    xdecref(name_log_queue);
    name_do_step = name_log_queue = NULL;
    PyObject *flush = py.PyDict_GetItemString(namespace_, "flush_standard_streams");
    PyObject *flushed = flush != NULL ? py.PyObject_CallObject(flush, NULL) : NULL;
    if (flushed == NULL) py.PyErr_Clear();
    xdecref(flushed);
    py.Py_DecRef(namespace_);
}

static PyObject *new_slave(Instance *inst)
{
    return bridge_call("load_slave",
                       py.Py_BuildValue("(ssNNs)", inst->resource_location, inst->name,
                                        py.PyBool_FromLong(inst->visible), py.PyLong_FromVoidPtr(inst),
                                        FMI_EXPORT_REQUIRED_MODULES));
}

/* Caches the slave's Real getters and setters (bridge.real_accessors), which fmi2GetReal and
 * fmi2SetReal then call directly; without them every call goes through get_real and set_real. */
static void bind_real_accessors(Instance *inst)
{
    PyObject *old_getters = inst->real_getters, *old_setters = inst->real_setters;
    inst->real_getters = inst->real_setters = NULL;
    xdecref(old_getters);
    xdecref(old_setters);
    if (inst->slave == NULL) return;
    PyObject *accessors = bridge_call("real_accessors", py.Py_BuildValue("(O)", inst->slave));
    PyObject *getters, *setters;
    if (accessors != NULL && accessors != py.None && py.PyArg_ParseTuple(accessors, "OO", &getters, &setters)
        && py.PyList_Size(getters) >= 0 && py.PyList_Size(setters) >= 0) {
        py.Py_IncRef(getters);
        py.Py_IncRef(setters);
        inst->real_getters = getters;
        inst->real_setters = setters;
    }
    py.PyErr_Clear();
    xdecref(accessors);
}

/* 1 when the cached list has a callable for each of vr[0 .. nvr). */
static int all_cached(PyObject *accessors, const fmi2ValueReference vr[], size_t nvr)
{
    if (accessors == NULL) return 0;
    Py_ssize_t size = py.PyList_Size(accessors);
    for (size_t i = 0; i < nvr; i++) {
        if ((Py_ssize_t)vr[i] >= size || py.PyList_GetItem(accessors, (Py_ssize_t)vr[i]) == py.None) return 0;
    }
    return 1;
}

/* Entry check of every call on an instance; on success the caller holds the GIL. */
static int enter(const Instance *inst, PyGILState_STATE *gil, fmi2Status *refusal, const char *where)
{
    if (inst == NULL) {
        *refusal = fmi2Error;
        return 0;
    }
    if (!python_alive()) {
        log_error(inst, fmi2Fatal, "%s: the host's Python interpreter is shutting down", where);
        *refusal = fmi2Fatal;
        return 0;
    }
    if (inst->slave == NULL) {
        log_error(inst, fmi2Error, "%s: the instance has no model since a failed fmi2Reset; free it", where);
        *refusal = fmi2Error;
        return 0;
    }
    *gil = py.PyGILState_Ensure();
    return 1;
}

#define ENTER(inst, where)                                          \
    PyGILState_STATE gil_;                                          \
    fmi2Status refusal_;                                            \
    if (!enter((inst), &gil_, &refusal_, (where))) return refusal_;
#define LEAVE(status)                 \
    do {                              \
        fmi2Status s_ = (status);     \
        py.PyGILState_Release(gil_);  \
        return s_;                    \
    } while (0)

static int valid_arrays(const Instance *inst, size_t n, const void *a, const void *b, const char *where)
{
    if (n > 0 && (a == NULL || b == NULL)) {
        log_error(inst, fmi2Error, "%s: NULL array for %zu value references", where, n);
        return 0;
    }
    return 1;
}

/* ------------------------------------------------------------------------ */
/* FMI 2.0 common functions                                                  */
/* ------------------------------------------------------------------------ */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

static char *copy_string(const char *text)
{
    return text != NULL ? strdup(text) : NULL;
}

static void free_instance_memory(Instance *inst)
{
    for (size_t i = 0; i < inst->n_strings; i++) free(inst->strings[i]);
    free(inst->strings);
    for (size_t i = 0; i < inst->n_categories; i++) free(inst->categories[i]);
    free(inst->categories);
    free(inst->resource_location);
    free(inst->name);
    free(inst);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)fmuGUID;
    Instance *inst = calloc(1, sizeof *inst);
    if (inst == NULL) return NULL;
    inst->name = copy_string(instanceName ? instanceName : "");
    inst->resource_location = copy_string(fmuResourceLocation ? fmuResourceLocation : "");
    inst->visible = visible;
    inst->logging_on = loggingOn;
    if (functions != NULL) {
        inst->logger = functions->logger;
        inst->environment = functions->componentEnvironment;
    }
    if (inst->name == NULL || inst->resource_location == NULL) {
        free_instance_memory(inst);
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        log_error(inst, fmi2Error, "fmi2Instantiate: this FMU supports co-simulation only");
        free_instance_memory(inst);
        return NULL;
    }
    char problem[1024];
    if (!ensure_python(problem, sizeof problem)) {
        log_error(inst, fmi2Error, "fmi2Instantiate: %s", problem);
        free_instance_memory(inst);
        return NULL;
    }
    if (!python_alive()) {
        log_error(inst, fmi2Error, "fmi2Instantiate: the host's Python interpreter is shutting down");
        free_instance_memory(inst);
        return NULL;
    }
    PyGILState_STATE gil = py.PyGILState_Ensure();
    live_instances++; /* counted from here on, so no other thread releases the bridge meanwhile */
    if (bridge == NULL && !load_bridge()) {
        python_failure(inst, fmi2Error, "fmi2Instantiate: loading the export layer's bridge");
    } else {
        inst->slave = new_slave(inst);
        if (inst->slave == NULL) {
            python_failure(inst, fmi2Error, "fmi2Instantiate");
        } else {
            bind_real_accessors(inst);
            forward_log(inst);
        }
    }
    if (inst->slave == NULL) {
        live_instances--;
        release_bridge_if_unused();
        py.PyGILState_Release(gil);
        free_instance_memory(inst);
        return NULL;
    }
    py.PyGILState_Release(gil);
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *inst = c;
    if (inst == NULL) return;
    /* While the host's interpreter shuts down the model object is left to it. */
    if (python_alive()) {
        PyGILState_STATE gil = py.PyGILState_Ensure();
        xdecref(inst->real_getters);
        xdecref(inst->real_setters);
        xdecref(inst->slave);
        live_instances--;
        release_bridge_if_unused();
        py.PyGILState_Release(gil);
    }
    free_instance_memory(inst);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    Instance *inst = c;
    if (inst == NULL) return fmi2Error;
    if (nCategories > 0 && categories == NULL) {
        log_error(inst, fmi2Error, "fmi2SetDebugLogging: NULL categories");
        return fmi2Error;
    }
    char **copies = calloc(nCategories ? nCategories : 1, sizeof *copies);
    if (copies == NULL) return fmi2Error;
    for (size_t i = 0; i < nCategories; i++) {
        copies[i] = copy_string(categories[i] ? categories[i] : "");
        if (copies[i] == NULL) {
            for (size_t j = 0; j < i; j++) free(copies[j]);
            free(copies);
            return fmi2Error;
        }
    }
    for (size_t i = 0; i < inst->n_categories; i++) free(inst->categories[i]);
    free(inst->categories);
    inst->categories = copies;
    inst->n_categories = nCategories;
    inst->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Instance *inst = c;
    ENTER(inst, "fmi2SetupExperiment");
    inst->last_successful_time = startTime;
    PyObject *stop = stopTimeDefined ? py.PyFloat_FromDouble(stopTime) : (py.Py_IncRef(py.None), py.None);
    PyObject *tol = toleranceDefined ? py.PyFloat_FromDouble(tolerance) : (py.Py_IncRef(py.None), py.None);
    PyObject *args = (stop && tol) ? py.Py_BuildValue("(dOO)", startTime, stop, tol) : NULL;
    xdecref(stop);
    xdecref(tol);
    LEAVE(finish(inst, call_slave(inst, "setup_experiment", args), "setup_experiment"));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Instance *inst = c;
    ENTER(inst, "fmi2EnterInitializationMode");
    LEAVE(finish(inst, call_slave(inst, "enter_initialization_mode", py.Py_BuildValue("()")),
                 "enter_initialization_mode"));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *inst = c;
    ENTER(inst, "fmi2ExitInitializationMode");
    LEAVE(finish(inst, call_slave(inst, "exit_initialization_mode", py.Py_BuildValue("()")),
                 "exit_initialization_mode"));
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    Instance *inst = c;
    ENTER(inst, "fmi2Terminate");
    LEAVE(finish(inst, call_slave(inst, "terminate", py.Py_BuildValue("()")), "terminate"));
}

fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *inst = c;
    ENTER(inst, "fmi2Reset");
    py.Py_DecRef(inst->slave);
    inst->slave = NULL;
    bind_real_accessors(inst); /* drops the old model's accessors */
    inst->slave = new_slave(inst);
    if (inst->slave == NULL) LEAVE(python_failure(inst, fmi2Fatal, "fmi2Reset: the model could not be created again"));
    bind_real_accessors(inst);
    forward_log(inst);
    LEAVE(fmi2OK);
}

/* ------------------------------------------------------------------------ */
/* Getting and setting variables                                            */
/* ------------------------------------------------------------------------ */

static PyObject *reference_list(const fmi2ValueReference vr[], size_t nvr)
{
    PyObject *list = py.PyList_New((Py_ssize_t)nvr);
    for (size_t i = 0; list != NULL && i < nvr; i++) {
        py.PyList_SetItem(list, (Py_ssize_t)i, py.PyLong_FromUnsignedLong(vr[i]));
    }
    if (list != NULL && py.PyErr_Occurred()) {
        py.Py_DecRef(list);
        return NULL;
    }
    return list;
}

/* slave.<method>(vrs) as a sequence of nvr items, or NULL (logged). */
static PyObject *get_values(const Instance *inst, const char *method, const fmi2ValueReference vr[], size_t nvr)
{
    PyObject *vrs = reference_list(vr, nvr);
    PyObject *values = call_slave(inst, method, vrs ? py.Py_BuildValue("(O)", vrs) : NULL);
    xdecref(vrs);
    if (values == NULL) {
        python_failure(inst, fmi2Error, method);
        return NULL;
    }
    Py_ssize_t n = py.PySequence_Size(values);
    if (n != (Py_ssize_t)nvr) {
        py.PyErr_Clear();
        forward_log(inst);
        log_error(inst, fmi2Error, "%s returned %zd values for %zu value references", method, n, nvr);
        py.Py_DecRef(values);
        return NULL;
    }
    return values;
}

/* One item of a get_* result converted by convert(); returns 0 on a Python error. */
#define COPY_ITEMS(values, nvr, out, convert)                                   \
    for (size_t i_ = 0; i_ < (nvr); i_++) {                                     \
        PyObject *item_ = py.PySequence_GetItem((values), (Py_ssize_t)i_);      \
        if (item_ == NULL) break;                                               \
        (out)[i_] = convert(item_);                                             \
        py.Py_DecRef(item_);                                                    \
        if (py.PyErr_Occurred()) break;                                         \
    }

static fmi2Integer as_integer(PyObject *item) { return (fmi2Integer)py.PyLong_AsLong(item); }
static fmi2Boolean as_boolean(PyObject *item) { return py.PyObject_IsTrue(item) > 0 ? fmi2True : fmi2False; }

static fmi2Status finish_get(const Instance *inst, PyObject *values, const char *method)
{
    if (values == NULL) return fmi2Error;
    py.Py_DecRef(values);
    if (py.PyErr_Occurred()) return python_failure(inst, fmi2Error, method);
    forward_log(inst);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Instance *inst = c;
    ENTER(inst, "fmi2GetReal");
    if (!valid_arrays(inst, nvr, vr, value, "fmi2GetReal")) LEAVE(fmi2Error);
    if (all_cached(inst->real_getters, vr, nvr)) {
        for (size_t i = 0; i < nvr; i++) { /* float(var.getter()), as pythonfmu's get_real */
            PyObject *getter = py.PyList_GetItem(inst->real_getters, (Py_ssize_t)vr[i]);
            PyObject *item = py.PyObject_CallObject(getter, NULL);
            PyObject *number = item != NULL ? py.PyNumber_Float(item) : NULL;
            xdecref(item);
            if (number == NULL) LEAVE(python_failure(inst, fmi2Error, "get_real"));
            value[i] = py.PyFloat_AsDouble(number);
            py.Py_DecRef(number);
        }
        forward_log(inst);
        LEAVE(fmi2OK);
    }
    PyObject *values = get_values(inst, "get_real", vr, nvr);
    if (values != NULL) COPY_ITEMS(values, nvr, value, py.PyFloat_AsDouble);
    LEAVE(finish_get(inst, values, "get_real"));
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    Instance *inst = c;
    ENTER(inst, "fmi2GetInteger");
    if (!valid_arrays(inst, nvr, vr, value, "fmi2GetInteger")) LEAVE(fmi2Error);
    PyObject *values = get_values(inst, "get_integer", vr, nvr);
    if (values != NULL) COPY_ITEMS(values, nvr, value, as_integer);
    LEAVE(finish_get(inst, values, "get_integer"));
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    Instance *inst = c;
    ENTER(inst, "fmi2GetBoolean");
    if (!valid_arrays(inst, nvr, vr, value, "fmi2GetBoolean")) LEAVE(fmi2Error);
    PyObject *values = get_values(inst, "get_boolean", vr, nvr);
    if (values != NULL) COPY_ITEMS(values, nvr, value, as_boolean);
    LEAVE(finish_get(inst, values, "get_boolean"));
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    Instance *inst = c;
    ENTER(inst, "fmi2GetString");
    if (!valid_arrays(inst, nvr, vr, value, "fmi2GetString")) LEAVE(fmi2Error);
    PyObject *values = get_values(inst, "get_string", vr, nvr);
    if (values == NULL) LEAVE(fmi2Error);
    char **copies = calloc(nvr ? nvr : 1, sizeof *copies);
    int ok = copies != NULL;
    for (size_t i = 0; ok && i < nvr; i++) {
        PyObject *item = py.PySequence_GetItem(values, (Py_ssize_t)i);
        const char *utf8 = item != NULL ? py.PyUnicode_AsUTF8(item) : NULL;
        copies[i] = copy_string(utf8);
        ok = copies[i] != NULL;
        xdecref(item);
    }
    if (!ok) {
        for (size_t i = 0; copies != NULL && i < nvr; i++) free(copies[i]);
        free(copies);
        py.Py_DecRef(values);
        if (py.PyErr_Occurred()) LEAVE(python_failure(inst, fmi2Error, "get_string"));
        log_error(inst, fmi2Error, "get_string: out of memory");
        LEAVE(fmi2Error);
    }
    for (size_t i = 0; i < inst->n_strings; i++) free(inst->strings[i]);
    free(inst->strings);
    inst->strings = copies;
    inst->n_strings = nvr;
    for (size_t i = 0; i < nvr; i++) value[i] = copies[i];
    LEAVE(finish_get(inst, values, "get_string"));
}

/* slave.<method>(vrs, values); steals values (a list, NULL on failure). */
static fmi2Status set_values(const Instance *inst, const char *method, const fmi2ValueReference vr[],
                             size_t nvr, PyObject *values)
{
    PyObject *vrs = reference_list(vr, nvr);
    PyObject *args = (vrs && values && !py.PyErr_Occurred()) ? py.Py_BuildValue("(OO)", vrs, values) : NULL;
    xdecref(vrs);
    xdecref(values);
    return finish(inst, call_slave(inst, method, args), method);
}

#define VALUE_LIST(list, nvr, make)                                       \
    PyObject *list = py.PyList_New((Py_ssize_t)(nvr));                    \
    for (size_t i_ = 0; list != NULL && i_ < (nvr); i_++) {               \
        py.PyList_SetItem(list, (Py_ssize_t)i_, make);                    \
    }

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    Instance *inst = c;
    ENTER(inst, "fmi2SetReal");
    if (!valid_arrays(inst, nvr, vr, value, "fmi2SetReal")) LEAVE(fmi2Error);
    if (all_cached(inst->real_setters, vr, nvr)) {
        for (size_t i = 0; i < nvr; i++) { /* var.setter(value), as pythonfmu's set_real */
            PyObject *setter = py.PyList_GetItem(inst->real_setters, (Py_ssize_t)vr[i]);
            PyObject *number = py.PyFloat_FromDouble(value[i]);
            PyObject *result = number != NULL ? py.PyObject_CallFunctionObjArgs(setter, number, NULL) : NULL;
            xdecref(number);
            if (result == NULL) LEAVE(python_failure(inst, fmi2Error, "set_real"));
            py.Py_DecRef(result);
        }
        forward_log(inst);
        LEAVE(fmi2OK);
    }
    VALUE_LIST(values, nvr, py.PyFloat_FromDouble(value[i_]));
    LEAVE(set_values(inst, "set_real", vr, nvr, values));
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    Instance *inst = c;
    ENTER(inst, "fmi2SetInteger");
    if (!valid_arrays(inst, nvr, vr, value, "fmi2SetInteger")) LEAVE(fmi2Error);
    VALUE_LIST(values, nvr, py.PyLong_FromLong(value[i_]));
    LEAVE(set_values(inst, "set_integer", vr, nvr, values));
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    Instance *inst = c;
    ENTER(inst, "fmi2SetBoolean");
    if (!valid_arrays(inst, nvr, vr, value, "fmi2SetBoolean")) LEAVE(fmi2Error);
    VALUE_LIST(values, nvr, py.PyBool_FromLong(value[i_]));
    LEAVE(set_values(inst, "set_boolean", vr, nvr, values));
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    Instance *inst = c;
    ENTER(inst, "fmi2SetString");
    if (!valid_arrays(inst, nvr, vr, value, "fmi2SetString")) LEAVE(fmi2Error);
    VALUE_LIST(values, nvr, py.PyUnicode_FromString(value[i_] ? value[i_] : ""));
    LEAVE(set_values(inst, "set_string", vr, nvr, values));
}

/* ------------------------------------------------------------------------ */
/* FMU state: a Python object from slave._get_fmu_state()                   */
/* ------------------------------------------------------------------------ */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Instance *inst = c;
    ENTER(inst, "fmi2GetFMUstate");
    if (FMUstate == NULL) {
        log_error(inst, fmi2Error, "fmi2GetFMUstate: NULL FMUstate pointer");
        LEAVE(fmi2Error);
    }
    PyObject *state = call_slave(inst, "_get_fmu_state", py.Py_BuildValue("()"));
    if (state == NULL) LEAVE(python_failure(inst, fmi2Error, "_get_fmu_state"));
    xdecref((PyObject *)*FMUstate);
    *FMUstate = state;
    forward_log(inst);
    LEAVE(fmi2OK);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    Instance *inst = c;
    ENTER(inst, "fmi2SetFMUstate");
    if (FMUstate == NULL) {
        log_error(inst, fmi2Error, "fmi2SetFMUstate: NULL FMUstate");
        LEAVE(fmi2Error);
    }
    LEAVE(finish(inst, call_slave(inst, "_set_fmu_state", py.Py_BuildValue("(O)", (PyObject *)FMUstate)),
                 "_set_fmu_state"));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Instance *inst = c;
    ENTER(inst, "fmi2FreeFMUstate");
    if (FMUstate != NULL) {
        xdecref((PyObject *)*FMUstate);
        *FMUstate = NULL;
    }
    LEAVE(fmi2OK);
}

/* slave._fmu_state_to_bytes(state) as a bytes object, or NULL with the error pending. */
static PyObject *state_bytes(const Instance *inst, fmi2FMUstate FMUstate)
{
    if (FMUstate == NULL) return NULL;
    return call_slave(inst, "_fmu_state_to_bytes", py.Py_BuildValue("(O)", (PyObject *)FMUstate));
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    Instance *inst = c;
    ENTER(inst, "fmi2SerializedFMUstateSize");
    char *data;
    Py_ssize_t length;
    PyObject *bytes = state_bytes(inst, FMUstate);
    if (size == NULL || bytes == NULL || py.PyBytes_AsStringAndSize(bytes, &data, &length) != 0) {
        xdecref(bytes);
        if (py.PyErr_Occurred()) LEAVE(python_failure(inst, fmi2Error, "_fmu_state_to_bytes"));
        log_error(inst, fmi2Error, "fmi2SerializedFMUstateSize: NULL state or size");
        LEAVE(fmi2Error);
    }
    *size = (size_t)length;
    py.Py_DecRef(bytes);
    forward_log(inst);
    LEAVE(fmi2OK);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    Instance *inst = c;
    ENTER(inst, "fmi2SerializeFMUstate");
    char *data;
    Py_ssize_t length;
    PyObject *bytes = state_bytes(inst, FMUstate);
    if (bytes == NULL || py.PyBytes_AsStringAndSize(bytes, &data, &length) != 0) {
        xdecref(bytes);
        if (py.PyErr_Occurred()) LEAVE(python_failure(inst, fmi2Error, "_fmu_state_to_bytes"));
        log_error(inst, fmi2Error, "fmi2SerializeFMUstate: NULL state");
        LEAVE(fmi2Error);
    }
    if ((size_t)length > size || (length > 0 && serializedState == NULL)) {
        py.Py_DecRef(bytes);
        log_error(inst, fmi2Error, "fmi2SerializeFMUstate: the state needs %zd bytes, the buffer has %zu",
                  length, size);
        LEAVE(fmi2Error);
    }
    memcpy(serializedState, data, (size_t)length);
    py.Py_DecRef(bytes);
    forward_log(inst);
    LEAVE(fmi2OK);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    Instance *inst = c;
    ENTER(inst, "fmi2DeSerializeFMUstate");
    if (FMUstate == NULL || (size > 0 && serializedState == NULL)) {
        log_error(inst, fmi2Error, "fmi2DeSerializeFMUstate: NULL buffer or FMUstate pointer");
        LEAVE(fmi2Error);
    }
    PyObject *bytes = py.PyBytes_FromStringAndSize(serializedState, (Py_ssize_t)size);
    PyObject *state = call_slave(inst, "_fmu_state_from_bytes", bytes ? py.Py_BuildValue("(O)", bytes) : NULL);
    xdecref(bytes);
    if (state == NULL) LEAVE(python_failure(inst, fmi2Error, "_fmu_state_from_bytes"));
    xdecref((PyObject *)*FMUstate);
    *FMUstate = state;
    forward_log(inst);
    LEAVE(fmi2OK);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    if (c == NULL) return fmi2Error;
    log_error(c, fmi2Error, "fmi2GetDirectionalDerivative is not supported");
    return fmi2Error;
}

/* ------------------------------------------------------------------------ */
/* FMI 2.0 co-simulation functions                                          */
/* ------------------------------------------------------------------------ */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    if (c == NULL) return fmi2Error;
    log_error(c, fmi2Error, "fmi2SetRealInputDerivatives is not supported (canInterpolateInputs is false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    if (c == NULL) return fmi2Error;
    log_error(c, fmi2Error, "fmi2GetRealOutputDerivatives is not supported (maxOutputDerivativeOrder is 0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Instance *inst = c;
    (void)noSetFMUStatePriorToCurrentPoint;
    ENTER(inst, "fmi2DoStep");
    PyObject *function = py.PyObject_GetAttr(inst->slave, name_do_step);
    PyObject *args = function != NULL ? py.Py_BuildValue("(dd)", currentCommunicationPoint, communicationStepSize) : NULL;
    PyObject *result = args != NULL ? py.PyObject_CallObject(function, args) : NULL;
    xdecref(args);
    xdecref(function);
    if (result == NULL) LEAVE(python_failure(inst, fmi2Error, "do_step"));
    int completed = py.PyObject_IsTrue(result);
    py.Py_DecRef(result);
    if (completed < 0) LEAVE(python_failure(inst, fmi2Error, "do_step"));
    forward_log(inst);
    if (!completed) {
        log_error(inst, fmi2Discard, "do_step returned False at t = %.17g", currentCommunicationPoint);
        LEAVE(fmi2Discard);
    }
    inst->last_successful_time = currentCommunicationPoint + communicationStepSize;
    LEAVE(fmi2OK);
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    if (c == NULL) return fmi2Error;
    log_error(c, fmi2Error, "fmi2CancelStep is not supported (fmi2DoStep never returns fmi2Pending)");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s; (void)value;
    if (c == NULL) return fmi2Error;
    log_error(c, fmi2Discard, "fmi2GetStatus: no status is kept (fmi2DoStep never returns fmi2Pending)");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    Instance *inst = c;
    if (inst == NULL) return fmi2Error;
    if (s == fmi2LastSuccessfulTime && value != NULL) {
        *value = inst->last_successful_time;
        return fmi2OK;
    }
    log_error(inst, fmi2Discard, "fmi2GetRealStatus: only fmi2LastSuccessfulTime is available");
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s; (void)value;
    if (c == NULL) return fmi2Error;
    log_error(c, fmi2Discard, "fmi2GetIntegerStatus: no integer status exists");
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    if (c == NULL) return fmi2Error;
    if (s == fmi2Terminated && value != NULL) {
        *value = fmi2False; /* the model never asks to end the simulation */
        return fmi2OK;
    }
    log_error(c, fmi2Discard, "fmi2GetBooleanStatus: only fmi2Terminated is available");
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s; (void)value;
    if (c == NULL) return fmi2Error;
    log_error(c, fmi2Discard, "fmi2GetStringStatus: no string status exists");
    return fmi2Discard;
}
