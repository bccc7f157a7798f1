/*
 * planning.h -- what the NMPC-APF controller computes around each solve of its
 * tracking OCP: the obstacles of the OCP's slots, the terminal target, the
 * parameter vector, the shifted warm start and the clearance rows in reach
 * (odin_cosim.control.controller.NMPCController's _nearest_obstacles,
 * _terminal_target, _parameters, NLPProblem.shifted, _rows_in_reach), in the
 * operation order of the Python code.  The dimensions and offsets come at run
 * time (NmpcLayout): controller.c fills one from its compiled design, the
 * Python controller from its NLPProblem.  No FMI types, no state.
 */
#ifndef ODIN_NMPC_PLANNING_H
#define ODIN_NMPC_PLANNING_H

#include "actuation.h"
#include "ppoly.h"

/* The tracking OCP's shape (NLPProblem.layout) and the settings these functions read. */
typedef struct {
    int n;         /* intervals of the horizon (N) */
    int nc;        /* control horizon (moves in w) */
    int n_w;       /* entries of w */
    int n_p;       /* entries of p */
    int slots;     /* obstacle slots of p */
    int w_x, w_u;  /* offsets of the blocks X ((N + 1) x 12) and U (nc x 8) of w */
    int w_s, n_s;  /* offset and size of the slack block S (n_s = 0: none) */
    int p_x0, p_ref, p_x_terminal, p_u_ref, p_u_prev, p_centers, p_radii, p_v_c, p_params; /* offsets in p */
    int p_tau_d;   /* offset of tau_d in p, -1: no offset-free control */
    int n_params;  /* entries of the prediction model's parameter vector */
    int constraints; /* 1: the OCP has clearance rows (nmpc_rows_in_reach counts them), 0: it has none */
    double sample_time, far_away;                              /* s; the empty slots' centre coordinate (m) */
    double d_safe, clearance_margin, obstacle_reach, vehicle_radius; /* m */
} NmpcLayout;

/* 1 when every v[i] is within +-limit (NaN is not): FastSolver's bad-input check of p and the guess. */
int nmpc_within_magnitude(const double *v, int n, double limit);

/* 1 when every v[i] is finite. */
int nmpc_all_finite(const double *v, int n);

/* numpy.nan_to_num of x[0:3]: the position with NaN as 0 and +-inf as +-DBL_MAX. */
void nmpc_finite_position(const double x[3], double pos[3]);

/* _nearest_obstacles: the slots filled with the obstacles (n x 3 centres, n radii) of the smallest centre
   distance from pos less radius, in a stable order (NaN last), then far-away empty slots of radius 0. */
void nmpc_nearest_obstacles(const NmpcLayout *l, const double *centers, const double *radii, int n,
                            const double pos[3], double *slot_centers, double *slot_radii);

/* _terminal_target: the last pose of ref ((N + 1) x 6), its velocity less the current in the body frame of
   its yaw, zero rates. */
void nmpc_terminal_target(const NmpcLayout *l, const double *ref, const double current[3], double target[12]);

/* _parameters: p of the update from x, the reference horizon ref ((N + 1) x 6), the input reference, the move
   applied before, the obstacles (n), the current, the model's parameters and tau_d (read with p_tau_d >= 0). */
void nmpc_parameters(const NmpcLayout *l, const double x[12], const double *ref, const double u_ref[8],
                     const double u_prev[8], const double *centers, const double *radii, int n,
                     const double current[3], const double *params, const double tau_d[6], double *p);

/* NLPProblem.shifted: w one interval on, the last states, move and slack repeated (out may not alias w). */
void nmpc_shifted(const NmpcLayout *l, const double *w, double *out);

/* _rows_in_reach: the slots of p whose clearance rows the solver needs from x with the guess w0 (those of
   radius > 0 within the required clearance plus the guess's largest travel plus obstacle_reach), -1: every row
   (no clearance rows, or a travel or reach that is not finite). */
int nmpc_rows_in_reach(const NmpcLayout *l, const double x[12], const double *w0, const double *p);

/* ReferencePath's fast path: its time law s(t) and its detoured reference points(s) (cubic Hermite PPoly, the
   end polynomials extrapolated), its yaw on the s grid (numpy.interp). */
