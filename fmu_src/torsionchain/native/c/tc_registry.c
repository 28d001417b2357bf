/*
 * tc_registry.c -- live instances, lifecycle, log, variables and the Co-Simulation step of
 * torsionchain's native FMUs, for every FMI version (tc_registry.h).
 *
 * - A call on a pointer that is not a live instance (NULL, freed, never returned) is refused with
 *   TC_ERROR and touches nothing: live instances are kept in a registry (locked), so a second
 *   free is a no-op, not a double free.
 * - Invalid parameters give TC_ERROR at the end of initialization, with the message the model
 *   writes ("J0 = -1: must be > 0").  A communication step that cannot be taken exactly (h <= 0
 *   or not finite, a currentCommunicationPoint that is not the FMU's time, a non-finite input, a
 *   non-finite result) returns TC_DISCARD with the state unchanged; the instance stays usable.
 * - Messages of status Discard, Error and Fatal are always passed to the logger; the others only
 *   with logging on and their category enabled.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tc_expm.h"
#include "tc_registry.h"

/* the registry lock: a POSIX mutex, or on Windows a slim reader/writer lock (static init,
   Vista and later; used exclusively, as the mutex) */
#if defined(_WIN32)
#define WIN32_LEAN_AND_MEAN
#include <windows.h>
static SRWLOCK registry_lock = SRWLOCK_INIT;
void tc_lock(void) { AcquireSRWLockExclusive(&registry_lock); }
void tc_unlock(void) { ReleaseSRWLockExclusive(&registry_lock); }
#else
#include <pthread.h>
static pthread_mutex_t registry_lock = PTHREAD_MUTEX_INITIALIZER;
void tc_lock(void) { pthread_mutex_lock(&registry_lock); }
void tc_unlock(void) { pthread_mutex_unlock(&registry_lock); }
#endif

/* the 64-bit tag of a live instance: uint64_t, since unsigned long has 32 bits on Windows (LLP64) */
#define TC_INSTANCE_MAGIC UINT64_C(0x7463696e73746e31)

const char *const TC_CATEGORY_NAMES[TC_N_CATS] = {
    "logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal", "logInfo", "logAll"};

const char *const TC_PHASE_NAMES[TC_N_PHASES] = {
    "instantiated", "initialization", "step", "event", "continuous-time", "terminated",
    "initialization failed"};

/* ------------------------------------------------------------------ registry */
typedef struct reg_node { tc_instance *inst; struct reg_node *next; } reg_node;
static reg_node *registry;

static void registry_add(tc_instance *inst, reg_node *node)
{
    tc_lock();
    node->inst = inst;
    node->next = registry;
    registry = node;
    tc_unlock();
}

static reg_node *registry_remove(const void *p)
{
    reg_node **pp, *found = NULL;
    tc_lock();
    for (pp = &registry; *pp; pp = &(*pp)->next) {
        if ((void *)(*pp)->inst == p) {
            found = *pp;
            *pp = found->next;
            break;
        }
    }
    tc_unlock();
    return found;
}

static tc_instance *registry_find(const void *p)
{
    reg_node *n;
    tc_instance *found = NULL;
    if (!p) return NULL;
    tc_lock();
    for (n = registry; n; n = n->next)
        if ((void *)n->inst == p) { found = n->inst; break; }
    tc_unlock();
    return (found && found->magic == TC_INSTANCE_MAGIC) ? found : NULL;
}

