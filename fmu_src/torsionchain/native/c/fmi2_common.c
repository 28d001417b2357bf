/*
 * fmi2_common.c -- every FMI 2.0 function of torsionchain's native FMUs, model-independent.
 *
 * See fmi2_common.h.  The model (TC_MODEL_OPS) and its variable table (TC_MODEL_DEF) are linked
 * in from other files.  Rules kept here for all models:
 *
 * - A call on a pointer that is not a live instance (NULL, freed, never returned) is refused with
 *   fmi2Error and touches nothing: live instances are kept in a registry (mutex-protected), so a
 *   second fmi2FreeInstance is a no-op, not a double free.  FMU states are kept per instance the
 *   same way; fmi2FreeFMUstate sets the handle to NULL; fmi2GetFMUstate with a handle it returned
 *   before updates that state in place.  fmi2SetFMUstate also takes a live state of another
 *   instance of this FMU (copied under the registry lock, then checked as a deserialized state
 *   is); only its own instance can update, serialize or free it.
 * - A call in a phase where FMI 2.0 does not allow it returns fmi2Error with a message; the
 *   instance is unchanged.
 * - Invalid parameters give fmi2Error at fmi2ExitInitializationMode, with the message the model
 *   writes ("J0 = -1: must be > 0").  A communication step that cannot be taken exactly (h <= 0
 *   or not finite, a currentCommunicationPoint that is not the FMU's time, a non-finite input, a
 *   non-finite result) returns fmi2Discard with the state unchanged; the instance stays usable
 *   and fmi2GetBooleanStatus(fmi2Terminated) says fmi2False.
 * - Model Exchange state events: the model's event indicators (TC_MODEL_OPS.indicators; their
 *   number is the description's numberOfEventIndicators) and its discrete update in
 *   fmi2NewDiscreteStates (TC_MODEL_OPS.me_event); what happened in a step or an event is logged
 *   by the model's report hook.
 * - Messages of status Discard, Error and Fatal are always passed to the logger; the others only
 *   with logging on and their category enabled.  '%' is doubled (loggers take a format).
 * - Serialized states: "TCNFMUS1", format version, total length, a hash of the GUID, the counts,
 *   the numbers, and a 64-bit FNV-1a checksum of all bytes before it; anything that does not
 *   match, or holds a state no run can reach (non-finite state, invalid parameters), is refused.
 *   Every number is stored little-endian with a fixed width (int32, uint32, uint64, IEEE 754
 *   binary64), whatever the machine: the bytes are the same on Linux, Windows and aarch64, so a
 *   state serialized on one platform deserializes on another.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_common.h"

/* the registry lock: a POSIX mutex, or on Windows a slim reader/writer lock (static init,
   Vista and later; used exclusively, as the mutex) */
#if defined(_WIN32)
#define WIN32_LEAN_AND_MEAN
#include <windows.h>
static SRWLOCK registry_lock = SRWLOCK_INIT;
#define LOCK() AcquireSRWLockExclusive(&registry_lock)
#define UNLOCK() ReleaseSRWLockExclusive(&registry_lock)
#else
#include <pthread.h>
static pthread_mutex_t registry_lock = PTHREAD_MUTEX_INITIALIZER;
#define LOCK() pthread_mutex_lock(&registry_lock)
#define UNLOCK() pthread_mutex_unlock(&registry_lock)
#endif

/* 64-bit tags of live instances and states: uint64_t, since unsigned long has 32 bits on
   Windows (LLP64) */
#define TC_INSTANCE_MAGIC UINT64_C(0x7463696e73746e31)
#define TC_STATE_MAGIC UINT64_C(0x74637374617465)
#define TC_SER_MAGIC "TCNFMUS1"
#define TC_SER_VERSION 1u

const char *const TC_CATEGORY_NAMES[TC_N_CATS] = {
    "logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal", "logInfo", "logAll"};

static const char *const PHASE_NAMES[TC_N_PHASES] = {
    "instantiated", "initialization", "step", "event", "continuous-time", "terminated",
    "initialization failed"};

typedef struct tc_state {
    uint64_t magic;
    struct tc_state *next;
    fmi2Type type;
    int phase, last_step_status, n_extra;
    double start_time, time;
    double *values, *dvalues, *x, *extra;
    char init_error[TC_MSG];
} tc_state;

/* ------------------------------------------------------------------ registry */
typedef struct reg_node { tc_instance *inst; struct reg_node *next; } reg_node;
static reg_node *registry;

static void registry_add(tc_instance *inst, reg_node *node)
{
    LOCK();
    node->inst = inst;
    node->next = registry;
    registry = node;
    UNLOCK();
}

static reg_node *registry_remove(const void *p)
{
    reg_node **pp, *found = NULL;
    LOCK();
    for (pp = &registry; *pp; pp = &(*pp)->next) {
        if ((void *)(*pp)->inst == p) {
            found = *pp;
            *pp = found->next;
            break;
        }
    }
    UNLOCK();
    return found;
}

static tc_instance *registry_find(const void *p)
{
    reg_node *n;
    tc_instance *found = NULL;
    if (!p) return NULL;
    LOCK();
    for (n = registry; n; n = n->next)
        if ((void *)n->inst == p) { found = n->inst; break; }
    UNLOCK();
    return (found && found->magic == TC_INSTANCE_MAGIC) ? found : NULL;
}

/* ------------------------------------------------------------------ logging */
void tc_format_double(char *buf, size_t n, double v)
{
    /* Python's repr(float): the shortest digits that read back exactly, positional for
       1e-4 <= |v| < 1e16 ("-1.0", "60000.0", "0.001"), else "1e-05", "1.5e+16"; "nan", "inf" */
    char e[40], digits[24], out[64];
    int prec, exp10, nd = 0, k, pos = 0;
    const char *p;
    if (isnan(v)) { snprintf(buf, n, "nan"); return; }
    if (isinf(v)) { snprintf(buf, n, v > 0 ? "inf" : "-inf"); return; }
    if (v == 0.0) { snprintf(buf, n, signbit(v) ? "-0.0" : "0.0"); return; }
    for (prec = 0; prec <= 16; prec++) {
        snprintf(e, sizeof e, "%.*e", prec, v);
        if (strtod(e, NULL) == v) break;
    }
    for (p = e; *p && *p != 'e'; p++)
        if (*p >= '0' && *p <= '9' && nd < 20) digits[nd++] = *p;
    digits[nd] = '\0';
    exp10 = atoi(p + 1);
    while (nd > 1 && digits[nd - 1] == '0') digits[--nd] = '\0';
    if (v < 0) out[pos++] = '-';
    if (exp10 >= -4 && exp10 < 16) {
        if (exp10 < 0) {
            out[pos++] = '0'; out[pos++] = '.';
            for (k = 0; k < -exp10 - 1; k++) out[pos++] = '0';
            for (k = 0; k < nd; k++) out[pos++] = digits[k];
        } else {
            for (k = 0; k <= exp10; k++) out[pos++] = k < nd ? digits[k] : '0';
            out[pos++] = '.';
            if (nd > exp10 + 1) for (k = exp10 + 1; k < nd; k++) out[pos++] = digits[k];
            else out[pos++] = '0';
        }
        out[pos] = '\0';
    } else {
        out[pos++] = digits[0];
        if (nd > 1) { out[pos++] = '.'; for (k = 1; k < nd; k++) out[pos++] = digits[k]; }
        snprintf(out + pos, sizeof out - (size_t)pos, "e%c%02d", exp10 < 0 ? '-' : '+', exp10 < 0 ? -exp10 : exp10);
    }
    snprintf(buf, n, "%s", out);
}

