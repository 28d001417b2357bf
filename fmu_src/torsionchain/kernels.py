"""Compiled kernel of the batch path (numba, optional): the exact recursion in lanes.

:func:`torsionchain.response.batch_response` steps ``x_{k+1} = Phi x_k + G0 u_k + G1 u_{k+1}``
(the exact discretization of :mod:`torsionchain.stepper`, zero- or first-order hold).  One
step at a time the recursion is latency-bound (42 dependent multiply-adds for the paper's six
states); here it runs in :data:`LANES` lanes at once, each lane one block of ``L``
(:data:`BLOCK`) consecutive samples, so that one step of all lanes is one SIMD operation.  Per
panel of :data:`LANES` blocks:

1. the block sums ``g_j = sum_l Phi^{L-1-l} (G0 u_{jL+l} + G1 u_{jL+l+1})`` (dot products);
2. the block starts ``s_{j+1} = Phi^L s_j + g_j``, from the state the last panel left;
3. the lanes stepped from their starts with ``Phi`` itself, the outputs (the first ``p``
   states) written straight into the result.

The arithmetic per sample is the recursion's own; the block starts are the same sums in
another order (the angles agree with numpy's block products to ~2e-14 of their peak).  The
states' count, the inputs' count, the outputs and the hold are compile-time constants of the
kernel (its loops unroll; one compiled variant per shape, in numba's disk cache).  Systems with
more than :data:`MAX_STATES` states are left to the numpy block products, faster there.

numba is optional: :data:`AVAILABLE` is False without it and the caller keeps its numpy path;
it is imported on the first use (~0.15 s), not with this module.  No BLAS is called, no thread
started (no ``parallel``); the kernels release the GIL (``nogil``).  ``cache=True`` falls back
to no disk cache where numba finds no writable cache folder (a read-only install without a
user cache; ``NUMBA_CACHE_DIR`` picks another folder).  Non-finite inputs are found by the
recursion itself (a NaN or inf never leaves it): :func:`lanes_response` returns None.
"""
from __future__ import annotations

import importlib.util
import threading

import numpy as np

try:  # optional: without numba the batch path keeps its numpy block products
    _FOUND = importlib.util.find_spec("numba") is not None
except (ImportError, ValueError):                 # ValueError: sys.modules["numba"] = None
    _FOUND = False
_numba = None                                      # imported on first use (0.15 s): _compile()

__all__ = ["AVAILABLE", "METHOD", "LANES", "BLOCK", "MAX_STATES", "supports", "lane_maps", "lanes_response",
           "cache_info"]

#: whether the compiled kernel can run (numba installed; False too where its import fails)
AVAILABLE = _FOUND
#: the kernel's name, as ``bench --json`` reports it
METHOD = "numba-lanes"
#: lanes stepped together (blocks per panel); 16 measured best (8: 2x slower, 24, 32: slower)
LANES = 16
#: samples per lane block (128..384 measured within noise; 512 slower)
BLOCK = 256
#: above this many states the numpy block products (BLAS) are the better kernel (measured at
#: 100 001 samples: 2..8 states 1.2-1.9x faster here, 10 states 1.8x slower, 16 states 2.6x)
MAX_STATES = 8

_CACHE_FAILED: list = []
_COMPILE_LOCK = threading.Lock()                   # Dask threads may call the first time together


def _jit(fn, numba, fastmath: set, inline: bool):
    """``numba.njit(nogil, fastmath, cache)`` (inlined ones: no cache of their own); without the
    disk cache where numba has no writable cache folder for this file (it raises
    ``RuntimeError`` at decoration then)."""
    if inline:
        return numba.njit(nogil=True, cache=False, fastmath=fastmath, inline="always")(fn)
    try:
        return numba.njit(nogil=True, cache=True, fastmath=fastmath)(fn)
    except RuntimeError:                            # no locator: read-only package, no user cache
        _CACHE_FAILED.append(fn.__name__)
        return numba.njit(nogil=True, cache=False, fastmath=fastmath)(fn)


def _finite(v) -> bool:
    return v - v == 0.0                             # False for NaN and +-inf


def _maps_kernel(Phi, G0, G1, L):
    """``Phi^L`` and ``H0[l] = (Phi^{L-1-l} G0)^T``, ``H1[l] = (Phi^{L-1-l} G1)^T`` (rows ``l*m + c``)."""
    n2, m = G0.shape
    H0 = np.empty((L * m, n2))
    H1 = np.empty((L * m, n2))
    P = np.eye(n2)
    T = np.empty((n2, n2))
    for l in range(L - 1, -1, -1):                  # P = Phi^{L-1-l}
        for c in range(m):
            for i in range(n2):
                a0 = 0.0
                a1 = 0.0
                for q in range(n2):
                    a0 += P[i, q] * G0[q, c]
                    a1 += P[i, q] * G1[q, c]
                H0[l * m + c, i] = a0
                H1[l * m + c, i] = a1
        for i in range(n2):
            for q in range(n2):
                a = 0.0
                for r in range(n2):
                    a += Phi[i, r] * P[r, q]
                T[i, q] = a
        P, T = T, P
    return P, H0, H1


