"""The chain with backlash and friction as a set of linear modes.

Coordinates (both systems): ``y = (phi_0, theta_1..theta_N)`` with ``theta_s = phi_s - phi_0``
(eq 12) and their rates ``v``; the state is ``x = [y, v]``.  The fixed-end system (eqs 13-14)
prescribes ``phi_0'' = eps0`` (input 0); the free system (eq 11) drives the rotor with ``M0``.
Input 1 is the generalized drag ``M_N`` on the last body; a constant third input 1 carries the
affine terms (the gap offsets and the Coulomb torque).

A *mode* is a tuple: one entry per link (``+1`` contact forward, ``0`` in the gap, ``-1``
contact backward; a link without a gap is always ``+1`` with zero offset) and one for the
friction body (``+1``/``-1`` sliding, ``0`` stuck).  In each mode the chain is linear:

* link ``s`` in contact ``m = ±1``: reduced torque ``c*_s (e_s - m g_s) + b*_s e_s'`` with
  ``e_s = phi_{s+1} - phi_s`` and the reduced half gap ``g_s = (b_s / 2) / d_s`` (eq 2);
  in the gap: no torque;
* sliding ``sigma = ±1`` on body ``k``: ``-bv* w_k - sigma Mf*`` (eq 9: ``Mf* = Mf / i_0k``,
  ``bv* = bv / i_0k^2``); stuck: ``phi_k'' = 0``.

Each mode's guards are *event functions* ``E = max`` (or ``min``) of linear forms of the
augmented state ``z = [x, u, u']``; the mode is left when ``E`` crosses 0 upwards.  Only numpy
is imported.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import numpy as np

from ..chain import Chain
from ..params import ParameterError
from .links import Backlash, Friction

__all__ = ["NonlinearChain", "Guard", "ModeSystem"]

SYSTEMS = ("fixed-end", "free")
#: a total gap below this, reduced to the motor axis [rad], is no gap: the link is the linear
#: spring-damper (MSL ``ElastoBacklash``: "if b < 1e-10 rad the backlash is ignored"), so the
#: linear chain is the limit of a vanishing gap also for a damped link (whose one-sided contact
#: force would otherwise separate the flanks at any gap)
MIN_GAP = 1e-10


@dataclass(frozen=True)
class Guard:
    """Leave the mode when ``op(forms @ z)`` crosses 0 upwards; ``target`` is the new entry of
    ``element``'s mode (``None``: decided at the event, friction at zero speed)."""

    element: int            # link index, or n_links for the friction body
    forms: np.ndarray       # (k, nz)
    op: str                 # "max" or "min"
    target: int | None
    #: ``1e-11 |forms|``: the rounding level of each form is ``abs_forms @ |z|``
    abs_forms: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "abs_forms", 1e-11 * np.abs(self.forms))


@dataclass(frozen=True)
class ModeSystem:
    """One mode: ``x' = A x + B [u, 1]`` and its augmented matrix ``Z`` on ``z = [x, u, 1, u', 0]``."""

    mode: tuple
    A: np.ndarray
    B: np.ndarray
    Z: np.ndarray
    guards: tuple


