/*
 * LQController, native: the C twin of lq_controller.py (paper 000).
 *
 *     u = Nbar r - K x,   x = [x1, v1, x2, v2];   e = r - x1
 *
 * Both outputs are computed from the inputs when read (direct feedthrough); the gains are
 * tunable and take effect at once. No internal state.
 *
 * Saved state: 10 doubles, r, x1, v1, x2, v2, K1, K2, K3, K4, Nbar.
 */
#include <stdlib.h>

#include "model_info.h"
#include "native_math.h"

enum { R, X1, V1, X2, V2, K1, K2, K3, K4, NBAR, COUNT };

typedef struct {
    const Instance *instance;
    double value[COUNT]; /* every variable but the outputs, in the order of the enum */
} Model;

static const char *const NAMES[COUNT] = {"r", "x1", "v1", "x2", "v2", "K1", "K2", "K3", "K4", "Nbar"};

/* lq_law: Python's sum() adds the four products from the left */
static double control(const Model *p)
{
    const double *v = p->value;
    return v[NBAR] * v[R] - (v[K1] * v[X1] + v[K2] * v[V1] + v[K3] * v[X2] + v[K4] * v[V2]);
}

/* The slot of a value reference, or -1 (the outputs have none). */
static int slot(unsigned int vr)
{
    switch (vr) {
    case VR_r: return R;
    case VR_x1: return X1;
    case VR_v1: return V1;
    case VR_x2: return X2;
    case VR_v2: return V2;
    case VR_K1: return K1;
    case VR_K2: return K2;
    case VR_K3: return K3;
    case VR_K4: return K4;
    case VR_Nbar: return NBAR;
    default: return -1;
    }
}

int model_instantiate(Instance *instance, const char *resources, void **model)
{
    static const double starts[COUNT] = {START_r, START_x1, START_v1, START_x2, START_v2, START_K1,
                                         START_K2, START_K3, START_K4, START_Nbar};
    Model *p = calloc(1, sizeof *p);
    int i;
    (void)resources;
    if (!p) {
        layer_log(instance, 3, "out of memory");
        return 0;
    }
    p->instance = instance;
    for (i = 0; i < COUNT; i++)
        p->value[i] = starts[i];
    *model = p;
    return 1;
}

void model_free(void *model) { free(model); }

int model_setup_experiment(void *model, double start_time)
{
    (void)model;
    (void)start_time;
    return 1;
}

int model_enter_initialization(void *model)
{
    (void)model;
    return 1;
}

int model_exit_initialization(void *model)
{
    (void)model;
    return 1;
}

int model_get_real(void *model, const unsigned int vr[], size_t nvr, double value[])
{
    Model *p = model;
    size_t i;
    for (i = 0; i < nvr; i++) {
        int index = slot(vr[i]);
        if (vr[i] == VR_u)
            value[i] = control(p);
        else if (vr[i] == VR_e)
            value[i] = p->value[R] - p->value[X1];
        else if (index >= 0)
            value[i] = p->value[index];
        else {
            layer_log(p->instance, 3, "no Real variable has value reference %u", vr[i]);
            return 0;
        }
    }
    return 1;
}

int model_set_real(void *model, const unsigned int vr[], size_t nvr, const double value[])
{
    Model *p = model;
    size_t i;
    for (i = 0; i < nvr; i++) {
        int index = slot(vr[i]);
        if (index < 0) {
            layer_log(p->instance, 3, "no settable Real variable has value reference %u", vr[i]);
            return 0;
        }
        p->value[index] = value[i];
    }
    return 1;
}

int model_do_step(void *model, double time, double h)
{
    (void)model;
    (void)time;
    (void)h;
    return 1;
}

int model_save_state(void *model, StateBuffer *buffer)
{
    Model *p = model;
    int i;
    for (i = 0; i < COUNT; i++)
        if (!state_put_double(buffer, p->value[i])) {
            layer_log(p->instance, 3, "out of memory saving the state");
            return 0;
        }
    return 1;
}

int model_load_state(void *model, const unsigned char *data, size_t size)
{
    Model *p = model;
    StateReader reader;
    double values[COUNT];
    int i;
    if (!state_check_size(p->instance, MODEL_IDENTIFIER, STATE_SIZE(COUNT, 0), size))
        return 0;
    reader.data = data;
    reader.size = size;
    reader.position = 0;
    for (i = 0; i < COUNT; i++)
        values[i] = state_get_double(&reader);
    if (!state_check_finite(p->instance, MODEL_IDENTIFIER, values, NAMES, COUNT))
        return 0;
    for (i = 0; i < COUNT; i++)
        p->value[i] = values[i];
    return 1;
}
