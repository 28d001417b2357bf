"""FMU runtime models of the user's own gear train: any number of bodies, shafts and meshes.

Bundled into the train FMUs (numpy and the core only).  A train (:class:`~torsionchain.params.GearTrain`,
``N+1`` bodies ``s = 0..N``, link ``s`` joins bodies ``s-1`` and ``s``) with names for its bodies and
links becomes a :class:`TrainSpec` (JSON-able; the builder writes it into the FMU's entry module),
and :func:`make_models` turns a spec into two :class:`~torsionchain.fmu.lifecycle.ModelBase`
subclasses, exactly like the four-mass ones of :mod:`torsionchain.fmu.model` (the same exact
zero-order-hold stepping with :class:`~torsionchain.stepper.ExactStepper`, long steps, refusal of
undetermined steps, FMU state, error reporting; the modelDescription.xml: :mod:`.train_description`):

* ``<Name>_Torque``: the free, torque-driven chain (eq 11); inputs ``M0`` (rotor), ``Mc`` (last body);
* ``<Name>_FixedEnd``: the chain with prescribed rotor motion (eq 13); inputs ``phi0``, ``w0``, ``eps0``,
  ``Mc``; output ``M0``, the drive torque the motion needs.

Variable names (:func:`train_variable_names`)
---------------------------------------------
Bodies and links carry names (``name = "motor"``, ``"coupling"``, ``"stage1"`` in the TOML; default
``b0..bN`` and ``l01, l12, ..`` -- ``l0_1, l1_2, ..`` from 11 bodies on).  With ``<b>`` a body and
``<l>`` a link name:

* parameters: ``J_<b>`` [kg.m2]; ``c_<l>`` (shaft N.m/rad, mesh N/m along the line of action),
  ``b_<l>`` (N.m.s/rad, N.s/m); ``rb_in_<l>``, ``rb_out_<l>`` [m], the base radii of the driving and
  driven gear of a mesh; the initial values ``q_<b0>_start``, ``w_<b0>_start`` (torque model),
  ``theta_<b>_start``, ``dtheta_<b>_start``;
* outputs: ``q_<b>`` [rad] and ``w_<b>`` [rad/s], absolute, in the body's own axis; ``phi_<b>``, the
  angle reduced to the motor axis (eq 1); ``theta_<b>`` = ``phi_b - phi_0`` (eq 12) and
  ``dtheta_<b>``, bodies 1..N; the link load ``T_<l>`` [N.m] of a shaft, ``F_<l>`` [N] of a mesh
  (elastic + damping, eq 2); ``err_<bN>`` = ``theta_N / i_0N`` [rad], the dynamic error of the last
  body against its program motion in its own axis, and ``err_<bN>_motor`` = ``theta_N``; the
  fixed-end model's ``M0``.

The inputs keep the four-mass names (``M0``, ``Mc``; ``phi0``, ``w0``, ``eps0``), so a motor FMU is
wired to any train FMU exactly as to ``GearTrainTorque``.  The four-mass FMUs are the special case
with the bodies named ``0, 1, 2, 3``, the links ``01, 12, 23`` and the separator dropped:
``J0..J3``, ``c01 c12 c23``, ``b01 b12 b23``, ``rb_in_12 -> rb1``, ``rb_out_12 -> rb2``,
``q0..q3``, ``w0..w3``, ``phi0..phi3``, ``theta1..3``, ``dtheta1..3``, ``T01 F12 T23``,
``err3``, ``err3_motor``, ``q0_start``, ``theta1_start`` ..., in the same order (so with the same
value references as ``GearTrainTorque`` and ``GearTrainFixedEnd``, whose backlash and friction
parameters and mode outputs come after all of these; a train FMU's links, ``backlash_<link>``,
``Mf_/bv_/Mst_<last body>``, ``contact_<link>``, ``stuck_<last body>``, come last too).  Names are checked: each body and link
name an FMI identifier (``[A-Za-z][A-Za-z0-9_]*``, at most 40 characters), unique, and every
generated variable name unique; a bad one raises :class:`~torsionchain.params.ParameterError`
naming the field.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

import numpy as np

from ..chain import Chain
from ..params import (GearTrain, Link, ParameterError, check_finite, check_nonnegative, check_positive,
                      check_range)
from .links import train_links
from .model import _FreeDeformationSystem, _Model, _PrescribedRotor
from .variables import TINY, Var

__all__ = ["TrainNames", "TrainSpec", "train_variable_names", "default_names", "make_models", "VARIANTS",
           "NAME_CHARS"]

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


# --------------------------------------------------------------------------- spec
@dataclass(frozen=True)
class TrainSpec:
    """What a train FMU is built from: its name, the checked names, the link kinds and the
    start values of its parameters (the train's values, SI).  JSON-able (:meth:`to_dict`)."""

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

    @classmethod
    def from_train(cls, train: GearTrain, names=None, name: str = "Train", description: str = "") -> "TrainSpec":
        """Spec of ``train`` (names checked by :func:`train_variable_names`; ``name`` is the FMU's
        base name: ``<name>_Torque``, ``<name>_FixedEnd``)."""
        _check_name("name", name)
        nm = train_variable_names(train, names)
        lk = train.links
        return cls(name, nm.bodies, nm.links, tuple(x.kind for x in lk), tuple(train.inertias),
                   tuple(x.stiffness for x in lk), tuple(x.damping for x in lk),
                   tuple(x.rb_in for x in lk), tuple(x.rb_out for x in lk), description)

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}

    @classmethod
    def from_dict(cls, d) -> "TrainSpec":
        return cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()})

    def digest(self) -> str:
        """SHA-256 (12 hex digits) of the spec (floats exactly, as ``float.hex``)."""
        enc = json.dumps({k: [x.hex() if isinstance(x, float) else x for x in v] if isinstance(v, tuple) else v
                          for k, v in self.__dict__.items()}, sort_keys=True)
        return hashlib.sha256(enc.encode()).hexdigest()[:12]

    def train(self) -> GearTrain:
        return GearTrain(self.J, tuple(Link(k, c, b, ri, ro) for k, c, b, ri, ro in
                                       zip(self.kinds, self.c, self.b, self.rb_in, self.rb_out)))

    @property
    def n_bodies(self) -> int:
        return len(self.bodies)


