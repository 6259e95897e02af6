#include "native_math.h"

#include <float.h>
#include <math.h>
#include <string.h>

/* ---------------------------------------------------------------------------------------------
 * Matrix exponential: scipy.linalg.expm's algorithm (Al-Mohy and Higham 2009, with exact 1-norms
 * as scipy uses below n = 400). Products are formed in the order scipy's BLAS calls form them.
 * ------------------------------------------------------------------------------------------- */

#define N2 (EXPM_MAX_N * EXPM_MAX_N)

static void multiply(int n, const double *a, const double *b, double *product)
{
    int i, j, k;
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) {
            double sum = 0.0;
            for (k = 0; k < n; k++)
                sum += a[i * n + k] * b[k * n + j];
            product[i * n + j] = sum;
        }
}

static double norm1(int n, const double *a)
{
    double largest = 0.0;
    int i, j;
    for (j = 0; j < n; j++) {
        double column = 0.0;
        for (i = 0; i < n; i++)
            column += fabs(a[i * n + j]);
        if (column > largest)
            largest = column;
    }
    return largest;
}

/* v <- |A|^T v, count times: the column sums of |A|^k grow out of a vector of ones. */
static void spin(int n, const double *abs_a, double *v, int count)
{
    double next[EXPM_MAX_N];
    int c, i, j;
    for (c = 0; c < count; c++) {
        for (j = 0; j < n; j++) {
            double sum = 0.0;
            for (i = 0; i < n; i++)
                sum += abs_a[i * n + j] * v[i];
            next[j] = sum;
        }
        memcpy(v, next, (size_t)n * sizeof *v);
    }
}

static double largest_entry(int n, const double *v)
{
    double largest = 0.0;
    int i;
    for (i = 0; i < n; i++)
        if (v[i] > largest)
            largest = v[i];
    return largest;
}

#define MAX_SCALING 1100 /* squarings: 2^-1100 of any finite norm is below the smallest double */

/* max(ceil(log2(ratio) / order), 0): the extra scaling the truncation error bound asks for, or
 * MAX_SCALING + 1 when ratio is infinite or needs more (scipy's int() of it raises there). A
 * nilpotent matrix gives ratio 0, log2 -inf: no extra scaling. */
static int extra_scaling(double ratio, double order)
{
    double steps = log2(ratio) / order;
    return !(steps > 0.0) ? 0 : steps <= MAX_SCALING ? (int)ceil(steps) : MAX_SCALING + 1;
}

/* The Pade order m and scaling s for a; fills a2, a4, a6 and a8 (m = 9) as the orders need them
 * and scales a, a2, a4, a6 by 2^-s, 4^-s, 16^-s, 64^-s when s > 0. 0 when a's norms are too large
 * for any scaling (an infinite norm: scipy raises OverflowError there). */
