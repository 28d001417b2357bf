"""Motion design that leaves no residual vibration (issue 8; beyond the paper's section 4).

The paper ends (section 4) with: dynamic errors after positioning fall only with a stiffer
transmission (heavier masses) or a longer transient (a slower machine).  This module designs
the rotor motion ``phi_0(t)`` of the fixed-end system instead: for a given chain and move
(angle, speed and acceleration limits on the motor axis) it computes profiles that arrive
quickly and leave almost no free vibration behind.

Residual vibration
------------------
After the move ends at ``t_e`` (``eps = 0`` from then on, rotor at rest at the target) every
mode ``m`` vibrates freely, ``z_m(t_e + tau) = e^{-n_m tau} (a cos k_dm tau + b sin k_dm tau)``
with ``a = z_m(t_e)``, ``b = (z_m'(t_e) + n_m z_m(t_e)) / k_dm`` (``k_dm = sqrt(k_m^2 - n_m^2)``),
so its amplitude is ``A_m = sqrt(a^2 + b^2)``; in ``theta_s`` it is ``|h_ms| A_m``.  The
residual of ``theta_s`` is ``sum_m |h_ms| A_m`` (the bound the free vibration approaches
within one beat; ``rss`` is also given).  :func:`residual_from_state` computes it from any
state; with coupled (non-proportional) damping it uses the complex modes.

In closed form (Duhamel, eq 26): ``|h_ms| A_m = |rho_s^(m)| k_m^2 / k_dm |F_m|`` with
``F_m = int_0^te e^{s_m (te - t)} eps(t) dt`` and ``s_m = -n_m + j k_dm``
(:func:`residual_closed_form`).  For a piecewise-constant acceleration with jumps ``D_i`` at
``t_i``: ``|rho_s^(m)| |sum_i D_i e^{s_m (te - t_i)}| / sqrt(1 - zeta_m^2)``.  The paper's
run-up and braking (a rectangular pulse pair, ``tT = 2 tp``) gives

``A = |rho| eps0 (1 - 2 e^{-n tp} cos(k_d tp) + e^{-2 n tp}) / sqrt(1 - zeta^2)``

(:func:`pulse_pair_residual`): zeros at ``k tp = 2 pi n`` without damping; with damping no
zeros, minima at ``k_d tp = 2 pi n - atan(n/k_d) + asin(zeta e^{-n tp})`` (earlier than
``2 pi n / k_d``) of depth ``~ (1 - e^{-n tp})^2`` (:func:`pulse_pair_minima`).

Profiles (all on the motor axis, all ending at rest): :class:`KnotProfile` (piecewise-linear
acceleration: trapezoidal speed, S-curve, input-shaped versions) and :class:`CycloidalProfile`.
Input shapers (:class:`Shaper`): ZV, ZVD (Singer–Seering, with damping), EI (the EI conditions
solved exactly with damping), products for several modes.

:func:`design` ranks the candidates; :func:`verify_with_backends` checks a profile on the
fixed-end FMU and on the Exudyn model; :func:`register` adds the ``design`` CLI command.
"""
from __future__ import annotations

import bisect
import math
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .chain import Chain
from .linalg import phi1 as _phi1, phi2 as _phi2
from .modal import ModalModel, modal_analysis
from .params import Damping, GearTrain, ParameterError, check_finite, check_nonnegative, check_positive

__all__ = [
    "Profile", "KnotProfile", "CycloidalProfile", "ShapedProfile",
    "trapezoid_profile", "triangle_profile", "s_curve_profile", "cycloidal_profile",
    "Shaper", "zv", "zvd", "ei", "impulse", "vibration_ratio",
    "Residual", "residual_from_state", "residual", "residual_closed_form", "residual_piecewise_constant",
    "pulse_pair_residual", "pulse_pair_minima", "theta_response", "with_frequency_scale",
    "damped_chain", "Candidate", "DesignResult", "design", "physical_params", "fit_free_vibration",
    "verify_with_backends", "plot_design", "design_dict", "register", "cmd_design",
]

TWO_PI = 2.0 * math.pi


# ============================================================================ small helpers
def _exp_conv(p, q, t):
    """``int_0^t e^{p (t - u)} e^{q u} du`` for ``t >= 0`` (broadcast), without overflow or cancellation."""
    p, q, t = np.broadcast_arrays(np.asarray(p, complex), np.asarray(q, complex), np.asarray(t, float))
    d = (q - p) * t
    out = np.empty(d.shape, complex)
    small = np.abs(d) < 1.0
    out[small] = np.exp(p[small] * t[small]) * t[small] * _phi1(d[small])
    big = ~small
    out[big] = (np.exp(q[big] * t[big]) - np.exp(p[big] * t[big])) / (q[big] - p[big])
    return out


def _first_mode_damping(modal: ModalModel):
    """``(k1, zeta1, kd1, n1)`` of the lowest mode."""
    k = float(modal.k[0])
    zeta = float(modal.zeta[0]) if modal.decoupled else float(-_group_poles(modal)[0].real / k)
    zeta = max(zeta, 0.0)
    kd = k * math.sqrt(max(1.0 - zeta * zeta, 0.0))
    return k, zeta, kd, zeta * k


def _group_poles(modal: ModalModel) -> np.ndarray:
    """One pole per mode with Im >= 0, ascending |p| (from the exact damped poles)."""
    p = modal.poles
    p = p[p.imag >= -1e-12 * np.abs(p)]
    return p[np.argsort(np.abs(p))][: modal.n_modes]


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
        from .profiles import PiecewiseConstantAcceleration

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


# ============================================================================ shapers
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
    k = np.asarray(k, float)
    zeta = np.asarray(zeta, float)
    s = -zeta * k + 1j * k * np.sqrt(np.maximum(1.0 - zeta**2, 0.0))
    t = np.asarray(times, float)
    tn = t[-1]
    terms = np.asarray(amplitudes, float) * np.exp(np.multiply.outer(s, tn - t))
    return np.abs(terms.sum(axis=-1))


def impulse() -> Shaper:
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


