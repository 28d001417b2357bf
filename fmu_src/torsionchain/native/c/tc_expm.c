/* tc_expm.c -- see tc_expm.h */
#include <math.h>
#include <string.h>

#include "tc_expm.h"

static const double THETA[5] = {1.495585217958292e-2, 2.539398330063230e-1, 9.504178996162932e-1,
                                2.097847961257068e0, 5.371920351148152e0};
static const int DEGREES[5] = {3, 5, 7, 9, 13};
static const double B3[] = {120.0, 60.0, 12.0, 1.0};
static const double B5[] = {30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0};
static const double B7[] = {17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0};
static const double B9[] = {17643225600.0, 8821612800.0, 2075673600.0, 302702400.0, 30270240.0,
                            2162160.0, 110880.0, 3960.0, 90.0, 1.0};
static const double B13[] = {64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                             1187353796428800.0, 129060195264000.0, 10559470521600.0,
                             670442572800.0, 33522128640.0, 1323241920.0, 40840800.0, 960960.0,
                             16380.0, 182.0, 1.0};

static void matmul(int n, const double *X, const double *Y, double *Z)
{
    int i, j, k;
    for (i = 0; i < n; i++) {
        double *z = Z + (size_t)i * n;
        for (j = 0; j < n; j++) z[j] = 0.0;
        for (k = 0; k < n; k++) {
            double a = X[(size_t)i * n + k];
            const double *y = Y + (size_t)k * n;
            if (a == 0.0) continue;
            for (j = 0; j < n; j++) z[j] += a * y[j];
        }
    }
}

/* solve (V - U) X = (V + U) in place: P holds V - U (destroyed), Q holds V + U -> X */
static int solve(int n, double *P, double *Q, int *piv)
{
    int i, j, k;
    for (k = 0; k < n; k++) {
        int p = k;
        double big = fabs(P[(size_t)k * n + k]);
        for (i = k + 1; i < n; i++)
            if (fabs(P[(size_t)i * n + k]) > big) { big = fabs(P[(size_t)i * n + k]); p = i; }
        if (big == 0.0 || !isfinite(big)) return -1;
        piv[k] = p;
        if (p != k) {
            for (j = 0; j < n; j++) {
                double t = P[(size_t)k * n + j]; P[(size_t)k * n + j] = P[(size_t)p * n + j]; P[(size_t)p * n + j] = t;
                t = Q[(size_t)k * n + j]; Q[(size_t)k * n + j] = Q[(size_t)p * n + j]; Q[(size_t)p * n + j] = t;
            }
        }
        for (i = k + 1; i < n; i++) {
            double f = P[(size_t)i * n + k] / P[(size_t)k * n + k];
            if (f == 0.0) continue;
            for (j = k + 1; j < n; j++) P[(size_t)i * n + j] -= f * P[(size_t)k * n + j];
            for (j = 0; j < n; j++) Q[(size_t)i * n + j] -= f * Q[(size_t)k * n + j];
        }
    }
    for (k = n - 1; k >= 0; k--) {
        for (j = 0; j < n; j++) {
            double s = Q[(size_t)k * n + j];
            for (i = k + 1; i < n; i++) s -= P[(size_t)k * n + i] * Q[(size_t)i * n + j];
            Q[(size_t)k * n + j] = s / P[(size_t)k * n + k];
        }
    }
    return 0;
}

