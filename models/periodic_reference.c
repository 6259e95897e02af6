/*
 * PeriodicReference, native: the C twin of periodic_reference.py, paper 000's eq. 27.
 *
 *     r(t) = A [sin(w t) + 0.4 (sin(2 w t) + cos(2 w t))],   w = 2 pi / L
 *
 * r is the value at the model's time: the start time from initialisation on, then the end of
 * each step.
 *
 * Saved state: 1 double, the time of r.
 */
#include <math.h>
#include <stdlib.h>

#include "model_info.h"
#include "native_math.h"

typedef struct {
    const Instance *instance;
    double L, amplitude;
    double start_time;
    int initialising;
    double time, r;
} Model;

static void publish(Model *p, double time)
{
    double w = 2.0 * NATIVE_PI / p->L;
    p->time = time;
    p->r = p->amplitude * (sin(w * time) + 0.4 * (sin(2 * w * time) + cos(2 * w * time)));
}

int model_instantiate(Instance *instance, const char *resources, void **model)
{
    Model *p = calloc(1, sizeof *p);
    (void)resources;
    if (!p) {
        layer_log(instance, 3, "out of memory");
        return 0;
    }
    p->instance = instance;
    p->L = START_L;
    p->amplitude = START_amplitude;
    p->r = 0.4; /* the Python twin's start value of r, before initialisation */
    *model = p;
    return 1;
}

void model_free(void *model) { free(model); }

int model_setup_experiment(void *model, double start_time)
{
    ((Model *)model)->start_time = start_time;
    return 1;
}

int model_enter_initialization(void *model)
{
    Model *p = model;
    p->initialising = 1;
    publish(p, p->start_time);
    return 1;
}

int model_exit_initialization(void *model)
{
    Model *p = model;
    p->initialising = 0;
    publish(p, p->start_time);
    return 1;
}

int model_get_real(void *model, const unsigned int vr[], size_t nvr, double value[])
{
    Model *p = model;
    size_t i;
    for (i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_r: value[i] = p->r; break;
        case VR_L: value[i] = p->L; break;
        case VR_amplitude: value[i] = p->amplitude; break;
        default:
            layer_log(p->instance, 3, "no Real variable has value reference %u", vr[i]);
            return 0;
        }
    }
    return 1;
}

/* Setting a parameter in initialisation mode re-publishes r at the start time, as the Python
 * twin's prepare does. */
int model_set_real(void *model, const unsigned int vr[], size_t nvr, const double value[])
{
    Model *p = model;
    size_t i;
    for (i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_L: p->L = value[i]; break;
        case VR_amplitude: p->amplitude = value[i]; break;
        default:
            layer_log(p->instance, 3, "no settable Real variable has value reference %u", vr[i]);
            return 0;
        }
    }
    if (nvr > 0 && p->initialising)
        publish(p, p->start_time);
    return 1;
}

int model_do_step(void *model, double time, double h)
{
    publish(model, time + h);
    return 1;
}

int model_save_state(void *model, StateBuffer *buffer)
{
    Model *p = model;
    if (state_put_double(buffer, p->time))
        return 1;
    layer_log(p->instance, 3, "out of memory saving the state");
    return 0;
}

int model_load_state(void *model, const unsigned char *data, size_t size)
{
    static const char *const names[1] = {"time"};
    Model *p = model;
    StateReader reader;
    double time;
    if (!state_check_size(p->instance, MODEL_IDENTIFIER, STATE_SIZE(1, 0), size))
        return 0;
    reader.data = data;
    reader.size = size;
    reader.position = 0;
    time = state_get_double(&reader);
    if (!state_check_finite(p->instance, MODEL_IDENTIFIER, &time, names, 1))
        return 0;
    publish(p, time);
    return 1;
}
