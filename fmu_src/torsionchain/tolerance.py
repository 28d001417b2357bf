"""Monte Carlo tolerance studies: what errors a designer must expect under manufacturing tolerances.

Every sample draws the varied parameters ``x = x0 (1 + rel z)`` (``z`` uniform on [-1, 1], or
standard normal: ``rel`` is then the relative sigma), builds the fixed-end chain (eqs 1-8, 13-14)
and evaluates, vectorized over the samples (stacked eigen-decompositions, as
:func:`torsionchain.sweep.closed_form_points`):

* ``k1_rad_s .. kN_rad_s``: the undamped natural frequencies (eq 17);
* ``static_rad``: the static error of mass ``body`` under the drag ``M30`` on the last mass
  (eq 24's ``Delta_s``, series springs: ``M30 sum_{i <= s} 1/c_i``);
* ``steady_rad``: the steady-state amplitude of mass ``body`` under ``M31 sin(nu t)`` on the
  last mass (eq 24, ``M31 |e_{s,N}(j nu)|``, any damping: a direct solve of eq 22);
* ``peak_rad``: the transient peak ``max |theta_body(t)|`` during the move (Duhamel, eq 26, in
  closed form on the first-order complex modes; sampled densely after every acceleration knot,
  where the excited oscillations are largest, and on a uniform grid);
* ``residual_rad``: the free-vibration amplitude of mass ``body`` after the move, summed over
  the modes (as :func:`torsionchain.motion.residual_from_state`).

The move is the time-optimal trapezoid of ``move = dict(angle, vmax, amax)``, or with
``shaped=True`` the profile that :func:`torsionchain.motion.design` recommends for the NOMINAL
chain (the shaper is tuned once; the samples show how robust it is).  Damping: with ``n1`` the
stiffness-proportional law ``b = lambda c``, ``lambda = 2 n1 / k1^2`` of the nominal chain, kept
by every sample (section 4); with ``n1=None`` the chain's own dampings (absolute, or varied).

Sampling is reproducible and independent of how the work is split: sample ``i`` belongs to block
``i // BLOCK``, drawn from ``numpy.random.default_rng([seed, block])``.

This module is long because the sampling, the vectorized kernel, the cluster driver and the
histograms share one study's plan (:class:`_Plan`); each part is a short function.
"""
from __future__ import annotations

import math
import re
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from .chain import Chain, chain_matrix, reduce_to_motor_axis, state_matrix
from .params import GearTrain, Load, ParameterError
from .threads import single_blas_thread

__all__ = ["PERCENTILES", "BLOCK", "MonteCarloResult", "parse_vary", "parameter_names", "nominal_values",
           "move_profile", "evaluate_samples", "draw_block", "monte_carlo", "plot_monte_carlo"]

PERCENTILES = (50.0, 95.0, 99.0, 99.9)
BLOCK = 1024
_KINDS = ("uniform", "normal")
_MAX_REL = {"uniform": 0.9, "normal": 0.2}     # normal: a sample <= 0 is a 5-sigma event
_UNITS = {"rad_s": "rad/s", "rad": "rad"}


# ----------------------------------------------------------------------------- parameters
def _chain_names(n_bodies: int) -> tuple:
    sep = "" if n_bodies <= 10 else "_"
    links = [f"{s - 1}{sep}{s}" for s in range(1, n_bodies)]
    return tuple(f"J{s}" for s in range(n_bodies)) + tuple("c" + l for l in links) + tuple("b" + l for l in links)


def _four_mass(model) -> dict | None:
    if isinstance(model, GearTrain):
        return model.four_mass_dict()
    return None


def parameter_names(model) -> tuple:
    """The names ``vary`` may use: the physical four-mass keys of a :class:`GearTrain`
    (``J0..J3, c01, c12, c23, b01, b12, b23, rb1, rb2``), or ``J0..JN, c01.., b01..`` of a reduced
    :class:`Chain`."""
    fm = _four_mass(model)
    if fm is not None:
        return tuple(fm)
    if isinstance(model, Chain):
        return _chain_names(model.n_bodies)
    raise ParameterError("chain", type(model).__name__, "must be a torsionchain Chain or a four-mass GearTrain")


