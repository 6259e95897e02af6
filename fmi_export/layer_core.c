/*
 * servo-fmu's FMI layer, the part both FMI versions share (see layer_core.h). It protects the model
 * and the host from whatever a host hands the FMU:
 *
 *   - a function called outside the states its front allows returns an error naming the function
 *     and the state; an error moves the instance into the front's error state, a fatal failure into
 *     the fatal state, where only freeing the instance is left;
 *   - value references, types, causality and variability, declared ranges and finiteness are checked
 *     against the variable table from the modelDescription (model_info.h);
 *   - a step takes only a finite h > 0 at the FMU's own time, and every Real output is finite after
 *     the step, or the step fails naming the output and the parameters;
 *   - saved states are bytes in one versioned format: a header naming the model and its GUID (FMI
 *     3.0: instantiation token), the layer's state and time, then the back end's payload; anything
 *     else is refused on reading.
 *
 * Nothing here runs at library unload or process exit.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "layer_core.h"
#include "model_info.h"

#ifndef MODEL_NEEDS_RESOURCES
#define MODEL_NEEDS_RESOURCES 0 /* a native model loads no file: any resource location will do */
#endif
#if MODEL_NEEDS_RESOURCES
#include <dirent.h>
#include <sys/stat.h>
#endif

static int state_index(MachineState state)
{
    int index = 0;
    while (index < LAYER_N_STATES - 1 && !(state & (1u << index))) index++;
    return index;
}

const char *layer_state_name(const Instance *inst)
{
    const char *name = inst->flavour->state_names[state_index(inst->state)];
    return name != NULL ? name : "unknown";
}

/* ------------------------------------------------------------------------ */
/* Logging                                                                  */
/* ------------------------------------------------------------------------ */

static const char *const CATEGORY_NAMES[] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                             "logStatusFatal", "logAll"};

unsigned int layer_category_bit(const char *category)
{
    for (unsigned int i = 0; i < sizeof CATEGORY_NAMES / sizeof CATEGORY_NAMES[0]; i++) {
        if (strcmp(category, CATEGORY_NAMES[i]) == 0) return 1u << i;
    }
    return 0;
}

static const char *status_category(int status)
{
    switch (status) {
    case LAYER_WARNING: return "logStatusWarning";
    case LAYER_DISCARD: return "logStatusDiscard";
    case LAYER_ERROR: return "logStatusError";
    case LAYER_FATAL: return "logStatusFatal";
    default: return "logAll";
    }
}

static int category_enabled(const Instance *inst, const char *category)
{
    return (inst->enabled_categories & (layer_category_bit(category) | CATEGORY_ALL)) != 0;
}

/* FMI 2.0: warnings and worse always reach the host, OK messages only when debug logging is on for
 * their category. FMI 3.0: nothing reaches a host that turned the category off. */
