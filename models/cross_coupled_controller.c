/*
 * CrossCoupledController, native: the C twin of cross_coupled_controller.py (paper 002, Fig. 3,
 * eqs. 1-9): two axis PIDs and a cross-coupling PID on the estimated contour error,
 *
 *     eps = -C_x e_x + C_y e_y,   u_x = P_x(e_x) - C_x C_c(eps),   u_y = P_y(e_y) + C_y C_c(eps)
 *
 * with the coupling gains of eq. 8 on a line (path_type 0) and eq. 9 on a circle (path_type 1);
 * the Python twin's docstring derives them. The three PIDs are pid_law.c's backward Euler. Every
 * output is computed from the inputs when read; the laws advance in a step, which must be the
 * sample time. A path_type other than 0 or 1, or a circle with R <= 0, is refused where the
 * Python twin refuses it, with its message.
 *
 * Saved state: 18 doubles, the inputs xc, yc, xp, yp, path_type, theta, R, xc0, yc0, then the
 * integral, derivative and last error of the x, y and coupling laws.
 */
#include <math.h>
#include <stdlib.h>

#include "model_info.h"
#include "native_math.h"
#include "pid_law.h"

enum { XC, YC, XP, YP, PATH_TYPE, THETA, RADIUS, XC0, YC0, N_INPUTS };
enum { KPX, KIX, KDX, TAU_DX, KPY, KIY, KDY, TAU_DY, KPC, KIC, KDC, TAU_DC, SAMPLE_TIME,
       N_PARAMETERS };

typedef struct {
    const Instance *instance;
    double input[N_INPUTS];
    double parameter[N_PARAMETERS];
    int initialising;
    PIDLaw px, py, pc;
} Model;

typedef struct {
    double e_x, e_y, c_x, c_y; /* mm, mm, V/V, V/V */
    int circle;
} Coupling;

static void prepare(Model *p)
{
    const double *k = p->parameter, h = k[SAMPLE_TIME];
    pid_init(&p->px, k[KPX], k[KIX], k[KDX], k[TAU_DX], h);
    pid_init(&p->py, k[KPY], k[KIY], k[KDY], k[TAU_DY], h);
    pid_init(&p->pc, k[KPC], k[KIC], k[KDC], k[TAU_DC], h);
}

/* path_code: 1 on a circle, 0 on a line; -1 (logged) for any other path_type */
static int path_code(const Model *p)
{
    double path_type = p->input[PATH_TYPE];
    if (path_type == 0.0 || path_type == 1.0)
        return path_type == 1.0;
    layer_log(p->instance, 3, "path_type = %g is not a path code; allowed: 0 (line), 1 (circle)",
              path_type);
    return -1;
}

/* The axis errors and the gains of eq. 8 or 9; 0 (logged) where the Python twin raises. */
static int coupling(const Model *p, Coupling *c)
{
    const double *in = p->input;
    c->e_x = in[XC] - in[XP];
    c->e_y = in[YC] - in[YP];
    c->circle = path_code(p);
    if (c->circle < 0)
        return 0;
    if (!c->circle) {
        c->c_x = sin(in[THETA]);
        c->c_y = cos(in[THETA]);
        return 1;
    }
    if (!(in[RADIUS] > 0)) {
        layer_log(p->instance, 3, "R = %g mm on a circular path; allowed: (0, inf] mm", in[RADIUS]);
        return 0;
    }
    c->c_x = sin(in[THETA]) - c->e_x / (2 * in[RADIUS]);
    c->c_y = cos(in[THETA]) + c->e_y / (2 * in[RADIUS]);
    return 1;
}

static double linear_contour_error(double e_x, double e_y, double theta)
{
    return -e_x * sin(theta) + e_y * cos(theta);
}

/* vr's output into *value; 0 (logged) where the Python twin's getter raises */
static int output(const Model *p, unsigned int vr, double *value)
{
    const double *in = p->input;
    Coupling c;
    if (vr == VR_ex || vr == VR_ey) {
        *value = vr == VR_ex ? in[XC] - in[XP] : in[YC] - in[YP];
        return 1;
    }
    if (vr == VR_eps_exact) {
        int circle = path_code(p);
        if (circle < 0)
            return 0;
        *value = circle ? hypot(in[XP] - in[XC0], in[YP] - in[YC0]) - in[RADIUS]
                        : linear_contour_error(in[XC] - in[XP], in[YC] - in[YP], in[THETA]);
        return 1;
    }
    if (!coupling(p, &c))
        return 0;
    if (vr == VR_eps) {
        /* eq. 5 on a circle (written as circular_contour_error is), eq. 1 on a line */
        double r = in[RADIUS], theta = in[THETA];
        *value = c.circle ? -c.e_x * (sin(theta) - c.e_x / (2 * r)) + c.e_y * (cos(theta) + c.e_y / (2 * r))
                          : linear_contour_error(c.e_x, c.e_y, theta);
    } else {
        double u_c = pid_output(&p->pc, -c.c_x * c.e_x + c.c_y * c.e_y);
        *value = vr == VR_ux ? pid_output(&p->px, c.e_x) - c.c_x * u_c
                             : pid_output(&p->py, c.e_y) + c.c_y * u_c;
    }
    return 1;
}

static int input_slot(unsigned int vr)
{
    switch (vr) {
    case VR_xc: return XC;
    case VR_yc: return YC;
    case VR_xp: return XP;
    case VR_yp: return YP;
    case VR_path_type: return PATH_TYPE;
    case VR_theta: return THETA;
    case VR_R: return RADIUS;
    case VR_xc0: return XC0;
    case VR_yc0: return YC0;
    default: return -1;
    }
}

