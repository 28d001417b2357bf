"""Exact piecewise stepping of the nonlinear chain: :class:`PiecewiseStepper` (issue #14).

Within a mode the chain is linear and the input is linear over a step (first-order hold, as
:func:`torsionchain.stepper.discretize`), so the augmented state ``z = [x, u, 1, u', 0]`` obeys
``z' = Z z`` and ``z(t) = e^{Z t} z(0)`` exactly (Van Loan).  In a step:

1. the guards of the current mode are evaluated on a sub-grid finer than the fastest mode
   (``dt_sub = 0.5 / w_max``), from the powers of ``e^{Z dt_sub}``;
2. the first sub-interval where a guard turns positive brackets the event; a safeguarded Newton
   iteration on the exact expression ``g(e^{Z s} z_a)`` (derivative ``g Z e^{Z s} z_a``) locates
   it to ``xtol`` (1e-14 s);
3. the state at the event is carried into the new mode and the rest of the step follows.

A guard that is zero at the start of a mode counts only if its right derivative points out of
the mode, so a new mode is never left at once by rounding.  More than ``max_events`` events in
one step, or more than ``max_rate`` per second (chattering), freeze the mode for the rest of the
step and add a ``"chatter"`` event: the loop always ends.  Only numpy is imported.
"""
from __future__ import annotations

import math

import numpy as np

from ..linalg import expm
from .model import NonlinearChain

__all__ = ["PiecewiseStepper", "LINK_NAMES"]

LINK_NAMES = ("shaft01", "mesh", "shaft23")


