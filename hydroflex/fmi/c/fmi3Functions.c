/* FMI 3.0 Model Exchange and Co-Simulation interface of a hydroflex model (over hf_core).
 *
 * Every function checks its instance state against the FMI 3.0 state machine and its arguments;
 * misuse returns fmi3Error with a log message and leaves the instance unchanged. Failures of the
 * model evaluation itself (Newton for z, NaN) move the instance to Terminated, as the standard
 * asks after fmi3Error. The only events are the samples of a sampled part (time events at
 * t_start + k*Ts): Model Exchange takes them in fmi3UpdateDiscreteStates, Co-Simulation inside
 * fmi3DoStep (so eventHandlingNeeded is never set; with eventModeUsed the Event Mode lets the
 * importer change tunable parameters, and fmi3UpdateDiscreteStates takes a sample due then).
 * SPDX-License-Identifier: MIT
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "hf_core.h"

typedef enum {
    Instantiated = 1 << 0, InitializationMode = 1 << 1, EventMode = 1 << 2, ContinuousTimeMode = 1 << 3,
    StepMode = 1 << 4, StepDiscarded = 1 << 5, Terminated = 1 << 6
} State;

#define ANY_STATE (Instantiated | InitializationMode | EventMode | ContinuousTimeMode | StepMode | StepDiscarded | \
                   Terminated)
#define GETTABLE (InitializationMode | EventMode | ContinuousTimeMode | StepMode | StepDiscarded | Terminated)
#define SETTABLE (Instantiated | InitializationMode | EventMode | ContinuousTimeMode | StepMode)
#define ME_EVAL (InitializationMode | EventMode | ContinuousTimeMode | Terminated)

#define MODE(in) ((int)(in)->dyn[HF_D_MODE])
#define SET_MODE(in, s) ((in)->dyn[HF_D_MODE] = (s))

typedef struct {
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log;
    int event_mode_used;
} Env;

static const char* state_name(int s) {
    switch (s) {
        case Instantiated: return "Instantiated";
        case InitializationMode: return "InitializationMode";
        case EventMode: return "EventMode";
        case ContinuousTimeMode: return "ContinuousTimeMode";
        case StepMode: return "StepMode";
        case StepDiscarded: return "StepDiscarded";
        default: return "Terminated";
    }
}

static void logger(HFInstance* in, int status, const char* category, const char* message) {
    const Env* env = in->env;
    if (env->log) env->log(env->environment, (fmi3Status)status, category, message);
}

/* a NULL, freed or foreign instance is refused without a message: it has no logger to call */
static int allowed(HFInstance* in, int mask, const char* function) {
    if (!hf_live(in)) return 0;
    if (MODE(in) & mask) return 1;
    hf_log(in, HF_ERROR, "logStatusError", "%s: not allowed in state %s", function, state_name(MODE(in)));
    return 0;
}

#define BEGIN(mask) HFInstance* in = (HFInstance*)instance; if (!allowed(in, (mask), __func__)) return fmi3Error
#define NOT_NULL(p) if (!(p)) { hf_log(in, HF_ERROR, "logStatusError", "%s: argument " #p " is NULL", __func__); \
                                return fmi3Error; }
#define ERROR(...) do { hf_log(in, HF_ERROR, "logStatusError", __VA_ARGS__); return fmi3Error; } while (0)

/* computational failure: the instance can only be reset, restored or freed */
static fmi3Status check(HFInstance* in, int status) {
    if (status >= HF_ERROR) SET_MODE(in, Terminated);
    return (fmi3Status)status;
}

/* ------------------------------------------------------------------------------------ common */

const char* fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    static const char* known[] = {"logEvents", "logStatusWarning", "logStatusDiscard", "logStatusError",
                                  "logStatusFatal"};
    BEGIN(ANY_STATE);
    if (nCategories > 0) NOT_NULL(categories);
    for (size_t i = 0; i < nCategories; i++) {
        int ok = 0;
        for (size_t k = 0; k < sizeof(known) / sizeof(known[0]); k++) ok |= categories[i] && !strcmp(categories[i], known[k]);
        if (!ok) ERROR("fmi3SetDebugLogging: unknown log category %s", categories[i] ? categories[i] : "(NULL)");
    }
    in->logging = loggingOn;
    return fmi3OK;
}

