/* motors.c -- see motors.h.  Each function follows its Python twin in torsionchain.motor
   (named in the comments), operation for operation, so that the results agree to rounding.
   Past 500 lines because it is one unit: both motors, their validation and messages (with a
   Python-repr formatter) share the helpers and are compiled into each motor FMU together. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "motors.h"
#include "tc_expm.h"

/* indices of the augmented state X = (i, z, e, g, w0, us[, wd]) */
enum { XI = 0, XZ, XE, XG, XW, XUS, NX6, XWD = NX6, NX7 };

/* ------------------------------------------------------------------ messages */
/* d[0].d[1..nd-1] e exp10 as text for strtod */
static double read_digits(int neg, const char *d, int nd, int exp10)
{
    char t[48];
    int k, j = 0;
    if (neg) t[j++] = '-';
    t[j++] = d[0];
    t[j++] = '.';
    for (k = 1; k < nd; k++) t[j++] = d[k];
    snprintf(t + j, sizeof t - (size_t)j, "0e%d", exp10);
    return strtod(t, NULL);
}

/* add delta (+1 or -1) to the last of nd decimal digits, carrying; keeps nd digits */
static void bump(char *d, int nd, int *exp10, int delta)
{
    int k = nd - 1;
    if (delta > 0) {
        while (k >= 0 && d[k] == '9') d[k--] = '0';
        if (k >= 0) d[k]++;
        else { d[0] = '1'; (*exp10)++; }          /* 9.99 + 0.01 = 1.00e+1 */
    } else {
        while (k >= 0 && d[k] == '0') d[k--] = '9';
        if (k >= 0) d[k]--;
        if (d[0] == '0') {                            /* 1.00 - 0.01 = 9.90e-1 */
            memmove(d, d + 1, (size_t)nd - 1);
            d[nd - 1] = '9';
            (*exp10)--;
        }
    }
}

/* The shortest digits that read back as v (Python's repr, David Gay's mode 0): at each length
   the correctly rounded digits, or else their neighbour on the other side of v (needed where
   the gap to the next double differs on the two sides, at powers of two). */
static int shortest_digits(double v, char *digits, int *exp10)
{
    char tmp[48], c[20];
    int prec, nd, e;
    for (prec = 1; prec <= 17; prec++) {
        const char *s, *ep;
        snprintf(tmp, sizeof tmp, "%.*e", prec - 1, v);
        s = tmp[0] == '-' ? tmp + 1 : tmp;
        ep = strchr(tmp, 'e');
        for (nd = 0; s < ep; s++)
            if (*s != '.') digits[nd++] = *s;
        *exp10 = atoi(ep + 1);
        if (strtod(tmp, NULL) == v) return nd;
        if (prec == 17) return nd;
        {
            double r = read_digits(v < 0, digits, nd, *exp10);
            int delta = (fabs(r) < fabs(v)) ? 1 : -1;
            memcpy(c, digits, (size_t)nd);
            e = *exp10;
            bump(c, nd, &e, delta);
            if (read_digits(v < 0, c, nd, e) == v) {
                memcpy(digits, c, (size_t)nd);
                *exp10 = e;
                return nd;
            }
        }
    }
    return nd;
}