class PiecewiseStepper:
    """Steps a :class:`NonlinearChain` exactly, events included.

    Parameters
    ----------
    model : NonlinearChain
    max_events : int
        Events allowed in one step before the mode is frozen for its rest (reported).
    max_rate : float
        Events allowed per second of simulated time: a step ``h`` allows at most
        ``min(max_events, 8 + ceil(max_rate h))``.
    xtol : float
        Event location tolerance [s].
    sub_factor : float
        Sub-grid spacing ``sub_factor / w_max`` for bracketing the events.
    """

    def __init__(self, model: NonlinearChain, max_events: int = 200, xtol: float = 1e-14,
                 sub_factor: float = 0.5, max_cache: int = 32, max_rate: float = 1e5):
        self.model = model
        self.max_events = int(max_events)
        self.max_rate = float(max_rate)
        self.xtol = float(xtol)
        self.w = model.velocity_scale
        self.dt_sub = sub_factor / self.w
        n = model.n
        self._s = np.ones(model.nz)
        self._s[n:2 * n] = 1.0 / self.w
        self._grid_cache: dict = {}
        self.max_cache = int(max_cache)
        names = LINK_NAMES if model.n_links == 3 else tuple(f"link{s}" for s in range(model.n_links))
        self.element_names = names + ("friction",)

    # ------------------------------------------------------------------ exponentials
    def expm(self, mode: tuple, tau: float) -> np.ndarray:
        """``e^{Z tau}`` of ``mode``, with the velocities scaled (as :func:`stepper.discretize`)."""
        Z = self.model.mode_system(mode).Z
        s = self._s
        return expm((s[:, None] * Z / s[None, :]) * tau) / s[:, None] * s[None, :]

    def _grid(self, mode, H, cache: bool = True):
        """``(E_sub^1..E_sub^K stacked, e^{Z H}, dt_sub)`` for a segment ``H`` (full steps cached)."""
        key = (mode, float(H))
        hit = self._grid_cache.get(key) if cache else None
        if hit is not None:
            return hit
        K = max(1, math.ceil(H / self.dt_sub - 1e-9))
        E1 = self.expm(mode, H / K)
        P = np.empty((K, E1.shape[0], E1.shape[1]))
        P[0] = E1
        for k in range(1, K):
            P[k] = E1 @ P[k - 1]
        out = (P, self.expm(mode, H), H / K)
        if not cache:
            return out
        if len(self._grid_cache) >= self.max_cache:
            self._grid_cache.pop(next(iter(self._grid_cache)))
        self._grid_cache[key] = out
        return out

    # ------------------------------------------------------------------ guards
    @staticmethod
    def _value(guard, z):
        v = guard.forms @ z
        return float(v.max() if guard.op == "max" else v.min())

    @staticmethod
    def _tols(guard, z):
        """Rounding level of each form at ``z``."""
        return guard.abs_forms @ np.abs(z) + 1e-300

    @staticmethod
    def _out(guard, v, tol):
        """Is the guard clearly out (each form compared with its own rounding level)?"""
        big = v > tol
        return big.any(axis=-1) if guard.op == "max" else big.all(axis=-1)

    def _immediate(self, guard, Z, z, dt, tol):
        """Is ``guard`` out of its mode right after the start (value, or zero value and outward slope)?"""
        v = guard.forms @ z
        if self._out(guard, v, tol):
            return True
        lo = v < -tol
        if lo.any() if guard.op == "min" else lo.all():
            return False
        d = guard.forms @ (Z @ z)
        near = np.abs(v) <= tol
        w = np.where(near, d * dt, v)              # forms at zero count by their slope
        return bool(self._out(guard, w, tol))

    def _locate(self, mode, guard, Z, z0, a, b, za, zb):
        """Root of ``guard`` on ``e^{Z s} z0``, ``s`` in ``(a, b]`` (positive at ``b``): ``(s, z(s))``.

        Every iterate is propagated from the segment start ``z0`` (no accumulated sub-steps)."""
        fa = min(self._value(guard, za), 0.0)
        fb = self._value(guard, zb)
        zs = zb
        sig = b - fb * (b - a) / (fb - fa) if fb > fa else 0.5 * (a + b)
        for _ in range(100):
            sig = min(max(sig, a), b)
            zs = self.expm(mode, sig) @ z0
            v = guard.forms @ zs
            f = v.max() if guard.op == "max" else v.min()
            j = int(np.argmax(v) if guard.op == "max" else np.argmin(v))
            d = float(guard.forms[j] @ (Z @ zs))
            if f > 0:
                b = sig
            else:
                a = sig
            if f == 0.0 or b - a <= self.xtol:
                return sig, zs
            nxt = sig - f / d if d != 0.0 else math.nan
            if abs(nxt - sig) <= 0.25 * self.xtol:
                return nxt, self.expm(mode, nxt) @ z0
            sig = nxt if (a < nxt < b) else 0.5 * (a + b)
        return sig, zs

    def _first_event(self, mode, ms, z, H, cache):
        """``(tau, guard, z_event)`` of the first event in ``[0, H]``, or None."""
        if not ms.guards:
            return None
        P, _, dt = self._grid(mode, H, cache)
        tols = [self._tols(g, z) for g in ms.guards]
        for g, tol in zip(ms.guards, tols):
            if self._immediate(g, ms.Z, z, dt, tol):
                return 0.0, g, z
        Zs = (P.reshape(-1, z.size) @ z).reshape(-1, z.size)   # states at the sub-grid points 1..K
        best = None
        for g, tol in zip(ms.guards, tols):
            hit = self._out(g, Zs @ g.forms.T, tol)
            if not hit.any():
                continue
            k = int(hit.argmax())                    # the first sub-grid point past the event
            if best is not None and k > best[0]:
                continue
            za = z if k == 0 else Zs[k - 1]
            tau, ze = self._locate(mode, g, ms.Z, z, k * dt, (k + 1) * dt, za, Zs[k])
            if best is None or tau < best[1]:
                best = (k, tau, g, ze)
        return None if best is None else best[1:]

    # ------------------------------------------------------------------ transitions
    def _transition(self, mode, guard, z):
        m = self.model
        new = list(mode)
        target = guard.target
        info = {}
        if guard.element == m.n_links:               # friction
            if target is None:                       # zero speed: stick or reverse
                th = float(m.held_torque_form(mode) @ z)
                target = 1 if th > m.Mst else (-1 if th < -m.Mst else 0)
                info["held_torque"] = th * m.chain.ratio[m.fbody]
        else:
            s = guard.element
            rate = float(m._form(v=m._link_rows(s)) @ z)
            info["rate"] = rate * m.chain.link_factor[s]          # physical e' [m/s or rad/s]
        new[guard.element] = target
        new = tuple(new)
        x = m.project(z[:m.n2], new)
        info["state"] = x.tolist()
        return x, new, info

    # ------------------------------------------------------------------ step
    def step(self, x, mode, u0, u1, h: float, t0: float = 0.0):
        """Advance ``x`` in ``mode`` over ``h`` with the input linear from ``u0`` to ``u1``.

        Returns ``(x, mode, events)``; each event is a dict ``time`` (``t0`` + offset), ``element``,
        ``before``, ``after`` (the element's mode entries) and, for a link, ``rate`` (its physical
        deflection rate at the event: the impact speed at a closing), for friction ``held_torque``
        (physical, at zero speed); ``state``: ``x`` after the event.
        """
        m = self.model
        x = np.asarray(x, float)
        u0 = np.asarray(u0, float)
        du = (np.asarray(u1, float) - u0) / h
        mode = tuple(mode)
        t, events, frozen = 0.0, [], False
        cap = min(self.max_events, 8 + math.ceil(self.max_rate * h))
        while True:
            H = h - t
            ms = m.mode_system(mode)
            z = m.augment(x, u0 + du * t, du)
            ev = None if (frozen or H <= 0.0) else self._first_event(mode, ms, z, H, t == 0.0)
            if ev is None:
                if H > 0.0:
                    E = self._grid(mode, H, t == 0.0)[1] if (ms.guards and not frozen and t == 0.0) else self.expm(mode, H)
                    x = m.project((E @ z)[:m.n2], mode)
                return x, mode, events
            tau, g, ze = ev
            x, new, info = self._transition(mode, g, ze)
            events.append(dict(time=t0 + t + tau, element=self.element_names[g.element],
                               before=mode[g.element], after=new[g.element], **info))
            mode, t = new, t + tau
            if len(events) >= cap:
                frozen = True
                events.append(dict(time=t0 + t, element="chatter", before=len(events), after=len(events)))
