/*
 * LQController, native: the C twin of lq_controller.py (paper 000).
 *
 *     u = Nbar r - K x,   x = [x1, v1, x2, v2];   e = r - x1
 *
 * Both outputs are computed from the inputs (direct feedthrough); the gains are tunable and take
 * effect at once. No internal state.
 */
#include "model_info.h"

/* a static law: nothing to derive or advance */
int model_derive(Model *m) { return m != NULL; }
int model_step(Model *m, double time, double h) { return (void)time, (void)h, m != NULL; }

/* lq_law: Python's sum() adds the four products from the left */
int model_outputs(Model *m, double time)
{
    ModelVariables *v = &m->v;
    (void)time;
    v->u = v->Nbar * v->r - (v->K1 * v->x1 + v->K2 * v->v1 + v->K3 * v->x2 + v->K4 * v->v2);
    v->e = v->r - v->x1;
    return 1;
}
