/*
 * tc_me.c -- Model Exchange of torsionchain's native FMUs, for every FMI version (tc_me.h).
 *
 * State events: the model's event indicators (TC_MODEL_OPS.indicators; their number is the
 * description's numberOfEventIndicators) and its discrete update at an event
 * (TC_MODEL_OPS.me_event); what happened at an event is logged by the model's report hook.
 * Time events: the model's next kink of the right-hand side (TC_MODEL_OPS.next_time_event).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "tc_me.h"
#include "tc_registry.h"

int tc_me_n_indicators(void)
{
    return TC_MODEL_OPS.n_indicators ? TC_MODEL_OPS.n_indicators(&TC_MODEL_DEF) : 0;
}

int tc_me_update(tc_instance *inst, int *next_defined, double *next, int *changed, const char *fname)
{
    *next_defined = 0;
    *next = 0.0;
    *changed = 0;
    if (TC_MODEL_OPS.next_time_event && inst->model)
        *next_defined = TC_MODEL_OPS.next_time_event(&TC_MODEL_DEF, inst->model, inst->time, next) ? 1 : 0;
    if (!*next_defined) *next = 0.0;
    if (TC_MODEL_OPS.me_event && inst->model) {     /* state events: the model's discrete update */
        int i;
        double *x = (double *)malloc(sizeof(double) * ((size_t)inst->n_state + 1));
        if (!x) return TC_FAIL(inst, TC_ERROR, "%s: out of memory", fname);
        memcpy(x, inst->x, sizeof(double) * (size_t)inst->n_state);
        if (TC_MODEL_OPS.me_event(&TC_MODEL_DEF, inst->model, inst->values, x, inst->time, changed) != 0) {
            free(x);
            return TC_FAIL(inst, TC_ERROR, "%s: the discrete update failed (out of memory)", fname);
        }
        for (i = 0; i < inst->n_state; i++)
            if (!isfinite(x[i])) {
                free(x);
                return TC_FAIL(inst, TC_ERROR, "%s: non-finite state (a non-finite input?)", fname);
            }
        memcpy(inst->x, x, sizeof(double) * (size_t)inst->n_state);
        free(x);
        *changed = *changed ? 1 : 0;
        if (TC_MODEL_OPS.report) TC_MODEL_OPS.report(&TC_MODEL_DEF, inst->model, inst);
    }
    return TC_OK;
}

int tc_me_set_time(tc_instance *inst, double time, const char *fname)
{
    if (!isfinite(time)) return TC_FAIL(inst, TC_ERROR, "%s: time %g is not finite; refused", fname, time);
    inst->time = time;
    return TC_OK;
}

static int check_nx(tc_instance *inst, const void *x, size_t nx, const char *fname)
{
    if (nx != (size_t)TC_MODEL_DEF.n_me_states || (!x && nx))
        return TC_FAIL(inst, TC_ERROR, "%s: nx = %lu, this model has %d states", fname,
                       (unsigned long)nx, TC_MODEL_DEF.n_me_states);
    return TC_OK;
}

int tc_me_set_states(tc_instance *inst, const double x[], size_t nx, const char *fname)
{
    size_t i;
    if (check_nx(inst, x, nx, fname) != TC_OK) return TC_ERROR;
    for (i = 0; i < nx; i++)
        if (!isfinite(x[i]))
            return TC_FAIL(inst, TC_ERROR, "%s: state %s = %g is not finite; refused", fname,
                           TC_MODEL_DEF.vars[TC_MODEL_DEF.me_state_vrs[i]].name, x[i]);
    TC_MODEL_OPS.set_me_states(&TC_MODEL_DEF, inst->model, x, inst->x);
    return TC_OK;
}

/* the model to evaluate: the instance's, or in initialization mode one of the current parameters */
static int me_model(tc_instance *inst, void **tmp, double **x, const char *fname)
{
    char msg[TC_MSG];
    *tmp = NULL;
    if (inst->model) { *x = inst->x; return 0; }
    *x = (double *)calloc((size_t)inst->n_state + 1, sizeof(double));
    if (!*x) return 1;
    if (TC_MODEL_OPS.build(&TC_MODEL_DEF, inst->values, tmp, *x, msg, sizeof msg) != 0) {
        tc_log(inst, TC_ERROR, TC_CAT_ERROR, "%s: %s", fname, msg);
        free(*x);
        *x = NULL;
        return 1;
    }
    return 0;
}

int tc_me_derivatives(tc_instance *inst, double dx[], size_t nx, const char *fname)
{
    void *tmp;
    double *x;
    size_t i;
    if (check_nx(inst, dx, nx, fname) != TC_OK) return TC_ERROR;
    if (me_model(inst, &tmp, &x, fname) != 0) return TC_ERROR;
    TC_MODEL_OPS.me_derivatives(&TC_MODEL_DEF, tmp ? tmp : inst->model, inst->values, x, inst->time, dx);
    if (tmp) { TC_MODEL_OPS.free_model(tmp); free(x); }
    for (i = 0; i < nx; i++)
        if (!isfinite(dx[i]))
            return TC_FAIL(inst, TC_ERROR, "%s: non-finite derivative (a non-finite input?)", fname);
    return TC_OK;
}

int tc_me_indicators(tc_instance *inst, double ind[], size_t ni, const char *fname)
{
    void *tmp;
    double *x;
    int r;
    if (ni != (size_t)tc_me_n_indicators() || (!ind && ni))
        return TC_FAIL(inst, TC_ERROR, "%s: ni = %lu, this model has %d event indicators", fname,
                       (unsigned long)ni, tc_me_n_indicators());
    if (ni == 0) return TC_OK;
    if (inst->phase == TC_INSTANTIATED || inst->phase == TC_FAILED)
        return TC_FAIL(inst, TC_ERROR, "%s called before initialization; refused", fname);
    if (me_model(inst, &tmp, &x, fname) != 0) return TC_ERROR;
    r = TC_MODEL_OPS.indicators(&TC_MODEL_DEF, tmp ? tmp : inst->model, inst->values, x, inst->time, ind);
    if (tmp) { TC_MODEL_OPS.free_model(tmp); free(x); }
    if (r != 0) return TC_FAIL(inst, TC_ERROR, "%s: out of memory", fname);
    return TC_OK;
}

int tc_me_get_states(tc_instance *inst, double x[], size_t nx, const char *fname)
{
    void *tmp;
    double *xs;
    if (check_nx(inst, x, nx, fname) != TC_OK) return TC_ERROR;
    if (me_model(inst, &tmp, &xs, fname) != 0) return TC_ERROR;
    TC_MODEL_OPS.get_me_states(&TC_MODEL_DEF, tmp ? tmp : inst->model, xs, x);
    if (tmp) { TC_MODEL_OPS.free_model(tmp); free(xs); }
    return TC_OK;
}

int tc_me_nominals(tc_instance *inst, double nominal[], size_t nx, const char *fname)
{
    size_t i;
    if (check_nx(inst, nominal, nx, fname) != TC_OK) return TC_ERROR;
    for (i = 0; i < nx; i++) nominal[i] = TC_ME_NOMINALS[i];
    return TC_OK;
}
