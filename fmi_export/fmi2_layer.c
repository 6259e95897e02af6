/*
 * servo-fmu's FMI 2.0 Co-Simulation layer: every fmi2* function of an FMU, over one model back end
 * (fmu_layer.h). It protects the model and the host from whatever a host hands the FMU:
 *
 *   - the state machine of FMI 2.0 section 4.2.4: a function called outside the states the standard
 *     allows returns fmi2Error, naming the function and the state; any fmi2Error puts the instance
 *     into the error state, any fmi2Fatal into the fatal state, where only fmi2FreeInstance is left;
 *   - fmi2Instantiate checks the GUID, the fmuType and (for a back end that loads files) that the
 *     resource location is a readable local folder, and returns NULL with one logged error;
 *   - value references, types, causality and variability, declared ranges and finiteness are checked
 *     against the variable table from the modelDescription (model_info.h);
 *   - fmi2DoStep takes only a finite h > 0 at the FMU's own time, and every Real output is finite
 *     after the step, or the step fails naming the output and the parameters;
 *   - saved states are bytes in one versioned format: a header naming the model and its GUID, the
 *     layer's state and time, then the back end's payload; anything else is refused on reading.
 *
 * Nothing here runs at library unload or process exit.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model_info.h"

#ifndef MODEL_NEEDS_RESOURCES
#define MODEL_NEEDS_RESOURCES 0 /* a native model loads no file: any resource location will do */
#endif
#if MODEL_NEEDS_RESOURCES
#include <dirent.h>
#include <sys/stat.h>
#endif

typedef enum {
    STATE_INSTANTIATED = 1 << 0,
    STATE_INITIALIZATION_MODE = 1 << 1,
    STATE_STEP_COMPLETE = 1 << 2,
    STATE_STEP_FAILED = 1 << 3,
    STATE_TERMINATED = 1 << 4,
    STATE_ERROR = 1 << 5,
    STATE_FATAL = 1 << 6
} MachineState;

/* Which states each group of functions is allowed in (FMI 2.0, table of section 4.2.4). */
#define ANY_LIVE (STATE_INSTANTIATED | STATE_INITIALIZATION_MODE | STATE_STEP_COMPLETE | STATE_STEP_FAILED \
                  | STATE_TERMINATED | STATE_ERROR)
#define GETTABLE (STATE_INITIALIZATION_MODE | STATE_STEP_COMPLETE | STATE_STEP_FAILED | STATE_TERMINATED \
                  | STATE_ERROR)
#define SETTABLE (STATE_INSTANTIATED | STATE_INITIALIZATION_MODE | STATE_STEP_COMPLETE)

struct Instance {
    char *name;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment environment;
    fmi2Boolean logging_on;
    char **categories; /* enabled by fmi2SetDebugLogging; none = all */
    size_t n_categories;
    char *resources;   /* local path of the resources folder, "" when none */
    MachineState state;
    double time;       /* the FMU's time: the start time, then the end of the last step */
    void *model;       /* NULL only after a failed fmi2Reset */
};

typedef struct { /* an fmi2FMUstate: the serialised form itself */
    unsigned char *bytes;
    size_t size;
} SavedState;

static const char *state_name(MachineState state)
{
    switch (state) {
    case STATE_INSTANTIATED: return "instantiated";
    case STATE_INITIALIZATION_MODE: return "initializationMode";
    case STATE_STEP_COMPLETE: return "stepComplete";
    case STATE_STEP_FAILED: return "stepFailed";
    case STATE_TERMINATED: return "terminated";
    case STATE_ERROR: return "error";
    default: return "fatal";
    }
}

/* ------------------------------------------------------------------------ */
/* Logging                                                                  */
/* ------------------------------------------------------------------------ */

static int category_enabled(const Instance *inst, const char *category)
{
    if (!inst->logging_on) return 0;
    if (inst->n_categories == 0) return 1;
    for (size_t i = 0; i < inst->n_categories; i++) {
        if (strcmp(inst->categories[i], category) == 0 || strcmp(inst->categories[i], "logAll") == 0) return 1;
    }
    return 0;
}

static const char *status_category(int status)
{
    switch (status) {
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logAll";
    }
}

/* Warnings and worse always reach the host; fmi2OK messages only when debug logging is on for
 * their category. The logger's message is a printf format: the text goes in with '%' doubled and
 * no arguments, which reads right both in hosts that format it (fmpy, most tools) and in hosts
 * that print it as is (apart from the doubled '%'). */
static void log_text(const Instance *inst, int status, const char *category, const char *text)
{
    if (inst == NULL || inst->logger == NULL) return;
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
    inst->logger(inst->environment, inst->name ? inst->name : "", (fmi2Status)status, category, format);
    free(format);
}

