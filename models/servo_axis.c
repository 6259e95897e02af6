/*
 * ServoAxis, native: the C twin of servo_axis.py, one x-y table axis of paper 002 (eq. 10).
 *
 *     V(s) / U(s) = G_m(s) = n / (s + m),   p = integral of v      (mm, mm/s, V)
 *
 * State [p, v]. Each step is exact for the input held over it: the matrix exponential of the
 * augmented [[A, B], [0, 0]] h (scipy's expm algorithm, native_math.c), recomputed whenever the
 * step size changes.
 *
 * Saved state: 3 doubles, u, p, v.
 */
#include <stdlib.h>

#include "model_info.h"
#include "native_math.h"

typedef struct {
    const Instance *instance;
    double u, n, m;
    double step_size;        /* of ad, bd; 0 before the first step */
    double ad[4], bd[2];
    double x[2];             /* p, v */
} Model;

static void prepare(Model *p)
{
    p->step_size = 0.0;
    p->x[0] = p->x[1] = 0.0;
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
    p->u = START_u;
    p->n = START_n;
    p->m = START_m;
    prepare(p);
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
    prepare(model);
    return 1;
}

int model_exit_initialization(void *model)
{
    prepare(model);
    return 1;
}

int model_get_real(void *model, const unsigned int vr[], size_t nvr, double value[])
{
    Model *p = model;
    size_t i;
    for (i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_u: value[i] = p->u; break;
        case VR_p: value[i] = p->x[0]; break;
        case VR_v: value[i] = p->x[1]; break;
        case VR_n: value[i] = p->n; break;
        case VR_m: value[i] = p->m; break;
        default:
            layer_log(p->instance, 3, "no Real variable has value reference %u", vr[i]);
            return 0;
        }
    }
    return 1;
}

/* n and m enter only the step matrices, which the first step derives: a set needs no
 * re-derivation beyond what prepare does on entering and leaving initialisation. */
int model_set_real(void *model, const unsigned int vr[], size_t nvr, const double value[])
{
    Model *p = model;
    size_t i;
    for (i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_u: p->u = value[i]; break;
        case VR_n: p->n = value[i]; prepare(p); break;
        case VR_m: p->m = value[i]; prepare(p); break;
        default:
            layer_log(p->instance, 3, "no settable Real variable has value reference %u", vr[i]);
            return 0;
        }
    }
    return 1;
}

int model_do_step(void *model, double time, double h)
{
    Model *p = model;
    double a[4], b[2], pos, vel;
    (void)time;
    if (h != p->step_size) {
        a[0] = 0.0;
        a[1] = 1.0;
        a[2] = 0.0;
        a[3] = -p->m;
        b[0] = 0.0;
        b[1] = p->n;
        if (!zoh_discretise(2, a, b, h, p->ad, p->bd)) {
            layer_log(p->instance, 3, "the matrix exponential of the axis over %g s failed", h);
            return 0;
        }
        p->step_size = h;
    }
    pos = p->ad[0] * p->x[0] + p->ad[1] * p->x[1] + p->bd[0] * p->u;
    vel = p->ad[2] * p->x[0] + p->ad[3] * p->x[1] + p->bd[1] * p->u;
    p->x[0] = pos;
    p->x[1] = vel;
    return 1;
}

int model_save_state(void *model, StateBuffer *buffer)
{
    Model *p = model;
    if (state_put_double(buffer, p->u) && state_put_double(buffer, p->x[0])
        && state_put_double(buffer, p->x[1]))
        return 1;
    layer_log(p->instance, 3, "out of memory saving the state");
    return 0;
}

int model_load_state(void *model, const unsigned char *data, size_t size)
{
    static const char *const names[3] = {"u", "p", "v"};
    Model *p = model;
    StateReader reader;
    double values[3];
    int i;
    if (!state_check_size(p->instance, MODEL_IDENTIFIER, STATE_SIZE(3, 0), size))
        return 0;
    reader.data = data;
    reader.size = size;
    reader.position = 0;
    for (i = 0; i < 3; i++)
        values[i] = state_get_double(&reader);
    if (!state_check_finite(p->instance, MODEL_IDENTIFIER, values, names, 3))
        return 0;
    p->u = values[0];
    p->x[0] = values[1];
    p->x[1] = values[2];
    return 1;
}
