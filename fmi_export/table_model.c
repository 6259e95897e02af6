/*
 * servo-fmu's FMI layer: the back end (fmu_layer.h) of every native model, over the tables of its
 * model_info.h and its physics (table_model.h). The layer above has checked each call against the
 * FMI state machine, the value references and types, what may be set and the declared ranges; this
 * back end keeps the values, derives the model again when a parameter changes, computes the outputs
 * before they are read, and saves and restores the model.
 *
 * Saved state (after the layer's header): the payload fmu_glue.py describes, the same for both
 * flavours. u64 flags (bit 0: derived, its internal state follows; bit 1: in initialisation;
 * bit 2: initialised), f64 start time, each input and parameter in MODEL_VARIABLES' order (Real
 * f64, Integer and Boolean i64), then, when derived, each part of ModelState in MODEL_STATE's order:
 * u64 count, count values (f64, an index i64). A restore checks every value (finite, in its
 * declared range, arrays of the length the saved parameters give, indices inside their arrays),
 * derives a new model from the saved parameters, writes the state into it and computes its
 * outputs (every Real output finite) before it replaces the model; on any refusal the model is as
 * it was.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "model_info.h"

enum { FLAG_DERIVED = 1, FLAG_INITIALISING = 2, FLAG_INITIALISED = 4 };

/* a variable, not the macro: loops over no state then compile without "always false" warnings */
static const size_t N_STATE = MODEL_N_STATE;

static void *variable_value(Model *m, size_t i) { return (char *)&m->v + MODEL_SLOTS[i].offset; }

static size_t index_of(unsigned int vr)
{
    size_t i;
    if (vr < MODEL_N_VARIABLES && MODEL_VARIABLES[vr].vr == vr)
        return vr; /* the build numbers the variables in order */
    for (i = 0; i < MODEL_N_VARIABLES && MODEL_VARIABLES[i].vr != vr; i++)
        ;
    return i; /* the layer has checked that it exists */
}

static int is_saved(const Variable *v) { return v->causality == CAUSALITY_INPUT || v->causality == CAUSALITY_PARAMETER; }

/* --- memory ----------------------------------------------------------------------------------- */

void *model_memory(Model *m, size_t bytes)
{
    void *block;
    if (m->memory_count == m->memory_capacity) {
        size_t capacity = m->memory_capacity ? 2 * m->memory_capacity : 8;
        void **list = realloc(m->memory, capacity * sizeof *list);
        if (list == NULL) {
            layer_log(m->instance, 3, "%s: out of memory", MODEL_IDENTIFIER);
            return NULL;
        }
        m->memory = list;
        m->memory_capacity = capacity;
    }
    block = calloc(1, bytes ? bytes : 1);
    if (block == NULL) {
        layer_log(m->instance, 3, "%s: out of memory for %zu bytes", MODEL_IDENTIFIER, bytes);
        return NULL;
    }
    m->memory[m->memory_count++] = block;
    return block;
}

static void release_memory(Model *m)
{
    while (m->memory_count > 0)
        free(m->memory[--m->memory_count]);
    m->derived = NULL;
}

/* --- the internal state ---------------------------------------------------------------------- */

static size_t state_length(const Model *m, const StateSlot *part)
{
    if (part->sized_by < 0)
        return part->length;
    return (size_t)*(const int *)((const char *)&m->v + MODEL_SLOTS[part->sized_by].offset);
}

static double *state_doubles(Model *m, const StateSlot *part)
{
    char *at = (char *)&m->s + part->offset;
    return part->sized_by < 0 ? (double *)at : *(double **)at;
}

static int *state_index(Model *m, const StateSlot *part) { return (int *)((char *)&m->s + part->offset); }

/* --- deriving and the outputs ----------------------------------------------------------------- */

static int derive(Model *m)
{
    size_t i;
    release_memory(m);
    memset(&m->s, 0, sizeof m->s);
    m->derived_current = m->outputs_current = 0;
    for (i = 0; i < N_STATE; i++) {
        const StateSlot *part = &MODEL_STATE[i];
        size_t length = state_length(m, part);
        double *values;
        if (part->sized_by < 0)
            continue;
        if (length > SIZE_MAX / sizeof *values || (values = model_memory(m, length * sizeof *values)) == NULL)
            return 0;
        *(double **)((char *)&m->s + part->offset) = values;
    }
    if (!model_derive(m))
        return 0;
    m->derived_current = 1;
    return 1;
}

