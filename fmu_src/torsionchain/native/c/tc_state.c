/*
 * tc_state.c -- FMU states and their serialization, for every FMI version (tc_registry.h).
 *
 * - FMU states are kept per instance: freeing one sets the handle to NULL, a second free is
 *   refused; getting a state with a handle returned before updates that state in place.  Setting
 *   also takes a live state of another instance of this FMU (copied under the registry lock,
 *   then checked as a deserialized state is); only its own instance can update, serialize or
 *   free it.
 * - Serialized states: "TCNFMUS1", format version, total length, a hash of the GUID, the counts,
 *   the numbers, and a 64-bit FNV-1a checksum of all bytes before it; anything that does not
 *   match, or holds a state no run can reach (non-finite state, invalid parameters), is refused.
 *   Every number is stored little-endian with a fixed width (int32, uint32, uint64, IEEE 754
 *   binary64), whatever the machine: the bytes are the same on Linux, Windows and aarch64, so a
 *   state serialized on one platform deserializes on another.  The interface type is stored as
 *   TC_ME/TC_CS, the values of fmi2Type, so the FMI 2.0 bytes are unchanged.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tc_registry.h"

#define TC_STATE_MAGIC UINT64_C(0x74637374617465)
#define TC_SER_MAGIC "TCNFMUS1"
#define TC_SER_VERSION 1u

typedef struct tc_state {
    uint64_t magic;
    struct tc_state *next;
    int type;
    int phase, last_step_status, n_extra;
    double start_time, time;
    double *values, *dvalues, *x, *extra;
    char init_error[TC_MSG];
} tc_state;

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

/* the numbers of a state (values, dvalues, x, extra: one block) */
static size_t state_numbers(const tc_instance *inst)
{
    return sizeof(double) * (2 * (size_t)TC_MODEL_DEF.n_vars + (size_t)inst->n_state +
                             (size_t)TC_MODEL_OPS.max_extra + 1);
}

static void copy_state(const tc_instance *inst, tc_state *to, const tc_state *from)
{
    to->type = from->type; to->phase = from->phase; to->last_step_status = from->last_step_status;
    to->n_extra = from->n_extra; to->start_time = from->start_time; to->time = from->time;
    memcpy(to->values, from->values, state_numbers(inst));
    memcpy(to->init_error, from->init_error, sizeof to->init_error);
}

void tc_free_all_states(tc_instance *inst)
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