def nominal_values(model) -> dict:
    """``{name: nominal value}`` of :func:`parameter_names`."""
    fm = _four_mass(model)
    if fm is not None:
        return {k: float(v) for k, v in fm.items()}
    names = _chain_names(model.n_bodies)
    vals = np.concatenate([model.J, model.c, model.b])
    return {k: float(v) for k, v in zip(names, vals)}


def parse_vary(text: str, distribution: str = "uniform", model=None) -> dict:
    """``"c12=10%,J3=5%"`` (or ``c12=0.1``) → ``{"c12": (distribution, 0.1), ...}``.

    Bad input raises :class:`ParameterError` naming the field (``vary.c12``) and its value.
    """
    if distribution not in _KINDS:
        raise ParameterError("distribution", distribution, f"must be one of {', '.join(_KINDS)}")
    names = parameter_names(model) if model is not None else None
    out = {}
    items = [s.strip() for s in str(text).split(",") if s.strip()]
    if not items:
        raise ParameterError("vary", text, "needs name=rel items, e.g. c12=10%,J3=5%")
    for item in items:
        m = re.fullmatch(r"([A-Za-z][A-Za-z0-9_]*)\s*=\s*([^%]+?)\s*(%?)", item)
        if not m:
            raise ParameterError("vary", item, "must be name=rel, e.g. c12=10% or c12=0.1")
        name, num, pct = m.groups()
        if names is not None and name not in names:
            raise ParameterError(f"vary.{name}", item, f"unknown parameter; known: {', '.join(names)}")
        try:
            rel = float(num) / (100.0 if pct else 1.0)
        except ValueError:
            raise ParameterError(f"vary.{name}", item, "the relative tolerance must be a number") from None
        out[name] = (distribution, rel)
    return _check_vary(out, names)


def _check_vary(vary: dict, names) -> dict:
    out = {}
    for name, spec in vary.items():
        if names is not None and name not in names:
            raise ParameterError(f"vary.{name}", spec, f"unknown parameter; known: {', '.join(names)}")
        try:
            kind, rel = spec
            rel = float(rel)
        except (TypeError, ValueError):
            raise ParameterError(f"vary.{name}", spec, "must be (kind, rel), e.g. ('normal', 0.05)") from None
        if kind not in _KINDS:
            raise ParameterError(f"vary.{name}", kind, f"distribution must be one of {', '.join(_KINDS)}")
        if not (math.isfinite(rel) and 0 < rel <= _MAX_REL[kind]):
            raise ParameterError(f"vary.{name}", rel, f"relative {'sigma' if kind == 'normal' else 'half-width'} "
                                                      f"must be in (0, {_MAX_REL[kind]:g}]")
        out[name] = (kind, rel)
    if not out:
        raise ParameterError("vary", vary, "vary at least one parameter")
    return out


def draw_block(vary: dict, nominal: dict, seed: int, block: int, size: int) -> np.ndarray:
    """The varied parameters of block ``block`` (``size`` samples), shape ``(size, len(vary))``."""
    rng = np.random.default_rng([int(seed), int(block)])
    cols = []
    for name, (kind, rel) in vary.items():
        z = rng.standard_normal(size) if kind == "normal" else rng.uniform(-1.0, 1.0, size)
        cols.append(nominal[name] * (1.0 + rel * z))
    x = np.column_stack(cols)
    if np.any(x <= 0) and not all(n.startswith("b") for n in vary):
        bad = list(vary)[int(np.argwhere(x <= 0)[0, 1])]
        raise ParameterError(f"vary.{bad}", vary[bad], "a sample came out <= 0; lower the tolerance")
    return x