static void vlog(const Instance *inst, int status, const char *format, va_list args)
{
    if (inst == NULL || inst->logger == NULL) return;
    const char *category = status_category(status);
    if ((status == LAYER_OK || inst->flavour->filter_every_status) && !category_enabled(inst, category)) return;
    va_list copy;
    va_copy(copy, args);
    int length = vsnprintf(NULL, 0, format, copy);
    va_end(copy);
    if (length < 0) return;
    char *text = malloc((size_t)length + 1);
    if (text == NULL) return;
    vsnprintf(text, (size_t)length + 1, format, args);
    inst->flavour->emit(inst, status, category, text);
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
int layer_fail(Instance *inst, int status, const char *format, ...)
{
    va_list args;
    va_start(args, format);
    vlog(inst, status, format, args);
    va_end(args);
    inst->state = status == LAYER_FATAL ? STATE_FATAL : inst->flavour->error_state;
    return status;
}

/* The status of a back-end call (1 ok, 0 error, -1 fatal); the back end has logged why. */
int layer_model_status(Instance *inst, int result)
{
    if (result > 0) return LAYER_OK;
    inst->state = result < 0 ? STATE_FATAL : inst->flavour->error_state;
    return result < 0 ? LAYER_FATAL : LAYER_ERROR;
}

int layer_allowed(Instance *inst, const char *function, unsigned int states)
{
    if (inst->state & states) return 1;
    if (inst->state == STATE_FATAL) {
        layer_log(inst, LAYER_ERROR, "%s: the instance had a fatal error; only %s is allowed", function,
                  inst->flavour->free_instance);
        return 0;
    }
    char list[256] = "";
    for (int s = 0; s < LAYER_N_STATES - 1; s++) {
        if (!(states & (1u << s)) || inst->flavour->state_names[s] == NULL) continue;
        if (list[0]) strcat(list, ", ");
        strcat(list, inst->flavour->state_names[s]);
    }
    layer_fail(inst, LAYER_ERROR, "%s is not allowed in state %s (allowed in: %s)", function, layer_state_name(inst),
               list);
    return 0;
}

/* ------------------------------------------------------------------------ */
/* Variables                                                                */
/* ------------------------------------------------------------------------ */

static const Variable *variable_of(unsigned int vr)
{
    for (size_t i = 0; i < MODEL_N_VARIABLES; i++) {
        if (MODEL_VARIABLES[i].vr == vr) return &MODEL_VARIABLES[i];
    }
    return NULL;
}

static int back_end_get(Instance *inst, VariableType type, const unsigned int vr[], size_t nvr, void *values)
{
    return model_get(inst->model, type, vr, nvr, values);
}

static int back_end_set(Instance *inst, VariableType type, const unsigned int vr[], size_t nvr, const void *values)
{
    return model_set(inst->model, type, vr, nvr, values);
}

static int check_references(Instance *inst, const char *function, const unsigned int vr[], size_t nvr,
                            const void *values, VariableType type)
{
    if (nvr > 0 && (vr == NULL || values == NULL)) {
        layer_fail(inst, LAYER_ERROR, "%s: NULL array for %zu value references", function, nvr);
        return 0;
    }
    for (size_t i = 0; i < nvr; i++) {
        const Variable *v = variable_of(vr[i]);
        if (v == NULL) {
            layer_fail(inst, LAYER_ERROR, "%s: no variable of %s has value reference %u", function, MODEL_IDENTIFIER,
                       vr[i]);
            return 0;
        }
        if (v->type != type) {
            layer_fail(inst, LAYER_ERROR, "%s: value reference %u is %s, a %s variable, not %s", function, vr[i],
                       v->name, inst->flavour->type_names[v->type], inst->flavour->type_names[type]);
            return 0;
        }
    }
    return 1;
}

/* What may be set in which state: inputs and parameters, fixed parameters only before the end of
 * initialisation (FMI 2.0 section 4.2.4; FMI 3.0, states Instantiated, Initialization Mode and Step
 * Mode). */
static int check_settable(Instance *inst, const char *function, const unsigned int vr[], size_t nvr)
{
    for (size_t i = 0; i < nvr; i++) {
        const Variable *v = variable_of(vr[i]);
        if (v->causality != CAUSALITY_INPUT && v->causality != CAUSALITY_PARAMETER) {
            layer_fail(inst, LAYER_ERROR, "%s: %s is %s and cannot be set", function, v->name,
                       v->causality == CAUSALITY_OUTPUT ? "an output" : "not an input or a parameter");
            return 0;
        }
        if (v->variability == VARIABILITY_CONSTANT) {
            layer_fail(inst, LAYER_ERROR, "%s: %s is a constant and cannot be set", function, v->name);
            return 0;
        }
        if (inst->state == STATE_STEP_COMPLETE && v->causality == CAUSALITY_PARAMETER
            && v->variability != VARIABILITY_TUNABLE) {
            layer_fail(inst, LAYER_ERROR, "%s: %s is a fixed parameter and cannot change after initialisation; "
                       "set it before %s", function, v->name, inst->flavour->exit_initialization);
            return 0;
        }
    }
    return 1;
}

static int check_values(Instance *inst, const char *function, const unsigned int vr[], size_t nvr,
                        const double real[], const int integer[])
{
    for (size_t i = 0; i < nvr; i++) {
        const Variable *v = variable_of(vr[i]);
        double x = real != NULL ? real[i] : (double)integer[i];
        char allowed_range[160];
        if (!isfinite(x)) {
            layer_range_text(v, allowed_range, sizeof allowed_range);
            layer_fail(inst, LAYER_ERROR, "%s: %s = %g is not finite; allowed: %s", function, v->name, x,
                       allowed_range);
            return 0;
        }
        if (!layer_in_range(v, x)) {
            layer_range_text(v, allowed_range, sizeof allowed_range);
            layer_fail(inst, LAYER_ERROR, "%s: %s = %g%s%s is out of range; allowed: %s", function, v->name, x,
                       v->unit[0] ? " " : "", v->unit, allowed_range);
            return 0;
        }
    }
    return 1;
}

/* Every Real output finite, or an error naming the first that is not and the parameters. All
 * outputs are read in one call: for the Python back end each call takes the interpreter lock. */
static int check_outputs(Instance *inst, const char *function)
{
    unsigned int vrs[MODEL_N_VARIABLES];
    double values[MODEL_N_VARIABLES];
    const Variable *outputs[MODEL_N_VARIABLES];
    size_t n = 0;
    for (size_t i = 0; i < MODEL_N_VARIABLES; i++) {
        const Variable *v = &MODEL_VARIABLES[i];
        if (v->type == VAR_REAL && v->causality == CAUSALITY_OUTPUT) {
            outputs[n] = v;
            vrs[n++] = v->vr;
        }
    }
    if (n == 0) return LAYER_OK;
    int result = back_end_get(inst, VAR_REAL, vrs, n, values);
    if (result <= 0) return layer_model_status(inst, result);
    for (size_t k = 0; k < n; k++) {
        if (isfinite(values[k])) continue;
        char parameters[1024] = "";
        size_t used = 0;
        for (size_t j = 0; j < MODEL_N_VARIABLES && used < sizeof parameters; j++) {
            const Variable *p = &MODEL_VARIABLES[j];
            double x;
            if (p->type != VAR_REAL || p->causality != CAUSALITY_PARAMETER
                || back_end_get(inst, VAR_REAL, &p->vr, 1, &x) <= 0) continue;
            int written = snprintf(parameters + used, sizeof parameters - used, "%s%s = %g%s%s", used ? ", " : "",
                                   p->name, x, p->unit[0] ? " " : "", p->unit);
            if (written > 0) used += (size_t)written;
        }
        return layer_fail(inst, LAYER_ERROR,
                          "%s: output %s = %g at t = %.17g is not finite; it came from the parameters %s", function,
                          outputs[k]->name, values[k], inst->time, parameters[0] ? parameters : "(none)");
    }
    return LAYER_OK;
}

static int names_independent(const unsigned int vr[], size_t nvr)
{
    for (size_t i = 0; i < nvr; i++) {
        if (variable_of(vr[i])->causality == CAUSALITY_INDEPENDENT) return 1;
    }
    return 0;
}

/* The independent variable (the time FMI 3.0 declares) is the layer's to answer, not the model's. */
static int get_reals_and_time(Instance *inst, const unsigned int vr[], size_t nvr, double values[])
{
    for (size_t i = 0; i < nvr; i++) {
        if (variable_of(vr[i])->causality == CAUSALITY_INDEPENDENT) {
            values[i] = inst->time;
            continue;
        }
        int result = back_end_get(inst, VAR_REAL, &vr[i], 1, &values[i]);
        if (result <= 0) return layer_model_status(inst, result);
    }
    return LAYER_OK;
}

int layer_get_values(Instance *inst, const char *function, VariableType type, const unsigned int vr[], size_t nvr,
                     void *values)
{
    if (!check_references(inst, function, vr, nvr, values, type)) return LAYER_ERROR;
    if (nvr == 0) return LAYER_OK;
    if (type == VAR_REAL && names_independent(vr, nvr)) return get_reals_and_time(inst, vr, nvr, values);
    return layer_model_status(inst, back_end_get(inst, type, vr, nvr, values));
}

int layer_check_start_values(Instance *inst, const char *function, const unsigned int vr[], size_t nvr)
{
    for (size_t i = 0; vr != NULL && i < nvr; i++) {
        const Variable *v = variable_of(vr[i]);
        if (v != NULL && v->causality != CAUSALITY_INPUT && v->causality != CAUSALITY_PARAMETER) {
            layer_fail(inst, LAYER_ERROR, "%s: %s has no start value to read in state %s; it is calculated from "
                       "initialisation on (inputs and parameters can be read before)", function, v->name,
                       layer_state_name(inst));
            return 0;
        }
    }
    return 1; /* unknown references are check_references' to report */
}

int layer_set_values(Instance *inst, const char *function, VariableType type, const unsigned int vr[], size_t nvr,
                     const void *values)
{
    if (!check_references(inst, function, vr, nvr, values, type) || !check_settable(inst, function, vr, nvr)
        || (type == VAR_REAL && !check_values(inst, function, vr, nvr, values, NULL))
        || (type == VAR_INTEGER && !check_values(inst, function, vr, nvr, NULL, values))) return LAYER_ERROR;
    if (type == VAR_STRING) {
        for (size_t i = 0; i < nvr; i++) {
            if (((const char *const *)values)[i] == NULL)
                return layer_fail(inst, LAYER_ERROR, "%s: NULL string for value reference %u", function, vr[i]);
        }
    }
    if (nvr == 0) return LAYER_OK;
    return layer_model_status(inst, back_end_set(inst, type, vr, nvr, values));
}

/* ------------------------------------------------------------------------ */
/* Initialisation and stepping                                              */
/* ------------------------------------------------------------------------ */

int layer_setup_experiment(Instance *inst, const char *function, double start_time, int stop_time_defined,
                           double stop_time)
{
    if (!isfinite(start_time))
        return layer_fail(inst, LAYER_ERROR, "%s: startTime = %g is not finite", function, start_time);
    if (stop_time_defined && !(stop_time >= start_time))
        return layer_fail(inst, LAYER_ERROR, "%s: stopTime = %g is before startTime = %g", function, stop_time,
                          start_time);
    int status = layer_model_status(inst, model_setup_experiment(inst->model, start_time));
    if (status == LAYER_OK) {
        inst->time = start_time;
        inst->stop_time_defined = stop_time_defined;
        inst->stop_time = stop_time;
    }
    return status;
}

int layer_enter_initialization(Instance *inst)
{
    int status = layer_model_status(inst, model_enter_initialization(inst->model));
    if (status == LAYER_OK) inst->state = STATE_INITIALIZATION_MODE;
    return status;
}

int layer_exit_initialization(Instance *inst, const char *function)
{
    int status = layer_model_status(inst, model_exit_initialization(inst->model));
    if (status == LAYER_OK) status = check_outputs(inst, function);
    if (status == LAYER_OK) inst->state = STATE_STEP_COMPLETE;
    return status;
}

/* The host's time and ours accumulate rounding differently: a nanosecond (relative for long runs) is
 * the same point. */
static double time_tolerance(double time) { return 1e-9 * fmax(1.0, fabs(time)); }

int layer_do_step(Instance *inst, const char *function, double current_communication_point, double step_size)
{
    if (!(step_size > 0.0) || !isfinite(step_size))
        return layer_fail(inst, LAYER_ERROR, "%s: communicationStepSize = %g; allowed: (0, inf) s, finite", function,
                          step_size);
    if (!isfinite(current_communication_point)
        || fabs(current_communication_point - inst->time) > time_tolerance(inst->time))
        return layer_fail(inst, LAYER_ERROR, "%s: currentCommunicationPoint = %.17g s is not the FMU's time %.17g s "
                          "(the end of the last step, or the time of the state set last)", function,
                          current_communication_point, inst->time);
    double end = current_communication_point + step_size;
    if (!isfinite(end))
        return layer_fail(inst, LAYER_ERROR, "%s: the step ends at a time that is not finite", function);
    if (inst->flavour->refuses_steps_past_stop_time && inst->stop_time_defined
        && end > inst->stop_time + time_tolerance(inst->stop_time))
        return layer_fail(inst, LAYER_ERROR, "%s: the step would end at %.17g s, past the stopTime %.17g s the host "
                          "announced", function, end, inst->stop_time);
    int result = model_do_step(inst->model, current_communication_point, step_size);
    if (result <= 0) {
        layer_log(inst, result < 0 ? LAYER_FATAL : LAYER_ERROR, "%s: the step from t = %.17g s failed", function,
                  current_communication_point);
        return layer_model_status(inst, result);
    }
    inst->time = end;
    return check_outputs(inst, function);
}

/* ------------------------------------------------------------------------ */
/* Saved states                                                             */
/* ------------------------------------------------------------------------ */

static const unsigned char STATE_MAGIC[8] = {'S', 'R', 'V', 'O', 'F', 'M', 'U', 0};
#define STATE_FORMAT_VERSION 2u

static int append_text(StateBuffer *buffer, const char *text)
{
    return state_put_u64(buffer, strlen(text)) && state_append(buffer, text, strlen(text));
}

static uint64_t read_u64(const unsigned char *bytes)
{
    StateReader reader = {bytes, 8, 0, 0};
    return state_read_u64(&reader);
}

/* FNV-1a over a saved state's bytes, its own 8 bytes at sum_at taken as zero: any change of one byte
 * changes it, so an altered buffer is told from a saved one. */
static uint64_t checksum(const unsigned char *bytes, size_t size, size_t sum_at)
{
    uint64_t hash = 14695981039346656037ull;
    for (size_t i = 0; i < size; i++) hash = (hash ^ (i - sum_at < 8 ? 0 : bytes[i])) * 1099511628211ull;
    return hash;
}

/* The state is the instance's until the host frees it, or the instance ends. */
static SavedState *new_saved_state(Instance *inst, unsigned char *bytes, size_t size)
{
    SavedState *saved = malloc(sizeof *saved);
    if (saved == NULL) return NULL;
    saved->bytes = bytes;
    saved->size = size;
    saved->owner = inst;
    saved->previous = NULL;
    saved->next = inst->states;
    if (inst->states != NULL) inst->states->previous = saved;
    inst->states = saved;
    return saved;
}

static void free_saved_state(SavedState *saved)
{
    if (saved->previous != NULL) saved->previous->next = saved->next;
    else saved->owner->states = saved->next;
    if (saved->next != NULL) saved->next->previous = saved->previous;
    free(saved->bytes);
    free(saved);
}

static SavedState *save_state(Instance *inst, const char *function, int *status)
{
    StateBuffer buffer = {NULL, 0, 0};
    uint64_t time_bits;
    memcpy(&time_bits, &inst->time, sizeof time_bits);
    size_t header_size;
    int ok = state_append(&buffer, STATE_MAGIC, sizeof STATE_MAGIC) && state_put_u64(&buffer, STATE_FORMAT_VERSION)
             && append_text(&buffer, MODEL_IDENTIFIER) && append_text(&buffer, MODEL_GUID)
             && state_put_u64(&buffer, (uint64_t)inst->state) && state_put_u64(&buffer, time_bits)
             && state_put_u64(&buffer, 0) && state_put_u64(&buffer, 0); /* payload size and checksum, below */
    header_size = buffer.size;
    int result = ok ? model_save_state(inst->model, &buffer) : 1;
    SavedState *saved = ok && result > 0 ? new_saved_state(inst, buffer.data, buffer.size) : NULL;
    if (saved == NULL) {
        free(buffer.data);
        if (result <= 0) {
            layer_log(inst, result < 0 ? LAYER_FATAL : LAYER_ERROR, "%s: the model's state could not be saved",
                      function);
            *status = layer_model_status(inst, result);
        } else {
            *status = layer_fail(inst, LAYER_ERROR, "%s: out of memory", function);
        }
        return NULL;
    }
    uint64_t payload = buffer.size - header_size;
    for (int i = 0; i < 8; i++) buffer.data[header_size - 16 + i] = (unsigned char)(payload >> (8 * i));
    uint64_t sum = checksum(buffer.data, buffer.size, header_size - 8);
    for (int i = 0; i < 8; i++) buffer.data[header_size - 8 + i] = (unsigned char)(sum >> (8 * i));
    *status = LAYER_OK;
    return saved;
}

/* Where the payload starts in a serialised state, or 0 with why in problem. */
static size_t parse_header(const Instance *inst, const unsigned char *bytes, size_t size, MachineState *state,
                           double *time, char *problem, size_t problem_size)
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
    NEED(32, "layer state");
    uint64_t saved_state = read_u64(bytes + at);
    uint64_t time_bits = read_u64(bytes + at + 8);
    uint64_t payload = read_u64(bytes + at + 16);
    uint64_t saved_sum = read_u64(bytes + at + 24);
    at += 32;
    if (payload != size - at) {
        snprintf(problem, problem_size, "it declares %llu bytes of model state but carries %zu",
                 (unsigned long long)payload, size - at);
        return 0;
    }
    if (checksum(bytes, size, at - 8) != saved_sum) {
        snprintf(problem, problem_size, "it was altered (its checksum does not match its bytes)");
        return 0;
    }
    if (saved_state == 0 || (saved_state & (saved_state - 1)) != 0
        || !(saved_state & inst->flavour->restorable_states)) {
        snprintf(problem, problem_size, "its instance state %llu is not a valid one", (unsigned long long)saved_state);
        return 0;
    }
    memcpy(time, &time_bits, sizeof *time);
    if (!isfinite(*time)) {
        snprintf(problem, problem_size, "its time is not finite");
        return 0;
    }
#undef NEED
    *state = (MachineState)saved_state;
    return at;
}

