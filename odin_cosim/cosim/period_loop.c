/* ------------------------------------------------------------------------
 * odin-cosim: the master's controller periods in C, where nothing else happens.
 *
 * A period of odin_cosim.cosim.master._closed_loop is, for our NMPC with the
 * fast solver over the ODIN FMU (no sensors, no drift, no sonar, no faults):
 * the goal and divergence checks, the disturbance observer's correction and
 * its estimate handed to the controller, the controller's update in one call
 * (nmpc_update of the controller FMU's planning.c), the thrust set on the
 * FMU, the observer told the command, the period's rows recorded and the
 * plant's steps (odin_plant_advance of plant_loop.c).  Made from Python, that
 * is about a hundred microseconds of interpreter per period around the C it
 * calls; here it is the same calls, in the same order, on the same arrays,
 * so the numbers are the same.
 *
 * The loop goes on while every update is accepted and every FMU call returns
 * OK, and gives the period back to the Python loop (which goes on from where
 * this one stopped, exactly as it would have) otherwise:
 *
 *   ODIN_PERIODS_DONE     the run's end, or max_periods made
 *   ODIN_PERIODS_CHECK    the goal may be reached, or the state is not sane:
 *                         the Python loop decides (nothing of the period made)
 *   ODIN_PERIODS_PENDING  the update was not accepted (update_code): the
 *                         observer and the update made, the Python controller
 *                         goes on from the update's results
 *   ODIN_PERIODS_THRUST   the thrust was set, its status is not OK (status)
 *   ODIN_PERIODS_PLANT    the rows recorded, the plant stopped at a call that
 *                         was not OK after `made` steps (status, failed_call)
 *
 * Every pointer is the Python objects' own memory (numpy arrays, ctypes
 * structures); the function pointers are the libraries' own entries.
 * ---------------------------------------------------------------------- */
#define _POSIX_C_SOURCE 199309L /* clock_gettime under -std=c99 */
#include <math.h>
#include <stddef.h>
#include <string.h>
#include <time.h>

enum { ODIN_PERIODS_DONE = 0, ODIN_PERIODS_CHECK = 1, ODIN_PERIODS_PENDING = 2, ODIN_PERIODS_THRUST = 3,
       ODIN_PERIODS_PLANT = 4 };

typedef int (*update_fn)(void *update, double t, int shift);
typedef void (*observer_fn)(void *observer, const double *values);
typedef void (*reference_fn)(const double *e_pinv, const double *u_hover, const double *tau_d, double *u_ref);
typedef int (*fmi2_set_real)(void *, const unsigned int *, size_t, const double *);
typedef int (*fmi3_set_float64)(void *, const unsigned int *, size_t, const double *, size_t);
typedef int (*advance_fn)(int fmi_version, void *do_step, void *get_real, void *instance, double *time, double h,
                          int n, const unsigned int *vr, int n_vr, double *states, int *status, int *failed_call);

typedef struct {
    /* the run (master._LoopPlan) */
    int n_steps, ratio;
    double h;
    const double *lo, *hi;          /* bounds of a sane state (12) */
    int stop_at_goal;
    double goal[3], tolerance, reference_end;
    /* the rows (master._Recorder's arrays) */
    double *states, *commands, *refs, *estimates, *nav_error; /* nav_error NULL: no world */
    double *solve_ms;
    short *status_index;
    short ok_code;
    double *after;                  /* ratio x 12: the states after each step of a period */
    /* the controller: native.UpdateStep and the arrays its SolveInputs reads */
    void *update;
    update_fn update_call;
    double *in_x, *in_u_ref, *in_u_prev, *in_tau_d, *in_w_prev;
    double *run, *w, *thrust, *u_applied, *ref;
    double max_iter;                /* run[0] of an update with multipliers given */
    int n_w;
    double *u_ref, *u_prev, *tau_d; /* what the controller holds between updates */
    /* offset-free control: the observer (NULL: none) and the estimate handed over (set_disturbance) */
    void *observer;
    observer_fn measured, commanded;
    const double *observer_d;
    int offset_free;
    reference_fn reference;
    const double *e_pinv, *u_hover;
    /* the plant (fmu.plant.Plant) */
    int fmi_version;
    void *set_real, *do_step, *get_real, *instance;
    advance_fn advance;
    const unsigned int *vr_thrust, *vr_state;
    int n_vr;
    double *thrust_buf;
    double *time;
    /* where it stopped */
    int k, periods, accepted, last_k, made, status, failed_call, update_code;
    double controller_s, update_ms;
} OdinPeriods;

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double) ts.tv_sec + 1e-9 * (double) ts.tv_nsec;
}

static int all_finite(const double *v, int n) {
    for (int i = 0; i < n; i++) if (!isfinite(v[i])) return 0;
    return 1;
}

