"""Parameter and scenario files (TOML, SI units): the schema (reading: :mod:`torsionchain.files`).

Parameter file — exactly one of three tables:

.. code-block:: toml

    [gear_train]            # the paper's four-mass aggregate (Fig. 1), physical
    J0 = 0.6                # kg m^2 ... J1, J2, J3
    c01 = 8e5               # N m/rad
    c12 = 9e8               # N/m, mesh stiffness along the line of action
    c23 = 1.08e7            # N m/rad
    b01 = 0.0               # N m s/rad  (b12 in N s/m, b23 in N m s/rad); optional, default 0
    rb1 = 0.04              # m, base radius of gear 1
    rb2 = 0.12              # m, base radius of gear 2 (i12 = rb2/rb1)

    [chain]                 # a chain already reduced to the motor axis
    J = [0.6, 2.9e-3, 1.5e-2, 2.7]
    c = [8e5, 1.44e6, 1.2e6]
    b = [0, 0, 0]           # optional

    [train]                 # N bodies, any sequence of shafts and meshes
    J = [0.6, 2.9e-3, 0.135, 24.3]
    [[train.link]]
    kind = "shaft"
    stiffness = 8e5
    [[train.link]]
    kind = "mesh"
    stiffness = 9e8
    rb_in = 0.04
    rb_out = 0.12

An optional ``[damping]`` table (``model = "viscous" | "proportional" | "positional"``,
``lambda``, ``psi``, ``nu``) sets the link dampings of either file; a scenario file holds
``[damping]``, ``[load]`` (``M30``, ``M31``, ``nu``), ``[motion]`` (``eps0``, ``tp``,
``tT``, ``t_end``) and ``n1``.  Either file may hold the nonlinear links, backlash and friction (optional;
without them the chain is linear and every result as before):

.. code-block:: toml

    [backlash]              # total gaps; a missing key is 0 (and printed)
    mesh = 1e-4             # m, along the line of action of the mesh 1-2
    shaft01 = 0.0           # rad, coupling 0-1
    shaft23 = 0.0           # rad, coupling 2-3
    [friction]              # on the actuating element (or the rotor)
    Mf = 2.0                # N m, Coulomb (physical, the body's own axis)
    bv = 0.0                # N m s/rad, viscous
    Mst = 3.0               # N m, stiction (>= Mf)
    on = "actuator"         # or "rotor"

A key with a default may be left out (link dampings 0, the whole scenario: the paper's load
case); the value used is reported (:func:`read_chain`, :func:`read_scenario`) and the command
line prints it.  Inertias, stiffnesses and radii have no default and are required.  Files are
bounded before parsing (:func:`torsionchain.files.load_toml`), chains to :data:`MAX_BODIES` bodies.
"""
from __future__ import annotations

from .chain import Chain
from .files import load_toml
from .params import (FOUR_MASS_DAMPING_KEYS, FOUR_MASS_KEYS, Damping, GearTrain, Link, Load, Motion,
                     ParameterError, Scenario, as_array, reject_unknown)
from .presets import preset_chain

__all__ = ["chain_from_mapping", "load_chain", "read_chain", "scenario_from_mapping", "load_scenario",
           "read_scenario", "links_from_mapping", "read_links", "MAX_BODIES"]

#: the most bodies (inertias) a chain may have
MAX_BODIES = 1000


def _table(d, key) -> dict:
    v = d[key]
    if not isinstance(v, dict):
        raise ParameterError(key, v, "must be a table")
    return v


#: the keys each damping model uses (a key the model ignores is refused, not silently dropped)
_DAMPING_KEYS = {"viscous": (), "proportional": ("lambda",), "positional": ("psi", "nu")}


