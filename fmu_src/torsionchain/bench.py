"""``torsionchain bench``: side-by-side benchmarks, measured in one run (never timed tests).

1. Peers: the core's batch path (:func:`torsionchain.response.batch_response`) for the paper's
   8 s run-up and braking at dt = 1e-5 s (800 001 samples) against Exudyn on the same physical
   model and scipy ``solve_ivp`` (Radau, LSODA), each at the coarsest setting that reaches 1e-6
   relative error against the exact solution.
2. Floor: the time numpy takes to fill an output array of the same size.
3. FMU step cost through fmpy, against an FMU of the same variables whose ``do_step`` does
   nothing (the wrapper's floor).
4. Memory: peak RSS of the 800k-step run against the output array plus the interpreter baseline.

Each ratio is printed with its target; a missed target is reported as missed.
"""
from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["run_bench"]

T_END, DT = 8.0, 1e-5
TARGET_ACC = 1e-6


def _setup():
    from .modal import modal_analysis
    from .params import Damping
    from .presets import preset_chain
    from .profiles import trapezoid

    ch = preset_chain("paper")
    k1 = modal_analysis(ch.fixed_end()).k[0]
    lam = 2 * 1.0 / k1**2
    chd = ch.with_damping(Damping("proportional", lam=lam))
    return chd, trapezoid(10.0, 3.0), lam


def _best_of(f, n=3):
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
    from .response import batch_response, transient_error

    ch, prof, lam = _setup()
    fx = ch.fixed_end()
    t_end = 1.0 if quick else T_END
    n = int(round(t_end / DT))
    t = np.arange(n + 1) * DT
    eps = prof.eps(t)
    ref = transient_error(fx, prof, t).theta            # exact closed form (eq 26)
    batch_response(fx, t[:1000], eps[:1000], hold="zoh")  # imports, warm-up
    t_core, th = _best_of(lambda: batch_response(fx, t, eps, hold="zoh"), n=5)
    out = {"samples": int(t.size), "t_end_s": t_end, "dt_s": DT,
           "core_batch": {"wall_time_s": t_core, "max_rel_error": _relerr(th, ref)}}
    log(f"core batch: {t_core:.4f} s, error {out['core_batch']['max_rel_error']:.1e}")

    # scipy solve_ivp on the same fixed-end ODE, rtol refined until the accuracy is reached
    from scipy.integrate import solve_ivp

    A, Bu = fx.state_space()
    jac = lambda tt, x: A
    for method in ("Radau", "LSODA"):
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
        out[f"solve_ivp_{method}"] = res

    # Exudyn on the physical model (validation/exudyn_model.py), RK44 step refined
    try:
        from .validate import load_campaign

        camp = load_campaign()
        from exudyn_model import ExudynGearTrain  # noqa: PLC0415

        pp = camp.physical_params(lam)
        chp = camp._chain(pp)
        ex = ExudynGearTrain.from_dict(pp)
        motion = camp._scalar_motion(prof)
        res = None
        for solver, h in (("RK44", 2e-5), ("RK44", 1e-5), ("RK44", 5e-6)):
            r = ex.simulate_fixed_end(motion, 0.0, t_end, h, solver=solver)
            th_e = camp._reduced_theta(chp, r.q)[:: int(round(DT / h))][: t.size] if h < DT else \
                camp._reduced_theta(chp, r.q)
            th_e = th_e[: t.size] if h <= DT else th_e
            if h > DT:  # coarser than the output grid: compare on the Exudyn grid
                refe = transient_error(fx, prof, r.time).theta
                err = _relerr(camp._reduced_theta(chp, r.q), refe)
            else:
                err = _relerr(th_e, ref[: th_e.shape[0]])
            res = {"solver": solver, "step_size_s": h, "wall_time_s": r.wall_time_s, "max_rel_error": err}
            log(f"exudyn {solver} h {h:g}: {r.wall_time_s:.2f} s, error {err:.1e}")
            if err <= TARGET_ACC:
                break
        out["exudyn"] = res
    except Exception as exc:  # noqa: BLE001 - a missing peer is reported, not hidden
        out["exudyn"] = {"error": str(exc)[:300]}

    peers = [v["wall_time_s"] for k, v in out.items()
             if k in ("exudyn", "solve_ivp_Radau", "solve_ivp_LSODA") and isinstance(v, dict)
             and v.get("max_rel_error") is not None and v["max_rel_error"] <= TARGET_ACC]
    out["speedup_vs_fastest_peer"] = (min(peers) / t_core) if peers else None
    out["speedup_target"] = 100.0

    # the floor: numpy fills an output array of the same size
    t_floor, _ = _best_of(lambda: np.full((t.size, fx.n_dof), 1.0), n=5)
    out["floor_fill_s"] = t_floor
    out["ratio_to_floor"] = t_core / t_floor
    out["floor_target"] = 5.0
    return out