void tc_py_repr(double v, char *buf, size_t n)
{
    char digits[20], out[64];
    int exp10 = 0, nd, k;
    size_t j = 0;
    if (n == 0) return;
    if (isnan(v)) { snprintf(buf, n, "nan"); return; }
    if (isinf(v)) { snprintf(buf, n, "%sinf", v < 0 ? "-" : ""); return; }
    if (v == 0.0) { snprintf(buf, n, "%s", signbit(v) ? "-0.0" : "0.0"); return; }
    nd = shortest_digits(v, digits, &exp10);
    while (nd > 1 && digits[nd - 1] == '0') nd--;
    if (v < 0) out[j++] = '-';
    if (exp10 >= -4 && exp10 < 16) {                  /* Python 'r': fixed notation */
        if (exp10 < 0) {
            out[j++] = '0'; out[j++] = '.';
            for (k = 0; k < -exp10 - 1; k++) out[j++] = '0';
            for (k = 0; k < nd; k++) out[j++] = digits[k];
        } else {
            for (k = 0; k <= exp10; k++) out[j++] = k < nd ? digits[k] : '0';
            out[j++] = '.';
            if (nd > exp10 + 1)
                for (k = exp10 + 1; k < nd; k++) out[j++] = digits[k];
            else
                out[j++] = '0';
        }
        out[j] = '\0';
    } else {                                          /* d[.ddd]e+XX */
        out[j++] = digits[0];
        if (nd > 1) {
            out[j++] = '.';
            for (k = 1; k < nd; k++) out[j++] = digits[k];
        }
        snprintf(out + j, sizeof out - j, "e%c%02d", exp10 < 0 ? '-' : '+', abs(exp10));
    }
    snprintf(buf, n, "%s", out);
}

/* "<field> = <repr>: <reason>" (torsionchain.params.ParameterError) */
static int param_error(char *msg, size_t n, const char *field, double value, const char *reason)
{
    char r[40];
    tc_py_repr(value, r, sizeof r);
    if (msg && n) snprintf(msg, n, "%s = %s: %s", field, r, reason);
    return 1;
}

static const char FINITE[] = "must be finite (got NaN or infinity)";

static int check_finite(char *msg, size_t n, const char *f, double v)
{
    return isfinite(v) ? 0 : param_error(msg, n, f, v, FINITE);
}

static int check_positive(char *msg, size_t n, const char *f, double v)
{
    if (check_finite(msg, n, f, v)) return 1;
    return v <= 0.0 ? param_error(msg, n, f, v, "must be > 0") : 0;
}

static int check_nonnegative(char *msg, size_t n, const char *f, double v)
{
    if (check_finite(msg, n, f, v)) return 1;
    return v < 0.0 ? param_error(msg, n, f, v, "must be >= 0") : 0;
}

/* the refused-step messages of torsionchain.fmu.lifecycle.ModelBase.step */
static int step_error_h(char *msg, size_t n, double t, double h)
{
    char a[40], b[40];
    tc_py_repr(h, a, sizeof a);
    tc_py_repr(t, b, sizeof b);
    if (msg && n) snprintf(msg, n, "communication step size must be > 0 and finite, got %s at t=%s; "
                                   "step discarded, state unchanged", a, b);
    return TC_STEP_BAD_H;
}

static int step_error_t(char *msg, size_t n, double t)
{
    char b[40];
    tc_py_repr(t, b, sizeof b);
    if (msg && n) snprintf(msg, n, "currentCommunicationPoint = %s is not finite; step discarded", b);
    return TC_STEP_BAD_T;
}

/* names[k] = values[k] for the non-finite ones; returns 0 if all are finite */
static int step_error_inputs(char *msg, size_t n, double t, int count, const char *const *names,
                             const double *values)
{
    char list[200], r[40], tb[40];
    size_t j = 0;
    int k, bad = 0;
    list[0] = '\0';
    for (k = 0; k < count; k++) {
        if (isfinite(values[k])) continue;
        tc_py_repr(values[k], r, sizeof r);
        j += (size_t)snprintf(list + j, sizeof list - j, "%s%s = %s", bad ? ", " : "", names[k], r);
        if (j >= sizeof list) j = sizeof list - 1;
        bad++;
    }
    if (!bad) return 0;
    tc_py_repr(t, tb, sizeof tb);
    if (msg && n) snprintf(msg, n, "non-finite input (%s) at t=%s; step discarded, state unchanged",
                           list, tb);
    return TC_STEP_BAD_INPUT;
}

static int step_error_state(char *msg, size_t n, double t, double h)
{
    char a[40], b[40];
    tc_py_repr(t, a, sizeof a);
    tc_py_repr(h, b, sizeof b);
    if (msg && n) snprintf(msg, n, "the step t=%s, h=%s gave a non-finite state; step discarded, "
                                   "state unchanged", a, b);
    return TC_STEP_NONFINITE;
}

