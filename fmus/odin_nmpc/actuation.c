/*
 * actuation.c -- the APF's body force and the thruster allocation (see actuation.h).
 *
 * Each function follows its Python original operation by operation (the same
 * order of additions, the same floors, the same treatment of NaN), so that a
 * command differs from the Python controller's by round-off at most (numpy's
 * matrix products may sum in another order).
 */
#include <math.h>
#include <string.h>

#include "actuation.h"

void nmpc_rotation(double phi, double theta, double psi, double r[9]) {
    const double cf = cos(phi), sf = sin(phi), ct = cos(theta), st = sin(theta), cp = cos(psi), sp = sin(psi);
    r[0] = cp * ct;
    r[1] = cp * st * sf - sp * cf;
    r[2] = cp * st * cf + sp * sf;
    r[3] = sp * ct;
    r[4] = sp * st * sf + cp * cf;
    r[5] = sp * st * cf - cp * sf;
    r[6] = -st;
    r[7] = ct * sf;
    r[8] = ct * cf;
}

NmpcApf nmpc_apf(double k_rep, double influence, double sensor_range, double hull_radius, double min_clearance) {
    NmpcApf apf;
    apf.k_rep = k_rep;
    apf.d = 0.5 * pow(influence, 2.0);
    apf.sensor_range = sensor_range;
    apf.hull_radius = hull_radius;
    apf.min_clearance = min_clearance;
    return apf;
}

/* numpy's maximum: NaN wins (C's fmax would drop it) */
static double nan_max(double a, double b) {
    if (isnan(a) || isnan(b)) return NAN;
    return a > b ? a : b;
}

void nmpc_apf_body_force(const NmpcApf *apf, const double eta[6], const double *centers, const double *radii,
                         int n_obstacles, double force[3]) {
    double grad[3] = {0.0, 0.0, 0.0};
    double rot[9];
    int i, j, any = 0;
    for (i = 0; i < n_obstacles; i++) {
        double diff[3], dist, clearance, rho, du_drho;
        const double offset = radii[i] + apf->hull_radius;
        for (j = 0; j < 3; j++) diff[j] = eta[j] - centers[3 * i + j];
        dist = sqrt(diff[0] * diff[0] + diff[1] * diff[1] + diff[2] * diff[2]);
        clearance = nan_max(dist - offset, apf->min_clearance);
        rho = 0.5 * (clearance * clearance);
        if (!(rho <= apf->d && dist <= apf->sensor_range)) continue;
        du_drho = (-apf->k_rep * apf->d) * (apf->d - rho) / pow(rho, 3.0);
        for (j = 0; j < 3; j++) {
            const double unit = dist > 0 ? diff[j] / dist : (j == 0 ? 1.0 : 0.0);
            grad[j] += du_drho * (clearance * unit);
        }
        any = 1;
    }
    for (j = 0; j < 3; j++) force[j] = -grad[j];
    if (!any || (force[0] == 0.0 && force[1] == 0.0 && force[2] == 0.0)) return;
    nmpc_rotation(eta[3], eta[4], eta[5], rot);
    {
        const double f[3] = {force[0], force[1], force[2]};
        for (j = 0; j < 3; j++) force[j] = rot[0 * 3 + j] * f[0] + rot[1 * 3 + j] * f[1] + rot[2 * 3 + j] * f[2];
    }
}

void nmpc_offset_free_reference(const double e_pinv[48], const double u_hover[8], const double tau_d[6],
                                 double u_ref[8]) {
    int i, j;
    for (j = 0; j < 8; j++) {
        double s = 0.0;
        for (i = 0; i < 6; i++) s += e_pinv[6 * j + i] * tau_d[i];
        u_ref[j] = u_hover[j] - s;
    }
}

void nmpc_allocation_tau(const double e[48], const double u[8], double tau[6]) {
    int i, j;
    for (i = 0; i < 6; i++) {
        double s = 0.0;
        for (j = 0; j < 8; j++) s += e[8 * i + j] * u[j];
        tau[i] = s;
    }
}

