/*
 * tc_chain.h -- the roles of the variables of the chain FMUs (GearTrainTorque, GearTrainFixedEnd).
 *
 * The builder writes each FMU's variable table (tc_model_def.c) with these roles; chain_fmu.c
 * computes everything from the roles, so the number of bodies and the kind of each link
 * (shaft or mesh) are table entries, not code: a chain of any length is a different table.
 *
 * State of the model (the paper's coordinates, reduced to the motor axis):
 *   TC_KIND_FIXED_END  x = (theta_1..theta_{N-1}, theta_1'..theta_{N-1}')        (eq 13)
 *   TC_KIND_TORQUE     y = (phi_0, theta_1..theta_{N-1}, phi_0', theta_1'..)      (eq 11 with
 *                      theta_s = phi_s - phi_0, as torsionchain.fmu.model.TorqueModel)
 * The Model Exchange interface exposes theta, theta' (fixed end) and q_s, w_s (torque model).
 * A table with link roles (TC_R_P_GAP ...: backlash and friction) has N + 2 more state entries after these:
 * the mode (one entry per link, then the friction's) and, for the fixed end, the rotor's phi0, w0
 * integrated from eps0 (tc_links.h); the mode all +1 and the rotor unused when every link
 * parameter is 0.
 */
#ifndef TC_CHAIN_H
#define TC_CHAIN_H

enum { TC_KIND_TORQUE = 0, TC_KIND_FIXED_END = 1 };
enum { TC_SHAFT = 0, TC_MESH = 1 };

enum {
    /* inputs */
    TC_R_IN_M0 = 1,     /* drive torque on body 0 [N.m] (torque model) */
    TC_R_IN_MLAST,      /* physical torque on the last body, in its own axis [N.m] */
    TC_R_IN_PHI0,       /* prescribed rotor angle, speed, acceleration (fixed end) */
    TC_R_IN_W0,
    TC_R_IN_EPS0,
    /* parameters (index: body, link, or the state index of a start value) */
    TC_R_P_J = 20,
    TC_R_P_C,
    TC_R_P_B,
    TC_R_P_RBIN,
    TC_R_P_RBOUT,
    TC_R_P_X0,
    TC_R_P_GAP,         /* total gap of link `index`: mesh [m], shaft [rad] */
    TC_R_P_MF,          /* Coulomb friction on body `index` (the last), physical [N.m] */
    TC_R_P_BV,          /* viscous friction on body `index` [N.m.s/rad] */
    TC_R_P_MST,         /* stiction (break-away) torque on body `index` [N.m] */
    /* outputs (index: body or link) */
    TC_R_O_Q = 40,
    TC_R_O_W,
    TC_R_O_PHI,
    TC_R_O_TH,
    TC_R_O_DTH,
    TC_R_O_LOAD,
    TC_R_O_ERR,         /* dynamic error of the last body in its own axis: theta_{N-1} / i_{0,N-1} */
    TC_R_O_ERRM,        /* on the motor axis: theta_{N-1} */
    TC_R_O_M0,          /* drive torque of the prescribed motion (fixed end, eq 13) */
    TC_R_O_DER,         /* local: derivative of Model Exchange state `index` */
    TC_R_O_CONTACT,     /* Integer: mode of link `index` (+1 / 0 gap / -1; +1 without a gap) */
    TC_R_O_STUCK        /* Integer: 1 while body `index` sticks */
};

/* relative tolerance for reusing a cached discretization (torsionchain.fmu.model.STEP_RTOL) */
#define TC_STEP_RTOL 1e-10
/* cached step sizes (torsionchain.stepper.ExactStepper max_cache) */
#define TC_MAX_CACHE 64

#endif