# ----------------------------------------------------------------------------- the kernel
def _reduced(kind: str, base: dict, names, x: np.ndarray, lam):
    """Reduced ``J (P, N+1)``, ``c, b (P, N)`` of the samples (eqs 4, 6, 8:
    :func:`torsionchain.chain.reduce_to_motor_axis` for a four-mass train)."""
    P = x.shape[0]
    v = {k: np.full(P, val) for k, val in base.items()}
    for j, name in enumerate(names):
        v[name] = x[:, j]
    if kind == "train":                         # shaft 0-1, mesh 1-2 (rb1, rb2), shaft 2-3
        def col(*keys):                         # (P, len(keys)); None: a shaft's unread base radius
            return np.column_stack([v[k] if k else np.ones(P) for k in keys])

        J, c, b, _, _ = reduce_to_motor_axis(("shaft", "mesh", "shaft"), col("J0", "J1", "J2", "J3"),
                                             col("c01", "c12", "c23"), col("b01", "b12", "b23"),
                                             col(None, "rb1", None), col(None, "rb2", None))
    else:
        nb = sum(1 for k in base if k.startswith("J"))
        ks = list(base)
        J = np.column_stack([v[k] for k in ks[:nb]])
        c = np.column_stack([v[k] for k in ks[nb:2 * nb - 1]])
        b = np.column_stack([v[k] for k in ks[2 * nb - 1:]])
    if lam is not None:
        b = lam * c
    return J, c, b


def _peak_grid(profile, T1: float, n_knot: int = 24, n_uniform: int = 120) -> tuple:
    """Uniform time segments for the transient peak: one period ``T1`` after every knot (``n_knot``
    points; the oscillation a jump excites is largest there), and the whole move (``n_uniform``)."""
    te = float(profile.end_time)
    segs = [np.linspace(0.0, te, n_uniform)]
    for tk in np.unique(np.asarray(profile.breakpoints(), float)):
        if tk < te:
            segs.append(np.linspace(tk, min(tk + T1, te), n_knot))
    return tuple(segs)


def _refined_max(y: np.ndarray) -> np.ndarray:
    """Row maxima of uniformly sampled ``y (P, m)``, refined by the parabola through the maximum and
    its neighbours (error O((k dt)^4) instead of O((k dt)^2) for an oscillation)."""
    P, m = y.shape
    i = np.argmax(y, axis=1)
    ar = np.arange(P)
    y1 = y[ar, i]
    y0, y2 = y[ar, np.maximum(i - 1, 0)], y[ar, np.minimum(i + 1, m - 1)]
    den = 2 * y1 - y0 - y2
    ok = (i > 0) & (i < m - 1) & (den > 0)
    return y1 + np.where(ok, (y2 - y0) ** 2 / (8 * np.where(ok, den, 1.0)), 0.0)


def evaluate_samples(J, c, b, profile, body: int = 2, load: Load = Load(), t_peak=None) -> np.ndarray:
    """The metrics of ``P`` chains (reduced ``J (P, N+1)``, ``c, b (P, N)``), shape ``(P, N + 4)``:
    ``k1..kN, static, steady, peak, residual`` (module docstring).  ``body`` is 1-based."""
    J, c, b = (np.atleast_2d(np.asarray(a, float)) for a in (J, c, b))
    P, n = c.shape
    s = body - 1
    M = J[:, 1:]
    K, B = chain_matrix(c, fixed_end=True), chain_matrix(b, fixed_end=True)     # eq 14
    r = 1.0 / np.sqrt(M)
    k = np.sqrt(np.maximum(np.linalg.eigvalsh(r[:, :, None] * K * r[:, None, :]), 0.0))   # eq 17
    static = load.M30 * np.cumsum(1.0 / c, axis=1)[:, s]                    # eq 24, Delta_s
    unit = np.zeros((P, n, 1), complex)
    unit[:, -1, 0] = 1.0
    D = K - load.nu**2 * M[:, :, None] * np.eye(n) + 1j * load.nu * B      # eq 22
    steady = abs(load.M31) * np.abs(np.linalg.solve(D, unit)[:, s, 0])
    p, V = np.linalg.eig(state_matrix(M, B, K))                            # first-order complex modes
    Bu = np.zeros((P, 2 * n, 1))
    Bu[:, n:, 0] = -1.0                                                    # theta'' = ... - 1 eps0 (eq 14)
    w = V[:, s, :] * np.linalg.solve(V, Bu.astype(complex))[:, :, 0]       # theta_s = Re sum w_j q_j
    segs = _peak_grid(profile, 2 * np.pi / k[:, 0].min()) if t_peak is None else t_peak
    peak = _peak(profile, p, w, segs)
    Fe = profile.modal_integral(p.ravel(), [profile.end_time])[0].reshape(P, 2 * n)
    tol = 1e-12 * np.abs(p)
    weight = np.where(p.imag > tol, 2.0, np.where(p.imag < -tol, 0.0, 1.0))
    residual = np.sum(weight * np.abs(w * Fe), axis=1)
    return np.column_stack([k, static, steady, peak, residual])


