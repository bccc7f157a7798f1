/*
 * model.c -- numerics of the ODIN plant FMU.
 *
 * The equations of motion come from CasADi-generated code (odin_casadi.c,
 * written by odin_cosim/fmu/build.py from odin_cosim/model/dynamics.py):
 *   odin_ode      xdot = f(x, u, v_c, p), thruster saturation included;
 *   fwd1_odin_ode its forward directional derivative.
 * Default values and the GUID come from the generated odin_build.h.
 */
#include <math.h>
#include <string.h>

#include "model.h"
#include "odin_build.h"
#include "odin_casadi.h"

const char *const odin_variable_names[ODIN_N_VARIABLES] = {
    "time",
#define ODIN_X(name) #name,
    ODIN_STATES(ODIN_X)
#undef ODIN_X
#define ODIN_X(name) "der(" #name ")",
    ODIN_STATES(ODIN_X)
#undef ODIN_X
#define ODIN_X(name) #name,
    ODIN_THRUSTERS(ODIN_X)
    ODIN_CURRENTS(ODIN_X)
#undef ODIN_X
#define ODIN_X(name, check) #name,
    ODIN_PARAMETERS(ODIN_X)
#undef ODIN_X
    "rk4_step",
};

static const int parameter_checks[ODIN_N_PARAMS] = {
#define ODIN_X(name, check) CHECK_##check,
    ODIN_PARAMETERS(ODIN_X)
#undef ODIN_X
};

/* Compile-time consistency of config.h with itself (a negative array size fails). */
typedef char odin_check_n_variables[(ODIN_N_VARIABLES == vr_rk4_step + 1) ? 1 : -1];
typedef char odin_check_n_params[(vr_rk4_step - ODIN_VR_PARAMS == ODIN_N_PARAMS) ? 1 : -1];
typedef char odin_check_n_states[(ODIN_VR_DERIVATIVES - ODIN_VR_STATES == ODIN_N_STATES) ? 1 : -1];
typedef char odin_check_n_inputs[(ODIN_VR_PARAMS - ODIN_VR_THRUSTERS == ODIN_N_THRUSTERS + ODIN_N_CURRENT) ? 1 : -1];

VariableKind odin_variable_kind(unsigned int vr) {
    if (vr == vr_time) return KIND_TIME;
    if (vr < ODIN_VR_DERIVATIVES) return KIND_STATE;
    if (vr < ODIN_VR_THRUSTERS) return KIND_DERIVATIVE;
    if (vr < ODIN_VR_CURRENTS) return KIND_THRUSTER;
    if (vr < ODIN_VR_PARAMS) return KIND_CURRENT;
    if (vr < vr_rk4_step) return KIND_PARAMETER;
    return KIND_RK4_STEP;
}

int odin_parameter_check(size_t index) {
    return index < ODIN_N_PARAMS ? parameter_checks[index] : CHECK_ANY;
}

void odin_set_defaults(ModelData *d) {
    static const double parameter_defaults[ODIN_N_PARAMS] = ODIN_PARAMETER_DEFAULTS;
    static const double state_defaults[ODIN_N_STATES] = ODIN_STATE_DEFAULTS;
    memset(d, 0, sizeof(*d));
    memcpy(d->x, state_defaults, sizeof(d->x));
    memcpy(d->p, parameter_defaults, sizeof(d->p));
    d->rk4_step = ODIN_RK4_STEP_DEFAULT;
}

const char *odin_check_value(unsigned int vr, double value) {
    if (!isfinite(value)) return "is not finite";
    switch (odin_variable_kind(vr)) {
    case KIND_PARAMETER:
        switch (parameter_checks[vr - ODIN_VR_PARAMS]) {
        case CHECK_POSITIVE:
            if (!(value > 0.0)) return "must be > 0";
            break;
        case CHECK_NONNEGATIVE:
            if (!(value >= 0.0)) return "must be >= 0";
            break;
        default:
            break;
        }
        break;
    case KIND_RK4_STEP:
        if (!(value > 0.0)) return "must be > 0";
        break;
    default:
        break;
    }
    return NULL;
}

static int check_block(const double *values, size_t n, unsigned int vr0, const char **problem) {
    size_t i;
    for (i = 0; i < n; i++) {
        const char *why = odin_check_value((unsigned int)(vr0 + i), values[i]);
        if (why) {
            *problem = why;
            return (int)(vr0 + i);
        }
    }
    return -1;
}

int odin_check_all(const ModelData *d, const char **problem) {
    int vr;
    if ((vr = check_block(&d->time, 1, vr_time, problem)) >= 0) return vr;
    if ((vr = check_block(d->x, ODIN_N_STATES, ODIN_VR_STATES, problem)) >= 0) return vr;
    if ((vr = check_block(d->u, ODIN_N_THRUSTERS, ODIN_VR_THRUSTERS, problem)) >= 0) return vr;
    if ((vr = check_block(d->v_c, ODIN_N_CURRENT, ODIN_VR_CURRENTS, problem)) >= 0) return vr;
    if ((vr = check_block(d->p, ODIN_N_PARAMS, ODIN_VR_PARAMS, problem)) >= 0) return vr;
    if ((vr = check_block(&d->rk4_step, 1, vr_rk4_step, problem)) >= 0) return vr;
    return -1;
}

#define P(name) p[vr_##name - ODIN_VR_PARAMS]

