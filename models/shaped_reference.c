/*
 * ShapedReference, native: the C twin of shaped_reference.py and the design in shaped_input.py
 * (paper 001, eqs. 10-11, Meckl and Seering), or the bang-bang rival with shaped = false.
 *
 * At initialisation it designs what the Python twin designs with numpy and scipy, by the same
 * algorithms: alpha_i = 2 x_i with tan x_i = x_i (brentq), the coefficients minimising eq. 11 by
 * least squares on Gauss-Legendre nodes of each half of the move, scaled to the peak force
 * (a grid, then fminbound), and the move time T_f at which the force, integrated twice over the
 * mass, travels x_f (a bracket grown by 5 %, then brentq).
 *
 * The Python twin evaluates its profile a block of 1000 samples at a time (to save numpy
 * overhead) on the grid origin + spacing j, j < 1000, and answers a time within 1e-9 spacing of
 * that grid with the grid point's value; the grid is the internal state. Here each output is the
 * profile's value at the same grid point, computed when asked: the bang-bang force jumps at
 * T_f / 2 and T_f, which paper 001's benchmark puts on the 1 ms grid, so a time one rounding away
 * from the grid point would give the other side's value.
 *
 * Outputs from t = 0, the start of the move: F_ref (N), r (m), v_ref (m/s), move_time (s).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model_info.h"
#include "native_math.h"

#define MAX_TERMS 20       /* shaped_input._MAX_TERMS, the declared range's upper end */
#define MAX_FREQUENCIES 100 /* shaped_input._MAX_FREQUENCIES */
#define BLOCK 1000                /* shaped_reference._BLOCK: samples on one grid */
#define FIRST_SPACING 1e-3        /* fmu_glue.COMMUNICATION_STEP: the first grid's spacing */

typedef struct {
    double alphas[MAX_TERMS], coefficients[MAX_TERMS]; /* coefficients in N */
} Derived;

/* --- eq. 10 and its integrals ------------------------------------------------------------- */

/* term_i(tau) of eq. 10 (order 0) or its first or second integral from 0 (orders 1, 2), as
 * shaped_input._terms writes them, from sin(a t) and cos(a t) and, for order 2, t^3: the profile
 * forms all three orders of a term from one sine and cosine. */
static double term_of(double a, double t, double sine, double cosine, double cube, int order)
{
    double body;
    if (order == 0)
        body = a * (0.5 - t) + sine - 0.5 * a * cosine;
    else if (order == 1)
        body = a * (0.5 * t - 0.5 * (t * t)) + (1.0 - cosine) / a - 0.5 * sine;
    else
        body = a * ((t * t) / 4.0 - cube / 6.0) + t / a - sine / (a * a) + (cosine - 1.0) / (2.0 * a);
    return body / (a * a);
}

static double term(double a, double t, int order)
{
    return term_of(a, t, sin(a * t), cos(a * t), order == 2 ? pow(t, 3.0) : 0.0, order);
}

static double series(const double *alphas, const double *coefficients, int count, double tau,
                     int order)
{
    double sum = 0.0;
    int i;
    for (i = 0; i < count; i++)
        sum += term(alphas[i], tau, order) * coefficients[i];
    return sum;
}

/* series() of orders 0, 1 and 2 at one tau, each sum as series() forms it (the profile's three
 * outputs at every step). */
static void series3(const double *alphas, const double *coefficients, int count, double tau,
                    double *force, double *velocity, double *position)
{
    double cube = pow(tau, 3.0), sum0 = 0.0, sum1 = 0.0, sum2 = 0.0;
    int i;
    for (i = 0; i < count; i++) {
        double a = alphas[i], sine = sin(a * tau), cosine = cos(a * tau);
        sum0 += term_of(a, tau, sine, cosine, cube, 0) * coefficients[i];
        sum1 += term_of(a, tau, sine, cosine, cube, 1) * coefficients[i];
        sum2 += term_of(a, tau, sine, cosine, cube, 2) * coefficients[i];
    }
    *force = sum0;
    *velocity = sum1;
    *position = sum2;
}

/* --- the design ---------------------------------------------------------------------------- */

static double tan_root_function(double x, void *data)
{
    (void)data;
    return sin(x) - x * cos(x);
}

