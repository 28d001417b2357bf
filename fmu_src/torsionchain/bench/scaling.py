"""How the cost of the batch path grows: against the number of samples and of masses.

* Samples: :func:`torsionchain.response.batch_response` for the paper's chain (the run-up of
  :func:`.peers.setup_case`, dt = 1e-5 s) at 1e3 … 1e7 samples (quick: up to 1e5), next to
  the numpy fill floor (an output array of the same size filled by ``np.full``).
* Masses: random valid chains of 4 … 64 masses (:meth:`torsionchain.chain.Chain.reduced`,
  log-uniform ``J`` and ``c``, stiffness-proportional damping with a first-mode decay of 1/s),
  at a fixed number of samples.

* FMU step against masses (``fmu_step_masses``): the fixed-end FMU of the generic train
  (:func:`torsionchain.fmu.train_build.build_spec_fmus`) of random chains of 4, 8, 16, 32 masses
  (the same :func:`random_chain`, as all-shaft trains), built in a fresh process, each stepped
  through fmpy in fresh processes, the sizes in turn (:func:`torsionchain.hosts.isolated.run_isolated`,
  :func:`.fmu_step.fmpy_train_step_child`): per step, set ``eps0`` and ``Mc``, ``doStep``, get
  every output (their number grows with the masses).  ``time ~ masses**c`` over all four: the
  step is a fixed wrapper cost (fmpy, pythonfmu, the Python model) plus a part that grows with
  the masses, so ``c`` is the slope over 4..32, not an asymptote.

Each point is the best and the median of a few calls with their spread, after a warm-up call
(the compiled kernel's first call, :mod:`torsionchain.kernels`); each mass point names the
kernel its chain runs (``method``: the compiled lanes up to 8 states, numpy's block products on
one BLAS thread beyond, :mod:`torsionchain.threads`), so the masses exponent spans both.  The exponents are least-squares
slopes on log-log axes: ``time ~ samples**a`` over the samples at or past ``FIT_FROM`` (below,
the fixed costs dominate) and ``time ~ masses**b`` over all chains.  :func:`plot_scaling`
draws both curves (PNG).
"""
from __future__ import annotations

import statistics
import time

import numpy as np

__all__ = ["scaling", "plot_scaling", "fit_exponent", "random_chain", "fmu_step_masses", "SAMPLES", "MASSES",
           "FMU_MASSES", "FIT_FROM"]

#: samples of the cost curve (quick: up to 1e5)
SAMPLES = (1_000, 3_000, 10_000, 30_000, 100_000, 300_000, 1_000_000, 3_000_000, 10_000_000)
#: masses of the random chains (the fixed-end system has one degree of freedom less)
MASSES = (4, 8, 16, 32, 64)
#: the samples exponent is fitted from here on (fixed costs dominate shorter runs)
FIT_FROM = 10_000
#: masses of the train FMUs stepped through fmpy
FMU_MASSES = (4, 8, 16, 32)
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
    from ..response import batch_method, batch_response  # noqa: PLC0415

    n = 20_001 if quick else 100_001
    t = np.arange(n) * _DT
    eps = trapezoid(10.0, 0.3 * t[-1]).eps(t)
    rng = np.random.default_rng(seed)
    rows = []
    for masses in MASSES:
        fx = random_chain(masses, rng).fixed_end()
        batch_response(fx, t[:1000], eps[:1000], hold="zoh")              # its kernel compiled or loaded
        tm = _timings(lambda: batch_response(fx, t, eps, hold="zoh"), 5)
        rows.append({"masses": masses, "dof": fx.n_dof, "method": batch_method(fx), **tm})
        log(f"scaling: {masses:>3d} masses: {tm['best_s'] * 1e3:9.3f} ms (median {tm['median_s'] * 1e3:.3f})")
    return {"points": rows, "samples": n, "seed": seed,
            "exponent": fit_exponent([r["masses"] for r in rows], [r["best_s"] for r in rows]),
            "fit_range": [MASSES[0], MASSES[-1]]}


def _train_spec(masses: int, rng):
    from ..fmu.train import TrainSpec  # noqa: PLC0415
    from ..params import GearTrain, Link  # noqa: PLC0415

    ch = random_chain(masses, rng)
    train = GearTrain(tuple(float(j) for j in ch.J),
                      tuple(Link("shaft", float(c), float(b)) for c, b in zip(ch.c, ch.b)))
    return TrainSpec.from_train(train, name=f"Bench{masses}")


