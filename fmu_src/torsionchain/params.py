"""Physical parameters of a geared drive and their validation.

A drive is a chain of rigid rotating bodies (inertias ``J_s``) joined in series by
elastic, damped links (paper Fig. 1).  A link is either a *shaft* (torsional
stiffness in N·m/rad, damping in N·m·s/rad, both bodies on the same axis) or a
*gear mesh* (stiffness in N/m and damping in N·s/m along the line of action,
with the base radii of the driving and driven gear).  Every mesh changes the
axis; its ratio is ``i = rb_out / rb_in``.

Conventions
-----------
* SI units everywhere: kg·m², N·m/rad, N/m, N·m·s/rad, N·s/m, m.
* Body 0 is the engine rotor, the last body is the actuating element.
* Rigid gear kinematics is ``rb_in * q_in = rb_out * q_out`` (the paper's sign
  convention, eq 2: both angles positive in the direction of motion).

This module imports nothing heavier than numpy: the FMUs bundle it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from .errors import TorsionchainError

#: the parameters of the paper's four-mass aggregate (Fig. 1), in the FMUs' order: inertias
#: [kg m^2], shaft stiffnesses [N m/rad] and mesh stiffness [N/m], dampings, base radii [m]
FOUR_MASS_KEYS = ("J0", "J1", "J2", "J3", "c01", "c12", "c23", "b01", "b12", "b23", "rb1", "rb2")
#: the ones that may be zero (the dampings); the others must be > 0
FOUR_MASS_DAMPING_KEYS = ("b01", "b12", "b23")

#: The accepted range of each physical parameter [SI], inclusive: inside it,
#: each field alone at either edge with the others at the paper's values (PAPER_PHYSICAL with
#: b01 = 10, b12 = 2e4, b23 = 50) gives FMU steps of 1 ms accurate to 1e-8 against a 60-digit
#: reference (mpmath; tests/test_reliability.py, measured <= 4.4e-10); outside it results were
#: measured wrong (J3 = 1e-9: 6e-8, J = 1e-12: 1e-4, c12 = 1e15..1e21: 3e-9..3e-3, b01 = 1e9:
#: 2e-3, i12 x 1e-4: 4e-4, rb = 1e2 m: 3e-2, all c = 1e-300: 100 %, up to 1e33 beyond) and are
#: refused.  Longer steps of a chain at an edge are less accurate (h = 0.1 s: <= 3e-6, h = 10 s:
#: J1 = 1e12 gives 8e-3): the ranges are stated for the 1 ms reference step.  Dampings have no
#: lower bound but >= 0.
RANGES = {
    "inertia": (1e-6, 1e12),          # kg m^2, every body
    "shaft_stiffness": (1e-3, 1e12),  # N m/rad (c01, c23)
    "mesh_stiffness": (1e-3, 1e13),   # N/m (c12)
    "shaft_damping": (0.0, 1e5),      # N m s/rad (b01, b23)
    "mesh_damping": (0.0, 1e9),       # N s/m (b12)
    "base_radius": (1e-6, 10.0),      # m (rb1, rb2)
    "gear_ratio": (1e-2, 1e4),        # rb_out / rb_in of a mesh (i12)
}
#: the :data:`RANGES` entry of each four-mass parameter
FOUR_MASS_RANGE = {"J0": "inertia", "J1": "inertia", "J2": "inertia", "J3": "inertia",
                   "c01": "shaft_stiffness", "c12": "mesh_stiffness", "c23": "shaft_stiffness",
                   "b01": "shaft_damping", "b12": "mesh_damping", "b23": "shaft_damping",
                   "rb1": "base_radius", "rb2": "base_radius"}

__all__ = [
    "FOUR_MASS_KEYS", "FOUR_MASS_DAMPING_KEYS", "RANGES", "FOUR_MASS_RANGE", "check_range",
    "ParameterError",
    "Link",
    "GearTrain",
    "Damping",
    "Load",
    "Motion",
    "Scenario",
    "check_positive",
    "check_nonnegative",
    "check_finite",
]


class ParameterError(ValueError, TorsionchainError):
    """An invalid parameter.  The message names the field and the value."""

    def __init__(self, field: str, value, reason: str):
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f"{field} = {value!r}: {reason}")


def _as_float(field: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ParameterError(field, value, "must be a number")
    return float(value)


def check_finite(field: str, value) -> float:
    """Return ``value`` as float; raise :class:`ParameterError` if NaN/inf or not a number."""
    v = _as_float(field, value)
    if not math.isfinite(v):
        raise ParameterError(field, value, "must be finite (got NaN or infinity)")
    return v


def check_positive(field: str, value) -> float:
    """Finite and strictly positive."""
    v = check_finite(field, value)
    if v <= 0.0:
        raise ParameterError(field, value, "must be > 0")
    return v


def check_nonnegative(field: str, value) -> float:
    """Finite and >= 0."""
    v = check_finite(field, value)
    if v < 0.0:
        raise ParameterError(field, value, "must be >= 0")
    return v


def check_range(field: str, value: float, kind: str) -> float:
    """``value`` (already finite) inside ``RANGES[kind]``; else :class:`ParameterError` naming ``field``."""
    lo, hi = RANGES[kind]
    if not lo <= value <= hi:
        raise ParameterError(field, value, f"outside the accurate range [{lo:g}, {hi:g}] for "
                                           f"{kind.replace('_', ' ')} (params.RANGES)")
    return value


@dataclass(frozen=True)
class Link:
    """An elastic link between body ``s-1`` and body ``s``.

    Parameters
    ----------
    kind : {"shaft", "mesh"}
    stiffness : float
        Shaft: N·m/rad.  Mesh: N/m along the line of action.
    damping : float
        Shaft: N·m·s/rad.  Mesh: N·s/m.
    rb_in, rb_out : float, optional
        Base radii [m] of the driving (body ``s-1``) and driven (body ``s``) gear;
        meshes only.
    """

    kind: str
    stiffness: float
    damping: float = 0.0
    rb_in: float | None = None
    rb_out: float | None = None

    def validated(self, prefix: str) -> "Link":
        if self.kind not in ("shaft", "mesh"):
            raise ParameterError(f"{prefix}.kind", self.kind, "must be 'shaft' or 'mesh'")
        c = check_range(f"{prefix}.stiffness", check_positive(f"{prefix}.stiffness", self.stiffness),
                        f"{self.kind}_stiffness")
        b = check_range(f"{prefix}.damping", check_nonnegative(f"{prefix}.damping", self.damping),
                        f"{self.kind}_damping")
        if self.kind == "mesh":
            rin = check_range(f"{prefix}.rb_in", check_positive(f"{prefix}.rb_in", self.rb_in), "base_radius")
            rout = check_range(f"{prefix}.rb_out", check_positive(f"{prefix}.rb_out", self.rb_out),
                               "base_radius")
            check_range(f"{prefix}.rb_out/rb_in", rout / rin, "gear_ratio")
        else:
            if self.rb_in is not None or self.rb_out is not None:
                raise ParameterError(f"{prefix}.rb_in", self.rb_in, "a shaft has no base radii")
            rin = rout = None
        return Link(self.kind, c, b, rin, rout)

    @property
    def ratio(self) -> float:
        """Speed ratio across the link, ``q_in / q_out`` (1 for a shaft)."""
        return 1.0 if self.kind == "shaft" else self.rb_out / self.rb_in


@dataclass(frozen=True)
class GearTrain:
    """A physical drive: inertias of ``N+1`` bodies and ``N`` links (paper Fig. 1).

    Use :meth:`four_mass` for the paper's aggregate (rotor, gear 1, gear 2,
    actuating element) and :meth:`torsionchain.chain.Chain.from_train` to reduce
    it to the motor axis.  Every field is checked on construction (:data:`RANGES`).

    Examples
    --------
    >>> import torsionchain as tc
    >>> train = tc.GearTrain((0.6, 2.9e-3, 0.135, 24.3), (tc.Link("shaft", 8e5),
    ...                      tc.Link("mesh", 9e8, 0.0, 0.04, 0.12), tc.Link("shaft", 1.08e7)))
    >>> train.n_bodies, train.links[1].ratio                  # i12 = rb_out / rb_in
    (4, 3.0)
    >>> tc.GearTrain((1.0, -1.0), (tc.Link("shaft", 1e3),))
    Traceback (most recent call last):
    ...
    torsionchain.params.ParameterError: J1 = -1.0: must be > 0
    """

    inertias: tuple
    links: tuple
    name: str = "gear train"

    def __post_init__(self):
        J = tuple(self.inertias)
        links = tuple(self.links)
        if len(J) < 2:
            raise ParameterError("J", list(J), "need at least 2 bodies (a rotor and one more)")
        if len(links) != len(J) - 1:
            raise ParameterError(
                "links", len(links), f"need exactly len(J) - 1 = {len(J) - 1} links for {len(J)} bodies"
            )
        J = tuple(check_range(f"J{s}", check_positive(f"J{s}", v), "inertia") for s, v in enumerate(J))
        links = tuple(
            (lk if isinstance(lk, Link) else _bad_link(s, lk)).validated(f"links[{s}]")
            for s, lk in enumerate(links)
        )
        object.__setattr__(self, "inertias", J)
        object.__setattr__(self, "links", links)

    @property
    def n_bodies(self) -> int:
        return len(self.inertias)

    @classmethod
    def four_mass(
        cls,
        J0: float,
        J1: float,
        J2: float,
        J3: float,
        c01: float,
        c12: float,
        c23: float,
        b01: float = 0.0,
        b12: float = 0.0,
        b23: float = 0.0,
        rb1: float = 1.0,
        rb2: float = 1.0,
        name: str = "four-mass gear train",
    ) -> "GearTrain":
        """The paper's aggregate (Fig. 1): shaft 0-1, mesh 1-2 (base radii rb1, rb2), shaft 2-3."""
        vals = dict(J0=J0, J1=J1, J2=J2, J3=J3, c01=c01, c12=c12, c23=c23, b01=b01, b12=b12,
                    b23=b23, rb1=rb1, rb2=rb2)
        for k in FOUR_MASS_KEYS:
            v = (check_nonnegative if k in FOUR_MASS_DAMPING_KEYS else check_positive)(k, vals[k])
            check_range(k, v, FOUR_MASS_RANGE[k])
        check_range("rb2/rb1", vals["rb2"] / vals["rb1"], "gear_ratio")
        return cls(
            (J0, J1, J2, J3),
            (
                Link("shaft", c01, b01),
                Link("mesh", c12, b12, rb1, rb2),
                Link("shaft", c23, b23),
            ),
            name=name,
        )

    def four_mass_dict(self) -> dict:
        """Inverse of :meth:`four_mass` (raises if the layout is not shaft-mesh-shaft)."""
        kinds = [lk.kind for lk in self.links]
        if kinds != ["shaft", "mesh", "shaft"]:
            raise ParameterError("links", kinds, "not a four-mass shaft-mesh-shaft train")
        s01, m12, s23 = self.links
        J0, J1, J2, J3 = self.inertias
        return dict(J0=J0, J1=J1, J2=J2, J3=J3, c01=s01.stiffness, c12=m12.stiffness,
                    c23=s23.stiffness, b01=s01.damping, b12=m12.damping, b23=s23.damping,
                    rb1=m12.rb_in, rb2=m12.rb_out)