_MEM_CHILD = r"""
import sys, numpy as np
from torsionchain.bench import _setup
from torsionchain.response import batch_response
import scipy.signal
def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key):
            return int(line.split()[1]) * 1024
ch, prof, lam = _setup()
fx = ch.fixed_end()
batch_response(fx, np.arange(1000) * 1e-5, np.ones(1000), hold="zoh")   # warm-up, imports
t = np.arange(800001) * 1e-5
eps = prof.eps(t)                                # the inputs exist before the run
with open("/proc/self/clear_refs", "w") as fh:   # reset the peak (VmHWM) to the current RSS
    fh.write("5")
base = status("VmRSS")
th = batch_response(fx, t, eps, hold="zoh")
print(base, status("VmHWM"))
"""


def bench_memory() -> dict:
    """Peak RSS growth of the 800k-step run (VmHWM reset after imports) vs the output array size.

    The baseline is the interpreter with its imports and the run's inputs (time grid and
    acceleration samples, made before the peak is reset); the ratio is the peak growth during
    the run over the size of the output array."""
    p = subprocess.run([sys.executable, "-c", _MEM_CHILD], capture_output=True, text=True, check=True)
    base, peak = (int(x) for x in p.stdout.split()[-2:])
    rss = {"baseline": base, "run": peak}
    out_bytes = 800001 * 3 * 8
    return {"baseline_rss_bytes": rss["baseline"], "run_peak_rss_bytes": rss["run"],
            "output_array_bytes": out_bytes,
            "ratio": (rss["run"] - rss["baseline"]) / out_bytes,
            "target_ratio": 2.0}


def bench_sweep(quick: bool = False, log=print) -> dict:
    """Design-sweep throughput: closed-form points per second, and the FMU sweep's speed-up
    from 1 to 2 worker processes (targets: >= 1e5 points/s per core, >= 1.7x)."""
    import tempfile

    from .fmu.build import build_all
    from .sweep import SweepGrid, run_sweep

    n_tp = 100 if quick else 1000
    grid = SweepGrid(np.linspace(0.5, 2, 10), np.linspace(0.5, 2, 10), np.linspace(0.05, 3, n_tp),
                     np.array([0.2, 0.4, 0.6]))
    _, _, cf = run_sweep(grid, "closed-form", n_workers=1, progress=False)
    # the evaluator itself on this one core, in process (no scheduler, no transfers)
    from .presets import preset_chain
    from .sweep import closed_form_points

    base = preset_chain("paper")
    pts = grid.points()
    t_kernel, _ = _best_of(lambda: closed_form_points(pts, base.J, base.c))
    out = {"closed_form_points": cf["points"], "closed_form_points_per_s_one_worker": cf["points_per_s"],
           "closed_form_points_per_s_one_core_in_process": pts.shape[0] / t_kernel,
           "closed_form_target_per_s": 1e5}
    log(f"sweep closed form: {cf['points_per_s']:.3g} points/s on one Dask worker, "
        f"{pts.shape[0] / t_kernel:.3g} points/s in process on one core")
    with tempfile.TemporaryDirectory(prefix="tc_sweep_") as tmp:
        fmu = {Path(p).stem: Path(p) for p in build_all(tmp)}["GearTrainFixedEnd"]
        g = SweepGrid(np.array([0.8, 1.2]), np.array([0.8, 1.2]), np.linspace(0.3, 1.0, 16 if quick else 64),
                      np.array([0.4]))
        walls = {}
        for w in (1, 2):
            _, _, info = run_sweep(g, "fmu", n_workers=w, fmu_path=fmu, progress=False)
            walls[w] = info["wall_time_s"]
        out.update({"fmu_points": int(g.points().shape[0]), "fmu_wall_1_worker_s": walls[1],
                    "fmu_wall_2_workers_s": walls[2], "fmu_speedup_2_workers": walls[1] / walls[2],
                    "fmu_speedup_target": 1.7})
        log(f"sweep FMU: 1 worker {walls[1]:.2f} s, 2 workers {walls[2]:.2f} s, "
            f"speed-up {walls[1] / walls[2]:.2f}")
    return out