/* ------------------------------------------------------------------ reference profile */
/* ReferenceProfile._piece: (value, slope) of the piece that holds from t on */
static void piece(const TcDcParams *p, double t, double *w, double *g)
{
    double eps0 = p->eps0, tp = p->tp, tT = p->tT, dec;
    if (t < 0.0 || t >= tT) { *w = 0.0; *g = 0.0; return; }
    if (t < tp) { *w = eps0 * t; *g = eps0; return; }
    dec = eps0 * tp / (tT - tp);
    *w = eps0 * tp - dec * (t - tp);
    *g = -dec;
}

static int profile_of(const TcDcParams *p)
{
    return (int)p->profile;
}

double tc_ref_value(const TcDcParams *p, double t, double w_in)
{
    double w, g;
    switch (profile_of(p)) {
    case TC_PROFILE_CONSTANT: return p->w_const;
    case TC_PROFILE_INPUT: return w_in;
    default: piece(p, t, &w, &g); return w;
    }
}

double tc_ref_slope(const TcDcParams *p, double t)
{
    double w, g;
    if (profile_of(p) != TC_PROFILE_TRAPEZOID) return 0.0;
    piece(p, t, &w, &g);
    return g;
}

/* ------------------------------------------------------------------ DC servo: parameters */
void tc_dc_default_params(TcDcParams *p)
{
    p->R = 0.2; p->L = 2e-3; p->kt = 4.0; p->Kp = 5.0; p->Ki = 50.0; p->U_max = 0.0;
    p->profile = 0.0; p->eps0 = 10.0; p->tp = 3.0; p->tT = 6.0; p->w_const = 0.0;
    p->i_start = 0.0; p->z_start = 0.0;
}

int tc_dc_validate(const TcDcParams *p, char *msg, size_t n)
{
    double v = p->profile;
    if (msg && n) msg[0] = '\0';
    /* DCServoParams.__post_init__ */
    if (check_positive(msg, n, "R", p->R) || check_positive(msg, n, "L", p->L)
        || check_positive(msg, n, "kt", p->kt) || check_nonnegative(msg, n, "Kp", p->Kp)
        || check_nonnegative(msg, n, "Ki", p->Ki) || check_nonnegative(msg, n, "U_max", p->U_max))
        return 1;
    /* ReferenceProfile.__post_init__ (_profile_kind first) */
    if (check_finite(msg, n, "profile", v)) return 1;
    if (!(v == 0.0 || v == 1.0 || v == 2.0))
        return param_error(msg, n, "profile", v, "must be 0 (trapezoid), 1 (constant) or 2 (input)");
    if (check_finite(msg, n, "eps0", p->eps0) || check_finite(msg, n, "w_const", p->w_const)) return 1;
    if (profile_of(p) == TC_PROFILE_TRAPEZOID) {
        if (check_positive(msg, n, "tp", p->tp) || check_positive(msg, n, "tT", p->tT)) return 1;
        if (!(p->tT > p->tp)) {
            char reason[64], r[40];
            tc_py_repr(p->tp, r, sizeof r);
            snprintf(reason, sizeof reason, "must be > tp = %s", r);
            return param_error(msg, n, "tT", p->tT, reason);
        }
    }
    /* DCServoModel.STARTS */
    return check_finite(msg, n, "i_start", p->i_start) || check_finite(msg, n, "z_start", p->z_start);
}

void tc_dc_init_state(const TcDcParams *p, TcDcState *x)
{
    x->i = p->i_start;
    x->z = p->z_start;
}

void tc_dc_cache_init(TcDcCache *c)
{
    memset(c, 0, sizeof *c);
}

/* ------------------------------------------------------------------ DC servo: controller */
static double demand(const TcDcParams *p, double z, double e)
{
    return p->Kp * e + p->Ki * z;                     /* voltage_demand */
}

