"""libcosim (libcosimpy 0.0.6, the C++ engine) as a host: :func:`run_libcosim`, in a fresh process.

libcosim works in integer nanoseconds: ``t_n = n*step_ns/1e9``, every step exactly
``step_ns/1e9``, so its times and steps can differ from fmpy's in the last bit.  The helpers
:func:`observe`, :func:`check_end` and :func:`samples` (its observer quirks) are also used by
:mod:`torsionchain.cosim`.  libcosimpy is imported inside functions only.
"""
from __future__ import annotations

import os
from typing import Mapping, Sequence

import numpy as np

from ..timeresp import TimeResponse
from .fmu_files import HostError, run_spec
from .isolated import IsolatedError, run_isolated

__all__ = ["run_libcosim", "observe", "check_end", "samples"]


def run_libcosim(fmu_path: str | os.PathLike,
                 inputs: Mapping[str, float] | None = None,
                 outputs: Sequence[str] | None = None,
                 stop_time: float = 1.0,
                 step_size: float = 1e-3,
                 *,
                 parameters: Mapping[str, float] | None = None,
                 input_table=None,
                 log_level: str = "WARNING",
                 timeout: float = 120.0) -> TimeResponse:
    """Run one FMU in libcosimpy 0.0.6 in a fresh process.

    Fixed-step execution from t = 0 (``CosimExecution.from_step_size``, step in integer ns:
    ``step_size`` must be a whole number of nanoseconds); ``inputs`` and ``parameters`` are
    initial values, the inputs also held by an override manipulator every step; outputs
    recorded by a buffered time-series observer, one sample after initialization and one per
    step.  With ``input_table`` (as for :func:`~torsionchain.hosts.run_c_host`) the execution is
    stepped one step at a time, the override set before each step to the table interpolated at
    the step's start (fmpy's rule, ``fmpy.simulation.Input``).

    Returns
    -------
    TimeResponse
        ``info["host"] = "libcosim"``, ``returncode``, ``stdout``, ``stderr``, ``wall_s``; a
        failed child raises :class:`~torsionchain.hosts.HostError`.
    """
    spec = run_spec(fmu_path, inputs, outputs, stop_time, step_size, 0.0, parameters, input_table)
    spec["log_level"] = log_level.upper()
    try:
        res = run_isolated("torsionchain.hosts.libcosim:simulate", spec, timeout=timeout,
                           prefix="libcosim_run_")
    except IsolatedError as e:
        raise HostError.from_isolated(e, "libcosim run") from None
    res.info.update(host="libcosim", returncode=0)
    return res


def observe(observer, series, error: type = RuntimeError) -> None:
    """Start a time series on ``observer`` for each real ``(label, slave index, reference)``
    of ``series``; raise ``error`` if libcosim refuses one."""
    from libcosimpy._internal import get_last_error_message  # noqa: PLC0415
    from libcosimpy.CosimEnums import CosimVariableType  # noqa: PLC0415

    for label, idx, ref in series:
        if not observer.start_time_series(idx, ref, CosimVariableType.REAL):
            raise error(f"observe {label}: {get_last_error_message()}")


def check_end(execution, end_ns: int, error: type = RuntimeError) -> None:
    """Raise ``error`` unless ``execution`` ended without error at ``end_ns`` (ns)."""
    from libcosimpy._internal import get_last_error_message  # noqa: PLC0415

    status = execution.status()
    if status.error_code != 0 or status.current_time != end_ns:
        raise error(f"execution ended at {status.current_time} ns with error "
                    f"{status.error_code}: {get_last_error_message()}")


def samples(observer, idx: int, ref: int, n_steps: int, label: str,
            error: type = RuntimeError) -> tuple[list, list]:
    """``(times_ns, values)`` of one real recorded by a libcosim time-series observer, steps 0..n_steps.

    Raises ``error`` (its message starting with ``label``) when the observer's steps are not
    0..n_steps.
    """
    # libcosimpy 0.0.6 trims its arrays by counting zero step numbers, which
    # also drops the sample of step 0: fetch step 0 and steps 1..N apart.
    t0, s0, v0 = observer.time_series_real_samples(idx, ref, from_step=0, sample_count=2)
    t1, s1, v1 = observer.time_series_real_samples(idx, ref, from_step=1, sample_count=n_steps)
    steps = list(s0[:1]) + list(s1)
    if steps != list(range(n_steps + 1)):
        raise error(f"{label}: observer returned steps {steps[:5]}...{steps[-3:]} for 0..{n_steps}")
    return list(t0[:1]) + list(t1), list(v0[:1]) + list(v1)


