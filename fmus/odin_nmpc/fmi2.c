/*
 * fmi2.c -- the FMI 2.0 Co-Simulation interface of the controller FMU: the
 * fmi2* functions over the version-neutral core (cosimulation.h, which has
 * the error policy).
 *
 * Each function first checks that it may be called in the instance's state
 * (the MASK_* bit sets below, after the state machine of FMI 2.0 section
 * 4.2.4), then converts its arguments for the core.  The Model Exchange
 * functions exist (an importer may look them up) and reject every call.
 */
#include "cosimulation.h"
#include "fmi2Functions.h"
#include "resources.h"

enum {
    StartAndEnd    = 1 << 0,
    Instantiated   = 1 << 1,
    InitializationMode = 1 << 2,
    StepComplete   = 1 << 3,
    StepInProgress = 1 << 4,
    StepFailed     = 1 << 5,
    StepCanceled   = 1 << 6,
    Terminated     = 1 << 7,
    ModelError     = 1 << 8
};

#define ANY_INSTANCE_STATE (Instantiated | InitializationMode | StepComplete | StepInProgress | StepFailed | \
                            StepCanceled | Terminated | ModelError)
#define INITIALIZED_STATES (InitializationMode | StepComplete | StepFailed | StepCanceled | Terminated | ModelError)

#define MASK_fmi2SetDebugLogging         ANY_INSTANCE_STATE
#define MASK_fmi2FreeInstance            ANY_INSTANCE_STATE
#define MASK_fmi2SetupExperiment         Instantiated
#define MASK_fmi2EnterInitializationMode Instantiated
#define MASK_fmi2ExitInitializationMode  InitializationMode
#define MASK_fmi2Terminate               (StepComplete | StepFailed)
#define MASK_fmi2Reset                   ANY_INSTANCE_STATE
#define MASK_fmi2GetReal                 INITIALIZED_STATES
#define MASK_fmi2GetInteger              INITIALIZED_STATES
#define MASK_fmi2GetBoolean              INITIALIZED_STATES
#define MASK_fmi2GetString               INITIALIZED_STATES
#define MASK_fmi2SetReal                 (Instantiated | InitializationMode | StepComplete)
#define MASK_fmi2SetInteger              MASK_fmi2SetReal
#define MASK_fmi2SetBoolean              MASK_fmi2SetReal
#define MASK_fmi2SetString               MASK_fmi2SetReal
#define MASK_fmi2Unsupported             ANY_INSTANCE_STATE /* FMU state, derivatives, Model Exchange */
#define MASK_fmi2SetRealInputDerivatives (Instantiated | InitializationMode | StepComplete)
#define MASK_fmi2GetRealOutputDerivatives (StepComplete | StepFailed | StepCanceled | Terminated | ModelError)
#define MASK_fmi2DoStep                  StepComplete
#define MASK_fmi2CancelStep              StepInProgress
#define MASK_fmi2GetStatus               (StepComplete | StepInProgress | StepFailed | Terminated)
#define MASK_fmi2GetRealStatus           MASK_fmi2GetStatus
#define MASK_fmi2GetIntegerStatus        MASK_fmi2GetStatus
#define MASK_fmi2GetBooleanStatus        MASK_fmi2GetStatus
#define MASK_fmi2GetStringStatus         MASK_fmi2GetStatus

static const char *const state_names[] = {
    "StartAndEnd", "Instantiated", "InitializationMode", "StepComplete", "StepInProgress", "StepFailed",
    "StepCanceled", "Terminated", "Error",
};

static void deliver(const NmpcLogger *logger, const char *instanceName, NmpcStatus status, const char *category,
                    char *message) {
    const fmi2CallbackLogger log = (fmi2CallbackLogger)logger->callback;
    log(logger->environment, instanceName ? instanceName : "?", (fmi2Status)status, category, message);
}

static const NmpcFMI FMI2 = {
    .state_names = state_names,
    .n_state_bits = (int)(sizeof(state_names) / sizeof(state_names[0])),
    .states = {
        .start_and_end = StartAndEnd,
        .instantiated = Instantiated,
        .initialization_mode = InitializationMode,
        .step = StepComplete,
        .terminated = Terminated,
        .error = ModelError,
    },
    .real_type = "Real",
    .integer_type = "Integer",
    .exit_initialization = "fmi2ExitInitializationMode",
    .token_argument = "GUID",
    .token_name = "GUID",
    .deliver = deliver,
};

