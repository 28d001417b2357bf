/*
 * tc_links.c -- see tc_links.h.  Every function names the Python it ports
 * (torsionchain/nonlinear/model.py, stepper.py; torsionchain/fmu/links.py); the arithmetic is
 * written in the same order, so the two agree to rounding (the exponentials are the same
 * algorithm, tc_expm.c; the event times to the 1e-14 s of the Newton iteration).  This file is
 * long because it is the port of two Python modules (the per-mode systems and guards, the
 * stepper) that are read together; the FMI glue is in chain_fmu.c.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tc_expm.h"
#include "tc_links.h"

#define DECIDE 99                   /* guard target decided at the event (friction at zero speed) */
#define MODE_CACHE 64               /* mode systems kept (PiecewiseStepper: all; speed only) */
#define TAIL_CACHE 4                /* e^{Z r} of the last, shorter grid interval kept per mode and r (one
                                       per step size a master cycles through) */
#define FLOW_SPLIT 2.0              /* the partial-interval flow: each Taylor piece of norm at most this */
#define FLOW_PIECES 8               /* ... and at most this many pieces (more: a fresh exponential) */
#define FLOW_TERMS 40               /* ... terms of one piece (bound: see flow_taylor) */
#define MAX_EVENTS 200              /* PiecewiseStepper max_events */
#define MAX_RATE 1e5                /* ... max_rate [1/s] */
#define XTOL 1e-14                  /* ... xtol [s] */
#define SUB_FACTOR 1.0              /* ... sub_factor */
#define MAX_K 100000                /* grid intervals of one piece (a piece has <= 257) */
#define TAYLOR_ORDER 12             /* PiecewiseStepper: Taylor rows of a guard, at least ... */
#define MAX_ORDER 48                /* ... and at most */
#define TAIL_RTOL 1e-13             /* ... the remainder's share of the guard's scale where they stop */
#define MAX_DEPTH 48                /* bisection depth below a grid interval */
#define MAX_NODES 4096              /* bisection nodes of one search (then only their ends are checked) */
#define FIRST_RTOL 1e-4             /* Taylor rows tried first on an interval: the fewest (at least 4) whose
                                       remainder is this share of the guard's scale (speed only: the bound
                                       of the rest from the norm; the full rows where it does not clear) */

typedef struct {
    int element, nf, is_max, target;
    double *f, *af;                 /* nf forms of nz entries, and 1e-11 |forms| (model.Guard) */
} guard;

typedef struct {
    int *mode;
    double *Z;                      /* nz x nz */
    int ng;
    guard *g;
    /* the event search (stepper._ModeData): e^{Z dt}, the nf guard forms (guard q: forms
       g0[q] .. g0[q] + g[q].nf - 1), their Taylor rows G[f][i] = f Z^i dt^i / i! (i <= order), the
       remainder constants, the weights W (0: a component no dynamics depends on); a form equal to
       an earlier one up to sign and offset shares its rows i >= 1 (base, sgn) */
    int ready, nf, order, n_first, *g0, *base;
    double *E0, *G, *tailc, *tail8, *W, *sgn;
    const double **form, **aform;
    /* the flow over part of a grid interval (flow_taylor): P = S Z S^-1 dt (S = diag(sc)) and its
       infinity norm; the tails e^{Z r} of the steps' last, shorter intervals (tail_r[i], tail_E[i]) */
    double *P, theta;
    int n_tail, tail_next;
    double tail_r[TAIL_CACHE], *tail_E[TAIL_CACHE];
} msys;

struct tl_chain {
    int fixed, nb, nl, n2, nz;
    double *J, *c, *b, *ratio, *d, *g;
    int *gap, events, fbody;
    double Mf, Mst, bv;             /* reduced (eq 9) */
    double w, dt_sub, piece, *sc;
    msys **modes;
    int n_modes;
    double *work, *bufA, *bufE, *bufE1;
    int *piv;
    tl_event *ev;
    int n_ev, cap_ev;
};

static double dot(int nz, const double *a, const double *z)
{
    double s = 0.0;
    int i;
    for (i = 0; i < nz; i++) s += a[i] * z[i];
    return s;
}

/* out[r] = dot(nz, M + r nz, z) for r < nrows, four rows at a time: each row summed in dot's order
   (the same bits), four independent sums in flight instead of one chain of additions */
static void rows_dot(int nrows, int nz, const double *M, const double *z, double *out)
{
    int r = 0, i;
    for (; r + 4 <= nrows; r += 4) {
        const double *m0 = M + (size_t)r * nz, *m1 = m0 + nz, *m2 = m1 + nz, *m3 = m2 + nz;
        double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
        for (i = 0; i < nz; i++) {
            double zi = z[i];
            s0 += m0[i] * zi; s1 += m1[i] * zi; s2 += m2[i] * zi; s3 += m3[i] * zi;
        }
        out[r] = s0; out[r + 1] = s1; out[r + 2] = s2; out[r + 3] = s3;
    }
    for (; r < nrows; r++) out[r] = dot(nz, M + (size_t)r * nz, z);
}

static void matvec(int nz, const double *M, const double *z, double *out)
{
    rows_dot(nz, nz, M, z, out);
}

/* ------------------------------------------------------------------ linear forms on z (model.py) */
static void link_rows(const tl_chain *ch, int s, double *r)
{
    /* NonlinearChain._link_rows: e @ P, P = I with P[1:, 0] = 1 */
    int j;
    for (j = 0; j < ch->nb; j++) r[j] = 0.0;
    r[s + 1] = 1.0;
    r[s] = -1.0;
    r[0] = 0.0;
    for (j = 0; j < ch->nb; j++) r[0] += (j == s + 1) ? 1.0 : (j == s ? -1.0 : 0.0);
}

static void form(const tl_chain *ch, double *z, const double *y, const double *v, double cst)
{
    memset(z, 0, sizeof(double) * (size_t)ch->nz);
    if (y) memcpy(z, y, sizeof(double) * (size_t)ch->nb);
    if (v) memcpy(z + ch->nb, v, sizeof(double) * (size_t)ch->nb);
    z[2 * ch->nb + 2] = cst;
}

static void link_torque_form(const tl_chain *ch, int s, int m, double *z)
{
    double re[ch->nb], y[ch->nb], v[ch->nb];
    int j;
    link_rows(ch, s, re);
    for (j = 0; j < ch->nb; j++) { y[j] = ch->c[s] * re[j]; v[j] = ch->b[s] * re[j]; }
    form(ch, z, y, v, -ch->c[s] * m * ch->g[s]);
}

static void deflection_form(const tl_chain *ch, int s, double offset, double *z)
{
    double re[ch->nb];
    link_rows(ch, s, re);
    form(ch, z, re, NULL, -offset);
}

static void speed_form(const tl_chain *ch, int k, double *z)
{
    double v[ch->nb];
    memset(v, 0, sizeof v);
    v[k] = 1.0;
    if (k > 0) v[0] = 1.0;
    form(ch, z, NULL, v, 0.0);
}

static void held_torque_form(const tl_chain *ch, const int *mode, double *z)
{
    double tq[ch->nz];
    int s, i, k = ch->fbody, nz = ch->nz, N = ch->nb;
    memset(z, 0, sizeof(double) * (size_t)nz);
    for (s = 0; s < ch->nl; s++) {
        if (ch->gap[s] && mode[s] == 0) continue;
        link_torque_form(ch, s, ch->gap[s] ? mode[s] : 0, tq);
        if (s == k) for (i = 0; i < nz; i++) z[i] += tq[i];
        else if (s + 1 == k) for (i = 0; i < nz; i++) z[i] -= tq[i];
    }
    if (k == N - 1) z[2 * N + 1] += 1.0;
    if (k == 0 && !ch->fixed) z[2 * N] += 1.0;
}