int tc_dc_mode(const TcDcParams *p, double z, double e, double g, double edot, double *sigma)
{
    double v, U = p->U_max, s, vdot_linear, vdot_frozen;
    (void)g;
    *sigma = 0.0;
    if (!(U > 0.0)) return TC_MODE_LINEAR;
    v = demand(p, z, e);
    if (fabs(v) > U * (1.0 + TC_LIMIT_RTOL)) { *sigma = copysign(1.0, v); return TC_MODE_SATURATED; }
    if (fabs(v) < U * (1.0 - TC_LIMIT_RTOL)) return TC_MODE_LINEAR;
    s = copysign(1.0, v);
    vdot_linear = p->Kp * edot + p->Ki * e;
    vdot_frozen = p->Kp * edot;
    if (s * vdot_linear <= 0.0) return TC_MODE_LINEAR;
    *sigma = s;
    if (s * vdot_frozen >= 0.0 || p->Ki == 0.0) return TC_MODE_SATURATED;
    return TC_MODE_SLIDING;
}

double tc_dc_voltage(const TcDcParams *p, double z, double e)
{
    double v = demand(p, z, e), U = p->U_max, lo;
    if (!(U > 0.0)) return v;
    lo = (-U > v) ? -U : v;                           /* Python max(v, -U), NaN kept */
    return (U < lo) ? U : lo;                         /* Python min(., U) */
}

/* ------------------------------------------------------------------ DC servo: exponentials */
/* DCServoMotor._matrix (row-major nx x nx); nx = 7 adds the rotor acceleration wd (w0' = wd) for
   a first-order hold of w0, and g is then the error's slope (reference slope - wd) */
static void dc_matrix(const TcDcParams *p, int mode, int nx, double *A)
{
    memset(A, 0, sizeof(double) * (size_t)(nx * nx));
    A[XI * nx + XI] = -p->R / p->L;
    A[XI * nx + XW] = -p->kt / p->L;
    A[XE * nx + XG] = 1.0;
    if (nx > NX6) A[XW * nx + XWD] = 1.0;
    if (mode == TC_MODE_LINEAR) {
        A[XI * nx + XZ] = p->Ki / p->L;
        A[XI * nx + XE] = p->Kp / p->L;
        A[XZ * nx + XE] = 1.0;
    } else {
        A[XI * nx + XUS] = 1.0 / p->L;
        if (mode == TC_MODE_SLIDING && p->Ki > 0.0)   /* never sliding for Ki = 0 */
            A[XZ * nx + XG] = -p->Kp / p->Ki;
    }
}

/* The rows of expm(A d) other than the current's are polynomials in d, written here exactly:
   e, g, w0, us (and wd) follow e' = g, w0' = wd, g' = us' = wd' = 0, and z = z + e d + g d^2/2
   (linear), z (saturated), z - (Kp/Ki) g d (sliding).  Scaling and squaring gives them with
   errors of up to 2^s ulp that repeat every step: a drift of the integrator z that never decays. */
static void exact_rows(const TcDcParams *p, int mode, int nx, double d, double *E)
{
    int k;
    memset(E + nx, 0, sizeof(double) * (size_t)(nx * (nx - 1)));
    for (k = 1; k < nx; k++) E[k * nx + k] = 1.0;
    E[XE * nx + XG] = d;
    if (nx > NX6) E[XW * nx + XWD] = d;
    if (mode == TC_MODE_LINEAR) {
        E[XZ * nx + XE] = d;
        E[XZ * nx + XG] = 0.5 * d * d;
    } else if (mode == TC_MODE_SLIDING && p->Ki > 0.0) {
        E[XZ * nx + XG] = -p->Kp / p->Ki * d;
    }
}

