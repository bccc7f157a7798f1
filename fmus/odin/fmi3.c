/*
 * fmi3.c -- the FMI 3.0 interface of the ODIN plant: the fmi3* functions over
 * the version-neutral core (cosimulation.h, which has the error policy), the
 * adjoint derivative (from the generated odin_casadi_adj.c), and the
 * functions of the FMI 3.0 features this FMU does not have (other variable
 * types, clocks, structural parameters, scheduled execution): those accept
 * an empty call and reject any other with a message that says why.
 *
 * Each function first checks that it may be called in the instance's state
 * (the MASK_* bit sets below, after the state machines of FMI 3.0 sections
 * 3.2 and 4.2), then converts its arguments for the core.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cosimulation.h"
#include "fmi3Functions.h"
#include "odin_casadi_adj.h"

/* ---------------------------------------------------------------------------
 * The FMI 3.0 state machine and what the core needs to know of FMI 3.0
 * ------------------------------------------------------------------------- */

enum {
    S3_StartAndEnd            = 1 << 0,
    S3_ConfigurationMode      = 1 << 1,
    S3_Instantiated           = 1 << 2,
    S3_InitializationMode     = 1 << 3,
    S3_EventMode              = 1 << 4,
    S3_ContinuousTimeMode     = 1 << 5,
    S3_StepMode               = 1 << 6,
    S3_ClockActivationMode    = 1 << 7,
    S3_StepDiscarded          = 1 << 8,
    S3_ReconfigurationMode    = 1 << 9,
    S3_IntermediateUpdateMode = 1 << 10,
    S3_Terminated             = 1 << 11,
    S3_Error                  = 1 << 12
};

#define S3_ANY_INSTANCE_STATE (S3_ConfigurationMode | S3_Instantiated | S3_InitializationMode | S3_EventMode | \
                               S3_ContinuousTimeMode | S3_StepMode | S3_ClockActivationMode | S3_StepDiscarded | \
                               S3_ReconfigurationMode | S3_IntermediateUpdateMode | S3_Terminated | S3_Error)
/* where values can be read: after fmi3EnterInitializationMode (Error: for diagnostics) */
#define S3_INITIALIZED (S3_InitializationMode | S3_EventMode | S3_ContinuousTimeMode | S3_StepMode | \
                        S3_StepDiscarded | S3_Terminated | S3_Error)

#define MASK_fmi3SetDebugLogging          S3_ANY_INSTANCE_STATE
#define MASK_fmi3FreeInstance             S3_ANY_INSTANCE_STATE
#define MASK_fmi3EnterInitializationMode  S3_Instantiated
#define MASK_fmi3ExitInitializationMode   S3_InitializationMode
#define MASK_fmi3EnterEventMode           (S3_ContinuousTimeMode | S3_StepMode)
#define MASK_fmi3Terminate                (S3_EventMode | S3_ContinuousTimeMode | S3_StepMode | S3_StepDiscarded)
#define MASK_fmi3Reset                    S3_ANY_INSTANCE_STATE
#define MASK_fmi3GetFloat64               S3_INITIALIZED
#define MASK_fmi3SetFloat64               (S3_Instantiated | S3_InitializationMode | S3_EventMode | \
                                           S3_ContinuousTimeMode | S3_StepMode)
#define MASK_fmi3GetOther                 S3_INITIALIZED   /* Float32, Int8 ... Binary: no such variables */
#define MASK_fmi3SetOther                 MASK_fmi3SetFloat64
#define MASK_fmi3GetClock                 S3_INITIALIZED
#define MASK_fmi3SetClock                 MASK_fmi3SetFloat64
#define MASK_fmi3VariableDependencies     (S3_Instantiated | S3_INITIALIZED)
#define MASK_fmi3GetFMUState              (S3_Instantiated | S3_InitializationMode | S3_EventMode | \
                                           S3_ContinuousTimeMode | S3_StepMode | S3_StepDiscarded | S3_Terminated)