/* U (odd part) and V (even part) of the degree-m Pade approximant of e^A */
static void pade(int n, int m, const double *A, double *U, double *V, double *w)
{
    size_t nn = (size_t)n * n, e;
    double *A2 = w, *A4 = w + nn, *A6 = w + 2 * nn, *T = w + 3 * nn, *S = w + 4 * nn;
    int i;
    matmul(n, A, A, A2);
    if (m == 13) {
        const double *b = B13;
        matmul(n, A2, A2, A4);
        matmul(n, A4, A2, A6);
        for (e = 0; e < nn; e++) T[e] = b[13] * A6[e] + b[11] * A4[e] + b[9] * A2[e];
        matmul(n, A6, T, S);
        for (e = 0; e < nn; e++) S[e] += b[7] * A6[e] + b[5] * A4[e] + b[3] * A2[e];
        for (i = 0; i < n; i++) S[(size_t)i * n + i] += b[1];
        matmul(n, A, S, U);
        for (e = 0; e < nn; e++) T[e] = b[12] * A6[e] + b[10] * A4[e] + b[8] * A2[e];
        matmul(n, A6, T, V);
        for (e = 0; e < nn; e++) V[e] += b[6] * A6[e] + b[4] * A4[e] + b[2] * A2[e];
        for (i = 0; i < n; i++) V[(size_t)i * n + i] += b[0];
        return;
    }
    {
        const double *b = m == 3 ? B3 : m == 5 ? B5 : m == 7 ? B7 : B9;
        int j, np = (m + 1) / 2;            /* powers I, A2, A4, ... (np of them) */
        double *Pw = A4, *Pn = A6;          /* the current power, the next */
        memcpy(Pw, A2, nn * sizeof(double));
        for (e = 0; e < nn; e++) { S[e] = 0.0; V[e] = 0.0; }
        for (i = 0; i < n; i++) { S[(size_t)i * n + i] = b[1]; V[(size_t)i * n + i] = b[0]; }
        for (j = 1; j < np; j++) {
            for (e = 0; e < nn; e++) { S[e] += b[2 * j + 1] * Pw[e]; V[e] += b[2 * j] * Pw[e]; }
            if (j + 1 < np) {
                double *t;
                matmul(n, Pw, A2, Pn);
                t = Pw; Pw = Pn; Pn = t;
            }
        }
        (void)T;
        matmul(n, A, S, U);
    }
}

/* the Pade degree (*m) and the squarings tc_expm takes for A; -1: A is not finite */
static int squarings_of(int n, const double *A, int *m)
{
    size_t nn = (size_t)n * n, e;
    double norm1 = 0.0;
    int i, j, k, s = 0;
    *m = 13;
    for (e = 0; e < nn; e++)
        if (!isfinite(A[e])) return -1;
    for (j = 0; j < n; j++) {
        double col = 0.0;
        for (i = 0; i < n; i++) col += fabs(A[(size_t)i * n + j]);
        if (col > norm1) norm1 = col;
    }
    for (k = 0; k < 4; k++)
        if (norm1 <= THETA[k]) { *m = DEGREES[k]; break; }
    if (*m == 13 && norm1 > 0.0) {
        s = tc_ceil_log2(norm1 / THETA[4]);
        if (s < 0) s = 0;
    }
    return s;
}

int tc_expm(int n, const double *A, double *E, double *work, int *piv)
{
    size_t nn = (size_t)n * n, e;
    double *U = work, *V = work + nn, *As = work + 2 * nn, *w = work + 3 * nn;
    int k, m, s = squarings_of(n, A, &m);
    if (s < 0 || s > 1000) return -1;
    for (e = 0; e < nn; e++) As[e] = A[e] / ldexp(1.0, s);
    pade(n, m, As, U, V, w);
    for (e = 0; e < nn; e++) {
        double u = U[e], v = V[e];
        As[e] = v - u;      /* P */
        E[e] = v + u;       /* Q -> X */
    }
    if (solve(n, As, E, piv) != 0) return -1;
    for (k = 0; k < s; k++) {
        matmul(n, E, E, U);
        memcpy(E, U, nn * sizeof(double));
    }
    return s;
}

int tc_discretize_work(int n2, int m)
{
    int N = n2 + 2 * m;
    return N * N * 10;
}

int tc_discretize(int n2, int m, const double *A, const double *B, double h,
                  double *Phi, double *Gam, double *Lam, double *work, int *piv)
{
    int sq = tc_discretize_max(n2, m, A, B, h, Phi, Gam, Lam, work, piv, 1000);
    return sq > 1000 ? -1 : sq;
}

