"""Tolerances from the backends' own accuracy, shared by the campaigns.

* :func:`convergence_tolerance` -- a time-stepping backend (Exudyn, a held FMU input, a sampled
  quadrature) run at ``h`` and ``h/2``: for a method of order ``p`` the error at ``h/2`` is about
  ``d / (2^p - 1)`` with ``d = max |x_h - x_h/2|`` (Richardson), so ``factor * d`` bounds it with
  ``factor * (2^p - 1)`` of headroom (``factor = 2``: 6x for the trapezoidal rule, 2x for a
  first-order error);
* :func:`roundoff_tolerance` -- exact-vs-exact comparisons (closed form vs an exact
  discretization): ``factor * eps * cond``, ``cond`` the spread of the modal time scales
  ``(k_N / k_1)^2`` that the eigen-decomposition and the step matrices round in proportion to.

Used by :mod:`.campaign`, :mod:`.population` and :mod:`.train_campaign`.
"""
from __future__ import annotations

import numpy as np

__all__ = ["CONVERGENCE_FACTOR", "ROUNDOFF_FACTOR", "EXUDYN_FLOOR", "convergence_tolerance",
           "roundoff_tolerance"]

CONVERGENCE_FACTOR = 2.0   # times d = max|x_h - x_h/2|: 6x Richardson's error estimate d/3 at order 2
ROUNDOFF_FACTOR = 1e3      # times eps * cond for exact-vs-exact comparisons
EXUDYN_FLOOR = 1e-9        # relative: Exudyn's Newton tolerance 1e-10, ten times


def convergence_tolerance(err_h, err_h2, factor: float = CONVERGENCE_FACTOR, floor: float = 0.0,
                          ref=None) -> float:
    """``factor * max|err_h - err_h2|`` (divided by ``max|ref|`` when ``ref`` is given) ``+ floor``.

    Parameters
    ----------
    err_h, err_h2 : array_like
        The errors (against one reference) of the runs at ``h`` and ``h/2`` on the same grid, or the
        two results themselves: only their difference enters.
    factor : float
        The stated multiple of the difference (module docstring).
    floor : float
        Added round-off (in the units of the result: relative when ``ref`` is given).
    ref : array_like, optional
        The reference whose peak makes the tolerance relative.
    """
    a, b = np.asarray(err_h, float), np.asarray(err_h2, float)
    if a.shape != b.shape:
        raise ValueError(f"err_h {a.shape} and err_h2 {b.shape} must be on the same grid")
    d = float(np.max(np.abs(a - b))) if a.size else 0.0
    if ref is not None:
        scale = float(np.max(np.abs(ref)))
        d = d / scale if scale > 0 else d
    return factor * d + floor


def roundoff_tolerance(cond: float = 1.0, factor: float = ROUNDOFF_FACTOR) -> float:
    """``factor * eps * cond``: the relative round-off bound of an exact-vs-exact comparison."""
    return float(factor * np.finfo(float).eps * max(float(cond), 1.0))