static fmi3Instance instantiate(fmi3String instanceName, fmi3String token, int kind, fmi3Boolean loggingOn,
                                fmi3InstanceEnvironment environment, fmi3LogMessageCallback logMessage,
                                int event_mode_used) {
    const char* problem = NULL;
    if (!instanceName || !*instanceName) problem = "instanceName must be a non-empty string";
    else if (!token || strcmp(token, hf_model.token)) problem = "instantiationToken does not match the modelDescription";
    else if (kind == HF_ME ? !hf_model.has_me : !hf_model.has_cs) problem = "this interface type is not provided";
    Env* env = problem ? NULL : malloc(sizeof(Env));
    HFInstance* in = env ? hf_new(&hf_model, instanceName, (HFKind)kind, loggingOn, logger, env) : NULL;
    if (!in) {
        free(env);
        if (logMessage) logMessage(environment, fmi3Error, "logStatusError", problem ? problem : "out of memory");
        return NULL;
    }
    env->environment = environment;
    env->log = logMessage;
    env->event_mode_used = event_mode_used;
    in->modes = ANY_STATE;
    SET_MODE(in, Instantiated);
    return in;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath; (void)visible;
    return instantiate(instanceName, instantiationToken, HF_ME, loggingOn, instanceEnvironment, logMessage, 1);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    /* no early return and no intermediate update: doStep always completes or discards */
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    return instantiate(instanceName, instantiationToken, HF_CS, loggingOn, instanceEnvironment, logMessage,
                       eventModeUsed);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "Scheduled Execution is not provided");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    HFInstance* in = (HFInstance*)instance;
    if (!hf_live(in)) return;  /* NULL, or freed already: nothing to free (and no logger to tell) */
    free(in->env);
    hf_free(in);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    BEGIN(Instantiated);
    if (toleranceDefined && !(tolerance > 0 && tolerance < 1))
        ERROR("fmi3EnterInitializationMode: tolerance %g must be in (0, 1)", tolerance);
    if (!isfinite(startTime) || (stopTimeDefined && !(stopTime >= startTime)))
        ERROR("fmi3EnterInitializationMode: invalid startTime %g / stopTime %g", startTime, stopTime);
    if (toleranceDefined) in->dyn[HF_D_TOL] = tolerance;
    in->dyn[HF_D_STOPDEF] = stopTimeDefined != 0;
    in->dyn[HF_D_STOP] = stopTimeDefined ? stopTime : INFINITY;
    hf_set_start_time(in, startTime);  /* also the first sample instant */
    SET_MODE(in, InitializationMode);
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    BEGIN(InitializationMode);
    /* the initial point for the parameters and inputs set now (the model's steady state or start) */
    if (hf_initialize(in) != HF_OK || hf_update(in) != HF_OK) return check(in, HF_ERROR);
    const Env* env = in->env;
    SET_MODE(in, in->kind == HF_CS && !env->event_mode_used ? StepMode : EventMode);
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    BEGIN(ContinuousTimeMode | StepMode);
    const Env* env = in->env;
    if (in->kind == HF_CS && !env->event_mode_used)
        ERROR("fmi3EnterEventMode: the instance was created with eventModeUsed = false");
    SET_MODE(in, EventMode);
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    BEGIN(EventMode | ContinuousTimeMode | StepMode | StepDiscarded);
    SET_MODE(in, Terminated);
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    BEGIN(ANY_STATE);
    hf_reset(in);
    SET_MODE(in, Instantiated);
    return fmi3OK;
}

/* ------------------------------------------------------------------------------------ values */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float64 values[], size_t nValues) {
    BEGIN(GETTABLE);
    if (nValues != nValueReferences) ERROR("fmi3GetFloat64: nValues = %zu but the %zu variables are scalars", nValues,
                                           nValueReferences);
    if (nValueReferences == 0) return fmi3OK;
    NOT_NULL(valueReferences);
    NOT_NULL(values);
    return (fmi3Status)hf_get(in, valueReferences, nValueReferences, values);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float64 values[], size_t nValues) {
    BEGIN(SETTABLE);
    if (nValues != nValueReferences) ERROR("fmi3SetFloat64: nValues = %zu but the %zu variables are scalars", nValues,
                                           nValueReferences);
    if (nValueReferences == 0) return fmi3OK;
    NOT_NULL(valueReferences);
    NOT_NULL(values);
    int mode = MODE(in);
    int mask = mode & (Instantiated | InitializationMode) ? HF_X | HF_Z | HF_U | HF_P | HF_XD
             : mode == ContinuousTimeMode ? HF_U : HF_U | HF_P;
    char where[64];
    snprintf(where, sizeof(where), "in state %s", state_name(mode));
    return (fmi3Status)hf_set(in, valueReferences, nValueReferences, values, mask, where);
}

