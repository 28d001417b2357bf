"""Exact discretization of the chain: the stepper the FMUs use.

For ``x' = A x + Bu u`` with the input held constant (zero-order hold, ``"zoh"``)
or linear (first-order hold, ``"foh"``) over a step ``h``, the state at the end of
the step is exact (up to rounding) for any ``h``:

``x_{k+1} = Phi x_k + G0 u_k + G1 u_{k+1}``,

from one matrix exponential of the Van Loan block matrix
``[[A h, Bu h, 0], [0, 0, I], [0, 0, 0]]``, whose blocks are
``Phi = e^{Ah}``, ``Gamma = int_0^h e^{A s} ds Bu`` and
``Lambda = int_0^h e^{A s} (1 - s/h) ds Bu``;  ``G0 = Gamma - Lambda``, ``G1 = Lambda``
for the linear hold and ``G0 = Gamma``, ``G1 = 0`` for the constant hold.

The velocities are scaled by the highest uncoupled frequency before the
exponential, so the matrix is balanced even for the stiff mesh mode
(≈ 29 000 rad/s in the paper's example).  Only numpy is imported.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import TorsionchainError
from .linalg import expm
from .timeresp import TimeResponse

__all__ = ["Discretization", "discretize", "ExactStepper", "ChainResponse", "simulate"]

HOLDS = ("zoh", "foh")


@dataclass(frozen=True)
class Discretization:
    """``x_{k+1} = Phi x_k + G0 u_k + G1 u_{k+1}`` for one step ``h``."""

    h: float
    hold: str
    Phi: np.ndarray
    G0: np.ndarray
    G1: np.ndarray
    #: ``[Phi | G0]``: a zero-order-hold step is one product with ``[x, u]``
    PhiG0: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "PhiG0", np.hstack([self.Phi, self.G0]))


def _velocity_scale(A: np.ndarray) -> float:
    n = A.shape[0] // 2
    stiff = np.abs(np.diag(A[n:, :n]))
    w = float(np.sqrt(stiff.max())) if stiff.size and stiff.max() > 0 else 1.0
    return w if np.isfinite(w) and w > 0 else 1.0


def discretize(A, Bu, h: float, hold: str = "foh") -> Discretization:
    """Exact discretization of ``x' = A x + Bu u`` over a step ``h`` (see module docstring).

    ``A`` must be a second-order system in first-order form, state ``[x, x']``.
    """
    if hold not in HOLDS:
        raise ValueError(f"hold = {hold!r}: must be one of {HOLDS}")
    h = float(h)
    if not (np.isfinite(h) and h > 0):
        raise ValueError(f"step size h = {h!r}: must be finite and > 0")
    A = np.asarray(A, dtype=float)
    Bu = np.asarray(Bu, dtype=float)
    n2, m = Bu.shape
    n = n2 // 2
    w = _velocity_scale(A)
    s = np.concatenate([np.ones(n), np.full(n, 1.0 / w)])  # z = S x, velocities / w
    As = s[:, None] * A / s[None, :]
    Bs = s[:, None] * Bu
    big = np.zeros((n2 + 2 * m, n2 + 2 * m))
    big[:n2, :n2] = As * h
    big[:n2, n2:n2 + m] = Bs * h
    big[n2:n2 + m, n2 + m:] = np.eye(m)
    E = expm(big)
    Phi = E[:n2, :n2] / s[:, None] * s[None, :]
    Gam = E[:n2, n2:n2 + m] / s[:, None]
    Lam = E[:n2, n2 + m:] / s[:, None]
    if hold == "foh":
        return Discretization(h, hold, Phi, Gam - Lam, Lam)
    return Discretization(h, hold, Phi, Gam, np.zeros_like(Gam))


class ExactStepper:
    """Steps ``x' = A x + Bu u`` exactly, with a cache of discretizations per step size.

    Step sizes that agree to ``rtol`` share one discretization: some FMI masters send
    steps that differ in the last bit.

    Parameters
    ----------
    system : FreeSystem or FixedEndSystem (anything with ``state_space()``)
    hold : {"foh", "zoh"}
    rtol : float
        Relative tolerance for reusing a cached step size.
    max_cache : int
        Oldest entries are dropped beyond this many step sizes.
    """

    def __init__(self, system, hold: str = "foh", rtol: float = 1e-12, max_cache: int = 64):
        if hold not in HOLDS:
            raise ValueError(f"hold = {hold!r}: must be one of {HOLDS}")
        self.system = system
        self.hold = hold
        self.A, self.Bu = system.state_space()
        self.rtol = float(rtol)
        self.max_cache = int(max_cache)
        self._cache: dict = {}
        self._last = (None, None)              # (h, its discretization) of the last lookup

    def discretization(self, h: float) -> Discretization:
        if h == self._last[0]:                 # the usual case: the same step again
            return self._last[1]
        for key, d in self._cache.items():
            if abs(key - h) <= self.rtol * max(abs(h), abs(key)):
                self._last = (h, d)
                return d
        d = discretize(self.A, self.Bu, h, self.hold)
        self._store(h, d)
        self._last = (h, d)                    # no earlier key matched h, so this is its first match
        return d

    def _store(self, h: float, d: Discretization) -> None:
        """Append ``h`` to the cache, dropping the oldest entry beyond ``max_cache``."""
        if len(self._cache) >= self.max_cache:
            self._cache.pop(next(iter(self._cache)))
        self._cache[float(h)] = d

    def adopt(self, other: "ExactStepper", keys) -> None:
        """Cache the step sizes ``keys`` in this order, taking ``other``'s discretizations where it
        has the same system, hold and key (they would be recomputed bit for bit), computing the rest."""
        same = (other is not None and other.hold == self.hold and np.array_equal(other.A, self.A)
                and np.array_equal(other.Bu, self.Bu))
        for h in keys:
            d = other._cache.get(float(h)) if same else None   # noqa: SLF001
            if d is None:
                self.discretization(float(h))
            else:
                self._store(h, d)
        self._last = (None, None)

    def cache_keys(self) -> list:
        """The cached step sizes in insertion order (which decides future reuse; FMU state saves it)."""
        return [float(k) for k in self._cache]

    def step(self, x, u0, u1, h: float) -> np.ndarray:
        """State after a step ``h`` from ``x`` with inputs ``u0`` at its start and ``u1`` at its end."""
        d = self.discretization(h)
        if self.hold == "zoh":                 # G1 = 0
            return d.PhiG0 @ np.concatenate((x, u0))
        return d.Phi @ x + d.G0 @ np.asarray(u0, float) + d.G1 @ np.asarray(u1, float)


class ChainResponse(TimeResponse):
    """A simulated response of a chain system: a :class:`~torsionchain.timeresp.TimeResponse`
    whose ``states`` are ``[x, xdot]``.

    ``x`` are the coordinates (``theta1..N`` of the fixed-end system, ``phi0..N`` of the free
    one) [rad], ``xdot`` their rates [rad/s] (labels ``dtheta1..N`` / ``dphi0..N``); ``inputs``
    are labelled with the system's ``input_names``; ``system`` is the system simulated.
    """

    def __init__(self, time, x, xdot, inputs, system, *, outputs=None, output_labels=None, title=None,
                 info=None):
        n = np.shape(x)[1]
        fixed = getattr(system, "kind", "") == "fixed-end"
        first, name = (1, "theta") if fixed else (0, "phi")
        labels = [f"{name}{s}" for s in range(first, first + n)] + [f"d{name}{s}" for s in range(first, first + n)]
        super().__init__(time, outputs, output_labels, states=np.hstack([x, xdot]), state_labels=labels,
                         inputs=inputs, input_labels=None if inputs is None else system.input_names,
                         title=type(system).__name__ if title is None else title, info=info)
        #: the system simulated
        self.system = system
        self._n = n

    @property
    def x(self) -> np.ndarray:
        """Coordinates, shape (n_time, dof) [rad]."""
        return self.states[:, : self._n]

    @property
    def xdot(self) -> np.ndarray:
        """Their rates, shape (n_time, dof) [rad/s]."""
        return self.states[:, self._n:]


def simulate(system, time, inputs, x0=None, v0=None, hold: str = "foh") -> ChainResponse:
    """Simulate ``system`` exactly at the samples ``time`` with sampled ``inputs`` (n, m).

    The input is held constant (``"zoh"``) or interpolated linearly (``"foh"``)
    between samples.  A uniform grid costs one matrix exponential.
    """
    t = np.asarray(time, dtype=float)
    u = np.atleast_2d(np.asarray(inputs, dtype=float))
    if u.shape[0] != t.size:
        u = u.T
    n = system.n_dof
    if u.shape != (t.size, len(system.input_names)):
        raise ValueError(f"inputs: shape {u.shape}, expected ({t.size}, {len(system.input_names)})")
    x = np.zeros(2 * n)
    if x0 is not None:
        x[:n] = x0
    if v0 is not None:
        x[n:] = v0
    stepper = ExactStepper(system, hold=hold, rtol=1e-9)
    out = np.empty((t.size, 2 * n))
    out[0] = x
    dts = np.diff(t)
    if dts.size and np.any(dts <= 0):
        raise ValueError("time: samples must be strictly increasing")
    uniform = dts.size > 0 and np.allclose(dts, dts[0], rtol=1e-9, atol=0)
    if uniform:
        d = stepper.discretization(float(dts[0]))
        # precompute the input part for all steps at once
        forced = u[:-1] @ d.G0.T + u[1:] @ d.G1.T
        Phi = d.Phi
        for k in range(dts.size):
            x = Phi @ x + forced[k]
            out[k + 1] = x
    else:
        for k, h in enumerate(dts):
            x = stepper.step(x, u[k], u[k + 1], h)
            out[k + 1] = x
    return ChainResponse(t, out[:, :n], out[:, n:], u, system)


def _maps(d: Discretization, C: np.ndarray, L: int):
    """The maps of one block of ``L`` steps (see :func:`propagate`), cached on ``d``.

    With ``s = x_{jL}`` and the block's inputs ``U = [u_{jL}, ..., u_{jL+L-1}]`` (row-major),
    the block's outputs are ``[s | U] @ W`` and the next block's start is
    ``Phi^L s + U @ Gs + G1 u_{(j+1)L}``.  Returns ``(Phi^L, W, Gs, inner, gs_sum, W_off,
    foh)``, ``inner`` being the discretization ``s_{j+1} = Phi^L s_j + g_j`` of the block
    starts, ``gs_sum`` and ``W_off`` (``W`` with ``m`` more rows) the maps of a constant
    input, and ``foh`` whether ``G1`` is nonzero.
    """
    cache = d.__dict__.setdefault("_block_cache", {})
    key = (L, C.shape, C.tobytes())
    hit = cache.get(key)
    if hit is not None:
        return hit
    n2, m = d.G0.shape
    p = C.shape[0]
    P = np.empty((L + 1, n2, n2))
    P[0] = np.eye(n2)
    for i in range(L):
        np.matmul(d.Phi, P[i], out=P[i + 1])
    K0 = P[:L] @ d.G0                 # K0[k] = Phi^k G0
    K1 = P[:L] @ d.G1                 # K1[k] = Phi^k G1
    i = np.arange(L + 1)[:, None]
    l_ = np.arange(L)[None, :]
    dl = i - l_
    # x_{jL+i} = Phi^i s + sum_l M[i, l] u_{jL+l}; M[i, l] = Phi^{i-1-l} G0 [l < i] + Phi^{i-l} G1 [1 <= l <= i]
    # (the G1 u_{jL} term of the step into the block belongs to s)
    M = np.where((dl >= 1)[..., None, None], K0[np.clip(dl - 1, 0, L - 1)], 0.0)
    M = M + np.where(((dl >= 0) & (l_ >= 1))[..., None, None], K1[np.clip(dl, 0, L - 1)], 0.0)
    CM = C @ M[:L]                                                  # (i, l, p, m)
    W = np.empty((n2 + L * m, L * p))
    W[:n2] = (C @ P[:L]).transpose(2, 0, 1).reshape(n2, L * p)      # free response C Phi^i
    W[n2:] = CM.transpose(1, 3, 0, 2).reshape(L * m, L * p)         # forced response
    Gs = M[L].transpose(0, 2, 1).reshape(L * m, n2)
    inner = Discretization(d.h * L, d.hold, P[L], np.eye(n2), np.zeros((n2, n2)))
    # a constant input c adds c @ gs_sum to each block start and c @ w_sum to the outputs
    gs_sum = Gs.reshape(L, m, n2).sum(axis=0)
    W_off = np.vstack([W, W[n2:].reshape(L, m, L * p).sum(axis=0)])   # rows [s | U | c]
    if len(cache) >= 8:
        cache.pop(next(iter(cache)))
    cache[key] = hit = (P[L], W, Gs, inner, gs_sum, W_off, bool(np.any(d.G1)))
    return hit


def _auto_offset(g: np.ndarray, Gs: np.ndarray, m: int, rel: float):
    """``rel`` times the inputs' scale, estimated from a sample of the block sums ``g``
    (about 1000 rows; all of them where those are zero), or None for zero inputs.

    Only the size matters (it sets the subnormal guard); the finite check of all inputs is
    made on the block-start states afterwards (a NaN or inf never leaves the recursion)."""
    if not np.all(Gs):                                  # a zero could hide a NaN input (BLAS)
        raise NonFiniteInput("u: block maps with exact zeros; check the inputs directly")
    for gv in (g[:: max(1, g.shape[0] // 1024)].reshape(-1), g.reshape(-1)):
        with np.errstate(over="ignore", invalid="ignore"):
            ss = float(np.dot(gv, gv))
        if not np.isfinite(ss):
            raise NonFiniteInput("u: inputs (or their block sums) are not finite")
        if ss > 0:
            off = rel * np.sqrt(ss / gv.size) / float(np.abs(Gs).max())
            return np.full(m, off) if off > 0 else None
    return None


_SCAN_ROWS = 2048          # up to this many block starts, a scan beats another level (measured)


def _block_starts(inner: Discretization, g, x, g_off, inner_block: int, chunk: int) -> np.ndarray:
    """The block starts ``s_{j+1} = Phi^L s_j + g_j (+ g_off)``, ``s_0 = x``: by the doubling
    scan for a few, else by :func:`propagate` on ``inner`` (the next level)."""
    if g.shape[0] <= _SCAN_ROWS:
        return _scan_starts(inner, g, x, g_off)
    return propagate(inner, g, x0=x, block=inner_block, chunk=chunk, inner_block=inner_block,
                     u_offset=g_off)


def _scan_starts(inner: Discretization, g: np.ndarray, x: np.ndarray, g_off) -> np.ndarray:
    """The block starts ``s_0 = x``, ``s_{j+1} = P s_j + g_j (+ g_off)`` (``P = inner.Phi``) by a
    doubling scan: ``log2(n)`` passes ``w[k:] += w[:-k] @ (P^k)^T`` over ``w = [x, g_0, ...]``,
    each a sum of the same terms as the recursion; the powers ``P^k`` are cached on ``inner``."""
    nb = g.shape[0]
    w = np.empty_like(g)
    w[0] = x
    w[1:] = g[:-1]
    if g_off is not None:
        w[1:] += g_off
    levels = max(int(nb - 1).bit_length(), 1)
    pw = inner.__dict__.get("_scan_powers")             # (P^(2^i))^T, i = 0, 1, ...
    if pw is None or len(pw) < levels:                  # built whole, then stored (threads)
        pw = [inner.Phi.T.copy()]
        while len(pw) < max(levels, 12):
            pw.append(pw[-1] @ pw[-1])
        inner.__dict__["_scan_powers"] = pw
    k, i = 1, 0
    while k < nb:
        w[k:] += w[:-k] @ pw[i]
        k, i = 2 * k, i + 1
    return w


def _block_outputs(Y: np.ndarray, S: np.ndarray, U: np.ndarray, W: np.ndarray, chunk: int, off) -> None:
    """``Y[j] = [S[j] | U[j] | off] @ W`` (``off`` left out when None), ``chunk`` rows at a
    time: the rows of ``Z`` stay in cache and the products write into ``Y`` in place."""
    n2, K, nb = S.shape[1], S.shape[1] + U.shape[1], S.shape[0]
    c = max(min(int(chunk), nb), 1)
    Z = np.empty((c, W.shape[0]))                       # [s | U | off] of a chunk of blocks
    if off is not None:
        Z[:, K:] = off
    for j0 in range(0, nb, c):
        j1 = min(j0 + c, nb)
        z = Z[: j1 - j0]
        z[:, :n2] = S[j0:j1]
        z[:, n2:K] = U[j0:j1]
        np.matmul(z, W, out=Y[j0:j1])


def _tall_matmul(a: np.ndarray, b: np.ndarray, rows: int = 4096) -> np.ndarray:
    """``a @ b`` for a tall, thin ``a``, in slices of ``rows`` rows (OpenBLAS takes about
    twice as long for the whole product at once, measured at 12 500 and 50 000 rows)."""
    out = np.empty((a.shape[0], b.shape[1]))
    for i in range(0, a.shape[0], rows):
        np.matmul(a[i:i + rows], b, out=out[i:i + rows])
    return out


def _check_finite(*parts):
    """:class:`NonFiniteInput` unless every array in ``parts`` is finite."""
    if not all(np.isfinite(a).all() for a in parts):
        raise NonFiniteInput("u: inputs (or the states they drive) are not finite")


def _plain_loop(d: Discretization, u, C, x, offset) -> np.ndarray:
    """``y_k = C x_k`` by the recursion itself, one step at a time (short runs)."""
    N = u.shape[0]
    v = u if offset is None else u + offset
    forced = v[:-1] @ d.G0.T + v[1:] @ d.G1.T
    xs = np.empty((N, x.size))
    for k in range(N):
        xs[k] = x
        if k < N - 1:
            x = d.Phi @ x + forced[k]
    return xs if C is None else xs @ C.T


class NonFiniteInput(ValueError, TorsionchainError):
    """Raised by :func:`propagate` with ``auto_offset`` when the inputs (or their block sums) are not finite."""


def propagate(d: Discretization, u, C=None, x0=None, block: int = 16, chunk: int = 512,
              inner_block: int = 8, u_offset=None, auto_offset: float | None = None) -> np.ndarray:
    """Outputs ``y_k = C x_k`` (k = 0..N-1) of ``x_{k+1} = Phi x_k + G0 u_k + G1 u_{k+1}``.

    The same recursion as stepping ``d``, without a Python loop over steps: the steps are
    grouped into blocks of ``block``; inside a block the outputs are one matrix product of
    the block's start state and inputs (a block-Toeplitz map of the powers of ``Phi``), and
    the block start states obey the same kind of recursion with ``Phi^block``, solved the
    same way, level by level, until a few steps are left for a plain loop.  The block maps
    are cached on ``d``; the input is read in place (no copy of ``u``).

    Parameters
    ----------
    d : Discretization
    u : array (N, m)
        Input samples.
    C : array (p, 2n), optional
        Output map; the full state by default.
    x0 : array (2n,), optional
        Initial state; rest by default.
    block, chunk : int
        Steps per block; blocks per matrix product (the product's rows stay in cache).
    inner_block : int
        Steps per block in the levels that solve for the block start states.
    u_offset : array (m,), optional
        A constant added to every input sample, without copying ``u``.
    auto_offset : float, optional
        Instead of ``u_offset``: ``auto_offset`` times the inputs' scale (from the block sums
        ``U @ Gs``, no pass of its own over ``u``); raises :class:`NonFiniteInput` for inputs
        that are not finite.  Only for runs longer than ``2 * block`` steps.

    Returns
    -------
    ndarray (N, p)
    """
    u = np.asarray(u, dtype=float)
    if u.ndim != 2 or u.shape[1] != d.G0.shape[1]:
        raise ValueError(f"u: shape {u.shape}, expected (N, {d.G0.shape[1]})")
    u = np.ascontiguousarray(u)                         # no copy when it already is
    n2 = d.Phi.shape[0]
    x = np.zeros(n2) if x0 is None else np.asarray(x0, dtype=float).copy()
    N, m = u.shape
    off = None if u_offset is None else np.asarray(u_offset, float)
    if off is not None and off.shape != (m,):
        off = np.broadcast_to(off, (m,))
    L = max(int(block), 2)
    if N <= 2 * L:
        return _plain_loop(d, u, None if C is None else np.asarray(C, float), x, off)
    C = np.eye(n2) if C is None else np.asarray(C, dtype=float)
    p = C.shape[0]
    nb, rem = divmod(N, L)
    PL, W, Gs, inner, gs_sum, W_off, foh = _maps(d, C, L)
    U = u[: nb * L].reshape(nb, L * m)                  # a view: block j is row j
    g = _tall_matmul(U, Gs)                             # block start states: s_{j+1} = PL s_j + g_j
    if auto_offset is not None:
        off = _auto_offset(g, Gs, m, auto_offset)
    if foh:
        g[:-1] += u[L: nb * L: L] @ d.G1.T
        if rem:
            g[-1] += d.G1 @ u[nb * L]
    K = n2 + L * m
    g_off = None
    if off is not None:                                 # the offset: a share of each block start
        g_off = off @ gs_sum + (d.G1 @ off if foh else 0.0)    # (in the recursion, no pass over g)
        W = W_off                                       # and m more columns of Z: [s | U | off]
    S = _block_starts(inner, g, x, g_off, inner_block, chunk)
    if auto_offset is not None:                         # a NaN or inf never leaves the recursion
        _check_finite(S[-1], g[-1], u[nb * L:])
    y = np.empty((N, p))
    _block_outputs(y[: nb * L].reshape(nb, L * p), S, U, W, chunk, off)
    if rem:                                             # the last, partial block
        z = np.zeros(W.shape[0])
        z[:n2] = PL @ S[-1] + g[-1] + (0.0 if g_off is None else g_off)
        z[n2:n2 + rem * m] = u[nb * L:].reshape(-1)     # later inputs do not reach earlier outputs
        if off is not None:
            z[n2:n2 + rem * m] += np.tile(off, rem)
        y[nb * L:] = (z[:K] @ W[:K])[: rem * p].reshape(rem, p)
    return y
