/*
 * chain_fmu.c -- the chain model of GearTrainTorque and GearTrainFixedEnd (TC_MODEL_OPS).
 *
 * The same physics and the same numbers as the Python runtime (torsionchain.fmu.model):
 * reduction to the motor axis (chain.Chain.from_train, eqs 1-8), the fixed-end system (eqs
 * 13-14) or the free chain in deformation coordinates (eq 11), stepped exactly with the matrix
 * exponential (stepper.ExactStepper), the discretization cached per step size with the relative
 * tolerance TC_STEP_RTOL, at most TC_MAX_CACHE sizes, oldest dropped first, looked up in
 * insertion order.  With input derivatives set (fmi2SetRealInputDerivatives) a step is exact
 * for inputs linear over it: x+ = Phi x + Gamma u0 + h Lambda du.
 *
 * Parameters are validated in the table's order with the core's messages ("J0 = -1: must be >
 * 0").  A step whose augmented exponential would need more than TC_MAX_SQUARINGS squarings (where
 * their rounding grows past the exact step's) takes the split long form of the Python runtime
 * (fmu.model._Model._long_step): the particular solution in closed form, the deformation's
 * homogeneous part by e^{A_dd h} (tc_expm_long: any h), the torque model's rigid motion
 * integrated in closed form; exact at any step where every mode has decayed, and refused with a
 * message where float64 leaves the modes that have not decayed undetermined beyond TC_PHASE_TOL
 * (an undamped chain: h |lambda|_max eps > 1e-4, the Python runtime's limit).
 *
 * Backlash and friction (tables with the link roles TC_R_P_GAP, TC_R_P_MF, ...: the
 * four-mass FMUs and the train FMUs): with every link parameter 0 the code above runs unchanged
 * (bit-identical results); otherwise a Co-Simulation step is tc_links.c's exact piecewise step
 * (the mode and the fixed-end rotor are N + 2 more state entries, so FMU states and their
 * serialization carry them), the link loads and
 * M0 take the mode's gaps into account, each event is logged at logInfo (chattering as a
 * warning).  Model Exchange: the mode's right-hand side, its guards as 2 N event indicators
 * (two per link, two for the friction; -1 where the mode has none) and the mode switching (with
 * the stuck body's speed projected) in fmi2NewDiscreteStates.  This file is past 500 lines
 * because the link glue needs the chain's internals; tc_links.c holds the method.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_common.h"
#include "tc_chain.h"
#include "tc_expm.h"
#include "tc_links.h"

#ifndef TC_MAX_SQUARINGS
/* the augmented exponential's squarings above which a step takes the split long form: the
   augmented form's error grows with 2^s (on the damped paper chains, against the modal closed
   form: as the split form's, 5e-13, up to 12 squarings; 2e-11 at 14, 4e-9 at 15, 3e-7 at 20;
   the split form 1e-12 and below at any step) */
#define TC_MAX_SQUARINGS 12
#endif
#define NIN 2                       /* inputs of the state equation: drive (M0 or eps0), last-body torque */
/* largest accepted float64 phase uncertainty h eps |A e^{A h}| of a long step's undecayed modes
   (torsionchain.fmu.model.PHASE_TOL: h itself is known to one ulp) */
#define TC_PHASE_TOL 1e-4

typedef struct {
    double h;
    int squarings;
    int split;                      /* 1: the split long form (Phi: Phi_d, r1, q1; Gam, Lam unused) */
    double *Phi, *Gam, *Lam;        /* n2 x n2, n2 x NIN, n2 x NIN (one block) */
} disc;

/* the split long step (torsionchain.fmu.model._Model._long_step): the deformation z (every state
   of the fixed end; theta, theta' of the torque model) relaxes towards its particular solution,
   the torque model's rigid state (phi0, w0) integrates w0' = a z + b u in closed form */
typedef struct {
    int nd, *D;                     /* deformation states and their indices in x */
    int rigid;                      /* 1: x[0] = phi0, x[N] = w0 (torque model) */
    double *As, *sc;                /* A_dd with the velocities scaled (z_s = sc z), the scales */
    double *Ainv, *S0;              /* A_dd^-1, -A_dd^-1 B_d (nd x NIN): the static gain */
    double *Add;                    /* A_dd itself */
    double *a, *aA, *aAA;           /* w0' = a z + b u (the rigid row of A on z); a A_dd^-1; a A_dd^-2 */
    double jtot;                    /* the chain's inertia on the motor axis */
    double rho;                     /* the spectral radius of A_dd, max |lambda| */
} long_form;

typedef struct {
    int kind, N, n2;
    double *J, *c, *b, *ratio, *d;  /* reduced chain (eqs 4, 6, 8), ratios i_0s, link factors d_s */
    double *A, *B;                  /* state space, n2 x n2 and n2 x NIN */
    int vr_in[6];                   /* value reference per input role (-1: none) */
    int n_cache;
    disc cache[TC_MAX_CACHE];       /* insertion order */
    int last;                       /* index of the last lookup's entry, -1: none */
    double last_h;
    double *work;
    int *piv;
    int nx;                         /* state entries: n2, + 6 (mode, rotor) with link roles */
    tl_chain *links;                /* backlash, friction (NULL: every link parameter 0) */
    int first_link;                 /* the first nonzero link parameter's value reference */
    long_form *lf;                  /* built at the first long step (NULL: none yet) */
    double refused_h;               /* the last step refused by store (0: none), its message */
    char refused_msg[TC_MSG];
} chain;

#define LMAX 260                    /* bodies of a chain with links (the native FMUs take 256) */

/* a table with the link parameters (the four-mass FMUs with backlash and friction) */
static int has_link_roles(const tc_model_def *def)
{
    int i;
    if (def->n_bodies < 2 || def->n_bodies > LMAX) return 0;
    for (i = 0; i < def->n_vars; i++)
        if (def->vars[i].causality == TC_PARAMETER && def->vars[i].role >= TC_R_P_GAP &&
            def->vars[i].role <= TC_R_P_MST) return 1;
    return 0;
}

static int base_n_state(const tc_model_def *def)
{
    return def->kind == TC_KIND_FIXED_END ? 2 * (def->n_bodies - 1) : 2 * def->n_bodies;
}

static int chain_n_state(const tc_model_def *def)
{
    return base_n_state(def) + (has_link_roles(def) ? def->n_bodies + 2 : 0);  /* mode, rotor */
}

static void free_chain(void *p)
{
    chain *m = (chain *)p;
    int k;
    if (!m) return;
    for (k = 0; k < m->n_cache; k++) free(m->cache[k].Phi);
    free(m->lf);
    tl_free(m->links);
    free(m->work);
    free(m->piv);
    free(m);
}