tc_instance *tc_find_other_locked(const tc_instance *not_this, int (*match)(const tc_instance *, const void *),
                                  const void *arg)
{
    reg_node *node;
    for (node = registry; node; node = node->next)
        if (node->inst != not_this && node->inst->magic == TC_INSTANCE_MAGIC && match(node->inst, arg))
            return node->inst;
    return NULL;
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

void tc_log(tc_instance *inst, int status, int category, const char *fmt, ...)
{
    char text[TC_MSG], line[TC_MSG + 128];
    va_list ap;
    int wanted;
    if (status >= TC_DISCARD) wanted = 1;
    else wanted = inst->logging_on && ((inst->categories >> category) & 1u ||
                                       (inst->categories >> TC_CAT_ALL) & 1u);
    if (!wanted || !inst->emit) return;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    snprintf(line, sizeof line, "%s (%s): %s", TC_MODEL_DEF.model_identifier, inst->name, text);
    inst->emit(inst, status, TC_CATEGORY_NAMES[category], line);
}

int tc_status_category(int s)
{
    switch (s) {
    case TC_WARNING: return TC_CAT_WARNING;
    case TC_DISCARD: return TC_CAT_DISCARD;
    case TC_ERROR: return TC_CAT_ERROR;
    case TC_FATAL: return TC_CAT_FATAL;
    default: return TC_CAT_INFO;
    }
}

tc_instance *tc_enter(void *c, const char *fname, unsigned mask, int *st)
{
    tc_instance *inst = registry_find(c);
    if (!inst) { *st = TC_ERROR; return NULL; }
    if (!((mask >> inst->phase) & 1u)) {
        *st = TC_FAIL(inst, TC_ERROR, "%s called in phase '%s', where it is not allowed; refused",
                      fname, TC_PHASE_NAMES[inst->phase]);
        return NULL;
    }
    *st = TC_OK;
    return inst;
}

int tc_need_type(tc_instance *inst, int type, const char *fname)
{
    if (inst->type == type) return TC_OK;
    return TC_FAIL(inst, TC_ERROR, "%s is a %s function; this instance is %s", fname,
                   type == TC_ME ? "Model Exchange" : "Co-Simulation",
                   inst->type == TC_ME ? "Model Exchange" : "Co-Simulation");
}

int tc_set_debug_logging(tc_instance *inst, int logging_on, size_t n, const char *const categories[],
                         const char *fname)
{
    size_t i;
    int k;
    unsigned mask = 0;
    if (n > 0 && !categories) return TC_FAIL(inst, TC_ERROR, "%s: categories is NULL", fname);
    for (i = 0; i < n; i++) {
        int found = -1;
        for (k = 0; k < TC_N_CATS; k++)
            if (categories[i] && !strcmp(categories[i], TC_CATEGORY_NAMES[k])) found = k;
        if (found < 0)
            return TC_FAIL(inst, TC_ERROR, "%s: unknown log category '%s'", fname,
                           categories[i] ? categories[i] : "(null)");
        mask |= 1u << found;
    }
    inst->logging_on = logging_on ? 1 : 0;
    inst->categories = n ? mask : (1u << TC_N_CATS) - 1u;
    return TC_OK;
}

/* ------------------------------------------------------------------ lifecycle */
static void set_starts(tc_instance *inst)
{
    int i;
    for (i = 0; i < TC_MODEL_DEF.n_vars; i++) {
        inst->values[i] = TC_MODEL_DEF.vars[i].start;
        inst->dvalues[i] = 0.0;
    }
    memset(inst->x, 0, sizeof(double) * (size_t)(inst->n_state > 0 ? inst->n_state : 1));
}

tc_instance *tc_instantiate(const char *name, int type, int logging_on, tc_emit_fn emit,
                            void (*logger)(void), void *logger_env)
{
    tc_instance *inst;
    reg_node *node;
    int nv = TC_MODEL_DEF.n_vars, ns = TC_MODEL_OPS.n_state(&TC_MODEL_DEF);
    inst = (tc_instance *)calloc(1, sizeof *inst);
    node = (reg_node *)calloc(1, sizeof *node);
    if (inst) {
        inst->name = (char *)malloc(strlen(name) + 1);
        inst->values = (double *)calloc((size_t)nv + 1, sizeof(double));
        inst->dvalues = (double *)calloc((size_t)nv + 1, sizeof(double));
        inst->x = (double *)calloc((size_t)ns + 1, sizeof(double));
    }
    if (!inst || !node || !inst->name || !inst->values || !inst->dvalues || !inst->x) {
        if (inst) { free(inst->name); free(inst->values); free(inst->dvalues); free(inst->x); }
        free(inst);
        free(node);
        return NULL;
    }
    strcpy(inst->name, name);
    inst->magic = TC_INSTANCE_MAGIC;
    inst->type = type;
    inst->emit = emit;
    inst->logger = logger;
    inst->logger_env = logger_env;
    inst->logging_on = logging_on ? 1 : 0;
    inst->categories = (1u << TC_N_CATS) - 1u;
    inst->n_state = ns;
    inst->phase = TC_INSTANTIATED;
    set_starts(inst);
    registry_add(inst, node);
    return inst;
}

void tc_free_instance(void *c)
{
    reg_node *node = registry_remove(c);
    tc_instance *inst;
    if (!node) return;           /* not a live instance (e.g. freed twice): nothing to do */
    inst = node->inst;
    free(node);
    tc_free_all_states(inst);
    if (inst->model) TC_MODEL_OPS.free_model(inst->model);
    inst->magic = 0;
    free(inst->name);
    free(inst->values);
    free(inst->dvalues);
    free(inst->x);
    free(inst);
}

int tc_setup(tc_instance *inst, double start_time, const char *fname)
{
    if (!isfinite(start_time))
        return TC_FAIL(inst, TC_ERROR, "%s: startTime = %g must be finite; refused", fname, start_time);
    inst->start_time = inst->time = start_time;
    return TC_OK;
}

int tc_exit_initialization(tc_instance *inst, const char *fname)
{
    char msg[TC_MSG] = "";
    void *model = NULL;
    if (TC_MODEL_OPS.build(&TC_MODEL_DEF, inst->values, &model, inst->x, msg, sizeof msg) != 0) {
        inst->phase = TC_FAILED;
        snprintf(inst->init_error, sizeof inst->init_error, "%s", msg);
        return TC_FAIL(inst, TC_ERROR, "invalid parameter: %s; %s failed", msg, fname);
    }
    if (inst->model) TC_MODEL_OPS.free_model(inst->model);
    inst->model = model;
    inst->time = inst->start_time;
    inst->init_error[0] = '\0';
    inst->phase = inst->type == TC_CS ? TC_STEP : TC_EVENT;
    TC_MODEL_OPS.summary(&TC_MODEL_DEF, model, msg, sizeof msg);
    tc_log(inst, TC_OK, TC_CAT_INFO, "%s", msg);
    return TC_OK;
}

void tc_reset(tc_instance *inst)
{
    if (inst->model) TC_MODEL_OPS.free_model(inst->model);
    inst->model = NULL;
    set_starts(inst);
    inst->start_time = inst->time = 0.0;
    inst->init_error[0] = '\0';
    inst->last_step_status = TC_OK;
    inst->phase = TC_INSTANTIATED;
}

/* ------------------------------------------------------------------ variables */
int tc_check_vrs(tc_instance *inst, const unsigned int vr[], size_t nvr, const void *values,
                 const char *fname, int integer)
{
    size_t i;
    if (nvr == 0) return TC_OK;
    if (!vr || !values) return TC_FAIL(inst, TC_ERROR, "%s: NULL array with nvr = %lu", fname, (unsigned long)nvr);
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= (unsigned int)TC_MODEL_DEF.n_vars)
            return TC_FAIL(inst, TC_ERROR, "%s: invalid value reference %u (valid: 0..%d); nothing done",
                           fname, (unsigned)vr[i], TC_MODEL_DEF.n_vars - 1);
        if (integer >= 0 && TC_MODEL_DEF.vars[vr[i]].integer != integer)
            return TC_FAIL(inst, TC_ERROR, "%s: %s is %s variable; nothing done", fname,
                           TC_MODEL_DEF.vars[vr[i]].name, integer ? "not an Integer" : "an Integer");
    }
    return TC_OK;
}

