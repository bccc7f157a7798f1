/*
 * reference.c -- the reference path with its detours and its time law (see reference.h).
 *
 * Every step follows odin_cosim/control/reference.py and detour.py; where the
 * Python code calls numpy or scipy, the comment names the call and the code
 * does what it does (the same operations in the same order, so the results
 * agree to rounding; numpy's matrix products go through BLAS, whose order of
 * summation is the machine's, so bit equality is not promised).
 */
#include "reference.h"
#include "ppoly.h"

#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define REF_PI 3.141592653589793238462643383279502884
#define VERTICAL_TOL 1e-9         /* reference.py _VERTICAL_TOL */
#define DETOUR_HALF_WIDTH 3.0     /* detour.py */
#define DETOUR_MAX_AMPLITUDE 2.0  /* detour.py */
#define HEAD_ON_TOLERANCE 1e-6    /* detour.py */
#define MAX_PASSES 8              /* Detour(max_passes=8) */
#define MARGIN_TOL (-1e-4)        /* Detour: "worst >= -1e-4" */
#define MIN_SPEED 1e-12           /* reference.py: np.maximum(|P'|, 1e-12) */

struct odin_reference {
    int n;                   /* nodes of the arc-length grid */
    double speed;            /* m/s */
    double length;           /* path arc length (m) */
    double detoured_length;  /* reference_length (m) */
    double end_time;         /* s */
    double *s_grid;          /* n: path arc length at the nodes */
    double *time_grid;       /* n: time at the nodes */
    double *time_coef;       /* 4 x (n-1): _s_of_time */
    double *ref_coef;        /* 4 x (n-1) x 3: _reference_of_s */
    double *ref_yaw;         /* n: _ref_yaw_grid */
};

/* ------------------------------------------------------------------ small helpers */

static void set_error(char *error, size_t size, const char *fmt, ...)
{
    va_list ap;
    if (error == NULL || size == 0) return;
    va_start(ap, fmt);
    vsnprintf(error, size, fmt, ap);
    va_end(ap);
}

/* The shortest %g text that reads back as v, with ".0" on a whole number (like Python's repr). */
static const char *num_text(double v, char buf[40])
{
    int p;
    for (p = 1; p <= 17; p++) {
        snprintf(buf, 40, "%.*g", p, v);
        if (!isfinite(v) || strtod(buf, NULL) == v) break;
    }
    if (isfinite(v) && strpbrk(buf, ".,e") == NULL) strcat(buf, ".0");
    return buf;
}

static const char *vec_text(const double *v, char buf[128])
{
    char a[40], b[40], c[40];
    snprintf(buf, 128, "[%s, %s, %s]", num_text(v[0], a), num_text(v[1], b), num_text(v[2], c));
    return buf;
}

/* Python's min(a, b) and max(a, b) of floats: the first unless the second is strictly smaller / larger. */
static double py_min(double a, double b) { return b < a ? b : a; }
static double py_max(double a, double b) { return b > a ? b : a; }

/* numpy.nan_to_num(v, nan=0, posinf=0, neginf=0). */
static double finite_or_zero(double v) { return isfinite(v) ? v : 0.0; }

/* Python's round(x, 6): x * 10^6 rounded half-even (exactly, via the product's error term), / 10^6. */
static double py_round6(double x)
{
    double y, err, r, d;
    if (!isfinite(x) || fabs(x) >= 4.0e9) return x; /* no digit below 1e-6 left to round */
    y = x * 1e6;
    err = fma(x, 1e6, -y); /* x * 10^6 = y + err exactly */
    r = nearbyint(y);
    d = (y - r) + err;     /* the exact distance of x * 10^6 from r (|y - r| <= 0.5 is exact) */
    if (d > 0.5) r += 1.0;
    else if (d < -0.5) r -= 1.0;
    else if (d == 0.5 && fmod(r, 2.0) != 0.0) r += 1.0;
    else if (d == -0.5 && fmod(r, 2.0) != 0.0) r -= 1.0;
    return r / 1e6;
}

/* Sums in numpy's order for three components (add.reduce of 3 elements and 1-D dot: left to right). */
static double dot3(const double *a, const double *b) { return (a[0] * b[0] + a[1] * b[1]) + a[2] * b[2]; }
static double norm3(const double *a) { return sqrt(dot3(a, a)); }

/* numpy.cross of two 3-vectors. */
static void cross3(const double *a, const double *b, double *out)
{
    double c0 = a[1] * b[2] - a[2] * b[1];
    double c1 = a[2] * b[0] - a[0] * b[2];
    double c2 = a[0] * b[1] - a[1] * b[0];
    out[0] = c0;
    out[1] = c1;
    out[2] = c2;
}

/* The 5-point Gauss-Legendre rule: numpy.polynomial.legendre.leggauss(5), bit for bit. */
static double gl_node(int q)
{
    static const double x[5] = {-0x1.cff6ce0533a69p-1, -0x1.13b23fd99b705p-1, 0.0,
                                0x1.13b23fd99b705p-1, 0x1.cff6ce0533a69p-1};
    return x[q];
}

static double gl_sum(const double *f)
{
    static const double w[5] = {0x1.e539ec36e0393p-3, 0x1.ea1da25ae4158p-2, 0x1.23456789abcddp-1,
                                0x1.ea1da25ae4158p-2, 0x1.e539ec36e0393p-3};
    return (((f[0] * w[0] + f[1] * w[1]) + f[2] * w[2]) + f[3] * w[3]) + f[4] * w[4];
}

/* ------------------------------------------------------------------ piecewise polynomials (scipy PPoly) */

/* CubicHermiteSpline(x, y, dydx) coefficients (4 x (n-1) x dim); 0, or -1 when x is not strictly increasing
   or a value is not finite (scipy's ValueError). */
static int hermite_coef(const double *x, const double *y, const double *dydx, int n, int dim, double *c)
{
    int i, d;
    size_t m = (size_t)(n - 1) * (size_t)dim;
    for (i = 0; i < n; i++) {
        if (!isfinite(x[i])) return -1;
        if (i + 1 < n && !(x[i + 1] - x[i] > 0.0)) return -1;
        for (d = 0; d < dim; d++)
            if (!isfinite(y[(size_t)i * dim + d]) || !isfinite(dydx[(size_t)i * dim + d])) return -1;
    }
    for (i = 0; i < n - 1; i++) {
        double dx = x[i + 1] - x[i];
        for (d = 0; d < dim; d++) {
            size_t a = (size_t)i * dim + d, b = (size_t)(i + 1) * dim + d;
            double slope = (y[b] - y[a]) / dx;
            double t = (dydx[a] + dydx[b] - 2.0 * slope) / dx;
            c[a] = t / dx;
            c[m + a] = (slope - dydx[a]) / dx - t;
            c[2 * m + a] = dydx[a];
            c[3 * m + a] = y[a];
        }
    }
    return 0;
}

