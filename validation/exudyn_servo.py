"""Exudyn model of the servo axis: the physical four-mass train under a sampled cascade controller.

An independent cross-check of :mod:`torsionchain.servo`: the PHYSICAL train of
:mod:`torsionchain.validation.exudyn_model` (four ``Node1D`` axes, the gear mesh through the base
radii, no reduced quantity) is left free, and the servo drive acts on the rotor node through Exudyn
user functions, written here from the equations of ``docs/servo.md``:

* a ``PreStepUserFunction`` runs before each Exudyn step (Exudyn 1.13.6 passes the step's end time
  ``t`` with the state at its start ``t - h``); at the sample instants
  ``t_k = k Ts`` it reads the rotor's angle and speed ``q0, q0'`` and the actuating element's angle
  ``q3`` (the load angle on the motor axis is ``i_03 q3``, eq 1) and computes the cascade
  ``e_w = Kv (phi_ref - y_p) + ff_v w_ref - q0'``, ``c_k = Kp (e_w + z / Tn) + ff_a J_tot a_ref``,
  ``z <- z + Ts e_w`` (``y_p = q0`` semi-closed, ``i_03 q3`` full closed loop);
* one sample of computation delay and a zero-order hold: ``c_k`` becomes the current loop's held
  command ``d`` at ``t_{k+1}``;
* the rotor torque is a ``LoadCoordinate`` on the rotor whose ``loadUserFunction`` is the current
  lag ``T_i M0' + M0 = d`` solved in closed form over the sample,
  ``M0(t) = d + (M0(t_k) - d) e^{-(t - t_k)/T_i}`` (``T_i = 0``: ``M0 = d``), so the load is smooth
  inside every sample and Exudyn's RK44 keeps its order when its steps divide ``Ts``.

A constant drag on the actuating element is a ``LoadCoordinate`` on ``q3`` (physical
``Mc = i_03 M_N``).  :func:`run_exudyn_servo` returns the errors at the sample instants.
"""
from __future__ import annotations

import math

import numpy as np

from ..servo import ServoParams
from .exudyn_model import ExudynGearTrain, exu
from .exudyn_nonlinear import _user_function_runs

__all__ = ["SampledCascade", "ExudynServoAxis", "run_exudyn_servo"]


class SampledCascade:
    """The sampled cascade controller of ``docs/servo.md`` with its current lag, as Exudyn sees it.

    Parameters
    ----------
    servo : ServoParams
        ``current = "lag"``, sampled (``Ts > 0``).
    profile
        The position command: ``profile.phi(t)``, ``.w(t)``, ``.eps(t)`` [rad, rad/s, rad/s^2].
    J_tot : float
        The whole inertia on the motor axis [kg m^2] (the torque feedforward's).
    i_03 : float
        The actuating element's ratio ``phi_N = i_03 q3``.
    """

    def __init__(self, servo: ServoParams, profile, J_tot: float, i_03: float):
        if not servo.sampled or servo.current != "lag":
            raise ValueError("the Exudyn servo model needs a sampled controller with the current lag")
        self.s, self.profile = servo, profile
        self.jt, self.i_03 = servo.ff_acceleration * float(J_tot), float(i_03)
        self.k_next = 0
        self.z = 0.0
        self.pending = 0.0                 # c_k, applied from t_{k+1}
        self.d = 0.0                       # the held command of the current sample
        self.t_seg, self.M_seg = 0.0, 0.0  # the sample's start and M0 there
        self.log = []                      # (k, e_N, e_0, M0) at the sample instants

    def torque(self, t: float) -> float:
        """``M0(t)`` inside the current sample (the lag solved in closed form)."""
        if self.s.T_i == 0.0:
            return self.d
        return self.d + (self.M_seg - self.d) * math.exp(-(t - self.t_seg) / self.s.T_i)

    def maybe_sample(self, t: float, h: float, q0: float, w0: float, q3: float) -> None:
        """At ``t = k Ts`` (Exudyn's step start within ``h/1000``): the measurement and the command."""
        s = self.s
        k = round(t / s.Ts)
        if k != self.k_next or abs(t - k * s.Ts) > 1e-3 * h:
            return
        tk = k * s.Ts                      # the command at the exact sample instant
        M0 = self.torque(tk)
        phi_ref, w_ref, a_ref = (float(self.profile.phi(tk)), float(self.profile.w(tk)),
                                 float(self.profile.eps(tk)))
        phiN = self.i_03 * q3
        self.log.append((k, phiN - phi_ref, q0 - phi_ref, M0))
        yp = q0 if s.feedback == "motor" else phiN
        e_w = s.Kv * (phi_ref - yp) + s.ff_velocity * w_ref - w0
        c = s.Kp * (e_w + (self.z / s.Tn if s.Tn > 0.0 else 0.0)) + self.jt * a_ref
        self.z += s.Ts * e_w
        self.t_seg, self.M_seg = tk, M0
        self.d, self.pending = self.pending, c
        self.k_next = k + 1