#define MASK_fmi3SetFMUState              (MASK_fmi3GetFMUState | S3_Error)
#define MASK_fmi3FreeFMUState             S3_ANY_INSTANCE_STATE
#define MASK_fmi3SerializedFMUStateSize   S3_ANY_INSTANCE_STATE
#define MASK_fmi3SerializeFMUState        S3_ANY_INSTANCE_STATE
#define MASK_fmi3DeserializeFMUState      S3_ANY_INSTANCE_STATE
#define MASK_fmi3GetDirectionalDerivative (S3_InitializationMode | S3_EventMode | S3_ContinuousTimeMode | \
                                           S3_StepMode | S3_Terminated | S3_Error)
#define MASK_fmi3GetAdjointDerivative     MASK_fmi3GetDirectionalDerivative
#define MASK_fmi3EnterConfigurationMode   (S3_Instantiated | S3_EventMode | S3_StepMode)
#define MASK_fmi3ExitConfigurationMode    (S3_ConfigurationMode | S3_ReconfigurationMode)
#define MASK_fmi3ClockIntervals           S3_ANY_INSTANCE_STATE  /* no clocks: always rejected */
#define MASK_fmi3EvaluateDiscreteStates   S3_EventMode
#define MASK_fmi3UpdateDiscreteStates     S3_EventMode
/* Model Exchange */
#define MASK_fmi3EnterContinuousTimeMode       S3_EventMode
#define MASK_fmi3CompletedIntegratorStep       S3_ContinuousTimeMode
#define MASK_fmi3SetTime                       (S3_EventMode | S3_ContinuousTimeMode)
#define MASK_fmi3SetContinuousStates           S3_ContinuousTimeMode
#define MASK_fmi3GetContinuousStateDerivatives (S3_InitializationMode | S3_EventMode | S3_ContinuousTimeMode | \
                                                S3_Terminated | S3_Error)
#define MASK_fmi3GetEventIndicators            MASK_fmi3GetContinuousStateDerivatives
#define MASK_fmi3GetContinuousStates           MASK_fmi3GetContinuousStateDerivatives
#define MASK_fmi3GetNominalsOfContinuousStates MASK_fmi3GetContinuousStateDerivatives
#define MASK_fmi3GetNumberOfEventIndicators    (S3_Instantiated | MASK_fmi3GetContinuousStateDerivatives)
#define MASK_fmi3GetNumberOfContinuousStates   MASK_fmi3GetNumberOfEventIndicators
/* Co-Simulation */
#define MASK_fmi3EnterStepMode            S3_EventMode
#define MASK_fmi3GetOutputDerivatives     (S3_StepMode | S3_StepDiscarded | S3_Terminated | S3_Error)
#define MASK_fmi3DoStep                   S3_StepMode
#define MASK_fmi3ActivateModelPartition   S3_ClockActivationMode


static const char *const state_names[] = {
    "StartAndEnd", "ConfigurationMode", "Instantiated", "InitializationMode", "EventMode", "ContinuousTimeMode",
    "StepMode", "ClockActivationMode", "StepDiscarded", "ReconfigurationMode", "IntermediateUpdateMode",
    "Terminated", "Error",
};

/* FMI 3.0 passes no instance name to the logger: the message starts with it */
static void deliver(const OdinLogger *logger, const char *instanceName, OdinStatus status, const char *category,
                    char *message) {
    const fmi3LogMessageCallback log = (fmi3LogMessageCallback)logger->callback;
    char buf[1200];
    char *s;
    snprintf(buf, sizeof(buf), "[%s] %s", instanceName ? instanceName : "?", message);
    for (s = buf; *s; s++) {
        if (*s == '%') *s = '?'; /* the instance name too: no '%' for an importer's printf */
    }
    log(logger->environment, (fmi3Status)status, category, buf);
}