static void vlog(const Instance *inst, int status, const char *format, va_list args)
{
    va_list copy;
    va_copy(copy, args);
    int length = vsnprintf(NULL, 0, format, copy);
    va_end(copy);
    if (length < 0) return;
    char *text = malloc((size_t)length + 1);
    if (text == NULL) return;
    vsnprintf(text, (size_t)length + 1, format, args);
    log_text(inst, status, status_category(status), text);
    free(text);
}

const char *layer_instance_name(const Instance *inst) { return inst->name; }

void layer_log(const Instance *inst, int status, const char *format, ...)
{
    va_list args;
    va_start(args, format);
    vlog(inst, status, format, args);
    va_end(args);
}

/* Logs an error or a fatal failure and moves the instance into the matching state. */
static fmi2Status fail(Instance *inst, fmi2Status status, const char *format, ...) LAYER_PRINTF(3, 4);

static fmi2Status fail(Instance *inst, fmi2Status status, const char *format, ...)
{
    va_list args;
    va_start(args, format);
    vlog(inst, status, format, args);
    va_end(args);
    inst->state = status == fmi2Fatal ? STATE_FATAL : STATE_ERROR;
    return status;
}

/* The status of a back-end call (1 ok, 0 error, -1 fatal); the back end has logged why. */
static fmi2Status model_status(Instance *inst, int result)
{
    if (result > 0) return fmi2OK;
    inst->state = result < 0 ? STATE_FATAL : STATE_ERROR;
    return result < 0 ? fmi2Fatal : fmi2Error;
}

static int allowed(Instance *inst, const char *function, unsigned int states)
{
    if (inst->state & states) return 1;
    if (inst->state == STATE_FATAL) {
        layer_log(inst, fmi2Error, "%s: the instance had a fatal error; only fmi2FreeInstance is allowed", function);
        return 0;
    }
    char list[256] = "";
    for (unsigned int s = STATE_INSTANTIATED; s <= STATE_ERROR; s <<= 1) {
        if (!(states & s)) continue;
        if (list[0]) strcat(list, ", ");
        strcat(list, state_name((MachineState)s));
    }
    fail(inst, fmi2Error, "%s is not allowed in state %s (allowed in: %s)", function, state_name(inst->state), list);
    return 0;
}

#define REQUIRE(inst, function, states)                           \
    do {                                                          \
        if ((inst) == NULL) return fmi2Error;                     \
        if (!allowed((inst), (function), (states))) return fmi2Error; \
    } while (0)

/* ------------------------------------------------------------------------ */
/* Variables                                                                */
/* ------------------------------------------------------------------------ */

static const char *TYPE_NAMES[] = {"Real", "Integer", "Boolean", "String"};

static const Variable *variable_of(unsigned int vr)
{
    for (size_t i = 0; i < MODEL_N_VARIABLES; i++) {
        if (MODEL_VARIABLES[i].vr == vr) return &MODEL_VARIABLES[i];
    }
    return NULL;
}

static int check_references(Instance *inst, const char *function, const fmi2ValueReference vr[], size_t nvr,
                            const void *values, VariableType type)
{
    if (nvr > 0 && (vr == NULL || values == NULL)) {
        fail(inst, fmi2Error, "%s: NULL array for %zu value references", function, nvr);
        return 0;
    }
    for (size_t i = 0; i < nvr; i++) {
        const Variable *v = variable_of(vr[i]);
        if (v == NULL) {
            fail(inst, fmi2Error, "%s: no variable of %s has value reference %u", function, MODEL_IDENTIFIER, vr[i]);
            return 0;
        }
        if (v->type != type) {
            fail(inst, fmi2Error, "%s: value reference %u is %s, a %s variable, not %s", function, vr[i], v->name,
                 TYPE_NAMES[v->type], TYPE_NAMES[type]);
            return 0;
        }
    }
    return 1;
}

/* FMI 2.0 section 4.2.4: what may be set in which state. */
static int check_settable(Instance *inst, const char *function, const fmi2ValueReference vr[], size_t nvr)
{
    for (size_t i = 0; i < nvr; i++) {
        const Variable *v = variable_of(vr[i]);
        if (v->causality != CAUSALITY_INPUT && v->causality != CAUSALITY_PARAMETER) {
            fail(inst, fmi2Error, "%s: %s is %s and cannot be set", function, v->name,
                 v->causality == CAUSALITY_OUTPUT ? "an output" : "not an input or a parameter");
            return 0;
        }
        if (v->variability == VARIABILITY_CONSTANT) {
            fail(inst, fmi2Error, "%s: %s is a constant and cannot be set", function, v->name);
            return 0;
        }
        if (inst->state == STATE_STEP_COMPLETE && v->causality == CAUSALITY_PARAMETER
            && v->variability != VARIABILITY_TUNABLE) {
            fail(inst, fmi2Error, "%s: %s is a fixed parameter and cannot change after initialisation; "
                 "set it before fmi2ExitInitializationMode", function, v->name);
            return 0;
        }
    }
    return 1;
}