# --------------------------------------------------------------------------- variables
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


def _outputs_common(spec, absolute_w_from=0):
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


# --------------------------------------------------------------------------- models
class _TrainModel(_Model):
    """A train model; :func:`make_models` sets ``SPEC``, ``PARAMS`` and the variables."""

    SPEC: TrainSpec = None
    PARAMS: tuple = ()

    @classmethod
    def parameters(cls) -> tuple:
        return cls.PARAMS + cls.STARTS + cls.LINK_PARAMETERS

    @classmethod
    def _build(cls, values):
        spec = cls.SPEC
        # each value checked (and its accurate range, params.RANGES) under the FMU's own name
        J = [check_range(f"J_{b}", check_positive(f"J_{b}", values[f"J_{b}"]), "inertia") for b in spec.bodies]
        links = []
        for l, k in zip(spec.links, spec.kinds):
            c = check_range(f"c_{l}", check_positive(f"c_{l}", values[f"c_{l}"]), f"{k}_stiffness")
            b = check_range(f"b_{l}", check_nonnegative(f"b_{l}", values[f"b_{l}"]), f"{k}_damping")
            rin = rout = None
            if k == "mesh":
                rin = check_range(f"rb_in_{l}", check_positive(f"rb_in_{l}", values[f"rb_in_{l}"]), "base_radius")
                rout = check_range(f"rb_out_{l}", check_positive(f"rb_out_{l}", values[f"rb_out_{l}"]),
                                   "base_radius")
                check_range(f"rb_out_{l}/rb_in_{l}", rout / rin, "gear_ratio")
            links.append(Link(k, c, b, rin, rout))
        for v in cls.STARTS:
            check_finite(v.name, values[v.name])
        chain = Chain.from_train(GearTrain(tuple(J), tuple(links)))
        system = cls._system(chain)
        A, Bu = system.state_space()
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(Bu))):
            raise ParameterError("J_*, c_*, b_*", dict(J=chain.J.tolist(), c=chain.c.tolist()),
                                 "the reduced chain has non-finite coefficients (stiffness/inertia overflow)")
        return chain, system, cls._initial_state(values)

    def _link_outputs(self, chain, th, dth) -> dict:
        spec = self.SPEC
        zero = np.zeros(1)
        loads = chain.link_forces(np.concatenate([zero, th]), np.concatenate([zero, dth]))
        out = {f"theta_{b}": th[s] for s, b in enumerate(spec.bodies[1:])}
        out.update({f"dtheta_{b}": dth[s] for s, b in enumerate(spec.bodies[1:])})
        out.update({("T_" if k == "shaft" else "F_") + l: loads[s]
                    for s, (l, k) in enumerate(zip(spec.links, spec.kinds))})
        last = spec.bodies[-1]
        out[f"err_{last}"] = th[-1] / chain.ratio[-1]
        out[f"err_{last}_motor"] = th[-1]
        return out

    def _summary_head(self, chain) -> tuple:
        return f"{self.kind}: {chain.n_bodies} bodies, reduced ", "i_0N"


