"""Runtime model of the ``ServoDrive`` FMU: the sampled cascade controller of ``docs/servo.md`` (numpy only).

The controller of :mod:`torsionchain.servo` on its own, to be coupled with the chain
(``GearTrainTorque``): inputs the position command ``phi_ref``, ``w_ref``, ``a_ref`` and the
feedback ``phi0``, ``w0`` (motor encoder) and ``phiN`` (the actuating element on the motor axis);
output the rotor torque ``M0``.  Sampled inside at ``Ts`` whatever the communication step: at each
sample instant ``t_k = k Ts`` inside ``[t, t + h)`` it reads the inputs (held over the step) and
computes

``e_w = Kv (phi_ref - y_p) + ff_velocity w_ref - w0``,
``c_k = Kp (e_w + z / Tn) + ff_acceleration J_tot a_ref``, ``z <- z + Ts e_w``

(``y_p = phi0`` for ``feedback = 0``, ``phiN`` for ``1``); ``c_k`` becomes the held command
``M_cmd`` at ``t_{k+1}`` (one sample of computation delay, zero-order hold) and the current lag
``T_i M0' + M0 = M_cmd`` is solved in closed form, ``M0(t) = M_cmd + (M0(t_0) - M_cmd) e^{-(t - t_0)/T_i}``
(``T_i = 0``: ``M0 = M_cmd``).  The controller is exact for any communication step whose points
include the sample instants (the inputs are then read at ``t_k``); with ``T_i = 0`` the torque is
constant over each sample, so a chain stepped exactly with it held at ``h = Ts`` is the exact
sampled closed loop of :func:`torsionchain.servo.model.closed_loop`.

State ``x = (z, c_pending, M_cmd, M0, k_switch, k_comp)``: the next sample whose switch and whose
computation are due.  The outputs depend on the state only (the delay):
no direct feedthrough.  Registered as ``ServoDrive`` in :data:`torsionchain.fmu.description.MODELS`
(built by :func:`torsionchain.fmu.build.build` like every pythonfmu FMU).
"""
from __future__ import annotations

import math

import numpy as np

from ..params import ParameterError, check_finite
from .lifecycle import ModelBase, StateError
from .variables import TINY, Var

__all__ = ["ServoDriveModel", "ServoStateError", "servo_dependencies"]

#: sample instants within this fraction of Ts of a communication point are taken at that point
_ON_GRID = 1e-9

SERVO_INPUTS = (
    Var("phi_ref", "input", "rad", "Angle", "Position command (motor axis), held over each step", 0.0),
    Var("w_ref", "input", "rad/s", "AngularVelocity", "Speed command, for the velocity feedforward", 0.0),
    Var("a_ref", "input", "rad/s2", "AngularAcceleration", "Acceleration command, for the torque feedforward",
        0.0),
    Var("phi0", "input", "rad", "Angle", "Measured motor (rotor) angle phi_0, motor axis", 0.0),
    Var("w0", "input", "rad/s", "AngularVelocity", "Measured motor speed phi_0' (the speed loop's feedback)", 0.0),
    Var("phiN", "input", "rad", "Angle", "Measured angle of the actuating element on the motor axis phi_N "
        "(the position feedback when feedback = 1)", 0.0),
)
SERVO_OUTPUTS = (
    Var("M0", "output", "N.m", "Torque", "Rotor torque from the current loop (positive along positive phi_0)"),
    Var("M_cmd", "output", "N.m", "Torque", "Torque command held over the current sample (the current loop's "
        "input, computed one sample earlier)"),
)
_SP = dict(Kv=50.0, Kp=600.0, Tn=0.02, T_i=2e-4, Ts=1.25e-4)
SERVO_PARAMETERS = (
    Var("Kv", "parameter", "1/s", None, "Position loop gain (w_cmd = Kv (phi_ref - y_p)); >= 0",
        _SP["Kv"], 0.0),
    Var("Kp", "parameter", "N.m.s/rad", None, "Speed loop gain; > 0", _SP["Kp"], TINY),
    Var("Tn", "parameter", "s", "Time", "Speed integrator time (0: P speed controller); >= 0", _SP["Tn"], 0.0),
    Var("ff_velocity", "parameter", "1", None, "Velocity feedforward (1: the full command speed); >= 0",
        0.0, 0.0),
    Var("ff_acceleration", "parameter", "1", None, "Torque feedforward as a fraction of J_tot a_ref; >= 0",
        0.0, 0.0),
    Var("J_tot", "parameter", "kg.m2", "MomentOfInertia", "Whole inertia on the motor axis (the torque "
        "feedforward's); >= 0", 0.0, 0.0),
    Var("T_i", "parameter", "s", "Time", "Current loop lag T_i M0' + M0 = M_cmd (0: ideal); >= 0", _SP["T_i"], 0.0),
    Var("Ts", "parameter", "s", "Time", "Controller sample time; > 0", _SP["Ts"], TINY),
    Var("feedback", "parameter", None, None, "Position feedback: 0 = motor angle phi0 (semi-closed loop), "
        "1 = load angle phiN (full closed loop)", 0.0, 0.0, 1.0, type="Integer"),
)