/* the model has Float64 variables only */
static fmi3Status no_variables(HFInstance* in, const fmi3ValueReference vr[], size_t nvr, const char* function) {
    if (nvr == 0) return fmi3OK;
    NOT_NULL(vr);
    ERROR("%s: invalid value reference %u (the model has no variables of this type)", function, vr[0]);
}

#define GET_NONE(T) \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, \
                          fmi3##T values[], size_t nValues) { \
        (void)values; (void)nValues; \
        BEGIN(GETTABLE); \
        return no_variables(in, valueReferences, nValueReferences, __func__); \
    }
#define SET_NONE(T) \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, \
                          const fmi3##T values[], size_t nValues) { \
        (void)values; (void)nValues; \
        BEGIN(SETTABLE); \
        return no_variables(in, valueReferences, nValueReferences, __func__); \
    }
#define NONE(T) GET_NONE(T) SET_NONE(T)
NONE(Float32) NONE(Int8) NONE(UInt8) NONE(Int16) NONE(UInt16) NONE(Int32) NONE(UInt32) NONE(Int64) NONE(UInt64)
NONE(Boolean) NONE(String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)valueSizes; (void)values; (void)nValues;
    BEGIN(GETTABLE);
    return no_variables(in, valueReferences, nValueReferences, __func__);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)valueSizes; (void)values; (void)nValues;
    BEGIN(SETTABLE);
    return no_variables(in, valueReferences, nValueReferences, __func__);
}

/* clocks: none (a sampled part is exported with time events, not with FMI 3.0 clocks) */
fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    (void)values;
    BEGIN(ANY_STATE);
    return no_variables(in, valueReferences, nValueReferences, __func__);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    (void)values;
    BEGIN(ANY_STATE);
    return no_variables(in, valueReferences, nValueReferences, __func__);
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)intervals; (void)qualifiers;
    BEGIN(ANY_STATE);
    return no_variables(in, valueReferences, nValueReferences, __func__);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)counters; (void)resolutions; (void)qualifiers;
    BEGIN(ANY_STATE);
    return no_variables(in, valueReferences, nValueReferences, __func__);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    (void)shifts;
    BEGIN(ANY_STATE);
    return no_variables(in, valueReferences, nValueReferences, __func__);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)counters; (void)resolutions;
    BEGIN(ANY_STATE);
    return no_variables(in, valueReferences, nValueReferences, __func__);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    (void)intervals;
    BEGIN(ANY_STATE);
    return no_variables(in, valueReferences, nValueReferences, __func__);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)counters; (void)resolutions;
    BEGIN(ANY_STATE);
    return no_variables(in, valueReferences, nValueReferences, __func__);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    (void)shifts;
    BEGIN(ANY_STATE);
    return no_variables(in, valueReferences, nValueReferences, __func__);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)counters; (void)resolutions;
    BEGIN(ANY_STATE);
    return no_variables(in, valueReferences, nValueReferences, __func__);
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    BEGIN(ANY_STATE);
    ERROR("fmi3EnterConfigurationMode: the model has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    BEGIN(ANY_STATE);
    ERROR("fmi3ExitConfigurationMode: the FMU is never in Configuration Mode");
}

/* ------------------------------------------------------------------------------------ dependencies */

static int initial_phase(HFInstance* in) { return MODE(in) & (Instantiated | InitializationMode); }

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t* nDependencies) {
    BEGIN(ANY_STATE);
    NOT_NULL(nDependencies);
    const int* idx;
    return (fmi3Status)hf_dependencies(in, valueReference, initial_phase(in), &idx, nDependencies);
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    BEGIN(ANY_STATE);
    const int* idx;
    size_t n;
    if (hf_dependencies(in, dependent, initial_phase(in), &idx, &n)) return fmi3Error;
    if (n != nDependencies)
        ERROR("fmi3GetVariableDependencies: %s has %zu dependencies, not %zu", in->m->names[dependent], n, nDependencies);
    if (n == 0) return fmi3OK;
    NOT_NULL(elementIndicesOfDependent);
    NOT_NULL(independents);
    NOT_NULL(elementIndicesOfIndependents);
    NOT_NULL(dependencyKinds);
    for (size_t k = 0; k < n; k++) {
        elementIndicesOfDependent[k] = 0;  /* scalars */
        independents[k] = (fmi3ValueReference)idx[k];
        elementIndicesOfIndependents[k] = 0;
        dependencyKinds[k] = fmi3Dependent;
    }
    return fmi3OK;
}