def damping_from_mapping(d: dict, defaults: dict | None = None, base: Damping | None = None) -> Damping:
    """``[damping]``: ``model`` and the keys it uses; a missing key takes ``base``'s value (default
    :class:`~torsionchain.params.Damping`'s) and is recorded in ``defaults`` (field → value)."""
    reject_unknown("damping", d, {"model", "lambda", "psi", "nu"})
    base = Damping() if base is None else base
    defaults = {} if defaults is None else defaults
    model = d.get("model", base.model)
    if "model" not in d:
        defaults["damping.model"] = model
    if model not in _DAMPING_KEYS:
        raise ParameterError("damping.model", model, "must be 'viscous', 'proportional' or 'positional'")
    for k in ("lambda", "psi", "nu"):
        if k in d and k not in _DAMPING_KEYS[model]:
            raise ParameterError(f"damping.{k}", d[k], f"not used by model = {model!r}"
                                 + ("; set model = 'positional'" if k in ("psi", "nu") else
                                    "; set model = 'proportional'"))
    values = {"lambda": base.lam, "psi": base.psi, "nu": base.nu}
    for k in _DAMPING_KEYS[model]:
        if k in d:
            values[k] = d[k]
        else:
            defaults[f"damping.{k}"] = values[k]
    return Damping(model=model, lam=values["lambda"], psi=values["psi"], nu=values["nu"])


def _sub_error(prefix: str, e: ParameterError) -> ParameterError:
    """``e`` with its field named as in the file (``prefix.field``)."""
    return ParameterError(f"{prefix}.{e.field}", e.value, e.reason)


def _require(table: str, t: dict, keys) -> None:
    for k in keys:
        if k not in t:
            raise ParameterError(f"{table}.{k}", None, "missing")


def _bound_count(field: str, values, limit: int = MAX_BODIES) -> None:
    """Refuse an absurd number of bodies or links before any matrix is built."""
    if isinstance(values, list) and len(values) > limit:
        raise ParameterError(field, f"<{len(values)} values>", f"at most {limit} (bodies of one chain)")


def _gear_train_chain(t: dict, defaults: dict) -> Chain:
    """``[gear_train]``: the four-mass aggregate; the dampings ``b..`` may be left out (0)."""
    reject_unknown("gear_train", t, set(FOUR_MASS_KEYS))
    _require("gear_train", t, [k for k in FOUR_MASS_KEYS if k not in FOUR_MASS_DAMPING_KEYS])
    defaults.update({f"gear_train.{k}": 0.0 for k in FOUR_MASS_DAMPING_KEYS if k not in t})
    try:
        return Chain.from_train(GearTrain.four_mass(**{k: t.get(k, 0.0) for k in FOUR_MASS_KEYS}))
    except ParameterError as e:
        raise _sub_error("gear_train", e) from None


def _reduced_chain(t: dict, defaults: dict) -> Chain:
    """``[chain]``: ``J``, ``c`` (and ``b``) already reduced to the motor axis."""
    reject_unknown("chain", t, {"J", "c", "b"})
    _require("chain", t, ("J", "c"))
    for k in ("J", "c", "b"):
        _bound_count(f"chain.{k}", t.get(k))
    if "b" not in t:
        defaults["chain.b"] = 0.0
    try:
        return Chain.reduced(t["J"], t["c"], t.get("b"))
    except ParameterError as e:
        raise _sub_error("chain", e) from None


#: keys of a [train] file that name the bodies and links (a user's own train); the reduced chain does not use them,
#: :func:`torsionchain.fmu.train_config.read_train_file` checks them (unique FMI names, link topology)
_TRAIN_NAME_KEYS = ("names", "body", "name", "description")
_LINK_NAME_KEYS = ("name", "bodies")


def _train_bodies(t: dict) -> dict:
    """``t`` with ``J`` taken from ``[[train.body]]`` tables (``name``, ``J``) when the file has them."""
    if "body" not in t:
        return t
    if "J" in t or "names" in t:
        raise ParameterError("train.body", "[[train.body]]", "give the bodies either as J = [...] (names = [...]) "
                                                             "or as [[train.body]] tables, not both")
    rows = t["body"]
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise ParameterError("train.body", rows, "must be an array of tables [[train.body]]")
    _bound_count("train.body", rows)
    for i, r in enumerate(rows):
        reject_unknown(f"train.body[{i}]", r, {"name", "J"})
        if "J" not in r:
            raise ParameterError(f"train.body[{i}].J", None, "missing")
    return dict(t, J=[r["J"] for r in rows])


