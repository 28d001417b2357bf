"""How the cost of the batch path grows (#15): against the number of samples and of masses.

* Samples: :func:`torsionchain.response.batch_response` for the paper's chain (the run-up of
  :func:`.peers.setup_case`, dt = 1e-5 s) at 1e3 … 1e7 samples (quick: up to 1e5), next to
  the numpy fill floor (an output array of the same size filled by ``np.full``).
* Masses: random valid chains of 4 … 64 masses (:meth:`torsionchain.chain.Chain.reduced`,
  log-uniform ``J`` and ``c``, stiffness-proportional damping with a first-mode decay of 1/s),
  at a fixed number of samples.

Each point is the best and the median of a few calls with their spread; the batch path runs
one BLAS thread (it limits itself, :mod:`torsionchain.threads`).  The exponents are least-squares
slopes on log-log axes: ``time ~ samples**a`` over the samples at or past ``FIT_FROM`` (below,
the fixed costs dominate) and ``time ~ masses**b`` over all chains.  :func:`plot_scaling`
draws both curves (PNG).
"""
from __future__ import annotations

import statistics
import time

import numpy as np

__all__ = ["scaling", "plot_scaling", "fit_exponent", "random_chain", "SAMPLES", "MASSES", "FIT_FROM"]

#: samples of the cost curve (quick: up to 1e5)
SAMPLES = (1_000, 3_000, 10_000, 30_000, 100_000, 300_000, 1_000_000, 3_000_000, 10_000_000)
#: masses of the random chains (the fixed-end system has one degree of freedom less)
MASSES = (4, 8, 16, 32, 64)
#: the samples exponent is fitted from here on (fixed costs dominate shorter runs)
FIT_FROM = 10_000
_DT = 1e-5


def fit_exponent(x, y) -> float:
    """Least-squares slope of ``log y`` against ``log x``: ``y ~ x**slope``."""
    lx, ly = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    return float(np.polyfit(lx, ly, 1)[0])


def _timings(f, reps: int) -> dict:
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return {"best_s": min(ts), "median_s": statistics.median(ts), "spread_s": [min(ts), max(ts)]}


def random_chain(masses: int, rng):
    """A random valid chain of ``masses`` bodies on the motor axis, proportionally damped
    (first-mode decay 1/s, as the paper's benchmark case)."""
    from ..chain import Chain  # noqa: PLC0415
    from ..params import Damping  # noqa: PLC0415

    J = 10.0 ** rng.uniform(-4.0, -2.0, masses)          # kg·m²
    c = 10.0 ** rng.uniform(2.0, 4.0, masses - 1)        # N·m/rad
    ch = Chain.reduced(J, c)
    w = 1.0 / np.sqrt(J[1:])                             # fixed end: M = diag(J_1..J_N)
    k1 = float(np.sqrt(np.linalg.eigvalsh(w[:, None] * ch.fixed_end().K * w[None, :])[0]))
    return ch.with_damping(Damping("proportional", lam=2.0 / k1**2))


def _samples_curve(quick: bool, log) -> dict:
    from ..response import batch_response  # noqa: PLC0415
    from .peers import setup_case  # noqa: PLC0415

    ch, prof, _ = setup_case()
    fx = ch.fixed_end()
    ns = [n for n in SAMPLES if n <= (100_000 if quick else SAMPLES[-1])]
    batch_response(fx, np.arange(1000) * _DT, np.ones(1000), hold="zoh")       # imports, warm-up
    rows = []
    for n in ns:
        t = np.arange(n) * _DT
        eps = prof.eps(t)
        reps = 3 if n >= 3_000_000 else 5
        core = _timings(lambda: batch_response(fx, t, eps, hold="zoh"), reps)
        floor = _timings(lambda: np.full((n, fx.n_dof), 1.0), reps)
        rows.append({"samples": n, **core, "floor_fill_s": floor["best_s"],
                     "ratio_to_floor": core["best_s"] / floor["best_s"]})
        log(f"scaling: {n:>9d} samples: {core['best_s'] * 1e3:9.3f} ms (median {core['median_s'] * 1e3:.3f}), "
            f"floor {floor['best_s'] * 1e3:.3f} ms")
    fit = [r for r in rows if r["samples"] >= FIT_FROM]
    return {"points": rows, "exponent": fit_exponent([r["samples"] for r in fit], [r["best_s"] for r in fit]),
            "fit_range": [fit[0]["samples"], fit[-1]["samples"]], "dt_s": _DT}


