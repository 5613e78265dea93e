/* FMI 2.0 Model Exchange and Co-Simulation interface of a hydroflex model (over hf_core).
 *
 * Every function checks its instance state against the FMI 2.0 state machine and its arguments;
 * misuse returns fmi2Error with a logger message and leaves the instance unchanged. Failures of
 * the model evaluation itself (Newton for z, NaN) move the instance to the Error state.
 * SPDX-License-Identifier: MIT
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "hf_core.h"

typedef enum {
    Instantiated = 1 << 0, InitializationMode = 1 << 1, EventMode = 1 << 2, ContinuousTimeMode = 1 << 3,
    StepComplete = 1 << 4, StepFailed = 1 << 5, Terminated = 1 << 6, Error = 1 << 7
} State;

#define ANY_STATE (Instantiated | InitializationMode | EventMode | ContinuousTimeMode | StepComplete | StepFailed | \
                   Terminated | Error)
#define INITIALIZED (InitializationMode | EventMode | ContinuousTimeMode | StepComplete | StepFailed | Terminated | Error)
#define ME_EVAL (InitializationMode | EventMode | ContinuousTimeMode | Terminated | Error)
#define SETTABLE (Instantiated | InitializationMode | EventMode | ContinuousTimeMode | StepComplete)

#define MODE(in) ((int)(in)->dyn[HF_D_MODE])
#define SET_MODE(in, s) ((in)->dyn[HF_D_MODE] = (s))

static const char* state_name(int s) {
    switch (s) {
        case Instantiated: return "Instantiated";
        case InitializationMode: return "InitializationMode";
        case EventMode: return "EventMode";
        case ContinuousTimeMode: return "ContinuousTimeMode";
        case StepComplete: return "StepComplete";
        case StepFailed: return "StepFailed";
        case Terminated: return "Terminated";
        default: return "Error";
    }
}

/* the FMI 2.0 logger is printf-like: pass the formatted message with '%' escaped */
static void emit(const fmi2CallbackFunctions* cb, const char* instance, int status, const char* category,
                 const char* message) {
    char buf[2048];
    size_t k = 0;
    for (const char* c = message; *c && k < sizeof(buf) - 2; c++) {
        if (*c == '%') buf[k++] = '%';
        buf[k++] = *c;
    }
    buf[k] = 0;
    cb->logger(cb->componentEnvironment, instance, (fmi2Status)status, category, buf);
}

static void logger(HFInstance* in, int status, const char* category, const char* message) {
    const fmi2CallbackFunctions* cb = in->env;
    if (cb->logger) emit(cb, in->name, status, category, message);
}

/* a NULL, freed or foreign instance is refused without a message: it has no logger to call */
static int allowed(HFInstance* in, int mask, const char* function) {
    if (!hf_live(in)) return 0;
    if (MODE(in) & mask) return 1;
    hf_log(in, HF_ERROR, "logStatusError", "%s: not allowed in state %s", function, state_name(MODE(in)));
    return 0;
}

#define BEGIN(mask) HFInstance* in = (HFInstance*)c; if (!allowed(in, (mask), __func__)) return fmi2Error
#define NOT_NULL(p) if (!(p)) { hf_log(in, HF_ERROR, "logStatusError", "%s: argument " #p " is NULL", __func__); \
                                return fmi2Error; }

/* computational failure: the instance can only be reset, restored or freed */
static fmi2Status check(HFInstance* in, int status) {
    if (status >= HF_ERROR) SET_MODE(in, Error);
    return (fmi2Status)status;
}

/* ------------------------------------------------------------------------------------ common */

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    static const char* known[] = {"logEvents", "logStatusWarning", "logStatusDiscard", "logStatusError",
                                  "logStatusFatal", "logAll"};
    BEGIN(ANY_STATE);
    if (nCategories > 0) NOT_NULL(categories);
    for (size_t i = 0; i < nCategories; i++) {
        int ok = 0;
        for (size_t k = 0; k < sizeof(known) / sizeof(known[0]); k++) ok |= categories[i] && !strcmp(categories[i], known[k]);
        if (!ok) {
            hf_log(in, HF_ERROR, "logStatusError", "fmi2SetDebugLogging: unknown log category %s",
                   categories[i] ? categories[i] : "(NULL)");
            return fmi2Error;
        }
    }
    in->logging = loggingOn;
    return fmi2OK;
}

