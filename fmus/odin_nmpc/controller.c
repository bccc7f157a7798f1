/*
 * controller.c -- NMPCController.update with the fast solver, in C (see controller.h).
 *
 * The functions are named after the methods of
 * odin_cosim.control.controller.NMPCController they reproduce, and follow
 * them operation by operation; the dimensions, the layouts of the OCP's
 * variables w and parameters p, the exported settings and the tables (hover
 * thrust, LQR gain, allocation matrix and its pseudo-inverse, the prediction
 * model's parameters, the driver's vectors) are in the generated
 * odin_nmpc_design.h.
 */
#define _POSIX_C_SOURCE 200112L /* clock_gettime */

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "actuation.h"
#include "controller.h"
#include "observer.h"
#include "planning.h"
#include "odin_nmpc_design.h"
#include "odin_nmpc_observer.h"
#include "reference.h"
#include "solver.h"

#define NX NMPC_N_STATES
#define NU NMPC_N_THRUSTERS
#define N_INFO 12
#define N_RUN 9

/* the outcome of one solve (SolveOutput, reduced to what the controller reads) */
typedef struct {
    int success;
    int failure;      /* NMPC_FAILURE_* when not a success */
    int retried;      /* the robust retry produced this result */
    int converged;    /* driver status 0 (else 1: iteration limit) */
    int hpipm_status;
    int iterations;
} Solve;

struct NmpcController {
    odin_reference *reference;
    double *centers, *radii; /* every obstacle, n x 3 and n */
    int n_obstacles;
    double *waypoints;
    int n_waypoints;
    NmpcTunables tunables;
    NmpcApf apf;
    int apf_on;   /* cfg.apf and obstacles */
    void *solver; /* the FastSolver's driver instance */
    void *retry;  /* its retry instance (robust mode, no condensing), or NULL */
    /* buffers of one update */
    double p[NMPC_NP], w0[NMPC_NW], w[NMPC_NW], lam_x[NMPC_NW], lam_g[NMPC_NG], info[N_INFO], run[N_RUN];
    double ref[(NMPC_N + 1) * 6];
    /* NMPCController's state between updates */
    int updates;
    int have_w, have_lam; /* _w and _lam_g are not None */
    double w_last[NMPC_NW];
    int have_plan, plan_age;
    double plan[NMPC_NC * NU];
    double u_prev[NU];
    int have_hold;
    double hold_state[NX];
    int have_warm;
    double warm_w[NMPC_NW];
    /* the real-time iteration (NMPC_RTI): the QP prepared for the update at prepared_t, linearized at the
       predicted state x_pred with the current prepared_current */
    int prepared;
    double prepared_t, x_pred[NX], prepared_current[3], dx0[NX];
    /* offset-free control (NMPC_OFFSET_FREE): DisturbanceObserver's state (its estimate, the state and the command
       of the last update) and what NMPCController.set_disturbance keeps (tau_d and the input reference) */
    NmpcObserver obs;
    double tau_d[6], u_ref[NU];
    /* known thruster faults (NMPCController.observe_thrusters): each thruster's bounds, and with them (bounded)
       the bounds of w every solve takes (the problem's own with the controls' replaced) */
    int bounded;
    double u_lo[NU], u_hi[NU], lbw[NMPC_NW], ubw[NMPC_NW];
};

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

void nmpc_default_tunables(NmpcTunables *t) {
    t->speed = NMPC_SPEED;
    t->k_rep = NMPC_K_REP;
    t->apf_influence = NMPC_APF_INFLUENCE;
    t->sensor_range = NMPC_SENSOR_RANGE;
}

void nmpc_hover_thrust(double thrust[NU]) { memcpy(thrust, nmpc_u_hover, sizeof(nmpc_u_hover)); }

int nmpc_controller_obstacle_slots(void) { return NMPC_SLOTS; }

