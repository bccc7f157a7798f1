/*
 * ppoly.c -- scipy's PPoly evaluation and numpy's clip, mod and interp of one double (see ppoly.h).
 */
#include <math.h>
#include <stddef.h>

#include "ppoly.h"

/* numpy.clip of a float: NaN stays NaN. */
double nmpc_np_clip(double x, double lo, double hi)
{
    double v;
    if (isnan(x)) return x;
    v = x > lo ? x : lo;
    return v < hi ? v : hi;
}

/* numpy.mod (npy_remainder) of doubles: the result has the sign of b. */
double nmpc_np_mod(double a, double b)
{
    double mod = fmod(a, b);
    if (b == 0.0) return mod;
    if (mod != 0.0) {
        if ((b < 0.0) != (mod < 0.0)) mod += b;
    } else {
        mod = copysign(0.0, b);
    }
    return mod;
}

/* scipy find_interval: i with x[i] <= xval < x[i+1], the last interval closed; -1 outside without extrapolation. */
int nmpc_find_interval(const double *x, int nx, double xval, int extrapolate)
{
    int lo, hi;
    if (!(x[0] <= xval && xval <= x[nx - 1])) {
        if (xval < x[0] && extrapolate) return 0;
        if (xval > x[nx - 1] && extrapolate) return nx - 2;
        return -1;
    }
    if (xval == x[nx - 1]) return nx - 2;
    lo = 0;
    hi = nx - 2;
    while (lo < hi) {
        int mid = lo + (hi - lo + 1) / 2;
        if (x[mid] <= xval) lo = mid;
        else hi = mid - 1;
    }
    return lo;
}

/* PPoly.__call__ at one point: sum_k c_k (x - x_i)^k with the powers built up by multiplication. */
void nmpc_ppoly_eval(const ppoly *p, double xval, double *out)
{
    int i, d, kp, extrapolate = 1;
    double s;
    if (p->periodic) {
        xval = p->x[0] + nmpc_np_mod(xval - p->x[0], p->x[p->nx - 1] - p->x[0]);
        extrapolate = 0;
    }
    i = nmpc_find_interval(p->x, p->nx, xval, extrapolate);
    if (i < 0) {
        for (d = 0; d < p->dim; d++) out[d] = NAN;
        return;
    }
    s = xval - p->x[i];
    for (d = 0; d < p->dim; d++) {
        double res = 0.0, z = 1.0;
        for (kp = 0; kp < p->order; kp++) {
            size_t row = (size_t)(p->order - kp - 1) * (size_t)(p->nx - 1) + (size_t)i;
            res = res + p->c[row * (size_t)p->dim + (size_t)d] * z;
            if (kp < p->order - 1) z *= s;
        }
        out[d] = res;
    }
}

/* numpy.interp(x, xp, fp) for an increasing xp. */
double nmpc_np_interp(double x, const double *xp, const double *fp, int n)
{
    int j;
    double slope, r;
    if (isnan(x)) return x;
    if (x < xp[0]) return fp[0];
    if (x > xp[n - 1]) return fp[n - 1];
    j = nmpc_find_interval(xp, n, x, 0);
    if (x == xp[n - 1]) return fp[n - 1];
    if (xp[j] == x) return fp[j];
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]);
    r = slope * (x - xp[j]) + fp[j];
    if (isnan(r)) {
        r = slope * (x - xp[j + 1]) + fp[j + 1];
        if (isnan(r) && fp[j] == fp[j + 1]) r = fp[j];
    }
    return r;
}
