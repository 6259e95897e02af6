/*
 * Numerics and state coding shared by the native models (models/<model>.c), C99 and libm only.
 *
 * Each routine follows the algorithm the Python twin gets from numpy or scipy, step for step
 * where the result depends on the steps (which Pade order and scaling expm picks, which points
 * brentq and fminbound visit), so the twins agree to rounding.
 */
#ifndef SERVO_NATIVE_MATH_H
#define SERVO_NATIVE_MATH_H

#include <stddef.h>
#include <stdint.h>

#include "fmu_layer.h"

#define NATIVE_PI 3.14159265358979323846

/* Largest matrix expm_matrix takes: the plant's augmented 5x5 with room to spare. */
#define EXPM_MAX_N 8

/* result = exp(a) for the row-major n x n matrix a, 1 <= n <= EXPM_MAX_N, as scipy.linalg.expm
 * computes it (Al-Mohy and Higham 2009: exact 1-norms pick the Pade order 3, 5, 7, 9 or 13 and the
 * scaling s; triangular matrices get their diagonal and first off-diagonal recomputed while
 * squaring). Returns 0 if the Pade denominator is singular (it never is for finite input). */
int expm_matrix(int n, const double *a, double *result);

/* Exact zero-order-hold step of dx/dt = A x + B u over h: Ad (n x n) and Bd (n) from the
 * exponential of [[A, B], [0, 0]] h. n + 1 <= EXPM_MAX_N. Returns expm_matrix's result. */
int zoh_discretise(int n, const double *a, const double *b, double h, double *ad, double *bd);

/* A root of f in [xa, xb] by scipy.optimize.brentq's algorithm with its stopping rule
 * (|step| < (xtol + rtol |x|) / 2), at most 100 iterations. f(xa) and f(xb) must differ in sign;
 * *converged (may be NULL) is 0 when they do not or the iterations run out. */
double brentq(double (*f)(double x, void *data), void *data, double xa, double xb, double xtol,
              double rtol, int *converged);

/* The minimiser of f on [x1, x2] by scipy.optimize.minimize_scalar(method="bounded")
 * (fminbound: golden section and parabolic steps), xatol its option, at most 500 evaluations.
 * *fmin gets f at the returned point. */
double fminbound(double (*f)(double x, void *data), void *data, double x1, double x2, double xatol,
                 double *fmin);

/* The count Gauss-Legendre nodes (ascending) and weights on [-1, 1], as numpy.polynomial.legendre
 * .leggauss gives them. */
void gauss_legendre(int count, double *nodes, double *weights);

/* The x (cols) minimising |M x - target| for the row-major rows x cols matrix M (rows >= cols,
 * full column rank), by Householder QR. M and target are overwritten. Returns 0 when M is
 * rank-deficient to working precision. */
int least_squares(int rows, int cols, double *matrix, double *target, double *x);

/* numpy's float mod: x - y floor(x / y) with the sign of y, as np.mod and Python's % give it. */
double python_mod(double x, double y);

/* fmu_glue.check_step: 1 when step_size is the sample time a controller's law is discretised at,
 * else 0 with the Python model's message logged. */
int check_sample_time(const Instance *instance, double step_size, double sample_time);

#endif
