"""Input shapers: impulse sequences that cancel a mode's residual vibration (Singer–Seering).

ZV and ZVD (with damping), EI (the extra-insensitive conditions solved exactly with damping),
and products of shapers for several modes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..params import ParameterError, check_nonnegative, check_positive
from ._common import TWO_PI

__all__ = ["Shaper", "zv", "zvd", "ei", "impulse", "vibration_ratio"]


@dataclass(frozen=True, eq=False)
class Shaper:
    """An impulse sequence ``sum_i A_i delta(t - t_i)`` with ``sum A_i = 1``."""

    name: str
    times: np.ndarray
    amplitudes: np.ndarray
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        t = np.asarray(self.times, float)
        a = np.asarray(self.amplitudes, float)
        order = np.argsort(t)
        object.__setattr__(self, "times", t[order] - t[order][0])
        object.__setattr__(self, "amplitudes", a[order])

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def __mul__(self, other: "Shaper") -> "Shaper":
        """Convolution (shapes both modes)."""
        t = (self.times[:, None] + other.times[None, :]).ravel()
        a = (self.amplitudes[:, None] * other.amplitudes[None, :]).ravel()
        return Shaper(f"{self.name}*{other.name}", t, a, {"factors": [self.name, other.name]})

    def vibration(self, k, zeta) -> np.ndarray:
        """Vibration ratio ``V = e^{-zeta k t_N} |sum_i A_i e^{zeta k t_i} e^{j k_d t_i}|`` (Singer–Seering).

        The shaped move's free-vibration amplitude in a mode ``(k, zeta)`` divided by the unshaped one.
        """
        return vibration_ratio(self.times, self.amplitudes, k, zeta)

    def as_dict(self):
        return {"name": self.name, "times_s": self.times, "amplitudes": self.amplitudes,
                "duration_s": self.duration, **self.info}


def vibration_ratio(times, amplitudes, k, zeta) -> np.ndarray:
    """Vibration ratio of the impulses ``(times, amplitudes)`` in modes ``(k, zeta)`` (see :meth:`Shaper.vibration`)."""
    k = np.asarray(k, float)
    zeta = np.asarray(zeta, float)
    s = -zeta * k + 1j * k * np.sqrt(np.maximum(1.0 - zeta**2, 0.0))
    t = np.asarray(times, float)
    tn = t[-1]
    terms = np.asarray(amplitudes, float) * np.exp(np.multiply.outer(s, tn - t))
    return np.abs(terms.sum(axis=-1))


def impulse() -> Shaper:
    """The identity shaper (one unit impulse at 0)."""
    return Shaper("none", [0.0], [1.0])


def _K(zeta):
    return math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta * zeta))


def _check_mode(k, zeta):
    k = check_positive("k", k)
    zeta = check_nonnegative("zeta", zeta)
    if zeta >= 1:
        raise ParameterError("zeta", zeta, "a shaper needs an underdamped mode (zeta < 1)")
    return k, zeta, TWO_PI / (k * math.sqrt(1 - zeta * zeta))


def zv(k: float, zeta: float = 0.0) -> Shaper:
    """Zero-vibration shaper (Singer–Seering): ``A = (1, K)/(1 + K)`` at ``0, T_d/2``, ``K = e^{-zeta pi/sqrt(1-zeta^2)}``."""
    k, zeta, Td = _check_mode(k, zeta)
    K = _K(zeta)
    return Shaper("zv", [0.0, Td / 2], np.array([1.0, K]) / (1 + K), {"k_rad_s": k, "zeta": zeta})


def zvd(k: float, zeta: float = 0.0) -> Shaper:
    """Zero-vibration-and-derivative shaper: ``(1, 2K, K^2)/(1+K)^2`` at ``0, T_d/2, T_d``."""
    k, zeta, Td = _check_mode(k, zeta)
    K = _K(zeta)
    return Shaper("zvd", [0.0, Td / 2, Td], np.array([1.0, 2 * K, K * K]) / (1 + K) ** 2,
                  {"k_rad_s": k, "zeta": zeta})


def ei(k: float, zeta: float = 0.0, vtol: float = 0.05) -> Shaper:
    """Extra-insensitive shaper (Singhose–Seering–Singer), three impulses, solved exactly with damping.

    Conditions: ``sum A = 1``; vibration ratio ``V(k) = vtol`` with ``dV/dk = 0`` at the design
    frequency (the hump); ``V = 0`` at two frequencies on either side.  Without damping this is the
    classical ``((1+V)/4, (1-V)/2, (1+V)/4)`` at ``0, T/2, T``; with damping the 7 equations are
    solved by Newton from the damped (``K``-weighted) form.  The solution's residuals are in ``info``.
    """
    from scipy.optimize import fsolve

    k, zeta, Td = _check_mode(k, zeta)
    V = check_positive("vtol", vtol)
    if V >= 1:
        raise ParameterError("vtol", vtol, "must be < 1")
    K = _K(zeta)
    sq = math.sqrt(1 - zeta * zeta)
    x = math.acos(-(1 - V) / (1 + V))
    # unknowns in units of Td and k: A1, A2, t2, t3, w_lo, w_hi (A3 = 1 - A1 - A2)
    a0 = np.array([(1 + V) / 4, (1 - V) / 2 * K, (1 + V) / 4 * K * K])
    a0 = a0 / a0.sum()
    x0 = np.array([a0[0], a0[1], 0.5, 1.0, x / math.pi, (TWO_PI - x) / math.pi])

    def F(w, A, tt):  # complex residual sum at frequency w (units of k), times in Td units
        s = -zeta * w * k * Td + 1j * w * sq * k * Td  # k Td sq = 2 pi
        return np.sum(A * np.exp(s * (tt[-1] - tt)))

    def dF(w, A, tt):
        ds = -zeta * k * Td + 1j * sq * k * Td
        s = w * ds
        return np.sum(A * ds * (tt[-1] - tt) * np.exp(s * (tt[-1] - tt)))

    def eqs(u):
        A = np.array([u[0], u[1], 1 - u[0] - u[1]])
        tt = np.array([0.0, u[2], u[3]])
        f1 = F(1.0, A, tt)
        r = [abs(f1) - V, (np.conj(f1) * dF(1.0, A, tt)).real]
        for w in (u[4], u[5]):
            f = F(w, A, tt)
            r += [f.real, f.imag]
        return r

    sol, info, ier, msg = fsolve(eqs, x0, full_output=True, xtol=1e-13)
    res = float(np.max(np.abs(eqs(sol))))
    A = np.array([sol[0], sol[1], 1 - sol[0] - sol[1]])
    ok = ier == 1 and res < 1e-9 and np.all(A > 0) and 0 < sol[2] < sol[3]
    if not ok:  # fall back on the K-weighted form (exact at zeta = 0)
        A, tt = a0, np.array([0.0, 0.5, 1.0])
        method = "K-weighted approximation (exact solve failed)"
    else:
        tt = np.array([0.0, sol[2], sol[3]])
        method = "exact EI conditions"
    return Shaper("ei", tt * Td, A, {"k_rad_s": k, "zeta": zeta, "vtol": V, "method": method,
                                      "equation_residual": res, "zero_frequencies_rad_s":
                                      [float(sol[4] * k), float(sol[5] * k)] if ok else None})