def _lane_step(buf, coef, src, dst, N2, M, FOH):
    """Every lane ``b``: ``X_dst = Phi X_src + G0 v_src + G1 v_dst`` (``buf`` halves ``[X | v]``)."""
    vs = src + N2 * LANES
    vd = dst + N2 * LANES
    for b in range(LANES):
        for i in range(N2):
            acc = 0.0
            for c in range(M):
                acc += coef[N2 * N2 + i * M + c] * buf[vs + c * LANES + b]
                if FOH:
                    acc += coef[N2 * N2 + N2 * M + i * M + c] * buf[vd + c * LANES + b]
            for q in range(N2):
                acc += coef[i * N2 + q] * buf[src + q * LANES + b]
            buf[dst + i * LANES + b] = acc


def _lane_out(buf, yf, half, k0, L, P):
    """The first ``P`` states of every lane of ``half`` into rows ``k0 + b L`` of ``y``."""
    for b in range(LANES):
        k = k0 + b * L
        for r in range(P):
            yf[k * P + r] = buf[half + r * LANES + b]


def _lane_in(buf, uf, off, half, k0, L, N2, M):
    """The inputs (plus ``off``) of rows ``k0 + b L`` into the ``v`` part of ``half``."""
    for b in range(LANES):
        k = k0 + b * L
        for c in range(M):
            buf[half + N2 * LANES + c * LANES + b] = uf[k * M + c] + off[c]


def _panels(coef, HT0, HT1, PL, g_off, x0, U0, U1, uf, off, k_start, L, npan, yf, shape):
    """Panels of :data:`LANES` blocks of ``L`` samples from row ``k_start``, outputs into ``yf``.

    Per panel: the block sums of its blocks (:func:`_sums`, its inputs then stay in cache), its
    block starts ``s_{j+1} = PL s_j + g_j + g_off`` from ``x0`` (the state at ``k_start``), then
    its lanes stepped with ``Phi``.  ``U0`` (rows: the blocks' inputs) and ``U1`` (the same one
    sample later, FOH; it may lack the last row, whose next start is not needed).  ``shape`` is
    a tuple of four tuples whose lengths are the compile-time constants: states, inputs,
    outputs, and FOH (length 1) or ZOH (length 0).  Returns whether every state is finite (a
    NaN or inf input never leaves the recursion) and the state after the last block.
    """
    N2 = len(shape[0])
    M = len(shape[1])
    P = len(shape[2])
    FOH = len(shape[3]) == 1
    HALF = (N2 + M) * LANES
    buf = np.zeros(2 * HALF)
    g = np.empty((LANES, N2))
    s = x0.copy()
    sn = np.empty(N2)
    ok = True
    for pn in range(npan):
        j0 = pn * LANES
        base = k_start + j0 * L
        nsum = min(LANES, U1.shape[0] - j0)         # the last next-start only where it is used
        _sums(HT0, HT1, U0, U1, g, j0, nsum, FOH)
        for b in range(LANES):                      # this panel's starts
            for i in range(N2):
                buf[i * LANES + b] = s[i]
            if b < nsum:
                for i in range(N2):
                    a = g[b, i] + g_off[i]
                    for q in range(N2):
                        a += PL[i, q] * s[q]
                    sn[i] = a
                for i in range(N2):
                    s[i] = sn[i]
        _lane_in(buf, uf, off, 0, base, L, N2, M)
        l = 0
        last = 0
        while True:                                 # two steps a turn: half 0 -> 1 -> 0
            _lane_out(buf, yf, 0, base + l, L, P)
            if l + 1 >= L:
                break
            _lane_in(buf, uf, off, HALF, base + l + 1, L, N2, M)
            _lane_step(buf, coef, 0, HALF, N2, M, FOH)
            _lane_out(buf, yf, HALF, base + l + 1, L, P)
            last = HALF
            if l + 2 >= L:
                break
            _lane_in(buf, uf, off, 0, base + l + 2, L, N2, M)
            _lane_step(buf, coef, HALF, 0, N2, M, FOH)
            last = 0
            l += 2
        for r in range(N2 * LANES):
            ok = ok and _finite(buf[last + r])
    for i in range(N2):
        ok = ok and _finite(s[i])
    return ok, s


