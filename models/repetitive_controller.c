/*
 * RepetitiveController, native: the C twin of repetitive_controller.py (paper 000, Fig. 2,
 * eqs. 14-16).
 *
 *     e = r - y,   w = z^-N v,   f = e + w,   v = q f + C2 e,   u = C1 e + w
 *
 * with C1 = b0 + b1 z^-1, q = g z^-1 / (1 - p z^-1) and a constant C2. u and e are computed from
 * the inputs (direct feedthrough through b0); the delay line of N samples (a ring buffer whose
 * head is v(k-N)), the filter output and the last error advance in a step, which must be the
 * sample time. With the repetitive path off, u = C1 e.
 */
#include "model_info.h"
#include "native_math.h"

int model_derive(Model *m)
{
    (void)m; /* RepetitiveLaw starts with the delay line, filter and last error at zero */
    return 1;
}

static double delayed(const Model *m) { return m->v.repetitive ? m->s.delay_line[m->s.head] : 0.0; }

int model_step(Model *m, double time, double h)
{
    const ModelVariables *v = &m->v;
    ModelState *s = &m->s;
    double e = v->r - v->y, w = delayed(m), next = s->filter_output + v->c2 * e;
    (void)time;
    if (!check_sample_time(m->instance, h, v->sample_time))
        return 0;
    s->filter_output = v->q_pole * s->filter_output + v->q_gain * (e + w);
    s->delay_line[s->head] = next;
    s->head = (s->head + 1) % v->N;
    s->last_error = e;
    return 1;
}

int model_outputs(Model *m, double time)
{
    ModelVariables *v = &m->v;
    (void)time;
    v->e = v->r - v->y;
    v->u = v->c1_b0 * v->e + v->c1_b1 * m->s.last_error + delayed(m);
    return 1;
}