/* expm(A_mode d) (nx x nx) into E; 0, or -1 if the exponential failed */
static int transition(const TcDcParams *p, TcDcCache *c, int mode, int nx, double d, double *E)
{
    double A[NX7 * NX7], work[8 * NX7 * NX7];
    int piv[NX7], k, key_mode = mode + 3 * (nx - NX6);
    size_t bytes = sizeof(double) * (size_t)(nx * nx);
    if (c) {
        const double key[5] = {p->R, p->L, p->kt, p->Kp, p->Ki};
        if (!c->valid || memcmp(c->pkey, key, sizeof key) != 0) {
            tc_dc_cache_init(c);
            memcpy(c->pkey, key, sizeof key);
            c->valid = 1;
        }
        for (k = 0; k < c->n; k++)
            if (c->mode[k] == key_mode && c->d[k] == d) {
                memcpy(E, c->E[k], bytes);
                return 0;
            }
    }
    dc_matrix(p, mode, nx, A);
    for (k = 0; k < nx * nx; k++) A[k] *= d;
    if (tc_expm(nx, A, E, work, piv) < 0) return -1;
    exact_rows(p, mode, nx, d, E);
    if (c) {                                          /* first in, first out */
        k = c->n < TC_DC_CACHE ? c->n++ : c->next;
        c->next = (k + 1) % TC_DC_CACHE;
        c->mode[k] = key_mode;
        c->d[k] = d;
        memcpy(c->E[k], E, bytes);
    }
    return 0;
}

/* ------------------------------------------------------------------ DC servo: events */
/* _quadratic_roots: real roots of a x^2 + b x + c; returns their count */
static int quadratic_roots(double a, double b, double c, double r[2])
{
    double disc, q;
    if (a == 0.0) {
        if (b == 0.0) return 0;
        r[0] = -c / b;
        return 1;
    }
    disc = b * b - 4.0 * a * c;
    if (disc < 0.0) return 0;
    q = -0.5 * (b + copysign(tc_sqrt(disc), b));
    r[0] = q / a;
    if (q == 0.0) return 1;
    r[1] = c / q;
    return 2;
}

/* DCServoMotor._event: time to the next mode switch in (0, d_max] (d_max if none) */
static double next_event(const TcDcParams *p, int mode, double sigma, const double *X, double d_max)
{
    double z = X[XZ], e = X[XE], g = X[XG], U = p->U_max, tiny = 1e-13 * d_max;
    if (!(U > 0.0)) return d_max;
    if (mode == TC_MODE_LINEAR) {
        double v0 = demand(p, z, e), v1 = p->Kp * g + p->Ki * e, v2 = 0.5 * p->Ki * g;
        double best = d_max, r[2], levels[2];
        int l, k, nr;
        levels[0] = U;
        levels[1] = -U;
        for (l = 0; l < 2; l++) {
            nr = quadratic_roots(v2, v1, v0 - levels[l], r);
            for (k = 0; k < nr; k++)
                if (tiny < r[k] && r[k] < best) best = r[k];
        }
        return best;
    }
    if (mode == TC_MODE_SATURATED) {
        double rate = p->Kp * g;                      /* z frozen */
        if (sigma * rate < 0.0) {
            double r = (sigma * U - demand(p, z, e)) / rate;
            if (tiny < r && r < d_max) return r;
        }
        return d_max;
    }
    if (g != 0.0 && p->Ki > 0.0) {                    /* sliding ends at sigma (Kp g + Ki e) = 0 */
        double r = (-p->Kp * g / p->Ki - e) / g;
        if (tiny < r && r < d_max) return r;
    }
    return d_max;
}

/* ------------------------------------------------------------------ DC servo: stepping */
/* ReferenceProfile.segments: cuts t0 < breakpoints < t1; returns the number of cut points */
static int segment_cuts(const TcDcParams *p, double t0, double t1, double cuts[5])
{
    int n = 0, k;
    cuts[n++] = t0;
    if (profile_of(p) == TC_PROFILE_TRAPEZOID) {
        const double bps[3] = {0.0, p->tp, p->tT};
        for (k = 0; k < 3; k++)
            if (t0 < bps[k] && bps[k] < t1) cuts[n++] = bps[k];
    }
    cuts[n++] = t1;
    return n;
}

int tc_dc_step(const TcDcParams *p, TcDcCache *cache, TcDcState *x, double t, double h, double w0,
               double w_in, char *msg, size_t n)
{
    return tc_dc_step_ramp(p, cache, x, t, h, w0, 0.0, w_in, 0.0, msg, n);
}