int nmpc_controller_constraints_compiled(void) { return NMPC_CONSTRAINTS; }

double nmpc_controller_reference_end_time(const NmpcController *c) { return odin_reference_end_time(c->reference); }

/* ReferencePath.for_controller: keep d_safe + DETOUR_MARGIN around the keep-clear radius, no obstacles when
   neither the APF nor the constraints avoid them */
static odin_reference *make_reference(const NmpcController *c, double speed, char *error, size_t size) {
    const int n = NMPC_AVOIDS ? c->n_obstacles : 0;
    return odin_reference_create(c->waypoints, c->n_waypoints, speed, c->centers, c->radii, n,
                                 NMPC_D_SAFE + NMPC_DETOUR_MARGIN, NMPC_KEEP_CLEAR_RADIUS,
                                 NMPC_SAMPLES_PER_SEGMENT, error, size);
}

static int create_solvers(NmpcController *c) {
    c->solver = odin_sqp_create(nmpc_setup);
    c->retry = NMPC_HAS_RETRY ? odin_sqp_create(nmpc_retry_setup) : NULL;
    return c->solver && (c->retry || !NMPC_HAS_RETRY);
}

static void free_solvers(NmpcController *c) {
    if (c->solver) odin_sqp_free(c->solver);
    if (c->retry) odin_sqp_free(c->retry);
    c->solver = c->retry = NULL;
}

static void clear_state(NmpcController *c) {
    c->updates = 0;
    c->have_w = c->have_lam = c->have_plan = c->have_hold = c->have_warm = 0;
    c->prepared = 0;
    c->plan_age = 0;
    memcpy(c->u_prev, nmpc_u_hover, sizeof(c->u_prev));
    nmpc_observer_reset(&c->obs);
    memset(c->tau_d, 0, sizeof(c->tau_d));
    memcpy(c->u_ref, nmpc_u_hover, sizeof(c->u_ref));
    c->bounded = 0; /* fresh solvers have the compiled bounds: the next nmpc_controller_set_bounds gives them again */
    for (int j = 0; j < NU; j++) {
        c->u_lo[j] = -NMPC_THRUST_LIMIT;
        c->u_hi[j] = NMPC_THRUST_LIMIT;
    }
}

/* the observer step's work arrays (CasADi's odin_observer_step_work sizes); 0 when out of memory */
static int create_observer(NmpcController *c) {
    casadi_int n_arg = 0, n_res = 0, n_iw = 0, n_w = 0;
    if (odin_observer_step_work(&n_arg, &n_res, &n_iw, &n_w) != 0) return 0;
    NmpcObserver *o = &c->obs;
    o->arg = (const double **)calloc((size_t)n_arg + 1, sizeof(double *));
    o->res = (double **)calloc((size_t)n_res + 1, sizeof(double *));
    o->iw = (long long *)calloc((size_t)n_iw + 1, sizeof(long long));
    o->w = (double *)calloc((size_t)n_w + 1, sizeof(double));
    o->step = odin_observer_step;
    o->gain = nmpc_observer_gain;
    o->params = nmpc_model;
    o->n_params = NMPC_N_PARAMS;
    o->period = NMPC_SAMPLE_TIME;
    return o->arg && o->res && o->iw && o->w;
}

static void set_apf(NmpcController *c) {
    c->apf = nmpc_apf(c->tunables.k_rep, c->tunables.apf_influence, c->tunables.sensor_range,
                      NMPC_KEEP_CLEAR_RADIUS, NMPC_MIN_CLEARANCE);
}