static void augment(const tl_chain *ch, const double *x, const double *u, const double *du, double *z)
{
    int n2 = ch->n2;
    memcpy(z, x, sizeof(double) * (size_t)n2);
    z[n2] = u[0]; z[n2 + 1] = u[1]; z[n2 + 2] = 1.0;
    z[n2 + 3] = du[0]; z[n2 + 4] = du[1]; z[n2 + 5] = 0.0;
}

/* ------------------------------------------------------------------ per-mode systems */
static void add_guard(const tl_chain *ch, msys *ms, int element, int is_max, int target, const double *f0,
                      const double *f1)
{
    guard *g = &ms->g[ms->ng++];
    int i, nz = ch->nz;
    g->element = element; g->is_max = is_max; g->target = target; g->nf = f1 ? 2 : 1;
    memcpy(g->f, f0, sizeof(double) * (size_t)nz);
    if (f1) memcpy(g->f + nz, f1, sizeof(double) * (size_t)nz);
    for (i = 0; i < g->nf * nz; i++) g->af[i] = 1e-11 * fabs(g->f[i]);
}

static void neg(int nz, double *z) { int i; for (i = 0; i < nz; i++) z[i] = -z[i]; }

static void guards(const tl_chain *ch, const int *mode, msys *ms)
{
    /* NonlinearChain._guards */
    int s, i, nz = ch->nz;
    double a[nz], up[nz], dn[nz];
    for (s = 0; s < ch->nl; s++) {
        double g = ch->g[s], c = ch->c[s];
        if (!ch->gap[s]) continue;
        link_torque_form(ch, s, 1, up);
        link_torque_form(ch, s, -1, dn);
        for (i = 0; i < nz; i++) { up[i] /= c; dn[i] /= c; }
        if (mode[s] == 1) {
            deflection_form(ch, s, g, a); neg(nz, a); neg(nz, up);
            add_guard(ch, ms, s, 1, 0, a, up);
        } else if (mode[s] == -1) {
            deflection_form(ch, s, -g, a);
            add_guard(ch, ms, s, 1, 0, a, dn);
        } else {
            deflection_form(ch, s, g, a);
            add_guard(ch, ms, s, 0, 1, a, up);
            deflection_form(ch, s, -g, a); neg(nz, a); neg(nz, dn);
            add_guard(ch, ms, s, 0, -1, a, dn);
        }
    }
    if (ch->events) {
        int sig = mode[ch->nl];
        if (sig != 0) {
            speed_form(ch, ch->fbody, a);
            for (i = 0; i < nz; i++) a[i] = -sig * a[i];
            add_guard(ch, ms, ch->nl, 1, DECIDE, a, NULL);
        } else {
            double th[nz];
            held_torque_form(ch, mode, th);
            for (i = 0; i < nz; i++) a[i] = th[i] + (i == 2 * ch->nb + 2 ? -ch->Mst : 0.0);
            add_guard(ch, ms, ch->nl, 1, 1, a, NULL);
            for (i = 0; i < nz; i++) a[i] = -th[i] + (i == 2 * ch->nb + 2 ? -ch->Mst : 0.0);
            add_guard(ch, ms, ch->nl, 1, -1, a, NULL);
        }
    }
}

static msys *alloc_msys(const tl_chain *ch)
{
    int nz = ch->nz, ng = 2 * ch->nl + 2, q;
    size_t bytes = sizeof(msys) + sizeof(guard) * (size_t)ng + sizeof(double) * ((size_t)nz * nz + 4 * (size_t)ng * nz)
                   + sizeof(int) * (size_t)(ch->nl + 1) + 16;
    msys *ms = (msys *)calloc(1, bytes);
    double *p;
    if (!ms) return NULL;
    ms->g = (guard *)(ms + 1);
    p = (double *)(ms->g + ng);
    ms->Z = p; p += (size_t)nz * nz;
    for (q = 0; q < ng; q++) { ms->g[q].f = p; p += 2 * nz; ms->g[q].af = p; p += 2 * nz; }
    ms->mode = (int *)p;
    return ms;
}

/* NonlinearChain._absolute: (A, B) on [phi, w], inputs (u0, M_N, 1) */
static void absolute(const tl_chain *ch, const int *mode, double *Aa, double *Ba, double *K, double *D, double *F)
{
    int N = ch->nb, n2 = ch->n2, s, i, j, k = ch->fbody, sig = mode[ch->nl];
    memset(K, 0, sizeof(double) * (size_t)N * N); memset(D, 0, sizeof(double) * (size_t)N * N);
    memset(F, 0, sizeof(double) * (size_t)N * 3);
    memset(Aa, 0, sizeof(double) * (size_t)n2 * n2); memset(Ba, 0, sizeof(double) * (size_t)n2 * 3);
#define KK(a, b) K[(size_t)(a) * N + (b)]
#define DD(a, b) D[(size_t)(a) * N + (b)]
    for (s = 0; s < ch->nl; s++) {
        int m = ch->gap[s] ? mode[s] : 0;
        double off;
        if (ch->gap[s] && m == 0) continue;
        KK(s, s) += ch->c[s]; KK(s, s + 1) += -ch->c[s]; KK(s + 1, s) += -ch->c[s]; KK(s + 1, s + 1) += ch->c[s];
        DD(s, s) += ch->b[s]; DD(s, s + 1) += -ch->b[s]; DD(s + 1, s) += -ch->b[s]; DD(s + 1, s + 1) += ch->b[s];
        off = ch->c[s] * m * ch->g[s];
        F[(s + 1) * 3 + 2] += off;
        F[s * 3 + 2] -= off;
    }
    F[(N - 1) * 3 + 1] += 1.0;
    if (!ch->fixed) F[0] += 1.0;
    if (sig != 0) {
        DD(k, k) += ch->bv;
        F[k * 3 + 2] -= ch->events ? sig * ch->Mf : 0.0;
    }
    for (i = 0; i < N; i++) {
        double minv = 1.0 / ch->J[i];
        Aa[(size_t)i * n2 + N + i] = 1.0;
        for (j = 0; j < N; j++) {
            Aa[(size_t)(N + i) * n2 + j] = -minv * KK(i, j);
            Aa[(size_t)(N + i) * n2 + N + j] = -minv * DD(i, j);
        }
        for (j = 0; j < 3; j++) Ba[(size_t)(N + i) * 3 + j] = minv * F[i * 3 + j];
    }
#undef KK
#undef DD
    if (ch->fixed) {
        for (j = 0; j < n2; j++) Aa[(size_t)N * n2 + j] = 0.0;
        Ba[(size_t)N * 3] = 1.0; Ba[(size_t)N * 3 + 1] = 0.0; Ba[(size_t)N * 3 + 2] = 0.0;
    }
    if (ch->events && sig == 0) {
        for (j = 0; j < n2; j++) Aa[(size_t)(N + k) * n2 + j] = 0.0;
        for (j = 0; j < 3; j++) Ba[(size_t)(N + k) * 3 + j] = 0.0;
    }
}

static int same_mode(const tl_chain *ch, const int *a, const int *b)
{
    return !memcmp(a, b, sizeof(int) * (size_t)(ch->nl + 1));
}

static void free_msys(msys *ms)
{
    int i;
    if (!ms) return;
    for (i = 0; i < ms->n_tail; i++) free(ms->tail_E[i]);
    free(ms->E0);
    free(ms);
}

