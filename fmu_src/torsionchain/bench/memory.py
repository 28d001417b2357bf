"""Memory: peak RSS growth of the 800k-step run against the size of its output array (Linux)."""
from __future__ import annotations

import numpy as np

from ..hosts.isolated import run_isolated

__all__ = ["bench_memory", "memory_child"]

_SAMPLES = 800001


def _status(key: str) -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(key):
                return int(line.split()[1]) * 1024
    raise RuntimeError(f"{key} not in /proc/self/status")


def memory_child(spec, workdir) -> dict:
    """In a fresh process: baseline RSS (imports and inputs made), then the peak during the run."""
    import scipy.signal  # noqa: F401, PLC0415 - imported before the baseline, as the run needs it

    from ..response import batch_response  # noqa: PLC0415
    from .peers import setup_case  # noqa: PLC0415

    ch, prof, _ = setup_case()
    fx = ch.fixed_end()
    batch_response(fx, np.arange(1000) * 1e-5, np.ones(1000), hold="zoh")   # warm-up, imports
    t = np.arange(int(spec["samples"])) * 1e-5
    eps = prof.eps(t)                                # the inputs exist before the run
    with open("/proc/self/clear_refs", "w") as fh:   # reset the peak (VmHWM) to the current RSS
        fh.write("5")
    base = _status("VmRSS")
    batch_response(fx, t, eps, hold="zoh")
    return {"baseline": base, "run": _status("VmHWM")}


def bench_memory() -> dict:
    """Peak RSS growth of the 800k-step run (VmHWM reset after imports) vs the output array size.

    The baseline is the interpreter with its imports and the run's inputs (time grid and
    acceleration samples, made before the peak is reset); the ratio is the peak growth during
    the run over the size of the output array.  Measured in a fresh process
    (:func:`torsionchain.hosts.isolated.run_isolated`).
    """
    rss = run_isolated("torsionchain.bench.memory:memory_child", {"samples": _SAMPLES}, timeout=600,
                       prefix="tc-bench-mem-")
    out_bytes = _SAMPLES * 3 * 8
    return {"baseline_rss_bytes": rss["baseline"], "run_peak_rss_bytes": rss["run"],
            "output_array_bytes": out_bytes,
            "ratio": (rss["run"] - rss["baseline"]) / out_bytes,
            "target_ratio": 2.0}