# ============================================================================ residual
@dataclass
class Residual:
    """Free-vibration amplitude after the move (see module docstring).

    ``per_mode[s, m]``: amplitude of mode ``m`` in ``theta_s`` at ``time`` [rad];
    ``amplitude[s] = sum_m per_mode[s, m]``; ``rss[s]`` the root-sum-square; ``modal[m]`` the
    principal-coordinate amplitude ``A_m`` (paper normalization ``h_m1 = 1``; NaN for complex modes).
    """

    time: float
    amplitude: np.ndarray
    rss: np.ndarray
    per_mode: np.ndarray
    modal: np.ndarray
    method: str

    def as_dict(self):
        return {"time_s": self.time, "amplitude_rad": self.amplitude, "rss_rad": self.rss,
                "per_mode_rad": self.per_mode, "method": self.method}


def residual_from_state(system, theta, theta_dot, modal: ModalModel | None = None, time: float = 0.0) -> Residual:
    """Free-vibration amplitudes of a fixed-end system released from ``(theta, theta_dot)`` with no input."""
    modal = modal_analysis(system) if modal is None else modal
    th = np.asarray(theta, float)
    thd = np.asarray(theta_dot, float)
    n = system.n_dof
    if modal.decoupled and np.all(modal.gamma > 0):
        Md = np.diag(system.M)
        H = modal.H
        z = (H.T @ (Md * th)) / modal.alpha
        zd = (H.T @ (Md * thd)) / modal.alpha
        nm = modal.decay
        k = modal.k
        A = np.empty(k.size)
        for m in range(k.size):
            if nm[m] < k[m] * (1 - 1e-9):
                kd = math.sqrt(k[m] ** 2 - nm[m] ** 2)
                A[m] = math.hypot(z[m], (zd[m] + nm[m] * z[m]) / kd)
            else:  # overdamped: two real exponentials, bound |c1| + |c2|
                r = math.sqrt(max(nm[m] ** 2 - k[m] ** 2, 0.0)) + 1e-9 * k[m]
                r1, r2 = -nm[m] + r, -nm[m] - r
                c1 = (zd[m] - r2 * z[m]) / (r1 - r2)
                A[m] = abs(c1) + abs(z[m] - c1)
        per = np.abs(H) * A[None, :]
        modal_amp, method = A, "modal"
    else:
        Am, _ = system.state_space()
        lam, Vec = np.linalg.eig(Am)
        c = np.linalg.solve(Vec, np.concatenate([th, thd]).astype(complex))
        contrib = Vec[:n, :] * c[None, :]                       # (dof, poles)
        order = np.argsort(np.abs(lam))
        per = np.zeros((n, modal.n_modes))
        used = np.zeros(lam.size, bool)
        g = 0
        for j in order:
            if used[j]:
                continue
            used[j] = True
            if abs(lam[j].imag) > 1e-12 * abs(lam[j]):
                jj = [i for i in order if not used[i] and abs(lam[i] - np.conj(lam[j])) <= 1e-8 * abs(lam[j])]
                if jj:
                    used[jj[0]] = True
                per[:, min(g, modal.n_modes - 1)] += 2 * np.abs(contrib[:, j]) if jj else np.abs(contrib[:, j])
                g += 1
            else:  # real poles of an overdamped mode: pair the next real one into the same mode
                per[:, min(g, modal.n_modes - 1)] += np.abs(contrib[:, j].real)
                jj = [i for i in order if not used[i] and abs(lam[i].imag) <= 1e-12 * abs(lam[i])]
                if jj:
                    used[jj[0]] = True
                    per[:, min(g, modal.n_modes - 1)] += np.abs(contrib[:, jj[0]].real)
                g += 1
        modal_amp, method = np.full(modal.n_modes, np.nan), "complex-modes"
    return Residual(float(time), per.sum(axis=1), np.sqrt((per**2).sum(axis=1)), per, modal_amp, method)


def end_state(system, profile: Profile, pf=None):
    """``(theta, theta_dot)`` at the end of the move (exact, first-order modal form of the core)."""
    from .response import pole_form

    pf = pole_form(system) if pf is None else pf
    q = pf.b[:, 0] * profile.modal_integral(pf.p, [profile.end_time])[0]
    return (pf.Cx @ q).real, (pf.Cv @ q).real


def residual(system, profile: Profile, modal: ModalModel | None = None, pf=None) -> Residual:
    """Residual vibration after ``profile`` (exact: Duhamel's integral in closed form, then
    :func:`residual_from_state`)."""
    modal = modal_analysis(system) if modal is None else modal
    th, thd = end_state(system, profile, pf)
    return residual_from_state(system, th, thd, modal, profile.end_time)


def residual_closed_form(modal: ModalModel, profile: Profile) -> np.ndarray:
    """``per_mode[s, m] = |rho_s^(m)| k_m^2 / k_dm |F_m|``, ``F_m = int_0^te e^{s_m (te-t)} eps dt``
    (eq 26's free part; decoupled, underdamped modes)."""
    if not modal.decoupled:
        raise ValueError("residual_closed_form needs damping that decouples the modes (eq 18)")
    n, k = modal.decay, modal.k
    kd = np.sqrt(k**2 - n**2)
    s = -n + 1j * kd
    F = profile.modal_integral(s, [profile.end_time])[0]
    return np.abs(modal.rho) * (k**2 / kd * np.abs(F))[None, :]


def residual_piecewise_constant(modal: ModalModel, times, jumps, t_end=None) -> np.ndarray:
    """``per_mode[s, m] = |rho_s^(m)| |sum_i D_i e^{s_m (te - t_i)}| / sqrt(1 - zeta_m^2)`` for a
    piecewise-constant acceleration (jumps ``D_i`` at ``t_i``, ``sum D_i = 0``)."""
    times = np.asarray(times, float)
    jumps = np.asarray(jumps, float)
    te = times[-1] if t_end is None else float(t_end)
    n, k = modal.decay, modal.k
    kd = np.sqrt(k**2 - n**2)
    s = -n + 1j * kd
    S = np.abs(np.sum(jumps[:, None] * np.exp(np.outer(te - times, s)), axis=0))
    return np.abs(modal.rho) * (S * k / kd)[None, :]


def pulse_pair_residual(k, n, tp, eps0: float = 1.0, rho: float = 1.0):
    """Residual of the paper's run-up and braking (pulse pair, ``tT = 2 tp``) in one mode:
    ``|rho| eps0 (1 - 2 e^{-n tp} cos(k_d tp) + e^{-2 n tp}) / sqrt(1 - zeta^2)``."""
    tp = np.asarray(tp, float)
    kd = math.sqrt(k * k - n * n)
    return abs(rho) * abs(eps0) * (1 - 2 * np.exp(-n * tp) * np.cos(kd * tp) + np.exp(-2 * n * tp)) * k / kd


