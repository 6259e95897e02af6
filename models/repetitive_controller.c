/*
 * RepetitiveController, native: the C twin of repetitive_controller.py (paper 000, Fig. 2,
 * eqs. 14-16).
 *
 *     e = r - y,   w = z^-N v,   f = e + w,   v = q f + C2 e,   u = C1 e + w
 *
 * with C1 = b0 + b1 z^-1, q = g z^-1 / (1 - p z^-1) and a constant C2. u and e are computed from
 * the inputs when read (direct feedthrough through b0); the delay line of N samples, the filter
 * output and the last error advance in a step. With the repetitive path off, u = C1 e.
 *
 * Saved state, in this order: r, y, the filter output (q f)(k), e(k-1) (4 doubles), the ring
 * buffer's head, the index of v(k-N) in [0, N) (a 32-bit int), then the N doubles of the delay
 * line by index (v(k-N) at the head, v(k-1) just before it).
 */
#include <stdlib.h>

#include "model_info.h"
#include "native_math.h"

typedef struct {
    const Instance *instance;
    double r, y;
    double c1_b0, c1_b1, q_gain, q_pole, c2;
    int N, repetitive;
    int initialising;
    double *delay_line; /* N samples, a ring buffer */
    int head;           /* index of v(k-N) */
    double filter_output, last_error;
} Model;

/* A fresh law: zero delay line and filter, as RepetitiveLaw starts. */
static int prepare(Model *p)
{
    double *line = calloc((size_t)p->N, sizeof *line);
    if (!line) {
        layer_log(p->instance, 3, "out of memory for a delay line of N = %d samples", p->N);
        return 0;
    }
    free(p->delay_line);
    p->delay_line = line;
    p->head = 0;
    p->filter_output = p->last_error = 0.0;
    return 1;
}

static double delayed(const Model *p) { return p->repetitive ? p->delay_line[p->head] : 0.0; }

static double error(const Model *p) { return p->r - p->y; }

static double control(const Model *p)
{
    double e = error(p);
    return p->c1_b0 * e + p->c1_b1 * p->last_error + delayed(p);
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
    p->r = START_r;
    p->y = START_y;
    p->c1_b0 = START_c1_b0;
    p->c1_b1 = START_c1_b1;
    p->q_gain = START_q_gain;
    p->q_pole = START_q_pole;
    p->c2 = START_c2;
    p->N = START_N;
    p->repetitive = START_repetitive;
    if (!prepare(p)) {
        free(p);
        return 0;
    }
    *model = p;
    return 1;
}

void model_free(void *model)
{
    Model *p = model;
    free(p->delay_line);
    free(p);
}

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
    return prepare(p);
}

int model_exit_initialization(void *model)
{
    Model *p = model;
    p->initialising = 0;
    return prepare(p);
}

int model_get_real(void *model, const unsigned int vr[], size_t nvr, double value[])
{
    Model *p = model;
    size_t i;
    for (i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_r: value[i] = p->r; break;
        case VR_y: value[i] = p->y; break;
        case VR_u: value[i] = control(p); break;
        case VR_e: value[i] = error(p); break;
        case VR_c1_b0: value[i] = p->c1_b0; break;
        case VR_c1_b1: value[i] = p->c1_b1; break;
        case VR_q_gain: value[i] = p->q_gain; break;
        case VR_q_pole: value[i] = p->q_pole; break;
        case VR_c2: value[i] = p->c2; break;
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
        case VR_c1_b0: target = &p->c1_b0; break;
        case VR_c1_b1: target = &p->c1_b1; break;
        case VR_q_gain: target = &p->q_gain; break;
        case VR_q_pole: target = &p->q_pole; break;
        case VR_c2: target = &p->c2; break;
        default:
            layer_log(p->instance, 3, "no settable Real variable has value reference %u", vr[i]);
            return 0;
        }
        *target = value[i];
        parameter_set = 1;
    }
    return parameter_set && p->initialising ? prepare(p) : 1;
}

