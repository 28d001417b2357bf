"""Reference results of the pythonfmu FMUs' default experiments (build time only; not bundled).

The reference CSVs shipped in the FMUs (``extra/org.fmi-standard.fmi-ls-ref/``) are computed
here independently of the FMU code (never by stepping an FMU):

* ``GearTrainFixedEnd``: the paper's run-up and braking (``eps0 = +-10 rad/s2``, ``tp = 3 s``,
  ``tT = 6 s``, section 4); deformations by :func:`torsionchain.response.transient_error`
  (eq 26, the exact Duhamel integral of piecewise-constant acceleration; the FMU uses a matrix
  exponential per step).
* ``GearTrainTorque``: the rigid-body equivalent drive ``M0 = sum(J*) eps0(t)``, response by modal
  superposition of the free chain (exact step responses of each mode, :func:`free_step_response`).
* ``DCServoMotor``: the armature and PI equations of :mod:`torsionchain.motor` written out again,
  ``L i' = Kp e + Ki z - R i - kt w0``, ``z' = e``, ``e = w_set(t) - w0``, solved in closed form
  over each step (``w0`` held, ``w_set`` linear: ``z`` a quadratic, ``i`` a quadratic plus
  ``exp(-R t/L)``); the rotor speed input is the reference trapezoid 20 ms late.
* ``InductionMotor``: ``T_e M' + M = M_st(w0)``, Kloss ``M_st = 2 M_k/(s/s_k + s_k/s)``, exact
  for the held speed; the speed input is a run-up to 0.95 ``w_sync``, then above synchronous speed.
* ``ServoDrive``: the exact sampled closed loop of :mod:`torsionchain.servo` (the chain discretized
  at ``Ts`` by one matrix exponential, the controller as rows of the loop's matrix) under a
  position move; its measured signals are the FMU's inputs (:func:`servo_default`).

The output algebra (absolute angles and speeds, link loads, errors, ``M0``) is written out here
again, independently of :mod:`torsionchain.fmu.model`.

How the tables are to be read (the same for every model; :data:`INPUT_READING`,
:data:`OUTPUT_RECORDING`, stated in the manifest :func:`manifest_xml`):

* inputs: one row per communication point ``t_k = start + k*step``, no time twice; between rows
  every signal is linear, hence continuous, so an importer that interpolates, takes the row before
  or the row after, or the first or the last of equal times reads the same value at every
  ``t_k``.  The FMU holds the value read at ``t_k`` over ``[t_k, t_k+1]``; the outputs are the
  exact response to that sampled-and-held input.  A switch of ``eps0`` (``M0``) lies strictly
  between two communication points (between 2.999 s and 3 s, 5.999 s and 6 s): the held input
  switches at 3 s and 6 s, as in the paper.
* outputs: as fmpy, the Reference FMUs' fmusim and the FMI compliance checker record them: at
  ``t_k`` (``k >= 1``) after ``doStep(t_k-1, h)`` and before the inputs of ``t_k`` are set, so an
  output with direct feedthrough uses the inputs of row ``k-1`` (:func:`in_force`); at the start
  time, after the inputs of row 0 are set.
"""
from __future__ import annotations

import functools

import math
from xml.sax.saxutils import quoteattr

import numpy as np

from ..chain import Chain
from ..modal import modal_analysis
from ..params import GearTrain
from ..presets import PAPER_PHYSICAL
from ..profiles import PiecewiseConstantAcceleration, trapezoid
from ..response import transient_error

__all__ = ["START_TIME", "STOP_TIME", "STEP_SIZE", "EPS0", "TP", "DC_LAG", "IM_SPEED", "SERVO_MOVE", "LS_REF_DIR",
           "REFERENCE_MODELS", "FEEDTHROUGH", "INPUT_READING", "OUTPUT_RECORDING", "grid", "in_force",
           "held_levels", "free_step_response", "fixed_end_default", "fixed_end_input_table",
           "torque_default", "torque_input_table", "torque_drive_levels", "dc_servo_input_table",
           "dc_servo_states", "dc_servo_default", "induction_input_table", "induction_default", "servo_default",
           "experiment_grid", "reference_experiment", "manifest_xml", "reference_files", "csv_text"]