def pulse_pair_minima(k: float, n: float, count: int = 5, start: int = 1) -> np.ndarray:
    """Run-up times ``tp`` of the residual minima of :func:`pulse_pair_residual` (``m = start..``).

    Undamped: ``tp = 2 pi m / k`` (zeros).  Damped: the root of
    ``k_d tp = 2 pi m - atan(n/k_d) + asin(zeta e^{-n tp})`` (fixed point, contracting since
    ``n zeta / k_d << 1``), i.e. slightly before ``2 pi m / k_d``.
    """
    kd = math.sqrt(k * k - n * n)
    zeta = n / k
    out = []
    for m in range(start, start + count):
        tp = TWO_PI * m / kd
        for _ in range(100):
            new = (TWO_PI * m - math.atan2(n, kd) + math.asin(zeta * math.exp(-n * tp))) / kd
            if abs(new - tp) <= 1e-16 * max(tp, 1.0):
                tp = new
                break
            tp = new
        out.append(tp)
    return np.array(out)


def theta_response(system, profile: Profile, t, pf=None) -> np.ndarray:
    """``theta(t)`` of the fixed-end system under ``profile`` (exact closed form), shape ``(len(t), dof)``."""
    from .response import pole_form

    pf = pole_form(system) if pf is None else pf
    q = profile.modal_integral(pf.p, t) * pf.b[:, 0][None, :]
    return (q @ pf.Cx.T).real


# ============================================================================ chains
def damped_chain(chain: Chain, n1: float | None) -> Chain:
    """The chain with stiffness-proportional damping ``lambda = 2 n1 / k1^2`` (first-mode decay ``n1``,
    paper section 4); ``n1=None`` keeps the chain's own damping."""
    if n1 is None:
        return chain
    n1 = check_nonnegative("n1", n1)
    k1 = modal_analysis(chain.with_b(np.zeros_like(chain.c)).fixed_end()).k[0]
    return chain.with_damping(Damping("proportional", lam=2.0 * n1 / k1**2))


def with_frequency_scale(chain: Chain, f: float) -> Chain:
    """All natural frequencies times ``f``: stiffness and damping times ``f^2`` (``b = lambda c`` keeps
    ``lambda``; damping ratios scale by ``f``)."""
    return replace(chain, c=chain.c * f * f, b=chain.b * f * f, train=None)


# ============================================================================ design
@dataclass
class Candidate:
    name: str
    kind: str
    profile: Profile
    move_time: float
    residual: Residual
    peak_error: np.ndarray
    peaks: dict
    robust_ratio: np.ndarray = None        # residual / trapezoid residual on the same perturbed chain
    robust_ratio_nominal: np.ndarray = None  # residual / the nominal trapezoid residual
    robust_max: float = math.nan
    robust_max_nominal: float = math.nan
    reduction: float = math.nan
    extension: float = math.nan
    meets: dict = field(default_factory=dict)
    rank: int = 0
    note: str = ""


@dataclass
class DesignResult:
    chain: Chain
    modal: ModalModel
    angle: float
    vmax: float
    amax: float
    n1: float | None
    body: int
    candidates: list
    baseline: Candidate
    recommendation: Candidate
    freq_ratio: np.ndarray
    freq_error: float
    targets: dict
    tp_scan: dict
    T1: float
    T1_damped: float


def _tuned_trapezoid(angle, vmax, amax, k1, n1, kd1):
    base = trapezoid_profile(angle, vmax, amax)
    ta0 = base.params["acceleration_time_s"]
    m = max(1, int(math.floor(ta0 * kd1 / TWO_PI)))
    mins = pulse_pair_minima(k1, n1, 4, start=m)
    ta = float(mins[mins >= ta0 * (1 - 1e-12)][0])
    return trapezoid_profile(angle, vmax, amax, ta=max(ta, ta0), name="trapezoid-tuned")


def _tuned_cycloid(angle, vmax, amax, system, modal, pf):
    """Cycloid with its duration at the first first-mode residual minimum at or after the shortest one
    (near ``k_d1 T = 2 pi m``; with strong damping, ``n1 T >> 1``, the minimum is shallow)."""
    from scipy.optimize import minimize_scalar

    base = cycloidal_profile(angle, vmax, amax)
    k1, zeta1, kd1, n1 = _first_mode_damping(modal)
    Td = TWO_PI / kd1
    m = max(2, int(math.ceil(base.T / Td)))
    lo, hi = max(base.T, (m - 0.5) * Td), (m + 0.5) * Td
    f = lambda T: residual(system, cycloidal_profile(angle, vmax, amax, T), modal, pf).per_mode[:, 0].max()
    r = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": 1e-12 * hi})
    T = float(r.x) if r.fun < f(base.T) else base.T
    return cycloidal_profile(angle, vmax, amax, T=T, name="cycloidal-tuned")


def _candidates(chain_d: Chain, modal: ModalModel, angle, vmax, amax, vtol):
    from .response import pole_form

    system = chain_d.fixed_end()
    pf = pole_form(system, modal)
    k1, zeta1, kd1, n1 = _first_mode_damping(modal)
    T1 = TWO_PI / k1
    base = trapezoid_profile(angle, vmax, amax)
    out = [(base, "time-optimal trapezoidal speed under vmax, amax (the paper's run-up and braking)")]
    out.append((_tuned_trapezoid(angle, vmax, amax, k1, n1, kd1),
                "acceleration time at the first damped residual minimum of the pulse (k_d1 ta ~ 2 pi m)"))
    out.append((s_curve_profile(base, T1), "jerk-limited: each acceleration step ramped over T1 = 2 pi/k1"))
    out.append((cycloidal_profile(angle, vmax, amax), "cycloidal, shortest under vmax, amax"))
    out.append((_tuned_cycloid(angle, vmax, amax, system, modal, pf),
                "cycloidal, duration at a residual minimum near k_d1 T = 2 pi m"))
    s_zv, s_zvd, s_ei = zv(k1, zeta1), zvd(k1, zeta1), ei(k1, zeta1, vtol)
    out.append((base.shaped(s_zv, "zv"), "trapezoid shaped by ZV on mode 1"))
    out.append((base.shaped(s_zvd, "zvd"), "trapezoid shaped by ZVD on mode 1"))
    # ZVD timed on the undamped period T1 = 2 pi/k1 (impulses at 0, T1/2, T1): the damped period is
    # longer by a factor 1/sqrt(1 - zeta1^2) only, so the mistuning costs ~zeta1^2/2 of the reduction
    s_zvd1 = zvd(k1 / math.sqrt(1.0 - zeta1**2), zeta1)
    out.append((base.shaped(s_zvd1, "zvd-T1"), "trapezoid shaped by ZVD on mode 1, timed on T1 = 2 pi/k1"))
    out.append((base.shaped(s_ei, "ei"), f"trapezoid shaped by EI (V = {vtol:g}) on mode 1"))
    if modal.n_modes >= 2:
        k2 = float(modal.k[1])
        z2 = float(modal.zeta[1]) if modal.decoupled else float(-_group_poles(modal)[1].real / k2)
        if z2 < 1:
            out.append((base.shaped(s_zv * zv(k2, z2), "zv-zv"), "trapezoid shaped by ZV on modes 1 and 2"))
            out.append((base.shaped(s_zvd * zv(k2, z2), "zvd-zv"), "trapezoid shaped by ZVD (mode 1) * ZV (mode 2)"))
    return out