static int pick_pade_structure(int n, double *a, double *a2, double *a4, double *a6, double *a8,
                               int *m, int *s)
{
    static const double theta[5] = {1.495585217958292e-002, 2.539398330063230e-001,
                                    9.504178996162932e-001, 2.097847961257068e+000, 4.25};
    /* u |c_(2m+1)|^-1 ... as scipy writes them: u = 2^-53 times the Pade error coefficients */
    const double u = ldexp(1.0, -53);
    const double coeff[5] = {u * 100800.0, u * 10059033600.0, u * 4487938430976000.0,
                             u * 5914384781877411840000.0,
                             u * 113250775606021113483283660800000000.0};
    double abs_a[N2], v[EXPM_MAX_N], a10[N2];
    double norm_a, d4, d6, d8 = 0.0, d10, eta0, eta2 = 0.0, eta3, eta4;
    int i, k;

    for (i = 0; i < n * n; i++)
        abs_a[i] = fabs(a[i]);
    for (i = 0; i < n; i++)
        v[i] = 1.0;
    spin(n, abs_a, v, 1);
    norm_a = largest_entry(n, v);

    multiply(n, a, a, a2);
    multiply(n, a2, a2, a4);
    multiply(n, a2, a4, a6);
    d4 = pow(norm1(n, a4), 0.25);
    d6 = pow(norm1(n, a6), 1.0 / 6.0);
    eta0 = fmax(d4, d6);
    *s = 0;

    /* Pade orders 3, 5, 7 and 9 in turn, each with |A|^(2m+1)'s column sums: v spun on by 6, then 4 */
    for (k = 0; k < 4; k++) {
        int order = 3 + 2 * k;
        if (k == 2) {
            multiply(n, a4, a4, a8);
            d8 = pow(norm1(n, a8), 0.125);
            eta2 = fmax(d6, d8);
        }
        spin(n, abs_a, v, k == 0 ? 6 : 4);
        if ((k < 2 ? eta0 : eta2) < theta[k]
            && extra_scaling(largest_entry(n, v) / norm_a / coeff[k], 2.0 * order) == 0) {
            *m = order;
            return 1;
        }
    }

    multiply(n, a4, a6, a10);
    d10 = pow(norm1(n, a10), 0.1);
    eta3 = fmax(d8, d10);
    eta4 = fmin(eta2, eta3);
    *s = extra_scaling(eta4 / theta[4], 1.0);
    if (*s > MAX_SCALING)
        return 0;
    if (*s != 0) {
        double scale = pow(2.0, -*s);
        for (i = 0; i < n * n; i++)
            abs_a[i] *= scale;
        scale = pow(2.0, -19.0 * *s); /* v holds |A|^19's column sums */
        for (i = 0; i < n; i++)
            v[i] *= scale;
        norm_a *= pow(2.0, -*s);
    }
    spin(n, abs_a, v, 8);
    *s += extra_scaling(largest_entry(n, v) / norm_a / coeff[4], 26.0);
    if (*s > MAX_SCALING)
        return 0;
    *m = 13;
    if (*s != 0) {
        double s0 = pow(2.0, -*s), s1 = pow(4.0, -*s), s2 = pow(16.0, -*s), s3 = pow(64.0, -*s);
        for (i = 0; i < n * n; i++) {
            a[i] *= s0;
            a2[i] *= s1;
            a4[i] *= s2;
            a6[i] *= s3;
        }
    }
    return 1;
}

/* Solve (in place) lhs X = rhs for X (n x n), Gaussian elimination with partial pivoting. */
static int solve(int n, double *lhs, double *rhs)
{
    int i, j, k;
    for (k = 0; k < n; k++) {
        int pivot = k;
        for (i = k + 1; i < n; i++)
            if (fabs(lhs[i * n + k]) > fabs(lhs[pivot * n + k]))
                pivot = i;
        if (lhs[pivot * n + k] == 0.0)
            return 0;
        if (pivot != k)
            for (j = 0; j < n; j++) {
                double t = lhs[k * n + j];
                lhs[k * n + j] = lhs[pivot * n + j];
                lhs[pivot * n + j] = t;
                t = rhs[k * n + j];
                rhs[k * n + j] = rhs[pivot * n + j];
                rhs[pivot * n + j] = t;
            }
        for (i = k + 1; i < n; i++) {
            double factor = lhs[i * n + k] / lhs[k * n + k];
            for (j = k + 1; j < n; j++)
                lhs[i * n + j] -= factor * lhs[k * n + j];
            for (j = 0; j < n; j++)
                rhs[i * n + j] -= factor * rhs[k * n + j];
        }
    }
    for (k = n - 1; k >= 0; k--)
        for (j = 0; j < n; j++) {
            double sum = rhs[k * n + j];
            for (i = k + 1; i < n; i++)
                sum -= lhs[k * n + i] * rhs[i * n + j];
            rhs[k * n + j] = sum / lhs[k * n + k];
        }
    return 1;
}

