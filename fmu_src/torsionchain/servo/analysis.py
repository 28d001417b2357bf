"""Exact closed-loop analysis of the servo axis: poles, damping, margins and the errors of the actuating element.

The closed loop (:func:`torsionchain.servo.model.closed_loop`) is linear below the torque limit,
so everything follows in closed form, continuous or sampled:

* the **poles** (eigenvalues of the closed-loop matrix; sampled: ``z``, with ``s = ln z / Ts``),
  their damping ratios ``zeta = -Re s / |s|`` and frequencies ``|s|``;
* the **margins** of the speed loop and of the position (cascade) loop broken at the plant input
  (:mod:`torsionchain.servo.margins`);
* the **static error** under the drag ``M_N = -M30`` (the paper's section 3 load, eq 24's ``Delta``):
  the closed loop's steady state ``-A^-1 B M_N`` (sampled ``(I - A)^-1 B M_N``);
* the **steady-state harmonic error** under ``M_N = M31 sin(nu t)``: ``(j nu I - A)^-1 B M31``
  (sampled: the disturbance carried exactly over each sample by an oscillator in the Van Loan
  block, the response at the sample instants ``(z I - A)^-1 G_nu M31``, ``z = e^{j nu Ts}``);
* the **transient error** of the paper's run-up and braking (section 4, eq 26's motion) given as the
  position command ``phi_ref(t)`` with its speed and acceleration: continuous, the command
  generator's two states in the state and the piecewise-constant acceleration held exactly on a
  grid through its switching times; sampled, the closed-loop recursion at the sample instants with
  the command sampled in closed form.  Both run by :func:`torsionchain.stepper.propagate`.

The error of the actuating element is ``e_N = phi_N - phi_ref`` (motor axis, rad); the motor's is
``e_0 = phi_0 - phi_ref``, the chain's deformations ``theta_s = phi_s - phi_0`` (eq 12).
Only numpy and scipy are imported.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..chain import Chain
from ..params import Load, Motion, ParameterError
from ..profiles import PiecewiseConstantAcceleration
from ..stepper import Discretization, propagate
from ..timeresp import TimeResponse
from .margins import Margins, margins
from .model import Plant, StateSpace, closed_loop, discretize_zoh, loop_at_plant_input, plant
from .params import ServoParams

__all__ = ["ClosedLoopPoles", "HarmonicServoErrorResult", "ServoResponse", "ServoAnalysis", "poles", "static_error",
           "harmonic_error", "transient_response", "analyze", "error_rows"]


@dataclass
class ClosedLoopPoles:
    """Closed-loop poles: ``s`` [1/s] (sampled: ``s = ln z / Ts``, and ``z``), ``zeta``, ``wn`` [rad/s].

    Sorted by ``wn``.  ``stable``: every ``Re s < 0`` (``|z| < 1``); ``abscissa``: ``max Re s``
    (sampled: ``max |z|`` in ``radius`` too).
    """

    s: np.ndarray
    z: np.ndarray | None
    zeta: np.ndarray
    wn: np.ndarray
    stable: bool
    abscissa: float
    radius: float | None

    @property
    def min_damping(self) -> float:
        return float(np.min(self.zeta))

    def as_dict(self) -> dict:
        d = {"s_re_1_s": self.s.real, "s_im_rad_s": self.s.imag, "zeta": self.zeta, "wn_rad_s": self.wn,
             "stable": self.stable, "abscissa_1_s": self.abscissa, "min_damping": self.min_damping}
        if self.z is not None:
            d.update(z_re=self.z.real, z_im=self.z.imag, radius=self.radius)
        return d


def poles(chain: Chain, servo: ServoParams, cl: StateSpace | None = None) -> ClosedLoopPoles:
    """The closed-loop poles of ``servo`` around ``chain`` (with ``Tn = 0`` the idle integrator is left out)."""
    cl = closed_loop(chain, servo) if cl is None else cl
    A = cl.A
    if servo.Tn == 0.0:                              # z: a decoupled state (pole 0, or 1 sampled)
        iz = cl.state_labels.index("z")
        keep = np.r_[0:iz, iz + 1:A.shape[0]]
        A = A[np.ix_(keep, keep)]
    lam = np.linalg.eigvals(A)
    if servo.sampled:
        z = lam
        with np.errstate(divide="ignore"):
            s = np.log(z.astype(complex)) / servo.Ts
        radius = float(np.max(np.abs(z)))
        stable = radius < 1.0
    else:
        z, s, radius = None, lam.astype(complex), None
        stable = bool(np.max(s.real) < 0.0)
    wn = np.abs(s)
    with np.errstate(invalid="ignore", divide="ignore"):
        zeta = np.where(wn > 0, -s.real / wn, 1.0)
    zeta = np.where(np.isfinite(s), zeta, 1.0)      # a pole at z = 0: s = -inf, infinitely fast and damped
    order = np.argsort(wn, kind="stable")
    return ClosedLoopPoles(s[order], None if z is None else z[order], zeta[order], wn[order], stable,
                           float(np.max(s.real[np.isfinite(s)])), radius)


@dataclass
class HarmonicServoErrorResult:
    """``y(t) = static + amplitude sin(nu t + phase)`` of each error (sampled: at the sample instants).

    ``labels`` name the rows: ``e_N`` (actuating element), ``e_0`` (motor), ``theta1..N``, ``M0``.
    """

    nu: float
    static: np.ndarray
    amplitude: np.ndarray
    phase: np.ndarray
    labels: tuple

    def __getitem__(self, name: str):
        j = self.labels.index(name)
        return self.static[j], self.amplitude[j], self.phase[j]


def error_rows(chain: Chain, cl: StateSpace) -> tuple:
    """``(C, D, labels)`` of the errors over the closed loop's state: ``e_N = phi_N``, ``e_0 = phi_0``
    (the command is 0 for the load cases), ``theta_s = phi_s - phi_0``, ``M0``."""
    nb = chain.n_bodies
    Cx = cl.C
    rows = [Cx[nb - 1], Cx[0]] + [Cx[s] - Cx[0] for s in range(1, nb)] + [Cx[-1]]
    Drows = [cl.D[nb - 1], cl.D[0]] + [cl.D[s] - cl.D[0] for s in range(1, nb)] + [cl.D[-1]]
    labels = ("e_N", "e_0", *[f"theta{s}" for s in range(1, nb)], "M0")
    return np.array(rows), np.array(Drows), labels


def static_error(chain: Chain, servo: ServoParams, M30: float, cl: StateSpace | None = None):
    """``(values, labels)``: the steady state under the drag ``M_N = -M30`` with the command at rest."""
    cl = closed_loop(chain, servo) if cl is None else cl
    n = cl.n_states
    M = cl.A - (np.eye(n) if servo.sampled else 0.0)
    x = np.linalg.solve(M, -cl.B[:, 3] * (-float(M30)))
    C, D, labels = error_rows(chain, cl)
    return C @ x + D[:, 3] * (-float(M30)), labels


def _sampled_harmonic_input(chain: Chain, servo: ServoParams, pl: Plant, cl: StateSpace, nu: float) -> np.ndarray:
    """``G`` with ``X_{k+1} = A X_k + G (1, j) e^{j nu t_k}`` for ``M_N = Im(e^{j nu t})``: the plant's
    response to the disturbance over a sample, exact (the oscillator ``v' = W v`` in the Van Loan block)."""
    n = pl.n_states
    Aaug = np.zeros((n + 2, n + 2))
    Aaug[:n, :n] = pl.A
    Aaug[:n, n] = pl.Bd                                # M_N = v_1 = sin(nu t)
    Aaug[n, n + 1], Aaug[n + 1, n] = nu, -nu            # v = (sin, cos)
    Phi, _ = discretize_zoh(Aaug, np.zeros((n + 2, 1)), servo.Ts)
    G = np.zeros((cl.n_states, 2))
    G[:n] = Phi[:n, n:]
    return G @ np.array([1.0, 1j])


def harmonic_error(chain: Chain, servo: ServoParams, load: Load, cl: StateSpace | None = None) -> HarmonicServoErrorResult:
    """The steady state under ``M_N = -M30 + M31 sin(nu t)`` (eq 24's load on the closed loop)."""
    pl = plant(chain, servo)
    cl = closed_loop(chain, servo, pl) if cl is None else cl
    nu = float(load.nu)
    n = cl.n_states
    static, labels = static_error(chain, servo, load.M30, cl)
    C, D, _ = error_rows(chain, cl)
    if servo.sampled:
        zk = np.exp(1j * nu * servo.Ts)
        x = np.linalg.solve(zk * np.eye(n) - cl.A, _sampled_harmonic_input(chain, servo, pl, cl, nu))
        y = C @ x * load.M31
        # D feeds M_N through only in continuous time; sampled, M0 is a state
    else:
        x = np.linalg.solve(1j * nu * np.eye(n) - cl.A, cl.B[:, 3].astype(complex))
        y = (C @ x + D[:, 3]) * load.M31
    return HarmonicServoErrorResult(nu, static, np.abs(y), np.angle(y), labels)


class ServoResponse(TimeResponse):
    """The closed loop's response to a position command: a :class:`~torsionchain.timeresp.TimeResponse`
    whose ``outputs`` are ``e_N``, ``e_0``, ``theta1..N`` [rad] and ``M0`` [N·m], with the command
    ``phi_ref``, ``w_ref``, ``a_ref`` and ``M_N`` as ``inputs`` (sampled: at the sample instants)."""

    def __init__(self, time, outputs, labels, inputs, servo: ServoParams, method: str):
        super().__init__(time, outputs, labels, inputs=inputs, input_labels=("phi_ref", "w_ref", "a_ref", "M_N"),
                         title=f"servo axis, {servo.feedback} feedback, "
                               + (f"sampled Ts = {servo.Ts:g} s" if servo.sampled else "continuous"),
                         info={"method": method, "feedback": servo.feedback, "Ts": servo.Ts})
        self.servo = servo

    @property
    def method(self) -> str:
        return self.info["method"]


def _command(profile: PiecewiseConstantAcceleration, t) -> np.ndarray:
    return np.column_stack([profile.phi(t), profile.w(t), profile.eps(t)])


def transient_response(chain: Chain, servo: ServoParams, profile: PiecewiseConstantAcceleration, time,
                       M_N: float = 0.0) -> ServoResponse:
    """The response to the position command ``profile`` (``phi_ref, w_ref, a_ref``), from rest, on ``time``.

    ``time`` is a uniform grid from 0; continuous: the switching times of ``profile`` must lie on it
    (the acceleration is held over each step, exact); sampled: its step must be ``servo.Ts``.
    ``M_N`` is a constant drag torque on the actuating element (motor axis) from ``t = 0``.
    """
    t = np.asarray(time, float)
    if t.ndim != 1 or t.size < 2 or t[0] != 0.0:
        raise ParameterError("time", f"<{t.size} samples from {t[0] if t.size else None}>",
                             "needs a uniform grid from 0 of at least 2 samples")
    h = float(t[1] - t[0])
    if not np.allclose(np.diff(t), h, rtol=1e-9, atol=0.0):
        raise ParameterError("time", f"<step {h!r}>", "must be a uniform grid")
    cl = closed_loop(chain, servo)
    C, D, labels = error_rows(chain, cl)
    cmd = _command(profile, t)
    u = np.column_stack([cmd, np.full(t.size, float(M_N))])
    if servo.sampled:
        if abs(h - servo.Ts) > 1e-9 * servo.Ts:
            raise ParameterError("time", f"<step {h!r}>", f"must be the sample time Ts = {servo.Ts!r}")
        d = Discretization(h, "zoh", cl.A, cl.B, np.zeros_like(cl.B))
        y = propagate(d, u, C) + u @ D.T
        method = "sampled recursion (exact at the sample instants)"
    else:
        on_grid = profile.times / h
        if np.any(np.abs(on_grid - np.round(on_grid)) > 1e-9 * np.maximum(1.0, on_grid)):
            raise ParameterError("time", f"<step {h!r}>",
                                 f"the command's switching times {profile.times.tolist()} must lie on the grid")
        y = _continuous_transient(cl, C, D, h, u)
        method = "exact ZOH of the command's acceleration (command generator in the state)"
    y[:, 0] -= cmd[:, 0]                               # e_N = phi_N - phi_ref
    y[:, 1] -= cmd[:, 0]                               # e_0 = phi_0 - phi_ref
    return ServoResponse(t, y, labels, u, servo, method)


def _continuous_transient(cl: StateSpace, C, D, h: float, u) -> np.ndarray:
    """Outputs ``C x + D u`` of the continuous closed loop with the command generator
    ``phi_ref' = w_ref``, ``w_ref' = a_ref`` in the state and ``(a_ref, M_N)`` held over each step."""
    n = cl.n_states
    A = np.zeros((n + 2, n + 2))
    A[:n, :n] = cl.A
    A[:n, n] = cl.B[:, 0]
    A[:n, n + 1] = cl.B[:, 1]
    A[n, n + 1] = 1.0
    B = np.zeros((n + 2, 2))
    B[:n, 0], B[:n, 1] = cl.B[:, 2], cl.B[:, 3]
    B[n + 1, 0] = 1.0
    Phi, G = discretize_zoh(A, B, h)
    d = Discretization(h, "zoh", Phi, G, np.zeros_like(G))
    Caug = np.hstack([C, D[:, :2]])                    # phi_ref, w_ref are states now
    return propagate(d, np.ascontiguousarray(u[:, 2:]), Caug) + u[:, 2:] @ D[:, 2:].T


@dataclass
class ServoAnalysis:
    """Everything :func:`analyze` computes for one servo axis (continuous or sampled)."""

    servo: ServoParams
    poles: ClosedLoopPoles
    speed_margins: Margins
    position_margins: Margins
    static: np.ndarray
    harmonic: HarmonicServoErrorResult
    transient: ServoResponse
    motion: Motion
    labels: tuple

    def transient_summary(self) -> dict:
        """Peak and residual (after ``tT``) of each error, the peak torque and the torque limit."""
        tr, m = self.transient, self.motion
        late = tr.time >= m.tT
        peak = np.abs(tr.outputs).max(axis=0)
        resid = np.abs(tr.outputs[late]).max(axis=0) if late.any() else np.full(peak.size, np.nan)
        mmax = self.servo.M_max
        return {"labels": list(self.labels), "peak_abs": peak, "residual_abs_after_tT": resid,
                "peak_torque_N_m": float(peak[-1]), "torque_limit_N_m": mmax if mmax > 0 else None,
                "torque_limit_exceeded": bool(mmax > 0 and peak[-1] > mmax), "method": tr.method}


def analyze(chain: Chain, servo: ServoParams, load: Load | None = None, motion: Motion | None = None,
            h: float = 5e-4) -> ServoAnalysis:
    """Poles, margins, static, harmonic and transient errors of ``servo`` around ``chain`` for the
    paper's load (``load``, section 3) and run-up and braking (``motion``, section 4); the continuous
    transient on a grid of step ``h`` (sampled: ``Ts``)."""
    load = Load() if load is None else load
    motion = Motion() if motion is None else motion
    pl = plant(chain, servo)
    cl = closed_loop(chain, servo, pl)
    times, levels = motion.breakpoints()
    profile = PiecewiseConstantAcceleration(times, levels)
    step = servo.Ts if servo.sampled else h
    n = int(round(motion.t_end / step))
    t = np.arange(n + 1) * step
    static, labels = static_error(chain, servo, load.M30, cl)
    return ServoAnalysis(servo, poles(chain, servo, cl),
                         margins(loop_at_plant_input(chain, servo, position=False, pl=pl)),
                         margins(loop_at_plant_input(chain, servo, position=True, pl=pl)),
                         static, harmonic_error(chain, servo, load, cl), transient_response(chain, servo, profile, t),
                         motion, labels)
