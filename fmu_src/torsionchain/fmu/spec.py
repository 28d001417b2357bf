"""What a gear-train FMU is: its spec and the one table of its variables (bundled; no numpy needed).

A :class:`TrainSpec` (JSON-able; the builder writes it into the FMU's entry module) is the only
description of a chain FMU: the user's trains (:meth:`TrainSpec.from_train`, ``N+1`` bodies
``s = 0..N``, link ``s`` joining bodies ``s`` and ``s+1``) and the four-mass FMUs
``GearTrainTorque``/``GearTrainFixedEnd`` (:meth:`TrainSpec.four_mass`, the paper's train with the
legacy names of :mod:`.four_mass`).  :func:`chain_variables` is the variable table: every variable of
the two variants with its unit, bounds, start value, text and native C role and index
(:class:`~torsionchain.fmu.variables.Var`); :func:`torsionchain.fmu.model.make_models` turns a spec
into its runtime models, the description writer (:mod:`.description`), the slave
(:mod:`.slave`) and the native builder (:mod:`torsionchain.native.description`) read the same table.

* ``Torque``: the free, torque-driven chain (eq 11); inputs ``M0`` (rotor), ``Mc`` (last body);
* ``FixedEnd``: the chain with prescribed rotor motion (eq 13); inputs ``phi0``, ``w0``, ``eps0``,
  ``Mc``; output ``M0``, the drive torque the motion needs.

Variable names (:func:`train_variable_names`)
---------------------------------------------
Bodies and links carry names (``name = "motor"``, ``"coupling"``, ``"stage1"`` in the TOML; default
``b0..bN`` and ``l01, l12, ..`` -- ``l0_1, l1_2, ..`` from 11 bodies on).  With ``<b>`` a body and
``<l>`` a link name:

* parameters: ``J_<b>`` [kg.m2]; ``c_<l>`` (shaft N.m/rad, mesh N/m along the line of action),
  ``b_<l>`` (N.m.s/rad, N.s/m); ``rb_in_<l>``, ``rb_out_<l>`` [m], the base radii of the driving and
  driven gear of a mesh; the initial values ``q_<b0>_start``, ``w_<b0>_start`` (torque model),
  ``theta_<b>_start``, ``dtheta_<b>_start``; the links: a gap ``backlash_<l>`` per link, friction
  ``Mf_<bN>``, ``bv_<bN>``, ``Mst_<bN>`` on the last body (all 0 by default: the linear chain);
* outputs: ``q_<b>`` [rad] and ``w_<b>`` [rad/s], absolute, in the body's own axis; ``phi_<b>``, the
  angle reduced to the motor axis (eq 1); ``theta_<b>`` = ``phi_b - phi_0`` (eq 12) and
  ``dtheta_<b>``, bodies 1..N; the link load ``T_<l>`` [N.m] of a shaft, ``F_<l>`` [N] of a mesh
  (elastic + damping, eq 2); ``err_<bN>`` = ``theta_N / i_0N`` [rad], the dynamic error of the last
  body against its program motion in its own axis, and ``err_<bN>_motor`` = ``theta_N``; the
  fixed-end model's ``M0``; the Integer modes ``contact_<l>``, ``stuck_<bN>``.

Value references follow the order inputs, outputs, parameters, start values, link parameters, modes.
The inputs keep the four-mass names (``M0``, ``Mc``; ``phi0``, ``w0``, ``eps0``), so a motor FMU is
wired to any train FMU exactly as to ``GearTrainTorque``.  Names are checked: each body and link name
an FMI identifier (``[A-Za-z][A-Za-z0-9_]*``, at most 40 characters), unique, and every generated
variable name unique; a bad one raises :class:`~torsionchain.params.ParameterError` naming the field.

To add a variable to every chain FMU: a :class:`~torsionchain.fmu.variables.Var` in this table with
its C role (an output's value: :meth:`torsionchain.fmu.model._Model._outputs`, by role).

This module is long because the spec, its names and their checks, and the variable table they
generate are one description of a chain FMU: each part is read with the others.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field, replace

from ..params import GearTrain, Link, ParameterError
from ..presets import PAPER_PHYSICAL
from .four_mass import BODY as _FM_BODY
from .four_mass import (DESCRIPTIONS, ELEMENTS, FIXED_END_TEXTS, GUID_NAMESPACE, LINK_ORDER, MODELS, SUMMARY,
                        VARIABLES)
from .variables import TINY, Var

__all__ = ["TrainNames", "TrainSpec", "Naming", "NAMINGS", "LinkNames", "ChainVariables", "chain_variables",
           "train_variable_names", "default_names", "VARIANTS", "NAME_CHARS"]

#: a body, link or FMU name: an ASCII letter, then letters, digits and '_' (no structured-name characters)
NAME_CHARS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_")
MAX_NAME = 40
#: the two formulations: FMU name suffix -> description
VARIANTS = ("Torque", "FixedEnd")
_INPUT_NAMES = {"M0", "Mc", "phi0", "w0", "eps0"}


# --------------------------------------------------------------------------- names
@dataclass(frozen=True)
class TrainNames:
    """The checked names of a train's bodies and links."""

    bodies: tuple
    links: tuple


