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
#define GRID_CACHE 8                /* (mode, H) sub-grids kept (PiecewiseStepper: 32; speed only) */
#define GRID_BYTES 64e6             /* ... within this memory */
#define MAX_EVENTS 200              /* PiecewiseStepper max_events */
#define MAX_RATE 1e5                /* ... max_rate [1/s] */
#define XTOL 1e-14                  /* ... xtol [s] */
#define SUB_FACTOR 0.5              /* ... sub_factor */
#define MAX_K 100000                /* sub-grid intervals of one piece (a piece has <= 257) */

typedef struct {
    int element, nf, is_max, target;
    double *f, *af;                 /* nf forms of nz entries, and 1e-11 |forms| (model.Guard) */
} guard;

typedef struct {
    int *mode;
    double *Z;                      /* nz x nz */
    int ng;
    guard *g;
} msys;

typedef struct {
    int *mode, K;
    double H, dt;
    double *P;                      /* K x nz x nz: e^{Z dt}^1..K, then e^{Z H} */
    double *EH;
} grid;

struct tl_chain {
    int fixed, nb, nl, n2, nz;
    double *J, *c, *b, *ratio, *d, *g;
    int *gap, events, fbody;
    double Mf, Mst, bv;             /* reduced (eq 9) */
    double w, dt_sub, piece, *sc;
    msys **modes;
    int n_modes;
    grid *grids;
    int n_grid, grid_cap;
    grid scratch;
    double *zs;
    int zs_cap;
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

static void matvec(int nz, const double *M, const double *z, double *out)
{
    int i;
    for (i = 0; i < nz; i++) out[i] = dot(nz, M + (size_t)i * nz, z);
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
    for (j = 0; j < 3; j++) ms->Z[(size_t)(n2 + j) * nz + n2 + 3 + j] = 1.0;
    memcpy(ms->mode, mode, sizeof(int) * (size_t)(ch->nl + 1));
    guards(ch, mode, ms);
    if (ch->n_modes >= MODE_CACHE) {          /* the oldest out (never the one in use: see callers) */
        free(ch->modes[0]);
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
    double wmax = 0.0, *kk;
    int i, nz = 2 * n + 6;
    size_t gbytes = sizeof(double) * (size_t)(TL_MAX_SUBGRID + 2) * (size_t)nz * nz;
    if (!ch) return NULL;
    ch->fixed = fixed_end; ch->nb = n; ch->nl = n - 1; ch->n2 = 2 * n; ch->nz = nz;
    ch->J = (double *)calloc((size_t)(6 * n + nz + 4 * nz * nz + 16), sizeof(double));
    ch->gap = (int *)calloc((size_t)n + 1, sizeof(int));
    ch->piv = (int *)calloc((size_t)nz + 1, sizeof(int));
    ch->modes = (msys **)calloc(MODE_CACHE, sizeof(msys *));
    ch->grid_cap = (int)fmax(1.0, fmin((double)GRID_CACHE, GRID_BYTES / (double)gbytes));
    ch->grids = (grid *)calloc((size_t)ch->grid_cap, sizeof(grid));
    ch->work = (double *)calloc((size_t)(8 * nz * nz + 8), sizeof(double));
    if (!ch->J || !ch->gap || !ch->piv || !ch->modes || !ch->grids || !ch->work) { tl_free(ch); return NULL; }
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
    ch->w = sqrt(wmax);
    ch->dt_sub = SUB_FACTOR / ch->w;
    ch->piece = TL_MAX_SUBGRID * ch->dt_sub;
    for (i = 0; i < nz; i++) ch->sc[i] = (i >= n && i < 2 * n) ? 1.0 / ch->w : 1.0;
    return ch;
}

static void free_grid(grid *g)
{
    free(g->P);
    free(g->mode);
    g->P = NULL;
    g->mode = NULL;
}

void tl_free(tl_chain *ch)
{
    int i;
    if (!ch) return;
    for (i = 0; i < ch->n_modes; i++) free(ch->modes[i]);
    for (i = 0; i < ch->n_grid; i++) free_grid(&ch->grids[i]);
    free_grid(&ch->scratch);
    free(ch->modes);
    free(ch->grids);
    free(ch->zs);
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

static int fill_grid(tl_chain *ch, grid *gr, const double *Z, double H)
{
    int nz = ch->nz, K = (int)fmax(1.0, ceil(H / ch->dt_sub - 1e-9)), k, i, j, l;
    size_t nn = (size_t)nz * nz;
    double *P, *E1 = ch->bufE1;
    if (!(K <= MAX_K)) return -1;
    if (gr->K < K || !gr->P) {
        free(gr->P);
        gr->P = (double *)malloc(sizeof(double) * ((size_t)K + 1) * nn);
        gr->K = 0;
        if (!gr->P) return -1;
    }
    if (!gr->mode && !(gr->mode = (int *)malloc(sizeof(int) * (size_t)(ch->nl + 1)))) return -1;
    P = gr->P;
    if (sexpm(ch, Z, H / K, E1) != 0) return -1;
    memcpy(P, E1, sizeof(double) * nn);
    for (k = 1; k < K; k++) {
        const double *prev = P + (size_t)(k - 1) * nn;
        double *cur = P + (size_t)k * nn;
        for (i = 0; i < nz; i++)
            for (j = 0; j < nz; j++) {
                double acc = 0.0;
                for (l = 0; l < nz; l++) acc += E1[i * nz + l] * prev[l * nz + j];
                cur[i * nz + j] = acc;
            }
    }
    gr->EH = P + (size_t)K * nn;
    if (sexpm(ch, Z, H, gr->EH) != 0) return -1;
    gr->K = K;
    gr->H = H;
    gr->dt = H / K;
    return 0;
}

/* PiecewiseStepper._grid: full pieces cached per (mode, H), first in first out */
static grid *get_grid(tl_chain *ch, const int *mode, const double *Z, double H, int cache)
{
    int i;
    grid g;
    if (!cache) {
        if (fill_grid(ch, &ch->scratch, Z, H) != 0) return NULL;
        return &ch->scratch;
    }
    for (i = 0; i < ch->n_grid; i++)
        if (ch->grids[i].H == H && same_mode(ch, ch->grids[i].mode, mode)) return &ch->grids[i];
    memset(&g, 0, sizeof g);
    if (fill_grid(ch, &g, Z, H) != 0) { free_grid(&g); return NULL; }
    memcpy(g.mode, mode, sizeof(int) * (size_t)(ch->nl + 1));
    if (ch->n_grid >= ch->grid_cap) {
        free_grid(&ch->grids[0]);
        memmove(ch->grids, ch->grids + 1, sizeof(grid) * (size_t)(ch->grid_cap - 1));
        ch->n_grid--;
    }
    ch->grids[ch->n_grid] = g;
    return &ch->grids[ch->n_grid++];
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

/* PiecewiseStepper._locate: the root of the guard on e^{Z s} z0, s in (a, b] */
static int locate(tl_chain *ch, const double *Z, const guard *g, const double *z0, double a, double b,
                  const double *za, const double *zb, double *sig_out, double *zs)
{
    int it, nz = ch->nz;
    double fa = value(nz, g, za), fb = value(nz, g, zb), sig, *E = ch->bufE, v[2] = {0.0, 0.0}, Zz[nz];
    fa = 0.0 < fa ? 0.0 : fa;
    memcpy(zs, zb, sizeof(double) * (size_t)nz);
    sig = fb > fa ? b - fb * (b - a) / (fb - fa) : 0.5 * (a + b);
    for (it = 0; it < 100; it++) {
        double f, d, nxt;
        int j = 0;
        sig = a > sig ? a : sig;
        sig = b < sig ? b : sig;
        if (sexpm(ch, Z, sig, E) != 0) return -1;
        matvec(nz, E, z0, zs);
        values(nz, g, zs, v);
        if (g->nf == 2 && (g->is_max ? v[1] > v[0] : v[1] < v[0])) j = 1;
        f = v[j];
        matvec(nz, Z, zs, Zz);
        d = dot(nz, g->f + j * nz, Zz);
        if (f > 0) b = sig;
        else a = sig;
        if (f == 0.0 || b - a <= XTOL) { *sig_out = sig; return 0; }
        nxt = d != 0.0 ? sig - f / d : NAN;
        if (fabs(nxt - sig) <= 0.25 * XTOL) {
            if (sexpm(ch, Z, nxt, E) != 0) return -1;
            matvec(nz, E, z0, zs);
            *sig_out = nxt;
            return 0;
        }
        sig = (a < nxt && nxt < b) ? nxt : 0.5 * (a + b);
    }
    *sig_out = sig;
    return 0;
}

/* PiecewiseStepper._first_event: 1 (tau, guard, z at the event), 0 none, -1 failure */
static int first_event(tl_chain *ch, const int *mode, const msys *ms, const double *z, double H, int cache,
                       double *tau, int *gi, double *ze)
{
    int q, k, K, best_k = -1, nz = ch->nz;
    double tol[2 * ch->nl + 2][2], v[2] = {0.0, 0.0}, zz[nz];
    const grid *gr;
    if (ms->ng == 0) return 0;
    if (!(gr = get_grid(ch, mode, ms->Z, H, cache))) return -1;
    for (q = 0; q < ms->ng; q++) tols(nz, &ms->g[q], z, tol[q]);
    for (q = 0; q < ms->ng; q++)
        if (immediate(nz, &ms->g[q], ms->Z, z, gr->dt, tol[q])) {
            *tau = 0.0; *gi = q;
            memcpy(ze, z, sizeof(double) * (size_t)nz);
            return 1;
        }
    K = gr->K;
    if (ch->zs_cap < K) {
        free(ch->zs);
        if (!(ch->zs = (double *)malloc(sizeof(double) * (size_t)K * nz))) { ch->zs_cap = 0; return -1; }
        ch->zs_cap = K;
    }
    for (k = 0; k < K; k++) matvec(nz, gr->P + (size_t)k * nz * nz, z, ch->zs + (size_t)k * nz);
    for (q = 0; q < ms->ng; q++) {
        const guard *g = &ms->g[q];
        double t;
        for (k = 0; k < K; k++) {
            values(nz, g, ch->zs + (size_t)k * nz, v);
            if (out(g, v, tol[q])) break;
        }
        if (k == K || (best_k >= 0 && k > best_k)) continue;
        if (locate(ch, ms->Z, g, z, k * gr->dt, (k + 1) * gr->dt, k == 0 ? z : ch->zs + (size_t)(k - 1) * nz,
                   ch->zs + (size_t)k * nz, &t, zz) != 0)
            return -1;
        if (best_k < 0 || t < *tau) {
            best_k = k; *tau = t; *gi = q;
            memcpy(ze, zz, sizeof(double) * (size_t)nz);
        }
    }
    return best_k >= 0;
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
    int nz = ch->nz, frozen = 0, nev = 0, cap = (int)fmin((double)MAX_EVENTS, 8.0 + ceil(MAX_RATE * h));
    double du[2], t = 0.0, z[nz], ze[nz], zn[nz];
    const char *bad = "the exponential of a link mode failed (non-finite, or out of memory)";
    du[0] = (u1[0] - u0[0]) / h;
    du[1] = (u1[1] - u0[1]) / h;
    for (;;) {
        double H = h - t, u[2], tau = 0.0, val = 0.0;
        int found = 0, gi = 0, el, before, has;
        const msys *ms = mode_system(ch, mode);
        if (!ms) return fail(msg, n, "out of memory");
        u[0] = u0[0] + du[0] * t;
        u[1] = u0[1] + du[1] * t;
        augment(ch, x, u, du, z);
        if (!frozen && H > 0.0) found = first_event(ch, mode, ms, z, H, t == 0.0, &tau, &gi, ze);
        if (found < 0) return fail(msg, n, bad);
        if (!found) {
            if (H > 0.0) {
                const double *EH = ch->bufE;
                if (ms->ng && !frozen && t == 0.0) {
                    const grid *gr = get_grid(ch, mode, ms->Z, H, 1);
                    if (!gr) return fail(msg, n, bad);
                    EH = gr->EH;
                } else if (sexpm(ch, ms->Z, H, ch->bufE) != 0) {
                    return fail(msg, n, bad);
                }
                matvec(nz, EH, z, zn);
                memcpy(x, zn, sizeof(double) * (size_t)ch->n2);
                project(ch, x, mode);
            }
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
    double kk = fmax(1.0, ceil(h / ch->piece - 1e-9)), d;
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