/* r_m(A) = (V - U)^-1 (V + U) = I + 2 (V - U)^-1 U from the (scaled) powers, into result. */
static int pade(int n, int m, const double *a, const double *a2, const double *a4,
                const double *a6, const double *a8, double *result)
{
    static const double b3[] = {120.0, 60.0, 12.0};
    static const double b5[] = {30240.0, 15120.0, 3360.0, 420.0, 30.0};
    static const double b7[] = {17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0};
    static const double b9[] = {17643225600.0, 8821612800.0, 2075673600.0, 302702400.0,
                                30270240.0, 2162160.0, 110880.0, 3960.0, 90.0};
    static const double b13[] = {64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                                 1187353796428800.0, 129060195264000.0, 10559470521600.0,
                                 670442572800.0, 33522128640.0, 1323241920.0, 40840800.0,
                                 960960.0, 16380.0, 182.0};
    double u[N2], v[N2], w[N2], inner[N2];
    int i, j, nn = n * n;

    if (m == 3) {
        multiply(n, a, a2, u);
        for (i = 0; i < nn; i++) {
            u[i] += b3[1] * a[i];
            v[i] = b3[2] * a2[i];
        }
        for (i = 0; i < n; i++)
            v[i * n + i] += b3[0];
    } else if (m == 5) {
        for (i = 0; i < nn; i++) {
            w[i] = a4[i] + b5[3] * a2[i];
            v[i] = b5[4] * a4[i] + b5[2] * a2[i];
        }
        for (i = 0; i < n; i++) {
            w[i * n + i] += b5[1];
            v[i * n + i] += b5[0];
        }
        multiply(n, a, w, u);
    } else if (m == 7) {
        for (i = 0; i < nn; i++) {
            w[i] = a6[i] + b7[5] * a4[i] + b7[3] * a2[i];
            v[i] = b7[6] * a6[i] + b7[4] * a4[i] + b7[2] * a2[i];
        }
        for (i = 0; i < n; i++) {
            w[i * n + i] += b7[1];
            v[i * n + i] += b7[0];
        }
        multiply(n, a, w, u);
    } else if (m == 9) {
        for (i = 0; i < nn; i++) {
            w[i] = a8[i] + b9[7] * a6[i] + b9[5] * a4[i] + b9[3] * a2[i];
            v[i] = b9[8] * a8[i] + b9[6] * a6[i] + b9[4] * a4[i] + b9[2] * a2[i];
        }
        for (i = 0; i < n; i++) {
            w[i * n + i] += b9[1];
            v[i * n + i] += b9[0];
        }
        multiply(n, a, w, u);
    } else {
        /* U = A (A6 (A6 + b11 A4 + b9 A2) + b7 A6 + b5 A4 + b3 A2 + b1 I) (+ A6, below),
         * V = A6 (b12 A6 + b10 A4 + b8 A2) + b6 A6 + b4 A4 + b2 A2 + b0 I */
        double high_u[N2], high_v[N2], low_u[N2];
        for (i = 0; i < nn; i++) {
            low_u[i] = b13[7] * a6[i] + b13[5] * a4[i] + b13[3] * a2[i];
            high_v[i] = b13[12] * a6[i] + b13[10] * a4[i] + b13[8] * a2[i];
            v[i] = b13[6] * a6[i] + b13[4] * a4[i] + b13[2] * a2[i];
            high_u[i] = a6[i] + b13[11] * a4[i] + b13[9] * a2[i];
        }
        for (i = 0; i < n; i++) {
            low_u[i * n + i] += b13[1];
            v[i * n + i] += b13[0];
        }
        multiply(n, a6, high_v, inner);
        for (i = 0; i < nn; i++)
            v[i] += inner[i];
        multiply(n, a6, high_u, inner);
        for (i = 0; i < nn; i++)
            inner[i] += low_u[i];
        multiply(n, a, inner, u);
        /* scipy (1.17) forms this last product as a BLAS update onto the buffer that still holds
         * A6, so its U carries an extra A6. It is far below the order-13 error bound (|A6| /
         * |b1 A| < 1e-13 where order 13 is chosen), and the twins agree to rounding only if this
         * U carries it too. */
        for (i = 0; i < nn; i++)
            u[i] += a6[i];
    }

    for (i = 0; i < nn; i++)
        v[i] -= u[i];
    if (!solve(n, v, u))
        return 0;
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++)
            result[i * n + j] = 2.0 * u[i * n + j] + (i == j ? 1.0 : 0.0);
    return 1;
}

/* Divided differences of exp on x (Higham's (10.42)): the first off-diagonal of exp of a
 * triangular matrix with diagonal x, per unit of the off-diagonal entry. */