static void fail(const fmi2CallbackFunctions* cb, const char* name, const char* fmt, ...) {
    char msg[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof(msg), fmt, ap);
    va_end(ap);
    if (cb->logger) emit(cb, name ? name : "", fmi2Error, "logStatusError", msg);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation; (void)visible;
    if (!functions) return NULL;
    if (!instanceName || !*instanceName) {
        fail(functions, instanceName, "fmi2Instantiate: instanceName must be a non-empty string");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, hf_model.token)) {
        fail(functions, instanceName, "fmi2Instantiate: GUID %s does not match %s", fmuGUID ? fmuGUID : "(NULL)",
             hf_model.token);
        return NULL;
    }
    if ((fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) ||
        (fmuType == fmi2ModelExchange && !hf_model.has_me) || (fmuType == fmi2CoSimulation && !hf_model.has_cs)) {
        fail(functions, instanceName, "fmi2Instantiate: this FMU does not provide fmuType %d", (int)fmuType);
        return NULL;
    }
    fmi2CallbackFunctions* cb = malloc(sizeof(*cb));
    HFInstance* in = cb ? hf_new(&hf_model, instanceName, fmuType == fmi2CoSimulation ? HF_CS : HF_ME, loggingOn,
                                 logger, cb) : NULL;
    if (!in) {
        free(cb);
        fail(functions, instanceName, "fmi2Instantiate: out of memory");
        return NULL;
    }
    *cb = *functions;
    in->modes = ANY_STATE;
    SET_MODE(in, Instantiated);
    return in;
}

void fmi2FreeInstance(fmi2Component c) {
    HFInstance* in = (HFInstance*)c;
    if (!hf_live(in)) return;  /* NULL, or freed already: nothing to free (and no logger to tell) */
    free(in->env);
    hf_free(in);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN(Instantiated);
    if (toleranceDefined && !(tolerance > 0 && tolerance < 1)) {
        hf_log(in, HF_ERROR, "logStatusError", "fmi2SetupExperiment: tolerance %g must be in (0, 1)", tolerance);
        return fmi2Error;
    }
    if (!isfinite(startTime) || (stopTimeDefined && !(stopTime >= startTime))) {
        hf_log(in, HF_ERROR, "logStatusError", "fmi2SetupExperiment: invalid startTime %g / stopTime %g", startTime,
               stopTime);
        return fmi2Error;
    }
    if (toleranceDefined) in->dyn[HF_D_TOL] = tolerance;
    in->dyn[HF_D_STOPDEF] = stopTimeDefined != 0;
    in->dyn[HF_D_STOP] = stopTimeDefined ? stopTime : INFINITY;
    hf_set_start_time(in, startTime);  /* also the first sample instant */
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    BEGIN(Instantiated);
    SET_MODE(in, InitializationMode);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    BEGIN(InitializationMode);
    /* the initial point for the parameters and inputs set now (the model's steady state or start) */
    if (hf_initialize(in) != HF_OK || hf_update(in) != HF_OK) return check(in, HF_ERROR);
    SET_MODE(in, in->kind == HF_CS ? StepComplete : EventMode);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    BEGIN(EventMode | ContinuousTimeMode | StepComplete | StepFailed);
    SET_MODE(in, Terminated);
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    BEGIN(ANY_STATE);
    hf_reset(in);
    SET_MODE(in, Instantiated);
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------ values */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    BEGIN(INITIALIZED);
    if (nvr == 0) return fmi2OK;
    NOT_NULL(vr);
    NOT_NULL(value);
    return (fmi2Status)hf_get(in, vr, nvr, value);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    BEGIN(SETTABLE);
    if (nvr == 0) return fmi2OK;
    NOT_NULL(vr);
    NOT_NULL(value);
    int mode = MODE(in);
    int mask = mode & (Instantiated | InitializationMode) ? HF_X | HF_Z | HF_U | HF_P | HF_XD
             : mode == ContinuousTimeMode ? HF_U : HF_U | HF_P;
    char where[64];
    snprintf(where, sizeof(where), "in state %s", state_name(mode));
    return (fmi2Status)hf_set(in, vr, nvr, value, mask, where);
}

