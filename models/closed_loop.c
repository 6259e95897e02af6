/*
 * ClosedLoop, native: the C twin of closed_loop.py, a paper's closed loop as one FMU with the
 * ordered master's evaluation order compiled in (loop_info.h, generated for each loop).
 *
 * Every internal step h (LOOP_INTERNAL_STEP) the loop passes its links in evaluation order, each
 * a read of a component's Real output (a feedthrough output computed from the inputs set just
 * before) and a write of a component's Real input, and then steps every component from t to
 * t + h, t = start + n h as the master computes its times. A communication step is any whole
 * number of internal steps, at most LOOP_MAX_INTERNAL_STEPS.
 *
 * The loop keeps the values of its parameters ("component.name"); the components are made again
 * from them, as closed_loop.py's prepare() does, on entering initialisation and whenever a
 * parameter is set during it. The components get the loop's Instance to log through
 * (their messages name their model; the loop adds which component failed).
 *
 * Saved state: the loop's own payload in fmu_glue's format (u64 flags: bit 0 the components
 * exist, bit 1 in initialisation, bit 2 initialised; f64 start time; each loop parameter, Real f64,
 * Integer and Boolean i64), then, when the components exist, for each in LOOP_COMPONENTS' order the
 * size of its payload (u64) and the payload its back end wrote, as closed_loop.py writes it. A
 * restore makes new components from the saved parameters, restores each one's state and refuses a
 * state whose components' parameters are not the loop's; the loop is as it was until all of that
 * has succeeded.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "closed_loop.h"
#include "loop_info.h"
#include "model_info.h"

#define LOOP_N_COMPONENTS (sizeof LOOP_COMPONENTS / sizeof LOOP_COMPONENTS[0])
#define LOOP_N_LINKS (sizeof LOOP_LINKS / sizeof LOOP_LINKS[0])
#define LOOP_N_OUTPUTS (sizeof LOOP_OUTPUTS / sizeof LOOP_OUTPUTS[0])
#define LOOP_N_PARAMETERS (sizeof LOOP_PARAMETERS / sizeof LOOP_PARAMETERS[0])

enum { FLAG_DERIVED = 1, FLAG_INITIALISING = 2, FLAG_INITIALISED = 4 };

typedef struct {
    Instance *instance;
    const char *resources;
    double start_time;
    int initialising, initialised;
    double parameters[LOOP_N_PARAMETERS];
    double outputs[LOOP_N_OUTPUTS];      /* as read after the last propagation */
    void *components[LOOP_N_COMPONENTS]; /* all NULL before initialisation */
} Loop;

static const ComponentModel *model_of(size_t component) { return LOOP_COMPONENTS[component].model; }

static void free_components(void *components[])
{
    size_t i;
    for (i = 0; i < LOOP_N_COMPONENTS; i++) {
        if (components[i] != NULL)
            model_of(i)->free_model(components[i]);
        components[i] = NULL;
    }
}

/* The links in evaluation order. */
static int pass_links(Loop *loop)
{
    size_t i;
    for (i = 0; i < LOOP_N_LINKS; i++) {
        const LoopLink *link = &LOOP_LINKS[i];
        const Variable *target = &link->target_variable;
        double value;
        int result = model_of((size_t)link->source)->get(loop->components[link->source], VAR_REAL, &link->source_vr,
                                                          1, &value);
        if (result <= 0)
            return result;
        /* what the input's FMU refuses from the master (and closed_loop.py's setters from the loop) */
        if (!isfinite(value) || !layer_in_range(target, value)) {
            layer_log(loop->instance, 3, "%s = %g (from %s) is %s", target->name, value, link->source_name,
                      isfinite(value) ? "out of its range" : "not finite");
            return 0;
        }
        result = model_of((size_t)link->target)->set(loop->components[link->target], VAR_REAL, &target->vr, 1, &value);
        if (result <= 0)
            return result;
    }
    return 1;
}

static int read_outputs(Loop *loop)
{
    size_t i;
    for (i = 0; i < LOOP_N_OUTPUTS; i++) {
        const LoopOutput *output = &LOOP_OUTPUTS[i];
        int result = model_of((size_t)output->component)->get(loop->components[output->component], VAR_REAL,
                                                              &output->component_vr, 1, &loop->outputs[i]);
        if (result <= 0)
            return result;
    }
    return 1;
}

/* closed_loop.py's _propagate: the links, then the loop's outputs read. Between the internal
 * steps of one doStep no host can read the outputs, so those propagations pass the links only. */
static int propagate(Loop *loop)
{
    int result = pass_links(loop);
    return result > 0 ? read_outputs(loop) : result;
}