def fmu_step_masses(quick: bool = False, log=print, seed: int = 15) -> dict:
    """The fixed-end train FMU's cost per step through fmpy against the number of masses.

    Each size runs ``rounds`` times in a fresh process, the sizes in turn (round robin, so that a
    spell of load on a shared machine hits all of them), ``steps`` steps after a warm-up.
    Returns ``points`` (``masses``, ``outputs`` read per step, ``best_s``, ``median_s``,
    ``spread_s`` per step over the rounds), ``steps``, ``rounds``, ``exponent`` (fitted to the
    best of each size), ``fit_range``, ``seed`` (see module docstring).
    """
    from ..hosts.isolated import run_isolated, safe_tempdir  # noqa: PLC0415

    steps, rounds = (1000, 3) if quick else (4000, 5)
    rng = np.random.default_rng(seed)
    specs = [_train_spec(m, rng) for m in FMU_MASSES]
    per_step = {m: [] for m in FMU_MASSES}
    outputs = {}
    with safe_tempdir("tc_bench_train_") as tmp:
        res = run_isolated("torsionchain.fmu.train_build:build_specs_child",
                           {"specs": [s.to_dict() for s in specs], "out_dir": str(tmp), "validate": False},
                           timeout=600, prefix="tc-bench-train-build-")
        fixed = {m: p[1] for m, p in zip(FMU_MASSES, res["paths"])}
        for _ in range(rounds):          # round robin: every size sees the same spells of load
            for masses in FMU_MASSES:
                r = run_isolated("torsionchain.bench.fmu_step:fmpy_train_step_child",
                                 {"fmu": fixed[masses], "steps": steps, "repeats": 1}, timeout=600,
                                 prefix="tc-bench-train-step-")
                per_step[masses] += r["per_step_s"]
                outputs[masses] = r["outputs"]
    rows = []
    for masses, ts in per_step.items():
        rows.append({"masses": masses, "outputs": outputs[masses], "best_s": min(ts),
                     "median_s": statistics.median(ts), "spread_s": [min(ts), max(ts)]})
        log(f"scaling: FMU step, {masses:>3d} masses: {min(ts) * 1e6:8.1f} us "
            f"(median {statistics.median(ts) * 1e6:.1f} of {rounds} runs, {outputs[masses]} outputs read)")
    return {"points": rows, "steps": steps, "rounds": rounds, "seed": seed,
            "exponent": fit_exponent([r["masses"] for r in rows], [r["best_s"] for r in rows]),
            "fit_range": [FMU_MASSES[0], FMU_MASSES[-1]]}


def scaling(quick: bool = False, log=print) -> dict:
    """The cost curves: ``{"samples": {...}, "masses": {...}, "fmu_step_masses": {...}}`` (see
    module docstring; ``fmu_step_masses`` holds ``{"error": ...}`` where pythonfmu or fmpy is missing).

    ``samples["points"]``: ``samples``, ``best_s``, ``median_s``, ``spread_s`` ([min, max]),
    ``floor_fill_s``, ``ratio_to_floor``; ``masses["points"]``: ``masses``, ``dof`` and the
    timings; ``fmu_step_masses["points"]``: :func:`fmu_step_masses`.  ``exponent`` and
    ``fit_range`` in each.
    """
    out = {"samples": _samples_curve(quick, log), "masses": _masses_curve(quick, log)}
    try:
        out["fmu_step_masses"] = fmu_step_masses(quick, log)
    except Exception as exc:  # noqa: BLE001 - a part that cannot run is reported
        out["fmu_step_masses"] = {"error": str(exc)[:300]}
    return out


def _panel(ax, rows, x, color, label, exponent, xlabel, title):
    """One log-log panel: best times, the spread of the runs, the fitted power law."""
    k = np.array([r[x] for r in rows], float)
    best = np.array([r["best_s"] for r in rows])
    lo = np.array([r["spread_s"][0] for r in rows])
    hi = np.array([r["spread_s"][1] for r in rows])
    med = np.array([r["median_s"] for r in rows])
    ax.errorbar(k, med, yerr=[med - lo, hi - med], fmt="none", ecolor="0.6", capsize=3,
                label="spread of the runs (min…max)")
    ax.loglog(k, best, "o-", color=color, label=label)
    c = np.exp(np.mean(np.log(best) - exponent * np.log(k)))
    ax.loglog(k, c * k**exponent, ":", color="k", label=f"fit: time ∝ {x}^{exponent:.2f}")
    ax.set_xscale("log", base=2)
    ax.set_xticks(k, [str(int(v)) for v in k])
    ax.set_xlabel(xlabel)
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)


def plot_scaling(doc: dict, path):
    """Log-log panels: the batch path's wall time against samples (with the fill floor and the
    fitted power law) and against masses, and the train FMU's step against masses (where
    measured).  Returns the (closed) figure; written atomically as PNG."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    from ..plots import legend_outside, save  # noqa: PLC0415

    fsm = doc.get("fmu_step_masses") or {}
    has_fmu = bool(fsm.get("points"))
    fig, axes = plt.subplots(3 if has_fmu else 2, 1, figsize=(8.0, 10.5 if has_fmu else 7.5))
    ax1, ax2 = axes[0], axes[1]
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
    _panel(ax2, m["points"], "masses", "C1", "batch_response, best", m["exponent"],
           "number of masses (random chains)", f"batch path vs number of masses ({m['samples']} samples)")
    ax2.set_ylabel("wall time [s]")
    legend_outside(ax2)
    if has_fmu:
        ax3 = axes[2]
        rows = [{**r, "best_s": r["best_s"] * 1e6, "median_s": r["median_s"] * 1e6,
                 "spread_s": [v * 1e6 for v in r["spread_s"]]} for r in fsm["points"]]
        _panel(ax3, rows, "masses", "C3", "fixed-end train FMU via fmpy, best", fsm["exponent"],
               "number of masses (random chains, fixed-end train FMU)",
               "FMU step vs number of masses (set eps0, Mc; doStep; get every output)")
        ax3.set_ylabel("time per step [µs]")
        ax3.set_xticks([r["masses"] for r in rows],
                       [f"{r['masses']}\n{r['outputs']} outputs" for r in rows])
        from matplotlib.ticker import ScalarFormatter  # noqa: PLC0415

        for axis in (ax3.yaxis,):
            axis.set_major_formatter(ScalarFormatter())
            axis.set_minor_formatter(ScalarFormatter())
        legend_outside(ax3)
    fig.tight_layout()
    return save(fig, path)
