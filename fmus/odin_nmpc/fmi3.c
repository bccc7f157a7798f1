/*
 * fmi3.c -- the FMI 3.0 Co-Simulation interface of the controller FMU: the
 * fmi3* functions over the version-neutral core (cosimulation.h, which has
 * the error policy).
 *
 * Each function first checks that it may be called in the instance's state
 * (the MASK_* bit sets below, after the state machine of FMI 3.0 section
 * 4.2), then converts its arguments for the core.  The functions of the
 * features this FMU does not have (Model Exchange, Scheduled Execution, the
 * FMU state, derivatives, clocks, structural parameters, other variable
 * types) exist and reject every call but an empty one, saying why.
 */
#include <stdio.h>
#include <stdlib.h>

#include "cosimulation.h"
#include "fmi3Functions.h"
#include "resources.h"

enum {
    S3_StartAndEnd         = 1 << 0,
    S3_Instantiated        = 1 << 1,
    S3_InitializationMode  = 1 << 2,
    S3_StepMode            = 1 << 3,
    S3_Terminated          = 1 << 4,
    S3_Error               = 1 << 5
};

#define S3_ANY_INSTANCE_STATE (S3_Instantiated | S3_InitializationMode | S3_StepMode | S3_Terminated | S3_Error)
#define S3_INITIALIZED (S3_InitializationMode | S3_StepMode | S3_Terminated | S3_Error)

#define MASK_fmi3SetDebugLogging         S3_ANY_INSTANCE_STATE
#define MASK_fmi3FreeInstance            S3_ANY_INSTANCE_STATE
#define MASK_fmi3EnterInitializationMode S3_Instantiated
#define MASK_fmi3ExitInitializationMode  S3_InitializationMode
#define MASK_fmi3Terminate               S3_StepMode
#define MASK_fmi3Reset                   S3_ANY_INSTANCE_STATE
#define MASK_fmi3GetFloat64              S3_INITIALIZED
#define MASK_fmi3GetInt32                S3_INITIALIZED
#define MASK_fmi3SetFloat64              (S3_Instantiated | S3_InitializationMode | S3_StepMode)
#define MASK_fmi3SetInt32                MASK_fmi3SetFloat64
#define MASK_fmi3Other                   S3_ANY_INSTANCE_STATE /* what this FMU has not: always checked, then refused */
#define MASK_fmi3DoStep                  S3_StepMode

static const char *const state_names[] = {
    "StartAndEnd", "Instantiated", "InitializationMode", "StepMode", "Terminated", "Error",
};

/* FMI 3.0 passes no instance name to the logger: the message starts with it */
static void deliver(const NmpcLogger *logger, const char *instanceName, NmpcStatus status, const char *category,
                    char *message) {
    const fmi3LogMessageCallback log = (fmi3LogMessageCallback)logger->callback;
    char buf[2200];
    char *s;
    snprintf(buf, sizeof(buf), "[%s] %s", instanceName ? instanceName : "?", message);
    for (s = buf; *s; s++) {
        if (*s == '%') *s = '?';
    }
    log(logger->environment, (fmi3Status)status, category, buf);
}

static const NmpcFMI FMI3 = {
    .state_names = state_names,
    .n_state_bits = (int)(sizeof(state_names) / sizeof(state_names[0])),
    .states = {
        .start_and_end = S3_StartAndEnd,
        .instantiated = S3_Instantiated,
        .initialization_mode = S3_InitializationMode,
        .step = S3_StepMode,
        .terminated = S3_Terminated,
        .error = S3_Error,
    },
    .real_type = "Float64",
    .integer_type = "Int32",
    .exit_initialization = "fmi3ExitInitializationMode",
    .token_argument = "instantiationToken",
    .token_name = "token",
    .deliver = deliver,
};