/* NonlinearChain.mode_system / _build: T^-1 A T, T^-1 B on [y, v] (T = kron(I2, P)), cached */
static msys *mode_system(tl_chain *ch, const int *mode)
{
    int N = ch->nb, n2 = ch->n2, nz = ch->nz, i, j, l;
    double *blk, *K, *D, *F, *Aa, *Ba, *T1;
    msys *ms;
    for (i = 0; i < ch->n_modes; i++)
        if (same_mode(ch, ch->modes[i]->mode, mode)) return ch->modes[i];
    if (!(ms = alloc_msys(ch))) return NULL;
    blk = (double *)malloc(sizeof(double) * (size_t)(2 * N * N + 3 * N + 2 * n2 * n2 + 3 * n2));
    if (!blk) { free(ms); return NULL; }
    K = blk; D = K + N * N; F = D + N * N; Aa = F + 3 * N; Ba = Aa + n2 * n2; T1 = Ba + 3 * n2;
    absolute(ch, mode, Aa, Ba, K, D, F);
    /* T1 = T^-1 Aa: T^-1 subtracts the rotor's row from the others (rows 1..N-1 and N+1..) */
    for (i = 0; i < n2; i++) {
        int r0 = (i > 0 && i < N) ? 0 : (i > N ? N : -1);
        for (j = 0; j < n2; j++) {
            double acc = 0.0;
            if (r0 >= 0) acc += -1.0 * Aa[(size_t)r0 * n2 + j];
            acc += Aa[(size_t)i * n2 + j];
            T1[(size_t)i * n2 + j] = acc;
        }
    }
    for (i = 0; i < n2; i++) {
        int r0 = (i > 0 && i < N) ? 0 : (i > N ? N : -1);
        for (j = 0; j < n2; j++) {
            /* (T1 T)[i][j] = T1[i][j] + (j == 0 ? sum_{l=1..N-1} T1[i][l] : j == N ? sum_{l>N} T1[i][l] : 0) */
            double acc = 0.0;
            for (l = 0; l < n2; l++) {
                double t = (l == j) ? 1.0 : ((j == 0 && l > 0 && l < N) || (j == N && l > N) ? 1.0 : 0.0);
                acc += T1[(size_t)i * n2 + l] * t;
            }
            ms->Z[(size_t)i * nz + j] = acc;
        }
        for (j = 0; j < 3; j++) {
            double acc = 0.0;
            if (r0 >= 0) acc += -1.0 * Ba[(size_t)r0 * 3 + j];
            acc += Ba[(size_t)i * 3 + j];
            ms->Z[(size_t)i * nz + n2 + j] = acc;
        }
    }
    free(blk);
    /* no link acts on phi0 itself (a link's force is c (a difference of angles), the friction's a
       speed): phi0's column is zero, but (T1 T)[i][0] sums -K[i][l] / J_i over l in floating point
       and leaves about eps c / J (6e-8 1/s^2 on the paper train).  Kept, it makes phi0 -- which
       grows without bound while the rotor turns -- a component the dynamics depend on: a spurious
       acceleration growing with phi0, and the event search's remainder bounds (weights) scaled by
       |phi0|, so every grid interval needs the full Taylor rows and more bisection as time goes on */
    for (i = 0; i < n2; i++) ms->Z[(size_t)i * nz] = 0.0;
    for (j = 0; j < 3; j++) ms->Z[(size_t)(n2 + j) * nz + n2 + 3 + j] = 1.0;
    memcpy(ms->mode, mode, sizeof(int) * (size_t)(ch->nl + 1));
    guards(ch, mode, ms);
    if (ch->n_modes >= MODE_CACHE) {          /* the oldest out (never the one in use: see callers) */
        free_msys(ch->modes[0]);
        memmove(ch->modes, ch->modes + 1, sizeof(msys *) * (MODE_CACHE - 1));
        ch->n_modes--;
    }
    ch->modes[ch->n_modes++] = ms;
    return ms;
}

/* ------------------------------------------------------------------ construction */
tl_chain *tl_new(int fixed_end, int n, const double *J, const double *c, const double *b, const double *ratio,
                 const double *d, const double *gaps, double Mf, double bv, double Mst)
{
    tl_chain *ch = (tl_chain *)calloc(1, sizeof *ch);
    double wmax = 0.0, drate = 0.0, *kk;
    int i, nz = 2 * n + 6;
    if (!ch) return NULL;
    ch->fixed = fixed_end; ch->nb = n; ch->nl = n - 1; ch->n2 = 2 * n; ch->nz = nz;
    ch->J = (double *)calloc((size_t)(6 * n + nz + 4 * nz * nz + 16), sizeof(double));
    ch->gap = (int *)calloc((size_t)n + 1, sizeof(int));
    ch->piv = (int *)calloc((size_t)nz + 1, sizeof(int));
    ch->modes = (msys **)calloc(MODE_CACHE, sizeof(msys *));
    ch->work = (double *)calloc((size_t)(8 * nz * nz + 8), sizeof(double));
    if (!ch->J || !ch->gap || !ch->piv || !ch->modes || !ch->work) { tl_free(ch); return NULL; }
    ch->c = ch->J + n; ch->b = ch->c + n; ch->ratio = ch->b + n; ch->d = ch->ratio + n; ch->g = ch->d + n;
    ch->sc = ch->g + n; ch->bufA = ch->sc + nz; ch->bufE = ch->bufA + nz * nz; ch->bufE1 = ch->bufE + nz * nz;
    kk = ch->bufE1 + nz * nz;                 /* n scratch entries */
    memcpy(ch->J, J, sizeof(double) * (size_t)n);
    memcpy(ch->ratio, ratio, sizeof(double) * (size_t)n);
    for (i = 0; i < n - 1; i++) {
        double red = gaps[i] / d[i];          /* NonlinearChain: reduced gap, MIN_GAP */
        ch->c[i] = c[i]; ch->b[i] = b[i]; ch->d[i] = d[i];
        ch->g[i] = red < TL_MIN_GAP ? 0.0 : 0.5 * red;
        ch->gap[i] = ch->g[i] > 0.0;
    }
    ch->fbody = n - 1;
    ch->events = Mf > 0.0 || Mst > 0.0;
    ch->Mf = Mf / ratio[n - 1];
    ch->Mst = Mst / ratio[n - 1];
    ch->bv = bv / (ratio[n - 1] * ratio[n - 1]);
    /* NonlinearChain.velocity_scale */
    for (i = 0; i < n; i++) kk[i] = 0.0;
    for (i = 0; i < n - 1; i++) kk[i] += c[i];
    for (i = 1; i < n; i++) kk[i] += c[i - 1];
    for (i = 0; i < n; i++) if (kk[i] / J[i] > wmax) wmax = kk[i] / J[i];
    ch->w = tc_sqrt(wmax);
    /* NonlinearChain.damping_rate: (b_{s-1} + b_s + bv on the last body) / J; the grid interval
       over the faster of w and a quarter of it (PiecewiseStepper.dt_sub) */
    for (i = 0; i < n; i++) kk[i] = 0.0;
    for (i = 0; i < n - 1; i++) kk[i] += b[i];
    for (i = 1; i < n; i++) kk[i] += b[i - 1];
    kk[n - 1] += ch->bv;
    for (i = 0; i < n; i++) if (kk[i] / J[i] > drate) drate = kk[i] / J[i];
    ch->dt_sub = SUB_FACTOR / tc_fmax(ch->w, 0.25 * drate);
    ch->piece = TL_MAX_SUBGRID * ch->dt_sub;
    for (i = 0; i < nz; i++) ch->sc[i] = (i >= n && i < 2 * n) ? 1.0 / ch->w : 1.0;
    return ch;
}

void tl_free(tl_chain *ch)
{
    int i;
    if (!ch) return;
    for (i = 0; i < ch->n_modes; i++) free_msys(ch->modes[i]);
    free(ch->modes);
    free(ch->ev);
    free(ch->J);
    free(ch->gap);
    free(ch->piv);
    free(ch->work);
    free(ch);
}

int tl_has_stiction(const tl_chain *ch) { return ch->events; }

