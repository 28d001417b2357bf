/*
 * fmi2Functions.c -- the FMI 2.0 API of torsionchain's native FMUs (Co-Simulation and Model
 * Exchange in one binary), over the FMI-independent core (tc_registry.h, tc_me.h) and the model
 * (TC_MODEL_OPS, TC_MODEL_DEF).
 *
 * MASK_<function> below is the one table of the calling sequence: the phases in which FMI 2.0
 * allows each function (a call in another phase returns fmi2Error with a message and changes
 * nothing).  A call on a pointer that is not a live instance returns fmi2Error and touches
 * nothing.  Messages go to the importer's logger with '%' doubled (FMI 2.0 loggers take a
 * format).  fmi2GetBooleanStatus(fmi2Terminated) says fmi2False after a discarded step: the
 * instance stays usable.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "tc_me.h"
#include "tc_registry.h"

/* ------------------------------------------------------------------ the calling sequence */
#define INIT (TC_P(TC_INSTANTIATED) | TC_P(TC_INITIALIZATION))
#define MASK_fmi2SetDebugLogging TC_ANY
#define MASK_fmi2SetupExperiment TC_P(TC_INSTANTIATED)
#define MASK_fmi2EnterInitializationMode TC_P(TC_INSTANTIATED)
#define MASK_fmi2ExitInitializationMode TC_P(TC_INITIALIZATION)
#define MASK_fmi2Terminate TC_LIVE
#define MASK_fmi2Reset TC_ANY
#define MASK_fmi2GetReal TC_ANY
#define MASK_fmi2GetInteger TC_ANY
#define MASK_fmi2GetBoolean TC_ANY
#define MASK_fmi2GetString TC_ANY
#define MASK_fmi2SetReal (INIT | TC_LIVE)
#define MASK_fmi2SetInteger (INIT | TC_LIVE)
#define MASK_fmi2SetBoolean TC_ANY
#define MASK_fmi2SetString TC_ANY
#define MASK_fmi2GetDirectionalDerivative TC_ANY
#define MASK_fmi2GetFMUstate TC_ANY
#define MASK_fmi2SetFMUstate TC_ANY
#define MASK_fmi2FreeFMUstate TC_ANY
#define MASK_fmi2SerializedFMUstateSize TC_ANY
#define MASK_fmi2SerializeFMUstate TC_ANY
#define MASK_fmi2DeSerializeFMUstate TC_ANY
/* Co-Simulation */
#define MASK_fmi2SetRealInputDerivatives (INIT | TC_P(TC_STEP))
#define MASK_fmi2GetRealOutputDerivatives TC_ANY
#define MASK_fmi2DoStep TC_P(TC_STEP)
#define MASK_fmi2CancelStep TC_ANY
#define MASK_fmi2GetStatus TC_ANY
#define MASK_fmi2GetRealStatus TC_ANY
#define MASK_fmi2GetIntegerStatus TC_ANY
#define MASK_fmi2GetBooleanStatus TC_ANY
#define MASK_fmi2GetStringStatus TC_ANY
/* Model Exchange */
#define MASK_fmi2EnterEventMode (TC_P(TC_EVENT) | TC_P(TC_CONTINUOUS))
#define MASK_fmi2NewDiscreteStates TC_P(TC_EVENT)
#define MASK_fmi2EnterContinuousTimeMode TC_P(TC_EVENT)
#define MASK_fmi2CompletedIntegratorStep TC_P(TC_CONTINUOUS)
#define MASK_fmi2SetTime (TC_P(TC_EVENT) | TC_P(TC_CONTINUOUS))
#define MASK_fmi2SetContinuousStates (TC_P(TC_CONTINUOUS) | TC_P(TC_EVENT))
#define MASK_fmi2GetDerivatives (TC_P(TC_INITIALIZATION) | TC_BUILT)
#define MASK_fmi2GetEventIndicators TC_ANY
#define MASK_fmi2GetContinuousStates (TC_P(TC_INITIALIZATION) | TC_BUILT)
#define MASK_fmi2GetNominalsOfContinuousStates TC_ANY

