/*
 * cosimulation.h -- the version-neutral core of the ODIN FMU's FMI glue.
 *
 * In the manner of modelica/Reference-FMUs, the FMI 2.0 and 3.0 interfaces
 * are thin adapters (fmi2.c, fmi3.c) over one core that holds what both
 * versions do alike:
 *   cosimulation.c  the instance, logging, the call-sequence check, the error
 *                   messages that name the variable and the state, getting and
 *                   setting values, directional derivatives, the Model
 *                   Exchange helpers and the RK4 doStep;
 *   fmu_state.c     get / set / free / serialize / deserialize the FMU state.
 * An adapter describes its FMI version once (OdinFMI: the names and bit masks
 * of its states, the words of its messages, how its logger is called), checks
 * that a function may be called in the instance's state (its MASK_* sets)
 * and converts the arguments; the core does the rest and returns an
 * OdinStatus, whose values are those of fmi2Status and fmi3Status.
 *
 * Error policy
 * ------------
 * - A *rejected* call (called out of sequence, a NULL or wrong-sized argument,
 *   an unknown value reference, a non-finite or out-of-range value) returns
 *   Error, logs why and has no effect: a multi-value set is checked
 *   completely before anything is assigned, and the instance stays in its
 *   state.
 * - A *failed* computation (a non-finite state after doStep, non-finite
 *   derivatives) returns Error, keeps the last valid values and moves the
 *   instance to the state Error, from which only the get functions, setting
 *   an FMU state, reset and freeing the instance are allowed.
 * Errors are always passed to the logger; other messages only when logging
 * is on for their category.  Messages are formatted here and contain no '%'.
 */
#ifndef ODIN_COSIMULATION_H
#define ODIN_COSIMULATION_H

#include <stddef.h>

#include "model.h"

/* Status of a call: the values of fmi2Status and fmi3Status. */
typedef enum { OdinOK = 0, OdinWarning = 1, OdinDiscard = 2, OdinError = 3 } OdinStatus;

/* The interface of an instance: the values of fmi2Type. */
typedef enum { OdinModelExchange = 0, OdinCoSimulation = 1 } OdinType;

/* The importer's logger: its callback (an fmi2CallbackLogger or an fmi3LogMessageCallback,
   stored as a generic function pointer and called by the adapter) and its environment. */
typedef void (*OdinCallback)(void);
typedef struct {
    OdinCallback callback;
    void *environment;
} OdinLogger;

/* The states of a version's state machine that the core enters or tests (bit masks). */
typedef struct {
    int start_and_end;
    int instantiated;
    int initialization_mode;
    int event_mode;
    int continuous_time_mode;
    int step;            /* where doStep may be called: StepComplete (2.0), StepMode (3.0) */
    int cs_only;         /* the states only a Co-Simulation instance can be in */
    int terminated;
    int error;
    int fmu_state_saved; /* the states in which an FMU state can be taken */
} OdinStates;

/* What an adapter tells the core about its FMI version. */
typedef struct {
    const char *const *state_names; /* by bit number */
    int n_state_bits;
    OdinStates states;
    const char *variable_type;       /* the type of every variable: "Real", "Float64" */
    const char *other_types_note;    /* appended to "this FMU has no Integer variables" */
    const char *exit_initialization; /* the name of the function that ends initialization */
    const char *recovery;            /* what leaves the state Error: "fmi2SetFMUstate or fmi2Reset" */
    const char *token_argument;      /* "GUID", "instantiationToken" */
    const char *token_name;          /* "GUID", "token" */
    const char *fmu_state_argument;  /* "FMUstate", "FMUState" */
    unsigned int fmu_state_magic;    /* marks a live FMU state of this version */
    const char *serial_magic;        /* 8 characters in front of a serialized state */
    int serial_has_type;             /* whether the serialized state records the interface type */
    const char *serial_what;         /* "ODIN FMU state": what a foreign byte string is not */
    /* passes a finished message (free of '%') to the importer */
    void (*deliver)(const OdinLogger *logger, const char *instanceName, OdinStatus status, const char *category,
                    char *message);
} OdinFMI;

typedef struct {
    ModelData data;
    int state; /* one bit of the version's state machine */
    OdinType type;
    char *instanceName;
    const OdinFMI *fmi;
    OdinLogger logger;
    void *(*allocate)(size_t n, size_t size); /* zeroed memory: the importer's allocateMemory, or calloc */
    void (*release)(void *p);
    int loggingOn;
    unsigned int logCategories;
} OdinInstance;

/* More RK4 sub-steps than this in one doStep is a mistake, not a simulation. */
#define ODIN_MAX_SUBSTEPS 1.0e8

/* ---------------------------------------------------------------------------
 * Logging and checks
 * ------------------------------------------------------------------------- */

#define ODIN_N_CATEGORIES 3u
#define ODIN_ALL_CATEGORIES ((1u << ODIN_N_CATEGORIES) - 1u)