def default_names(n_bodies: int) -> TrainNames:
    """``b0..bN`` and ``l01, l12, ..`` (``l0_1, ..`` from 11 bodies on, so that names stay unambiguous)."""
    sep = "_" if n_bodies > 10 else ""
    return TrainNames(tuple(f"b{s}" for s in range(n_bodies)),
                      tuple(f"l{s - 1}{sep}{s}" for s in range(1, n_bodies)))


def _check_name(field: str, name) -> str:
    if not (isinstance(name, str) and name[:1].isascii() and name[:1].isalpha()
            and set(name) <= NAME_CHARS):
        raise ParameterError(field, name, "must be a name of letters, digits and '_' starting with a letter")
    if len(name) > MAX_NAME:
        raise ParameterError(field, name, f"longer than {MAX_NAME} characters")
    return name


def train_variable_names(train: GearTrain, names=None) -> TrainNames:
    """Check (and complete) the names of ``train``'s bodies and links.

    Parameters
    ----------
    train : GearTrain
    names : TrainNames, mapping or None
        ``bodies`` and ``links`` (sequences, ``None`` entries take the default name); ``None``: all
        defaults (:func:`default_names`).  Field names in errors: ``body[i].name``, ``link[i].name``.

    Returns
    -------
    TrainNames
        Every body and link name valid and unique, and every variable generated from them
        (module docstring) unique.
    """
    n = train.n_bodies
    dflt = default_names(n)
    if names is None:
        names = {}
    elif isinstance(names, TrainNames):
        names = {"bodies": names.bodies, "links": names.links}
    bodies = list(names.get("bodies") or [None] * n)
    links = list(names.get("links") or [None] * (n - 1))
    if len(bodies) != n:
        raise ParameterError("body", len(bodies), f"need {n} body names, one per inertia")
    if len(links) != n - 1:
        raise ParameterError("link", len(links), f"need {n - 1} link names, one per link")
    bodies = [dflt.bodies[i] if b is None else _check_name(f"body[{i}].name", b) for i, b in enumerate(bodies)]
    links = [dflt.links[i] if v is None else _check_name(f"link[{i}].name", v) for i, v in enumerate(links)]
    for what, seq in (("body", bodies), ("link", links)):
        seen = {}
        for i, v in enumerate(seq):
            if v in seen:
                raise ParameterError(f"{what}[{i}].name", v, f"duplicate: {what}[{seen[v]}] has the same name")
            seen[v] = i
    result = TrainNames(tuple(bodies), tuple(links))
    _check_unique_variables(train, result)
    return result


def _variable_fields(train: GearTrain, nm: TrainNames):
    """``(variable name, field it comes from)`` for every variable of both models."""
    b, l = nm.bodies, nm.links
    out = []
    for i, name in enumerate(b):
        f = (f"body[{i}].name", name)
        out += [(f"J_{name}", f), (f"q_{name}", f), (f"w_{name}", f), (f"phi_{name}", f)]
        if i:
            out += [(f"theta_{name}", f), (f"dtheta_{name}", f), (f"theta_{name}_start", f),
                    (f"dtheta_{name}_start", f)]
    first, last = ("body[0].name", b[0]), (f"body[{len(b) - 1}].name", b[-1])
    out += [(f"q_{b[0]}_start", first), (f"w_{b[0]}_start", first), (f"err_{b[-1]}", last),
            (f"err_{b[-1]}_motor", last)]
    out += [(f"{k}_{b[-1]}", last) for k in ("Mf", "bv", "Mst", "stuck")]
    for i, (name, lk) in enumerate(zip(l, train.links)):
        f = (f"link[{i}].name", name)
        out += [(f"c_{name}", f), (f"b_{name}", f), (("T_" if lk.kind == "shaft" else "F_") + name, f),
                (f"backlash_{name}", f), (f"contact_{name}", f)]
        if lk.kind == "mesh":
            out += [(f"rb_in_{name}", f), (f"rb_out_{name}", f)]
    return out


