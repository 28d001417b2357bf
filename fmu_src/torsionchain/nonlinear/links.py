"""Parameters of the two nonlinear links: :class:`Backlash` and :class:`Friction`.

Both are physical (SI, on the bodies' own axes), frozen and validated on construction; bad input
raises :class:`~torsionchain.params.ParameterError` naming the field.  With every value 0 the
chain is the paper's linear chain and the solvers take the linear path bit for bit.
Only numpy is imported (the FMUs bundle this module).
"""
from __future__ import annotations

from dataclasses import dataclass

from ..params import ParameterError, check_nonnegative

__all__ = ["Backlash", "LinkGaps", "Friction"]


@dataclass(frozen=True)
class Backlash:
    """Total gaps of the links (MSL ``ElastoBacklash``): zero force while ``|delta| < b/2``.

    Parameters
    ----------
    mesh : float
        Gap of the mesh 1-2 along the line of action [m].
    shaft01, shaft23 : float
        Angular play of the shaft couplings 0-1 and 2-3 [rad].
    """

    mesh: float = 0.0
    shaft01: float = 0.0
    shaft23: float = 0.0

    def __post_init__(self):
        for name in ("mesh", "shaft01", "shaft23"):
            object.__setattr__(self, name, check_nonnegative(f"backlash.{name}", getattr(self, name)))

    @property
    def gaps(self) -> tuple:
        """``(shaft01, mesh, shaft23)``: the gaps in the four-mass link order [rad, m, rad]."""
        return (self.shaft01, self.mesh, self.shaft23)

    @property
    def is_zero(self) -> bool:
        return not any(self.gaps)


@dataclass(frozen=True)
class LinkGaps:
    """Total gaps of every link of a chain of any length, in link order (a mesh's along its line of
    action [m], a shaft coupling's [rad]); the four-mass :class:`Backlash` names its three.

    Parameters
    ----------
    gaps : sequence of float
    names : sequence of str, optional
        The field name of each gap in messages (default ``backlash[s]``).
    """

    gaps: tuple
    names: tuple = ()

    def __post_init__(self):
        names = tuple(self.names) or tuple(f"backlash[{s}]" for s in range(len(self.gaps)))
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "gaps", tuple(check_nonnegative(n, g) for n, g in zip(names, self.gaps)))

    @property
    def is_zero(self) -> bool:
        return not any(self.gaps)


@dataclass(frozen=True)
class Friction:
    """Bearing friction with stiction on one body (MSL ``BearingFriction``).

    Sliding at speed ``w``: torque ``-Mf sign(w) - bv w``.  Stuck (``w = 0``): whatever torque holds
    the body, up to ``Mst``; it breaks away when the held torque would exceed ``Mst``.

    Parameters
    ----------
    Mf : float
        Coulomb friction torque [N·m] (physical, on the body's own axis).
    bv : float
        Viscous friction [N·m·s/rad].
    Mst : float
        Stiction (break-away) torque [N·m], ``Mst >= Mf``.
    on : {"actuator", "rotor"}
        The body: the actuating element (last body) or the rotor (free system only).
    """

    Mf: float = 0.0
    bv: float = 0.0
    Mst: float = 0.0
    on: str = "actuator"

    def __post_init__(self):
        for name in ("Mf", "bv", "Mst"):
            object.__setattr__(self, name, check_nonnegative(f"friction.{name}", getattr(self, name)))
        if self.Mst < self.Mf:
            raise ParameterError("friction.Mst", self.Mst, f"must be >= Mf = {self.Mf}")
        if self.on not in ("actuator", "rotor"):
            raise ParameterError("friction.on", self.on, "must be 'actuator' or 'rotor'")

    @property
    def is_zero(self) -> bool:
        return self.Mf == 0.0 and self.bv == 0.0 and self.Mst == 0.0

    @property
    def has_events(self) -> bool:
        """Coulomb or stiction present: the body sticks and slips (viscous alone is linear)."""
        return self.Mf > 0.0 or self.Mst > 0.0
