/*
 * ContourReference, native: the C twin of contour_reference.py, the commanded contours of paper
 * 002 at a constant feedrate (the Python twin's docstring describes the four paths).
 *
 * A function of time: the commanded point moves along the path at the feedrate from the start
 * time and stops at its end. Straight paths are polylines found by arc length; the circle is one
 * counter-clockwise lap of eq. 3 around (0, R). The polygon's vertices, segment directions and
 * angles are computed as the Python twin's numpy code computes them.
 */
#include <math.h>

#include "model_info.h"
#include "native_math.h"

enum { LINE_PATH, POLYGON_PATH, CIRCLE_PATH, CORNER_PATH };

typedef struct {
    /* the path: a polyline of segments (all paths but the circle) */
    int segments;
    double *x0, *y0, *dx, *dy, *angles, *starts; /* per segment: start, direction, angle, arc length */
    double path_length, speed;                    /* mm, mm/s */
} Derived;

/* The polyline through count + 1 vertices (vx, vy), as Polyline.__init__ computes it. */
static int polyline(Model *m, Derived *d, int count, const double *vx, const double *vy)
{
    double *block = model_memory(m, 6 * (size_t)count * sizeof *block), total = 0.0;
    int i;
    if (!block)
        return 0;
    d->x0 = block;
    d->y0 = block + count;
    d->dx = block + 2 * count;
    d->dy = block + 3 * count;
    d->angles = block + 4 * count;
    d->starts = block + 5 * count;
    d->segments = count;
    for (i = 0; i < count; i++) {
        double step_x = vx[i + 1] - vx[i], step_y = vy[i + 1] - vy[i];
        double segment = hypot(step_x, step_y);
        d->x0[i] = vx[i];
        d->y0[i] = vy[i];
        d->dx[i] = step_x / segment;
        d->dy[i] = step_y / segment;
        d->angles[i] = python_mod(atan2(step_y, step_x), 2.0 * NATIVE_PI);
        d->starts[i] = total;
        total += segment;
    }
    d->path_length = total;
    return 1;
}

/* polygon_vertices: sides + 1 vertices on the circle of eq. 3, counter-clockwise from (0, 0) */
static int polygon(Model *m, Derived *d)
{
    int sides = m->v.sides, i;
    double radius = m->v.radius, *vx = model_memory(m, 2 * ((size_t)sides + 1) * sizeof *vx), *vy;
    if (!vx)
        return 0;
    vy = vx + sides + 1;
    for (i = 0; i < sides; i++) {
        double angle = 2.0 * NATIVE_PI * (double)i / sides; /* polygon_vertices' order */
        vx[i] = 0.0 + radius * sin(angle);
        vy[i] = radius - radius * cos(angle);
    }
    vx[sides] = vx[0];
    vy[sides] = vy[0];
    return polyline(m, d, sides, vx, vy);
}

int model_derive(Model *m)
{
    ModelVariables *v = &m->v;
    Derived *d = m->derived = model_memory(m, sizeof *d);
    int ok = d != NULL;
    if (ok && v->path == LINE_PATH) {
        double direction = v->angle * (NATIVE_PI / 180.0); /* math.radians */
        double vx[2] = {0.0, 0.0}, vy[2] = {0.0, 0.0};
        vx[1] = v->length * cos(direction);
        vy[1] = v->length * sin(direction);
        ok = polyline(m, d, 1, vx, vy);
    } else if (ok && v->path == POLYGON_PATH) {
        ok = polygon(m, d);
    } else if (ok && v->path == CIRCLE_PATH) {
        d->path_length = 2.0 * NATIVE_PI * v->radius;
    } else if (ok) {
        double vx[3] = {0.0, 0.0, 0.0}, vy[3] = {0.0, 0.0, 0.0};
        vx[1] = vx[2] = vy[2] = v->length;
        ok = polyline(m, d, 2, vx, vy);
    }
    if (!ok)
        return 0;
    d->speed = v->feedrate * 1000.0 / 60.0;
    /* the path data the CCC needs: circle and centre on paths 1 and 2 */
    v->path_type = v->path == CIRCLE_PATH ? 1.0 : 0.0;
    v->R = v->path == POLYGON_PATH || v->path == CIRCLE_PATH ? v->radius : 0.0;
    v->xc0 = 0.0;
    v->yc0 = v->R;
    return 1;
}

/* a function of time: nothing to advance */
int model_step(Model *m, double time, double h) { return (void)time, (void)h, m != NULL; }

int model_outputs(Model *m, double time)
{
    const Derived *d = m->derived;
    ModelVariables *v = &m->v;
    double s = d->speed * (time - m->start_time);
    if (v->path == CIRCLE_PATH) {
        double theta = fmin(fmax(s, 0.0), d->path_length) / v->radius;
        v->xc = 0.0 + v->radius * sin(theta);
        v->yc = v->radius - v->radius * cos(theta);
        v->theta = fmod(theta, 2.0 * NATIVE_PI);
    } else {
        int low = 0, high = d->segments; /* bisect_right(starts, s) - 1 */
        double along;
        s = fmin(fmax(s, 0.0), d->path_length);
        while (low < high) {
            int middle = (low + high) / 2;
            if (s < d->starts[middle])
                high = middle;
            else
                low = middle + 1;
        }
        low -= 1;
        along = s - d->starts[low];
        v->xc = d->x0[low] + along * d->dx[low];
        v->yc = d->y0[low] + along * d->dy[low];
        v->theta = d->angles[low];
    }
    return 1;
}
