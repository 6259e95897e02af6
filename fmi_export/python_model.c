/*
 * The Python back end of servo-fmu's FMI layer (fmu_layer.h): runs a pythonfmu model (an Fmi2Slave
 * subclass) inside the host's Python interpreter. The layer (fmi2_layer.c over layer_core.c) has
 * checked every call before it gets here; this file turns it into calls on the slave object.
 *
 * It replaces pythonfmu's libpythonfmu-export.so, whose exit handlers release a static
 * std::shared_ptr twice and so write into freed heap memory in every process that ran an FMU (see
 * docs/pythonfmu-exit-defect.md). The rules that keep this back end out of that class of defect:
 *   - no static objects with destructors, no library destructor, no thread: nothing of this
 *     library runs at dlclose or process exit;
 *   - the interpreter is never finalised (numpy and scipy cannot be imported again after
 *     Py_Finalize, and finalising from exit handlers races the other libraries' own teardown); a
 *     process that started it just exits;
 *   - no Python object refers to code in this library, so unloading it leaves no dangling pointer;
 *   - the library is not linked against libpython: every Python C-API function is looked up in the
 *     process at instantiation, so the FMU can say clearly what a host lacks instead of failing to
 *     load (see ensure_python()).
 *
 * Every Python exception becomes fmi2Error (fmi2Fatal where the interpreter is going away) with its
 * traceback sent to the FMI logger.
 *
 * Built by fmi_export/__init__.py with -DFMI_EXPORT_PYTHON_VERSION="3.11",
 * -DFMI_EXPORT_REQUIRED_MODULES="numpy,scipy", -DFMI_EXPORT_LIBPYTHON="<the build interpreter's
 * libpython>", -DMODEL_NEEDS_RESOURCES=1 and the generated bridge_source.h (bridge.py's text).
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

/* Python.h only supplies types and prototypes: no function of it is called directly (the link
 * uses -Wl,--no-undefined without libpython to prove it). */
#include <Python.h>

#include "fmu_layer.h"
#include "bridge_source.h"

#if !defined(FMI_EXPORT_PYTHON_VERSION) || !defined(FMI_EXPORT_REQUIRED_MODULES) || !defined(FMI_EXPORT_LIBPYTHON)
#error "build with fmi_export, which defines the host requirements"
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

typedef struct {
    Instance *instance;
    PyObject *slave;
    PyObject *real_getters; /* list indexed by value reference: callable or None; NULL: none */
    PyObject *real_setters; /* the same for setters */
    char **strings;         /* get_string results, valid until the next call */
    size_t n_strings;
} Model;

static void xdecref(PyObject *object)
{
    if (object != NULL) py.Py_DecRef(object);
}

/* bridge.<function>(*args); steals args. NULL without an exception when the bridge is not loaded. */
static PyObject *bridge_call(const char *function, PyObject *args)
{
    PyObject *callable = bridge != NULL ? py.PyDict_GetItemString(bridge, function) : NULL;
    PyObject *result = NULL;
    if (args != NULL && callable != NULL) result = py.PyObject_CallObject(callable, args);
    xdecref(args);
    return result;
}

/* Sends the slave's queued LogMsg(status, category, msg) to the FMI logger. */
static void forward_log(const Model *m)
{
    /* Most calls log nothing: look at the queue's length before calling into Python. */
    PyObject *queue = name_log_queue != NULL ? py.PyObject_GetAttr(m->slave, name_log_queue) : NULL;
    Py_ssize_t queued = queue != NULL ? py.PySequence_Size(queue) : -1;
    xdecref(queue);
    if (queued == 0) return;
    py.PyErr_Clear();
    PyObject *messages = bridge_call("take_log", py.Py_BuildValue("(O)", m->slave));
    if (messages == NULL) {
        py.PyErr_Clear();
        layer_log(m->instance, 1, "could not read the model's log_queue");
        return;
    }
    Py_ssize_t n = py.PySequence_Size(messages);
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *message = py.PySequence_GetItem(messages, i);
        int status;
        const char *category, *text;
        if (message != NULL && py.PyArg_ParseTuple(message, "iss", &status, &category, &text)) {
            if (status < 0 || status > 4) status = 1;
            (void)category; /* the layer files each message under its status's category */
            layer_log(m->instance, status, "%s", text);
        }
        xdecref(message);
    }
    py.PyErr_Clear();
    py.Py_DecRef(messages);
}

