"""Backlash and friction in the four-mass gear-train FMUs (numpy and the core only, bundled).

The FMUs ``GearTrainTorque`` and ``GearTrainFixedEnd`` take the links of
:mod:`torsionchain.nonlinear` as six parameters, all 0 by default (:data:`LINK_PARAMETERS`), and
report the mode as four Integer outputs (:data:`MODE_OUTPUTS`).  Both lists come after every
variable the FMUs had before, so the old value references are unchanged.  With every link
parameter 0 the FMU takes the linear path of :mod:`torsionchain.fmu.model` unchanged (its results
are bit-identical to the FMU without links); otherwise a :class:`LinkedChain` steps it:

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

from dataclasses import dataclass

from ..nonlinear.links import Friction, LinkGaps
from ..nonlinear.model import NonlinearChain
from ..nonlinear.stepper import PiecewiseStepper
from ..params import ParameterError, check_nonnegative
from .variables import Var

__all__ = ["LINK_PARAMETERS", "MODE_OUTPUTS", "LINK_NAMES", "LinkNames", "FOUR_MASS_LINKS", "LinkedChain",
           "links_from_values", "train_links", "MAX_SUBGRID"]

#: bracketing intervals of the event search per stepper call: a step longer than this many
#: intervals (``PiecewiseStepper.dt_sub`` each) is taken in equal pieces
MAX_SUBGRID = 256
#: pieces one communication step may take (as the native FMUs' ``TL_MAX_PIECES``): a longer step
#: (4.6e3 s on the paper's chain) is refused, never left to run for hours
MAX_PIECES = 1_000_000

LINK_PARAMETERS = (
    Var("backlash", "parameter", "m", "Length",
        "Total backlash (gap) of the mesh 1-2 along the line of action: no mesh force while "
        "|rb2 q2 - rb1 q1| < backlash/2 (MSL ElastoBacklash); 0: no gap (the linear mesh); must be >= 0",
        0.0, 0.0, role="TC_R_P_GAP", index=1),
    Var("backlash01", "parameter", "rad", "Angle",
        "Angular play of the shaft coupling rotor - gear 1 (link 0-1), total; must be >= 0", 0.0, 0.0,
        role="TC_R_P_GAP", index=0),
    Var("backlash23", "parameter", "rad", "Angle",
        "Angular play of the shaft coupling gear 2 - actuating element (link 2-3), total; must be >= 0",
        0.0, 0.0, role="TC_R_P_GAP", index=2),
    Var("Mf", "parameter", "N.m", "Torque",
        "Coulomb friction torque on the actuating element (body 3) in its own axis, -Mf sign(w3) "
        "while it slides (MSL BearingFriction); must be >= 0 and <= Mst", 0.0, 0.0, role="TC_R_P_MF", index=3),
    Var("bv", "parameter", "N.m.s/rad", "RotationalDampingConstant",
        "Viscous bearing friction on the actuating element, -bv w3; must be >= 0", 0.0, 0.0,
        role="TC_R_P_BV", index=3),
    Var("Mst", "parameter", "N.m", "Torque",
        "Stiction (break-away) torque of the actuating element: while w3 = 0 it holds any torque up "
        "to Mst and breaks away beyond; must be >= Mf", 0.0, 0.0, role="TC_R_P_MST", index=3),
)
LINK_NAMES = tuple(v.name for v in LINK_PARAMETERS)

MODE_OUTPUTS = (
    Var("mesh_contact", "output", None, None,
        "Mesh 1-2 with backlash, by the deflection delta = rb2 q2 - rb1 q1: -1 on the drive flank "
        "(delta < -backlash/2, gear 1 drives gear 2 forward; F12 < 0), 0 in the gap, +1 on the coast "
        "flank (delta > backlash/2, gear 2 pushes back, as in braking; F12 > 0); always +1 without "
        "backlash (the linear mesh carries either sign)",
        min=-1.0, max=1.0, type="Integer", role="TC_R_O_CONTACT", index=1),
    Var("stuck3", "output", None, None,
        "1 while the actuating element sticks (w3 = 0, held by friction up to Mst), else 0",
        min=0.0, max=1.0, type="Integer", role="TC_R_O_STUCK", index=3),
    Var("contact01", "output", None, None,
        "Shaft coupling 0-1 with play: -1 the rotor drives forward (T01 < 0), 0 in the play, +1 "
        "driven back (T01 > 0); always +1 without backlash01",
        min=-1.0, max=1.0, type="Integer", role="TC_R_O_CONTACT", index=0),
    Var("contact23", "output", None, None,
        "Shaft coupling 2-3 with play: -1 gear 2 drives forward (T23 < 0), 0 in the play, +1 "
        "driven back (T23 > 0); always +1 without backlash23",
        min=-1.0, max=1.0, type="Integer", role="TC_R_O_CONTACT", index=2),
)


@dataclass(frozen=True)
class LinkNames:
    """The FMU variable names of a chain's links: one gap parameter, one mode output, one load output
    and a readable name (for the log) per link, in link order; the friction parameters
    ``(Mf, bv, Mst)`` and the stuck output of the last body."""

    gaps: tuple
    contacts: tuple
    loads: tuple
    elements: tuple
    friction: tuple
    stuck: str
    body: str = "the last body"

    @property
    def parameters(self) -> tuple:
        return self.gaps + self.friction

    def linear_outputs(self) -> dict:
        """The mode outputs of the linear chain: every link in contact (+1), nothing stuck."""
        return dict({c: 1 for c in self.contacts}, **{self.stuck: 0})


#: the four-mass FMUs' names (the variables above)
FOUR_MASS_LINKS = LinkNames(gaps=("backlash01", "backlash", "backlash23"),
                            contacts=("contact01", "mesh_contact", "contact23"), loads=("T01", "F12", "T23"),
                            elements=("shaft coupling 0-1", "mesh 1-2", "shaft coupling 2-3"),
                            friction=("Mf", "bv", "Mst"), stuck="stuck3", body="actuating element")


def links_from_values(values: dict, names: LinkNames = FOUR_MASS_LINKS):
    """``(LinkGaps, Friction)`` from the FMU parameters; raises ParameterError naming the variable."""
    v = {k: check_nonnegative(k, values[k]) for k in names.parameters}
    mf, bv, mst = names.friction
    if v[mst] < v[mf]:
        raise ParameterError(mst, v[mst], f"must be >= {mf} = {v[mf]!r} (the stiction torque is at "
                             "least the Coulomb torque)")
    return (LinkGaps(tuple(v[g] for g in names.gaps), names.gaps),
            Friction(Mf=v[mf], bv=v[bv], Mst=v[mst], on="actuator"))


class LinkedChain:
    """The four-mass chain with its links, as one FMU steps it.

    Parameters
    ----------
    chain : Chain
    values : dict
        The FMU's parameter values (:data:`LINK_NAMES` among them).
    system : {"free", "fixed-end"}
    names : LinkNames
    """

    def __init__(self, chain, values: dict, system: str, names: LinkNames = FOUR_MASS_LINKS, links=None):
        gaps, friction = links or links_from_values(values, names)
        self.names = names
        self.model = NonlinearChain(chain, gaps, friction, system=system)
        self.stepper = PiecewiseStepper(self.model)
        self.piece = MAX_SUBGRID * self.stepper.dt_sub

    @classmethod
    def from_values(cls, chain, values: dict, system: str, names: LinkNames = FOUR_MASS_LINKS):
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


def train_links(spec) -> tuple:
    """``(parameters, outputs, LinkNames)`` of the links of a train FMU (:mod:`.train`, ``spec`` a
    :class:`~torsionchain.fmu.train.TrainSpec`): a gap ``backlash_<l>`` per link
    ([m] along a mesh's line of action, [rad] in a shaft coupling), friction ``Mf_<bN>``, ``bv_<bN>``,
    ``Mst_<bN>`` on the last body (all 0 by default: the linear chain); Integer outputs
    ``contact_<l>`` and ``stuck_<bN>``."""
    b, last, n = spec.bodies, spec.bodies[-1], spec.n_bodies - 1
    params, outs = [], []
    for s, (l, k) in enumerate(zip(spec.links, spec.kinds)):
        ends = f"{b[s]} - {b[s + 1]}"
        if k == "mesh":
            params.append(Var(f"backlash_{l}", "parameter", "m", "Length",
                              f"Total backlash of gear pair {l} ({ends}) along the line of action: no force while "
                              f"|delta| < backlash/2 (MSL ElastoBacklash); must be >= 0", 0.0, 0.0,
                              role="TC_R_P_GAP", index=s))
        else:
            params.append(Var(f"backlash_{l}", "parameter", "rad", "Angle",
                              f"Angular play of shaft {l} ({ends}), total; must be >= 0", 0.0, 0.0,
                              role="TC_R_P_GAP", index=s))
        outs.append(Var(f"contact_{l}", "output", None, None,
                        f"Link {l} with backlash: -1 the input side drives forward (load < 0), 0 in the gap, "
                        "+1 driven back (load > 0); always +1 without backlash", min=-1.0, max=1.0,
                        type="Integer", role="TC_R_O_CONTACT", index=s))
    params += [
        Var(f"Mf_{last}", "parameter", "N.m", "Torque", f"Coulomb friction torque on the last body ({last}) in "
            f"its own axis, -Mf sign(w) while it slides (MSL BearingFriction); must be >= 0 and <= Mst_{last}",
            0.0, 0.0, role="TC_R_P_MF", index=n),
        Var(f"bv_{last}", "parameter", "N.m.s/rad", "RotationalDampingConstant",
            f"Viscous bearing friction on the last body ({last}), -bv w; must be >= 0", 0.0, 0.0,
            role="TC_R_P_BV", index=n),
        Var(f"Mst_{last}", "parameter", "N.m", "Torque", f"Stiction (break-away) torque of the last body "
            f"({last}): while w = 0 it holds any torque up to Mst and breaks away beyond; must be >= Mf_{last}",
            0.0, 0.0, role="TC_R_P_MST", index=n)]
    outs.append(Var(f"stuck_{last}", "output", None, None, f"1 while the last body ({last}) sticks, else 0",
                    min=0.0, max=1.0, type="Integer", role="TC_R_O_STUCK", index=n))
    names = LinkNames(gaps=tuple(f"backlash_{l}" for l in spec.links),
                      contacts=tuple(f"contact_{l}" for l in spec.links),
                      loads=tuple(("T_" if k == "shaft" else "F_") + l for l, k in zip(spec.links, spec.kinds)),
                      elements=tuple(f"{'shaft' if k == 'shaft' else 'gear pair'} {l}"
                                     for l, k in zip(spec.links, spec.kinds)),
                      friction=(f"Mf_{last}", f"bv_{last}", f"Mst_{last}"), stuck=f"stuck_{last}",
                      body=f"body {last}")
    return tuple(params), tuple(outs), names