static int bad(char *msg, size_t n, const char *name, double v, const char *why)
{
    char buf[32];
    tc_format_double(buf, sizeof buf, v);
    snprintf(msg, n, "%s = %s: %s", name, buf, why);
    return 1;
}

static int out_of_range(char *msg, size_t n, const char *name, double v, const char *range, double lo, double hi)
{
    char why[160];
    snprintf(why, sizeof why, "outside the accurate range [%g, %g] for %s (params.RANGES)", lo, hi, range);
    return bad(msg, n, name, v, why);
}

/* fmu.links.links_from_values: the stiction torque is at least the Coulomb torque */
static int check_stiction(const tc_model_def *def, const double *v, char *msg, size_t n)
{
    int i, imf = -1, imst = -1;
    char why[256], buf[32];
    for (i = 0; i < def->n_vars; i++) {
        if (def->vars[i].causality != TC_PARAMETER) continue;
        if (def->vars[i].role == TC_R_P_MF) imf = i;
        if (def->vars[i].role == TC_R_P_MST) imst = i;
    }
    if (imf < 0 || imst < 0 || v[imst] >= v[imf]) return 0;
    tc_format_double(buf, sizeof buf, v[imf]);
    snprintf(why, sizeof why, "must be >= %.60s = %s (the stiction torque is at least the Coulomb torque)",
             def->vars[imf].name, buf);
    return bad(msg, n, def->vars[imst].name, v[imst], why);
}

/* the core's checks, in the table's order (params.check_positive / check_nonnegative /
   check_finite / check_range, then the gear ratio of each mesh) */
static int validate(const tc_model_def *def, const double *v, char *msg, size_t n)
{
    int i, l;
    for (i = 0; i < def->n_vars; i++) {
        const tc_var *var = &def->vars[i];
        if (var->causality != TC_PARAMETER) continue;
        if (!isfinite(v[i])) return bad(msg, n, var->name, v[i], "must be finite (got NaN or infinity)");
        switch (var->role) {
        case TC_R_P_J: case TC_R_P_C: case TC_R_P_RBIN: case TC_R_P_RBOUT:
            if (v[i] <= 0.0) return bad(msg, n, var->name, v[i], "must be > 0");
            break;
        case TC_R_P_B: case TC_R_P_GAP: case TC_R_P_MF: case TC_R_P_BV: case TC_R_P_MST:
            if (v[i] < 0.0) return bad(msg, n, var->name, v[i], "must be >= 0");
            break;
        default:
            break;
        }
        if (var->range && !(var->lo <= v[i] && v[i] <= var->hi))
            return out_of_range(msg, n, var->name, v[i], var->range, var->lo, var->hi);
    }
    if (def->ratio_hi <= 0.0) return check_stiction(def, v, msg, n);
    for (l = 0; l < def->n_bodies - 1; l++) {
        int vin = -1, vout = -1;
        char name[160];
        if (def->link_kinds[l] != TC_MESH) continue;
        for (i = 0; i < def->n_vars; i++) {
            if (def->vars[i].causality != TC_PARAMETER || def->vars[i].index != l) continue;
            if (def->vars[i].role == TC_R_P_RBIN) vin = i;
            if (def->vars[i].role == TC_R_P_RBOUT) vout = i;
        }
        if (vin < 0 || vout < 0) continue;
        snprintf(name, sizeof name, "%.60s/%.60s", def->vars[vout].name, def->vars[vin].name);
        if (!(def->ratio_lo <= v[vout] / v[vin] && v[vout] / v[vin] <= def->ratio_hi))
            return out_of_range(msg, n, name, v[vout] / v[vin], "gear ratio", def->ratio_lo, def->ratio_hi);
    }
    return check_stiction(def, v, msg, n);
}

static void assemble_fixed_end(chain *m)
{
    /* M = diag(J*_1..), K, B = chain matrices without the first row and column (eq 14) */
    int n = m->N - 1, n2 = m->n2, i;
    double *A = m->A, *B = m->B;
    for (i = 0; i < n; i++) {
        double minv = 1.0 / m->J[i + 1];
        double kd = m->c[i] + (i + 1 < n ? m->c[i + 1] : 0.0);
        double bd = m->b[i] + (i + 1 < n ? m->b[i + 1] : 0.0);
        double *row = A + (size_t)(n + i) * n2;
        A[(size_t)i * n2 + n + i] = 1.0;
        row[i] = -minv * kd;
        row[n + i] = -minv * bd;
        if (i > 0) { row[i - 1] = -minv * -m->c[i]; row[n + i - 1] = -minv * -m->b[i]; }
        if (i + 1 < n) { row[i + 1] = -minv * -m->c[i + 1]; row[n + i + 1] = -minv * -m->b[i + 1]; }
        B[(size_t)(n + i) * NIN + 0] = minv * -m->J[i + 1];
        B[(size_t)(n + i) * NIN + 1] = i == n - 1 ? minv * 1.0 : minv * 0.0;
    }
}

static void assemble_torque(chain *m)
{
    /* torsionchain.fmu.model._FreeDeformationSystem: (phi0, theta), rotor row from eq 11 */
    int N = m->N, n = N - 1, n2 = m->n2, i;
    double *A = m->A, *B = m->B, J0 = m->J[0], c1 = m->c[0], b1 = m->b[0];
    double cJ = c1 / J0, bJ = b1 / J0;
    for (i = 0; i < N; i++) A[(size_t)i * n2 + N + i] = 1.0;
    A[(size_t)N * n2 + 1] = cJ;
    A[(size_t)N * n2 + N + 1] = bJ;
    for (i = 0; i < n; i++) {
        double minv = 1.0 / m->J[i + 1];
        double kd = m->c[i] + (i + 1 < n ? m->c[i + 1] : 0.0);
        double bd = m->b[i] + (i + 1 < n ? m->b[i + 1] : 0.0);
        double *row = A + (size_t)(N + 1 + i) * n2;
        int j;
        for (j = 0; j < n; j++) {
            double k = j == i ? kd : (j == i - 1 ? -m->c[i] : (j == i + 1 ? -m->c[i + 1] : 0.0));
            double bb = j == i ? bd : (j == i - 1 ? -m->b[i] : (j == i + 1 ? -m->b[i + 1] : 0.0));
            row[1 + j] = -minv * k - (j == 0 ? cJ : 0.0);
            row[N + 1 + j] = -minv * bb - (j == 0 ? bJ : 0.0);
        }
        B[(size_t)(N + 1 + i) * NIN + 0] = -1.0 / J0;
        B[(size_t)(N + 1 + i) * NIN + 1] = i == n - 1 ? minv * 1.0 : minv * 0.0;
    }
    B[(size_t)N * NIN + 0] = 1.0 / J0;
}