static int set_parameter(Loop *loop, const LoopParameter *parameter)
{
    double value = loop->parameters[parameter - LOOP_PARAMETERS];
    int whole = (int)value;
    return model_of((size_t)parameter->component)->set(loop->components[parameter->component], parameter->type,
                                                       &parameter->component_vr, 1,
                                                       parameter->type == VAR_REAL ? (const void *)&value : &whole);
}

/* Every component made, with the loop's parameters, through its initialisation, and the links
 * passed once: closed_loop.py's prepare(). */
static int build_components(Loop *loop)
{
    size_t i, j;
    for (i = 0; i < LOOP_N_COMPONENTS; i++) {
        const ComponentModel *model = model_of(i);
        int result = model->instantiate(loop->instance, loop->resources, &loop->components[i]);
        if (result <= 0) {
            loop->components[i] = NULL; /* a failed instantiate may have written anything */
            layer_log(loop->instance, 3, "component %s (%s) could not be made", LOOP_COMPONENTS[i].name,
                      model->identifier);
            return result;
        }
        for (j = 0; j < LOOP_N_PARAMETERS; j++) {
            if ((size_t)LOOP_PARAMETERS[j].component == i && (result = set_parameter(loop, &LOOP_PARAMETERS[j])) <= 0)
                return result;
        }
        if ((result = model->setup_experiment(loop->components[i], loop->start_time)) <= 0
            || (result = model->enter_initialization(loop->components[i])) <= 0
            || (result = model->exit_initialization(loop->components[i])) <= 0) {
            layer_log(loop->instance, 3, "component %s (%s) could not be initialised", LOOP_COMPONENTS[i].name,
                      model->identifier);
            return result;
        }
    }
    return propagate(loop);
}

/* The components exist all or none: a failed build leaves none (a loop in the error state can
 * still be read and have a state loaded). */
static int prepare(Loop *loop)
{
    int result;
    free_components(loop->components);
    result = build_components(loop);
    if (result <= 0)
        free_components(loop->components);
    return result;
}

int model_instantiate(Instance *instance, const char *resources, void **model)
{
    Loop *loop = calloc(1, sizeof *loop);
    size_t i;
    if (!loop) {
        layer_log(instance, 3, "out of memory");
        return 0;
    }
    loop->instance = instance;
    loop->resources = resources;
    for (i = 0; i < LOOP_N_PARAMETERS; i++)
        loop->parameters[i] = LOOP_PARAMETERS[i].start;
    *model = loop;
    return 1;
}

void model_free(void *model)
{
    free_components(((Loop *)model)->components);
    free(model);
}

int model_setup_experiment(void *model, double start_time)
{
    ((Loop *)model)->start_time = start_time;
    return 1;
}

int model_enter_initialization(void *model)
{
    Loop *loop = model;
    loop->initialising = 1;
    return prepare(loop);
}

/* closed_loop.py makes the components once more here; they would come out as they are (entering
 * initialisation made them and every parameter set since made them again, and nothing steps in
 * initialisation mode), so the loop keeps them: a ShapedReference solves its design only once. */
int model_exit_initialization(void *model)
{
    Loop *loop = model;
    loop->initialising = 0;
    loop->initialised = 1;
    return 1;
}

static const LoopParameter *parameter_of(unsigned int vr, VariableType type)
{
    size_t i;
    for (i = 0; i < LOOP_N_PARAMETERS; i++)
        if (LOOP_PARAMETERS[i].vr == vr && LOOP_PARAMETERS[i].type == type)
            return &LOOP_PARAMETERS[i];
    return NULL;
}

static const char *const TYPE_NAMES[] = {"Real", "Integer", "Boolean", "String"};

static int no_variable(const Loop *loop, VariableType type, unsigned int vr)
{
    layer_log(loop->instance, 3, "no %s variable of the loop has value reference %u", TYPE_NAMES[type], vr);
    return 0;
}

static int get_values(Loop *loop, VariableType type, const unsigned int vr[], size_t nvr, double *real, int *whole)
{
    size_t i, j;
    for (i = 0; i < nvr; i++) {
        const LoopParameter *parameter = parameter_of(vr[i], type);
        for (j = 0; type == VAR_REAL && j < LOOP_N_OUTPUTS && LOOP_OUTPUTS[j].vr != vr[i]; j++)
            ;
        if (type == VAR_REAL && j < LOOP_N_OUTPUTS)
            real[i] = loop->outputs[j];
        else if (parameter == NULL)
            return no_variable(loop, type, vr[i]);
        else if (type == VAR_REAL)
            real[i] = loop->parameters[parameter - LOOP_PARAMETERS];
        else
            whole[i] = (int)loop->parameters[parameter - LOOP_PARAMETERS];
    }
    return 1;
}

/* Parameters of one type set from values (doubles or ints); the components made again from them
 * during initialisation. After it, a tunable parameter is kept but reaches no component, as in
 * closed_loop.py, where the components see the parameters only when they are made. */