START_TIME, STOP_TIME, STEP_SIZE = 0.0, 8.0, 1e-3
EPS0, TP = 10.0, 3.0
#: the DC servo reference input: the rotor follows the reference speed this late [s]
DC_LAG = 0.02
#: the induction motor reference input: ``w0 = w_sync * r(t)``, ``r`` linear through these (t [s], r)
IM_SPEED = ((0.0, 0.0), (2.0, 0.95), (3.0, 0.95), (4.0, 1.03))
LS_REF_DIR = "extra/org.fmi-standard.fmi-ls-ref"
REFERENCE_MODELS = ("GearTrainTorque", "GearTrainFixedEnd", "DCServoMotor", "InductionMotor", "ServoDrive")
#: the servo drive reference's position command: the paper's trapezoid at these (eps0 [rad/s2], tp [s])
SERVO_MOVE = (10.0, 0.3)
#: outputs with direct feedthrough from an input (they follow :data:`OUTPUT_RECORDING`)
FEEDTHROUGH = {
    "GearTrainTorque": (),
    "GearTrainFixedEnd": ("phi1", "phi2", "phi3", "q0", "q1", "q2", "q3", "w1", "w2", "w3", "M0"),
    "DCServoMotor": ("u", "w_set", "e"),           # w_set: w_ref when profile = 2
    "InductionMotor": ("s", "M_st"),
    "ServoDrive": (),
}
INPUT_READING = (
    "to be sampled at the communication points and held over each step (the FMU holds them: "
    "canInterpolateInputs=false), the value of row t_k over [t_k, t_k+1]; the outputs are the exact "
    "response to these sampled-and-held inputs. One row per communication point t_k = start + k*step, "
    "no time twice, every signal linear between rows (continuous): interpolating, taking the row "
    "before or after, or the first or last row of a time all read the same value at each t_k")
OUTPUT_RECORDING = (
    "outputs recorded as fmpy, the Reference FMUs' fmusim and the FMI compliance checker record "
    "them: at t_k (k >= 1) after doStep(t_k-1, h) and before the inputs of t_k are set, so an "
    "output with direct feedthrough uses the inputs of row t_k-1; at the start time, after the "
    "inputs of row t_0 are set")
_SWITCHES = ("eps0 (M0) changes between 2.999 s and 3 s and between 5.999 s and 6 s: the held "
             "input switches at 3 s and 6 s (the paper's run-up and braking)")


def grid(step: float = STEP_SIZE, stop: float = STOP_TIME, start: float = START_TIME) -> np.ndarray:
    """Communication points ``start + k*step`` (as fmpy and most masters compute them)."""
    n = int(round((stop - start) / step))
    return np.array([start + k * step for k in range(n + 1)])


def in_force(u) -> np.ndarray:
    """The input values an importer's output record at ``t_k`` sees: row ``k-1`` (row 0 at the start)."""
    u = np.asarray(u, float)
    return np.concatenate([u[:1], u[:-1]])


def held_levels(t, U):
    """``(times, levels)`` of the sampled-and-held signal ``U`` (rows at ``t``): the first time and
    every time where a row differs from the one before; ``levels[i]`` holds from ``times[i]`` on."""
    U = np.asarray(U, float).reshape(len(t), -1)
    keep = np.concatenate([[True], np.any(U[1:] != U[:-1], axis=1)])
    return np.asarray(t, float)[keep], U[keep]


def _chain(params) -> Chain:
    return Chain.from_train(GearTrain.four_mass(**dict(PAPER_PHYSICAL if params is None else params)))