class ExudynServoAxis(ExudynGearTrain):
    """The free physical train with :class:`SampledCascade` on its rotor (RK44 only)."""

    def __init__(self, params: dict):
        super().__init__(**{k: params[k] for k in ("J0", "J1", "J2", "J3", "c01", "c12", "c23",
                                                  "b01", "b12", "b23", "rb1", "rb2")},
                         mesh="generic-ode2")
        self.controller: SampledCascade | None = None
        self._h = None

    def _add_links(self, mbs, mGround, markers, nodes, omit_rotor, rotor_motion):
        super()._add_links(mbs, mGround, markers, nodes, omit_rotor, rotor_motion)
        self._nodes = nodes

    def _add_drive(self, mbs, mGround, markers, prescribed, rotor_motion, static, M0, Mc):
        ctl, h = self.controller, self._h
        super()._add_drive(mbs, mGround, markers, prescribed, rotor_motion, static, ctl.torque, Mc)
        n0, n3 = self._nodes[0], self._nodes[3]
        coord, rate = exu.OutputVariableType.Coordinates, exu.OutputVariableType.Coordinates_t

        def pre(mbs_, t):                  # Exudyn passes the step's end time, the state at its start
            ctl.maybe_sample(t - h, h, float(np.ravel(mbs_.GetNodeOutput(n0, coord))[0]),
                             float(np.ravel(mbs_.GetNodeOutput(n0, rate))[0]),
                             float(np.ravel(mbs_.GetNodeOutput(n3, coord))[0]))
            return True
        mbs.SetPreStepUserFunction(pre)

    def run(self, servo: ServoParams, profile, chain, t_end: float, substeps: int, M_N: float = 0.0):
        """Run ``t_end`` with ``substeps`` RK44 steps per sample; the controller's log as arrays
        ``(t_k, e_N, e_0, M0)`` at ``t_k = k Ts``, ``k = 0..round(t_end / Ts) - 1``."""
        h = servo.Ts / substeps
        self._h = h
        self.controller = ctl = SampledCascade(servo, profile, float(np.sum(chain.J)), float(chain.ratio[-1]))
        with _user_function_runs():
            self.simulate_free(None, float(chain.ratio[-1]) * M_N, t_end, h, solver="RK44")
        log = np.array(ctl.log)
        n = int(round(t_end / servo.Ts))
        if log.shape[0] < n or np.any(log[:n, 0] != np.arange(n)):
            raise RuntimeError(f"Exudyn's pre-step hook missed a sample ({log.shape[0]} of {n} taken)")
        log = log[:n]
        return log[:, 0] * servo.Ts, log[:, 1], log[:, 2], log[:, 3]


def run_exudyn_servo(params: dict, chain, servo: ServoParams, profile, t_end: float, substeps: int,
                     M_N: float = 0.0) -> dict:
    """The servo axis in Exudyn: ``{"t", "e_N", "e_0", "M0"}`` at the sample instants."""
    t, eN, e0, M0 = ExudynServoAxis(params).run(servo, profile, chain, t_end, substeps, M_N)
    return {"t": t, "e_N": eN, "e_0": e0, "M0": M0}
