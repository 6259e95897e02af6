/*
 * PIDController, native: the C twin of pid_controller.py (papers 001 and 002).
 *
 *     u = P(s) (r - y) + uff,   P(s) = Kp + Ki / s + Kd s / (tau s + 1)
 *
 * discretised by backward Euler at the sample time (pid_law.c). u and e are computed from the
 * inputs; the law's state advances in a step, which must be the sample time.
 */
#include "model_info.h"
#include "native_math.h"
#include "pid_law.h"

static PIDGains gains(const ModelVariables *v)
{
    PIDGains g;
    g.kp = v->Kp;
    g.ki = v->Ki;
    g.kd = v->Kd;
    g.tau = v->tau;
    g.h = v->sample_time;
    return g;
}

int model_derive(Model *m)
{
    (void)m; /* the law starts at the zero state; its gains are the parameters */
    return 1;
}

int model_step(Model *m, double time, double h)
{
    PIDGains g = gains(&m->v);
    (void)time;
    if (!check_sample_time(m->instance, h, m->v.sample_time))
        return 0;
    pid_advance(&g, m->s.law, m->v.r - m->v.y);
    return 1;
}

int model_outputs(Model *m, double time)
{
    PIDGains g = gains(&m->v);
    (void)time;
    m->v.e = m->v.r - m->v.y;
    m->v.u = pid_output(&g, m->s.law, m->v.e) + m->v.uff;
    return 1;
}
