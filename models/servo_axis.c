/*
 * ServoAxis, native: the C twin of servo_axis.py, one x-y table axis of paper 002 (eq. 10).
 *
 *     V(s) / U(s) = G_m(s) = n / (s + m),   p = integral of v      (mm, mm/s, V)
 *
 * State x = [p, v]. Each step is exact for the input held over it: the matrix exponential of the
 * augmented [[A, B], [0, 0]] h (scipy's expm algorithm, native_math.c), recomputed whenever the
 * step size changes.
 */
#include "model_info.h"
#include "native_math.h"

typedef struct {
    double step_size; /* of ad, bd; 0 before the first step */
    double ad[4], bd[2];
} Derived;

int model_derive(Model *m)
{
    return (m->derived = model_memory(m, sizeof(Derived))) != NULL; /* the state starts at rest */
}

int model_step(Model *m, double time, double h)
{
    Derived *d = m->derived;
    double *x = m->s.x, u = m->v.u, pos, vel;
    (void)time;
    if (h != d->step_size) {
        const double a[4] = {0.0, 1.0, 0.0, -m->v.m}, b[2] = {0.0, m->v.n}; /* axis_matrices */
        if (!zoh_discretise(2, a, b, h, d->ad, d->bd)) {
            layer_log(m->instance, 3, "the matrix exponential of the axis over %g s failed", h);
            return 0;
        }
        d->step_size = h;
    }
    pos = d->ad[0] * x[0] + d->ad[1] * x[1] + d->bd[0] * u;
    vel = d->ad[2] * x[0] + d->ad[3] * x[1] + d->bd[1] * u;
    x[0] = pos;
    x[1] = vel;
    return 1;
}

int model_outputs(Model *m, double time)
{
    (void)time;
    m->v.p = m->s.x[0];
    m->v.v = m->s.x[1];
    return 1;
}