def _modal_integral(profile, p, t) -> np.ndarray:
    """``F(p, t)`` of eq 26, shape ``(len(t), len(p))``.  A piecewise-constant acceleration (knots
    ``t_i``, jumps ``dA_i``) has ``F = (G(t) - S(t)) / p`` with ``G = sum_{t_i < t} dA_i e^{p (t - t_i)}``
    and ``S = sum_{t_i < t} dA_i``; ``G`` is carried from one sorted time to the next
    (``G <- G e^{p dt}``, ``|e^{p dt}| <= 1``), so the cost is one exponential per time and pole,
    not one per knot.  Relative rounding ``eps / |p tau|`` just after a knot (1e-10 a microsecond
    after it): fine for sampling a peak.  Other profiles use their exact integral."""
    dJ = getattr(profile, "dJ", None)
    if dJ is None or np.any(dJ != 0):
        return profile.modal_integral(p, t)
    order = np.argsort(t, kind="stable")
    knots = [(float(ti), float(da)) for ti, da in zip(profile.times, profile.dA) if da != 0]
    out = np.empty((t.size, p.size), complex)
    G = np.zeros(p.size, complex)
    S, t_prev, j = 0.0, 0.0, 0
    for k in order:
        tk = t[k]
        while j < len(knots) and knots[j][0] < tk:
            G = G * np.exp(p * (knots[j][0] - t_prev)) + knots[j][1]
            S += knots[j][1]
            t_prev = knots[j][0]
            j += 1
        G = G * np.exp(p * (tk - t_prev))
        t_prev = tk
        out[k] = (G - S) / p
    return out


def _theta(profile, p, w, t) -> np.ndarray:
    """``|theta_s(t)|`` of every sample, shape ``(P, len(t))`` (eq 26 on the complex modes)."""
    F = _modal_integral(profile, p.ravel(), np.asarray(t, float)).reshape(len(t), *p.shape)
    return np.abs(np.einsum("pj,tpj->pt", w, F).real)


def _peak(profile, p, w, segs, n_local: int = 17) -> np.ndarray:
    """``max_t |theta_s|``: the largest sample on the segments, then a local grid of ``n_local``
    points between its neighbours (shared by the samples whose maximum falls on the same point) and
    a parabola through the local maximum."""
    tt = np.concatenate(segs)
    th = _theta(profile, p, w, tt)
    edges = np.cumsum([0] + [len(g) for g in segs])
    first, last = np.repeat(edges[:-1], np.diff(edges)), np.repeat(edges[1:] - 1, np.diff(edges))
    i = np.argmax(th, axis=1)
    peak = th[np.arange(th.shape[0]), i]
    for j in np.unique(i):
        sel = np.flatnonzero(i == j)
        lo, hi = tt[max(j - 1, first[j])], tt[min(j + 1, last[j])]
        if hi <= lo:
            continue
        y = _theta(profile, p[sel], w[sel], np.linspace(lo, hi, n_local))
        peak[sel] = np.maximum(peak[sel], _refined_max(y))
    return peak


