"""Convergence studies: each engine's error against the monolithic reference, per step.

A fixed-step master of order ``p`` has a global error ``~ C h^p``: :func:`observed_order`
fits ``p`` as the slope of ``log(error)`` against ``log(h)``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..params import ParameterError
from ..timeresp import TimeResponse
from .engines import run
from .monolithic import monolithic
from .scenario import ensure_fmus, ensure_native_fmus
from .system import CoupledSystem

__all__ = ["ConvergenceStudy", "convergence_study", "relative_error", "observed_order", "write_csv"]


def relative_error(result: TimeResponse, reference: TimeResponse, signal: str) -> float:
    """``max |x - x_ref| / max |x_ref|`` over the reference's times (which must be on the result's grid)."""
    x = result.at(reference.time)[signal]
    ref = np.asarray(reference[signal], float)
    scale = float(np.max(np.abs(ref)))
    return float(np.max(np.abs(x - ref)) / (scale if scale > 0 else 1.0))


def observed_order(steps, errors) -> float:
    """Least-squares slope of ``log(error)`` against ``log(step)``."""
    h = np.log(np.asarray(steps, float))
    e = np.log(np.asarray(errors, float))
    return float(np.polyfit(h, e, 1)[0])


def write_csv(path, result: TimeResponse) -> Path:
    """CSV ``time,<signals>`` (17 significant digits), written atomically."""
    from ..files import atomic_write_text  # noqa: PLC0415

    names, rows = result.table()
    lines = [",".join(names)] + [",".join(repr(float(v)) for v in row) for row in rows]
    atomic_write_text(path, "\n".join(lines) + "\n")
    return Path(path)


@dataclass
class ConvergenceStudy:
    """Errors of each engine against the monolithic reference, per communication step."""

    steps: list
    engines: list
    signals: list
    errors: dict        # engine -> signal -> list over steps
    orders: dict        # engine -> signal -> fitted order
    reference: TimeResponse
    results: dict       # (engine, step) -> TimeResponse
    info: dict = field(default_factory=dict)

    def table(self) -> str:
        lines = [f"{'engine':20s} {'signal':12s} " + " ".join(f"h={h:<10.3g}" for h in self.steps) + "  order"]
        for e in self.engines:
            for s in self.signals:
                lines.append(f"{e:20s} {s:12s} " + " ".join(f"{v:<12.3e}" for v in self.errors[e][s])
                             + f"  {self.orders[e][s]:.2f}")
        return "\n".join(lines)


def convergence_study(system: CoupledSystem, steps=(1e-3, 5e-4, 2.5e-4, 1.25e-4),
                      engines=("fmpy-jacobi", "fmpy-gauss-seidel", "fmpy-iterative"),
                      fmu_dir="build", signals=("gear.w0", "gear.err3", "motor.M0"), workers: int = 2,
                      reference: TimeResponse | None = None, rtol: float = 1e-10,
                      progress=None, native: bool = False) -> ConvergenceStudy:
    """Run every engine at every step (each run its own process, ``workers`` at a time) and
    compare with :func:`~torsionchain.cosim.monolithic.monolithic` on the coarsest grid (every
    step must divide it).  ``progress(engine, step)`` is called as each run completes; ``native``
    runs the native (C) FMUs (:func:`~torsionchain.cosim.engines.run`)."""
    from concurrent.futures import ThreadPoolExecutor, as_completed  # noqa: PLC0415

    steps = sorted((float(h) for h in steps), reverse=True)
    for h in steps:
        r = steps[0] / h
        if abs(r - round(r)) > 1e-9:
            raise ParameterError("steps", h, f"must divide the coarsest step {steps[0]!r}")
        system.with_step(h)            # validates that h divides the stop time
    (ensure_native_fmus if native else ensure_fmus)(fmu_dir, (system.motor_type,))
    if reference is None:
        reference = monolithic(system.with_step(steps[0]), rtol=rtol)
    from ..hosts.isolated import children_end_on_signals  # noqa: PLC0415

    jobs = [(e, h) for e in engines for h in steps]
    # SIGTERM/SIGHUP end the runs of every worker thread, then this process
    with children_end_on_signals(), ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        futs = {pool.submit(run, system.with_step(job[1]), job[0], fmu_dir, 600.0, False, native): job for job in jobs}
        results = {}
        for f in as_completed(futs):
            results[futs[f]] = f.result()
            if progress is not None:
                progress(*futs[f])
    errors = {e: {s: [relative_error(results[(e, h)], reference, s) for h in steps] for s in signals}
              for e in engines}
    orders = {e: {s: observed_order(steps, errors[e][s]) for s in signals} for e in engines}
    return ConvergenceStudy(list(steps), list(engines), list(signals), errors, orders, reference, results)