static int current_outputs(Model *m)
{
    if (!m->derived_current && !derive(m))
        return 0;
    if (!m->outputs_current) {
        if (!model_outputs(m, m->time))
            return 0;
        m->outputs_current = 1;
    }
    return 1;
}

/* --- the back end ----------------------------------------------------------------------------- */

int model_instantiate(Instance *instance, const char *resources, void **model)
{
    Model *m = calloc(1, sizeof *m);
    size_t i;
    (void)resources;
    if (m == NULL) {
        layer_log(instance, 3, "%s: out of memory", MODEL_IDENTIFIER);
        return 0;
    }
    m->instance = instance;
    for (i = 0; i < MODEL_N_VARIABLES; i++) {
        if (MODEL_VARIABLES[i].causality == CAUSALITY_INDEPENDENT)
            continue;
        if (MODEL_VARIABLES[i].type == VAR_REAL)
            *(double *)variable_value(m, i) = MODEL_SLOTS[i].start;
        else
            *(int *)variable_value(m, i) = (int)MODEL_SLOTS[i].start;
    }
    *model = m;
    return 1;
}

static void free_model(Model *m)
{
    release_memory(m);
    free(m->memory);
    free(m);
}

void model_free(void *model) { free_model(model); }

int model_setup_experiment(void *model, double start_time)
{
    Model *m = model;
    m->start_time = m->time = start_time;
    m->outputs_current = 0;
    return 1;
}

int model_enter_initialization(void *model)
{
    Model *m = model;
    m->phase = PHASE_INITIALISING;
    return derive(m);
}

int model_exit_initialization(void *model)
{
    Model *m = model;
    int result = current_outputs(m);
    m->phase = PHASE_RUNNING;
    return result;
}

static int get_values(Model *m, const unsigned int vr[], size_t nvr, double *real, int *whole)
{
    size_t i;
    for (i = 0; i < nvr; i++) {
        size_t k = index_of(vr[i]);
        if (MODEL_VARIABLES[k].causality == CAUSALITY_OUTPUT && !current_outputs(m))
            return 0;
        if (real != NULL)
            real[i] = *(const double *)variable_value(m, k);
        else
            whole[i] = *(const int *)variable_value(m, k);
    }
    return 1;
}

/* A parameter set during initialisation derives the model again at once, so that what it implies
 * is refused by the call that set it (as the Python twin's setter refuses it). */
static int set_values(Model *m, const unsigned int vr[], size_t nvr, const double *real, const int *whole,
                      int boolean)
{
    size_t i;
    int parameter = 0;
    for (i = 0; i < nvr; i++) {
        size_t k = index_of(vr[i]);
        if (real != NULL)
            *(double *)variable_value(m, k) = real[i];
        else
            *(int *)variable_value(m, k) = boolean ? whole[i] != 0 : whole[i];
        parameter |= MODEL_VARIABLES[k].causality == CAUSALITY_PARAMETER;
    }
    m->outputs_current = 0;
    return parameter && m->phase == PHASE_INITIALISING ? derive(m) : 1;
}

int model_get(void *model, VariableType type, const unsigned int vr[], size_t nvr, void *values)
{
    return type == VAR_REAL ? get_values(model, vr, nvr, values, NULL) : get_values(model, vr, nvr, NULL, values);
}

int model_set(void *model, VariableType type, const unsigned int vr[], size_t nvr, const void *values)
{
    return type == VAR_REAL ? set_values(model, vr, nvr, values, NULL, 0)
                            : set_values(model, vr, nvr, NULL, values, type == VAR_BOOLEAN);
}

int model_do_step(void *model, double time, double h)
{
    Model *m = model;
    if ((!m->derived_current && !derive(m)) || !model_step(m, time, h))
        return 0;
    m->time = time + h;
    m->outputs_current = 0;
    return current_outputs(m);
}