def _check_unique_variables(train, nm):
    seen = {n: "an input" for n in _INPUT_NAMES}
    for var, (field, name) in _variable_fields(train, nm):
        if var in seen:
            raise ParameterError(field, name, f"gives the variable {var!r} twice (also from {seen[var]}); "
                                              "rename one")
        seen[var] = field


# --------------------------------------------------------------------------- naming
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


@dataclass(frozen=True)
class Naming:
    """What a chain FMU is called beyond the names the variable table generates (:func:`chain_variables`).

    A train's FMUs take every default; the four-mass FMUs' legacy names and texts are the data of
    :mod:`.four_mass` (``TrainSpec.naming == "four_mass"``).

    Attributes
    ----------
    models : dict or None
        Variant -> FMU model name; ``None``: ``<spec.name>_<variant>``.
    variables : dict
        Generated variable name -> ``(name, description)`` (the torque model's text).
    variant_texts : dict
        Variant -> {generated name: description} where a variant's text differs.
    link_order : tuple
        Generated names of the link variables (gaps, friction, modes) in the FMU's order; ``()``: the
        table's (link by link).
    descriptions : dict or None
        Variant -> the FMU's description; ``None``: generated from the spec.
    elements, body : tuple or None, str or None
        The links and the friction body as the event log names them; ``None``: generated.
    summary : tuple
        Head of the summary line (``{kind}``, ``{n}`` filled in) and the name of the overall ratio.
    guid_namespace : str
        UUID namespace of the deterministic GUID.
    guid_digest : bool
        Whether the GUID hashes the spec's digest (a train's) besides model name and runtime.
    """

    models: dict | None = None
    variables: dict = field(default_factory=dict)
    variant_texts: dict = field(default_factory=dict)
    link_order: tuple = ()
    descriptions: dict | None = None
    elements: tuple | None = None
    body: str | None = None
    summary: tuple = ("{kind}: {n} bodies, reduced ", "i_0N")
    guid_namespace: str = "3d0b7a2e-9c41-4f6a-8e1d-5a7c2b9f0e13"
    guid_digest: bool = True


#: ``TrainSpec.naming`` -> its naming ("": a train's defaults)
NAMINGS = {
    "": Naming(),
    "four_mass": Naming(models=MODELS, variables=VARIABLES, variant_texts={"FixedEnd": FIXED_END_TEXTS},
                        link_order=LINK_ORDER, descriptions=DESCRIPTIONS, elements=ELEMENTS, body=_FM_BODY,
                        summary=SUMMARY, guid_namespace=GUID_NAMESPACE, guid_digest=False),
}