#define BEGIN(F) \
    NmpcInstance *comp = (NmpcInstance *)instance; \
    if (!nmpc_allowed(comp, MASK_##F, #F)) return fmi3Error

#define NOT_NULL(F, ARG) \
    do { \
        if ((ARG) == NULL) { \
            nmpc_log_null(comp, #F, #ARG); \
            return fmi3Error; \
        } \
    } while (0)

/* nValues must equal nValueReferences: every variable of this FMU is a scalar */
static int check_count(NmpcInstance *comp, const char *function, size_t n, size_t expected) {
    if (n == expected) return 1;
    nmpc_log_error(comp, "%s: nValues = %u, expected %u (every variable of this FMU is a scalar)", function,
                   (unsigned)n, (unsigned)expected);
    return 0;
}

static void log_before_instance(fmi3LogMessageCallback logMessage, fmi3InstanceEnvironment env,
                                fmi3String instanceName, const char *message) {
    NmpcLogger logger;
    logger.callback = (NmpcCallback)logMessage;
    logger.environment = env;
    nmpc_log_to(&FMI3, &logger, instanceName, "%s", message);
}

/* ---------------------------------------------------------------------------
 * Common functions
 * ------------------------------------------------------------------------- */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    BEGIN(fmi3SetDebugLogging);
    return (fmi3Status)nmpc_set_debug_logging(comp, "fmi3SetDebugLogging", loggingOn, nCategories, categories);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    const char *const function = "fmi3InstantiateCoSimulation";
    NmpcLogger logger;
    char error[1024];
    char *dir;
    (void)visible;
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    (void)earlyReturnAllowed; /* mightReturnEarlyFromDoStep is false: the flag changes nothing */
    logger.callback = (NmpcCallback)logMessage;
    logger.environment = instanceEnvironment;
    if (!nmpc_check_instance_name(&FMI3, &logger, function, instanceName)) return NULL;
    if (eventModeUsed) {
        nmpc_log_to(&FMI3, &logger, instanceName, "%s: eventModeUsed is true, but this FMU has hasEventMode=\"false\" "
                    "(the controller has no events: it updates at every multiple of sample_time in fmi3DoStep)",
                    function);
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0) {
        nmpc_log_to(&FMI3, &logger, instanceName, "%s: nRequiredIntermediateVariables = %u, but this FMU has "
                    "providesIntermediateUpdate=\"false\"", function, (unsigned)nRequiredIntermediateVariables);
        return NULL;
    }
    if (!nmpc_check_token(&FMI3, &logger, function, instanceName, instantiationToken)) return NULL;
    dir = nmpc_resource_dir_from_path(resourcePath, error, sizeof(error));
    if (!dir) {
        nmpc_log_to(&FMI3, &logger, instanceName, "%s: %s", function, error);
        return NULL;
    }
    return nmpc_new_instance(&FMI3, &logger, function, instanceName, dir, loggingOn);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    log_before_instance(logMessage, instanceEnvironment, instanceName,
                        "fmi3InstantiateModelExchange: this FMU implements Co-Simulation only");
    return NULL;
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
    log_before_instance(logMessage, instanceEnvironment, instanceName,
                        "fmi3InstantiateScheduledExecution: this FMU implements Co-Simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    NmpcInstance *comp = (NmpcInstance *)instance;
    if (!nmpc_allowed(comp, MASK_fmi3FreeInstance, "fmi3FreeInstance")) return;
    nmpc_free_instance(comp, "fmi3FreeInstance");
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    NmpcStatus status;
    BEGIN(fmi3EnterInitializationMode);
    (void)toleranceDefined;
    (void)tolerance;
    status = nmpc_setup_experiment(comp, "fmi3EnterInitializationMode", startTime, stopTimeDefined, stopTime);
    if (status == NmpcOK) comp->state = S3_InitializationMode;
    return (fmi3Status)status;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    BEGIN(fmi3ExitInitializationMode);
    return (fmi3Status)nmpc_exit_initialization(comp, "fmi3ExitInitializationMode");
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    BEGIN(fmi3Terminate);
    nmpc_terminate(comp, "fmi3Terminate");
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    BEGIN(fmi3Reset);
    return (fmi3Status)nmpc_reset(comp, "fmi3Reset");
}

/* ---------------------------------------------------------------------------
 * Getting and setting values: Float64 and Int32
 * ------------------------------------------------------------------------- */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    BEGIN(fmi3GetFloat64);
    if (!check_count(comp, "fmi3GetFloat64", nValues, nValueReferences)) return fmi3Error;
    if (nValueReferences == 0) return fmi3OK;
    NOT_NULL(fmi3GetFloat64, valueReferences);
    NOT_NULL(fmi3GetFloat64, values);
    return (fmi3Status)nmpc_get_reals(comp, "fmi3GetFloat64", valueReferences, nValueReferences, values);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    BEGIN(fmi3SetFloat64);
    if (!check_count(comp, "fmi3SetFloat64", nValues, nValueReferences)) return fmi3Error;
    if (nValueReferences == 0) return fmi3OK;
    NOT_NULL(fmi3SetFloat64, valueReferences);
    NOT_NULL(fmi3SetFloat64, values);
    return (fmi3Status)nmpc_set_reals(comp, "fmi3SetFloat64", valueReferences, nValueReferences, values);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Int32 values[], size_t nValues) {
    BEGIN(fmi3GetInt32);
    if (!check_count(comp, "fmi3GetInt32", nValues, nValueReferences)) return fmi3Error;
    if (nValueReferences == 0) return fmi3OK;
    NOT_NULL(fmi3GetInt32, valueReferences);
    NOT_NULL(fmi3GetInt32, values);
    return (fmi3Status)nmpc_get_integers(comp, "fmi3GetInt32", valueReferences, nValueReferences, values);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Int32 values[], size_t nValues) {
    BEGIN(fmi3SetInt32);
    if (!check_count(comp, "fmi3SetInt32", nValues, nValueReferences)) return fmi3Error;
    if (nValueReferences == 0) return fmi3OK;
    NOT_NULL(fmi3SetInt32, valueReferences);
    NOT_NULL(fmi3SetInt32, values);
    return (fmi3Status)nmpc_set_integers(comp, "fmi3SetInt32", valueReferences, nValueReferences, values);
}

#define NMPC3_NO_GETTER(TYPE) \
    fmi3Status fmi3Get##TYPE(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                             size_t nValueReferences, fmi3##TYPE values[], size_t nValues) { \
        BEGIN(fmi3Other); \
        (void)values; \
        (void)nValues; \
        return (fmi3Status)nmpc_no_variables(comp, "fmi3Get" #TYPE, #TYPE, valueReferences, nValueReferences); \
    }

#define NMPC3_NO_SETTER(TYPE) \
    fmi3Status fmi3Set##TYPE(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                             size_t nValueReferences, const fmi3##TYPE values[], size_t nValues) { \
        BEGIN(fmi3Other); \
        (void)values; \
        (void)nValues; \
        return (fmi3Status)nmpc_no_variables(comp, "fmi3Set" #TYPE, #TYPE, valueReferences, nValueReferences); \
    }

#define NMPC3_OTHER_TYPES(X) \
    X(Float32) X(Int8) X(UInt8) X(Int16) X(UInt16) X(UInt32) X(Int64) X(UInt64) X(Boolean) X(String)

NMPC3_OTHER_TYPES(NMPC3_NO_GETTER)
NMPC3_OTHER_TYPES(NMPC3_NO_SETTER)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    BEGIN(fmi3Other);
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return (fmi3Status)nmpc_no_variables(comp, "fmi3GetBinary", "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    BEGIN(fmi3Other);
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return (fmi3Status)nmpc_no_variables(comp, "fmi3SetBinary", "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    BEGIN(fmi3Other);
    (void)values;
    return (fmi3Status)nmpc_no_variables(comp, "fmi3GetClock", "Clock", valueReferences, nValueReferences);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    BEGIN(fmi3Other);
    (void)values;
    return (fmi3Status)nmpc_no_variables(comp, "fmi3SetClock", "Clock", valueReferences, nValueReferences);
}

/* ---------------------------------------------------------------------------
 * Co-Simulation
 * ------------------------------------------------------------------------- */

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    NmpcStatus status;
    BEGIN(fmi3DoStep);
    (void)noSetFMUStatePriorToCurrentPoint;
    NOT_NULL(fmi3DoStep, eventHandlingNeeded);
    NOT_NULL(fmi3DoStep, terminateSimulation);
    NOT_NULL(fmi3DoStep, earlyReturn);
    NOT_NULL(fmi3DoStep, lastSuccessfulTime);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    status = nmpc_do_step(comp, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    *lastSuccessfulTime = comp->time;
    return (fmi3Status)status;
}

/* ---------------------------------------------------------------------------
 * What this FMU does not have: each call is refused and says why
 * ------------------------------------------------------------------------- */

static fmi3Status refuse(fmi3Instance instance, const char *function, const char *why) {
    NmpcInstance *comp = (NmpcInstance *)instance;
    if (!nmpc_allowed(comp, MASK_fmi3Other, function)) return fmi3Error;
    nmpc_log_error(comp, "%s: %s", function, why);
    return fmi3Error;
}

#define NO_FMU_STATE "canGetAndSetFMUState is false: the controller's warm start and plan are not saved"
#define NO_DERIVATIVES "this FMU provides no derivatives: the command is a solution of an optimization"
#define CS_ONLY "this FMU is Co-Simulation only (no Event Mode, no Model Exchange)"
#define NO_CLOCKS "this FMU has no clocks"

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    (void)FMUState;
    return refuse(instance, "fmi3GetFMUState", NO_FMU_STATE);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    (void)FMUState;
    return refuse(instance, "fmi3SetFMUState", NO_FMU_STATE);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    (void)FMUState;
    return refuse(instance, "fmi3FreeFMUState", NO_FMU_STATE);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    (void)FMUState;
    (void)size;
    return refuse(instance, "fmi3SerializedFMUStateSize", NO_FMU_STATE);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    (void)FMUState;
    (void)serializedState;
    (void)size;
    return refuse(instance, "fmi3SerializeFMUState", NO_FMU_STATE);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    (void)serializedState;
    (void)size;
    (void)FMUState;
    return refuse(instance, "fmi3DeserializeFMUState", NO_FMU_STATE);
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return refuse(instance, "fmi3GetDirectionalDerivative", NO_DERIVATIVES);
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return refuse(instance, "fmi3GetAdjointDerivative", NO_DERIVATIVES);
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)valueReferences;
    (void)orders;
    (void)values;
    (void)nValues;
    if (nValueReferences == 0) {
        NmpcInstance *comp = (NmpcInstance *)instance;
        return nmpc_allowed(comp, MASK_fmi3Other, "fmi3GetOutputDerivatives") ? fmi3OK : fmi3Error;
    }
    return refuse(instance, "fmi3GetOutputDerivatives", "maxOutputDerivativeOrder is 0: the command is held "
                  "between updates");
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) { return refuse(instance, "fmi3EnterEventMode", CS_ONLY); }

fmi3Status fmi3EnterStepMode(fmi3Instance instance) { return refuse(instance, "fmi3EnterStepMode", CS_ONLY); }

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return refuse(instance, "fmi3EvaluateDiscreteStates", CS_ONLY);
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    (void)discreteStatesNeedUpdate;
    (void)terminateSimulation;
    (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged;
    (void)nextEventTimeDefined;
    (void)nextEventTime;
    return refuse(instance, "fmi3UpdateDiscreteStates", CS_ONLY);
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    return refuse(instance, "fmi3EnterContinuousTimeMode", CS_ONLY);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    (void)enterEventMode;
    (void)terminateSimulation;
    return refuse(instance, "fmi3CompletedIntegratorStep", CS_ONLY);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    return refuse(instance, "fmi3SetTime", CS_ONLY);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates;
    (void)nContinuousStates;
    return refuse(instance, "fmi3SetContinuousStates", CS_ONLY);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    (void)derivatives;
    (void)nContinuousStates;
    return refuse(instance, "fmi3GetContinuousStateDerivatives", CS_ONLY);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    (void)eventIndicators;
    (void)nEventIndicators;
    return refuse(instance, "fmi3GetEventIndicators", CS_ONLY);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    (void)continuousStates;
    (void)nContinuousStates;
    return refuse(instance, "fmi3GetContinuousStates", CS_ONLY);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
    (void)nominals;
    (void)nContinuousStates;
    return refuse(instance, "fmi3GetNominalsOfContinuousStates", CS_ONLY);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    (void)nEventIndicators;
    return refuse(instance, "fmi3GetNumberOfEventIndicators", CS_ONLY);
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    (void)nContinuousStates;
    return refuse(instance, "fmi3GetNumberOfContinuousStates", CS_ONLY);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference;
    (void)activationTime;
    return refuse(instance, "fmi3ActivateModelPartition", "this FMU has no Scheduled Execution interface");
}

/* clocks: an empty call succeeds, any other is refused */
static fmi3Status no_clocks(fmi3Instance instance, const char *function, size_t nValueReferences) {
    NmpcInstance *comp = (NmpcInstance *)instance;
    if (nValueReferences == 0) return nmpc_allowed(comp, MASK_fmi3Other, function) ? fmi3OK : fmi3Error;
    return refuse(instance, function, NO_CLOCKS);
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
        fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences;
    (void)intervals;
    (void)qualifiers;
    return no_clocks(instance, "fmi3GetIntervalDecimal", nValueReferences);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
        fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences;
    (void)counters;
    (void)resolutions;
    (void)qualifiers;
    return no_clocks(instance, "fmi3GetIntervalFraction", nValueReferences);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
        fmi3Float64 shifts[]) {
    (void)valueReferences;
    (void)shifts;
    return no_clocks(instance, "fmi3GetShiftDecimal", nValueReferences);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
        fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)valueReferences;
    (void)counters;
    (void)resolutions;
    return no_clocks(instance, "fmi3GetShiftFraction", nValueReferences);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
        const fmi3Float64 intervals[]) {
    (void)valueReferences;
    (void)intervals;
    return no_clocks(instance, "fmi3SetIntervalDecimal", nValueReferences);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
        const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)valueReferences;
    (void)counters;
    (void)resolutions;
    return no_clocks(instance, "fmi3SetIntervalFraction", nValueReferences);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
        const fmi3Float64 shifts[]) {
    (void)valueReferences;
    (void)shifts;
    return no_clocks(instance, "fmi3SetShiftDecimal", nValueReferences);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
        const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)valueReferences;
    (void)counters;
    (void)resolutions;
    return no_clocks(instance, "fmi3SetShiftFraction", nValueReferences);
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return refuse(instance, "fmi3EnterConfigurationMode", "this FMU has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return refuse(instance, "fmi3ExitConfigurationMode", "this FMU has no structural parameters");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference;
    (void)nDependencies;
    return refuse(instance, "fmi3GetNumberOfVariableDependencies", "providesPerElementDependencies is false; the "
                  "dependencies are in the ModelStructure of modelDescription.xml");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent;
    (void)elementIndicesOfDependent;
    (void)independents;
    (void)elementIndicesOfIndependents;
    (void)dependencyKinds;
    (void)nDependencies;
    return refuse(instance, "fmi3GetVariableDependencies", "providesPerElementDependencies is false; the "
                  "dependencies are in the ModelStructure of modelDescription.xml");
}