static void range_text(const Variable *v, char *text, size_t size)
{
    if (!v->has_min && !v->has_max) {
        snprintf(text, size, "any finite number%s%s%s", v->unit[0] ? " (" : "", v->unit, v->unit[0] ? ")" : "");
        return;
    }
    char low[32] = "-inf", high[32] = "inf";
    if (v->has_min) snprintf(low, sizeof low, "%g", v->min);
    if (v->has_max) snprintf(high, sizeof high, "%g", v->max);
    snprintf(text, size, "%c%s, %s%c%s%s", v->exclusive_min ? '(' : '[', low, high, v->exclusive_max ? ')' : ']',
             v->unit[0] ? " " : "", v->unit);
}

static int in_range(const Variable *v, double x)
{
    if (v->has_min && (v->exclusive_min ? x <= v->min : x < v->min)) return 0;
    if (v->has_max && (v->exclusive_max ? x >= v->max : x > v->max)) return 0;
    return 1;
}

static int check_values(Instance *inst, const char *function, const fmi2ValueReference vr[], size_t nvr,
                        const double real[], const fmi2Integer integer[])
{
    for (size_t i = 0; i < nvr; i++) {
        const Variable *v = variable_of(vr[i]);
        double x = real != NULL ? real[i] : (double)integer[i];
        char allowed_range[160];
        if (!isfinite(x)) {
            range_text(v, allowed_range, sizeof allowed_range);
            fail(inst, fmi2Error, "%s: %s = %g is not finite; allowed: %s", function, v->name, x, allowed_range);
            return 0;
        }
        if (!in_range(v, x)) {
            range_text(v, allowed_range, sizeof allowed_range);
            fail(inst, fmi2Error, "%s: %s = %g%s%s is out of range; allowed: %s", function, v->name, x,
                 v->unit[0] ? " " : "", v->unit, allowed_range);
            return 0;
        }
    }
    return 1;
}

/* Every Real output finite, or fmi2Error naming the first that is not and the parameters. */
static fmi2Status check_outputs(Instance *inst, const char *function)
{
    for (size_t i = 0; i < MODEL_N_VARIABLES; i++) {
        const Variable *v = &MODEL_VARIABLES[i];
        if (v->type != VAR_REAL || v->causality != CAUSALITY_OUTPUT) continue;
        double value;
        int result = model_get_real(inst->model, &v->vr, 1, &value);
        if (result <= 0) return model_status(inst, result);
        if (isfinite(value)) continue;
        char parameters[1024] = "";
        size_t used = 0;
        for (size_t j = 0; j < MODEL_N_VARIABLES && used < sizeof parameters; j++) {
            const Variable *p = &MODEL_VARIABLES[j];
            double x;
            if (p->type != VAR_REAL || p->causality != CAUSALITY_PARAMETER
                || model_get_real(inst->model, &p->vr, 1, &x) <= 0) continue;
            int n = snprintf(parameters + used, sizeof parameters - used, "%s%s = %g%s%s", used ? ", " : "",
                             p->name, x, p->unit[0] ? " " : "", p->unit);
            if (n > 0) used += (size_t)n;
        }
        return fail(inst, fmi2Error, "%s: output %s = %g at t = %.17g is not finite; it came from the parameters %s",
                    function, v->name, value, inst->time, parameters[0] ? parameters : "(none)");
    }
    return fmi2OK;
}

/* ------------------------------------------------------------------------ */
/* Saved states                                                             */
/* ------------------------------------------------------------------------ */

static const unsigned char STATE_MAGIC[8] = {'S', 'R', 'V', 'O', 'F', 'M', 'U', 0};
#define STATE_FORMAT_VERSION 1u

int state_append(StateBuffer *buffer, const void *bytes, size_t size)
{
    if (size > SIZE_MAX - buffer->size) return 0;
    if (buffer->size + size > buffer->capacity) {
        size_t capacity = buffer->capacity ? buffer->capacity : 256;
        while (capacity < buffer->size + size) capacity = capacity > SIZE_MAX / 2 ? buffer->size + size : 2 * capacity;
        unsigned char *data = realloc(buffer->data, capacity);
        if (data == NULL) return 0;
        buffer->data = data;
        buffer->capacity = capacity;
    }
    if (size > 0) memcpy(buffer->data + buffer->size, bytes, size);
    buffer->size += size;
    return 1;
}

