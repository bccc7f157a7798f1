/*
 * observer.h -- offset-free control's disturbance observer
 * (odin_cosim.control.estimator.DisturbanceObserver) in C: every period the
 * prediction model, with the estimate, predicts the state from the last state
 * and command; d += gain M (nu - nu_pred) / T.  The prediction is the
 * CasADi-generated odin_observer_step (one RK4 step of the disturbed model),
 * called through a pointer: the controller FMU links its own copy, the
 * Python controller passes the one it compiled.  No FMI types.
 */
#ifndef ODIN_NMPC_OBSERVER_H
#define ODIN_NMPC_OBSERVER_H

#define NMPC_OBSERVER_MAX_PARAMS 128

/* The signature of a CasADi-generated function (casadi_real double, casadi_int long long). */
typedef int (*NmpcStepFunction)(const double **arg, double **res, long long *iw, double *w, int mem);

typedef struct {
    NmpcStepFunction step; /* odin_observer_step([x; u; tau_d; v_c; p; T]) -> x_next */
    const double **arg;    /* its work vectors (odin_observer_step_work's sizes) */
    double **res;
    long long *iw;
    double *w;
    const double *gain;    /* gain M / T (6 x 6, row-major) */
    const double *current; /* the current the model predicts with (3, m/s) */
    const double *params;  /* the model's parameters (n_params <= NMPC_OBSERVER_MAX_PARAMS) */
    int n_params;
    double period;         /* the controller period T (s) */
    /* the state between updates */
    double d[6];           /* the estimate (N, N m) */
    double x[12];          /* the state at the last update */
    double u[8];           /* the command since */
    int have_x, have_u;
} NmpcObserver;

/* DisturbanceObserver.measured: the state x at the start of a period corrects the estimate with the last period's
   prediction error (when x is finite and a state and command came before, and the correction is finite). */
void nmpc_observer_measured(NmpcObserver *o, const double x[12]);

/* DisturbanceObserver.commanded: the thrusts of the coming period. */
void nmpc_observer_commanded(NmpcObserver *o, const double u[8]);

/* Back to no estimate, no state, no command. */
void nmpc_observer_reset(NmpcObserver *o);

#endif /* ODIN_NMPC_OBSERVER_H */
