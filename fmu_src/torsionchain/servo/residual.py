"""The residual vibration of the servo axis after a move, for any position command, exact at the samples.

The sampled closed loop (:func:`torsionchain.servo.model.closed_loop`) is driven by a position
command ``phi_ref(t)`` with its speed and acceleration (the feedforward's), sampled at ``Ts`` in
closed form: the recursion is exact at the sample instants for any command (the controller only
reads the command there).  After the move's end ``T_m`` the command is at rest and what is left in
the error of the actuating element ``e_N = phi_N - phi_ref`` is the closed loop's free response:
its peak ``max |e_N(t)|`` over ``T_m <= t <= T_m + window`` is the **residual vibration**.

:func:`residual_after_move` computes it for one command, :func:`residual_of_commands` for several
(the motion designs of ``torsionchain design``, whose profiles have ``phi``, ``w``, ``eps`` and
``end_time``; this module does not import them).  Only numpy is imported.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..chain import Chain
from ..params import ParameterError, check_positive
from .analysis import transient_response
from .params import ServoParams

__all__ = ["ServoResidual", "residual_after_move", "residual_of_commands"]


@dataclass
class ServoResidual:
    """The residual of one command: ``residual_rad`` = peak ``|e_N|`` after ``end_time_s`` over
    ``window_s``; ``peak_rad`` the peak ``|e_N|`` during the move; ``response`` the whole
    :class:`~torsionchain.servo.analysis.ServoResponse` (at the sample instants)."""

    name: str
    end_time_s: float
    window_s: float
    residual_rad: float
    peak_rad: float
    peak_torque_N_m: float
    response: object

    def as_dict(self) -> dict:
        return {"name": self.name, "end_time_s": self.end_time_s, "window_s": self.window_s,
                "residual_e_N_rad": self.residual_rad, "peak_e_N_during_move_rad": self.peak_rad,
                "peak_torque_N_m": self.peak_torque_N_m}


def residual_after_move(chain: Chain, servo: ServoParams, command, window: float, name: str = "command",
                        M_N: float = 0.0) -> ServoResidual:
    """The sampled closed loop's response to ``command`` from rest, and its residual vibration.

    Parameters
    ----------
    chain, servo
        The axis; ``servo`` must be sampled (``Ts > 0``).
    command
        The position command: ``phi(t)``, ``w(t)``, ``eps(t)`` [rad, rad/s, rad/s^2] on arrays and
        ``end_time`` [s] (at rest after it).
    window : float
        How long after ``end_time`` the residual is looked for [s], > 0.
    M_N : float
        A constant drag on the actuating element [N·m, motor axis].
    """
    if not servo.sampled:
        raise ParameterError("servo.Ts", servo.Ts, "the residual after a move needs the sampled loop (Ts > 0)")
    window = check_positive("window", window)
    T_m = float(command.end_time)
    n = int(np.ceil((T_m + window) / servo.Ts - 1e-9))
    t = np.arange(n + 1) * servo.Ts
    resp = transient_response(chain, servo, command, t, M_N=M_N)
    e = resp["e_N"]
    after = t >= T_m - 1e-9 * servo.Ts
    return ServoResidual(name, T_m, window, float(np.max(np.abs(e[after]))), float(np.max(np.abs(e[~after]))),
                         float(np.max(np.abs(resp["M0"]))), resp)


def residual_of_commands(chain: Chain, servo: ServoParams, commands: dict, window: float) -> list:
    """:func:`residual_after_move` of each ``{name: command}``, in the order given."""
    return [residual_after_move(chain, servo, c, window, name) for name, c in commands.items()]