/* Integers little-endian, doubles as their IEEE 754 bits little-endian, whatever the platform. */
static int append_u64(StateBuffer *buffer, uint64_t value)
{
    unsigned char bytes[8];
    for (int i = 0; i < 8; i++) bytes[i] = (unsigned char)(value >> (8 * i));
    return state_append(buffer, bytes, 8);
}

static int append_text(StateBuffer *buffer, const char *text)
{
    return append_u64(buffer, strlen(text)) && state_append(buffer, text, strlen(text));
}

static uint64_t read_u64(const unsigned char *bytes)
{
    uint64_t value = 0;
    for (int i = 7; i >= 0; i--) value = value << 8 | bytes[i];
    return value;
}

static SavedState *save_state(Instance *inst, const char *function, fmi2Status *status)
{
    StateBuffer buffer = {NULL, 0, 0};
    uint64_t time_bits;
    memcpy(&time_bits, &inst->time, sizeof time_bits);
    size_t header_size;
    int ok = state_append(&buffer, STATE_MAGIC, sizeof STATE_MAGIC) && append_u64(&buffer, STATE_FORMAT_VERSION)
             && append_text(&buffer, MODEL_IDENTIFIER) && append_text(&buffer, MODEL_GUID)
             && append_u64(&buffer, (uint64_t)inst->state) && append_u64(&buffer, time_bits)
             && append_u64(&buffer, 0); /* the payload's size, filled in below */
    header_size = buffer.size;
    int result = ok ? model_save_state(inst->model, &buffer) : 1;
    SavedState *saved = ok && result > 0 ? malloc(sizeof *saved) : NULL;
    if (saved == NULL) {
        free(buffer.data);
        if (result <= 0) {
            layer_log(inst, result < 0 ? fmi2Fatal : fmi2Error, "%s: the model's state could not be saved", function);
            *status = model_status(inst, result);
        } else {
            *status = fail(inst, fmi2Error, "%s: out of memory", function);
        }
        return NULL;
    }
    uint64_t payload = buffer.size - header_size;
    for (int i = 0; i < 8; i++) buffer.data[header_size - 8 + i] = (unsigned char)(payload >> (8 * i));
    saved->bytes = buffer.data;
    saved->size = buffer.size;
    *status = fmi2OK;
    return saved;
}

/* Where the payload starts in a serialised state, or 0 with why in problem. */
static size_t parse_header(const unsigned char *bytes, size_t size, MachineState *state, double *time,
                           char *problem, size_t problem_size)
{
    size_t at = 0;
#define NEED(n, what)                                                                              \
    if (size - at < (n)) {                                                                         \
        snprintf(problem, problem_size, "the buffer of %zu bytes ends inside the %s", size, what); \
        return 0;                                                                                  \
    }
    NEED(sizeof STATE_MAGIC, "format mark");
    if (memcmp(bytes, STATE_MAGIC, sizeof STATE_MAGIC) != 0) {
        snprintf(problem, problem_size, "it is not a servo-fmu saved state (no SRVOFMU format mark)");
        return 0;
    }
    at += sizeof STATE_MAGIC;
    NEED(8, "format version");
    uint64_t version = read_u64(bytes + at);
    at += 8;
    if (version != STATE_FORMAT_VERSION) {
        snprintf(problem, problem_size, "it has format version %llu; this FMU reads version %u",
                 (unsigned long long)version, STATE_FORMAT_VERSION);
        return 0;
    }
    const char *expected[2] = {MODEL_IDENTIFIER, MODEL_GUID};
    const char *what[2] = {"model identifier", "GUID"};
    for (int k = 0; k < 2; k++) {
        NEED(8, what[k]);
        uint64_t length = read_u64(bytes + at);
        at += 8;
        NEED(length, what[k]);
        if (length != strlen(expected[k]) || memcmp(bytes + at, expected[k], (size_t)length) != 0) {
            int shown = length > 80 ? 80 : (int)length;
            snprintf(problem, problem_size, "it is the state of %s '%.*s', not of %s '%s'", what[k], shown,
                     (const char *)(bytes + at), what[k], expected[k]);
            return 0;
        }
        at += (size_t)length;
    }
    NEED(24, "layer state");
    uint64_t saved_state = read_u64(bytes + at);
    uint64_t time_bits = read_u64(bytes + at + 8);
    uint64_t payload = read_u64(bytes + at + 16);
    at += 24;
    if (saved_state == 0 || saved_state > STATE_ERROR || (saved_state & (saved_state - 1)) != 0) {
        snprintf(problem, problem_size, "its instance state %llu is not a valid one", (unsigned long long)saved_state);
        return 0;
    }
    memcpy(time, &time_bits, sizeof *time);
    if (!isfinite(*time)) {
        snprintf(problem, problem_size, "its time is not finite");
        return 0;
    }
    if (payload != size - at) {
        snprintf(problem, problem_size, "it declares %llu bytes of model state but carries %zu",
                 (unsigned long long)payload, size - at);
        return 0;
    }
#undef NEED
    *state = (MachineState)saved_state;
    return at;
}