static double exp_sinch(double x0, double x1)
{
    return x1 - x0 != 0.0 ? (exp(x1) - exp(x0)) / (x1 - x0) : exp(x0);
}

int expm_matrix(int n, const double *a, double *result)
{
    double scaled[N2], a2[N2], a4[N2], a6[N2], a8[N2], squared[N2];
    int lower = 0, upper = 0; /* bandwidths: how far from the diagonal the nonzeros reach */
    int i, j, m, s;

    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++)
            if (a[i * n + j] != 0.0) {
                if (i - j > lower)
                    lower = i - j;
                if (j - i > upper)
                    upper = j - i;
            }
    if (lower == 0 && upper == 0) {
        for (i = 0; i < n * n; i++)
            result[i] = 0.0;
        for (i = 0; i < n; i++)
            result[i * n + i] = exp(a[i * n + i]);
        return 1;
    }

    memcpy(scaled, a, (size_t)(n * n) * sizeof *a);
    if (!pick_pade_structure(n, scaled, a2, a4, a6, a8, &m, &s) || !pade(n, m, scaled, a2, a4, a6, a8, result))
        return 0;

    if (s != 0 && (lower == 0 || upper == 0)) {
        /* triangular: square, putting back the exactly known diagonal and first off-diagonal
         * (Code Fragment 2.1 of Al-Mohy and Higham) */
        int off = lower == 0 ? 1 : -1; /* the first superdiagonal of an upper triangular a */
        for (i = 0; i < n; i++)
            result[i * n + i] = exp(a[i * n + i] * pow(2.0, -s));
        for (j = s - 1; j >= 0; j--) {
            double scale = pow(2.0, -j);
            multiply(n, result, result, squared);
            memcpy(result, squared, (size_t)(n * n) * sizeof *result);
            for (i = 0; i < n; i++)
                result[i * n + i] = exp(a[i * n + i] * scale);
            for (i = 0; i + 1 < n; i++) {
                int row = off == 1 ? i : i + 1, column = off == 1 ? i + 1 : i;
                result[row * n + column] =
                    exp_sinch(a[i * n + i] * scale, a[(i + 1) * n + i + 1] * scale)
                    * (a[row * n + column] * scale);
            }
        }
    } else {
        for (j = 0; j < s; j++) {
            multiply(n, result, result, squared);
            memcpy(result, squared, (size_t)(n * n) * sizeof *result);
        }
    }
    if (lower == 0 || upper == 0)
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++)
                if (lower == 0 ? j < i : j > i)
                    result[i * n + j] = 0.0;
    return 1;
}

int zoh_discretise(int n, const double *a, const double *b, double h, double *ad, double *bd)
{
    double augmented[N2], exponential[N2];
    int size = n + 1, i, j;
    for (i = 0; i < size * size; i++)
        augmented[i] = 0.0;
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++)
            augmented[i * size + j] = a[i * n + j] * h;
        augmented[i * size + n] = b[i] * h;
    }
    if (!expm_matrix(size, augmented, exponential))
        return 0;
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++)
            ad[i * n + j] = exponential[i * size + j];
        bd[i] = exponential[i * size + n];
    }
    return 1;
}

/* ---------------------------------------------------------------------------------------------
 * Scalar root and minimum: scipy.optimize.brentq and fminbound, step for step.
 * ------------------------------------------------------------------------------------------- */

