/*
 * cosimulation.c -- the version-neutral core of the controller FMU's FMI glue:
 * logging, state checks, the instance, values and doStep.  See cosimulation.h.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cosimulation.h"
#include "odin_nmpc_design.h"
#include "resources.h"
#include "solver_loader.h"

/* ---------------------------------------------------------------------------
 * Logging and state checks
 * ------------------------------------------------------------------------- */

static const char *const category_names[NMPC_N_CATEGORIES] = {"logStatusError", "logStatusWarning", "logCalls",
                                                              "logUpdates"};

static const char *state_name(const NmpcFMI *fmi, int state) {
    int bit;
    for (bit = 0; bit < fmi->n_state_bits; bit++) {
        if (state == (1 << bit)) return fmi->state_names[bit];
    }
    return "unknown";
}

static void format_states(const NmpcFMI *fmi, int mask, char *buf, size_t size) {
    int bit;
    size_t used = 0;
    buf[0] = '\0';
    for (bit = 0; bit < fmi->n_state_bits; bit++) {
        if (mask & (1 << bit)) {
            int n = snprintf(buf + used, size - used, "%s%s", used ? ", " : "", fmi->state_names[bit]);
            if (n < 0 || (size_t)n >= size - used) return;
            used += (size_t)n;
        }
    }
}

static void vlog(const NmpcFMI *fmi, const NmpcLogger *logger, const char *instanceName, NmpcStatus status,
                 const char *category, const char *fmt, va_list ap) {
    char buf[2048];
    char *s;
    if (!logger->callback) return;
    vsnprintf(buf, sizeof(buf), fmt, ap);
    for (s = buf; *s; s++) { /* importers may pass the message through printf again */
        if (*s == '%') *s = '?';
    }
    fmi->deliver(logger, instanceName, status, category, buf);
}

void nmpc_log_to(const NmpcFMI *fmi, const NmpcLogger *logger, const char *instanceName, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(fmi, logger, instanceName, NmpcError, "logStatusError", fmt, ap);
    va_end(ap);
}

void nmpc_log_error(NmpcInstance *comp, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(comp->fmi, &comp->logger, comp->instanceName, NmpcError, "logStatusError", fmt, ap);
    va_end(ap);
}

static void log_category(NmpcInstance *comp, unsigned int category, NmpcStatus status, const char *name,
                         const char *fmt, ...) {
    va_list ap;
    if (!comp->loggingOn || !(comp->logCategories & category)) return;
    va_start(ap, fmt);
    vlog(comp->fmi, &comp->logger, comp->instanceName, status, name, fmt, ap);
    va_end(ap);
}

void nmpc_log_calls(NmpcInstance *comp, const char *fmt, ...) {
    va_list ap;
    if (!comp->loggingOn || !(comp->logCategories & NMPC_LOG_CALLS)) return;
    va_start(ap, fmt);
    vlog(comp->fmi, &comp->logger, comp->instanceName, NmpcOK, "logCalls", fmt, ap);
    va_end(ap);
}

void nmpc_log_null(NmpcInstance *comp, const char *function, const char *argument) {
    nmpc_log_error(comp, "%s: argument \"%s\" is NULL", function, argument);
}

int nmpc_allowed(NmpcInstance *comp, int mask, const char *function) {
    char expected[400];
    if (!comp) return 0;
    if (comp->state & mask) return 1;
    format_states(comp->fmi, mask, expected, sizeof(expected));
    nmpc_log_error(comp, "%s: not allowed in state %s (allowed in: %s)", function, state_name(comp->fmi, comp->state),
                   expected);
    return 0;
}

/* ---------------------------------------------------------------------------
 * The variables
 * ------------------------------------------------------------------------- */

static NmpcKind kind_of(unsigned int vr) {
    if (vr < NMPC_VR_STATES) return NMPC_KIND_TIME;
    if (vr < NMPC_VR_CURRENT) return NMPC_KIND_STATE;
    if (vr < NMPC_VR_THRUSTS) return NMPC_KIND_CURRENT;
    if (vr < NMPC_VR_STATUS) return NMPC_KIND_THRUST;
    if (vr == NMPC_VR_STATUS) return NMPC_KIND_STATUS;
    if (vr == NMPC_VR_FAILURE) return NMPC_KIND_FAILURE;
    if (vr == NMPC_VR_SOLVE_TIME) return NMPC_KIND_SOLVE_TIME;
    if (vr < NMPC_VR_TUNABLES) return NMPC_KIND_COMPILED;
    if (vr < NMPC_VR_BOUNDS) return NMPC_KIND_TUNABLE;
    return NMPC_KIND_BOUND;
}