def _batch(profile, t_peak, n: int) -> int:
    knots = max(1, np.asarray(profile.breakpoints()).size)
    return max(1, int(4e6 // (sum(len(g) for g in t_peak) * knots * 2 * n)))


# ----------------------------------------------------------------------------- plan and task
@dataclass
class _Plan:
    kind: str
    base: dict
    vary: dict
    lam: float | None
    profile: object
    body: int
    load: Load
    t_peak: tuple
    seed: int
    n: int

    def block_size(self, b: int) -> int:
        return min(BLOCK, self.n - b * BLOCK)


def _task(plan: _Plan, blocks) -> tuple:
    """Draw and evaluate ``blocks`` (in a worker; one BLAS thread)."""
    xs, ys = [], []
    with single_blas_thread():
        for blk in blocks:
            x = draw_block(plan.vary, plan.base, plan.seed, blk, plan.block_size(blk))
            J, c, b = _reduced(plan.kind, plan.base, list(plan.vary), x, plan.lam)
            step = _batch(plan.profile, plan.t_peak, c.shape[1])
            for i in range(0, x.shape[0], step):
                sl = slice(i, i + step)
                ys.append(evaluate_samples(J[sl], c[sl], b[sl], plan.profile, plan.body, plan.load, plan.t_peak))
            xs.append(x)
    return np.vstack(xs), np.vstack(ys)


def move_profile(chain: Chain, move: dict | None = None, shaped: bool = False, body: int = 2):
    """The move: the time-optimal trapezoid of ``move`` (``angle`` [rad], ``vmax`` [rad/s], ``amax``
    [rad/s^2]; default 90, 30, 10), or the profile :func:`torsionchain.motion.design` recommends for
    ``chain`` (with its damping); a :class:`torsionchain.motion.Profile` is used as it is."""
    from .motion import Profile, design, trapezoid_profile  # noqa: PLC0415 - rank 8: only when needed

    if isinstance(move, Profile):
        return move
    m = {"angle": 90.0, "vmax": 30.0, "amax": 10.0, **(move or {})}
    unknown = set(m) - {"angle", "vmax", "amax"}
    if unknown:
        raise ParameterError("move", sorted(unknown)[0], "known keys: angle, vmax, amax")
    if not shaped:
        return trapezoid_profile(m["angle"], m["vmax"], m["amax"])
    return design(chain, m["angle"], m["vmax"], m["amax"], n1=None, body=body - 1).recommendation.profile


def _plan(model, vary, n, seed, move, shaped, body, n1, load) -> tuple:
    from .modal import modal_analysis  # noqa: PLC0415

    names = parameter_names(model)
    vary = _check_vary(dict(vary), names)
    n = int(n)
    if n < 2:
        raise ParameterError("n", n, "need at least 2 samples")
    base = nominal_values(model)
    kind = "train" if isinstance(model, GearTrain) else "chain"
    chain = Chain.from_train(model) if kind == "train" else model
    if not 1 <= body <= chain.n_bodies - 1:
        raise ParameterError("body", body, f"must be 1..{chain.n_bodies - 1}")
    lam = None
    if n1 is not None:
        if any(k.startswith("b") and k[1:2].isdigit() for k in vary):
            raise ParameterError("vary", ",".join(vary), "with n1 the damping follows b = lambda c; "
                                                         "pass n1=None to vary the dampings")
        k1 = modal_analysis(chain.with_b(np.zeros_like(chain.c)).fixed_end()).k[0]
        lam = 2.0 * float(n1) / k1**2
        chain = chain.with_b(lam * chain.c)
    profile = move_profile(chain, move, shaped, body)
    k1n = modal_analysis(chain.with_b(np.zeros_like(chain.c)).fixed_end()).k[0]
    plan = _Plan(kind, base, vary, lam, profile, body, load, _peak_grid(profile, 2 * np.pi / k1n), int(seed), n)
    return plan, chain


# ----------------------------------------------------------------------------- result
@dataclass
class MonteCarloResult:
    """Samples and metrics of a Monte Carlo study.

    ``samples[i, j]``: value of ``varied[j]`` in sample ``i``; ``values[i, m]``: metric
    ``columns[m]``; ``nominal[m]`` the nominal chain's metric; ``percentiles[col][p]``.
    """

    columns: list
    varied: dict
    samples: np.ndarray
    values: np.ndarray
    nominal: np.ndarray
    percentiles: dict
    info: dict = field(default_factory=dict)

    def __getitem__(self, col: str) -> np.ndarray:
        return self.values[:, self.columns.index(col)]

    def as_dict(self) -> dict:
        """The JSON document: percentiles, nominal values, mean and std per metric, run info (SI)."""
        stats = {c: {"nominal": float(self.nominal[m]), "mean": float(self.values[:, m].mean()),
                     "std": float(self.values[:, m].std(ddof=1)), "min": float(self.values[:, m].min()),
                     "max": float(self.values[:, m].max()),
                     "percentiles": {f"p{p:g}": float(v) for p, v in self.percentiles[c].items()}}
                 for m, c in enumerate(self.columns)}
        return {"samples": int(self.values.shape[0]), "vary": {k: {"distribution": d, "rel": r}
                                                              for k, (d, r) in self.varied.items()},
                "metrics": stats, **self.info}

    def table(self) -> tuple:
        """``(cols, table)``: the varied parameters, then the metrics (for ``sweep.write_table``)."""
        return list(self.varied) + list(self.columns), np.hstack([self.samples, self.values])


def _columns(n: int) -> list:
    return [f"k{m + 1}_rad_s" for m in range(n)] + ["static_rad", "steady_rad", "peak_rad", "residual_rad"]


# ----------------------------------------------------------------------------- driver
def monte_carlo(chain_or_train, vary: dict, n: int = 10_000, seed: int = 0, move: dict | None = None,
                shaped: bool = False, scheduler=None, n_workers: int = 2, body: int = 2, n1: float | None = 1.0,
                load: Load = Load(), progress: bool = False, timeout: float = 60.0) -> MonteCarloResult:
    """Monte Carlo tolerance study (module docstring).

    Parameters
    ----------
    chain_or_train : Chain or GearTrain
        The nominal design (reduced chain, or physical four-mass train).
    vary : dict
        ``{name: ("uniform" | "normal", rel)}`` (:func:`parse_vary` reads ``"c12=10%,J3=5%"``).
    n, seed : int
        Samples and seed (the samples do not depend on how the work is split).
    move, shaped, body, n1, load
        The move (:func:`move_profile`), the observed mass (1-based), the damping law
        (``None``: the chain's own) and the drag (eq 24).
    scheduler, n_workers
        Address of a ``dask.distributed`` scheduler, else a LocalCluster of ``n_workers``
        one-thread processes; ``n_workers=0`` runs in this process.
    """
    plan, chain = _plan(chain_or_train, vary, n, seed, move, shaped, body, n1, load)
    nom = _nominal(plan)
    n_blocks = -(-plan.n // BLOCK)
    t0 = time.perf_counter()
    if not scheduler and n_workers == 0:
        x, y = _task(plan, range(n_blocks))
        workers = 0
    else:
        x, y, workers, wall = _run_on_dask(plan, n_blocks, scheduler, n_workers, progress, timeout)
    wall = time.perf_counter() - t0 if workers == 0 else wall   # the evaluation, not the cluster's start
    cols = _columns(chain.n_bodies - 1)
    pct = np.percentile(y, PERCENTILES, axis=0)
    percentiles = {c: dict(zip(PERCENTILES, map(float, pct[:, m]))) for m, c in enumerate(cols)}
    info = {"seed": plan.seed, "wall_time_s": wall, "samples_per_s": plan.n / wall, "workers": workers,
            "profile": getattr(plan.profile, "name", "profile"), "shaped": bool(shaped), "body": body,
            "move_time_s": float(plan.profile.end_time), "n1_1_s": n1, "model": plan.kind}
    return MonteCarloResult(cols, plan.vary, x, y, nom, percentiles, info)


def _nominal(plan: _Plan) -> np.ndarray:
    x0 = np.array([[plan.base[k] for k in plan.vary]])
    J, c, b = _reduced(plan.kind, plan.base, list(plan.vary), x0, plan.lam)
    return evaluate_samples(J, c, b, plan.profile, plan.body, plan.load, plan.t_peak)[0]


def _run_on_dask(plan: _Plan, n_blocks: int, scheduler, n_workers: int, progress: bool, timeout: float):
    """Blocks dealt to tasks sized (:func:`torsionchain.sweep.plan_chunk`) from the cluster's threads
    and the cost per sample measured here on 256 samples."""
    from .cluster import cluster_client  # noqa: PLC0415 - the package's one way to open a cluster
    from .sweep import plan_chunk  # noqa: PLC0415

    t0 = time.perf_counter()
    _task(_small(plan), [0])
    cost = (time.perf_counter() - t0) / min(plan.n, 256)
    with cluster_client(scheduler, n_workers, timeout) as client:
        threads = max(1, sum(client.nthreads().values()))
        per_task = max(1, -(-plan_chunk(plan.n, cost, threads) // BLOCK))
        groups = [list(range(i, min(i + per_task, n_blocks))) for i in range(0, n_blocks, per_task)]
        t_start = time.perf_counter()
        # the plan (a few kB) travels in every task, not scattered: a task of a lost worker is
        # rerun elsewhere, while scattered data dies with its workers ("lost dependencies")
        futs = [client.submit(_task, plan, g, pure=False) for g in groups]
        out = _gather(futs, progress, plan)
        wall = time.perf_counter() - t_start
        workers = len(client.nthreads())
    x = np.vstack([o[0] for o in out])
    y = np.vstack([o[1] for o in out])
    return x, y, workers, wall


def _small(plan: _Plan) -> _Plan:
    import dataclasses  # noqa: PLC0415

    return dataclasses.replace(plan, n=min(plan.n, 256))


def _gather(futs, progress: bool, plan: _Plan) -> list:
    from dask.distributed import as_completed  # noqa: PLC0415

    index = {f.key: i for i, f in enumerate(futs)}
    out = [None] * len(futs)
    t0, done, pts = time.perf_counter(), 0, 0
    for fut in as_completed(futs):
        i = index[fut.key]
        out[i] = fut.result()
        done += 1
        pts += out[i][0].shape[0]
        if progress:
            rate = pts / max(time.perf_counter() - t0, 1e-9)
            print(f"\rmonte carlo: {done}/{len(futs)} tasks, {pts}/{plan.n} samples, {rate:.3g} samples/s",
                  end="", file=sys.stderr, flush=True)
    if progress:
        print(file=sys.stderr)
    return out


# ----------------------------------------------------------------------------- plot
def _label(col: str) -> str:
    name, unit = col.split("_", 1)
    if col.startswith("k") and col.endswith("_rad_s"):
        return f"natural frequency {col.split('_')[0]} [rad/s]"
    what = {"static_rad": "static error under the drag M30", "steady_rad": "steady error under M31 sin(nu t)",
            "peak_rad": "peak error during the move", "residual_rad": "residual vibration after the move"}
    return f"{what.get(col, name)} [{_UNITS.get(unit, unit)}]"


def plot_monte_carlo(res: MonteCarloResult, path, columns=None) -> None:  # noqa: C901
    """Histograms of the metrics with the nominal value and the 50/95/99/99.9 % percentile lines."""
    from .plots import _plt, save  # noqa: PLC0415

    plt = _plt()
    cols = list(columns or res.columns)
    nc = 3 if len(cols) > 4 else 2
    nr = -(-len(cols) // nc)
    fig, axes = plt.subplots(nr, nc, figsize=(4.6 * nc, 3.3 * nr), squeeze=False)
    styles = {50.0: ":", 95.0: "--", 99.0: "-.", 99.9: "-"}
    for ax, col in zip(axes.ravel(), cols):
        v = res[col]
        nb = min(80, max(10, int(np.sqrt(v.size))))
        logx = v.min() > 0 and v.max() > 10 * np.median(v)      # heavy tail (residual, steady): log axis
        bins = np.geomspace(v.min(), v.max(), nb + 1) if logx else nb
        ax.hist(v, bins=bins, color="0.75", edgecolor="0.45", lw=0.3)
        if logx:
            ax.set_xscale("log")
        for p, x in res.percentiles[col].items():
            ax.axvline(x, color="C3", ls=styles.get(p, "-"), lw=1.0, label=f"P{p:g} = {x:.4g}")
        ax.axvline(res.nominal[res.columns.index(col)], color="C0", lw=1.4, label="nominal")
        ax.set_xlabel(_label(col))
        ax.set_ylabel("samples")
        if not logx:
            ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4))
        ax.legend(fontsize=6.5, loc="best")
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[len(cols):]:
        ax.set_visible(False)
    vary = ", ".join(f"{k} {d} {100 * r:g}%" for k, (d, r) in res.varied.items())
    fig.suptitle(f"Monte Carlo, {res.values.shape[0]} samples ({vary}); errors theta_{res.info.get('body')} "
                 f"of mass {res.info.get('body')}; move '{res.info.get('profile')}' "
                 f"({res.info.get('move_time_s', float('nan')):.3g} s)", fontsize=9)
    fig.tight_layout()
    save(fig, path)