NmpcController *nmpc_controller_create(const double *centers, const double *radii, int n_obstacles,
                                       const double *waypoints, int n_waypoints, const NmpcTunables *tunables,
                                       char *error, size_t error_size) {
    NmpcController *c = (NmpcController *)calloc(1, sizeof(NmpcController));
    const size_t n_obs = (size_t)(n_obstacles > 0 ? n_obstacles : 0);
    if (!c) {
        snprintf(error, error_size, "out of memory (the controller instance)");
        return NULL;
    }
    c->n_obstacles = (int)n_obs;
    c->n_waypoints = n_waypoints;
    c->centers = (double *)calloc(3 * n_obs + 1, sizeof(double));
    c->radii = (double *)calloc(n_obs + 1, sizeof(double));
    c->waypoints = (double *)calloc(3 * (size_t)(n_waypoints > 0 ? n_waypoints : 0) + 1, sizeof(double));
    if (!c->centers || !c->radii || !c->waypoints || !create_solvers(c) || !create_observer(c)) {
        snprintf(error, error_size, "out of memory (the controller's tables and solver workspaces)");
        nmpc_controller_free(c);
        return NULL;
    }
    if (n_obs) {
        memcpy(c->centers, centers, sizeof(double) * 3 * n_obs);
        memcpy(c->radii, radii, sizeof(double) * n_obs);
    }
    if (n_waypoints > 0) memcpy(c->waypoints, waypoints, sizeof(double) * 3 * (size_t)n_waypoints);
    c->tunables = *tunables;
    c->apf_on = NMPC_APF && c->n_obstacles > 0;
    set_apf(c);
    c->reference = make_reference(c, tunables->speed, error, error_size);
    if (!c->reference) {
        nmpc_controller_free(c);
        return NULL;
    }
    clear_state(c);
    return c;
}

void nmpc_controller_free(NmpcController *c) {
    if (!c) return;
    free_solvers(c);
    if (c->reference) odin_reference_free(c->reference);
    free(c->centers);
    free(c->radii);
    free(c->waypoints);
    free((void *)c->obs.arg);
    free(c->obs.res);
    free(c->obs.iw);
    free(c->obs.w);
    free(c);
}

int nmpc_controller_configure(NmpcController *c, const NmpcTunables *tunables, char *error, size_t error_size) {
    if (tunables->speed != c->tunables.speed) {
        odin_reference *ref = make_reference(c, tunables->speed, error, error_size);
        if (!ref) return -1;
        odin_reference_free(c->reference);
        c->reference = ref;
    }
    c->tunables = *tunables;
    set_apf(c);
    return 0;
}

int nmpc_controller_reset(NmpcController *c) {
    free_solvers(c);
    clear_state(c);
    return create_solvers(c) ? 0 : -1;
}

/* ---------------------------------------------------------------------------
 * The parameter vector (NMPCController._parameters and its helpers)
 * ------------------------------------------------------------------------- */

/* the compiled design as planning.c reads it */
static const NmpcLayout layout = {
    NMPC_N, NMPC_NC, NMPC_NW, NMPC_NP, NMPC_SLOTS, NMPC_W_X, NMPC_W_U,
#ifdef NMPC_W_S
    NMPC_W_S, NMPC_NW - NMPC_W_S,
#else
    0, 0,
#endif
    NMPC_P_X0, NMPC_P_REF, NMPC_P_X_TERMINAL, NMPC_P_U_REF, NMPC_P_U_PREV, NMPC_P_CENTERS, NMPC_P_RADII, NMPC_P_V_C,
    NMPC_P_PARAMS,
#ifdef NMPC_P_TAU_D
    NMPC_P_TAU_D,
#else
    -1,
#endif
    NMPC_N_PARAMS, NMPC_CONSTRAINTS, NMPC_SAMPLE_TIME, NMPC_FAR_AWAY, NMPC_D_SAFE, NMPC_CLEARANCE_MARGIN,
    NMPC_OBSTACLE_REACH, NMPC_VEHICLE_RADIUS};