int tc_discretize_max(int n2, int m, const double *A, const double *B, double h,
                      double *Phi, double *Gam, double *Lam, double *work, int *piv, int max_squarings)
{
    int n = n2 / 2, N = n2 + 2 * m, i, j, sq, degree;
    double w = 0.0, *big = work, *E = work + (size_t)N * N, *ew = work + 2 * (size_t)N * N;
    double s[512];
    if (n2 > 512) return -1;
    for (i = 0; i < n; i++) {
        double d = fabs(A[(size_t)(n + i) * n2 + i]);
        if (d > w) w = d;
    }
    w = w > 0.0 ? tc_sqrt(w) : 1.0;
    if (!(isfinite(w) && w > 0.0)) w = 1.0;
    for (i = 0; i < n2; i++) s[i] = i < n ? 1.0 : 1.0 / w;
    memset(big, 0, sizeof(double) * (size_t)N * N);
    for (i = 0; i < n2; i++) {
        for (j = 0; j < n2; j++) big[(size_t)i * N + j] = s[i] * A[(size_t)i * n2 + j] / s[j] * h;
        for (j = 0; j < m; j++) big[(size_t)i * N + n2 + j] = s[i] * B[(size_t)i * m + j] * h;
    }
    for (j = 0; j < m; j++) big[(size_t)(n2 + j) * N + n2 + m + j] = 1.0;
    sq = squarings_of(N, big, &degree);
    if (sq > max_squarings) return sq;          /* Phi, Gam, Lam not computed */
    sq = tc_expm(N, big, E, ew, piv);
    if (sq < 0) return -1;
    for (i = 0; i < n2; i++) {
        for (j = 0; j < n2; j++) Phi[(size_t)i * n2 + j] = E[(size_t)i * N + j] / s[i] * s[j];
        for (j = 0; j < m; j++) {
            Gam[(size_t)i * m + j] = E[(size_t)i * N + n2 + j] / s[i];
            Lam[(size_t)i * m + j] = E[(size_t)i * N + n2 + m + j] / s[i];
        }
    }
    return sq;
}

int tc_expm_long(int n, const double *A, double h, double *E, double *work, int *piv)
{
    size_t nn = (size_t)n * n, e;
    double norm1 = 0.0, *As = work + 8 * nn;      /* tc_expm takes the first 8 n^2 of work */
    int i, j, k, s;
    if (!(isfinite(h) && h > 0.0)) return -1;
    for (j = 0; j < n; j++) {
        double col = 0.0;
        for (i = 0; i < n; i++) col += fabs(A[(size_t)i * n + j]);
        if (!isfinite(col)) return -1;
        if (col > norm1) norm1 = col;
    }
    for (j = 0; j < 2200 && norm1 * ldexp(h, -j) > 1073741824.0; j++) {}   /* 2^30; h / 2^j exact */
    for (e = 0; e < nn; e++) As[e] = A[e] * ldexp(h, -j);
    s = tc_expm(n, As, E, work, piv);
    if (s < 0) return -1;
    for (k = 0; k < j; k++, s++) {
        int zero = 1;
        for (e = 0; e < nn && zero; e++) zero = E[e] == 0.0;
        if (zero) break;
        matmul(n, E, E, work);
        memcpy(E, work, nn * sizeof(double));
    }
    for (e = 0; e < nn; e++)
        if (!isfinite(E[e])) return -1;
    return s;
}

int tc_inverse(int n, const double *A, double *X, double *work, int *piv)
{
    size_t nn = (size_t)n * n;
    int i;
    memcpy(work, A, nn * sizeof(double));
    memset(X, 0, nn * sizeof(double));
    for (i = 0; i < n; i++) X[(size_t)i * n + i] = 1.0;
    return solve(n, work, X, piv);
}

/* ----------------------------------------------------------------------------- scalar functions */
/* double-double arithmetic: a value hi + lo with |lo| <= ulp(hi) / 2 (Dekker 1971; products
   exact by fma where the processor fuses, else by Veltkamp's splitting) */
typedef struct { double hi, lo; } dd;

static dd fast_two_sum(double a, double b)         /* |a| >= |b| */
{
    dd r;
    r.hi = a + b;
    r.lo = b - (r.hi - a);
    return r;
}