int tl_mode_valid(const tl_chain *ch, const int *mode)
{
    int s, f = mode[ch->nl];
    for (s = 0; s < ch->nl; s++)
        if (mode[s] < -1 || mode[s] > 1 || (!ch->gap[s] && mode[s] != 1)) return 0;
    return f >= -1 && f <= 1 && (ch->events || f == 1);
}

/* ------------------------------------------------------------------ exponentials, sub-grids */
static int sexpm(tl_chain *ch, const double *Z, double tau, double *E)
{
    /* PiecewiseStepper.expm: velocities scaled */
    double *A = ch->bufA;
    const double *s = ch->sc;
    int i, j, nz = ch->nz;
    for (i = 0; i < nz; i++)
        for (j = 0; j < nz; j++) A[i * nz + j] = (s[i] * Z[i * nz + j] / s[j]) * tau;
    if (tc_expm(nz, A, E, ch->work, ch->piv) < 0) return -1;
    for (i = 0; i < nz; i++)
        for (j = 0; j < nz; j++) E[i * nz + j] = E[i * nz + j] / s[i] * s[j];
    return 0;
}

/* e^{Z tau} z for 0 <= tau <= dt in mode ms, without a fresh exponential: in the scaled state
   y = S z (S = diag(sc): velocities over w) the flow is y(tau) = e^{sig P} y, sig = tau / dt,
   P = S Z S^-1 dt (build_search), theta = ||P||_inf.  sig P is cut into p equal pieces of norm
   a = sig theta / p <= FLOW_SPLIT, each summed by Horner's rule over m + 1 Taylor terms:
     truncation   ||sum_{i > m} (a)^i / i!|| <= a^{m+1} / (m+1)! / (1 - a / (m + 2))      (ratio test)
   with m the least order that puts it at or below u = 2^-53 (a <= 2: m <= 25);
     rounding     Horner on a matrix: |fl(v) - v| <= gamma_{m (nz + 2)} sum_i a^i / i! |y|
                  <= m (nz + 2) u e^a ||y||_inf  (Higham, Accuracy and Stability, sec. 5.1, per term
                  one product of nz terms and one sum);
   so each piece is e^{a P / theta} y to (1 + m (nz + 2) e^a) u ||y||_inf, and the p pieces, each
   of norm <= e^a, to p (1 + m (nz + 2) e^a) u e^{sig theta} ||y||_inf in all: for the paper train
   (nz = 14; theta 1.0 in the gap modes, 1.64 in contact: m = 18, 21) 2.4e-13 and 9.9e-13 of
   ||y||_inf at sig = 1 (tests/test_native_links.py checks it against tc_expm).  The fresh exponential (tc_expm, Pade, the
   same u-order backward error) is taken where p would pass FLOW_PIECES (a heavily damped mode, a
   long tau) or m FLOW_TERMS.  Returns 0, or -1 where that exponential fails. */
static int flow_taylor(tl_chain *ch, const msys *ms, const double *z, double tau, double *out)
{
    int nz = ch->nz, i, j, k, p, m;
    double sig = tau / ch->dt_sub, a, term, y[nz], v[nz], w[nz];
    const double *s = ch->sc;
    if (!(sig >= 0.0)) return -1;
    p = (int)tc_ceil(sig * ms->theta / FLOW_SPLIT);
    if (p < 1) p = 1;
    a = sig * ms->theta / p;
    for (m = 0, term = 1.0; m < FLOW_TERMS; m++) {        /* term = a^{m+1} / (m+1)! */
        term *= a / (m + 1);
        if (term <= 0x1p-53 * (1.0 - a / (m + 2))) break;
    }
    if (p > FLOW_PIECES || m >= FLOW_TERMS) {
        if (sexpm(ch, ms->Z, tau, ch->bufE) != 0) return -1;
        matvec(nz, ch->bufE, z, out);
        return 0;
    }
    for (i = 0; i < nz; i++) y[i] = s[i] * z[i];
    for (k = 0; k < p; k++) {
        double c = sig / p;
        memcpy(v, y, sizeof v);                            /* v = y + (c/i) P v, i = m .. 1 */
        for (j = m; j >= 1; j--) {
            double f = c / j;
            matvec(nz, ms->P, v, w);
            for (i = 0; i < nz; i++) v[i] = y[i] + f * w[i];
        }
        memcpy(y, v, sizeof v);
    }
    for (i = 0; i < nz; i++) out[i] = y[i] / s[i];
    return 0;
}

/* PiecewiseStepper._tail_expm: e^{Z r} z over the last, shorter grid interval of a step.  At a
   step's start (cache 1) the exponential is kept per mode and r, TAIL_CACHE of them (the step
   sizes a master cycles through), the oldest replaced; after an event r is any number (cache 0):
   flow_taylor, never kept */
static int tail_flow(tl_chain *ch, msys *ms, const double *z, double r, int cache, double *out)
{
    int i;
    double *E;
    for (i = 0; i < ms->n_tail; i++)
        if (ms->tail_r[i] == r) { matvec(ch->nz, ms->tail_E[i], z, out); return 0; }
    if (!cache) return flow_taylor(ch, ms, z, r, out);
    if (ms->n_tail < TAIL_CACHE) {
        E = (double *)malloc(sizeof(double) * (size_t)ch->nz * ch->nz);
        if (!E) return -1;
        i = ms->n_tail;
        ms->tail_E[i] = E;
        ms->n_tail++;
    } else {
        i = ms->tail_next;
        ms->tail_next = (i + 1) % TAIL_CACHE;
        E = ms->tail_E[i];
    }
    ms->tail_r[i] = NAN;
    if (sexpm(ch, ms->Z, r, E) != 0) return -1;
    ms->tail_r[i] = r;
    matvec(ch->nz, E, z, out);
    return 0;
}

/* stepper._ModeData._weights: 1 for the angles, 1/w for the velocities, the inputs (u0, M_N, 1)
   by their effect and their rates one w below; mask 0 for a component no unmasked row depends on */
static void weights(const tl_chain *ch, const double *Z, double *W, int *mask)
{
    int nz = ch->nz, n2 = ch->n2, i, r, changed = 1;
    for (i = 0; i < nz; i++) { W[i] = (i >= ch->nb && i < n2) ? 1.0 / ch->w : 1.0; mask[i] = 1; }
    while (changed) {
        changed = 0;
        for (i = 0; i < nz; i++) {
            int live = 0;
            if (!mask[i]) continue;
            for (r = 0; r < nz && !live; r++) live = mask[r] && Z[(size_t)r * nz + i] != 0.0;
            if (!live) { mask[i] = 0; changed = 1; }
        }
    }
    for (i = 0; i < 3; i++) {
        double mx = 0.0;
        for (r = 0; r < n2; r++) mx = tc_fmax(mx, fabs(Z[(size_t)r * nz + n2 + i]) * W[r]);
        W[n2 + i] = mx > 0.0 ? mx / ch->w : 1.0;
        W[n2 + 3 + i] = W[n2 + i] / ch->w;
    }
}