/* _parameters: NLPProblem.pack of the update at t from x */
static void parameters(NmpcController *c, double t, const double x[NX], const double current[3]) {
    int k;
    for (k = 0; k <= NMPC_N; k++) odin_reference_pose(c->reference, t + NMPC_SAMPLE_TIME * (double)k, c->ref + 6 * k);
    nmpc_parameters(&layout, x, c->ref, c->u_ref, c->u_prev, c->centers, c->radii, c->n_obstacles, current,
                    nmpc_model, c->tau_d, c->p);
}

/* _initial_guess: every state x, every move the hover thrust, no slack */
static void initial_guess(const double x[NX], double *w0) {
    int k;
    memset(w0, 0, sizeof(double) * NMPC_NW);
    for (k = 0; k <= NMPC_N; k++) memcpy(w0 + NMPC_W_X + NX * k, x, NX * sizeof(double));
    for (k = 0; k < NMPC_NC; k++) memcpy(w0 + NMPC_W_U + NU * k, nmpc_u_hover, NU * sizeof(double));
}

static void shifted(const double *w, double *out) { nmpc_shifted(&layout, w, out); }

static int rows_in_reach(const NmpcController *c, const double x[NX], const double *w0) {
    return nmpc_rows_in_reach(&layout, x, w0, c->p);
}

/* ---------------------------------------------------------------------------
 * Solving (FastSolver.solve and NMPCController._call, with no IPOPT rescue)
 * ------------------------------------------------------------------------- */

static int within_magnitude(const double *v, int n) { return nmpc_within_magnitude(v, n, NMPC_MAX_MAGNITUDE); }

static int all_finite(const double *v, int n) { return nmpc_all_finite(v, n); }

/* np.clip(w, lbw, ubw) of the known faults' bounds, NaN kept */
static void clip_to_bounds(const NmpcController *c, double *w) {
    for (int i = 0; i < NMPC_NW; i++) w[i] = nmpc_clip(w[i], c->lbw[i], c->ubw[i]);
}

int nmpc_controller_set_bounds(NmpcController *c, const double lo[NU], const double hi[NU], char *error,
                               size_t error_size) {
    int j, k, changed = 0, bounded = 0;
    for (j = 0; j < NU; j++) {
        if (!(isfinite(lo[j]) && isfinite(hi[j]) && lo[j] <= hi[j])) {
            snprintf(error, error_size, "thrust_min_%d = %.17g and thrust_max_%d = %.17g must be finite, the minimum "
                     "not above the maximum", j + 1, lo[j], j + 1, hi[j]);
            return -1;
        }
        changed |= lo[j] != c->u_lo[j] || hi[j] != c->u_hi[j];
        bounded |= lo[j] != -NMPC_THRUST_LIMIT || hi[j] != NMPC_THRUST_LIMIT;
    }
    if (!changed) return 0;
    memcpy(c->u_lo, lo, sizeof(c->u_lo));
    memcpy(c->u_hi, hi, sizeof(c->u_hi));
    c->bounded = bounded;
    c->prepared = 0; /* prepared with the bounds before */
    memcpy(c->lbw, nmpc_lbw, sizeof(c->lbw));
    memcpy(c->ubw, nmpc_ubw, sizeof(c->ubw));
    for (k = 0; k < NMPC_NC; k++) {
        memcpy(c->lbw + NMPC_W_U + NU * k, lo, NU * sizeof(double));
        memcpy(c->ubw + NMPC_W_U + NU * k, hi, NU * sizeof(double));
    }
    if (odin_sqp_set_bounds(c->solver, bounded ? c->lbw : NULL, bounded ? c->ubw : NULL) != 0
        || (c->retry && odin_sqp_set_bounds(c->retry, bounded ? c->lbw : NULL, bounded ? c->ubw : NULL) != 0)) {
        snprintf(error, error_size, "out of memory (the solver's workspaces for the thrusters' bounds)");
        return -2;
    }
    return 0;
}