class _TrainTorque(_TrainModel):
    """Free chain, torque-driven (eq 11): ``y = (phi0, theta_1..N, w0, dtheta_1..N)``."""

    @staticmethod
    def _system(chain):
        return _FreeDeformationSystem(chain)

    @classmethod
    def _initial_state(cls, v):
        b = cls.SPEC.bodies
        return np.array([v[f"q_{b[0]}_start"]] + [v[f"theta_{x}_start"] for x in b[1:]]
                        + [v[f"w_{b[0]}_start"]] + [v[f"dtheta_{x}_start"] for x in b[1:]], dtype=float)

    def _input_vector(self, chain=None):
        return np.array([self.values["M0"], self.values["Mc"] / (chain or self._chain).ratio[-1]])

    def _outputs(self, chain, y, u) -> dict:
        n = chain.n_bodies
        phi0, th, w0, dth = y[0], y[1:n], y[n], y[n + 1:]
        phi = np.concatenate([[phi0], phi0 + th])
        phid = np.concatenate([[w0], w0 + dth])
        q, w = phi / chain.ratio, phid / chain.ratio
        b = self.SPEC.bodies
        out = {f"q_{x}": q[s] for s, x in enumerate(b)}
        out.update({f"w_{x}": w[s] for s, x in enumerate(b)})
        out.update({f"phi_{x}": phi[s] for s, x in enumerate(b)})
        out.update(self._link_outputs(chain, th, dth))
        return out


class _TrainFixedEnd(_TrainModel, _PrescribedRotor):
    """Chain with prescribed rotor motion (eq 13): ``x = (theta_1..N, dtheta_1..N)``."""

    OUTPUT_INPUTS = ("phi0", "w0", "eps0")

    @staticmethod
    def _system(chain):
        return chain.fixed_end()

    @classmethod
    def _initial_state(cls, v):
        b = cls.SPEC.bodies[1:]
        return np.array([v[f"theta_{x}_start"] for x in b] + [v[f"dtheta_{x}_start"] for x in b], dtype=float)

    def _input_vector(self, chain=None):
        return np.array([self.values["eps0"], self.values["Mc"] / (chain or self._chain).ratio[-1]])

    def _outputs(self, chain, x, u) -> dict:
        m = chain.n_bodies - 1
        th, dth = x[:m], x[m:]
        phi0, w0, eps0 = u
        phi = np.concatenate([[phi0], phi0 + th])
        q = phi / chain.ratio
        w = (w0 + dth) / chain.ratio[1:]
        b = self.SPEC.bodies
        out = {f"phi_{x}": phi[s + 1] for s, x in enumerate(b[1:])}
        out.update({f"q_{x}": q[s] for s, x in enumerate(b)})
        out.update({f"w_{x}": w[s] for s, x in enumerate(b[1:])})
        out.update(self._link_outputs(chain, th, dth))
        out["M0"] = chain.J[0] * eps0 - chain.b[0] * dth[0] - chain.c[0] * th[0]   # eq 13
        return out


def make_models(spec: TrainSpec) -> dict:
    """``{"Torque": class, "FixedEnd": class}``: the runtime models of ``spec`` (model names
    ``<spec.name>_Torque``, ``<spec.name>_FixedEnd``)."""
    n = spec.n_bodies
    params = _parameters(spec)
    link_params, link_outputs, link_names = train_links(spec)
    out = {}
    for variant, base, io, n_state, rigid, system in (
            ("Torque", _TrainTorque, _torque_io, 2 * n, (0, n), "free"),
            ("FixedEnd", _TrainFixedEnd, _fixed_io, 2 * (n - 1), (), "fixed-end")):
        inputs, outputs, starts = io(spec)
        name = f"{spec.name}_{variant}"
        out[variant] = type(name, (base,), {
            "__doc__": f"{base.__doc__}  Train {spec.name!r}: {n} bodies {', '.join(spec.bodies)}.",
            "kind": name, "SPEC": spec, "PARAMS": params, "STARTS": starts, "INPUTS": inputs,
            "OUTPUTS": outputs, "N_STATE": n_state, "RIGID": rigid, "LINK_PARAMETERS": link_params,
            "LATE_OUTPUTS": link_outputs, "LINKS": link_names, "LINK_SYSTEM": system, "__module__": __name__})
    return out