/* ramp_sine_alphas: x_i lies in (i pi, i pi + pi/2), where sin x - x cos x changes sign once */
static void ramp_sine_alphas(int count, double *alphas)
{
    int i;
    for (i = 1; i <= count; i++)
        alphas[i - 1] = 2.0 * brentq(tan_root_function, NULL, i * NATIVE_PI,
                                     i * NATIVE_PI + NATIVE_PI / 2, 1e-14, 4 * 2.220446049250313e-16,
                                     NULL);
}

/* The nodes and weights of _half_interval_nodes(count): Gauss-Legendre of order count on [0, 1/2]
 * and on [1/2, 1], with the terms term_i(tau_k) of the design's alphas there, made once per design:
 * the move time's search asks for them some forty times, and they do not depend on the move time. */
typedef struct {
    int order, count;  /* count = 2 * order nodes */
    double *tau, *w;   /* count each */
    double *terms;     /* count * L: term_i(tau_k) at terms[k * L + i] */
} Nodes;

static int half_interval_nodes(const double *alphas, int L, Nodes *cache)
{
    int order = 64 + (int)ceil(alphas[L - 1]), i, k; /* _fit_node_count: alpha_L < 130 for L <= 20 */
    double *block;
    if (cache->order == order)
        return 1;
    block = realloc(cache->tau, (4 * (size_t)order + 2 * (size_t)order * (size_t)L) * sizeof *block);
    if (!block)
        return 0;
    cache->order = order;
    cache->count = 2 * order;
    cache->tau = block;
    cache->w = block + 2 * order;
    cache->terms = block + 4 * order;
    /* leggauss' nodes x and weights go where w will be; each pair is read before it is
     * overwritten with the two half-interval weights */
    gauss_legendre(order, cache->w, cache->w + order);
    for (i = 0; i < order; i++) {
        double x = cache->w[i], weight = cache->w[order + i];
        cache->tau[i] = 0.25 * (x + 1.0);
        cache->tau[order + i] = cache->tau[i] + 0.5;
        cache->w[i] = cache->w[order + i] = 0.25 * weight;
    }
    for (k = 0; k < cache->count; k++)
        for (i = 0; i < L; i++)
            cache->terms[k * L + i] = term(alphas[i], cache->tau[k], 0);
    return 1;
}

/* --- eq. 10's terms' transforms in closed form (shaped_input._term_transforms) ------------------ */

typedef struct {
    double re, im;
} Complex;

static Complex product(Complex a, Complex b)
{
    Complex z;
    z.re = a.re * b.re - a.im * b.im;
    z.im = a.re * b.im + a.im * b.re;
    return z;
}

static double sinc(double y) { return y == 0.0 ? 1.0 : sin(y) / y; }

/* (sin y - y cos y) / y^3, by its series below |y| = 0.1, where the difference cancels */
static double cubic_sinc(double y)
{
    double y2 = y * y;
    if (fabs(y) < 0.1)
        return 1.0 / 3.0 - y2 / 30.0 + y2 * y2 / 840.0 - y2 * y2 * y2 / 45360.0;
    return (sin(y) - y * cos(y)) / (y * y * y);
}

/* _exp_moments: int_0^1 exp(-j x tau) dtau (zeroth) and int_0^1 tau exp(-j x tau) dtau (first) */
static void exp_moments(double x, Complex *zeroth, Complex *first)
{
    double y = 0.5 * x, s = sinc(y);
    Complex phase, weights;
    phase.re = cos(y);
    phase.im = -sin(y);
    zeroth->re = phase.re * s;
    zeroth->im = phase.im * s;
    if (first != NULL) {
        weights.re = 0.5 * s;
        weights.im = -(0.5 * y * cubic_sinc(y));
        *first = product(phase, weights);
    }
}

/* Gamma(Omega) of the term of alpha a, from the moments at Omega (zeroth, first) */
static Complex term_transform(double a, double omega, Complex zeroth, Complex first)
{
    Complex below, above, z;
    double sine_re, sine_im, cosine_re, cosine_im;
    exp_moments(omega - a, &below, NULL);
    exp_moments(omega + a, &above, NULL);
    sine_re = 0.5 * (below.im - above.im); /* -j (below - above) / 2 */
    sine_im = -0.5 * (below.re - above.re);
    cosine_re = 0.5 * (below.re + above.re);
    cosine_im = 0.5 * (below.im + above.im);
    z.re = (a * (0.5 * zeroth.re - first.re) + sine_re - 0.5 * a * cosine_re) / (a * a);
    z.im = (a * (0.5 * zeroth.im - first.im) + sine_im - 0.5 * a * cosine_im) / (a * a);
    return z;
}