/* stepper._ModeData: e^{Z dt}, the forms, their Taylor rows to the order the remainder needs */
static int build_search(tl_chain *ch, msys *ms)
{
    int nz = ch->nz, q, f, i, j, r, nf = 0, Q, mask[nz];
    double W[nz], mu = 0.0, dt = ch->dt_sub, *rows, *row, *nxt, scale[4 * ch->nb + 8], tailc[4 * ch->nb + 8];
    size_t bytes;
    char *p;
    for (q = 0; q < ms->ng; q++) nf += ms->g[q].nf;
    bytes = sizeof(double) * (2 * (size_t)nz * nz + (size_t)nf * (MAX_ORDER + 1) * nz + 3 * (size_t)nf + nz)
            + sizeof(int) * ((size_t)ms->ng + nf + 2) + sizeof(double *) * 2 * ((size_t)nf + 1);
    if (!(p = (char *)malloc(bytes))) return -1;
    ms->E0 = (double *)p; p += sizeof(double) * (size_t)nz * nz;
    ms->P = (double *)p; p += sizeof(double) * (size_t)nz * nz;
    rows = ms->G = (double *)p; p += sizeof(double) * (size_t)nf * (MAX_ORDER + 1) * nz;
    ms->tailc = (double *)p; p += sizeof(double) * (size_t)nf;
    ms->tail8 = (double *)p; p += sizeof(double) * (size_t)nf;
    ms->sgn = (double *)p; p += sizeof(double) * (size_t)nf;
    ms->W = (double *)p; p += sizeof(double) * (size_t)nz;
    ms->form = (const double **)p; p += sizeof(double *) * ((size_t)nf + 1);
    ms->aform = (const double **)p; p += sizeof(double *) * ((size_t)nf + 1);
    ms->g0 = (int *)p; p += sizeof(int) * ((size_t)ms->ng + 1);
    ms->base = (int *)p;
    ms->nf = nf;
    if (sexpm(ch, ms->Z, dt, ms->E0) != 0) return -1;
    ms->theta = 0.0;
    for (i = 0; i < nz; i++) {                /* P = S Z S^-1 dt, theta = ||P||_inf (flow_taylor) */
        double acc = 0.0;
        for (j = 0; j < nz; j++) {
            double v = ch->sc[i] * ms->Z[(size_t)i * nz + j] / ch->sc[j] * dt;
            ms->P[(size_t)i * nz + j] = v;
            acc += fabs(v);
        }
        ms->theta = tc_fmax(ms->theta, acc);
    }
    for (q = 0, f = 0; q < ms->ng; q++) {
        ms->g0[q] = f;
        for (j = 0; j < ms->g[q].nf; j++, f++) {
            ms->form[f] = ms->g[q].f + (size_t)j * nz;
            ms->aform[f] = ms->g[q].af + (size_t)j * nz;
        }
    }
    for (f = 0; f < nf; f++) {               /* equal up to sign and the offset (entry n2 + 2) */
        ms->base[f] = f; ms->sgn[f] = 1.0;
        for (j = 0; j < f && ms->base[f] == f; j++) {
            int same = 1, opp = 1;
            if (ms->base[j] != j) continue;
            for (i = 0; i < nz; i++) {
                if (i == ch->n2 + 2) continue;
                same &= ms->form[f][i] == ms->form[j][i];
                opp &= ms->form[f][i] == -ms->form[j][i];
            }
            if (same || opp) { ms->base[f] = j; ms->sgn[f] = same ? 1.0 : -1.0; }
        }
    }
    weights(ch, ms->Z, W, mask);
    for (i = 0; i < nz; i++) {                /* log-norm (infinity) of W Z W^-1 on the mask */
        double acc = 0.0;
        if (!mask[i]) continue;
        for (j = 0; j < nz; j++)
            if (mask[j]) acc += (i == j ? ms->Z[(size_t)i * nz + j] : fabs(W[i] * ms->Z[(size_t)i * nz + j] / W[j]));
        mu = tc_fmax(mu, acc);
    }
    for (i = 0; i < nz; i++) ms->W[i] = mask[i] ? W[i] : 0.0;
    for (f = 0; f < nf; f++) {
        scale[f] = 0.0;
        for (i = 0; i < ch->n2; i++) if (mask[i]) scale[f] += fabs(ms->form[f][i]) / W[i];
        memcpy(rows + (size_t)f * (MAX_ORDER + 1) * nz, ms->form[f], sizeof(double) * (size_t)nz);
    }
    ms->n_first = 0;
    for (Q = 1;; Q++) {                       /* rows[i] = f Z^i dt^i / i!, i = 0..Q */
        int done = Q >= TAYLOR_ORDER, first = Q >= 4 && !ms->n_first;
        for (f = 0; f < nf; f++) {
            double lead = 0.0;
            row = rows + ((size_t)f * (MAX_ORDER + 1) + Q - 1) * nz;
            nxt = row + nz;
            for (j = 0; j < nz; j++) {
                double acc = 0.0;
                for (r = 0; r < nz; r++) acc += row[r] * ms->Z[(size_t)r * nz + j];
                nxt[j] = acc * (dt / Q);
            }
            for (j = 0; j < nz; j++) if (mask[j]) lead += fabs(nxt[j]) / W[j];
            tailc[f] = (double)Q * (Q - 1) * (Q - 2) / 6.0 * lead * tc_exp(mu * dt);
            done &= tailc[f] <= TAIL_RTOL * scale[f];
            first &= tailc[f] <= FIRST_RTOL * scale[f];
        }
        if (first) {
            ms->n_first = Q;
            for (f = 0; f < nf; f++) ms->tail8[f] = tailc[f];
        }
        if (Q >= MAX_ORDER || done) break;
    }
    ms->order = Q - 1;
    if (!ms->n_first || ms->n_first > Q) {
        ms->n_first = Q;
        for (f = 0; f < nf; f++) ms->tail8[f] = tailc[f];
    }
    for (f = 0; f < nf; f++) ms->tailc[f] = tailc[f];
    ms->ready = 1;
    return 0;
}
/* ------------------------------------------------------------------ guards (stepper.py) */
static void values(int nz, const guard *g, const double *z, double *v)
{
    int j;
    for (j = 0; j < g->nf; j++) v[j] = dot(nz, g->f + j * nz, z);
}

static double value(int nz, const guard *g, const double *z)
{
    double v[2] = {0.0, 0.0};
    values(nz, g, z, v);
    if (g->nf == 1) return v[0];
    return g->is_max ? (v[1] > v[0] ? v[1] : v[0]) : (v[1] < v[0] ? v[1] : v[0]);
}

static void tols(int nz, const guard *g, const double *z, double *tol)
{
    double az[nz];
    int i, j;
    for (i = 0; i < nz; i++) az[i] = fabs(z[i]);
    for (j = 0; j < g->nf; j++) tol[j] = dot(nz, g->af + j * nz, az) + 1e-300;
}

static int out(const guard *g, const double *v, const double *tol)
{
    int j, any = 0, all = 1;
    for (j = 0; j < g->nf; j++) {
        int big = v[j] > tol[j];
        any |= big;
        all &= big;
    }
    return g->is_max ? any : all;
}

/* PiecewiseStepper._immediate: out right after the start (value, or zero value and outward slope) */
static int immediate(int nz, const guard *g, const double *Z, const double *z, double dt, const double *tol)
{
    double v[2] = {0.0, 0.0}, w[2] = {0.0, 0.0}, Zz[nz];
    int j, lo_any = 0, lo_all = 1;
    values(nz, g, z, v);
    if (out(g, v, tol)) return 1;
    for (j = 0; j < g->nf; j++) {
        int lo = v[j] < -tol[j];
        lo_any |= lo;
        lo_all &= lo;
    }
    if (g->is_max ? lo_all : lo_any) return 0;
    matvec(nz, Z, z, Zz);
    for (j = 0; j < g->nf; j++) w[j] = fabs(v[j]) <= tol[j] ? dot(nz, g->f + j * nz, Zz) * dt : v[j];
    return out(g, w, tol);
}

/* numpy.polynomial.polynomial.polyval of sum a[i] s^i (Horner); poly3, poly2 add its first
   derivative and its second derivative / 2 */
static double polyval(int n, const double *a, double s)
{
    double acc = 0.0;
    int i;
    for (i = n - 1; i >= 0; i--) acc = acc * s + a[i];
    return acc;
}