static int links_setup(const tc_model_def *def, chain *m, const double *v, double *x0, char *msg, size_t n);

static int chain_build(const tc_model_def *def, const double *v, void **out, double *x0, char *msg, size_t n)
{
    int N = def->n_bodies, L = N - 1, n2 = base_n_state(def), i, ok = 1;
    size_t nd = (size_t)(5 * N + n2 * n2 + n2 * NIN);
    double *rb_in, *rb_out, *stiff, *damp, *Jp;
    chain *m;
    *out = NULL;
    if (validate(def, v, msg, n)) return 1;
    m = (chain *)calloc(1, sizeof(chain) + sizeof(double) * (nd + 5 * (size_t)N));
    if (!m) { snprintf(msg, n, "out of memory"); return 1; }
    m->kind = def->kind; m->N = N; m->n2 = n2; m->last = -1; m->nx = chain_n_state(def);
    m->J = (double *)(m + 1); m->c = m->J + N; m->b = m->c + N; m->ratio = m->b + N; m->d = m->ratio + N;
    m->A = m->d + N; m->B = m->A + (size_t)n2 * n2;
    Jp = m->B + (size_t)n2 * NIN; stiff = Jp + N; damp = stiff + N; rb_in = damp + N; rb_out = rb_in + N;
    for (i = 0; i < 6; i++) m->vr_in[i] = -1;
    for (i = 0; i < def->n_vars; i++) {
        const tc_var *var = &def->vars[i];
        if (var->causality == TC_INPUT && var->role >= TC_R_IN_M0 && var->role <= TC_R_IN_EPS0) m->vr_in[var->role] = i;
        if (var->causality != TC_PARAMETER) continue;
        switch (var->role) {
        case TC_R_P_J: Jp[var->index] = v[i]; break;
        case TC_R_P_C: stiff[var->index] = v[i]; break;
        case TC_R_P_B: damp[var->index] = v[i]; break;
        case TC_R_P_RBIN: rb_in[var->index] = v[i]; break;
        case TC_R_P_RBOUT: rb_out[var->index] = v[i]; break;
        case TC_R_P_X0: x0[var->index] = v[i]; break;
        default: break;
        }
    }
    /* chain.Chain.from_train: i_0s and d_s (eqs 1, 2), then J*, c*, b* (eqs 4, 6, 8) */
    m->ratio[0] = 1.0;
    for (i = 0; i < L; i++) {
        if (def->link_kinds[i] == TC_MESH) {
            m->d[i] = rb_in[i] / m->ratio[i];
            m->ratio[i + 1] = m->ratio[i] * (rb_out[i] / rb_in[i]);
        } else {
            m->ratio[i + 1] = m->ratio[i];
            m->d[i] = 1.0 / m->ratio[i + 1];
        }
    }
    for (i = 0; i < N; i++) m->J[i] = Jp[i] / (m->ratio[i] * m->ratio[i]);
    for (i = 0; i < L; i++) {
        double d2 = m->d[i] * m->d[i];
        m->c[i] = stiff[i] * d2;
        m->b[i] = damp[i] * d2;
    }
    if (def->kind == TC_KIND_FIXED_END) assemble_fixed_end(m);
    else assemble_torque(m);
    for (i = 0; i < n2 * n2 && ok; i++) ok = isfinite(m->A[i]);
    for (i = 0; i < n2 * NIN && ok; i++) ok = isfinite(m->B[i]);
    for (i = 0; i < N && ok; i++) ok = isfinite(m->ratio[i]) && m->ratio[i] > 0.0 && m->J[i] > 0.0;
    if (!ok) {
        snprintf(msg, n, "J, c, b, rb = (as given): the reduced chain has non-finite coefficients "
                 "(stiffness/inertia overflow or underflow)");
        free_chain(m);
        return 1;
    }
    m->work = (double *)malloc(sizeof(double) * (size_t)tc_discretize_work(n2, NIN));
    m->piv = (int *)malloc(sizeof(int) * (size_t)(n2 + 2 * NIN));
    if (!m->work || !m->piv) { free_chain(m); snprintf(msg, n, "out of memory"); return 1; }
    if (m->nx > n2 && links_setup(def, m, v, x0, msg, n) != 0) { free_chain(m); return 1; }
    *out = m;
    return 0;
}

/* ------------------------------------------------------------------ the split long step */
static double spectral_radius(int n, double *M, double *work);

/* the deformation subsystem z' = A_dd z + B_d u of the chain, its inverse and static gain */
static long_form *long_form_of(chain *m)
{
    int n2 = m->n2, nd = m->kind == TC_KIND_FIXED_END ? n2 : n2 - 2, h2 = nd / 2, i, j, k;
    size_t nn = (size_t)nd * nd;
    double w = 0.0;
    long_form *L;
    if (m->lf) return m->lf;
    if (nd < 2 || nd > 512) return NULL;
    L = (long_form *)calloc(1, sizeof(long_form) + sizeof(double) * (3 * nn + (size_t)nd * (NIN + 4)) +
                               sizeof(int) * (size_t)nd);
    if (!L) return NULL;
    L->nd = nd;
    L->rigid = m->kind != TC_KIND_FIXED_END;
    L->As = (double *)(L + 1);
    L->Ainv = L->As + nn;
    L->S0 = L->Ainv + nn;
    L->sc = L->S0 + (size_t)nd * NIN;
    L->a = L->sc + nd;
    L->aA = L->a + nd;
    L->aAA = L->aA + nd;
    L->Add = L->aAA + nd;
    L->D = (int *)(L->Add + nn);               /* (after the doubles: aligned) */
    for (i = 0; i < nd; i++) L->D[i] = !L->rigid ? i : (i < h2 ? 1 + i : m->N + 1 + (i - h2));
    {
        double *Add = L->Add;
        for (i = 0; i < nd; i++)
            for (j = 0; j < nd; j++) Add[(size_t)i * nd + j] = m->A[(size_t)L->D[i] * n2 + L->D[j]];
        for (i = 0; i < h2; i++) w = tc_fmax(w, fabs(Add[(size_t)(h2 + i) * nd + i]));
        w = w > 0.0 ? tc_sqrt(w) : 1.0;           /* tc_discretize's velocity scale */
        if (!(isfinite(w) && w > 0.0)) w = 1.0;
        for (i = 0; i < nd; i++) L->sc[i] = i < h2 ? 1.0 : 1.0 / w;
        for (i = 0; i < nd; i++)
            for (j = 0; j < nd; j++) L->As[(size_t)i * nd + j] = L->sc[i] * Add[(size_t)i * nd + j] / L->sc[j];
        if (tc_inverse(nd, Add, L->Ainv, m->work, m->piv) != 0) { free(L); return NULL; }
        memcpy(m->work, L->As, nn * sizeof(double));
        L->rho = spectral_radius(nd, m->work, m->work + nn);
        if (!isfinite(L->rho)) { free(L); return NULL; }
    }
    for (i = 0; i < nd; i++)
        for (k = 0; k < NIN; k++) {
            double s = 0.0;
            for (j = 0; j < nd; j++) s += L->Ainv[(size_t)i * nd + j] * m->B[(size_t)L->D[j] * NIN + k];
            L->S0[(size_t)i * NIN + k] = -s;
        }
    for (i = 0; i < m->N; i++) L->jtot += m->J[i];
    if (L->rigid) {
        for (j = 0; j < nd; j++) L->a[j] = m->A[(size_t)m->N * n2 + L->D[j]];
        for (j = 0; j < nd; j++) {
            double s = 0.0;
            for (i = 0; i < nd; i++) s += L->a[i] * L->Ainv[(size_t)i * nd + j];
            L->aA[j] = s;
        }
        for (j = 0; j < nd; j++) {
            double s = 0.0;
            for (i = 0; i < nd; i++) s += L->aA[i] * L->Ainv[(size_t)i * nd + j];
            L->aAA[j] = s;
        }
    }
    m->lf = L;
    return L;
}