# --------------------------------------------------------------------------- spec
@dataclass(frozen=True)
class TrainSpec:
    """What a chain FMU is built from: its name, the checked names, the link kinds, the start values
    of its parameters (the train's values, SI) and its naming (a key of :data:`NAMINGS`).  JSON-able
    (:meth:`to_dict`).  The four-mass FMUs are :meth:`four_mass`."""

    name: str
    bodies: tuple
    links: tuple
    kinds: tuple
    J: tuple
    c: tuple
    b: tuple
    rb_in: tuple
    rb_out: tuple
    description: str = ""
    naming: str = ""

    @classmethod
    def from_train(cls, train: GearTrain, names=None, name: str = "Train", description: str = "",
                   naming: str = "") -> "TrainSpec":
        """Spec of ``train`` (names checked by :func:`train_variable_names`; ``name`` is the FMU's
        base name: ``<name>_Torque``, ``<name>_FixedEnd``)."""
        _check_name("name", name)
        if naming not in NAMINGS:
            raise ParameterError("naming", naming, f"must be one of {tuple(NAMINGS)}")
        nm = train_variable_names(train, names)
        lk = train.links
        return cls(name, nm.bodies, nm.links, tuple(x.kind for x in lk), tuple(train.inertias),
                   tuple(x.stiffness for x in lk), tuple(x.damping for x in lk),
                   tuple(x.rb_in for x in lk), tuple(x.rb_out for x in lk), description, naming)

    @classmethod
    def four_mass(cls) -> "TrainSpec":
        """The paper's train (:data:`~torsionchain.presets.PAPER_PHYSICAL`) with the four-mass FMUs'
        names: ``GearTrainTorque``, ``GearTrainFixedEnd`` (:mod:`.four_mass`)."""
        return cls.from_train(GearTrain.four_mass(**PAPER_PHYSICAL), name="GearTrain", naming="four_mass")

    def _fields(self) -> dict:
        """The fields, an empty ``naming`` left out (a train's dict and digest as before it existed)."""
        d = dict(self.__dict__)
        if not d["naming"]:
            del d["naming"]
        return d

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self._fields().items()}

    @classmethod
    def from_dict(cls, d) -> "TrainSpec":
        return cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()})

    def digest(self) -> str:
        """SHA-256 (12 hex digits) of the spec (floats exactly, as ``float.hex``)."""
        enc = json.dumps({k: [x.hex() if isinstance(x, float) else x for x in v] if isinstance(v, tuple) else v
                          for k, v in self._fields().items()}, sort_keys=True)
        return hashlib.sha256(enc.encode()).hexdigest()[:12]

    def train(self) -> GearTrain:
        return GearTrain(self.J, tuple(Link(k, c, b, ri, ro) for k, c, b, ri, ro in
                                       zip(self.kinds, self.c, self.b, self.rb_in, self.rb_out)))

    @property
    def n_bodies(self) -> int:
        return len(self.bodies)

    @property
    def naming_table(self) -> Naming:
        return NAMINGS[self.naming]

    def model_name(self, variant: str) -> str:
        """The FMU's model name of ``variant`` (``<name>_<variant>``, or the naming's)."""
        models = self.naming_table.models
        return models[variant] if models else f"{self.name}_{variant}"


# --------------------------------------------------------------------------- the variable table
def _parameters(spec: TrainSpec) -> tuple:
    """``J_<b>``, ``c_<l>``, ``b_<l>``, ``rb_in_<l>``/``rb_out_<l>`` (meshes), start values the spec's."""
    out = [Var(f"J_{b}", "parameter", "kg.m2", "MomentOfInertia",
               f"Moment of inertia of body {b} (body {s}) about its own axis; must be > 0", spec.J[s], TINY,
               role="TC_R_P_J", index=s)
           for s, b in enumerate(spec.bodies)]
    ends = lambda s: f"{spec.bodies[s]} - {spec.bodies[s + 1]}"  # noqa: E731
    for s, (l, k) in enumerate(zip(spec.links, spec.kinds)):
        if k == "shaft":
            out.append(Var(f"c_{l}", "parameter", "N.m/rad", "RotationalSpringConstant",
                           f"Torsional stiffness of shaft {l} ({ends(s)}); must be > 0", spec.c[s], TINY,
                           role="TC_R_P_C", index=s))
        else:
            out.append(Var(f"c_{l}", "parameter", "N/m", "TranslationalSpringConstant",
                           f"Mesh stiffness of gear pair {l} ({ends(s)}) along the line of action; must be > 0",
                           spec.c[s], TINY, role="TC_R_P_C", index=s))
    for s, (l, k) in enumerate(zip(spec.links, spec.kinds)):
        shaft = k == "shaft"
        out.append(Var(f"b_{l}", "parameter", "N.m.s/rad" if shaft else "N.s/m",
                       "RotationalDampingConstant" if shaft else "TranslationalDampingConstant",
                       f"Viscous damping of {'shaft' if shaft else 'gear pair'} {l} ({ends(s)}); must be >= 0",
                       spec.b[s], 0.0, role="TC_R_P_B", index=s))
    for s, (l, k) in enumerate(zip(spec.links, spec.kinds)):
        if k == "mesh":
            out.append(Var(f"rb_in_{l}", "parameter", "m", "Length",
                           f"Base-circle radius of the driving gear ({spec.bodies[s]}) of mesh {l}; "
                           f"ratio rb_out_{l}/rb_in_{l}; must be > 0", spec.rb_in[s], TINY,
                           role="TC_R_P_RBIN", index=s))
            out.append(Var(f"rb_out_{l}", "parameter", "m", "Length",
                           f"Base-circle radius of the driven gear ({spec.bodies[s + 1]}) of mesh {l}; "
                           "must be > 0", spec.rb_out[s], TINY, role="TC_R_P_RBOUT", index=s))
    return tuple(out)