def design(chain: Chain, angle: float = 90.0, vmax: float = 30.0, amax: float = 10.0, n1: float | None = 1.0,
           body: int = 1, freq_error: float = 0.1, vtol: float = 0.05, reduction_min: float = 100.0,
           robust_max: float = 0.05, n_freq: int = 81) -> DesignResult:
    """Rank candidate profiles for a move of ``angle`` [rad] under ``vmax`` [rad/s], ``amax`` [rad/s^2].

    ``n1``: first-mode decay rate [1/s] of stiffness-proportional damping (paper: 1/s); None keeps
    the chain's damping.  ``body``: 0-based index of the reported ``theta`` (default 1: ``theta_2``).
    Targets: residual reduction vs the time-optimal trapezoid >= ``reduction_min``; move longer
    by at most ``T1 = 2 pi / k1`` (``meets["move_extension"]``) or the damped free-vibration period
    ``2 pi / k_d1`` (``meets["move_extension_damped_period"]``); residual at most ``robust_max`` times
    the trapezoid's for every first-frequency error within ``+-freq_error`` (the profiles designed for
    the nominal chain, the plant's stiffness and damping scaled by ``f^2``), against both the
    trapezoid on the same perturbed chain and the nominal trapezoid.

    Ranking: first the candidates meeting all three targets, then those meeting reduction and
    robustness, then reduction only — each by move time —, then the rest by residual.
    """
    angle, vmax, amax = _check_move(angle, vmax, amax)
    freq_error = check_nonnegative("freq_error", freq_error)
    if not freq_error < 0.5:
        raise ParameterError("freq_error", freq_error, "must be < 0.5")
    check_positive("vtol", vtol)
    chain_d = damped_chain(chain, n1)
    system = chain_d.fixed_end()
    if not (0 <= body < system.n_dof):
        raise ParameterError("body", body + 1, f"must be 1..{system.n_dof}")
    modal = modal_analysis(system)
    k1, zeta1, kd1, nn1 = _first_mode_damping(modal)
    if zeta1 >= 1:
        raise ParameterError("n1", n1, "the first mode is overdamped: nothing to shape")
    T1, T1d = TWO_PI / k1, TWO_PI / kd1
    profs = _candidates(chain_d, modal, angle, vmax, amax, vtol)
    from .response import pole_form

    pf = pole_form(system, modal)
    cands = []
    for prof, note in profs:
        r = residual(system, prof, modal, pf)
        # peak error: a coarse grid plus one first-mode period sampled densely after every knot
        dense = (prof.breakpoints()[:, None] + np.linspace(0.0, T1, 129)[None, :]).ravel()
        tt = np.union1d(np.linspace(0.0, prof.end_time, 2001), dense[dense <= prof.end_time])
        pk = np.abs(theta_response(system, prof, tt, pf)).max(axis=0)
        cands.append(Candidate(prof.name, prof.kind, prof, prof.end_time, r, pk, prof.peaks(), note=note))
    base = cands[0]
    # robustness: the plant's frequencies off by f, profiles designed for the nominal chain
    fr = np.unique(np.concatenate([np.linspace(1 - 2 * freq_error, 1 + 2 * freq_error, n_freq),
                                   [1 - freq_error, 1.0, 1 + freq_error]])) if freq_error > 0 else np.array([1.0])
    fr = fr[fr > 0]
    res_f = np.empty((len(cands), fr.size))
    for j, f in enumerate(fr):
        sys_f = with_frequency_scale(chain_d, f).fixed_end()
        md_f = modal_analysis(sys_f)
        pf_f = pole_form(sys_f, md_f)
        for i, c in enumerate(cands):
            res_f[i, j] = residual(sys_f, c.profile, md_f, pf_f).amplitude[body]
    band = (fr >= 1 - freq_error - 1e-12) & (fr <= 1 + freq_error + 1e-12)
    r0 = base.residual.amplitude[body]
    for i, c in enumerate(cands):
        with np.errstate(divide="ignore", invalid="ignore"):
            c.robust_ratio = np.where(res_f[0] > 0, res_f[i] / res_f[0], np.inf)
            c.robust_ratio_nominal = res_f[i] / r0 if r0 > 0 else np.full(fr.size, np.inf)
        c.robust_max = float(np.max(c.robust_ratio[band]))
        c.robust_max_nominal = float(np.max(c.robust_ratio_nominal[band]))
        c.reduction = float(r0 / c.residual.amplitude[body]) if c.residual.amplitude[body] > 0 else math.inf
        c.extension = c.move_time - base.move_time
        c.meets = {
            "residual_reduction": bool(c.reduction >= reduction_min),
            "move_extension": bool(c.extension <= T1 * (1 + 1e-9)),
            "move_extension_damped_period": bool(c.extension <= T1d * (1 + 1e-9)),
            # both readings of "the trapezoid's residual": on the same perturbed chain and the nominal one
            "robustness": bool(max(c.robust_max, c.robust_max_nominal) <= robust_max),
            "speed_limit": bool(c.peaks["peak_speed_rad_s"] <= vmax * (1 + 1e-9)),
            "acceleration_limit": bool(c.peaks["peak_acceleration_rad_s2"] <= amax * (1 + 1e-9)),
        }
        c.meets["all"] = bool(c.meets["residual_reduction"] and c.meets["move_extension"]
                              and c.meets["robustness"])

    def key(c):
        tier = 0 if c.meets["all"] else (1 if c.meets["residual_reduction"] and c.meets["robustness"]
                                         else (2 if c.meets["residual_reduction"] else 3))
        return (tier, c.move_time if tier < 3 else c.residual.amplitude[body], c.residual.amplitude[body])

    ranked = sorted(cands, key=key)
    for i, c in enumerate(ranked, start=1):
        c.rank = i
    # residual of the pulse pair (the paper's run-up and braking) vs tp, mode 1, in theta_body
    md0 = modal_analysis(chain_d.with_b(np.zeros_like(chain_d.c)).fixed_end())
    k10, rho10 = float(md0.k[0]), abs(float(md0.rho[body, 0]))
    tp = np.linspace(T1 / 50, 8 * T1, 801)
    mins = pulse_pair_minima(k1, nn1, 7)
    if modal.decoupled:
        rho1 = abs(float(modal.rho[body, 0]))
        damped = pulse_pair_residual(k1, nn1, tp, amax, rho1)
        at_min = pulse_pair_residual(k1, nn1, mins, amax, rho1)
    else:  # complex modes: the pulse-pair residual evaluated exactly, point by point
        pp = lambda x: residual(system, triangle_profile(amax, x), modal, pf).per_mode[body, 0]
        damped = np.array([pp(x) for x in tp])
        at_min = np.array([pp(x) for x in mins])
    scan = {
        "tp_s": tp,
        "residual_rad": damped,
        "residual_undamped_rad": pulse_pair_residual(k10, 0.0, tp, amax, rho10),
        "zeros_undamped_s": TWO_PI * np.arange(1, 8) / k10,
        "minima_damped_s": mins,
        "minima_damped_residual_rad": at_min,
        "eps0_rad_s2": amax,
    }
    targets = {"residual_reduction_min": reduction_min, "extension_max_s": T1, "extension_max_damped_s": T1d,
               "robust_ratio_max": robust_max, "frequency_error": freq_error}
    return DesignResult(chain_d, modal, angle, vmax, amax, n1, body, ranked, base, ranked[0], fr, freq_error,
                        targets, scan, T1, T1d)