/* the model has Real variables only */
static fmi2Status no_variables(HFInstance* in, const fmi2ValueReference vr[], size_t nvr, const void* value,
                               const char* function, const char* type) {
    if (nvr == 0) return fmi2OK;
    NOT_NULL(vr);
    NOT_NULL(value);
    hf_log(in, HF_ERROR, "logStatusError", "%s: invalid value reference %u (the model has no %s variables)",
           function, vr[0], type);
    return fmi2Error;
}

#define NO_VARIABLES(NAME, T, CT, MASK) \
    fmi2Status NAME(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, CT value[]) { \
        BEGIN(MASK); \
        return no_variables(in, vr, nvr, value, __func__, T); \
    }
NO_VARIABLES(fmi2GetInteger, "Integer", fmi2Integer, INITIALIZED)
NO_VARIABLES(fmi2GetBoolean, "Boolean", fmi2Boolean, INITIALIZED)
NO_VARIABLES(fmi2GetString, "String", fmi2String, INITIALIZED)
NO_VARIABLES(fmi2SetInteger, "Integer", const fmi2Integer, SETTABLE)
NO_VARIABLES(fmi2SetBoolean, "Boolean", const fmi2Boolean, SETTABLE)
NO_VARIABLES(fmi2SetString, "String", const fmi2String, SETTABLE)

/* ------------------------------------------------------------------------------------ FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* FMUstate) {
    BEGIN(ANY_STATE);
    NOT_NULL(FMUstate);
    void* s = hf_state_get(in, *FMUstate);
    if (!s) return fmi2Error;
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    BEGIN(ANY_STATE);
    NOT_NULL(FMUstate);
    return (fmi2Status)hf_state_set(in, FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* FMUstate) {
    BEGIN(ANY_STATE);
    NOT_NULL(FMUstate);
    if (hf_state_free(in, *FMUstate) != HF_OK) return fmi2Error;
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t* size) {
    BEGIN(ANY_STATE);
    NOT_NULL(FMUstate);
    NOT_NULL(size);
    if (hf_state_check(in, FMUstate, __func__) != HF_OK) return fmi2Error;
    *size = hf_state_size(in);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    BEGIN(ANY_STATE);
    NOT_NULL(serializedState);
    return (fmi2Status)hf_state_serialize(in, FMUstate, (unsigned char*)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate* FMUstate) {
    BEGIN(ANY_STATE);
    NOT_NULL(FMUstate);
    void* s = hf_state_deserialize(in, (const unsigned char*)serializedState, size);
    if (!s) return fmi2Error;
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    BEGIN(INITIALIZED);
    if (nUnknown == 0) return fmi2OK;
    NOT_NULL(vUnknown_ref);
    NOT_NULL(dvUnknown);
    if (nKnown > 0) {
        NOT_NULL(vKnown_ref);
        NOT_NULL(dvKnown);
    }
    return (fmi2Status)hf_directional(in, vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown);
}

/* ------------------------------------------------------------------------------------ Model Exchange */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    BEGIN(EventMode | ContinuousTimeMode);
    SET_MODE(in, EventMode);
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo* info) {
    BEGIN(EventMode);
    NOT_NULL(info);
    /* the only events are the samples of the sampled part (time events): take the one due now */
    int status = hf_update(in);
    if (status == HF_OK) status = hf_tick(in);
    info->newDiscreteStatesNeeded = status == HF_OK && hf_tick_due(in);
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = in->m->Ts > 0;
    info->nextEventTime = in->m->Ts > 0 ? hf_next_tick(in) : 0;
    return check(in, status);
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    BEGIN(EventMode);
    SET_MODE(in, ContinuousTimeMode);
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean* enterEventMode, fmi2Boolean* terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    BEGIN(ContinuousTimeMode);
    NOT_NULL(enterEventMode);
    NOT_NULL(terminateSimulation);
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    BEGIN(EventMode | ContinuousTimeMode);
    return (fmi2Status)hf_set_time(in, time);
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    BEGIN(ContinuousTimeMode);
    if (nx > 0) NOT_NULL(x);
    return (fmi2Status)hf_set_states(in, x, nx);
}