def _bad_link(s, lk):
    raise ParameterError(f"links[{s}]", lk, "must be a Link")


@dataclass(frozen=True)
class Damping:
    """How the link damping is specified.

    model : {"viscous", "proportional", "positional"}
        * ``viscous``: the link dampings as given.
        * ``proportional``: ``b_s = lam * c_s`` (stiffness-proportional, decouples the modes).
        * ``positional``: the paper's ``b_s = psi * c_s / (2*pi*nu)`` (section 3), a
          hysteretic loss factor ``psi/(2*pi)`` at the excitation frequency ``nu``.
    """

    model: str = "viscous"
    lam: float = 0.0
    psi: float = 0.0
    nu: float = 0.0

    def __post_init__(self):
        if self.model not in ("viscous", "proportional", "positional"):
            raise ParameterError("damping.model", self.model,
                                 "must be 'viscous', 'proportional' or 'positional'")
        if self.model == "proportional":
            check_nonnegative("damping.lambda", self.lam)
        if self.model == "positional":
            check_nonnegative("damping.psi", self.psi)
            check_positive("damping.nu", self.nu)

    @property
    def factor(self) -> float | None:
        """Stiffness-proportional factor lambda [s], or None for viscous damping."""
        if self.model == "proportional":
            return float(self.lam)
        if self.model == "positional":
            return float(self.psi) / (2.0 * math.pi * float(self.nu))
        return None


