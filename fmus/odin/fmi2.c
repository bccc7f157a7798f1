/*
 * fmi2.c -- the FMI 2.0 interface of the ODIN plant: the fmi2* functions over
 * the version-neutral core (cosimulation.h, which has the error policy).
 *
 * Each function first checks that it may be called in the instance's state
 * (the MASK_* bit sets below, after the state machines of FMI 2.0 sections
 * 3.2.3 and 4.2.4), then converts its arguments for the core.
 */
#include <stdlib.h>
#include <math.h>

#include "cosimulation.h"
#include "fmi2Functions.h"

/* ---------------------------------------------------------------------------
 * The FMI 2.0 state machine and what the core needs to know of FMI 2.0
 * ------------------------------------------------------------------------- */

enum {
    StartAndEnd        = 1 << 0,
    Instantiated       = 1 << 1,
    InitializationMode = 1 << 2,
    EventMode          = 1 << 3,
    ContinuousTimeMode = 1 << 4,
    StepComplete       = 1 << 5,
    StepInProgress     = 1 << 6,
    StepFailed         = 1 << 7,
    StepCanceled       = 1 << 8,
    Terminated         = 1 << 9,
    ModelError         = 1 << 10
};

#define ANY_INSTANCE_STATE (Instantiated | InitializationMode | EventMode | ContinuousTimeMode | \
                            StepComplete | StepInProgress | StepFailed | StepCanceled | \
                            Terminated | ModelError)
#define INITIALIZED_STATES (InitializationMode | EventMode | ContinuousTimeMode | StepComplete | \
                            StepFailed | StepCanceled | Terminated | ModelError)

#define MASK_fmi2SetDebugLogging          ANY_INSTANCE_STATE
#define MASK_fmi2FreeInstance             ANY_INSTANCE_STATE
#define MASK_fmi2SetupExperiment          Instantiated
#define MASK_fmi2EnterInitializationMode  Instantiated
#define MASK_fmi2ExitInitializationMode   InitializationMode
#define MASK_fmi2Terminate                (EventMode | ContinuousTimeMode | StepComplete | StepFailed)
#define MASK_fmi2Reset                    ANY_INSTANCE_STATE
#define MASK_fmi2GetReal                  INITIALIZED_STATES
#define MASK_fmi2GetInteger               INITIALIZED_STATES
#define MASK_fmi2GetBoolean               INITIALIZED_STATES
#define MASK_fmi2GetString                INITIALIZED_STATES
#define MASK_fmi2SetReal                  (Instantiated | InitializationMode | EventMode | ContinuousTimeMode | StepComplete)
#define MASK_fmi2SetInteger               MASK_fmi2SetReal
#define MASK_fmi2SetBoolean               MASK_fmi2SetReal
#define MASK_fmi2SetString                MASK_fmi2SetReal
#define MASK_fmi2GetFMUstate              (Instantiated | InitializationMode | EventMode | ContinuousTimeMode | \
                                           StepComplete | StepFailed | StepCanceled | Terminated)