def design_dict(res: DesignResult) -> dict:
    """The ``design --json`` document (SI units)."""
    md = res.modal
    b = res.body
    cands = []
    for c in res.candidates:
        cands.append({
            "rank": c.rank, "name": c.name, "kind": c.kind, "note": c.note,
            "move_time_s": c.move_time, "extension_s": c.extension, "extension_over_T1": c.extension / res.T1,
            "residual_rad": c.residual.amplitude[b], "residual_all_rad": c.residual.amplitude,
            "residual_rss_rad": c.residual.rss, "residual_per_mode_rad": c.residual.per_mode,
            "reduction": c.reduction, "peak_error_rad": c.peak_error[b], "peak_error_all_rad": c.peak_error,
            "peak_speed_rad_s": c.peaks["peak_speed_rad_s"],
            "peak_acceleration_rad_s2": c.peaks["peak_acceleration_rad_s2"],
            "robust_max_ratio": c.robust_max, "robust_max_ratio_vs_nominal": c.robust_max_nominal,
            "robust_ratio": c.robust_ratio, "meets": c.meets,
            "parameters": {k: v for k, v in c.profile.params.items()},
        })
    return {
        "chain": {"natural_frequencies_rad_s": md.k, "damping_ratio": md.zeta if md.decoupled else None,
                  "decay_rate_1_s": md.decay if md.decoupled else None, "decoupled": md.decoupled,
                  "T1_s": res.T1, "T1_damped_s": res.T1_damped, "rho_s2": md.rho if md.decoupled else None},
        "move": {"angle_rad": res.angle, "vmax_rad_s": res.vmax, "amax_rad_s2": res.amax, "n1_1_s": res.n1,
                 "body": b + 1},
        "targets": res.targets,
        "baseline": res.baseline.name,
        "recommendation": res.recommendation.name,
        "candidates": cands,
        "frequency_ratio": res.freq_ratio,
        "residual_vs_tp": res.tp_scan,
    }


# ============================================================================ plots
def plot_design(res: DesignResult, path, n_samples: int = 6000) -> None:
    """theta_body(t) of each candidate, residual vs tp, robustness curve (PNG, atomic)."""
    from .plots import _plt, save
    from .response import pole_form

    plt = _plt()
    b = res.body
    system = res.chain.fixed_end()
    pf = pole_form(system, res.modal)
    fig, ax = plt.subplots(2, 2, figsize=(13, 8.5))
    t_base = res.baseline.move_time
    t_hi = max(c.move_time for c in res.candidates if c.kind != "cycloidal") + 3 * res.T1
    t = np.linspace(t_base - 3 * res.T1, t_hi, n_samples)
    for c in res.candidates:
        if c.kind == "cycloidal":
            continue
        th = theta_response(system, c.profile, t, pf)[:, b]
        ax[0, 0].plot((t - t_base) * 1e3, th * 1e6, lw=0.8, label=f"{c.name} (#{c.rank})",
                      ls="--" if c.name.endswith("-zv") or c.name.endswith("-tuned") else "-")
    ax[0, 0].set_xlabel(r"$t - t_e$(trapezoid) [ms]")
    ax[0, 0].set_ylabel(rf"$\theta_{b + 1}$ [$\mu$rad]")
    ax[0, 0].set_title("end of the move: residual vibration")
    ax[0, 0].legend(fontsize=7, ncol=2)
    ax[0, 0].grid(alpha=0.3)
    rec = res.recommendation
    for c in (res.baseline, rec) + tuple(c for c in res.candidates if c.kind == "cycloidal"):
        tt = np.linspace(0, c.move_time + 0.1 * res.baseline.move_time, n_samples)
        ax[0, 1].plot(tt, theta_response(system, c.profile, tt, pf)[:, b] * 1e6, lw=0.7, label=c.name)
    ax[0, 1].set_xlabel("t [s]")
    ax[0, 1].set_ylabel(rf"$\theta_{b + 1}$ [$\mu$rad]")
    ax[0, 1].set_title("whole move")
    ax[0, 1].legend(fontsize=7)
    ax[0, 1].grid(alpha=0.3)
    sc = res.tp_scan
    x = res.modal.k[0] * sc["tp_s"] / TWO_PI
    ax[1, 0].semilogy(x, sc["residual_undamped_rad"], lw=0.8, label="undamped")
    ax[1, 0].semilogy(x, sc["residual_rad"], lw=0.8, label=f"damped (n1 = {res.modal.decay[0]:.3g}/s)"
                      if res.modal.decoupled else "damped (complex modes)")
    ax[1, 0].plot(res.modal.k[0] * sc["minima_damped_s"] / TWO_PI, sc["minima_damped_residual_rad"], "kv", ms=4,
                  label="damped minima (closed form)")
    ax[1, 0].set_xlabel(r"$k_1 t_p / 2\pi$")
    ax[1, 0].set_ylabel(rf"residual $\theta_{b + 1}$, mode 1 [rad]")
    ax[1, 0].set_title(rf"run-up + braking at $\varepsilon_0$ = {sc['eps0_rad_s2']:g} rad/s$^2$: residual vs $t_p$")
    ax[1, 0].legend(fontsize=7)
    ax[1, 0].grid(alpha=0.3, which="both")
    for c in res.candidates:
        if c is res.baseline:
            continue
        ax[1, 1].semilogy(res.freq_ratio, np.maximum(c.robust_ratio, 1e-12), lw=0.8, label=c.name,
                          ls="--" if c.name.endswith("-zv") or c.name.endswith("-tuned") else "-")
    ax[1, 1].axhline(res.targets["robust_ratio_max"], color="k", ls="--", lw=0.7)
    for f in (1 - res.freq_error, 1 + res.freq_error):
        ax[1, 1].axvline(f, color="0.5", ls=":", lw=0.7)
    ax[1, 1].set_xlabel(r"actual $k_1$ / design $k_1$")
    ax[1, 1].set_ylabel("residual / trapezoid residual (same chain)")
    ax[1, 1].set_title("robustness to a frequency error")
    ax[1, 1].legend(fontsize=7, ncol=2)
    ax[1, 1].grid(alpha=0.3, which="both")
    fig.tight_layout()
    save(fig, path)