static int owns_state(const tc_instance *inst, const void *s)
{
    const tc_state *p;
    for (p = inst->states; p; p = p->next)
        if ((const void *)p == s) return 1;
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

int tc_get_state(tc_instance *inst, void **handle, const char *fname)
{
    tc_state *s;
    if (!handle) return TC_FAIL(inst, TC_ERROR, "%s: FMUstate is NULL", fname);
    s = (tc_state *)*handle;
    if (s && !owns_state(inst, s))
        return TC_FAIL(inst, TC_ERROR, "%s: *FMUstate is not a state of this instance "
                       "(pass NULL for a new one)", fname);
    if (!s && !(s = state_alloc())) return TC_FAIL(inst, TC_ERROR, "%s: out of memory", fname);
    tc_lock();                      /* another instance may be copying its states (set state) */
    if (!*handle) {
        s->next = inst->states;
        inst->states = s;
    }
    snapshot(inst, s);
    tc_unlock();
    *handle = s;
    return TC_OK;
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
    if ((s->phase == TC_STEP && s->type != TC_CS) ||
        ((s->phase == TC_EVENT || s->phase == TC_CONTINUOUS) && s->type != TC_ME)) {
        snprintf(msg, n, "phase '%s' does not belong to this interface type", TC_PHASE_NAMES[s->phase]);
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

static int owns_state_match(const tc_instance *inst, const void *s) { return owns_state(inst, s); }

/* a copy of s (a live state of another instance of this model) into a new, unlinked state;
   NULL if s is not one.  Under the registry lock: the other instance cannot free s meanwhile. */
static tc_state *copy_foreign_state(const tc_instance *inst, const tc_state *s)
{
    tc_state *copy = state_alloc();
    int found;
    if (!copy) return NULL;
    tc_lock();
    found = tc_find_other_locked(inst, owns_state_match, s) != NULL;
    if (found) copy_state(inst, copy, s);
    tc_unlock();
    if (!found) { free(copy); return NULL; }
    return copy;
}

int tc_set_state(tc_instance *inst, void *handle, const char *fname)
{
    tc_state *s = (tc_state *)handle, *foreign = NULL;
    void *model = NULL;
    char msg[TC_MSG] = "";
    size_t nv = (size_t)TC_MODEL_DEF.n_vars;
    /* a state of another instance of this model (the same binary, so the same GUID and sizes) is
       taken as a deserialized one would be: copied, checked, its model built from its parameters */
    if (s && !owns_state(inst, s) && !(s = foreign = copy_foreign_state(inst, s)))
        return TC_FAIL(inst, TC_ERROR, "%s: not a live state of an instance of this FMU; refused", fname);
    if (!s)
        return TC_FAIL(inst, TC_ERROR, "%s: the state is NULL; refused", fname);
    if (state_model(inst, s, &model, msg, sizeof msg) != 0) {
        free(foreign);
        return TC_FAIL(inst, TC_ERROR, "%s refused: %s", fname, msg);
    }
    if (model && TC_MODEL_OPS.restore_extra(&TC_MODEL_DEF, model, inst->model, s->extra, s->n_extra,
                                            msg, sizeof msg) != 0) {
        TC_MODEL_OPS.free_model(model);
        free(foreign);
        return TC_FAIL(inst, TC_ERROR, "%s refused: %s", fname, msg);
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
    return TC_OK;
}

int tc_free_state(tc_instance *inst, void **handle, const char *fname)
{
    tc_state **pp;
    if (!handle || !*handle) return TC_OK;
    tc_lock();                      /* another instance may be copying its states (set state) */
    for (pp = &inst->states; *pp; pp = &(*pp)->next) {
        if (*pp == (tc_state *)*handle) {
            tc_state *s = *pp;
            *pp = s->next;
            s->magic = 0;
            free(s);
            tc_unlock();
            *handle = NULL;
            return TC_OK;
        }
    }
    tc_unlock();
    return TC_FAIL(inst, TC_ERROR, "%s: not a live state of this instance (freed twice?); refused", fname);
}

/* ------------------------------------------------------------------ serialization */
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

int tc_serialized_size(tc_instance *inst, void *handle, size_t *size, const char *fname)
{
    if (!size || !handle || !owns_state(inst, handle))
        return TC_FAIL(inst, TC_ERROR, "%s: not a live state of this instance", fname);
    *size = ser_size((tc_state *)handle, inst->n_state);
    return TC_OK;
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

int tc_serialize(tc_instance *inst, void *handle, unsigned char *bytes, size_t size, const char *fname)
{
    const tc_state *s = (const tc_state *)handle;
    unsigned char *p = bytes;
    size_t need, nv = (size_t)TC_MODEL_DEF.n_vars;
    int32_t ints[SER_INTS];
    int k;
    if (!s || !owns_state(inst, s) || !bytes)
        return TC_FAIL(inst, TC_ERROR, "%s: not a live state of this instance", fname);
    need = ser_size(s, inst->n_state);
    if (size < need)
        return TC_FAIL(inst, TC_ERROR, "%s: buffer of %lu bytes, need %lu", fname,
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
    put_u64(p, fnv1a(bytes, (size_t)(p - bytes)));
    return TC_OK;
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
    s->type = ints[0]; s->phase = ints[1]; s->n_extra = ints[4]; s->last_step_status = ints[5];
    if (s->last_step_status < TC_OK || s->last_step_status > TC_PENDING) return "bad step status";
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

int tc_deserialize(tc_instance *inst, const unsigned char *bytes, size_t size, void **handle, const char *fname)
{
    tc_state *s;
    const char *why;
    char msg[TC_MSG];
    void *model = NULL;
    if (!handle || (!bytes && size)) return TC_FAIL(inst, TC_ERROR, "%s: NULL argument", fname);
    if (*handle && !owns_state(inst, *handle))
        return TC_FAIL(inst, TC_ERROR, "%s: *FMUstate is not a state of this instance", fname);
    if (!(s = state_alloc())) return TC_FAIL(inst, TC_ERROR, "%s: out of memory", fname);
    why = bytes ? parse_serialized(inst, bytes, size, s) : "no bytes";
    if (!why && state_model(inst, s, &model, msg, sizeof msg) != 0) why = msg;
    if (model) TC_MODEL_OPS.free_model(model);
    if (why) {
        int st = TC_FAIL(inst, TC_ERROR, "%s refused the bytes (%lu): %s", fname, (unsigned long)size, why);
        free(s);
        return st;
    }
    if (*handle) {                  /* update the handle given, in place */
        tc_state *old = (tc_state *)*handle;
        tc_lock();
        copy_state(inst, old, s);
        tc_unlock();
        free(s);
        return TC_OK;
    }
    tc_lock();
    s->next = inst->states;
    inst->states = s;
    tc_unlock();
    *handle = s;
    return TC_OK;
}
