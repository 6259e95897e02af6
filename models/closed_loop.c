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
 * Saved state, in this order: the start time (a double), then for each component in
 * LOOP_COMPONENTS' order the size of its payload (8 bytes, little-endian) and the payload its
 * model_save_state wrote. A state saved before initialisation, when no component exists yet, has
 * payloads of size 0.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>

#include "closed_loop.h"
#include "loop_info.h"
#include "model_info.h"
#include "native_math.h"

#define LOOP_N_COMPONENTS (sizeof LOOP_COMPONENTS / sizeof LOOP_COMPONENTS[0])
#define LOOP_N_LINKS (sizeof LOOP_LINKS / sizeof LOOP_LINKS[0])
#define LOOP_N_OUTPUTS (sizeof LOOP_OUTPUTS / sizeof LOOP_OUTPUTS[0])
#define LOOP_N_PARAMETERS (sizeof LOOP_PARAMETERS / sizeof LOOP_PARAMETERS[0])

typedef struct {
    Instance *instance;
    const char *resources;
    double start_time;
    int initialising;
    double parameters[LOOP_N_PARAMETERS];
    double outputs[LOOP_N_OUTPUTS];      /* as read after the last propagation */
    void *components[LOOP_N_COMPONENTS]; /* all NULL before initialisation */
} Loop;

static const ComponentModel *model_of(size_t component) { return LOOP_COMPONENTS[component].model; }

static void free_components(Loop *loop)
{
    size_t i;
    for (i = 0; i < LOOP_N_COMPONENTS; i++) {
        if (loop->components[i] != NULL)
            model_of(i)->free_model(loop->components[i]);
        loop->components[i] = NULL;
    }
}

static int in_range(const Variable *v, double x)
{
    if (v->has_min && (v->exclusive_min ? x <= v->min : x < v->min))
        return 0;
    if (v->has_max && (v->exclusive_max ? x >= v->max : x > v->max))
        return 0;
    return 1;
}