void layer_free_fmu_state(void **fmu_state)
{
    if (fmu_state == NULL || *fmu_state == NULL) return;
    free_saved_state(*fmu_state);
    *fmu_state = NULL;
}

int layer_get_fmu_state(Instance *inst, const char *function, void **fmu_state)
{
    if (fmu_state == NULL) return layer_fail(inst, LAYER_ERROR, "%s: NULL FMUstate pointer", function);
    int status;
    SavedState *saved = save_state(inst, function, &status);
    if (saved == NULL) return status;
    layer_free_fmu_state(fmu_state); /* the standard lets a host pass a state to overwrite */
    *fmu_state = saved;
    return LAYER_OK;
}

int layer_set_fmu_state(Instance *inst, const char *function, const void *fmu_state)
{
    if (fmu_state == NULL) return layer_fail(inst, LAYER_ERROR, "%s: NULL FMUstate", function);
    const SavedState *saved = fmu_state;
    MachineState state;
    double time;
    char problem[256];
    size_t payload = parse_header(inst, saved->bytes, saved->size, &state, &time, problem, sizeof problem);
    if (payload == 0) return layer_fail(inst, LAYER_ERROR, "%s: the state is refused: %s", function, problem);
    int result = model_load_state(inst->model, saved->bytes + payload, saved->size - payload, time);
    if (result <= 0) {
        layer_log(inst, LAYER_ERROR, "%s: the model refused the saved state", function);
        return layer_model_status(inst, result);
    }
    inst->state = state;
    inst->time = time;
    return LAYER_OK;
}