#define BEGIN(F) \
    NmpcInstance *comp = (NmpcInstance *)c; \
    if (!nmpc_allowed(comp, MASK_##F, #F)) return fmi2Error

#define NOT_NULL(F, ARG) \
    do { \
        if ((ARG) == NULL) { \
            nmpc_log_null(comp, #F, #ARG); \
            return fmi2Error; \
        } \
    } while (0)

/* ---------------------------------------------------------------------------
 * Common functions
 * ------------------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    BEGIN(fmi2SetDebugLogging);
    return (fmi2Status)nmpc_set_debug_logging(comp, "fmi2SetDebugLogging", loggingOn, nCategories, categories);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    NmpcLogger logger;
    char error[1024];
    char *dir;
    (void)visible;
    if (functions == NULL) return NULL; /* nowhere to log to */
    logger.callback = (NmpcCallback)functions->logger;
    logger.environment = functions->componentEnvironment;
    if (!nmpc_check_instance_name(&FMI2, &logger, "fmi2Instantiate", instanceName)) return NULL;
    if (fmuType != fmi2CoSimulation) {
        nmpc_log_to(&FMI2, &logger, instanceName, "fmi2Instantiate: fmuType = %d: this FMU is Co-Simulation only "
                    "(fmi2CoSimulation = 1); the controller samples its inputs at its own sample time", (int)fmuType);
        return NULL;
    }
    if (!nmpc_check_token(&FMI2, &logger, "fmi2Instantiate", instanceName, fmuGUID)) return NULL;
    dir = nmpc_resource_dir_from_uri(fmuResourceLocation, error, sizeof(error));
    if (!dir) {
        nmpc_log_to(&FMI2, &logger, instanceName, "fmi2Instantiate: %s", error);
        return NULL;
    }
    return nmpc_new_instance(&FMI2, &logger, "fmi2Instantiate", instanceName, dir, loggingOn);
}

void fmi2FreeInstance(fmi2Component c) {
    NmpcInstance *comp = (NmpcInstance *)c;
    if (!nmpc_allowed(comp, MASK_fmi2FreeInstance, "fmi2FreeInstance")) return;
    nmpc_free_instance(comp, "fmi2FreeInstance");
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN(fmi2SetupExperiment);
    (void)toleranceDefined;
    (void)tolerance;
    return (fmi2Status)nmpc_setup_experiment(comp, "fmi2SetupExperiment", startTime, stopTimeDefined, stopTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    BEGIN(fmi2EnterInitializationMode);
    nmpc_log_calls(comp, "fmi2EnterInitializationMode");
    comp->state = InitializationMode;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    BEGIN(fmi2ExitInitializationMode);
    return (fmi2Status)nmpc_exit_initialization(comp, "fmi2ExitInitializationMode");
}

fmi2Status fmi2Terminate(fmi2Component c) {
    BEGIN(fmi2Terminate);
    nmpc_terminate(comp, "fmi2Terminate");
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    BEGIN(fmi2Reset);
    return (fmi2Status)nmpc_reset(comp, "fmi2Reset");
}

/* ---------------------------------------------------------------------------
 * Getting and setting values
 * ------------------------------------------------------------------------- */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    BEGIN(fmi2GetReal);
    if (nvr == 0) return fmi2OK;
    NOT_NULL(fmi2GetReal, vr);
    NOT_NULL(fmi2GetReal, value);
    return (fmi2Status)nmpc_get_reals(comp, "fmi2GetReal", vr, nvr, value);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    BEGIN(fmi2SetReal);
    if (nvr == 0) return fmi2OK;
    NOT_NULL(fmi2SetReal, vr);
    NOT_NULL(fmi2SetReal, value);
    return (fmi2Status)nmpc_set_reals(comp, "fmi2SetReal", vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    BEGIN(fmi2GetInteger);
    if (nvr == 0) return fmi2OK;
    NOT_NULL(fmi2GetInteger, vr);
    NOT_NULL(fmi2GetInteger, value);
    return (fmi2Status)nmpc_get_integers(comp, "fmi2GetInteger", vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    BEGIN(fmi2SetInteger);
    if (nvr == 0) return fmi2OK;
    NOT_NULL(fmi2SetInteger, vr);
    NOT_NULL(fmi2SetInteger, value);
    return (fmi2Status)nmpc_set_integers(comp, "fmi2SetInteger", vr, nvr, value);
}

#define NO_VARIABLES(F, TYPE, VALUE_TYPE) \
    fmi2Status F(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, VALUE_TYPE value[]) { \
        BEGIN(F); \
        (void)value; \
        return (fmi2Status)nmpc_no_variables(comp, #F, TYPE, vr, nvr); \
    }

NO_VARIABLES(fmi2GetBoolean, "Boolean", fmi2Boolean)
NO_VARIABLES(fmi2GetString, "String", fmi2String)
NO_VARIABLES(fmi2SetBoolean, "Boolean", const fmi2Boolean)
NO_VARIABLES(fmi2SetString, "String", const fmi2String)

/* ---------------------------------------------------------------------------
 * What this FMU does not provide (its capability flags say so): each call is rejected and says why
 * ------------------------------------------------------------------------- */

static fmi2Status unsupported(fmi2Component c, const char *function, const char *why) {
    NmpcInstance *comp = (NmpcInstance *)c;
    if (!nmpc_allowed(comp, MASK_fmi2Unsupported, function)) return fmi2Error;
    nmpc_log_error(comp, "%s: %s", function, why);
    return fmi2Error;
}

#define NO_FMU_STATE "canGetAndSetFMUstate is false: the controller's warm start and plan are not saved"
#define NO_ME "this FMU is Co-Simulation only"

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)FMUstate;
    return unsupported(c, "fmi2GetFMUstate", NO_FMU_STATE);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    (void)FMUstate;
    return unsupported(c, "fmi2SetFMUstate", NO_FMU_STATE);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)FMUstate;
    return unsupported(c, "fmi2FreeFMUstate", NO_FMU_STATE);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)FMUstate;
    (void)size;
    return unsupported(c, "fmi2SerializedFMUstateSize", NO_FMU_STATE);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    (void)FMUstate;
    (void)serializedState;
    (void)size;
    return unsupported(c, "fmi2SerializeFMUstate", NO_FMU_STATE);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    (void)serializedState;
    (void)size;
    (void)FMUstate;
    return unsupported(c, "fmi2DeSerializeFMUstate", NO_FMU_STATE);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return unsupported(c, "fmi2GetDirectionalDerivative",
                       "providesDirectionalDerivative is false: the command is a solution of an optimization");
}

fmi2Status fmi2EnterEventMode(fmi2Component c) { return unsupported(c, "fmi2EnterEventMode", NO_ME); }

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    (void)eventInfo;
    return unsupported(c, "fmi2NewDiscreteStates", NO_ME);
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    return unsupported(c, "fmi2EnterContinuousTimeMode", NO_ME);
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    (void)enterEventMode;
    (void)terminateSimulation;
    return unsupported(c, "fmi2CompletedIntegratorStep", NO_ME);
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    (void)time;
    return unsupported(c, "fmi2SetTime", NO_ME);
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    (void)x;
    (void)nx;
    return unsupported(c, "fmi2SetContinuousStates", NO_ME);
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    (void)derivatives;
    (void)nx;
    return unsupported(c, "fmi2GetDerivatives", NO_ME);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    (void)eventIndicators;
    (void)ni;
    return unsupported(c, "fmi2GetEventIndicators", NO_ME);
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    (void)x;
    (void)nx;
    return unsupported(c, "fmi2GetContinuousStates", NO_ME);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    (void)x_nominal;
    (void)nx;
    return unsupported(c, "fmi2GetNominalsOfContinuousStates", NO_ME);
}

