/*
 * motor_fmu.c -- the FMI model of DCServoMotor and InductionMotor (TC_MODEL_OPS) over motors.h.
 *
 * State: (i, z) for the DC servo, (M) for the induction motor -- also the Model Exchange states.
 * Co-Simulation steps are motors.h's exact steps with the inputs held (zero-order hold; input
 * derivatives are refused: canInterpolateInputs = false).  Model Exchange: the right-hand side
 * of motors.h; the trapezoid's breakpoints (0, tp, tT) are reported as time events.  The
 * exponential cache of the DC servo never changes a result (exact keys), so it is no part of
 * the FMU state.
 */
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_common.h"
#include "motor_fmu.h"
#include "motors.h"

typedef struct {
    int kind;
    TcDcParams dc;
    TcImParams im;
    TcDcCache cache;
    int vr_w0, vr_wref;
} motor;

static const size_t DC_FIELDS[] = {
    offsetof(TcDcParams, R), offsetof(TcDcParams, L), offsetof(TcDcParams, kt), offsetof(TcDcParams, Kp),
    offsetof(TcDcParams, Ki), offsetof(TcDcParams, U_max), offsetof(TcDcParams, profile),
    offsetof(TcDcParams, eps0), offsetof(TcDcParams, tp), offsetof(TcDcParams, tT),
    offsetof(TcDcParams, w_const), offsetof(TcDcParams, i_start), offsetof(TcDcParams, z_start)};
static const size_t IM_FIELDS[] = {
    offsetof(TcImParams, M_k), offsetof(TcImParams, s_k), offsetof(TcImParams, w_sync),
    offsetof(TcImParams, T_e), offsetof(TcImParams, M_start)};

static int motor_n_state(const tc_model_def *def)
{
    return def->kind == TC_KIND_DC ? TC_DC_NX : TC_IM_NX;
}

static void free_motor(void *p) { free(p); }

static int motor_build(const tc_model_def *def, const double *v, void **out, double *x0, char *msg, size_t n)
{
    motor *m = (motor *)calloc(1, sizeof *m);
    int i, nf = def->kind == TC_KIND_DC ? (int)(sizeof DC_FIELDS / sizeof DC_FIELDS[0])
                                        : (int)(sizeof IM_FIELDS / sizeof IM_FIELDS[0]);
    *out = NULL;
    if (!m) { snprintf(msg, n, "out of memory"); return 1; }
    m->kind = def->kind;
    m->vr_w0 = m->vr_wref = -1;
    tc_dc_default_params(&m->dc);
    tc_im_default_params(&m->im);
    for (i = 0; i < def->n_vars; i++) {
        const tc_var *var = &def->vars[i];
        if (var->role == TC_R_M_IN_W0) m->vr_w0 = i;
        else if (var->role == TC_R_M_IN_WREF) m->vr_wref = i;
        else if (var->role == TC_R_M_PARAM && var->index >= 0 && var->index < nf) {
            char *base = def->kind == TC_KIND_DC ? (char *)&m->dc : (char *)&m->im;
            size_t off = def->kind == TC_KIND_DC ? DC_FIELDS[var->index] : IM_FIELDS[var->index];
            memcpy(base + off, &v[i], sizeof(double));
        }
    }
    if (def->kind == TC_KIND_DC) {
        TcDcState s;
        if (tc_dc_validate(&m->dc, msg, n)) { free(m); return 1; }
        tc_dc_init_state(&m->dc, &s);
        x0[0] = s.i;
        x0[1] = s.z;
        tc_dc_cache_init(&m->cache);
    } else {
        TcImState s;
        if (tc_im_validate(&m->im, msg, n)) { free(m); return 1; }
        tc_im_init_state(&m->im, &s);
        x0[0] = s.M;
    }
    *out = m;
    return 0;
}

static double in_w0(const motor *m, const double *values) { return m->vr_w0 >= 0 ? values[m->vr_w0] : 0.0; }
static double in_wref(const motor *m, const double *values) { return m->vr_wref >= 0 ? values[m->vr_wref] : 0.0; }

static int motor_step(const tc_model_def *def, void *p, const double *values, const double *dvalues,
                      const double *x, double t, double h, double *xnew, char *msg, size_t n)
{
    motor *m = (motor *)p;
    int i;
    for (i = 0; i < def->n_vars; i++)
        if (def->vars[i].causality == TC_INPUT && dvalues[i] != 0.0) {
            snprintf(msg, n, "input derivatives are not supported by this FMU (canInterpolateInputs = false)");
            return 1;
        }
    if (m->kind == TC_KIND_DC) {
        TcDcState s;
        s.i = x[0];
        s.z = x[1];
        if (tc_dc_step(&m->dc, &m->cache, &s, t, h, in_w0(m, values), in_wref(m, values), msg, n) != TC_STEP_OK)
            return 1;
        xnew[0] = s.i;
        xnew[1] = s.z;
    } else {
        TcImState s;
        s.M = x[0];
        if (tc_im_step(&m->im, &s, t, h, in_w0(m, values), msg, n) != TC_STEP_OK) return 1;
        xnew[0] = s.M;
    }
    return 0;
}

