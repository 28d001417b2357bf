"""``torsionchain bench``: side-by-side benchmarks, measured in one run (never timed tests).

0. First call (:func:`first_call`): the batch path's compiled kernel, compiled and loaded from
   numba's cache, in fresh processes (kept out of every ratio below).
1. Peers (:mod:`.peers`): the core's batch path for the paper's 8 s run-up and braking at
   dt = 1e-5 s against Exudyn and scipy ``solve_ivp``, each at 1e-6 relative error; the floor
   is numpy filling an output array of the same size.
   The fill floor at 800 001 and 200 001 samples: numpy filling an output array of the same
   size, timed alternately with the batch call in >= 5 pairs (:func:`.peers.fill_floor`).
2. Memory (:mod:`.memory`): peak RSS of the 800k-step run against its output array.
   Loaded machine (:mod:`.loaded`): the batch path with the default BLAS threads against one
   thread, idle and with a CPU burner per core.
3. Sweep (:mod:`.sweep`): closed-form points per second, FMU sweep speed-up on 2 workers.
4. FMU step (:mod:`.fmu_step`): cost per step through fmpy and libcosim against an FMU whose
   ``do_step`` does nothing (the wrapper's floor).
5. Cost growth (:mod:`.scaling`): the batch path against samples and masses, the train FMU's
   step against masses, with fitted exponents.

:func:`run` measures everything and returns the ``bench --json`` document;
:func:`format_report` turns it into readable lines.  Each ratio comes with its target; a
missed target is reported as missed, every ratio measured in pairs with its spread.
"""
from __future__ import annotations

import os
import platform
import sys
from pathlib import Path

import numpy as np

from .fmu_step import bench_fmu_step, build_null_fmu
from .loaded import bench_loaded, cpu_burner
from .memory import bench_memory
from .nonlinear import bench_native_rattle, bench_nonlinear_step
from .peers import DT, T_END, TARGET_ACC, bench_peers, fill_floor, setup_case
from .ratios import paired_ratio, targets
from .scaling import plot_scaling, scaling
from .sweep import bench_sweep

__all__ = ["run", "format_report", "first_call", "targets", "missed", "unmeasured", "paired_ratio", "bench_peers", "bench_memory",
           "bench_sweep", "bench_fmu_step", "bench_loaded", "bench_nonlinear_step", "cpu_burner", "fill_floor",
           "build_null_fmu", "setup_case", "T_END", "DT", "TARGET_ACC"]


def _blas() -> str:
    """The BLAS pools of this process in words (threadpoolctl), e.g. ``openblas 0.3.31, 2 threads``."""
    try:
        from threadpoolctl import threadpool_info  # noqa: PLC0415
    except ImportError:
        return "unknown (no threadpoolctl)"
    pools = [p for p in threadpool_info() if p.get("user_api") == "blas"]
    return "; ".join(f"{p.get('internal_api')} {p.get('version') or ''} ({p.get('threading_layer', '')}, "
                     f"{p['num_threads']} threads)".replace("  ", " ") for p in pools) or "none loaded"


def _machine() -> dict:
    import scipy  # noqa: PLC0415

    info = {"machine": {"python": sys.version.split()[0], "platform": platform.platform(),
                        "processor": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
                        "blas": _blas()},
            "versions": {"numpy": np.__version__, "scipy": scipy.__version__}}
    try:
        import exudyn  # noqa: PLC0415

        info["versions"]["exudyn"] = exudyn.__version__
    except ImportError:
        pass
    return info


def _part(f, *args, **kw) -> dict:
    try:
        return f(*args, **kw)
    except Exception as exc:  # noqa: BLE001 - a part that cannot run is reported
        return {"error": str(exc)[:300]}


def run(quick: bool = False, log=print, plot=None) -> dict:
    """Run every benchmark; the ``bench --json`` document.

    Keys: ``machine``, ``versions``, ``peers`` (with ``fill_floor``: the ratio to the fill floor
    at 800 001 and 200 001 samples), ``memory``, ``loaded`` (default BLAS threads over one
    thread, idle and busy: :mod:`.loaded`), ``sweep``, ``fmu_step`` (a part that cannot run holds
    ``{"error": ...}``), ``scaling``: the batch path's cost against the number of samples and of
    masses and the train FMU's step against masses, with the fitted exponents (:mod:`.scaling`;
    plotted to ``plot``, a PNG path, when given), and ``targets``: every target in one flat list
    (:func:`.ratios.targets`).  ``log`` receives one line per measurement.
    """
    info = _machine()
    first = _part(first_call, log=log)             # fresh processes: before this one compiles anything
    info["peers"] = bench_peers(quick=quick, log=log)
    info["peers"]["method"] = method = _batch_method()
    info["peers"]["first_call"] = first
    for f in info["peers"].get("fill_floor", []):
        f["method"] = method
    info["memory"] = bench_memory()
    info["loaded"] = _part(bench_loaded, quick=quick, log=log)
    info["scaling"] = scaling(quick=quick, log=log)
    if plot:
        plot_scaling(info["scaling"], plot)
    info["sweep"] = _part(bench_sweep, quick=quick, log=log)
    info["fmu_step"] = _part(bench_fmu_step, quick=quick, log=log)
    info["native_step"] = _part(_native_step, quick=quick, log=log)
    info["nonlinear_step"] = _part(bench_nonlinear_step, quick=quick, log=log)
    info["native_rattle"] = _part(bench_native_rattle, quick=quick, log=log)
    info["targets"] = targets(info)
    return info