static int set_parameters(Loop *loop, VariableType type, const unsigned int vr[], size_t nvr, const double *real,
                          const int *whole)
{
    size_t i;
    for (i = 0; i < nvr; i++) {
        const LoopParameter *parameter = parameter_of(vr[i], type);
        if (parameter == NULL)
            return no_variable(loop, type, vr[i]);
        loop->parameters[parameter - LOOP_PARAMETERS] =
            real != NULL ? real[i] : type == VAR_BOOLEAN ? (double)(whole[i] != 0) : (double)whole[i];
    }
    return nvr > 0 && loop->initialising ? prepare(loop) : 1;
}

int model_get(void *model, VariableType type, const unsigned int vr[], size_t nvr, void *values)
{
    return type == VAR_REAL ? get_values(model, type, vr, nvr, values, NULL)
                            : get_values(model, type, vr, nvr, NULL, values);
}

int model_set(void *model, VariableType type, const unsigned int vr[], size_t nvr, const void *values)
{
    return type == VAR_REAL ? set_parameters(model, type, vr, nvr, values, NULL)
                            : set_parameters(model, type, vr, nvr, NULL, values);
}

int model_do_step(void *model, double time, double h)
{
    Loop *loop = model;
    const double internal = LOOP_INTERNAL_STEP;
    /* nearbyint rounds halves to even, as Python's round() in closed_loop.py */
    double steps = nearbyint(h / internal), first, k;
    size_t i;
    if (steps < 1.0 || fabs(steps * internal - h) > 1e-9 * h) {
        layer_log(loop->instance, 3, "communicationStepSize = %g s is not a whole multiple of the loop's internal "
                  "step %g s", h, internal);
        return 0;
    }
    if (steps > LOOP_MAX_INTERNAL_STEPS) {
        layer_log(loop->instance, 3, "communicationStepSize = %g s is more than one step runs (%g s at most); "
                  "step more often", h, LOOP_MAX_INTERNAL_STEPS * internal);
        return 0;
    }
    /* the internal times as the master computes its own, start + n h, whatever the host's step */
    first = nearbyint((time - loop->start_time) / internal);
    for (k = 0.0; k < steps; k++) {
        double t = loop->start_time + (first + k) * internal;
        int result;
        if (k > 0.0 && (result = pass_links(loop)) <= 0)
            return result;
        for (i = 0; i < LOOP_N_COMPONENTS; i++) {
            if ((result = model_of(i)->do_step(loop->components[i], t, internal)) <= 0) {
                layer_log(loop->instance, 3, "component %s (%s): the internal step from t = %.17g s failed",
                          LOOP_COMPONENTS[i].name, model_of(i)->identifier, t);
                return result;
            }
        }
    }
    return propagate(loop);
}

/* The loop's Variable of a parameter: its range and name. */
static const Variable *loop_variable(const LoopParameter *parameter)
{
    size_t i;
    for (i = 0; i < MODEL_N_VARIABLES && MODEL_VARIABLES[i].vr != parameter->vr; i++)
        ;
    return &MODEL_VARIABLES[i]; /* loop_info_header made each parameter from one */
}

int model_save_state(void *model, StateBuffer *buffer)
{
    Loop *loop = model;
    int derived = loop->components[0] != NULL;
    uint64_t flags = (derived ? FLAG_DERIVED : 0) | (loop->initialising ? FLAG_INITIALISING : 0)
                     | (loop->initialised ? FLAG_INITIALISED : 0);
    size_t i;
    int ok = state_put_u64(buffer, flags) && state_put_double(buffer, loop->start_time);
    for (i = 0; ok && i < LOOP_N_PARAMETERS; i++)
        ok = LOOP_PARAMETERS[i].type == VAR_REAL ? state_put_double(buffer, loop->parameters[i])
                                                 : state_put_u64(buffer, (uint64_t)(int64_t)loop->parameters[i]);
    for (i = 0; ok && derived && i < LOOP_N_COMPONENTS; i++) {
        size_t at = buffer->size;
        int result;
        if (!state_put_u64(buffer, 0)) /* the payload's size, below */
            break;
        if ((result = model_of(i)->save_state(loop->components[i], buffer)) <= 0) {
            layer_log(loop->instance, 3, "component %s (%s): its state could not be saved", LOOP_COMPONENTS[i].name,
                      model_of(i)->identifier);
            return result;
        }
        for (int k = 0; k < 8; k++)
            buffer->data[at + k] = (unsigned char)((uint64_t)(buffer->size - at - 8) >> (8 * k));
    }
    if (!ok)
        layer_log(loop->instance, 3, "out of memory saving the state");
    return ok;
}