typedef struct {
    const double *alphas, *band;
    int terms, frequencies;
    double rho, x_f, F_peak, mass;
    double *scratch_coefficients;
    Nodes fit_nodes;
    double *peak_terms; /* term_i at peak_abs' grid, (20 L + 401) * L */
    int failed; /* out of memory or a rank-deficient least-squares problem */
} Design;

/* shape_coefficients: the B_i minimising eq. 11 for the dimensionless frequencies band * T. */
static int shape_coefficients(Design *d, double move_time, double *coefficients)
{
    const int L = d->terms, n = d->frequencies;
    const Nodes *fit = &d->fit_nodes;
    double *matrix, *target, root_rho = sqrt(d->rho);
    int rows, i, j, k, ok;

    if (!half_interval_nodes(d->alphas, L, &d->fit_nodes))
        return 0;
    rows = fit->count + 2 * n;
    matrix = malloc((size_t)rows * (size_t)(L + 1) * sizeof *matrix);
    if (!matrix)
        return 0;
    target = matrix + (size_t)rows * (size_t)L;
    for (k = 0; k < fit->count; k++) {
        double root_w = sqrt(fit->w[k]);
        for (i = 0; i < L; i++)
            matrix[k * L + i] = root_w * fit->terms[k * L + i];
        target[k] = root_w * (fit->tau[k] < 0.5 ? 1.0 : -1.0);
    }
    for (j = 0; j < n; j++) {
        double omega = d->band[j] * move_time, weight = root_rho * omega;
        Complex zeroth, first;
        exp_moments(omega, &zeroth, &first);
        for (i = 0; i < L; i++) {
            Complex gamma = term_transform(d->alphas[i], omega, zeroth, first);
            matrix[(fit->count + j) * L + i] = weight * gamma.re;
            matrix[(fit->count + n + j) * L + i] = weight * gamma.im;
        }
        target[fit->count + j] = target[fit->count + n + j] = 0.0;
    }
    ok = least_squares(rows, L, matrix, target, coefficients);
    free(matrix);
    return ok;
}

typedef struct {
    const double *alphas, *coefficients;
    int terms;
} Profile;

static double negative_abs_force(double tau, void *data)
{
    const Profile *p = data;
    return -fabs(series(p->alphas, p->coefficients, p->terms, tau, 0));
}

/* _peak_abs: max over [0, 1] of |sum B_i term_i|, a dense grid refined by fminbound; 0 when
 * out of memory */
static int peak_abs(Design *d, const double *coefficients, double *peak)
{
    const int L = d->terms, points = 20 * L + 401;
    double step = 1.0 / (points - 1), best_value = -1.0, refined;
    int i, k, best = 0;
    Profile profile;
    if (!d->peak_terms) { /* the grid's terms, the same for every move time */
        d->peak_terms = malloc((size_t)points * (size_t)L * sizeof *d->peak_terms);
        if (!d->peak_terms)
            return 0;
        for (k = 0; k < points; k++) {
            double tau = k == points - 1 ? 1.0 : k * step + 0.0; /* np.linspace's grid */
            for (i = 0; i < L; i++)
                d->peak_terms[k * L + i] = term(d->alphas[i], tau, 0);
        }
    }
    for (k = 0; k < points; k++) {
        double sum = 0.0, value;
        for (i = 0; i < L; i++)
            sum += d->peak_terms[k * L + i] * coefficients[i];
        value = fabs(sum);
        if (value > best_value) {
            best_value = value;
            best = k;
        }
    }
    profile.alphas = d->alphas;
    profile.coefficients = coefficients;
    profile.terms = L;
    fminbound(negative_abs_force, &profile, best > 0 ? (best - 1) * step + 0.0 : 0.0,
              best + 1 < points - 1 ? (best + 1) * step + 0.0 : 1.0, 1e-12, &refined);
    *peak = fmax(best_value, -refined);
    return 1;
}

/* normalised(T): peak-normalised coefficients and the travel factor int_0^1 (1 - tau) f dtau */
static int normalised(Design *d, double move_time, double *coefficients, double *factor)
{
    double peak;
    int i;
    if (!shape_coefficients(d, move_time, coefficients) || !peak_abs(d, coefficients, &peak))
        return 0;
    for (i = 0; i < d->terms; i++)
        coefficients[i] /= peak;
    *factor = series(d->alphas, coefficients, d->terms, 1.0, 2);
    return 1;
}