# ------------------------------------------------------------------ the child --
def _grid_ns(spec: dict) -> tuple[int, int]:
    """``(step_ns, n_steps)``; the step must be a whole number of nanoseconds."""
    step_ns = int(round(spec["step_size"] * 1e9))
    if step_ns <= 0 or abs(step_ns * 1e-9 - spec["step_size"]) > 1e-6 * spec["step_size"]:
        raise ValueError(f"step_size {spec['step_size']} is not a whole number of nanoseconds")
    n_steps = -(-int(round(spec["stop_time"] * 1e9)) // step_ns)        # ceil
    if n_steps < 1:
        raise ValueError("stop_time must be at least one step")
    return step_ns, n_steps


def _table(spec: dict):
    """``(names, f(t) -> values)`` of the input table (fmpy's interpolation), or ``([], None)``."""
    table = spec["input_table"]
    if table is None:
        return [], None
    from fmpy.simulation import Input  # noqa: PLC0415

    rows = np.array(table["rows"], dtype=float)
    t_grid, values = rows[:, 0].copy(), rows[:, 1:].T.copy()

    def table_at(t: float) -> list[float]:
        v, _ = Input.interpolate(time=t, t=t_grid, table=values, after_event=True)
        return [float(x) for x in np.ravel(v)]
    return list(table["names"]), table_at


def _set_inputs(execution, idx: int, vr: dict, spec: dict, tnames, table_at):
    """Initial values of parameters and inputs; an override manipulator for the inputs (or None)."""
    from libcosimpy._internal import get_last_error_message  # noqa: PLC0415
    from libcosimpy.CosimManipulator import CosimManipulator  # noqa: PLC0415

    initial = {**spec["parameters"], **spec["inputs"]}
    if tnames:
        initial.update(zip(tnames, table_at(0.0)))
    for name, value in initial.items():
        if not execution.real_initial_value(idx, vr[name], float(value)):
            raise RuntimeError(f"initial value {name}: {get_last_error_message()}")
    if not (spec["inputs"] or tnames):
        return None
    manipulator = CosimManipulator.create_override()
    execution.add_manipulator(manipulator=manipulator)
    names = list(spec["inputs"])
    if names and not manipulator.slave_real_values(idx, [vr[n] for n in names],
                                                   [float(spec["inputs"][n]) for n in names]):
        raise RuntimeError(f"override {names}: {get_last_error_message()}")
    return manipulator


def simulate(spec: dict, workdir: str) -> TimeResponse:
    """The child of :func:`run_libcosim` (run by :func:`~torsionchain.hosts.isolated.run_isolated`)."""
    from libcosimpy._internal import get_last_error_message  # noqa: PLC0415
    from libcosimpy.CosimExecution import CosimExecution  # noqa: PLC0415
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level  # noqa: PLC0415
    from libcosimpy.CosimObserver import CosimObserver  # noqa: PLC0415
    from libcosimpy.CosimSlave import CosimLocalSlave  # noqa: PLC0415

    log_output_level(CosimLogLevel[spec["log_level"]])
    step_ns, n_steps = _grid_ns(spec)
    execution = CosimExecution.from_step_size(step_size=step_ns)
    idx = execution.add_local_slave(local_slave=CosimLocalSlave(fmu_path=spec["fmu"], instance_name="fmu"))
    if idx < 0:
        raise RuntimeError(f"libcosim refused the FMU: {get_last_error_message()}")
    vr = {v.name.decode(): v.reference for v in execution.slave_variables(idx)}
    tnames, table_at = _table(spec)
    manipulator = _set_inputs(execution, idx, vr, spec, tnames, table_at)
    observer = CosimObserver.create_time_series(buffer_size=n_steps + 1)
    execution.add_observer(observer=observer)
    outputs = spec["outputs"]
    observe(observer, [(name, idx, vr[name]) for name in outputs])

    if tnames:
        tvrs = [vr[n] for n in tnames]
        for k in range(n_steps):
            if not manipulator.slave_real_values(idx, tvrs, table_at(k * step_ns / 1e9)):
                raise RuntimeError(f"override {tnames}: {get_last_error_message()}")
            if not execution.step(1):
                raise RuntimeError(f"step {k} failed: {get_last_error_message()}")
    elif not execution.simulate_until(target_time=n_steps * step_ns):
        raise RuntimeError(f"simulate_until failed: {get_last_error_message()}")
    check_end(execution, n_steps * step_ns)

    times_ns, columns = None, []
    for name in outputs:
        tn, values = samples(observer, idx, vr[name], n_steps, name)
        if times_ns is not None and tn != times_ns:
            raise RuntimeError("observer time points differ between variables")
        times_ns = tn
        columns.append(values)
    if times_ns is None:
        times_ns = [k * step_ns for k in range(n_steps + 1)]
    time = np.array(times_ns, dtype=np.float64) / 1e9              # libcosim's to_double_time_point
    return TimeResponse(time, np.array(columns, dtype=float).T if outputs else None, outputs or None,
                        title=f"{os.path.basename(spec['fmu'])} in libcosim")