/* The saved loop parameters into loop, each checked against its declared range. */
static int read_parameters(Loop *loop, StateReader *reader)
{
    size_t i;
    char allowed[160];
    for (i = 0; i < LOOP_N_PARAMETERS && !reader->ended; i++) {
        const Variable *v = loop_variable(&LOOP_PARAMETERS[i]);
        double x = v->type == VAR_REAL ? state_read_double(reader) : (double)(int64_t)state_read_u64(reader);
        if (reader->ended)
            break;
        if ((v->type == VAR_BOOLEAN && x != 0.0 && x != 1.0) || (v->type == VAR_INTEGER && fabs(x) > 2147483647.0)
            || !isfinite(x) || !layer_in_range(v, x)) {
            layer_range_text(v, allowed, sizeof allowed);
            layer_log(loop->instance, 3, "%s state: %s = %g is not allowed; allowed: %s", MODEL_IDENTIFIER, v->name, x,
                      v->type == VAR_BOOLEAN ? "0 or 1" : allowed);
            return 0;
        }
        loop->parameters[i] = x;
    }
    return 1;
}

/* Each loop parameter as its component reads it after a restore: equal, or the state was altered. */
static int parameters_agree(const Loop *loop)
{
    size_t i;
    for (i = 0; i < LOOP_N_PARAMETERS; i++) {
        const LoopParameter *parameter = &LOOP_PARAMETERS[i];
        double real = 0.0;
        int whole = 0;
        int result = model_of((size_t)parameter->component)->get(loop->components[parameter->component],
                                                                 parameter->type, &parameter->component_vr, 1,
                                                                 parameter->type == VAR_REAL ? (void *)&real : &whole);
        if (result <= 0)
            return result;
        if (parameter->type != VAR_REAL)
            real = whole;
        if (real != loop->parameters[i]) {
            layer_log(loop->instance, 3, "%s state: component %s has %s = %.17g, the loop %.17g: the state was altered",
                      MODEL_IDENTIFIER, LOOP_COMPONENTS[parameter->component].name, loop_variable(parameter)->name, real,
                      loop->parameters[i]);
            return 0;
        }
    }
    return 1;
}

/* The components of the saved parameters, each with its saved state. */
static int restore_components(Loop *loop, StateReader *reader, double time)
{
    size_t i;
    int result = build_components(loop);
    for (i = 0; result > 0 && i < LOOP_N_COMPONENTS; i++) {
        uint64_t size = state_read_u64(reader);
        if (reader->ended || size > reader->size - reader->position) {
            reader->ended = 1;
            return 0;
        }
        result = model_of(i)->load_state(loop->components[i], reader->data + reader->position, (size_t)size, time);
        if (result <= 0)
            layer_log(loop->instance, 3, "component %s (%s) refused its saved state", LOOP_COMPONENTS[i].name,
                      model_of(i)->identifier);
        reader->position += (size_t)size;
    }
    return result > 0 ? parameters_agree(loop) : result;
}

static int restore(Loop *loop, StateReader *reader, double time)
{
    uint64_t flags = state_read_u64(reader);
    int result = 1;
    loop->start_time = state_read_double(reader);
    if (!reader->ended && ((flags & ~(uint64_t)(FLAG_DERIVED | FLAG_INITIALISING | FLAG_INITIALISED)) != 0
                           || ((flags & FLAG_INITIALISING) && (flags & FLAG_INITIALISED)) || !isfinite(loop->start_time))) {
        layer_log(loop->instance, 3, "%s state: its flags or start time are not a saved state's", MODEL_IDENTIFIER);
        return 0;
    }
    loop->initialising = (flags & FLAG_INITIALISING) != 0;
    loop->initialised = (flags & FLAG_INITIALISED) != 0;
    if (!read_parameters(loop, reader))
        return 0;
    if (!reader->ended && (flags & FLAG_DERIVED) && (result = restore_components(loop, reader, time)) > 0)
        result = propagate(loop);
    if (result > 0 && reader->ended) {
        layer_log(loop->instance, 3, "%s state: its %zu bytes end before its last value", MODEL_IDENTIFIER,
                  reader->size);
        return 0;
    }
    if (result > 0 && reader->position != reader->size) {
        layer_log(loop->instance, 3, "%s state: %zu bytes follow its last value", MODEL_IDENTIFIER,
                  reader->size - reader->position);
        return 0;
    }
    return result;
}

int model_load_state(void *model, const unsigned char *data, size_t size, double time)
{
    Loop *loop = model, restored = *loop;
    StateReader reader = {NULL, 0, 0, 0};
    int result;
    reader.data = data;
    reader.size = size;
    memset(restored.components, 0, sizeof restored.components);
    result = restore(&restored, &reader, time);
    if (result <= 0) {
        free_components(restored.components);
        return result;
    }
    free_components(loop->components);
    *loop = restored;
    return 1;
}
