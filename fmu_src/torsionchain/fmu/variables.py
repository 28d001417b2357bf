"""The variables of every torsionchain FMU and their units (numpy-free; bundled into each FMU).

One :class:`Var` describes one FMI 2.0 ScalarVariable of any of the four models
(:mod:`torsionchain.fmu.model`: gear train; :mod:`torsionchain.fmu.motor_model`: motors);
:data:`UNITS` lists every unit they use, with its SI base-unit exponents and display
units.  :mod:`torsionchain.fmu.description` writes both into the modelDescription.xml,
the slave glue (:mod:`torsionchain.fmu.slave`) registers the variables with pythonfmu
in the order the model lists them (that order gives the value references).  Each variable also
carries its role and index in the native C code (``role``, ``index``: the ``TC_R_*`` constants of
``native/c/tc_chain.h`` and ``motor_fmu.h``), set where the variable is made, so that the native
builder (:mod:`torsionchain.native.description`) copies them into its variable table.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

__all__ = ["Var", "UNITS", "TINY", "numbered"]

#: smallest positive normal double: the inclusive ``min`` of strictly positive parameters
TINY = 2.2250738585072014e-308

_DEG = 180.0 / math.pi
#: unit name -> (SI base-unit exponents, ((display unit, factor), ...)); display = factor * value.
#: The modelDescription.xml lists the units a model uses, in this order.
UNITS = {
    "rad": ({"rad": 1}, (("deg", _DEG),)),
    "rad/s": ({"rad": 1, "s": -1}, (("rev/min", 30.0 / math.pi), ("deg/s", _DEG))),
    "rad/s2": ({"rad": 1, "s": -2}, (("deg/s2", _DEG),)),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, ()),
    "N": ({"kg": 1, "m": 1, "s": -2}, ()),
    "kg.m2": ({"kg": 1, "m": 2}, ()),
    "N.m/rad": ({"kg": 1, "m": 2, "s": -2, "rad": -1}, ()),
    "N/m": ({"kg": 1, "s": -2}, ()),
    "N.m.s/rad": ({"kg": 1, "m": 2, "s": -1, "rad": -1}, ()),
    "N.s/m": ({"kg": 1, "s": -1}, ()),
    "m": ({"m": 1}, (("mm", 1000.0),)),
    "s": ({"s": 1}, (("ms", 1000.0),)),
    "A": ({"A": 1}, ()),
    "V": ({"kg": 1, "m": 2, "s": -3, "A": -1}, ()),
    "Ohm": ({"kg": 1, "m": 2, "s": -3, "A": -2}, ()),
    "H": ({"kg": 1, "m": 2, "s": -2, "A": -2}, (("mH", 1000.0),)),
    "N.m/A": ({"kg": 1, "m": 2, "s": -2, "A": -1}, ()),
    "V.s/rad": ({"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1}, ()),
    "V/rad": ({"kg": 1, "m": 2, "s": -3, "A": -1, "rad": -1}, ()),
    "1": ({}, (("%", 100.0),)),
    "1/s": ({"s": -1}, ()),
}


@dataclass(frozen=True)
class Var:
    """One FMU variable (an FMI 2.0 ScalarVariable).

    Attributes
    ----------
    name : str
        Variable name (``modelVariables/ScalarVariable@name``).
    causality : str
        ``"parameter"`` (variability fixed, initial exact), ``"input"`` (continuous; discrete for
        an Integer) or ``"output"`` (initial calculated).
    unit : str or None
        A key of :data:`UNITS` (Reals only); ``None``: no unit attribute.
    quantity : str or None
        The ``quantity`` attribute (Reals only); ``None``: none.
    description : str
        The variable's description.
    start : float or None
        Start value of parameters and inputs (outputs have none).
    min, max : float or None
        Inclusive bounds where physics sets them (``min=TINY`` for a strictly positive parameter).
    display_unit : str or None
        The ``displayUnit`` attribute (one of the unit's display units).
    type : str
        ``"Real"`` or ``"Integer"``.
    role : str or None
        The variable's role in the native C code (``TC_R_*`` of ``tc_chain.h``/``motor_fmu.h``,
        e.g. ``"TC_R_P_J"``, an inertia; ``"TC_R_O_LOAD"``, a link load).
    index : int
        What the role applies to: the body ``s`` (``J``, ``q``, ``w``, ``phi``, ``theta``, friction),
        the link ``s`` joining bodies ``s`` and ``s+1`` (``c``, ``b``, base radii, loads, gaps,
        contacts), the state entry a start value initializes, or the position among a motor's
        parameters or outputs; 0 where there is only one.
    """

    name: str
    causality: str
    unit: str | None
    quantity: str | None
    description: str
    start: float | None = None
    min: float | None = None
    max: float | None = None
    display_unit: str | None = None
    type: str = "Real"
    role: str | None = None
    index: int = 0


def numbered(role: str, variables) -> tuple:
    """``variables`` with the C ``role`` and their position as ``index`` (a motor's parameters, outputs)."""
    return tuple(replace(v, role=role, index=i) for i, v in enumerate(variables))