# ============================================================================ backends
_FOUR = ("J0", "J1", "J2", "J3", "c01", "c12", "c23", "b01", "b12", "b23", "rb1", "rb2")


def physical_params(chain_or_params) -> dict:
    """Physical four-mass parameters (FMU / Exudyn) of a chain or a parameter dict.

    A reduced chain equal to the paper's is mapped onto the ``paper-physical`` preset (rb1 = 0.04 m,
    rb2 = 0.12 m), its dampings ``b*`` to ``b* / d_s^2``; another reduced four-body chain onto unit base
    radii; a chain from a physical four-mass train gives that train's values.
    """
    from .presets import PAPER_PHYSICAL, PAPER_REDUCED

    if isinstance(chain_or_params, dict):
        missing = [k for k in _FOUR[:7] + ("rb1", "rb2") if k not in chain_or_params]
        if missing:
            raise ParameterError("params", missing, "missing four-mass keys")
        p = {k: float(chain_or_params.get(k, 0.0)) for k in _FOUR}
        GearTrain.four_mass(**p)  # validates
        return p
    ch = chain_or_params
    if ch.train is not None:
        try:
            p = ch.train.four_mass_dict()
        except ParameterError:
            raise ParameterError("chain", ch.kinds, "backends need a four-mass shaft-mesh-shaft train") from None
        p = {k: float(v) for k, v in p.items()}
        # the chain's b may have been replaced (damping model): map the reduced b back
        ref = Chain.from_train(GearTrain.four_mass(**p))
        bb = ch.b / ref.link_factor**2
        p.update(b01=float(bb[0]), b12=float(bb[1]), b23=float(bb[2]))
    else:
        if ch.n_bodies != 4:
            raise ParameterError("chain", ch.n_bodies, "backends need four bodies")
        if np.allclose(ch.J, PAPER_REDUCED["J"], rtol=1e-12) and np.allclose(ch.c, PAPER_REDUCED["c"], rtol=1e-12):
            p = dict(PAPER_PHYSICAL)
        else:
            p = dict(J0=ch.J[0], J1=ch.J[1], J2=ch.J[2], J3=ch.J[3], c01=ch.c[0], c12=ch.c[1], c23=ch.c[2],
                     b01=0.0, b12=0.0, b23=0.0, rb1=1.0, rb2=1.0)
        ref = Chain.from_train(GearTrain.four_mass(**p))
        bb = ch.b / ref.link_factor**2
        p.update(b01=bb[0], b12=bb[1], b23=bb[2])
        p = {k: float(v) for k, v in p.items()}
    check = Chain.from_train(GearTrain.four_mass(**p))
    for name in ("J", "c", "b"):
        a, b = getattr(check, name), getattr(ch, name)
        if not np.allclose(a, b, rtol=1e-9, atol=1e-12 * float(np.max(np.abs(b)) or 1.0)):
            raise ParameterError(f"chain.{name}", list(b), "the physical mapping does not reproduce the chain")
    return p


def fit_free_vibration(t, theta, t_end: float, modal: ModalModel, window: float | None = None) -> np.ndarray:
    """Per-mode free-vibration amplitudes at ``t_end`` fitted (least squares) to samples ``theta(t)``
    of one coordinate after the move: basis ``e^{-n_m tau} cos/sin(k_dm tau)``.  Returns ``(modes,)``."""
    t = np.asarray(t, float)
    y = np.asarray(theta, float)
    T1 = TWO_PI / modal.k[0]
    window = 3 * T1 if window is None else window
    sel = (t >= t_end - 1e-12) & (t <= t_end + window)
    tau = t[sel] - t_end
    poles = _group_poles(modal)
    cols = []
    for p in poles:
        if abs(p.imag) > 1e-12 * abs(p):
            cols += [np.exp(p.real * tau) * np.cos(p.imag * tau), np.exp(p.real * tau) * np.sin(p.imag * tau)]
        else:
            cols += [np.exp(p.real * tau), tau * np.exp(p.real * tau)]
    X = np.column_stack(cols)
    coef, *_ = np.linalg.lstsq(X, y[sel], rcond=None)
    return np.hypot(coef[0::2], coef[1::2])


_FMU_CACHE: dict = {}