/* LAPACK dgtsv (reference implementation) on nrhs columns b[i + j * ldb]: 0, or the 1-based zero pivot. */
static int gtsv(int n, int nrhs, double *dl, double *d, double *du, double *b, int ldb)
{
    int i, j;
    double fact, temp;
#define B(r, col) b[(size_t)(r) + (size_t)(col) * (size_t)ldb]
    for (i = 0; i < n - 2; i++) {
        if (fabs(d[i]) >= fabs(dl[i])) {
            if (d[i] == 0.0) return i + 1;
            fact = dl[i] / d[i];
            d[i + 1] = d[i + 1] - fact * du[i];
            for (j = 0; j < nrhs; j++) B(i + 1, j) = B(i + 1, j) - fact * B(i, j);
            dl[i] = 0.0;
        } else {
            fact = d[i] / dl[i];
            d[i] = dl[i];
            temp = d[i + 1];
            d[i + 1] = du[i] - fact * temp;
            dl[i] = du[i + 1];
            du[i + 1] = -fact * dl[i];
            du[i] = temp;
            for (j = 0; j < nrhs; j++) {
                temp = B(i, j);
                B(i, j) = B(i + 1, j);
                B(i + 1, j) = temp - fact * B(i + 1, j);
            }
        }
    }
    if (n > 1) {
        i = n - 2;
        if (fabs(d[i]) >= fabs(dl[i])) {
            if (d[i] == 0.0) return i + 1;
            fact = dl[i] / d[i];
            d[i + 1] = d[i + 1] - fact * du[i];
            for (j = 0; j < nrhs; j++) B(i + 1, j) = B(i + 1, j) - fact * B(i, j);
        } else {
            fact = d[i] / dl[i];
            d[i] = dl[i];
            temp = d[i + 1];
            d[i + 1] = du[i] - fact * temp;
            du[i] = temp;
            for (j = 0; j < nrhs; j++) {
                temp = B(i, j);
                B(i, j) = B(i + 1, j);
                B(i + 1, j) = temp - fact * B(i + 1, j);
            }
        }
    }
    if (d[n - 1] == 0.0) return n;
    for (j = 0; j < nrhs; j++) {
        B(n - 1, j) = B(n - 1, j) / d[n - 1];
        if (n > 1) B(n - 2, j) = (B(n - 2, j) - du[n - 2] * B(n - 1, j)) / d[n - 2];
        for (i = n - 3; i >= 0; i--)
            B(i, j) = (B(i, j) - du[i] * B(i + 1, j) - dl[i] * B(i + 2, j)) / d[i];
    }
#undef B
    return 0;
}

/* solve_banded((1, 1), ab, rhs) on an n x n system given by its three bands (copied; rhs is n x 3 row-major,
   overwritten by the solution): 0, or -1 if singular. */
static int banded_solve(int n, const double *upper, const double *diag, const double *lower, double *rhs,
                        double *work)
{
    /* work: 3n (bands) + 3n (rhs, column-major) */
    double *du = work, *d = work + n, *dl = work + 2 * n, *b = work + 3 * n;
    int i, j, info;
    if (n == 1) { /* scipy: a 1 x 1 band is a division */
        for (j = 0; j < 3; j++) rhs[j] /= diag[0];
        return 0;
    }
    for (i = 0; i < n; i++) {
        d[i] = diag[i];
        if (i < n - 1) {
            du[i] = upper[i + 1]; /* ab[0, 1:] */
            dl[i] = lower[i];     /* ab[2, :-1] */
        }
        for (j = 0; j < 3; j++) b[i + j * n] = rhs[i * 3 + j];
    }
    info = gtsv(n, 3, dl, d, du, b, n);
    if (info != 0) return -1;
    for (i = 0; i < n; i++)
        for (j = 0; j < 3; j++) rhs[i * 3 + j] = b[i + j * n];
    return 0;
}

/* CubicSpline(x, y (n x 3), bc_type="natural" | "periodic") -> slopes s (n x 3); 0, -1 (singular) or -2 (no memory). */
static int spline_slopes(const double *x, const double *y, int n, int periodic, double *s)
{
    double *dx = NULL, *slope = NULL, *A0 = NULL, *A1 = NULL, *A2 = NULL, *b = NULL, *work = NULL;
    double *s1 = NULL, *s2 = NULL;
    int i, j, rc = -2;
    dx = malloc(sizeof(double) * (size_t)(n - 1));
    slope = malloc(sizeof(double) * 3 * (size_t)(n - 1));
    A0 = calloc((size_t)n, sizeof(double));
    A1 = calloc((size_t)n, sizeof(double));
    A2 = calloc((size_t)n, sizeof(double));
    b = calloc(3 * (size_t)n, sizeof(double));
    work = malloc(sizeof(double) * 6 * (size_t)n);
    s1 = calloc(3 * (size_t)n, sizeof(double));
    s2 = calloc(3 * (size_t)n, sizeof(double));
    if (!dx || !slope || !A0 || !A1 || !A2 || !b || !work || !s1 || !s2) goto done;
    rc = -1;
    for (i = 0; i < n - 1; i++) {
        dx[i] = x[i + 1] - x[i];
        for (j = 0; j < 3; j++) slope[i * 3 + j] = (y[(i + 1) * 3 + j] - y[i * 3 + j]) / dx[i];
    }
    if (periodic && n == 3) {
        /* t = (slope / dx).sum(0) / (1 / dx).sum(0) at every node */
        for (j = 0; j < 3; j++) {
            double t = (slope[j] / dx[0] + slope[3 + j] / dx[1]) / (1.0 / dx[0] + 1.0 / dx[1]);
            for (i = 0; i < 3; i++) s[i * 3 + j] = t;
        }
        rc = 0;
        goto done;
    }
    for (i = 1; i < n - 1; i++) A1[i] = 2.0 * (dx[i - 1] + dx[i]); /* the diagonal */
    for (i = 2; i < n; i++) A0[i] = dx[i - 2];                      /* the upper diagonal */
    for (i = 0; i < n - 2; i++) A2[i] = dx[i + 1];                  /* the lower diagonal */
    for (i = 1; i < n - 1; i++)
        for (j = 0; j < 3; j++)
            b[i * 3 + j] = 3.0 * (dx[i] * slope[(i - 1) * 3 + j] + dx[i - 1] * slope[i * 3 + j]);
    if (!periodic) {
        /* natural: bc (2, 0) at both ends */
        A1[0] = 2.0 * dx[0];
        A0[1] = dx[0];
        for (j = 0; j < 3; j++) b[j] = -0.0 + 3.0 * (y[3 + j] - y[j]);
        A1[n - 1] = 2.0 * dx[n - 2];
        A2[n - 2] = dx[n - 2];
        for (j = 0; j < 3; j++) b[(n - 1) * 3 + j] = 0.0 + 3.0 * (y[(n - 1) * 3 + j] - y[(n - 2) * 3 + j]);
        if (banded_solve(n, A0, A1, A2, b, work) != 0) goto done;
        memcpy(s, b, sizeof(double) * 3 * (size_t)n);
    } else {
        /* n - 1 unknowns; the condensed (n - 2) system solved for two right-hand sides */
        int m = n - 2;
        double a_m1_0 = dx[n - 3], a_m1_m2 = dx[n - 2], a_m1_m1 = 2.0 * (dx[n - 2] + dx[n - 3]);
        double a_m2_m1 = dx[n - 4], a_0_m1 = dx[0];
        A1[0] = 2.0 * (dx[n - 2] + dx[0]);
        A0[1] = dx[n - 2];
        for (j = 0; j < 3; j++) {
            b[j] = 3.0 * (dx[0] * slope[(n - 2) * 3 + j] + dx[n - 2] * slope[j]);
            b[(n - 2) * 3 + j] = 3.0 * (dx[n - 2] * slope[(n - 3) * 3 + j] + dx[n - 3] * slope[(n - 2) * 3 + j]);
        }
        memcpy(s1, b, sizeof(double) * 3 * (size_t)m);
        for (j = 0; j < 3; j++) {
            s2[j] = -a_0_m1;
            s2[(m - 1) * 3 + j] = -a_m2_m1;
        }
        if (banded_solve(m, A0, A1, A2, s1, work) != 0) goto done;
        if (banded_solve(m, A0, A1, A2, s2, work) != 0) goto done;
        for (j = 0; j < 3; j++) {
            double s_m1 = ((b[(n - 2) * 3 + j] - a_m1_0 * s1[j] - a_m1_m2 * s1[(m - 1) * 3 + j]) /
                           (a_m1_m1 + a_m1_0 * s2[j] + a_m1_m2 * s2[(m - 1) * 3 + j]));
            for (i = 0; i < m; i++) s[i * 3 + j] = s1[i * 3 + j] + s_m1 * s2[i * 3 + j];
            s[(n - 2) * 3 + j] = s_m1;
            s[(n - 1) * 3 + j] = s[j];
        }
    }
    rc = 0;
done:
    free(dx);
    free(slope);
    free(A0);
    free(A1);
    free(A2);
    free(b);
    free(work);
    free(s1);
    free(s2);
    return rc;
}