static int is_integer(NmpcKind kind) { return kind == NMPC_KIND_STATUS || kind == NMPC_KIND_FAILURE; }

/* vr exists and has the type of the call (Real/Float64 or Integer/Int32) */
static int check_vr(NmpcInstance *comp, const char *function, unsigned int vr, int integer) {
    const char *type = integer ? comp->fmi->integer_type : comp->fmi->real_type;
    if (vr >= NMPC_N_VARIABLES) {
        nmpc_log_error(comp, "%s: unknown value reference vr=%u (this FMU has the value references 0..%d)", function,
                       vr, NMPC_N_VARIABLES - 1);
        return 0;
    }
    if (is_integer(kind_of(vr)) != (integer != 0)) {
        nmpc_log_error(comp, "%s: variable \"%s\" (vr=%u) is not of type %s (it is %s)", function,
                       nmpc_variable_names[vr], vr, type,
                       integer ? comp->fmi->real_type : comp->fmi->integer_type);
        return 0;
    }
    return 1;
}

static double *tunable(NmpcTunables *t, unsigned int vr) {
    switch (vr - NMPC_VR_TUNABLES) {
    case 0: return &t->speed;
    case 1: return &t->k_rep;
    case 2: return &t->apf_influence;
    default: return &t->sensor_range;
    }
}

/* ---------------------------------------------------------------------------
 * Instance life cycle
 * ------------------------------------------------------------------------- */

NmpcStatus nmpc_set_debug_logging(NmpcInstance *comp, const char *function, int loggingOn, size_t nCategories,
                                  const char *const categories[]) {
    unsigned int selected = 0;
    size_t i, k;
    if (nCategories > 0 && categories == NULL) {
        nmpc_log_null(comp, function, "categories");
        return NmpcError;
    }
    for (i = 0; i < nCategories; i++) {
        int found = 0;
        if (categories[i] == NULL) {
            nmpc_log_error(comp, "%s: categories[%u] is NULL", function, (unsigned)i);
            return NmpcError;
        }
        for (k = 0; k < NMPC_N_CATEGORIES; k++) {
            if (strcmp(categories[i], category_names[k]) == 0) {
                selected |= 1u << k;
                found = 1;
            }
        }
        if (!found) {
            nmpc_log_error(comp, "%s: unknown log category \"%s\" (known: logStatusError, logStatusWarning, "
                           "logCalls, logUpdates)", function, categories[i]);
            return NmpcError;
        }
    }
    if (nCategories == 0) selected = NMPC_ALL_CATEGORIES;
    comp->loggingOn = loggingOn ? 1 : 0;
    if (loggingOn) {
        comp->logCategories |= selected;
    } else {
        comp->logCategories &= ~selected;
    }
    return NmpcOK;
}

int nmpc_check_instance_name(const NmpcFMI *fmi, const NmpcLogger *logger, const char *function,
                             const char *instanceName) {
    if (instanceName != NULL && instanceName[0] != '\0') return 1;
    nmpc_log_to(fmi, logger, instanceName, "%s: argument \"instanceName\" must be a non-empty string", function);
    return 0;
}

int nmpc_check_token(const NmpcFMI *fmi, const NmpcLogger *logger, const char *function, const char *instanceName,
                     const char *token) {
    if (token != NULL && strcmp(token, NMPC_TOKEN) == 0) return 1;
    nmpc_log_to(fmi, logger, instanceName, "%s: %s \"%s\" does not match the %s of this binary \"%s\"; the "
                "modelDescription.xml belongs to another export", function, fmi->token_argument,
                token ? token : "(NULL)", fmi->token_name, NMPC_TOKEN);
    return 0;
}

