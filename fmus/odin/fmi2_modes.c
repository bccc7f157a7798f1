/*
 * fmi2_modes.c -- the Model Exchange and Co-Simulation specific FMI 2.0 functions of the ODIN plant.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmi2_glue.h"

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
    if (!isfinite(time)) {
        odin_log_error(comp, "fmi2SetTime: time = %.17g is not finite", time);
        return fmi2Error;
    }
    comp->data.time = time;
    return fmi2OK;
}

static int check_nx(ModelInstance *comp, const char *function, const char *arg, size_t n, size_t expected) {
    if (n == expected) return 1;
    odin_log_error(comp, "%s: %s = %u, but this FMU has %u", function, arg, (unsigned)n, (unsigned)expected);
    return 0;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    int bad;
    BEGIN_TYPED(fmi2SetContinuousStates, fmi2ModelExchange);
    if (!check_nx(comp, "fmi2SetContinuousStates", "nx", nx, ODIN_N_STATES)) return fmi2Error;
    NOT_NULL(fmi2SetContinuousStates, x);
    bad = odin_first_nonfinite(x, ODIN_N_STATES);
    if (bad >= 0) {
        odin_log_error(comp, "fmi2SetContinuousStates: state \"%s\" (vr=%d) = %.17g is not finite",
                  odin_variable_names[ODIN_VR_STATES + bad], ODIN_VR_STATES + bad, x[bad]);
        return fmi2Error;
    }
    memcpy(comp->data.x, x, sizeof(comp->data.x));
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    double xdot[ODIN_N_STATES];
    int bad;
    BEGIN_TYPED(fmi2GetDerivatives, fmi2ModelExchange);
    if (!check_nx(comp, "fmi2GetDerivatives", "nx", nx, ODIN_N_STATES)) return fmi2Error;
    NOT_NULL(fmi2GetDerivatives, derivatives);
    odin_derivatives(&comp->data, comp->data.x, xdot);
    bad = odin_first_nonfinite(xdot, ODIN_N_STATES);
    if (bad >= 0) return odin_computation_failed(comp, "fmi2GetDerivatives", ODIN_VR_DERIVATIVES + bad, xdot[bad]);
    memcpy(derivatives, xdot, sizeof(xdot));
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    BEGIN_TYPED(fmi2GetEventIndicators, fmi2ModelExchange);
    (void)eventIndicators;
    if (!check_nx(comp, "fmi2GetEventIndicators", "ni", ni, ODIN_N_EVENT_INDICATORS)) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    BEGIN_TYPED(fmi2GetContinuousStates, fmi2ModelExchange);
    if (!check_nx(comp, "fmi2GetContinuousStates", "nx", nx, ODIN_N_STATES)) return fmi2Error;
    NOT_NULL(fmi2GetContinuousStates, x);
    memcpy(x, comp->data.x, sizeof(comp->data.x));
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    size_t i;
    BEGIN_TYPED(fmi2GetNominalsOfContinuousStates, fmi2ModelExchange);
    if (!check_nx(comp, "fmi2GetNominalsOfContinuousStates", "nx", nx, ODIN_N_STATES)) return fmi2Error;
    NOT_NULL(fmi2GetNominalsOfContinuousStates, x_nominal);
    for (i = 0; i < ODIN_N_STATES; i++) x_nominal[i] = 1.0;
    return fmi2OK;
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
    double x_before[ODIN_N_STATES];
    double t_before, tol, t_end;
    int bad;
    BEGIN_TYPED(fmi2DoStep, fmi2CoSimulation);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!(isfinite(communicationStepSize) && communicationStepSize > 0.0)) {
        odin_log_error(comp, "fmi2DoStep: communicationStepSize = %.17g must be finite and > 0", communicationStepSize);
        return fmi2Error;
    }
    tol = 1e-9 * (1.0 + fabs(comp->data.time));
    if (!(fabs(currentCommunicationPoint - comp->data.time) <= tol)) {
        odin_log_error(comp, "fmi2DoStep: currentCommunicationPoint = %.17g does not match the FMU time %.17g",
                  currentCommunicationPoint, comp->data.time);
        return fmi2Error;
    }
    t_end = currentCommunicationPoint + communicationStepSize;
    if (comp->data.stop_time_defined && t_end > comp->data.stop_time + 1e-9 * (1.0 + fabs(comp->data.stop_time))) {
        odin_log_error(comp, "fmi2DoStep: the step to t = %.17g passes stopTime = %.17g", t_end, comp->data.stop_time);
        return fmi2Error;
    }
    if (communicationStepSize / comp->data.rk4_step > ODIN_MAX_SUBSTEPS) {
        odin_log_error(comp, "fmi2DoStep: communicationStepSize = %.17g would take more than %.0f RK4 sub-steps of "
                  "rk4_step = %.17g", communicationStepSize, ODIN_MAX_SUBSTEPS, comp->data.rk4_step);
        return fmi2Error;
    }
    odin_log_calls(comp, "fmi2DoStep: t = %.17g, h = %.17g", currentCommunicationPoint, communicationStepSize);
    memcpy(x_before, comp->data.x, sizeof(x_before));
    t_before = comp->data.time;
    odin_integrate(&comp->data, currentCommunicationPoint, communicationStepSize);
    bad = odin_first_nonfinite(comp->data.x, ODIN_N_STATES);
    if (bad >= 0) {
        const double value = comp->data.x[bad];
        memcpy(comp->data.x, x_before, sizeof(x_before));
        comp->data.time = t_before;
        return odin_computation_failed(comp, "fmi2DoStep", ODIN_VR_STATES + bad, value);
    }
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    BEGIN_TYPED(fmi2CancelStep, fmi2CoSimulation);
    return fmi2OK; /* unreachable: fmi2DoStep never returns fmi2Pending */
}

static fmi2Status unsupported_status(ModelInstance *comp, const char *function, fmi2StatusKind s) {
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