/* one FastSolver.solve on `solver` into c->w; warm: multipliers are passed (the warm iteration budget) */
static Solve solve_with(NmpcController *c, void *solver, int warm, int rows) {
    Solve s = {0, NMPC_FAILURE_NONE, 0, 0, 0, 0};
    int status;
    if (c->bounded) clip_to_bounds(c, c->w0); /* _call: a guess within the known faults' bounds */
    if (!within_magnitude(c->w0, NMPC_NW) || !within_magnitude(c->p, NMPC_NP)) {
        memcpy(c->w, c->w0, sizeof(c->w));
        s.failure = NMPC_FAILURE_BAD_INPUT;
        s.hpipm_status = -1;
        return s;
    }
    memcpy(c->run, nmpc_run, sizeof(c->run));
    c->run[0] = warm ? NMPC_MAX_ITER : NMPC_COLD_MAX_ITER;
    c->run[8] = rows;
    if (odin_sqp_solve(solver, c->w0, c->p, c->run, c->w, c->lam_x, c->lam_g, c->info) != 0) {
        memcpy(c->w, c->w0, sizeof(c->w));
        s.failure = NMPC_FAILURE_OUT_OF_MEMORY;
        return s;
    }
    status = (int)c->info[0];
    s.iterations = (int)c->info[1];
    s.hpipm_status = (int)c->info[3];
    s.converged = status == 0;
    s.success = (status == 0 || status == 1) && all_finite(c->w, NMPC_NW);
    if (!s.success) s.failure = status == 2 ? NMPC_FAILURE_QP : NMPC_FAILURE_NON_FINITE;
    return s;
}

/* the configured solver, then (a QP failed) its robust retry, cold and with every row */
static Solve solve(NmpcController *c, int warm, int rows) {
    Solve s = solve_with(c, c->solver, warm, rows);
    if (s.failure == NMPC_FAILURE_QP && c->retry) {
        Solve again = solve_with(c, c->retry, 0, -1);
        again.iterations += s.iterations;
        again.retried = 1;
        return again;
    }
    return s;
}

/* _warm_up: the first update's problem solved once from the state it starts in (its solution is the first guess) */
static double warm_up(NmpcController *c, double t, const double x[NX], const double current[3]) {
    const double start = now_s();
    Solve s;
    if (!all_finite(x, NX)) return 0.0;
    parameters(c, t, x, current);
    initial_guess(x, c->w0);
    s = solve(c, 0, -1);
    if (s.success) {
        memcpy(c->warm_w, c->w, sizeof(c->warm_w));
        c->have_warm = 1;
    }
    return now_s() - start;
}

/* ---------------------------------------------------------------------------
 * The real-time iteration (NMPCController._prepare_next and _rti_update, with no IPOPT rescue)
 * ------------------------------------------------------------------------- */

/* _prepare_next: after an update whose solve became the plan, linearize for the update at t + sample_time at the
   shifted plan, its X_0 the plan's prediction of the next state, with the next update's parameters; the
   preparation's wall time (s) */
static double prepare_next(NmpcController *c, double t, const double current[3]) {
    const double start = now_s();
    double *w_lin = c->w0;
    c->prepared = 0;
    if (!NMPC_RTI || !c->have_w || c->plan_age != 0) return 0.0;
    shifted(c->w_last, w_lin);
    memcpy(c->x_pred, w_lin + NMPC_W_X, sizeof(c->x_pred));
    parameters(c, t + NMPC_SAMPLE_TIME, c->x_pred, current);
    memcpy(c->run, nmpc_run, sizeof(c->run));
    c->run[8] = rows_in_reach(c, c->x_pred, w_lin);
    if (c->bounded) clip_to_bounds(c, w_lin);
    if (!within_magnitude(w_lin, NMPC_NW) || !within_magnitude(c->p, NMPC_NP)) return now_s() - start;
    if (odin_sqp_prepare(c->solver, w_lin, c->p, c->run, c->info) == 0 && (int)c->info[0] == 0) {
        c->prepared = 1;
        c->prepared_t = t + NMPC_SAMPLE_TIME;
        memcpy(c->prepared_current, current, sizeof(c->prepared_current));
    }
    return now_s() - start;
}

