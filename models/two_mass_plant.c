/*
 * TwoMassPlant, native: the C twin of two_mass_plant.py (papers 000, 001).
 *
 *     wall --k1,c1-- m1 --k2,c2-- m2 --k3,c3-- wall,    force on m1: F = M * u
 *
 * State x = [x1, v1, x2, v2] (m, m/s). Each step is exact for the input held over it: the
 * matrix exponential of [[A, B], [0, 0]] h (scipy's expm algorithm, native_math.c), recomputed
 * whenever the step size changes.
 *
 * Saved state: 5 doubles, u, x1, v1, x2, v2.
 */
#include <math.h>
#include <stdlib.h>

#include "model_info.h"
#include "native_math.h"

typedef struct {
    const Instance *instance;
    double u;
    double m1, m2, k1, k2, k3, c1, c2, c3, M, x1_start, x2_start, u_max;
    int limit_enabled;
    int initialising;
    double a[16], b[4];      /* continuous model */
    double step_size;        /* of ad, bd; 0 before the first step */
    double ad[16], bd[4];    /* ZOH step over step_size */
    double x[4];
} Model;

/* plant_matrices of the Python twin, term for term */
static void prepare(Model *p)
{
    double *a = p->a;
    int i;
    for (i = 0; i < 16; i++)
        a[i] = 0.0;
    a[0 * 4 + 1] = 1.0;
    a[1 * 4 + 0] = -(p->k1 + p->k2) / p->m1;
    a[1 * 4 + 1] = -(p->c1 + p->c2) / p->m1;
    a[1 * 4 + 2] = p->k2 / p->m1;
    a[1 * 4 + 3] = p->c2 / p->m1;
    a[2 * 4 + 3] = 1.0;
    a[3 * 4 + 0] = p->k2 / p->m2;
    a[3 * 4 + 1] = p->c2 / p->m2;
    a[3 * 4 + 2] = -(p->k2 + p->k3) / p->m2;
    a[3 * 4 + 3] = -(p->c2 + p->c3) / p->m2;
    p->b[0] = p->b[2] = p->b[3] = 0.0;
    p->b[1] = p->M / p->m1;
    p->step_size = 0.0;
    p->x[0] = p->x1_start;
    p->x[1] = 0.0;
    p->x[2] = p->x2_start;
    p->x[3] = 0.0;
}

static double u_applied(const Model *p)
{
    return p->limit_enabled ? fmin(fmax(p->u, -p->u_max), p->u_max) : p->u;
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
    p->m1 = START_m1;
    p->m2 = START_m2;
    p->k1 = START_k1;
    p->k2 = START_k2;
    p->k3 = START_k3;
    p->c1 = START_c1;
    p->c2 = START_c2;
    p->c3 = START_c3;
    p->M = START_M;
    p->x1_start = START_x1_start;
    p->x2_start = START_x2_start;
    p->limit_enabled = START_limit_enabled;
    p->u_max = START_u_max;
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
    Model *p = model;
    p->initialising = 1;
    prepare(p);
    return 1;
}

int model_exit_initialization(void *model)
{
    Model *p = model;
    prepare(p);
    p->initialising = 0;
    return 1;
}

int model_get_real(void *model, const unsigned int vr[], size_t nvr, double value[])
{
    Model *p = model;
    size_t i;
    for (i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_u: value[i] = p->u; break;
        case VR_x1: value[i] = p->x[0]; break;
        case VR_v1: value[i] = p->x[1]; break;
        case VR_x2: value[i] = p->x[2]; break;
        case VR_v2: value[i] = p->x[3]; break;
        case VR_u_applied: value[i] = u_applied(p); break;
        case VR_m1: value[i] = p->m1; break;
        case VR_m2: value[i] = p->m2; break;
        case VR_k1: value[i] = p->k1; break;
        case VR_k2: value[i] = p->k2; break;
        case VR_k3: value[i] = p->k3; break;
        case VR_c1: value[i] = p->c1; break;
        case VR_c2: value[i] = p->c2; break;
        case VR_c3: value[i] = p->c3; break;
        case VR_M: value[i] = p->M; break;
        case VR_x1_start: value[i] = p->x1_start; break;
        case VR_x2_start: value[i] = p->x2_start; break;
        case VR_u_max: value[i] = p->u_max; break;
        default:
            layer_log(p->instance, 3, "no Real variable has value reference %u", vr[i]);
            return 0;
        }
    }
    return 1;
}