double brentq(double (*f)(double x, void *data), void *data, double xa, double xb, double xtol,
              double rtol, int *converged)
{
    double xpre = xa, xcur = xb, xblk = 0.0, fblk = 0.0, spre = 0.0, scur = 0.0;
    double fpre = f(xpre, data), fcur = f(xcur, data);
    int i;
    if (converged)
        *converged = 1;
    if (fpre == 0.0)
        return xpre;
    if (fcur == 0.0)
        return xcur;
    if (signbit(fpre) == signbit(fcur)) {
        if (converged)
            *converged = 0;
        return 0.0;
    }
    for (i = 0; i < 100; i++) {
        double delta, sbis;
        if (fpre != 0.0 && fcur != 0.0 && signbit(fpre) != signbit(fcur)) {
            xblk = xpre;
            fblk = fpre;
            spre = scur = xcur - xpre;
        }
        if (fabs(fblk) < fabs(fcur)) {
            xpre = xcur;
            xcur = xblk;
            xblk = xpre;
            fpre = fcur;
            fcur = fblk;
            fblk = fpre;
        }
        delta = (xtol + rtol * fabs(xcur)) / 2;
        sbis = (xblk - xcur) / 2;
        if (fcur == 0.0 || fabs(sbis) < delta)
            return xcur;
        if (fabs(spre) > delta && fabs(fcur) < fabs(fpre)) {
            double stry;
            if (xpre == xblk) {
                stry = -fcur * (xcur - xpre) / (fcur - fpre); /* secant */
            } else {                                          /* inverse quadratic */
                double dpre = (fpre - fcur) / (xpre - xcur), dblk = (fblk - fcur) / (xblk - xcur);
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre));
            }
            if (2 * fabs(stry) < fmin(fabs(spre), 3 * fabs(sbis) - delta)) {
                spre = scur;
                scur = stry;
            } else {
                spre = sbis;
                scur = sbis;
            }
        } else {
            spre = sbis;
            scur = sbis;
        }
        xpre = xcur;
        fpre = fcur;
        xcur += fabs(scur) > delta ? scur : (sbis > 0 ? delta : -delta);
        fcur = f(xcur, data);
    }
    if (converged)
        *converged = 0;
    return xcur;
}

static double sign_or_one(double x) /* np.sign(x) + (x == 0) */
{
    return x > 0.0 ? 1.0 : x < 0.0 ? -1.0 : 1.0;
}

double fminbound(double (*f)(double x, void *data), void *data, double x1, double x2, double xatol,
                 double *fmin_value)
{
    const double sqrt_eps = sqrt(2.2e-16), golden_mean = 0.5 * (3.0 - sqrt(5.0));
    double a = x1, b = x2;
    double fulc = a + golden_mean * (b - a), nfc = fulc, xf = fulc;
    double rat = 0.0, e = 0.0, x = xf;
    double fx = f(x, data), ffulc = fx, fnfc = fx;
    double xm = 0.5 * (a + b), tol1 = sqrt_eps * fabs(xf) + xatol / 3.0, tol2 = 2.0 * tol1;
    int evaluations = 1;

    while (fabs(xf - xm) > tol2 - 0.5 * (b - a) && evaluations < 500) {
        int golden = 1;
        double fu;
        if (fabs(e) > tol1) { /* try a parabola through the three best points */
            double r = (xf - nfc) * (fx - ffulc), q = (xf - fulc) * (fx - fnfc);
            double p = (xf - fulc) * q - (xf - nfc) * r;
            golden = 0;
            q = 2.0 * (q - r);
            if (q > 0.0)
                p = -p;
            q = fabs(q);
            r = e;
            e = rat;
            if (fabs(p) < fabs(0.5 * q * r) && p > q * (a - xf) && p < q * (b - xf)) {
                rat = (p + 0.0) / q;
                x = xf + rat;
                if (x - a < tol2 || b - x < tol2)
                    rat = tol1 * sign_or_one(xm - xf);
            } else {
                golden = 1;
            }
        }
        if (golden) {
            e = xf >= xm ? a - xf : b - xf;
            rat = golden_mean * e;
        }
        x = xf + sign_or_one(rat) * fmax(fabs(rat), tol1);
        fu = f(x, data);
        evaluations++;
        if (fu <= fx) {
            if (x >= xf)
                a = xf;
            else
                b = xf;
            fulc = nfc;
            ffulc = fnfc;
            nfc = xf;
            fnfc = fx;
            xf = x;
            fx = fu;
        } else {
            if (x < xf)
                a = x;
            else
                b = x;
            if (fu <= fnfc || nfc == xf) {
                fulc = nfc;
                ffulc = fnfc;
                nfc = x;
                fnfc = fu;
            } else if (fu <= ffulc || fulc == xf || fulc == nfc) {
                fulc = x;
                ffulc = fu;
            }
        }
        xm = 0.5 * (a + b);
        tol1 = sqrt_eps * fabs(xf) + xatol / 3.0;
        tol2 = 2.0 * tol1;
    }
    *fmin_value = fx;
    return xf;
}

