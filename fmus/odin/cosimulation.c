/*
 * cosimulation.c -- the version-neutral core of the ODIN FMU's FMI glue:
 * logging, state checks, the instance, values, directional derivatives, the
 * Model Exchange helpers and doStep.  See cosimulation.h.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cosimulation.h"
#include "odin_build.h"

/* ---------------------------------------------------------------------------
 * Logging and state checks
 * ------------------------------------------------------------------------- */

static const char *const category_names[ODIN_N_CATEGORIES] = {"logStatusError", "logStatusWarning", "logCalls"};

const char *odin_state_name(const OdinFMI *fmi, int state) {
    int bit;
    for (bit = 0; bit < fmi->n_state_bits; bit++) {
        if (state == (1 << bit)) return fmi->state_names[bit];
    }
    return "unknown";
}

const char *odin_type_name(OdinType type) {
    return type == OdinModelExchange ? "Model Exchange" : "Co-Simulation";
}

static void format_states(const OdinFMI *fmi, int mask, char *buf, size_t size) {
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

static void vlog(const OdinFMI *fmi, const OdinLogger *logger, const char *instanceName, OdinStatus status,
                 const char *category, const char *fmt, va_list ap) {
    char buf[1024];
    char *s;
    if (!logger->callback) return;
    vsnprintf(buf, sizeof(buf), fmt, ap);
    /* importers may pass the message through printf again: keep it free of '%' */
    for (s = buf; *s; s++) {
        if (*s == '%') *s = '?';
    }
    fmi->deliver(logger, instanceName, status, category, buf);
}

void odin_log_to(const OdinFMI *fmi, const OdinLogger *logger, const char *instanceName, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(fmi, logger, instanceName, OdinError, "logStatusError", fmt, ap);
    va_end(ap);
}

void odin_log_error(OdinInstance *comp, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(comp->fmi, &comp->logger, comp->instanceName, OdinError, "logStatusError", fmt, ap);
    va_end(ap);
}

void odin_log_discard(OdinInstance *comp, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(comp->fmi, &comp->logger, comp->instanceName, OdinDiscard, "logStatusWarning", fmt, ap);
    va_end(ap);
}

void odin_log_calls(OdinInstance *comp, const char *fmt, ...) {
    va_list ap;
    if (!comp->loggingOn || !(comp->logCategories & LOG_CALLS)) return;
    va_start(ap, fmt);
    vlog(comp->fmi, &comp->logger, comp->instanceName, OdinOK, "logCalls", fmt, ap);
    va_end(ap);
}

void odin_log_null(OdinInstance *comp, const char *function, const char *argument) {
    odin_log_error(comp, "%s: argument \"%s\" is NULL", function, argument);
}

int odin_allowed(OdinInstance *comp, int mask, const char *function) {
    char expected[400];
    if (!comp) return 0;
    if (comp->state & mask) return 1;
    format_states(comp->fmi, mask, expected, sizeof(expected));
    odin_log_error(comp, "%s: not allowed in state %s (allowed in: %s)", function,
                   odin_state_name(comp->fmi, comp->state), expected);
    return 0;
}

int odin_require_type(OdinInstance *comp, OdinType type, const char *function) {
    if (comp->type == type) return 1;
    odin_log_error(comp, "%s: only available in %s; this instance is %s", function, odin_type_name(type),
                   odin_type_name(comp->type));
    return 0;
}

int odin_check_vr(OdinInstance *comp, const char *function, unsigned int vr) {
    if (vr < ODIN_N_VARIABLES) return 1;
    odin_log_error(comp, "%s: unknown value reference vr=%u (this FMU has %s variables 0..%d)", function, vr,
                   comp->fmi->variable_type, ODIN_N_VARIABLES - 1);
    return 0;
}

int odin_check_length(OdinInstance *comp, const char *function, const char *argument, size_t n, size_t expected) {
    if (n == expected) return 1;
    odin_log_error(comp, "%s: %s = %u, but this FMU has %u", function, argument, (unsigned)n, (unsigned)expected);
    return 0;
}

OdinStatus odin_computation_failed(OdinInstance *comp, const char *function, int vr, double value) {
    comp->state = comp->fmi->states.error;
    odin_log_error(comp, "%s: \"%s\" (vr=%d) = %.17g is not finite at t = %.17g; the FMU keeps the last valid "
                   "values and is now in state Error (call %s)",
                   function, odin_variable_names[vr], vr, value, comp->data.time, comp->fmi->recovery);
    return OdinError;
}

/* ---------------------------------------------------------------------------
 * Instance life cycle
 * ------------------------------------------------------------------------- */

OdinStatus odin_set_debug_logging(OdinInstance *comp, const char *function, int loggingOn, size_t nCategories,
                                  const char *const categories[]) {
    unsigned int selected = 0;
    size_t i, k;
    if (nCategories > 0 && categories == NULL) {
        odin_log_null(comp, function, "categories");
        return OdinError;
    }
    for (i = 0; i < nCategories; i++) {
        int found = 0;
        if (categories[i] == NULL) {
            odin_log_error(comp, "%s: categories[%u] is NULL", function, (unsigned)i);
            return OdinError;
        }
        for (k = 0; k < ODIN_N_CATEGORIES; k++) {
            if (strcmp(categories[i], category_names[k]) == 0) {
                selected |= 1u << k;
                found = 1;
            }
        }
        if (!found) {
            odin_log_error(comp, "%s: unknown log category \"%s\" (known: logStatusError, logStatusWarning, "
                           "logCalls)", function, categories[i]);
            return OdinError;
        }
    }
    if (nCategories == 0) selected = ODIN_ALL_CATEGORIES;
    comp->loggingOn = loggingOn ? 1 : 0;
    if (loggingOn) {
        comp->logCategories |= selected;
    } else {
        comp->logCategories &= ~selected;
    }
    return OdinOK;
}

int odin_check_instance_name(const OdinFMI *fmi, const OdinLogger *logger, const char *function,
                             const char *instanceName) {
    if (instanceName != NULL && instanceName[0] != '\0') return 1;
    odin_log_to(fmi, logger, instanceName, "%s: argument \"instanceName\" must be a non-empty string", function);
    return 0;
}

int odin_check_token(const OdinFMI *fmi, const OdinLogger *logger, const char *function, const char *instanceName,
                     const char *token) {
    if (token != NULL && strcmp(token, ODIN_GUID) == 0) return 1;
    odin_log_to(fmi, logger, instanceName, "%s: %s \"%s\" does not match the %s of this binary \"%s\"; the "
                "modelDescription.xml belongs to another build", function, fmi->token_argument,
                token ? token : "(NULL)", fmi->token_name, ODIN_GUID);
    return 0;
}

/* ---------------------------------------------------------------------------
 * Start values carried in resources/start_values.txt
 *
 * A system structure (odin_cosim.fmu.ssp) gives its copy of the FMU the
 * scenario's start state, current and vehicle parameters as start values:
 * in modelDescription.xml and in this file, which the instance applies when
 * it is created, so an engine that sets no start value (libcosim does not
 * set outputs, Ecos applies a parameter set only when named) still runs the
 * scenario.  One "name value" pair a line; '#' starts a comment.  A file
 * that names an unknown variable or holds a bad number fails instantiation.
 * ------------------------------------------------------------------------- */

#define ODIN_START_VALUES_FILE "start_values.txt"

static int hex_digit(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

char *odin_path_from_uri(const char *uri) {
    const char *path;
    char *out;
    size_t i, n = 0;
    if (uri == NULL) return NULL;
    if (strncmp(uri, "file://localhost/", 17) == 0) {
        path = uri + 16;
    } else if (strncmp(uri, "file:///", 8) == 0) {
        path = uri + 7;
    } else if (strncmp(uri, "file:/", 6) == 0 && uri[6] != '/') {
        path = uri + 5;
    } else {
        return NULL;
    }
    out = (char *)malloc(strlen(path) + 1);
    if (out == NULL) return NULL;
    for (i = 0; path[i]; i++) {
        if (path[i] == '%' && hex_digit(path[i + 1]) >= 0 && hex_digit(path[i + 2]) >= 0) {
            out[n++] = (char)(16 * hex_digit(path[i + 1]) + hex_digit(path[i + 2]));
            i += 2;
        } else {
            out[n++] = path[i];
        }
    }
    out[n] = '\0';
    return out;
}

static int variable_index(const char *name) {
    int vr;
    for (vr = 0; vr < ODIN_N_VARIABLES; vr++) {
        if (odin_variable_names[vr] != NULL && strcmp(odin_variable_names[vr], name) == 0) return vr;
    }
    return -1;
}

/* Apply resources/start_values.txt when it exists: 0 on success (or no file), -1 after logging the problem. */
static int odin_read_start_values(OdinInstance *comp, const char *function, const char *resource_dir) {
    char path[4096], line[512], name[256];
    size_t len;
    int line_no = 0, applied = 0;
    FILE *file;
    if (resource_dir == NULL || resource_dir[0] == '\0') return 0;
    len = strlen(resource_dir);
    if (len + sizeof(ODIN_START_VALUES_FILE) + 2 > sizeof(path)) return 0;
    snprintf(path, sizeof(path), "%s%s%s", resource_dir, resource_dir[len - 1] == '/' ? "" : "/",
             ODIN_START_VALUES_FILE);
    file = fopen(path, "r");
    if (file == NULL) return 0; /* the plain FMU: its built-in defaults */
    while (fgets(line, sizeof(line), file) != NULL) {
        char *hash = strchr(line, '#'), *end;
        const char *rest;
        double value;
        int vr, used = 0;
        unsigned int ref;
        line_no++;
        if (hash) *hash = '\0';
        if (sscanf(line, " %255s%n", name, &used) != 1) continue; /* blank or comment */
        rest = line + used;
        value = strtod(rest, &end);
        while (*end == ' ' || *end == '\t' || *end == '\r' || *end == '\n') end++;
        vr = variable_index(name);
        if (vr < 0 || end == rest || *end != '\0') {
            odin_log_error(comp, "%s: %s line %d: %s", function, path, line_no,
                           vr < 0 ? "names no variable of this FMU" : "expected \"name value\" with a number");
            fclose(file);
            return -1;
        }
        ref = (unsigned int)vr;
        if (odin_set_values(comp, function, &ref, 1, &value) != OdinOK) {
            fclose(file);
            return -1;
        }
        applied++;
    }
    fclose(file);
    odin_log_calls(comp, "%s: %d start values from %s", function, applied, path);
    return 0;
}

OdinInstance *odin_new_instance(const OdinFMI *fmi, const OdinLogger *logger, void *(*allocate)(size_t, size_t),
                                void (*release)(void *), const char *function, const char *instanceName,
                                OdinType type, int loggingOn, const char *resource_dir) {
    OdinInstance *comp = (OdinInstance *)allocate(1, sizeof(OdinInstance));
    const size_t len = strlen(instanceName);
    if (comp) comp->instanceName = (char *)allocate(len + 1, 1);
    if (comp == NULL || comp->instanceName == NULL) {
        if (comp) release(comp);
        odin_log_to(fmi, logger, instanceName, "%s: out of memory", function);
        return NULL;
    }
    memcpy(comp->instanceName, instanceName, len + 1);
    comp->fmi = fmi;
    comp->logger = *logger;
    comp->allocate = allocate;
    comp->release = release;
    comp->type = type;
    comp->loggingOn = loggingOn ? 1 : 0;
    comp->logCategories = loggingOn ? ODIN_ALL_CATEGORIES : 0u;
    odin_set_defaults(&comp->data);
    comp->state = fmi->states.instantiated;
    if (odin_read_start_values(comp, function, resource_dir) != 0) {
        release(comp->instanceName);
        release(comp);
        return NULL;
    }
    odin_log_calls(comp, "%s: %s instance created", function, odin_type_name(type));
    return comp;
}

void odin_free_instance(OdinInstance *comp, const char *function) {
    void (*release)(void *) = comp->release;
    odin_log_calls(comp, "%s", function);
    comp->state = comp->fmi->states.start_and_end;
    release(comp->instanceName);
    comp->instanceName = NULL;
    release(comp);
}

OdinStatus odin_setup_experiment(OdinInstance *comp, const char *function, double startTime, int stopTimeDefined,
                                 double stopTime) {
    if (!isfinite(startTime)) {
        odin_log_error(comp, "%s: startTime = %.17g is not finite", function, startTime);
        return OdinError;
    }
    if (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime)) {
        odin_log_error(comp, "%s: stopTime = %.17g must be finite and >= startTime = %.17g", function, stopTime,
                       startTime);
        return OdinError;
    }
    odin_log_calls(comp, "%s: startTime = %.17g", function, startTime);
    comp->data.start_time = startTime;
    comp->data.time = startTime;
    comp->data.stop_time_defined = stopTimeDefined ? 1 : 0;
    comp->data.stop_time = stopTimeDefined ? stopTime : 0.0;
    return OdinOK;
}

OdinStatus odin_exit_initialization(OdinInstance *comp, const char *function) {
    const char *problem = NULL;
    const int vr = odin_check_all(&comp->data, &problem);
    if (vr >= 0) {
        odin_log_error(comp, "%s: variable \"%s\" (vr=%d) %s", function, odin_variable_names[vr], vr, problem);
        return OdinError;
    }
    if (!odin_mass_matrix_positive_definite(comp->data.p)) {
        odin_log_error(comp, "%s: the mass matrix M = M_RB + M_A is not positive definite; inertia_x/y/z are too "
                       "small for mass and cg_x/y/z (need I_b - m S(r_g)^T S(r_g) > 0)", function);
        return OdinError;
    }
    odin_log_calls(comp, "%s", function);
    /* Model Exchange goes to Event Mode; Co-Simulation (no event mode) straight to stepping */
    comp->state = comp->type == OdinModelExchange ? comp->fmi->states.event_mode : comp->fmi->states.step;
    return OdinOK;
}

void odin_terminate(OdinInstance *comp, const char *function) {
    odin_log_calls(comp, "%s", function);
    comp->state = comp->fmi->states.terminated;
}

void odin_reset(OdinInstance *comp, const char *function) {
    odin_log_calls(comp, "%s", function);
    odin_set_defaults(&comp->data);
    comp->state = comp->fmi->states.instantiated;
}

/* ---------------------------------------------------------------------------
 * Getting and setting values
 * ------------------------------------------------------------------------- */

OdinStatus odin_get_values(OdinInstance *comp, const char *function, const unsigned int vr[], size_t n,
                           double values[]) {
    double xdot[ODIN_N_STATES];
    int have_xdot = 0;
    size_t i;
    for (i = 0; i < n; i++) {
        if (!odin_check_vr(comp, function, vr[i])) return OdinError;
    }
    for (i = 0; i < n; i++) {
        const unsigned int r = vr[i];
        switch (odin_variable_kind(r)) {
        case KIND_TIME: values[i] = comp->data.time; break;
        case KIND_STATE: values[i] = comp->data.x[r - ODIN_VR_STATES]; break;
        case KIND_DERIVATIVE:
            if (!have_xdot) {
                odin_derivatives(&comp->data, comp->data.x, xdot);
                have_xdot = 1;
            }
            values[i] = xdot[r - ODIN_VR_DERIVATIVES];
            break;
        case KIND_THRUSTER: values[i] = comp->data.u[r - ODIN_VR_THRUSTERS]; break;
        case KIND_CURRENT: values[i] = comp->data.v_c[r - ODIN_VR_CURRENTS]; break;
        case KIND_PARAMETER: values[i] = comp->data.p[r - ODIN_VR_PARAMS]; break;
        case KIND_RK4_STEP: values[i] = comp->data.rk4_step; break;
        }
    }
    return OdinOK;
}

/* The states in which a variable of `kind` may be set. */
static int settable_in(const OdinInstance *comp, VariableKind kind) {
    const OdinStates *s = &comp->fmi->states;
    const int before_init = s->instantiated | s->initialization_mode;
    switch (kind) {
    case KIND_STATE:
        /* Model Exchange: a state set in Event or Continuous-Time Mode is taken as setting the
           continuous states (as the Reference FMUs do; CasADi's DaeBuilder does this) */
        return comp->type == OdinModelExchange ? before_init | s->event_mode | s->continuous_time_mode
                                                : before_init;
    case KIND_PARAMETER:
    case KIND_RK4_STEP:
        return before_init;
    case KIND_THRUSTER:
    case KIND_CURRENT:
        return before_init | s->event_mode | s->continuous_time_mode | s->step;
    default:
        return 0;
    }
}

static void describe_kind(const OdinInstance *comp, VariableKind kind, char *buf, size_t size) {
    const char *exit_init = comp->fmi->exit_initialization;
    switch (kind) {
    case KIND_TIME: snprintf(buf, size, "the independent variable"); return;
    case KIND_STATE:
        snprintf(buf, size, "a state (an output with initial=\"exact\"): it can be set only before %s (Model "
                 "Exchange: also in Event and Continuous-Time Mode)", exit_init);
        return;
    case KIND_DERIVATIVE: snprintf(buf, size, "a calculated state derivative"); return;
    case KIND_THRUSTER:
    case KIND_CURRENT: snprintf(buf, size, "an input"); return;
    case KIND_PARAMETER:
    case KIND_RK4_STEP: snprintf(buf, size, "a fixed parameter: it can be set only before %s", exit_init); return;
    }
    snprintf(buf, size, "?");
}

OdinStatus odin_set_values(OdinInstance *comp, const char *function, const unsigned int vr[], size_t n,
                           const double values[]) {
    size_t i;
    /* check everything first: a rejected call changes nothing */
    for (i = 0; i < n; i++) {
        const unsigned int r = vr[i];
        VariableKind kind;
        const char *problem;
        if (!odin_check_vr(comp, function, r)) return OdinError;
        kind = odin_variable_kind(r);
        if (!(settable_in(comp, kind) & comp->state)) {
            char what[256];
            describe_kind(comp, kind, what, sizeof(what));
            odin_log_error(comp, "%s: variable \"%s\" (vr=%u) is %s; it cannot be set in state %s", function,
                           odin_variable_names[r], r, what, odin_state_name(comp->fmi, comp->state));
            return OdinError;
        }
        problem = odin_check_value(r, values[i]);
        if (problem) {
            odin_log_error(comp, "%s: variable \"%s\" (vr=%u) = %.17g %s", function, odin_variable_names[r], r,
                           values[i], problem);
            return OdinError;
        }
    }
    for (i = 0; i < n; i++) {
        const unsigned int r = vr[i];
        switch (odin_variable_kind(r)) {
        case KIND_STATE: comp->data.x[r - ODIN_VR_STATES] = values[i]; break;
        case KIND_THRUSTER: comp->data.u[r - ODIN_VR_THRUSTERS] = values[i]; break;
        case KIND_CURRENT: comp->data.v_c[r - ODIN_VR_CURRENTS] = values[i]; break;
        case KIND_PARAMETER: comp->data.p[r - ODIN_VR_PARAMS] = values[i]; break;
        case KIND_RK4_STEP: comp->data.rk4_step = values[i]; break;
        default: break;
        }
    }
    return OdinOK;
}

OdinStatus odin_no_variables(OdinInstance *comp, const char *function, const char *type, const unsigned int vr[],
                             size_t n) {
    if (n == 0) return OdinOK;
    odin_log_error(comp, "%s: unknown value reference vr=%u (this FMU has no %s variables%s)", function,
                   vr ? vr[0] : 0u, type, comp->fmi->other_types_note);
    return OdinError;
}

/* ---------------------------------------------------------------------------
 * Directional derivatives
 * ------------------------------------------------------------------------- */

int odin_check_known_kind(OdinInstance *comp, const char *function, unsigned int vr) {
    const VariableKind kind = odin_variable_kind(vr);
    if (kind == KIND_STATE || kind == KIND_THRUSTER || kind == KIND_CURRENT || kind == KIND_PARAMETER) return 1;
    odin_log_error(comp, "%s: known \"%s\" (vr=%u) must be a state, an input or a vehicle parameter", function,
                   odin_variable_names[vr], vr);
    return 0;
}

int odin_check_unknown_kind(OdinInstance *comp, const char *function, unsigned int vr) {
    const VariableKind kind = odin_variable_kind(vr);
    if (kind == KIND_DERIVATIVE || kind == KIND_STATE) return 1;
    odin_log_error(comp, "%s: unknown \"%s\" (vr=%u) must be a state derivative or an output (a state)", function,
                   odin_variable_names[vr], vr);
    return 0;
}

void odin_directional_derivative(OdinInstance *comp, const unsigned int unknowns[], size_t nUnknowns,
                                 const unsigned int knowns[], size_t nKnowns, const double seed[],
                                 double sensitivity[]) {
    double dx[ODIN_N_STATES] = {0}, du[ODIN_N_THRUSTERS] = {0}, dv_c[ODIN_N_CURRENT] = {0};
    double dp[ODIN_N_PARAMS] = {0}, dxdot[ODIN_N_STATES];
    int need_f = 0;
    size_t i;
    for (i = 0; i < nKnowns; i++) {
        const unsigned int r = knowns[i];
        switch (odin_variable_kind(r)) {
        case KIND_STATE: dx[r - ODIN_VR_STATES] += seed[i]; break;
        case KIND_THRUSTER: du[r - ODIN_VR_THRUSTERS] += seed[i]; break;
        case KIND_CURRENT: dv_c[r - ODIN_VR_CURRENTS] += seed[i]; break;
        default: dp[r - ODIN_VR_PARAMS] += seed[i]; break; /* a parameter: the knowns are checked */
        }
    }
    for (i = 0; i < nUnknowns; i++) {
        if (odin_variable_kind(unknowns[i]) == KIND_DERIVATIVE) need_f = 1;
    }
    if (need_f) odin_directional(&comp->data, dx, du, dv_c, dp, dxdot);
    for (i = 0; i < nUnknowns; i++) {
        const unsigned int r = unknowns[i];
        sensitivity[i] = odin_variable_kind(r) == KIND_DERIVATIVE ? dxdot[r - ODIN_VR_DERIVATIVES]
                                                                   : dx[r - ODIN_VR_STATES];
    }
}

/* ---------------------------------------------------------------------------
 * Model Exchange
 * ------------------------------------------------------------------------- */

OdinStatus odin_set_time(OdinInstance *comp, const char *function, double time) {
    if (!isfinite(time)) {
        odin_log_error(comp, "%s: time = %.17g is not finite", function, time);
        return OdinError;
    }
    comp->data.time = time;
    return OdinOK;
}

/* The checks of a state-sized array argument: its length, then NULL. */
static int state_array(OdinInstance *comp, const char *function, const char *n_name, size_t n, const char *x_name,
                       const void *x) {
    if (!odin_check_length(comp, function, n_name, n, ODIN_N_STATES)) return 0;
    if (x == NULL) {
        odin_log_null(comp, function, x_name);
        return 0;
    }
    return 1;
}

OdinStatus odin_set_states(OdinInstance *comp, const char *function, const char *n_name, size_t n,
                           const char *x_name, const double x[]) {
    int bad;
    if (!state_array(comp, function, n_name, n, x_name, x)) return OdinError;
    bad = odin_first_nonfinite(x, ODIN_N_STATES);
    if (bad >= 0) {
        odin_log_error(comp, "%s: state \"%s\" (vr=%d) = %.17g is not finite", function,
                       odin_variable_names[ODIN_VR_STATES + bad], ODIN_VR_STATES + bad, x[bad]);
        return OdinError;
    }
    memcpy(comp->data.x, x, sizeof(comp->data.x));
    return OdinOK;
}

OdinStatus odin_get_states(OdinInstance *comp, const char *function, const char *n_name, size_t n,
                           const char *x_name, double x[]) {
    if (!state_array(comp, function, n_name, n, x_name, x)) return OdinError;
    memcpy(x, comp->data.x, sizeof(comp->data.x));
    return OdinOK;
}

OdinStatus odin_get_derivatives(OdinInstance *comp, const char *function, const char *n_name, size_t n,
                                const char *x_name, double xdot[]) {
    double values[ODIN_N_STATES];
    int bad;
    if (!state_array(comp, function, n_name, n, x_name, xdot)) return OdinError;
    odin_derivatives(&comp->data, comp->data.x, values);
    bad = odin_first_nonfinite(values, ODIN_N_STATES);
    if (bad >= 0) return odin_computation_failed(comp, function, ODIN_VR_DERIVATIVES + bad, values[bad]);
    memcpy(xdot, values, sizeof(values));
    return OdinOK;
}

OdinStatus odin_get_nominals(OdinInstance *comp, const char *function, const char *n_name, size_t n,
                             const char *x_name, double nominals[]) {
    size_t i;
    if (!state_array(comp, function, n_name, n, x_name, nominals)) return OdinError;
    for (i = 0; i < ODIN_N_STATES; i++) nominals[i] = 1.0;
    return OdinOK;
}

OdinStatus odin_check_event_indicators(OdinInstance *comp, const char *function, const char *n_name, size_t n) {
    return odin_check_length(comp, function, n_name, n, ODIN_N_EVENT_INDICATORS) ? OdinOK : OdinError;
}

/* ---------------------------------------------------------------------------
 * Co-Simulation
 * ------------------------------------------------------------------------- */

OdinStatus odin_do_step(OdinInstance *comp, const char *function, double currentCommunicationPoint,
                        double communicationStepSize) {
    double x_before[ODIN_N_STATES];
    double t_before, tol, t_end;
    int bad;
    if (!(isfinite(communicationStepSize) && communicationStepSize > 0.0)) {
        odin_log_error(comp, "%s: communicationStepSize = %.17g must be finite and > 0", function,
                       communicationStepSize);
        return OdinError;
    }
    tol = 1e-9 * (1.0 + fabs(comp->data.time));
    if (!(fabs(currentCommunicationPoint - comp->data.time) <= tol)) {
        odin_log_error(comp, "%s: currentCommunicationPoint = %.17g does not match the FMU time %.17g", function,
                       currentCommunicationPoint, comp->data.time);
        return OdinError;
    }
    t_end = currentCommunicationPoint + communicationStepSize;
    if (comp->data.stop_time_defined && t_end > comp->data.stop_time + 1e-9 * (1.0 + fabs(comp->data.stop_time))) {
        odin_log_error(comp, "%s: the step to t = %.17g passes stopTime = %.17g", function, t_end,
                       comp->data.stop_time);
        return OdinError;
    }
    if (communicationStepSize / comp->data.rk4_step > ODIN_MAX_SUBSTEPS) {
        odin_log_error(comp, "%s: communicationStepSize = %.17g would take more than %.0f RK4 sub-steps of "
                       "rk4_step = %.17g", function, communicationStepSize, ODIN_MAX_SUBSTEPS, comp->data.rk4_step);
        return OdinError;
    }
    odin_log_calls(comp, "%s: t = %.17g, h = %.17g", function, currentCommunicationPoint, communicationStepSize);
    memcpy(x_before, comp->data.x, sizeof(x_before));
    t_before = comp->data.time;
    odin_integrate(&comp->data, currentCommunicationPoint, communicationStepSize);
    bad = odin_first_nonfinite(comp->data.x, ODIN_N_STATES);
    if (bad >= 0) {
        const double value = comp->data.x[bad];
        memcpy(comp->data.x, x_before, sizeof(x_before));
        comp->data.time = t_before;
        return odin_computation_failed(comp, function, ODIN_VR_STATES + bad, value);
    }
    return OdinOK;
}