static void set_start_values(NmpcInstance *comp) {
    memcpy(comp->x, nmpc_start_state, sizeof(comp->x));
    memcpy(comp->current, nmpc_start_current, sizeof(comp->current));
    for (int j = 0; j < NMPC_N_THRUSTERS; j++) {
        comp->bounds[j] = -NMPC_THRUST_LIMIT;
        comp->bounds[NMPC_N_THRUSTERS + j] = NMPC_THRUST_LIMIT;
    }
    nmpc_default_tunables(&comp->tunables);
    memset(&comp->decision, 0, sizeof(comp->decision));
    nmpc_hover_thrust(comp->decision.thrust);
    comp->decision.status = NMPC_STATUS_NONE;
    comp->time = 0.0;
    comp->stop_time_defined = 0;
    comp->stop_time = 0.0;
    comp->have_update = 0;
    comp->last_update = 0.0;
}

static void warn_about_obstacles(NmpcInstance *comp, const char *function, int n_obstacles) {
    if (n_obstacles > 0 && !nmpc_controller_constraints_compiled() && NMPC_OBSTACLE_CONSTRAINTS_ASKED) {
        log_category(comp, NMPC_LOG_WARNING, NmpcWarning, "logStatusWarning",
                     "%s: resources/" NMPC_OBSTACLES_FILE " has %d obstacles, but the controller was exported without "
                     "obstacle constraints (its scenario had no obstacles): the APF and the reference's detour "
                     "avoid them, the OCP does not; export with --obstacle-slots to compile them in", function,
                     n_obstacles);
    } else if (n_obstacles > nmpc_controller_obstacle_slots() && nmpc_controller_constraints_compiled()) {
        log_category(comp, NMPC_LOG_WARNING, NmpcWarning, "logStatusWarning",
                     "%s: resources/" NMPC_OBSTACLES_FILE " has %d obstacles; the OCP constrains the %d nearest at "
                     "each update (its slots are compiled in; export with --obstacle-slots for more)", function,
                     n_obstacles, nmpc_controller_obstacle_slots());
    }
}

NmpcInstance *nmpc_new_instance(const NmpcFMI *fmi, const NmpcLogger *logger, const char *function,
                                const char *instanceName, char *resource_dir, int loggingOn) {
    char error[1024] = "";
    double *centers = NULL, *radii = NULL, *waypoints = NULL;
    int n_obstacles = 0, n_waypoints = 0;
    NmpcInstance *comp = (NmpcInstance *)calloc(1, sizeof(NmpcInstance));
    const size_t len = strlen(instanceName);
    if (comp) comp->instanceName = (char *)malloc(len + 1);
    if (comp == NULL || comp->instanceName == NULL) {
        free(comp);
        free(resource_dir);
        nmpc_log_to(fmi, logger, instanceName, "%s: out of memory", function);
        return NULL;
    }
    memcpy(comp->instanceName, instanceName, len + 1);
    comp->fmi = fmi;
    comp->logger = *logger;
    comp->loggingOn = loggingOn ? 1 : 0;
    comp->logCategories = loggingOn ? NMPC_ALL_CATEGORIES : 0u;
    comp->resource_dir = resource_dir;
    set_start_values(comp);
    char kernel[512] = "";
    if (nmpc_solver_load(kernel, sizeof(kernel), error, sizeof(error)) == 0 &&
        nmpc_read_obstacles(resource_dir, &centers, &radii, &n_obstacles, error, sizeof(error)) == 0 &&
        nmpc_read_path(resource_dir, &waypoints, &n_waypoints, error, sizeof(error)) == 0) {
        comp->controller = nmpc_controller_create(centers, radii, n_obstacles, waypoints, n_waypoints,
                                                  &comp->tunables, error, sizeof(error));
    }
    free(centers);
    free(radii);
    free(waypoints);
    if (!comp->controller) {
        nmpc_log_to(fmi, logger, instanceName, "%s: %s", function, error);
        free(comp->instanceName);
        free(comp->resource_dir);
        free(comp);
        return NULL;
    }
    warn_about_obstacles(comp, function, n_obstacles);
    comp->state = fmi->states.instantiated;
    nmpc_log_calls(comp, "%s: %d obstacles, %d waypoints from %s; BLASFEO %s", function, n_obstacles, n_waypoints,
                   resource_dir, kernel);
    return comp;
}

void nmpc_free_instance(NmpcInstance *comp, const char *function) {
    nmpc_log_calls(comp, "%s", function);
    nmpc_controller_free(comp->controller);
    free(comp->resource_dir);
    free(comp->instanceName);
    free(comp);
}