#define MASK_fmi2SetFMUstate              (MASK_fmi2GetFMUstate | ModelError)
#define MASK_fmi2FreeFMUstate             ANY_INSTANCE_STATE
#define MASK_fmi2SerializedFMUstateSize   ANY_INSTANCE_STATE
#define MASK_fmi2SerializeFMUstate        ANY_INSTANCE_STATE
#define MASK_fmi2DeSerializeFMUstate      ANY_INSTANCE_STATE
#define MASK_fmi2GetDirectionalDerivative INITIALIZED_STATES
/* Model Exchange */
#define MASK_fmi2EnterEventMode           (EventMode | ContinuousTimeMode)
#define MASK_fmi2NewDiscreteStates        EventMode
#define MASK_fmi2EnterContinuousTimeMode  EventMode
#define MASK_fmi2CompletedIntegratorStep  ContinuousTimeMode
#define MASK_fmi2SetTime                  (EventMode | ContinuousTimeMode)
#define MASK_fmi2SetContinuousStates      ContinuousTimeMode
#define MASK_fmi2GetEventIndicators       (InitializationMode | EventMode | ContinuousTimeMode | Terminated | ModelError)
#define MASK_fmi2GetContinuousStates      MASK_fmi2GetEventIndicators
#define MASK_fmi2GetDerivatives           (InitializationMode | EventMode | ContinuousTimeMode | Terminated | ModelError)
#define MASK_fmi2GetNominalsOfContinuousStates (Instantiated | EventMode | ContinuousTimeMode | Terminated | ModelError)
/* Co-Simulation */
#define MASK_fmi2SetRealInputDerivatives  (Instantiated | InitializationMode | StepComplete)
#define MASK_fmi2GetRealOutputDerivatives (StepComplete | StepFailed | StepCanceled | Terminated | ModelError)
#define MASK_fmi2DoStep                   StepComplete
#define MASK_fmi2CancelStep               StepInProgress
#define MASK_fmi2GetStatus                (StepComplete | StepInProgress | StepFailed | Terminated)
#define MASK_fmi2GetRealStatus            MASK_fmi2GetStatus
#define MASK_fmi2GetIntegerStatus         MASK_fmi2GetStatus
#define MASK_fmi2GetBooleanStatus         MASK_fmi2GetStatus
#define MASK_fmi2GetStringStatus          MASK_fmi2GetStatus

static const char *const state_names[] = {
    "StartAndEnd", "Instantiated", "InitializationMode", "EventMode", "ContinuousTimeMode", "StepComplete",
    "StepInProgress", "StepFailed", "StepCanceled", "Terminated", "Error",
};

static void deliver(const OdinLogger *logger, const char *instanceName, OdinStatus status, const char *category,
                    char *message) {
    const fmi2CallbackLogger log = (fmi2CallbackLogger)logger->callback;
    log(logger->environment, instanceName ? instanceName : "?", (fmi2Status)status, category, message);
}

static const OdinFMI FMI2 = {
    .state_names = state_names,
    .n_state_bits = (int)(sizeof(state_names) / sizeof(state_names[0])),
    .states = {
        .start_and_end = StartAndEnd,
        .instantiated = Instantiated,
        .initialization_mode = InitializationMode,
        .event_mode = EventMode,
        .continuous_time_mode = ContinuousTimeMode,
        .step = StepComplete,
        .cs_only = StepComplete | StepFailed | StepCanceled,
        .terminated = Terminated,
        .error = ModelError,
        .fmu_state_saved = MASK_fmi2GetFMUstate,
    },
    .variable_type = "Real",
    .other_types_note = "",
    .exit_initialization = "fmi2ExitInitializationMode",
    .recovery = "fmi2SetFMUstate or fmi2Reset",
    .token_argument = "GUID",
    .token_name = "GUID",
    .fmu_state_argument = "FMUstate",
    .fmu_state_magic = 0x4f44494eu, /* "ODIN" */
    .serial_magic = "ODINFMU2",
    .serial_has_type = 0,
    .serial_what = "ODIN FMU state",
    .deliver = deliver,
};