/* the spectral radius of M (n x n, destroyed) from the norm of its power M^256 (an upper bound,
   within a factor cond^(1/256) of it: 0.5 % for an eigenvector condition of 3); work n^2 doubles.
   With nu_p the 1-norm of the p-th normalized square, |M^256|^(1/256) = prod_p nu_p^(2^-p)
   = nu_0 sqrt(nu_1 sqrt(nu_2 ... sqrt(nu_8))): eight square roots, no logarithm */
static double spectral_radius(int n, double *M, double *work)
{
    size_t nn = (size_t)n * n, e;
    double nu[9], norm = 0.0, r;
    int i, j, k, p;
    for (p = 0; p <= 8; p++) {              /* M <- (M / |M|)^2, nu[p] = |M^(2^p)| (1-norm) */
        norm = 0.0;
        for (j = 0; j < n; j++) {
            double col = 0.0;
            for (i = 0; i < n; i++) col += fabs(M[(size_t)i * n + j]);
            norm = tc_fmax(norm, col);
        }
        if (!(norm > 0.0) || !isfinite(norm)) return norm > 0.0 ? INFINITY : 0.0;
        nu[p] = norm;
        if (p == 8) break;
        for (e = 0; e < nn; e++) M[e] /= norm;
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++) {
                double s = 0.0;
                for (k = 0; k < n; k++) s += M[(size_t)i * n + k] * M[(size_t)k * n + j];
                work[(size_t)i * n + j] = s;
            }
        memcpy(M, work, nn * sizeof(double));
    }
    for (r = nu[8], p = 7; p >= 0; p--) r = nu[p] * tc_sqrt(r);
    return r;
}

/* the cached part of a split step of h: Phi_d = e^{A_dd h} (nd x nd), r1 = a A_dd^-1 (Phi_d - I)
   and q1 = a A_dd^-2 (Phi_d - I) (nd each); 0, or nonzero with a message (a step that leaves the
   modes that have not decayed undetermined in float64 beyond TC_PHASE_TOL is refused) */
static int store_long(chain *m, double h, double *Phi, int *squarings, char *msg, size_t n)
{
    long_form *L = long_form_of(m);
    int nd, i, j, sq;
    size_t nn;
    double *E, *AE, *work, norm = 0.0, unc;
    if (!L) { snprintf(msg, n, "the chain's deformation matrix is singular (or out of memory)"); return 1; }
    nd = L->nd;
    nn = (size_t)nd * nd;
    if (!(E = (double *)malloc(sizeof(double) * 11 * nn))) { snprintf(msg, n, "out of memory"); return 1; }
    AE = E + nn;
    work = AE + nn;                      /* tc_expm_long: 9 nd^2 */
    sq = tc_expm_long(nd, L->As, h, E, work, m->piv);
    if (sq < 0) {                        /* (A_s and h are finite: the squarings overflowed) */
        char hb[32];
        free(E);
        tc_format_double(hb, sizeof hb, h);
        snprintf(msg, n, "communication step h = %s s is too long for this chain: the modes that have "
                 "not decayed are undetermined in float64 (the exponential's squarings overflowed); "
                 "take shorter steps", hb);
        return 1;
    }
    /* what the squarings leave undetermined of the modes that have not decayed: 2^s rounding
       steps of eps in each, 2^s ~ |lambda|_max h (the fastest mode's, decayed or not: measured
       |lambda|_max h eps on the paper chain with only the fast modes damped), times what is left
       of them, max e^{Re lambda h} (the spectral radius of e^{A h}); for an undamped chain the
       float64 phase uncertainty |lambda| h eps of fmu.model._Model._phase_verdict */
    memcpy(AE, E, nn * sizeof(double));
    norm = L->rho * spectral_radius(nd, AE, work);
    unc = h * 2.220446049250313e-16 * norm;
    if (!(unc <= TC_PHASE_TOL)) {
        char hb[32], lb[32];
        tc_format_double(hb, sizeof hb, h);
        snprintf(lb, sizeof lb, "%.3g", TC_PHASE_TOL / (2.220446049250313e-16 * norm));
        snprintf(msg, n, "communication step h = %s s is too long for this chain: the modes that have "
                 "not decayed are undetermined to %.3g in float64 (|lambda|max h eps max e^(Re lambda h); "
                 "accepted: %g; steps up to about %s s are)", hb, unc, TC_PHASE_TOL, lb);
        free(E);
        return 1;
    }
    for (i = 0; i < nd; i++)
        for (j = 0; j < nd; j++) Phi[(size_t)i * nd + j] = E[(size_t)i * nd + j] / L->sc[i] * L->sc[j];
    if (L->rigid) {
        double *r1 = Phi + nn, *q1 = r1 + nd;
        for (j = 0; j < nd; j++) {
            double s1 = -L->aA[j], s2 = -L->aAA[j];
            for (i = 0; i < nd; i++) {
                s1 += L->aA[i] * Phi[(size_t)i * nd + j];
                s2 += L->aAA[i] * Phi[(size_t)i * nd + j];
            }
            r1[j] = s1;
            q1[j] = s2;
        }
    }
    free(E);
    *squarings = sq;
    return 0;
}

/* c * h^p / p! without forming h^p (0 when c is 0: no inf * 0 for a huge h) */
static double hterm(double c, double h, int p)
{
    if (c == 0.0) return 0.0;
    if (p == 1) return c * h;
    if (p == 2) return c * h * h * 0.5;
    return c * h * h * h / 6.0;
}

