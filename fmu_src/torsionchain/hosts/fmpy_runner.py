"""fmpy as a host: :func:`run_fmpy`, the one fmpy run loop, in a fresh process.

``fmpy.simulate_fmu`` (Co-Simulation, ``output_interval = step``) on fmpy's communication grid
``t_n = start + n*step``; the reference the C host and libcosim are compared with.  Also
:func:`fmi2_callbacks`, fmpy callbacks whose logger calls a Python function (for masters that
drive ``FMU2Slave`` themselves).  fmpy is imported inside functions only.
"""
from __future__ import annotations

import os
from typing import Mapping, Sequence

import numpy as np

from ..timeresp import TimeResponse
from .fmu_files import HostError, run_spec
from .isolated import IsolatedError, run_isolated

__all__ = ["run_fmpy", "fmi2_callbacks"]


def fmi2_callbacks(log):
    """fmpy ``fmi2CallbackFunctions`` whose logger calls ``log(instance, status, category, message)``.

    The strings are decoded (``instance`` and ``category`` may be empty).  Keep the returned
    object alive as long as the instance (ctypes does not hold it).
    """
    from ctypes import c_void_p  # noqa: PLC0415

    from fmpy import calloc, free  # noqa: PLC0415
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,  # noqa: PLC0415
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

    def logger(env, inst, status, category, message):
        log(inst.decode(errors="replace") if inst else "", int(status),
            category.decode(errors="replace") if category else "",
            message.decode(errors="replace") if message else "")

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    cb.componentEnvironment = c_void_p(None)
    return cb


def run_fmpy(fmu_path: str | os.PathLike,
             inputs: Mapping[str, float] | None = None,
             outputs: Sequence[str] | None = None,
             stop_time: float = 1.0,
             step_size: float = 1e-3,
             *,
             start_time: float = 0.0,
             parameters: Mapping[str, float] | None = None,
             input_table=None,
             timeout: float = 120.0) -> TimeResponse:
    """Simulate ``fmu_path`` with ``fmpy.simulate_fmu`` in a fresh process.

    Parameters
    ----------
    fmu_path : path
        A .fmu (or extracted folder) with a Co-Simulation interface.
    inputs : mapping, optional
        Constant real inputs, a one-row input signal (held exactly).
    outputs : sequence of str, optional
        Real variables to record (default: all Real outputs).
    stop_time, step_size, start_time : float
        The grid ``t_n = start + n*step`` [s]; ``step_size`` is also the output interval.
    parameters : mapping, optional
        Start values.
    input_table : structured array or mapping, optional
        Time-varying inputs, first column ``'time'`` (fmpy interpolates linearly).
    timeout : float
        Seconds before the child is killed.

    Returns
    -------
    TimeResponse
        Outputs named as requested; ``info["host"] = "fmpy"``, ``returncode``, ``stdout``,
        ``stderr``, ``wall_s``.  A failed child raises :class:`HostError`.
    """
    spec = run_spec(fmu_path, inputs, outputs, stop_time, step_size, start_time, parameters, input_table)
    try:
        res = run_isolated("torsionchain.hosts.fmpy_runner:simulate", spec, timeout=timeout, prefix="fmpy_run_")
    except IsolatedError as e:
        raise HostError.from_isolated(e, "fmpy run") from None
    res.info.update(host="fmpy", returncode=0)
    return res


def _input_signals(spec: dict):
    """fmpy's input array: the table (constant inputs as extra columns) or one row of constants."""
    names = list(spec["inputs"])
    if spec["input_table"] is not None:
        tnames = spec["input_table"]["names"]
        rows = np.array(spec["input_table"]["rows"], dtype=float)
        extra = [n for n in names if n not in tnames]
        signals = np.zeros(rows.shape[0], dtype=[("time", np.float64)] + [(n, np.float64) for n in tnames + extra])
        signals["time"] = rows[:, 0]
        for j, n in enumerate(tnames):
            signals[n] = rows[:, 1 + j]
    elif names:
        # one row: fmpy holds it exactly (no interpolation arithmetic)
        extra = names
        signals = np.zeros(1, dtype=[("time", np.float64)] + [(n, np.float64) for n in names])
        signals["time"] = spec["start_time"]
    else:
        return None
    for n in extra:
        signals[n] = spec["inputs"][n]
    return signals


def simulate(spec: dict, workdir: str) -> TimeResponse:
    """The child of :func:`run_fmpy` (run by :func:`~torsionchain.hosts.isolated.run_isolated`)."""
    from fmpy import simulate_fmu  # noqa: PLC0415

    rec = simulate_fmu(spec["fmu"], fmi_type="CoSimulation", start_time=spec["start_time"],
                       stop_time=spec["stop_time"], output_interval=spec["step_size"],
                       input=_input_signals(spec), output=spec["outputs"], start_values=spec["parameters"])
    outputs = spec["outputs"]
    return TimeResponse(rec["time"], np.column_stack([rec[n] for n in outputs]) if outputs else None,
                        outputs or None, title=f"{os.path.basename(spec['fmu'])} in fmpy")