def _tail(coef, x0, uf, off, k0, N, yf, shape):
    """The plain recursion from ``x0`` at row ``k0`` to the last row ``N - 1``; the last state's
    finiteness (the last input included)."""
    N2 = len(shape[0])
    M = len(shape[1])
    P = len(shape[2])
    FOH = len(shape[3]) == 1
    x = np.empty(N2)
    xn = np.empty(N2)
    v0 = np.empty(M)
    v1 = np.zeros(M)
    for i in range(N2):
        x[i] = x0[i]
    for c in range(M):
        v0[c] = uf[k0 * M + c] + off[c]
    for k in range(k0, N):
        for r in range(P):
            yf[k * P + r] = x[r]
        if k == N - 1:
            break
        for c in range(M):
            v1[c] = uf[(k + 1) * M + c] + off[c]
        for i in range(N2):
            acc = 0.0
            for c in range(M):
                acc += coef[N2 * N2 + i * M + c] * v0[c]
                if FOH:
                    acc += coef[N2 * N2 + N2 * M + i * M + c] * v1[c]
            for q in range(N2):
                acc += coef[i * N2 + q] * x[q]
            xn[i] = acc
        for i in range(N2):
            x[i] = xn[i]
        for c in range(M):
            v0[c] = v1[c]
    ok = True
    for i in range(N2):
        ok = ok and _finite(x[i])
    for c in range(M):
        ok = ok and _finite(uf[(N - 1) * M + c])
    return ok


def _sums(HT0, HT1, U0, U1, g, j0, nb, foh):
    """The block sums ``g[j] = H0^T U0[j0 + j] (+ H1^T U1[j0 + j])``, ``j < nb``: ``HT0 = H0^T``,
    ``HT1`` (n2, L*m); ``U0`` rows: the blocks' inputs, ``U1`` the same one sample later (FOH)."""
    n2 = g.shape[1]
    w = U0.shape[1]
    for j in range(nb):
        for i in range(n2):
            a = 0.0
            for r in range(w):
                a += HT0[i, r] * U0[j0 + j, r]
            if foh:
                for r in range(w):
                    a += HT1[i, r] * U1[j0 + j, r]
            g[j, i] = a
    return g


#: the compiled functions: (name, fastmath flags, inlined into their callers)
_COMPILED = (("_finite", (), True), ("_lane_step", ("contract",), True), ("_lane_out", ("contract",), True),
             ("_lane_in", ("contract",), True), ("_maps_kernel", ("contract",), False),
             ("_panels", ("contract",), False), ("_tail", ("contract",), False),
             ("_sums", ("contract", "reassoc"), False))      # _sums: a sum in any order, its dot products vectorize


def _compile() -> bool:
    """Import numba and replace the kernels above by their compiled dispatchers (once); False,
    and :data:`AVAILABLE` False, where numba does not import."""
    global _numba, AVAILABLE  # noqa: PLW0603
    if _numba is not None:
        return True
    with _COMPILE_LOCK:
        if _numba is not None:
            return True
        try:
            import numba  # noqa: PLC0415
        except ImportError:                         # a broken install: keep the numpy path
            AVAILABLE = False
            return False
        g = globals()
        for name, fastmath, inline in _COMPILED:
            g[name] = _jit(g[name], numba, set(fastmath), inline)
        _numba = numba
    return True


def supports(n_states: int) -> bool:
    """Whether the compiled kernel runs a system of ``n_states`` states (numba there, size small)."""
    return AVAILABLE and 2 <= n_states <= MAX_STATES and _compile()


class LaneMaps:
    """The maps of one discretization for blocks of ``L`` steps (:func:`lane_maps`)."""

    def __init__(self, Phi, G0, G1, L: int):
        if not _compile():
            raise ImportError("the compiled kernel needs numba (pip install 'torsionchain[fast]')")
        Phi, G0, G1 = (np.ascontiguousarray(a, dtype=float) for a in (Phi, G0, G1))
        self.L = int(L)
        self.n2, self.m = G0.shape
        self.foh = bool(np.any(G1))
        self.coef = np.concatenate([Phi.ravel(), G0.ravel(), G1.ravel()])
        self.PL, self.H0, self.H1 = _maps_kernel(Phi, G0, G1, self.L)
        #: a constant input ``c`` adds ``c @ hsum`` to each block start
        self.hsum = self.H0.reshape(self.L, self.m, self.n2).sum(axis=0)
        if self.foh:
            self.hsum = self.hsum + self.H1.reshape(self.L, self.m, self.n2).sum(axis=0)
        self.HT0, self.HT1 = np.ascontiguousarray(self.H0.T), np.ascontiguousarray(self.H1.T)
        self._shorter: dict = {}

    def shorter(self, L: int) -> "LaneMaps":
        """The maps of the same recursion for blocks of ``L`` steps (cached, a few sizes)."""
        mp = self._shorter.get(L)
        if mp is None:
            n2, m = self.n2, self.m
            c = self.coef
            mp = LaneMaps(c[: n2 * n2].reshape(n2, n2), c[n2 * n2: n2 * (n2 + m)].reshape(n2, m),
                          c[n2 * (n2 + m):].reshape(n2, m), L)
            if len(self._shorter) >= 8:
                self._shorter.pop(next(iter(self._shorter)))
            self._shorter[L] = mp
        return mp