class ServoStateError(StateError):
    """A serialized or restored state that is not a ServoDrive's."""


class ServoDriveModel(ModelBase):
    """The sampled cascade controller (module docstring) behind the FMI lifecycle of :class:`ModelBase`."""

    kind = "ServoDrive"
    N_STATE = 6
    INPUTS = SERVO_INPUTS
    OUTPUTS = SERVO_OUTPUTS
    STATE_FORMAT = "torsionchain-servo-drive-state"
    MAGIC = b"TCSRVST1"
    STATE_ERROR = ServoStateError

    def __init__(self):
        super().__init__()
        self._p = None

    @classmethod
    def parameters(cls) -> tuple:
        return SERVO_PARAMETERS

    @classmethod
    def _assemble(cls, values):
        p = {}
        for v in SERVO_PARAMETERS:
            x = check_finite(v.name, values[v.name])
            if v.min is not None and x < v.min:
                raise ParameterError(v.name, x, f"must be >= {v.min:g}" if v.min == 0 else "must be > 0")
            p[v.name] = x
        if p["feedback"] not in (0.0, 1.0):
            raise ParameterError("feedback", p["feedback"], "must be 0 (motor) or 1 (load)")
        return p, np.zeros(cls.N_STATE)

    def _attach(self, built, s=None) -> None:
        self._p = built

    def _live(self):
        return self._p

    def _lag(self, M0: float, M_cmd: float, dt: float) -> float:
        Ti = self._p["T_i"]
        if Ti == 0.0:
            return M_cmd
        return M_cmd + (M0 - M_cmd) * math.exp(-dt / Ti)

    def _advance(self, t: float, h: float):
        """The samples in ``[t, t + h]``: at each ``t_k`` first the switch ``M_cmd <- c_{k-1}`` (needs no
        input, so it is made at a step's end that lands on ``t_k``: the torque output there is the one
        acting from ``t_k`` on), then the computation of ``c_k`` from the inputs (only inside ``[t, t + h)``)."""
        p, v = self._p, self.values
        Ts = p["Ts"]
        z, pending, M_cmd, M0, k_switch, k_comp = (float(a) for a in self.x)
        t0, end, tol = self.start_time, t + h, _ON_GRID * Ts
        now = t
        while True:
            ts, tc = t0 + k_switch * Ts, t0 + k_comp * Ts
            if k_switch <= k_comp and ts <= end + tol:       # the switch of sample k_switch
                M0 = self._lag(M0, M_cmd, max(ts - now, 0.0))
                now = max(ts, now)
                M_cmd = pending
                k_switch += 1.0
            elif k_comp < k_switch and tc < end - tol:       # the computation of sample k_comp
                yp = v["phi0"] if p["feedback"] == 0.0 else v["phiN"]
                e_w = p["Kv"] * (v["phi_ref"] - yp) + p["ff_velocity"] * v["w_ref"] - v["w0"]
                pending = (p["Kp"] * (e_w + (z / p["Tn"] if p["Tn"] > 0.0 else 0.0))
                           + p["ff_acceleration"] * p["J_tot"] * v["a_ref"])
                z += Ts * e_w
                k_comp += 1.0
            else:
                break
        M0 = self._lag(M0, M_cmd, max(end - now, 0.0))
        return np.array([z, pending, M_cmd, M0, k_switch, k_comp])

    def _output_values(self, source, x) -> dict:
        return {"M0": float(x[3]), "M_cmd": float(x[2])}

    def summary(self) -> str:
        if self._p is None:
            return "ServoDrive: not initialized"
        return "ServoDrive: " + ", ".join(f"{k} = {v!r}" for k, v in self._p.items()) + "; sampled at Ts inside"


def servo_dependencies(model_cls):
    """``(step, initial)``: the outputs are states (one sample of delay): no input in step mode; their
    initial values (zero) depend on nothing."""
    names = [v.name for v in model_cls.OUTPUTS]
    return {n: [] for n in names}, {n: [] for n in names}