def _derived(chain: Chain, phi0, th, w0, dth) -> dict:
    """Outputs from rotor motion and deformations (n,) / (n, 3); independent of the FMU code."""
    r = chain.ratio
    d = chain.link_factor
    dphi = np.column_stack([th[:, 0], th[:, 1] - th[:, 0], th[:, 2] - th[:, 1]])
    dphid = np.column_stack([dth[:, 0], dth[:, 1] - dth[:, 0], dth[:, 2] - dth[:, 1]])
    load = (chain.c * dphi + chain.b * dphid) / d          # physical: c_s* dphi / d_s
    out = {}
    for s in range(4):
        ph = phi0 if s == 0 else phi0 + th[:, s - 1]
        wd = w0 if s == 0 else w0 + dth[:, s - 1]
        out[f"q{s}"] = ph / r[s]
        out[f"w{s}"] = wd / r[s]
        out[f"phi{s}"] = ph
    for s in (1, 2, 3):
        out[f"theta{s}"] = th[:, s - 1]
        out[f"dtheta{s}"] = dth[:, s - 1]
    out["T01"], out["F12"], out["T23"] = load[:, 0], load[:, 1], load[:, 2]
    out["err3"] = th[:, 2] / r[3]
    out["err3_motor"] = th[:, 2]
    return out


# ----------------------------------------------------------------------------- fixed end
def fixed_end_input_table(t=None, eps0: float = EPS0, tp: float = TP, Mc: float = 0.0) -> dict:
    """The input CSV: one row per communication point; ``eps0`` sampled (row ``k`` holds over
    ``[t_k, t_k+1]``), ``phi0``, ``w0`` the exact motion of that held acceleration."""
    t = grid() if t is None else np.asarray(t, float)
    eps = trapezoid(eps0, tp).eps(t)                 # right-continuous: the value from t_k on
    times, lv = held_levels(t, eps)
    held = PiecewiseConstantAcceleration(times, lv[:, 0])
    return {"time": t, "phi0": held.phi(t), "w0": held.w(t), "eps0": eps, "Mc": np.full_like(t, Mc)}


def fixed_end_default(params=None, t=None, eps0: float = EPS0, tp: float = TP, Mc: float = 0.0):
    """``(input table, outputs)`` of ``GearTrainFixedEnd``'s default experiment (outputs recorded
    after each step, see the module docstring); column dicts over ``t``."""
    table = fixed_end_input_table(t, eps0, tp, Mc)
    t = table["time"]
    chain = _chain(params)
    times, lv = held_levels(t, table["eps0"])
    tr = transient_error(chain.fixed_end(), PiecewiseConstantAcceleration(times, lv[:, 0]), t,
                         M_N=Mc / chain.ratio[3])
    phi0, w0, eps = (in_force(table[n]) for n in ("phi0", "w0", "eps0"))
    d = _derived(chain, phi0, tr.theta, w0, tr.theta_dot)
    d["M0"] = chain.J[0] * eps - chain.b[0] * tr.theta_dot[:, 0] - chain.c[0] * tr.theta[:, 0]  # eq 13
    return table, d


# ----------------------------------------------------------------------------- free chain
def free_step_response(chain: Chain, times, M0_levels, M3_levels, t):
    """Free chain (eq 11) from rest under piecewise-constant ``M0`` and generalized ``M3``.

    ``levels[i]`` holds from ``times[i]`` on.  Modal superposition with exact step responses of each
    mode (damping must decouple the modes and leave each elastic mode underdamped).  Returns
    ``(phi0, theta, w0, theta_dot)``.
    """
    free = chain.free()
    mm = modal_analysis(free)
    if not mm.decoupled:
        raise ValueError("free_step_response needs damping that decouples the modes")
    t = np.asarray(t, float)
    times = np.asarray(times, float)
    U = np.column_stack([M0_levels, M3_levels]).astype(float)
    dU = np.diff(np.vstack([np.zeros(2), U]), axis=0)              # jumps
    elastic = np.flatnonzero(mm.k > 0)
    H = mm.H[:, elastic]
    n = free.n_dof
    Jsum = float(np.sum(chain.J))
    phi0 = np.zeros_like(t)
    w0 = np.zeros_like(t)
    th = np.zeros((t.size, n - 1))
    thd = np.zeros((t.size, n - 1))
    for ti, du in zip(times, dU):
        tau = np.maximum(t - ti, 0.0)
        f = free.F @ du                                            # generalized forces
        f0 = float(np.sum(f))                                      # rigid-body mode h0 = 1
        phi0 += f0 / Jsum * 0.5 * tau**2
        w0 += f0 / Jsum * tau
        for j, m in enumerate(elastic):
            z, zd = _mode_step(mm.alpha[m], mm.gamma[m], mm.beta[m, m], float(H[:, j] @ f), tau, m)
            phi0 += H[0, j] * z
            w0 += H[0, j] * zd
            th += np.outer(z, H[1:, j] - H[0, j])
            thd += np.outer(zd, H[1:, j] - H[0, j])
    return phi0, th, w0, thd