int model_set_real(void *model, const unsigned int vr[], size_t nvr, const double value[])
{
    Model *p = model;
    int parameter_set = 0;
    size_t i;
    for (i = 0; i < nvr; i++) {
        double *target;
        switch (vr[i]) {
        case VR_u: p->u = value[i]; continue;
        case VR_m1: target = &p->m1; break;
        case VR_m2: target = &p->m2; break;
        case VR_k1: target = &p->k1; break;
        case VR_k2: target = &p->k2; break;
        case VR_k3: target = &p->k3; break;
        case VR_c1: target = &p->c1; break;
        case VR_c2: target = &p->c2; break;
        case VR_c3: target = &p->c3; break;
        case VR_M: target = &p->M; break;
        case VR_x1_start: target = &p->x1_start; break;
        case VR_x2_start: target = &p->x2_start; break;
        case VR_u_max: target = &p->u_max; break;
        default:
            layer_log(p->instance, 3, "no settable Real variable has value reference %u", vr[i]);
            return 0;
        }
        *target = value[i];
        parameter_set = 1;
    }
    if (parameter_set && p->initialising)
        prepare(p);
    return 1;
}

int model_get_boolean(void *model, const unsigned int vr[], size_t nvr, int value[])
{
    Model *p = model;
    size_t i;
    for (i = 0; i < nvr; i++) {
        if (vr[i] != VR_limit_enabled) {
            layer_log(p->instance, 3, "no Boolean variable has value reference %u", vr[i]);
            return 0;
        }
        value[i] = p->limit_enabled;
    }
    return 1;
}

int model_set_boolean(void *model, const unsigned int vr[], size_t nvr, const int value[])
{
    Model *p = model;
    size_t i;
    for (i = 0; i < nvr; i++) {
        if (vr[i] != VR_limit_enabled) {
            layer_log(p->instance, 3, "no Boolean variable has value reference %u", vr[i]);
            return 0;
        }
        p->limit_enabled = value[i] != 0;
    }
    if (nvr > 0 && p->initialising)
        prepare(p);
    return 1;
}

int model_do_step(void *model, double time, double h)
{
    Model *p = model;
    double next[4], u = u_applied(p);
    int i, j;
    (void)time;
    if (h != p->step_size) {
        if (!zoh_discretise(4, p->a, p->b, h, p->ad, p->bd)) {
            layer_log(p->instance, 3, "the matrix exponential of the plant over %g s failed", h);
            return 0;
        }
        p->step_size = h;
    }
    for (i = 0; i < 4; i++) {
        double sum = 0.0;
        for (j = 0; j < 4; j++)
            sum += p->ad[i * 4 + j] * p->x[j];
        next[i] = sum + p->bd[i] * u;
    }
    for (i = 0; i < 4; i++)
        p->x[i] = next[i];
    return 1;
}

int model_save_state(void *model, StateBuffer *buffer)
{
    Model *p = model;
    int i;
    if (!state_put_double(buffer, p->u))
        return 0;
    for (i = 0; i < 4; i++)
        if (!state_put_double(buffer, p->x[i]))
            return 0;
    return 1;
}

int model_load_state(void *model, const unsigned char *data, size_t size)
{
    static const char *const names[5] = {"u", "x1", "v1", "x2", "v2"};
    Model *p = model;
    StateReader reader;
    double values[5];
    int i;
    if (!state_check_size(p->instance, MODEL_IDENTIFIER, STATE_SIZE(5, 0), size))
        return 0;
    reader.data = data;
    reader.size = size;
    reader.position = 0;
    for (i = 0; i < 5; i++)
        values[i] = state_get_double(&reader);
    if (!state_check_finite(p->instance, MODEL_IDENTIFIER, values, names, 5))
        return 0;
    p->u = values[0];
    for (i = 0; i < 4; i++)
        p->x[i] = values[i + 1];
    return 1;
}
