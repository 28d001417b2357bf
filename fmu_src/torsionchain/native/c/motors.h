/*
 * motors.h -- the physics of the motor FMUs DCServoMotor and InductionMotor, as pure C functions.
 *
 * The same models as the Python core, torsionchain.motor (DCServoMotor, InductionMotor) with the
 * FMU's parameters of torsionchain.fmu.motor_model (i_start, z_start, M_start), written again in
 * C.  Nothing here knows FMI: the FMI layer (motor_fmu.c) stores the parameters in a TcDcParams /
 * TcImParams, calls tc_*_validate at exit-initialization, keeps the state and the exponential
 * cache, and calls tc_*_step, tc_*_outputs and tc_*_derivatives.  No allocation, no globals, no
 * I/O: every function is reentrant.  SI units throughout.
 *
 * DC servo (state x = (i, z)):
 *   L i' = u - R i - kt w0,  M0 = kt i,  e = w_set(t) - w0,  v = Kp e + Ki z,
 *   u = v and z' = e (linear), or with U_max > 0: u = +-U_max and z' = 0 while |v| > U_max
 *   (saturated, anti-windup by conditional integration), z' = -Kp e'/Ki on the limit when
 *   integrating would push v out and freezing would pull it in (sliding, |v| = U_max held).
 *   The reference w_set: profile 0 trapezoid (eps0 t up to tp, down linearly to 0 at tT, 0 outside
 *   [0, tT)), 1 constant (w_const), 2 the input w_ref.
 *   tc_dc_step is exact for w0 (and w_ref) held over the step: in each mode the motor is the linear
 *   ODE X' = A X in X = (i, z, e, g, w0, us) (g the reference slope, us the signed limit), so
 *   X(t+d) = expm(A d) X(t); the step is split at the profile's breakpoints and at the mode
 *   switches, found in closed form (v is quadratic in time while linear, linear while saturated).
 *   Only the current's row of expm(A d) comes from tc_expm (tc_expm.h, H-native's); the other rows
 *   are polynomials in d and are written exactly, so that the integrator z does not drift by the
 *   2^s ulp per step that scaling and squaring leaves on them (the Python model has that drift:
 *   ~1e-10 relative after thousands of steps; results agree to ~1e-14 with it removed).
 *   Ki = 0 is valid (no sliding mode then; the Python model raises ZeroDivisionError there).
 * Induction motor (state x = (M)):
 *   Kloss M_st(s) = 2 M_k s s_k / (s^2 + s_k^2), s = (w_sync - w0)/w_sync, T_e M' + M = M_st;
 *   exact step M(t+h) = M + (M_st - M) (1 - exp(-h/T_e)).
 *
 * Messages (validation and refused steps) have the Python model's wording, with the values as
 * Python's repr of a float (tc_py_repr): "R = -1.0: must be > 0", "tT = 2.0: must be > tp = 3.0".
 * Build: motors.c + tc_expm.c, C99, -lm.  Tested by tests/test_native_motors.py via test_motors.c.
 */
#ifndef TC_MOTORS_H
#define TC_MOTORS_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* reference profiles (the FMU's Integer parameter `profile`) */
enum { TC_PROFILE_TRAPEZOID = 0, TC_PROFILE_CONSTANT = 1, TC_PROFILE_INPUT = 2 };
/* modes of the DC servo's voltage limit */
enum { TC_MODE_LINEAR = 0, TC_MODE_SATURATED = 1, TC_MODE_SLIDING = 2 };
/* return codes of tc_*_step (0: ok; the state is then left unchanged) */
enum { TC_STEP_OK = 0, TC_STEP_BAD_H = 1, TC_STEP_BAD_T = 2, TC_STEP_BAD_INPUT = 3,
       TC_STEP_NONFINITE = 4 };