def _mode_step(a, g, b, fm, tau, m):
    """Step response ``(z, z')`` of the mode ``a z'' + b z' + g z = fm`` from rest (underdamped)."""
    wn = math.sqrt(g / a)
    zeta = b / (2.0 * math.sqrt(a * g))
    if zeta >= 1.0:
        raise ValueError(f"mode {m} is not underdamped (zeta = {zeta:.3g})")
    wd = wn * math.sqrt(1.0 - zeta * zeta)
    sg = zeta * wn
    e = np.exp(-sg * tau)
    if zeta == 0.0:
        z = fm / g * 2.0 * np.sin(0.5 * wn * tau) ** 2     # 1 - cos, without cancellation
    else:
        z = fm / g * (1.0 - e * (np.cos(wd * tau) + sg / wd * np.sin(wd * tau)))
    return z, fm / g * (wn * wn / wd) * e * np.sin(wd * tau)


def torque_drive_levels(params=None, eps0: float = EPS0, tp: float = TP):
    """Breakpoints of the torque FMU's default drive: ``M0 = sum(J*) * eps0(t)``, ``Mc = 0``."""
    jsum = float(np.sum(_chain(params).J))
    times = np.array([0.0, tp, 2.0 * tp])
    return times, jsum * np.array([eps0, -eps0, 0.0]), np.zeros(3)


def torque_input_table(params=None, eps0: float = EPS0, tp: float = TP, stop: float = STOP_TIME,
                       t=None) -> dict:
    """The torque input CSV: one row per communication point, the drive sampled (held from ``t_k``)."""
    t = grid(stop=stop) if t is None else np.asarray(t, float)
    times, M0, Mc = torque_drive_levels(params, eps0, tp)
    idx = np.searchsorted(times, t, side="right") - 1
    return {"time": t, "M0": M0[idx], "Mc": Mc[idx]}


def torque_default(params=None, t=None, eps0: float = EPS0, tp: float = TP):
    """``(input table, outputs)`` of ``GearTrainTorque``'s default experiment over ``t`` (no
    feedthrough: the outputs are the state's)."""
    table = torque_input_table(params, eps0, tp, t=t)
    t = table["time"]
    chain = _chain(params)
    times, lv = held_levels(t, np.column_stack([table["M0"], table["Mc"]]))
    phi0, th, w0, thd = free_step_response(chain, times, lv[:, 0], lv[:, 1] / chain.ratio[3], t)
    return table, _derived(chain, phi0, th, w0, thd)


# ----------------------------------------------------------------------------- motors
def _start_values(model: str) -> dict:
    from .description import MODELS  # noqa: PLC0415

    return {v.name: float(v.start) for v in MODELS[model].model.parameters()}


def _trapezoid_speed(t, eps0, tp, tT):
    """The DC servo's reference ``w_set``: ``eps0 t`` up to ``tp``, linear down to 0 at ``tT``, else 0."""
    t = np.asarray(t, float)
    dec = eps0 * tp / (tT - tp)
    up, down = eps0 * t, eps0 * tp - dec * (t - tp)
    return np.where((t < 0.0) | (t >= tT), 0.0, np.where(t < tp, up, down))


def dc_servo_input_table(t=None, params=None) -> dict:
    """The DC servo input CSV: the rotor speed ``w0`` is the reference trapezoid :data:`DC_LAG` late."""
    p = dict(_start_values("DCServoMotor"), **(params or {}))
    t = experiment_grid("DCServoMotor") if t is None else np.asarray(t, float)
    w0 = _trapezoid_speed(t - DC_LAG, p["eps0"], p["tp"], p["tT"])
    return {"time": t, "w0": w0, "w_ref": np.zeros_like(t)}


