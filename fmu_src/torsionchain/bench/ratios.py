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


def _entry(name, value, target, sense, spread=None) -> dict:
    met = value is not None and (value <= target if sense == "<=" else value >= target)
    return {"name": name, "value": value, "target": target, "sense": sense, "met": bool(met),
            "spread": spread}


def targets(doc: dict) -> list[dict]:
    """Every target of a :func:`torsionchain.bench.run` document: ``name``, ``value``, ``target``,
    ``sense`` (``"<="`` or ``">="``), ``met``, ``spread`` ([min, max] where measured, else None).
    A part that could not run gives its targets with ``value`` None (missed)."""
    out = []
    p = doc.get("peers", {})
    if "speedup_vs_fastest_peer" in p:
        out.append(_entry("speedup_vs_fastest_peer", p["speedup_vs_fastest_peer"], p["speedup_target"], ">="))
    if "ratio_to_floor" in p:
        out.append(_entry("ratio_to_floor", p["ratio_to_floor"], p["floor_target"], "<=",
                          p.get("ratio_to_floor_spread")))
    mem = doc.get("memory", {})
    if "ratio" in mem:
        out.append(_entry("memory_ratio", mem["ratio"], mem["target_ratio"], "<="))
    sw = doc.get("sweep", {})
    out.append(_entry("closed_form_points_per_s_one_worker", sw.get("closed_form_points_per_s_one_worker"),
                      1e5, ">="))
    out.append(_entry("fmu_speedup_2_workers", sw.get("fmu_speedup_2_workers"), 1.7, ">="))
    fs = doc.get("fmu_step", {})
    for host in ("fmpy", "libcosim"):
        d = fs.get(host, {})
        out.append(_entry(f"fmu_step_{host}_ratio", d.get("ratio"), d.get("target_ratio", 1.5), "<=",
                          d.get("ratio_spread")))
    return out