static fmi2Status check_n(HFInstance* in, size_t n, size_t expected, const char* function) {
    if (n == expected) return fmi2OK;
    hf_log(in, HF_ERROR, "logStatusError", "%s: expected %zu values, got %zu", function, expected, n);
    return fmi2Error;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    BEGIN(ME_EVAL);
    if (check_n(in, nx, in->m->nx, __func__)) return fmi2Error;
    if (nx == 0) return fmi2OK;
    NOT_NULL(derivatives);
    if (hf_update(in) != HF_OK) return check(in, HF_ERROR);
    memcpy(derivatives, in->dx, nx * sizeof(double));
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    (void)eventIndicators;
    BEGIN(ME_EVAL);
    return check_n(in, ni, 0, __func__);
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    BEGIN(ME_EVAL);
    if (check_n(in, nx, in->m->nx, __func__)) return fmi2Error;
    if (nx == 0) return fmi2OK;
    NOT_NULL(x);
    memcpy(x, in->x, nx * sizeof(double));
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    BEGIN(ME_EVAL | Instantiated);
    if (check_n(in, nx, in->m->nx, __func__)) return fmi2Error;
    if (nx == 0) return fmi2OK;
    NOT_NULL(x_nominal);
    memcpy(x_nominal, in->m->nominal + 1, nx * sizeof(double));
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------ Co-Simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    BEGIN(Instantiated | InitializationMode | StepComplete);
    if (nvr == 0) return fmi2OK;
    hf_log(in, HF_ERROR, "logStatusError", "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs=false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    BEGIN(StepComplete | StepFailed | Terminated | Error);
    if (nvr == 0) return fmi2OK;
    hf_log(in, HF_ERROR, "logStatusError", "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder=0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint) {
    (void)noSetFMUStatePriorToCurrentCommunicationPoint;
    BEGIN(StepComplete);
    double t = in->dyn[HF_D_T], h = communicationStepSize, tc = currentCommunicationPoint, last;
    if (!(h > 0) || !isfinite(h)) {
        hf_log(in, HF_ERROR, "logStatusError", "fmi2DoStep: communicationStepSize %g must be positive", h);
        return fmi2Error;
    }
    if (!(fabs(tc - t) <= 1e-9 * fmax(1.0, fabs(t)))) {
        hf_log(in, HF_ERROR, "logStatusError", "fmi2DoStep: currentCommunicationPoint %.17g is not the FMU time %.17g",
               tc, t);
        return fmi2Error;
    }
    double stop = in->dyn[HF_D_STOP];
    if (in->dyn[HF_D_STOPDEF] && tc + h > stop + 1e-9 * fmax(1.0, fabs(stop))) {
        hf_log(in, HF_ERROR, "logStatusError", "fmi2DoStep: step to %g goes beyond stopTime %g", tc + h, stop);
        return fmi2Error;
    }
    int status = hf_do_step(in, tc, h, &last);
    SET_MODE(in, status == HF_OK ? StepComplete : status == HF_DISCARD ? StepFailed : Error);
    return (fmi2Status)status;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    BEGIN(ANY_STATE);
    hf_log(in, HF_ERROR, "logStatusError", "fmi2CancelStep: fmi2DoStep is synchronous, there is no step to cancel");
    return fmi2Error;
}

static fmi2Status no_status(HFInstance* in, int kind, const char* function) {
    hf_log(in, HF_ERROR, "logStatusError", "%s: status kind %d is not available", function, kind);
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status* value) {
    (void)value;
    BEGIN(StepComplete | StepFailed | Terminated);
    return no_status(in, s, __func__);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* value) {
    BEGIN(StepComplete | StepFailed | Terminated);
    NOT_NULL(value);
    if (s != fmi2LastSuccessfulTime) return no_status(in, s, __func__);
    *value = in->dyn[HF_D_T];
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer* value) {
    (void)value;
    BEGIN(StepComplete | StepFailed | Terminated);
    return no_status(in, s, __func__);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean* value) {
    BEGIN(StepComplete | StepFailed | Terminated);
    NOT_NULL(value);
    if (s != fmi2Terminated) return no_status(in, s, __func__);
    *value = fmi2False;  /* the FMU never asks to terminate */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String* value) {
    (void)value;
    BEGIN(StepComplete | StepFailed | Terminated);
    return no_status(in, s, __func__);
}