static void motor_derivatives(const tc_model_def *def, const void *p, const double *values,
                              const double *x, double t, double *dx)
{
    const motor *m = (const motor *)p;
    (void)def;
    if (m->kind == TC_KIND_DC) {
        TcDcState s;
        s.i = x[0];
        s.z = x[1];
        tc_dc_derivatives(&m->dc, &s, t, in_w0(m, values), in_wref(m, values), 0.0, dx);
    } else {
        TcImState s;
        s.M = x[0];
        tc_im_derivatives(&m->im, &s, t, in_w0(m, values), dx);
    }
}

static double motor_output(const tc_model_def *def, const void *p, const double *values, const double *x,
                           double t, int vr)
{
    const motor *m = (const motor *)p;
    const tc_var *var = &def->vars[vr];
    if (var->role == TC_R_M_STATE) return x[var->index];
    if (var->role == TC_R_M_DER) {
        double dx[TC_DC_NX];
        motor_derivatives(def, p, values, x, t, dx);
        return dx[var->index];
    }
    if (var->role != TC_R_M_OUT) return NAN;
    if (m->kind == TC_KIND_DC) {
        TcDcState s;
        TcDcOutputs o;
        double f[5];
        s.i = x[0];
        s.z = x[1];
        tc_dc_outputs(&m->dc, &s, t, in_w0(m, values), in_wref(m, values), &o);
        f[0] = o.M0; f[1] = o.i; f[2] = o.u; f[3] = o.w_set; f[4] = o.e;
        return var->index >= 0 && var->index < 5 ? f[var->index] : NAN;
    } else {
        TcImState s;
        TcImOutputs o;
        double f[3];
        s.M = x[0];
        tc_im_outputs(&m->im, &s, t, in_w0(m, values), &o);
        f[0] = o.M0; f[1] = o.s; f[2] = o.M_st;
        return var->index >= 0 && var->index < 3 ? f[var->index] : NAN;
    }
}

static void motor_copy_states(const tc_model_def *def, const void *p, const double *from, double *to)
{
    (void)p;
    memcpy(to, from, sizeof(double) * (size_t)motor_n_state(def));
}

static int motor_next_event(const tc_model_def *def, const void *p, double t, double *next)
{
    const motor *m = (const motor *)p;
    double pts[3];
    int k;
    (void)def;
    if (m->kind != TC_KIND_DC || (int)m->dc.profile != TC_PROFILE_TRAPEZOID) return 0;
    pts[0] = 0.0; pts[1] = m->dc.tp; pts[2] = m->dc.tT;
    for (k = 0; k < 3; k++)
        if (pts[k] > t * (1.0 + 1e-14) + 1e-300 && pts[k] > t) { *next = pts[k]; return 1; }
    return 0;
}

static int motor_save_extra(const void *p, double *buf, int max) { (void)p; (void)buf; (void)max; return 0; }

static int motor_restore_extra(const tc_model_def *def, void *p, void *old, const double *buf, int nk,
                               char *msg, size_t n)
{
    (void)def; (void)p; (void)old; (void)buf; (void)nk; (void)msg; (void)n;
    return 0;
}

static void motor_summary(const tc_model_def *def, const void *p, char *msg, size_t n)
{
    const motor *m = (const motor *)p;
    if (m->kind == TC_KIND_DC)
        snprintf(msg, n, "%s: R = %g, L = %g, kt = %g, Kp = %g, Ki = %g, U_max = %g, profile = %d; "
                 "exact steps, inputs held", def->model_identifier, m->dc.R, m->dc.L, m->dc.kt, m->dc.Kp,
                 m->dc.Ki, m->dc.U_max, (int)m->dc.profile);
    else
        snprintf(msg, n, "%s: M_k = %g, s_k = %g, w_sync = %g, T_e = %g; exact steps, inputs held",
                 def->model_identifier, m->im.M_k, m->im.s_k, m->im.w_sync, m->im.T_e);
}

const tc_model_ops TC_MODEL_OPS = {
    motor_n_state, motor_build, free_motor, motor_step, motor_output,
    motor_copy_states, motor_copy_states, motor_derivatives, motor_next_event,
    motor_save_extra, 0, motor_restore_extra, motor_summary, NULL, NULL, NULL, NULL, NULL, 0,
};