/* one split step: u = u0 + du t over the step; z(t) = p0 + p1 t + Phi(t) (z - p0) with
   p1 = S0 du, p0 = A_dd^-1 p1 + S0 u0; w0' = a z + b u integrated once and twice (torque model),
   where a z_p + b u, the rigid acceleration along the particular solution (theta'' = 0), is the
   total torque over the total inertia (u[0] + u[1]) / J (not formed from a and b: a balanced
   drive gives exactly 0, no drift over a long step) */
static void long_step(const chain *m, const disc *d, const double *x, const double *u0, const double *du,
                      double h, double *xnew)
{
    const long_form *L = m->lf;
    int nd = L->nd, i, j;
    double p0[512], p1[512], e[512];
    const double *Phi = d->Phi;
    for (i = 0; i < nd; i++) {
        p1[i] = L->S0[(size_t)i * NIN] * du[0] + L->S0[(size_t)i * NIN + 1] * du[1];
        p0[i] = L->S0[(size_t)i * NIN] * u0[0] + L->S0[(size_t)i * NIN + 1] * u0[1];
    }
    for (i = 0; i < nd; i++) {
        double s = 0.0;
        for (j = 0; j < nd; j++) s += L->Ainv[(size_t)i * nd + j] * p1[j];
        p0[i] += s;
    }
    for (i = 0; i < nd; i++) e[i] = x[L->D[i]] - p0[i];
    for (i = 0; i < nd; i++) {
        double s = 0.0;
        for (j = 0; j < nd; j++) s += Phi[(size_t)i * nd + j] * e[j];
        xnew[L->D[i]] = p0[i] + hterm(p1[i], h, 1) + s;
    }
    if (L->rigid) {
        const double *r1 = Phi + (size_t)nd * nd, *q1 = r1 + nd;
        double c0 = (u0[0] + u0[1]) / L->jtot, c1 = (du[0] + du[1]) / L->jtot;
        double r1e = 0.0, q1e = 0.0, aAe = 0.0, phi0 = x[0], w0 = x[m->N];
        for (i = 0; i < nd; i++) {
            r1e += r1[i] * e[i];
            q1e += q1[i] * e[i];
            aAe += L->aA[i] * e[i];
        }
        xnew[m->N] = w0 + hterm(c0, h, 1) + hterm(c1, h, 2) + r1e;
        xnew[0] = phi0 + hterm(w0, h, 1) + hterm(c0, h, 2) + hterm(c1, h, 3) + q1e - hterm(aAe, h, 1);
    }
}

/* ------------------------------------------------------------------ discretization cache */
static int store(chain *m, double h, char *msg, size_t n)
{
    int n2 = m->n2, sq;
    disc d;
    d.h = h;
    d.split = 0;
    d.Phi = (double *)malloc(sizeof(double) * (size_t)(n2 * n2 + 2 * n2 * NIN));
    if (!d.Phi) { snprintf(msg, n, "out of memory"); return -1; }
    d.Gam = d.Phi + (size_t)n2 * n2;
    d.Lam = d.Gam + (size_t)n2 * NIN;
    if (h == m->refused_h) {                     /* masters repeat their step sizes: refused once */
        free(d.Phi);
        snprintf(msg, n, "%s", m->refused_msg);
        return -1;
    }
    sq = tc_discretize_max(n2, NIN, m->A, m->B, h, d.Phi, d.Gam, d.Lam, m->work, m->piv, TC_MAX_SQUARINGS);
    if (sq < 0 || sq > TC_MAX_SQUARINGS) {       /* a long step: the split form */
        d.split = 1;
        if (store_long(m, h, d.Phi, &sq, msg, n) != 0) {
            free(d.Phi);
            m->refused_h = h;
            snprintf(m->refused_msg, sizeof m->refused_msg, "%s", msg);
            return -1;
        }
    }
    d.squarings = sq;
    if (m->n_cache >= TC_MAX_CACHE) {       /* drop the oldest */
        free(m->cache[0].Phi);
        memmove(m->cache, m->cache + 1, sizeof(disc) * (TC_MAX_CACHE - 1));
        m->n_cache--;
    }
    m->cache[m->n_cache++] = d;
    return m->n_cache - 1;
}

static const disc *lookup(chain *m, double h, char *msg, size_t n)
{
    int k;
    if (m->last >= 0 && h == m->last_h) return &m->cache[m->last];
    for (k = 0; k < m->n_cache; k++) {
        double key = m->cache[k].h;
        /* a split step is reused for its own h only (its undecayed modes' phase is h's) */
        if (m->cache[k].split ? key == h : fabs(key - h) <= TC_STEP_RTOL * tc_fmax(fabs(h), fabs(key))) {
            m->last = k;
            m->last_h = h;
            return &m->cache[k];
        }
    }
    k = store(m, h, msg, n);
    if (k < 0) return NULL;
    m->last = k;
    m->last_h = h;
    return &m->cache[k];
}

static int chain_save_extra(const void *p, double *buf, int max)
{
    const chain *m = (const chain *)p;
    int k;
    for (k = 0; k < m->n_cache && k < max; k++) buf[k] = m->cache[k].h;
    return k;
}

/* torsionchain.stepper.ExactStepper.adopt: the keys in this order, the old discretizations
   reused where the system is bit-identical, the rest computed */
static int chain_restore_extra(const tc_model_def *def, void *p, void *oldp, const double *keys, int nk,
                               char *msg, size_t n)
{
    chain *m = (chain *)p, *old = (chain *)oldp;
    int same = old && old->kind == m->kind && old->n2 == m->n2 &&
               !memcmp(old->A, m->A, sizeof(double) * (size_t)m->n2 * m->n2) &&
               !memcmp(old->B, m->B, sizeof(double) * (size_t)m->n2 * NIN);
    int i, k;
    (void)def;
    for (i = 0; i < nk; i++) {
        int found = -1;
        if (same)
            for (k = 0; k < old->n_cache; k++)
                if (old->cache[k].h == keys[i]) { found = k; break; }
        if (found >= 0) {
            size_t sz = sizeof(double) * (size_t)(m->n2 * m->n2 + 2 * m->n2 * NIN);
            disc d = old->cache[found];
            double *copy = (double *)malloc(sz);
            if (!copy) { snprintf(msg, n, "out of memory"); return 1; }
            memcpy(copy, d.Phi, sz);
            d.Phi = copy;
            d.Gam = copy + (size_t)m->n2 * m->n2;
            d.Lam = d.Gam + (size_t)m->n2 * NIN;
            if (m->n_cache >= TC_MAX_CACHE) {
                free(m->cache[0].Phi);
                memmove(m->cache, m->cache + 1, sizeof(disc) * (TC_MAX_CACHE - 1));
                m->n_cache--;
            }
            m->cache[m->n_cache++] = d;
        } else if (!lookup(m, keys[i], msg, n)) {
            return 1;
        }
    }
    m->last = -1;
    return 0;
}

