/*
 * controller.h -- the NMPC-APF controller of odin-cosim in C, with no FMI types.
 *
 * One NmpcController is what odin_cosim.control.controller.NMPCController is
 * with the fast solver: the reference along the waypoints with its detours
 * (reference.h), the choice of the nearest obstacles for the OCP's slots,
 * the parameter vector of the tracking OCP, the warm start, the real-time
 * SQP (odin_sqp.c over HPIPM, and its robust retry after a failed QP), the
 * saturation, the APF's body force and the bounded allocation, and the
 * fallbacks (the shifted plan, then LQR station keeping).  Where the Python
 * controller rescues a failed solve with IPOPT, this one applies the
 * fallback.  Everything the OCP compiles in (horizon, weights, d_safe,
 * sample time, thrust limit, the prediction model) comes from the generated
 * odin_nmpc_design.h; the obstacles, the waypoints and the tunables are
 * given at creation.
 *
 * Every piece of mutable state is in the instance; the tables are constant.
 */
#ifndef ODIN_NMPC_CONTROLLER_H
#define ODIN_NMPC_CONTROLLER_H

#include <stddef.h>

#define NMPC_N_STATES 12
#define NMPC_N_THRUSTERS 8
#define NMPC_N_CURRENT 3

/* what solver_status reports: where the command came from */
enum {
    NMPC_STATUS_NONE = -1,           /* no update yet: the hover thrust */
    NMPC_STATUS_CONVERGED = 0,       /* the SQP converged (its step fell below tol) */
    NMPC_STATUS_ITERATION_LIMIT = 1, /* the SQP used its iteration budget (the real-time exit; the plan is used) */
    NMPC_STATUS_RETRIED = 2,         /* a QP failed and the robust retry solved the update */
    NMPC_STATUS_SHIFTED = 3,         /* fallback: the next move of the last good plan */
    NMPC_STATUS_HOLD = 4,            /* fallback: LQR station keeping where the plan ran out */
    NMPC_STATUS_HOVER = 5            /* the fallback's thrust was not finite (a non-finite state): hover thrust */
};

/* what failure_reason reports: why the update's solve was not used (NMPC_FAILURE_NONE when it was) */
enum {
    NMPC_FAILURE_NONE = 0,
    NMPC_FAILURE_QP = 1,                /* HPIPM did not solve a QP (and neither did the retry) */
    NMPC_FAILURE_NON_FINITE = 2,        /* a QP result or the iterate was not finite */
    NMPC_FAILURE_BAD_INPUT = 3,         /* a parameter or the initial guess was not finite or beyond 1e8 */
    NMPC_FAILURE_NON_FINITE_CONTROL = 4, /* the solution's first move or the thrust with the APF was not finite */
    NMPC_FAILURE_OUT_OF_MEMORY = 5      /* the driver could not re-create its workspaces */
};

/* The settings that take effect at run time (FMI parameters settable before initialization ends). */
typedef struct {
    double speed;         /* m/s along the detoured reference */
    double k_rep;         /* APF gain (J) */
    double apf_influence; /* APF influence distance, a hull clearance (m) */
    double sensor_range;  /* APF sensor range, vehicle centre to obstacle centre (m) */
} NmpcTunables;

/* One control update's result. */
typedef struct {
    double thrust[NMPC_N_THRUSTERS]; /* N, always finite */
    int status;                      /* NMPC_STATUS_* */
    int failure;                     /* NMPC_FAILURE_* */
    int hpipm_status;                /* HPIPM's status of the last QP (0 success, 1 max_iter, 2 min_step, 3 nan,
                                        4 inconsistent) */
    int sqp_iterations;              /* SQP iterations of the update (the retry's included) */
    double solve_time;               /* wall time of the update (s), the first update's warm-up not included; with
                                        the real-time iteration (NMPC_RTI) the feedback's update, its preparation
                                        of the next one not included */
    double prepare_time;             /* wall time of the real-time iteration's preparation of the next update
                                        after this one (s); 0 when nothing was prepared or without NMPC_RTI */
    int feedback;                    /* 1: the command is the real-time iteration's feedback on a prepared QP */
    double warm_up_time;             /* wall time of the warm-up solve (s); 0 but at the first update */
} NmpcDecision;

typedef struct NmpcController NmpcController;

/* The exported tunables (the scenario's speed and APF settings). */
void nmpc_default_tunables(NmpcTunables *tunables);

/* A controller for these obstacles (n x 3 centres, n radii; n may be 0) and waypoints (m x 3).
   NULL with a message in `error` when an argument is bad or memory runs out. */
NmpcController *nmpc_controller_create(const double *centers, const double *radii, int n_obstacles,
                                       const double *waypoints, int n_waypoints, const NmpcTunables *tunables,
                                       char *error, size_t error_size);
void nmpc_controller_free(NmpcController *c);

/* New tunables (the reference is rebuilt when the speed changed); 0, or -1 with a message. */
int nmpc_controller_configure(NmpcController *c, const NmpcTunables *tunables, char *error, size_t error_size);

/* Back to the state before the first update (fresh solver workspaces); 0, or -1 when out of memory. */
int nmpc_controller_reset(NmpcController *c);

/* The bounds of each thruster's force (N) from now on, as NMPCController.observe_thrusters sets them for the
   known faults (a dead thruster 0 and 0, a stuck one its force twice, a weak one +-gain times the limit): in the
   OCP (the controls' bounds of every solve, the guess clipped into them), in the saturation and in the allocation
   of the APF's term (over the thrusters that work).  -+thrust_limit everywhere: no fault.  0, -1 with a message
   when a minimum is above its maximum or a value is not finite, -2 when out of memory. */
int nmpc_controller_set_bounds(NmpcController *c, const double lo[NMPC_N_THRUSTERS], const double hi[NMPC_N_THRUSTERS],
                               char *error, size_t error_size);

/* The control update at time t from the 12 states x and the current estimate (m/s, inertial).
   The first update first solves its problem once cold (the warm-up), as NMPCController does at
   construction.  Never fails: a failed solve applies the fallback (see the statuses). */
void nmpc_controller_update(NmpcController *c, double t, const double x[NMPC_N_STATES],
                            const double current[NMPC_N_CURRENT], NmpcDecision *decision);

/* The hover thrust (the output before the first update). */
void nmpc_hover_thrust(double thrust[NMPC_N_THRUSTERS]);

/* Facts of the instance, for messages. */
int nmpc_controller_obstacle_slots(void);
int nmpc_controller_constraints_compiled(void);
double nmpc_controller_reference_end_time(const NmpcController *c);

#endif /* ODIN_NMPC_CONTROLLER_H */