#define BEGIN(F) \
    OdinInstance *comp = (OdinInstance *)c; \
    if (!odin_allowed(comp, MASK_##F, #F)) return fmi2Error

#define BEGIN_TYPED(F, TYPE) \
    BEGIN(F); \
    if (!odin_require_type(comp, (OdinType)(TYPE), #F)) return fmi2Error

#define NOT_NULL(F, ARG) \
    do { \
        if ((ARG) == NULL) { \
            odin_log_null(comp, #F, #ARG); \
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
    return (fmi2Status)odin_set_debug_logging(comp, "fmi2SetDebugLogging", loggingOn, nCategories, categories);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    OdinLogger logger;
    OdinInstance *comp;
    char *resource_dir;
    (void)visible;
    if (functions == NULL) return NULL; /* nowhere to log to */
    logger.callback = (OdinCallback)functions->logger;
    logger.environment = functions->componentEnvironment;
    if (functions->allocateMemory == NULL || functions->freeMemory == NULL) {
        odin_log_to(&FMI2, &logger, instanceName, "fmi2Instantiate: callbacks allocateMemory and freeMemory must "
                    "not be NULL");
        return NULL;
    }
    if (!odin_check_instance_name(&FMI2, &logger, "fmi2Instantiate", instanceName)) return NULL;
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) {
        odin_log_to(&FMI2, &logger, instanceName, "fmi2Instantiate: fmuType = %d is neither fmi2ModelExchange (0) "
                    "nor fmi2CoSimulation (1)", (int)fmuType);
        return NULL;
    }
    if (!odin_check_token(&FMI2, &logger, "fmi2Instantiate", instanceName, fmuGUID)) return NULL;
    resource_dir = odin_path_from_uri(fmuResourceLocation);
    comp = odin_new_instance(&FMI2, &logger, functions->allocateMemory, functions->freeMemory, "fmi2Instantiate",
                             instanceName, (OdinType)fmuType, loggingOn, resource_dir);
    free(resource_dir);
    return comp;
}

void fmi2FreeInstance(fmi2Component c) {
    OdinInstance *comp = (OdinInstance *)c;
    if (!odin_allowed(comp, MASK_fmi2FreeInstance, "fmi2FreeInstance")) return;
    odin_free_instance(comp, "fmi2FreeInstance");
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN(fmi2SetupExperiment);
    (void)toleranceDefined;
    (void)tolerance;
    return (fmi2Status)odin_setup_experiment(comp, "fmi2SetupExperiment", startTime, stopTimeDefined, stopTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    BEGIN(fmi2EnterInitializationMode);
    odin_log_calls(comp, "fmi2EnterInitializationMode");
    comp->state = InitializationMode;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    BEGIN(fmi2ExitInitializationMode);
    return (fmi2Status)odin_exit_initialization(comp, "fmi2ExitInitializationMode");
}

fmi2Status fmi2Terminate(fmi2Component c) {
    BEGIN(fmi2Terminate);
    odin_terminate(comp, "fmi2Terminate");
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    BEGIN(fmi2Reset);
    odin_reset(comp, "fmi2Reset");
    return fmi2OK;
}

/* ---------------------------------------------------------------------------
 * Getting and setting values
 * ------------------------------------------------------------------------- */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    BEGIN(fmi2GetReal);
    if (nvr == 0) return fmi2OK;
    NOT_NULL(fmi2GetReal, vr);
    NOT_NULL(fmi2GetReal, value);
    return (fmi2Status)odin_get_values(comp, "fmi2GetReal", vr, nvr, value);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    BEGIN(fmi2SetReal);
    if (nvr == 0) return fmi2OK;
    NOT_NULL(fmi2SetReal, vr);
    NOT_NULL(fmi2SetReal, value);
    return (fmi2Status)odin_set_values(comp, "fmi2SetReal", vr, nvr, value);
}

/* the variable types this FMU has none of */
#define NO_VARIABLES(F, TYPE, VALUE_TYPE) \
    fmi2Status F(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, VALUE_TYPE value[]) { \
        BEGIN(F); \
        (void)value; \
        return (fmi2Status)odin_no_variables(comp, #F, TYPE, vr, nvr); \
    }

NO_VARIABLES(fmi2GetInteger, "Integer", fmi2Integer)
NO_VARIABLES(fmi2GetBoolean, "Boolean", fmi2Boolean)
NO_VARIABLES(fmi2GetString, "String", fmi2String)
NO_VARIABLES(fmi2SetInteger, "Integer", const fmi2Integer)
NO_VARIABLES(fmi2SetBoolean, "Boolean", const fmi2Boolean)
NO_VARIABLES(fmi2SetString, "String", const fmi2String)

/* ---------------------------------------------------------------------------
 * Directional derivatives
 * ------------------------------------------------------------------------- */

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    const char *const function = "fmi2GetDirectionalDerivative";
    size_t i;
    BEGIN(fmi2GetDirectionalDerivative);
    if (nUnknown == 0) return fmi2OK;
    NOT_NULL(fmi2GetDirectionalDerivative, vUnknown_ref);
    NOT_NULL(fmi2GetDirectionalDerivative, dvUnknown);
    if (nKnown > 0) {
        NOT_NULL(fmi2GetDirectionalDerivative, vKnown_ref);
        NOT_NULL(fmi2GetDirectionalDerivative, dvKnown);
    }
    for (i = 0; i < nKnown; i++) {
        const fmi2ValueReference r = vKnown_ref[i];
        if (!odin_check_vr(comp, function, r)) return fmi2Error;
        if (!isfinite(dvKnown[i])) {
            odin_log_error(comp, "%s: seed dvKnown[%u] of \"%s\" (vr=%u) = %.17g is not finite", function, (unsigned)i,
                           odin_variable_names[r], (unsigned)r, dvKnown[i]);
            return fmi2Error;
        }
        if (!odin_check_known_kind(comp, function, r)) return fmi2Error;
    }
    for (i = 0; i < nUnknown; i++) {
        const fmi2ValueReference r = vUnknown_ref[i];
        if (!odin_check_vr(comp, function, r) || !odin_check_unknown_kind(comp, function, r)) {
            return fmi2Error;
        }
    }
    odin_directional_derivative(comp, vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown);
    return fmi2OK;
}

/* ---------------------------------------------------------------------------
 * FMU state
 * ------------------------------------------------------------------------- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    BEGIN(fmi2GetFMUstate);
    return (fmi2Status)odin_get_fmu_state(comp, "fmi2GetFMUstate", FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    BEGIN(fmi2SetFMUstate);
    return (fmi2Status)odin_set_fmu_state(comp, "fmi2SetFMUstate", FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    BEGIN(fmi2FreeFMUstate);
    return (fmi2Status)odin_free_fmu_state(comp, "fmi2FreeFMUstate", FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    BEGIN(fmi2SerializedFMUstateSize);
    return (fmi2Status)odin_serialized_fmu_state_size(comp, "fmi2SerializedFMUstateSize", FMUstate, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    BEGIN(fmi2SerializeFMUstate);
    return (fmi2Status)odin_serialize_fmu_state(comp, "fmi2SerializeFMUstate", FMUstate,
                                                (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    BEGIN(fmi2DeSerializeFMUstate);
    return (fmi2Status)odin_deserialize_fmu_state(comp, "fmi2DeSerializeFMUstate",
                                                  (const unsigned char *)serializedState, size, FMUstate);
}

/* ---------------------------------------------------------------------------
 * Model Exchange
 * ------------------------------------------------------------------------- */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    BEGIN_TYPED(fmi2EnterEventMode, fmi2ModelExchange);
    comp->state = EventMode;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    BEGIN_TYPED(fmi2NewDiscreteStates, fmi2ModelExchange);
    NOT_NULL(fmi2NewDiscreteStates, eventInfo);
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = fmi2False;
    eventInfo->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    BEGIN_TYPED(fmi2EnterContinuousTimeMode, fmi2ModelExchange);
    comp->state = ContinuousTimeMode;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    BEGIN_TYPED(fmi2CompletedIntegratorStep, fmi2ModelExchange);
    (void)noSetFMUStatePriorToCurrentPoint;
    NOT_NULL(fmi2CompletedIntegratorStep, enterEventMode);
    NOT_NULL(fmi2CompletedIntegratorStep, terminateSimulation);
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    BEGIN_TYPED(fmi2SetTime, fmi2ModelExchange);
    return (fmi2Status)odin_set_time(comp, "fmi2SetTime", time);
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    BEGIN_TYPED(fmi2SetContinuousStates, fmi2ModelExchange);
    return (fmi2Status)odin_set_states(comp, "fmi2SetContinuousStates", "nx", nx, "x", x);
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    BEGIN_TYPED(fmi2GetDerivatives, fmi2ModelExchange);
    return (fmi2Status)odin_get_derivatives(comp, "fmi2GetDerivatives", "nx", nx, "derivatives", derivatives);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    BEGIN_TYPED(fmi2GetEventIndicators, fmi2ModelExchange);
    (void)eventIndicators;
    return (fmi2Status)odin_check_event_indicators(comp, "fmi2GetEventIndicators", "ni", ni);
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    BEGIN_TYPED(fmi2GetContinuousStates, fmi2ModelExchange);
    return (fmi2Status)odin_get_states(comp, "fmi2GetContinuousStates", "nx", nx, "x", x);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    BEGIN_TYPED(fmi2GetNominalsOfContinuousStates, fmi2ModelExchange);
    return (fmi2Status)odin_get_nominals(comp, "fmi2GetNominalsOfContinuousStates", "nx", nx, "x_nominal",
                                         x_nominal);
}

/* ---------------------------------------------------------------------------
 * Co-Simulation
 * ------------------------------------------------------------------------- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    BEGIN_TYPED(fmi2SetRealInputDerivatives, fmi2CoSimulation);
    (void)vr;
    (void)order;
    (void)value;
    if (nvr == 0) return fmi2OK;
    odin_log_error(comp, "fmi2SetRealInputDerivatives: canInterpolateInputs is false; inputs are held constant "
                   "over a communication step");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    BEGIN_TYPED(fmi2GetRealOutputDerivatives, fmi2CoSimulation);
    (void)vr;
    (void)order;
    (void)value;
    if (nvr == 0) return fmi2OK;
    odin_log_error(comp, "fmi2GetRealOutputDerivatives: maxOutputDerivativeOrder is 0; read der(...) with fmi2GetReal");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    BEGIN_TYPED(fmi2DoStep, fmi2CoSimulation);
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)odin_do_step(comp, "fmi2DoStep", currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    BEGIN_TYPED(fmi2CancelStep, fmi2CoSimulation);
    return fmi2OK; /* unreachable: fmi2DoStep never returns fmi2Pending */
}

static fmi2Status unsupported_status(OdinInstance *comp, const char *function, fmi2StatusKind s) {
    odin_log_discard(comp, "%s: status kind %d is not provided by this FMU (fmi2DoStep never returns fmi2Pending)",
                     function, (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    BEGIN_TYPED(fmi2GetStatus, fmi2CoSimulation);
    (void)value;
    return unsupported_status(comp, "fmi2GetStatus", s);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    BEGIN_TYPED(fmi2GetRealStatus, fmi2CoSimulation);
    NOT_NULL(fmi2GetRealStatus, value);
    if (s != fmi2LastSuccessfulTime) return unsupported_status(comp, "fmi2GetRealStatus", s);
    *value = comp->data.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    BEGIN_TYPED(fmi2GetIntegerStatus, fmi2CoSimulation);
    (void)value;
    return unsupported_status(comp, "fmi2GetIntegerStatus", s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    BEGIN_TYPED(fmi2GetBooleanStatus, fmi2CoSimulation);
    NOT_NULL(fmi2GetBooleanStatus, value);
    if (s != fmi2Terminated) return unsupported_status(comp, "fmi2GetBooleanStatus", s);
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    BEGIN_TYPED(fmi2GetStringStatus, fmi2CoSimulation);
    (void)value;
    return unsupported_status(comp, "fmi2GetStringStatus", s);
}