/* the values of vr (parameters, inputs; outputs and locals from the state), checked before */
int tc_read_values(tc_instance *inst, const unsigned int vr[], size_t nvr, double value[], const char *fname)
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
        if (!x0) return TC_FAIL(inst, TC_ERROR, "%s: out of memory", fname);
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
    return TC_OK;
}

int tc_set_values(tc_instance *inst, const unsigned int vr[], size_t nvr, const double value[],
                  const char *set_real, const char *set_integer)
{
    size_t i;
    int result = TC_OK;
    for (i = 0; i < nvr; i++) {               /* check everything before changing anything */
        const tc_var *v = &TC_MODEL_DEF.vars[vr[i]];
        if (v->causality == TC_OUTPUT || v->causality == TC_LOCAL)
            return TC_FAIL(inst, TC_ERROR, "%s is an output and cannot be set; %s refused", v->name, set_real);
        if (v->causality == TC_PARAMETER && inst->phase != TC_INSTANTIATED && inst->phase != TC_INITIALIZATION) {
            char buf[32];
            tc_format_double(buf, sizeof buf, value[i]);
            return TC_FAIL(inst, TC_ERROR, "parameter %s is fixed after initialization; %s(%s = %s) refused",
                           v->name, v->integer ? set_integer : set_real, v->name, buf);
        }
    }
    for (i = 0; i < nvr; i++) {
        const tc_var *v = &TC_MODEL_DEF.vars[vr[i]];
        inst->values[vr[i]] = value[i];
        if (v->causality == TC_INPUT && !isfinite(value[i])) {
            char buf[32];
            tc_format_double(buf, sizeof buf, value[i]);
            result = TC_FAIL(inst, TC_WARNING, "input %s = %s is not finite; the next step will be discarded "
                             "unless it is set to a finite value", v->name, buf);
        }
    }
    return result;
}

