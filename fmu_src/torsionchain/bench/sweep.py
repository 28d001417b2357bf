"""Design-sweep throughput: closed-form points per second and the FMU sweep on 1 and 2 workers."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..hosts.isolated import safe_tempdir
from .peers import best_of
from .ratios import paired_ratio

__all__ = ["bench_sweep"]


def bench_sweep(quick: bool = False, log=print) -> dict:
    """Design-sweep throughput: closed-form points per second, and the FMU sweep's speed-up
    from 1 to 2 worker processes (targets: >= 1e5 points/s per core, >= 1.7x)."""
    from ..fmu.build import build_all  # noqa: PLC0415
    from ..sweep import SweepGrid, run_sweep  # noqa: PLC0415

    n_tp = 100 if quick else 1000
    grid = SweepGrid(np.linspace(0.5, 2, 10), np.linspace(0.5, 2, 10), np.linspace(0.05, 3, n_tp),
                     np.array([0.2, 0.4, 0.6]))
    _, _, cf = run_sweep(grid, "closed-form", n_workers=1, progress=False)
    # the evaluator itself on this one core, in process (no scheduler, no transfers)
    from ..presets import preset_chain  # noqa: PLC0415
    from ..sweep import closed_form_points  # noqa: PLC0415

    base = preset_chain("paper")
    pts = grid.points()
    t_kernel, _ = best_of(lambda: closed_form_points(pts, base.J, base.c))
    out = {"closed_form_points": cf["points"], "closed_form_points_per_s_one_worker": cf["points_per_s"],
           "closed_form_points_per_s_one_core_in_process": pts.shape[0] / t_kernel,
           "closed_form_target_per_s": 1e5}
    log(f"sweep closed form: {cf['points_per_s']:.3g} points/s on one Dask worker, "
        f"{pts.shape[0] / t_kernel:.3g} points/s in process on one core")
    _, _, cf2 = run_sweep(grid, "closed-form", n_workers=2, progress=False)
    out["closed_form_points_per_s_two_workers"] = cf2["points_per_s"]
    from ..tolerance import monte_carlo  # noqa: PLC0415

    mc = monte_carlo(base, {"c12": ("normal", 0.05), "J3": ("uniform", 0.05)},
                     n=20_000 if quick else 200_000, seed=0, n_workers=0)
    out["monte_carlo_samples_per_s_one_core"] = mc.info["samples_per_s"]
    log(f"sweep closed form on 2 workers: {cf2['points_per_s']:.3g} points/s; "
        f"monte carlo: {mc.info['samples_per_s']:.3g} samples/s on one core")
    with safe_tempdir("tc_sweep_") as tmp:
        fmu = {Path(p).stem: Path(p) for p in build_all(tmp)}["GearTrainFixedEnd"]
        g = SweepGrid(np.array([0.8, 1.2]), np.array([0.8, 1.2]), np.linspace(0.3, 1.0, 32 if quick else 64),
                      np.array([0.4]))
        # alternating pairs (1 worker, then 2): the speed-up is the median of the pairs' ratios,
        # with their spread, so one noisy run neither passes nor fails the target alone
        pairs = 3 if quick else 5
        wall = lambda w: run_sweep(g, "fmu", n_workers=w, fmu_path=fmu, progress=False)[2]["wall_time_s"]  # noqa: E731
        m = paired_ratio(lambda: wall(1), lambda: wall(2), pairs=pairs)
        lo, hi = m["ratio_spread"]
        out.update({"fmu_points": int(g.points().shape[0]), "fmu_wall_1_worker_s": m["a_s"],
                    "fmu_wall_2_workers_s": m["b_s"], "fmu_speedup_2_workers": m["ratio"],
                    "fmu_speedup_spread": m["ratio_spread"], "fmu_speedup_runs": m["ratio_runs"],
                    "fmu_speedup_pairs": pairs, "fmu_speedup_target": 1.7})
        log(f"sweep FMU: 1 worker {m['a_s']:.2f} s, 2 workers {m['b_s']:.2f} s, "
            f"speed-up {m['ratio']:.2f} (median of {pairs} pairs, {lo:.2f}..{hi:.2f})")
    return out