/* ---------------------------------------------------------------------------------------------
 * Quadrature and least squares.
 * ------------------------------------------------------------------------------------------- */

/* P_n(x) and P_n'(x) by the three-term recurrence. */
static void legendre(int n, double x, double *value, double *slope)
{
    double p0 = 1.0, p1 = x;
    int k;
    for (k = 2; k <= n; k++) {
        double p2 = ((2.0 * k - 1.0) * x * p1 - (k - 1.0) * p0) / k;
        p0 = p1;
        p1 = p2;
    }
    *value = n == 0 ? 1.0 : p1;
    *slope = n == 0 ? 0.0 : n * (x * p1 - p0) / (x * x - 1.0);
}

void gauss_legendre(int count, double *nodes, double *weights)
{
    int i, half = (count + 1) / 2;
    for (i = 0; i < half; i++) {
        /* the i-th largest root, from Tricomi's estimate, polished by Newton to convergence */
        double x = cos(NATIVE_PI * (i + 0.75) / (count + 0.5)), value, slope;
        int iteration;
        for (iteration = 0; iteration < 100; iteration++) {
            double step;
            legendre(count, x, &value, &slope);
            step = value / slope;
            x -= step;
            if (fabs(step) <= 1e-16 * fabs(x))
                break;
        }
        legendre(count, x, &value, &slope);
        nodes[count - 1 - i] = x;
        nodes[i] = -x;
        weights[i] = weights[count - 1 - i] = 2.0 / ((1.0 - x * x) * slope * slope);
    }
    if (count % 2 == 1)
        nodes[count / 2] = 0.0; /* the middle root is exactly 0, as numpy's symmetrisation makes it */
}

int least_squares(int rows, int cols, double *matrix, double *target, double *x)
{
    int i, j, k;
    for (k = 0; k < cols; k++) {
        double norm = 0.0, alpha, vtv;
        for (i = k; i < rows; i++)
            norm = hypot(norm, matrix[i * cols + k]);
        if (norm == 0.0)
            return 0;
        alpha = matrix[k * cols + k] > 0.0 ? -norm : norm;
        /* Householder vector v = column - alpha e_k, kept in the column */
        matrix[k * cols + k] -= alpha;
        vtv = 0.0;
        for (i = k; i < rows; i++)
            vtv += matrix[i * cols + k] * matrix[i * cols + k];
        for (j = k + 1; j < cols; j++) {
            double dot = 0.0;
            for (i = k; i < rows; i++)
                dot += matrix[i * cols + k] * matrix[i * cols + j];
            dot = 2.0 * dot / vtv;
            for (i = k; i < rows; i++)
                matrix[i * cols + j] -= dot * matrix[i * cols + k];
        }
        {
            double dot = 0.0;
            for (i = k; i < rows; i++)
                dot += matrix[i * cols + k] * target[i];
            dot = 2.0 * dot / vtv;
            for (i = k; i < rows; i++)
                target[i] -= dot * matrix[i * cols + k];
        }
        matrix[k * cols + k] = alpha; /* R's diagonal */
        if (fabs(alpha) <= DBL_EPSILON * norm)
            return 0;
    }
    for (k = cols - 1; k >= 0; k--) {
        double sum = target[k];
        for (j = k + 1; j < cols; j++)
            sum -= matrix[k * cols + j] * x[j];
        x[k] = sum / matrix[k * cols + k];
    }
    return 1;
}

double python_mod(double x, double y)
{
    double mod = fmod(x, y);
    if (mod != 0.0) {
        if ((y < 0.0) != (mod < 0.0))
            mod += y;
    } else {
        mod = copysign(0.0, y);
    }
    return mod;
}

int check_sample_time(const Instance *instance, double step_size, double sample_time)
{
    if (fabs(step_size - sample_time) > 1e-9 * sample_time) {
        layer_log(instance, 3, "communication step %g s differs from sample_time = %g s, the step the "
                  "controller is discretised at; set sample_time to the communication step", step_size, sample_time);
        return 0;
    }
    return 1;
}
