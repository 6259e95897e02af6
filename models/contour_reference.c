/*
 * ContourReference, native: the C twin of contour_reference.py, the commanded contours of paper
 * 002 at a constant feedrate (the Python twin's docstring describes the four paths).
 *
 * The commanded point moves along the path at the feedrate from the start time and stops at
 * its end. Straight paths are polylines found by arc length; the circle is one counter-clockwise
 * lap of eq. 3 around (0, R). The polygon's vertices, segment directions and angles are
 * computed as the Python twin's numpy code computes them.
 *
 * Saved state: 1 double, the time of the published command.
 */
#include <math.h>
#include <stdlib.h>

#include "model_info.h"
#include "native_math.h"

enum { LINE_PATH, POLYGON_PATH, CIRCLE_PATH, CORNER_PATH };

typedef struct {
    const Instance *instance;
    int path, sides;
    double feedrate, angle, length, radius;
    double start_time;
    int initialising;
    /* the path: a polyline of segments (all paths but the circle) */
    int segments;
    double *x0, *y0, *dx, *dy, *angles, *starts; /* per segment: start, direction, angle, arc length */
    double path_length, speed;
    /* published */
    double time, xc, yc, theta;
} Model;

static void free_path(Model *p)
{
    free(p->x0);
    p->x0 = p->y0 = p->dx = p->dy = p->angles = p->starts = NULL;
    p->segments = 0;
}

/* The polyline through count + 1 vertices (vx, vy), as Polyline.__init__ computes it. */
static int polyline(Model *p, int count, const double *vx, const double *vy)
{
    double *block = malloc(6 * (size_t)count * sizeof *block), total = 0.0;
    int i;
    if (!block) {
        layer_log(p->instance, 3, "out of memory for a path of %d segments", count);
        return 0;
    }
    free_path(p);
    p->x0 = block;
    p->y0 = block + count;
    p->dx = block + 2 * count;
    p->dy = block + 3 * count;
    p->angles = block + 4 * count;
    p->starts = block + 5 * count;
    p->segments = count;
    for (i = 0; i < count; i++) {
        double step_x = vx[i + 1] - vx[i], step_y = vy[i + 1] - vy[i];
        double segment = hypot(step_x, step_y);
        p->x0[i] = vx[i];
        p->y0[i] = vy[i];
        p->dx[i] = step_x / segment;
        p->dy[i] = step_y / segment;
        p->angles[i] = python_mod(atan2(step_y, step_x), 2.0 * NATIVE_PI);
        p->starts[i] = total;
        total += segment;
    }
    p->path_length = total;
    return 1;
}

static int polygon(Model *p)
{
    int sides = p->sides, i, ok;
    double *vx = malloc(2 * ((size_t)sides + 1) * sizeof *vx), *vy;
    if (!vx) {
        layer_log(p->instance, 3, "out of memory for a polygon of %d sides", sides);
        return 0;
    }
    vy = vx + sides + 1;
    for (i = 0; i < sides; i++) {
        double angle = 2.0 * NATIVE_PI * (double)i / sides; /* polygon_vertices' order */
        vx[i] = 0.0 + p->radius * sin(angle);
        vy[i] = p->radius - p->radius * cos(angle);
    }
    vx[sides] = vx[0];
    vy[sides] = vy[0];
    ok = polyline(p, sides, vx, vy);
    free(vx);
    return ok;
}

static void publish(Model *p, double time)
{
    double s = p->speed * (time - p->start_time);
    p->time = time;
    if (p->path == CIRCLE_PATH) {
        double theta = fmin(fmax(s, 0.0), p->path_length) / p->radius;
        p->xc = 0.0 + p->radius * sin(theta);
        p->yc = p->radius - p->radius * cos(theta);
        p->theta = fmod(theta, 2.0 * NATIVE_PI);
    } else {
        int low = 0, high = p->segments; /* bisect_right(starts, s) - 1 */
        double along;
        s = fmin(fmax(s, 0.0), p->path_length);
        while (low < high) {
            int middle = (low + high) / 2;
            if (s < p->starts[middle])
                high = middle;
            else
                low = middle + 1;
        }
        low -= 1;
        along = s - p->starts[low];
        p->xc = p->x0[low] + along * p->dx[low];
        p->yc = p->y0[low] + along * p->dy[low];
        p->theta = p->angles[low];
    }
}