def run_bench(quick: bool = False, json_out: bool = False) -> int:
    import scipy

    log = (lambda s: print(s, file=sys.stderr)) if json_out else print
    info = {"machine": {"python": sys.version.split()[0], "platform": platform.platform(),
                        "processor": platform.processor() or platform.machine(), "cpus": os.cpu_count()},
            "versions": {"numpy": np.__version__, "scipy": scipy.__version__}}
    try:
        import exudyn

        info["versions"]["exudyn"] = exudyn.__version__
    except ImportError:
        pass
    info["peers"] = bench_peers(quick=quick, log=log)
    info["memory"] = bench_memory()
    try:
        info["sweep"] = bench_sweep(quick=quick, log=log)
    except Exception as exc:  # noqa: BLE001
        info["sweep"] = {"error": str(exc)[:300]}
    try:
        from .fmu.bench import bench_fmu_step  # noqa: PLC0415

        info["fmu_step"] = bench_fmu_step(quick=quick, log=log)
    except Exception as exc:  # noqa: BLE001
        info["fmu_step"] = {"error": str(exc)[:300]}
    if json_out:
        print(json.dumps(info, indent=2, default=float))
        return 0
    p = info["peers"]
    print(f"\nmachine: {info['machine']}\nversions: {info['versions']}")
    print(f"core batch {p['core_batch']['wall_time_s']:.4f} s for {p['samples']} samples "
          f"(error {p['core_batch']['max_rel_error']:.1e})")
    sp = p["speedup_vs_fastest_peer"]
    print(f"speed-up vs the fastest peer at <= {TARGET_ACC:g} error: "
          f"{'n/a' if sp is None else f'{sp:.0f}x'} (target >= 100x: "
          f"{'met' if sp and sp >= 100 else 'MISSED'})")
    r = p["ratio_to_floor"]
    print(f"ratio to the numpy fill floor: {r:.1f}x (target <= 5x: {'met' if r <= 5 else 'MISSED'})")
    m = info["memory"]
    print(f"memory: (peak - baseline) / output = {m['ratio']:.2f} (target <= 2: "
          f"{'met' if m['ratio'] <= 2 else 'MISSED'})")
    sw = info["sweep"]
    if "error" not in sw:
        print(f"sweep: closed form {sw['closed_form_points_per_s_one_worker']:.3g} points/s on one Dask worker "
              f"(target >= 1e5: {'met' if sw['closed_form_points_per_s_one_worker'] >= 1e5 else 'MISSED'}), "
              f"{sw['closed_form_points_per_s_one_core_in_process']:.3g} points/s in process; "
              f"FMU sweep speed-up on 2 workers {sw['fmu_speedup_2_workers']:.2f}x (target >= 1.7: "
              f"{'met' if sw['fmu_speedup_2_workers'] >= 1.7 else 'MISSED'})")
    else:
        print(f"sweep: {sw}")
    print(f"fmu step: {info['fmu_step']}")
    return 0