NmpcStatus nmpc_setup_experiment(NmpcInstance *comp, const char *function, double startTime, int stopTimeDefined,
                                 double stopTime) {
    if (!isfinite(startTime)) {
        nmpc_log_error(comp, "%s: startTime = %.17g is not finite", function, startTime);
        return NmpcError;
    }
    if (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime)) {
        nmpc_log_error(comp, "%s: stopTime = %.17g must be finite and >= startTime = %.17g", function, stopTime,
                       startTime);
        return NmpcError;
    }
    nmpc_log_calls(comp, "%s: startTime = %.17g", function, startTime);
    comp->time = startTime;
    comp->stop_time_defined = stopTimeDefined ? 1 : 0;
    comp->stop_time = stopTimeDefined ? stopTime : 0.0;
    return NmpcOK;
}

NmpcStatus nmpc_exit_initialization(NmpcInstance *comp, const char *function) {
    char error[1024] = "";
    if (nmpc_controller_configure(comp->controller, &comp->tunables, error, sizeof(error)) != 0) {
        nmpc_log_error(comp, "%s: the reference with speed = %.17g: %s", function, comp->tunables.speed, error);
        return NmpcError;
    }
    nmpc_log_calls(comp, "%s: the reference reaches the goal at t = %.17g s", function,
                   nmpc_controller_reference_end_time(comp->controller));
    comp->state = comp->fmi->states.step;
    return NmpcOK;
}

void nmpc_terminate(NmpcInstance *comp, const char *function) {
    nmpc_log_calls(comp, "%s", function);
    comp->state = comp->fmi->states.terminated;
}

NmpcStatus nmpc_reset(NmpcInstance *comp, const char *function) {
    char error[1024] = "";
    NmpcTunables start;
    nmpc_log_calls(comp, "%s", function);
    nmpc_default_tunables(&start);
    if (nmpc_controller_reset(comp->controller) != 0 ||
        nmpc_controller_configure(comp->controller, &start, error, sizeof(error)) != 0) {
        nmpc_log_error(comp, "%s: %s", function, error[0] ? error : "out of memory (the solver workspaces)");
        comp->state = comp->fmi->states.error;
        return NmpcError;
    }
    set_start_values(comp);
    comp->state = comp->fmi->states.instantiated;
    return NmpcOK;
}

/* ---------------------------------------------------------------------------
 * Getting and setting values
 * ------------------------------------------------------------------------- */

NmpcStatus nmpc_get_reals(NmpcInstance *comp, const char *function, const unsigned int vr[], size_t n,
                          double values[]) {
    size_t i;
    for (i = 0; i < n; i++) {
        if (!check_vr(comp, function, vr[i], 0)) return NmpcError;
    }
    for (i = 0; i < n; i++) {
        const unsigned int r = vr[i];
        switch (kind_of(r)) {
        case NMPC_KIND_TIME: values[i] = comp->time; break;
        case NMPC_KIND_STATE: values[i] = comp->x[r - NMPC_VR_STATES]; break;
        case NMPC_KIND_CURRENT: values[i] = comp->current[r - NMPC_VR_CURRENT]; break;
        case NMPC_KIND_THRUST: values[i] = comp->decision.thrust[r - NMPC_VR_THRUSTS]; break;
        case NMPC_KIND_SOLVE_TIME: values[i] = comp->decision.solve_time; break;
        case NMPC_KIND_COMPILED: values[i] = nmpc_compiled_values[r - NMPC_VR_COMPILED]; break;
        case NMPC_KIND_TUNABLE: values[i] = *tunable(&comp->tunables, r); break;
        case NMPC_KIND_BOUND: values[i] = comp->bounds[r - NMPC_VR_BOUNDS]; break;
        default: break;
        }
    }
    return NmpcOK;
}

NmpcStatus nmpc_get_integers(NmpcInstance *comp, const char *function, const unsigned int vr[], size_t n,
                             int values[]) {
    size_t i;
    for (i = 0; i < n; i++) {
        if (!check_vr(comp, function, vr[i], 1)) return NmpcError;
    }
    for (i = 0; i < n; i++) {
        values[i] = kind_of(vr[i]) == NMPC_KIND_STATUS ? comp->decision.status : comp->decision.failure;
    }
    return NmpcOK;
}

