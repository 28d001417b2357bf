"""Peers: the core's batch path against Exudyn and scipy ``solve_ivp``, and the numpy floor.

The paper's 8 s run-up and braking at dt = 1e-5 s (800 001 samples) by
:func:`torsionchain.response.batch_response`, against Exudyn on the same physical model and
``solve_ivp`` (Radau, LSODA), each at the coarsest setting that reaches 1e-6 relative error
against the exact solution (eq 26).

The fill floor (:func:`fill_floor`): numpy filling (``np.full``) an output array of the same
size, ``(samples, dof)`` float64, as :func:`~torsionchain.response.batch_response` returns.  The
batch call and the fill are measured alternately, one of each per pair, so that both see the same
page state (each allocates a fresh output array and faults its pages in) and the same load; the
ratio is the median of >= 5 pair ratios with its spread ([min, max]).  Targets: <= 5x at the
paper's 800 001 samples, <= 8x at 200 001 (fixed costs amortize over fewer samples there)
(:data:`FLOOR_TARGETS`).
"""
from __future__ import annotations

import time

import numpy as np

from .ratios import paired_ratio, timed

__all__ = ["setup_case", "bench_peers", "best_of", "fill_floor", "T_END", "DT", "TARGET_ACC", "FLOOR_TARGETS"]

T_END, DT = 8.0, 1e-5
TARGET_ACC = 1e-6
#: (samples, target ratio to the fill floor): the 8 s run-up, and a four times shorter run
FLOOR_TARGETS = ((800_001, 5.0), (200_001, 8.0))


def setup_case():
    """The paper's chain with first-mode decay n1 = 1/s, the run-up (eps0 = 10, tp = 3 s) and ``lambda``."""
    from ..modal import modal_analysis  # noqa: PLC0415
    from ..params import Damping  # noqa: PLC0415
    from ..presets import preset_chain  # noqa: PLC0415
    from ..profiles import trapezoid  # noqa: PLC0415

    ch = preset_chain("paper")
    k1 = modal_analysis(ch.fixed_end()).k[0]
    lam = 2 * 1.0 / k1**2
    chd = ch.with_damping(Damping("proportional", lam=lam))
    return chd, trapezoid(10.0, 3.0), lam


def _solve_ivp_peer(fx, prof, t, ref, t_end, method, log) -> dict:
    """scipy ``solve_ivp`` on the same fixed-end ODE, ``rtol`` refined until the accuracy is reached."""
    from scipy.integrate import solve_ivp  # noqa: PLC0415

    A, Bu = fx.state_space()
    jac = lambda tt, x: A
    res = None
    for rtol in (1e-6, 1e-7, 1e-8, 1e-9, 1e-10):
        t0 = time.perf_counter()
        # integrate piecewise between the switching times (the RHS is discontinuous there)
        xs, x0 = [], np.zeros(A.shape[0])
        edges = [0.0] + [float(x) for x in prof.times[1:] if x < t_end] + [t_end]
        for k, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
            last = k == len(edges) - 2
            te = t[(t >= a) & ((t <= b) if last else (t < b))]
            lvl = float(prof.eps(a))
            sol = solve_ivp(lambda tt, x, lvl=lvl: A @ x + Bu[:, 0] * lvl, (a, b), x0, method=method,
                            t_eval=np.append(te, b) if te[-1] < b else te, rtol=rtol,
                            atol=rtol * 1e-5, jac=jac)
            xs.append(sol.y.T[: te.size])
            x0 = sol.y[:, -1]
        wall = time.perf_counter() - t0
        x = np.vstack(xs)[:, :fx.n_dof]
        err = _relerr(x, ref)
        res = {"method": method, "rtol": rtol, "wall_time_s": wall, "max_rel_error": err}
        log(f"solve_ivp {method} rtol {rtol:g}: {wall:.2f} s, error {err:.1e}")
        if err <= TARGET_ACC:
            break
    return res


def _exudyn_peer(fx, prof, lam, t, ref, t_end, log) -> dict:
    """Exudyn on the physical model (:mod:`torsionchain.validation.exudyn_model`), RK44 step refined."""
    from ..response import transient_error  # noqa: PLC0415

    try:
        from ..validation.campaign import physical_chain, physical_params, reduced_theta, scalar_motion  # noqa: PLC0415
        from ..validation.exudyn_model import ExudynGearTrain  # noqa: PLC0415

        pp = physical_params(lam)
        chp = physical_chain(pp)
        ex = ExudynGearTrain.from_dict(pp)
        motion = scalar_motion(prof)
        res = None
        for solver, h in (("RK44", 2e-5), ("RK44", 1e-5), ("RK44", 5e-6)):
            r = ex.simulate_fixed_end(motion, 0.0, t_end, h, solver=solver)
            th_all = reduced_theta(chp, r.states[:, :4])
            if h > DT:  # coarser than the output grid: compare on the Exudyn grid
                err = _relerr(th_all, transient_error(fx, prof, r.time).theta)
            else:
                th_e = th_all[:: int(round(DT / h))][: t.size]
                err = _relerr(th_e, ref[: th_e.shape[0]])
            res = {"solver": solver, "step_size_s": h, "wall_time_s": r.info["wall_s"], "max_rel_error": err}
            log(f"exudyn {solver} h {h:g}: {r.info['wall_s']:.2f} s, error {err:.1e}")
            if err <= TARGET_ACC:
                break
        return res
    except Exception as exc:  # noqa: BLE001 - a missing peer is reported, not hidden
        return {"error": str(exc)[:300]}