/* ------------------------------------------------------------------ the path and its arc length */

typedef struct {
    int m;            /* waypoints */
    int n;            /* nodes of the arc-length grid */
    double length;    /* path arc length */
    double *knots;    /* m */
    double *coef;     /* the spline: 4 x (m-1) x 3 */
    double *dcoef;    /* its first derivative: 3 x (m-1) x 3 */
    double *d2coef;   /* its second derivative: 2 x (m-1) x 3 */
    double *t_grid;   /* n: spline parameter at the nodes */
    double *s_grid;   /* n: arc length at the nodes */
    double *t_coef;   /* _t_of_s: 4 x (n-1) */
    double *pts;      /* n x 3: _node_points */
    double *tan;      /* n x 3: dspline / |dspline| at the nodes (the unit tangent, no NaN) */
    ppoly spline, dspline, d2spline, t_of_s;
} path_data;

static void path_free(path_data *p)
{
    free(p->knots);
    free(p->coef);
    free(p->dcoef);
    free(p->d2coef);
    free(p->t_grid);
    free(p->s_grid);
    free(p->t_coef);
    free(p->pts);
    free(p->tan);
}

/* ReferencePath._t: the spline parameter at arc length s (clamped to [0, length]). */
static double path_param(const path_data *p, double s)
{
    double u;
    nmpc_ppoly_eval(&p->t_of_s, nmpc_np_clip(s, 0.0, p->length), &u);
    return u;
}

/* finite(ReferencePath.tangent)(s): the unit tangent, 0 where it has none (a cusp). */
static void path_tangent(const path_data *p, double s, double out[3])
{
    double d[3], nrm;
    int i;
    nmpc_ppoly_eval(&p->dspline, path_param(p, s), d);
    nrm = norm3(d);
    for (i = 0; i < 3; i++) out[i] = finite_or_zero(d[i] / nrm);
}

/* finite(ReferencePath.curvature)(s): dt/ds = (P'' - (P''.P')/|P'|^2 P') / |P'|^2. */
static void path_curvature(const path_data *p, double s, double out[3])
{
    double u = path_param(p, s), d1[3], d2[3], n2, q;
    int i;
    nmpc_ppoly_eval(&p->dspline, u, d1);
    nmpc_ppoly_eval(&p->d2spline, u, d2);
    n2 = dot3(d1, d1);
    q = dot3(d2, d1) / n2;
    for (i = 0; i < 3; i++) out[i] = finite_or_zero((d2[i] - q * d1[i]) / n2);
}

/* The spline, the parameter grid, Gauss-Legendre arc lengths, t(s), the node points and tangents. */
static int path_build(path_data *p, const double *wp, int m, int k, char *error, size_t error_size)
{
    double *s = NULL, *inv_speed = NULL;
    int i, j, g, q, periodic, rc;
    size_t pieces = (size_t)(m - 1);
    p->m = m;
    p->n = (m - 1) * k + 1;
    p->knots = malloc(sizeof(double) * (size_t)m);
    p->coef = malloc(sizeof(double) * 12 * pieces);
    p->dcoef = malloc(sizeof(double) * 9 * pieces);
    p->d2coef = malloc(sizeof(double) * 6 * pieces);
    p->t_grid = malloc(sizeof(double) * (size_t)p->n);
    p->s_grid = malloc(sizeof(double) * (size_t)p->n);
    p->t_coef = malloc(sizeof(double) * 4 * (size_t)(p->n - 1));
    p->pts = malloc(sizeof(double) * 3 * (size_t)p->n);
    p->tan = malloc(sizeof(double) * 3 * (size_t)p->n);
    s = malloc(sizeof(double) * 3 * (size_t)m);
    inv_speed = malloc(sizeof(double) * (size_t)p->n);
    if (!p->knots || !p->coef || !p->dcoef || !p->d2coef || !p->t_grid || !p->s_grid || !p->t_coef || !p->pts ||
        !p->tan || !s || !inv_speed) {
        set_error(error, error_size, "out of memory building the reference path (%d grid nodes)", p->n);
        goto fail;
    }
    /* centripetal_knots: t_0 = 0, t_{i+1} = t_i + |P_{i+1} - P_i|^(1/2) (numpy.cumsum) */
    p->knots[0] = 0.0;
    for (i = 0; i + 1 < m; i++) {
        double d[3];
        for (j = 0; j < 3; j++) d[j] = wp[(i + 1) * 3 + j] - wp[i * 3 + j];
        p->knots[i + 1] = p->knots[i] + sqrt(norm3(d)); /* 0 + x = x: cumsum's first term */
    }
    if (!isfinite(p->knots[m - 1])) {
        set_error(error, error_size, "waypoints: the path's legs are too long to measure (a knot overflows)");
        goto fail;
    }
    /* _spline: periodic when 3+ points close the curve (numpy.array_equal of the ends), else natural */
    periodic = m >= 3 && wp[0] == wp[(m - 1) * 3] && wp[1] == wp[(m - 1) * 3 + 1] && wp[2] == wp[(m - 1) * 3 + 2];
    rc = spline_slopes(p->knots, wp, m, periodic, s);
    if (rc == -2) {
        set_error(error, error_size, "out of memory building the spline through %d waypoints", m);
        goto fail;
    }
    if (rc != 0 || hermite_coef(p->knots, wp, s, m, 3, p->coef) != 0) {
        set_error(error, error_size, "waypoints: the spline through them cannot be built (singular system)");
        goto fail;
    }
    /* PPoly.derivative: c[:-nu] times the rising factorials (3, 2, 1) and (6, 2) */
    for (i = 0; i < (int)(3 * pieces); i++) {
        p->dcoef[i] = p->coef[i] * 3.0;
        p->dcoef[3 * pieces + i] = p->coef[3 * pieces + i] * 2.0;
        p->dcoef[6 * pieces + i] = p->coef[6 * pieces + i] * 1.0;
        p->d2coef[i] = p->coef[i] * 6.0;
        p->d2coef[3 * pieces + i] = p->coef[3 * pieces + i] * 2.0;
    }
    p->spline = (ppoly){p->knots, p->coef, m, 4, 3, periodic};
    p->dspline = (ppoly){p->knots, p->dcoef, m, 3, 3, periodic};
    p->d2spline = (ppoly){p->knots, p->d2coef, m, 2, 3, periodic};

    /* the parameter grid: numpy.linspace(a, b, k, endpoint=False) per piece, then the last knot */
    for (i = 0; i + 1 < m; i++) {
        double a = p->knots[i], step = (p->knots[i + 1] - a) / (double)k;
        for (j = 0; j < k; j++) p->t_grid[i * k + j] = (double)j * step + a;
    }
    p->t_grid[p->n - 1] = p->knots[m - 1];
    /* arc length of each sub-interval by Gauss-Legendre (numpy.cumsum of the lengths) */
    p->s_grid[0] = 0.0;
    for (g = 0; g + 1 < p->n; g++) {
        double lo = p->t_grid[g], hi = p->t_grid[g + 1], half = 0.5 * (hi - lo), sp[5], d[3];
        for (q = 0; q < 5; q++) {
            nmpc_ppoly_eval(&p->dspline, (lo + half) + half * gl_node(q), d);
            sp[q] = norm3(d);
        }
        p->s_grid[g + 1] = p->s_grid[g] + half * gl_sum(sp);
    }
    p->length = p->s_grid[p->n - 1];
    /* speed_t = max(|P'(t)|, 1e-12); tangents = P' / speed_t; _t_of_s = Hermite(s, t, 1 / speed_t) */
    for (g = 0; g < p->n; g++) {
        double d[3], sp;
        nmpc_ppoly_eval(&p->dspline, p->t_grid[g], d);
        sp = norm3(d);
        sp = sp > MIN_SPEED ? sp : MIN_SPEED; /* numpy.maximum (no NaN here) */
        inv_speed[g] = 1.0 / sp;
        for (j = 0; j < 3; j++) p->tan[g * 3 + j] = d[j] / sp;
        nmpc_ppoly_eval(&p->spline, p->t_grid[g], p->pts + (size_t)g * 3);
    }
    if (hermite_coef(p->s_grid, p->t_grid, inv_speed, p->n, 1, p->t_coef) != 0) {
        set_error(error, error_size, "waypoints: the path's arc-length table is not increasing (degenerate path)");
        goto fail;
    }
    p->t_of_s = (ppoly){p->s_grid, p->t_coef, p->n, 4, 1, 0};
    free(s);
    free(inv_speed);
    return 0;
fail:
    free(s);
    free(inv_speed);
    return -1;
}

