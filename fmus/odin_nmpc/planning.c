/*
 * planning.c -- the parameter vector, the warm start and the rows in reach of each solve (see planning.h).
 *
 * Each function follows its Python original operation by operation (the same
 * order of additions, the same treatment of NaN); numpy's matrix-vector
 * product of the terminal target may sum in another order (round-off).
 */
#include <float.h>
#include <math.h>
#include <string.h>

#include "planning.h"

#define NX 12
#define NU 8

int nmpc_within_magnitude(const double *v, int n, double limit) {
    for (int i = 0; i < n; i++) {
        if (!(fabs(v[i]) <= limit)) return 0;
    }
    return 1;
}

int nmpc_all_finite(const double *v, int n) {
    for (int i = 0; i < n; i++) {
        if (!isfinite(v[i])) return 0;
    }
    return 1;
}

static double nan_to_num(double v) {
    if (isnan(v)) return 0.0;
    if (isinf(v)) return v > 0 ? DBL_MAX : -DBL_MAX;
    return v;
}

void nmpc_finite_position(const double x[3], double pos[3]) {
    for (int k = 0; k < 3; k++) pos[k] = nan_to_num(x[k]);
}

static double norm3(const double a[3], const double b[3]) {
    const double d0 = a[0] - b[0], d1 = a[1] - b[1], d2 = a[2] - b[2];
    return sqrt(d0 * d0 + d1 * d1 + d2 * d2);
}

void nmpc_nearest_obstacles(const NmpcLayout *l, const double *centers, const double *radii, int n,
                            const double pos[3], double *slot_centers, double *slot_radii) {
    const int slots = l->slots;
    int order[64], taken = 0, i, j;
    double key[64];
    for (i = 0; i < slots; i++) {
        slot_centers[3 * i] = slot_centers[3 * i + 1] = slot_centers[3 * i + 2] = l->far_away;
        slot_radii[i] = 0.0;
    }
    /* a stable partial insertion sort: ties keep the given order; NaN sorts last, as numpy's argsort puts it */
    for (i = 0; i < n; i++) {
        const double k = norm3(centers + 3 * i, pos) - radii[i];
        int at = taken;
        while (at > 0 && (isnan(key[at - 1]) ? !isnan(k) : k < key[at - 1])) at--;
        if (at >= slots) continue;
        for (j = (taken < slots ? taken : slots - 1); j > at; j--) {
            key[j] = key[j - 1];
            order[j] = order[j - 1];
        }
        key[at] = k;
        order[at] = i;
        if (taken < slots) taken++;
    }
    for (i = 0; i < taken; i++) {
        memcpy(slot_centers + 3 * i, centers + 3 * order[i], 3 * sizeof(double));
        slot_radii[i] = radii[order[i]];
    }
}

void nmpc_terminal_target(const NmpcLayout *l, const double *ref, const double current[3], double target[NX]) {
    const double *last = ref + 6 * l->n, *before = ref + 6 * (l->n - 1);
    double velocity[3], rot[9];
    int j;
    for (j = 0; j < 3; j++) velocity[j] = (last[j] - before[j]) / l->sample_time - current[j];
    nmpc_rotation(0.0, 0.0, last[5], rot);
    memset(target, 0, sizeof(double) * NX);
    memcpy(target, last, 6 * sizeof(double));
    for (j = 0; j < 3; j++) target[6 + j] = rot[j] * velocity[0] + rot[3 + j] * velocity[1] + rot[6 + j] * velocity[2];
}

void nmpc_parameters(const NmpcLayout *l, const double x[NX], const double *ref, const double u_ref[NU],
                     const double u_prev[NU], const double *centers, const double *radii, int n,
                     const double current[3], const double *params, const double tau_d[6], double *p) {
    double pos[3];
    nmpc_finite_position(x, pos);
    memcpy(p + l->p_x0, x, NX * sizeof(double));
    memcpy(p + l->p_ref, ref, sizeof(double) * 6 * (size_t)(l->n + 1));
    nmpc_terminal_target(l, ref, current, p + l->p_x_terminal);
    memcpy(p + l->p_u_ref, u_ref, NU * sizeof(double));
    memcpy(p + l->p_u_prev, u_prev, NU * sizeof(double));
    nmpc_nearest_obstacles(l, centers, radii, n, pos, p + l->p_centers, p + l->p_radii);
    memcpy(p + l->p_v_c, current, 3 * sizeof(double));
    memcpy(p + l->p_params, params, sizeof(double) * (size_t)l->n_params);
    if (l->p_tau_d >= 0) memcpy(p + l->p_tau_d, tau_d, 6 * sizeof(double));
}

