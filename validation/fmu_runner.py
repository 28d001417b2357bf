"""Run an FMU with fmpy in a fresh process: the campaign's thin adapter to
:func:`torsionchain.hosts.run_fmpy` (which runs it through ``hosts.isolated.run_isolated``).

pythonfmu FMUs share one interpreter per process, an FMU rebuilt inside one process runs its
old code, and the heap can be corrupted at interpreter exit after an FMU was loaded; so each
simulation has its own child process that ends with ``os._exit``.
"""
from __future__ import annotations

from torsionchain.hosts import run_fmpy
from torsionchain.timeresp import TimeResponse

__all__ = ["run_fmu"]


def run_fmu(fmu, stop_time: float, step: float, outputs, start_values=None, inputs=None,
            timeout: float = 600.0) -> TimeResponse:
    """Simulate ``fmu`` with fmpy in a fresh process.

    Parameters
    ----------
    fmu : path
        The FMU.
    stop_time, step : float
        End time [s]; ``step`` is both the output interval and the communication step [s].
    outputs : sequence of str
        The outputs to record (``resp["q0"]``).
    start_values : mapping, optional
        Parameters (start values).
    inputs : mapping, optional
        ``{"time": t, name: values, ...}`` (sampled; fmpy sets them at every communication point).

    Returns
    -------
    TimeResponse
        ``info["wall_s"]``: wall time of the child, its start included.
    """
    return run_fmpy(fmu, outputs=list(outputs), stop_time=stop_time, step_size=step,
                    parameters=dict(start_values or {}), input_table=inputs, timeout=timeout)
