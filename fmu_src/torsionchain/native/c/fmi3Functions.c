/*
 * fmi3Functions.c -- the FMI 3.0 API of torsionchain's native FMUs (Co-Simulation and Model
 * Exchange in one binary), over the same FMI-independent core as fmi2Functions.c (tc_registry.h,
 * tc_me.h) and the same model (TC_MODEL_OPS, TC_MODEL_DEF; its GUID is the instantiationToken).
 *
 * MASK_<function> below is the one table of the calling sequence: the states of FMI 3.0 in which
 * each function is allowed (a call in another state returns fmi3Error with a message and changes
 * nothing).  Float64 and Int32 variables (the table's Real and Integer ones); the event
 * indicators are the Float64 locals after the table (value references n_vars ...), the
 * independent variable time the one after them.  Model
 * Exchange has Event Mode (the links' mode changes, the motors' time events); Co-Simulation steps
 * exactly with the inputs held (no event mode, no early return, no intermediate update); no clocks,
 * no Scheduled Execution: those functions return fmi3Error.  Messages go to the importer's logger
 * as they are (FMI 3.0 loggers take a message, not a format).
 */
#include <math.h>
#include <stdlib.h>
#include <stdio.h>
#include <string.h>

#include "fmi3Functions.h"
#include "tc_me.h"
#include "tc_registry.h"

/* ------------------------------------------------------------------ the calling sequence */
#define INIT (TC_P(TC_INSTANTIATED) | TC_P(TC_INITIALIZATION))
#define MASK_fmi3SetDebugLogging TC_ANY
#define MASK_fmi3EnterInitializationMode TC_P(TC_INSTANTIATED)
#define MASK_fmi3ExitInitializationMode TC_P(TC_INITIALIZATION)
#define MASK_fmi3EnterEventMode (TC_P(TC_EVENT) | TC_P(TC_CONTINUOUS))
#define MASK_fmi3Terminate TC_LIVE
#define MASK_fmi3Reset TC_ANY
#define MASK_fmi3GetFloat64 TC_ANY
#define MASK_fmi3GetInt32 TC_ANY
#define MASK_fmi3SetFloat64 (INIT | TC_LIVE)
#define MASK_fmi3SetInt32 (INIT | TC_LIVE)
#define MASK_fmi3NoSuchType TC_ANY
#define MASK_fmi3NotProvided TC_ANY
#define MASK_fmi3GetNumberOfVariableDependencies TC_ANY
#define MASK_fmi3GetVariableDependencies TC_ANY
#define MASK_fmi3GetFMUState TC_ANY
#define MASK_fmi3SetFMUState TC_ANY
#define MASK_fmi3FreeFMUState TC_ANY
#define MASK_fmi3SerializedFMUStateSize TC_ANY
#define MASK_fmi3SerializeFMUState TC_ANY
#define MASK_fmi3DeserializeFMUState TC_ANY
#define MASK_fmi3GetDirectionalDerivative TC_ANY
#define MASK_fmi3GetAdjointDerivative TC_ANY
#define MASK_fmi3EvaluateDiscreteStates TC_P(TC_EVENT)
#define MASK_fmi3UpdateDiscreteStates TC_P(TC_EVENT)
/* Model Exchange */
#define MASK_fmi3EnterContinuousTimeMode TC_P(TC_EVENT)
#define MASK_fmi3CompletedIntegratorStep TC_P(TC_CONTINUOUS)
#define MASK_fmi3SetTime (TC_P(TC_EVENT) | TC_P(TC_CONTINUOUS))
#define MASK_fmi3SetContinuousStates (TC_P(TC_CONTINUOUS) | TC_P(TC_EVENT))
#define MASK_fmi3GetContinuousStateDerivatives (TC_P(TC_INITIALIZATION) | TC_BUILT)
#define MASK_fmi3GetEventIndicators TC_ANY
#define MASK_fmi3GetContinuousStates (TC_P(TC_INITIALIZATION) | TC_BUILT)
#define MASK_fmi3GetNominalsOfContinuousStates TC_ANY
#define MASK_fmi3GetNumberOfEventIndicators TC_ANY
#define MASK_fmi3GetNumberOfContinuousStates TC_ANY
/* Co-Simulation */
#define MASK_fmi3EnterStepMode TC_P(TC_STEP)
#define MASK_fmi3GetOutputDerivatives TC_ANY
#define MASK_fmi3DoStep TC_P(TC_STEP)