def _train_links(links_raw, defaults: dict) -> list:
    if not isinstance(links_raw, list):
        raise ParameterError("train.link", links_raw, "must be an array of tables [[train.link]]")
    _bound_count("train.link", links_raw)
    links = []
    for i, lk in enumerate(links_raw):
        if not isinstance(lk, dict):
            raise ParameterError(f"train.link[{i}]", lk, "must be a table")
        reject_unknown(f"train.link[{i}]", lk, {"kind", "stiffness", "damping", "rb_in", "rb_out", *_LINK_NAME_KEYS})
        if "kind" not in lk or "stiffness" not in lk:
            raise ParameterError(f"train.link[{i}]", lk, "needs 'kind' and 'stiffness'")
        if "damping" not in lk:
            defaults[f"train.link[{i}].damping"] = 0.0
        links.append(Link(lk["kind"], lk["stiffness"], lk.get("damping", 0.0), lk.get("rb_in"),
                          lk.get("rb_out")))
    return links


def _train_chain(t: dict, defaults: dict) -> Chain:
    """``[train]``: ``J`` and an array of tables ``[[train.link]]`` (shafts and meshes)."""
    reject_unknown("train", t, {"J", "link", *_TRAIN_NAME_KEYS})
    t = _train_bodies(t)
    _require("train", t, ("J",))
    _bound_count("train.J", t["J"])
    links = _train_links(t.get("link", []), defaults)
    J = as_array("train.J", t["J"])
    try:
        return Chain.from_train(GearTrain(tuple(J), tuple(links)))
    except ParameterError as e:
        # GearTrain names its links "links[i]"; the file calls them [[train.link]]
        field = "link" + e.field[len("links"):] if e.field.startswith("links") else e.field
        raise ParameterError(f"train.{field}", e.value, e.reason) from None


_CHAIN_TABLES = {"gear_train": _gear_train_chain, "chain": _reduced_chain, "train": _train_chain}

#: the optional tables of the nonlinear links (backlash, friction): key -> default
_LINK_TABLES = {"backlash": {"mesh": 0.0, "shaft01": 0.0, "shaft23": 0.0},
                "friction": {"Mf": 0.0, "bv": 0.0, "Mst": 0.0, "on": "actuator"}}


def links_from_mapping(d: dict, defaults: dict | None = None) -> tuple:
    """``(backlash, friction)`` of a file's optional ``[backlash]`` and ``[friction]`` tables.

    An absent table is ``None`` (the linear chain, nothing recorded); in a given table a missing
    key takes its default (0, ``on = "actuator"``) and is recorded in ``defaults`` (field → value);
    an unknown key, a negative gap, ``Mst < Mf`` or NaN raise :class:`ParameterError` naming the
    field (``backlash.mesh``, ``friction.Mst``).
    """
    from .nonlinear import Backlash, Friction  # noqa: PLC0415

    defaults = {} if defaults is None else defaults
    out = []
    for name, cls in (("backlash", Backlash), ("friction", Friction)):
        if name not in d:
            out.append(None)
            continue
        t = _table(d, name)
        reject_unknown(name, t, set(_LINK_TABLES[name]))
        for k, v in t.items():
            if isinstance(v, bool) or (k != "on" and not isinstance(v, (int, float))):
                raise ParameterError(f"{name}.{k}", v, "must be a number" if k != "on" else "must be a string")
        out.append(cls(**_merge(name, t, dict(_LINK_TABLES[name]), defaults)))
    return tuple(out)


def read_links(*paths) -> tuple:
    """``(backlash, friction)`` of the files ``paths`` (parameter and scenario files, ``None``
    skipped): each table from the one file that has it; the same table in two files is refused."""
    found: dict = {}
    for path in paths:
        if path is None:
            continue
        d = load_toml(path)
        for name, val in zip(("backlash", "friction"), links_from_mapping(d)):
            if val is None:
                continue
            if name in found:
                raise ParameterError(name, str(path), f"also given in {found[name][0]}; give [{name}] in one file")
            found[name] = (str(path), val)
    return tuple(found[n][1] if n in found else None for n in ("backlash", "friction"))