static void emit(const fmi2CallbackFunctions *cb, const char *instance_name, fmi2Status status,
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
    cb->logger(cb->componentEnvironment, instance_name, status, category, esc);
}

void tc_log(tc_instance *inst, fmi2Status status, int category, const char *fmt, ...)
{
    char text[TC_MSG], line[TC_MSG + 128];
    va_list ap;
    int wanted;
    if (status >= fmi2Discard) wanted = 1;
    else wanted = inst->logging_on && ((inst->categories >> category) & 1u ||
                                       (inst->categories >> TC_CAT_ALL) & 1u);
    if (!wanted) return;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    snprintf(line, sizeof line, "%s (%s): %s", TC_MODEL_DEF.model_identifier, inst->name, text);
    emit(&inst->cb, inst->name, status, TC_CATEGORY_NAMES[category], line);
}

static int status_category(fmi2Status s)
{
    switch (s) {
    case fmi2Warning: return TC_CAT_WARNING;
    case fmi2Discard: return TC_CAT_DISCARD;
    case fmi2Error: return TC_CAT_ERROR;
    case fmi2Fatal: return TC_CAT_FATAL;
    default: return TC_CAT_INFO;
    }
}

#define FAIL(inst, st, ...) (tc_log((inst), (st), status_category(st), __VA_ARGS__), (st))

/* phase masks */
#define P(x) (1u << (x))
#define ANY 0xffffu
#define LIVE (P(TC_STEP) | P(TC_EVENT) | P(TC_CONTINUOUS))
#define BUILT (LIVE | P(TC_TERMINATED))

static tc_instance *enter(fmi2Component c, const char *fname, unsigned mask, fmi2Status *st)
{
    tc_instance *inst = registry_find(c);
    if (!inst) { *st = fmi2Error; return NULL; }
    if (!((mask >> inst->phase) & 1u)) {
        *st = FAIL(inst, fmi2Error, "%s called in phase '%s', where it is not allowed; refused",
                   fname, PHASE_NAMES[inst->phase]);
        return NULL;
    }
    *st = fmi2OK;
    return inst;
}

#define ENTER(fname, mask)                                       \
    fmi2Status st_;                                              \
    tc_instance *inst = enter(c, fname, (mask), &st_);           \
    if (!inst) return st_

static fmi2Status need_type(tc_instance *inst, fmi2Type type, const char *fname)
{
    if (inst->type == type) return fmi2OK;
    return FAIL(inst, fmi2Error, "%s is a %s function; this instance is %s", fname,
                type == fmi2ModelExchange ? "Model Exchange" : "Co-Simulation",
                inst->type == fmi2ModelExchange ? "Model Exchange" : "Co-Simulation");
}

/* ------------------------------------------------------------------ basics */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    size_t i;
    int k;
    unsigned mask = 0;
    ENTER("fmi2SetDebugLogging", ANY);
    if (nCategories > 0 && !categories)
        return FAIL(inst, fmi2Error, "fmi2SetDebugLogging: categories is NULL");
    for (i = 0; i < nCategories; i++) {
        int found = -1;
        for (k = 0; k < TC_N_CATS; k++)
            if (categories[i] && !strcmp(categories[i], TC_CATEGORY_NAMES[k])) found = k;
        if (found < 0)
            return FAIL(inst, fmi2Error, "fmi2SetDebugLogging: unknown log category '%s'",
                        categories[i] ? categories[i] : "(null)");
        mask |= 1u << found;
    }
    inst->logging_on = loggingOn ? 1 : 0;
    inst->categories = nCategories ? mask : (1u << TC_N_CATS) - 1u;
    return fmi2OK;
}

static void set_starts(tc_instance *inst)
{
    int i;
    for (i = 0; i < TC_MODEL_DEF.n_vars; i++) {
        inst->values[i] = TC_MODEL_DEF.vars[i].start;
        inst->dvalues[i] = 0.0;
    }
    memset(inst->x, 0, sizeof(double) * (size_t)(inst->n_state > 0 ? inst->n_state : 1));
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    tc_instance *inst;
    reg_node *node;
    const char *name = instanceName ? instanceName : "?";
    int nv = TC_MODEL_DEF.n_vars, ns = TC_MODEL_OPS.n_state(&TC_MODEL_DEF);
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
        emit(functions, name, fmi2Error, "logStatusError", msg);
        return NULL;
    }
    inst = (tc_instance *)calloc(1, sizeof *inst);
    node = (reg_node *)calloc(1, sizeof *node);
    if (inst) {
        inst->name = (char *)malloc(strlen(instanceName) + 1);
        inst->values = (double *)calloc((size_t)nv + 1, sizeof(double));
        inst->dvalues = (double *)calloc((size_t)nv + 1, sizeof(double));
        inst->x = (double *)calloc((size_t)ns + 1, sizeof(double));
    }
    if (!inst || !node || !inst->name || !inst->values || !inst->dvalues || !inst->x) {
        if (inst) { free(inst->name); free(inst->values); free(inst->dvalues); free(inst->x); }
        free(inst);
        free(node);
        emit(functions, name, fmi2Fatal, "logStatusFatal", "fmi2Instantiate: out of memory");
        return NULL;
    }
    strcpy(inst->name, instanceName);
    inst->magic = TC_INSTANCE_MAGIC;
    inst->type = fmuType;
    if (functions) inst->cb = *functions;
    inst->logging_on = loggingOn ? 1 : 0;
    inst->categories = (1u << TC_N_CATS) - 1u;
    inst->n_state = ns;
    inst->phase = TC_INSTANTIATED;
    set_starts(inst);
    registry_add(inst, node);
    return inst;
}

static void free_states(tc_instance *inst)
{
    tc_state *s = inst->states, *nx;
    while (s) {
        nx = s->next;
        s->magic = 0;
        free(s);
        s = nx;
    }
    inst->states = NULL;
}

