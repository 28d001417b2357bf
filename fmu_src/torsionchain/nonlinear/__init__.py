"""Backlash and friction with stiction in the chain, stepped exactly between events.

* :mod:`.links` — :class:`Backlash`, :class:`Friction` (physical parameters, validated).
* :mod:`.model` — :class:`NonlinearChain`: the chain's linear modes and their guards.
* :mod:`.stepper` — :class:`PiecewiseStepper`: ``step(x, mode, u0, u1, h) -> (x, mode, events)``,
  exact in each mode, events located on the exact trajectory (the FMU step).
* :mod:`.simulate` — :func:`simulate` (any input profile, a TimeResponse with the mode signals
  and the events), :func:`nonlinear_errors` (lost motion, impact, stop error, stick time).
* :mod:`.figure` — :func:`plot_reversal`, θ_s through a reversal with and without backlash.

Only numpy is imported (matplotlib inside the figure function).
"""
from .links import Backlash, Friction, LinkGaps
from .model import NonlinearChain
from .simulate import PiecewiseLinearInput, nonlinear_errors, simulate, state_labels
from .stepper import PiecewiseStepper
from .figure import plot_reversal, reversal_runs

__all__ = ["Backlash", "Friction", "LinkGaps", "NonlinearChain", "PiecewiseStepper", "PiecewiseLinearInput",
           "simulate", "nonlinear_errors", "state_labels", "plot_reversal", "reversal_runs"]
