/*
 * ppoly.h -- piecewise polynomials as scipy.interpolate.PPoly evaluates them, and numpy's clip, mod and interp of
 * one double, with their semantics (intervals, extrapolation, NaN) reproduced step by step: what the reference
 * path (reference.c) and the reference horizon of the Python controller (planning.c) evaluate.
 */
#ifndef ODIN_NMPC_PPOLY_H
#define ODIN_NMPC_PPOLY_H

typedef struct {
    const double *x; /* breakpoints, strictly increasing */
    const double *c; /* c[(kp * (nx - 1) + i) * dim + d], highest order first */
    int nx, order, dim;
    int periodic;    /* extrapolate="periodic" (CubicSpline with periodic ends), else True */
} ppoly;

/* numpy.clip of a float: NaN stays NaN. */
double nmpc_np_clip(double x, double lo, double hi);

/* numpy.mod (npy_remainder) of doubles: the result has the sign of b. */
double nmpc_np_mod(double a, double b);

/* scipy find_interval: i with x[i] <= xval < x[i+1], the last interval closed; -1 outside without extrapolation. */
int nmpc_find_interval(const double *x, int nx, double xval, int extrapolate);

/* PPoly.__call__ at one point: sum_k c_k (x - x_i)^k with the powers built up by multiplication. */
void nmpc_ppoly_eval(const ppoly *p, double xval, double *out);

/* numpy.interp(x, xp, fp) for an increasing xp. */
double nmpc_np_interp(double x, const double *xp, const double *fp, int n);

#endif /* ODIN_NMPC_PPOLY_H */
