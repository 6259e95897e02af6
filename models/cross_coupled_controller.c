/*
 * CrossCoupledController, native: the C twin of cross_coupled_controller.py (paper 002, Fig. 3,
 * eqs. 1-9): two axis PIDs and a cross-coupling PID on the estimated contour error,
 *
 *     eps = -C_x e_x + C_y e_y,   u_x = P_x(e_x) - C_x C_c(eps),   u_y = P_y(e_y) + C_y C_c(eps)
 *
 * with the coupling gains of eq. 8 on a line (path_type 0) and eq. 9 on a circle (path_type 1);
 * the Python twin's docstring derives them. The three PIDs are pid_law.c's backward Euler. Every
 * output is computed from the inputs; the laws advance in a step, which must be the sample time.
 * A path_type other than 0 or 1, or a circle with R <= 0, is refused where the Python twin
 * refuses it, with its message.
 */
#include <math.h>

#include "model_info.h"
#include "native_math.h"
#include "pid_law.h"

typedef struct {
    double e_x, e_y, c_x, c_y; /* mm, mm, V/V, V/V */
    int circle;
} Coupling;

static PIDGains gains(double kp, double ki, double kd, double tau, double h)
{
    PIDGains g;
    g.kp = kp;
    g.ki = ki;
    g.kd = kd;
    g.tau = tau;
    g.h = h;
    return g;
}

typedef struct {
    PIDGains x, y, c;
} Derived;

int model_derive(Model *m)
{
    const ModelVariables *v = &m->v;
    Derived *d = m->derived = model_memory(m, sizeof *d);
    if (d == NULL)
        return 0;
    d->x = gains(v->Kpx, v->Kix, v->Kdx, v->tau_dx, v->sample_time);
    d->y = gains(v->Kpy, v->Kiy, v->Kdy, v->tau_dy, v->sample_time);
    d->c = gains(v->Kpc, v->Kic, v->Kdc, v->tau_dc, v->sample_time);
    return 1;
}

/* path_code: 1 on a circle, 0 on a line; -1 (logged) for any other path_type */
static int path_code(const Model *m)
{
    double path_type = m->v.path_type;
    if (path_type == 0.0 || path_type == 1.0)
        return path_type == 1.0;
    layer_log(m->instance, 3, "path_type = %g is not a path code; allowed: 0 (line), 1 (circle)", path_type);
    return -1;
}

/* The axis errors and the gains of eq. 8 or 9; 0 (logged) where the Python twin raises. */
static int coupling(const Model *m, Coupling *c)
{
    const ModelVariables *v = &m->v;
    c->e_x = v->xc - v->xp;
    c->e_y = v->yc - v->yp;
    c->circle = path_code(m);
    if (c->circle < 0)
        return 0;
    if (!c->circle) {
        c->c_x = sin(v->theta);
        c->c_y = cos(v->theta);
        return 1;
    }
    if (!(v->R > 0)) {
        layer_log(m->instance, 3, "R = %g mm on a circular path; allowed: (0, inf] mm", v->R);
        return 0;
    }
    c->c_x = sin(v->theta) - c->e_x / (2 * v->R);
    c->c_y = cos(v->theta) + c->e_y / (2 * v->R);
    return 1;
}

static double linear_contour_error(double e_x, double e_y, double theta)
{
    return -e_x * sin(theta) + e_y * cos(theta);
}

int model_step(Model *m, double time, double h)
{
    const Derived *d = m->derived;
    Coupling c;
    (void)time;
    if (!check_sample_time(m->instance, h, m->v.sample_time) || !coupling(m, &c))
        return 0;
    pid_advance(&d->x, m->s.x_law, c.e_x);
    pid_advance(&d->y, m->s.y_law, c.e_y);
    pid_advance(&d->c, m->s.c_law, -c.c_x * c.e_x + c.c_y * c.e_y);
    return 1;
}

int model_outputs(Model *m, double time)
{
    const Derived *d = m->derived;
    ModelVariables *v = &m->v;
    Coupling c;
    double u_c, r = v->R, theta = v->theta;
    (void)time;
    v->ex = v->xc - v->xp;
    v->ey = v->yc - v->yp;
    if (!coupling(m, &c))
        return 0;
    v->eps_exact = c.circle ? hypot(v->xp - v->xc0, v->yp - v->yc0) - r : linear_contour_error(c.e_x, c.e_y, theta);
    /* eq. 5 on a circle (written as circular_contour_error is), eq. 1 on a line */
    v->eps = c.circle ? -c.e_x * (sin(theta) - c.e_x / (2 * r)) + c.e_y * (cos(theta) + c.e_y / (2 * r))
                      : linear_contour_error(c.e_x, c.e_y, theta);
    u_c = pid_output(&d->c, m->s.c_law, -c.c_x * c.e_x + c.c_y * c.e_y);
    v->ux = pid_output(&d->x, m->s.x_law, c.e_x) - c.c_x * u_c;
    v->uy = pid_output(&d->y, m->s.y_law, c.e_y) + c.c_y * u_c;
    return 1;
}
