/*
 * fmi2_glue.c - FMI 2.0 co-simulation entry points on top of glue_core.
 *
 * Every call is translated into glue_core (state machine, variables, FMU
 * state); this file only adapts FMI 2 types and callbacks. Memory comes from
 * calloc/free (modelDescription declares canNotUseMemoryManagementFunctions).
 * Model exchange is not provided (instantiate with fmi2ModelExchange fails).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "glue_core.h"
#include "ilc_token.h"

typedef struct {
    fmi2CallbackFunctions cb;
} fmi2_env;

static void sink2(glue_instance *inst, glue_status status, const char *category, const char *message)
{
    fmi2_env *env = inst->env;
    char escaped[2048];
    size_t i, j = 0;
    if (!env || !env->cb.logger) return;
    /* FMI 2 loggers treat the message as a printf format */
    for (i = 0; message[i] && j + 2 < sizeof escaped; i++) {
        if (message[i] == '%') escaped[j++] = '%';
        escaped[j++] = message[i];
    }
    escaped[j] = '\0';
    env->cb.logger(env->cb.componentEnvironment, inst->name, (fmi2Status)status, category, escaped);
}

#define INST ((glue_instance *)c)
#define CHECK(call, fname)                                                                          \
    do {                                                                                            \
        if (!c) return fmi2Error;                                                                   \
        if (glue_not_allowed(INST, call, fname)) return fmi2Error;                                  \
    } while (0)

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    CHECK(GC_SET_DEBUG_LOGGING, "fmi2SetDebugLogging");
    return (fmi2Status)glue_set_debug_logging(INST, loggingOn, nCategories, categories);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    fmi2_env *env;
    glue_instance *inst;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->logger) return NULL;
    if (!instanceName || !instanceName[0]) {
        functions->logger(functions->componentEnvironment, "?", fmi2Error, "logStatusError",
                          "fmi2Instantiate: missing instance name.");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "fmi2Instantiate: only co-simulation is supported.");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, ILC_INSTANTIATION_TOKEN) != 0) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "fmi2Instantiate: GUID does not match this binary (expected " ILC_INSTANTIATION_TOKEN ").");
        return NULL;
    }
    env = calloc(1, sizeof *env);
    if (!env) return NULL;
    env->cb = *functions;
    inst = glue_new(instanceName, loggingOn, sink2, env);
    if (!inst) free(env);
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    if (!c) return;
    free(INST->env);
    glue_free(INST);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    CHECK(GC_SETUP_EXPERIMENT, "fmi2SetupExperiment");
    return (fmi2Status)glue_setup_experiment(INST, startTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    CHECK(GC_ENTER_INIT, "fmi2EnterInitializationMode");
    return (fmi2Status)glue_enter_init(INST);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    CHECK(GC_EXIT_INIT, "fmi2ExitInitializationMode");
    return (fmi2Status)glue_exit_init(INST);
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    CHECK(GC_TERMINATE, "fmi2Terminate");
    return (fmi2Status)glue_terminate(INST);
}

fmi2Status fmi2Reset(fmi2Component c)
{
    CHECK(GC_RESET, "fmi2Reset");
    return (fmi2Status)glue_reset(INST);
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    CHECK(GC_GET_REAL, "fmi2GetReal");
    return (fmi2Status)glue_get_real(INST, vr, nvr, value, 0);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    CHECK(GC_SET_REAL, "fmi2SetReal");
    return (fmi2Status)glue_set_real(INST, vr, nvr, value);
}

#define UNSUPPORTED_ACCESS(fname, T)                                                                \
    fmi2Status fname(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, T value[])         \
    {                                                                                               \
        (void)vr;                                                                                   \
        (void)value;                                                                                \
        if (!c) return fmi2Error;                                                                   \
        return (fmi2Status)glue_unsupported(INST, #fname, nvr);                                     \
    }
UNSUPPORTED_ACCESS(fmi2GetInteger, fmi2Integer)
UNSUPPORTED_ACCESS(fmi2GetBoolean, fmi2Boolean)
UNSUPPORTED_ACCESS(fmi2GetString, fmi2String)
UNSUPPORTED_ACCESS(fmi2SetInteger, const fmi2Integer)
UNSUPPORTED_ACCESS(fmi2SetBoolean, const fmi2Boolean)
UNSUPPORTED_ACCESS(fmi2SetString, const fmi2String)

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    CHECK(GC_GET_STATE, "fmi2GetFMUstate");
    return (fmi2Status)glue_get_state(INST, FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    CHECK(GC_SET_STATE, "fmi2SetFMUstate");
    return (fmi2Status)glue_set_state(INST, FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    CHECK(GC_FREE_STATE, "fmi2FreeFMUstate");
    return (fmi2Status)glue_free_state(INST, FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    (void)FMUstate;
    CHECK(GC_SERIALIZE, "fmi2SerializedFMUstateSize");
    if (!size) return fmi2Error;
    *size = glue_state_size(INST);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    CHECK(GC_SERIALIZE, "fmi2SerializeFMUstate");
    return (fmi2Status)glue_serialize(INST, FMUstate, (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    CHECK(GC_SERIALIZE, "fmi2DeSerializeFMUstate");
    return (fmi2Status)glue_deserialize(INST, (const unsigned char *)serializedState, size, FMUstate);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    if (!c) return fmi2Error;
    return (fmi2Status)glue_unsupported(INST, "fmi2GetDirectionalDerivative", nUnknown + 1);
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr;
    (void)order;
    (void)value;
    if (!c) return fmi2Error;
    return (fmi2Status)glue_unsupported(INST, "fmi2SetRealInputDerivatives", nvr);
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr;
    (void)order;
    (void)value;
    if (!c) return fmi2Error;
    return (fmi2Status)glue_unsupported(INST, "fmi2GetRealOutputDerivatives", nvr);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(GC_DO_STEP, "fmi2DoStep");
    return (fmi2Status)glue_do_step(INST, currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    if (!c) return fmi2Error;
    /* doStep is synchronous, so there is never a step to cancel */
    return (fmi2Status)glue_unsupported(INST, "fmi2CancelStep", 1);
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s;
    CHECK(GC_GET_STATUS, "fmi2GetStatus");
    if (!value) return fmi2Error;
    *value = fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    CHECK(GC_GET_STATUS, "fmi2GetRealStatus");
    if (s != fmi2LastSuccessfulTime || !value) return fmi2Discard;
    *value = INST->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    (void)value;
    CHECK(GC_GET_STATUS, "fmi2GetIntegerStatus");
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    CHECK(GC_GET_STATUS, "fmi2GetBooleanStatus");
    if (s != fmi2Terminated || !value) return fmi2Discard;
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s;
    (void)value;
    CHECK(GC_GET_STATUS, "fmi2GetStringStatus");
    return fmi2Discard;
}