/* polyval, polyder_val(.., 1, ..) and polyder_val(.., 2, ..) at one point in one loop (each in its
   own order: the same bits as the three calls) */
static void poly3(int n, const double *a, double s, double *v0, double *v1, double *v2)
{
    double p0 = 0.0, p1 = 0.0, p2 = 0.0;
    int i;
    for (i = n - 1; i >= 2; i--) {
        p0 = p0 * s + a[i];
        p1 = p1 * s + (double)i * a[i];
        p2 = p2 * s + (double)i * (i - 1) * a[i] / 2.0;
    }
    for (; i >= 1; i--) { p0 = p0 * s + a[i]; p1 = p1 * s + (double)i * a[i]; }
    for (; i >= 0; i--) p0 = p0 * s + a[i];
    *v0 = p0; *v1 = p1; *v2 = p2;
}

/* polyval and polyder_val(.., 1, ..) at one point in one loop (the same bits) */
static void poly2(int n, const double *a, double s, double *v0, double *v1)
{
    double p0 = 0.0, p1 = 0.0;
    int i;
    for (i = n - 1; i >= 1; i--) { p0 = p0 * s + a[i]; p1 = p1 * s + (double)i * a[i]; }
    for (; i >= 0; i--) p0 = p0 * s + a[i];
    *v0 = p0; *v1 = p1;
}

/* stepper._qmax: max over 0 <= s <= L of c1 s + c2 s^2 */
static double qmax(double c1, double c2, double L)
{
    double end = c1 * L + c2 * L * L, top = 0.0;
    if (end < 0.0) end = 0.0;
    if (c2 < 0.0) {
        double s = -c1 / (2.0 * c2);
        if (s > 0.0 && s < L) top = 0.5 * c1 * s;
    }
    return end > top ? end : top;
}

/* PiecewiseStepper._cleared: every form (max) or one form (min) bounded at or below its tol */
static int cleared(const guard *g, const double *U, const double *tol)
{
    int j, all = 1, any = 0;
    for (j = 0; j < g->nf; j++) {
        int ok = U[j] <= tol[j];
        all &= ok;
        any |= ok;
    }
    return g->is_max ? all : any;
}

/* PiecewiseStepper._root: root of the increasing series sum a_i s^i in [lo, hi] */
static double root(const tl_chain *ch, int n, const double *a, double lo, double hi)
{
    double tol = 0.25 * XTOL / ch->dt_sub, s = hi;
    int it;
    if (polyval(n, a, lo) >= 0.0) return lo;
    for (it = 0; it < 100; it++) {
        double f, d, nxt;
        poly2(n, a, s, &f, &d);
        if (f > 0.0) hi = s;
        else if (f < 0.0) lo = s;
        else return s;
        nxt = d > 0.0 ? s - f / d : NAN;
        if (!(lo < nxt && nxt < hi)) nxt = 0.5 * (lo + hi);
        if (fabs(nxt - s) <= tol || hi - lo <= tol) return nxt;
        s = nxt;
    }
    return s;
}

/* PiecewiseStepper._search: first s in (0, L] (grid units) where guard g is out, for its forms'
   Taylor rows a (stride MAX_ORDER + 1, n terms) and |g'''|/6 <= M; -1 if none */
static double search(const tl_chain *ch, const guard *g, int n, const double *a, const double *M,
                     const double *tol, double L)
{
    double lo_s[MAX_DEPTH + 2], hi_s[MAX_DEPTH + 2], lmin = 0.25 * XTOL / ch->dt_sub;
    int dep[MAX_DEPTH + 2], top = 0, nodes = 0, nf = g->nf, j;
    lo_s[0] = 0.0; hi_s[0] = L; dep[0] = 0; top = 1;
    while (top > 0) {
        double lo, hi, w, c1[2], c2[2], U[2], vb[2];
        int depth, inc[2], dec[2], all_mono = 1, all_inc = 1, out_b, any_cross = 0, all_cross = 1;
        top--;
        lo = lo_s[top]; hi = hi_s[top]; depth = dep[top];
        w = hi - lo;
        nodes++;
        for (j = 0; j < nf; j++) {
            double v;
            poly3(n, a + (size_t)j * (MAX_ORDER + 1), lo, &v, c1 + j, c2 + j);
            U[j] = v + qmax(c1[j], c2[j], w) + M[j] * w * w * w;
        }
        if (cleared(g, U, tol)) continue;
        for (j = 0; j < nf; j++) {
            vb[j] = polyval(n, a + (size_t)j * (MAX_ORDER + 1), hi);
            inc[j] = c1[j] > 0.0 && c1[j] + 2.0 * c2[j] * w - 3.0 * M[j] * w * w > 0.0;
            dec[j] = c1[j] < 0.0 && c1[j] + 2.0 * c2[j] * w + 3.0 * M[j] * w * w < 0.0;
            all_mono &= inc[j] || dec[j];
            all_inc &= inc[j];
        }
        if (all_mono && (g->is_max || all_inc)) {
            double best = -1.0;
            for (j = 0; j < nf; j++) {
                int cross = inc[j] && vb[j] > tol[j];
                any_cross |= cross;
                all_cross &= cross;
            }
            if (!g->is_max && !all_cross) continue;
            if (g->is_max && !any_cross) continue;
            for (j = 0; j < nf; j++) {
                double r;
                if (!(inc[j] && vb[j] > tol[j])) continue;
                r = root(ch, n, a + (size_t)j * (MAX_ORDER + 1), lo, hi);
                if (best < 0.0 || (g->is_max ? r < best : r > best)) best = r;
            }
            return best;
        }
        out_b = out(g, vb, tol);
        if (w <= lmin || depth >= MAX_DEPTH || nodes >= MAX_NODES) {
            if (out_b) return hi;
            continue;
        }
        lo_s[top] = 0.5 * (lo + hi); hi_s[top] = hi; dep[top] = depth + 1; top++;
        lo_s[top] = lo; hi_s[top] = 0.5 * (lo + hi); dep[top] = depth + 1; top++;
    }
    return -1.0;
}

/* C3[i] = i (i - 1) (i - 2) / 6, the factor of a_i in the bound of |g'''| / 6 */
static const double C3[MAX_ORDER + 1] = {
#define C3_(i) (double)(i) * ((i) - 1) * ((i) - 2) / 6.0
    C3_(0), C3_(1), C3_(2), C3_(3), C3_(4), C3_(5), C3_(6), C3_(7), C3_(8), C3_(9), C3_(10), C3_(11), C3_(12),
    C3_(13), C3_(14), C3_(15), C3_(16), C3_(17), C3_(18), C3_(19), C3_(20), C3_(21), C3_(22), C3_(23), C3_(24),
    C3_(25), C3_(26), C3_(27), C3_(28), C3_(29), C3_(30), C3_(31), C3_(32), C3_(33), C3_(34), C3_(35), C3_(36),
    C3_(37), C3_(38), C3_(39), C3_(40), C3_(41), C3_(42), C3_(43), C3_(44), C3_(45), C3_(46), C3_(47), C3_(48)
#undef C3_
};

/* the Taylor rows a (nf x (MAX_ORDER + 1)) of every form at z, and the bound M of |g'''|/6 and U
   over an interval of L grid units (PiecewiseStepper._bounds) */
