"""Exact piecewise stepping of the nonlinear chain: :class:`PiecewiseStepper`.

Within a mode the chain is linear and the input is linear over a step (first-order hold, as
:func:`torsionchain.stepper.discretize`), so the augmented state ``z = [x, u, 1, u', 0]`` obeys
``z' = Z z`` and ``z(t) = e^{Z t} z(0)`` exactly (Van Loan).  Each guard form ``f`` of the mode is
then the known function ``g(t) = f e^{Z t} z(0)``, and no event is missed:

1. the step is walked on a grid of ``dt = sub_factor / w_max`` (the states at the grid points from
   the powers of ``e^{Z dt}``, one exponential per mode; a last shorter interval takes one more);
2. on each interval the guard is bounded from above by its Taylor polynomial at the interval
   start, ``g(t_k + s) <= c0 + c1 s + c2 s^2 + M s^3`` with ``c_j = f Z^j z_k / j!`` and ``M`` a
   bound of ``|g'''| / 6`` over the interval: the series ``sum |f Z^i z_k| dt^i / i!`` to
   :data:`TAYLOR_ORDER`, its remainder bounded by the weighted infinity norm of ``Z``
   (:class:`_ModeData`); an interval whose bound stays at or below the guard's rounding level
   cannot hold an event, whatever happens inside it (a separation and re-closing included);
3. an interval that is not cleared is bisected (the same bound, re-expanded) until each part is
   cleared, or a form is proven monotone on it with a sign change (then a safeguarded Newton
   iteration on the series locates the root to ``xtol``, 1e-14 s), or the part is ``xtol`` short;
4. the state at the event is ``e^{Z s} z_k``; it is carried into the new mode and the rest of
   the step follows.  The guard at the end of every accepted interval is inside the bound, so a
   piece never ends in a mode its guard contradicts.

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

__all__ = ["PiecewiseStepper", "LINK_NAMES", "TAYLOR_ORDER", "CHUNK"]

LINK_NAMES = ("shaft01", "mesh", "shaft23")
#: Taylor terms of a guard on one grid interval, at least (more where the remainder needs them,
#: :class:`_ModeData`)
TAYLOR_ORDER = 12
#: ... and at most (a heavily damped chain also gets a shorter grid interval: :class:`PiecewiseStepper`)
MAX_ORDER = 48
#: the remainder's share of the guard's own scale ``|f W^-1|_1 |W z|_inf`` where the series stops
TAIL_RTOL = 1e-13
#: grid intervals evaluated at once (the stacked powers of ``e^{Z dt}`` kept per mode: memory
#: ``CHUNK nz^2`` doubles per cached mode)
CHUNK = 64
#: bisection depth below an interval (2^-48 of ``dt``: well below ``xtol``), and nodes of one
#: search (past them the parts left are only checked at their ends: a bound on the work)
MAX_DEPTH = 48
MAX_NODES = 4096


class _ModeData:
    """What the event search needs of one mode: ``e^{Z dt}`` and its powers, the guard forms
    stacked with their Taylor rows ``G[f, i] = f Z^i dt^i / i!`` (``i`` up to :attr:`order`, as
    many as the remainder needs) and the remainder constants ``tailc``."""

    def __init__(self, st: "PiecewiseStepper", mode: tuple):
        m = st.model
        ms = m.mode_system(mode)
        self.ms, self.Z = ms, ms.Z
        dt, nz = st.dt_sub, m.nz
        self.E = st.expm(mode, dt)
        self._P = self.E[None].copy()
        forms, gidx = [], []
        for g in ms.guards:
            gidx.append(np.arange(len(forms), len(forms) + g.forms.shape[0]))
            forms.extend(g.forms)
        self.gidx = gidx
        nf = len(forms)
        self.forms = np.array(forms).reshape(nf, nz)
        self.abs_forms = np.concatenate([g.abs_forms for g in ms.guards]) if nf else np.zeros((0, nz))
        # remainder: |f Z^Q e^{Z s} z| <= |f Z^Q W^-1|_1 e^{mu s} |W z|_inf on the components that
        # enter the dynamics (not a zero column of Z: phi0, unused inputs), with weights W that
        # scale the velocities by 1/w and the inputs to their effect; mu: log-norm of W Z W^-1
        W, mask = self._weights(st, ms.Z)
        Zw = (W[:, None] * ms.Z / np.where(mask, W, 1.0)[None, :])[np.ix_(mask, mask)]
        diag = np.diag(Zw)
        mu = max(float(np.max(diag + np.sum(np.abs(Zw), axis=1) - np.abs(diag))), 0.0) if mask.any() else 0.0
        self.W = np.where(mask, W, 0.0)

        def wnorm(r):
            return np.sum(np.abs(r[:, mask]) / W[mask], axis=1)

        state = self.forms.copy()
        state[:, m.n2:] = 0.0
        scale = wnorm(state)                         # the form's dynamic part (no input, no offset)
        rows = [self.forms.copy()]
        while True:                                  # rows[i] = f Z^i dt^i / i!, i = 0..Q
            Q = len(rows)
            rows.append(rows[-1] @ ms.Z * (dt / Q))
            # sup |g'''|/6 on an interval (grid units) <= sum_{i<Q} C(i,3) |a_i| + tailc |W z|_inf,
            # the Taylor remainder of g''' after Q - 4 terms: C(Q,3) |row_Q W^-1|_1 e^{mu dt}
            tailc = math.comb(Q, 3) * wnorm(rows[-1]) * math.exp(mu * dt)
            if Q >= MAX_ORDER or (Q >= TAYLOR_ORDER and np.all(tailc <= TAIL_RTOL * scale)):
                break
        self.order = Q - 1
        self.tailc = tailc
        self.G = np.stack(rows[:Q], axis=1)          # (nf, Q, nz)
        self.Gflat = self.G.reshape(nf * Q, nz)
        self.binom3 = np.array([math.comb(i, 3) for i in range(Q)], float)

    @staticmethod
    def _weights(st, Z):
        m = st.model
        n2, nz = m.n2, m.nz
        W = np.ones(nz)
        W[m.n:n2] = 1.0 / st.w
        mask = np.ones(nz, bool)
        while True:                                  # components no unmasked row depends on
            dead = mask & ~np.any(Z[mask] != 0.0, axis=0)
            if not dead.any():
                break
            mask &= ~dead
        for i in range(3):                           # (u0, M_N, 1) by their effect, u' one rate below
            col = np.abs(Z[:n2, n2 + i]) * W[:n2]
            W[n2 + i] = col.max() / st.w if col.max() > 0 else 1.0
            W[n2 + 3 + i] = W[n2 + i] / st.w
        return W, mask

    def powers(self, k: int) -> np.ndarray:
        """``e^{Z dt}^1..k`` stacked (extended on demand, ``k <= CHUNK``)."""
        P = self._P
        if P.shape[0] < k:
            Q = np.empty((k, *P.shape[1:]))
            Q[:P.shape[0]] = P
            for j in range(P.shape[0], k):
                Q[j] = self.E @ Q[j - 1]
            self._P = P = Q
        return P[:k]


def _qmax(c1, c2, L):
    """``max_{0 <= s <= L} (c1 s + c2 s^2)`` (elementwise)."""
    end = np.maximum(0.0, c1 * L + c2 * L * L)
    neg = c2 < 0.0
    q = np.where(neg, c2, -1.0)
    s = -c1 / (2.0 * q)
    top = np.where(neg & (s > 0.0) & (s < L), 0.5 * c1 * s, 0.0)
    return np.maximum(end, top)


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
        Grid spacing ``sub_factor / w_max`` of the event search.
    max_cache : int
        Modes whose search data (the powers of ``e^{Z dt}``) are kept, and exponentials of the
        last grid interval kept.
    """

    def __init__(self, model: NonlinearChain, max_events: int = 200, xtol: float = 1e-14,
                 sub_factor: float = 1.0, max_cache: int = 32, max_rate: float = 1e5):
        self.model = model
        self.max_events = int(max_events)
        self.max_rate = float(max_rate)
        self.xtol = float(xtol)
        self.w = model.velocity_scale
        #: grid interval: ``sub_factor`` over the fastest uncoupled frequency, or over a quarter of
        #: the fastest uncoupled damping rate where that is faster (the Taylor series stays short)
        self.dt_sub = sub_factor / max(self.w, 0.25 * model.damping_rate)
        n = model.n
        self._s = np.ones(model.nz)
        self._s[n:2 * n] = 1.0 / self.w
        self._modes: dict = {}
        self._tails: dict = {}
        self.max_cache = int(max_cache)
        names = LINK_NAMES if model.n_links == 3 else tuple(f"link{s}" for s in range(model.n_links))
        self.element_names = names + ("friction",)

    # ------------------------------------------------------------------ exponentials
    def expm(self, mode: tuple, tau: float) -> np.ndarray:
        """``e^{Z tau}`` of ``mode``, with the velocities scaled (as :func:`stepper.discretize`)."""
        Z = self.model.mode_system(mode).Z
        s = self._s
        return expm((s[:, None] * Z / s[None, :]) * tau) / s[:, None] * s[None, :]

    def _data(self, mode) -> _ModeData:
        d = self._modes.get(mode)
        if d is None:
            if len(self._modes) >= self.max_cache:
                self._modes.pop(next(iter(self._modes)))
            d = self._modes[mode] = _ModeData(self, mode)
        return d

    def _tail_expm(self, mode, r: float) -> np.ndarray:
        """``e^{Z r}`` of the last, shorter grid interval (kept: a master repeats its step)."""
        key = (mode, r)
        E = self._tails.get(key)
        if E is None:
            if len(self._tails) >= self.max_cache:
                self._tails.pop(next(iter(self._tails)))
            E = self._tails[key] = self.expm(mode, r)
        return E

    # ------------------------------------------------------------------ guards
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

    @staticmethod
    def _cleared(op, U, tol):
        """Interval cleared: every form (``max``) or one form (``min``) bounded at or below its tol."""
        ok = U <= tol
        return ok.all(axis=-1) if op == "max" else ok.any(axis=-1)

    def _bounds(self, d, A, Wz, L):
        """Upper bounds of each form over ``[0, L]`` (grid units) from its Taylor rows ``A``."""
        M = np.abs(A[..., 3:]) @ d.binom3[3:] + d.tailc * Wz[..., None]
        return A[..., 0] + _qmax(A[..., 1], A[..., 2], L) + M * L ** 3, M

    def _search(self, guard, a, M, tol, L):
        """First ``s`` in ``(0, L]`` (grid units) where ``guard`` is out, for the forms' Taylor
        rows ``a`` (at the interval start) and ``|g'''|/6 <= M`` on the interval; None if none."""
        deriv = [np.polynomial.polynomial.polyder(ai, j) / math.factorial(j) for ai in a for j in (1, 2)]
        nf = a.shape[0]
        lmin = 0.25 * self.xtol / self.dt_sub
        stack = [(0.0, L, 0)]
        nodes = 0
        while stack:
            lo, hi, depth = stack.pop()
            nodes += 1
            w = hi - lo
            c0 = np.array([np.polynomial.polynomial.polyval(lo, ai) for ai in a])
            c1 = np.array([np.polynomial.polynomial.polyval(lo, deriv[2 * f]) for f in range(nf)])
            c2 = np.array([np.polynomial.polynomial.polyval(lo, deriv[2 * f + 1]) for f in range(nf)])
            U = c0 + _qmax(c1, c2, w) + M * w ** 3
            if self._cleared(guard.op, U, tol):
                continue
            vb = np.array([np.polynomial.polynomial.polyval(hi, ai) for ai in a])
            inc = (c1 > 0.0) & (c1 + 2.0 * c2 * w - 3.0 * M * w * w > 0.0)
            dec = (c1 < 0.0) & (c1 + 2.0 * c2 * w + 3.0 * M * w * w < 0.0)
            if np.all(inc | dec) and (guard.op == "max" or np.all(inc)):
                crossing = inc & (vb > tol)
                if guard.op == "min" and not crossing.all():
                    continue                         # a form stays in: the guard does not leave
                if guard.op == "max" and not crossing.any():
                    continue
                roots = [self._root(a[f], lo, hi) for f in np.flatnonzero(crossing)]
                return max(roots) if guard.op == "min" else min(roots)
            if w <= lmin or depth >= MAX_DEPTH or nodes >= MAX_NODES:
                if self._out(guard, vb, tol):
                    return hi
                continue
            mid = 0.5 * (lo + hi)
            stack.append((mid, hi, depth + 1))
            stack.append((lo, mid, depth + 1))
        return None

    def _root(self, a, lo, hi):
        """Root of the increasing series ``sum a_i s^i`` in ``[lo, hi]`` (``lo`` when it is past it)."""
        P = np.polynomial.polynomial
        da = P.polyder(a)
        flo = P.polyval(lo, a)
        if flo >= 0.0:
            return lo
        tol = 0.25 * self.xtol / self.dt_sub
        s = hi
        for _ in range(100):
            f = P.polyval(s, a)
            if f > 0.0:
                hi = s
            elif f < 0.0:
                lo = s
            else:
                return s
            d = P.polyval(s, da)
            nxt = s - f / d if d > 0.0 else math.nan
            if not (lo < nxt < hi):
                nxt = 0.5 * (lo + hi)
            if abs(nxt - s) <= tol or hi - lo <= tol:
                return nxt
            s = nxt
        return s

    def _first_event(self, mode, d, z, H):
        """``(tau, guard, z_event)`` of the first event in ``[0, H]``, or None."""
        ms = d.ms
        if not ms.guards:
            return None
        dt = self.dt_sub
        tol = d.abs_forms @ np.abs(z) + 1e-300
        if not np.all(d.forms @ z < -tol):           # every form clearly inside: none leaves at once
            for g, gi in zip(ms.guards, d.gidx):
                if self._immediate(g, ms.Z, z, dt, tol[gi]):
                    return 0.0, g, z
        K = math.floor(H / dt)
        r = max(H - K * dt, 0.0)
        zk, t = z, 0.0
        nz = z.size
        while True:
            kc = min(K, CHUNK)
            last = kc == K                           # this chunk ends with the shorter interval
            tail = last and r > 0.0
            starts = np.empty((kc + tail, nz))
            starts[0] = zk
            if kc:
                ends = d.powers(kc) @ zk
                starts[1:] = ends if tail else ends[:-1]
            lens = np.ones(kc + tail)
            if tail:
                lens[-1] = r / dt
            A = (starts @ d.Gflat.T).reshape(starts.shape[0], -1, d.order + 1)
            Wz = np.max(np.abs(starts) * d.W, axis=1)
            U, M = self._bounds(d, A, Wz, lens[:, None])
            bad = np.zeros(starts.shape[0], bool)
            for g, gi in zip(ms.guards, d.gidx):
                bad |= ~self._cleared(g.op, U[:, gi], tol[gi])
            for k in np.flatnonzero(bad):
                best = None
                for g, gi in zip(ms.guards, d.gidx):
                    s = self._search(g, A[k, gi], M[k, gi], tol[gi], lens[k])
                    if s is not None and (best is None or s < best[0]):
                        best = (s, g)
                if best is not None:
                    s, g = best
                    ze = self.expm(mode, s * dt) @ starts[k]
                    return t + (k + s) * dt, g, ze
            if last:
                return None
            zk, t, K = ends[-1], t + kc * dt, K - kc

    def _advance(self, mode, d, z, H):
        """``e^{Z H} z`` as the search walked it: the grid powers, then the shorter interval."""
        dt = self.dt_sub
        K = math.floor(H / dt)
        r = max(H - K * dt, 0.0)
        while K > 0:
            kc = min(K, CHUNK)
            z = d.powers(kc)[-1] @ z
            K -= kc
        return self._tail_expm(mode, r) @ z if r > 0.0 else z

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
        mode = tuple(int(v) for v in mode)
        t, events, frozen = 0.0, [], False
        cap = min(self.max_events, 8 + math.ceil(self.max_rate * h))
        while True:
            H = h - t
            z = m.augment(x, u0 + du * t, du)
            if H <= 0.0:
                return x, mode, events
            if frozen:
                return m.project((self.expm(mode, H) @ z)[:m.n2], mode), mode, events
            d = self._data(mode)
            ev = self._first_event(mode, d, z, H)
            if ev is None:
                return m.project(self._advance(mode, d, z, H)[:m.n2], mode), mode, events
            tau, g, ze = ev
            x, new, info = self._transition(mode, g, ze)
            events.append(dict(time=t0 + t + tau, element=self.element_names[g.element],
                               before=mode[g.element], after=new[g.element], **info))
            mode, t = new, t + tau
            if len(events) >= cap:
                frozen = True
                events.append(dict(time=t0 + t, element="chatter", before=len(events), after=len(events)))