/* ---------------------------------------------------------------------------
 * The pseudo-inverse of a 6 x m column selection of E (m <= 8), as numpy.linalg.pinv:
 * singular values at most 1e-15 times the largest count as zero.  One-sided Jacobi
 * (Hestenes): rotations make the columns of A V orthogonal, A V = W, so that
 * pinv(A) = V diag(1 / |w_j|^2) W^T over the columns above the cutoff.
 * ------------------------------------------------------------------------- */

#define PINV_RCOND 1e-15
#define PINV_SWEEPS 60

static void pinv_columns(const double e[48], const int *cols, int m, double out[8 * 6]) {
    double w[6][8], v[8][8], norm2[8], largest = 0.0;
    int i, j, k, sweep;
    for (i = 0; i < 6; i++)
        for (j = 0; j < m; j++) w[i][j] = e[8 * i + cols[j]];
    for (j = 0; j < m; j++)
        for (k = 0; k < m; k++) v[j][k] = j == k ? 1.0 : 0.0;
    for (sweep = 0; sweep < PINV_SWEEPS; sweep++) {
        int rotated = 0;
        for (j = 0; j < m - 1; j++) {
            for (k = j + 1; k < m; k++) {
                double a = 0.0, b = 0.0, g = 0.0, zeta, t, c, s;
                for (i = 0; i < 6; i++) {
                    a += w[i][j] * w[i][j];
                    b += w[i][k] * w[i][k];
                    g += w[i][j] * w[i][k];
                }
                if (g == 0.0 || fabs(g) <= 1e-17 * sqrt(a * b)) continue;
                rotated = 1;
                zeta = (b - a) / (2.0 * g);
                t = (zeta >= 0 ? 1.0 : -1.0) / (fabs(zeta) + sqrt(1.0 + zeta * zeta));
                c = 1.0 / sqrt(1.0 + t * t);
                s = c * t;
                for (i = 0; i < 6; i++) {
                    const double x = w[i][j], y = w[i][k];
                    w[i][j] = c * x - s * y;
                    w[i][k] = s * x + c * y;
                }
                for (i = 0; i < m; i++) {
                    const double x = v[i][j], y = v[i][k];
                    v[i][j] = c * x - s * y;
                    v[i][k] = s * x + c * y;
                }
            }
        }
        if (!rotated) break;
    }
    for (j = 0; j < m; j++) {
        norm2[j] = 0.0;
        for (i = 0; i < 6; i++) norm2[j] += w[i][j] * w[i][j];
        if (sqrt(norm2[j]) > largest) largest = sqrt(norm2[j]);
    }
    for (j = 0; j < m; j++) {
        for (i = 0; i < 6; i++) {
            double s = 0.0;
            for (k = 0; k < m; k++) {
                if (sqrt(norm2[k]) > PINV_RCOND * largest) s += v[j][k] * w[i][k] / norm2[k];
            }
            out[6 * j + i] = s;
        }
    }
}


/* allocation.py's _OVER_LIMIT: a force at the limit but for round-off is not over it */
#define NMPC_OVER_LIMIT (1.0 + 1e-12)

/* bounded_allocation over the columns `working` of E (1: in the sub-matrix): fix the thrusters over the limit at
   it, allocate the rest over the free ones, repeat; the other columns are left at 0 */
