/*
 * tc_links.h -- backlash in the links and friction with stiction on the last body, for
 * the chain FMUs of chain_fmu.c (the four-mass FMUs and the train FMUs of any length).
 *
 * The C port of torsionchain.nonlinear (model.NonlinearChain, stepper.PiecewiseStepper) and of
 * torsionchain.fmu.links.LinkedChain: a chain of N bodies in the coordinates x = (phi0,
 * theta_1..theta_{N-1}, w0, dtheta_1..) of both systems (the fixed-end one with phi0'' = eps0), a
 * mode of N entries (one per link: +1 contact forward / 0 gap / -1 contact backward; the friction:
 * +1/-1 sliding, 0 stuck), in each mode a linear system stepped exactly with the exponential of the
 * augmented matrix Z on z = [x, u, 1, u', 0] (velocities scaled by the highest uncoupled
 * frequency), the guards of the mode bounded on a grid of 1 / w_max (Taylor polynomial and remainder, no event missed) and located by a
 * safeguarded Newton iteration on the exact expression to 1e-14 s, several events per step,
 * chattering capped at min(200, 8 + ceil(1e5 h)) events per piece (the mode then held, a "chatter"
 * event reported).  A communication step is taken in equal pieces of at most TL_MAX_SUBGRID
 * sub-grid intervals (at most TL_MAX_PIECES of them: a longer step is refused with a message).
 * A total gap below TL_MIN_GAP on the motor axis is no gap (model.MIN_GAP, MSL ElastoBacklash).
 */
#ifndef TC_LINKS_H
#define TC_LINKS_H

#include <stddef.h>

#define TL_MAX_SUBGRID 256          /* torsionchain.fmu.links.MAX_SUBGRID */
#define TL_MAX_PIECES 1000000       /* pieces of one communication step (longer: refused) */
#define TL_MIN_GAP 1e-10            /* torsionchain.nonlinear.model.MIN_GAP [rad, motor axis] */
#define TL_CHATTER (-1)             /* the element of a chatter event */

typedef struct tl_chain tl_chain;

typedef struct {
    double time;
    int element;                    /* 0..N-2 a link, N-1 the friction, TL_CHATTER */
    int before, after;
    int has_value;                  /* 1: value is the link's deflection rate or the held torque */
    double value;
} tl_event;

/* a chain of n bodies from the reduced coefficients (chain.Chain: J*, c*, b*, i_0s, d_s), the
   total gaps of its n - 1 links (a mesh's [m] along the line of action, a shaft's [rad]) and the
   friction on the last body (physical, its own axis); NULL when out of memory */
tl_chain *tl_new(int fixed_end, int n, const double *J, const double *c, const double *b, const double *ratio,
                 const double *d, const double *gaps, double Mf, double bv, double Mst);
void tl_free(tl_chain *ch);
/* the mode a state is in (NonlinearChain.initial_mode); u = (eps0 or M0, M_N) */
void tl_initial_mode(tl_chain *ch, const double *x, const double *u, int *mode);
/* a communication step (LinkedChain.step): the stuck body's speed projected, then equal pieces;
   the input linear from u to u + h du; events appended; 0, or nonzero with a message */
int tl_advance(tl_chain *ch, double *x, int *mode, const double *u, const double *du, double h, double t0,
               char *msg, size_t n);
/* Model Exchange: the 2 n event indicators (two per link, two for the friction; -1 where the mode
   has no guard), the derivatives of x in the mode, and the mode changes at an event (every guard
   out of its mode at once, zero values counted by their slope, as the steps do; the stuck body's
   speed projected: *changed = 1 when x moved); 0, or nonzero out of memory */
int tl_indicators(tl_chain *ch, const double *x, const int *mode, const double *u, double *ind);
int tl_derivatives(tl_chain *ch, const double *x, const int *mode, const double *u, double *dx);
int tl_event_update(tl_chain *ch, double *x, int *mode, const double *u, double t, int *changed);
/* the flow of x over tau >= 0 in one mode, with no event (the propagation the steps use, for
   tests): fast 1 as a step takes it -- e^{Z dt} over the whole grid intervals, the rest by the
   Taylor sum of the mode's matrix (no fresh exponential) --, fast 0 one fresh exponential
   e^{Z tau}; u, du as tl_advance (the input at the start and its rate); x (2 n) replaced; 0, or
   nonzero (out of memory, a failed exponential, tau past 1e5 grid intervals) */
int tl_flow(tl_chain *ch, const int *mode, double *x, const double *u, const double *du, double tau, int fast);
/* the event search's grid interval [s] (PiecewiseStepper.dt_sub) */
double tl_grid_interval(const tl_chain *ch);
/* the reduced torque of link s (0 in its gap) */
double tl_link_torque(const tl_chain *ch, const double *x, const int *mode, int s);
/* is mode a mode this chain can be in (entries of links without a gap, friction without
   Coulomb/stiction: +1) */
int tl_mode_valid(const tl_chain *ch, const int *mode);
int tl_has_stiction(const tl_chain *ch);
/* the events of the last tl_advance / tl_event_update calls since tl_clear_events */
int tl_n_events(const tl_chain *ch);
const tl_event *tl_event_at(const tl_chain *ch, int k);
void tl_clear_events(tl_chain *ch);

#endif