/* The links in evaluation order. */
static int pass_links(Loop *loop)
{
    size_t i;
    for (i = 0; i < LOOP_N_LINKS; i++) {
        const LoopLink *link = &LOOP_LINKS[i];
        const Variable *target = &link->target_variable;
        double value;
        int result = model_of((size_t)link->source)->get_real(loop->components[link->source], &link->source_vr, 1,
                                                              &value);
        if (result <= 0)
            return result;
        /* what the input's FMU refuses from the master (and closed_loop.py's setters from the loop) */
        if (!isfinite(value) || !in_range(target, value)) {
            layer_log(loop->instance, 3, "%s = %g (from %s) is %s", target->name, value, link->source_name,
                      isfinite(value) ? "out of its range" : "not finite");
            return 0;
        }
        result = model_of((size_t)link->target)->set_real(loop->components[link->target], &target->vr, 1, &value);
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
        int result = model_of((size_t)output->component)->get_real(loop->components[output->component],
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
    const ComponentModel *model = model_of((size_t)parameter->component);
    void *component = loop->components[parameter->component];
    double value = loop->parameters[parameter - LOOP_PARAMETERS];
    int whole = (int)value;
    switch (parameter->type) {
    case VAR_REAL: return model->set_real(component, &parameter->component_vr, 1, &value);
    case VAR_INTEGER: return model->set_integer(component, &parameter->component_vr, 1, &whole);
    case VAR_BOOLEAN: return model->set_boolean(component, &parameter->component_vr, 1, &whole);
    default: /* fmi_export.native.loop_info_header refuses String parameters; a hand-made header may not */
        layer_log(loop->instance, 3, "parameter value reference %u has a type loops do not carry", parameter->vr);
        return 0;
    }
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
    free_components(loop);
    result = build_components(loop);
    if (result <= 0)
        free_components(loop);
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
    free_components(model);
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
    ((Loop *)model)->initialising = 0;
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

int model_get_real(void *model, const unsigned int vr[], size_t nvr, double value[])
{
    Loop *loop = model;
    size_t i, j;
    for (i = 0; i < nvr; i++) {
        const LoopParameter *parameter;
        for (j = 0; j < LOOP_N_OUTPUTS && LOOP_OUTPUTS[j].vr != vr[i]; j++)
            ;
        if (j < LOOP_N_OUTPUTS)
            value[i] = loop->outputs[j];
        else if ((parameter = parameter_of(vr[i], VAR_REAL)) != NULL)
            value[i] = loop->parameters[parameter - LOOP_PARAMETERS];
        else
            return no_variable(loop, VAR_REAL, vr[i]);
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

int model_set_real(void *model, const unsigned int vr[], size_t nvr, const double value[])
{
    return set_parameters(model, VAR_REAL, vr, nvr, value, NULL);
}

/* The loop's Integer and Boolean parameters, read and set by accessors of the types it has only
 * (fmu_layer.h). */
#if MODEL_HAS_INTEGER || MODEL_HAS_BOOLEAN
static int get_parameters(Loop *loop, VariableType type, const unsigned int vr[], size_t nvr, int value[])
{
    size_t i;
    for (i = 0; i < nvr; i++) {
        const LoopParameter *parameter = parameter_of(vr[i], type);
        if (parameter == NULL)
            return no_variable(loop, type, vr[i]);
        value[i] = (int)loop->parameters[parameter - LOOP_PARAMETERS];
    }
    return 1;
}
#endif

#if MODEL_HAS_INTEGER
int model_get_integer(void *model, const unsigned int vr[], size_t nvr, int value[])
{
    return get_parameters(model, VAR_INTEGER, vr, nvr, value);
}

int model_set_integer(void *model, const unsigned int vr[], size_t nvr, const int value[])
{
    return set_parameters(model, VAR_INTEGER, vr, nvr, NULL, value);
}
#endif

#if MODEL_HAS_BOOLEAN
int model_get_boolean(void *model, const unsigned int vr[], size_t nvr, int value[])
{
    return get_parameters(model, VAR_BOOLEAN, vr, nvr, value);
}

int model_set_boolean(void *model, const unsigned int vr[], size_t nvr, const int value[])
{
    return set_parameters(model, VAR_BOOLEAN, vr, nvr, NULL, value);
}
#endif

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

static void encode_size(unsigned char bytes[8], uint64_t size)
{
    int i;
    for (i = 0; i < 8; i++)
        bytes[i] = (unsigned char)(size >> (8 * i));
}

static uint64_t read_size(const unsigned char *bytes)
{
    uint64_t size = 0;
    int i;
    for (i = 7; i >= 0; i--)
        size = size << 8 | bytes[i];
    return size;
}

int model_save_state(void *model, StateBuffer *buffer)
{
    Loop *loop = model;
    size_t i;
    if (!state_put_double(buffer, loop->start_time)) {
        layer_log(loop->instance, 3, "out of memory saving the state");
        return 0;
    }
    for (i = 0; i < LOOP_N_COMPONENTS; i++) {
        size_t at = buffer->size;
        unsigned char unknown_size[8] = {0};
        int result;
        if (!state_append(buffer, unknown_size, 8)) {
            layer_log(loop->instance, 3, "out of memory saving the state");
            return 0;
        }
        if (loop->components[i] == NULL)
            continue;
        if ((result = model_of(i)->save_state(loop->components[i], buffer)) <= 0) {
            layer_log(loop->instance, 3, "component %s (%s): its state could not be saved", LOOP_COMPONENTS[i].name,
                      model_of(i)->identifier);
            return result;
        }
        encode_size(buffer->data + at, buffer->size - at - 8);
    }
    return 1;
}

/* Each component's payload located in data (offsets and sizes), or 0 with why logged. */
static int split_state(const Loop *loop, const unsigned char *data, size_t size, size_t offsets[], size_t sizes[])
{
    size_t at = 8, i;
    if (size < 8) {
        layer_log(loop->instance, 3, "%s state: %zu bytes end inside the start time", MODEL_IDENTIFIER, size);
        return 0;
    }
    for (i = 0; i < LOOP_N_COMPONENTS; i++) {
        uint64_t payload;
        if (size - at < 8) {
            layer_log(loop->instance, 3, "%s state: %zu bytes end before component %s's size", MODEL_IDENTIFIER, size,
                      LOOP_COMPONENTS[i].name);
            return 0;
        }
        payload = read_size(data + at);
        at += 8;
        if (payload > size - at) {
            layer_log(loop->instance, 3, "%s state: component %s declares %llu bytes, %zu are left", MODEL_IDENTIFIER,
                      LOOP_COMPONENTS[i].name, (unsigned long long)payload, size - at);
            return 0;
        }
        offsets[i] = at;
        sizes[i] = (size_t)payload;
        at += (size_t)payload;
    }
    if (at != size) {
        layer_log(loop->instance, 3, "%s state: %zu bytes follow the last component's state", MODEL_IDENTIFIER,
                  size - at);
        return 0;
    }
    return 1;
}

/* All components restored or none: each one's current state is kept until every one accepted. */
int model_load_state(void *model, const unsigned char *data, size_t size)
{
    Loop *loop = model;
    size_t offsets[LOOP_N_COMPONENTS], sizes[LOOP_N_COMPONENTS], i, loaded;
    StateBuffer backups[LOOP_N_COMPONENTS] = {{NULL, 0, 0}};
    StateReader reader;
    double start_time;
    static const char *const start_name[1] = {"start time"};
    int result = 1;
    if (!split_state(loop, data, size, offsets, sizes))
        return 0;
    reader.data = data;
    reader.size = size;
    reader.position = 0;
    start_time = state_get_double(&reader);
    if (!state_check_finite(loop->instance, MODEL_IDENTIFIER, &start_time, start_name, 1))
        return 0;
    if (loop->components[0] == NULL) {
        for (i = 0; i < LOOP_N_COMPONENTS; i++) {
            if (sizes[i] != 0) {
                layer_log(loop->instance, 3, "%s state: it holds the components' states, which exist only from "
                          "initialisation on", MODEL_IDENTIFIER);
                return 0;
            }
        }
        loop->start_time = start_time;
        return 1;
    }
    for (i = 0; i < LOOP_N_COMPONENTS && result > 0; i++)
        result = model_of(i)->save_state(loop->components[i], &backups[i]);
    for (loaded = 0; loaded < LOOP_N_COMPONENTS && result > 0; loaded++) {
        result = model_of(loaded)->load_state(loop->components[loaded], data + offsets[loaded], sizes[loaded]);
        if (result <= 0)
            layer_log(loop->instance, 3, "component %s (%s) refused its saved state", LOOP_COMPONENTS[loaded].name,
                      model_of(loaded)->identifier);
    }
    if (result <= 0) {
        /* each backup is a state its model saved a moment ago: it loads */
        for (i = 0; i + 1 < loaded; i++)
            model_of(i)->load_state(loop->components[i], backups[i].data, backups[i].size);
    } else {
        loop->start_time = start_time;
        result = read_outputs(loop);
    }
    for (i = 0; i < LOOP_N_COMPONENTS; i++)
        free(backups[i].data);
    return result;
}