def dc_servo_states(t, w0, params=None):
    """``(i, z)`` at ``t`` from ``i_start``, ``z_start``, ``w0[k]`` held over ``[t_k, t_k+1]``.

    Closed form of ``L i' = Kp e + Ki z - R i - kt w0``, ``z' = e``, ``e = w_set - w0`` on each piece
    where ``w_set`` is linear (``e = e_a + g s``): ``z = z_a + e_a s + g s^2/2`` and, with
    ``lam = R/L`` and the forcing ``p0 + p1 s + p2 s^2``, ``i = c0 + c1 s + c2 s^2 + (i_a - c0) e^(-lam s)``
    (``c2 = p2/lam``, ``c1 = (p1 - 2 c2)/lam``, ``c0 = (p0 - c1)/lam``).  Unlimited voltage only.
    """
    p = dict(_start_values("DCServoMotor"), **(params or {}))
    if p["U_max"] != 0.0 or int(p["profile"]) != 0:
        raise ValueError("dc_servo_states: the trapezoid profile without a voltage limit only")
    R, L, kt, Kp, Ki = p["R"], p["L"], p["kt"], p["Kp"], p["Ki"]
    eps0, tp, tT = p["eps0"], p["tp"], p["tT"]
    dec, lam = eps0 * tp / (tT - tp), R / L
    t = np.asarray(t, float)
    i, z = np.empty_like(t), np.empty_like(t)
    i[0], z[0] = p["i_start"], p["z_start"]
    for k in range(t.size - 1):
        ik, zk = i[k], z[k]
        cuts = [t[k]] + [bp for bp in (0.0, tp, tT) if t[k] < bp < t[k + 1]] + [t[k + 1]]
        for a, b in zip(cuts[:-1], cuts[1:]):
            m = 0.5 * (a + b)
            w_a, g = ((0.0, 0.0) if (m < 0.0 or m >= tT) else
                      (eps0 * a, eps0) if m < tp else (eps0 * tp - dec * (a - tp), -dec))
            e_a, s = w_a - w0[k], b - a
            p0, p1, p2 = (Kp * e_a + Ki * zk - kt * w0[k]) / L, (Kp * g + Ki * e_a) / L, Ki * g / (2.0 * L)
            c2 = p2 / lam
            c1 = (p1 - 2.0 * c2) / lam
            c0 = (p0 - c1) / lam
            ik = c0 + c1 * s + c2 * s * s + (ik - c0) * math.exp(-lam * s)
            zk = zk + e_a * s + 0.5 * g * s * s
        i[k + 1], z[k + 1] = ik, zk
    return i, z


def dc_servo_default(params=None, t=None):
    """``(input table, outputs)`` of ``DCServoMotor``'s default experiment (recorded after each step)."""
    p = dict(_start_values("DCServoMotor"), **(params or {}))
    table = dc_servo_input_table(t, params)
    t, w0 = table["time"], table["w0"]
    i, z = dc_servo_states(t, w0, params)
    w_set = _trapezoid_speed(t, p["eps0"], p["tp"], p["tT"])
    e = w_set - in_force(w0)
    return table, {"M0": p["kt"] * i, "i": i, "u": p["Kp"] * e + p["Ki"] * z, "w_set": w_set, "e": e}


def _kloss(w, M_k, s_k, w_sync):
    s = (w_sync - np.asarray(w, float)) / w_sync
    with np.errstate(divide="ignore", invalid="ignore"):
        return s, np.where(s == 0.0, 0.0, 2.0 * M_k / (s / s_k + s_k / s))


def induction_input_table(t=None, params=None) -> dict:
    """The induction motor input CSV: ``w0 = w_sync r(t)``, ``r`` linear through :data:`IM_SPEED`."""
    p = dict(_start_values("InductionMotor"), **(params or {}))
    t = experiment_grid("InductionMotor") if t is None else np.asarray(t, float)
    kt, kr = zip(*IM_SPEED)
    return {"time": t, "w0": p["w_sync"] * np.interp(t, kt, kr)}