/* ---------------------------------------------------------------------------
 * Co-Simulation
 * ------------------------------------------------------------------------- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    BEGIN(fmi2SetRealInputDerivatives);
    (void)vr;
    (void)order;
    (void)value;
    if (nvr == 0) return fmi2OK;
    nmpc_log_error(comp, "fmi2SetRealInputDerivatives: canInterpolateInputs is false; the controller reads its "
                   "inputs at each update time");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    BEGIN(fmi2GetRealOutputDerivatives);
    (void)vr;
    (void)order;
    (void)value;
    if (nvr == 0) return fmi2OK;
    nmpc_log_error(comp, "fmi2GetRealOutputDerivatives: maxOutputDerivativeOrder is 0; the command is held between "
                   "updates");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    BEGIN(fmi2DoStep);
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)nmpc_do_step(comp, "fmi2DoStep", currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    BEGIN(fmi2CancelStep);
    return fmi2OK; /* unreachable: fmi2DoStep never returns fmi2Pending */
}

static fmi2Status no_status(NmpcInstance *comp, const char *function, fmi2StatusKind s) {
    nmpc_log_error(comp, "%s: status kind %d is not provided by this FMU (fmi2DoStep never returns fmi2Pending)",
                   function, (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    BEGIN(fmi2GetStatus);
    (void)value;
    return no_status(comp, "fmi2GetStatus", s);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    BEGIN(fmi2GetRealStatus);
    NOT_NULL(fmi2GetRealStatus, value);
    if (s != fmi2LastSuccessfulTime) return no_status(comp, "fmi2GetRealStatus", s);
    *value = comp->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    BEGIN(fmi2GetIntegerStatus);
    (void)value;
    return no_status(comp, "fmi2GetIntegerStatus", s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    BEGIN(fmi2GetBooleanStatus);
    NOT_NULL(fmi2GetBooleanStatus, value);
    if (s != fmi2Terminated) return no_status(comp, "fmi2GetBooleanStatus", s);
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    BEGIN(fmi2GetStringStatus);
    (void)value;
    return no_status(comp, "fmi2GetStringStatus", s);
}
