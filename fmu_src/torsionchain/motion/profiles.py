"""Rotor motions ``phi_0(t)`` of the fixed-end system (motor axis, from rest to rest).

:class:`KnotProfile` (piecewise-linear acceleration: trapezoidal speed, S-curve and their
input-shaped versions), :class:`CycloidalProfile` and :class:`ShapedProfile` (any profile
convolved with an impulse sequence).  Each gives ``phi``, ``w``, ``eps`` and the exact modal
integral ``F(p, t) = int_0^t e^{p (t - u)} eps(u) du`` that Duhamel's integral (eq 26) needs.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..linalg import phi1 as _phi1, phi2 as _phi2
from ..params import ParameterError, check_finite, check_positive
from ._common import TWO_PI, _exp_conv

if TYPE_CHECKING:  # pragma: no cover
    from .shapers import Shaper

__all__ = ["Profile", "KnotProfile", "CycloidalProfile", "ShapedProfile",
           "trapezoid_profile", "triangle_profile", "s_curve_profile", "cycloidal_profile"]


# ============================================================================ profiles
class Profile:
    """A rotor motion ``phi_0(t)`` from rest at 0 to rest at ``angle``; ``eps = 0`` after ``end_time``."""

    name: str = "profile"
    kind: str = "profile"
    params: dict

    # subclasses implement eps, w, phi, modal_integral, scalar_motion, breakpoints, end_time, angle
    def __call__(self, t):
        return self.phi(t), self.w(t), self.eps(t)

    def shaped(self, shaper: "Shaper", name: str | None = None) -> "Profile":
        return ShapedProfile(self, shaper, name or f"{self.name}*{shaper.name}")

    def peaks(self, n: int = 20001) -> dict:
        """Peak |speed| and |acceleration| (sampled on a fine grid plus the breakpoints)."""
        t = np.union1d(np.linspace(0.0, self.end_time, n), np.asarray(self.breakpoints(), float))
        return {"peak_speed_rad_s": float(np.max(np.abs(self.w(t)))),
                "peak_acceleration_rad_s2": float(np.max(np.abs(self.eps(t))))}


@dataclass(frozen=True, eq=False)
class KnotProfile(Profile):
    """Piecewise-linear rotor acceleration: ``eps(t) = sum_i dA_i H(t - t_i) + dJ_i (t - t_i)_+``.

    ``times`` are knots (acceleration jumps ``dA`` [rad/s^2] and jerk jumps ``dJ`` [rad/s^3]).
    Trapezoidal speed (``dJ = 0``), S-curves and their input-shaped versions are all of this form.
    The motion must end at rest with ``eps = 0`` after the last knot.
    """

    times: np.ndarray
    dA: np.ndarray
    dJ: np.ndarray
    name: str = "profile"
    kind: str = "knots"
    params: dict = field(default_factory=dict)

    def __post_init__(self):
        t = np.asarray(self.times, float).ravel()
        a = np.broadcast_to(np.asarray(self.dA, float), t.shape).copy()
        j = np.broadcast_to(np.asarray(self.dJ, float), t.shape).copy()
        if t.size == 0 or not np.all(np.isfinite(t)) or np.any(t < 0):
            raise ParameterError("profile.times", t.tolist(), "need finite knot times >= 0")
        order = np.argsort(t, kind="stable")
        t, a, j = t[order], a[order], j[order]
        # merge knots that coincide to rounding (convolutions produce them)
        tol = 1e-12 * max(1.0, float(t[-1]))
        keep_t, keep_a, keep_j = [t[0]], [a[0]], [j[0]]
        for ti, ai, ji in zip(t[1:], a[1:], j[1:]):
            if ti - keep_t[-1] <= tol:
                keep_a[-1] += ai
                keep_j[-1] += ji
            else:
                keep_t.append(ti), keep_a.append(ai), keep_j.append(ji)
        t, a, j = np.array(keep_t), np.array(keep_a), np.array(keep_j)
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "dA", a)
        object.__setattr__(self, "dJ", j)
        # segment coefficients on [t_i, t_{i+1}): eps = e_i + s_i tau, w = W_i + ..., phi = P_i + ...
        n = t.size
        E, S, W, P = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
        ec = sc = wc = pc = 0.0
        tprev = t[0]
        for i in range(n):
            tau = t[i] - tprev
            pc += wc * tau + ec * tau**2 / 2 + sc * tau**3 / 6
            wc += ec * tau + sc * tau**2 / 2
            ec += sc * tau
            ec += a[i]
            sc += j[i]
            E[i], S[i], W[i], P[i] = ec, sc, wc, pc
            tprev = t[i]
        scale_e = max(float(np.max(np.abs(E))), 1e-300)
        scale_w = max(float(np.max(np.abs(W))), scale_e * max(t[-1], 1e-300), 1e-300)
        if abs(E[-1]) > 1e-9 * scale_e or abs(S[-1]) * max(t[-1], 1e-300) > 1e-9 * scale_e:
            raise ParameterError("profile", self.name, f"acceleration does not return to 0 after the last "
                                                       f"knot (eps = {E[-1]:.3g}, jerk = {S[-1]:.3g})")
        if abs(W[-1]) > 1e-9 * scale_w:
            raise ParameterError("profile", self.name, f"the motion does not end at rest (w = {W[-1]:.3g} rad/s)")
        E[-1] = S[-1] = W[-1] = 0.0          # at rest after the last knot (remove the rounding)
        object.__setattr__(self, "_seg", (t, E, S, W, P))

    # ------------------------------------------------------------------ kinematics
    @property
    def end_time(self) -> float:
        return float(self.times[-1])

    @property
    def angle(self) -> float:
        return float(self._seg[4][-1])

    def breakpoints(self) -> np.ndarray:
        return self.times.copy()

    def _eval(self, t, what):
        tk, E, S, W, P = self._seg
        t = np.asarray(t, float)
        idx = np.searchsorted(tk, t, side="right") - 1
        ok = idx >= 0
        i = np.clip(idx, 0, None)
        tau = t - tk[i]
        if what == "eps":
            v = E[i] + S[i] * tau
        elif what == "w":
            v = W[i] + E[i] * tau + S[i] * tau**2 / 2
        else:
            v = P[i] + W[i] * tau + E[i] * tau**2 / 2 + S[i] * tau**3 / 6
        return np.where(ok, v, 0.0)

    def eps(self, t):
        return self._eval(t, "eps")

    def w(self, t):
        return self._eval(t, "w")

    def phi(self, t):
        return self._eval(t, "phi")

    def scalar_motion(self):
        """A fast scalar ``t -> (phi0, w0, eps0)`` (for Exudyn's per-step user functions)."""
        tk, E, S, W, P = (list(map(float, x)) for x in self._seg)

        def f(t):
            i = bisect.bisect_right(tk, t) - 1
            if i < 0:
                return 0.0, 0.0, 0.0
            tau = t - tk[i]
            return (P[i] + W[i] * tau + E[i] * tau * tau / 2 + S[i] * tau**3 / 6,
                    W[i] + E[i] * tau + S[i] * tau * tau / 2, E[i] + S[i] * tau)

        return f

    # ------------------------------------------------------------------ Duhamel
    def modal_integral(self, p, t) -> np.ndarray:
        """``F(p, t) = int_0^t e^{p (t - u)} eps(u) du``, shape ``(len(t), len(p))`` (exact)."""
        p = np.atleast_1d(np.asarray(p, complex))
        t = np.atleast_1d(np.asarray(t, float))
        out = np.zeros((t.size, p.size), complex)
        ka, kj = self.dA != 0, self.dJ != 0
        for lo in range(0, t.size, 4096):
            tt = t[lo:lo + 4096]
            if ka.any():
                tau = np.maximum(tt[:, None] - self.times[None, ka], 0.0)[:, :, None]   # (nt, knots, 1)
                out[lo:lo + 4096] += (self.dA[None, ka, None] * tau * _phi1(p[None, None, :] * tau)).sum(axis=1)
            if kj.any():
                tau = np.maximum(tt[:, None] - self.times[None, kj], 0.0)[:, :, None]
                out[lo:lo + 4096] += (self.dJ[None, kj, None] * tau**2 * _phi2(p[None, None, :] * tau)).sum(axis=1)
        return out

    def shaped(self, shaper: "Shaper", name: str | None = None) -> "KnotProfile":
        """Convolution with an impulse sequence (input shaping): again a knot profile."""
        tt = (self.times[None, :] + shaper.times[:, None]).ravel()
        aa = (shaper.amplitudes[:, None] * self.dA[None, :]).ravel()
        jj = (shaper.amplitudes[:, None] * self.dJ[None, :]).ravel()
        prm = dict(self.params)
        prm.update({"shaper": shaper.name, "shaper_times_s": shaper.times.tolist(),
                    "shaper_amplitudes": shaper.amplitudes.tolist()})
        return KnotProfile(tt, aa, jj, name or f"{self.name}*{shaper.name}", "shaped", prm)

    def piecewise_constant(self):
        """The core's :class:`~torsionchain.profiles.PiecewiseConstantAcceleration` (no jerk knots only)."""
        from ..profiles import PiecewiseConstantAcceleration

        if np.any(self.dJ != 0):
            raise ValueError(f"{self.name}: has jerk knots, not piecewise constant")
        return PiecewiseConstantAcceleration(self.times.copy(), np.cumsum(self.dA))


@dataclass(frozen=True, eq=False)
class CycloidalProfile(Profile):
    """Cycloidal motion: ``eps = (2 pi L / T^2) sin(2 pi t / T)`` on ``[0, T]``."""

    L: float
    T: float
    name: str = "cycloidal"
    kind: str = "cycloidal"
    params: dict = field(default_factory=dict)

    @property
    def end_time(self) -> float:
        return float(self.T)

    @property
    def angle(self) -> float:
        return float(self.L)

    @property
    def _A(self):
        return TWO_PI * self.L / self.T**2

    @property
    def _om(self):
        return TWO_PI / self.T

    def breakpoints(self):
        return np.array([0.0, self.T])

    def eps(self, t):
        t = np.asarray(t, float)
        return np.where((t >= 0) & (t < self.T), self._A * np.sin(self._om * t), 0.0)

    def w(self, t):
        t = np.clip(np.asarray(t, float), 0.0, self.T)
        return self.L / self.T * (1.0 - np.cos(self._om * t))

    def phi(self, t):
        t = np.clip(np.asarray(t, float), 0.0, self.T)
        return self.L * (t / self.T - np.sin(self._om * t) / TWO_PI)

    def scalar_motion(self):
        L, T, A, om = float(self.L), float(self.T), float(self._A), float(self._om)

        def f(t):
            if t <= 0.0:
                return 0.0, 0.0, 0.0
            if t >= T:
                return L, 0.0, 0.0
            return L * (t / T - math.sin(om * t) / TWO_PI), L / T * (1 - math.cos(om * t)), A * math.sin(om * t)

        return f

    def modal_integral(self, p, t) -> np.ndarray:
        p = np.atleast_1d(np.asarray(p, complex))[None, :]
        t = np.atleast_1d(np.asarray(t, float))[:, None]
        tc = np.clip(t, 0.0, self.T)
        om = self._om
        # sin(om u) = (e^{j om u} - e^{-j om u}) / 2j
        I = (_exp_conv(p, 1j * om, tc) - _exp_conv(p, -1j * om, tc)) / 2j
        after = np.exp(p * np.maximum(t - self.T, 0.0))
        return self._A * I * after


@dataclass(frozen=True, eq=False)
class ShapedProfile(Profile):
    """Any profile convolved with an impulse sequence (used for non-knot profiles)."""

    base: Profile
    shaper: "Shaper"
    name: str = "shaped"
    kind: str = "shaped"
    params: dict = field(default_factory=dict)

    @property
    def end_time(self):
        return self.base.end_time + self.shaper.duration

    @property
    def angle(self):
        return self.base.angle

    def breakpoints(self):
        return np.unique((self.base.breakpoints()[None, :] + self.shaper.times[:, None]).ravel())

    def _sum(self, f, t):
        t = np.asarray(t, float)
        return sum(a * f(t - ti) for a, ti in zip(self.shaper.amplitudes, self.shaper.times))

    def eps(self, t):
        return self._sum(self.base.eps, t)

    def w(self, t):
        return self._sum(self.base.w, t)

    def phi(self, t):
        return self._sum(self.base.phi, t)

    def scalar_motion(self):
        f = self.base.scalar_motion()
        pairs = list(zip(map(float, self.shaper.amplitudes), map(float, self.shaper.times)))

        def g(t):
            x = y = z = 0.0
            for a, ti in pairs:
                u, v, w = f(t - ti)
                x, y, z = x + a * u, y + a * v, z + a * w
            return x, y, z

        return g

    def modal_integral(self, p, t):
        t = np.atleast_1d(np.asarray(t, float))
        out = 0
        for a, ti in zip(self.shaper.amplitudes, self.shaper.times):
            tt = t - ti
            val = self.base.modal_integral(p, np.maximum(tt, 0.0))
            out = out + a * np.where((tt >= 0)[:, None], val, 0.0)
        return out


# ----------------------------------------------------------------------------- constructors
def _check_move(angle, vmax, amax):
    return (check_positive("angle", angle), check_positive("vmax", vmax), check_positive("amax", amax))


def triangle_profile(eps0: float, tp: float, name: str = "pulse-pair") -> KnotProfile:
    """The paper's run-up and braking: ``+eps0`` on ``[0, tp)``, ``-eps0`` on ``[tp, 2 tp)``."""
    eps0, tp = check_finite("eps0", eps0), check_positive("tp", tp)
    return KnotProfile([0.0, tp, 2 * tp], [eps0, -2 * eps0, eps0], 0.0, name, "trapezoid",
                       {"acceleration_time_s": tp, "cruise_time_s": 0.0, "acceleration_rad_s2": eps0})


def trapezoid_profile(angle: float, vmax: float, amax: float, ta: float | None = None,
                      name: str = "trapezoid") -> KnotProfile:
    """Trapezoidal speed for a move of ``angle`` under ``vmax``, ``amax``.

    ``ta=None``: time-optimal (``ta = vmax/amax``, triangular if the angle is too short).  A given
    ``ta`` (at least the time-optimal one) lowers the acceleration to ``v/ta`` with the cruise speed
    ``v = min(vmax, angle/ta)``.
    """
    angle, vmax, amax = _check_move(angle, vmax, amax)
    ta_min = vmax / amax if angle >= vmax * vmax / amax else math.sqrt(angle / amax)
    if ta is None:
        ta = ta_min
    else:
        ta = check_positive("ta", ta)
        if ta < ta_min * (1 - 1e-12):
            raise ParameterError("ta", ta, f"below the time-optimal acceleration time {ta_min:.6g} s")
    v = min(vmax, angle / ta)
    a = v / ta
    tc = max(angle / v - ta, 0.0)
    prof = KnotProfile([0.0, ta, ta + tc, 2 * ta + tc], [a, -a, -a, a], 0.0, name, "trapezoid",
                       {"acceleration_time_s": ta, "cruise_time_s": tc, "acceleration_rad_s2": a,
                        "cruise_speed_rad_s": v})
    return prof


def s_curve_profile(base: KnotProfile, jerk_time: float, name: str = "s-curve") -> KnotProfile:
    """Jerk-limited version of a piecewise-constant profile: every acceleration step becomes a ramp of
    duration ``jerk_time`` (the profile convolved with a box of that width; same angle, same
    peak speed, move longer by ``jerk_time``)."""
    Tj = check_positive("jerk_time", jerk_time)
    if np.any(base.dJ != 0):
        raise ParameterError("base", base.name, "must be piecewise constant")
    tt = np.concatenate([base.times, base.times + Tj])
    jj = np.concatenate([base.dA / Tj, -base.dA / Tj])
    prm = dict(base.params)
    peak_a = float(np.max(np.abs(np.cumsum(base.dA))))
    prm.update({"jerk_time_s": Tj, "jerk_rad_s3": peak_a / Tj})
    return KnotProfile(tt, 0.0, jj, name, "s-curve", prm)


def cycloidal_profile(angle: float, vmax: float, amax: float, T: float | None = None,
                      name: str = "cycloidal") -> CycloidalProfile:
    """Cycloidal move; ``T=None``: the shortest under ``amax`` (``2 pi L / T^2``) and ``vmax`` (``2 L / T``)."""
    angle, vmax, amax = _check_move(angle, vmax, amax)
    T_min = max(math.sqrt(TWO_PI * angle / amax), 2 * angle / vmax)
    T = T_min if T is None else check_positive("T", T)
    if T < T_min * (1 - 1e-12):
        raise ParameterError("T", T, f"below the shortest cycloidal time {T_min:.6g} s for these limits")
    return CycloidalProfile(angle, T, name, "cycloidal", {"duration_s": T})