/* x: the state at step s->k (12, in and out); at most max_periods periods; one of ODIN_PERIODS_* */
int odin_periods(OdinPeriods *s, double *x, int max_periods) {
    const double h = s->h;
    const int n_steps = s->n_steps, ratio = s->ratio;
    s->periods = s->accepted = s->made = s->status = s->failed_call = 0;
    s->update_code = 0;
    s->controller_s = 0.0;
    while (s->periods < max_periods) {
        const int k = s->k;
        if (k >= n_steps) return ODIN_PERIODS_DONE;
        const double t = k * h;
        if (s->stop_at_goal && t >= s->reference_end) { /* numpy's norm may round otherwise: a margin, Python decides */
            const double d0 = x[0] - s->goal[0], d1 = x[1] - s->goal[1], d2 = x[2] - s->goal[2];
            if (sqrt(d0 * d0 + d1 * d1 + d2 * d2) <= s->tolerance * (1.0 + 1e-9)) return ODIN_PERIODS_CHECK;
        }
        for (int i = 0; i < 12; i++) if (!(x[i] >= s->lo[i] && x[i] <= s->hi[i])) return ODIN_PERIODS_CHECK;
        const double tick = now_s();
        if (s->observer) { /* World.observe: the observer's correction, then set_disturbance */
            s->measured(s->observer, x);
            if (s->offset_free && all_finite(s->observer_d, 6)) {
                memcpy(s->tau_d, s->observer_d, 6 * sizeof(double));
                s->reference(s->e_pinv, s->u_hover, s->tau_d, s->u_ref);
            }
        }
        /* NMPCController._update_step_in_c: start_solve (warm), the inputs as UpdateStep takes them, the call */
        s->run[0] = s->max_iter;
        memcpy(s->in_x, x, 12 * sizeof(double));
        memcpy(s->in_u_ref, s->u_ref, 8 * sizeof(double));
        memcpy(s->in_u_prev, s->u_prev, 8 * sizeof(double));
        memcpy(s->in_tau_d, s->tau_d, 6 * sizeof(double));
        const double start = now_s();
        const int code = s->update_call(s->update, t, 1);
        const double done = now_s();
        s->update_ms = (done - start) * 1e3;
        s->controller_s += done - tick;
        if (code != 0) {
            s->update_code = code;
            return ODIN_PERIODS_PENDING;
        }
        /* accepted: what the controller keeps, and the period's solve time */
        memcpy(s->in_w_prev, s->w, (size_t) s->n_w * sizeof(double));
        memcpy(s->u_prev, s->u_applied, 8 * sizeof(double));
        s->solve_ms[k] = s->update_ms;
        s->accepted++;
        s->last_k = k;
        /* Plant.set_thrust, then World.commanded */
        memcpy(s->thrust_buf, s->thrust, 8 * sizeof(double));
        s->status = s->fmi_version == 3
                        ? ((fmi3_set_float64) s->set_real)(s->instance, s->vr_thrust, 8, s->thrust_buf, 8)
                        : ((fmi2_set_real) s->set_real)(s->instance, s->vr_thrust, 8, s->thrust_buf);
        if (s->status != 0) return ODIN_PERIODS_THRUST;
        if (s->observer) s->commanded(s->observer, s->thrust);
        /* the period's rows: the state before each step, the command and reference held over the period */
        const int m = ratio < n_steps - k ? ratio : n_steps - k;
        memcpy(s->states + 12 * (size_t) k, x, 12 * sizeof(double));
        for (int j = 0; j < m; j++) {
            const size_t row = (size_t) (k + j);
            memcpy(s->commands + 8 * row, s->thrust, 8 * sizeof(double));
            memcpy(s->refs + 6 * row, s->ref, 6 * sizeof(double));
            memcpy(s->estimates + 12 * row, x, 12 * sizeof(double));
            if (s->nav_error) s->nav_error[row] = 0.0;
            s->status_index[row] = s->ok_code;
        }
        /* Plant.advance */
        const int made = s->advance(s->fmi_version, s->do_step, s->get_real, s->instance, s->time, h, m, s->vr_state,
                                    s->n_vr, s->after, &s->status, &s->failed_call);
        const int kept = made < m - 1 ? made : m - 1;
        if (kept > 0) memcpy(s->states + 12 * (size_t) (k + 1), s->after, 12 * sizeof(double) * (size_t) kept);
        if (made < m) {
            s->made = made;
            return ODIN_PERIODS_PLANT;
        }
        memcpy(x, s->after + 12 * (size_t) (m - 1), 12 * sizeof(double));
        s->k = k + m;
        s->periods++;
    }
    return ODIN_PERIODS_DONE;
}