/* ------------------------------------------------------------------------------------ FMU state */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
    BEGIN(ANY_STATE);
    NOT_NULL(FMUState);
    void* s = hf_state_get(in, *FMUState);
    if (!s) return fmi3Error;
    *FMUState = s;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    BEGIN(ANY_STATE);
    NOT_NULL(FMUState);
    return (fmi3Status)hf_state_set(in, FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
    BEGIN(ANY_STATE);
    NOT_NULL(FMUState);
    if (hf_state_free(in, *FMUState) != HF_OK) return fmi3Error;
    *FMUState = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t* size) {
    BEGIN(ANY_STATE);
    NOT_NULL(FMUState);
    NOT_NULL(size);
    if (hf_state_check(in, FMUState, __func__) != HF_OK) return fmi3Error;
    *size = hf_state_size(in);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    BEGIN(ANY_STATE);
    NOT_NULL(serializedState);
    return (fmi3Status)hf_state_serialize(in, FMUState, serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState* FMUState) {
    BEGIN(ANY_STATE);
    NOT_NULL(FMUState);
    void* s = hf_state_deserialize(in, serializedState, size);
    if (!s) return fmi3Error;
    *FMUState = s;
    return fmi3OK;
}

/* ------------------------------------------------------------------------------------ derivatives */

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    BEGIN(GETTABLE);
    if (nSeed != nKnowns || nSensitivity != nUnknowns)
        ERROR("fmi3GetDirectionalDerivative: nSeed (%zu) and nSensitivity (%zu) must equal nKnowns (%zu) and "
              "nUnknowns (%zu): all variables are scalars", nSeed, nSensitivity, nKnowns, nUnknowns);
    if (nUnknowns == 0) return fmi3OK;
    NOT_NULL(unknowns);
    NOT_NULL(sensitivity);
    if (nKnowns > 0) {
        NOT_NULL(knowns);
        NOT_NULL(seed);
    }
    return (fmi3Status)hf_directional(in, unknowns, nUnknowns, knowns, nKnowns, seed, sensitivity);
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    BEGIN(ANY_STATE);
    ERROR("fmi3GetAdjointDerivative: not provided (providesAdjointDerivatives = false)");
}

/* ------------------------------------------------------------------------------------ events */

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    BEGIN(EventMode);
    return fmi3OK;  /* no clocked partitions: the samples are taken in fmi3UpdateDiscreteStates */
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean* discreteStatesNeedUpdate,
                                    fmi3Boolean* terminateSimulation, fmi3Boolean* nominalsOfContinuousStatesChanged,
                                    fmi3Boolean* valuesOfContinuousStatesChanged, fmi3Boolean* nextEventTimeDefined,
                                    fmi3Float64* nextEventTime) {
    BEGIN(EventMode);
    NOT_NULL(discreteStatesNeedUpdate);
    NOT_NULL(terminateSimulation);
    NOT_NULL(nominalsOfContinuousStatesChanged);
    NOT_NULL(valuesOfContinuousStatesChanged);
    NOT_NULL(nextEventTimeDefined);
    NOT_NULL(nextEventTime);
    int status = hf_update(in);
    if (status == HF_OK) status = hf_tick(in);  /* the sample due now, if any */
    *discreteStatesNeedUpdate = status == HF_OK && hf_tick_due(in);
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = in->m->Ts > 0;
    *nextEventTime = in->m->Ts > 0 ? hf_next_tick(in) : 0;
    return check(in, status);
}

/* ------------------------------------------------------------------------------------ Model Exchange */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    BEGIN(EventMode);
    if (in->kind != HF_ME) ERROR("fmi3EnterContinuousTimeMode: only for Model Exchange instances");
    SET_MODE(in, ContinuousTimeMode);
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean* enterEventMode, fmi3Boolean* terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    BEGIN(ContinuousTimeMode);
    NOT_NULL(enterEventMode);
    NOT_NULL(terminateSimulation);
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    BEGIN(EventMode | ContinuousTimeMode);
    if (in->kind != HF_ME) ERROR("fmi3SetTime: only for Model Exchange instances");
    return (fmi3Status)hf_set_time(in, time);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    BEGIN(ContinuousTimeMode);
    if (nContinuousStates > 0) NOT_NULL(continuousStates);
    return (fmi3Status)hf_set_states(in, continuousStates, nContinuousStates);
}