/* ------------------------------------------------------------------ the detour (detour.py Detour) */

typedef struct {
    double s0, w, a, n[3];
    int owner; /* obstacle of the bump */
} bump;

typedef struct {
    int j, k; /* obstacle, grid index of closest approach */
} entry;

typedef struct {
    entry *e;
    int n;
} cluster;

typedef struct {
    const path_data *p;
    int n_obs;
    const double *centers; /* n_obs x 3 */
    const double *keep;    /* n_obs: keep-out radii */
    double length, taper_length;
    bump *bumps;
    int n_bumps, cap_bumps;
    double *shifted;       /* n x 3 work: points + offset */
} detour;

/* _bump: (1 - u^2)^2 on |u| < 1 and its derivative. */
static void bump_fn(double u, double *phi, double *dphi)
{
    double w = fabs(u) < 1.0 ? 1.0 - u * u : 0.0;
    *phi = w * w;
    *dphi = -4.0 * u * w;
}

/* _taper: smoothstep ramps over the first and last taper_length, and its derivative. */
static void taper_fn(const detour *D, double s, double *tau, double *dtau)
{
    double ell = D->taper_length, a = nmpc_np_clip(s / ell, 0.0, 1.0), b = nmpc_np_clip((D->length - s) / ell, 0.0, 1.0);
    double fa = a * a * (3.0 - 2.0 * a), fb = b * b * (3.0 - 2.0 * b);
    double da = (s > 0.0 && s < ell) ? 6.0 * a * (1.0 - a) / ell : 0.0;
    double db = (D->length - s > 0.0 && D->length - s < ell) ? -6.0 * b * (1.0 - b) / ell : 0.0;
    *tau = fa * fb;
    *dtau = da * fb + fa * db;
}

/* _support: whether s is inside some bump (elsewhere D and dD/ds are exactly 0). */
static int in_support(const detour *D, double s)
{
    int i;
    for (i = 0; i < D->n_bumps; i++)
        if (fabs((s - D->bumps[i].s0) / D->bumps[i].w) < 1.0) return 1;
    return 0;
}

/* Detour.offset at one arc length. */
static void detour_offset(const detour *D, double s, double out[3])
{
    double t[3], acc[3] = {0.0, 0.0, 0.0}, tau, dtau;
    int i, d;
    if (!in_support(D, s)) {
        out[0] = out[1] = out[2] = 0.0;
        return;
    }
    path_tangent(D->p, s, t);
    for (i = 0; i < D->n_bumps; i++) {
        const bump *bp = &D->bumps[i];
        double phi, dphi, tn;
        bump_fn((s - bp->s0) / bp->w, &phi, &dphi);
        tn = dot3(t, bp->n);
        for (d = 0; d < 3; d++) acc[d] += (bp->a * phi) * (bp->n[d] - tn * t[d]);
    }
    taper_fn(D, s, &tau, &dtau);
    for (d = 0; d < 3; d++) out[d] = acc[d] * tau;
}

/* Detour.derivative at one arc length. */
static void detour_derivative(const detour *D, double s, double out[3])
{
    double t[3], k[3], raw[3] = {0.0, 0.0, 0.0}, draw[3] = {0.0, 0.0, 0.0}, tau, dtau;
    int i, d;
    if (!in_support(D, s)) {
        out[0] = out[1] = out[2] = 0.0;
        return;
    }
    path_tangent(D->p, s, t);
    path_curvature(D->p, s, k);
    for (i = 0; i < D->n_bumps; i++) {
        const bump *bp = &D->bumps[i];
        double phi, dphi, tn, kn;
        bump_fn((s - bp->s0) / bp->w, &phi, &dphi);
        tn = dot3(t, bp->n);
        kn = dot3(k, bp->n);
        for (d = 0; d < 3; d++) {
            double across = bp->n[d] - tn * t[d];
            double d_across = -(kn * t[d] + tn * k[d]);
            raw[d] += (bp->a * phi) * across;
            draw[d] += (bp->a * dphi / bp->w) * across + (bp->a * phi) * d_across;
        }
    }
    taper_fn(D, s, &tau, &dtau);
    for (d = 0; d < 3; d++) out[d] = dtau * raw[d] + tau * draw[d];
}

