"""Ratios measured side by side: alternating runs, the median with its spread, and the targets.

A ratio of two timings taken minutes apart on a shared machine says little; taken as
alternating pairs (a, b, a, b, ...) each pair sees the same load, and the median of the pair
ratios with its spread (min, max) shows how far one run can be trusted.  :func:`targets` lists
every target of a ``bench`` document in one flat form, which ``bench --check`` reads.
"""
from __future__ import annotations

import statistics
import time

__all__ = ["paired_ratio", "timed", "targets"]


def timed(f) -> float:
    """Wall time of one call of ``f`` [s]."""
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


def paired_ratio(measure_a, measure_b, pairs: int = 5) -> dict:
    """Median of ``measure_a() / measure_b()`` over ``pairs`` alternating pairs.

    ``measure_a`` and ``measure_b`` return a cost (seconds, or seconds per step).  Returns
    ``ratio`` (median), ``ratio_spread`` ([min, max] of the pair ratios), ``ratio_runs`` (each
    pair's ratio), and ``a_s`` / ``b_s``: the medians of the two costs.
    """
    if pairs < 1:
        raise ValueError(f"pairs = {pairs}: must be >= 1")
    a, b = [], []
    for _ in range(pairs):
        a.append(float(measure_a()))
        b.append(float(measure_b()))
    runs = [x / y for x, y in zip(a, b)]
    return {"ratio": statistics.median(runs), "ratio_spread": [min(runs), max(runs)], "ratio_runs": runs,
            "a_s": statistics.median(a), "b_s": statistics.median(b)}


def _entry(name, label, value, target, sense, spread=None) -> dict:
    if value is None:
        met = None
    else:
        met = bool(value <= target if sense == "<=" else value >= target)
    return {"name": name, "label": label, "value": value, "target": target, "sense": sense, "met": met,
            "status": {True: "met", False: "MISSED", None: "not measured"}[met], "spread": spread}


def targets(doc: dict) -> list[dict]:
    """Every target of a :func:`torsionchain.bench.run` document, in one flat list.

    Each: ``name`` (a key), ``label`` (words, as the CLI prints it), ``value``, ``target``,
    ``sense`` (``"<="`` or ``">="``), ``met`` (True, False, or None where the part could not be
    measured: its ``error``, or no value, e.g. no peer reached the accuracy), ``status``
    (``"met"``, ``"MISSED"``, ``"not measured"``) and ``spread`` ([min, max] of the pair
    ratios where measured in pairs, else None).  :func:`torsionchain.bench.missed` lists the
    ``met is False`` ones; ``bench --check`` fails on those.
    """
    out = []
    p = doc.get("peers", {})
    out.append(_entry("speedup_vs_fastest_peer", "speed-up vs the fastest peer", p.get("speedup_vs_fastest_peer"),
                      p.get("speedup_target", 100.0), ">=", p.get("speedup_spread")))
    fills = {f["samples"]: f for f in p.get("fill_floor", [])}
    for n, tgt in ((800_001, 5.0), (200_001, 8.0)):
        f = fills.get(n, {})
        out.append(_entry(f"ratio_to_floor_{n}", f"ratio to the numpy fill floor at {n} samples", f.get("ratio"),
                          f.get("target", tgt), "<=", f.get("ratio_spread")))
    mem = doc.get("memory", {})
    out.append(_entry("memory_ratio", "memory over output array", mem.get("ratio"), mem.get("target_ratio", 2.0),
                      "<="))
    ld = doc.get("loaded", {})
    for case, words in (("idle", "idle"), ("busy", "with a CPU burner per core")):
        d = ld.get(case, {})
        out.append(_entry(f"default_vs_one_thread_{case}", f"default / one BLAS thread, {words}", d.get("ratio"),
                          ld.get("target_ratio", 1.2), "<=", d.get("ratio_spread")))
    sw = doc.get("sweep", {})
    out.append(_entry("closed_form_points_per_s_one_worker", "closed-form points/s (one worker)",
                      sw.get("closed_form_points_per_s_one_worker"), sw.get("closed_form_target_per_s", 1e5), ">="))
    out.append(_entry("fmu_speedup_2_workers", "FMU sweep speed-up on 2 workers", sw.get("fmu_speedup_2_workers"),
                      sw.get("fmu_speedup_target", 1.7), ">=", sw.get("fmu_speedup_spread")))
    fs = doc.get("fmu_step", {})
    for host in ("fmpy", "libcosim"):
        d = fs.get(host, {})
        out.append(_entry(f"fmu_step_{host}_ratio", f"FMU step via {host} over floor", d.get("ratio"),
                          d.get("target_ratio", 1.5), "<=", d.get("ratio_spread")))
    nr = doc.get("native_rattle")
    for name, words in (("h_1ms", "h = 1 ms"), ("h_cycling_1_2_3ms", "h cycling 1/2/3 ms")) if nr is not None else ():
        r = nr.get(name, {})
        # the CPU time of the FMU's own thread: on a shared machine the wall time counts the others
        out.append(_entry(f"rattle_realtime_{name}", f"native rattle, x real time by CPU, {words}",
                          r.get("realtime_factor_cpu"), 20.0, ">=", r.get("realtime_factor_cpu_spread")))
        out.append(_entry(f"rattle_last_over_first_{name}",
                          f"native rattle, last over first simulated second by CPU, {words}",
                          r.get("last_over_first_cpu"), 1.5, "<=", r.get("last_over_first_cpu_spread")))
    if "native_step" not in doc:           # a document from before the native FMUs
        return out
    ns = doc["native_step"]
    c_us = ns["c_host_native_ns"] / 1e3 if ns.get("c_host_native_ns") is not None else None
    out.append(_entry("native_step_c_host_us", "native CS step in the C host [us]", c_us, 1.0, "<="))
    out.append(_entry("native_vs_pythonfmu_c_host", "pythonfmu step over the native step, C host",
                      ns.get("pythonfmu_over_native"), 50.0, ">=", ns.get("pythonfmu_over_native_spread")))
    out.append(_entry("native_fmpy_over_null", "native FMU step via fmpy over a null native FMU",
                      ns.get("fmpy_native_over_null"), 1.2, "<=", ns.get("fmpy_native_over_null_spread")))
    return out