int model_get_integer(void *model, const unsigned int vr[], size_t nvr, int value[])
{
    Model *p = model;
    size_t i;
    for (i = 0; i < nvr; i++) {
        if (vr[i] != VR_N) {
            layer_log(p->instance, 3, "no Integer variable has value reference %u", vr[i]);
            return 0;
        }
        value[i] = p->N;
    }
    return 1;
}

int model_set_integer(void *model, const unsigned int vr[], size_t nvr, const int value[])
{
    Model *p = model;
    size_t i;
    for (i = 0; i < nvr; i++) {
        if (vr[i] != VR_N) {
            layer_log(p->instance, 3, "no Integer variable has value reference %u", vr[i]);
            return 0;
        }
        p->N = value[i];
    }
    /* the delay line has N samples: a new N needs a new line whatever the mode */
    return nvr > 0 ? prepare(p) : 1;
}

int model_get_boolean(void *model, const unsigned int vr[], size_t nvr, int value[])
{
    Model *p = model;
    size_t i;
    for (i = 0; i < nvr; i++) {
        if (vr[i] != VR_repetitive) {
            layer_log(p->instance, 3, "no Boolean variable has value reference %u", vr[i]);
            return 0;
        }
        value[i] = p->repetitive;
    }
    return 1;
}

int model_set_boolean(void *model, const unsigned int vr[], size_t nvr, const int value[])
{
    Model *p = model;
    size_t i;
    for (i = 0; i < nvr; i++) {
        if (vr[i] != VR_repetitive) {
            layer_log(p->instance, 3, "no Boolean variable has value reference %u", vr[i]);
            return 0;
        }
        p->repetitive = value[i] != 0;
    }
    return nvr > 0 && p->initialising ? prepare(p) : 1;
}

int model_do_step(void *model, double time, double h)
{
    Model *p = model;
    double e = error(p), w = delayed(p);
    double v = p->filter_output + p->c2 * e;
    (void)time;
    (void)h;
    p->filter_output = p->q_pole * p->filter_output + p->q_gain * (e + w);
    p->delay_line[p->head] = v;
    p->head = (p->head + 1) % p->N;
    p->last_error = e;
    return 1;
}

int model_save_state(void *model, StateBuffer *buffer)
{
    Model *p = model;
    int ok = state_put_double(buffer, p->r) && state_put_double(buffer, p->y)
          && state_put_double(buffer, p->filter_output) && state_put_double(buffer, p->last_error)
          && state_put_int(buffer, p->head);
    int i;
    for (i = 0; ok && i < p->N; i++)
        ok = state_put_double(buffer, p->delay_line[i]);
    if (!ok)
        layer_log(p->instance, 3, "out of memory saving the state");
    return ok;
}

int model_load_state(void *model, const unsigned char *data, size_t size)
{
    static const char *const names[5] = {"r", "y", "filter output", "last error", "delay line"};
    Model *p = model;
    StateReader reader;
    double values[4];
    int32_t head;
    int i;
    if (!state_check_size(p->instance, MODEL_IDENTIFIER, STATE_SIZE(4 + p->N, 1), size))
        return 0;
    reader.data = data;
    reader.size = size;
    reader.position = 0;
    for (i = 0; i < 4; i++)
        values[i] = state_get_double(&reader);
    head = state_get_int(&reader);
    if (!state_check_finite(p->instance, MODEL_IDENTIFIER, values, names, 4))
        return 0;
    if (head < 0 || head >= p->N) {
        layer_log(p->instance, 3, "%s state: delay line head %ld is outside [0, N) = [0, %d)",
                  MODEL_IDENTIFIER, (long)head, p->N);
        return 0;
    }
    for (i = 0; i < p->N; i++) {
        double sample = state_get_double(&reader);
        if (!state_check_finite(p->instance, MODEL_IDENTIFIER, &sample, names + 4, 1))
            return 0;
    }
    reader.position = STATE_SIZE(4, 1);
    for (i = 0; i < p->N; i++)
        p->delay_line[i] = state_get_double(&reader);
    p->r = values[0];
    p->y = values[1];
    p->filter_output = values[2];
    p->last_error = values[3];
    p->head = head;
    return 1;
}
