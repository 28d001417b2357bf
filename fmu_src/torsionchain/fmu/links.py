"""Backlash and friction in the gear-train FMUs (numpy and the core only, bundled).

A chain FMU takes the links of :mod:`torsionchain.nonlinear` as a gap parameter per link and the
friction of the last body, all 0 by default, and reports the mode as Integer outputs (the variables:
:func:`torsionchain.fmu.spec.chain_variables`, their names here: :class:`LinkNames`).  They come
after every other variable, so the value references of the linear variables are those of the FMUs
without links.  With every link parameter 0 the FMU takes the linear path of
:mod:`torsionchain.fmu.model` unchanged (its results are bit-identical to the FMU without links);
otherwise a :class:`LinkedChain` steps it:

* the state on the chain's coordinates ``x = (phi0, theta1..3, w0, dtheta1..3)``
  (:mod:`torsionchain.nonlinear.model`) and the mode (``contact01, mesh, contact23, friction``);
  the fixed-end FMU's rotor angle and speed at the start of each step are its inputs ``phi0``,
  ``w0`` (the prescribed motion: ``w0`` enters the actuating element's absolute speed, so the
  friction), carried over the step with the held ``eps0``;
* each communication step is cut into pieces of at most :data:`MAX_SUBGRID` bracketing intervals
  of :class:`~torsionchain.nonlinear.stepper.PiecewiseStepper` (the memory of one step stays
  bounded for any ``h``), and each piece is stepped exactly with its events located inside;
* every event is reported as one ``logInfo`` line, chattering (the stepper froze a mode) as a
  warning.
"""
from __future__ import annotations

import math

import numpy as np

from ..nonlinear.links import Friction, LinkGaps
from ..nonlinear.model import NonlinearChain
from ..nonlinear.stepper import PiecewiseStepper
from ..params import ParameterError, check_nonnegative
from .spec import LinkNames, TrainSpec, chain_variables

__all__ = ["LINK_NAMES", "LinkNames", "FOUR_MASS_LINKS", "LinkedChain", "links_from_values", "MAX_SUBGRID"]

#: bracketing intervals of the event search per stepper call: a step longer than this many
#: intervals (``PiecewiseStepper.dt_sub`` each) is taken in equal pieces
MAX_SUBGRID = 256
#: pieces one communication step may take (as the native FMUs' ``TL_MAX_PIECES``): a longer step
#: (4.6e3 s on the paper's chain) is refused, never left to run for hours
MAX_PIECES = 1_000_000

def _four_mass_links() -> tuple:
    t = chain_variables(TrainSpec.four_mass(), "Torque")
    return t.links, tuple(v.name for v in t.link_params)


#: the four-mass FMUs' link names (:class:`~torsionchain.fmu.spec.LinkNames`) and their link parameters
#: in value-reference order
FOUR_MASS_LINKS, LINK_NAMES = _four_mass_links()


def links_from_values(values: dict, names: LinkNames | None = None):
    """``(LinkGaps, Friction)`` from the FMU parameters (``names``: default the four-mass FMUs');
    raises ParameterError naming the variable."""
    names = names or FOUR_MASS_LINKS
    v = {k: check_nonnegative(k, values[k]) for k in names.parameters}
    mf, bv, mst = names.friction
    if v[mst] < v[mf]:
        raise ParameterError(mst, v[mst], f"must be >= {mf} = {v[mf]!r} (the stiction torque is at "
                             "least the Coulomb torque)")
    return (LinkGaps(tuple(v[g] for g in names.gaps), names.gaps),
            Friction(Mf=v[mf], bv=v[bv], Mst=v[mst], on="actuator"))


class LinkedChain:
    """A chain with its links, as one FMU steps it.

    Parameters
    ----------
    chain : Chain
    values : dict
        The FMU's parameter values (:data:`LINK_NAMES` among them).
    system : {"free", "fixed-end"}
    names : LinkNames
    """

    def __init__(self, chain, values: dict, system: str, names: LinkNames | None = None, links=None):
        names = names or FOUR_MASS_LINKS
        gaps, friction = links or links_from_values(values, names)
        self.names = names
        self.model = NonlinearChain(chain, gaps, friction, system=system)
        self.stepper = PiecewiseStepper(self.model)
        self.piece = MAX_SUBGRID * self.stepper.dt_sub

    @classmethod
    def from_values(cls, chain, values: dict, system: str, names: LinkNames | None = None):
        """A LinkedChain, or ``None`` when every link parameter is 0 (the linear FMU).  Raises
        ParameterError for a bad value."""
        links = links_from_values(values, names)
        if all(values[k] == 0.0 for k in names.parameters):
            return None
        return cls(chain, values, system, names, links)

    def _pieces(self, h: float) -> int:
        """The equal pieces a step ``h`` is cut into (each at most :attr:`piece` seconds)."""
        return max(1, math.ceil(h / self.piece - 1e-9))

    def refusal(self, h: float):
        """Why a step ``h`` is too long for the event search (``None``: it is not)."""
        k = self._pieces(h)
        if k <= MAX_PIECES:
            return None
        return (f"the step is too long for the event search with links ({k:.3g} pieces of {self.piece:.3g} s, "
                f"at most {MAX_PIECES}); take steps up to {MAX_PIECES * self.piece:.6g} s; step discarded, "
                "state unchanged")

    def initial_mode(self, x, u) -> tuple:
        return self.model.initial_mode(x, u)

    def step(self, x, mode, u, h: float, t0: float):
        """``(x, mode, events)`` after ``h`` with ``u`` held (zero-order hold), in equal pieces of at
        most :attr:`piece` seconds; the stuck body's speed is set to 0 first."""
        x = self.model.project(np.asarray(x, float), mode)
        k = self._pieces(h)
        d = h / k
        events = []
        for j in range(k):
            x, mode, ev = self.stepper.step(x, mode, u, u, d, t0=t0 + j * d)
            events += ev
        return x, mode, events

    def link_torques(self, x, mode, u) -> np.ndarray:
        """Reduced link torques on the motor axis, link by link (0 in a gap)."""
        m = self.model
        z = m.augment(np.asarray(x, float), np.asarray(u, float), np.zeros(2))
        return np.array([m.load_form(s, mode[s]) @ z for s in range(m.n_links)])

    def mode_outputs(self, mode) -> dict:
        out = {c: int(mode[s]) for s, c in enumerate(self.names.contacts)}
        out[self.names.stuck] = int(self.model.friction.has_events and mode[-1] == 0)
        return out

    def event_message(self, ev) -> tuple:
        """``(level, message)`` of one stepper event: logInfo, a chatter a warning."""
        if ev["element"] == "chatter":
            return ("warning", f"t = {float(ev['time'])!r} s: more than {ev['before']} events in one step "
                               "(chattering); the mode is held for the rest of the step")
        k = self.stepper.element_names.index(ev["element"])
        what = self.names.elements[k] if k < len(self.names.elements) else self.names.body
        if ev["element"] == "friction":
            change = {0: "sticks", 1: "slides forward", -1: "slides backward"}[ev["after"]]
            extra = f" (held torque {ev['held_torque']:.6g} N.m)" if "held_torque" in ev else ""
        else:
            change = {0: "opens", 1: "closes on the coast flank (+1)", -1: "closes on the drive flank (-1)"}[ev["after"]]
            mesh = self.model.chain.kinds[k] == "mesh"
            extra = f" (deflection rate {ev['rate']:.6g} {'m/s' if mesh else 'rad/s'})"
        return ("info", f"t = {ev['time']:.15g} s: {what} {change} (mode {ev['before']:+d} -> "
                        f"{ev['after']:+d}){extra}")