def best_of(f, n=3):
    """Best wall time of ``n`` calls of ``f`` and its last result."""
    best = np.inf
    out = None
    for _ in range(n):
        t0 = time.perf_counter()
        out = f()
        best = min(best, time.perf_counter() - t0)
    return best, out


def _relerr(x, ref):
    return float(np.max(np.abs(x - ref)) / np.max(np.abs(ref)))


def bench_peers(quick: bool = False, log=print) -> dict:
    """Wall time and error of the core batch path and its peers; speed-up and ratio to the floor.

    ``ratio_to_floor`` (with ``_spread``, ``floor_fill_s``) is measured at the run's own size;
    ``fill_floor`` lists :func:`fill_floor` at each size of :data:`FLOOR_TARGETS` with its
    ``target`` (>= 5 pairs each, 7 without ``quick``).
    """
    from ..response import batch_response, transient_error  # noqa: PLC0415

    ch, prof, lam = setup_case()
    fx = ch.fixed_end()
    t_end = 1.0 if quick else T_END
    n = int(round(t_end / DT))
    t = np.arange(n + 1) * DT
    eps = prof.eps(t)
    ref = transient_error(fx, prof, t).theta            # exact closed form (eq 26)
    batch_response(fx, t[:1000], eps[:1000], hold="zoh")  # imports, warm-up
    core_runs = []
    for _ in range(5):                                # each run kept: the speed-up's spread
        t0 = time.perf_counter()
        th = batch_response(fx, t, eps, hold="zoh")
        core_runs.append(time.perf_counter() - t0)
    t_core = min(core_runs)
    out = {"samples": int(t.size), "t_end_s": t_end, "dt_s": DT,
           "core_batch": {"wall_time_s": t_core, "max_rel_error": _relerr(th, ref)}}
    log(f"core batch: {t_core:.4f} s, error {out['core_batch']['max_rel_error']:.1e}")

    for method in ("Radau", "LSODA"):
        out[f"solve_ivp_{method}"] = _solve_ivp_peer(fx, prof, t, ref, t_end, method, log)

    out["exudyn"] = _exudyn_peer(fx, prof, lam, t, ref, t_end, log)

    peers = [v["wall_time_s"] for k, v in out.items()
             if k in ("exudyn", "solve_ivp_Radau", "solve_ivp_LSODA") and isinstance(v, dict)
             and v.get("max_rel_error") is not None and v["max_rel_error"] <= TARGET_ACC]
    out["speedup_vs_fastest_peer"] = (min(peers) / t_core) if peers else None
    # its spread from the core's 5 runs (each peer, seconds long, runs once)
    out["speedup_spread"] = [min(peers) / max(core_runs), min(peers) / min(core_runs)] if peers else None
    out["speedup_target"] = 100.0

    # the floor at the run's own size (the old keys), then at the two target sizes
    sizes = {int(t.size): None, **{n: tgt for n, tgt in FLOOR_TARGETS}}
    pairs = 5 if quick else 7
    floors = {n: fill_floor(fx, prof, n, pairs=pairs) for n in sizes}
    m = floors[int(t.size)]
    out["floor_fill_s"] = m["floor_s"]
    out["ratio_to_floor"] = m["ratio"]
    out["ratio_to_floor_spread"] = m["ratio_spread"]
    out["floor_target"] = 5.0
    out["fill_floor"] = [{**floors[n], "target": tgt} for n, tgt in FLOOR_TARGETS]
    for f in out["fill_floor"]:
        log(f"fill floor at {f['samples']} samples: batch {f['core_s'] * 1e3:.1f} ms, fill {f['floor_s'] * 1e3:.2f} ms, "
            f"ratio {f['ratio']:.1f} ({f['ratio_spread'][0]:.1f}..{f['ratio_spread'][1]:.1f}, {pairs} pairs; "
            f"target <= {f['target']:g})")
    return out


def fill_floor(fx, prof, samples: int, pairs: int = 5) -> dict:
    """The batch path over the numpy fill floor at ``samples`` samples (dt = :data:`DT`), in pairs.

    Each pair times one :func:`~torsionchain.response.batch_response` call of the run-up ``prof``
    on ``fx`` and one ``np.full((samples, dof), 1.0)`` (an output array of the same size),
    alternately, so both see the same page state and load.  Returns ``samples``, ``pairs``,
    ``ratio`` (median of the pair ratios), ``ratio_spread`` ([min, max]), ``ratio_runs``,
    ``core_s`` and ``floor_s`` (medians) [s].
    """
    from ..response import batch_response  # noqa: PLC0415

    t = np.arange(samples) * DT
    eps = prof.eps(t)
    batch_response(fx, t, eps, hold="zoh")                     # warm-up: discretization, block maps
    m = paired_ratio(lambda: timed(lambda: batch_response(fx, t, eps, hold="zoh")),
                     lambda: timed(lambda: np.full((samples, fx.n_dof), 1.0)), pairs=pairs)
    return {"samples": int(samples), "pairs": pairs, "ratio": m["ratio"], "ratio_spread": m["ratio_spread"],
            "ratio_runs": m["ratio_runs"], "core_s": m["a_s"], "floor_s": m["b_s"]}