def induction_default(params=None, t=None):
    """``(input table, outputs)`` of ``InductionMotor``'s default experiment (recorded after each
    step): ``M(t_k+1) = M_st + (M(t_k) - M_st) exp(-h/T_e)``, ``M_st`` at the held ``w0[k]``."""
    p = dict(_start_values("InductionMotor"), **(params or {}))
    table = induction_input_table(t, params)
    t, w0 = table["time"], table["w0"]
    _, Mst = _kloss(w0, p["M_k"], p["s_k"], p["w_sync"])
    M = np.empty_like(t)
    M[0] = p["M_start"]
    for k in range(t.size - 1):
        M[k + 1] = Mst[k] + (M[k] - Mst[k]) * math.exp(-(t[k + 1] - t[k]) / p["T_e"])
    s, Mst_rec = _kloss(in_force(w0), p["M_k"], p["s_k"], p["w_sync"])
    return table, {"M0": M, "s": s, "M_st": Mst_rec}


# ----------------------------------------------------------------------------- servo drive
def servo_default(params=None, t=None):
    """``(input table, outputs)`` of ``ServoDrive``'s default experiment: the exact sampled closed loop
    of :func:`torsionchain.servo.closed_loop` (the paper's chain, the FMU's start values, the position
    command :data:`SERVO_MOVE` from rest), not the FMU's stepping.

    The loop's state ``[chain, M0, z, d]`` is propagated sample by sample; the inputs at ``t_k`` are
    the command and the measured ``phi0``, ``w0``, ``phiN`` of the state at ``t_k``, the outputs the
    current lag's ``M0`` and the held command ``d = M_cmd`` at ``t_k`` (both states: one sample of
    delay, no feedthrough).  ``t``: a grid from 0 at the step ``Ts``.
    """
    from ..servo import ServoParams, closed_loop  # noqa: PLC0415

    p = dict(_start_values("ServoDrive"), **(params or {}))
    t = experiment_grid("ServoDrive") if t is None else np.asarray(t, float)
    servo = ServoParams(Kv=p["Kv"], Kp=p["Kp"], Tn=p["Tn"], ff_velocity=p["ff_velocity"],
                        ff_acceleration=p["ff_acceleration"], T_i=p["T_i"], Ts=p["Ts"],
                        feedback="load" if int(p["feedback"]) else "motor")
    chain = _chain(None)
    if p["ff_acceleration"] and p["J_tot"] != float(np.sum(chain.J)):
        raise ValueError("servo_default: J_tot must be the chain's whole inertia when ff_acceleration > 0")
    cl = closed_loop(chain, servo)
    col = {name: i for i, name in enumerate(cl.state_labels)}
    move = trapezoid(*SERVO_MOVE)
    u = np.column_stack([move.phi(t), move.w(t), move.eps(t), np.zeros_like(t)])
    X = np.zeros((t.size, cl.n_states))
    for k in range(t.size - 1):
        X[k + 1] = cl.A @ X[k] + cl.B @ u[k]
    nb = chain.n_bodies
    table = {"time": t, "phi_ref": u[:, 0], "w_ref": u[:, 1], "a_ref": u[:, 2],
             "phi0": X[:, col["phi0"]], "w0": X[:, col["w0"]], "phiN": X[:, col[f"phi{nb - 1}"]]}
    M0 = X[:, col["M0"]] if servo.T_i > 0.0 else X[:, col["d"]]
    return table, {"M0": M0, "M_cmd": X[:, col["d"]]}


# ----------------------------------------------------------------------------- the files
_DEFAULTS = {"GearTrainTorque": torque_default, "GearTrainFixedEnd": fixed_end_default,
             "DCServoMotor": dc_servo_default, "InductionMotor": induction_default,
             "ServoDrive": servo_default}
_METHODS = {
    "GearTrainTorque": "modal superposition of the free chain (eq 11), exact step responses of each mode",
    "GearTrainFixedEnd": "eq 26, the exact response to piecewise-constant rotor acceleration",
    "DCServoMotor": "closed form of the armature and PI equations over each step (trapezoid profile, "
                    f"w_ref unused), the rotor speed w0 prescribed: the reference {DC_LAG * 1e3:g} ms late",
    "InductionMotor": "closed form of T_e M' + M = M_st(w0) (Kloss) over each step, w0 a run-up to "
                      "0.95 w_sync and then above synchronous speed",
    "ServoDrive": "the exact sampled closed loop with the paper's chain (eq 11; plant discretized exactly at Ts, "
                  f"semi-closed loop, the start values), position command the trapezoid eps0 = {SERVO_MOVE[0]:g} "
                  f"rad/s2, tp = {SERVO_MOVE[1]:g} s from rest; the inputs are that loop's command and measured "
                  "signals at the sample instants",
}


