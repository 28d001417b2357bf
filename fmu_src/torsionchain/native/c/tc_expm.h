/*
 * tc_expm.h -- dense matrix exponential and the exact discretization of x' = A x + B u.
 *
 * tc_expm: scaling and squaring with Pade approximants of degree 3, 5, 7, 9 or 13 and the
 * theta_m bounds of Higham (2005), "The scaling and squaring method for the matrix exponential
 * revisited", SIAM J. Matrix Anal. Appl. 26(4), Table 2.1 -- the algorithm of the Python core's
 * torsionchain.linalg.expm, written again in C.  Matrices are row-major n x n.
 *
 * tc_discretize: Phi = e^{Ah}, Gamma = int_0^h e^{As} ds B, Lambda = int_0^h e^{As} (1 - s/h) ds B
 * from one exponential of the Van Loan block matrix [[A h, B h, 0], [0, 0, I], [0, 0, 0]], after
 * scaling the velocities by the highest uncoupled frequency -- torsionchain.stepper.discretize.
 *
 * The scalar functions the native FMUs take from libm elsewhere are here instead (tc_sqrt,
 * tc_fmax, tc_fmin, tc_floor, tc_ceil, tc_ceil_log2, tc_expm1, tc_exp), so that a library compiled from the FMU's
 * sources/ with an importer's plain command (no -lm) has no unresolved libm symbol: the square
 * root is the processor's instruction (IEEE 754, correctly rounded: the same bits as libm's);
 * tc_expm1 and tc_exp are evaluated in double-double arithmetic and rounded once, so they are
 * the correctly rounded values (libm's where libm rounds correctly, on every platform alike).
 */
#ifndef TC_EXPM_H
#define TC_EXPM_H

#if defined(__x86_64__) || defined(_M_X64)
#include <emmintrin.h>
/* the square root (sqrtsd, inline at every optimization level; no errno, no libm) */
static inline double tc_sqrt(double x) { return _mm_cvtsd_f64(_mm_sqrt_sd(_mm_setzero_pd(), _mm_set_sd(x))); }
#elif defined(__aarch64__) || defined(_M_ARM64)
#include <arm_neon.h>
static inline double tc_sqrt(double x) { return vget_lane_f64(vsqrt_f64(vdup_n_f64(x)), 0); }
#else
#include <math.h>
static inline double tc_sqrt(double x) { return sqrt(x); }   /* other processors: libm's */
#endif

/* C99 fmax / fmin (a NaN argument gives the other one; x86-64 maxsd/minsd order otherwise) */
static inline double tc_fmax(double a, double b) { return a != a ? b : (b != b ? a : (a > b ? a : b)); }
static inline double tc_fmin(double a, double b) { return a != a ? b : (b != b ? a : (a < b ? a : b)); }

/* floor and ceil, exact: below 2^52 in magnitude through the 64-bit integer (truncation toward
   zero, corrected by one); at or above it (and for inf and NaN) x is already its own value */
static inline double tc_floor(double x)
{
    double t;
    if (!(x > -4503599627370496.0 && x < 4503599627370496.0)) return x;
    t = (double)(long long)x;
    return t > x ? t - 1.0 : t;
}
static inline double tc_ceil(double x)
{
    double t;
    if (!(x > -4503599627370496.0 && x < 4503599627370496.0)) return x;
    t = (double)(long long)x;
    return t < x ? t + 1.0 : t;
}

/* ceil(log2(q)) of a finite q > 0, exactly (frexp: q = f 2^e, 1/2 <= f < 1) */
int tc_ceil_log2(double q);
/* e^x - 1 and e^x, correctly rounded (to within 2^-100 relative before the one rounding) */
double tc_expm1(double x);
double tc_exp(double x);

/* e^A into E (n x n); work needs 8 n^2 doubles, piv n ints.  Returns the number of squarings,
   or -1 for a non-finite or singular case. */
int tc_expm(int n, const double *A, double *E, double *work, int *piv);

/* doubles of work tc_discretize needs for a system of n2 states and m inputs */
int tc_discretize_work(int n2, int m);

/* Phi (n2 x n2), Gam and Lam (n2 x m) of a second-order system in first-order form, state
   [x, x'] (n2 = 2 n); returns the squarings of the exponential, or -1 */
int tc_discretize(int n2, int m, const double *A, const double *B, double h,
                  double *Phi, double *Gam, double *Lam, double *work, int *piv);

/* tc_discretize, but only if the exponential takes at most max_squarings squarings: a larger
   count is returned with Phi, Gam, Lam untouched (the caller takes another method) */
int tc_discretize_max(int n2, int m, const double *A, const double *B, double h,
                      double *Phi, double *Gam, double *Lam, double *work, int *piv, int max_squarings);

/* e^{A h} into E (n x n) for any finite h > 0, also where A h itself would overflow or need more
   squarings than tc_expm takes: e^{A h / 2^j} by tc_expm, j the least power of two that keeps
   its 1-norm at most 2^30, then squared j times (stopping once E is all zero: every mode has
   decayed below the smallest double).  work needs 9 n^2 doubles, piv n ints.  Returns the
   number of squarings in all, or -1 for a non-finite or singular case (or a non-finite E). */
int tc_expm_long(int n, const double *A, double h, double *E, double *work, int *piv);

/* the inverse of A (n x n) into X; work needs n^2 doubles, piv n ints; 0, or -1 if singular */
int tc_inverse(int n, const double *A, double *X, double *work, int *piv);

#endif