/* ------------------------------------------------------------------ inputs, step */
static double in_value(const chain *m, const double *values, int role)
{
    return m->vr_in[role] >= 0 ? values[m->vr_in[role]] : 0.0;
}

static void input_vector(const chain *m, const double *values, double *u)
{
    u[0] = in_value(m, values, m->kind == TC_KIND_FIXED_END ? TC_R_IN_EPS0 : TC_R_IN_M0);
    u[1] = in_value(m, values, TC_R_IN_MLAST) / m->ratio[m->N - 1];
}

/* ------------------------------------------------------------------ links: backlash, friction */
/* the extra state entries with links: the mode (N: one per link, the friction), then the fixed
   end's rotor phi0, w0 */
#define MODE(m) ((m)->n2)
#define ROTOR(m) ((m)->n2 + (m)->N)

/* the nonlinear chain's state (phi0, theta_1.., w0, dtheta_1..) from the model's and back */
static void link_state(const chain *m, const double *x, double *xl)
{
    int N = m->N, n = N - 1;
    if (m->kind == TC_KIND_FIXED_END) {
        xl[0] = x[ROTOR(m)]; memcpy(xl + 1, x, (size_t)n * sizeof(double));
        xl[N] = x[ROTOR(m) + 1]; memcpy(xl + N + 1, x + n, (size_t)n * sizeof(double));
    } else {
        memcpy(xl, x, (size_t)(2 * N) * sizeof(double));
    }
}

/* the deformations back (and, stepped, the fixed end's rotor; rotor = 0: kept) and the mode */
static void from_link_state(const chain *m, const double *xl, const int *mode, double *x, int rotor)
{
    int N = m->N, n = N - 1, s;
    if (m->kind == TC_KIND_FIXED_END) {
        memcpy(x, xl + 1, (size_t)n * sizeof(double)); memcpy(x + n, xl + N + 1, (size_t)n * sizeof(double));
        if (rotor) { x[ROTOR(m)] = xl[0]; x[ROTOR(m) + 1] = xl[N]; }
    } else {
        memcpy(x, xl, (size_t)(2 * N) * sizeof(double));
    }
    for (s = 0; s < N; s++) x[MODE(m) + s] = (double)mode[s];
}

/* the mode entries -1, 0, +1 as ints, compared as doubles (no cast: a deserialized entry may be
   any double; chain_check_state refuses every other value) */
static void mode_of(const chain *m, const double *x, int *mode)
{
    int s;
    for (s = 0; s < m->N; s++) {
        double v = x[MODE(m) + s];
        mode[s] = v == -1.0 ? -1 : (v == 0.0 ? 0 : 1);
    }
}

/* the link parameters; the mode (NonlinearChain.initial_mode) and the fixed-end rotor (the
   inputs phi0, w0) into x0's extra entries */
static int links_setup(const tc_model_def *def, chain *m, const double *v, double *x0, char *msg, size_t n)
{
    int N = m->N, i, mode[LMAX], any = 0;
    double gaps[LMAX], Mf = 0.0, bv = 0.0, Mst = 0.0, *ex = x0 + MODE(m), xl[2 * LMAX], u[NIN];
    m->first_link = -1;
    for (i = 0; i < N; i++) gaps[i] = 0.0;
    for (i = 0; i < def->n_vars; i++) {
        const tc_var *var = &def->vars[i];
        if (var->causality != TC_PARAMETER || var->role < TC_R_P_GAP || var->role > TC_R_P_MST) continue;
        if (v[i] != 0.0 && m->first_link < 0) m->first_link = i;
        any |= v[i] != 0.0;
        if (var->role == TC_R_P_GAP && var->index >= 0 && var->index < N - 1) gaps[var->index] = v[i];
        if (var->role == TC_R_P_MF) Mf = v[i];
        if (var->role == TC_R_P_BV) bv = v[i];
        if (var->role == TC_R_P_MST) Mst = v[i];
    }
    for (i = 0; i < N; i++) ex[i] = 1.0;
    ex[N] = ex[N + 1] = 0.0;
    if (!any) return 0;
    m->links = tl_new(m->kind == TC_KIND_FIXED_END, N, m->J, m->c, m->b, m->ratio, m->d, gaps, Mf, bv, Mst);
    if (!m->links) { snprintf(msg, n, "out of memory"); return 1; }
    if (m->kind == TC_KIND_FIXED_END) {
        ex[N] = in_value(m, v, TC_R_IN_PHI0);
        ex[N + 1] = in_value(m, v, TC_R_IN_W0);
    }
    link_state(m, x0, xl);
    input_vector(m, v, u);
    tl_initial_mode(m->links, xl, u, mode);
    for (i = 0; i < N; i++) ex[i] = (double)mode[i];
    return 0;
}

static int links_step(chain *m, const double *values, const double *dvalues, const double *x, double t,
                      double h, double *xnew, char *msg, size_t n)
{
    double xl[2 * LMAX], u[NIN], du[NIN];
    int mode[LMAX];
    tl_clear_events(m->links);
    link_state(m, x, xl);
    mode_of(m, x, mode);
    input_vector(m, values, u);
    input_vector(m, dvalues, du);
    if (tl_advance(m->links, xl, mode, u, du, h, t, msg, n) != 0) return 1;
    memcpy(xnew, x, sizeof(double) * (size_t)m->nx);
    from_link_state(m, xl, mode, xnew, 1);
    return 0;
}

/* Model Exchange: the fixed-end rotor is the inputs phi0, w0 (continuous, set by the master) */
static void me_link_state(const chain *m, const double *values, const double *x, double *xl)
{
    link_state(m, x, xl);
    if (m->kind == TC_KIND_FIXED_END) {
        xl[0] = in_value(m, values, TC_R_IN_PHI0);
        xl[m->N] = in_value(m, values, TC_R_IN_W0);
    }
}

static int chain_n_indicators(const tc_model_def *def)
{
    return has_link_roles(def) ? 2 * def->n_bodies : 0;    /* tl_indicators: two per link, two friction */
}

static int chain_indicators(const tc_model_def *def, const void *p, const double *values, const double *x,
                            double t, double *ind)
{
    const chain *m = (const chain *)p;
    double xl[2 * LMAX], u[NIN];
    int mode[LMAX], i;
    (void)t;
    if (!m->links) {
        for (i = 0; i < chain_n_indicators(def); i++) ind[i] = -1.0;
        return 0;
    }
    me_link_state(m, values, x, xl);
    mode_of(m, x, mode);
    input_vector(m, values, u);
    return tl_indicators(m->links, xl, mode, u, ind);
}

