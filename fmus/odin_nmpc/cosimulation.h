/*
 * cosimulation.h -- the version-neutral core of the controller FMU's FMI glue.
 *
 * After modelica/Reference-FMUs (and fmus/odin/cosimulation.h of the plant):
 * fmi2.c and fmi3.c are thin adapters that describe their FMI version once
 * (NmpcFMI: the names and bits of its states, the words of its messages, how
 * its logger is called), check that a function may be called in the
 * instance's state, and convert the arguments; this core holds what both
 * versions do alike: the instance, logging, the errors that name the
 * variable and the state, getting and setting values, and doStep, which runs
 * the controller (controller.h) at every multiple of sample_time.
 *
 * Error policy
 * ------------
 * - A rejected call (out of sequence, a NULL or wrong-sized argument, an
 *   unknown value reference, a variable that cannot be set in this state, a
 *   non-finite or out-of-range value, another value for a parameter compiled
 *   into the controller, a step that passes an update time) returns Error,
 *   logs why and changes nothing: a multi-value set is checked completely
 *   before anything is assigned.
 * - A failed solve is not an error: the controller applies its fallback and
 *   says so in solver_status and failure_reason (the thrust is always finite).
 * Errors are always passed to the logger; other messages only when logging
 * is on for their category.  Messages contain no '%'.
 */
#ifndef ODIN_NMPC_COSIMULATION_H
#define ODIN_NMPC_COSIMULATION_H

#include <stddef.h>

#include "controller.h"

typedef enum { NmpcOK = 0, NmpcWarning = 1, NmpcDiscard = 2, NmpcError = 3 } NmpcStatus;

typedef void (*NmpcCallback)(void);
typedef struct {
    NmpcCallback callback; /* an fmi2CallbackLogger or an fmi3LogMessageCallback, called by the adapter */
    void *environment;
} NmpcLogger;

/* The states of a version's state machine the core enters or tests (bit masks). */
typedef struct {
    int start_and_end;
    int instantiated;
    int initialization_mode;
    int step;       /* where doStep may be called: StepComplete (2.0), StepMode (3.0) */
    int terminated;
    int error;
} NmpcStates;

/* What an adapter tells the core about its FMI version. */
typedef struct {
    const char *const *state_names; /* by bit number */
    int n_state_bits;
    NmpcStates states;
    const char *real_type;           /* "Real", "Float64" */
    const char *integer_type;        /* "Integer", "Int32" */
    const char *exit_initialization; /* the name of the function that ends initialization */
    const char *token_argument;      /* "GUID", "instantiationToken" */
    const char *token_name;          /* "GUID", "token" */
    void (*deliver)(const NmpcLogger *logger, const char *instanceName, NmpcStatus status, const char *category,
                    char *message);
} NmpcFMI;

/* The variables (value references 0 .. NMPC_N_VARIABLES - 1; see odin_nmpc_design.h). */
typedef enum {
    NMPC_KIND_TIME,        /* the independent variable */
    NMPC_KIND_STATE,       /* input: a measured state */
    NMPC_KIND_CURRENT,     /* input: the current estimate */
    NMPC_KIND_THRUST,      /* output */
    NMPC_KIND_STATUS,      /* output (Integer): solver_status */
    NMPC_KIND_FAILURE,     /* output (Integer): failure_reason */
    NMPC_KIND_SOLVE_TIME,  /* output: solve_time */
    NMPC_KIND_COMPILED,    /* parameter compiled into the OCP: only its exported value is accepted */
    NMPC_KIND_TUNABLE,     /* parameter that takes effect (before initialization ends) */
    NMPC_KIND_BOUND        /* input: a thruster's lower or upper bound (a known fault) */
} NmpcKind;

typedef struct {
    int state; /* one bit of the version's state machine */
    char *instanceName;
    const NmpcFMI *fmi;
    NmpcLogger logger;
    int loggingOn;
    unsigned int logCategories;
    char *resource_dir;
    NmpcController *controller;
    /* inputs, tunables, outputs */
    double x[NMPC_N_STATES];
    double current[NMPC_N_CURRENT];
    double bounds[2 * NMPC_N_THRUSTERS]; /* thrust_min_1 .. 8, thrust_max_1 .. 8 */
    NmpcTunables tunables;
    NmpcDecision decision;
    /* time */
    double time;
    int stop_time_defined;
    double stop_time;
    int have_update; /* an update has run */
    double last_update; /* its index t / sample_time */
} NmpcInstance;

#define NMPC_LOG_ERROR 1u
#define NMPC_LOG_WARNING 2u
#define NMPC_LOG_CALLS 4u
#define NMPC_LOG_UPDATES 8u
#define NMPC_N_CATEGORIES 4u
#define NMPC_ALL_CATEGORIES ((1u << NMPC_N_CATEGORIES) - 1u)

void nmpc_log_to(const NmpcFMI *fmi, const NmpcLogger *logger, const char *instanceName, const char *fmt, ...);
void nmpc_log_error(NmpcInstance *comp, const char *fmt, ...);
void nmpc_log_calls(NmpcInstance *comp, const char *fmt, ...);
void nmpc_log_null(NmpcInstance *comp, const char *function, const char *argument);
int nmpc_allowed(NmpcInstance *comp, int mask, const char *function);

NmpcStatus nmpc_set_debug_logging(NmpcInstance *comp, const char *function, int loggingOn, size_t nCategories,
                                  const char *const categories[]);
int nmpc_check_instance_name(const NmpcFMI *fmi, const NmpcLogger *logger, const char *function,
                             const char *instanceName);
int nmpc_check_token(const NmpcFMI *fmi, const NmpcLogger *logger, const char *function, const char *instanceName,
                     const char *token);
/* reads the resources (resource_dir: malloc'ed, taken over) and creates the controller; NULL on error (logged) */
NmpcInstance *nmpc_new_instance(const NmpcFMI *fmi, const NmpcLogger *logger, const char *function,
                                const char *instanceName, char *resource_dir, int loggingOn);
void nmpc_free_instance(NmpcInstance *comp, const char *function);
NmpcStatus nmpc_setup_experiment(NmpcInstance *comp, const char *function, double startTime, int stopTimeDefined,
                                 double stopTime);
NmpcStatus nmpc_exit_initialization(NmpcInstance *comp, const char *function);
void nmpc_terminate(NmpcInstance *comp, const char *function);
NmpcStatus nmpc_reset(NmpcInstance *comp, const char *function);

/* values (vr and values checked for NULL by the adapter) */
NmpcStatus nmpc_get_reals(NmpcInstance *comp, const char *function, const unsigned int vr[], size_t n,
                          double values[]);
NmpcStatus nmpc_set_reals(NmpcInstance *comp, const char *function, const unsigned int vr[], size_t n,
                          const double values[]);
NmpcStatus nmpc_get_integers(NmpcInstance *comp, const char *function, const unsigned int vr[], size_t n,
                             int values[]);
NmpcStatus nmpc_set_integers(NmpcInstance *comp, const char *function, const unsigned int vr[], size_t n,
                             const int values[]);
/* a variable type this FMU has none of: only an empty call succeeds */
NmpcStatus nmpc_no_variables(NmpcInstance *comp, const char *function, const char *type, const unsigned int vr[],
                             size_t n);

NmpcStatus nmpc_do_step(NmpcInstance *comp, const char *function, double currentCommunicationPoint,
                        double communicationStepSize);

#endif /* ODIN_NMPC_COSIMULATION_H */