class NonlinearChain:
    """A reduced chain with backlash in its links and friction with stiction on one body.

    Parameters
    ----------
    chain : Chain
        The linear chain (eqs 1-8); a four-mass chain (3 links) if any gap is set.
    backlash : Backlash or LinkGaps, optional
        :class:`Backlash` for a four-mass chain, :class:`LinkGaps` (one gap per link) for any chain.
    friction : Friction, optional
    system : {"fixed-end", "free"}
    """

    def __init__(self, chain: Chain, backlash: Backlash | None = None, friction: Friction | None = None,
                 system: str = "fixed-end"):
        if system not in SYSTEMS:
            raise ParameterError("system", system, f"must be one of {SYSTEMS}")
        self.chain, self.system = chain, system
        self.backlash = backlash or Backlash()
        self.friction = friction or Friction()
        n, N = chain.n_bodies, chain.n_links
        gaps = tuple(self.backlash.gaps)
        if len(gaps) != N:
            if not self.backlash.is_zero:
                raise ParameterError("backlash", self.backlash, f"gives {len(gaps)} gaps for a chain of {N} "
                                                                "links (Backlash: four-mass; LinkGaps: one per link)")
            gaps = (0.0,) * N
        gaps = np.array(gaps, float)
        #: reduced half gaps g_s [rad on the motor axis]
        red = gaps / chain.link_factor
        self.half_gap = np.where(red < MIN_GAP, 0.0, 0.5 * red)
        self.gap_links = tuple(int(s) for s in np.flatnonzero(self.half_gap > 0))
        f = self.friction
        self.fbody = 0 if f.on == "rotor" else N
        if f.on == "rotor" and system == "fixed-end" and not f.is_zero:
            raise ParameterError("friction.on", f.on, "rotor friction needs the torque-driven free system "
                                 "(the fixed-end rotor motion is prescribed)")
        r = chain.ratio[self.fbody]
        self.Mf, self.Mst, self.bv = f.Mf / r, f.Mst / r, f.bv / r**2   # eq 9, reduced
        self.n, self.n_links = n, N
        self.n2, self.m = 2 * n, 3                  # state size; inputs (u0, M_N, 1)
        self.nz = self.n2 + 2 * self.m
        P = np.eye(n)
        P[1:, 0] = 1.0                              # phi = P y
        self.P = P
        self.T = np.kron(np.eye(2), P)              # [phi, w] = T [y, v]
        self.Tinv = np.linalg.inv(self.T)
        self._cache = {}

    # ------------------------------------------------------------------ properties
    @property
    def is_linear(self) -> bool:
        """No gap and no friction: the paper's linear chain (solvers take the linear path)."""
        return not self.gap_links and self.friction.is_zero

    @property
    def velocity_scale(self) -> float:
        """Highest uncoupled frequency [rad/s] (scales the velocities before the exponential)."""
        ch = self.chain
        k = np.zeros(self.n)
        k[:-1] += ch.c
        k[1:] += ch.c
        return float(np.sqrt(np.max(k / ch.J)))

    @property
    def damping_rate(self) -> float:
        """Highest uncoupled damping rate ``(b*_{s-1} + b*_s + bv*) / J*`` [1/s]: with heavy damping
        the fastest decay of a mode, which can exceed :attr:`velocity_scale`."""
        ch = self.chain
        d = np.zeros(self.n)
        d[:-1] += ch.b
        d[1:] += ch.b
        d[self.fbody] += self.bv
        return float(np.max(d / ch.J))

    def input_names(self) -> tuple:
        return ("eps0", "M_N") if self.system == "fixed-end" else ("M0", "M_N")

    def default_mode(self) -> tuple:
        return (1,) * self.n_links + (1,)

    # ------------------------------------------------------------------ linear forms on z
    def _link_rows(self, s: int):
        """Rows on ``y`` giving ``e_s`` (and on ``v`` giving ``e_s'``)."""
        r = np.zeros(self.n)
        r[s + 1], r[s] = 1.0, -1.0
        return r @ self.P

    def _form(self, y=None, v=None, u=None, const=0.0) -> np.ndarray:
        z = np.zeros(self.nz)
        n = self.n
        if y is not None:
            z[:n] = y
        if v is not None:
            z[n:2 * n] = v
        if u is not None:
            z[2 * n:2 * n + 2] = u
        z[2 * n + 2] = const
        return z

    def link_torque_form(self, s: int, m: int) -> np.ndarray:
        """Reduced torque of link ``s`` in contact ``m``: ``c*(e - m g) + b* e'``."""
        ch, re = self.chain, self._link_rows(s)
        return self._form(ch.c[s] * re, ch.b[s] * re, const=-ch.c[s] * m * self.half_gap[s])

    def load_form(self, s: int, m: int) -> np.ndarray:
        """Reduced torque of link ``s`` with its mode entry ``m``: zero in a gap, else
        :meth:`link_torque_form` (a link without a gap has no offset whatever ``m``)."""
        gap = s in self.gap_links
        if gap and m == 0:
            return np.zeros(self.nz)
        return self.link_torque_form(s, m if gap else 0)

    def deflection_form(self, s: int, offset: float = 0.0) -> np.ndarray:
        return self._form(self._link_rows(s), const=-offset)

    def speed_form(self, k: int) -> np.ndarray:
        """Absolute speed ``w_k`` of body ``k``."""
        return self._form(v=self.P[k])

    def held_torque_form(self, mode: tuple) -> np.ndarray:
        """Generalized torque on the friction body from the links and the loads, friction excluded."""
        k, z = self.fbody, np.zeros(self.nz)
        for s in range(self.n_links):
            if s == k:          # body k is the left end of link s: +torque
                z += self.load_form(s, mode[s])
            elif s + 1 == k:
                z -= self.load_form(s, mode[s])
        if k == self.n - 1:
            z[2 * self.n + 1] += 1.0                # M_N
        if k == 0 and self.system == "free":
            z[2 * self.n] += 1.0                    # M0
        return z

    # ------------------------------------------------------------------ per-mode systems
    def mode_system(self, mode: tuple) -> ModeSystem:
        """The linear system and the guards of ``mode`` (cached)."""
        mode = tuple(int(v) for v in mode)
        ms = self._cache.get(mode)
        if ms is None:
            ms = self._cache[mode] = self._build(mode)
        return ms

    def _absolute(self, mode):
        """``(A, B)`` in absolute coordinates ``[phi, w]``, inputs ``(u0, M_N, 1)``."""
        ch, n = self.chain, self.n
        K, D, F = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, 3))
        for s in range(self.n_links):
            m = mode[s] if s in self.gap_links else 0
            if s in self.gap_links and m == 0:
                continue
            idx = np.array([s, s + 1])
            K[np.ix_(idx, idx)] += ch.c[s] * np.array([[1, -1], [-1, 1]])
            D[np.ix_(idx, idx)] += ch.b[s] * np.array([[1, -1], [-1, 1]])
            off = ch.c[s] * m * self.half_gap[s]    # torque c*(e - m g): body s+1 gets + c m g
            F[s + 1, 2] += off
            F[s, 2] -= off
        F[n - 1, 1] += 1.0
        if self.system == "free":
            F[0, 0] += 1.0
        k, sig = self.fbody, mode[-1]
        if sig != 0:
            D[k, k] += self.bv
            F[k, 2] -= sig * self.Mf if self.friction.has_events else 0.0
        Minv = 1.0 / ch.J
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        A[n:, :n] = -Minv[:, None] * K
        A[n:, n:] = -Minv[:, None] * D
        B = np.zeros((2 * n, 3))
        B[n:] = Minv[:, None] * F
        if self.system == "fixed-end":              # phi_0'' = eps0 (eq 12)
            A[n] = 0.0
            B[n] = (1.0, 0.0, 0.0)
        if self.friction.has_events and sig == 0:   # stuck: phi_k'' = 0
            A[n + k] = 0.0
            B[n + k] = 0.0
        return A, B

    def _build(self, mode) -> ModeSystem:
        Aa, Ba = self._absolute(mode)
        A = self.Tinv @ Aa @ self.T
        # no link or friction force depends on phi0 itself (forces act on angle differences and
        # speeds), so phi0's column is zero; the product leaves about eps c / J there, which would
        # make the unbounded rotor angle a component the dynamics depend on (as the C stepper says)
        A[:, 0] = 0.0
        B = self.Tinv @ Ba
        n2, m = self.n2, self.m
        Z = np.zeros((self.nz, self.nz))
        Z[:n2, :n2] = A
        Z[:n2, n2:n2 + m] = B
        Z[n2:n2 + m, n2 + m:] = np.eye(m)
        return ModeSystem(mode, A, B, Z, tuple(self._guards(mode)))

    def _guards(self, mode):
        for s in self.gap_links:
            g, m, c = self.half_gap[s], mode[s], self.chain.c[s]
            up, dn = self.link_torque_form(s, 1) / c, self.link_torque_form(s, -1) / c   # in rad, as e
            if m == 1:       # contact forward while e > g and the torque pushes (> 0)
                yield Guard(s, np.array([-self.deflection_form(s, g), -up]), "max", 0)
            elif m == -1:
                yield Guard(s, np.array([self.deflection_form(s, -g), dn]), "max", 0)
            else:
                yield Guard(s, np.array([self.deflection_form(s, g), up]), "min", 1)
                yield Guard(s, np.array([-self.deflection_form(s, -g), -dn]), "min", -1)
        if self.friction.has_events:
            e, sig = self.n_links, mode[-1]
            if sig != 0:
                yield Guard(e, np.array([-sig * self.speed_form(self.fbody)]), "max", None)
            else:
                th = self.held_torque_form(mode)
                yield Guard(e, np.array([th + self._form(const=-self.Mst)]), "max", 1)
                yield Guard(e, np.array([-th + self._form(const=-self.Mst)]), "max", -1)

    # ------------------------------------------------------------------ state helpers
    def augment(self, x, u, du) -> np.ndarray:
        """``z = [x, u, 1, u', 0]``."""
        return np.concatenate((x, u, (1.0,), du, (0.0,)))

    def initial_mode(self, x, u) -> tuple:
        """The mode a state is in (links by their deflection and torque; friction by speed and
        held torque).  A state exactly at a gap edge starts in the gap; the stepper's first
        events settle it."""
        z = self.augment(np.asarray(x, float), np.asarray(u, float), np.zeros(2))
        mode = list(self.default_mode())
        for s in self.gap_links:
            g = self.half_gap[s]
            e = self.deflection_form(s) @ z
            mode[s] = 1 if (e > g and self.link_torque_form(s, 1) @ z > 0) else (
                -1 if (e < -g and self.link_torque_form(s, -1) @ z < 0) else 0)
        if self.friction.has_events:
            w = self.speed_form(self.fbody) @ z
            th = self.held_torque_form(tuple(mode)) @ z
            mode[-1] = int(np.sign(w)) if w != 0 else (0 if abs(th) <= self.Mst else int(np.sign(th)))
        return tuple(mode)

    def project(self, x, mode) -> np.ndarray:
        """Set the stuck body's absolute speed to exactly 0."""
        if not (self.friction.has_events and mode[-1] == 0):
            return x
        x = x.copy()
        n, k = self.n, self.fbody
        if k == 0:
            x[n + 1:] += x[n]
            x[n] = 0.0
        else:
            x[n + k] = -x[n]
        return x