/* Logs the pending Python exception (its traceback, or the message of a host or state problem). */
static void log_exception(Instance *instance, const Model *m, const char *where)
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
    if (m != NULL) forward_log(m);
    layer_log(instance, 3, "%s: %s", where, utf8 != NULL ? utf8 : "a Python error that could not be described");
    xdecref(text);
    xdecref(type);
    xdecref(value);
    xdecref(traceback);
}

static int python_failure(const Model *m, const char *where)
{
    log_exception(m->instance, m, where);
    return 0;
}

/* Consumes a call's result: 1, or 0 with the failure logged. */
static int finish(const Model *m, PyObject *result, const char *where)
{
    if (result == NULL) return python_failure(m, where);
    py.Py_DecRef(result);
    forward_log(m);
    return 1;
}

/* slave.<method>(*args); steals args (a tuple, NULL when building it failed). */
static PyObject *call_slave(const Model *m, const char *method, PyObject *args)
{
    PyObject *result = NULL;
    if (args != NULL) {
        PyObject *function = py.PyObject_GetAttrString(m->slave, method);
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

/* ------------------------------------------------------------------------ */
/* The back end                                                             */
/* ------------------------------------------------------------------------ */

/* Caches the slave's Real getters and setters (bridge.real_accessors), which get_real and set_real
 * then call directly; without them every call goes through the slave's get_real and set_real. */
static void bind_real_accessors(Model *m)
{
    PyObject *accessors = bridge_call("real_accessors", py.Py_BuildValue("(O)", m->slave));
    PyObject *getters, *setters;
    if (accessors != NULL && accessors != py.None && py.PyArg_ParseTuple(accessors, "OO", &getters, &setters)
        && py.PyList_Size(getters) >= 0 && py.PyList_Size(setters) >= 0) {
        py.Py_IncRef(getters);
        py.Py_IncRef(setters);
        m->real_getters = getters;
        m->real_setters = setters;
    }
    py.PyErr_Clear();
    xdecref(accessors);
}

/* 1 when the cached list has a callable for each of vr[0 .. nvr). */
static int all_cached(PyObject *accessors, const unsigned int vr[], size_t nvr)
{
    if (accessors == NULL) return 0;
    Py_ssize_t size = py.PyList_Size(accessors);
    for (size_t i = 0; i < nvr; i++) {
        if ((Py_ssize_t)vr[i] >= size || py.PyList_GetItem(accessors, (Py_ssize_t)vr[i]) == py.None) return 0;
    }
    return 1;
}

/* Every call on a model holds the GIL; a host interpreter that is going away is fatal. */
#define ENTER(m)                                                                              \
    if (!python_alive()) {                                                                    \
        layer_log((m)->instance, 4, "the host's Python interpreter is shutting down");        \
        return -1;                                                                            \
    }                                                                                         \
    PyGILState_STATE gil_ = py.PyGILState_Ensure();
#define LEAVE(result)                 \
    do {                              \
        int r_ = (result);            \
        py.PyGILState_Release(gil_);  \
        return r_;                    \
    } while (0)

int model_instantiate(Instance *instance, const char *resources, void **model)
{
    char problem[1024];
    if (!ensure_python(problem, sizeof problem)) {
        layer_log(instance, 3, "fmi2Instantiate: %s", problem);
        return 0;
    }
    if (!python_alive()) {
        layer_log(instance, 3, "fmi2Instantiate: the host's Python interpreter is shutting down");
        return 0;
    }
    Model *m = calloc(1, sizeof *m);
    if (m == NULL) {
        layer_log(instance, 3, "fmi2Instantiate: out of memory");
        return 0;
    }
    m->instance = instance;
    PyGILState_STATE gil = py.PyGILState_Ensure();
    live_instances++; /* counted from here on, so no other thread releases the bridge meanwhile */
    if (bridge == NULL && !load_bridge()) {
        log_exception(instance, NULL, "fmi2Instantiate: loading the export layer's bridge");
    } else {
        m->slave = bridge_call("load_slave", py.Py_BuildValue("(sss)", resources, layer_instance_name(instance),
                                                             FMI_EXPORT_REQUIRED_MODULES));
        if (m->slave == NULL) {
            log_exception(instance, NULL, "fmi2Instantiate");
        } else {
            bind_real_accessors(m);
            forward_log(m);
        }
    }
    if (m->slave == NULL) {
        live_instances--;
        release_bridge_if_unused();
        py.PyGILState_Release(gil);
        free(m);
        return 0;
    }
    py.PyGILState_Release(gil);
    *model = m;
    return 1;
}

static void free_strings(Model *m)
{
    for (size_t i = 0; i < m->n_strings; i++) free(m->strings[i]);
    free(m->strings);
    m->strings = NULL;
    m->n_strings = 0;
}

void model_free(void *model)
{
    Model *m = model;
    /* While the host's interpreter shuts down the model object is left to it. */
    if (python_alive()) {
        PyGILState_STATE gil = py.PyGILState_Ensure();
        xdecref(m->real_getters);
        xdecref(m->real_setters);
        xdecref(m->slave);
        live_instances--;
        release_bridge_if_unused();
        py.PyGILState_Release(gil);
    }
    free_strings(m);
    free(m);
}

int model_setup_experiment(void *model, double start_time)
{
    Model *m = model;
    ENTER(m);
    LEAVE(finish(m, call_slave(m, "setup_experiment", py.Py_BuildValue("(dOO)", start_time, py.None, py.None)),
                 "setup_experiment"));
}

int model_enter_initialization(void *model)
{
    Model *m = model;
    ENTER(m);
    LEAVE(finish(m, call_slave(m, "enter_initialization_mode", py.Py_BuildValue("()")), "enter_initialization_mode"));
}

int model_exit_initialization(void *model)
{
    Model *m = model;
    ENTER(m);
    LEAVE(finish(m, call_slave(m, "exit_initialization_mode", py.Py_BuildValue("()")), "exit_initialization_mode"));
}

int model_do_step(void *model, double time, double h)
{
    Model *m = model;
    ENTER(m);
    PyObject *function = py.PyObject_GetAttr(m->slave, name_do_step);
    PyObject *args = function != NULL ? py.Py_BuildValue("(dd)", time, h) : NULL;
    PyObject *result = args != NULL ? py.PyObject_CallObject(function, args) : NULL;
    xdecref(args);
    xdecref(function);
    if (result == NULL) LEAVE(python_failure(m, "do_step"));
    int completed = py.PyObject_IsTrue(result);
    py.Py_DecRef(result);
    if (completed < 0) LEAVE(python_failure(m, "do_step"));
    forward_log(m);
    if (!completed) layer_log(m->instance, 3, "do_step returned False at t = %.17g", time);
    LEAVE(completed);
}

static PyObject *reference_list(const unsigned int vr[], size_t nvr)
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
static PyObject *get_values(const Model *m, const char *method, const unsigned int vr[], size_t nvr)
{
    PyObject *vrs = reference_list(vr, nvr);
    PyObject *values = call_slave(m, method, vrs ? py.Py_BuildValue("(O)", vrs) : NULL);
    xdecref(vrs);
    if (values == NULL) {
        python_failure(m, method);
        return NULL;
    }
    Py_ssize_t n = py.PySequence_Size(values);
    if (n != (Py_ssize_t)nvr) {
        py.PyErr_Clear();
        forward_log(m);
        layer_log(m->instance, 3, "%s returned %zd values for %zu value references", method, n, nvr);
        py.Py_DecRef(values);
        return NULL;
    }
    return values;
}

/* Each item of a get_* result converted by convert(); stops at a Python error. */
#define COPY_ITEMS(values, nvr, out, convert)                              \
    for (size_t i_ = 0; i_ < (nvr); i_++) {                                \
        PyObject *item_ = py.PySequence_GetItem((values), (Py_ssize_t)i_); \
        if (item_ == NULL) break;                                          \
        (out)[i_] = convert(item_);                                        \
        py.Py_DecRef(item_);                                               \
        if (py.PyErr_Occurred()) break;                                    \
    }

static int as_integer(PyObject *item)
{
    long value = py.PyLong_AsLong(item);
    return value > INT32_MAX || value < INT32_MIN ? (int)INT32_MAX : (int)value;
}
static int as_boolean(PyObject *item) { return py.PyObject_IsTrue(item) > 0; }

static int finish_get(const Model *m, PyObject *values, const char *method)
{
    if (values == NULL) return 0;
    py.Py_DecRef(values);
    if (py.PyErr_Occurred()) return python_failure(m, method);
    forward_log(m);
    return 1;
}

static int get_real(void *model, const unsigned int vr[], size_t nvr, double value[])
{
    Model *m = model;
    ENTER(m);
    if (all_cached(m->real_getters, vr, nvr)) {
        for (size_t i = 0; i < nvr; i++) { /* float(var.getter()), as pythonfmu's get_real */
            PyObject *getter = py.PyList_GetItem(m->real_getters, (Py_ssize_t)vr[i]);
            PyObject *item = py.PyObject_CallObject(getter, NULL);
            PyObject *number = item != NULL ? py.PyNumber_Float(item) : NULL;
            xdecref(item);
            if (number == NULL) LEAVE(python_failure(m, "get_real"));
            value[i] = py.PyFloat_AsDouble(number);
            py.Py_DecRef(number);
        }
        forward_log(m);
        LEAVE(1);
    }
    PyObject *values = get_values(m, "get_real", vr, nvr);
    if (values != NULL) COPY_ITEMS(values, nvr, value, py.PyFloat_AsDouble);
    LEAVE(finish_get(m, values, "get_real"));
}

/* Integers, or Booleans (as 0 and 1): pythonfmu's get_integer or get_boolean */
static int get_whole(void *model, const unsigned int vr[], size_t nvr, int value[], int boolean)
{
    Model *m = model;
    const char *method = boolean ? "get_boolean" : "get_integer";
    ENTER(m);
    PyObject *values = get_values(m, method, vr, nvr);
    if (values != NULL) COPY_ITEMS(values, nvr, value, (boolean ? as_boolean : as_integer));
    LEAVE(finish_get(m, values, method));
}

static int get_string(void *model, const unsigned int vr[], size_t nvr, const char *value[])
{
    Model *m = model;
    ENTER(m);
    PyObject *values = get_values(m, "get_string", vr, nvr);
    if (values == NULL) LEAVE(0);
    char **copies = calloc(nvr ? nvr : 1, sizeof *copies);
    int ok = copies != NULL;
    for (size_t i = 0; ok && i < nvr; i++) {
        PyObject *item = py.PySequence_GetItem(values, (Py_ssize_t)i);
        const char *utf8 = item != NULL ? py.PyUnicode_AsUTF8(item) : NULL;
        copies[i] = utf8 != NULL ? strdup(utf8) : NULL;
        ok = copies[i] != NULL;
        xdecref(item);
    }
    if (!ok) {
        for (size_t i = 0; copies != NULL && i < nvr; i++) free(copies[i]);
        free(copies);
        py.Py_DecRef(values);
        if (py.PyErr_Occurred()) LEAVE(python_failure(m, "get_string"));
        layer_log(m->instance, 3, "get_string: out of memory");
        LEAVE(0);
    }
    free_strings(m);
    m->strings = copies;
    m->n_strings = nvr;
    for (size_t i = 0; i < nvr; i++) value[i] = copies[i];
    LEAVE(finish_get(m, values, "get_string"));
}

/* slave.<method>(vrs, values); steals values (a list, NULL on failure). */
static int set_values(const Model *m, const char *method, const unsigned int vr[], size_t nvr, PyObject *values)
{
    PyObject *vrs = reference_list(vr, nvr);
    PyObject *args = (vrs && values && !py.PyErr_Occurred()) ? py.Py_BuildValue("(OO)", vrs, values) : NULL;
    xdecref(vrs);
    xdecref(values);
    return finish(m, call_slave(m, method, args), method);
}

#define VALUE_LIST(list, nvr, make)                         \
    PyObject *list = py.PyList_New((Py_ssize_t)(nvr));      \
    for (size_t i_ = 0; list != NULL && i_ < (nvr); i_++) { \
        py.PyList_SetItem(list, (Py_ssize_t)i_, make);      \
    }

static int set_real(void *model, const unsigned int vr[], size_t nvr, const double value[])
{
    Model *m = model;
    ENTER(m);
    if (all_cached(m->real_setters, vr, nvr)) {
        for (size_t i = 0; i < nvr; i++) { /* var.setter(value), as pythonfmu's set_real */
            PyObject *setter = py.PyList_GetItem(m->real_setters, (Py_ssize_t)vr[i]);
            PyObject *number = py.PyFloat_FromDouble(value[i]);
            PyObject *result = number != NULL ? py.PyObject_CallFunctionObjArgs(setter, number, NULL) : NULL;
            xdecref(number);
            if (result == NULL) LEAVE(python_failure(m, "set_real"));
            py.Py_DecRef(result);
        }
        forward_log(m);
        LEAVE(1);
    }
    VALUE_LIST(values, nvr, py.PyFloat_FromDouble(value[i_]));
    LEAVE(set_values(m, "set_real", vr, nvr, values));
}

static int set_whole(void *model, const unsigned int vr[], size_t nvr, const int value[], int boolean)
{
    Model *m = model;
    ENTER(m);
    VALUE_LIST(values, nvr, boolean ? py.PyBool_FromLong(value[i_]) : py.PyLong_FromLong(value[i_]));
    LEAVE(set_values(m, boolean ? "set_boolean" : "set_integer", vr, nvr, values));
}

static int set_string(void *model, const unsigned int vr[], size_t nvr, const char *const value[])
{
    Model *m = model;
    ENTER(m);
    VALUE_LIST(values, nvr, py.PyUnicode_FromString(value[i_]));
    LEAVE(set_values(m, "set_string", vr, nvr, values));
}

int model_get(void *model, VariableType type, const unsigned int vr[], size_t nvr, void *values)
{
    switch (type) {
    case VAR_REAL: return get_real(model, vr, nvr, values);
    case VAR_INTEGER: return get_whole(model, vr, nvr, values, 0);
    case VAR_BOOLEAN: return get_whole(model, vr, nvr, values, 1);
    default: return get_string(model, vr, nvr, values);
    }
}

int model_set(void *model, VariableType type, const unsigned int vr[], size_t nvr, const void *values)
{
    switch (type) {
    case VAR_REAL: return set_real(model, vr, nvr, values);
    case VAR_INTEGER: return set_whole(model, vr, nvr, values, 0);
    case VAR_BOOLEAN: return set_whole(model, vr, nvr, values, 1);
    default: return set_string(model, vr, nvr, values);
    }
}

int model_save_state(void *model, StateBuffer *buffer)
{
    Model *m = model;
    ENTER(m);
    PyObject *bytes = bridge_call("save_state", py.Py_BuildValue("(O)", m->slave));
    char *data;
    Py_ssize_t length;
    if (bytes == NULL || py.PyBytes_AsStringAndSize(bytes, &data, &length) != 0) {
        xdecref(bytes);
        LEAVE(python_failure(m, "save_state"));
    }
    int ok = state_append(buffer, data, (size_t)length);
    py.Py_DecRef(bytes);
    if (!ok) layer_log(m->instance, 3, "save_state: out of memory for %zd bytes", length);
    forward_log(m);
    LEAVE(ok);
}

int model_load_state(void *model, const unsigned char *data, size_t size, double time)
{
    Model *m = model;
    ENTER(m);
    PyObject *bytes = size <= PY_SSIZE_T_MAX ? py.PyBytes_FromStringAndSize((const char *)data, (Py_ssize_t)size) : NULL;
    LEAVE(finish(m, bridge_call("load_state", bytes ? py.Py_BuildValue("(ONd)", m->slave, bytes, time) : NULL),
                 "load_state"));
}