def _deformation_starts(spec, fixed: bool):
    """``theta_<b>_start``, ``dtheta_<b>_start``, bodies 1..N; index: the state entry each initializes
    (torque model ``(phi_0, theta_1.., w_0, dtheta_1..)``, fixed end ``(theta_1.., dtheta_1..)``)."""
    n = spec.n_bodies
    B = tuple(enumerate(spec.bodies))[1:]
    return (tuple(Var(f"theta_{b}_start", "parameter", "rad", "Angle",
                      f"Initial deformation theta_{b} = phi_{b} - phi_{spec.bodies[0]} on the motor axis", 0.0,
                      role="TC_R_P_X0", index=s - 1 if fixed else s) for s, b in B)
            + tuple(Var(f"dtheta_{b}_start", "parameter", "rad/s", "AngularVelocity",
                        f"Initial deformation rate d(theta_{b})/dt on the motor axis", 0.0, role="TC_R_P_X0",
                        index=n + s - 2 if fixed else n + s) for s, b in B))


def _mc(spec):
    last = spec.bodies[-1]
    return Var("Mc", "input", "N.m", "Torque",
               f"External torque on the last body ({last}) in its own axis, positive along positive q_{last}; "
               f"generalized torque on the motor axis Mc/i_0N (eq 9). Held constant over each communication step",
               0.0, role="TC_R_IN_MLAST")


def _outputs_common(spec):
    b = spec.bodies
    q = tuple(Var(f"q_{x}", "output", "rad", "Angle", f"Absolute rotation angle of body {x} in its own axis "
                  f"(q = phi/i_0s)", display_unit="deg", role="TC_R_O_Q", index=s) for s, x in enumerate(b))
    th = tuple(Var(f"theta_{x}", "output", "rad", "Angle",
                   f"Deformation theta_{x} = phi_{x} - phi_{b[0]} on the motor axis (eq 12)", role="TC_R_O_TH",
                   index=s) for s, x in enumerate(b) if s)
    dth = tuple(Var(f"dtheta_{x}", "output", "rad/s", "AngularVelocity",
                    f"Deformation rate d(theta_{x})/dt on the motor axis", role="TC_R_O_DTH", index=s)
                for s, x in enumerate(b) if s)
    loads = []
    for s, (l, k) in enumerate(zip(spec.links, spec.kinds)):
        ends = f"{b[s]} - {b[s + 1]}"
        if k == "shaft":
            loads.append(Var(f"T_{l}", "output", "N.m", "Torque",
                             f"Load of shaft {l} ({ends}), elastic + damping: c (q_out - q_in) + b (w_out - w_in) "
                             "(eq 2); negative while the input side drives forward", role="TC_R_O_LOAD", index=s))
        else:
            loads.append(Var(f"F_{l}", "output", "N", "Force",
                             f"Mesh force of gear pair {l} ({ends}) along the line of action, elastic + damping: "
                             "c (rb_out q_out - rb_in q_in) + b (rb_out w_out - rb_in w_in) (eq 2)",
                             role="TC_R_O_LOAD", index=s))
    err = (Var(f"err_{b[-1]}", "output", "rad", "Angle",
               f"Dynamic error of the last body ({b[-1]}) against its program motion, in its own axis: "
               f"q_{b[-1]} - q_{b[0]}/i_0N = theta_{b[-1]}/i_0N", role="TC_R_O_ERR"),
           Var(f"err_{b[-1]}_motor", "output", "rad", "Angle",
               f"Dynamic error of the last body on the motor axis: theta_{b[-1]}", role="TC_R_O_ERRM"))
    return q, th, dth, tuple(loads), err


def _torque_io(spec):
    b = spec.bodies
    q, th, dth, loads, err = _outputs_common(spec)
    w = tuple(Var(f"w_{x}", "output", "rad/s", "AngularVelocity", f"Absolute angular speed of body {x} "
                  "in its own axis", display_unit="rev/min", role="TC_R_O_W", index=s) for s, x in enumerate(b))
    phi = tuple(Var(f"phi_{x}", "output", "rad", "Angle",
                    f"Rotation angle of body {x} reduced to the motor axis (eq 1)", role="TC_R_O_PHI", index=s)
                for s, x in enumerate(b))
    starts = (Var(f"q_{b[0]}_start", "parameter", "rad", "Angle", f"Initial angle of body {b[0]}", 0.0,
                  role="TC_R_P_X0"),
              Var(f"w_{b[0]}_start", "parameter", "rad/s", "AngularVelocity", f"Initial speed of body {b[0]}",
                  0.0, role="TC_R_P_X0", index=spec.n_bodies)) + _deformation_starts(spec, fixed=False)
    inputs = (Var("M0", "input", "N.m", "Torque", f"Drive torque on body {b[0]} (the rotor), positive along "
                  f"positive q_{b[0]}. Held constant over each communication step", 0.0, role="TC_R_IN_M0"),
              _mc(spec))
    return inputs, q + w + phi + th + dth + loads + err, starts