#define ENTER_AS(fname, mask)                                             \
    int st_;                                                              \
    tc_instance *inst = tc_enter(instance, fname, (mask), &st_);          \
    if (!inst) return (fmi3Status)st_
#define ENTER(fname) ENTER_AS(#fname, MASK_##fname)
#define ME_ENTER(fname)                                                   \
    ENTER(fname);                                                         \
    if ((st_ = tc_need_type(inst, TC_ME, #fname)) != TC_OK) return (fmi3Status)st_
#define CS_ENTER(fname)                                                   \
    ENTER(fname);                                                         \
    if ((st_ = tc_need_type(inst, TC_CS, #fname)) != TC_OK) return (fmi3Status)st_
#define FAIL(inst, st, ...) ((fmi3Status)TC_FAIL((inst), (st), __VA_ARGS__))

/* ------------------------------------------------------------------ log */
static void emit3(const tc_instance *inst, int status, const char *category, const char *text)
{
    fmi3LogMessageCallback logger = (fmi3LogMessageCallback)inst->logger;
    if (logger) logger(inst->logger_env, (fmi3Status)status, category, text);
}

/* ------------------------------------------------------------------ lifecycle */
const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    ENTER(fmi3SetDebugLogging);
    return (fmi3Status)tc_set_debug_logging(inst, loggingOn, nCategories, categories, "fmi3SetDebugLogging");
}

static fmi3Instance instantiate(const char *fname, int type, fmi3String name, fmi3String token,
                                fmi3Boolean loggingOn, fmi3InstanceEnvironment env, fmi3LogMessageCallback logger)
{
    tc_instance *inst;
    char msg[TC_MSG];
    const char *shown = name ? name : "?";
    if (!name || !token || strcmp(token, TC_MODEL_DEF.guid) != 0) {
        if (!name) snprintf(msg, sizeof msg, "%s: instanceName is NULL", fname);
        else snprintf(msg, sizeof msg, "%s (%s): %s: instantiationToken %.100s does not match this FMU's %s",
                      TC_MODEL_DEF.model_identifier, shown, fname, token ? token : "(null)", TC_MODEL_DEF.guid);
        if (logger) logger(env, fmi3Error, "logStatusError", msg);
        return NULL;
    }
    inst = tc_instantiate(name, type, loggingOn, emit3, (void (*)(void))logger, env);
    if (!inst && logger) {
        snprintf(msg, sizeof msg, "%s: out of memory", fname);
        logger(env, fmi3Fatal, "logStatusFatal", msg);
    }
    return inst;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)resourcePath; (void)visible;   /* no resources, no window */
    return instantiate("fmi3InstantiateModelExchange", TC_ME, instanceName, instantiationToken, loggingOn,
                       instanceEnvironment, logMessage);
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
    /* hasEventMode, mightReturnEarlyFromDoStep and providesIntermediateUpdate are false: the
       importer's wishes for them change nothing */
    (void)resourcePath; (void)visible; (void)eventModeUsed; (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables; (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    return instantiate("fmi3InstantiateCoSimulation", TC_CS, instanceName, instantiationToken, loggingOn,
                       instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage) {
        char msg[TC_MSG];
        snprintf(msg, sizeof msg, "%s (%s): fmi3InstantiateScheduledExecution: this FMU has no Scheduled "
                 "Execution interface", TC_MODEL_DEF.model_identifier, instanceName ? instanceName : "?");
        logMessage(instanceEnvironment, fmi3Error, "logStatusError", msg);
    }
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { tc_free_instance(instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    int st;
    ENTER(fmi3EnterInitializationMode);
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if ((st = tc_setup(inst, startTime, "fmi3EnterInitializationMode")) != TC_OK) return (fmi3Status)st;
    inst->phase = TC_INITIALIZATION;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    ENTER(fmi3ExitInitializationMode);
    return (fmi3Status)tc_exit_initialization(inst, "fmi3ExitInitializationMode");
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    ME_ENTER(fmi3EnterEventMode);
    inst->phase = TC_EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    ENTER(fmi3Terminate);
    inst->phase = TC_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    ENTER(fmi3Reset);
    tc_reset(inst);
    return fmi3OK;
}

/* ------------------------------------------------------------------ variables */
static fmi3Status check_n(tc_instance *inst, size_t nvr, size_t nValues, const char *fname)
{
    if (nvr == nValues) return fmi3OK;
    return FAIL(inst, TC_ERROR, "%s: nValues = %lu for %lu scalar variables; nothing done", fname,
                (unsigned long)nValues, (unsigned long)nvr);
}

/* the Float64 values of vr: the table's variables, and the event indicators after them */
static fmi3Status get_float64(tc_instance *inst, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 v[])
{
    double ind[2 * 512 + 2];
    size_t i, nv = (size_t)TC_MODEL_DEF.n_vars, ni = (size_t)tc_me_n_indicators();
    int st, have_ind = 0;
    if (nvr && (!vr || !v)) return FAIL(inst, TC_ERROR, "fmi3GetFloat64: NULL array with nvr = %lu", (unsigned long)nvr);
    for (i = 0; i < nvr; i++) {
        if (vr[i] < nv) {
            if ((st = tc_check_vrs(inst, &vr[i], 1, &v[i], "fmi3GetFloat64", 0)) != TC_OK) return (fmi3Status)st;
            if ((st = tc_read_values(inst, &vr[i], 1, &v[i], "fmi3GetFloat64")) != TC_OK) return (fmi3Status)st;
        } else if (vr[i] < nv + ni && ni <= sizeof ind / sizeof ind[0]) {
            if (!have_ind && (st = tc_me_indicators(inst, ind, ni, "fmi3GetFloat64")) != TC_OK) return (fmi3Status)st;
            have_ind = 1;
            v[i] = ind[vr[i] - nv];
        } else if (vr[i] == nv + ni) {
            v[i] = inst->time;      /* the independent variable */
        } else {
            return FAIL(inst, TC_ERROR, "fmi3GetFloat64: invalid value reference %u (valid: 0..%lu); nothing done",
                        (unsigned)vr[i], (unsigned long)(nv + ni));
        }
    }
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues)
{
    int st;
    size_t i = 0;
    ENTER(fmi3GetFloat64);
    if ((st = check_n(inst, nvr, nValues, "fmi3GetFloat64")) != TC_OK) return (fmi3Status)st;
    while (vr && i < nvr && vr[i] < (fmi3ValueReference)TC_MODEL_DEF.n_vars) i++;
    if (i < nvr) return get_float64(inst, vr, nvr, values);
    /* no event indicator asked for: all of the table at once (one model evaluation) */
    if ((st = tc_check_vrs(inst, vr, nvr, values, "fmi3GetFloat64", 0)) != TC_OK) return (fmi3Status)st;
    return (fmi3Status)tc_read_values(inst, vr, nvr, values, "fmi3GetFloat64");
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues)
{
    int st;
    ENTER(fmi3SetFloat64);
    if ((st = check_n(inst, nvr, nValues, "fmi3SetFloat64")) != TC_OK) return (fmi3Status)st;
    if ((st = tc_check_vrs(inst, vr, nvr, values, "fmi3SetFloat64", 0)) != TC_OK) return (fmi3Status)st;
    return (fmi3Status)tc_set_values(inst, vr, nvr, values, "fmi3SetFloat64", "fmi3SetInt32");
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int32 values[], size_t nValues)
{
    size_t i;
    int st;
    double v[64];
    ENTER(fmi3GetInt32);
    if ((st = check_n(inst, nvr, nValues, "fmi3GetInt32")) != TC_OK) return (fmi3Status)st;
    if ((st = tc_check_vrs(inst, vr, nvr, values, "fmi3GetInt32", 1)) != TC_OK) return (fmi3Status)st;
    if (nvr > 64) return FAIL(inst, TC_ERROR, "fmi3GetInt32: at most 64 values per call");
    if ((st = tc_read_values(inst, vr, nvr, v, "fmi3GetInt32")) != TC_OK) return (fmi3Status)st;
    for (i = 0; i < nvr; i++) values[i] = isfinite(v[i]) ? (fmi3Int32)v[i] : 0;
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues)
{
    size_t i;
    int st;
    double v[64];
    ENTER(fmi3SetInt32);
    if ((st = check_n(inst, nvr, nValues, "fmi3SetInt32")) != TC_OK) return (fmi3Status)st;
    if ((st = tc_check_vrs(inst, vr, nvr, values, "fmi3SetInt32", 1)) != TC_OK) return (fmi3Status)st;
    if (nvr > 64) return FAIL(inst, TC_ERROR, "fmi3SetInt32: at most 64 values per call");
    for (i = 0; i < nvr; i++) v[i] = (double)values[i];
    return (fmi3Status)tc_set_values(inst, vr, nvr, v, "fmi3SetFloat64", "fmi3SetInt32");
}

/* the types this FMU has no variables of: nothing to get or set */
static fmi3Status no_such(fmi3Instance instance, const char *fname, const fmi3ValueReference vr[], size_t nvr)
{
    ENTER_AS(fname, MASK_fmi3NoSuchType);
    if (nvr == 0) return fmi3OK;
    return FAIL(inst, TC_ERROR, "%s: this FMU has no variables of this type (value reference %u)", fname,
                vr ? (unsigned)vr[0] : 0u);
}

#define NO_SUCH(T, ctype)                                                                           \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,        \
                          ctype values[], size_t nValues)                                            \
    { (void)values; (void)nValues; return no_such(instance, "fmi3Get" #T, vr, nvr); }              \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,        \
                          const ctype values[], size_t nValues)                                      \
    { (void)values; (void)nValues; return no_such(instance, "fmi3Set" #T, vr, nvr); }
NO_SUCH(Float32, fmi3Float32)
NO_SUCH(Int8, fmi3Int8)
NO_SUCH(UInt8, fmi3UInt8)
NO_SUCH(Int16, fmi3Int16)
NO_SUCH(UInt16, fmi3UInt16)
NO_SUCH(UInt32, fmi3UInt32)
NO_SUCH(Int64, fmi3Int64)
NO_SUCH(UInt64, fmi3UInt64)
NO_SUCH(Boolean, fmi3Boolean)
NO_SUCH(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    (void)valueSizes; (void)values; (void)nValues;
    return no_such(instance, "fmi3GetBinary", vr, nvr);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    (void)valueSizes; (void)values; (void)nValues;
    return no_such(instance, "fmi3SetBinary", vr, nvr);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[])
{
    (void)values;
    return no_such(instance, "fmi3GetClock", vr, nvr);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[])
{
    (void)values;
    return no_such(instance, "fmi3SetClock", vr, nvr);
}

/* what this FMU does not provide (the description says so): fmi3Error with a message */
static fmi3Status not_provided(fmi3Instance instance, const char *fname, const char *why)
{
    ENTER_AS(fname, MASK_fmi3NotProvided);
    return FAIL(inst, TC_ERROR, "%s: not provided (%s)", fname, why);
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    (void)valueReference; (void)nDependencies;
    return not_provided(instance, "fmi3GetNumberOfVariableDependencies", "see the ModelStructure");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return not_provided(instance, "fmi3GetVariableDependencies", "see the ModelStructure");
}

/* ------------------------------------------------------------------ FMU state */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    ENTER(fmi3GetFMUState);
    return (fmi3Status)tc_get_state(inst, FMUState, "fmi3GetFMUState");
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    ENTER(fmi3SetFMUState);
    return (fmi3Status)tc_set_state(inst, FMUState, "fmi3SetFMUState");
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    ENTER(fmi3FreeFMUState);
    return (fmi3Status)tc_free_state(inst, FMUState, "fmi3FreeFMUState");
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    ENTER(fmi3SerializedFMUStateSize);
    return (fmi3Status)tc_serialized_size(inst, FMUState, size, "fmi3SerializedFMUStateSize");
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size)
{
    ENTER(fmi3SerializeFMUState);
    return (fmi3Status)tc_serialize(inst, FMUState, serializedState, size, "fmi3SerializeFMUState");
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState)
{
    ENTER(fmi3DeserializeFMUState);
    return (fmi3Status)tc_deserialize(inst, serializedState, size, FMUState, "fmi3DeserializeFMUState");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                        const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                        size_t nSensitivity)
{
    ENTER(fmi3GetDirectionalDerivative);
    if (nSeed != nKnowns || nSensitivity != nUnknowns)
        return (fmi3Status)TC_FAIL(inst, TC_ERROR, "fmi3GetDirectionalDerivative: nSeed = %lu must be nKnowns = %lu "
                                   "and nSensitivity = %lu nUnknowns = %lu", (unsigned long)nSeed,
                                   (unsigned long)nKnowns, (unsigned long)nSensitivity, (unsigned long)nUnknowns);
    return (fmi3Status)tc_directional(inst, unknowns, nUnknowns, knowns, nKnowns, seed, sensitivity,
                                      "fmi3GetDirectionalDerivative");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                    const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                    size_t nSensitivity)
{
    size_t i, j;
    int st = TC_OK;
    double *col;
    ENTER(fmi3GetAdjointDerivative);
    if (nSeed != nUnknowns || nSensitivity != nKnowns)
        return (fmi3Status)TC_FAIL(inst, TC_ERROR, "fmi3GetAdjointDerivative: nSeed = %lu must be nUnknowns = %lu "
                                   "and nSensitivity = %lu nKnowns = %lu", (unsigned long)nSeed,
                                   (unsigned long)nUnknowns, (unsigned long)nSensitivity, (unsigned long)nKnowns);
    if (!(col = (double *)calloc(nUnknowns + 1, sizeof(double))))
        return (fmi3Status)TC_FAIL(inst, TC_ERROR, "fmi3GetAdjointDerivative: out of memory");
    for (j = 0; j < nKnowns && st == TC_OK; j++) {      /* column j of the Jacobian, then seed^T col */
        const double one = 1.0;
        st = tc_directional(inst, unknowns, nUnknowns, knowns + j, 1, &one, col, "fmi3GetAdjointDerivative");
        sensitivity[j] = 0.0;
        for (i = 0; i < nUnknowns && st == TC_OK; i++) sensitivity[j] += seed[i] * col[i];
    }
    free(col);
    return (fmi3Status)st;
}

/* ------------------------------------------------------------------ configuration, clocks: none */
fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    return not_provided(instance, "fmi3EnterConfigurationMode", "no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    return not_provided(instance, "fmi3ExitConfigurationMode", "no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
{
    (void)intervals; (void)qualifiers;
    return no_such(instance, "fmi3GetIntervalDecimal", vr, nvr);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
{
    (void)counters; (void)resolutions; (void)qualifiers;
    return no_such(instance, "fmi3GetIntervalFraction", vr, nvr);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[])
{
    (void)shifts;
    return no_such(instance, "fmi3GetShiftDecimal", vr, nvr);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    (void)counters; (void)resolutions;
    return no_such(instance, "fmi3GetShiftFraction", vr, nvr);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[])
{
    (void)intervals;
    return no_such(instance, "fmi3SetIntervalDecimal", vr, nvr);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)counters; (void)resolutions;
    return no_such(instance, "fmi3SetIntervalFraction", vr, nvr);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[])
{
    (void)shifts;
    return no_such(instance, "fmi3SetShiftDecimal", vr, nvr);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)counters; (void)resolutions;
    return no_such(instance, "fmi3SetShiftFraction", vr, nvr);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    ENTER(fmi3EvaluateDiscreteStates);
    return fmi3OK;                  /* no clocked partitions: nothing to evaluate */
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    int st, next_defined = 0, changed = 0;
    double next = 0.0;
    ME_ENTER(fmi3UpdateDiscreteStates);
    if (!discreteStatesNeedUpdate || !terminateSimulation || !nominalsOfContinuousStatesChanged ||
        !valuesOfContinuousStatesChanged || !nextEventTimeDefined || !nextEventTime)
        return FAIL(inst, TC_ERROR, "fmi3UpdateDiscreteStates: NULL argument");
    st = tc_me_update(inst, &next_defined, &next, &changed, "fmi3UpdateDiscreteStates");
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = (st == TC_OK && changed) ? fmi3True : fmi3False;
    *nextEventTimeDefined = next_defined ? fmi3True : fmi3False;
    *nextEventTime = next;
    return (fmi3Status)st;
}

/* ------------------------------------------------------------------ Model Exchange */
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    ME_ENTER(fmi3EnterContinuousTimeMode);
    inst->phase = TC_CONTINUOUS;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    ME_ENTER(fmi3CompletedIntegratorStep);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!enterEventMode || !terminateSimulation)
        return FAIL(inst, TC_ERROR, "fmi3CompletedIntegratorStep: NULL argument");
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    ME_ENTER(fmi3SetTime);
    return (fmi3Status)tc_me_set_time(inst, time, "fmi3SetTime");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    ME_ENTER(fmi3SetContinuousStates);
    return (fmi3Status)tc_me_set_states(inst, continuousStates, nContinuousStates, "fmi3SetContinuousStates");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates)
{
    ME_ENTER(fmi3GetContinuousStateDerivatives);
    return (fmi3Status)tc_me_derivatives(inst, derivatives, nContinuousStates, "fmi3GetContinuousStateDerivatives");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators)
{
    ME_ENTER(fmi3GetEventIndicators);
    return (fmi3Status)tc_me_indicators(inst, eventIndicators, nEventIndicators, "fmi3GetEventIndicators");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates)
{
    ME_ENTER(fmi3GetContinuousStates);
    return (fmi3Status)tc_me_get_states(inst, continuousStates, nContinuousStates, "fmi3GetContinuousStates");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates)
{
    ME_ENTER(fmi3GetNominalsOfContinuousStates);
    return (fmi3Status)tc_me_nominals(inst, nominals, nContinuousStates, "fmi3GetNominalsOfContinuousStates");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    ME_ENTER(fmi3GetNumberOfEventIndicators);
    if (!nEventIndicators) return FAIL(inst, TC_ERROR, "fmi3GetNumberOfEventIndicators: NULL argument");
    *nEventIndicators = (size_t)tc_me_n_indicators();
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    ME_ENTER(fmi3GetNumberOfContinuousStates);
    if (!nContinuousStates) return FAIL(inst, TC_ERROR, "fmi3GetNumberOfContinuousStates: NULL argument");
    *nContinuousStates = (size_t)TC_MODEL_DEF.n_me_states;
    return fmi3OK;
}

/* ------------------------------------------------------------------ Co-Simulation */
fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    CS_ENTER(fmi3EnterStepMode);
    return fmi3OK;                  /* no event mode in Co-Simulation: always in Step Mode */
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues)
{
    (void)vr; (void)orders; (void)values; (void)nValues;
    if (nvr == 0) { ENTER(fmi3GetOutputDerivatives); return fmi3OK; }
    return not_provided(instance, "fmi3GetOutputDerivatives", "maxOutputDerivativeOrder=0");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime)
{
    int st;
    CS_ENTER(fmi3DoStep);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return FAIL(inst, TC_ERROR, "fmi3DoStep: NULL argument");
    st = tc_do_step(inst, currentCommunicationPoint, communicationStepSize, "fmi3DoStep");
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = inst->time;
    return (fmi3Status)st;
}

/* ------------------------------------------------------------------ Scheduled Execution: none */
fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    (void)clockReference; (void)activationTime;
    return not_provided(instance, "fmi3ActivateModelPartition", "no Scheduled Execution interface");
}