/* whether the update at t from this current takes the prepared QP (used once either way) */
static int take_prepared(NmpcController *c, double t, const double current[3]) {
    const int ready = c->prepared && fabs(c->prepared_t - t) <= 1e-9 * (fabs(t) > 1.0 ? fabs(t) : 1.0)
                      && memcmp(c->prepared_current, current, sizeof(c->prepared_current)) == 0;
    c->prepared = 0;
    return ready;
}

/* FastSolver.feedback: the prepared QP with the measured x, one full Gauss-Newton step, into c->w */
static Solve feedback(NmpcController *c, const double x[NX]) {
    Solve s = {0, NMPC_FAILURE_NONE, 0, 0, 0, 1};
    int i, status;
    for (i = 0; i < NX; i++) c->dx0[i] = x[i] - c->x_pred[i];
    if (!all_finite(c->dx0, NX)) {
        s.failure = NMPC_FAILURE_BAD_INPUT;
        s.hpipm_status = -1;
        s.iterations = 0;
        return s;
    }
    if (odin_sqp_feedback(c->solver, c->dx0, c->w, c->lam_x, c->lam_g, c->info) != 0) {
        s.failure = NMPC_FAILURE_OUT_OF_MEMORY;
        return s;
    }
    status = (int)c->info[0];
    s.hpipm_status = (int)c->info[3];
    s.success = status == 0 && all_finite(c->w, NMPC_NW);
    if (!s.success) s.failure = status == 2 ? NMPC_FAILURE_QP : NMPC_FAILURE_NON_FINITE;
    return s; /* one step taken: the iteration limit's status, as FastSolver.feedback's "iteration_limit" */
}

/* ---------------------------------------------------------------------------
 * The command (_apply, _fallback, update)
 * ------------------------------------------------------------------------- */

/* _apply: (thrust, clipped move) from the NMPC's move: saturation, then the APF's body force through the allocation */
static int apply(const NmpcController *c, const double x[NX], const double u_nmpc[NU], double thrust[NU],
                 double u_applied[NU]) {
    const NmpcActuation a = {nmpc_allocation, nmpc_allocation_pinv, c->u_lo, c->u_hi, NMPC_THRUST_LIMIT, c->bounded,
                             c->apf_on, c->apf, c->centers, c->radii, c->n_obstacles};
    return nmpc_actuate(&a, x, u_nmpc, thrust, u_applied); /* -+limit bounds but for faults */
}

/* _fallback: the last plan's next move, else LQR station keeping at the pose where the plan ran out */
static int fallback(NmpcController *c, const double x[NX], double u[NU]) {
    int i, j;
    if (c->have_plan && c->plan_age + 1 < NMPC_NC) {
        c->plan_age++;
        shifted(c->w_last, c->w0);
        memcpy(c->w_last, c->w0, sizeof(c->w_last));
        memcpy(u, c->plan + NU * c->plan_age, NU * sizeof(double));
        return NMPC_STATUS_SHIFTED;
    }
    c->have_w = c->have_plan = c->have_lam = 0;
    if (!c->have_hold) {
        for (i = 0; i < NX; i++) c->hold_state[i] = i < 6 ? x[i] : 0.0;
        c->have_hold = 1;
    }
    for (j = 0; j < NU; j++) {
        double s = 0.0;
        for (i = 0; i < NX; i++) s += nmpc_lqr_gain[NX * j + i] * (x[i] - c->hold_state[i]);
        u[j] = c->u_ref[j] - s;
    }
    return NMPC_STATUS_HOLD;
}