void fmi2FreeInstance(fmi2Component c)
{
    reg_node *node = registry_remove(c);
    tc_instance *inst;
    if (!node) return;           /* not a live instance (e.g. freed twice): nothing to do */
    inst = node->inst;
    free(node);
    free_states(inst);
    if (inst->model) TC_MODEL_OPS.free_model(inst->model);
    inst->magic = 0;
    free(inst->name);
    free(inst->values);
    free(inst->dvalues);
    free(inst->x);
    free(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    ENTER("fmi2SetupExperiment", P(TC_INSTANTIATED));
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!isfinite(startTime))
        return FAIL(inst, fmi2Error, "fmi2SetupExperiment: startTime = %g must be finite; refused", startTime);
    inst->start_time = inst->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    ENTER("fmi2EnterInitializationMode", P(TC_INSTANTIATED));
    inst->phase = TC_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    char msg[TC_MSG] = "";
    void *model = NULL;
    ENTER("fmi2ExitInitializationMode", P(TC_INITIALIZATION));
    if (TC_MODEL_OPS.build(&TC_MODEL_DEF, inst->values, &model, inst->x, msg, sizeof msg) != 0) {
        inst->phase = TC_FAILED;
        snprintf(inst->init_error, sizeof inst->init_error, "%s", msg);
        return FAIL(inst, fmi2Error, "invalid parameter: %s; fmi2ExitInitializationMode failed", msg);
    }
    if (inst->model) TC_MODEL_OPS.free_model(inst->model);
    inst->model = model;
    inst->time = inst->start_time;
    inst->init_error[0] = '\0';
    inst->phase = inst->type == fmi2CoSimulation ? TC_STEP : TC_EVENT;
    TC_MODEL_OPS.summary(&TC_MODEL_DEF, model, msg, sizeof msg);
    tc_log(inst, fmi2OK, TC_CAT_INFO, "%s", msg);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    ENTER("fmi2Terminate", LIVE);
    inst->phase = TC_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    ENTER("fmi2Reset", ANY);
    if (inst->model) TC_MODEL_OPS.free_model(inst->model);
    inst->model = NULL;
    set_starts(inst);
    inst->start_time = inst->time = 0.0;
    inst->init_error[0] = '\0';
    inst->last_step_status = fmi2OK;
    inst->phase = TC_INSTANTIATED;
    return fmi2OK;
}

/* ------------------------------------------------------------------ variables */
static fmi2Status check_vrs_typed(tc_instance *inst, const fmi2ValueReference vr[], size_t nvr,
                                  const void *values, const char *fname, int integer)
{
    size_t i;
    if (nvr == 0) return fmi2OK;
    if (!vr || !values) return FAIL(inst, fmi2Error, "%s: NULL array with nvr = %lu", fname, (unsigned long)nvr);
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= (fmi2ValueReference)TC_MODEL_DEF.n_vars)
            return FAIL(inst, fmi2Error, "%s: invalid value reference %u (valid: 0..%d); nothing done",
                        fname, (unsigned)vr[i], TC_MODEL_DEF.n_vars - 1);
        if (integer >= 0 && TC_MODEL_DEF.vars[vr[i]].integer != integer)
            return FAIL(inst, fmi2Error, "%s: %s is %s variable; nothing done", fname,
                        TC_MODEL_DEF.vars[vr[i]].name, integer ? "not an Integer" : "an Integer");
    }
    return fmi2OK;
}

static fmi2Status check_vrs(tc_instance *inst, const fmi2ValueReference vr[], size_t nvr,
                            const void *values, const char *fname)
{
    return check_vrs_typed(inst, vr, nvr, values, fname, -1);
}

/* the values of vr (parameters, inputs; outputs and locals from the state), checked before */
static fmi2Status read_values(tc_instance *inst, const fmi2ValueReference vr[], size_t nvr, double value[],
                              const char *fname)
{
    size_t i;
    void *provisional = NULL;
    const void *model;
    const double *x;
    double *x0 = NULL;
    model = inst->model;
    x = inst->x;
    if (inst->phase == TC_INSTANTIATED || inst->phase == TC_INITIALIZATION || inst->phase == TC_FAILED) {
        /* before initialization: the outputs of the start values (NaN where they are invalid) */
        char msg[TC_MSG];
        x0 = (double *)calloc((size_t)inst->n_state + 1, sizeof(double));
        if (!x0) return FAIL(inst, fmi2Error, "%s: out of memory", fname);
        if (TC_MODEL_OPS.build(&TC_MODEL_DEF, inst->values, &provisional, x0, msg, sizeof msg) != 0)
            provisional = NULL;
        model = provisional;
        x = x0;
    }
    for (i = 0; i < nvr; i++) {
        int causality = TC_MODEL_DEF.vars[vr[i]].causality;
        if (causality == TC_PARAMETER || causality == TC_INPUT) value[i] = inst->values[vr[i]];
        else value[i] = model ? TC_MODEL_OPS.output(&TC_MODEL_DEF, model, inst->values, x, inst->time, (int)vr[i]) : NAN;
    }
    if (provisional) TC_MODEL_OPS.free_model(provisional);
    free(x0);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    fmi2Status st;
    ENTER("fmi2GetReal", ANY);
    if ((st = check_vrs_typed(inst, vr, nvr, value, "fmi2GetReal", 0)) != fmi2OK) return st;
    return read_values(inst, vr, nvr, value, "fmi2GetReal");
}

