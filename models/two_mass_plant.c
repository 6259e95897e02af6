/*
 * TwoMassPlant, native: the C twin of two_mass_plant.py (papers 000, 001).
 *
 *     wall --k1,c1-- m1 --k2,c2-- m2 --k3,c3-- wall,    force on m1: F = M * u
 *
 * State x = [x1, v1, x2, v2] (m, m/s). Each step is exact for the input held over it: the
 * matrix exponential of [[A, B], [0, 0]] h (scipy's expm algorithm, native_math.c), recomputed
 * whenever the step size changes.
 */
#include <math.h>

#include "model_info.h"
#include "native_math.h"

typedef struct {
    double a[16], b[4];   /* continuous model */
    double step_size;     /* of ad, bd; 0 before the first step */
    double ad[16], bd[4]; /* ZOH step over step_size */
} Derived;

/* plant_matrices of the Python twin, term for term */
int model_derive(Model *m)
{
    const ModelVariables *v = &m->v;
    Derived *d = m->derived = model_memory(m, sizeof *d);
    double *a;
    if (d == NULL)
        return 0;
    a = d->a;
    a[0 * 4 + 1] = 1.0;
    a[1 * 4 + 0] = -(v->k1 + v->k2) / v->m1;
    a[1 * 4 + 1] = -(v->c1 + v->c2) / v->m1;
    a[1 * 4 + 2] = v->k2 / v->m1;
    a[1 * 4 + 3] = v->c2 / v->m1;
    a[2 * 4 + 3] = 1.0;
    a[3 * 4 + 0] = v->k2 / v->m2;
    a[3 * 4 + 1] = v->c2 / v->m2;
    a[3 * 4 + 2] = -(v->k2 + v->k3) / v->m2;
    a[3 * 4 + 3] = -(v->c2 + v->c3) / v->m2;
    d->b[1] = v->M / v->m1;
    m->s.x[0] = v->x1_start;
    m->s.x[2] = v->x2_start;
    return 1;
}

/* limit_input: the motor driver's saturation when enabled */
static double u_applied(const ModelVariables *v)
{
    return v->limit_enabled ? fmin(fmax(v->u, -v->u_max), v->u_max) : v->u;
}

int model_step(Model *m, double time, double h)
{
    Derived *d = m->derived;
    double next[4], u = u_applied(&m->v);
    int i, j;
    (void)time;
    if (h != d->step_size) {
        if (!zoh_discretise(4, d->a, d->b, h, d->ad, d->bd)) {
            layer_log(m->instance, 3, "the matrix exponential of the plant over %g s failed", h);
            return 0;
        }
        d->step_size = h;
    }
    for (i = 0; i < 4; i++) {
        double sum = 0.0;
        for (j = 0; j < 4; j++)
            sum += d->ad[i * 4 + j] * m->s.x[j];
        next[i] = sum + d->bd[i] * u;
    }
    for (i = 0; i < 4; i++)
        m->s.x[i] = next[i];
    return 1;
}

int model_outputs(Model *m, double time)
{
    (void)time;
    m->v.x1 = m->s.x[0];
    m->v.v1 = m->s.x[1];
    m->v.x2 = m->s.x[2];
    m->v.v2 = m->s.x[3];
    m->v.u_applied = u_applied(&m->v);
    return 1;
}