def _batch_method() -> str:
    """The kernel the bench case's batch path runs (:func:`torsionchain.response.batch_method`)."""
    from ..response import batch_method  # noqa: PLC0415

    return batch_method(setup_case()[0].fixed_end())


def _first_call_child(spec: dict, workdir) -> dict:
    """In a fresh process: the import, the first and the second batch call of the bench case."""
    import time  # noqa: PLC0415

    t0 = time.perf_counter()
    from .. import kernels  # noqa: PLC0415
    from ..response import batch_method, batch_response  # noqa: PLC0415

    ch, prof, _ = setup_case()
    fx = ch.fixed_end()
    t = np.arange(int(spec["samples"])) * DT
    eps = prof.eps(t)
    t1 = time.perf_counter()
    batch_response(fx, t, eps, hold="zoh")
    t2 = time.perf_counter()
    batch_response(fx, t, eps, hold="zoh")
    t3 = time.perf_counter()
    return {"method": batch_method(fx), "import_s": t1 - t0, "first_call_s": t2 - t1, "second_call_s": t3 - t2,
            "cache": kernels.cache_info()}


def first_call(samples: int = 200_001, log=print) -> dict:
    """The batch path's first call (:mod:`torsionchain.kernels` compiled, or loaded from numba's
    disk cache) in fresh processes, kept out of the steady-state ratios: ``compile`` with an
    empty cache folder, ``cached`` a second process on that folder.  Each holds ``import_s``,
    ``first_call_s``, ``second_call_s`` [s] and numba's cache ``hits``/``misses``; ``method``
    is the kernel the bench case runs, ``first_call_s`` / ``first_call_cached_s`` the two
    first calls' extra time over the steady call."""
    from ..hosts.isolated import run_isolated, safe_tempdir  # noqa: PLC0415

    with safe_tempdir("tc_bench_jit_") as tmp:
        env = {"NUMBA_CACHE_DIR": str(Path(tmp) / "numba")}
        runs = {k: run_isolated("torsionchain.bench:_first_call_child", {"samples": samples}, timeout=300, env=env)
                for k in ("compile", "cached")}
    runs = {k: {f: v for f, v in r.items() if f not in ("stdout", "stderr")} for k, r in runs.items()}
    out = {"method": runs["compile"]["method"], "samples": samples, **runs}
    for key, k in (("first_call_s", "compile"), ("first_call_cached_s", "cached")):
        out[key] = runs[k]["first_call_s"] - runs[k]["second_call_s"]
    log(f"batch path ({out['method']}): first call +{out['first_call_s']:.2f} s (compile), "
        f"+{out['first_call_cached_s']:.2f} s (numba cache), steady {runs['cached']['second_call_s'] * 1e3:.1f} ms "
        f"at {samples} samples")
    return out


def _native_step(quick: bool = False, log=print) -> dict:
    """The native FMU's step: the C harness on the native, a null native and the
    pythonfmu fixed-end FMU, and fmpy on the native and null FMUs, in one run
    (:func:`torsionchain.native.bench.bench_native`)."""
    from ..fmu.build import build_all  # noqa: PLC0415
    from ..hosts.isolated import safe_tempdir  # noqa: PLC0415
    from ..native.bench import bench_native, format_native_bench  # noqa: PLC0415

    with safe_tempdir("tc_bench_native_") as tmp:
        py = {Path(p).stem: Path(p) for p in build_all(tmp)}["GearTrainFixedEnd"]
        d = bench_native(py, quick=quick)
    log(format_native_bench(d))
    return d


def missed(doc: dict) -> list[str]:
    """Names of the targets a :func:`run` document misses (``bench --check`` fails on any); a
    target that could not be measured (``met`` None) is not a miss (see :func:`unmeasured`)."""
    return [t["name"] for t in _targets(doc) if t["met"] is False]


def unmeasured(doc: dict) -> list[str]:
    """Names of the targets a :func:`run` document could not measure (a part's ``error``)."""
    return [t["name"] for t in _targets(doc) if t["met"] is None]


