/*
 * model.h -- the ODIN plant behind the FMI glue (cosimulation.h).
 *
 * model.c holds the numerics: the generated CasADi functions are wrapped
 * into derivative, RK4 and directional-derivative helpers, and the values
 * are validated here.  Nothing here depends on the FMI version; the glue
 * (cosimulation.c and the fmi2.c / fmi3.c adapters) holds the FMI state
 * machines and logging.
 */
#ifndef ODIN_MODEL_H
#define ODIN_MODEL_H

#include <stddef.h>

#include "config.h"

/* Everything that defines the simulation state: what the FMU state copies. */
typedef struct {
    double time;
    double x[ODIN_N_STATES];
    double u[ODIN_N_THRUSTERS];
    double v_c[ODIN_N_CURRENT];
    double p[ODIN_N_PARAMS];
    double rk4_step;
    double start_time;
    double stop_time;
    int stop_time_defined;
} ModelData;

/* Log categories (bit masks), in modelDescription.xml order. */
#define LOG_STATUS_ERROR   (1u << 0)
#define LOG_STATUS_WARNING (1u << 1)
#define LOG_CALLS          (1u << 2)

/* Checks of a parameter value. */
#define CHECK_ANY 0
#define CHECK_POSITIVE 1
#define CHECK_NONNEGATIVE 2

/* Names and kinds of the variables, indexed by value reference. */
typedef enum {
    KIND_TIME, KIND_STATE, KIND_DERIVATIVE, KIND_THRUSTER, KIND_CURRENT, KIND_PARAMETER, KIND_RK4_STEP
} VariableKind;

extern const char *const odin_variable_names[ODIN_N_VARIABLES];
VariableKind odin_variable_kind(unsigned int vr);
int odin_parameter_check(size_t index);

/* Default (start) values: paper preset, zero state and inputs, rk4_step 0.01 s. */
void odin_set_defaults(ModelData *d);

/* A value check: returns NULL when `value` is valid for variable `vr`, else a
   static text such as "must be > 0" or "is not finite". */
const char *odin_check_value(unsigned int vr, double value);

/* The first invalid variable of `d` (its vr) or -1, with the problem text in *problem. */
int odin_check_all(const ModelData *d, const char **problem);

/* Whether M = M_RB + M_A is symmetric positive definite (Cholesky). */
int odin_mass_matrix_positive_definite(const double *p);

/* xdot = f(x, u, v_c, p) (generated CasADi code, with thruster saturation). */
void odin_derivatives(const ModelData *d, const double *x, double *xdot);

/* Forward directional derivative of f along (dx, du, dv_c, dp); NULL seeds are zero. */
void odin_directional(const ModelData *d, const double *dx, const double *du,
                      const double *dv_c, const double *dp, double *dxdot);

/* Advance d->x over `h` with fixed RK4 sub-steps of d->rk4_step, the last one
   shortened to land exactly on h; d->time is set to t0 + h. */
void odin_integrate(ModelData *d, double t0, double h);

/* Index of the first non-finite entry of x[0..n-1], or -1. */
int odin_first_nonfinite(const double *x, size_t n);

/* FNV-1a hash of the variable names: a layout fingerprint for serialized states. */
unsigned int odin_layout_hash(void);

#endif /* ODIN_MODEL_H */
