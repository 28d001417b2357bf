"""Cross-validation at scale: closed form vs FMU vs Exudyn on N random valid four-mass trains.

Each train (:func:`random_train`) has its own gear ratio (``i12`` of 0.5, 1, 2, 3 or 5), reduced
link stiffnesses spanning up to four decades, inertias over two to three decades and one of four
damping models (none; stiffness-proportional ``b = lambda c`` with a first-mode decay ``n1``;
the mesh alone damped; every link its own ``lambda_s``, which couples the modes).  On one short
run-up and braking (``trapezoid``, ``tp ~ 1.3 T1``, until ``tT + T1``):

* the closed form: Duhamel's integral (eq 26) on the reduced chain (complex modes when the
  damping couples them);
* the fixed-end FMU (:func:`torsionchain.hosts.run_fmpy`, a fresh process per run) on the
  PHYSICAL parameters, with the acceleration held over steps aligned with tp and tT;
* Exudyn (:class:`~.exudyn_model.ExudynGearTrain`, physical coordinates, trapezoidal rule) at
  ``h`` and ``h/2``.

Tolerances come from the train itself.  The trapezoidal rule is second order, so the error at
``h/2`` is about ``d/3`` with ``d = max |theta(h) - theta(h/2)|``; a check passes when the error
is below :data:`CONVERGENCE_MULTIPLE` ``* d`` plus round-off (``ROUNDOFF * max|theta|``, the
Newton tolerance and the sum of the modal terms; the FMU adds ``FMU_ROUNDOFF * (k_N / k_1)^2 *
max|theta|``: its exact discretization rounds in proportion to the spread of the modal time
scales; 200 trains measured at most 3.2e-16 (k_N/k_1)^2).  Measured on 200 trains (seed 0): the
Exudyn error at ``h/2`` is ``d/3`` to four digits (margin 0.1667) with proportional damping; with
the mesh alone damped and without damping the stiff modes ring on out of the asymptotic range,
and the trains reach 0.48 and 0.86 of their tolerance.

Checks: Exudyn vs closed form, FMU vs closed form (round-off only: both are exact for
this input), FMU vs Exudyn.  Each train's ``margin`` is its largest error/tolerance; the
report lists the worst trains with their parameters (:func:`run_train` reruns one).
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from ..chain import Chain
from ..modal import modal_analysis
from ..params import FOUR_MASS_KEYS, GearTrain, ParameterError
from ..profiles import trapezoid
from ..response import transient_error
from .tolerances import CONVERGENCE_FACTOR, convergence_tolerance

__all__ = ["CONVERGENCE_MULTIPLE", "ROUNDOFF", "FMU_ROUNDOFF", "DAMPING_MODELS", "PopulationResult",
           "random_train", "run_train", "run_population", "population_dict", "format_population"]

CONVERGENCE_MULTIPLE = CONVERGENCE_FACTOR   # 2: error(h/2) ~ d/3 for a second-order rule, 6x headroom
ROUNDOFF = 1e-9              # Exudyn's Newton relative tolerance 1e-10, ten times
FMU_ROUNDOFF = 2e-15         # times (k_N/k_1)^2: the exact discretization's rounding (about 10 eps)
K_N_H_MAX = 1.0              # Exudyn step: k_N h at most this
DAMPING_MODELS = ("none", "proportional", "mesh", "per-link")
RATIOS = (0.5, 1.0, 2.0, 3.0, 5.0)
EPS0 = 10.0                  # run-up acceleration [rad/s^2]


def _log_uniform(rng, lo, hi):
    return float(10 ** rng.uniform(math.log10(lo), math.log10(hi)))


def random_train(seed: int, index: int) -> dict:
    """Train ``index`` of population ``seed``: physical four-mass parameters (SI) plus ``damping``
    (its model) and ``n1`` [1/s]; drawn from ``numpy.random.default_rng([seed, index])``, again
    until the train is valid (inside ``params.RANGES``)."""
    rng = np.random.default_rng([int(seed), int(index)])
    for _ in range(1000):
        try:
            train = _draw(rng)
            GearTrain.four_mass(**train["params"])
        except ParameterError:
            continue
        return {"index": int(index), "seed": int(seed), **train}
    raise ParameterError("population", (seed, index), "no valid train in 1000 draws")


def _draw(rng) -> dict:
    i12 = float(RATIOS[rng.integers(len(RATIOS))])
    rb1 = _log_uniform(rng, 0.02, 0.1)
    rb2 = rb1 * i12
    Jr = [_log_uniform(rng, 0.1, 2.0), _log_uniform(rng, 1e-3, 2e-2), _log_uniform(rng, 5e-3, 0.1),
          _log_uniform(rng, 0.3, 10.0)]                     # reduced inertias [kg m^2]
    spread = float(10 ** rng.uniform(0.0, 4.0))             # stiffness ratio max/min of the links
    e = rng.uniform(0.0, 1.0, 3)
    e = (e - e.min()) / max(np.ptp(e), 1e-12) * math.log10(spread)
    cr = 1e5 * 10 ** rng.uniform(0.0, 1.0) * 10 ** e[rng.permutation(3)]   # reduced stiffnesses
    p = dict(J0=Jr[0], J1=Jr[1], J2=Jr[2] * i12**2, J3=Jr[3] * i12**2,
             c01=float(cr[0]), c12=float(cr[1] / rb1**2), c23=float(cr[2] * i12**2),
             b01=0.0, b12=0.0, b23=0.0, rb1=rb1, rb2=rb2)
    model = DAMPING_MODELS[rng.integers(len(DAMPING_MODELS))]
    n1 = _log_uniform(rng, 0.3, 5.0) if model != "none" else 0.0
    if model != "none":
        k1 = modal_analysis(Chain.from_train(GearTrain.four_mass(**p)).fixed_end()).k[0]
        lam = 2.0 * n1 / k1**2
        fac = {"proportional": (1.0, 1.0, 1.0), "mesh": (0.0, 3.0, 0.0),
               "per-link": tuple(10 ** rng.uniform(-1.0, 1.0, 3))}[model]
        for b, c, f in zip(("b01", "b12", "b23"), ("c01", "c12", "c23"), fac):
            p[b] = float(f * lam * p[c])
    return {"damping": model, "n1": n1, "params": p}


# ----------------------------------------------------------------------------- one train
def _grid(chain: Chain, quick: bool):
    """Output step ``h_f = T1/100`` (the FMU's), ``tp = 130 h_f``, stop ``tT + 100 h_f`` (40 quick);
    Exudyn's ``h = h_f / m`` with ``k1 h <= 2 pi/1000`` (250 quick) and ``k_N h <= K_N_H_MAX``
    (Exudyn's Newton iteration on the numerically differentiated mesh connector failed at
    ``k_N h = 3`` on 2 of 200 trains; the stiff modes also stay in the asymptotic range)."""
    k = modal_analysis(chain.with_b(np.zeros_like(chain.c)).fixed_end()).k
    T1 = 2 * math.pi / k[0]
    h_f = T1 / 100
    n_tp = 130
    n_stop = 2 * n_tp + (40 if quick else 100)
    m = max(4 if quick else 10, math.ceil(k[-1] * h_f / K_N_H_MAX))
    return k, h_f, n_tp, n_stop, h_f / m


def _exudyn(p: dict, chain: Chain, prof, t_stop: float, h: float, stride: int):
    from .campaign import reduced_theta, scalar_motion  # noqa: PLC0415
    from .exudyn_model import ExudynGearTrain  # noqa: PLC0415

    r = ExudynGearTrain.from_dict(p).simulate_fixed_end(scalar_motion(prof), 0.0, t_stop, h, solver="trapezoidal")
    return reduced_theta(chain, r.states[:, :4])[::stride], r.info["wall_s"]


def _fmu(fmu_path, p: dict, prof, t_stop: float, h: float):
    from .campaign import run_fixed  # noqa: PLC0415 - the campaign's aligned, held fixed-end run

    fr = run_fixed({"GearTrainFixedEnd": fmu_path}, p, stop=t_stop, h=h, eps=prof.eps, Mc=0.0, prof=prof)
    return np.column_stack([fr[f"theta{s}"] for s in (1, 2, 3)]), fr.info["wall_s"]


def _err(a, b) -> float:
    n = min(len(a), len(b))
    return float(np.max(np.abs(a[:n] - b[:n])))


def run_train(train: dict, fmu_path=None, quick: bool = False) -> dict:
    """Run the three backends on one train of :func:`random_train` (or the same dict with other
    ``params``) and check them against each other; returns a JSON-able dict."""
    p = {k: float(train["params"][k]) for k in FOUR_MASS_KEYS}
    chain = Chain.from_train(GearTrain.four_mass(**p))
    k, h_f, n_tp, n_stop, h_ex = _grid(chain, quick)
    prof = trapezoid(EPS0, n_tp * h_f)
    t_stop = n_stop * h_f
    tt = np.arange(n_stop + 1) * h_f
    t0 = time.perf_counter()
    th_cf = transient_error(chain.fixed_end(), prof, tt).theta
    walls = {"closed_form_s": time.perf_counter() - t0}
    m = int(round(h_f / h_ex))
    for attempt in range(3):               # a failed Newton iteration: the steps halved, at most twice
        try:
            th_h, walls["exudyn_h_s"] = _exudyn(p, chain, prof, t_stop, h_f / m, m)
            th_h2, walls["exudyn_h2_s"] = _exudyn(p, chain, prof, t_stop, h_f / (2 * m), 2 * m)
            break
        except Exception:  # noqa: BLE001 - Exudyn's SolverError is not importable by name
            if attempt == 2:
                raise
            m *= 2
    h_ex = h_f / m
    scale = float(np.max(np.abs(th_cf)))
    n_common = min(len(th_h), len(th_h2))
    d = _err(th_h, th_h2)
    r = ROUNDOFF * scale
    r_fmu = FMU_ROUNDOFF * (k[-1] / k[0]) ** 2 * scale
    tol_ex = convergence_tolerance(th_h[:n_common], th_h2[:n_common], factor=CONVERGENCE_MULTIPLE, floor=r)
    checks = [("exudyn vs closed form", _err(th_h2, th_cf), tol_ex)]
    if fmu_path is not None:
        th_f, walls["fmu_s"] = _fmu(fmu_path, p, prof, t_stop, h_f)
        checks += [("fmu vs closed form", _err(th_f, th_cf), r_fmu + 64 * np.finfo(float).eps * scale),
                   ("fmu vs exudyn", _err(th_f, th_h2), tol_ex + r_fmu)]
    out = {c: [{"name": n, "max_abs_error_rad": e, "tolerance_rad": t, "ratio": e / t, "passed": bool(e <= t)}
               for n, e, t in checks] for c in ("checks",)}
    margin = max(e / t for _, e, t in checks)
    c_red = chain.c
    out.update({k_: train[k_] for k_ in ("index", "seed", "damping", "n1")})
    out.update(params=p, i12=p["rb2"] / p["rb1"], stiffness_ratio=float(c_red.max() / c_red.min()),
               k_rad_s=[float(x) for x in k], h_output_s=h_f, h_exudyn_s=h_ex, tp_s=prof.times[1], t_stop_s=t_stop,
               peak_theta_rad=scale, exudyn_convergence_rad=d, roundoff_rad=r, fmu_roundoff_rad=r_fmu,
               margin=margin, passed=bool(margin <= 1.0), wall=walls)
    return out


def _train_task(seed: int, index: int, fmu_path, quick: bool) -> dict:
    from ..threads import single_blas_thread  # noqa: PLC0415

    train = random_train(seed, index)
    with single_blas_thread():
        try:
            return run_train(train, fmu_path, quick)
        except Exception as exc:  # noqa: BLE001 - a failing train is a failed, reported result
            return {**train, "checks": [], "margin": math.inf, "passed": False,
                    "error": f"{type(exc).__name__}: {exc}"[:400]}


# ----------------------------------------------------------------------------- population
@dataclass
class PopulationResult:
    trains: list
    seed: int
    wall_time_s: float
    workers: int
    info: dict = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return all(t["passed"] for t in self.trains)

    def worst(self, count: int = 5) -> list:
        """The ``count`` trains with the largest error/tolerance."""
        return sorted(self.trains, key=lambda t: -t["margin"])[:count]


def run_population(n: int, seed: int = 0, scheduler=None, n_workers: int = 2, quick: bool = False,
                   fmu=None, progress: bool = True, timeout: float = 60.0) -> PopulationResult:
    """Validate ``n`` random trains (:func:`random_train`) on Dask, one task per train.

    ``scheduler``: a ``dask.distributed`` address, else a LocalCluster of ``n_workers`` one-thread
    processes (``n_workers=0``: in this process).  ``fmu``: a GearTrainFixedEnd FMU (default: built
    once into a temporary folder; on a remote cluster give a path every worker can read).
    Exudyn (the ``validation`` extra) must be installed: without it this raises ParameterError.
    """
    n = int(n)
    if n < 1:
        raise ParameterError("population", n, "must be >= 1")
    try:
        from . import exudyn_model  # noqa: F401, PLC0415
    except ImportError as exc:
        raise ParameterError("validation", "exudyn", f"{exc}") from None
    import tempfile  # noqa: PLC0415

    with tempfile.TemporaryDirectory(prefix="tc_population_") as tmp:
        fmu_path = str(fmu) if fmu is not None else str(_build_fmu(tmp))
        t0 = time.perf_counter()
        if not scheduler and n_workers == 0:
            trains = []
            for i in range(n):
                trains.append(_train_task(seed, i, fmu_path, quick))
                _progress(progress, i + 1, n, t0, trains[-1])
            workers = 0
        else:
            trains, workers = _on_dask(n, seed, fmu_path, quick, scheduler, n_workers, progress, timeout)
        wall = time.perf_counter() - t0
    return PopulationResult(trains, int(seed), wall, workers, {"quick": bool(quick), "fmu": fmu_path})


def _build_fmu(tmp):
    from ..fmu.build import build  # noqa: PLC0415

    return build(["GearTrainFixedEnd"], tmp)[0]


def _progress(on: bool, done: int, total: int, t0: float, last: dict) -> None:
    if on:
        el = time.perf_counter() - t0
        bad = "" if last["passed"] else f" (train {last['index']} FAILED)"
        print(f"\rpopulation: {done}/{total} trains, {done / max(el, 1e-9):.2f} trains/s{bad}", end="",
              file=sys.stderr, flush=True)
        if done == total:
            print(file=sys.stderr)


def _on_dask(n, seed, fmu_path, quick, scheduler, n_workers, progress, timeout):
    from dask.distributed import as_completed  # noqa: PLC0415

    from ..cluster import cluster_client  # noqa: PLC0415 - the package's one way to open a cluster

    with cluster_client(scheduler, int(n_workers), timeout) as client:
        t0 = time.perf_counter()
        futs = [client.submit(_train_task, seed, i, fmu_path, quick, pure=False) for i in range(n)]
        trains = [None] * n
        index = {f.key: i for i, f in enumerate(futs)}
        for done, fut in enumerate(as_completed(futs), 1):
            trains[index[fut.key]] = fut.result()
            _progress(progress, done, n, t0, trains[index[fut.key]])
        workers = len(client.nthreads())
    return trains, workers


# ----------------------------------------------------------------------------- report
def population_dict(res: PopulationResult, worst: int = 5) -> dict:
    """The JSON document: summary, the worst trains (with parameters, to rerun), every train."""
    margins = np.array([t["margin"] for t in res.trains], float)
    by_model = {}
    for t in res.trains:
        by_model.setdefault(t.get("damping"), []).append(t["margin"])
    return {"trains": len(res.trains), "passed": res.passed, "failed": int(sum(not t["passed"] for t in res.trains)),
            "seed": res.seed, "wall_time_s": res.wall_time_s, "workers": res.workers,
            "margin_median": float(np.median(margins)), "margin_max": float(margins.max()),
            "margin_max_by_damping": {k: float(max(v)) for k, v in by_model.items()},
            "tolerance_rule": {"convergence_multiple": CONVERGENCE_MULTIPLE, "roundoff": ROUNDOFF,
                               "fmu_roundoff": FMU_ROUNDOFF},
            "worst": res.worst(worst), "all": res.trains, **res.info}


def format_population(res: PopulationResult, worst: int = 5) -> str:
    """A text summary: pass/fail counts and the worst trains with their parameters (repr floats)."""
    doc = population_dict(res, worst)
    lines = [f"population of {doc['trains']} trains (seed {res.seed}): {doc['failed']} failed; "
             f"max error/tolerance {doc['margin_max']:.3g}, median {doc['margin_median']:.3g}; "
             f"{res.wall_time_s:.1f} s on {res.workers} workers",
             f"worst {worst} (rerun: torsionchain.validation.population.run_train(random_train({res.seed}, index))):"]
    for t in doc["worst"]:
        checks = ", ".join(f"{c['name']} {c['max_abs_error_rad']:.2e}/{c['tolerance_rad']:.2e}" for c in t["checks"])
        lines.append(f"  #{t['index']} {'ok  ' if t['passed'] else 'FAIL'} margin {t['margin']:.3g} "
                     f"damping={t.get('damping')} i12={t.get('i12', float('nan')):g} "
                     f"c-ratio={t.get('stiffness_ratio', float('nan')):.3g}: {checks or t.get('error')}")
        lines.append("     params " + ", ".join(f"{k}={v!r}" for k, v in t["params"].items()))
    return "\n".join(lines)