/* fmi2NewDiscreteStates: the mode changes at a state event (logged by chain_report) */
static int chain_me_event(const tc_model_def *def, void *p, const double *values, double *x, double t,
                          int *changed)
{
    chain *m = (chain *)p;
    double xl[2 * LMAX], u[NIN];
    int mode[LMAX];
    (void)def;
    *changed = 0;
    if (!m->links) return 0;
    tl_clear_events(m->links);
    me_link_state(m, values, x, xl);
    mode_of(m, x, mode);
    input_vector(m, values, u);
    if (tl_event_update(m->links, xl, mode, u, t, changed) != 0) return 1;
    from_link_state(m, xl, mode, x, 0);
    return 0;
}

static double link_load(const chain *m, const double *x, int s)
{
    double xl[2 * LMAX];
    int mode[LMAX];
    link_state(m, x, xl);
    mode_of(m, x, mode);
    return tl_link_torque(m->links, xl, mode, s);
}

/* fmu.links.LinkedChain.event_message: each event of the step at logInfo, chattering a warning */
static void chain_report(const tc_model_def *def, void *p, tc_instance *inst)
{
    chain *m = (chain *)p;
    int k, nl;
    if (!m || !m->links) return;
    nl = m->N - 1;
    for (k = 0; inst->logging_on && k < tl_n_events(m->links); k++) {
        const tl_event *e = tl_event_at(m->links, k);
        char extra[96] = "", tb[32], name[64];
        const char *change, *what;
        if (e->element == TL_CHATTER) {
            tc_format_double(tb, sizeof tb, e->time);
            tc_log(inst, TC_WARNING, TC_CAT_WARNING, "t = %s s: more than %d events in one step (chattering); "
                   "the mode is held for the rest of the step", tb, e->before);
            continue;
        }
        if (e->element == nl) {
            what = def->friction_body ? def->friction_body : "the last body";
            change = e->after == 0 ? "sticks" : (e->after > 0 ? "slides forward" : "slides backward");
            if (e->has_value) snprintf(extra, sizeof extra, " (held torque %.6g N.m)", e->value);
        } else {
            if (def->link_names) what = def->link_names[e->element];
            else { snprintf(name, sizeof name, "link %d", e->element); what = name; }
            change = e->after == 0 ? "opens" : (e->after > 0 ? "closes on the coast flank (+1)"
                                                            : "closes on the drive flank (-1)");
            snprintf(extra, sizeof extra, " (deflection rate %.6g %s)", e->value,
                     def->link_kinds[e->element] == TC_MESH ? "m/s" : "rad/s");
        }
        tc_log(inst, TC_OK, TC_CAT_INFO, "t = %.15g s: %s %s (mode %+d -> %+d)%s", e->time, what, change,
               e->before, e->after, extra);
    }
    tl_clear_events(m->links);
}

/* a restored state's mode: entries this chain can be in */
static int chain_check_state(const tc_model_def *def, const void *p, const double *x, char *msg, size_t n)
{
    const chain *m = (const chain *)p;
    int s, mode[LMAX], ok = 1;
    (void)def;
    if (m->nx == m->n2) return 0;
    for (s = 0; s < m->N; s++) {
        double v = x[MODE(m) + s];
        ok &= v == -1.0 || v == 0.0 || v == 1.0;
    }
    if (ok) mode_of(m, x, mode);
    for (s = 0; ok && !m->links && s < m->N; s++) ok = mode[s] == 1;
    if (ok && m->links) ok = tl_mode_valid(m->links, mode);
    if (!ok) snprintf(msg, n, "bad link mode (entries %d..%d of the state) for these parameters", MODE(m),
                      MODE(m) + m->N - 1);
    return !ok;
}

static int chain_step(const tc_model_def *def, void *p, const double *values, const double *dvalues,
                      const double *x, double t, double h, double *xnew, char *msg, size_t n)
{
    chain *m = (chain *)p;
    const disc *d;
    double u[NIN], du[NIN];
    int i, j, n2 = m->n2, foh;
    (void)def;
    (void)t;
#ifdef TC_NULL_STEP
    /* a step that does nothing (the bench's baseline for the cost of the FMI calls themselves) */
    (void)values; (void)dvalues; (void)h; (void)msg; (void)n; (void)d; (void)u; (void)du; (void)i; (void)j;
    (void)foh;
    memcpy(xnew, x, sizeof(double) * (size_t)m->nx);
    return 0;
#endif
    if (m->links) return links_step(m, values, dvalues, x, t, h, xnew, msg, n);
    input_vector(m, values, u);
    input_vector(m, dvalues, du);
    foh = du[0] != 0.0 || du[1] != 0.0;
    if (!(d = lookup(m, h, msg, n))) return 1;
    if (d->split) {
        if (!long_form_of(m)) { snprintf(msg, n, "out of memory"); return 1; }   /* (a restored cache) */
        long_step(m, d, x, u, du, h, xnew);
        for (i = n2; i < m->nx; i++) xnew[i] = x[i];
        return 0;
    }
    for (i = 0; i < n2; i++) {
        const double *phi = d->Phi + (size_t)i * n2, *g = d->Gam + (size_t)i * NIN;
        double s = 0.0;
        for (j = 0; j < n2; j++) s += phi[j] * x[j];
        s += g[0] * u[0] + g[1] * u[1];
        if (foh) {
            const double *l = d->Lam + (size_t)i * NIN;
            s += h * (l[0] * du[0] + l[1] * du[1]);
        }
        xnew[i] = s;
    }
    for (i = n2; i < m->nx; i++) xnew[i] = x[i];     /* the link mode (all +1) */
    return 0;
}

/* ------------------------------------------------------------------ outputs */
typedef struct { double phi0, w0, eps0; const double *x; int th, dth; } kin;   /* theta_s = x[th + s] */

static kin kinematics(const chain *m, const double *values, const double *x)
{
    kin k;
    int N = m->N;
    k.x = x;
    if (m->kind == TC_KIND_FIXED_END) {
        k.phi0 = in_value(m, values, TC_R_IN_PHI0);
        k.w0 = in_value(m, values, TC_R_IN_W0);
        k.eps0 = in_value(m, values, TC_R_IN_EPS0);
        k.th = -1;                   /* theta_s = x[s - 1], s = 1..N-1 */
        k.dth = N - 2;
    } else {
        k.phi0 = x[0];
        k.w0 = x[N];
        k.eps0 = 0.0;
        k.th = 0;                    /* theta_s = x[s] */
        k.dth = N;
    }
    return k;
}

#define TH(s) ((s) == 0 ? 0.0 : k.x[k.th + (s)])
#define DTH(s) ((s) == 0 ? 0.0 : k.x[k.dth + (s)])