static void taylor(const tl_chain *ch, const msys *ms, const double *z, double L, int first, double *a, double *M,
                   double *U)
{
    int nz = ch->nz, f, i, n = ms->order + 1;
    const double *tail = ms->tailc;
    if (first && n > ms->n_first) { n = ms->n_first; tail = ms->tail8; }
    double wz = 0.0;
    for (i = 0; i < nz; i++) {
        double v = fabs(z[i]) * ms->W[i];
        if (v > wz) wz = v;
    }
    for (f = 0; f < ms->nf; f++) {
        double *af = a + (size_t)f * (MAX_ORDER + 1), m3 = 0.0;
        const double *G = ms->G + (size_t)f * (MAX_ORDER + 1) * nz;
        int b = ms->base[f];
        if (b == f) {
            rows_dot(n, nz, G, z, af);
        } else {
            const double *ab = a + (size_t)b * (MAX_ORDER + 1);
            af[0] = dot(nz, G, z);
            for (i = 1; i < n; i++) af[i] = ms->sgn[f] * ab[i];
        }
        for (i = 3; i < n; i++) m3 += C3[i] * fabs(af[i]);
        M[f] = m3 + tail[f] * wz;
        U[f] = af[0] + qmax(af[1], af[2], L) + M[f] * L * L * L;
    }
}

/* PiecewiseStepper._first_event and _advance: 1 (tau, guard, z at the event), 0 none (z_end:
   e^{Z H} z as the grid walked it), -1 failure */
static int first_event(tl_chain *ch, msys *ms, const double *z, double H, int at_start, double *tau, int *gi,
                       double *ze, double *z_end)
{
    int q, k, K, nz = ch->nz, nf, f;
    double dt = ch->dt_sub, r, zk[nz], zn[nz];
    if (!ms->ready && build_search(ch, ms) != 0) return -1;
    nf = ms->nf;
    {
        double tol[nf + 1], a[(size_t)(nf + 1) * (MAX_ORDER + 1)], M[nf + 1], U[nf + 1];
        for (f = 0; f < nf; f++) {
            double acc = 0.0;
            for (k = 0; k < nz; k++) acc += ms->aform[f][k] * fabs(z[k]);
            tol[f] = acc + 1e-300;
        }
        for (q = 0; q < ms->ng; q++)
            if (immediate(nz, &ms->g[q], ms->Z, z, dt, tol + ms->g0[q])) {
                *tau = 0.0; *gi = q;
                memcpy(ze, z, sizeof(double) * (size_t)nz);
                return 1;
            }
        if (!(H / dt < (double)MAX_K)) return -1;
        K = (int)tc_floor(H / dt);
        r = tc_fmax(H - K * dt, 0.0);
        memcpy(zk, z, sizeof(double) * (size_t)nz);
        for (k = 0; k <= K; k++) {
            double L = k < K ? 1.0 : r / dt, best = -1.0;
            int bq = -1;
            if (k == K && r <= 0.0) break;
            if (nf) {                         /* the first rows, then all where they do not clear */
                int all = 1;
                taylor(ch, ms, zk, L, 1, a, M, U);
                for (q = 0; q < ms->ng && all; q++) all = cleared(&ms->g[q], U + ms->g0[q], tol + ms->g0[q]);
                if (!all && ms->order + 1 > ms->n_first) taylor(ch, ms, zk, L, 0, a, M, U);
            }
            for (q = 0; q < ms->ng; q++) {
                int o = ms->g0[q];
                double s;
                if (cleared(&ms->g[q], U + o, tol + o)) continue;
                s = search(ch, &ms->g[q], ms->order + 1, a + (size_t)o * (MAX_ORDER + 1), M + o, tol + o, L);
                if (s >= 0.0 && (bq < 0 || s < best)) { best = s; bq = q; }
            }
            if (bq >= 0) {
                if (flow_taylor(ch, ms, zk, best * dt, ze) != 0) return -1;
                *tau = (k + best) * dt; *gi = bq;
                return 1;
            }
            if (k < K) {
                matvec(nz, ms->E0, zk, zn);
                memcpy(zk, zn, sizeof(double) * (size_t)nz);
            }
        }
        if (r > 0.0) {
            if (tail_flow(ch, ms, zk, r, at_start, z_end) != 0) return -1;
        } else {
            memcpy(z_end, zk, sizeof(double) * (size_t)nz);
        }
    }
    return 0;
}
/* ------------------------------------------------------------------ transitions, steps */
static void project(const tl_chain *ch, double *x, const int *mode)
{
    /* NonlinearChain.project: the stuck body's absolute speed exactly 0 (the last body: dtheta = -w0) */
    if (!(ch->events && mode[ch->nl] == 0)) return;
    x[ch->nb + ch->fbody] = -x[ch->nb];
}

static int push_event(tl_chain *ch, double time, int element, int before, int after, int has_value, double value)
{
    tl_event *e;
    if (ch->n_ev >= ch->cap_ev) {
        int cap = ch->cap_ev ? 2 * ch->cap_ev : 16;
        tl_event *p = (tl_event *)realloc(ch->ev, sizeof(tl_event) * (size_t)cap);
        if (!p) return -1;
        ch->ev = p;
        ch->cap_ev = cap;
    }
    e = &ch->ev[ch->n_ev++];
    e->time = time; e->element = element; e->before = before; e->after = after;
    e->has_value = has_value; e->value = value;
    return 0;
}

/* PiecewiseStepper._transition: the new mode, the state carried across */
static void transition(const tl_chain *ch, int *mode, const guard *g, const double *z, double *x, double *value)
{
    int target = g->target, nz = ch->nz;
    if (g->element == ch->nl) {
        if (target == DECIDE) {
            double th[nz], t;
            held_torque_form(ch, mode, th);
            t = dot(nz, th, z);
            target = t > ch->Mst ? 1 : (t < -ch->Mst ? -1 : 0);
            *value = t * ch->ratio[ch->fbody];
        }
    } else {
        double re[ch->nb], f[nz];
        link_rows(ch, g->element, re);
        form(ch, f, NULL, re, 0.0);
        *value = dot(nz, f, z) * ch->d[g->element];
    }
    mode[g->element] = target;
    memcpy(x, z, sizeof(double) * (size_t)ch->n2);
    project(ch, x, mode);
}

static int fail(char *msg, size_t n, const char *what)
{
    if (n) {
        strncpy(msg, what, n - 1);
        msg[n - 1] = '\0';
    }
    return 1;
}

/* PiecewiseStepper.step: x, mode over h with the input linear from u0 to u1 */
static int step1(tl_chain *ch, double *x, int *mode, const double *u0, const double *u1, double h, double t0,
                 char *msg, size_t n)
{
    int nz = ch->nz, frozen = 0, nev = 0, cap = (int)tc_fmin((double)MAX_EVENTS, 8.0 + tc_ceil(MAX_RATE * h));
    double du[2], t = 0.0, z[nz], ze[nz], zn[nz];
    const char *bad = "the exponential of a link mode failed (non-finite, or out of memory)";
    du[0] = (u1[0] - u0[0]) / h;
    du[1] = (u1[1] - u0[1]) / h;
    for (;;) {
        double H = h - t, u[2], tau = 0.0, val = 0.0;
        int found = 0, gi = 0, el, before, has;
        msys *ms = mode_system(ch, mode);
        if (!ms) return fail(msg, n, "out of memory");
        u[0] = u0[0] + du[0] * t;
        u[1] = u0[1] + du[1] * t;
        augment(ch, x, u, du, z);
        if (H <= 0.0) return 0;
        if (frozen) {
            if (sexpm(ch, ms->Z, H, ch->bufE) != 0) return fail(msg, n, bad);
            matvec(nz, ch->bufE, z, zn);
            memcpy(x, zn, sizeof(double) * (size_t)ch->n2);
            project(ch, x, mode);
            return 0;
        }
        found = first_event(ch, ms, z, H, t == 0.0, &tau, &gi, ze, zn);
        if (found < 0) return fail(msg, n, bad);
        if (!found) {
            memcpy(x, zn, sizeof(double) * (size_t)ch->n2);
            project(ch, x, mode);
            return 0;
        }
        el = ms->g[gi].element;
        before = mode[el];
        has = el == ch->nl ? ms->g[gi].target == DECIDE : 1;
        transition(ch, mode, &ms->g[gi], ze, x, &val);
        if (push_event(ch, t0 + t + tau, el, before, mode[el], has, val) != 0) return fail(msg, n, "out of memory");
        t = t + tau;
        if (++nev >= cap) {
            frozen = 1;
            if (push_event(ch, t0 + t, TL_CHATTER, nev, nev, 0, 0.0) != 0) return fail(msg, n, "out of memory");
        }
    }
}

