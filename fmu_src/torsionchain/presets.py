"""Named parameter sets.

``paper``
    The paper's worked example (section 3), given already reduced to the motor axis:
    ``J* = (0.6, 2.9e-3, 1.5e-2, 2.7)`` kg·m², ``c* = (8e5, 1.44e6, 1.2e6)`` N·m/rad.
``paper-physical``
    A physical four-mass train whose reduction (eqs 4, 6) gives exactly the paper's
    chain: base radii ``rb1 = 0.04 m``, ``rb2 = 0.12 m`` (``i12 = 3``), so
    ``J2 = 9 * 1.5e-2``, ``J3 = 9 * 2.7`` kg·m², ``c12 = 1.44e6 / 0.04**2 = 9e8`` N/m and
    ``c23 = 9 * 1.2e6`` N·m/rad.  The FMUs use it as their start values.

Only numpy is imported.
"""
from __future__ import annotations

from .chain import Chain
from .params import GearTrain, ParameterError

__all__ = ["PAPER_REDUCED", "PAPER_PHYSICAL", "preset_names", "preset_chain", "preset_train"]

#: the paper's reduced chain (section 3)
PAPER_REDUCED = dict(J=(0.6, 2.9e-3, 1.5e-2, 2.7), c=(8e5, 1.44e6, 1.2e6), b=(0.0, 0.0, 0.0))

_RB1, _RB2 = 0.04, 0.12
_I12 = _RB2 / _RB1

#: physical four-mass parameters that reduce to the paper's chain (SI units)
PAPER_PHYSICAL = dict(
    J0=0.6, J1=2.9e-3, J2=1.5e-2 * _I12**2, J3=2.7 * _I12**2,
    c01=8e5, c12=1.44e6 / _RB1**2, c23=1.2e6 * _I12**2,
    b01=0.0, b12=0.0, b23=0.0, rb1=_RB1, rb2=_RB2,
)


def preset_names() -> tuple:
    """The names of the presets (module docstring).

    Returns
    -------
    tuple of str

    Examples
    --------
    >>> import torsionchain as tc
    >>> tc.preset_names()
    ('paper', 'paper-physical')
    """
    return ("paper", "paper-physical")


def preset_train(name: str) -> GearTrain:
    """The physical train of a preset (``paper`` is given reduced: it maps to unit ratios).

    Parameters
    ----------
    name : str
        One of :func:`preset_names`.

    Returns
    -------
    GearTrain
        The four-mass train: shaft 0-1, mesh 1-2, shaft 2-3.

    Raises
    ------
    ParameterError
        An unknown ``name`` (field ``preset``).

    Examples
    --------
    >>> import torsionchain as tc
    >>> train = tc.preset_train("paper-physical")
    >>> [lk.kind for lk in train.links], train.links[1].ratio     # i12 = rb2 / rb1
    (['shaft', 'mesh', 'shaft'], 3.0)
    """
    if name == "paper-physical":
        return GearTrain.four_mass(**PAPER_PHYSICAL, name="paper-physical")
    if name == "paper":
        J = PAPER_REDUCED["J"]
        c = PAPER_REDUCED["c"]
        return GearTrain.four_mass(J[0], J[1], J[2], J[3], c[0], c[1], c[2], rb1=1.0, rb2=1.0,
                                   name="paper")
    raise ParameterError("preset", name, f"unknown preset; known: {', '.join(preset_names())}")


def preset_chain(name: str) -> Chain:
    """The chain of a preset, reduced to the motor axis (eqs 1-8).

    Parameters
    ----------
    name : {"paper", "paper-physical"}
        The preset (:func:`preset_names`).

    Returns
    -------
    Chain
        ``paper``: the paper's chain as given (section 3); ``paper-physical``: its physical
        train reduced, the same chain to rounding.

    Raises
    ------
    ParameterError
        ``name`` is not a preset (:func:`preset_train` raises it).

    Examples
    --------
    The physical train reduces to the paper's chain:

    >>> import torsionchain as tc
    >>> chain = tc.preset_chain("paper-physical")
    >>> [round(float(J), 6) for J in chain.J]                   # kg m^2 (eq 4)
    [0.6, 0.0029, 0.015, 2.7]
    >>> [round(float(c)) for c in chain.c]                      # N m/rad (eq 6)
    [800000, 1440000, 1200000]
    """
    if name == "paper":
        return Chain.reduced(PAPER_REDUCED["J"], PAPER_REDUCED["c"], PAPER_REDUCED["b"])
    return Chain.from_train(preset_train(name))