static const OdinFMI FMI3 = {
    .state_names = state_names,
    .n_state_bits = (int)(sizeof(state_names) / sizeof(state_names[0])),
    .states = {
        .start_and_end = S3_StartAndEnd,
        .instantiated = S3_Instantiated,
        .initialization_mode = S3_InitializationMode,
        .event_mode = S3_EventMode,
        .continuous_time_mode = S3_ContinuousTimeMode,
        .step = S3_StepMode,
        .cs_only = S3_StepMode | S3_StepDiscarded,
        .terminated = S3_Terminated,
        .error = S3_Error,
        .fmu_state_saved = MASK_fmi3GetFMUState,
    },
    .variable_type = "Float64",
    .other_types_note = "; all its variables are Float64",
    .exit_initialization = "fmi3ExitInitializationMode",
    .recovery = "fmi3SetFMUState or fmi3Reset",
    .token_argument = "instantiationToken",
    .token_name = "token",
    .fmu_state_argument = "FMUState",
    .fmu_state_magic = 0x4f44334eu, /* "OD3N" */
    .serial_magic = "ODINFMU3",
    .serial_has_type = 1,
    .serial_what = "ODIN FMI 3.0 FMU state",
    .deliver = deliver,
};

#define BEGIN(F) \
    OdinInstance *comp = (OdinInstance *)instance; \
    if (!odin_allowed(comp, MASK_##F, #F)) return fmi3Error

#define BEGIN_TYPED(F, TYPE) \
    BEGIN(F); \
    if (!odin_require_type(comp, TYPE, #F)) return fmi3Error

#define NOT_NULL(F, ARG) \
    do { \
        if ((ARG) == NULL) { \
            odin_log_null(comp, #F, #ARG); \
            return fmi3Error; \
        } \
    } while (0)

/* nValues (or another array length) must equal `expected` */
static int check_count(OdinInstance *comp, const char *function, const char *arg, size_t n, size_t expected) {
    if (n == expected) return 1;
    odin_log_error(comp, "%s: %s = %u, expected %u (every variable of this FMU is a scalar)", function, arg,
                   (unsigned)n, (unsigned)expected);
    return 0;
}

/* ---------------------------------------------------------------------------
 * Common functions
 * ------------------------------------------------------------------------- */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    BEGIN(fmi3SetDebugLogging);
    return (fmi3Status)odin_set_debug_logging(comp, "fmi3SetDebugLogging", loggingOn, nCategories, categories);
}

static OdinInstance *instantiate(OdinType type, const char *function, fmi3String instanceName,
                                 fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean loggingOn,
                                 fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage) {
    OdinLogger logger;
    logger.callback = (OdinCallback)logMessage;
    logger.environment = env;
    if (!odin_check_instance_name(&FMI3, &logger, function, instanceName)) return NULL;
    if (!odin_check_token(&FMI3, &logger, function, instanceName, instantiationToken)) return NULL;
    return odin_new_instance(&FMI3, &logger, calloc, free, function, instanceName, type, loggingOn, resourcePath);
}

static void log_instantiate_error(fmi3LogMessageCallback logMessage, fmi3InstanceEnvironment env,
                                  fmi3String instanceName, const char *message) {
    OdinLogger logger;
    logger.callback = (OdinCallback)logMessage;
    logger.environment = env;
    odin_log_to(&FMI3, &logger, instanceName, "%s", message);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)visible;
    return instantiate(OdinModelExchange, "fmi3InstantiateModelExchange", instanceName, instantiationToken,
                       resourcePath, loggingOn, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)visible;
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    /* hasEventMode and mightReturnEarlyFromDoStep are false: the FMU ignores both flags (FMI 3.0, 4.2.1) */
    (void)eventModeUsed;
    (void)earlyReturnAllowed;
    if (nRequiredIntermediateVariables > 0) {
        OdinLogger logger;
        logger.callback = (OdinCallback)logMessage;
        logger.environment = instanceEnvironment;
        odin_log_to(&FMI3, &logger, instanceName, "fmi3InstantiateCoSimulation: nRequiredIntermediateVariables = "
                    "%u, but this FMU has providesIntermediateUpdate=\"false\"",
                    (unsigned)nRequiredIntermediateVariables);
        return NULL;
    }
    return instantiate(OdinCoSimulation, "fmi3InstantiateCoSimulation", instanceName, instantiationToken,
                       resourcePath, loggingOn, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    log_instantiate_error(logMessage, instanceEnvironment, instanceName,
                          "fmi3InstantiateScheduledExecution: this FMU implements Model Exchange and "
                          "Co-Simulation only (no ScheduledExecution element in modelDescription.xml)");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    OdinInstance *comp = (OdinInstance *)instance;
    if (!odin_allowed(comp, MASK_fmi3FreeInstance, "fmi3FreeInstance")) return;
    odin_free_instance(comp, "fmi3FreeInstance");
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    OdinStatus status;
    BEGIN(fmi3EnterInitializationMode);
    (void)toleranceDefined;
    (void)tolerance;
    status = odin_setup_experiment(comp, "fmi3EnterInitializationMode", startTime, stopTimeDefined, stopTime);
    if (status == OdinOK) comp->state = S3_InitializationMode;
    return (fmi3Status)status;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    BEGIN(fmi3ExitInitializationMode);
    return (fmi3Status)odin_exit_initialization(comp, "fmi3ExitInitializationMode");
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    BEGIN(fmi3EnterEventMode);
    if (comp->type == OdinCoSimulation) {
        odin_log_error(comp, "fmi3EnterEventMode: this Co-Simulation FMU has hasEventMode=\"false\"; it has no "
                       "Event Mode");
        return fmi3Error;
    }
    odin_log_calls(comp, "fmi3EnterEventMode");
    comp->state = S3_EventMode;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    BEGIN(fmi3Terminate);
    odin_terminate(comp, "fmi3Terminate");
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    BEGIN(fmi3Reset);
    odin_reset(comp, "fmi3Reset");
    return fmi3OK;
}

/* ---------------------------------------------------------------------------
 * Getting and setting Float64 values
 * ------------------------------------------------------------------------- */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    BEGIN(fmi3GetFloat64);
    if (!check_count(comp, "fmi3GetFloat64", "nValues", nValues, nValueReferences)) return fmi3Error;
    if (nValueReferences == 0) return fmi3OK;
    NOT_NULL(fmi3GetFloat64, valueReferences);
    NOT_NULL(fmi3GetFloat64, values);
    return (fmi3Status)odin_get_values(comp, "fmi3GetFloat64", valueReferences, nValueReferences, values);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    BEGIN(fmi3SetFloat64);
    if (!check_count(comp, "fmi3SetFloat64", "nValues", nValues, nValueReferences)) return fmi3Error;
    if (nValueReferences == 0) return fmi3OK;
    NOT_NULL(fmi3SetFloat64, valueReferences);
    NOT_NULL(fmi3SetFloat64, values);
    return (fmi3Status)odin_set_values(comp, "fmi3SetFloat64", valueReferences, nValueReferences, values);
}

/* ---------------------------------------------------------------------------
 * Directional and adjoint derivatives
 * ------------------------------------------------------------------------- */

static int check_seed(OdinInstance *comp, const char *function, const fmi3ValueReference vrs[],
                      const fmi3Float64 seed[], size_t n) {
    size_t i;
    for (i = 0; i < n; i++) {
        if (!isfinite(seed[i])) {
            odin_log_error(comp, "%s: seed[%u] of \"%s\" (vr=%u) = %.17g is not finite", function, (unsigned)i,
                           odin_variable_names[vrs[i]], (unsigned)vrs[i], seed[i]);
            return 0;
        }
    }
    return 1;
}

static int check_null(OdinInstance *comp, const char *function, const char *argument, size_t n, const void *p) {
    if (n == 0 || p != NULL) return 1;
    odin_log_null(comp, function, argument);
    return 0;
}

/* The argument checks both derivative functions share; 1 when the call may go on. */
static int derivative_arguments(OdinInstance *comp, const char *function, const fmi3ValueReference unknowns[],
                                size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                const fmi3Float64 seed[], size_t nSeed, size_t seed_expected,
                                fmi3Float64 sensitivity[], size_t nSensitivity, size_t sensitivity_expected) {
    size_t i;
    if (!check_count(comp, function, "nSeed", nSeed, seed_expected)) return 0;
    if (!check_count(comp, function, "nSensitivity", nSensitivity, sensitivity_expected)) return 0;
    if (!check_null(comp, function, "unknowns", nUnknowns, unknowns) ||
        !check_null(comp, function, "knowns", nKnowns, knowns) || !check_null(comp, function, "seed", nSeed, seed) ||
        !check_null(comp, function, "sensitivity", nSensitivity, sensitivity)) {
        return 0;
    }
    for (i = 0; i < nKnowns; i++) {
        if (!odin_check_vr(comp, function, knowns[i]) || !odin_check_known_kind(comp, function, knowns[i])) return 0;
    }
    for (i = 0; i < nUnknowns; i++) {
        if (!odin_check_vr(comp, function, unknowns[i]) || !odin_check_unknown_kind(comp, function, unknowns[i])) {
            return 0;
        }
    }
    return 1;
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    BEGIN(fmi3GetDirectionalDerivative);
    if (!derivative_arguments(comp, "fmi3GetDirectionalDerivative", unknowns, nUnknowns, knowns, nKnowns, seed, nSeed,
                              nKnowns, sensitivity, nSensitivity, nUnknowns)) {
        return fmi3Error;
    }
    if (!check_seed(comp, "fmi3GetDirectionalDerivative", knowns, seed, nKnowns)) return fmi3Error;
    odin_directional_derivative(comp, unknowns, nUnknowns, knowns, nKnowns, seed, sensitivity);
    return fmi3OK;
}

/* Reverse mode: adj_* = J^T adj_xdot (generated adj1_odin_ode, from f.reverse(1)). */
static void adjoint(const ModelData *d, const double *adj_xdot, double *adj_x, double *adj_u, double *adj_v_c,
                    double *adj_p) {
    const casadi_real *arg[adj1_odin_ode_SZ_ARG > 6 ? adj1_odin_ode_SZ_ARG : 6];
    casadi_real *res[adj1_odin_ode_SZ_RES > 4 ? adj1_odin_ode_SZ_RES : 4];
    casadi_int iw[adj1_odin_ode_SZ_IW + 1];
    casadi_real w[adj1_odin_ode_SZ_W + 1];
    size_t i;
    for (i = 0; i < sizeof(arg) / sizeof(arg[0]); i++) arg[i] = NULL;
    for (i = 0; i < sizeof(res) / sizeof(res[0]); i++) res[i] = NULL;
    arg[0] = d->x;
    arg[1] = d->u;
    arg[2] = d->v_c;
    arg[3] = d->p;
    arg[5] = adj_xdot; /* arg[4], the nominal output, is not used */
    res[0] = adj_x;
    res[1] = adj_u;
    res[2] = adj_v_c;
    res[3] = adj_p;
    adj1_odin_ode(arg, res, iw, w, 0);
}


fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    double adj_xdot[ODIN_N_STATES] = {0}, direct_x[ODIN_N_STATES] = {0};
    double adj_x[ODIN_N_STATES] = {0}, adj_u[ODIN_N_THRUSTERS] = {0}, adj_v_c[ODIN_N_CURRENT] = {0};
    double adj_p[ODIN_N_PARAMS] = {0};
    int need_f = 0;
    size_t i;
    BEGIN(fmi3GetAdjointDerivative);
    if (!derivative_arguments(comp, "fmi3GetAdjointDerivative", unknowns, nUnknowns, knowns, nKnowns, seed, nSeed,
                              nUnknowns, sensitivity, nSensitivity, nKnowns)) {
        return fmi3Error;
    }
    if (!check_seed(comp, "fmi3GetAdjointDerivative", unknowns, seed, nUnknowns)) return fmi3Error;
    for (i = 0; i < nUnknowns; i++) {
        const fmi3ValueReference r = unknowns[i];
        if (odin_variable_kind(r) == KIND_DERIVATIVE) {
            adj_xdot[r - ODIN_VR_DERIVATIVES] += seed[i];
            need_f = 1;
        } else {
            direct_x[r - ODIN_VR_STATES] += seed[i]; /* an output state: d x_i / d x_j = identity */
        }
    }
    if (need_f) adjoint(&comp->data, adj_xdot, adj_x, adj_u, adj_v_c, adj_p);
    for (i = 0; i < nKnowns; i++) {
        const fmi3ValueReference r = knowns[i];
        switch (odin_variable_kind(r)) {
        case KIND_STATE: sensitivity[i] = adj_x[r - ODIN_VR_STATES] + direct_x[r - ODIN_VR_STATES]; break;
        case KIND_THRUSTER: sensitivity[i] = adj_u[r - ODIN_VR_THRUSTERS]; break;
        case KIND_CURRENT: sensitivity[i] = adj_v_c[r - ODIN_VR_CURRENTS]; break;
        default: sensitivity[i] = adj_p[r - ODIN_VR_PARAMS]; break;
        }
    }
    return fmi3OK;
}

/* ---------------------------------------------------------------------------
 * FMU state
 * ------------------------------------------------------------------------- */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    BEGIN(fmi3GetFMUState);
    return (fmi3Status)odin_get_fmu_state(comp, "fmi3GetFMUState", FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    BEGIN(fmi3SetFMUState);
    return (fmi3Status)odin_set_fmu_state(comp, "fmi3SetFMUState", FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    BEGIN(fmi3FreeFMUState);
    return (fmi3Status)odin_free_fmu_state(comp, "fmi3FreeFMUState", FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    BEGIN(fmi3SerializedFMUStateSize);
    return (fmi3Status)odin_serialized_fmu_state_size(comp, "fmi3SerializedFMUStateSize", FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    BEGIN(fmi3SerializeFMUState);
    return (fmi3Status)odin_serialize_fmu_state(comp, "fmi3SerializeFMUState", FMUState, serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    BEGIN(fmi3DeserializeFMUState);
    return (fmi3Status)odin_deserialize_fmu_state(comp, "fmi3DeserializeFMUState", serializedState, size, FMUState);
}

/* ---------------------------------------------------------------------------
 * Discrete states (Event Mode, Model Exchange)
 * ------------------------------------------------------------------------- */

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    BEGIN(fmi3EvaluateDiscreteStates);
    odin_log_error(comp, "fmi3EvaluateDiscreteStates: providesEvaluateDiscreteStates is false (this FMU has no "
                    "discrete states)");
    return fmi3Error;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    BEGIN(fmi3UpdateDiscreteStates);
    NOT_NULL(fmi3UpdateDiscreteStates, discreteStatesNeedUpdate);
    NOT_NULL(fmi3UpdateDiscreteStates, terminateSimulation);
    NOT_NULL(fmi3UpdateDiscreteStates, nominalsOfContinuousStatesChanged);
    NOT_NULL(fmi3UpdateDiscreteStates, valuesOfContinuousStatesChanged);
    NOT_NULL(fmi3UpdateDiscreteStates, nextEventTimeDefined);
    NOT_NULL(fmi3UpdateDiscreteStates, nextEventTime);
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0.0;
    return fmi3OK;
}


/* ---------------------------------------------------------------------------
 * Model Exchange
 * ------------------------------------------------------------------------- */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    BEGIN_TYPED(fmi3EnterContinuousTimeMode, OdinModelExchange);
    odin_log_calls(comp, "fmi3EnterContinuousTimeMode");
    comp->state = S3_ContinuousTimeMode;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    BEGIN_TYPED(fmi3CompletedIntegratorStep, OdinModelExchange);
    (void)noSetFMUStatePriorToCurrentPoint;
    NOT_NULL(fmi3CompletedIntegratorStep, enterEventMode);
    NOT_NULL(fmi3CompletedIntegratorStep, terminateSimulation);
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    BEGIN_TYPED(fmi3SetTime, OdinModelExchange);
    return (fmi3Status)odin_set_time(comp, "fmi3SetTime", time);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    BEGIN_TYPED(fmi3SetContinuousStates, OdinModelExchange);
    return (fmi3Status)odin_set_states(comp, "fmi3SetContinuousStates", "nContinuousStates", nContinuousStates,
                                       "continuousStates", continuousStates);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    BEGIN_TYPED(fmi3GetContinuousStateDerivatives, OdinModelExchange);
    return (fmi3Status)odin_get_derivatives(comp, "fmi3GetContinuousStateDerivatives", "nContinuousStates",
                                            nContinuousStates, "derivatives", derivatives);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    BEGIN_TYPED(fmi3GetEventIndicators, OdinModelExchange);
    (void)eventIndicators;
    return (fmi3Status)odin_check_event_indicators(comp, "fmi3GetEventIndicators", "nEventIndicators",
                                                   nEventIndicators);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    BEGIN_TYPED(fmi3GetContinuousStates, OdinModelExchange);
    return (fmi3Status)odin_get_states(comp, "fmi3GetContinuousStates", "nContinuousStates", nContinuousStates,
                                       "continuousStates", continuousStates);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
    BEGIN_TYPED(fmi3GetNominalsOfContinuousStates, OdinModelExchange);
    return (fmi3Status)odin_get_nominals(comp, "fmi3GetNominalsOfContinuousStates", "nContinuousStates",
                                         nContinuousStates, "nominals", nominals);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    BEGIN_TYPED(fmi3GetNumberOfEventIndicators, OdinModelExchange);
    NOT_NULL(fmi3GetNumberOfEventIndicators, nEventIndicators);
    *nEventIndicators = ODIN_N_EVENT_INDICATORS;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    BEGIN_TYPED(fmi3GetNumberOfContinuousStates, OdinModelExchange);
    NOT_NULL(fmi3GetNumberOfContinuousStates, nContinuousStates);
    *nContinuousStates = ODIN_N_STATES;
    return fmi3OK;
}

/* ---------------------------------------------------------------------------
 * Co-Simulation
 * ------------------------------------------------------------------------- */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    BEGIN_TYPED(fmi3EnterStepMode, OdinCoSimulation);
    comp->state = S3_StepMode; /* unreachable: a Co-Simulation instance never is in Event Mode */
    return fmi3OK;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    BEGIN_TYPED(fmi3GetOutputDerivatives, OdinCoSimulation);
    (void)valueReferences;
    (void)orders;
    (void)values;
    (void)nValues;
    if (nValueReferences == 0) return fmi3OK;
    odin_log_error(comp, "fmi3GetOutputDerivatives: maxOutputDerivativeOrder is 0; read der(...) with "
                   "fmi3GetFloat64");
    return fmi3Error;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    OdinStatus status;
    BEGIN_TYPED(fmi3DoStep, OdinCoSimulation);
    (void)noSetFMUStatePriorToCurrentPoint;
    NOT_NULL(fmi3DoStep, eventHandlingNeeded);
    NOT_NULL(fmi3DoStep, terminateSimulation);
    NOT_NULL(fmi3DoStep, earlyReturn);
    NOT_NULL(fmi3DoStep, lastSuccessfulTime);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = comp->data.time;
    status = odin_do_step(comp, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    if (status == OdinOK) *lastSuccessfulTime = comp->data.time;
    return (fmi3Status)status;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    BEGIN(fmi3ActivateModelPartition); /* unreachable: no Scheduled Execution instance exists */
    (void)clockReference;
    (void)activationTime;
    odin_log_error(comp, "fmi3ActivateModelPartition: this FMU has no Scheduled Execution interface");
    return fmi3Error;
}

/* ---------------------------------------------------------------------------
 * Variable types this FMU does not have: only empty calls succeed
 * ------------------------------------------------------------------------- */

#define ODIN3_NO_GETTER(TYPE) \
    fmi3Status fmi3Get##TYPE(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                             size_t nValueReferences, fmi3##TYPE values[], size_t nValues) { \
        BEGIN(fmi3GetOther); \
        (void)values; \
        (void)nValues; \
        return (fmi3Status)odin_no_variables(comp, "fmi3Get" #TYPE, #TYPE, valueReferences, nValueReferences); \
    }

#define ODIN3_NO_SETTER(TYPE) \
    fmi3Status fmi3Set##TYPE(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                             size_t nValueReferences, const fmi3##TYPE values[], size_t nValues) { \
        BEGIN(fmi3SetOther); \
        (void)values; \
        (void)nValues; \
        return (fmi3Status)odin_no_variables(comp, "fmi3Set" #TYPE, #TYPE, valueReferences, nValueReferences); \
    }

#define ODIN3_OTHER_TYPES(X) \
    X(Float32) X(Int8) X(UInt8) X(Int16) X(UInt16) X(Int32) X(UInt32) X(Int64) X(UInt64) X(Boolean) X(String)

ODIN3_OTHER_TYPES(ODIN3_NO_GETTER)
ODIN3_OTHER_TYPES(ODIN3_NO_SETTER)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    BEGIN(fmi3GetOther);
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return (fmi3Status)odin_no_variables(comp, "fmi3GetBinary", "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    BEGIN(fmi3SetOther);
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return (fmi3Status)odin_no_variables(comp, "fmi3SetBinary", "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    BEGIN(fmi3GetClock);
    (void)values;
    return (fmi3Status)odin_no_variables(comp, "fmi3GetClock", "Clock", valueReferences, nValueReferences);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    BEGIN(fmi3SetClock);
    (void)values;
    return (fmi3Status)odin_no_variables(comp, "fmi3SetClock", "Clock", valueReferences, nValueReferences);
}

/* ---------------------------------------------------------------------------
 * Clock intervals and shifts, structural parameters, per-element dependencies
 * ------------------------------------------------------------------------- */

static fmi3Status no_clocks(OdinInstance *comp, const char *function, size_t nvr) {
    if (nvr == 0) return fmi3OK;
    odin_log_error(comp, "%s: this FMU has no clocks", function);
    return fmi3Error;
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    BEGIN(fmi3ClockIntervals);
    (void)valueReferences;
    (void)intervals;
    (void)qualifiers;
    return no_clocks(comp, "fmi3GetIntervalDecimal", nValueReferences);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    BEGIN(fmi3ClockIntervals);
    (void)valueReferences;
    (void)counters;
    (void)resolutions;
    (void)qualifiers;
    return no_clocks(comp, "fmi3GetIntervalFraction", nValueReferences);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    BEGIN(fmi3ClockIntervals);
    (void)valueReferences;
    (void)shifts;
    return no_clocks(comp, "fmi3GetShiftDecimal", nValueReferences);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    BEGIN(fmi3ClockIntervals);
    (void)valueReferences;
    (void)counters;
    (void)resolutions;
    return no_clocks(comp, "fmi3GetShiftFraction", nValueReferences);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    BEGIN(fmi3ClockIntervals);
    (void)valueReferences;
    (void)intervals;
    return no_clocks(comp, "fmi3SetIntervalDecimal", nValueReferences);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    BEGIN(fmi3ClockIntervals);
    (void)valueReferences;
    (void)counters;
    (void)resolutions;
    return no_clocks(comp, "fmi3SetIntervalFraction", nValueReferences);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    BEGIN(fmi3ClockIntervals);
    (void)valueReferences;
    (void)shifts;
    return no_clocks(comp, "fmi3SetShiftDecimal", nValueReferences);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    BEGIN(fmi3ClockIntervals);
    (void)valueReferences;
    (void)counters;
    (void)resolutions;
    return no_clocks(comp, "fmi3SetShiftFraction", nValueReferences);
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    BEGIN(fmi3EnterConfigurationMode);
    odin_log_error(comp, "fmi3EnterConfigurationMode: this FMU has no structural parameters");
    return fmi3Error;
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    BEGIN(fmi3ExitConfigurationMode); /* unreachable: Configuration Mode is never entered */
    comp->state = S3_Instantiated;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    BEGIN(fmi3VariableDependencies);
    (void)nDependencies;
    odin_log_error(comp, "fmi3GetNumberOfVariableDependencies: providesPerElementDependencies is false; the "
                    "dependencies of \"%s\" are in the ModelStructure of modelDescription.xml",
                    valueReference < ODIN_N_VARIABLES ? odin_variable_names[valueReference] : "?");
    return fmi3Error;
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    BEGIN(fmi3VariableDependencies);
    (void)elementIndicesOfDependent;
    (void)independents;
    (void)elementIndicesOfIndependents;
    (void)dependencyKinds;
    (void)nDependencies;
    odin_log_error(comp, "fmi3GetVariableDependencies: providesPerElementDependencies is false; the dependencies "
                    "of \"%s\" are in the ModelStructure of modelDescription.xml",
                    dependent < ODIN_N_VARIABLES ? odin_variable_names[dependent] : "?");
    return fmi3Error;
}