void nmpc_shifted(const NmpcLayout *l, const double *w, double *out) {
    memcpy(out, w, sizeof(double) * (size_t)l->n_w);
    memcpy(out + l->w_x, w + l->w_x + NX, sizeof(double) * NX * (size_t)l->n);
    if (l->nc > 1) memcpy(out + l->w_u, w + l->w_u + NU, sizeof(double) * NU * (size_t)(l->nc - 1));
    if (l->n_s > 1) memcpy(out + l->w_s, w + l->w_s + 1, sizeof(double) * (size_t)(l->n_s - 1));
}

int nmpc_rows_in_reach(const NmpcLayout *l, const double x[NX], const double *w0, const double *p) {
    const double *centers = p + l->p_centers, *radii = p + l->p_radii;
    double pos[3], travel = -INFINITY, reach;
    int k, rows = 0, nan_seen = 0;
    if (!l->constraints) return -1;
    nmpc_finite_position(x, pos);
    for (k = 0; k <= l->n; k++) {
        const double d = norm3(w0 + l->w_x + NX * k, pos);
        if (isnan(d)) nan_seen = 1;
        else if (d > travel) travel = d;
    }
    reach = l->d_safe + l->clearance_margin + travel + l->obstacle_reach;
    if (nan_seen || !isfinite(reach)) return -1;
    for (k = 0; k < l->slots; k++) {
        const double clearance = norm3(centers + 3 * k, pos) - radii[k] - l->vehicle_radius;
        if (radii[k] > 0 && clearance <= reach) rows++;
    }
    return rows;
}

int nmpc_solve_inputs(const NmpcLayout *l, const NmpcSolveInputs *in, int shift, double *p, double *w0) {
    nmpc_parameters(l, in->x, in->ref, in->u_ref, in->u_prev, in->centers, in->radii, in->n_obstacles, in->current,
                    in->params, in->tau_d, p);
    if (shift) nmpc_shifted(l, in->w_prev, w0);
    memcpy(w0 + l->w_x, in->x, NX * sizeof(double));
    return nmpc_rows_in_reach(l, in->x, w0, p);
}

void nmpc_reference_horizon(const NmpcHorizon *h, double t0, const double *offsets, int n, double *poses) {
    for (int k = 0; k < n; k++) {
        double *pose = poses + 6 * k, s;
        /* pose_at step by step: s_at clips t and s, reference_point and reference_yaw clip s again (a no-op) */
        nmpc_ppoly_eval(&h->time_law, nmpc_np_clip(t0 + offsets[k], 0.0, h->end_time), &s);
        s = nmpc_np_clip(s, 0.0, h->length);
        nmpc_ppoly_eval(&h->points, s, pose);
        pose[3] = 0.0;
        pose[4] = 0.0;
        pose[5] = nmpc_np_interp(s, h->s_grid, h->yaw, h->n_grid);
    }
}

int nmpc_update(NmpcUpdate *u, double t, int shift) {
    const NmpcLayout *l = u->layout;
    int rows, status;
    nmpc_reference_horizon(u->horizon, t, u->offsets, l->n + 1, u->ref);
    rows = nmpc_solve_inputs(l, u->in, shift, u->p, u->w0);
    if (!nmpc_within_magnitude(u->w0, l->n_w, u->max_magnitude)
        || !nmpc_within_magnitude(u->p, l->n_p, u->max_magnitude)) {
        return NMPC_UPDATE_BAD_INPUT;
    }
    u->run[8] = u->count_rows && rows >= 0 ? (double)rows : -1.0;
    u->driver_code = u->solve(u->handle, u->w0, u->p, u->run, u->w, u->lam_x, u->lam_g, u->info);
    if (u->driver_code != 0) return NMPC_UPDATE_DRIVER_ERROR;
    status = (int)u->info[0];
    if (!((status == 0 || status == 1) && nmpc_all_finite(u->w, l->n_w))) return NMPC_UPDATE_NOT_SOLVED;
    return nmpc_actuate(u->actuation, u->in->x, u->w + l->w_u, u->thrust, u->u_applied) ? NMPC_UPDATE_ACCEPTED
                                                                                          : NMPC_UPDATE_NON_FINITE_CONTROL;
}