static int push_bump(detour *D, double s0, double w, double a, const double n[3], int owner)
{
    bump *bp;
    if (D->n_bumps == D->cap_bumps) {
        int cap = D->cap_bumps ? 2 * D->cap_bumps : 16;
        bump *grown = realloc(D->bumps, sizeof(bump) * (size_t)cap);
        if (!grown) return -1;
        D->bumps = grown;
        D->cap_bumps = cap;
    }
    bp = &D->bumps[D->n_bumps++];
    bp->s0 = s0;
    bp->w = w;
    bp->a = a;
    bp->n[0] = n[0];
    bp->n[1] = n[1];
    bp->n[2] = n[2];
    bp->owner = owner;
    return 0;
}

/* _worst: the smallest |P + D - c_j| - keep_j on the grid, its obstacle j and node k (numpy.argmin order). */
static double detour_worst(detour *D, int *jw, int *kw)
{
    const path_data *p = D->p;
    double worst = INFINITY;
    int g, j, d, first = 1;
    *jw = *kw = -1;
    if (D->n_obs == 0) return INFINITY;
    for (g = 0; g < p->n; g++) {
        double off[3], *q = D->shifted + (size_t)g * 3;
        detour_offset(D, p->s_grid[g], off);
        for (d = 0; d < 3; d++) q[d] = p->pts[g * 3 + d] + off[d];
        for (j = 0; j < D->n_obs; j++) {
            double diff[3], margin;
            for (d = 0; d < 3; d++) diff[d] = q[d] - D->centers[j * 3 + d];
            margin = norm3(diff) - D->keep[j];
            if (first || margin < worst || (isnan(margin) && !isnan(worst))) {
                worst = margin;
                *jw = j;
                *kw = g;
                first = 0;
            }
        }
    }
    return worst;
}

/* The plan for one side n: each member's amplitude, the peak and the room left to the other obstacles.
   Returns 0, or -1 when n is along the path somewhere (no plan). */
static int plan_side(const detour *D, const entry *cl, int m, const double *P, const double *offsets,
                     const int *others, const double n[3], double *amps, double *peak, double *room)
{
    const path_data *p = D->p;
    int i, o, d;
    for (i = 0; i < m; i++) {
        const double *tk = p->tan + (size_t)cl[i].k * 3, *e = offsets + i * 3;
        double nk[3], nt = dot3(n, tk), nrm, en, rho = D->keep[cl[i].j], need;
        for (d = 0; d < 3; d++) nk[d] = n[d] - nt * tk[d];
        nrm = norm3(nk);
        if (nrm < 1e-9) return -1;
        for (d = 0; d < 3; d++) nk[d] = nk[d] / nrm;
        en = dot3(e, nk);
        need = -en + sqrt(py_max(rho * rho - dot3(e, e) + en * en, 0.0));
        amps[i] = py_max(need, 0.0);
    }
    *room = INFINITY;
    for (i = 0; i < m; i++) {
        double q[3], gap_min = INFINITY;
        int any = 0;
        for (d = 0; d < 3; d++) q[d] = P[i * 3 + d] + amps[i] * n[d];
        for (o = 0; o < D->n_obs; o++) {
            double diff[3], gap;
            if (!others[o]) continue;
            for (d = 0; d < 3; d++) diff[d] = D->centers[o * 3 + d] - q[d];
            gap = norm3(diff) - D->keep[o];
            /* numpy min: the smallest, NaN if any is NaN */
            if (!any || (!isnan(gap_min) && (isnan(gap) || gap < gap_min))) gap_min = gap;
            any = 1;
        }
        if (any) *room = py_min(*room, gap_min);
    }
    *peak = amps[0];
    for (i = 1; i < m; i++) *peak = py_max(*peak, amps[i]);
    return 0;
}

/* _add_cluster: one side for the whole cluster (members cl[0..m-1], their points P, m x 3); a bump per member. */
static int add_cluster(detour *D, const entry *cl, int m, const double *P)
{
    const path_data *p = D->p;
    double *offsets = NULL, *cand = NULL, *amps = NULL, *best_amps = NULL;
    int *others = NULL, i, o, d, nc = 0, have_best = 0, best_c = -1, rc = -1;
    double best_k1 = 0.0, best_k2 = 0.0, n0[3], b0[3], nrm;
    const double *t_first = p->tan + (size_t)cl[0].k * 3;
    static const double ez[3] = {0.0, 0.0, 1.0}, ex[3] = {1.0, 0.0, 0.0};
    offsets = malloc(sizeof(double) * 3 * (size_t)m);
    cand = malloc(sizeof(double) * 3 * (size_t)(m + 4));
    amps = malloc(sizeof(double) * (size_t)m);
    best_amps = malloc(sizeof(double) * (size_t)m);
    others = malloc(sizeof(int) * (size_t)(D->n_obs > 0 ? D->n_obs : 1));
    if (!offsets || !cand || !amps || !best_amps || !others) goto done;
    /* each member's offset across the path (exactly 0 when head-on); the unit ones are candidates */
    for (i = 0; i < m; i++) {
        const double *tk = p->tan + (size_t)cl[i].k * 3;
        double *e = offsets + i * 3, et;
        for (d = 0; d < 3; d++) e[d] = P[i * 3 + d] - D->centers[cl[i].j * 3 + d];
        et = dot3(e, tk);
        for (d = 0; d < 3; d++) e[d] = e[d] - et * tk[d];
        if (!(norm3(e) >= HEAD_ON_TOLERANCE)) e[0] = e[1] = e[2] = 0.0;
    }
    for (i = 0; i < m; i++) {
        const double *e = offsets + i * 3;
        nrm = norm3(e);
        if (nrm >= HEAD_ON_TOLERANCE) {
            for (d = 0; d < 3; d++) cand[nc * 3 + d] = e[d] / nrm;
            nc++;
        }
    }
    /* then +-n0 and +-b0: n0 = z x t (t x x on a vertical tangent), b0 = t x n0 */
    cross3(ez, t_first, n0);
    if (norm3(n0) < 0.1) cross3(t_first, ex, n0);
    nrm = norm3(n0);
    for (d = 0; d < 3; d++) n0[d] = n0[d] / nrm;
    cross3(t_first, n0, b0);
    for (d = 0; d < 3; d++) {
        cand[nc * 3 + d] = n0[d];
        cand[(nc + 1) * 3 + d] = -n0[d];
        cand[(nc + 2) * 3 + d] = b0[d];
        cand[(nc + 3) * 3 + d] = -b0[d];
    }
    nc += 4;
    for (o = 0; o < D->n_obs; o++) others[o] = 1;
    for (i = 0; i < m; i++) others[cl[i].j] = 0;
    /* the smallest detour that runs into no other obstacle; then most room; then the fixed order */
    for (i = 0; i < nc; i++) {
        double peak, room, k1, k2;
        if (plan_side(D, cl, m, P, offsets, others, cand + i * 3, amps, &peak, &room) != 0) continue;
        k1 = py_round6(peak - py_min(room, 0.0));
        k2 = -py_round6(py_min(room, 1e3));
        if (!have_best || k1 < best_k1 || (k1 == best_k1 && k2 < best_k2)) {
            have_best = 1;
            best_k1 = k1;
            best_k2 = k2;
            best_c = i;
            memcpy(best_amps, amps, sizeof(double) * (size_t)m);
        }
    }
    if (have_best) {
        const double *n = cand + best_c * 3;
        int placed_from = D->n_bumps;
        for (i = 0; i < m; i++) {
            double s0 = p->s_grid[cl[i].k], w = DETOUR_HALF_WIDTH * D->keep[cl[i].j], amp = best_amps[i];
            double lifted = 0.0;
            int b;
            /* what the members before it already lift here (same side): only the rest is added */
            for (b = placed_from; b < D->n_bumps; b++) {
                double phi, dphi;
                bump_fn((s0 - D->bumps[b].s0) / D->bumps[b].w, &phi, &dphi);
                lifted = lifted + D->bumps[b].a * phi;
            }
            amp = amp - lifted;
            amp = py_min(amp, DETOUR_MAX_AMPLITUDE * D->keep[cl[i].j]);
            if (amp > 0.0 && push_bump(D, s0, w, amp, n, cl[i].j) != 0) goto done;
        }
    }
    rc = 0;
done:
    free(offsets);
    free(cand);
    free(amps);
    free(best_amps);
    free(others);
    return rc;
}