static fmi2Status set_values(tc_instance *inst, const fmi2ValueReference vr[], size_t nvr, const double value[])
{
    size_t i;
    fmi2Status result = fmi2OK;
    for (i = 0; i < nvr; i++) {               /* check everything before changing anything */
        const tc_var *v = &TC_MODEL_DEF.vars[vr[i]];
        if (v->causality == TC_OUTPUT || v->causality == TC_LOCAL)
            return FAIL(inst, fmi2Error, "%s is an output and cannot be set; fmi2SetReal refused", v->name);
        if (v->causality == TC_PARAMETER && inst->phase != TC_INSTANTIATED && inst->phase != TC_INITIALIZATION) {
            char buf[32];
            tc_format_double(buf, sizeof buf, value[i]);
            return FAIL(inst, fmi2Error, "parameter %s is fixed after initialization; fmi2Set%s(%s = %s) refused",
                        v->name, v->integer ? "Integer" : "Real", v->name, buf);
        }
    }
    for (i = 0; i < nvr; i++) {
        const tc_var *v = &TC_MODEL_DEF.vars[vr[i]];
        inst->values[vr[i]] = value[i];
        if (v->causality == TC_INPUT && !isfinite(value[i])) {
            char buf[32];
            tc_format_double(buf, sizeof buf, value[i]);
            result = FAIL(inst, fmi2Warning, "input %s = %s is not finite; the next step will be discarded "
                          "unless it is set to a finite value", v->name, buf);
        }
    }
    return result;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    fmi2Status st;
    ENTER("fmi2SetReal", P(TC_INSTANTIATED) | P(TC_INITIALIZATION) | LIVE);
    if ((st = check_vrs_typed(inst, vr, nvr, value, "fmi2SetReal", 0)) != fmi2OK) return st;
    return set_values(inst, vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    size_t i;
    fmi2Status st;
    double v[64];
    ENTER("fmi2GetInteger", ANY);
    if ((st = check_vrs_typed(inst, vr, nvr, value, "fmi2GetInteger", 1)) != fmi2OK) return st;
    if (nvr > 64) return FAIL(inst, fmi2Error, "fmi2GetInteger: at most 64 values per call");
    if ((st = read_values(inst, vr, nvr, v, "fmi2GetInteger")) != fmi2OK) return st;
    for (i = 0; i < nvr; i++) value[i] = isfinite(v[i]) ? (fmi2Integer)v[i] : 0;   /* Integer outputs too */
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    size_t i;
    fmi2Status st;
    double v[64];
    ENTER("fmi2SetInteger", P(TC_INSTANTIATED) | P(TC_INITIALIZATION) | LIVE);
    if ((st = check_vrs_typed(inst, vr, nvr, value, "fmi2SetInteger", 1)) != fmi2OK) return st;
    if (nvr > 64) return FAIL(inst, fmi2Error, "fmi2SetInteger: at most 64 values per call");
    for (i = 0; i < nvr; i++) v[i] = (double)value[i];
    return set_values(inst, vr, nvr, v);
}

#define NO_SUCH(fname, ctype, arrname)                                                           \
    fmi2Status fname(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, ctype arrname[]) \
    {                                                                                            \
        ENTER(#fname, ANY);                                                                      \
        (void)vr; (void)arrname;                                                                 \
        if (nvr == 0) return fmi2OK;                                                             \
        return FAIL(inst, fmi2Error, "%s: this FMU has no variables of this type (value reference %u)", \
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
    ENTER("fmi2GetDirectionalDerivative", ANY);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return FAIL(inst, fmi2Error, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative=false)");
}

/* ------------------------------------------------------------------ FMU state */
static tc_state *state_alloc(void)
{
    size_t nv = (size_t)TC_MODEL_DEF.n_vars, ns = (size_t)TC_MODEL_OPS.n_state(&TC_MODEL_DEF);
    size_t ne = (size_t)TC_MODEL_OPS.max_extra;
    tc_state *s = (tc_state *)calloc(1, sizeof(tc_state) + sizeof(double) * (2 * nv + ns + ne + 1));
    if (!s) return NULL;
    s->values = (double *)(s + 1);
    s->dvalues = s->values + nv;
    s->x = s->dvalues + nv;
    s->extra = s->x + ns;
    s->magic = TC_STATE_MAGIC;
    return s;
}

static int owns_state(const tc_instance *inst, const tc_state *s)
{
    const tc_state *p;
    for (p = inst->states; p; p = p->next)
        if (p == s) return 1;
    return 0;
}

static void snapshot(const tc_instance *inst, tc_state *s)
{
    size_t nv = (size_t)TC_MODEL_DEF.n_vars;
    s->type = inst->type;
    s->phase = inst->phase;
    s->last_step_status = inst->last_step_status;
    s->start_time = inst->start_time;
    s->time = inst->time;
    memcpy(s->values, inst->values, nv * sizeof(double));
    memcpy(s->dvalues, inst->dvalues, nv * sizeof(double));
    memcpy(s->x, inst->x, (size_t)inst->n_state * sizeof(double));
    s->n_extra = inst->model ? TC_MODEL_OPS.save_extra(inst->model, s->extra, TC_MODEL_OPS.max_extra) : 0;
    memcpy(s->init_error, inst->init_error, sizeof s->init_error);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    tc_state *s;
    ENTER("fmi2GetFMUstate", ANY);
    if (!FMUstate) return FAIL(inst, fmi2Error, "fmi2GetFMUstate: FMUstate is NULL");
    s = (tc_state *)*FMUstate;
    if (s && !owns_state(inst, s))
        return FAIL(inst, fmi2Error, "fmi2GetFMUstate: *FMUstate is not a state of this instance "
                    "(pass NULL for a new one)");
    if (!s && !(s = state_alloc())) return FAIL(inst, fmi2Error, "fmi2GetFMUstate: out of memory");
    LOCK();                         /* another instance may be copying its states (fmi2SetFMUstate) */
    if (!*FMUstate) {
        s->next = inst->states;
        inst->states = s;
    }
    snapshot(inst, s);
    UNLOCK();
    *FMUstate = s;
    return fmi2OK;
}

/* check a state for what no run can reach; build its model; 0 on success */
static int state_model(const tc_instance *inst, const tc_state *s, void **model, char *msg, size_t n)
{
    int i, built = s->phase == TC_STEP || s->phase == TC_EVENT || s->phase == TC_CONTINUOUS ||
                   s->phase == TC_TERMINATED;
    double *x0;
    *model = NULL;
    if (s->phase < 0 || s->phase >= TC_N_PHASES) { snprintf(msg, n, "unknown phase %d", s->phase); return 1; }
    if (s->type != inst->type) { snprintf(msg, n, "state of the other interface type"); return 1; }
    if ((s->phase == TC_STEP && s->type != fmi2CoSimulation) ||
        ((s->phase == TC_EVENT || s->phase == TC_CONTINUOUS) && s->type != fmi2ModelExchange)) {
        snprintf(msg, n, "phase '%s' does not belong to this interface type", PHASE_NAMES[s->phase]);
        return 1;
    }
    for (i = 0; i < inst->n_state; i++)
        if (!isfinite(s->x[i])) { snprintf(msg, n, "state vector holds non-finite values"); return 1; }
    if (!isfinite(s->start_time) || (built && !isfinite(s->time))) {
        snprintf(msg, n, "non-finite time"); return 1;
    }
    for (i = 0; i < TC_MODEL_DEF.n_vars; i++)
        if (!isfinite(s->dvalues[i])) { snprintf(msg, n, "non-finite input derivative"); return 1; }
    if (s->n_extra < 0 || s->n_extra > TC_MODEL_OPS.max_extra) { snprintf(msg, n, "bad extra state"); return 1; }
    for (i = 0; i < s->n_extra; i++)
        if (!(isfinite(s->extra[i]) && s->extra[i] > 0)) { snprintf(msg, n, "bad step-size cache"); return 1; }
    if (memchr(s->init_error, '\0', sizeof s->init_error) == NULL) { snprintf(msg, n, "bad init_error"); return 1; }
    if (!built) return 0;
    x0 = (double *)calloc((size_t)inst->n_state + 1, sizeof(double));
    if (!x0) { snprintf(msg, n, "out of memory"); return 1; }
    i = TC_MODEL_OPS.build(&TC_MODEL_DEF, s->values, model, x0, msg, n);
    free(x0);
    if (i != 0) {
        char why[TC_MSG];
        snprintf(why, sizeof why, "%s", msg);
        snprintf(msg, n, "state holds invalid parameters: %.400s", why);
        *model = NULL;
        return 1;
    }
    if (TC_MODEL_OPS.check_state && TC_MODEL_OPS.check_state(&TC_MODEL_DEF, *model, s->x, msg, n)) {
        TC_MODEL_OPS.free_model(*model);
        *model = NULL;
        return 1;
    }
    return 0;
}

/* a copy of s (a live state of another instance of this model) into a new, unlinked state;
   NULL if s is not one.  Under the registry lock: the other instance cannot free s meanwhile. */
static tc_state *copy_foreign_state(const tc_instance *inst, const tc_state *s)
{
    tc_state *copy = state_alloc();
    reg_node *node;
    int found = 0;
    if (!copy) return NULL;
    LOCK();
    for (node = registry; node && !found; node = node->next)
        if (node->inst != inst && node->inst->magic == TC_INSTANCE_MAGIC && owns_state(node->inst, s)) found = 1;
    if (found) {
        copy->type = s->type; copy->phase = s->phase; copy->last_step_status = s->last_step_status;
        copy->n_extra = s->n_extra; copy->start_time = s->start_time; copy->time = s->time;
        memcpy(copy->values, s->values, sizeof(double) * (2 * (size_t)TC_MODEL_DEF.n_vars +
               (size_t)inst->n_state + (size_t)TC_MODEL_OPS.max_extra + 1));
        memcpy(copy->init_error, s->init_error, sizeof copy->init_error);
    }
    UNLOCK();
    if (!found) { free(copy); return NULL; }
    return copy;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    tc_state *s = (tc_state *)FMUstate, *foreign = NULL;
    void *model = NULL;
    char msg[TC_MSG] = "";
    size_t nv = (size_t)TC_MODEL_DEF.n_vars;
    ENTER("fmi2SetFMUstate", ANY);
    /* a state of another instance of this model (the same binary, so the same GUID and sizes) is
       taken as a deserialized one would be: copied, checked, its model built from its parameters */
    if (s && !owns_state(inst, s) && !(s = foreign = copy_foreign_state(inst, s)))
        return FAIL(inst, fmi2Error, "fmi2SetFMUstate: not a live state of an instance of this FMU; refused");
    if (!s)
        return FAIL(inst, fmi2Error, "fmi2SetFMUstate: the state is NULL; refused");
    if (state_model(inst, s, &model, msg, sizeof msg) != 0) {
        free(foreign);
        return FAIL(inst, fmi2Error, "fmi2SetFMUstate refused: %s", msg);
    }
    if (model && TC_MODEL_OPS.restore_extra(&TC_MODEL_DEF, model, inst->model, s->extra, s->n_extra,
                                            msg, sizeof msg) != 0) {
        TC_MODEL_OPS.free_model(model);
        free(foreign);
        return FAIL(inst, fmi2Error, "fmi2SetFMUstate refused: %s", msg);
    }
    if (inst->model) TC_MODEL_OPS.free_model(inst->model);
    inst->model = model;
    inst->phase = s->phase;
    inst->last_step_status = s->last_step_status;
    inst->start_time = s->start_time;
    inst->time = s->time;
    memcpy(inst->values, s->values, nv * sizeof(double));
    memcpy(inst->dvalues, s->dvalues, nv * sizeof(double));
    memcpy(inst->x, s->x, (size_t)inst->n_state * sizeof(double));
    memcpy(inst->init_error, s->init_error, sizeof inst->init_error);
    free(foreign);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    tc_state **pp;
    ENTER("fmi2FreeFMUstate", ANY);
    if (!FMUstate || !*FMUstate) return fmi2OK;
    LOCK();                         /* another instance may be copying its states (fmi2SetFMUstate) */
    for (pp = &inst->states; *pp; pp = &(*pp)->next) {
        if (*pp == (tc_state *)*FMUstate) {
            tc_state *s = *pp;
            *pp = s->next;
            s->magic = 0;
            free(s);
            UNLOCK();
            *FMUstate = NULL;
            return fmi2OK;
        }
    }
    UNLOCK();
    return FAIL(inst, fmi2Error, "fmi2FreeFMUstate: not a live state of this instance (freed twice?); refused");
}

/* serialization */
static uint64_t fnv1a(const unsigned char *p, size_t n)
{
    uint64_t h = 1469598103934665603ULL;
    size_t i;
    for (i = 0; i < n; i++) { h ^= p[i]; h *= 1099511628211ULL; }
    return h;
}

#define SER_HEAD 24                 /* magic 8, version 4, length 4, guid hash 8 */
#define SER_INTS 7                  /* type, phase, n_vars, n_state, n_extra, last status, error length */

static size_t ser_size(const tc_state *s, int n_state)
{
    size_t nv = (size_t)TC_MODEL_DEF.n_vars;
    return SER_HEAD + SER_INTS * 4 + sizeof(double) * (2 + 2 * nv + (size_t)n_state + (size_t)s->n_extra)
           + strlen(s->init_error) + 8;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    ENTER("fmi2SerializedFMUstateSize", ANY);
    if (!size || !FMUstate || !owns_state(inst, (tc_state *)FMUstate))
        return FAIL(inst, fmi2Error, "fmi2SerializedFMUstateSize: not a live state of this instance");
    *size = ser_size((tc_state *)FMUstate, inst->n_state);
    return fmi2OK;
}

static unsigned char *put(unsigned char *p, const void *src, size_t n)
{
    memcpy(p, src, n);
    return p + n;
}

/* fixed-width little-endian numbers, independent of the machine's byte order */
static unsigned char *put_u32(unsigned char *p, uint32_t v)
{
    int k;
    for (k = 0; k < 4; k++) p[k] = (unsigned char)(v >> (8 * k));
    return p + 4;
}

static unsigned char *put_u64(unsigned char *p, uint64_t v)
{
    int k;
    for (k = 0; k < 8; k++) p[k] = (unsigned char)(v >> (8 * k));
    return p + 8;
}

static unsigned char *put_doubles(unsigned char *p, const double *v, size_t n)
{
    size_t i;
    uint64_t bits;
    for (i = 0; i < n; i++) { memcpy(&bits, &v[i], 8); p = put_u64(p, bits); }
    return p;
}

static uint32_t get_u32(const unsigned char *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static uint64_t get_u64(const unsigned char *p)
{
    return (uint64_t)get_u32(p) | (uint64_t)get_u32(p + 4) << 32;
}

static size_t get_doubles(double *v, const unsigned char *p, size_t n)
{
    size_t i;
    uint64_t bits;
    for (i = 0; i < n; i++) { bits = get_u64(p + 8 * i); memcpy(&v[i], &bits, 8); }
    return 8 * n;
}

static uint64_t guid_hash(void)
{
    return fnv1a((const unsigned char *)TC_MODEL_DEF.guid, strlen(TC_MODEL_DEF.guid));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    const tc_state *s = (const tc_state *)FMUstate;
    unsigned char *p = (unsigned char *)serializedState;
    size_t need, nv = (size_t)TC_MODEL_DEF.n_vars;
    int32_t ints[SER_INTS];
    int k;
    ENTER("fmi2SerializeFMUstate", ANY);
    if (!s || !owns_state(inst, s) || !serializedState)
        return FAIL(inst, fmi2Error, "fmi2SerializeFMUstate: not a live state of this instance");
    need = ser_size(s, inst->n_state);
    if (size < need)
        return FAIL(inst, fmi2Error, "fmi2SerializeFMUstate: buffer of %lu bytes, need %lu",
                    (unsigned long)size, (unsigned long)need);
    p = put(p, TC_SER_MAGIC, 8);
    p = put_u32(p, TC_SER_VERSION);
    p = put_u32(p, (uint32_t)need);
    p = put_u64(p, guid_hash());
    ints[0] = (int32_t)s->type; ints[1] = s->phase; ints[2] = (int32_t)nv; ints[3] = inst->n_state;
    ints[4] = s->n_extra; ints[5] = s->last_step_status; ints[6] = (int32_t)strlen(s->init_error);
    for (k = 0; k < SER_INTS; k++) p = put_u32(p, (uint32_t)ints[k]);
    p = put_doubles(p, &s->start_time, 1);
    p = put_doubles(p, &s->time, 1);
    p = put_doubles(p, s->values, nv);
    p = put_doubles(p, s->dvalues, nv);
    p = put_doubles(p, s->x, (size_t)inst->n_state);
    p = put_doubles(p, s->extra, (size_t)s->n_extra);
    p = put(p, s->init_error, (size_t)ints[6]);
    put_u64(p, fnv1a((const unsigned char *)serializedState, (size_t)(p - (unsigned char *)serializedState)));
    return fmi2OK;
}

static const char *parse_serialized(const tc_instance *inst, const unsigned char *b, size_t size, tc_state *s)
{
    int32_t ints[SER_INTS];
    int k;
    size_t nv = (size_t)TC_MODEL_DEF.n_vars, off = SER_HEAD + 4 * SER_INTS, need;
    if (size < off + 8 || memcmp(b, TC_SER_MAGIC, 8) != 0) return "not a serialized state of this FMU (bad header)";
    if (get_u32(b + 8) != TC_SER_VERSION) return "unknown serialization format version";
    if ((size_t)get_u32(b + 12) != size) return "length does not match (truncated or padded bytes)";
    if (get_u64(b + size - 8) != fnv1a(b, size - 8)) return "corrupted (checksum mismatch)";
    if (get_u64(b + 16) != guid_hash()) return "state of another FMU or build (GUID differs)";
    for (k = 0; k < SER_INTS; k++) ints[k] = (int32_t)get_u32(b + SER_HEAD + 4 * k);
    if ((size_t)ints[2] != nv || ints[3] != inst->n_state) return "state sizes do not match this model";
    if (ints[4] < 0 || ints[4] > TC_MODEL_OPS.max_extra || ints[6] < 0 || ints[6] >= TC_MSG) return "bad counts";
    need = off + 8 * (2 + 2 * nv + (size_t)ints[3] + (size_t)ints[4]) + (size_t)ints[6] + 8;
    if (need != size) return "length does not match the counts";
    s->type = (fmi2Type)ints[0]; s->phase = ints[1]; s->n_extra = ints[4]; s->last_step_status = ints[5];
    if (s->last_step_status < fmi2OK || s->last_step_status > fmi2Pending) return "bad step status";
    off += get_doubles(&s->start_time, b + off, 1);
    off += get_doubles(&s->time, b + off, 1);
    off += get_doubles(s->values, b + off, nv);
    off += get_doubles(s->dvalues, b + off, nv);
    off += get_doubles(s->x, b + off, (size_t)ints[3]);
    off += get_doubles(s->extra, b + off, (size_t)ints[4]);
    memset(s->init_error, 0, sizeof s->init_error);
    memcpy(s->init_error, b + off, (size_t)ints[6]);
    return NULL;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    tc_state *s;
    const char *why;
    char msg[TC_MSG];
    void *model = NULL;
    ENTER("fmi2DeSerializeFMUstate", ANY);
    if (!FMUstate || (!serializedState && size))
        return FAIL(inst, fmi2Error, "fmi2DeSerializeFMUstate: NULL argument");
    if (*FMUstate && !owns_state(inst, (tc_state *)*FMUstate))
        return FAIL(inst, fmi2Error, "fmi2DeSerializeFMUstate: *FMUstate is not a state of this instance");
    if (!(s = state_alloc())) return FAIL(inst, fmi2Error, "fmi2DeSerializeFMUstate: out of memory");
    why = serializedState ? parse_serialized(inst, (const unsigned char *)serializedState, size, s)
                          : "no bytes";
    if (!why && state_model(inst, s, &model, msg, sizeof msg) != 0) why = msg;
    if (model) TC_MODEL_OPS.free_model(model);
    if (why) {
        fmi2Status st = FAIL(inst, fmi2Error, "fmi2DeSerializeFMUstate refused the bytes (%lu): %s",
                             (unsigned long)size, why);
        free(s);
        return st;
    }
    if (*FMUstate) {                /* update the handle given, in place */
        tc_state *old = (tc_state *)*FMUstate;
        tc_state *next = old->next;
        size_t total = sizeof(double) * (2 * (size_t)TC_MODEL_DEF.n_vars + (size_t)inst->n_state +
                                         (size_t)TC_MODEL_OPS.max_extra + 1);
        LOCK();
        old->type = s->type; old->phase = s->phase; old->last_step_status = s->last_step_status;
        old->n_extra = s->n_extra; old->start_time = s->start_time; old->time = s->time;
        memcpy(old->values, s->values, total);
        memcpy(old->init_error, s->init_error, sizeof old->init_error);
        old->next = next;
        UNLOCK();
        free(s);
        return fmi2OK;
    }
    LOCK();
    s->next = inst->states;
    inst->states = s;
    UNLOCK();
    *FMUstate = s;
    return fmi2OK;
}

/* ------------------------------------------------------------------ Co-Simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    size_t i;
    fmi2Status st;
    ENTER("fmi2SetRealInputDerivatives", P(TC_INSTANTIATED) | P(TC_INITIALIZATION) | P(TC_STEP));
    if ((st = need_type(inst, fmi2CoSimulation, "fmi2SetRealInputDerivatives")) != fmi2OK) return st;
    if ((st = check_vrs(inst, vr, nvr, value, "fmi2SetRealInputDerivatives")) != fmi2OK) return st;
    if (nvr && !order) return FAIL(inst, fmi2Error, "fmi2SetRealInputDerivatives: order is NULL");
    for (i = 0; i < nvr; i++) {
        if (TC_MODEL_DEF.vars[vr[i]].causality != TC_INPUT)
            return FAIL(inst, fmi2Error, "fmi2SetRealInputDerivatives: %s is not an input",
                        TC_MODEL_DEF.vars[vr[i]].name);
        if (order[i] != 1)
            return FAIL(inst, fmi2Error, "fmi2SetRealInputDerivatives: order %d of %s not supported "
                        "(first-order hold only)", (int)order[i], TC_MODEL_DEF.vars[vr[i]].name);
        if (!isfinite(value[i]))
            return FAIL(inst, fmi2Error, "fmi2SetRealInputDerivatives: d(%s)/dt = %g is not finite; refused",
                        TC_MODEL_DEF.vars[vr[i]].name, value[i]);
    }
    for (i = 0; i < nvr; i++) inst->dvalues[vr[i]] = value[i];
    return fmi2OK;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    ENTER("fmi2GetRealOutputDerivatives", ANY);
    (void)vr; (void)order; (void)value;
    if (nvr == 0) return fmi2OK;
    return FAIL(inst, fmi2Error, "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder=0)");
}

static fmi2Status discard(tc_instance *inst, const char *fmt, const char *a, double t, double h)
{
    char tb[32], hb[32];
    tc_format_double(tb, sizeof tb, t);
    tc_format_double(hb, sizeof hb, h);
    inst->last_step_status = fmi2Discard;
    return FAIL(inst, fmi2Discard, "fmi2DoStep(t=%s, h=%s) discarded, state unchanged: %s%s", tb, hb, fmt, a);
}

/* The first Real output that is not finite at t + h from the candidate state xnew (the inputs
   moved on by their first-order hold), or -1. */
static int nonfinite_output(const tc_instance *inst, const double *xnew, double t, double h)
{
    const double *v = inst->values;
    double *moved = NULL;
    int i, bad = -1, foh = 0;
    for (i = 0; i < TC_MODEL_DEF.n_vars; i++)
        foh |= TC_MODEL_DEF.vars[i].causality == TC_INPUT && inst->dvalues[i] != 0.0;
    if (foh) {            /* only a first-order hold moves the inputs: copy them then, not every step */
        if (!(moved = (double *)malloc(sizeof(double) * (size_t)TC_MODEL_DEF.n_vars))) return -1;
        for (i = 0; i < TC_MODEL_DEF.n_vars; i++)
            moved[i] = inst->values[i] + (TC_MODEL_DEF.vars[i].causality == TC_INPUT ? h * inst->dvalues[i] : 0.0);
        v = moved;
    }
    for (i = 0; i < TC_MODEL_DEF.n_vars && bad < 0; i++)
        if (TC_MODEL_DEF.vars[i].causality == TC_OUTPUT && !TC_MODEL_DEF.vars[i].integer &&
            !isfinite(TC_MODEL_OPS.output(&TC_MODEL_DEF, inst->model, v, xnew, t + h, i)))
            bad = i;
    free(moved);
    return bad;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    char msg[TC_MSG];
    double *xnew;
    int i;
    fmi2Status st;
    ENTER("fmi2DoStep", P(TC_STEP));
    (void)noSetFMUStatePriorToCurrentPoint;
    if ((st = need_type(inst, fmi2CoSimulation, "fmi2DoStep")) != fmi2OK) return st;
    if (!(isfinite(h) && h > 0.0)) return discard(inst, "the step size must be > 0 and finite", "", t, h);
    if (!isfinite(t)) return discard(inst, "currentCommunicationPoint is not finite", "", t, h);
    if (fabs(t - inst->time) > 1e-9 * h + 1e-14 * fmax(fabs(t), fabs(inst->time))) {
        char tb[32];
        tc_format_double(tb, sizeof tb, inst->time);
        return discard(inst, "the step does not start at the FMU's time ", tb, t, h);
    }
    for (i = 0; i < TC_MODEL_DEF.n_vars; i++)
        if (TC_MODEL_DEF.vars[i].causality == TC_INPUT && !isfinite(inst->values[i]))
            return discard(inst, "non-finite input ", TC_MODEL_DEF.vars[i].name, t, h);
    xnew = (double *)malloc(sizeof(double) * ((size_t)inst->n_state + 1));
    if (!xnew) return FAIL(inst, fmi2Error, "fmi2DoStep: out of memory");
    msg[0] = '\0';
    if (TC_MODEL_OPS.step(&TC_MODEL_DEF, inst->model, inst->values, inst->dvalues, inst->x, t, h, xnew,
                          msg, sizeof msg) != 0) {
        free(xnew);
        return discard(inst, msg, "", t, h);
    }
    for (i = 0; i < inst->n_state; i++)
        if (!isfinite(xnew[i])) {
            free(xnew);
            return discard(inst, "the step gave a non-finite state", "", t, h);
        }
    if ((i = nonfinite_output(inst, xnew, t, h)) >= 0) {
        /* a finite state whose outputs overflow (inputs near DBL_MAX): a wrong answer, never OK */
        free(xnew);
        return discard(inst, "the step's outputs overflow (an input too large for float64): ",
                       TC_MODEL_DEF.vars[i].name, t, h);
    }
    memcpy(inst->x, xnew, sizeof(double) * (size_t)inst->n_state);
    free(xnew);
    for (i = 0; i < TC_MODEL_DEF.n_vars; i++)   /* a first-order hold: the inputs move on linearly */
        if (TC_MODEL_DEF.vars[i].causality == TC_INPUT && inst->dvalues[i] != 0.0)
            inst->values[i] += h * inst->dvalues[i];
    inst->time = t + h;
    inst->last_step_status = fmi2OK;
    if (TC_MODEL_OPS.report) TC_MODEL_OPS.report(&TC_MODEL_DEF, inst->model, inst);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    ENTER("fmi2CancelStep", ANY);
    return FAIL(inst, fmi2Error, "fmi2CancelStep: steps are never asynchronous here");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    ENTER("fmi2GetStatus", ANY);
    if (!value) return FAIL(inst, fmi2Error, "fmi2GetStatus: value is NULL");
    if (s == fmi2DoStepStatus) { *value = (fmi2Status)inst->last_step_status; return fmi2OK; }
    return FAIL(inst, fmi2Discard, "fmi2GetStatus: status kind %d not available", (int)s);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    ENTER("fmi2GetRealStatus", ANY);
    if (!value) return FAIL(inst, fmi2Error, "fmi2GetRealStatus: value is NULL");
    if (s == fmi2LastSuccessfulTime) { *value = inst->time; return fmi2OK; }
    return FAIL(inst, fmi2Discard, "fmi2GetRealStatus: status kind %d not available", (int)s);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    ENTER("fmi2GetIntegerStatus", ANY);
    (void)value;
    return FAIL(inst, fmi2Discard, "fmi2GetIntegerStatus: status kind %d not available", (int)s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    ENTER("fmi2GetBooleanStatus", ANY);
    if (!value) return FAIL(inst, fmi2Error, "fmi2GetBooleanStatus: value is NULL");
    if (s == fmi2Terminated) { *value = fmi2False; return fmi2OK; }   /* a Discard is recoverable */
    return FAIL(inst, fmi2Discard, "fmi2GetBooleanStatus: status kind %d not available", (int)s);
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    ENTER("fmi2GetStringStatus", ANY);
    if (!value) return FAIL(inst, fmi2Error, "fmi2GetStringStatus: value is NULL");
    if (s == fmi2PendingStatus) { *value = ""; return fmi2OK; }
    return FAIL(inst, fmi2Discard, "fmi2GetStringStatus: status kind %d not available", (int)s);
}

/* ------------------------------------------------------------------ Model Exchange */
#define ME_ENTER(fname, mask)                                                   \
    ENTER(fname, mask);                                                         \
    if ((st_ = need_type(inst, fmi2ModelExchange, fname)) != fmi2OK) return st_

fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    ME_ENTER("fmi2EnterEventMode", P(TC_EVENT) | P(TC_CONTINUOUS));
    inst->phase = TC_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info)
{
    ME_ENTER("fmi2NewDiscreteStates", P(TC_EVENT));
    if (!info) return FAIL(inst, fmi2Error, "fmi2NewDiscreteStates: fmi2EventInfo is NULL");
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    if (TC_MODEL_OPS.next_time_event && inst->model) {
        double next;
        if (TC_MODEL_OPS.next_time_event(&TC_MODEL_DEF, inst->model, inst->time, &next)) {
            info->nextEventTimeDefined = fmi2True;
            info->nextEventTime = next;
        }
    }
    if (TC_MODEL_OPS.me_event && inst->model) {     /* state events: the model's discrete update */
        int changed = 0, i;
        double *x = (double *)malloc(sizeof(double) * ((size_t)inst->n_state + 1));
        if (!x) return FAIL(inst, fmi2Error, "fmi2NewDiscreteStates: out of memory");
        memcpy(x, inst->x, sizeof(double) * (size_t)inst->n_state);
        if (TC_MODEL_OPS.me_event(&TC_MODEL_DEF, inst->model, inst->values, x, inst->time, &changed) != 0) {
            free(x);
            return FAIL(inst, fmi2Error, "fmi2NewDiscreteStates: the discrete update failed (out of memory)");
        }
        for (i = 0; i < inst->n_state; i++)
            if (!isfinite(x[i])) {
                free(x);
                return FAIL(inst, fmi2Error, "fmi2NewDiscreteStates: non-finite state (a non-finite input?)");
            }
        memcpy(inst->x, x, sizeof(double) * (size_t)inst->n_state);
        free(x);
        info->valuesOfContinuousStatesChanged = changed ? fmi2True : fmi2False;
        if (TC_MODEL_OPS.report) TC_MODEL_OPS.report(&TC_MODEL_DEF, inst->model, inst);
    }
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    ME_ENTER("fmi2EnterContinuousTimeMode", P(TC_EVENT));
    inst->phase = TC_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    ME_ENTER("fmi2CompletedIntegratorStep", P(TC_CONTINUOUS));
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!enterEventMode || !terminateSimulation)
        return FAIL(inst, fmi2Error, "fmi2CompletedIntegratorStep: NULL argument");
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    ME_ENTER("fmi2SetTime", P(TC_EVENT) | P(TC_CONTINUOUS));
    if (!isfinite(time)) return FAIL(inst, fmi2Error, "fmi2SetTime: time %g is not finite; refused", time);
    inst->time = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    size_t i;
    ME_ENTER("fmi2SetContinuousStates", P(TC_CONTINUOUS) | P(TC_EVENT));
    if (nx != (size_t)TC_MODEL_DEF.n_me_states || (!x && nx))
        return FAIL(inst, fmi2Error, "fmi2SetContinuousStates: nx = %lu, this model has %d states",
                    (unsigned long)nx, TC_MODEL_DEF.n_me_states);
    for (i = 0; i < nx; i++)
        if (!isfinite(x[i]))
            return FAIL(inst, fmi2Error, "fmi2SetContinuousStates: state %s = %g is not finite; refused",
                        TC_MODEL_DEF.vars[TC_MODEL_DEF.me_state_vrs[i]].name, x[i]);
    TC_MODEL_OPS.set_me_states(&TC_MODEL_DEF, inst->model, x, inst->x);
    return fmi2OK;
}

static int me_model(tc_instance *inst, void **tmp, double **x, const char *fname)
{
    /* in initialization mode: the model of the current parameters */
    char msg[TC_MSG];
    *tmp = NULL;
    if (inst->model) { *x = inst->x; return 0; }
    *x = (double *)calloc((size_t)inst->n_state + 1, sizeof(double));
    if (!*x) return 1;
    if (TC_MODEL_OPS.build(&TC_MODEL_DEF, inst->values, tmp, *x, msg, sizeof msg) != 0) {
        tc_log(inst, fmi2Error, TC_CAT_ERROR, "%s: %s", fname, msg);
        free(*x);
        *x = NULL;
        return 1;
    }
    return 0;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    void *tmp;
    double *x;
    size_t i;
    ME_ENTER("fmi2GetDerivatives", P(TC_INITIALIZATION) | BUILT);
    if (nx != (size_t)TC_MODEL_DEF.n_me_states || (!derivatives && nx))
        return FAIL(inst, fmi2Error, "fmi2GetDerivatives: nx = %lu, this model has %d states",
                    (unsigned long)nx, TC_MODEL_DEF.n_me_states);
    if (me_model(inst, &tmp, &x, "fmi2GetDerivatives") != 0) return fmi2Error;
    TC_MODEL_OPS.me_derivatives(&TC_MODEL_DEF, tmp ? tmp : inst->model, inst->values, x, inst->time, derivatives);
    if (tmp) { TC_MODEL_OPS.free_model(tmp); free(x); }
    for (i = 0; i < nx; i++)
        if (!isfinite(derivatives[i]))
            return FAIL(inst, fmi2Error, "fmi2GetDerivatives: non-finite derivative (a non-finite input?)");
    return fmi2OK;
}

static int n_indicators(void)
{
    return TC_MODEL_OPS.n_indicators ? TC_MODEL_OPS.n_indicators(&TC_MODEL_DEF) : 0;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    void *tmp;
    double *x;
    int r;
    ME_ENTER("fmi2GetEventIndicators", ANY);
    if (ni != (size_t)n_indicators() || (!eventIndicators && ni))
        return FAIL(inst, fmi2Error, "fmi2GetEventIndicators: ni = %lu, this model has %d event indicators",
                    (unsigned long)ni, n_indicators());
    if (ni == 0) return fmi2OK;
    if (inst->phase == TC_INSTANTIATED || inst->phase == TC_FAILED)
        return FAIL(inst, fmi2Error, "fmi2GetEventIndicators called before initialization; refused");
    if (me_model(inst, &tmp, &x, "fmi2GetEventIndicators") != 0) return fmi2Error;
    r = TC_MODEL_OPS.indicators(&TC_MODEL_DEF, tmp ? tmp : inst->model, inst->values, x, inst->time, eventIndicators);
    if (tmp) { TC_MODEL_OPS.free_model(tmp); free(x); }
    if (r != 0) return FAIL(inst, fmi2Error, "fmi2GetEventIndicators: out of memory");
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    void *tmp;
    double *xs;
    ME_ENTER("fmi2GetContinuousStates", P(TC_INITIALIZATION) | BUILT);
    if (nx != (size_t)TC_MODEL_DEF.n_me_states || (!x && nx))
        return FAIL(inst, fmi2Error, "fmi2GetContinuousStates: nx = %lu, this model has %d states",
                    (unsigned long)nx, TC_MODEL_DEF.n_me_states);
    if (me_model(inst, &tmp, &xs, "fmi2GetContinuousStates") != 0) return fmi2Error;
    TC_MODEL_OPS.get_me_states(&TC_MODEL_DEF, tmp ? tmp : inst->model, xs, x);
    if (tmp) { TC_MODEL_OPS.free_model(tmp); free(xs); }
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    size_t i;
    ME_ENTER("fmi2GetNominalsOfContinuousStates", ANY);
    if (nx != (size_t)TC_MODEL_DEF.n_me_states || (!x_nominal && nx))
        return FAIL(inst, fmi2Error, "fmi2GetNominalsOfContinuousStates: nx = %lu, this model has %d states",
                    (unsigned long)nx, TC_MODEL_DEF.n_me_states);
    for (i = 0; i < nx; i++) x_nominal[i] = 1.0;
    return fmi2OK;
}