static int bad_n(HFInstance* in, size_t n, size_t expected, const char* function) {
    if (n == expected) return 0;
    hf_log(in, HF_ERROR, "logStatusError", "%s: expected %zu values, got %zu", function, expected, n);
    return 1;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    BEGIN(ME_EVAL);
    if (bad_n(in, nContinuousStates, in->m->nx, __func__)) return fmi3Error;
    if (nContinuousStates == 0) return fmi3OK;
    NOT_NULL(derivatives);
    if (hf_update(in) != HF_OK) return check(in, HF_ERROR);
    memcpy(derivatives, in->dx, nContinuousStates * sizeof(double));
    return fmi3OK;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    (void)eventIndicators;
    BEGIN(ME_EVAL);
    return bad_n(in, nEventIndicators, 0, __func__) ? fmi3Error : fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    BEGIN(ME_EVAL);
    if (bad_n(in, nContinuousStates, in->m->nx, __func__)) return fmi3Error;
    if (nContinuousStates == 0) return fmi3OK;
    NOT_NULL(continuousStates);
    memcpy(continuousStates, in->x, nContinuousStates * sizeof(double));
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
    BEGIN(ME_EVAL | Instantiated);
    if (bad_n(in, nContinuousStates, in->m->nx, __func__)) return fmi3Error;
    if (nContinuousStates == 0) return fmi3OK;
    NOT_NULL(nominals);
    memcpy(nominals, in->m->nominal + 1, nContinuousStates * sizeof(double));
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t* nEventIndicators) {
    BEGIN(ANY_STATE);
    NOT_NULL(nEventIndicators);
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t* nContinuousStates) {
    BEGIN(ANY_STATE);
    NOT_NULL(nContinuousStates);
    *nContinuousStates = (size_t)in->m->nx;
    return fmi3OK;
}

/* ------------------------------------------------------------------------------------ Co-Simulation */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    BEGIN(EventMode);
    if (in->kind != HF_CS) ERROR("fmi3EnterStepMode: only for Co-Simulation instances");
    SET_MODE(in, StepMode);
    return fmi3OK;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)valueReferences; (void)orders; (void)values; (void)nValues;
    BEGIN(StepMode | StepDiscarded | Terminated);
    if (nValueReferences == 0) return fmi3OK;
    ERROR("fmi3GetOutputDerivatives: not provided (maxOutputDerivativeOrder = 0)");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean* eventHandlingNeeded,
                      fmi3Boolean* terminateSimulation, fmi3Boolean* earlyReturn, fmi3Float64* lastSuccessfulTime) {
    (void)noSetFMUStatePriorToCurrentPoint;
    BEGIN(StepMode);
    NOT_NULL(eventHandlingNeeded);
    NOT_NULL(terminateSimulation);
    NOT_NULL(earlyReturn);
    NOT_NULL(lastSuccessfulTime);
    double t = in->dyn[HF_D_T], h = communicationStepSize, tc = currentCommunicationPoint, stop = in->dyn[HF_D_STOP];
    if (!(h > 0) || !isfinite(h)) ERROR("fmi3DoStep: communicationStepSize %g must be positive", h);
    if (!(fabs(tc - t) <= 1e-9 * fmax(1.0, fabs(t))))
        ERROR("fmi3DoStep: currentCommunicationPoint %.17g is not the FMU time %.17g", tc, t);
    if (in->dyn[HF_D_STOPDEF] && tc + h > stop + 1e-9 * fmax(1.0, fabs(stop)))
        ERROR("fmi3DoStep: step to %g goes beyond stopTime %g", tc + h, stop);
    int status = hf_do_step(in, tc, h, lastSuccessfulTime);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    SET_MODE(in, status == HF_OK ? StepMode : status == HF_DISCARD ? StepDiscarded : Terminated);
    return (fmi3Status)status;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    BEGIN(ANY_STATE);
    ERROR("fmi3ActivateModelPartition: Scheduled Execution is not provided");
}