int tl_advance(tl_chain *ch, double *x, int *mode, const double *u, const double *du, double h, double t0,
               char *msg, size_t n)
{
    /* LinkedChain.step: equal pieces of at most TL_MAX_SUBGRID sub-grid intervals */
    double kk = tc_fmax(1.0, tc_ceil(h / ch->piece - 1e-9)), d;
    int k, j, foh = du[0] != 0.0 || du[1] != 0.0;
    if (!(kk <= TL_MAX_PIECES)) {
        snprintf(msg, n, "the step is too long for the event search with links (%.3g pieces of %.3g s, at "
                 "most %d); take steps up to %.6g s", kk, ch->piece, TL_MAX_PIECES, TL_MAX_PIECES * ch->piece);
        return 1;
    }
    k = (int)kk;
    d = h / k;
    project(ch, x, mode);
    for (j = 0; j < k; j++) {
        double ua[2], ub[2];
        const double *a = u, *b = u;
        if (foh) {
            ua[0] = u[0] + du[0] * (j * d); ua[1] = u[1] + du[1] * (j * d);
            ub[0] = u[0] + du[0] * ((j + 1) * d); ub[1] = u[1] + du[1] * ((j + 1) * d);
            a = ua; b = ub;
        }
        if (step1(ch, x, mode, a, b, d, t0 + j * d, msg, n) != 0) return 1;
    }
    return 0;
}

/* tl_flow: whole grid intervals by e^{Z dt}, the rest by flow_taylor (fast), or e^{Z tau} (not) */
int tl_flow(tl_chain *ch, const int *mode, double *x, const double *u, const double *du, double tau, int fast)
{
    int nz = ch->nz, k, K;
    double z[nz], zn[nz], r;
    msys *ms = mode_system(ch, mode);
    if (!ms || !(tau >= 0.0) || (!ms->ready && build_search(ch, ms) != 0)) return 1;
    augment(ch, x, u, du, z);
    if (!fast) {
        if (sexpm(ch, ms->Z, tau, ch->bufE) != 0) return 1;
        matvec(nz, ch->bufE, z, zn);
    } else {
        if (!(tau / ch->dt_sub < (double)MAX_K)) return 1;
        K = (int)tc_floor(tau / ch->dt_sub);
        r = tc_fmax(tau - K * ch->dt_sub, 0.0);
        for (k = 0; k < K; k++) {
            matvec(nz, ms->E0, z, zn);
            memcpy(z, zn, sizeof z);
        }
        if (flow_taylor(ch, ms, z, r, zn) != 0) return 1;
    }
    memcpy(x, zn, sizeof(double) * (size_t)ch->n2);
    return 0;
}

double tl_grid_interval(const tl_chain *ch) { return ch->dt_sub; }

/* ------------------------------------------------------------------ modes, loads */
void tl_initial_mode(tl_chain *ch, const double *x, const double *u, int *mode)
{
    /* NonlinearChain.initial_mode */
    int s, nz = ch->nz;
    double z[nz], f[nz], zero[2] = {0.0, 0.0};
    augment(ch, x, u, zero, z);
    for (s = 0; s <= ch->nl; s++) mode[s] = 1;
    for (s = 0; s < ch->nl; s++) {
        double g = ch->g[s], e;
        if (!ch->gap[s]) continue;
        deflection_form(ch, s, 0.0, f);
        e = dot(nz, f, z);
        link_torque_form(ch, s, 1, f);
        if (e > g && dot(nz, f, z) > 0) { mode[s] = 1; continue; }
        link_torque_form(ch, s, -1, f);
        mode[s] = (e < -g && dot(nz, f, z) < 0) ? -1 : 0;
    }
    if (ch->events) {
        double w, th;
        speed_form(ch, ch->fbody, f);
        w = dot(nz, f, z);
        held_torque_form(ch, mode, f);
        th = dot(nz, f, z);
        if (w != 0.0) mode[ch->nl] = w > 0 ? 1 : (w < 0 ? -1 : 0);
        else mode[ch->nl] = fabs(th) <= ch->Mst ? 0 : (th > 0 ? 1 : (th < 0 ? -1 : 0));
    }
}

double tl_link_torque(const tl_chain *ch, const double *x, const int *mode, int s)
{
    int nz = ch->nz;
    double z[nz], f[nz], zero[2] = {0.0, 0.0};
    if (ch->gap[s] && mode[s] == 0) return 0.0;
    augment(ch, x, zero, zero, z);
    link_torque_form(ch, s, ch->gap[s] ? mode[s] : 0, f);
    return dot(nz, f, z);
}

int tl_n_events(const tl_chain *ch) { return ch->n_ev; }
const tl_event *tl_event_at(const tl_chain *ch, int k) { return &ch->ev[k]; }
void tl_clear_events(tl_chain *ch) { ch->n_ev = 0; }

/* ------------------------------------------------------------------ Model Exchange */
int tl_indicators(tl_chain *ch, const double *x, const int *mode, const double *u, double *ind)
{
    int q, nz = ch->nz;
    double z[nz], zero[2] = {0.0, 0.0};
    const msys *ms = mode_system(ch, mode);
    for (q = 0; q < 2 * ch->nb; q++) ind[q] = -1.0;
    if (!ms) return 1;
    augment(ch, x, u, zero, z);
    for (q = 0; q < ms->ng; q++) {
        const guard *g = &ms->g[q];
        ind[2 * g->element + (g->target == -1 ? 1 : 0)] = value(nz, g, z);
    }
    return 0;
}

int tl_derivatives(tl_chain *ch, const double *x, const int *mode, const double *u, double *dx)
{
    int i, nz = ch->nz;
    double z[nz], zero[2] = {0.0, 0.0};
    const msys *ms = mode_system(ch, mode);
    if (!ms) return 1;
    augment(ch, x, u, zero, z);
    for (i = 0; i < ch->n2; i++) dx[i] = dot(nz, ms->Z + (size_t)i * nz, z);
    return 0;
}

int tl_event_update(tl_chain *ch, double *x, int *mode, const double *u, double t, int *changed)
{
    int nev = 0, i, nz = ch->nz;
    double z[nz], zero[2] = {0.0, 0.0}, tol[2], xn[ch->n2];
    *changed = 0;
    for (;;) {
        const msys *ms = mode_system(ch, mode);
        int q, found = -1, el, before, has;
        double val = 0.0;
        if (!ms) return 1;
        augment(ch, x, u, zero, z);
        for (q = 0; q < ms->ng && found < 0; q++) {
            tols(nz, &ms->g[q], z, tol);
            if (immediate(nz, &ms->g[q], ms->Z, z, ch->dt_sub, tol)) found = q;
        }
        if (found < 0) return 0;
        el = ms->g[found].element;
        before = mode[el];
        has = el == ch->nl ? ms->g[found].target == DECIDE : 1;
        transition(ch, mode, &ms->g[found], z, xn, &val);
        for (i = 0; i < ch->n2; i++) if (xn[i] != x[i]) *changed = 1;
        memcpy(x, xn, sizeof(double) * (size_t)ch->n2);
        if (push_event(ch, t, el, before, mode[el], has, val) != 0) return 1;
        if (++nev >= MAX_EVENTS) return push_event(ch, t, TL_CHATTER, nev, nev, 0, 0.0) != 0;
    }
}