def _targets(doc: dict) -> list:
    return doc.get("targets") or targets(doc)


def _spread(d: dict, fmt: str = ".2f") -> str:
    s = d.get("ratio_spread")
    return f"spread {s[0]:{fmt}}..{s[1]:{fmt}}" if s else "no spread"


def _status(doc: dict, name: str) -> str:
    """``target <= 5: met`` for the target ``name`` of ``doc``."""
    for t in _targets(doc):
        if t["name"] == name:
            return f"target {t['sense']} {t['target']:g}: {t['status']}"
    return "no target"


def _peer_lines(doc: dict) -> list:
    p = doc["peers"]
    cb = p["core_batch"]
    lines = [f"core batch: {cb['wall_time_s'] * 1e3:.1f} ms for {p['samples']} samples "
             f"(error {cb['max_rel_error']:.1e} against eq 26; kernel {p.get('method') or 'n/a'})"]
    fc = p.get("first_call") or {}
    if "first_call_s" in fc:
        lines.append(f"batch path first call (kept out of the ratios): +{fc['first_call_s']:.2f} s compiling, "
                     f"+{fc['first_call_cached_s']:.2f} s from numba's cache")
    sp = p.get("speedup_vs_fastest_peer")
    lines.append(f"speed-up vs the fastest peer at <= {TARGET_ACC:g} error: "
                 f"{'n/a' if sp is None else f'{sp:.0f}x'} ({_status(doc, 'speedup_vs_fastest_peer')})")
    sizes = {f["samples"] for f in p.get("fill_floor", [])}
    if "ratio_to_floor" in p and p["samples"] not in sizes:
        lines.append(f"ratio to the numpy fill floor at {p['samples']} samples (this run's size, no target): "
                     f"{p['ratio_to_floor']:.1f}x ({_spread({'ratio_spread': p.get('ratio_to_floor_spread')}, '.1f')})")
    for f in p.get("fill_floor", []):
        lines.append(f"ratio to the numpy fill floor at {f['samples']} samples: {f['ratio']:.1f}x "
                     f"(median of {f['pairs']} alternating pairs, {_spread(f, '.1f')}; batch {f['core_s'] * 1e3:.1f} ms, "
                     f"fill {f['floor_s'] * 1e3:.2f} ms; {_status(doc, 'ratio_to_floor_' + str(f['samples']))})")
    return lines


def _loaded_lines(doc: dict) -> list:
    ld = doc.get("loaded")
    if not ld:
        return []
    if "error" in ld:
        return [f"loaded machine: unavailable: {ld['error']}"]
    lines = []
    for case, words in (("idle", "idle"), ("busy", f"with {ld['burners']} CPU burners"),
                        ("busy_uncontrolled", "kernel without its thread limit, with the burners (reference)")):
        d = ld.get(case)
        if not d:
            continue
        st = _status(doc, f"default_vs_one_thread_{case}") if case != "busy_uncontrolled" else "no target"
        lines.append(f"default / one BLAS thread, {words}: {d['ratio']:.2f} (median of {ld['pairs']} pairs, "
                     f"{_spread(d)}; {d['default_s'] * 1e3:.1f} vs {d['one_thread_s'] * 1e3:.1f} ms; {st})")
    return lines


def _scaling_lines(sc: dict) -> list:
    if not sc:
        return []
    s, m = sc["samples"], sc["masses"]
    lines = [f"cost growth of the batch path: time ~ samples^{s['exponent']:.2f} "
             f"({s['fit_range'][0]}..{s['fit_range'][1]} samples), ~ masses^{m['exponent']:.2f} "
             f"({m['fit_range'][0]}..{m['fit_range'][1]} masses, {m['samples']} samples)"]
    f = sc.get("fmu_step_masses", {})
    if "error" in f:
        lines.append(f"cost growth of the FMU step: unavailable: {f['error']}")
    elif f:
        pts = ", ".join(f"{r['masses']}: {r['best_s'] * 1e6:.0f} us" for r in f["points"])
        lines.append(f"cost growth of the train FMU step (fmpy): time ~ masses^{f['exponent']:.2f} ({pts})")
    return lines


def _sweep_line(doc: dict) -> str:
    sw = doc["sweep"]
    if "error" in sw:
        return f"sweep: unavailable: {sw['error']}"
    return (f"sweep: closed form {sw['closed_form_points_per_s_one_worker']:.3g} points/s on one Dask worker "
            f"({_status(doc, 'closed_form_points_per_s_one_worker')}), "
            f"{sw['closed_form_points_per_s_one_core_in_process']:.3g} points/s in process; "
            f"FMU sweep speed-up on 2 workers {sw['fmu_speedup_2_workers']:.2f}x "
            f"({_status(doc, 'fmu_speedup_2_workers')})")