def _fixed_io(spec):
    b = spec.bodies
    q, th, dth, loads, err = _outputs_common(spec)
    phi = tuple(Var(f"phi_{x}", "output", "rad", "Angle",
                    f"Rotation angle of body {x} on the motor axis, phi0 + theta_{x}", role="TC_R_O_PHI", index=s)
                for s, x in enumerate(b) if s)
    w = tuple(Var(f"w_{x}", "output", "rad/s", "AngularVelocity", f"Absolute angular speed of body {x} in "
                  "its own axis, (w0 + dtheta)/i_0s", display_unit="rev/min", role="TC_R_O_W", index=s)
              for s, x in enumerate(b) if s)
    inputs = (Var("phi0", "input", "rad", "Angle", f"Prescribed angle of body {b[0]} (the rotor); enters only "
                  "the absolute outputs", 0.0, role="TC_R_IN_PHI0"),
              Var("w0", "input", "rad/s", "AngularVelocity", "Prescribed rotor speed; enters only the "
                  "absolute speed outputs", 0.0, role="TC_R_IN_W0"),
              Var("eps0", "input", "rad/s2", "AngularAcceleration", "Prescribed rotor acceleration; drives the "
                  "deformations (eq 13) and M0. Held constant over each communication step", 0.0,
                  role="TC_R_IN_EPS0"),
              _mc(spec))
    m0 = Var("M0", "output", "N.m", "Torque", "Drive torque the prescribed motion needs, "
             "M0 = J0* eps0 - b1* dtheta_1 - c1* theta_1 (eq 13); direct feedthrough from eps0", role="TC_R_O_M0")
    return inputs, th + dth + phi + q + w + loads + (m0,) + err, _deformation_starts(spec, fixed=True)


def _link_variables(spec) -> tuple:
    """``(parameters, outputs, LinkNames)`` of the links: a gap ``backlash_<l>`` per link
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


_VARIANTS = {"Torque": _torque_io, "FixedEnd": _fixed_io}


@dataclass(frozen=True)
class ChainVariables:
    """The variables of one chain FMU (:func:`chain_variables`), in value-reference order by group:
    ``inputs``, ``outputs``, then the parameters ``params``, ``starts``, ``link_params``, then the
    mode outputs ``link_outputs``; ``links`` their :class:`~torsionchain.fmu.links.LinkNames`."""

    inputs: tuple
    outputs: tuple
    params: tuple
    starts: tuple
    link_params: tuple
    link_outputs: tuple
    links: LinkNames


def chain_variables(spec: TrainSpec, variant: str) -> ChainVariables:
    """Every variable of ``spec``'s ``variant`` ("Torque" or "FixedEnd") FMU: the table's, named by
    the spec's :class:`Naming` (the four-mass FMUs' legacy names, texts and link order)."""
    if variant not in _VARIANTS:
        raise ValueError(f"variant {variant!r}: must be one of {VARIANTS}")
    nm = spec.naming_table
    texts = nm.variant_texts.get(variant, {})
    rename = lambda n: nm.variables.get(n, (n,))[0]  # noqa: E731

    def named(vs):
        return tuple(replace(v, name=rename(v.name), description=texts.get(v.name) or
                             nm.variables.get(v.name, (None, v.description))[1]) for v in vs)

    def ordered(vs):
        return tuple(sorted(vs, key=lambda v: nm.link_order.index(v.name))) if nm.link_order else vs

    inputs, outputs, starts = _VARIANTS[variant](spec)
    link_params, link_outputs, ln = _link_variables(spec)
    links = LinkNames(gaps=tuple(map(rename, ln.gaps)), contacts=tuple(map(rename, ln.contacts)),
                      loads=tuple(map(rename, ln.loads)), elements=nm.elements or ln.elements,
                      friction=tuple(map(rename, ln.friction)), stuck=rename(ln.stuck), body=nm.body or ln.body)
    return ChainVariables(named(inputs), named(outputs), named(_parameters(spec)), named(starts),
                          named(ordered(link_params)), named(ordered(link_outputs)), links)