/* why a value of variable `vr` is refused (NULL: accepted) */
static const char *value_problem(unsigned int vr, double value, char *buf, size_t size) {
    const NmpcKind kind = kind_of(vr);
    if (!isfinite(value)) return "is not finite";
    if (kind == NMPC_KIND_COMPILED && value != nmpc_compiled_values[vr - NMPC_VR_COMPILED]) {
        snprintf(buf, size, "differs from %.17g, the value compiled into the controller's optimal control problem; "
                 "re-export the controller (odin-cosim controller export) with the new value in the scenario",
                 nmpc_compiled_values[vr - NMPC_VR_COMPILED]);
        return buf;
    }
    if (kind == NMPC_KIND_TUNABLE && !(value > 0)) return "must be > 0";
    if (kind == NMPC_KIND_BOUND && !(fabs(value) <= NMPC_THRUST_LIMIT)) {
        snprintf(buf, size, "is beyond the thruster limit thrust_limit = %.17g (compiled in)", NMPC_THRUST_LIMIT);
        return buf;
    }
    return NULL;
}

static int settable_in(const NmpcInstance *comp, NmpcKind kind) {
    const NmpcStates *s = &comp->fmi->states;
    switch (kind) {
    case NMPC_KIND_STATE:
    case NMPC_KIND_CURRENT:
    case NMPC_KIND_BOUND: return s->instantiated | s->initialization_mode | s->step;
    case NMPC_KIND_COMPILED:
    case NMPC_KIND_TUNABLE: return s->instantiated | s->initialization_mode;
    default: return 0;
    }
}

static const char *describe(NmpcKind kind) {
    switch (kind) {
    case NMPC_KIND_TIME: return "the independent variable";
    case NMPC_KIND_THRUST:
    case NMPC_KIND_SOLVE_TIME: return "an output";
    case NMPC_KIND_COMPILED:
    case NMPC_KIND_TUNABLE: return "a fixed parameter: it can be set only before initialization ends";
    default: return "an input";
    }
}

NmpcStatus nmpc_set_reals(NmpcInstance *comp, const char *function, const unsigned int vr[], size_t n,
                          const double values[]) {
    size_t i;
    for (i = 0; i < n; i++) { /* check everything first: a rejected call changes nothing */
        const unsigned int r = vr[i];
        char buf[400];
        const char *problem;
        if (!check_vr(comp, function, r, 0)) return NmpcError;
        if (!(settable_in(comp, kind_of(r)) & comp->state)) {
            nmpc_log_error(comp, "%s: variable \"%s\" (vr=%u) is %s; it cannot be set in state %s", function,
                           nmpc_variable_names[r], r, describe(kind_of(r)), state_name(comp->fmi, comp->state));
            return NmpcError;
        }
        problem = value_problem(r, values[i], buf, sizeof(buf));
        if (problem) {
            nmpc_log_error(comp, "%s: variable \"%s\" (vr=%u) = %.17g %s", function, nmpc_variable_names[r], r,
                           values[i], problem);
            return NmpcError;
        }
    }
    for (i = 0; i < n; i++) {
        const unsigned int r = vr[i];
        switch (kind_of(r)) {
        case NMPC_KIND_STATE: comp->x[r - NMPC_VR_STATES] = values[i]; break;
        case NMPC_KIND_CURRENT: comp->current[r - NMPC_VR_CURRENT] = values[i]; break;
        case NMPC_KIND_TUNABLE: *tunable(&comp->tunables, r) = values[i]; break;
        case NMPC_KIND_BOUND: comp->bounds[r - NMPC_VR_BOUNDS] = values[i]; break;
        default: break; /* a compiled parameter set to its own value */
        }
    }
    return NmpcOK;
}

NmpcStatus nmpc_set_integers(NmpcInstance *comp, const char *function, const unsigned int vr[], size_t n,
                             const int values[]) {
    (void)values;
    if (n == 0) return NmpcOK;
    if (!check_vr(comp, function, vr[0], 1)) return NmpcError;
    nmpc_log_error(comp, "%s: variable \"%s\" (vr=%u) is an output; it cannot be set", function,
                   nmpc_variable_names[vr[0]], vr[0]);
    return NmpcError;
}