/* Add the clusters' bumps with the path's own points. */
static int add_clusters(detour *D, const cluster *cls, int ncl, double *rows)
{
    int c, i, d;
    for (c = 0; c < ncl; c++) {
        for (i = 0; i < cls[c].n; i++)
            for (d = 0; d < 3; d++) rows[i * 3 + d] = D->p->pts[(size_t)cls[c].e[i].k * 3 + d];
        if (add_cluster(D, cls[c].e, cls[c].n, rows) != 0) return -1;
    }
    return 0;
}

/* Sort a cluster's entries by (grid index, obstacle) (insertion sort: stable, like sorted()). */
static void sort_entries(entry *e, int n)
{
    int i, j;
    for (i = 1; i < n; i++) {
        entry x = e[i];
        for (j = i - 1; j >= 0 && (e[j].k > x.k || (e[j].k == x.k && e[j].j > x.j)); j--) e[j + 1] = e[j];
        e[j + 1] = x;
    }
}

static int uf_root(int *parent, int a)
{
    while (parent[a] != a) {
        parent[a] = parent[parent[a]];
        a = parent[a];
    }
    return a;
}

/* _clusters: entries whose keep-out spheres overlap and whose bumps overlap along the path, grouped in the
   order of their first entry. */
static int make_clusters(const detour *D, const entry *entries, int ne, cluster **out, int *nout)
{
    const double *sg = D->p->s_grid;
    int *parent = NULL, *group = NULL, *count = NULL, a, b, ng = 0, rc = -1;
    cluster *cls = NULL;
    *out = NULL;
    *nout = 0;
    if (ne == 0) return 0;
    parent = malloc(sizeof(int) * (size_t)ne);
    group = malloc(sizeof(int) * (size_t)ne);
    count = calloc((size_t)ne, sizeof(int));
    cls = calloc((size_t)ne, sizeof(cluster));
    if (!parent || !group || !count || !cls) goto done;
    for (a = 0; a < ne; a++) parent[a] = a;
    for (a = 0; a < ne; a++) {
        for (b = a + 1; b < ne; b++) {
            int ja = entries[a].j, jb = entries[b].j, d;
            double reach = D->keep[ja] + D->keep[jb], diff[3];
            for (d = 0; d < 3; d++) diff[d] = D->centers[ja * 3 + d] - D->centers[jb * 3 + d];
            if (norm3(diff) < reach && fabs(sg[entries[a].k] - sg[entries[b].k]) < DETOUR_HALF_WIDTH * reach) {
                int ra = uf_root(parent, a), rb = uf_root(parent, b);
                parent[rb] = ra;
            }
        }
    }
    for (a = 0; a < ne; a++) group[a] = -1;
    for (a = 0; a < ne; a++) {
        int r = uf_root(parent, a);
        if (group[r] < 0) group[r] = ng++;
        count[group[r]]++;
    }
    for (b = 0; b < ng; b++) {
        cls[b].e = malloc(sizeof(entry) * (size_t)count[b]);
        if (!cls[b].e) goto done;
    }
    for (a = 0; a < ne; a++) {
        cluster *c = &cls[group[uf_root(parent, a)]];
        c->e[c->n++] = entries[a];
    }
    for (b = 0; b < ng; b++) sort_entries(cls[b].e, cls[b].n);
    *out = cls;
    *nout = ng;
    cls = NULL;
    rc = 0;
done:
    if (cls) {
        for (b = 0; b < ne; b++) free(cls[b].e);
        free(cls);
    }
    free(parent);
    free(group);
    free(count);
    return rc;
}

static void free_clusters(cluster *cls, int n)
{
    int i;
    if (!cls) return;
    for (i = 0; i < n; i++) free(cls[i].e);
    free(cls);
}

/* Every stretch of the path inside a keep-out sphere: (obstacle, node of closest approach), by obstacle. */
static int find_entries(const detour *D, entry **out, int *nout)
{
    const path_data *p = D->p;
    entry *e = NULL;
    int ne = 0, cap = 0, j, g, d;
    for (j = 0; j < D->n_obs; j++) {
        int in_run = 0, best = -1;
        double best_dist = 0.0;
        for (g = 0; g <= p->n; g++) {
            int inside = 0;
            double dist = 0.0;
            if (g < p->n) {
                double diff[3];
                for (d = 0; d < 3; d++) diff[d] = p->pts[g * 3 + d] - D->centers[j * 3 + d];
                dist = norm3(diff);
                inside = dist < D->keep[j];
            }
            if (inside && (!in_run || dist < best_dist)) {
                best = g;
                best_dist = dist;
            }
            if (in_run && !inside) {
                if (ne == cap) {
                    entry *grown;
                    cap = cap ? 2 * cap : 16;
                    grown = realloc(e, sizeof(entry) * (size_t)cap);
                    if (!grown) {
                        free(e);
                        return -1;
                    }
                    e = grown;
                }
                e[ne].j = j;
                e[ne].k = best;
                ne++;
            }
            in_run = inside;
        }
    }
    *out = e;
    *nout = ne;
    return 0;
}

/* Detour.__init__: the clusters planned (and merged where their bumps meet inside an obstacle), then the
   repair passes. */