def _fixed_end_fmu(fmu, fmu_dir):
    """Path of the fixed-end FMU: given, or built by ``torsionchain.fmu.build.build_all`` (cached)."""
    if fmu is not None:
        return Path(fmu), None
    try:
        from .fmu.build import build_all  # noqa: PLC0415
    except Exception as exc:  # noqa: BLE001 - the builder is optional (being written)
        return None, f"FMU builder not importable: {type(exc).__name__}: {exc}"
    key = str(fmu_dir)
    if key not in _FMU_CACHE:
        import tempfile

        d = Path(fmu_dir) if fmu_dir else Path(tempfile.mkdtemp(prefix="tc_design_fmu_"))
        try:
            paths = [Path(p) for p in build_all(d)]
        except Exception as exc:  # noqa: BLE001
            return None, f"FMU build failed: {type(exc).__name__}: {exc}"
        sel = [p for p in paths if p.stem == "GearTrainFixedEnd"] or [p for p in paths if "fixed" in p.stem.lower()]
        if not sel:
            return None, f"no fixed-end FMU among {[p.name for p in paths]}"
        _FMU_CACHE[key] = sel[0]
    return _FMU_CACHE[key], None


def _validation_modules():
    from .validate import validation_dir

    d = str(validation_dir())
    if d not in sys.path:
        sys.path.insert(0, d)


def verify_with_backends(chain_or_params, profile: Profile, *, backends=("fmu", "exudyn"), fmu=None,
                         fmu_dir=None, fmu_step: float = 5e-5, exudyn_step: float = 1e-5,
                         window: float | None = None, body: int = 1) -> dict:
    """Run ``profile`` on the fixed-end FMU (fmpy) and on the Exudyn model; compare with the core.

    Parameters
    ----------
    chain_or_params : Chain (its damping as it is, see :func:`physical_params`) or physical dict.
    profile : the rotor motion.
    fmu : path of a fixed-end FMU; default: built by ``torsionchain.fmu.build.build_all`` (if importable).
    fmu_step : communication step [s].  The FMU holds its inputs over a step, so it gets the
        step-averaged acceleration (angle and speed exact at every step); the core is run with
        the same held input (:func:`torsionchain.stepper.simulate`, ``hold="zoh"``) for an exact
        comparison, and the residual is also compared with the closed form of the exact profile.
    exudyn_step : Exudyn TrapezoidalIndex2 step [s] (the prescribed rotor motion is exact).
    window : fit window after the move end (default 3 T1).

    Returns a dict with ``closed_form`` (residual of ``theta_{body+1}``), ``fmu`` and ``exudyn``
    (``available``, ``reason``, ``residual_fit_rad`` per mode / total, ``max_abs_diff_rad`` vs
    the reference, ``wall_time_s``).
    """
    from .response import pole_form
    from .stepper import simulate

    p = physical_params(chain_or_params)
    chain = Chain.from_train(GearTrain.four_mass(**p))
    system = chain.fixed_end()
    modal = modal_analysis(system)
    pf = pole_form(system, modal)
    te = profile.end_time
    T1 = TWO_PI / modal.k[0]
    window = 3 * T1 if window is None else float(window)
    r_cf = residual(system, profile, modal, pf)
    out = {"profile": profile.name, "move_time_s": te, "physical_params": p, "body": body + 1,
           "closed_form": {"residual_rad": r_cf.amplitude[body], "residual_per_mode_rad": r_cf.per_mode[body],
                           "residual_all_rad": r_cf.amplitude}}
    t_stop_req = te + window

    # ---------------------------------------------------------------- FMU
    if "fmu" in backends:
        fo = {"available": False}
        path, why = _fixed_end_fmu(fmu, fmu_dir)
        if path is None:
            fo["reason"] = why
        else:
            try:
                _validation_modules()
                from fmu_runner import run_fmu  # noqa: PLC0415

                h = float(fmu_step)
                n = int(math.ceil(t_stop_req / h))
                t = np.arange(n + 1) * h
                wv = profile.w(t)
                eps_avg = np.zeros(t.size)
                eps_avg[:-1] = np.diff(wv) / h
                inputs = {"time": t, "phi0": profile.phi(t), "w0": wv, "eps0": eps_avg, "Mc": np.zeros(t.size)}
                outs = [f"theta{s}" for s in range(1, system.n_dof + 1)]
                run = run_fmu(path, float(t[-1]), h, outs, p, inputs)
                th_f = np.column_stack([np.interp(t, run.time, run.outputs[o]) for o in outs])
                ref = simulate(system, t, np.column_stack([eps_avg, np.zeros(t.size)]), hold="zoh")
                exact = theta_response(system, profile, t, pf)
                fit = fit_free_vibration(t, th_f[:, body], te, modal, window)
                fit_ref = fit_free_vibration(t, ref.x[:, body], te, modal, window)
                scale = float(np.max(np.abs(ref.x))) or 1.0
                fo.update(available=True, fmu=str(path), step_s=h, wall_time_s=run.wall_time_s,
                          max_abs_diff_vs_core_same_input_rad=float(np.max(np.abs(th_f - ref.x))),
                          rel_diff_vs_core_same_input=float(np.max(np.abs(th_f - ref.x))) / scale,
                          max_abs_diff_vs_exact_profile_rad=float(np.max(np.abs(th_f - exact))),
                          residual_fit_per_mode_rad=fit, residual_fit_rad=float(fit.sum()),
                          core_same_input_residual_fit_rad=float(fit_ref.sum()),
                          post_move_peak_rad=float(np.max(np.abs(th_f[t >= te, body]))))
            except Exception as exc:  # noqa: BLE001 - a backend failure is a result, reported
                fo.update(available=False, reason=f"FMU run failed: {type(exc).__name__}: {exc}")
        out["fmu"] = fo

    # ---------------------------------------------------------------- Exudyn
    if "exudyn" in backends:
        eo = {"available": False}
        try:
            _validation_modules()
            from exudyn_model import ExudynGearTrain  # noqa: PLC0415
        except Exception as exc:  # noqa: BLE001
            eo["reason"] = f"Exudyn model not importable: {type(exc).__name__}: {exc}"
        else:
            try:
                h = float(exudyn_step)
                n = int(math.ceil(t_stop_req / h))
                t_stop = n * h
                ex = ExudynGearTrain.from_dict(p)
                r = ex.simulate_fixed_end(profile.scalar_motion(), 0.0, t_stop, h, solver="trapezoidal")
                phi = r.q * chain.ratio
                th_e = phi[:, 1:] - phi[:, :1]
                # compare on a 0.1 ms subgrid (the closed form is exact at any time) plus every post-move sample
                stride = max(1, int(round(1e-4 / h)))
                idx = np.union1d(np.arange(0, r.time.size, stride), np.nonzero(r.time >= te)[0])
                exact = theta_response(system, profile, r.time[idx], pf)
                diff = float(np.max(np.abs(th_e[idx] - exact)))
                post = r.time[idx] >= te
                fit = fit_free_vibration(r.time, th_e[:, body], te, modal, window)
                scale = float(np.max(np.abs(exact))) or 1.0
                eo.update(available=True, step_s=h, solver="trapezoidal", wall_time_s=r.wall_time_s,
                          max_abs_diff_vs_exact_rad=diff, rel_diff_vs_exact=diff / scale,
                          residual_fit_per_mode_rad=fit, residual_fit_rad=float(fit.sum()),
                          post_move_peak_rad=float(np.max(np.abs(th_e[idx][post, body]))),
                          closed_form_post_move_peak_rad=float(np.max(np.abs(exact[post, body]))))
            except Exception as exc:  # noqa: BLE001
                eo.update(available=False, reason=f"Exudyn run failed: {type(exc).__name__}: {exc}")
        out["exudyn"] = eo
    return out