typedef struct {
    ppoly time_law;       /* dim 1 */
    ppoly points;         /* dim 3 */
    const double *s_grid; /* n_grid, increasing */
    const double *yaw;    /* n_grid */
    int n_grid;
    double end_time;      /* s */
    double length;        /* of the path (m): s is clipped to [0, length] */
} NmpcHorizon;

/* ReferencePath.horizon: the poses [x, y, z, 0, 0, yaw] (n x 6) at t0 + offsets[k], k = 0 .. n-1. */
void nmpc_reference_horizon(const NmpcHorizon *h, double t0, const double *offsets, int n, double *poses);

/* What one update reads before its solve (the Python controller's arrays, or the FMU instance's). */
typedef struct {
    const double *x;       /* the 12 states */
    const double *ref;     /* the reference horizon ((N + 1) x 6) */
    const double *u_ref;   /* the input reference (8) */
    const double *u_prev;  /* the move applied at the update before (8) */
    const double *centers; /* every obstacle known: n x 3 centres */
    const double *radii;   /* and n radii */
    int n_obstacles;
    const double *current; /* the current (3, m/s, inertial) */
    const double *params;  /* the prediction model's parameters (n_params) */
    const double *tau_d;   /* the disturbance estimate (6; read with p_tau_d >= 0) */
    const double *w_prev;  /* the solution of the update before (n_w), shifted into the guess when shift is 1 */
} NmpcSolveInputs;

/* NMPCController.update up to its solve: p (nmpc_parameters), the guess w0 (w_prev shifted when shift is 1, else
   w0 as given) with x as its first state, and the return value nmpc_rows_in_reach's. */
int nmpc_solve_inputs(const NmpcLayout *l, const NmpcSolveInputs *in, int shift, double *p, double *w0);

/* odin_sqp_solve of the fast solver's compiled library (odin_cosim/control/odin_sqp.c). */
typedef int (*NmpcSqpSolve)(void *handle, const double *w0, const double *p, const double *run, double *x,
                            double *lam_x, double *lam_g, double *info);

/* One update of the Python controller with the fast solver, from the state to the thrust (nmpc_update). */
typedef struct {
    const NmpcLayout *layout;
    const NmpcHorizon *horizon;
    const double *offsets;         /* sample_time * k, k = 0 .. N */
    const NmpcSolveInputs *in;     /* its ref is `ref` below */
    double *ref;                   /* out: the reference horizon ((N + 1) x 6) */
    double *p, *w0;                /* out: the parameters and the guess */
    NmpcSqpSolve solve;            /* the driver and its instance's buffers */
    void *handle;
    double *run, *w, *lam_x, *lam_g, *info;
    double max_magnitude;          /* FastSolver's bad-input bound */
    int count_rows;                /* 1: the rows in reach go to the driver, 0: every row */
    const NmpcActuation *actuation;
    double *thrust, *u_applied;    /* out */
    int driver_code;               /* out: the driver's return value (0 unless NMPC_UPDATE_DRIVER_ERROR) */
} NmpcUpdate;

enum {
    NMPC_UPDATE_ACCEPTED = 0,          /* solved, the first move and the thrust finite: thrust and u_applied hold */
    NMPC_UPDATE_BAD_INPUT = 1,         /* p or the guess beyond max_magnitude or not finite: nothing solved */
    NMPC_UPDATE_NOT_SOLVED = 2,        /* the driver's status is not a success, or its solution not finite */
    NMPC_UPDATE_NON_FINITE_CONTROL = 3, /* solved, but the move or the thrust is not finite */
    NMPC_UPDATE_DRIVER_ERROR = 4       /* the driver returned an error (driver_code), nothing solved */
};

/* NMPCController.update with the fast solver in one call: the reference horizon at t, nmpc_solve_inputs (w_prev
   shifted when shift is 1), the bad-input check, the driver's solve (run[0] and the bounds as the caller set them),
   the check of its solution and nmpc_actuate of its first move.  One of NMPC_UPDATE_*; on anything but
   NMPC_UPDATE_ACCEPTED the caller goes on from what the outputs hold as the Python code would. */
int nmpc_update(NmpcUpdate *u, double t, int shift);

#endif /* ODIN_NMPC_PLANNING_H */