def lane_maps(Phi, G0, G1, block: int = BLOCK) -> LaneMaps:
    """The block maps of ``x_{k+1} = Phi x_k + G0 u_k + G1 u_{k+1}`` for blocks of ``block`` steps."""
    return LaneMaps(Phi, G0, G1, block)


def _offset(u, rel: float, m: int):
    """``rel`` times the inputs' RMS (from about 1000 samples, all of them where those are zero),
    as an offset for each input; None for zero inputs.  Raises FloatingPointError where the
    samples are not finite (all the inputs are checked by the recursion itself)."""
    uf = u.reshape(-1)
    for part in (uf[:: max(1, uf.size // 1024)], uf):
        with np.errstate(over="ignore", invalid="ignore"):
            ss = float(np.einsum("i,i->", part, part))     # not BLAS: no threads
        if not np.isfinite(ss):
            raise FloatingPointError("inputs are not finite")
        if ss > 0:
            off = rel * np.sqrt(ss / part.size)
            return np.full(m, off) if off > 0 else None
    return None


def _run_panels(mp: "LaneMaps", u, uf, off, x, k0: int, npan: int, N: int, yf, shape):
    """:func:`_panels` over ``npan`` panels of ``mp.L``-sample blocks from row ``k0``."""
    nb, w = npan * LANES, mp.L * mp.m
    end = k0 + nb * mp.L                            # the first row after the panels
    U0 = u[k0: end].reshape(nb, w)
    n1 = nb if end < N else nb - 1                  # the last next-start only where it is used
    U1 = u[k0 + 1: k0 + 1 + n1 * mp.L].reshape(n1, w) if mp.foh else U0[:n1]
    g_off = np.einsum("c,ci->i", off, mp.hsum)      # not BLAS (none in this path)
    return _panels(mp.coef, mp.HT0, mp.HT1, mp.PL, g_off, x, U0, U1, uf, off, k0, mp.L, npan, yf, shape)


def _shape(n2: int, m: int, p: int, foh: bool) -> tuple:
    return ((0,) * n2, (0,) * m, (0,) * p, (0,) * int(foh))


def lanes_response(mp: LaneMaps, u, p: int, offset_rel: float | None = None):
    """Outputs ``y_k = x_k[:p]`` (k = 0..N-1) from rest, by the lanes kernel.

    Parameters
    ----------
    mp : LaneMaps
    u : array (N, m), C-contiguous
        Input samples (read in place).
    p : int
        Outputs: the first ``p`` states.
    offset_rel : float, optional
        The subnormal guard: a constant ``offset_rel`` times the inputs' scale added to every
        input (as :func:`torsionchain.stepper.propagate`'s ``auto_offset``).

    Returns
    -------
    ndarray (N, p), or None where an input (or a state it drives) is not finite.
    """
    u = np.ascontiguousarray(u, dtype=float)
    N, m = u.shape
    n2, L = mp.n2, mp.L
    shape = _shape(n2, m, p, mp.foh)
    y = np.empty((N, p))
    uf, yf = u.reshape(-1), y.reshape(-1)
    try:
        off = _offset(u, offset_rel, m) if offset_rel else None
    except FloatingPointError:
        return None
    off = np.zeros(m) if off is None else off
    x, k, ok = np.zeros(n2), 0, True
    npan = N // (LANES * L)
    if npan:                                        # the main panels
        ok, x = _run_panels(mp, u, uf, off, x, 0, npan, N, yf, shape)
        k = npan * LANES * L
    L2 = (N - k) // LANES
    if L2 >= 2:                                     # one shorter panel for most of the rest
        ok2, x = _run_panels(mp.shorter(L2), u, uf, off, x, k, 1, N, yf, shape)
        ok, k = ok and ok2, k + LANES * L2
    if k < N:                                       # the plain recursion for the last few
        ok = _tail(mp.coef, x, uf, off, k, N, yf, shape) and ok
    else:
        ok = ok and bool(np.isfinite(u[-1]).all())
    return y if ok else None


def cache_info() -> dict:
    """numba's disk cache for the kernels in this process: ``hits`` and ``misses`` (compiled)
    summed over the kernels, and ``disabled``: kernels that run without a disk cache."""
    out = {"hits": 0, "misses": 0, "disabled": list(_CACHE_FAILED)}
    if _numba is None:
        return out
    for f in (_maps_kernel, _sums, _panels, _tail):
        st = getattr(f, "stats", None)
        if st is not None:
            out["hits"] += sum(st.cache_hits.values())
            out["misses"] += sum(st.cache_misses.values())
    return out