static void chain_me_derivatives(const tc_model_def *def, const void *p, const double *values,
                                 const double *x, double t, double *dxme);

static double chain_output(const tc_model_def *def, const void *p, const double *values, const double *x,
                           double t, int vr)
{
    const chain *m = (const chain *)p;
    const tc_var *var = &def->vars[vr];
    kin k = kinematics(m, values, x);
    int s = var->index, last = m->N - 1;
    (void)t;
    switch (var->role) {
    case TC_R_O_PHI: return s == 0 ? k.phi0 : k.phi0 + TH(s);
    case TC_R_O_Q: return (s == 0 ? k.phi0 : k.phi0 + TH(s)) / m->ratio[s];
    case TC_R_O_W: return (s == 0 ? k.w0 : k.w0 + DTH(s)) / m->ratio[s];
    case TC_R_O_TH: return TH(s);
    case TC_R_O_DTH: return DTH(s);
    case TC_R_O_LOAD:
        if (m->links) return link_load(m, x, s) / m->d[s];
        return (m->c[s] * (TH(s + 1) - TH(s)) + m->b[s] * (DTH(s + 1) - DTH(s))) / m->d[s];
    case TC_R_O_ERR: return TH(last) / m->ratio[last];
    case TC_R_O_ERRM: return TH(last);
    case TC_R_O_CONTACT: return m->nx > m->n2 && s >= 0 && s < m->N - 1 ? x[MODE(m) + s] : 1.0;
    case TC_R_O_STUCK: return m->links && tl_has_stiction(m->links) && x[MODE(m) + m->N - 1] == 0.0 ? 1.0 : 0.0;
    case TC_R_O_M0:
        if (m->links) return m->J[0] * k.eps0 - link_load(m, x, 0);
        return m->J[0] * k.eps0 - m->b[0] * DTH(1) - m->c[0] * TH(1);   /* eq 13 */
    case TC_R_O_DER: {
        double dx[512];
        if (def->n_me_states > 512 || s < 0 || s >= def->n_me_states) return NAN;
        chain_me_derivatives(def, p, values, x, t, dx);
        return dx[s];
    }
    default: return NAN;
    }
}

/* ------------------------------------------------------------------ Model Exchange */
static void chain_get_me(const tc_model_def *def, const void *p, const double *x, double *xme)
{
    const chain *m = (const chain *)p;
    int N = m->N, s;
    (void)def;
    if (m->kind == TC_KIND_FIXED_END) { memcpy(xme, x, sizeof(double) * (size_t)m->n2); return; }
    for (s = 0; s < N; s++) {
        xme[s] = (s == 0 ? x[0] : x[0] + x[s]) / m->ratio[s];
        xme[N + s] = (s == 0 ? x[N] : x[N] + x[N + s]) / m->ratio[s];
    }
}

static void chain_set_me(const tc_model_def *def, const void *p, const double *xme, double *x)
{
    const chain *m = (const chain *)p;
    int N = m->N, s;
    (void)def;
    if (m->kind == TC_KIND_FIXED_END) { memcpy(x, xme, sizeof(double) * (size_t)m->n2); return; }
    x[0] = m->ratio[0] * xme[0];
    x[N] = m->ratio[0] * xme[N];
    for (s = 1; s < N; s++) {
        x[s] = m->ratio[s] * xme[s] - x[0];
        x[N + s] = m->ratio[s] * xme[N + s] - x[N];
    }
}

static void chain_me_derivatives(const tc_model_def *def, const void *p, const double *values,
                                 const double *x, double t, double *dxme)
{
    const chain *m = (const chain *)p;
    int n2 = m->n2, N = m->N, i, j;
    double u[NIN], dy[512];
    (void)def;
    (void)t;
    input_vector(m, values, u);
    if (m->links) {                     /* the mode's system */
        double xl[2 * LMAX], dxl[2 * LMAX];
        int mode[LMAX], n = N - 1;
        me_link_state(m, values, x, xl);
        mode_of(m, x, mode);
        if (tl_derivatives(m->links, xl, mode, u, dxl) != 0) {
            for (i = 0; i < def->n_me_states; i++) dxme[i] = NAN;
            return;
        }
        if (m->kind == TC_KIND_FIXED_END) {
            memcpy(dy, dxl + 1, (size_t)n * sizeof(double));
            memcpy(dy + n, dxl + N + 1, (size_t)n * sizeof(double));
        } else {
            memcpy(dy, dxl, (size_t)(2 * N) * sizeof(double));
        }
    }
    for (i = 0; i < n2 && i < 512 && !m->links; i++) {
        const double *a = m->A + (size_t)i * n2, *b = m->B + (size_t)i * NIN;
        double s = b[0] * u[0] + b[1] * u[1];
        for (j = 0; j < n2; j++) s += a[j] * x[j];
        dy[i] = s;
    }
    if (m->kind == TC_KIND_FIXED_END) { memcpy(dxme, dy, sizeof(double) * (size_t)n2); return; }
    for (i = 0; i < N; i++) {
        dxme[i] = (i == 0 ? dy[0] : dy[0] + dy[i]) / m->ratio[i];
        dxme[N + i] = (i == 0 ? dy[N] : dy[N] + dy[N + i]) / m->ratio[i];
    }
}

static void chain_summary(const tc_model_def *def, const void *p, char *msg, size_t n)
{
    const chain *m = (const chain *)p;
    size_t len;
    int i;
    (void)def;
    len = (size_t)snprintf(msg, n, "native chain of %d bodies: J* =", m->N);
    for (i = 0; i < m->N && len < n; i++) len += (size_t)snprintf(msg + len, n - len, " %.6g", m->J[i]);
    if (len < n) len += (size_t)snprintf(msg + len, n - len, " kg.m2, c* =");
    for (i = 0; i < m->N - 1 && len < n; i++) len += (size_t)snprintf(msg + len, n - len, " %.6g", m->c[i]);
    if (len < n) len += (size_t)snprintf(msg + len, n - len, " N.m/rad, b* =");
    for (i = 0; i < m->N - 1 && len < n; i++) len += (size_t)snprintf(msg + len, n - len, " %.6g", m->b[i]);
    if (len < n) snprintf(msg + len, n - len, " N.m.s/rad, i = %.6g; exact steps (zero-order hold, "
                          "first-order hold with input derivatives)", m->ratio[m->N - 1]);
}

const tc_model_ops TC_MODEL_OPS = {
    chain_n_state, chain_build, free_chain, chain_step, chain_output,
    chain_get_me, chain_set_me, chain_me_derivatives, NULL,
    chain_save_extra, TC_MAX_CACHE, chain_restore_extra, chain_summary,
    chain_report, chain_check_state,
    chain_n_indicators, chain_indicators, chain_me_event, 1,
};