static int parameter_slot(unsigned int vr)
{
    switch (vr) {
    case VR_Kpx: return KPX;
    case VR_Kix: return KIX;
    case VR_Kdx: return KDX;
    case VR_tau_dx: return TAU_DX;
    case VR_Kpy: return KPY;
    case VR_Kiy: return KIY;
    case VR_Kdy: return KDY;
    case VR_tau_dy: return TAU_DY;
    case VR_Kpc: return KPC;
    case VR_Kic: return KIC;
    case VR_Kdc: return KDC;
    case VR_tau_dc: return TAU_DC;
    case VR_sample_time: return SAMPLE_TIME;
    default: return -1;
    }
}

int model_instantiate(Instance *instance, const char *resources, void **model)
{
    static const double inputs[N_INPUTS] = {START_xc, START_yc, START_xp, START_yp,
                                            START_path_type, START_theta, START_R, START_xc0,
                                            START_yc0};
    static const double parameters[N_PARAMETERS] = {
        START_Kpx, START_Kix, START_Kdx, START_tau_dx, START_Kpy, START_Kiy, START_Kdy,
        START_tau_dy, START_Kpc, START_Kic, START_Kdc, START_tau_dc, START_sample_time};
    Model *p = calloc(1, sizeof *p);
    int i;
    (void)resources;
    if (!p) {
        layer_log(instance, 3, "out of memory");
        return 0;
    }
    p->instance = instance;
    for (i = 0; i < N_INPUTS; i++)
        p->input[i] = inputs[i];
    for (i = 0; i < N_PARAMETERS; i++)
        p->parameter[i] = parameters[i];
    prepare(p);
    *model = p;
    return 1;
}

void model_free(void *model) { free(model); }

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
    prepare(p);
    return 1;
}

int model_exit_initialization(void *model)
{
    Model *p = model;
    prepare(p);
    p->initialising = 0;
    return 1;
}

int model_get_real(void *model, const unsigned int vr[], size_t nvr, double value[])
{
    Model *p = model;
    size_t i;
    for (i = 0; i < nvr; i++) {
        int input = input_slot(vr[i]), parameter = parameter_slot(vr[i]);
        if (input >= 0)
            value[i] = p->input[input];
        else if (parameter >= 0)
            value[i] = p->parameter[parameter];
        else if (vr[i] == VR_ux || vr[i] == VR_uy || vr[i] == VR_eps || vr[i] == VR_eps_exact
                 || vr[i] == VR_ex || vr[i] == VR_ey) {
            if (!output(p, vr[i], &value[i]))
                return 0;
        } else {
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
        int input = input_slot(vr[i]), parameter = parameter_slot(vr[i]);
        if (input >= 0) {
            p->input[input] = value[i];
        } else if (parameter >= 0) {
            p->parameter[parameter] = value[i];
            parameter_set = 1;
        } else {
            layer_log(p->instance, 3, "no settable Real variable has value reference %u", vr[i]);
            return 0;
        }
    }
    if (parameter_set && p->initialising)
        prepare(p);
    return 1;
}

int model_do_step(void *model, double time, double h)
{
    Model *p = model;
    Coupling c;
    (void)time;
    if (!pid_check_step(p->instance, h, p->parameter[SAMPLE_TIME]) || !coupling(p, &c))
        return 0;
    pid_advance(&p->px, c.e_x);
    pid_advance(&p->py, c.e_y);
    pid_advance(&p->pc, -c.c_x * c.e_x + c.c_y * c.e_y);
    return 1;
}

int model_save_state(void *model, StateBuffer *buffer)
{
    Model *p = model;
    int ok = 1, i;
    for (i = 0; ok && i < N_INPUTS; i++)
        ok = state_put_double(buffer, p->input[i]);
    if (ok && pid_save(&p->px, buffer) && pid_save(&p->py, buffer) && pid_save(&p->pc, buffer))
        return 1;
    layer_log(p->instance, 3, "out of memory saving the state");
    return 0;
}

int model_load_state(void *model, const unsigned char *data, size_t size)
{
    static const char *const names[N_INPUTS + 9] = {
        "xc", "yc", "xp", "yp", "path_type", "theta", "R", "xc0", "yc0",
        "x integral", "x derivative", "x last error", "y integral", "y derivative",
        "y last error", "coupling integral", "coupling derivative", "coupling last error"};
    Model *p = model;
    StateReader reader;
    double values[N_INPUTS + 9];
    int i;
    if (!state_check_size(p->instance, MODEL_IDENTIFIER, STATE_SIZE(N_INPUTS + 9, 0), size))
        return 0;
    reader.data = data;
    reader.size = size;
    reader.position = 0;
    for (i = 0; i < N_INPUTS + 9; i++)
        values[i] = state_get_double(&reader);
    if (!state_check_finite(p->instance, MODEL_IDENTIFIER, values, names, N_INPUTS + 9))
        return 0;
    if (!(values[PATH_TYPE] >= 0.0 && values[PATH_TYPE] <= 1.0)) {
        layer_log(p->instance, 3, "%s state: path_type = %g is outside its range [0, 1]",
                  MODEL_IDENTIFIER, values[PATH_TYPE]);
        return 0;
    }
    for (i = 0; i < N_INPUTS; i++)
        p->input[i] = values[i];
    reader.position = STATE_SIZE(N_INPUTS, 0);
    pid_load(&p->px, &reader);
    pid_load(&p->py, &reader);
    pid_load(&p->pc, &reader);
    return 1;
}