# ============================================================================ CLI
def register(subparsers) -> None:
    """Add the ``design`` command to an argparse subparsers object."""
    sp = subparsers.add_parser(
        "design", help="motion profiles that leave no residual vibration (fixed-end system)",
        description="Rank rotor motion profiles for a positioning move by move time and residual "
                    "vibration: trapezoid (time-optimal and tuned), S-curve, cycloidal, ZV/ZVD/EI-shaped.")
    sp.add_argument("--params", metavar="FILE", help="parameter file (TOML, SI units)")
    sp.add_argument("--preset", default="paper", help="preset when --params is not given (paper, paper-physical)")
    sp.add_argument("--angle", type=float, default=90.0, help="move angle on the motor axis [rad] (default 90)")
    sp.add_argument("--vmax", type=float, default=30.0, help="speed limit on the motor axis [rad/s] (default 30)")
    sp.add_argument("--amax", type=float, default=10.0, help="acceleration limit [rad/s^2] (default 10)")
    sp.add_argument("--n1", type=float, default=1.0,
                    help="first-mode decay rate [1/s] of stiffness-proportional damping (paper: 1)")
    sp.add_argument("--chain-damping", action="store_true",
                    help="use the damping of the parameter file instead of --n1")
    sp.add_argument("--body", type=int, default=2, help="mass s of the reported theta_s (default 2)")
    sp.add_argument("--freq-error", type=float, default=0.1, help="relative k1 error for robustness (default 0.1)")
    sp.add_argument("--vtol", type=float, default=0.05, help="EI shaper vibration tolerance (default 0.05)")
    sp.add_argument("--verify", action="store_true",
                    help="check the recommendation and the baseline on the FMU and Exudyn (slow)")
    sp.add_argument("--json", action="store_true", help="JSON output (SI units)")
    sp.add_argument("--plot", metavar="FILE", help="write a PNG plot")
    sp.set_defaults(func=cmd_design)


def cmd_design(args) -> int:
    from .cli import _print_json
    from .config import load_chain

    chain = load_chain(args.params, preset=args.preset)
    body = args.body
    if isinstance(body, bool) or not isinstance(body, int):
        raise ParameterError("body", body, "must be an integer")
    n1 = None if args.chain_damping else args.n1
    for name in ("angle", "vmax", "amax"):
        check_positive(name, getattr(args, name))
    if n1 is not None:
        check_nonnegative("n1", n1)
    res = design(chain, args.angle, args.vmax, args.amax, n1=n1, body=body - 1, freq_error=args.freq_error,
                 vtol=args.vtol)
    doc = design_dict(res)
    if args.verify:
        doc["verification"] = {}
        for c in (res.recommendation, res.baseline):
            try:
                doc["verification"][c.name] = verify_with_backends(res.chain, c.profile, body=res.body)
            except ParameterError as exc:   # e.g. not a four-mass train: the backends cannot run it
                doc["verification"][c.name] = {"closed_form": None, "error": str(exc),
                                               "fmu": {"available": False, "reason": str(exc)},
                                               "exudyn": {"available": False, "reason": str(exc)}}
    if args.plot:
        plot_design(res, args.plot)
    if args.json:
        _print_json(doc)
        return 0
    b = res.body
    print(f"move {res.angle:g} rad, vmax {res.vmax:g} rad/s, amax {res.amax:g} rad/s^2; "
          f"k1 = {res.modal.k[0]:.6g} rad/s, T1 = {res.T1 * 1e3:.4f} ms"
          + (f", zeta1 = {res.modal.zeta[0]:.3g}" if res.modal.decoupled else ""))
    print(f"residual = free-vibration amplitude of theta_{b + 1} after the move (sum over modes); "
          f"robust = max residual / trapezoid residual (same perturbed chain or nominal, the larger) "
          f"for k1 off by up to +-{res.freq_error:g}")
    print(f"{'#':>2} {'profile':16s} {'move [s]':>10} {'+[T1]':>7} {'residual [rad]':>14} {'reduction':>10} "
          f"{'robust':>8}  targets (reduction, extension, robustness)")
    for c in res.candidates:
        m = c.meets
        flags = " ".join("y" if m[k] else "n" for k in ("residual_reduction", "move_extension_damped_period",
                                                        "robustness"))
        print(f"{c.rank:>2} {c.name:16s} {c.move_time:10.5f} {c.extension / res.T1:7.3f} "
              f"{c.residual.amplitude[b]:14.4e} {c.reduction:10.3g} {max(c.robust_max, c.robust_max_nominal):8.3g}"
              f"  {flags}")
    print(f"recommendation: {res.recommendation.name}")
    if args.verify:
        for name, v in doc["verification"].items():
            for be in ("fmu", "exudyn"):
                d = v.get(be, {})
                if d.get("available"):
                    print(f"  {name:12s} {be:7s} residual fit {d['residual_fit_rad']:.4e} rad "
                          f"(closed form {v['closed_form']['residual_rad']:.4e}), wall {d['wall_time_s']:.1f} s")
                else:
                    print(f"  {name:12s} {be:7s} unavailable: {d.get('reason')}")
    return 0