NmpcStatus nmpc_no_variables(NmpcInstance *comp, const char *function, const char *type, const unsigned int vr[],
                             size_t n) {
    if (n == 0) return NmpcOK;
    nmpc_log_error(comp, "%s: unknown value reference vr=%u (this FMU has no %s variables; its variables are %s "
                   "and %s)", function, vr ? vr[0] : 0u, type, comp->fmi->real_type, comp->fmi->integer_type);
    return NmpcError;
}

/* ---------------------------------------------------------------------------
 * doStep: a control update when the step starts at a multiple of sample_time
 * ------------------------------------------------------------------------- */

#define GRID_TOL 1e-9 /* in units of sample_time */

static const char *status_text(int status) {
    switch (status) {
    case NMPC_STATUS_CONVERGED: return "solved (converged)";
    case NMPC_STATUS_ITERATION_LIMIT: return "solved (iteration limit)";
    case NMPC_STATUS_RETRIED: return "solved by the robust retry";
    case NMPC_STATUS_SHIFTED: return "fallback: shifted plan";
    case NMPC_STATUS_HOLD: return "fallback: LQR hold";
    case NMPC_STATUS_HOVER: return "fallback: hover thrust";
    default: return "no update";
    }
}

static int update(NmpcInstance *comp, const char *function, double t, double index) {
    NmpcDecision *d = &comp->decision;
    char error[300];
    if (nmpc_controller_set_bounds(comp->controller, comp->bounds, comp->bounds + NMPC_N_THRUSTERS, error,
                                   sizeof(error)) != 0) {
        nmpc_log_error(comp, "%s: at t = %.17g: %s", function, t, error);
        return 0;
    }
    nmpc_controller_update(comp->controller, t, comp->x, comp->current, d);
    comp->have_update = 1;
    comp->last_update = index;
    log_category(comp, NMPC_LOG_UPDATES, NmpcOK, "logUpdates", "update at t = %.17g: solver_status %d (%s), "
                 "failure_reason %d, %d SQP iterations%s, HPIPM status %d, solve_time %.3g s, next update prepared "
                 "in %.3g s", t, d->status, status_text(d->status), d->failure, d->sqp_iterations,
                 d->feedback ? " (real-time iteration feedback)" : "", d->hpipm_status, d->solve_time,
                 d->prepare_time);
    return 1;
}

NmpcStatus nmpc_do_step(NmpcInstance *comp, const char *function, double currentCommunicationPoint,
                        double communicationStepSize) {
    const double t = currentCommunicationPoint, h = communicationStepSize, ts = NMPC_SAMPLE_TIME;
    double tol, k, next;
    int on_grid;
    if (!(isfinite(h) && h > 0.0)) {
        nmpc_log_error(comp, "%s: communicationStepSize = %.17g must be finite and > 0", function, h);
        return NmpcError;
    }
    tol = 1e-9 * (1.0 + fabs(comp->time));
    if (!(fabs(t - comp->time) <= tol)) {
        nmpc_log_error(comp, "%s: currentCommunicationPoint = %.17g does not match the FMU time %.17g", function, t,
                       comp->time);
        return NmpcError;
    }
    if (comp->stop_time_defined && t + h > comp->stop_time + 1e-9 * (1.0 + fabs(comp->stop_time))) {
        nmpc_log_error(comp, "%s: the step to t = %.17g passes stopTime = %.17g", function, t + h, comp->stop_time);
        return NmpcError;
    }
    k = round(t / ts);
    on_grid = fabs(t / ts - k) <= GRID_TOL;
    next = on_grid ? k + 1.0 : ceil(t / ts);
    if ((t + h) / ts > next + GRID_TOL) {
        nmpc_log_error(comp, "%s: the step from t = %.17g by communicationStepSize = %.17g passes the control update "
                       "at t = %.17g (sample_time = %.17g): the controller needs its inputs at every multiple of "
                       "sample_time; step to it at most", function, t, h, next * ts, ts);
        return NmpcError;
    }
    nmpc_log_calls(comp, "%s: t = %.17g, h = %.17g", function, t, h);
    if (on_grid && (!comp->have_update || k > comp->last_update) && !update(comp, function, t, k)) return NmpcError;
    comp->time = t + h;
    return NmpcOK;
}