static int accept(NmpcController *c, const double x[NX], double thrust[NU], double u_applied[NU]) {
    const double *move = c->w + NMPC_W_U;
    if (!apply(c, x, move, thrust, u_applied)) return 0; /* a move or a thrust that is not finite */
    memcpy(c->w_last, c->w, sizeof(c->w_last));
    memcpy(c->plan, move, sizeof(c->plan));
    c->have_w = c->have_lam = c->have_plan = 1;
    c->plan_age = 0;
    c->have_hold = 0;
    return 1;
}

/* ---------------------------------------------------------------------------
 * Offset-free control (DisturbanceObserver.measured and .commanded, NMPCController.set_disturbance)
 * ------------------------------------------------------------------------- */

/* measured: the state at the start of a period corrects the estimate with the last period's prediction error
   (the prediction from the last state and command, with the current input); then set_disturbance */
static void observe(NmpcController *c, const double x[NX], const double current[3]) {
    c->obs.current = current;
    nmpc_observer_measured(&c->obs, x);
    if (all_finite(c->obs.d, 6)) { /* set_disturbance: tau_d, and the thrust that holds the vehicle against it */
        memcpy(c->tau_d, c->obs.d, sizeof(c->tau_d));
        nmpc_offset_free_reference(nmpc_allocation_pinv, nmpc_u_hover, c->tau_d, c->u_ref);
    }
}

void nmpc_controller_update(NmpcController *c, double t, const double x[NX], const double current[3],
                            NmpcDecision *d) {
    double start, u_applied[NU], u_nmpc[NU];
    Solve s;
    int warm = c->have_lam;
    memset(d, 0, sizeof(*d));
    if (NMPC_OFFSET_FREE) observe(c, x, current);
    if (c->updates++ == 0) d->warm_up_time = warm_up(c, t, x, current);
    start = now_s();
    if (take_prepared(c, t, current)) {
        s = feedback(c, x);
        d->feedback = 1;
    } else {
        parameters(c, t, x, current);
        if (c->have_warm) { /* the first update: the warm-up's solution (same time, no shift) and its multipliers */
            memcpy(c->w0, c->warm_w, sizeof(c->w0));
            c->have_warm = 0;
            warm = 1;
        } else if (!c->have_w) {
            initial_guess(x, c->w0);
        } else {
            shifted(c->w_last, c->w0);
        }
        memcpy(c->w0 + NMPC_W_X, x, NX * sizeof(double));
        s = solve(c, warm, rows_in_reach(c, x, c->w0));
    }
    d->sqp_iterations = s.iterations;
    d->hpipm_status = s.hpipm_status;
    d->failure = s.failure;
    if (s.success) {
        if (accept(c, x, d->thrust, u_applied)) {
            d->status = s.retried ? NMPC_STATUS_RETRIED
                                  : (s.converged ? NMPC_STATUS_CONVERGED : NMPC_STATUS_ITERATION_LIMIT);
        } else {
            d->status = NMPC_STATUS_NONE;
            d->failure = NMPC_FAILURE_NON_FINITE_CONTROL;
        }
    }
    if (!s.success || d->status == NMPC_STATUS_NONE) {
        d->status = fallback(c, x, u_nmpc);
        apply(c, x, u_nmpc, d->thrust, u_applied);
        if (!all_finite(d->thrust, NU)) { /* the state itself is not finite: hover thrust */
            d->status = NMPC_STATUS_HOVER;
            memcpy(d->thrust, nmpc_u_hover, sizeof(nmpc_u_hover));
            memcpy(u_applied, nmpc_u_hover, sizeof(nmpc_u_hover));
        }
    }
    memcpy(c->u_prev, u_applied, sizeof(c->u_prev));
    if (NMPC_OFFSET_FREE) { /* commanded: the thrust of this update is the observer's input over the period */
        nmpc_observer_commanded(&c->obs, d->thrust);
    }
    d->solve_time = now_s() - start;
    /* the command is known: the real-time iteration prepares the next update now, off the critical path */
    d->prepare_time = prepare_next(c, t, current);
}
