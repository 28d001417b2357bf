/*
 * tc_me.h -- Model Exchange of torsionchain's native FMUs, for every FMI version (tc_me.c).
 *
 * The continuous states of the Model Exchange interface (TC_MODEL_DEF.me_state_vrs) and their
 * derivatives, the model's event indicators and its discrete update at an event, the next time
 * event.  Before the end of initialization the model of the current parameters is built for the
 * call.  Every function returns a status TC_OK ... TC_FATAL and logs its message itself, naming
 * the caller's function (fname).
 */
#ifndef TC_ME_H
#define TC_ME_H

#include <stddef.h>
#include "fmi2_common.h"

#ifdef __cplusplus
extern "C" {
#endif

/* the nominal value of each Model Exchange state (TC_MODEL_DEF.n_me_states of them), generated in
   the table tc_model_def.c from the model's own scales (torsionchain.native.description) */
extern const double TC_ME_NOMINALS[];

int tc_me_n_indicators(void);
/* the event update: the model's discrete update (state events) and the next time event
   (*next_defined = 0: none); *changed = 1 when the continuous states moved */
int tc_me_update(tc_instance *inst, int *next_defined, double *next, int *changed, const char *fname);
int tc_me_set_time(tc_instance *inst, double time, const char *fname);
int tc_me_set_states(tc_instance *inst, const double x[], size_t nx, const char *fname);
int tc_me_get_states(tc_instance *inst, double x[], size_t nx, const char *fname);
int tc_me_derivatives(tc_instance *inst, double dx[], size_t nx, const char *fname);
int tc_me_indicators(tc_instance *inst, double ind[], size_t ni, const char *fname);
int tc_me_nominals(tc_instance *inst, double nominal[], size_t nx, const char *fname);

#ifdef __cplusplus
}
#endif
#endif