static int prepare(Model *p)
{
    int ok = 1;
    if (p->path == LINE_PATH) {
        double direction = p->angle * (NATIVE_PI / 180.0); /* math.radians */
        double vx[2], vy[2];
        vx[0] = vy[0] = 0.0;
        vx[1] = p->length * cos(direction);
        vy[1] = p->length * sin(direction);
        ok = polyline(p, 1, vx, vy);
    } else if (p->path == POLYGON_PATH) {
        ok = polygon(p);
    } else if (p->path == CIRCLE_PATH) {
        free_path(p);
        p->path_length = 2.0 * NATIVE_PI * p->radius;
    } else {
        double vx[3], vy[3];
        vx[0] = vy[0] = vy[1] = 0.0;
        vx[1] = vx[2] = vy[2] = p->length;
        ok = polyline(p, 2, vx, vy);
    }
    if (!ok)
        return 0;
    p->speed = p->feedrate * 1000.0 / 60.0;
    publish(p, p->start_time);
    return 1;
}

static int on_circle(const Model *p) { return p->path == POLYGON_PATH || p->path == CIRCLE_PATH; }

int model_instantiate(Instance *instance, const char *resources, void **model)
{
    Model *p = calloc(1, sizeof *p);
    (void)resources;
    if (!p) {
        layer_log(instance, 3, "out of memory");
        return 0;
    }
    p->instance = instance;
    p->path = START_path;
    p->feedrate = START_feedrate;
    p->angle = START_angle;
    p->length = START_length;
    p->radius = START_radius;
    p->sides = START_sides;
    *model = p;
    return 1;
}

void model_free(void *model)
{
    free_path(model);
    free(model);
}

int model_setup_experiment(void *model, double start_time)
{
    ((Model *)model)->start_time = start_time;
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
        case VR_xc: value[i] = p->xc; break;
        case VR_yc: value[i] = p->yc; break;
        case VR_path_type: value[i] = p->path == CIRCLE_PATH ? 1.0 : 0.0; break;
        case VR_theta: value[i] = p->theta; break;
        case VR_R: value[i] = on_circle(p) ? p->radius : 0.0; break;
        case VR_xc0: value[i] = 0.0; break;
        case VR_yc0: value[i] = on_circle(p) ? p->radius : 0.0; break;
        case VR_feedrate: value[i] = p->feedrate; break;
        case VR_angle: value[i] = p->angle; break;
        case VR_length: value[i] = p->length; break;
        case VR_radius: value[i] = p->radius; break;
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
    size_t i;
    for (i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_feedrate: p->feedrate = value[i]; break;
        case VR_angle: p->angle = value[i]; break;
        case VR_length: p->length = value[i]; break;
        case VR_radius: p->radius = value[i]; break;
        default:
            layer_log(p->instance, 3, "no settable Real variable has value reference %u", vr[i]);
            return 0;
        }
    }
    return nvr > 0 && p->initialising ? prepare(p) : 1;
}

int model_get_integer(void *model, const unsigned int vr[], size_t nvr, int value[])
{
    Model *p = model;
    size_t i;
    for (i = 0; i < nvr; i++) {
        if (vr[i] == VR_path)
            value[i] = p->path;
        else if (vr[i] == VR_sides)
            value[i] = p->sides;
        else {
            layer_log(p->instance, 3, "no Integer variable has value reference %u", vr[i]);
            return 0;
        }
    }
    return 1;
}

int model_set_integer(void *model, const unsigned int vr[], size_t nvr, const int value[])
{
    Model *p = model;
    size_t i;
    for (i = 0; i < nvr; i++) {
        if (vr[i] == VR_path)
            p->path = value[i];
        else if (vr[i] == VR_sides)
            p->sides = value[i];
        else {
            layer_log(p->instance, 3, "no settable Integer variable has value reference %u", vr[i]);
            return 0;
        }
    }
    return nvr > 0 && p->initialising ? prepare(p) : 1;
}

int model_do_step(void *model, double time, double h)
{
    publish(model, time + h);
    return 1;
}

int model_save_state(void *model, StateBuffer *buffer)
{
    Model *p = model;
    if (state_put_double(buffer, p->time))
        return 1;
    layer_log(p->instance, 3, "out of memory saving the state");
    return 0;
}

int model_load_state(void *model, const unsigned char *data, size_t size)
{
    static const char *const names[1] = {"time"};
    Model *p = model;
    StateReader reader;
    double time;
    if (!state_check_size(p->instance, MODEL_IDENTIFIER, STATE_SIZE(1, 0), size))
        return 0;
    reader.data = data;
    reader.size = size;
    reader.position = 0;
    time = state_get_double(&reader);
    if (!state_check_finite(p->instance, MODEL_IDENTIFIER, &time, names, 1))
        return 0;
    publish(p, time);
    return 1;
}