@dataclass(frozen=True)
class Load:
    """Drag torque on the actuating element, on the motor axis: ``M3 = -M30 + M31 sin(nu t)`` (section 3).

    ``M30``, ``M31`` in N·m are *reduced* (motor-axis) torques; ``nu`` in rad/s.
    """

    M30: float = 10.0
    M31: float = 50.0
    nu: float = 350.0

    def __post_init__(self):
        check_finite("load.M30", self.M30)
        check_finite("load.M31", self.M31)
        check_nonnegative("load.nu", self.nu)


@dataclass(frozen=True)
class Motion:
    """Prescribed rotor acceleration for the fixed-end system (section 4).

    The paper's run-up and braking:
    ``eps(t) = eps0*eta(t) - 2*eps0*eta(t - tp) + eps0*eta(t - tT)``.
    """

    eps0: float = 10.0
    tp: float = 3.0
    tT: float = 6.0
    t_end: float = 8.0

    def __post_init__(self):
        check_finite("motion.eps0", self.eps0)
        check_positive("motion.tp", self.tp)
        check_positive("motion.tT", self.tT)
        check_positive("motion.t_end", self.t_end)
        if self.tT <= self.tp:
            raise ParameterError("motion.tT", self.tT, f"must be > tp = {self.tp}")

    def breakpoints(self):
        """``(times, levels)``: acceleration ``levels[i]`` holds from ``times[i]`` on."""
        return (np.array([0.0, self.tp, self.tT]), np.array([self.eps0, -self.eps0, 0.0]))