def chain_from_mapping(d: dict, defaults: dict | None = None) -> Chain:
    """Build a reduced :class:`Chain` from a parsed parameter file (see module docstring).

    ``defaults``, when given, receives each value taken from a default (field → value).
    """
    defaults = {} if defaults is None else defaults
    reject_unknown("", d, {*_CHAIN_TABLES, "damping", *_LINK_TABLES})
    links_from_mapping(d, defaults)                 # validated here (used by errors, design)
    kinds = [k for k in _CHAIN_TABLES if k in d]
    if len(kinds) != 1:
        raise ParameterError("tables", kinds, "need exactly one of [gear_train], [chain], [train]")
    chain = _CHAIN_TABLES[kinds[0]](_table(d, kinds[0]), defaults)
    if "damping" in d:
        damping = damping_from_mapping(_table(d, "damping"), defaults)
        if damping.factor is not None:
            # b = lambda c replaces every link's damping: the chain table's damping defaults were not used
            for key in [k for k in defaults if k == "chain.b" or k.endswith(".damping")
                        or k in {f"gear_train.{b}" for b in FOUR_MASS_DAMPING_KEYS}]:
                del defaults[key]
        chain = chain.with_damping(damping)
    return chain


def read_chain(path=None, preset: str = "paper") -> tuple:
    """``(chain, defaults)``: the chain of a parameter file (or of ``preset`` when ``path`` is
    None) and the values the file left to their defaults (field → value; empty for a preset)."""
    if path is None:
        return preset_chain(preset), {}
    defaults: dict = {}
    return chain_from_mapping(load_toml(path), defaults), defaults


def load_chain(path=None, preset: str = "paper") -> Chain:
    """The chain of a parameter file, or of a preset when ``path`` is None."""
    return read_chain(path, preset)[0]


def _merge(table: str, given: dict, base: dict, defaults: dict) -> dict:
    for k, v in base.items():
        if k not in given:
            defaults[f"{table}.{k}"] = v
    return {**base, **given}


def scenario_from_mapping(d: dict, defaults: dict | None = None) -> Scenario:
    """A :class:`~torsionchain.params.Scenario` from a parsed scenario file.

    A missing table or key takes the default scenario's value (the paper's load case); each one
    is recorded in ``defaults`` (field → value).  ``motion.tT`` defaults to ``2 tp`` and
    ``motion.t_end`` to ``max(8, tT + 2)``.
    """
    defaults = {} if defaults is None else defaults
    reject_unknown("", d, {"damping", "load", "motion", "n1", *_LINK_TABLES})
    links_from_mapping(d, defaults)                 # validated here; :func:`read_links` returns them
    base = Scenario()
    damping = damping_from_mapping(_table(d, "damping") if "damping" in d else {}, defaults, base.damping)
    t = _table(d, "load") if "load" in d else {}
    reject_unknown("load", t, {"M30", "M31", "nu"})
    load = Load(**_merge("load", t, dict(base.load.__dict__), defaults))
    t = _table(d, "motion") if "motion" in d else {}
    reject_unknown("motion", t, {"eps0", "tp", "tT", "t_end"})
    merged = _merge("motion", t, dict(base.motion.__dict__), defaults)
    if "tp" in t and "tT" not in t:
        merged["tT"] = defaults["motion.tT"] = 2.0 * merged["tp"]
    if "t_end" not in t:
        merged["t_end"] = defaults["motion.t_end"] = max(merged["t_end"], merged["tT"] + 2.0)
    if "n1" not in d:
        defaults["n1"] = base.n1
    return Scenario(damping=damping, load=load, motion=Motion(**merged), n1=d.get("n1", base.n1))


def read_scenario(path=None) -> tuple:
    """``(scenario, defaults)``: the scenario of a file (the default scenario when ``path`` is
    None) and the values taken from defaults (field → value; every field when ``path`` is None)."""
    defaults: dict = {}
    sc = scenario_from_mapping({} if path is None else load_toml(path), defaults)
    return sc, defaults


def load_scenario(path=None) -> Scenario:
    """The scenario of a file, or the default scenario when ``path`` is None."""
    return read_scenario(path)[0]


# ------------------------------------------------------------------------ result files