#define TC_DC_NX 2             /* state (i, z) */
#define TC_IM_NX 1             /* state (M) */
#define TC_DC_CACHE 64         /* cached exponentials (torsionchain.motor: 64, first in first out) */
#define TC_DC_MAX_SWITCHES 32  /* mode switches followed inside one profile segment of one step */
#define TC_LIMIT_RTOL 1e-12    /* relative band around U_max that counts as "on the limit" */
#define TC_DC_N_EVENTS 5       /* most event indicators of tc_dc_event_indicators */

/* ------------------------------------------------------------------ DC servo */
/* The FMU's parameters, in its variable order.  `profile` is a double holding the Integer
   parameter's value (validated to be 0, 1 or 2, as the Python model does with float(value)). */
typedef struct {
    double R;        /* armature resistance [Ohm] > 0 */
    double L;        /* armature inductance [H] > 0 */
    double kt;       /* torque constant = back-EMF constant [N.m/A = V.s/rad] > 0 */
    double Kp;       /* proportional gain [V.s/rad] >= 0 */
    double Ki;       /* integral gain [V/rad] >= 0 */
    double U_max;    /* voltage limit [V] >= 0 (0: none) */
    double profile;  /* TC_PROFILE_* */
    double eps0;     /* trapezoid: run-up acceleration [rad/s2], finite */
    double tp;       /* trapezoid: end of the run-up [s] > 0 */
    double tT;       /* trapezoid: end of the braking [s] > tp */
    double w_const;  /* constant profile: reference speed [rad/s], finite */
    double i_start;  /* initial armature current [A], finite */
    double z_start;  /* initial integrator state [rad], finite */
} TcDcParams;

/* the physical state: all an FMU state or its serialization needs */
typedef struct {
    double i;        /* armature current [A] */
    double z;        /* PI integrator, the integral of the speed error [rad] */
} TcDcState;

/* The exponentials expm(A_mode d) per (mode, d), exact keys, first in first out.  Results never
   depend on it (a hit returns the very matrix a miss computes), so it is no part of the state;
   it refills itself when the parameters it was built for (R, L, kt, Kp, Ki) change.  Initialize
   with tc_dc_cache_init; ~26 kB; not shared between threads. */
typedef struct {
    double pkey[5];
    int valid, n, next;
    int mode[TC_DC_CACHE];
    double d[TC_DC_CACHE];
    double E[TC_DC_CACHE][49];      /* 6 x 6, or 7 x 7 for a ramp of w0 */
} TcDcCache;

typedef struct {
    double M0;       /* drive torque kt i [N.m] */
    double i;        /* armature current [A] */
    double u;        /* terminal voltage, limited to +-U_max when U_max > 0 [V] */
    double w_set;    /* reference speed in use [rad/s] */
    double e;        /* speed error w_set - w0 [rad/s] */
} TcDcOutputs;

/* the FMU's start values (torsionchain.fmu.motor_model.DC_PARAMETERS: U_max = 0, w_const = 0) */
void tc_dc_default_params(TcDcParams *p);
/* 0 if valid, else 1 and the message of the first bad field, in the Python model's order
   (R, L, kt, Kp, Ki, U_max, profile, eps0, w_const, tp, tT [trapezoid only], i_start, z_start) */
int tc_dc_validate(const TcDcParams *p, char *msg, size_t n);
/* the initial state (i_start, z_start) */
void tc_dc_init_state(const TcDcParams *p, TcDcState *x);
void tc_dc_cache_init(TcDcCache *c);

/* One exact step from t to t + h, w0 and w_in (the reference, used when profile = input) held.
   p must have passed tc_dc_validate; cache may be NULL (then nothing is cached).
   Returns TC_STEP_OK, or a TC_STEP_* code with a message (h <= 0 or not finite, t not finite,
   w0 or the used w_in not finite, a non-finite result) and x unchanged. */
int tc_dc_step(const TcDcParams *p, TcDcCache *cache, TcDcState *x, double t, double h, double w0,
               double w_in, char *msg, size_t n);
/* The same for inputs linear over the step (a first-order hold, fmi2SetRealInputDerivatives):
   w0(t + s) = w0 + w0dot s, and for profile = input w_ref(t + s) = w_in + w_in_dot s; exact
   for such inputs (the rotor acceleration w0dot enters the augmented state, 7 x 7).  With both
   slopes 0 it is tc_dc_step, bit for bit.  Non-finite slopes are refused like the inputs. */