@dataclass(frozen=True)
class Scenario:
    """A load case: damping model, harmonic drag and rotor motion."""

    damping: Damping = field(default_factory=lambda: Damping("positional", psi=0.4, nu=350.0))
    load: Load = field(default_factory=Load)
    motion: Motion = field(default_factory=Motion)
    # first-mode decay rate n1 [1/s] used for the transient (paper section 4); None: use damping
    n1: float | None = 1.0

    def __post_init__(self):
        if self.n1 is not None:
            check_nonnegative("n1", self.n1)


def as_array(field: str, values: Sequence, positive: bool = True) -> np.ndarray:
    """Validate a sequence of numbers element by element (``field[i]`` named in errors)."""
    if isinstance(values, (str, bytes)) or not isinstance(values, (Sequence, np.ndarray)):
        raise ParameterError(field, values, "must be a list of numbers")
    chk = check_positive if positive else check_nonnegative
    return np.array([chk(f"{field}[{i}]", v) for i, v in enumerate(values)], dtype=float)


def reject_unknown(section: str, mapping: Mapping, allowed) -> None:
    """Raise for the first key of ``mapping`` not in ``allowed``."""
    for k in mapping:
        if k not in allowed:
            name = f"{section}.{k}" if section else k
            raise ParameterError(name, mapping[k], f"unknown key; allowed: {', '.join(sorted(allowed))}")