/* the live instance c if the function fname may be called now (its MASK_), else return */
#define ENTER(fname)                                                      \
    int st_;                                                              \
    tc_instance *inst = tc_enter(c, #fname, MASK_##fname, &st_);          \
    if (!inst) return (fmi2Status)st_
#define ME_ENTER(fname)                                                   \
    ENTER(fname);                                                         \
    if ((st_ = tc_need_type(inst, TC_ME, #fname)) != TC_OK) return (fmi2Status)st_
#define CS_ENTER(fname)                                                   \
    ENTER(fname);                                                         \
    if ((st_ = tc_need_type(inst, TC_CS, #fname)) != TC_OK) return (fmi2Status)st_
#define FAIL(inst, st, ...) ((fmi2Status)TC_FAIL((inst), (st), __VA_ARGS__))

/* ------------------------------------------------------------------ log */
static void emit_to(const fmi2CallbackFunctions *cb, const char *instance_name, int status,
                    const char *category, const char *text)
{
    char esc[2 * TC_MSG + 2];
    size_t i, j = 0;
    if (!cb || !cb->logger) return;
    for (i = 0; text[i] && j + 2 < sizeof esc; i++) {
        if (text[i] == '%') esc[j++] = '%';
        esc[j++] = text[i];
    }
    esc[j] = '\0';
    cb->logger(cb->componentEnvironment, instance_name, (fmi2Status)status, category, esc);
}

static void emit2(const tc_instance *inst, int status, const char *category, const char *text)
{
    fmi2CallbackFunctions cb;
    memset(&cb, 0, sizeof cb);
    cb.logger = (fmi2CallbackLogger)inst->logger;
    cb.componentEnvironment = inst->logger_env;
    emit_to(&cb, inst->name, status, category, text);
}

/* ------------------------------------------------------------------ basics */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    ENTER(fmi2SetDebugLogging);
    return (fmi2Status)tc_set_debug_logging(inst, loggingOn, nCategories, categories, "fmi2SetDebugLogging");
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    tc_instance *inst;
    const char *name = instanceName ? instanceName : "?";
    char msg[TC_MSG];
    (void)fmuResourceLocation;   /* this FMU needs no resources: the location is never parsed */
    (void)visible;
    if (!instanceName || !fmuGUID || strcmp(fmuGUID, TC_MODEL_DEF.guid) != 0 ||
        (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation)) {
        if (!instanceName) snprintf(msg, sizeof msg, "fmi2Instantiate: instanceName is NULL");
        else if (!fmuGUID || strcmp(fmuGUID, TC_MODEL_DEF.guid) != 0)
            snprintf(msg, sizeof msg, "%s (%s): fmi2Instantiate: GUID %.100s does not match this FMU's %s",
                     TC_MODEL_DEF.model_identifier, name, fmuGUID ? fmuGUID : "(null)", TC_MODEL_DEF.guid);
        else snprintf(msg, sizeof msg, "%s (%s): fmi2Instantiate: unknown fmuType %d",
                      TC_MODEL_DEF.model_identifier, name, (int)fmuType);
        emit_to(functions, name, TC_ERROR, "logStatusError", msg);
        return NULL;
    }
    inst = tc_instantiate(instanceName, fmuType == fmi2ModelExchange ? TC_ME : TC_CS, loggingOn, emit2,
                          functions ? (void (*)(void))functions->logger : NULL,
                          functions ? functions->componentEnvironment : NULL);
    if (!inst) emit_to(functions, name, TC_FATAL, "logStatusFatal", "fmi2Instantiate: out of memory");
    return inst;
}

void fmi2FreeInstance(fmi2Component c) { tc_free_instance(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    ENTER(fmi2SetupExperiment);
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    return (fmi2Status)tc_setup(inst, startTime, "fmi2SetupExperiment");
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    ENTER(fmi2EnterInitializationMode);
    inst->phase = TC_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    ENTER(fmi2ExitInitializationMode);
    return (fmi2Status)tc_exit_initialization(inst, "fmi2ExitInitializationMode");
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    ENTER(fmi2Terminate);
    inst->phase = TC_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    ENTER(fmi2Reset);
    tc_reset(inst);
    return fmi2OK;
}

/* ------------------------------------------------------------------ variables */
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    int st;
    ENTER(fmi2GetReal);
    if ((st = tc_check_vrs(inst, vr, nvr, value, "fmi2GetReal", 0)) != TC_OK) return (fmi2Status)st;
    return (fmi2Status)tc_read_values(inst, vr, nvr, value, "fmi2GetReal");
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    int st;
    ENTER(fmi2SetReal);
    if ((st = tc_check_vrs(inst, vr, nvr, value, "fmi2SetReal", 0)) != TC_OK) return (fmi2Status)st;
    return (fmi2Status)tc_set_values(inst, vr, nvr, value, "fmi2SetReal", "fmi2SetInteger");
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    size_t i;
    int st;
    double v[64];
    ENTER(fmi2GetInteger);
    if ((st = tc_check_vrs(inst, vr, nvr, value, "fmi2GetInteger", 1)) != TC_OK) return (fmi2Status)st;
    if (nvr > 64) return FAIL(inst, TC_ERROR, "fmi2GetInteger: at most 64 values per call");
    if ((st = tc_read_values(inst, vr, nvr, v, "fmi2GetInteger")) != TC_OK) return (fmi2Status)st;
    for (i = 0; i < nvr; i++) value[i] = isfinite(v[i]) ? (fmi2Integer)v[i] : 0;   /* Integer outputs too */
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    size_t i;
    int st;
    double v[64];
    ENTER(fmi2SetInteger);
    if ((st = tc_check_vrs(inst, vr, nvr, value, "fmi2SetInteger", 1)) != TC_OK) return (fmi2Status)st;
    if (nvr > 64) return FAIL(inst, TC_ERROR, "fmi2SetInteger: at most 64 values per call");
    for (i = 0; i < nvr; i++) v[i] = (double)value[i];
    return (fmi2Status)tc_set_values(inst, vr, nvr, v, "fmi2SetReal", "fmi2SetInteger");
}

#define NO_SUCH(fname, ctype, arrname)                                                           \
    fmi2Status fname(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, ctype arrname[]) \
    {                                                                                            \
        ENTER(fname);                                                                            \
        (void)vr; (void)arrname;                                                                 \
        if (nvr == 0) return fmi2OK;                                                             \
        return FAIL(inst, TC_ERROR, "%s: this FMU has no variables of this type (value reference %u)", \
                    #fname, vr ? (unsigned)vr[0] : 0u);                                          \
    }
NO_SUCH(fmi2GetBoolean, fmi2Boolean, value)
NO_SUCH(fmi2GetString, fmi2String, value)
NO_SUCH(fmi2SetBoolean, const fmi2Boolean, value)
NO_SUCH(fmi2SetString, const fmi2String, value)

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    ENTER(fmi2GetDirectionalDerivative);
    return (fmi2Status)tc_directional(inst, vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown,
                                      "fmi2GetDirectionalDerivative");
}

/* ------------------------------------------------------------------ FMU state */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    ENTER(fmi2GetFMUstate);
    return (fmi2Status)tc_get_state(inst, FMUstate, "fmi2GetFMUstate");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    ENTER(fmi2SetFMUstate);
    return (fmi2Status)tc_set_state(inst, FMUstate, "fmi2SetFMUstate");
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    ENTER(fmi2FreeFMUstate);
    return (fmi2Status)tc_free_state(inst, FMUstate, "fmi2FreeFMUstate");
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    ENTER(fmi2SerializedFMUstateSize);
    return (fmi2Status)tc_serialized_size(inst, FMUstate, size, "fmi2SerializedFMUstateSize");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    ENTER(fmi2SerializeFMUstate);
    return (fmi2Status)tc_serialize(inst, FMUstate, (unsigned char *)serializedState, size, "fmi2SerializeFMUstate");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    ENTER(fmi2DeSerializeFMUstate);
    return (fmi2Status)tc_deserialize(inst, (const unsigned char *)serializedState, size, FMUstate,
                                      "fmi2DeSerializeFMUstate");
}

/* ------------------------------------------------------------------ Co-Simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    CS_ENTER(fmi2SetRealInputDerivatives);
    return (fmi2Status)tc_set_input_derivatives(inst, vr, nvr, order, value, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    ENTER(fmi2GetRealOutputDerivatives);
    (void)vr; (void)order; (void)value;
    if (nvr == 0) return fmi2OK;
    return FAIL(inst, TC_ERROR, "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder=0)");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    CS_ENTER(fmi2DoStep);
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)tc_do_step(inst, t, h, "fmi2DoStep");
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    ENTER(fmi2CancelStep);
    return FAIL(inst, TC_ERROR, "fmi2CancelStep: steps are never asynchronous here");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    ENTER(fmi2GetStatus);
    if (!value) return FAIL(inst, TC_ERROR, "fmi2GetStatus: value is NULL");
    if (s == fmi2DoStepStatus) { *value = (fmi2Status)inst->last_step_status; return fmi2OK; }
    return FAIL(inst, TC_DISCARD, "fmi2GetStatus: status kind %d not available", (int)s);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    ENTER(fmi2GetRealStatus);
    if (!value) return FAIL(inst, TC_ERROR, "fmi2GetRealStatus: value is NULL");
    if (s == fmi2LastSuccessfulTime) { *value = inst->time; return fmi2OK; }
    return FAIL(inst, TC_DISCARD, "fmi2GetRealStatus: status kind %d not available", (int)s);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    ENTER(fmi2GetIntegerStatus);
    (void)value;
    return FAIL(inst, TC_DISCARD, "fmi2GetIntegerStatus: status kind %d not available", (int)s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    ENTER(fmi2GetBooleanStatus);
    if (!value) return FAIL(inst, TC_ERROR, "fmi2GetBooleanStatus: value is NULL");
    if (s == fmi2Terminated) { *value = fmi2False; return fmi2OK; }   /* a Discard is recoverable */
    return FAIL(inst, TC_DISCARD, "fmi2GetBooleanStatus: status kind %d not available", (int)s);
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    ENTER(fmi2GetStringStatus);
    if (!value) return FAIL(inst, TC_ERROR, "fmi2GetStringStatus: value is NULL");
    if (s == fmi2PendingStatus) { *value = ""; return fmi2OK; }
    return FAIL(inst, TC_DISCARD, "fmi2GetStringStatus: status kind %d not available", (int)s);
}

/* ------------------------------------------------------------------ Model Exchange */
fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    ME_ENTER(fmi2EnterEventMode);
    inst->phase = TC_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info)
{
    int st, next_defined, changed;
    double next;
    ME_ENTER(fmi2NewDiscreteStates);
    if (!info) return FAIL(inst, TC_ERROR, "fmi2NewDiscreteStates: fmi2EventInfo is NULL");
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    st = tc_me_update(inst, &next_defined, &next, &changed, "fmi2NewDiscreteStates");
    info->nextEventTimeDefined = next_defined ? fmi2True : fmi2False;
    info->nextEventTime = next;
    if (st != TC_OK) return (fmi2Status)st;
    info->valuesOfContinuousStatesChanged = changed ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    ME_ENTER(fmi2EnterContinuousTimeMode);
    inst->phase = TC_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    ME_ENTER(fmi2CompletedIntegratorStep);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!enterEventMode || !terminateSimulation)
        return FAIL(inst, TC_ERROR, "fmi2CompletedIntegratorStep: NULL argument");
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    ME_ENTER(fmi2SetTime);
    return (fmi2Status)tc_me_set_time(inst, time, "fmi2SetTime");
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    ME_ENTER(fmi2SetContinuousStates);
    return (fmi2Status)tc_me_set_states(inst, x, nx, "fmi2SetContinuousStates");
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    ME_ENTER(fmi2GetDerivatives);
    return (fmi2Status)tc_me_derivatives(inst, derivatives, nx, "fmi2GetDerivatives");
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    ME_ENTER(fmi2GetEventIndicators);
    return (fmi2Status)tc_me_indicators(inst, eventIndicators, ni, "fmi2GetEventIndicators");
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    ME_ENTER(fmi2GetContinuousStates);
    return (fmi2Status)tc_me_get_states(inst, x, nx, "fmi2GetContinuousStates");
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    ME_ENTER(fmi2GetNominalsOfContinuousStates);
    return (fmi2Status)tc_me_nominals(inst, x_nominal, nx, "fmi2GetNominalsOfContinuousStates");
}