/* one profile segment [a, b] from (i, z); w0a, ga: w0 and the error slope at a */
static int dc_segment(const TcDcParams *p, TcDcCache *cache, int nx, double a, double b, double w_a,
                      double w0a, double wd, double ge, double *i, double *z)
{
    double X[NX7], tau = a;
    int switches = 0;
    X[XI] = *i; X[XZ] = *z; X[XE] = w_a - w0a; X[XG] = ge; X[XW] = w0a; X[XUS] = 0.0;
    if (nx > NX6) X[XWD] = wd;
    for (;;) {
        double d_max = b - tau, sigma, d, E[NX7 * NX7], Y[NX7];
        int mode, r, c;
        if (d_max <= 0.0) break;
        mode = tc_dc_mode(p, X[XZ], X[XE], ge, ge, &sigma);
        X[XUS] = sigma * p->U_max;
        d = switches >= TC_DC_MAX_SWITCHES ? d_max : next_event(p, mode, sigma, X, d_max);
        if (transition(p, cache, mode, nx, d, E) != 0) return -1;
        for (r = 0; r < nx; r++) {
            double acc = 0.0;
            for (c = 0; c < nx; c++) acc += E[r * nx + c] * X[c];
            Y[r] = acc;
        }
        memcpy(X, Y, sizeof(double) * (size_t)nx);
        if (d >= d_max) break;
        tau += d;
        switches++;
    }
    *i = X[XI];
    *z = X[XZ];
    return 0;
}

int tc_dc_step_ramp(const TcDcParams *p, TcDcCache *cache, TcDcState *x, double t, double h,
                    double w0, double w0dot, double w_in, double w_in_dot, char *msg, size_t n)
{
    static const char *const names[4] = {"w0", "w_ref", "der(w0)", "der(w_ref)"};
    double inputs[4], cuts[5], i = x->i, z = x->z, t1 = t + h;
    int ncut, s, prof = profile_of(p), nx;
    if (msg && n) msg[0] = '\0';
    if (!(isfinite(h) && h > 0.0)) return step_error_h(msg, n, t, h);
    if (!isfinite(t)) return step_error_t(msg, n, t);
    inputs[0] = w0;
    inputs[1] = prof == TC_PROFILE_INPUT ? w_in : 0.0;
    inputs[2] = w0dot;
    inputs[3] = prof == TC_PROFILE_INPUT ? w_in_dot : 0.0;
    if (step_error_inputs(msg, n, t, 4, names, inputs)) return TC_STEP_BAD_INPUT;
    if (prof != TC_PROFILE_INPUT) w_in_dot = 0.0;
    nx = (w0dot != 0.0 || w_in_dot != 0.0) ? NX7 : NX6;
    ncut = segment_cuts(p, t, t1, cuts);
    for (s = 0; s + 1 < ncut; s++) {
        double a = cuts[s], w_a, g, w0a = nx > NX6 ? w0 + w0dot * (a - t) : w0;
        if (prof == TC_PROFILE_TRAPEZOID) piece(p, a, &w_a, &g);
        else if (prof == TC_PROFILE_CONSTANT) { w_a = p->w_const; g = 0.0; }
        else { w_a = w_in; g = w_in_dot; }            /* a == t: no breakpoints */
        if (dc_segment(p, cache, nx, a, cuts[s + 1], w_a, w0a, w0dot, nx > NX6 ? g - w0dot : g,
                       &i, &z) != 0)
            return step_error_state(msg, n, t, h);
    }
    if (!(isfinite(i) && isfinite(z))) return step_error_state(msg, n, t, h);
    x->i = i;
    x->z = z;
    return TC_STEP_OK;
}

int tc_dc_outputs(const TcDcParams *p, const TcDcState *x, double t, double w0, double w_in,
                  TcDcOutputs *out)
{
    double w_set = tc_ref_value(p, t, w_in), e = w_set - w0;
    out->M0 = p->kt * x->i;
    out->i = x->i;
    out->u = tc_dc_voltage(p, x->z, e);
    out->w_set = w_set;
    out->e = e;
    return 0;
}

