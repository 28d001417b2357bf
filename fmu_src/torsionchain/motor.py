"""Motor models that drive the chain's rotor (the paper's "engine performance equation").

The paper closes the chain with an engine characteristic; here two motors deliver the
drive torque ``M0`` on the rotor (body 0) from the measured rotor speed ``w0`` (motor
axis).  The rotor inertia stays in the chain's ``J0``: a motor model has none.

:class:`DCServoMotor`
    Armature ``L di/dt = u - R i - ke w0`` with ``kt = ke`` (N.m/A = V.s/rad), torque
    ``M0 = kt i``; a PI speed controller ``v = Kp e + Ki z``, ``e = w_set(t) - w0``,
    ``z' = e`` (``z`` in rad), terminal voltage ``u = v`` or, with a limit ``U_max > 0``,
    ``u = sat(v)`` with anti-windup by conditional integration: while ``|v| > U_max``
    the integrator is frozen (``z' = 0``); on the limit itself, when integrating would
    push ``v`` out and freezing would pull it in, ``z`` moves just enough to keep
    ``|v| = U_max`` (the Filippov sliding mode).  The reference ``w_set`` is
    :class:`ReferenceProfile`: the paper's trapezoid (ramp up at ``eps0`` until ``tp``,
    ramp down to 0 at ``tT``, then 0), a constant, or an external input held over each
    step.
:class:`InductionMotor`
    Kloss's mechanical characteristic ``M_st(s) = 2 M_k / (s/s_k + s_k/s)``, slip
    ``s = (w_sync - w0)/w_sync`` (``M_st(0) = 0``; odd in ``s``, so ``s < 0``, above
    synchronous speed, is the generator region with a braking torque), with an
    electromagnetic lag ``T_e M' + M = M_st(w0)``.

Stepping (``step``) is exact for the rotor speed ``w0`` held over the step:

* DC servo: in each mode (linear, saturated, sliding) the motor is the linear ODE
  ``X' = A X`` in the augmented state ``X = (i, z, e, g, w0, us)`` -- speed error
  ``e`` with its constant slope ``g`` (the reference is piecewise linear, ``w0`` is
  held), and the signed limit ``us`` -- so ``X(t+d) = expm(A d) X(t)`` with
  :func:`torsionchain.linalg.expm` (a Van Loan-type block: the forcing is carried by the
  augmented states, so ``A`` holds parameters only and its exponential is cached per
  step length).  A step is split at the profile's breakpoints and at the mode switches,
  which are found in closed form: ``v`` is a quadratic in time while linear, linear
  while saturated.
* Induction motor: ``M(t+h) = M_st + (M - M_st) exp(-h/T_e)``.

``rhs`` gives the same equations as derivatives, for monolithic ODE solutions.
Only numpy is imported (the motor FMUs bundle this module).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .linalg import expm
from .params import ParameterError, check_finite, check_nonnegative, check_positive

__all__ = ["PROFILES", "ReferenceProfile", "DCServoParams", "DCServoMotor", "InductionParams",
           "InductionMotor", "kloss_torque", "slip", "MODE_LINEAR", "MODE_SATURATED", "MODE_SLIDING"]

#: reference profile kinds and their integer codes (the FMU parameter ``profile``)
PROFILES = {"trapezoid": 0, "constant": 1, "input": 2}
_PROFILE_NAMES = {v: k for k, v in PROFILES.items()}

MODE_LINEAR, MODE_SATURATED, MODE_SLIDING = "linear", "saturated", "sliding"
#: relative width of the band around ``U_max`` treated as "on the limit"
_LIMIT_RTOL = 1e-12
#: most mode switches followed inside one profile segment of one step
_MAX_SWITCHES = 32


def _profile_kind(value) -> str:
    if isinstance(value, str):
        if value not in PROFILES:
            raise ParameterError("profile", value, f"unknown profile; known: {', '.join(PROFILES)}")
        return value
    v = check_finite("profile", value)
    if v != int(v) or int(v) not in _PROFILE_NAMES:
        raise ParameterError("profile", value, "must be 0 (trapezoid), 1 (constant) or 2 (input)")
    return _PROFILE_NAMES[int(v)]


@dataclass(frozen=True)
class ReferenceProfile:
    """Reference rotor speed ``w_set(t)`` [rad/s], piecewise linear in time.

    ``trapezoid``: 0 before ``t = 0``; ``eps0 t`` up to ``tp``; then down linearly to 0 at
    ``tT`` (deceleration ``eps0 tp/(tT - tp)``, the paper's ``-eps0`` for ``tT = 2 tp``);
    0 after ``tT``.  ``constant``: ``w_const``.  ``input``: the value given to
    :meth:`segment` (an FMU input held over the step).
    """

    kind: str = "trapezoid"
    eps0: float = 10.0
    tp: float = 3.0
    tT: float = 6.0
    w_const: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "kind", _profile_kind(self.kind))
        check_finite("eps0", self.eps0)
        check_finite("w_const", self.w_const)
        if self.kind == "trapezoid":
            check_positive("tp", self.tp)
            check_positive("tT", self.tT)
            if not self.tT > self.tp:
                raise ParameterError("tT", self.tT, f"must be > tp = {self.tp!r}")

    @property
    def code(self) -> int:
        return PROFILES[self.kind]

    def breakpoints(self) -> tuple:
        return (0.0, float(self.tp), float(self.tT)) if self.kind == "trapezoid" else ()

    def _piece(self, t: float):
        """``(value, slope)`` of the piece that holds from ``t`` on (right-continuous)."""
        eps0, tp, tT = float(self.eps0), float(self.tp), float(self.tT)
        if t < 0.0 or t >= tT:
            return 0.0, 0.0
        if t < tp:
            return eps0 * t, eps0
        dec = eps0 * tp / (tT - tp)
        return eps0 * tp - dec * (t - tp), -dec

    def value(self, t, w_ref: float | None = None):
        """``w_set`` at ``t`` (scalar or array); ``w_ref`` for the ``input`` kind."""
        if self.kind == "constant":
            return np.full(np.shape(t), float(self.w_const)) if np.ndim(t) else float(self.w_const)
        if self.kind == "input":
            if w_ref is None:
                raise ValueError("the 'input' profile needs w_ref")
            return np.full(np.shape(t), float(w_ref)) if np.ndim(t) else float(w_ref)
        if np.ndim(t):
            return np.array([self._piece(float(x))[0] for x in np.ravel(t)]).reshape(np.shape(t))
        return self._piece(float(t))[0]

    def slope(self, t: float) -> float:
        """Right derivative of ``w_set`` at ``t``."""
        return self._piece(float(t))[1] if self.kind == "trapezoid" else 0.0

    def segments(self, t0: float, t1: float, w_ref: float | None = None) -> list:
        """``[(a, b, w_set(a), slope), ...]`` covering ``[t0, t1]``, split at the breakpoints."""
        cuts = [t0] + [bp for bp in self.breakpoints() if t0 < bp < t1] + [t1]
        out = []
        for a, b in zip(cuts[:-1], cuts[1:]):
            if self.kind == "trapezoid":
                w, g = self._piece(a)
            elif self.kind == "constant":
                w, g = float(self.w_const), 0.0
            else:
                if w_ref is None:
                    raise ValueError("the 'input' profile needs w_ref")
                w, g = float(w_ref), 0.0
            out.append((a, b, w, g))
        return out


# ============================================================================ DC servo motor
@dataclass(frozen=True)
class DCServoParams:
    """Parameters of :class:`DCServoMotor` (SI units); validated on construction.

    ``R`` [Ohm] > 0, ``L`` [H] > 0, ``kt`` [N.m/A = V.s/rad] > 0 (also the back-EMF constant
    ke), ``Kp`` [V.s/rad] >= 0, ``Ki`` [V/rad] >= 0, ``U_max`` [V] >= 0 (0: no limit), the
    reference profile (``profile``, ``eps0`` [rad/s2], ``tp``, ``tT`` [s], ``w_const``
    [rad/s]).
    """

    R: float = 0.2
    L: float = 2e-3
    kt: float = 4.0
    Kp: float = 5.0
    Ki: float = 50.0
    U_max: float = 0.0
    profile: str = "trapezoid"
    eps0: float = 10.0
    tp: float = 3.0
    tT: float = 6.0
    w_const: float = 0.0

    def __post_init__(self):
        for k in ("R", "L", "kt"):
            object.__setattr__(self, k, check_positive(k, getattr(self, k)))
        for k in ("Kp", "Ki", "U_max"):
            object.__setattr__(self, k, check_nonnegative(k, getattr(self, k)))
        ref = ReferenceProfile(self.profile, self.eps0, self.tp, self.tT, self.w_const)
        object.__setattr__(self, "profile", ref.kind)
        for k in ("eps0", "tp", "tT", "w_const"):
            object.__setattr__(self, k, float(getattr(self, k)))

    @property
    def reference(self) -> ReferenceProfile:
        return ReferenceProfile(self.profile, self.eps0, self.tp, self.tT, self.w_const)

    @property
    def limited(self) -> bool:
        return self.U_max > 0.0

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("R", "L", "kt", "Kp", "Ki", "U_max", "profile",
                                              "eps0", "tp", "tT", "w_const")}


# augmented state X = (i, z, e, g, w0, us): index names
_I, _Z, _E, _G, _W, _US = range(6)


class DCServoMotor:
    """PI speed-controlled DC motor, state ``x = (i, z)``; see the module docstring."""

    N_STATE = 2

    def __init__(self, params: DCServoParams | None = None, **kw):
        self.p = params if params is not None else DCServoParams(**kw)
        self.ref = self.p.reference
        self._A = {m: self._matrix(m) for m in (MODE_LINEAR, MODE_SATURATED, MODE_SLIDING)}
        self._cache: dict = {}

    # ------------------------------------------------------------------ matrices
    def _matrix(self, mode: str) -> np.ndarray:
        p = self.p
        A = np.zeros((6, 6))
        A[_I, _I] = -p.R / p.L
        A[_I, _W] = -p.kt / p.L
        A[_E, _G] = 1.0                           # e' = g (w0 held, reference slope g)
        if mode == MODE_LINEAR:
            A[_I, _Z] = p.Ki / p.L
            A[_I, _E] = p.Kp / p.L
            A[_Z, _E] = 1.0                       # z' = e
        else:
            A[_I, _US] = 1.0 / p.L                # u = us = +-U_max
            if mode == MODE_SLIDING and p.Ki > 0:
                A[_Z, _G] = -p.Kp / p.Ki          # keeps Kp e + Ki z = us (Ki = 0: no integrator to move)
        return A

    def _exact_rows(self, E: np.ndarray, mode: str, d: float) -> None:
        """Write the rows of ``expm(A d)`` that are polynomials in ``d`` exactly (in place).

        Only the current's row needs the exponential; ``e(t) = e + g t``, ``g``, ``w0`` and ``us``
        are constant, and ``z(t) = z + e t + g t^2/2`` (linear mode), ``z`` (saturated) or
        ``z - (Kp/Ki) g t`` (sliding).  Written exactly they do not pick up the round-off that
        scaling and squaring doubles at each squaring, so long runs do not drift.
        """
        A = self._A[mode]
        for r in (_Z, _E, _G, _W, _US):
            E[r, :] = 0.0
            E[r, r] = 1.0
        E[_E, _G] = d
        if mode == MODE_LINEAR:
            E[_Z, _E], E[_Z, _G] = d, 0.5 * d * d
        else:
            E[_Z, _G] = A[_Z, _G] * d

    def transition(self, mode: str, d: float) -> np.ndarray:
        """``expm(A_mode d)``, cached per ``(mode, d)`` (the value never depends on the cache)."""
        key = (mode, float(d))
        E = self._cache.get(key)
        if E is None:
            E = expm(self._A[mode] * float(d))
            self._exact_rows(E, mode, float(d))
            if len(self._cache) >= 64:
                self._cache.pop(next(iter(self._cache)))
            self._cache[key] = E
        return E

    # ------------------------------------------------------------------ controller
    def voltage_demand(self, z: float, e: float) -> float:
        """Unlimited PI output ``v = Kp e + Ki z``."""
        return self.p.Kp * e + self.p.Ki * z

    def mode(self, z: float, e: float, g: float, edot: float | None = None) -> tuple:
        """``(mode, sigma)`` from the state (memoryless): ``e`` speed error, ``edot`` its rate
        (``g`` when ``w0`` is held), ``g`` the reference slope."""
        p = self.p
        if not p.limited:
            return MODE_LINEAR, 0.0
        edot = g if edot is None else edot
        v = self.voltage_demand(z, e)
        U = p.U_max
        if abs(v) > U * (1.0 + _LIMIT_RTOL):
            return MODE_SATURATED, math.copysign(1.0, v)
        if abs(v) < U * (1.0 - _LIMIT_RTOL):
            return MODE_LINEAR, 0.0
        sigma = math.copysign(1.0, v)
        vdot_linear = p.Kp * edot + p.Ki * e
        vdot_frozen = p.Kp * edot
        if sigma * vdot_linear <= 0.0:
            return MODE_LINEAR, 0.0
        if sigma * vdot_frozen >= 0.0 or p.Ki == 0.0:
            return MODE_SATURATED, sigma
        return MODE_SLIDING, sigma

    def voltage(self, z: float, e: float) -> float:
        """Terminal voltage ``u``: ``v`` limited to ``+-U_max`` (no limit for ``U_max = 0``)."""
        v = self.voltage_demand(z, e)
        U = self.p.U_max
        return min(max(v, -U), U) if U > 0.0 else v

    def torque(self, x) -> float:
        return self.p.kt * float(x[0])

    # ------------------------------------------------------------------ events
    def _event(self, mode: str, sigma: float, X: np.ndarray, d_max: float) -> float:
        """Time to the next mode switch in ``(0, d_max]`` (``d_max`` if none)."""
        p = self.p
        if not p.limited:
            return d_max
        z, e, g = X[_Z], X[_E], X[_G]
        U = p.U_max
        tiny = 1e-13 * d_max
        if mode == MODE_LINEAR:
            # v(t) = v0 + v1 t + v2 t^2 crosses +-U
            v0 = self.voltage_demand(z, e)
            v1 = p.Kp * g + p.Ki * e
            v2 = 0.5 * p.Ki * g
            best = d_max
            for level in (U, -U):
                for r in _quadratic_roots(v2, v1, v0 - level):
                    if tiny < r < best:
                        best = r
            return best
        if mode == MODE_SATURATED:
            rate = p.Kp * g                       # z frozen
            if sigma * rate < 0.0:
                r = (sigma * U - self.voltage_demand(z, e)) / rate
                if tiny < r < d_max:
                    return r
            return d_max
        # sliding: ends when sigma * (Kp g + Ki e(t)) drops to 0, e(t) = e + g t
        if g != 0.0 and p.Ki > 0.0:
            r = (-p.Kp * g / p.Ki - e) / g
            if tiny < r < d_max:
                return r
        return d_max

    # ------------------------------------------------------------------ stepping
    def step(self, x, t: float, h: float, w0: float, w_ref: float | None = None) -> np.ndarray:
        """State at ``t + h`` from ``x = (i, z)`` at ``t``, ``w0`` (and ``w_ref``) held; exact."""
        i, z = float(x[0]), float(x[1])
        w0 = float(w0)
        for a, b, w_a, g in self.ref.segments(float(t), float(t) + float(h), w_ref):
            X = np.array([i, z, w_a - w0, g, w0, 0.0])
            tau, switches = a, 0
            while True:
                d_max = b - tau
                if d_max <= 0.0:
                    break
                mode, sigma = self.mode(X[_Z], X[_E], g)
                X[_US] = sigma * self.p.U_max
                d = d_max if switches >= _MAX_SWITCHES else self._event(mode, sigma, X, d_max)
                X = self.transition(mode, d) @ X
                if d >= d_max:
                    break
                tau += d
                switches += 1
            i, z = float(X[_I]), float(X[_Z])
        return np.array([i, z])

    def rhs(self, t: float, x, w0: float, w_ref: float | None = None, w0dot: float = 0.0) -> np.ndarray:
        """``(di/dt, dz/dt)`` at ``t`` (``w0dot``: the rotor acceleration, for the sliding mode)."""
        i, z = float(x[0]), float(x[1])
        p = self.p
        w_set = self.ref.value(float(t), w_ref)
        g = self.ref.slope(float(t))
        e = w_set - float(w0)
        mode, sigma = self.mode(z, e, g, edot=g - w0dot)
        if mode == MODE_LINEAR:
            u, dz = self.voltage_demand(z, e), e
        else:
            u = sigma * p.U_max
            dz = 0.0 if mode == MODE_SATURATED or p.Ki == 0 else -p.Kp * (g - w0dot) / p.Ki
        di = (u - p.R * i - p.kt * float(w0)) / p.L
        return np.array([di, dz])

    def outputs(self, t: float, x, w0: float, w_ref: float | None = None) -> dict:
        """``M0, i, u, w_set, e`` at ``t``."""
        i, z = float(x[0]), float(x[1])
        w_set = float(self.ref.value(float(t), w_ref))
        e = w_set - float(w0)
        return {"M0": self.p.kt * i, "i": i, "u": self.voltage(z, e), "w_set": w_set, "e": e}


def _quadratic_roots(a: float, b: float, c: float) -> list:
    """Real roots of ``a x^2 + b x + c`` (stable formula; linear if ``a == 0``)."""
    if a == 0.0:
        return [] if b == 0.0 else [-c / b]
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return []
    q = -0.5 * (b + math.copysign(math.sqrt(disc), b))
    roots = [q / a]
    if q != 0.0:
        roots.append(c / q)
    return roots


# ============================================================================ induction motor
def slip(w, w_sync: float):
    """``s = (w_sync - w) / w_sync``."""
    return (float(w_sync) - np.asarray(w, dtype=float)) / float(w_sync)


def kloss_torque(w, M_k: float, s_k: float, w_sync: float):
    """Kloss: ``M_st = 2 M_k / (s/s_k + s_k/s) = 2 M_k s s_k / (s^2 + s_k^2)``; 0 at ``s = 0``, odd in s."""
    s = slip(w, w_sync)
    out = 2.0 * M_k * s * s_k / (s * s + s_k * s_k)
    return float(out) if np.ndim(out) == 0 else out


@dataclass(frozen=True)
class InductionParams:
    """Parameters of :class:`InductionMotor` (SI): ``M_k`` [N.m] > 0 breakdown (pull-out)
    torque, ``s_k`` in (0, 1) breakdown slip, ``w_sync`` [rad/s] > 0 synchronous speed in the
    motor axis, ``T_e`` [s] > 0 electromagnetic time constant."""

    M_k: float = 400.0
    s_k: float = 0.15
    w_sync: float = 50.0 * math.pi
    T_e: float = 0.01

    def __post_init__(self):
        for k in ("M_k", "w_sync", "T_e"):
            object.__setattr__(self, k, check_positive(k, getattr(self, k)))
        s_k = check_finite("s_k", self.s_k)
        if not 0.0 < s_k < 1.0:
            raise ParameterError("s_k", self.s_k, "must be in (0, 1)")
        object.__setattr__(self, "s_k", s_k)

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("M_k", "s_k", "w_sync", "T_e")}


class InductionMotor:
    """Kloss characteristic with a first-order lag; state ``x = (M,)``."""

    N_STATE = 1

    def __init__(self, params: InductionParams | None = None, **kw):
        self.p = params if params is not None else InductionParams(**kw)

    def static_torque(self, w0) -> float:
        p = self.p
        return kloss_torque(w0, p.M_k, p.s_k, p.w_sync)

    def step(self, x, t: float, h: float, w0: float, w_ref=None) -> np.ndarray:
        """``M(t+h) = M_st + (M - M_st) exp(-h/T_e)`` for ``w0`` held; exact."""
        M = float(x[0])
        Mst = self.static_torque(float(w0))
        return np.array([M + (Mst - M) * -math.expm1(-float(h) / self.p.T_e)])

    def rhs(self, t: float, x, w0: float, w_ref=None, w0dot: float = 0.0) -> np.ndarray:
        return np.array([(self.static_torque(float(w0)) - float(x[0])) / self.p.T_e])

    def torque(self, x) -> float:
        return float(x[0])

    def outputs(self, t: float, x, w0: float, w_ref=None) -> dict:
        """``M0, s, M_st`` at ``t``."""
        return {"M0": float(x[0]), "s": float(slip(float(w0), self.p.w_sync)),
                "M_st": self.static_torque(float(w0))}