int layer_serialized_size(Instance *inst, const char *function, const void *fmu_state, size_t *size)
{
    if (fmu_state == NULL || size == NULL) return layer_fail(inst, LAYER_ERROR, "%s: NULL state or size", function);
    *size = ((const SavedState *)fmu_state)->size;
    return LAYER_OK;
}

int layer_serialize(Instance *inst, const char *function, const void *fmu_state, unsigned char bytes[], size_t size)
{
    if (fmu_state == NULL || bytes == NULL) return layer_fail(inst, LAYER_ERROR, "%s: NULL state or buffer", function);
    const SavedState *saved = fmu_state;
    if (size < saved->size)
        return layer_fail(inst, LAYER_ERROR, "%s: the state needs %zu bytes, the buffer has %zu", function, saved->size,
                          size);
    memcpy(bytes, saved->bytes, saved->size);
    return LAYER_OK;
}

int layer_deserialize(Instance *inst, const char *function, const unsigned char bytes[], size_t size,
                      void **fmu_state)
{
    if (fmu_state == NULL || (size > 0 && bytes == NULL))
        return layer_fail(inst, LAYER_ERROR, "%s: NULL buffer or FMUstate pointer", function);
    MachineState state;
    double time;
    char problem[256];
    if (parse_header(inst, bytes, size, &state, &time, problem, sizeof problem) == 0)
        return layer_fail(inst, LAYER_ERROR, "%s: the buffer is refused: %s", function, problem);
    unsigned char *copy = malloc(size);
    SavedState *saved = copy != NULL ? new_saved_state(inst, copy, size) : NULL;
    if (saved == NULL) {
        free(copy);
        return layer_fail(inst, LAYER_ERROR, "%s: out of memory for %zu bytes", function, size);
    }
    memcpy(copy, bytes, size);
    layer_free_fmu_state(fmu_state);
    *fmu_state = saved;
    return LAYER_OK;
}