static dd two_sum(double a, double b)
{
    dd r;
    double bb;
    r.hi = a + b;
    bb = r.hi - a;
    r.lo = (a - (r.hi - bb)) + (b - bb);
    return r;
}

static dd two_prod(double a, double b)
{
    dd r;
    r.hi = a * b;
#if defined(__FP_FAST_FMA)
    r.lo = __builtin_fma(a, b, -r.hi);
#else
    {
        double ca = 134217729.0 * a, cb = 134217729.0 * b;   /* 2^27 + 1 */
        double ah = ca - (ca - a), al = a - ah, bh = cb - (cb - b), bl = b - bh;
        r.lo = ((ah * bh - r.hi) + ah * bl + al * bh) + al * bl;   /* partial products exact */
    }
#endif
    return r;
}

static dd dd_mul(dd a, dd b)
{
    dd p = two_prod(a.hi, b.hi);
    return fast_two_sum(p.hi, p.lo + (a.hi * b.lo + a.lo * b.hi));
}

static dd dd_div_d(dd a, double d)
{
    double q1 = a.hi / d;
    dd p = two_prod(q1, d);
    return fast_two_sum(q1, (((a.hi - p.hi) - p.lo) + a.lo) / d);
}

static dd dd_add_d(dd a, double b)
{
    dd s = two_sum(a.hi, b);
    return fast_two_sum(s.hi, s.lo + a.lo);
}

int tc_ceil_log2(double q)
{
    int e;
    double f = frexp(q, &e);
    return f == 0.5 ? e - 1 : e;
}

/* x = k ln 2 + r, |r| <= ln 2 / 2 (r in double-double: ln 2 = LN2_1 + LN2_2 + LN2_3 to 2^-140,
   LN2_1 with 21 trailing zero bits so that k LN2_1 is exact for |k| < 2^21), and
   e^r - 1 = r (1 + r/2 (1 + r/3 (1 + ...))) to 23 terms (|r|^24 / 24! < 2^-110 |r|) */
static dd expm1_reduced(double x, int *k)
{
    static const double LN2_1 = 6.93147180369123816490e-01, LN2_2 = 1.90821492927058770002e-10,
                        LN2_3 = 1.1612227229362532e-26;
    double kd = x * 1.44269504088896338700 + (x < 0.0 ? -0.5 : 0.5), rh;
    dd r, p, t;
    int j;
    *k = (int)kd;                             /* (truncation: the nearest integer to x / ln 2) */
    kd = (double)*k;
    rh = x - kd * LN2_1;                      /* exact (Sterbenz: k LN2_1 within a factor 2 of x) */
    p = two_prod(kd, LN2_2);
    r = two_sum(rh, -p.hi);
    r = fast_two_sum(r.hi, r.lo - p.lo - kd * LN2_3);
    t.hi = 1.0;
    t.lo = 0.0;
    for (j = 23; j >= 2; j--) t = dd_add_d(dd_div_d(dd_mul(r, t), (double)j), 1.0);
    return dd_mul(r, t);
}

double tc_expm1(double x)
{
    int k;
    dd e, s;
    if (x != x) return x + x;
    if (x > 709.782712893384) return HUGE_VAL;   /* log(DBL_MAX) */
    if (x < -38.0) return -1.0;             /* e^x < 2^-54: -1 + e^x rounds to -1 */
    if (x == 0.0) return x;                 /* (the sign of zero) */
    e = expm1_reduced(x, &k);
    if (k == 0) return e.hi + e.lo;
    s = dd_add_d(e, 1.0);                   /* 2^k (1 + E) - 1, 2^k exact */
    s.hi = ldexp(s.hi, k);
    s.lo = ldexp(s.lo, k);
    s = dd_add_d(s, -1.0);
    return s.hi + s.lo;
}

double tc_exp(double x)
{
    int k;
    dd e, s;
    if (x != x) return x + x;
    if (x > 709.782712893384) return HUGE_VAL;
    if (x < -745.2) return 0.0;
    if (x == 0.0) return 1.0;
    e = expm1_reduced(x, &k);
    s = dd_add_d(e, 1.0);
    return ldexp(s.hi + s.lo, k);           /* (subnormal results: rounded twice) */
}