static double travel_error(double move_time, void *data)
{
    Design *d = data;
    double factor;
    if (!normalised(d, move_time, d->scratch_coefficients, &factor)) {
        d->failed = 1;
        return NAN;
    }
    return d->F_peak * (move_time * move_time) * factor / d->mass - d->x_f;
}

/* Python's repr of a float: the shortest digits that read back to it, in fixed notation for
 * decimal exponents in [-4, 16) (with a ".0" when whole) and scientific otherwise. */
static void python_repr(double x, char *text, size_t size)
{
    char digits[32], *mantissa_end;
    int precision, exponent, count, i;
    size_t used = 0;
    for (precision = 1; precision <= 17; precision++) {
        snprintf(digits, sizeof digits, "%.*e", precision - 1, x);
        if (strtod(digits, NULL) == x)
            break;
    }
    mantissa_end = strchr(digits, 'e');
    exponent = atoi(mantissa_end + 1);
    *mantissa_end = '\0';
    {   /* the significant digits alone, without sign and point */
        char *read = digits, *write = digits;
        if (*read == '-') {
            if (used + 1 < size)
                text[used++] = '-';
            read++;
        }
        for (; *read; read++)
            if (*read != '.')
                *write++ = *read;
        *write = '\0';
        count = (int)(write - digits);
    }
#define PUT(c) do { if (used + 1 < size) text[used++] = (c); } while (0)
    if (exponent < -4 || exponent >= 16) {
        PUT(digits[0]);
        if (count > 1) {
            PUT('.');
            for (i = 1; i < count; i++)
                PUT(digits[i]);
        }
        used += (size_t)snprintf(text + used, size - used, "e%c%02d", exponent < 0 ? '-' : '+',
                                 exponent < 0 ? -exponent : exponent);
        if (used >= size)
            used = size - 1;
    } else if (exponent >= 0) {
        for (i = 0; i <= exponent; i++)
            PUT(i < count ? digits[i] : '0');
        PUT('.');
        if (count > exponent + 1)
            for (i = exponent + 1; i < count; i++)
                PUT(digits[i]);
        else
            PUT('0');
    } else {
        PUT('0');
        PUT('.');
        for (i = 0; i < -exponent - 1; i++)
            PUT('0');
        for (i = 0; i < count; i++)
            PUT(digits[i]);
    }
#undef PUT
    text[used] = '\0';
}

/* shaped_input(): alpha_i, the coefficients (N) and the move time T_f (s) of the design, for
 * parameters inside the FMU's ranges; 0 (logged) where the Python twin raises. Not static: the
 * tests compare the design with scipy's. */
int shaped_design(const Instance *instance, int n_terms, int n, double omega_0, double gamma,
                  double rho, double x_f, double F_peak, double mass, double *alphas,
                  double *coefficients, double *move_time);

/* The move time T_f (s) at which the design travels d->x_f and its coefficients (N): a bracket
 * grown by 5 % from the bang-bang move time, then brentq. */
static int move_time_search(const Instance *instance, Design *d, double *coefficients,
                            double *move_time)
{
    double factor, low, high;
    int i, found = 0, converged;

    low = high = 2.0 * sqrt(d->x_f * d->mass / d->F_peak); /* the bang-bang move time */
    for (i = 0; i < 200 && !d->failed; i++) {
        high *= 1.05;
        if (travel_error(high, d) > 0.0) {
            found = 1;
            break;
        }
        low = high;
    }
    if (d->failed) {
        layer_log(instance, 3, "the shaped input's least-squares problem is singular or out of "
                  "memory (n_terms = %d, n = %d)", d->terms, d->frequencies);
        return 0;
    }
    if (!found) {
        char travel[32], weight[32];
        python_repr(d->x_f, travel, sizeof travel);
        python_repr(d->rho, weight, sizeof weight);
        layer_log(instance, 3, "no move time up to %.4g s reaches travel %s m; rho = %s may be "
                  "too large for n_terms = %d", high, travel, weight, d->terms);
        return 0;
    }
    *move_time = brentq(travel_error, d, low, high, 1e-12 * high, 1e-13, &converged);
    if (d->failed || !converged || !normalised(d, *move_time, coefficients, &factor)) {
        layer_log(instance, 3, "the shaped input's move time did not converge between %g s and "
                  "%g s", low, high);
        return 0;
    }
    for (i = 0; i < d->terms; i++)
        coefficients[i] *= d->F_peak;
    return 1;
}