static void redistributed_over(const double e[48], const int working[8], const double tau[6], double limit,
                               double u[8]) {
    int free_[8], cols[8], pass, i, j, m;
    double pinv[8 * 6], residual[6];
    for (j = 0; j < 8; j++) {
        u[j] = 0.0;
        free_[j] = working[j] != 0;
    }
    for (pass = 0; pass < 8; pass++) {
        int over_any = 0, free_any = 0;
        for (i = 0; i < 6; i++) {
            double s = 0.0;
            for (j = 0; j < 8; j++) {
                if (working[j] && !free_[j]) s += e[8 * i + j] * u[j];
            }
            residual[i] = tau[i] - s;
        }
        for (m = 0, j = 0; j < 8; j++) {
            if (free_[j]) cols[m++] = j;
        }
        pinv_columns(e, cols, m, pinv);
        for (j = 0; j < m; j++) {
            double s = 0.0;
            for (i = 0; i < 6; i++) s += pinv[6 * j + i] * residual[i];
            u[cols[j]] = s;
        }
        for (j = 0; j < m; j++) {
            const int c = cols[j];
            if (fabs(u[c]) > limit * NMPC_OVER_LIMIT) {
                u[c] = (u[c] > 0 ? 1.0 : -1.0) * limit;
                free_[c] = 0;
                over_any = 1;
            }
        }
        if (!over_any) break;
        for (j = 0; j < 8; j++) free_any |= free_[j];
        if (!free_any) break;
    }
    for (j = 0; j < 8; j++) u[j] = nmpc_clip(u[j], -limit, limit);
}

static void redistributed(const double e[48], const double tau[6], double limit, double u[8]) {
    static const int all[8] = {1, 1, 1, 1, 1, 1, 1, 1};
    redistributed_over(e, all, tau, limit, u);
}

void nmpc_allocation_known_faults(const double e[48], const double lo[8], const double hi[8], const double tau[6],
                                  double limit, double u[8]) {
    int working[8], i, j;
    double residual[6], sub[8];
    for (j = 0; j < 8; j++) {
        working[j] = lo[j] != hi[j];
        u[j] = working[j] ? 0.0 : lo[j];
    }
    for (i = 0; i < 6; i++) {
        double s = 0.0;
        for (j = 0; j < 8; j++) {
            if (!working[j]) s += e[8 * i + j] * u[j];
        }
        residual[i] = tau[i] - s;
    }
    redistributed_over(e, working, residual, limit, sub);
    for (j = 0; j < 8; j++) {
        u[j] = nmpc_clip(working[j] ? sub[j] : u[j], lo[j], hi[j]);
    }
}

void nmpc_allocation_bounded(const double e[48], const double e_pinv[48], const double tau[6], double limit,
                             double u[8]) {
    int i, j, within = 1;
    for (j = 0; j < 8; j++) {
        double s = 0.0;
        for (i = 0; i < 6; i++) s += e_pinv[6 * j + i] * tau[i];
        u[j] = s;
        if (!(fabs(s) <= limit)) within = 0;
    }
    if (within) return;
    redistributed(e, tau, limit, u);
}

static int finite8(const double v[8]) {
    for (int j = 0; j < 8; j++) {
        if (!isfinite(v[j])) return 0;
    }
    return 1;
}

int nmpc_actuate(const NmpcActuation *a, const double x[12], const double u_nmpc[8], double thrust[8],
                 double u_applied[8]) {
    double tau[6], tau_apf[3];
    int j;
    for (j = 0; j < 8; j++) u_applied[j] = nmpc_clip(u_nmpc[j], a->lo[j], a->hi[j]);
    if (!a->apf_on) {
        memcpy(thrust, u_applied, 8 * sizeof(double));
        return finite8(u_nmpc) && finite8(thrust);
    }
    nmpc_apf_body_force(&a->apf, x, a->centers, a->radii, a->n_obstacles, tau_apf);
    nmpc_allocation_tau(a->e, u_applied, tau);
    for (j = 0; j < 3; j++) tau[j] += tau_apf[j];
    for (j = 3; j < 6; j++) tau[j] += 0.0;
    if (a->known_faults) { /* _allocate over the thrusters that work, the known faults fixed */
        nmpc_allocation_known_faults(a->e, a->lo, a->hi, tau, a->limit, thrust);
    } else {
        nmpc_allocation_bounded(a->e, a->e_pinv, tau, a->limit, thrust);
    }
    return finite8(u_nmpc) && finite8(thrust);
}
