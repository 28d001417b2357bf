"""Run an FMU with fmpy in a fresh subprocess: the campaign's thin adapter to
:func:`torsionchain.hosts.run_fmpy` (one implementation of the subprocess runner).

pythonfmu FMUs share one interpreter per process, an FMU rebuilt inside one
process runs its old code, and the heap can be corrupted at interpreter exit
after an FMU was loaded; ``run_fmpy`` runs each simulation in its own child
process that ends with ``os._exit``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from torsionchain.hosts import run_fmpy

__all__ = ["FMURun", "run_fmu"]


@dataclass
class FMURun:
    """Outputs of one FMU run: ``time`` and ``outputs[name]``; ``wall_time_s`` including the child's start."""

    time: np.ndarray
    outputs: dict
    wall_time_s: float


def run_fmu(fmu, stop_time: float, step: float, outputs, start_values=None, inputs=None,
            timeout: float = 600.0) -> FMURun:
    """Simulate ``fmu`` with fmpy in a fresh process.

    ``inputs`` is ``{"time": t, name: values, ...}`` (sampled; fmpy sets them at every
    communication point).  ``step`` is both the output interval and the communication step.
    """
    t0 = time.perf_counter()
    res = run_fmpy(fmu, outputs=list(outputs), stop_time=stop_time, step_size=step,
                   parameters=dict(start_values or {}), input_table=inputs, timeout=timeout)
    return FMURun(res.time, dict(res.outputs), time.perf_counter() - t0)