int shaped_design(const Instance *instance, int n_terms, int n, double omega_0, double gamma,
                  double rho, double x_f, double F_peak, double mass, double *alphas,
                  double *coefficients, double *move_time)
{
    double band[MAX_FREQUENCIES], scratch[MAX_TERMS];
    Design d = {0};
    int i, ok;

    if (n == 1) {
        band[0] = omega_0;
    } else {
        double step = 2.0 / (n - 1);
        for (i = 0; i < n; i++) {
            double y = i == n - 1 ? 1.0 : i * step + -1.0; /* np.linspace(-1, 1, n) */
            band[i] = omega_0 * (1.0 + gamma / 100.0 * y);
        }
    }
    ramp_sine_alphas(n_terms, alphas);
    d.alphas = alphas;
    d.band = band;
    d.terms = n_terms;
    d.frequencies = n;
    d.rho = rho;
    d.x_f = x_f;
    d.F_peak = F_peak;
    d.mass = mass;
    d.scratch_coefficients = scratch;
    ok = move_time_search(instance, &d, coefficients, move_time);
    free(d.fit_nodes.tau);
    free(d.peak_terms);
    return ok;
}

/* --- the profile at a time ----------------------------------------------------------------- */

/* F_ref, v_ref and r at t (s) */
static void evaluate(Model *m, double t)
{
    const Derived *d = m->derived;
    ModelVariables *v = &m->v;
    double T = v->move_time;
    if (!v->shaped) { /* BangBangInput */
        double half = 0.5 * T, accel = v->F_peak / v->mass, clipped = fmin(fmax(t, 0.0), T);
        v->F_ref = t >= 0.0 && t < half ? v->F_peak : t >= half && t < T ? -v->F_peak : 0.0;
        v->v_ref = v->F_peak / v->mass * (clipped < half ? clipped : T - clipped);
        v->r = clipped < half ? 0.5 * accel * (clipped * clipped) : v->x_f - 0.5 * accel * ((T - clipped) * (T - clipped));
    } else {          /* ShapedInput */
        double tau = fmin(fmax(t / T, 0.0), 1.0), force = 0.0, velocity = 0.0, position = 0.0;
        if (t >= 0.0 && t <= T)
            series3(d->alphas, d->coefficients, v->n_terms, tau, &force, &velocity, &position);
        v->F_ref = force;
        v->v_ref = t < T ? T / v->mass * velocity : 0.0;
        v->r = t >= T ? v->x_f : t >= 0.0 ? T * T / v->mass * position : 0.0;
    }
}

/* ProfileLookahead._index: the grid point of time, or -1 when time is off the grid */
static double grid_index(const ModelState *s, double time)
{
    double ratio = s->grid_spacing > 0.0 ? (time - s->grid_origin) / s->grid_spacing : NAN, index;
    if (!(ratio > -1.0 && ratio < BLOCK))
        return -1.0;
    index = nearbyint(ratio); /* Python's round(): halves to even */
    return index >= 0.0 && index < BLOCK && fabs(s->grid_origin + s->grid_spacing * index - time) <= 1e-9 * s->grid_spacing
               ? index
               : -1.0;
}

int model_derive(Model *m)
{
    ModelVariables *v = &m->v;
    Derived *d = m->derived = model_memory(m, sizeof *d);
    if (d == NULL)
        return 0;
    if (v->shaped) {
        if (!shaped_design(m->instance, v->n_terms, v->n, v->omega_0, v->gamma, v->rho, v->x_f, v->F_peak, v->mass,
                           d->alphas, d->coefficients, &v->move_time))
            return 0;
    } else {
        v->move_time = 2.0 * sqrt(v->x_f * v->mass / v->F_peak);
    }
    m->s.grid_origin = m->start_time;
    m->s.grid_spacing = FIRST_SPACING;
    return 1;
}

/* ProfileLookahead.follow: a step of another spacing, or to a time off the grid, starts a new grid */
int model_step(Model *m, double time, double h)
{
    double end = time + h;
    if (fabs(h - m->s.grid_spacing) > 1e-9 * h || grid_index(&m->s, end) < 0.0) {
        m->s.grid_origin = end;
        m->s.grid_spacing = h;
    }
    return 1;
}

int model_outputs(Model *m, double time)
{
    double index = grid_index(&m->s, time);
    evaluate(m, index < 0.0 ? time : m->s.grid_origin + m->s.grid_spacing * index);
    return 1;
}
