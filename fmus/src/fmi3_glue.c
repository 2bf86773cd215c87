/*
 * fmi3_glue.c - FMI 3.0 co-simulation entry points on top of glue_core.
 *
 * Co-simulation only, without event mode, intermediate update or clocks:
 * fmi3ExitInitializationMode goes straight to step mode. Value reference 0 is
 * the independent variable time. All model variables are Float64; the other
 * typed accessors fail for any non-empty request.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "glue_core.h"
#include "ilc_token.h"

typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} fmi3_env;

static void sink3(glue_instance *inst, glue_status status, const char *category, const char *message)
{
    fmi3_env *env = inst->env;
    if (!env || !env->log) return;
    env->log(env->env, (fmi3Status)status, category, message);
}

#define INST ((glue_instance *)instance)
#define CHECK(call, fname)                                                                          \
    do {                                                                                            \
        if (!instance) return fmi3Error;                                                            \
        if (glue_not_allowed(INST, call, fname)) return fmi3Error;                                  \
    } while (0)
#define UNSUPPORTED(fname, n)                                                                       \
    do {                                                                                            \
        if (!instance) return fmi3Error;                                                            \
        return (fmi3Status)glue_unsupported(INST, fname, n);                                        \
    } while (0)

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    CHECK(GC_SET_DEBUG_LOGGING, "fmi3SetDebugLogging");
    return (fmi3Status)glue_set_debug_logging(INST, loggingOn, nCategories, categories);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateModelExchange: only co-simulation is supported.");
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    fmi3_env *env;
    glue_instance *inst;
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (!instanceName || !instanceName[0]) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: missing instance name.");
        return NULL;
    }
    if (eventModeUsed || nRequiredIntermediateVariables > 0) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: event mode and intermediate variables are not supported.");
        return NULL;
    }
    if (!instantiationToken || strcmp(instantiationToken, ILC_INSTANTIATION_TOKEN) != 0) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: instantiation token does not match this binary "
                       "(expected " ILC_INSTANTIATION_TOKEN ").");
        return NULL;
    }
    env = calloc(1, sizeof *env);
    if (!env) return NULL;
    env->env = instanceEnvironment;
    env->log = logMessage;
    inst = glue_new(instanceName, loggingOn, sink3, env);
    if (!inst) free(env);
    return inst;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: only co-simulation is supported.");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    if (!instance) return;
    free(INST->env);
    glue_free(INST);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    glue_status st;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    CHECK(GC_ENTER_INIT, "fmi3EnterInitializationMode");
    st = glue_setup_experiment(INST, startTime);
    if (st != GST_OK) return (fmi3Status)st;
    return (fmi3Status)glue_enter_init(INST);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    CHECK(GC_EXIT_INIT, "fmi3ExitInitializationMode");
    return (fmi3Status)glue_exit_init(INST);
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) { UNSUPPORTED("fmi3EnterEventMode", 1); }

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    CHECK(GC_TERMINATE, "fmi3Terminate");
    return (fmi3Status)glue_terminate(INST);
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    CHECK(GC_RESET, "fmi3Reset");
    return (fmi3Status)glue_reset(INST);
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float64 values[], size_t nValues)
{
    CHECK(GC_GET_REAL, "fmi3GetFloat64");
    if (nValues != nValueReferences) {
        glue_log(INST, GST_ERROR, "fmi3GetFloat64: nValues (%lu) != nValueReferences (%lu); all variables are scalar.",
                 (unsigned long)nValues, (unsigned long)nValueReferences);
        return fmi3Error;
    }
    return (fmi3Status)glue_get_real(INST, valueReferences, nValueReferences, values, 1);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float64 values[], size_t nValues)
{
    CHECK(GC_SET_REAL, "fmi3SetFloat64");
    if (nValues != nValueReferences) {
        glue_log(INST, GST_ERROR, "fmi3SetFloat64: nValues (%lu) != nValueReferences (%lu); all variables are scalar.",
                 (unsigned long)nValues, (unsigned long)nValueReferences);
        return fmi3Error;
    }
    return (fmi3Status)glue_set_real(INST, valueReferences, nValueReferences, values);
}

#define UNSUPPORTED_GET(T)                                                                          \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],        \
                          size_t nValueReferences, fmi3##T values[], size_t nValues)                \
    {                                                                                               \
        (void)valueReferences;                                                                      \
        (void)values;                                                                               \
        (void)nValues;                                                                              \
        UNSUPPORTED("fmi3Get" #T, nValueReferences);                                                \
    }
#define UNSUPPORTED_SET(T)                                                                          \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],        \
                          size_t nValueReferences, const fmi3##T values[], size_t nValues)          \
    {                                                                                               \
        (void)valueReferences;                                                                      \
        (void)values;                                                                               \
        (void)nValues;                                                                              \
        UNSUPPORTED("fmi3Set" #T, nValueReferences);                                                \
    }
#define UNSUPPORTED_GETSET(T) UNSUPPORTED_GET(T) UNSUPPORTED_SET(T)
UNSUPPORTED_GETSET(Float32)
UNSUPPORTED_GETSET(Int8)
UNSUPPORTED_GETSET(UInt8)
UNSUPPORTED_GETSET(Int16)
UNSUPPORTED_GETSET(UInt16)
UNSUPPORTED_GETSET(Int32)
UNSUPPORTED_GETSET(UInt32)
UNSUPPORTED_GETSET(Int64)
UNSUPPORTED_GETSET(UInt64)
UNSUPPORTED_GETSET(Boolean)
UNSUPPORTED_GETSET(String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    (void)valueReferences;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    UNSUPPORTED("fmi3GetBinary", nValueReferences);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    (void)valueReferences;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    UNSUPPORTED("fmi3SetBinary", nValueReferences);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[])
{
    (void)valueReferences;
    (void)values;
    UNSUPPORTED("fmi3GetClock", nValueReferences);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[])
{
    (void)valueReferences;
    (void)values;
    UNSUPPORTED("fmi3SetClock", nValueReferences);
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    long n;
    if (!instance || !nDependencies) return fmi3Error;
    n = glue_dependencies(INST, valueReference, NULL, 0);
    if (n < 0) return fmi3Error;
    *nDependencies = (size_t)n;
    return fmi3OK;
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    long n, i;
    if (!instance) return fmi3Error;
    n = glue_dependencies(INST, dependent, independents, nDependencies);
    if (n < 0) return fmi3Error;
    if ((size_t)n != nDependencies) {
        glue_log(INST, GST_ERROR, "fmi3GetVariableDependencies: nDependencies = %lu, but value reference %u has %ld.",
                 (unsigned long)nDependencies, (unsigned int)dependent, n);
        return fmi3Error;
    }
    for (i = 0; i < n; i++) {
        /* scalars only; the model may be nonlinear in its inputs */
        if (elementIndicesOfDependent) elementIndicesOfDependent[i] = 0;
        if (elementIndicesOfIndependents) elementIndicesOfIndependents[i] = 0;
        if (dependencyKinds) dependencyKinds[i] = fmi3Dependent;
    }
    return fmi3OK;
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    CHECK(GC_GET_STATE, "fmi3GetFMUState");
    return (fmi3Status)glue_get_state(INST, FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    CHECK(GC_SET_STATE, "fmi3SetFMUState");
    return (fmi3Status)glue_set_state(INST, FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    CHECK(GC_FREE_STATE, "fmi3FreeFMUState");
    return (fmi3Status)glue_free_state(INST, FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    (void)FMUState;
    CHECK(GC_SERIALIZE, "fmi3SerializedFMUStateSize");
    if (!size) return fmi3Error;
    *size = glue_state_size(INST);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size)
{
    CHECK(GC_SERIALIZE, "fmi3SerializeFMUState");
    return (fmi3Status)glue_serialize(INST, FMUState, serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState)
{
    CHECK(GC_SERIALIZE, "fmi3DeserializeFMUState");
    return (fmi3Status)glue_deserialize(INST, serializedState, size, FMUState);
}

#define DERIVATIVE_STUB(fname)                                                                      \
    fmi3Status fname(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,  \
                     const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],   \
                     size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)                  \
    {                                                                                               \
        (void)unknowns;                                                                             \
        (void)nUnknowns;                                                                            \
        (void)knowns;                                                                               \
        (void)nKnowns;                                                                              \
        (void)seed;                                                                                 \
        (void)nSeed;                                                                                \
        (void)sensitivity;                                                                          \
        (void)nSensitivity;                                                                         \
        UNSUPPORTED(#fname, 1);                                                                     \
    }
DERIVATIVE_STUB(fmi3GetDirectionalDerivative)
DERIVATIVE_STUB(fmi3GetAdjointDerivative)

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) { UNSUPPORTED("fmi3EnterConfigurationMode", 1); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) { UNSUPPORTED("fmi3ExitConfigurationMode", 1); }

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences;
    (void)intervals;
    (void)qualifiers;
    UNSUPPORTED("fmi3GetIntervalDecimal", nValueReferences);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences;
    (void)counters;
    (void)resolutions;
    (void)qualifiers;
    UNSUPPORTED("fmi3GetIntervalFraction", nValueReferences);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[])
{
    (void)valueReferences;
    (void)shifts;
    UNSUPPORTED("fmi3GetShiftDecimal", nValueReferences);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    (void)valueReferences;
    (void)counters;
    (void)resolutions;
    UNSUPPORTED("fmi3GetShiftFraction", nValueReferences);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[])
{
    (void)valueReferences;
    (void)intervals;
    UNSUPPORTED("fmi3SetIntervalDecimal", nValueReferences);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[])
{
    (void)valueReferences;
    (void)counters;
    (void)resolutions;
    UNSUPPORTED("fmi3SetIntervalFraction", nValueReferences);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[])
{
    (void)valueReferences;
    (void)shifts;
    UNSUPPORTED("fmi3SetShiftDecimal", nValueReferences);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[])
{
    (void)valueReferences;
    (void)counters;
    (void)resolutions;
    UNSUPPORTED("fmi3SetShiftFraction", nValueReferences);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) { UNSUPPORTED("fmi3EvaluateDiscreteStates", 1); }

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    (void)discreteStatesNeedUpdate;
    (void)terminateSimulation;
    (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged;
    (void)nextEventTimeDefined;
    (void)nextEventTime;
    UNSUPPORTED("fmi3UpdateDiscreteStates", 1);
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) { UNSUPPORTED("fmi3EnterContinuousTimeMode", 1); }

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    (void)enterEventMode;
    (void)terminateSimulation;
    UNSUPPORTED("fmi3CompletedIntegratorStep", 1);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    (void)time;
    UNSUPPORTED("fmi3SetTime", 1);
}