void tc_dc_derivatives(const TcDcParams *p, const TcDcState *x, double t, double w0, double w_in,
                       double w0dot, double dx[TC_DC_NX])
{
    double w_set = tc_ref_value(p, t, w_in), g = tc_ref_slope(p, t), e = w_set - w0, sigma, u, dz;
    int mode = tc_dc_mode(p, x->z, e, g, g - w0dot, &sigma);
    if (mode == TC_MODE_LINEAR) {
        u = demand(p, x->z, e);
        dz = e;
    } else {
        u = sigma * p->U_max;
        dz = mode == TC_MODE_SATURATED ? 0.0 : -p->Kp * (g - w0dot) / p->Ki;
    }
    dx[0] = (u - p->R * x->i - p->kt * w0) / p->L;
    dx[1] = dz;
}

int tc_dc_event_indicators(const TcDcParams *p, const TcDcState *x, double t, double w0,
                           double w_in, double *ind)
{
    int k = 0;
    if (p->U_max > 0.0) {
        double v = demand(p, x->z, tc_ref_value(p, t, w_in) - w0);
        ind[k++] = v - p->U_max;
        ind[k++] = v + p->U_max;
    }
    if (profile_of(p) == TC_PROFILE_TRAPEZOID) {
        ind[k++] = t;
        ind[k++] = t - p->tp;
        ind[k++] = t - p->tT;
    }
    return k;
}

/* ------------------------------------------------------------------ induction motor */
void tc_im_default_params(TcImParams *p)
{
    p->M_k = 400.0; p->s_k = 0.15; p->w_sync = 50.0 * 3.14159265358979323846; p->T_e = 0.01;
    p->M_start = 0.0;
}

int tc_im_validate(const TcImParams *p, char *msg, size_t n)
{
    if (msg && n) msg[0] = '\0';
    if (check_positive(msg, n, "M_k", p->M_k) || check_positive(msg, n, "w_sync", p->w_sync)
        || check_positive(msg, n, "T_e", p->T_e) || check_finite(msg, n, "s_k", p->s_k))
        return 1;
    if (!(0.0 < p->s_k && p->s_k < 1.0)) return param_error(msg, n, "s_k", p->s_k, "must be in (0, 1)");
    return check_finite(msg, n, "M_start", p->M_start);
}

void tc_im_init_state(const TcImParams *p, TcImState *x)
{
    x->M = p->M_start;
}

static double slip(const TcImParams *p, double w0)
{
    return (p->w_sync - w0) / p->w_sync;
}

double tc_kloss_torque(const TcImParams *p, double w0)
{
    double s = slip(p, w0);
    return 2.0 * p->M_k * s * p->s_k / (s * s + p->s_k * p->s_k);
}

int tc_im_step(const TcImParams *p, TcImState *x, double t, double h, double w0, char *msg, size_t n)
{
    static const char *const names[1] = {"w0"};
    double M = x->M, Mst, Mnew;
    if (msg && n) msg[0] = '\0';
    if (!(isfinite(h) && h > 0.0)) return step_error_h(msg, n, t, h);
    if (!isfinite(t)) return step_error_t(msg, n, t);
    if (step_error_inputs(msg, n, t, 1, names, &w0)) return TC_STEP_BAD_INPUT;
    Mst = tc_kloss_torque(p, w0);
    Mnew = M + (Mst - M) * -tc_expm1(-h / p->T_e);
    if (!isfinite(Mnew)) return step_error_state(msg, n, t, h);
    x->M = Mnew;
    return TC_STEP_OK;
}

int tc_im_outputs(const TcImParams *p, const TcImState *x, double t, double w0, TcImOutputs *out)
{
    (void)t;
    out->M0 = x->M;
    out->s = slip(p, w0);
    out->M_st = tc_kloss_torque(p, w0);
    return 0;
}

void tc_im_derivatives(const TcImParams *p, const TcImState *x, double t, double w0,
                       double dx[TC_IM_NX])
{
    (void)t;
    dx[0] = (tc_kloss_torque(p, w0) - x->M) / p->T_e;
}
