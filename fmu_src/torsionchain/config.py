"""Parameter and scenario files (TOML, SI units) and atomic result files.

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
``tT``, ``t_end``) and ``n1``.
"""
from __future__ import annotations

import os
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from .chain import Chain
from .params import (FOUR_MASS_DAMPING_KEYS, FOUR_MASS_KEYS, Damping, GearTrain, Link, Load, Motion,
                     ParameterError, Scenario, as_array, reject_unknown)
from .presets import preset_chain

__all__ = ["load_toml", "chain_from_mapping", "load_chain", "scenario_from_mapping", "load_scenario",
           "atomic_path", "atomic_write_text"]

def load_toml(path) -> dict:
    """Read a TOML file; malformed files raise :class:`ParameterError` naming the file."""
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ParameterError("file", str(p), "no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError("file", str(p), f"malformed TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError("file", str(p), f"cannot read: {exc}") from None


def _table(d, key) -> dict:
    v = d[key]
    if not isinstance(v, dict):
        raise ParameterError(key, v, "must be a table")
    return v


def damping_from_mapping(d: dict) -> Damping:
    reject_unknown("damping", d, {"model", "lambda", "psi", "nu"})
    return Damping(model=d.get("model", "viscous"), lam=d.get("lambda", 0.0), psi=d.get("psi", 0.0),
                   nu=d.get("nu", 0.0))


def _sub_error(prefix: str, e: ParameterError) -> ParameterError:
    """``e`` with its field named as in the file (``prefix.field``)."""
    return ParameterError(f"{prefix}.{e.field}", e.value, e.reason)


def _require(table: str, t: dict, keys) -> None:
    for k in keys:
        if k not in t:
            raise ParameterError(f"{table}.{k}", None, "missing")


def _gear_train_chain(t: dict) -> Chain:
    """``[gear_train]``: the four-mass aggregate; the dampings ``b..`` may be left out (0)."""
    reject_unknown("gear_train", t, set(FOUR_MASS_KEYS))
    _require("gear_train", t, [k for k in FOUR_MASS_KEYS if k not in FOUR_MASS_DAMPING_KEYS])
    try:
        return Chain.from_train(GearTrain.four_mass(**{k: t.get(k, 0.0) for k in FOUR_MASS_KEYS}))
    except ParameterError as e:
        raise _sub_error("gear_train", e) from None


def _reduced_chain(t: dict) -> Chain:
    """``[chain]``: ``J``, ``c`` (and ``b``) already reduced to the motor axis."""
    reject_unknown("chain", t, {"J", "c", "b"})
    _require("chain", t, ("J", "c"))
    try:
        return Chain.reduced(t["J"], t["c"], t.get("b"))
    except ParameterError as e:
        raise _sub_error("chain", e) from None


def _train_chain(t: dict) -> Chain:
    """``[train]``: ``J`` and an array of tables ``[[train.link]]`` (shafts and meshes)."""
    reject_unknown("train", t, {"J", "link"})
    _require("train", t, ("J",))
    links_raw = t.get("link", [])
    if not isinstance(links_raw, list):
        raise ParameterError("train.link", links_raw, "must be an array of tables [[train.link]]")
    links = []
    for i, lk in enumerate(links_raw):
        if not isinstance(lk, dict):
            raise ParameterError(f"train.link[{i}]", lk, "must be a table")
        reject_unknown(f"train.link[{i}]", lk, {"kind", "stiffness", "damping", "rb_in", "rb_out"})
        if "kind" not in lk or "stiffness" not in lk:
            raise ParameterError(f"train.link[{i}]", lk, "needs 'kind' and 'stiffness'")
        links.append(Link(lk["kind"], lk["stiffness"], lk.get("damping", 0.0), lk.get("rb_in"),
                          lk.get("rb_out")))
    J = as_array("train.J", t["J"])
    try:
        return Chain.from_train(GearTrain(tuple(J), tuple(links)))
    except ParameterError as e:
        # GearTrain names its links "links[i]"; the file calls them [[train.link]]
        field = "link" + e.field[len("links"):] if e.field.startswith("links") else e.field
        raise ParameterError(f"train.{field}", e.value, e.reason) from None


_CHAIN_TABLES = {"gear_train": _gear_train_chain, "chain": _reduced_chain, "train": _train_chain}


def chain_from_mapping(d: dict) -> Chain:
    """Build a reduced :class:`Chain` from a parsed parameter file (see module docstring)."""
    reject_unknown("", d, {*_CHAIN_TABLES, "damping"})
    kinds = [k for k in _CHAIN_TABLES if k in d]
    if len(kinds) != 1:
        raise ParameterError("tables", kinds, "need exactly one of [gear_train], [chain], [train]")
    chain = _CHAIN_TABLES[kinds[0]](_table(d, kinds[0]))
    if "damping" in d:
        chain = chain.with_damping(damping_from_mapping(_table(d, "damping")))
    return chain


def load_chain(path=None, preset: str = "paper") -> Chain:
    """The chain of a parameter file, or of a preset when ``path`` is None."""
    if path is None:
        return preset_chain(preset)
    return chain_from_mapping(load_toml(path))


def scenario_from_mapping(d: dict) -> Scenario:
    reject_unknown("", d, {"damping", "load", "motion", "n1"})
    base = Scenario()
    damping = damping_from_mapping(_table(d, "damping")) if "damping" in d else base.damping
    load = base.load
    if "load" in d:
        t = _table(d, "load")
        reject_unknown("load", t, {"M30", "M31", "nu"})
        load = Load(**{**base.load.__dict__, **t})
    motion = base.motion
    if "motion" in d:
        t = _table(d, "motion")
        reject_unknown("motion", t, {"eps0", "tp", "tT", "t_end"})
        merged = {**base.motion.__dict__, **t}
        if "tp" in t and "tT" not in t:
            merged["tT"] = 2.0 * merged["tp"]
        if "t_end" not in t:
            merged["t_end"] = max(merged["t_end"], merged["tT"] + 2.0)
        motion = Motion(**merged)
    return Scenario(damping=damping, load=load, motion=motion, n1=d.get("n1", base.n1))


def load_scenario(path=None) -> Scenario:
    return Scenario() if path is None else scenario_from_mapping(load_toml(path))


@contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; rename it onto ``path`` only if the block succeeds."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix or ".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path, text: str) -> None:
    with atomic_path(path) as tmp:
        Path(tmp).write_text(text)
