/*
 * clearance.c -- metrics.obstacle_distances in one pass over a run's states: the clearance of the whole
 * vehicle (hull sphere and thruster pods), of its hull, and the centre distance to the nearest obstacle.
 *
 * Operation by operation as the numpy code (geometry.pod_clearance, the hull's norm): the same sums of squares,
 * NaN propagated by every minimum as numpy's minimum and min do; the pods' rotation R1(eta) p_k and libm's
 * sin and cos may round otherwise than numpy's einsum and SIMD sin and cos (a few ulp).
 */
#include <math.h>

/* numpy.minimum: NaN wins */
static double nan_min(double a, double b) {
    if (isnan(a) || isnan(b)) return NAN;
    return b < a ? b : a;
}

static double distance(const double *a, const double *b) {
    const double d0 = a[0] - b[0], d1 = a[1] - b[1], d2 = a[2] - b[2];
    return sqrt(d0 * d0 + d1 * d1 + d2 * d2);
}

/* states: n rows of `stride` values, x y z phi theta psi first; m obstacles (m >= 1); k pods (body frame) */
void odin_obstacle_distances(const double *states, long n, int stride, const double *centers, const double *radii,
                             int m, const double *pods, int k, double hull_radius, double pod_radius,
                             double *clearance, double *hull, double *centre) {
    for (long i = 0; i < n; i++) {
        const double *s = states + i * stride;
        const double cf = cos(s[3]), sf = sin(s[3]), ct = cos(s[4]), st = sin(s[4]), cp = cos(s[5]), sp = sin(s[5]);
        const double r[9] = {cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf,
                             sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf,
                             -st, ct * sf, ct * cf};
        double h = INFINITY, c = INFINITY, pod = INFINITY;
        int j, q;
        for (j = 0; j < m; j++) {
            const double d = distance(s, centers + 3 * j);
            h = j ? nan_min(h, d - radii[j] - hull_radius) : d - radii[j] - hull_radius;
            c = j ? nan_min(c, d) : d;
        }
        for (q = 0; q < k; q++) {
            const double *b = pods + 3 * q;
            double p[3];
            for (int a = 0; a < 3; a++) p[a] = s[a] + (r[3 * a] * b[0] + r[3 * a + 1] * b[1] + r[3 * a + 2] * b[2]);
            for (j = 0; j < m; j++) {
                const double v = distance(p, centers + 3 * j) - radii[j] - pod_radius;
                pod = (q || j) ? nan_min(pod, v) : v;
            }
        }
        hull[i] = h;
        centre[i] = c;
        clearance[i] = k ? nan_min(h, pod) : h;
    }
}
