"""Closed-form reference results of the FMUs' default experiments (build time only).

The reference CSVs shipped in the FMUs (``extra/org.fmi-standard.fmi-ls-ref/``) are
computed here from the core's closed forms, never by stepping the FMU:

* ``GearTrainFixedEnd``: the paper's run-up and braking (``eps0 = +-10 rad/s2``,
  ``tp = 3 s``, ``tT = 6 s``, section 4), deformations from
  :func:`torsionchain.response.transient_error` (exact Duhamel integral).
* ``GearTrainTorque``: the rigid-body equivalent drive torque
  ``M0 = sum(J*) eps0(t)`` (piecewise constant, switching at 0, 3 and 6 s), response
  by modal superposition of the free chain (:func:`torsionchain.modal.modal_analysis`,
  exact step responses of each mode; the rigid-body mode is ``h0 = (1, 1, 1, 1)``).

The output algebra (absolute angles and speeds, link loads, errors, ``M0``) is
written out here again from the chain's attributes, independently of
:mod:`torsionchain.fmu.model`.  Outputs at a time ``t`` use the inputs at ``t``
(at the switching times 3 s and 6 s: the value after the switch).
"""
from __future__ import annotations

import math

import numpy as np

from ..chain import Chain
from ..modal import modal_analysis
from ..params import GearTrain
from ..presets import PAPER_PHYSICAL
from ..profiles import trapezoid
from ..response import transient_error

__all__ = ["START_TIME", "STOP_TIME", "STEP_SIZE", "EPS0", "TP", "grid", "free_step_response",
           "fixed_end_default", "fixed_end_input_table", "torque_default", "torque_input_table",
           "csv_text", "torque_drive_levels"]

START_TIME, STOP_TIME, STEP_SIZE = 0.0, 8.0, 1e-3
EPS0, TP = 10.0, 3.0


def grid(step: float = STEP_SIZE, stop: float = STOP_TIME, start: float = START_TIME) -> np.ndarray:
    """Communication points ``start + k*step`` (as fmpy and most masters compute them)."""
    n = int(round((stop - start) / step))
    return np.array([start + k * step for k in range(n + 1)])


def _chain(params) -> Chain:
    return Chain.from_train(GearTrain.four_mass(**params))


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
def fixed_end_default(params=None, t=None, eps0: float = EPS0, tp: float = TP, Mc: float = 0.0):
    """``(inputs, outputs)`` of ``GearTrainFixedEnd``'s default experiment, column dicts over ``t``."""
    params = dict(PAPER_PHYSICAL if params is None else params)
    t = grid() if t is None else np.asarray(t, float)
    chain = _chain(params)
    prof = trapezoid(eps0, tp)
    tr = transient_error(chain.fixed_end(), prof, t, M_N=Mc / chain.ratio[3])
    phi0, w0, eps = prof.phi(t), prof.w(t), prof.eps(t)
    d = _derived(chain, phi0, tr.theta, w0, tr.theta_dot)
    d["M0"] = chain.J[0] * eps - chain.b[0] * tr.theta_dot[:, 0] - chain.c[0] * tr.theta[:, 0]
    inputs = {"phi0": phi0, "w0": w0, "eps0": eps, "Mc": np.full_like(t, Mc)}
    return inputs, d


def fixed_end_input_table(t=None, eps0: float = EPS0, tp: float = TP, Mc: float = 0.0):
    """The input CSV: every communication point, the switching times twice (before, after)."""
    t = grid() if t is None else np.asarray(t, float)
    prof = trapezoid(eps0, tp)
    rows_t, rows_eps = [], []
    switches = set(prof.times[1:].tolist())
    for tk, ek in zip(t, prof.eps(t)):
        if tk in switches:                         # the value before the switch first
            rows_t.append(tk)
            rows_eps.append(float(prof.eps(np.array([np.nextafter(tk, -np.inf)]))[0]))
        rows_t.append(tk)
        rows_eps.append(float(ek))
    tt = np.array(rows_t)
    return {"time": tt, "phi0": prof.phi(tt), "w0": prof.w(tt), "eps0": np.array(rows_eps),
            "Mc": np.full_like(tt, Mc)}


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
            a, g, b = mm.alpha[m], mm.gamma[m], mm.beta[m, m]
            fm = float(H[:, j] @ f)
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
            zd = fm / g * (wn * wn / wd) * e * np.sin(wd * tau)
            phi0 += H[0, j] * z
            w0 += H[0, j] * zd
            th += np.outer(z, H[1:, j] - H[0, j])
            thd += np.outer(zd, H[1:, j] - H[0, j])
    return phi0, th, w0, thd


def torque_drive_levels(params=None, eps0: float = EPS0, tp: float = TP):
    """Breakpoints of the torque FMU's default drive: ``M0 = sum(J*) * eps0(t)``, ``Mc = 0``."""
    chain = _chain(dict(PAPER_PHYSICAL if params is None else params))
    jsum = float(np.sum(chain.J))
    times = np.array([0.0, tp, 2.0 * tp])
    return times, jsum * np.array([eps0, -eps0, 0.0]), np.zeros(3)


def torque_default(params=None, t=None, eps0: float = EPS0, tp: float = TP):
    """``(inputs, outputs)`` of ``GearTrainTorque``'s default experiment over ``t``."""
    params = dict(PAPER_PHYSICAL if params is None else params)
    t = grid() if t is None else np.asarray(t, float)
    chain = _chain(params)
    times, M0, Mc = torque_drive_levels(params, eps0, tp)
    phi0, th, w0, thd = free_step_response(chain, times, M0, Mc / chain.ratio[3], t)
    idx = np.searchsorted(times, t, side="right") - 1
    inputs = {"M0": M0[idx], "Mc": Mc[idx]}
    return inputs, _derived(chain, phi0, th, w0, thd)


def torque_input_table(params=None, eps0: float = EPS0, tp: float = TP, stop: float = STOP_TIME):
    """The torque input CSV: breakpoints only (each switch twice); linear interpolation is exact."""
    times, M0, Mc = torque_drive_levels(params, eps0, tp)
    rows = [(0.0, M0[0], Mc[0])]
    for i in range(1, times.size):
        rows += [(times[i], M0[i - 1], Mc[i - 1]), (times[i], M0[i], Mc[i])]
    rows.append((stop, M0[-1], Mc[-1]))
    a = np.array(rows)
    return {"time": a[:, 0], "M0": a[:, 1], "Mc": a[:, 2]}


# ----------------------------------------------------------------------------- CSV
def csv_text(columns: dict) -> str:
    """CSV with a header; every float written with 17 significant digits (round-trips exactly)."""
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], float) for n in names])
    lines = [",".join(names)]
    lines += [",".join(repr(float(v)) for v in row) for row in data]
    return "\n".join(lines) + "\n"