def _experiment(model: str) -> dict:
    from .description import MODELS  # noqa: PLC0415

    if model not in REFERENCE_MODELS:
        raise ValueError(f"no reference experiment for {model!r}; known: {REFERENCE_MODELS}")
    return MODELS[model].experiment


def experiment_grid(model: str) -> np.ndarray:
    """The communication points of ``model``'s DefaultExperiment."""
    e = _experiment(model)
    return grid(float(e["stepSize"]), float(e["stopTime"]), float(e["startTime"]))


def reference_experiment(model: str):
    """``(inputs, outputs)``: the columns of ``<model>_in.csv`` and ``<model>_out.csv`` (``time``
    first, then the model's inputs, respectively every output in the model's order)."""
    from .description import MODELS  # noqa: PLC0415

    t = experiment_grid(model)
    table, out = _DEFAULTS[model](t=t)
    cols = {"time": t}
    cols.update({v.name: np.asarray(out[v.name], float) for v in MODELS[model].model.OUTPUTS})
    return table, cols


def manifest_xml(model: str) -> str:
    """The ``fmi-ls-manifest.xml`` of ``model``'s ``extra/`` references: the output and input CSV,
    each with how it is to be read (:data:`INPUT_READING`, :data:`OUTPUT_RECORDING`)."""
    e = _experiment(model)
    span = f"{float(e['startTime']):g}..{float(e['stopTime']):g} s, step {float(e['stepSize']) * 1e3:g} ms"
    ft = FEEDTHROUGH[model]
    ft_text = (f"; direct feedthrough: {', '.join(ft)}" if ft else "; no output has direct feedthrough")
    result = (f"Outputs of the default experiment ({span}), computed independently of the FMU: "
              f"{_METHODS[model]}. {OUTPUT_RECORDING[0].upper()}{OUTPUT_RECORDING[1:]}{ft_text}")
    inputs = f"Inputs of the default experiment, {INPUT_READING}"
    if model.startswith("GearTrain"):
        inputs += f". {_SWITCHES}"
    return "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiReferences",
        '    xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"',
        '    xmlns:fmi-ls="http://fmi-standard.org/fmi-ls-manifest"',
        '    fmi-ls:fmi-ls-name="org.fmi-standard.fmi-ls-ref"',
        '    fmi-ls:fmi-ls-version="1.0.0-alpha.1">',
        f'    <Related type="text/csv" source="{model}_out.csv" role="result"'
        f" description={quoteattr(result)}/>",
        f'    <Related type="text/csv" source="{model}_in.csv" role="input"'
        f" description={quoteattr(inputs)}/>",
        "</fmiReferences>", ""])


def reference_files(model: str) -> dict:
    """``{zip path: bytes}``: ``model``'s ``extra/`` reference results with their manifest.

    Computed once per process and model, so the pythonfmu FMU and its native twin built in one
    run carry the same bytes (two computations may round differently on another CPU or BLAS
    kernel)."""
    return dict(_reference_files_once(model))


@functools.lru_cache(maxsize=8)
def _reference_files_once(model: str) -> tuple:
    inputs, outputs = reference_experiment(model)
    return ((f"{LS_REF_DIR}/fmi-ls-manifest.xml", manifest_xml(model).encode()),
            (f"{LS_REF_DIR}/{model}_out.csv", csv_text(outputs).encode()),
            (f"{LS_REF_DIR}/{model}_in.csv", csv_text(inputs).encode()))


# ----------------------------------------------------------------------------- CSV
def csv_text(columns: dict) -> str:
    """CSV with a header; every float written with 17 significant digits (round-trips exactly)."""
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], float) for n in names])
    lines = [",".join(names)]
    lines += [",".join(repr(float(v)) for v in row) for row in data]
    return "\n".join(lines) + "\n"
