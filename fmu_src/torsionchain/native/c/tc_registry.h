/*
 * tc_registry.h -- what the FMI APIs (fmi2Functions.c, fmi3Functions.c) share, FMI-independent.
 *
 * tc_registry.c: the registry of live instances (locked: a POSIX mutex, a Windows SRW lock), the
 * lifecycle (instantiate, build at the end of initialization, reset, free), the log, get/set of
 * the variables by value reference and the Co-Simulation step.  tc_state.c: FMU states (get, set,
 * free; a state of another instance of the FMU taken as a deserialized one) and their versioned,
 * checksummed serialization.  Every function returns a status TC_OK ... TC_FATAL and logs its
 * message itself, the caller's function name first ("fmi2DoStep(t=..."), so each API's messages
 * name its own functions.
 */
#ifndef TC_REGISTRY_H
#define TC_REGISTRY_H

#include <stddef.h>
#include "fmi2_common.h"

#ifdef __cplusplus
extern "C" {
#endif

/* phase masks: bit p allows phase p */
#define TC_P(x) (1u << (x))
#define TC_ANY 0xffffu
#define TC_LIVE (TC_P(TC_STEP) | TC_P(TC_EVENT) | TC_P(TC_CONTINUOUS))
#define TC_BUILT (TC_LIVE | TC_P(TC_TERMINATED))

extern const char *const TC_PHASE_NAMES[TC_N_PHASES];

/* the log category of a status (TC_CAT_*) and a failure logged with it: evaluates to st */
int tc_status_category(int st);
#define TC_FAIL(inst, st, ...) (tc_log((inst), (st), tc_status_category(st), __VA_ARGS__), (st))

/* lifecycle */
tc_instance *tc_instantiate(const char *name, int type, int logging_on, tc_emit_fn emit,
                            void (*logger)(void), void *logger_env);   /* NULL: out of memory */
void tc_free_instance(void *p);          /* a pointer that is not a live instance: nothing done */
/* the live instance p if fname is allowed in its phase (mask of TC_P), else NULL with *st set
   (TC_ERROR, logged when p is an instance) */
tc_instance *tc_enter(void *p, const char *fname, unsigned mask, int *st);
int tc_need_type(tc_instance *inst, int type, const char *fname);
int tc_set_debug_logging(tc_instance *inst, int logging_on, size_t n, const char *const categories[],
                         const char *fname);
int tc_setup(tc_instance *inst, double start_time, const char *fname);   /* the start time */
int tc_exit_initialization(tc_instance *inst, const char *fname);        /* build the model */
void tc_reset(tc_instance *inst);

/* variables; vr are value references (32-bit unsigned on every platform: FMI 2 and 3 alike);
   integer: 1 Integer variables only, 0 Real only, -1 any */
int tc_check_vrs(tc_instance *inst, const unsigned int vr[], size_t nvr, const void *values,
                 const char *fname, int integer);
int tc_read_values(tc_instance *inst, const unsigned int vr[], size_t nvr, double value[], const char *fname);
/* setters checked first, nothing changed on a refusal; the messages name set_real (an output)
   and set_real or set_integer (a fixed parameter) */
int tc_set_values(tc_instance *inst, const unsigned int vr[], size_t nvr, const double value[],
                  const char *set_real, const char *set_integer);

/* Co-Simulation: first-order hold of the inputs, one communication step (t: the
   currentCommunicationPoint; a step that cannot be taken exactly is a TC_DISCARD, state unchanged) */
int tc_set_input_derivatives(tc_instance *inst, const unsigned int vr[], size_t nvr, const int order[],
                             const double value[], const char *fname);
int tc_do_step(tc_instance *inst, double t, double h, const char *fname);

/* directional derivatives of the current mode: sens[i] = sum_j d unknown_i / d known_j seed[j]
   (knowns: Model Exchange states and inputs; unknowns: outputs, locals (the derivatives among
   them) and states), after initialization, for a model with TC_MODEL_OPS.affine_in_mode */
int tc_directional(tc_instance *inst, const unsigned int unknown[], size_t nu, const unsigned int known[],
                   size_t nk, const double seed[], double sens[], const char *fname);

/* FMU states (tc_state.c): handles are tc_state pointers owned by their instance */
int tc_get_state(tc_instance *inst, void **handle, const char *fname);
int tc_set_state(tc_instance *inst, void *handle, const char *fname);
int tc_free_state(tc_instance *inst, void **handle, const char *fname);
int tc_serialized_size(tc_instance *inst, void *handle, size_t *size, const char *fname);
int tc_serialize(tc_instance *inst, void *handle, unsigned char *bytes, size_t size, const char *fname);
int tc_deserialize(tc_instance *inst, const unsigned char *bytes, size_t size, void **handle,
                   const char *fname);
void tc_free_all_states(tc_instance *inst);

/* the registry's lock (tc_state.c copies states of other instances under it) and its walk */
void tc_lock(void);
void tc_unlock(void);
/* under the lock: the first live instance other than `not` for which match(inst, arg) holds */
tc_instance *tc_find_other_locked(const tc_instance *not_this, int (*match)(const tc_instance *, const void *),
                                  const void *arg);

#ifdef __cplusplus
}
#endif
#endif