#define STATE_VECTOR_STUB(fname, Q)                                                                 \
    fmi3Status fname(fmi3Instance instance, Q fmi3Float64 x[], size_t n)                           \
    {                                                                                               \
        (void)x;                                                                                    \
        UNSUPPORTED(#fname, n);                                                                     \
    }
STATE_VECTOR_STUB(fmi3SetContinuousStates, const)
STATE_VECTOR_STUB(fmi3GetContinuousStateDerivatives, )
STATE_VECTOR_STUB(fmi3GetEventIndicators, )
STATE_VECTOR_STUB(fmi3GetContinuousStates, )
STATE_VECTOR_STUB(fmi3GetNominalsOfContinuousStates, )

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    if (!instance || !nEventIndicators) return fmi3Error;
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    if (!instance || !nContinuousStates) return fmi3Error;
    *nContinuousStates = 0;
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    CHECK(GC_ENTER_STEP, "fmi3EnterStepMode");
    return fmi3OK;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues)
{
    (void)valueReferences;
    (void)orders;
    (void)values;
    (void)nValues;
    UNSUPPORTED("fmi3GetOutputDerivatives", nValueReferences);
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    glue_status st;
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(GC_DO_STEP, "fmi3DoStep");
    st = glue_do_step(INST, currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = INST->time;
    return (fmi3Status)st;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    (void)clockReference;
    (void)activationTime;
    UNSUPPORTED("fmi3ActivateModelPartition", 1);
}