static int detour_build(detour *D)
{
    const path_data *p = D->p;
    const double *sg = p->s_grid;
    entry *entries = NULL;
    cluster *cls = NULL;
    int ne = 0, ncl = 0, it, done, rc = -1, i, c;
    double *rows = NULL;
    int *near = NULL;
    D->length = p->length;
    D->taper_length = py_min(1.0, p->length / 4.0);
    D->shifted = malloc(sizeof(double) * 3 * (size_t)p->n);
    if (!D->shifted) goto out;
    if (find_entries(D, &entries, &ne) != 0) goto out;
    /* the merges add at most one entry and one cluster each (ne + 1 of them) */
    rows = malloc(sizeof(double) * 3 * (size_t)(2 * ne + 2));
    near = malloc(sizeof(int) * (size_t)(2 * ne + 2));
    if (!rows || !near) goto out;
    if (make_clusters(D, entries, ne, &cls, &ncl) != 0) goto out;
    for (it = 0; it < ne + 1; it++) {
        double worst;
        int j, k, n_near = 0, n_merged = 0, has_j = 0, nkeep = 0;
        entry *merged;
        cluster *next;
        D->n_bumps = 0;
        if (add_clusters(D, cls, ncl, rows) != 0) goto out;
        worst = detour_worst(D, &j, &k);
        if (worst >= MARGIN_TOL) break;
        for (c = 0; c < ncl; c++) {
            near[c] = 0;
            for (i = 0; i < cls[c].n; i++) {
                int jj = cls[c].e[i].j, kk = cls[c].e[i].k;
                if (jj == j || fabs(sg[kk] - sg[k]) < DETOUR_HALF_WIDTH * D->keep[jj]) near[c] = 1;
            }
            if (near[c]) {
                n_near++;
                n_merged += cls[c].n;
            }
        }
        merged = malloc(sizeof(entry) * (size_t)(n_merged + 1));
        if (!merged) goto out;
        n_merged = 0;
        for (c = 0; c < ncl; c++)
            if (near[c])
                for (i = 0; i < cls[c].n; i++) {
                    merged[n_merged++] = cls[c].e[i];
                    if (cls[c].e[i].j == j) has_j = 1;
                }
        if (!has_j) {
            merged[n_merged].j = j;
            merged[n_merged].k = k;
            n_merged++;
        } else if (n_near < 2) {
            free(merged);
            break;
        }
        sort_entries(merged, n_merged);
        next = malloc(sizeof(cluster) * (size_t)(ncl - n_near + 1));
        if (!next) {
            free(merged);
            goto out;
        }
        for (c = 0; c < ncl; c++) {
            if (near[c]) free(cls[c].e);
            else next[nkeep++] = cls[c];
        }
        next[nkeep].e = merged;
        next[nkeep].n = n_merged;
        free(cls);
        cls = next;
        ncl = nkeep + 1;
    }
    for (done = 0; done <= MAX_PASSES; done++) {
        int j, k, b, mine = -1;
        double worst = detour_worst(D, &j, &k), best_dist = 0.0;
        if (worst >= MARGIN_TOL || done == MAX_PASSES) break;
        for (b = 0; b < D->n_bumps; b++) {
            double dist = fabs(sg[k] - D->bumps[b].s0);
            if (D->bumps[b].owner == j && dist < D->bumps[b].w && (mine < 0 || dist < best_dist)) {
                mine = b;
                best_dist = dist;
            }
        }
        if (mine >= 0) {
            double cap = DETOUR_MAX_AMPLITUDE * D->keep[j];
            if (D->bumps[mine].a >= cap) break; /* no bump of sensible size clears it */
            D->bumps[mine].a = py_min(D->bumps[mine].a - 1.2 * worst, cap);
        } else {
            entry one;
            double off[3];
            int d;
            one.j = j;
            one.k = k;
            detour_offset(D, sg[k], off);
            for (d = 0; d < 3; d++) rows[d] = p->pts[(size_t)k * 3 + d] + off[d];
            if (add_cluster(D, &one, 1, rows) != 0) goto out;
        }
    }
    rc = 0;
out:
    free(entries);
    free_clusters(cls, ncl);
    free(rows);
    free(near);
    return rc;
}

/* ------------------------------------------------------------------ yaw */

/* _yaw_from_tangents(tx, ty, unwrap=True): atan2, a vertical tangent keeping the previous yaw, numpy.unwrap. */
static void yaw_from_tangents(const double *tangents /* n x 3 */, int n, double *yaw)
{
    int g, last = -1;
    double cum = 0.0, prev_raw;
    for (g = 0; g < n; g++) {
        double tx = tangents[g * 3], ty = tangents[g * 3 + 1], y = atan2(ty, tx);
        if (hypot(tx, ty) > VERTICAL_TOL) {
            last = g;
            yaw[g] = y;
        } else {
            yaw[g] = last >= 0 ? yaw[last] : 0.0;
        }
    }
    /* numpy.unwrap: period 2 pi, discont pi */
    prev_raw = yaw[0];
    for (g = 1; g < n; g++) {
        double raw = yaw[g], dd = raw - prev_raw;
        double ddmod = nmpc_np_mod(dd - (-REF_PI), 2.0 * REF_PI) + (-REF_PI), ph;
        if (ddmod == -REF_PI && dd > 0.0) ddmod = REF_PI;
        ph = ddmod - dd;
        if (fabs(dd) < REF_PI) ph = 0.0;
        cum = g == 1 ? ph : cum + ph;
        yaw[g] = raw + cum;
        prev_raw = raw;
    }
}

/* ------------------------------------------------------------------ input checks */

static int check_number(const char *name, double v, double low, int low_open, char *error, size_t error_size)
{
    char buf[40];
    if (!isfinite(v)) {
        set_error(error, error_size, "%s=%s must be finite", name, num_text(v, buf));
        return -1;
    }
    if (low_open ? v <= low : v < low) {
        set_error(error, error_size, "%s=%s must be %s %g", name, num_text(v, buf), low_open ? ">" : ">=", low);
        return -1;
    }
    return 0;
}

static int check_inputs(const double *wp, int m, double speed, const double *centers, const double *radii,
                        int n_obs, double keep_out, double hull_radius, int k, char *error, size_t error_size)
{
    char b1[128], b2[40];
    int i, j;
    if (wp == NULL || m < 2) {
        set_error(error, error_size, "waypoints of shape (%d, 3) must have shape (m, 3) with m >= 2",
                  wp == NULL ? 0 : m);
        return -1;
    }
    for (i = 0; i < m; i++)
        for (j = 0; j < 3; j++)
            if (!isfinite(wp[i * 3 + j])) {
                set_error(error, error_size, "waypoints[%d]=%s must be finite", i, vec_text(wp + i * 3, b1));
                return -1;
            }
    for (i = 1; i < m; i++) {
        double d[3];
        for (j = 0; j < 3; j++) d[j] = wp[i * 3 + j] - wp[(i - 1) * 3 + j];
        if (norm3(d) == 0.0) {
            set_error(error, error_size, "waypoints[%d]=%s equals waypoints[%d]", i, vec_text(wp + i * 3, b1), i - 1);
            return -1;
        }
    }
    if (check_number("speed", speed, 0.0, 1, error, error_size) != 0) return -1;
    if (check_number("keep_out", keep_out, 0.0, 0, error, error_size) != 0) return -1;
    if (check_number("hull_radius", hull_radius, 0.0, 0, error, error_size) != 0) return -1;
    if (k < 4) {
        set_error(error, error_size, "samples_per_segment=%d must be >= 4", k);
        return -1;
    }
    if ((size_t)(m - 1) * (size_t)k > (size_t)(INT_MAX / 16)) { /* every index below fits an int */
        set_error(error, error_size, "samples_per_segment=%d is too large for %d waypoints", k, m);
        return -1;
    }
    if (n_obs < 0) {
        set_error(error, error_size, "n_obstacles=%d must be >= 0", n_obs);
        return -1;
    }
    if (n_obs > 0 && (centers == NULL || radii == NULL)) {
        set_error(error, error_size, "obstacles: %s is NULL but n_obstacles=%d", centers == NULL ? "centers" : "radii",
                  n_obs);
        return -1;
    }
    for (i = 0; i < n_obs; i++)
        for (j = 0; j < 3; j++)
            if (!isfinite(centers[i * 3 + j])) {
                set_error(error, error_size, "obstacles: centers[%d]=%s must be finite", i,
                          vec_text(centers + i * 3, b1));
                return -1;
            }
    for (i = 0; i < n_obs; i++)
        if (!(isfinite(radii[i]) && radii[i] > 0.0)) {
            set_error(error, error_size, "obstacles: radii[%d]=%s must be finite and > 0", i, num_text(radii[i], b2));
            return -1;
        }
    return 0;
}