/* ------------------------------------------------------------------ Co-Simulation */
int tc_set_input_derivatives(tc_instance *inst, const unsigned int vr[], size_t nvr, const int order[],
                             const double value[], const char *fname)
{
    size_t i;
    int st;
    if ((st = tc_check_vrs(inst, vr, nvr, value, fname, -1)) != TC_OK) return st;
    if (nvr && !order) return TC_FAIL(inst, TC_ERROR, "%s: order is NULL", fname);
    for (i = 0; i < nvr; i++) {
        if (TC_MODEL_DEF.vars[vr[i]].causality != TC_INPUT)
            return TC_FAIL(inst, TC_ERROR, "%s: %s is not an input", fname, TC_MODEL_DEF.vars[vr[i]].name);
        if (order[i] != 1)
            return TC_FAIL(inst, TC_ERROR, "%s: order %d of %s not supported (first-order hold only)", fname,
                           order[i], TC_MODEL_DEF.vars[vr[i]].name);
        if (!isfinite(value[i]))
            return TC_FAIL(inst, TC_ERROR, "%s: d(%s)/dt = %g is not finite; refused", fname,
                           TC_MODEL_DEF.vars[vr[i]].name, value[i]);
    }
    for (i = 0; i < nvr; i++) inst->dvalues[vr[i]] = value[i];
    return TC_OK;
}