const char *odin_state_name(const OdinFMI *fmi, int state);
const char *odin_type_name(OdinType type);
/* a message before an instance exists (instantiation) */
void odin_log_to(const OdinFMI *fmi, const OdinLogger *logger, const char *instanceName, const char *fmt, ...);
void odin_log_error(OdinInstance *comp, const char *fmt, ...);
void odin_log_discard(OdinInstance *comp, const char *fmt, ...);
void odin_log_calls(OdinInstance *comp, const char *fmt, ...);
void odin_log_null(OdinInstance *comp, const char *function, const char *argument);
/* 1 when `comp` may call `function` in its state; else logs and returns 0 */
int odin_allowed(OdinInstance *comp, int mask, const char *function);
int odin_require_type(OdinInstance *comp, OdinType type, const char *function);
int odin_check_vr(OdinInstance *comp, const char *function, unsigned int vr);
/* an array length that must be `expected`: "nx = 3, but this FMU has 12" */
int odin_check_length(OdinInstance *comp, const char *function, const char *argument, size_t n, size_t expected);
/* a failed computation: log, enter the state Error, return OdinError */
OdinStatus odin_computation_failed(OdinInstance *comp, const char *function, int vr, double value);

/* ---------------------------------------------------------------------------
 * The functions both versions have (after the adapter's state check)
 * ------------------------------------------------------------------------- */

OdinStatus odin_set_debug_logging(OdinInstance *comp, const char *function, int loggingOn, size_t nCategories,
                                  const char *const categories[]);
int odin_check_instance_name(const OdinFMI *fmi, const OdinLogger *logger, const char *function,
                             const char *instanceName);
int odin_check_token(const OdinFMI *fmi, const OdinLogger *logger, const char *function, const char *instanceName,
                     const char *token);
/* The start values a copy of the FMU carries (see odin_read_start_values) are read from resource_dir, the
   folder of the unzipped resources/ (a path, or NULL: the built-in defaults only). */
OdinInstance *odin_new_instance(const OdinFMI *fmi, const OdinLogger *logger, void *(*allocate)(size_t, size_t),
                                void (*release)(void *), const char *function, const char *instanceName,
                                OdinType type, int loggingOn, const char *resource_dir);
/* The local path of an FMI 2.0 fmuResourceLocation (a file: URI), malloc'ed; NULL for another kind of URI. */
char *odin_path_from_uri(const char *uri);
void odin_free_instance(OdinInstance *comp, const char *function);
OdinStatus odin_setup_experiment(OdinInstance *comp, const char *function, double startTime, int stopTimeDefined,
                                 double stopTime);
OdinStatus odin_exit_initialization(OdinInstance *comp, const char *function);
void odin_terminate(OdinInstance *comp, const char *function);
void odin_reset(OdinInstance *comp, const char *function);

/* values (vr and values checked for NULL by the adapter) */
OdinStatus odin_get_values(OdinInstance *comp, const char *function, const unsigned int vr[], size_t n,
                           double values[]);
OdinStatus odin_set_values(OdinInstance *comp, const char *function, const unsigned int vr[], size_t n,
                           const double values[]);
/* a variable type this FMU has none of: only an empty call succeeds */
OdinStatus odin_no_variables(OdinInstance *comp, const char *function, const char *type, const unsigned int vr[],
                             size_t n);

/* directional derivatives: knowns are states, inputs or parameters; unknowns are derivatives or states */
int odin_check_known_kind(OdinInstance *comp, const char *function, unsigned int vr);
int odin_check_unknown_kind(OdinInstance *comp, const char *function, unsigned int vr);
void odin_directional_derivative(OdinInstance *comp, const unsigned int unknowns[], size_t nUnknowns,
                                 const unsigned int knowns[], size_t nKnowns, const double seed[],
                                 double sensitivity[]);

/* Model Exchange: `n` (named `n_name`) must be the number of states (event indicators) */
OdinStatus odin_set_time(OdinInstance *comp, const char *function, double time);
OdinStatus odin_set_states(OdinInstance *comp, const char *function, const char *n_name, size_t n,
                           const char *x_name, const double x[]);
OdinStatus odin_get_states(OdinInstance *comp, const char *function, const char *n_name, size_t n,
                           const char *x_name, double x[]);
OdinStatus odin_get_derivatives(OdinInstance *comp, const char *function, const char *n_name, size_t n,
                                const char *x_name, double xdot[]);
OdinStatus odin_get_nominals(OdinInstance *comp, const char *function, const char *n_name, size_t n,
                             const char *x_name, double nominals[]);
OdinStatus odin_check_event_indicators(OdinInstance *comp, const char *function, const char *n_name, size_t n);

/* Co-Simulation: fixed-step RK4 from currentCommunicationPoint over communicationStepSize */
OdinStatus odin_do_step(OdinInstance *comp, const char *function, double currentCommunicationPoint,
                        double communicationStepSize);

/* ---------------------------------------------------------------------------
 * FMU state (fmu_state.c)
 * ------------------------------------------------------------------------- */

OdinStatus odin_get_fmu_state(OdinInstance *comp, const char *function, void **FMUState);
OdinStatus odin_set_fmu_state(OdinInstance *comp, const char *function, void *FMUState);
OdinStatus odin_free_fmu_state(OdinInstance *comp, const char *function, void **FMUState);
OdinStatus odin_serialized_fmu_state_size(OdinInstance *comp, const char *function, void *FMUState, size_t *size);
OdinStatus odin_serialize_fmu_state(OdinInstance *comp, const char *function, void *FMUState,
                                    unsigned char serializedState[], size_t size);
OdinStatus odin_deserialize_fmu_state(OdinInstance *comp, const char *function, const unsigned char serializedState[],
                                      size_t size, void **FMUState);

#endif /* ODIN_COSIMULATION_H */