/* --- saved state ------------------------------------------------------------------------------ */

int model_save_state(void *model, StateBuffer *buffer)
{
    Model *m = model;
    uint64_t flags = (m->derived_current ? FLAG_DERIVED : 0) | (m->phase == PHASE_INITIALISING ? FLAG_INITIALISING : 0)
                     | (m->phase == PHASE_RUNNING ? FLAG_INITIALISED : 0);
    size_t i;
    int ok = state_put_u64(buffer, flags) && state_put_double(buffer, m->start_time);
    for (i = 0; ok && i < MODEL_N_VARIABLES; i++) {
        if (!is_saved(&MODEL_VARIABLES[i]))
            continue;
        ok = MODEL_VARIABLES[i].type == VAR_REAL ? state_put_double(buffer, *(double *)variable_value(m, i))
                                                 : state_put_u64(buffer, (uint64_t)(int64_t)*(int *)variable_value(m, i));
    }
    for (i = 0; ok && m->derived_current && i < N_STATE; i++) {
        const StateSlot *part = &MODEL_STATE[i];
        size_t length = state_length(m, part), k;
        ok = state_put_u64(buffer, length);
        for (k = 0; ok && k < length; k++)
            ok = part->is_index ? state_put_u64(buffer, (uint64_t)(int64_t)*state_index(m, part))
                                : state_put_double(buffer, state_doubles(m, part)[k]);
    }
    if (!ok)
        layer_log(m->instance, 3, "%s: out of memory saving the state", MODEL_IDENTIFIER);
    return ok;
}

/* The saved inputs and parameters into m, each checked as the layer checks a value a host sets. */
static int read_variables(Model *m, StateReader *reader)
{
    size_t i;
    char allowed[160];
    for (i = 0; i < MODEL_N_VARIABLES; i++) {
        const Variable *v = &MODEL_VARIABLES[i];
        double x;
        if (!is_saved(v))
            continue;
        if (v->type == VAR_REAL) {
            x = state_read_double(reader);
        } else {
            int64_t whole = (int64_t)state_read_u64(reader);
            if (v->type == VAR_BOOLEAN ? whole != 0 && whole != 1 : whole < INT32_MIN || whole > INT32_MAX) {
                layer_log(m->instance, 3, "%s state: %s = %lld is not %s", MODEL_IDENTIFIER, v->name, (long long)whole,
                          v->type == VAR_BOOLEAN ? "a Boolean (0 or 1)" : "a 32-bit integer");
                return 0;
            }
            x = (double)whole;
        }
        if (reader->ended)
            break;
        if (!isfinite(x) || !layer_in_range(v, x)) { /* the words of the layer's and the Python model's checks */
            layer_range_text(v, allowed, sizeof allowed);
            if (isfinite(x))
                layer_log(m->instance, 3, "%s state: %s = %g%s%s is out of range; allowed: %s", MODEL_IDENTIFIER,
                          v->name, x, v->unit[0] ? " " : "", v->unit, allowed);
            else
                layer_log(m->instance, 3, "%s state: %s = %g is not finite; allowed: %s", MODEL_IDENTIFIER, v->name,
                          x, allowed);
            return 0;
        }
        if (v->type == VAR_REAL)
            *(double *)variable_value(m, i) = x;
        else
            *(int *)variable_value(m, i) = (int)x;
    }
    return 1;
}

