"""The ``[train]`` parameter file with names (a user's own train): read for the train FMUs and the Exudyn check.

Extends :mod:`torsionchain.config`'s ``[train]`` table (which it reads with
:func:`torsionchain.files.load_toml`) by optional names; a file without names is read exactly as
:mod:`torsionchain.config` reads it.

.. code-block:: toml

    [train]
    name = "Reducer"              # optional: the FMUs' base name (Reducer_Torque.fmu, ...)
    description = "two stages"    # optional
    J = [0.012, 0.004, 0.002]     # inertias [kg m^2] ...
    names = ["motor", "hub", "pinion1"]   # ... with optional names (default b0..bN)
    # or, instead of J/names, one table per body:
    # [[train.body]]
    # name = "motor"
    # J = 0.012

    [[train.link]]
    name = "coupling"             # optional (default l01, l12, ...)
    bodies = ["motor", "hub"]     # optional: the two bodies it joins (driving, driven)
    kind = "shaft"                # "shaft" (N m/rad, N m s/rad) or "mesh" (N/m, N s/m, rb_in, rb_out)
    stiffness = 2.0e4
    damping = 2.0

    [damping]                     # optional, as in torsionchain.config: b = lambda c on every link

A bad file raises :class:`~torsionchain.params.ParameterError` naming the field as in the file
(``train.link[2].rb_in``, ``train.body[1].name``, ``train.J[0]``): a mesh without radii, a link to an
unknown body, links that close a cycle or skip a body, duplicate names, a zero inertia.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from ..config import MAX_BODIES, damping_from_mapping
from ..files import load_toml
from ..params import GearTrain, Link, ParameterError, reject_unknown
from .spec import TrainNames, train_variable_names

__all__ = ["TrainFile", "read_train_file", "train_from_mapping"]

_LINK_KEYS = {"kind", "stiffness", "damping", "rb_in", "rb_out", "name", "bodies"}


@dataclass(frozen=True)
class TrainFile:
    """A parsed train file: the physical train (dampings as the FMUs get them), its checked names,
    the optional FMU base name and description, and the values left to defaults (field -> value)."""

    train: GearTrain
    names: TrainNames
    name: str | None
    description: str
    defaults: dict


def _bodies(t: dict):
    """``(J list, names list, field of J)`` from ``J``/``names`` or ``[[train.body]]``."""
    if "body" in t:
        if "J" in t or "names" in t:
            raise ParameterError("train.body", "[[train.body]]", "give the bodies either as J = [...] or as "
                                                                 "[[train.body]] tables, not both")
        rows = t["body"]
        if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
            raise ParameterError("train.body", rows, "must be an array of tables [[train.body]]")
        if len(rows) > MAX_BODIES:
            raise ParameterError("train.body", f"<{len(rows)} values>", f"at most {MAX_BODIES}")
        J, names = [], []
        for i, r in enumerate(rows):
            reject_unknown(f"train.body[{i}]", r, {"name", "J"})
            if "J" not in r:
                raise ParameterError(f"train.body[{i}].J", None, "missing")
            J.append(r["J"])
            names.append(r.get("name"))
        return J, names, "body", "J"
    if "J" not in t:
        raise ParameterError("train.J", None, "missing (or give [[train.body]] tables)")
    J = t["J"]
    if not isinstance(J, list):
        raise ParameterError("train.J", J, "must be a list of inertias")
    if len(J) > MAX_BODIES:
        raise ParameterError("train.J", f"<{len(J)} values>", f"at most {MAX_BODIES}")
    names = t.get("names", [None] * len(J))
    if not isinstance(names, list) or len(names) != len(J):
        raise ParameterError("train.names", names, f"must be a list of {len(J)} names, one per inertia")
    return J, names, None, None


def _check_topology(links_raw, body_names) -> None:
    """Links that name their bodies: known bodies, no cycle, link i joins bodies i and i+1."""
    index = {b: i for i, b in enumerate(body_names)}
    parent = list(range(len(body_names)))

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, lk in enumerate(links_raw):
        if "bodies" not in lk:
            continue
        f = f"train.link[{i}].bodies"
        pair = lk["bodies"]
        if not (isinstance(pair, list) and len(pair) == 2 and all(isinstance(x, str) for x in pair)):
            raise ParameterError(f, pair, "must be the names of the two bodies the link joins, [driving, driven]")
        for x in pair:
            if x not in index:
                raise ParameterError(f, pair, f"unknown body {x!r}; bodies: {', '.join(body_names)}")
        a, b = index[pair[0]], index[pair[1]]
        if a == b:
            raise ParameterError(f, pair, "a link joins two different bodies")
        ra, rb = root(a), root(b)
        if ra == rb:
            raise ParameterError(f, pair, "closes a cycle: the bodies are already joined; a gear train is a "
                                          "chain (each body joined to the next)")
        parent[ra] = rb
        if (a, b) != (i, i + 1):
            raise ParameterError(f, pair, f"link {i} must join body {i} ({body_names[i]}) to body {i + 1} "
                                          f"({body_names[i + 1]}): the chain runs in the order of the bodies")


def train_from_mapping(d: dict) -> TrainFile:
    """A :class:`TrainFile` from a parsed parameter file (see the module docstring)."""
    reject_unknown("", d, {"train", "damping"})
    if "train" not in d or not isinstance(d["train"], dict):
        raise ParameterError("train", d.get("train"), "need a [train] table (the train FMUs are built from one)")
    t = d["train"]
    reject_unknown("train", t, {"J", "names", "body", "link", "name", "description"})
    defaults: dict = {}
    J, bnames, bkey, jkey = _bodies(t)
    links_raw = t.get("link", [])
    if not isinstance(links_raw, list) or not all(isinstance(x, dict) for x in links_raw):
        raise ParameterError("train.link", links_raw, "must be an array of tables [[train.link]]")
    links = []
    for i, lk in enumerate(links_raw):
        reject_unknown(f"train.link[{i}]", lk, _LINK_KEYS)
        for k in ("kind", "stiffness"):
            if k not in lk:
                raise ParameterError(f"train.link[{i}].{k}", None, "missing")
        if lk["kind"] == "mesh":
            for k in ("rb_in", "rb_out"):
                if k not in lk:
                    raise ParameterError(f"train.link[{i}].{k}", None, "missing: a mesh needs the base radii "
                                                                       "rb_in and rb_out [m]")
        if "damping" not in lk:
            defaults[f"train.link[{i}].damping"] = 0.0
        links.append(Link(lk["kind"], lk["stiffness"], lk.get("damping", 0.0), lk.get("rb_in"), lk.get("rb_out")))
    try:
        train = GearTrain(tuple(J), tuple(links))
    except ParameterError as e:
        raise _in_file(e, bkey, jkey) from None
    try:
        names = train_variable_names(train, {"bodies": bnames, "links": [lk.get("name") for lk in links_raw]})
    except ParameterError as e:
        raise _in_file(e, bkey, jkey) from None
    _check_topology(links_raw, names.bodies)
    if "damping" in d:
        dm = damping_from_mapping(d["damping"] if isinstance(d["damping"], dict) else _bad_damping(d), defaults)
        if dm.factor is not None:     # b = lambda c on every link: invariant under the reduction (eqs 6, 8)
            train = GearTrain(train.inertias, tuple(replace(lk, damping=dm.factor * lk.stiffness)
                                                    for lk in train.links))
    name = t.get("name")
    if name is not None and not isinstance(name, str):
        raise ParameterError("train.name", name, "must be a string")
    desc = t.get("description", "")
    if not isinstance(desc, str):
        raise ParameterError("train.description", desc, "must be a string")
    return TrainFile(train, names, name, desc, defaults)


def _bad_damping(d):
    raise ParameterError("damping", d["damping"], "must be a table")


def _in_file(e: ParameterError, bkey, jkey) -> ParameterError:
    """``e`` with its field named as in the file."""
    f = e.field
    if f.startswith("links"):
        f = "link" + f[len("links"):]
    elif f.startswith("J") and f[1:].isdigit():
        f = f"body[{f[1:]}].J" if bkey else f"J[{f[1:]}]"
    elif f.startswith("body[") and not bkey:
        f = "names[" + f[len("body["):].split("]")[0] + "]"
    elif f == "links":
        f = "link"
    return ParameterError(f"train.{f}", e.value, e.reason)


def read_train_file(path) -> TrainFile:
    """Read a train parameter file (:func:`torsionchain.files.load_toml`, then :func:`train_from_mapping`)."""
    return train_from_mapping(load_toml(Path(path)))