/* ------------------------------------------------------------------------ */
/* Instances                                                                */
/* ------------------------------------------------------------------------ */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

static char *copy_string(const char *text)
{
    if (text == NULL) text = "";
    size_t n = strlen(text) + 1;
    char *copy = malloc(n);
    if (copy != NULL) memcpy(copy, text, n);
    return copy;
}

static void free_instance_memory(Instance *inst)
{
    for (size_t i = 0; i < inst->n_categories; i++) free(inst->categories[i]);
    free(inst->categories);
    free(inst->resources);
    free(inst->name);
    free(inst);
}

static int hex_digit(char c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* The local path of a file URI (file:///p, file:/p, file://localhost/p, percent-escapes decoded;
 * file:///C:/p is C:/p) or of a plain absolute path, some older hosts pass; NULL with why. */
static char *local_path(const char *location, char *problem, size_t size)
{
    const char *path;
    if (strncmp(location, "file://localhost/", 17) == 0) path = location + 16;
    else if (strncmp(location, "file:///", 8) == 0) path = location + 7;
    else if (strncmp(location, "file://", 7) == 0) {
        snprintf(problem, size, "fmuResourceLocation '%s' names another host; only local resources can be loaded",
                 location);
        return NULL;
    } else if (strncmp(location, "file:/", 6) == 0) path = location + 5;
    else if (location[0] == '/') path = location;
    else {
        snprintf(problem, size, "fmuResourceLocation '%s' is not a file URI (file:///...) of the unpacked FMU's "
                 "resources folder", location);
        return NULL;
    }
    if (((path[1] >= 'A' && path[1] <= 'Z') || (path[1] >= 'a' && path[1] <= 'z')) && path[2] == ':') path++;
    char *decoded = malloc(strlen(path) + 1), *out = decoded;
    if (decoded == NULL) {
        snprintf(problem, size, "out of memory");
        return NULL;
    }
    for (const char *p = path; *p; p++) {
        if (*p == '%') {
            int high = hex_digit(p[1]), low = high >= 0 ? hex_digit(p[2]) : -1;
            if (low < 0 || (high == 0 && low == 0)) {
                snprintf(problem, size, "fmuResourceLocation '%s' has a bad percent-escape", location);
                free(decoded);
                return NULL;
            }
            *out++ = (char)(high * 16 + low);
            p += 2;
        } else {
            *out++ = *p;
        }
    }
    *out = '\0';
    while (out - decoded > 1 && out[-1] == '/') *--out = '\0';
    return decoded;
}

static char *resources_folder(const char *location, char *problem, size_t size)
{
    if (location == NULL || location[0] == '\0') {
        if (!MODEL_NEEDS_RESOURCES) return copy_string("");
        snprintf(problem, size, "fmuResourceLocation is empty; this FMU loads its model from its resources folder");
        return NULL;
    }
    char *path = local_path(location, problem, size);
#if MODEL_NEEDS_RESOURCES
    if (path == NULL) return NULL;
    struct stat info;
    DIR *folder = stat(path, &info) == 0 && S_ISDIR(info.st_mode) ? opendir(path) : NULL;
    if (folder == NULL) {
        snprintf(problem, size, "fmuResourceLocation '%s' is not a readable folder (%s)", location, path);
        free(path);
        return NULL;
    }
    closedir(folder);
    return path;
#else
    return path != NULL ? path : copy_string(""); /* a location it cannot read costs a native model nothing */
#endif
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)visible;
    Instance *inst = calloc(1, sizeof *inst);
    if (inst == NULL) return NULL;
    inst->name = copy_string(instanceName);
    inst->logging_on = loggingOn;
    inst->state = STATE_INSTANTIATED;
    if (functions != NULL) {
        inst->logger = functions->logger;
        inst->environment = functions->componentEnvironment;
    }
    if (inst->name == NULL) {
        free_instance_memory(inst);
        return NULL;
    }
    char problem[1024];
    if (fmuType != fmi2CoSimulation) {
        layer_log(inst, fmi2Error, "fmi2Instantiate: fmuType %d is not fmi2CoSimulation; %s is a co-simulation FMU only",
                  (int)fmuType, MODEL_IDENTIFIER);
    } else if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {
        layer_log(inst, fmi2Error, "fmi2Instantiate: GUID '%s' is not this FMU's '%s': the modelDescription.xml the "
                  "host read belongs to another build", fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
    } else if ((inst->resources = resources_folder(fmuResourceLocation, problem, sizeof problem)) == NULL) {
        layer_log(inst, fmi2Error, "fmi2Instantiate: %s", problem);
    } else if (model_instantiate(inst, inst->resources, &inst->model) > 0) {
        return inst;
    }
    free_instance_memory(inst);
    return NULL;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *inst = c;
    if (inst == NULL) return;
    if (inst->model != NULL) model_free(inst->model);
    free_instance_memory(inst);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2SetDebugLogging", ANY_LIVE);
    if (nCategories > 0 && categories == NULL) return fail(inst, fmi2Error, "fmi2SetDebugLogging: NULL categories");
    char **copies = calloc(nCategories ? nCategories : 1, sizeof *copies);
    if (copies == NULL) return fail(inst, fmi2Error, "fmi2SetDebugLogging: out of memory");
    for (size_t i = 0; i < nCategories; i++) {
        copies[i] = copy_string(categories[i]);
        if (copies[i] == NULL) {
            for (size_t j = 0; j < i; j++) free(copies[j]);
            free(copies);
            return fail(inst, fmi2Error, "fmi2SetDebugLogging: out of memory");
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
    (void)toleranceDefined;
    (void)tolerance;
    REQUIRE(inst, "fmi2SetupExperiment", STATE_INSTANTIATED);
    if (!isfinite(startTime)) return fail(inst, fmi2Error, "fmi2SetupExperiment: startTime = %g is not finite", startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        return fail(inst, fmi2Error, "fmi2SetupExperiment: stopTime = %g is before startTime = %g", stopTime, startTime);
    fmi2Status status = model_status(inst, model_setup_experiment(inst->model, startTime));
    if (status == fmi2OK) inst->time = startTime;
    return status;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2EnterInitializationMode", STATE_INSTANTIATED);
    fmi2Status status = model_status(inst, model_enter_initialization(inst->model));
    if (status == fmi2OK) inst->state = STATE_INITIALIZATION_MODE;
    return status;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2ExitInitializationMode", STATE_INITIALIZATION_MODE);
    fmi2Status status = model_status(inst, model_exit_initialization(inst->model));
    if (status == fmi2OK) status = check_outputs(inst, "fmi2ExitInitializationMode");
    if (status == fmi2OK) inst->state = STATE_STEP_COMPLETE;
    return status;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2Terminate", STATE_STEP_COMPLETE | STATE_STEP_FAILED);
    inst->state = STATE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2Reset", ANY_LIVE);
    void *old = inst->model;
    inst->model = NULL;
    if (old != NULL) model_free(old);
    if (model_instantiate(inst, inst->resources, &inst->model) <= 0) {
        inst->model = NULL;
        return fail(inst, fmi2Fatal, "fmi2Reset: the model could not be created again");
    }
    inst->state = STATE_INSTANTIATED;
    inst->time = 0.0;
    return fmi2OK;
}

/* ------------------------------------------------------------------------ */
/* Getting and setting variables                                            */
/* ------------------------------------------------------------------------ */

#define GETTER(function, ctype, var_type, model_function)                                          \
    fmi2Status function(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, ctype value[]) \
    {                                                                                              \
        Instance *inst = c;                                                                        \
        REQUIRE(inst, #function, GETTABLE);                                                        \
        if (!check_references(inst, #function, vr, nvr, value, var_type)) return fmi2Error;        \
        return nvr == 0 ? fmi2OK : model_status(inst, model_function(inst->model, vr, nvr, value)); \
    }

GETTER(fmi2GetReal, fmi2Real, VAR_REAL, model_get_real)
GETTER(fmi2GetInteger, fmi2Integer, VAR_INTEGER, model_get_integer)
GETTER(fmi2GetBoolean, fmi2Boolean, VAR_BOOLEAN, model_get_boolean)
GETTER(fmi2GetString, fmi2String, VAR_STRING, model_get_string)

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2SetReal", SETTABLE);
    if (!check_references(inst, "fmi2SetReal", vr, nvr, value, VAR_REAL) || !check_settable(inst, "fmi2SetReal", vr, nvr)
        || !check_values(inst, "fmi2SetReal", vr, nvr, value, NULL)) return fmi2Error;
    return nvr == 0 ? fmi2OK : model_status(inst, model_set_real(inst->model, vr, nvr, value));
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2SetInteger", SETTABLE);
    if (!check_references(inst, "fmi2SetInteger", vr, nvr, value, VAR_INTEGER)
        || !check_settable(inst, "fmi2SetInteger", vr, nvr) || !check_values(inst, "fmi2SetInteger", vr, nvr, NULL, value))
        return fmi2Error;
    return nvr == 0 ? fmi2OK : model_status(inst, model_set_integer(inst->model, vr, nvr, value));
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2SetBoolean", SETTABLE);
    if (!check_references(inst, "fmi2SetBoolean", vr, nvr, value, VAR_BOOLEAN)
        || !check_settable(inst, "fmi2SetBoolean", vr, nvr)) return fmi2Error;
    return nvr == 0 ? fmi2OK : model_status(inst, model_set_boolean(inst->model, vr, nvr, value));
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2SetString", SETTABLE);
    if (!check_references(inst, "fmi2SetString", vr, nvr, value, VAR_STRING)
        || !check_settable(inst, "fmi2SetString", vr, nvr)) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        if (value[i] == NULL) return fail(inst, fmi2Error, "fmi2SetString: NULL string for value reference %u", vr[i]);
    }
    return nvr == 0 ? fmi2OK : model_status(inst, model_set_string(inst->model, vr, nvr, value));
}

/* ------------------------------------------------------------------------ */
/* FMU state                                                                */
/* ------------------------------------------------------------------------ */

static void free_saved(SavedState *saved)
{
    if (saved == NULL) return;
    free(saved->bytes);
    free(saved);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2GetFMUstate", ANY_LIVE);
    if (FMUstate == NULL) return fail(inst, fmi2Error, "fmi2GetFMUstate: NULL FMUstate pointer");
    fmi2Status status;
    SavedState *saved = save_state(inst, "fmi2GetFMUstate", &status);
    if (saved == NULL) return status;
    free_saved(*FMUstate); /* the standard lets a host pass a state to overwrite */
    *FMUstate = saved;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2SetFMUstate", ANY_LIVE);
    if (FMUstate == NULL) return fail(inst, fmi2Error, "fmi2SetFMUstate: NULL FMUstate");
    const SavedState *saved = FMUstate;
    MachineState state;
    double time;
    char problem[256];
    size_t payload = parse_header(saved->bytes, saved->size, &state, &time, problem, sizeof problem);
    if (payload == 0) return fail(inst, fmi2Error, "fmi2SetFMUstate: the state is refused: %s", problem);
    int result = model_load_state(inst->model, saved->bytes + payload, saved->size - payload);
    if (result <= 0) {
        layer_log(inst, fmi2Error, "fmi2SetFMUstate: the model refused the saved state");
        return model_status(inst, result);
    }
    inst->state = state;
    inst->time = time;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2FreeFMUstate", ANY_LIVE);
    if (FMUstate != NULL) {
        free_saved(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2SerializedFMUstateSize", ANY_LIVE);
    if (FMUstate == NULL || size == NULL) return fail(inst, fmi2Error, "fmi2SerializedFMUstateSize: NULL state or size");
    *size = ((const SavedState *)FMUstate)->size;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2SerializeFMUstate", ANY_LIVE);
    if (FMUstate == NULL || serializedState == NULL)
        return fail(inst, fmi2Error, "fmi2SerializeFMUstate: NULL state or buffer");
    const SavedState *saved = FMUstate;
    if (size < saved->size)
        return fail(inst, fmi2Error, "fmi2SerializeFMUstate: the state needs %zu bytes, the buffer has %zu",
                    saved->size, size);
    memcpy(serializedState, saved->bytes, saved->size);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2DeSerializeFMUstate", ANY_LIVE);
    if (FMUstate == NULL || (size > 0 && serializedState == NULL))
        return fail(inst, fmi2Error, "fmi2DeSerializeFMUstate: NULL buffer or FMUstate pointer");
    MachineState state;
    double time;
    char problem[256];
    if (parse_header((const unsigned char *)serializedState, size, &state, &time, problem, sizeof problem) == 0)
        return fail(inst, fmi2Error, "fmi2DeSerializeFMUstate: the buffer is refused: %s", problem);
    SavedState *saved = malloc(sizeof *saved);
    unsigned char *bytes = malloc(size);
    if (saved == NULL || bytes == NULL) {
        free(saved);
        free(bytes);
        return fail(inst, fmi2Error, "fmi2DeSerializeFMUstate: out of memory for %zu bytes", size);
    }
    memcpy(bytes, serializedState, size);
    saved->bytes = bytes;
    saved->size = size;
    free_saved(*FMUstate);
    *FMUstate = saved;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    Instance *inst = c;
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    REQUIRE(inst, "fmi2GetDirectionalDerivative", GETTABLE);
    return fail(inst, fmi2Error, "fmi2GetDirectionalDerivative is not supported (providesDirectionalDerivative is false)");
}

/* ------------------------------------------------------------------------ */
/* Co-simulation                                                            */
/* ------------------------------------------------------------------------ */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    Instance *inst = c;
    (void)vr; (void)nvr; (void)order; (void)value;
    REQUIRE(inst, "fmi2SetRealInputDerivatives", SETTABLE);
    return fail(inst, fmi2Error, "fmi2SetRealInputDerivatives is not supported (canInterpolateInputs is false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    Instance *inst = c;
    (void)vr; (void)nvr; (void)order; (void)value;
    REQUIRE(inst, "fmi2GetRealOutputDerivatives", GETTABLE);
    return fail(inst, fmi2Error, "fmi2GetRealOutputDerivatives is not supported (maxOutputDerivativeOrder is 0)");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Instance *inst = c;
    (void)noSetFMUStatePriorToCurrentPoint;
    REQUIRE(inst, "fmi2DoStep", STATE_STEP_COMPLETE);
    if (!(communicationStepSize > 0.0) || !isfinite(communicationStepSize))
        return fail(inst, fmi2Error, "fmi2DoStep: communicationStepSize = %g; allowed: (0, inf) s, finite",
                    communicationStepSize);
    /* The host's time and ours accumulate rounding differently: a nanosecond (relative for long
     * runs) is the same point. */
    double tolerance = 1e-9 * fmax(1.0, fabs(inst->time));
    if (!isfinite(currentCommunicationPoint) || fabs(currentCommunicationPoint - inst->time) > tolerance)
        return fail(inst, fmi2Error, "fmi2DoStep: currentCommunicationPoint = %.17g s is not the FMU's time %.17g s "
                    "(the end of the last step, or the time of the state set last)", currentCommunicationPoint,
                    inst->time);
    double end = currentCommunicationPoint + communicationStepSize;
    if (!isfinite(end)) return fail(inst, fmi2Error, "fmi2DoStep: the step ends at a time that is not finite");
    int result = model_do_step(inst->model, currentCommunicationPoint, communicationStepSize);
    if (result <= 0) {
        layer_log(inst, result < 0 ? fmi2Fatal : fmi2Error, "fmi2DoStep: the step from t = %.17g s failed",
                  currentCommunicationPoint);
        return model_status(inst, result);
    }
    inst->time = end;
    return check_outputs(inst, "fmi2DoStep");
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    Instance *inst = c;
    if (inst == NULL) return fmi2Error;
    return fail(inst, fmi2Error, "fmi2CancelStep is not allowed in state %s: fmi2DoStep never returns fmi2Pending",
                state_name(inst->state));
}

#define STATUS_STATES (STATE_STEP_COMPLETE | STATE_STEP_FAILED | STATE_TERMINATED)

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    Instance *inst = c;
    (void)s; (void)value;
    REQUIRE(inst, "fmi2GetStatus", STATUS_STATES);
    layer_log(inst, fmi2Discard, "fmi2GetStatus: no status is kept (fmi2DoStep never returns fmi2Pending)");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2GetRealStatus", STATUS_STATES);
    if (s == fmi2LastSuccessfulTime && value != NULL) {
        *value = inst->time;
        return fmi2OK;
    }
    layer_log(inst, fmi2Discard, "fmi2GetRealStatus: only fmi2LastSuccessfulTime is available");
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    Instance *inst = c;
    (void)s; (void)value;
    REQUIRE(inst, "fmi2GetIntegerStatus", STATUS_STATES);
    layer_log(inst, fmi2Discard, "fmi2GetIntegerStatus: no integer status exists");
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    Instance *inst = c;
    REQUIRE(inst, "fmi2GetBooleanStatus", STATUS_STATES);
    if (s == fmi2Terminated && value != NULL) {
        *value = fmi2False; /* the model never asks to end the simulation */
        return fmi2OK;
    }
    layer_log(inst, fmi2Discard, "fmi2GetBooleanStatus: only fmi2Terminated is available");
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    Instance *inst = c;
    (void)s; (void)value;
    REQUIRE(inst, "fmi2GetStringStatus", STATUS_STATES);
    layer_log(inst, fmi2Discard, "fmi2GetStringStatus: no string status exists");
    return fmi2Discard;
}
