/*
 * PIDController, native: the C twin of pid_controller.py (papers 001 and 002).
 *
 *     u = P(s) (r - y) + uff,   P(s) = Kp + Ki / s + Kd s / (tau s + 1)
 *
 * discretised by backward Euler at the sample time (pid_law.c). u and e are computed from the
 * inputs when read; the law's state advances in a step, which must be the sample time.
 *
 * Saved state: 6 doubles, r, y, uff, then the law's integral, derivative and last error.
 */
#include <stdlib.h>

#include "model_info.h"
#include "native_math.h"
#include "pid_law.h"

typedef struct {
    const Instance *instance;
    double r, y, uff;
    double Kp, Ki, Kd, tau, sample_time;
    int initialising;
    PIDLaw law;
} Model;

static void prepare(Model *p) { pid_init(&p->law, p->Kp, p->Ki, p->Kd, p->tau, p->sample_time); }

static double error(const Model *p) { return p->r - p->y; }

int model_instantiate(Instance *instance, const char *resources, void **model)
{
    Model *p = calloc(1, sizeof *p);
    (void)resources;
    if (!p) {
        layer_log(instance, 3, "out of memory");
        return 0;
    }
    p->instance = instance;
    p->r = START_r;
    p->y = START_y;
    p->uff = START_uff;
    p->Kp = START_Kp;
    p->Ki = START_Ki;
    p->Kd = START_Kd;
    p->tau = START_tau;
    p->sample_time = START_sample_time;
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
        case VR_r: value[i] = p->r; break;
        case VR_y: value[i] = p->y; break;
        case VR_uff: value[i] = p->uff; break;
        case VR_u: value[i] = pid_output(&p->law, error(p)) + p->uff; break;
        case VR_e: value[i] = error(p); break;
        case VR_Kp: value[i] = p->Kp; break;
        case VR_Ki: value[i] = p->Ki; break;
        case VR_Kd: value[i] = p->Kd; break;
        case VR_tau: value[i] = p->tau; break;
        case VR_sample_time: value[i] = p->sample_time; break;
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
        case VR_r: p->r = value[i]; continue;
        case VR_y: p->y = value[i]; continue;
        case VR_uff: p->uff = value[i]; continue;
        case VR_Kp: target = &p->Kp; break;
        case VR_Ki: target = &p->Ki; break;
        case VR_Kd: target = &p->Kd; break;
        case VR_tau: target = &p->tau; break;
        case VR_sample_time: target = &p->sample_time; break;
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

int model_do_step(void *model, double time, double h)
{
    Model *p = model;
    (void)time;
    if (!pid_check_step(p->instance, h, p->sample_time))
        return 0;
    pid_advance(&p->law, error(p));
    return 1;
}

int model_save_state(void *model, StateBuffer *buffer)
{
    Model *p = model;
    if (state_put_double(buffer, p->r) && state_put_double(buffer, p->y)
        && state_put_double(buffer, p->uff) && pid_save(&p->law, buffer))
        return 1;
    layer_log(p->instance, 3, "out of memory saving the state");
    return 0;
}

int model_load_state(void *model, const unsigned char *data, size_t size)
{
    static const char *const names[6] = {"r", "y", "uff", "integral", "derivative", "last error"};
    Model *p = model;
    StateReader reader;
    double values[6];
    int i;
    if (!state_check_size(p->instance, MODEL_IDENTIFIER, STATE_SIZE(6, 0), size))
        return 0;
    reader.data = data;
    reader.size = size;
    reader.position = 0;
    for (i = 0; i < 6; i++)
        values[i] = state_get_double(&reader);
    if (!state_check_finite(p->instance, MODEL_IDENTIFIER, values, names, 6))
        return 0;
    p->r = values[0];
    p->y = values[1];
    p->uff = values[2];
    reader.position = STATE_SIZE(3, 0);
    pid_load(&p->law, &reader);
    return 1;
}