static int discard(tc_instance *inst, const char *fname, const char *fmt, const char *a, double t, double h)
{
    char tb[32], hb[32];
    tc_format_double(tb, sizeof tb, t);
    tc_format_double(hb, sizeof hb, h);
    inst->last_step_status = TC_DISCARD;
    return TC_FAIL(inst, TC_DISCARD, "%s(t=%s, h=%s) discarded, state unchanged: %s%s", fname, tb, hb, fmt, a);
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

int tc_do_step(tc_instance *inst, double t, double h, const char *fname)
{
    char msg[TC_MSG];
    double *xnew;
    int i;
    if (!(isfinite(h) && h > 0.0)) return discard(inst, fname, "the step size must be > 0 and finite", "", t, h);
    if (!isfinite(t)) return discard(inst, fname, "currentCommunicationPoint is not finite", "", t, h);
    if (fabs(t - inst->time) > 1e-9 * h + 1e-14 * tc_fmax(fabs(t), fabs(inst->time))) {
        char tb[32];
        tc_format_double(tb, sizeof tb, inst->time);
        return discard(inst, fname, "the step does not start at the FMU's time ", tb, t, h);
    }
    for (i = 0; i < TC_MODEL_DEF.n_vars; i++)
        if (TC_MODEL_DEF.vars[i].causality == TC_INPUT && !isfinite(inst->values[i]))
            return discard(inst, fname, "non-finite input ", TC_MODEL_DEF.vars[i].name, t, h);
    xnew = (double *)malloc(sizeof(double) * ((size_t)inst->n_state + 1));
    if (!xnew) return TC_FAIL(inst, TC_ERROR, "%s: out of memory", fname);
    msg[0] = '\0';
    if (TC_MODEL_OPS.step(&TC_MODEL_DEF, inst->model, inst->values, inst->dvalues, inst->x, t, h, xnew,
                          msg, sizeof msg) != 0) {
        free(xnew);
        return discard(inst, fname, msg, "", t, h);
    }
    for (i = 0; i < inst->n_state; i++)
        if (!isfinite(xnew[i])) {
            free(xnew);
            return discard(inst, fname, "the step gave a non-finite state", "", t, h);
        }
    if ((i = nonfinite_output(inst, xnew, t, h)) >= 0) {
        /* a finite state whose outputs overflow (inputs near DBL_MAX): a wrong answer, never OK */
        free(xnew);
        return discard(inst, fname, "the step's outputs overflow (an input too large for float64): ",
                       TC_MODEL_DEF.vars[i].name, t, h);
    }
    memcpy(inst->x, xnew, sizeof(double) * (size_t)inst->n_state);
    free(xnew);
    for (i = 0; i < TC_MODEL_DEF.n_vars; i++)   /* a first-order hold: the inputs move on linearly */
        if (TC_MODEL_DEF.vars[i].causality == TC_INPUT && inst->dvalues[i] != 0.0)
            inst->values[i] += h * inst->dvalues[i];
    inst->time = t + h;
    inst->last_step_status = TC_OK;
    if (TC_MODEL_OPS.report) TC_MODEL_OPS.report(&TC_MODEL_DEF, inst->model, inst);
    return TC_OK;
}

/* ------------------------------------------------------------------ directional derivatives */
static int me_state_index(unsigned int vr)
{
    int s;
    for (s = 0; s < TC_MODEL_DEF.n_me_states; s++)
        if ((unsigned int)TC_MODEL_DEF.me_state_vrs[s] == vr) return s;
    return -1;
}

/* the unknowns at the mode's point (ME states z, the inputs of vals; the discrete entries of x
   held from the instance), into out */
static void mode_values(tc_instance *inst, const double *z, const double *vals, double *xv,
                        const unsigned int unknown[], size_t nu, double *out)
{
    size_t i;
    memcpy(xv, inst->x, sizeof(double) * (size_t)inst->n_state);
    TC_MODEL_OPS.set_me_states(&TC_MODEL_DEF, inst->model, z, xv);
    for (i = 0; i < nu; i++)
        out[i] = TC_MODEL_OPS.output(&TC_MODEL_DEF, inst->model, vals, xv, inst->time, (int)unknown[i]);
}

/* J seed = F(seed) - F(0), F the mode's affine map with every input and state 0 but the seeded:
   for a linear mode F(0) = 0 and F(seed) is the sum of products A seed (a unit seed: a column
   of A, B, C, D exactly); a state as unknown is its own seed */
int tc_directional(tc_instance *inst, const unsigned int unknown[], size_t nu, const unsigned int known[],
                   size_t nk, const double seed[], double sens[], const char *fname)
{
    int nz = TC_MODEL_DEF.n_me_states, nv = TC_MODEL_DEF.n_vars, k;
    size_t i, j;
    double *buf, *z, *vals, *xv, *f0;
    if (!TC_MODEL_OPS.affine_in_mode)
        return TC_FAIL(inst, TC_ERROR, "%s: not provided by this model (it is not affine in a mode)", fname);
    if (!inst->model || inst->phase == TC_INSTANTIATED || inst->phase == TC_INITIALIZATION ||
        inst->phase == TC_FAILED)
        return TC_FAIL(inst, TC_ERROR, "%s: only after the initialization mode (the model is built then)", fname);
    if ((nu && (!unknown || !sens)) || (nk && (!known || !seed)))
        return TC_FAIL(inst, TC_ERROR, "%s: NULL array", fname);
    for (j = 0; j < nk; j++)
        if (known[j] >= (unsigned int)nv ||
            (me_state_index(known[j]) < 0 && TC_MODEL_DEF.vars[known[j]].causality != TC_INPUT))
            return TC_FAIL(inst, TC_ERROR, "%s: known value reference %u is neither a continuous state nor an "
                           "input", fname, (unsigned)known[j]);
    for (i = 0; i < nu; i++)
        if (unknown[i] >= (unsigned int)nv || TC_MODEL_DEF.vars[unknown[i]].causality == TC_PARAMETER ||
            TC_MODEL_DEF.vars[unknown[i]].causality == TC_INPUT)
            return TC_FAIL(inst, TC_ERROR, "%s: unknown value reference %u is not an output, local or state",
                           fname, (unsigned)unknown[i]);
    buf = (double *)calloc((size_t)nz + 2 * (size_t)nv + (size_t)inst->n_state + nu + 1, sizeof(double));
    if (!buf) return TC_FAIL(inst, TC_ERROR, "%s: out of memory", fname);
    z = buf;
    vals = z + nz;
    xv = vals + nv;
    f0 = xv + inst->n_state;
    memcpy(vals, inst->values, sizeof(double) * (size_t)nv);
    for (k = 0; k < nv; k++)
        if (TC_MODEL_DEF.vars[k].causality == TC_INPUT) vals[k] = 0.0;
    mode_values(inst, z, vals, xv, unknown, nu, f0);
    for (j = 0; j < nk; j++) {
        int s = me_state_index(known[j]);
        if (s >= 0) z[s] += seed[j];
        else vals[known[j]] += seed[j];
    }
    mode_values(inst, z, vals, xv, unknown, nu, sens);
    for (i = 0; i < nu; i++) {
        int s = me_state_index(unknown[i]);
        sens[i] = s >= 0 ? z[s] : sens[i] - f0[i];
    }
    free(buf);
    return TC_OK;
}
