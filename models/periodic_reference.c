/*
 * PeriodicReference, native: the C twin of periodic_reference.py, paper 000's eq. 27.
 *
 *     r(t) = A [sin(w t) + 0.4 (sin(2 w t) + cos(2 w t))],   w = 2 pi / L
 *
 * A function of time: r at the start time from initialisation on, then at the end of each step.
 */
#include <math.h>

#include "model_info.h"
#include "native_math.h"

/* a function of time: nothing to derive or advance */
int model_derive(Model *m) { return m != NULL; }
int model_step(Model *m, double time, double h) { return (void)time, (void)h, m != NULL; }

int model_outputs(Model *m, double time)
{
    double w = 2.0 * NATIVE_PI / m->v.L;
    m->v.r = m->v.amplitude * (sin(w * time) + 0.4 * (sin(2 * w * time) + cos(2 * w * time)));
    return 1;
}