def _masses_curve(quick: bool, log, seed: int = 15) -> dict:
    from ..profiles import trapezoid  # noqa: PLC0415
    from ..response import batch_response  # noqa: PLC0415

    n = 20_001 if quick else 100_001
    t = np.arange(n) * _DT
    eps = trapezoid(10.0, 0.3 * t[-1]).eps(t)
    rng = np.random.default_rng(seed)
    rows = []
    for masses in MASSES:
        fx = random_chain(masses, rng).fixed_end()
        tm = _timings(lambda: batch_response(fx, t, eps, hold="zoh"), 5)
        rows.append({"masses": masses, "dof": fx.n_dof, **tm})
        log(f"scaling: {masses:>3d} masses: {tm['best_s'] * 1e3:9.3f} ms (median {tm['median_s'] * 1e3:.3f})")
    return {"points": rows, "samples": n, "seed": seed,
            "exponent": fit_exponent([r["masses"] for r in rows], [r["best_s"] for r in rows]),
            "fit_range": [MASSES[0], MASSES[-1]]}


def scaling(quick: bool = False, log=print) -> dict:
    """The batch path's cost curves: ``{"samples": {...}, "masses": {...}}`` (see module docstring).

    ``samples["points"]``: ``samples``, ``best_s``, ``median_s``, ``spread_s`` ([min, max]),
    ``floor_fill_s``, ``ratio_to_floor``; ``masses["points"]``: ``masses``, ``dof`` and the
    timings.  ``exponent`` and ``fit_range`` in each.
    """
    return {"samples": _samples_curve(quick, log), "masses": _masses_curve(quick, log)}


def plot_scaling(doc: dict, path):
    """Two log-log panels: wall time against samples (with the fill floor and the fitted power
    law) and against masses.  Returns the (closed) figure; written atomically as PNG."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    from ..plots import legend_outside, save  # noqa: PLC0415

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8.0, 7.5))
    s = doc["samples"]
    n = np.array([r["samples"] for r in s["points"]], float)
    best = np.array([r["best_s"] for r in s["points"]])
    lo = np.array([r["spread_s"][0] for r in s["points"]])
    hi = np.array([r["spread_s"][1] for r in s["points"]])
    med = np.array([r["median_s"] for r in s["points"]])
    ax1.errorbar(n, med, yerr=[med - lo, hi - med], fmt="none", ecolor="0.6", capsize=3,
                 label="spread of the runs (min…max)")
    ax1.loglog(n, best, "o-", color="C0", label="batch_response, best")
    ax1.loglog(n, [r["floor_fill_s"] for r in s["points"]], "s--", color="C2", label="numpy fill floor (np.full)")
    a = s["exponent"]
    nf = n[n >= s["fit_range"][0]]
    bf = best[n >= s["fit_range"][0]]
    c = np.exp(np.mean(np.log(bf) - a * np.log(nf)))
    ax1.loglog(nf, c * nf**a, ":", color="k", label=f"fit: time ∝ samples^{a:.2f}")
    ax1.set_xlabel("samples (dt = 1e-5 s)")
    ax1.set_ylabel("wall time [s]")
    ax1.set_title("batch path vs number of samples (paper chain, 3 DOF)", fontsize=10)
    ax1.grid(True, which="both", alpha=0.3)
    legend_outside(ax1)

    m = doc["masses"]
    k = np.array([r["masses"] for r in m["points"]], float)
    mb = np.array([r["best_s"] for r in m["points"]])
    mlo = np.array([r["spread_s"][0] for r in m["points"]])
    mhi = np.array([r["spread_s"][1] for r in m["points"]])
    mmed = np.array([r["median_s"] for r in m["points"]])
    ax2.errorbar(k, mmed, yerr=[mmed - mlo, mhi - mmed], fmt="none", ecolor="0.6", capsize=3,
                 label="spread of the runs (min…max)")
    ax2.loglog(k, mb, "o-", color="C1", label="batch_response, best")
    b = m["exponent"]
    cb = np.exp(np.mean(np.log(mb) - b * np.log(k)))
    ax2.loglog(k, cb * k**b, ":", color="k", label=f"fit: time ∝ masses^{b:.2f}")
    ax2.set_xscale("log", base=2)
    ax2.set_xticks(k, [str(int(v)) for v in k])
    ax2.set_xlabel("number of masses (random chains)")
    ax2.set_ylabel("wall time [s]")
    ax2.set_title(f"batch path vs number of masses ({m['samples']} samples)", fontsize=10)
    ax2.grid(True, which="both", alpha=0.3)
    legend_outside(ax2)
    fig.tight_layout()
    return save(fig, path)