int tc_dc_step_ramp(const TcDcParams *p, TcDcCache *cache, TcDcState *x, double t, double h,
                    double w0, double w0dot, double w_in, double w_in_dot, char *msg, size_t n);
/* outputs at time t; returns 0 */
int tc_dc_outputs(const TcDcParams *p, const TcDcState *x, double t, double w0, double w_in,
                  TcDcOutputs *out);
/* Model Exchange: dx = (di/dt, dz/dt) at t (w0dot: the rotor acceleration, for the sliding mode's
   z' = -Kp (g - w0dot)/Ki; pass 0 for w0 held) -- torsionchain.motor.DCServoMotor.rhs */
void tc_dc_derivatives(const TcDcParams *p, const TcDcState *x, double t, double w0, double w_in,
                       double w0dot, double dx[TC_DC_NX]);
/* Event indicators for Model Exchange (their sign changes are the points where the right-hand
   side switches): v - U_max and v + U_max when limited, then t, t - tp, t - tT for the trapezoid.
   Writes up to TC_DC_N_EVENTS values; returns how many (fixed for given parameters). */
int tc_dc_event_indicators(const TcDcParams *p, const TcDcState *x, double t, double w0,
                           double w_in, double *ind);

/* building blocks, exported for the FMI layer and tests */
/* reference w_set(t) and its right slope (w_in for the input profile) */
double tc_ref_value(const TcDcParams *p, double t, double w_in);
double tc_ref_slope(const TcDcParams *p, double t);
/* TC_MODE_* of the limit from the memoryless state (z, e), the reference slope g and the error
   rate edot (g when w0 is held); *sigma = sign of the active limit (0 when linear) */
int tc_dc_mode(const TcDcParams *p, double z, double e, double g, double edot, double *sigma);
/* terminal voltage u = v limited to +-U_max (v itself when U_max = 0) */
double tc_dc_voltage(const TcDcParams *p, double z, double e);

/* ------------------------------------------------------------------ induction motor */
typedef struct {
    double M_k;      /* breakdown torque [N.m] > 0 */
    double s_k;      /* breakdown slip, in (0, 1) */
    double w_sync;   /* synchronous speed in the motor axis [rad/s] > 0 */
    double T_e;      /* electromagnetic time constant [s] > 0 */
    double M_start;  /* initial torque [N.m], finite */
} TcImParams;

typedef struct {
    double M;        /* the lagged torque [N.m] */
} TcImState;

typedef struct {
    double M0;       /* drive torque M [N.m] */
    double s;        /* slip (w_sync - w0)/w_sync */
    double M_st;     /* static Kloss torque at w0 [N.m] */
} TcImOutputs;

/* The induction motor's step is exact for w0 held only: with w0 linear over the step,
   M' = (M_st(w0(t)) - M)/T_e has no closed-form solution (declare no input interpolation for it). */
void tc_im_default_params(TcImParams *p);
/* order: M_k, w_sync, T_e, s_k, M_start (as Python) */
int tc_im_validate(const TcImParams *p, char *msg, size_t n);
void tc_im_init_state(const TcImParams *p, TcImState *x);
int tc_im_step(const TcImParams *p, TcImState *x, double t, double h, double w0, char *msg, size_t n);
int tc_im_outputs(const TcImParams *p, const TcImState *x, double t, double w0, TcImOutputs *out);
void tc_im_derivatives(const TcImParams *p, const TcImState *x, double t, double w0,
                       double dx[TC_IM_NX]);
double tc_kloss_torque(const TcImParams *p, double w0);

/* ------------------------------------------------------------------ helpers */
/* Python's repr(float(v)): shortest text that reads back exactly, "1.0", "1e-05", "inf", "nan" */
void tc_py_repr(double v, char *buf, size_t n);

#ifdef __cplusplus
}
#endif
#endif