/* ------------------------------------------------------------------------ */
/* Instances                                                                */
/* ------------------------------------------------------------------------ */

static char *copy_string(const char *text)
{
    if (text == NULL) text = "";
    size_t n = strlen(text) + 1;
    char *copy = malloc(n);
    if (copy != NULL) memcpy(copy, text, n);
    return copy;
}

Instance *layer_new_instance(const Flavour *flavour, const char *name, void (*logger)(void), void *environment,
                             int logging_on)
{
    Instance *inst = calloc(1, sizeof *inst);
    if (inst == NULL) return NULL;
    inst->flavour = flavour;
    inst->name = copy_string(name);
    inst->logger = logger;
    inst->environment = environment;
    inst->enabled_categories = logging_on ? ALL_CATEGORIES : 0;
    inst->state = STATE_INSTANTIATED;
    if (inst->name == NULL) {
        free(inst);
        return NULL;
    }
    return inst;
}

void layer_free_instance(Instance *inst)
{
    if (inst == NULL) return;
    while (inst->states != NULL) free_saved_state(inst->states);
    if (inst->model != NULL) model_free(inst->model);
    free(inst->resources);
    free(inst->name);
    free(inst);
}

int layer_reset(Instance *inst, const char *function)
{
    void *old = inst->model;
    inst->model = NULL;
    if (old != NULL) model_free(old);
    if (model_instantiate(inst, inst->resources, &inst->model) <= 0) {
        inst->model = NULL;
        return layer_fail(inst, LAYER_FATAL, "%s: the model could not be created again", function);
    }
    inst->state = STATE_INSTANTIATED;
    inst->time = 0.0;
    inst->stop_time_defined = 0;
    return LAYER_OK;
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

/* path (owned, may be NULL when the location could not be read), checked as the resources folder
 * the host named by argument = location. */
static char *checked_folder(char *path, const char *argument, const char *location, char *problem, size_t size)
{
#if MODEL_NEEDS_RESOURCES
    if (path == NULL) return NULL;
    struct stat info;
    DIR *folder = stat(path, &info) == 0 && S_ISDIR(info.st_mode) ? opendir(path) : NULL;
    if (folder == NULL) {
        snprintf(problem, size, "%s '%s' is not a readable folder (%s)", argument, location, path);
        free(path);
        return NULL;
    }
    closedir(folder);
    return path;
#else
    (void)argument;
    (void)location;
    (void)problem;
    (void)size;
    return path != NULL ? path : copy_string(""); /* a location it cannot read costs a native model nothing */
#endif
}

char *layer_resources_from_uri(const char *location, char *problem, size_t size)
{
    if (location == NULL || location[0] == '\0') {
        if (!MODEL_NEEDS_RESOURCES) return copy_string("");
        snprintf(problem, size, "fmuResourceLocation is empty; this FMU loads its model from its resources folder");
        return NULL;
    }
    return checked_folder(local_path(location, problem, size), "fmuResourceLocation", location, problem, size);
}

char *layer_resources_from_path(const char *path, char *problem, size_t size)
{
    if (path == NULL || path[0] == '\0') {
        if (!MODEL_NEEDS_RESOURCES) return copy_string("");
        snprintf(problem, size, "resourcePath is NULL; this FMU loads its model from its resources folder");
        return NULL;
    }
    char *copy = copy_string(path);
    if (copy == NULL) {
        snprintf(problem, size, "out of memory");
        return NULL;
    }
    size_t length = strlen(copy); /* the standard's trailing separator, as local_path leaves none */
    while (length > 1 && (copy[length - 1] == '/' || copy[length - 1] == '\\')) copy[--length] = '\0';
    return checked_folder(copy, "resourcePath", path, problem, size);
}