def _fmu_step_lines(doc: dict) -> list:
    fs = doc["fmu_step"]
    if "error" in fs:
        return [f"fmu step: unavailable: {fs['error']}"]
    lines = []
    for host in ("fmpy", "libcosim"):
        d = fs.get(host, {})
        if "error" in d or not d:
            lines.append(f"fmu step via {host}: unavailable: {d.get('error', 'not measured')}")
        else:
            lines.append(f"fmu step via {host}: {d['per_step_s'] * 1e6:.1f} us vs floor "
                         f"{d['floor_per_step_s'] * 1e6:.1f} us, ratio {d['ratio']:.2f} "
                         f"(median of {len(d.get('ratio_runs') or [0])} pairs, {_spread(d)}; {fs['steps']} steps; "
                         f"{_status(doc, 'fmu_step_' + host + '_ratio')})")
    return lines


def format_report(doc: dict) -> str:
    """Readable lines of a :func:`run` document: machine, versions, each measurement with its
    spread and its target's status (met / MISSED / not measured), and a summary line."""
    m, mem = doc["machine"], doc["memory"]
    versions = ", ".join(f"{k} {v}" for k, v in doc["versions"].items())
    lines = [f"machine: Python {m['python']} on {m['platform']}, {m['processor']}, {m['cpus']} CPUs"
             + (f"; BLAS {m['blas']}" if m.get("blas") else ""),
             f"versions: {versions}"]
    lines += _peer_lines(doc)
    lines.append(f"memory: (peak - baseline) / output = {mem['ratio']:.2f} ({_status(doc, 'memory_ratio')})"
                 if "ratio" in mem else f"memory: unavailable: {mem.get('error')}")
    lines += _loaded_lines(doc)
    lines += _scaling_lines(doc.get("scaling"))
    lines.append(_sweep_line(doc))
    lines += _fmu_step_lines(doc)
    ns = doc.get("native_step", {})
    if ns and "error" not in ns:
        from ..native.bench import format_native_bench  # noqa: PLC0415

        lines += [f"{line} ({what})" for line, what in zip(
            format_native_bench(ns).splitlines(),
            (_status(doc, "native_step_c_host_us"), _status(doc, "native_vs_pythonfmu_c_host"),
             _status(doc, "native_fmpy_over_null")))]
    elif ns:
        lines.append(f"native step: not measured: {ns['error']}")
    nl = doc.get("nonlinear_step", {})
    if nl and "error" not in nl:
        lines.append(f"nonlinear step (1 ms, mesh backlash): {nl['no_event_s'] * 1e6:.0f} us without an event, "
                     f"{nl['event_s'] * 1e6:.0f} us with one ({nl['event_over_no_event']:.1f}x, spread "
                     f"{nl['event_over_no_event_spread'][0]:.1f}..{nl['event_over_no_event_spread'][1]:.1f}); "
                     f"linear exact step {nl['linear_s'] * 1e6:.1f} us")
    for name, r in doc.get("native_rattle", {}).items():
        if isinstance(r, dict) and "first_s" in r:
            for key, what in (("", "wall"), ("_cpu", "CPU")):
                lo, hi = r[f"last_over_first{key}_spread"]
                lines.append(f"native rattle ({name}, {what}): {r[f'first{key}_s'] * 1e3:.1f} -> "
                             f"{r[f'last{key}_s'] * 1e3:.1f} ms per simulated second ({r[f'last_over_first{key}']:.2f}x, "
                             f"spread {lo:.2f}..{hi:.2f}), {r[f'realtime_factor{key}']:.0f}x real time, "
                             f"{r[f'per_event{key}_s'] * 1e6:.1f} us per event"
                             + (f" ({_status(doc, 'rattle_realtime_' + name)}; last/first "
                                f"{_status(doc, 'rattle_last_over_first_' + name)})" if key else ""))
    sw = doc.get("sweep", {})
    if "monte_carlo_samples_per_s_one_core" in sw:
        lines.append(f"monte carlo: {sw['monte_carlo_samples_per_s_one_core']:.3g} samples/s on one core; "
                     f"closed-form sweep on 2 workers {sw['closed_form_points_per_s_two_workers']:.3g} points/s")
    ts, miss, unm = _targets(doc), missed(doc), unmeasured(doc)
    lines.append(f"targets: {len(ts) - len(miss) - len(unm)} met, {len(miss)} MISSED"
                 f"{' (' + ', '.join(miss) + ')' if miss else ''}, {len(unm)} not measured"
                 f"{' (' + ', '.join(unm) + ')' if unm else ''}")
    return "\n".join(lines)