/* The saved internal state into m, derived from the saved parameters. */
static int read_state(Model *m, StateReader *reader)
{
    size_t i;
    for (i = 0; i < N_STATE && !reader->ended; i++) {
        const StateSlot *part = &MODEL_STATE[i];
        size_t length = state_length(m, part), k;
        uint64_t count = state_read_u64(reader);
        if (reader->ended)
            break;
        if (count != length) {
            layer_log(m->instance, 3, "%s state: %s has %llu values; the saved parameters make it %zu",
                      MODEL_IDENTIFIER, part->name, (unsigned long long)count, length);
            return 0;
        }
        if (reader->size - reader->position < 8 * (uint64_t)length) {
            reader->ended = 1;
            break;
        }
        for (k = 0; k < length; k++) {
            if (part->is_index) {
                int64_t index = (int64_t)state_read_u64(reader);
                size_t bound = state_length(m, &MODEL_STATE[part->index_of]);
                if (index < 0 || (uint64_t)index >= bound) {
                    layer_log(m->instance, 3, "%s state: %s = %lld is outside [0, %zu), the indices of %s",
                              MODEL_IDENTIFIER, part->name, (long long)index, bound, MODEL_STATE[part->index_of].name);
                    return 0;
                }
                *state_index(m, part) = (int)index;
            } else {
                double x = state_read_double(reader);
                if (!isfinite(x)) {
                    layer_log(m->instance, 3, "%s state: %s[%zu] = %g is not finite", MODEL_IDENTIFIER, part->name, k,
                              x);
                    return 0;
                }
                state_doubles(m, part)[k] = x;
            }
        }
    }
    return 1;
}

/* Every Real output of m finite, or 0 naming the first that is not. */
static int finite_outputs(Model *m)
{
    size_t i;
    for (i = 0; i < MODEL_N_VARIABLES; i++) {
        const Variable *v = &MODEL_VARIABLES[i];
        if (v->type == VAR_REAL && v->causality == CAUSALITY_OUTPUT && !isfinite(*(double *)variable_value(m, i))) {
            layer_log(m->instance, 3, "%s state: it gives the output %s = %g", MODEL_IDENTIFIER, v->name,
                      *(double *)variable_value(m, i));
            return 0;
        }
    }
    return 1;
}

static int ended(const Model *m, const StateReader *reader)
{
    layer_log(m->instance, 3, "%s state: its %zu bytes end before its last value", MODEL_IDENTIFIER, reader->size);
    return 0;
}

static int restore(Model *m, StateReader *reader, double time)
{
    uint64_t flags = state_read_u64(reader);
    m->start_time = state_read_double(reader);
    if (reader->ended)
        return ended(m, reader);
    if ((flags & ~(uint64_t)(FLAG_DERIVED | FLAG_INITIALISING | FLAG_INITIALISED)) != 0
        || ((flags & FLAG_INITIALISING) && (flags & FLAG_INITIALISED))) {
        layer_log(m->instance, 3, "%s state: flags %#llx are not a saved state's", MODEL_IDENTIFIER,
                  (unsigned long long)flags);
        return 0;
    }
    if (!isfinite(m->start_time)) {
        layer_log(m->instance, 3, "%s state: its start time is not finite", MODEL_IDENTIFIER);
        return 0;
    }
    m->phase = flags & FLAG_INITIALISING ? PHASE_INITIALISING : flags & FLAG_INITIALISED ? PHASE_RUNNING
                                                                                          : PHASE_INSTANTIATED;
    m->time = time;
    if (!read_variables(m, reader))
        return 0;
    if (reader->ended)
        return ended(m, reader);
    if (flags & FLAG_DERIVED) {
        if (!derive(m) || !read_state(m, reader))
            return 0;
        if (reader->ended)
            return ended(m, reader);
        if (!model_outputs(m, time) || !finite_outputs(m))
            return 0;
        m->outputs_current = 1;
    }
    if (reader->position != reader->size) {
        layer_log(m->instance, 3, "%s state: %zu bytes follow its last value", MODEL_IDENTIFIER,
                  reader->size - reader->position);
        return 0;
    }
    return 1;
}

int model_load_state(void *model, const unsigned char *data, size_t size, double time)
{
    Model *m = model, *restored = calloc(1, sizeof *restored);
    StateReader reader = {NULL, 0, 0, 0};
    if (restored == NULL) {
        layer_log(m->instance, 3, "%s: out of memory restoring a state", MODEL_IDENTIFIER);
        return 0;
    }
    reader.data = data;
    reader.size = size;
    restored->instance = m->instance;
    if (!restore(restored, &reader, time)) {
        free_model(restored);
        return 0;
    }
    release_memory(m);
    free(m->memory);
    *m = *restored; /* the restored model's memory now belongs to m */
    free(restored);
    return 1;
}