/* ------------------------------------------------------------------ the reference */

void odin_reference_free(odin_reference *ref)
{
    if (!ref) return;
    free(ref->s_grid);
    free(ref->time_grid);
    free(ref->time_coef);
    free(ref->ref_coef);
    free(ref->ref_yaw);
    free(ref);
}

odin_reference *odin_reference_create(const double *waypoints, int n_waypoints, double speed,
                                      const double *centers, const double *radii, int n_obstacles,
                                      double keep_out, double hull_radius, int samples_per_segment,
                                      char *error, size_t error_size)
{
    path_data P;
    detour D;
    odin_reference *ref = NULL;
    double *keep = NULL, *ref_pts = NULL, *ref_tan = NULL, *stretch_inv = NULL;
    int n, g, q, j;
    memset(&P, 0, sizeof P);
    memset(&D, 0, sizeof D);
    if (error && error_size) error[0] = '\0';
    if (check_inputs(waypoints, n_waypoints, speed, centers, radii, n_obstacles, keep_out, hull_radius,
                     samples_per_segment, error, error_size) != 0)
        return NULL;
    if (path_build(&P, waypoints, n_waypoints, samples_per_segment, error, error_size) != 0) goto fail;
    n = P.n;

    /* the detour around the obstacles (none when keep_out is 0) */
    D.p = &P;
    D.n_obs = keep_out > 0.0 ? n_obstacles : 0;
    keep = malloc(sizeof(double) * (size_t)(D.n_obs > 0 ? D.n_obs : 1));
    ref = calloc(1, sizeof *ref);
    ref_pts = malloc(sizeof(double) * 3 * (size_t)n);
    ref_tan = malloc(sizeof(double) * 3 * (size_t)n);
    stretch_inv = malloc(sizeof(double) * (size_t)n);
    if (!keep || !ref || !ref_pts || !ref_tan || !stretch_inv) goto oom;
    for (j = 0; j < D.n_obs; j++) keep[j] = radii[j] + hull_radius + keep_out;
    D.centers = centers;
    D.keep = keep;
    if (detour_build(&D) != 0) goto oom;

    /* _reference_of_s: Hermite through the detoured points with the detoured tangents */
    ref->n = n;
    ref->speed = speed;
    ref->length = P.length;
    ref->s_grid = malloc(sizeof(double) * (size_t)n);
    ref->time_grid = malloc(sizeof(double) * (size_t)n);
    ref->time_coef = malloc(sizeof(double) * 4 * (size_t)(n - 1));
    ref->ref_coef = malloc(sizeof(double) * 12 * (size_t)(n - 1));
    ref->ref_yaw = malloc(sizeof(double) * (size_t)n);
    if (!ref->s_grid || !ref->time_grid || !ref->time_coef || !ref->ref_coef || !ref->ref_yaw) goto oom;
    memcpy(ref->s_grid, P.s_grid, sizeof(double) * (size_t)n);
    for (g = 0; g < n; g++) {
        double off[3], der[3];
        detour_offset(&D, P.s_grid[g], off);
        detour_derivative(&D, P.s_grid[g], der);
        for (j = 0; j < 3; j++) {
            ref_pts[g * 3 + j] = P.pts[g * 3 + j] + off[j];
            ref_tan[g * 3 + j] = P.tan[g * 3 + j] + der[j];
        }
    }
    if (hermite_coef(P.s_grid, ref_pts, ref_tan, n, 3, ref->ref_coef) != 0) {
        set_error(error, error_size, "the detoured reference is not finite (waypoints and obstacles too extreme)");
        goto fail;
    }
    yaw_from_tangents(ref_tan, n, ref->ref_yaw);

    /* the time law: dt/ds = |dP_d/ds| / speed by Gauss-Legendre; Hermite s(time) with ds/dt = speed / |dP_d/ds| */
    ref->time_grid[0] = 0.0;
    {
        double ref_s = 0.0;
        for (g = 0; g + 1 < n; g++) {
            double mid = 0.5 * (P.s_grid[g] + P.s_grid[g + 1]), half = 0.5 * (P.s_grid[g + 1] - P.s_grid[g]);
            double dpd[5], len;
            for (q = 0; q < 5; q++) {
                double s = mid + half * gl_node(q), t[3], der[3], v[3];
                path_tangent(&P, s, t);
                detour_derivative(&D, s, der);
                for (j = 0; j < 3; j++) v[j] = t[j] + der[j];
                dpd[q] = norm3(v);
            }
            len = half * gl_sum(dpd);
            ref_s = ref_s + len;
            ref->time_grid[g + 1] = ref_s / speed;
        }
        ref->detoured_length = ref_s;
    }
    ref->end_time = ref->time_grid[n - 1];
    for (g = 0; g < n; g++) {
        double st = norm3(ref_tan + (size_t)g * 3);
        st = st > MIN_SPEED ? st : MIN_SPEED;
        stretch_inv[g] = speed / st;
    }
    if (hermite_coef(ref->time_grid, P.s_grid, stretch_inv, n, 1, ref->time_coef) != 0) {
        set_error(error, error_size, "speed=%g: the reference's time table is not increasing", speed);
        goto fail;
    }
    free(keep);
    free(ref_pts);
    free(ref_tan);
    free(stretch_inv);
    free(D.bumps);
    free(D.shifted);
    path_free(&P);
    return ref;
oom:
    set_error(error, error_size, "out of memory building the reference (%d waypoints, %d obstacles)", n_waypoints,
              n_obstacles);
fail:
    free(keep);
    free(ref_pts);
    free(ref_tan);
    free(stretch_inv);
    free(D.bumps);
    free(D.shifted);
    path_free(&P);
    odin_reference_free(ref);
    return NULL;
}

void odin_reference_pose(const odin_reference *ref, double t, double pose[6])
{
    ppoly time_law = {ref->time_grid, ref->time_coef, ref->n, 4, 1, 0};
    ppoly points = {ref->s_grid, ref->ref_coef, ref->n, 4, 3, 0};
    double s;
    /* s_at: the time law at clip(t, 0, end_time), then min(max(s, 0), length) */
    nmpc_ppoly_eval(&time_law, nmpc_np_clip(t, 0.0, ref->end_time), &s);
    s = py_min(py_max(s, 0.0), ref->length);
    /* reference_point and reference_yaw at clip(s, 0, length) */
    s = nmpc_np_clip(s, 0.0, ref->length);
    nmpc_ppoly_eval(&points, s, pose);
    pose[3] = 0.0;
    pose[4] = 0.0;
    pose[5] = nmpc_np_interp(s, ref->s_grid, ref->ref_yaw, ref->n);
}

double odin_reference_end_time(const odin_reference *ref) { return ref->end_time; }

double odin_reference_length(const odin_reference *ref) { return ref->length; }

double odin_reference_detoured_length(const odin_reference *ref) { return ref->detoured_length; }