int odin_mass_matrix_positive_definite(const double *p) {
    /* M = [m I + diag(A_1), -m S(r_g); m S(r_g), I_b + diag(A_2)], symmetric. */
    double M[6][6];
    double L[6][6];
    const double m = P(mass), gx = P(cg_x), gy = P(cg_y), gz = P(cg_z);
    const double S[3][3] = {{0.0, -gz, gy}, {gz, 0.0, -gx}, {-gy, gx, 0.0}};
    int i, j, k;
    memset(M, 0, sizeof(M));
    M[0][0] = m + P(added_mass_x);
    M[1][1] = m + P(added_mass_y);
    M[2][2] = m + P(added_mass_z);
    M[3][3] = P(inertia_x) + P(added_inertia_x);
    M[4][4] = P(inertia_y) + P(added_inertia_y);
    M[5][5] = P(inertia_z) + P(added_inertia_z);
    for (i = 0; i < 3; i++) {
        for (j = 0; j < 3; j++) {
            M[i][3 + j] = -m * S[i][j];
            M[3 + i][j] = m * S[i][j];
        }
    }
    memset(L, 0, sizeof(L));
    for (j = 0; j < 6; j++) {
        double s = M[j][j];
        for (k = 0; k < j; k++) s -= L[j][k] * L[j][k];
        if (!(s > 1e-12 * fabs(M[j][j])) || !isfinite(s)) return 0;
        L[j][j] = sqrt(s);
        for (i = j + 1; i < 6; i++) {
            double t = M[i][j];
            for (k = 0; k < j; k++) t -= L[i][k] * L[j][k];
            L[i][j] = t / L[j][j];
        }
    }
    return 1;
}

#undef P

void odin_derivatives(const ModelData *d, const double *x, double *xdot) {
    const casadi_real *arg[odin_ode_SZ_ARG > 4 ? odin_ode_SZ_ARG : 4];
    casadi_real *res[odin_ode_SZ_RES > 1 ? odin_ode_SZ_RES : 1];
    casadi_int iw[odin_ode_SZ_IW + 1];
    casadi_real w[odin_ode_SZ_W + 1];
    size_t i;
    for (i = 0; i < sizeof(arg) / sizeof(arg[0]); i++) arg[i] = NULL;
    for (i = 0; i < sizeof(res) / sizeof(res[0]); i++) res[i] = NULL;
    arg[0] = x;
    arg[1] = d->u;
    arg[2] = d->v_c;
    arg[3] = d->p;
    res[0] = xdot;
    odin_ode(arg, res, iw, w, 0);
}

void odin_directional(const ModelData *d, const double *dx, const double *du,
                      const double *dv_c, const double *dp, double *dxdot) {
    /* fwd1_odin_ode(x, u, v_c, p, out_xdot, fwd_x, fwd_u, fwd_v_c, fwd_p) -> fwd_xdot;
       out_xdot (the nominal output) is not used; NULL arguments read as zero. */
    const casadi_real *arg[fwd1_odin_ode_SZ_ARG > 9 ? fwd1_odin_ode_SZ_ARG : 9];
    casadi_real *res[fwd1_odin_ode_SZ_RES > 1 ? fwd1_odin_ode_SZ_RES : 1];
    casadi_int iw[fwd1_odin_ode_SZ_IW + 1];
    casadi_real w[fwd1_odin_ode_SZ_W + 1];
    size_t i;
    for (i = 0; i < sizeof(arg) / sizeof(arg[0]); i++) arg[i] = NULL;
    for (i = 0; i < sizeof(res) / sizeof(res[0]); i++) res[i] = NULL;
    arg[0] = d->x;
    arg[1] = d->u;
    arg[2] = d->v_c;
    arg[3] = d->p;
    arg[5] = dx;
    arg[6] = du;
    arg[7] = dv_c;
    arg[8] = dp;
    res[0] = dxdot;
    fwd1_odin_ode(arg, res, iw, w, 0);
}

static void rk4_step(const ModelData *d, double *x, double h) {
    double k1[ODIN_N_STATES], k2[ODIN_N_STATES], k3[ODIN_N_STATES], k4[ODIN_N_STATES];
    double xt[ODIN_N_STATES];
    const double half = 0.5 * h;
    int i;
    odin_derivatives(d, x, k1);
    for (i = 0; i < ODIN_N_STATES; i++) xt[i] = x[i] + half * k1[i];
    odin_derivatives(d, xt, k2);
    for (i = 0; i < ODIN_N_STATES; i++) xt[i] = x[i] + half * k2[i];
    odin_derivatives(d, xt, k3);
    for (i = 0; i < ODIN_N_STATES; i++) xt[i] = x[i] + h * k3[i];
    odin_derivatives(d, xt, k4);
    for (i = 0; i < ODIN_N_STATES; i++) x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

void odin_integrate(ModelData *d, double t0, double h) {
    double done = 0.0;
    for (;;) {
        const double left = h - done;
        double dt = d->rk4_step;
        int last = 0;
        /* The last sub-step takes whatever is left (up to a rounding margin), so
           the step ends exactly at t0 + h and no sliver of a sub-step remains. */
        if (left <= dt * (1.0 + 1e-9)) {
            dt = left;
            last = 1;
        }
        rk4_step(d, d->x, dt);
        if (last) break;
        done += dt;
    }
    d->time = t0 + h;
}

int odin_first_nonfinite(const double *x, size_t n) {
    size_t i;
    for (i = 0; i < n; i++) {
        if (!isfinite(x[i])) return (int)i;
    }
    return -1;
}

unsigned int odin_layout_hash(void) {
    unsigned int h = 2166136261u;
    int i;
    for (i = 0; i < ODIN_N_VARIABLES; i++) {
        const unsigned char *s = (const unsigned char *)odin_variable_names[i];
        for (; *s; s++) {
            h ^= *s;
            h *= 16777619u;
        }
        h ^= 0xffu;
        h *= 16777619u;
    }
    return h;
}
