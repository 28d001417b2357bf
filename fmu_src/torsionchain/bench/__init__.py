"""``torsionchain bench``: side-by-side benchmarks, measured in one run (never timed tests).

1. Peers (:mod:`.peers`): the core's batch path for the paper's 8 s run-up and braking at
   dt = 1e-5 s against Exudyn and scipy ``solve_ivp``, each at 1e-6 relative error; the floor
   is numpy filling an output array of the same size.
2. Memory (:mod:`.memory`): peak RSS of the 800k-step run against its output array.
3. Sweep (:mod:`.sweep`): closed-form points per second, FMU sweep speed-up on 2 workers.
4. FMU step (:mod:`.fmu_step`): cost per step through fmpy and libcosim against an FMU whose
   ``do_step`` does nothing (the wrapper's floor).

:func:`run` measures everything and returns the ``bench --json`` document;
:func:`format_report` turns it into readable lines.  Each ratio comes with its target; a
missed target is reported as missed.
"""
from __future__ import annotations

import os
import platform
import sys

import numpy as np

from .fmu_step import bench_fmu_step, build_null_fmu
from .memory import bench_memory
from .peers import DT, T_END, TARGET_ACC, bench_peers, setup_case
from .ratios import paired_ratio, targets
from .scaling import plot_scaling, scaling
from .sweep import bench_sweep

__all__ = ["run", "format_report", "targets", "missed", "paired_ratio", "bench_peers", "bench_memory",
           "bench_sweep", "bench_fmu_step",
           "build_null_fmu", "setup_case", "T_END", "DT", "TARGET_ACC"]


def _machine() -> dict:
    import scipy  # noqa: PLC0415

    info = {"machine": {"python": sys.version.split()[0], "platform": platform.platform(),
                        "processor": platform.processor() or platform.machine(), "cpus": os.cpu_count()},
            "versions": {"numpy": np.__version__, "scipy": scipy.__version__}}
    try:
        import exudyn  # noqa: PLC0415

        info["versions"]["exudyn"] = exudyn.__version__
    except ImportError:
        pass
    return info


def run(quick: bool = False, log=print, plot=None) -> dict:
    """Run every benchmark; the ``bench --json`` document.

    Keys: ``machine``, ``versions``, ``peers``, ``memory``, ``sweep``, ``fmu_step`` (a part that
    cannot run holds ``{"error": ...}``), and ``targets``: every target in one flat list
    (:func:`.ratios.targets`), and ``scaling``: the batch path's cost against the number of
    samples and of masses with the fitted exponents (:mod:`.scaling`; plotted to ``plot``, a
    PNG path, when given).  ``log`` receives one line per measurement.
    """
    info = _machine()
    info["peers"] = bench_peers(quick=quick, log=log)
    info["memory"] = bench_memory()
    info["scaling"] = scaling(quick=quick, log=log)
    if plot:
        plot_scaling(info["scaling"], plot)
    try:
        info["sweep"] = bench_sweep(quick=quick, log=log)
    except Exception as exc:  # noqa: BLE001 - a part that cannot run is reported
        info["sweep"] = {"error": str(exc)[:300]}
    try:
        info["fmu_step"] = bench_fmu_step(quick=quick, log=log)
    except Exception as exc:  # noqa: BLE001
        info["fmu_step"] = {"error": str(exc)[:300]}
    info["targets"] = targets(info)
    return info


def missed(doc: dict) -> list[str]:
    """Names of the targets a :func:`run` document misses (``bench --check`` fails on any)."""
    return [t["name"] for t in doc.get("targets", targets(doc)) if not t["met"]]


def _met(ok) -> str:
    return "met" if ok else "MISSED"


def _sweep_line(sw: dict) -> str:
    if "error" in sw:
        return f"sweep: unavailable: {sw['error']}"
    cf = sw["closed_form_points_per_s_one_worker"]
    sp = sw["fmu_speedup_2_workers"]
    return (f"sweep: closed form {cf:.3g} points/s on one Dask worker (target >= 1e5: {_met(cf >= 1e5)}), "
            f"{sw['closed_form_points_per_s_one_core_in_process']:.3g} points/s in process; "
            f"FMU sweep speed-up on 2 workers {sp:.2f}x (target >= 1.7: {_met(sp >= 1.7)})")


def _fmu_step_lines(fs: dict) -> list:
    if "error" in fs:
        return [f"fmu step: unavailable: {fs['error']}"]
    lines = []
    for host in ("fmpy", "libcosim"):
        d = fs.get(host, {})
        if "error" in d or not d:
            lines.append(f"fmu step via {host}: unavailable: {d.get('error', 'not measured')}")
        else:
            spread = d.get("ratio_spread") or [d["ratio"], d["ratio"]]
            lines.append(f"fmu step via {host}: {d['per_step_s'] * 1e6:.1f} us vs floor "
                         f"{d['floor_per_step_s'] * 1e6:.1f} us, ratio {d['ratio']:.2f} "
                         f"(spread {spread[0]:.2f}..{spread[1]:.2f}) "
                         f"(target <= {d['target_ratio']:g}: {_met(d['ratio'] <= d['target_ratio'])}; "
                         f"{fs['steps']} steps)")
    return lines


def format_report(doc: dict) -> str:
    """Readable lines of a :func:`run` document (machine, versions, each ratio with its target)."""
    m, p, mem = doc["machine"], doc["peers"], doc["memory"]
    versions = ", ".join(f"{k} {v}" for k, v in doc["versions"].items())
    lines = [f"machine: Python {m['python']} on {m['platform']}, {m['processor']}, {m['cpus']} CPUs",
             f"versions: {versions}",
             f"core batch {p['core_batch']['wall_time_s']:.4f} s for {p['samples']} samples "
             f"(error {p['core_batch']['max_rel_error']:.1e})"]
    sp = p["speedup_vs_fastest_peer"]
    lines.append(f"speed-up vs the fastest peer at <= {TARGET_ACC:g} error: "
                 f"{'n/a' if sp is None else f'{sp:.0f}x'} (target >= 100x: {_met(sp and sp >= 100)})")
    r = p["ratio_to_floor"]
    spread = p.get("ratio_to_floor_spread")
    sp_txt = f", spread {spread[0]:.1f}..{spread[1]:.1f}" if spread else ""
    lines.append(f"ratio to the numpy fill floor: {r:.1f}x (median of alternating runs{sp_txt}; "
                 f"target <= 5x: {_met(r <= 5)})")
    lines.append(f"memory: (peak - baseline) / output = {mem['ratio']:.2f} (target <= 2: {_met(mem['ratio'] <= 2)})")
    sc = doc.get("scaling")
    if sc:
        lines.append(f"cost growth: time ~ samples^{sc['samples']['exponent']:.2f}, "
                     f"~ masses^{sc['masses']['exponent']:.2f} (batch path)")
    lines.append(_sweep_line(doc["sweep"]))
    lines += _fmu_step_lines(doc["fmu_step"])
    miss = missed(doc)
    lines.append(f"targets: {len(doc.get('targets', [])) - len(miss)} met, "
                 f"{len(miss)} missed{': ' + ', '.join(miss) if miss else ''}")
    return "\n".join(lines)
