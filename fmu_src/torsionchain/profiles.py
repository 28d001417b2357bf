"""Prescribed rotor motions ``phi_0(t)`` for the fixed-end system.

:class:`PiecewiseConstantAcceleration` is the paper's run-up and braking
(section 4): ``eps(t) = eps0 eta(t) - 2 eps0 eta(t - tp) + eps0 eta(t - tT)``,
with its speed and angle integrated exactly.  Only numpy is imported.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PiecewiseConstantAcceleration", "trapezoid"]


@dataclass(frozen=True)
class PiecewiseConstantAcceleration:
    """Rotor acceleration ``levels[i]`` [rad/s²] from ``times[i]`` [s] on (0 before ``times[0]``)."""

    times: np.ndarray
    levels: np.ndarray
    phi_start: float = 0.0
    w_start: float = 0.0

    def __post_init__(self):
        t = np.asarray(self.times, float)
        lv = np.asarray(self.levels, float)
        if t.shape != lv.shape or t.ndim != 1 or t.size == 0:
            raise ValueError("times and levels must be 1-D arrays of the same length")
        if np.any(np.diff(t) <= 0):
            raise ValueError(f"times = {t.tolist()}: must be strictly increasing")
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "levels", lv)

    @property
    def jumps(self) -> np.ndarray:
        """Step heights ``Delta eps_i`` at ``times[i]``."""
        return np.diff(np.concatenate([[0.0], self.levels]))

    def eps(self, t) -> np.ndarray:
        """Acceleration; right-continuous at the switching times."""
        t = np.asarray(t, float)
        idx = np.searchsorted(self.times, t, side="right") - 1
        return np.where(idx >= 0, self.levels[np.clip(idx, 0, None)], 0.0)

    def w(self, t) -> np.ndarray:
        """Speed ``phi_0'`` [rad/s]."""
        t = np.asarray(t, float)
        out = np.full(t.shape, self.w_start, float)
        for ti, dj in zip(self.times, self.jumps):
            out = out + dj * np.maximum(t - ti, 0.0)
        return out

    def phi(self, t) -> np.ndarray:
        """Angle ``phi_0`` [rad]."""
        t = np.asarray(t, float)
        out = self.phi_start + self.w_start * t
        for ti, dj in zip(self.times, self.jumps):
            out = out + 0.5 * dj * np.maximum(t - ti, 0.0) ** 2
        return out

    def __call__(self, t):
        """``(phi0, w0, eps0)`` at ``t``."""
        return self.phi(t), self.w(t), self.eps(t)


def trapezoid(eps0: float = 10.0, tp: float = 3.0, tT: float | None = None) -> PiecewiseConstantAcceleration:
    """The paper's run-up (``0..tp``) and braking (``tp..tT``) at ``±eps0`` (section 4).

    Parameters
    ----------
    eps0 : float
        The rotor's acceleration [rad/s^2] during the run-up (minus it while braking).
    tp : float
        The end of the run-up [s].
    tT : float, optional
        The end of the braking [s]; default ``2 tp`` (the rotor then comes to rest).

    Returns
    -------
    PiecewiseConstantAcceleration
        The levels ``eps0, -eps0, 0`` from ``0, tp, tT``.

    Raises
    ------
    ValueError
        Unless ``0 < tp < tT``.

    Examples
    --------
    >>> import torsionchain as tc
    >>> move = tc.trapezoid(eps0=10.0, tp=3.0)
    >>> float(move.w(3.0)), float(move.phi(6.0)), float(move.w(6.0))   # rad/s, rad, rad/s
    (30.0, 90.0, 0.0)
    """
    tT = 2.0 * tp if tT is None else tT
    return PiecewiseConstantAcceleration(np.array([0.0, tp, tT]), np.array([eps0, -eps0, 0.0]))
