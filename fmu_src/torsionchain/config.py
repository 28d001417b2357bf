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

A key with a default may be left out (link dampings 0, the whole scenario: the paper's load
case); the value used is reported (:func:`read_chain`, :func:`read_scenario`) and the command
line prints it.  Inertias, stiffnesses and radii have no default and are required.  Files are
bounded before parsing (:data:`MAX_TOML_BYTES`, :data:`MAX_TOML_DEPTH`), chains to
:data:`MAX_BODIES` bodies.  Result files are written through :func:`atomic_path`.
"""
from __future__ import annotations

import os
import secrets
import stat
import sys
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

__all__ = ["load_toml", "chain_from_mapping", "load_chain", "read_chain", "scenario_from_mapping",
           "load_scenario", "read_scenario", "atomic_path", "atomic_write_text", "atomic_write_bytes",
           "toml_depth", "short_repr", "MAX_TOML_BYTES", "MAX_TOML_DEPTH", "MAX_BODIES"]

#: the largest parameter or scenario file read (bytes); real ones are below 2 kB
MAX_TOML_BYTES = 1_000_000
#: the deepest nesting of keys, tables and arrays accepted (real files: 3); tomllib's memory grows
#: with the square of a dotted key's depth and it recurses per nested array
MAX_TOML_DEPTH = 32
#: the most bodies (inertias) a chain may have
MAX_BODIES = 1000
#: longest value repr quoted in an error message
MAX_VALUE_CHARS = 80

_BOM = b"\xef\xbb\xbf"


def short_repr(value, limit: int = MAX_VALUE_CHARS) -> str:
    """``repr(value)`` cut to ``limit`` characters plus ``…`` (a long value in a message is noise)."""
    if isinstance(value, (str, bytes)) and len(value) > 4 * limit:
        value = value[:4 * limit]          # never repr a huge string whole
    r = repr(value)
    return r if len(r) <= limit else r[:limit] + "…"


def _skip_string(text: str, i: int) -> int:
    """Index just past the TOML string starting at ``text[i]`` (basic, literal, multi-line)."""
    q = text[i]
    if text.startswith(q * 3, i):
        end = i + 3
        while True:
            j = text.find(q * 3, end)
            if j < 0:
                return len(text)
            if q == '"' and _escaped(text, j):
                end = j + 1
                continue
            while text.startswith(q, j + 3):   # up to two quotes may close the content
                j += 1
            return j + 3
    j = i + 1
    while j < len(text):
        ch = text[j]
        if q == '"' and ch == "\\":
            j += 2
            continue
        if ch == q or ch == "\n":
            return j + 1
        j += 1
    return j


def _escaped(text: str, j: int) -> bool:
    n = 0
    while j - 1 - n >= 0 and text[j - 1 - n] == "\\":
        n += 1
    return n % 2 == 1


def toml_depth(text: str) -> int:
    """The deepest nesting in a TOML text: table-header parts + dotted-key parts + open arrays and
    inline tables, found by a linear scan (strings and comments skipped) *before* parsing.

    Over-estimates rather than under-estimates on malformed text (the parser then reports it).
    """
    depth = 0
    header = top = 0          # parts of the current [table] header and of the top-level key
    stack: list = []          # open containers in a value: "[" or "{"
    entry: list = []          # key parts of the current entry of each open inline table
    in_key, dots = True, 0
    i, n = 0, len(text)
    while i < n:
        ch = text[i]
        if ch in "\"'":
            i = _skip_string(text, i)
            continue
        if ch == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        if ch == "\n" and not stack:
            in_key, dots, top = True, 0, 0
        elif in_key:
            if ch == ".":
                dots += 1
            elif ch == "[" and not stack:          # a [table] or [[array]] header
                dots = 0
                j = i + 1
                while j < n and text[j] not in "]\n":
                    if text[j] in "\"'":
                        j = _skip_string(text, j)
                        continue
                    dots += text[j] == "."
                    j += 1
                header, top, dots = dots + 1, 0, 0
                i = j
            elif ch == "=":
                if stack:
                    entry[-1] = dots + 1
                else:
                    top = dots + 1
                in_key = False
            elif ch == "}" and stack and stack[-1] == "{":   # an empty inline table
                stack.pop()
                entry.pop()
                in_key = False
        elif ch in "[{":
            stack.append(ch)
            if ch == "{":
                entry.append(0)
                in_key, dots = True, 0
        elif ch in "]}" and stack:
            if stack.pop() == "{":
                entry.pop()
        elif ch == "," and stack and stack[-1] == "{":
            in_key, dots = True, 0
        depth = max(depth, header + top + len(stack) + sum(entry) + (dots if in_key else 0))
        i += 1
    return depth


def load_toml(path) -> dict:
    """Read a TOML file (UTF-8, an optional BOM); bad files raise :class:`ParameterError` naming it.

    Before parsing, the file's size (:data:`MAX_TOML_BYTES`) and nesting depth
    (:data:`MAX_TOML_DEPTH`, :func:`toml_depth`) are bounded, so that no file can make the
    parser use unbounded memory or recursion.
    """
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            data = fh.read(MAX_TOML_BYTES + 1)
    except FileNotFoundError:
        raise ParameterError("file", str(p), "no such file") from None
    except OSError as exc:
        raise ParameterError("file", str(p), f"cannot read: {exc.strerror or exc}") from None
    if len(data) > MAX_TOML_BYTES:
        raise ParameterError("file", str(p), f"larger than {MAX_TOML_BYTES} bytes: not a parameter file")
    if data.startswith(_BOM):
        data = data[len(_BOM):]
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError("file", str(p), f"cannot read: not UTF-8 ({exc.reason} at byte {exc.start})") from None
    depth = toml_depth(text)
    if depth > MAX_TOML_DEPTH:
        raise ParameterError("file", str(p), f"nested {depth} deep (tables, dotted keys, arrays); "
                                             f"at most {MAX_TOML_DEPTH}")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError("file", str(p), f"malformed TOML: {str(exc)[:200]}") from None
    except RecursionError:  # pragma: no cover - the depth bound comes first
        raise ParameterError("file", str(p), "nested too deep") from None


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


#: keys of a [train] file that name the bodies and links (issue 16); the reduced chain does not use them,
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


def chain_from_mapping(d: dict, defaults: dict | None = None) -> Chain:
    """Build a reduced :class:`Chain` from a parsed parameter file (see module docstring).

    ``defaults``, when given, receives each value taken from a default (field → value).
    """
    defaults = {} if defaults is None else defaults
    reject_unknown("", d, {*_CHAIN_TABLES, "damping"})
    kinds = [k for k in _CHAIN_TABLES if k in d]
    if len(kinds) != 1:
        raise ParameterError("tables", kinds, "need exactly one of [gear_train], [chain], [train]")
    chain = _CHAIN_TABLES[kinds[0]](_table(d, kinds[0]), defaults)
    if "damping" in d:
        chain = chain.with_damping(damping_from_mapping(_table(d, "damping"), defaults))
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
    reject_unknown("", d, {"damping", "load", "motion", "n1"})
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
def _umask() -> int:
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    old = os.umask(0o022)   # no /proc: read it by setting it (restored at once)
    os.umask(old)
    return old


def _new_temp(dest: Path, mode: int | None) -> Path:
    """A new empty file ``.<name>.<random><suffix>`` beside ``dest``: ``mode`` (an existing
    target's), else 0666 less the umask, as any newly created file."""
    for _ in range(100):
        tmp = dest.parent / f".{dest.name}.{secrets.token_hex(4)}{dest.suffix or '.tmp'}"
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        try:
            os.fchmod(fd, (0o666 & ~_umask()) if mode is None else mode)
        finally:
            os.close(fd)
        return tmp
    raise FileExistsError(f"no free temporary name beside {dest}")  # pragma: no cover


@contextmanager
def atomic_path(path, field: str = "path"):
    """Yield the path to write ``path``'s new content to; the one way result files are written.

    * A regular file (or a new one): a temporary file beside it, renamed onto it when the block
      succeeds (an interrupted run leaves the old file or none, never half a file).  The new
      file keeps the old one's mode, else gets 0666 less the umask.
    * A symbolic link is written *through*: its final target gets the content, the link stays.
    * A device node or FIFO (``/dev/null``, a pipe): written directly, never replaced.

    Errors raise :class:`~torsionchain.params.ParameterError` naming ``field`` and ``path``.
    """
    try:
        st = os.stat(path)                     # through links
    except FileNotFoundError:
        st = None                              # new, or a dangling link: its target is created
    except OSError as exc:
        raise ParameterError(field, str(path), f"cannot write: {exc.strerror or exc}") from None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise ParameterError(field, str(path), "is a directory, not a file")
    if st is not None and not stat.S_ISREG(st.st_mode):   # /dev/null, /dev/stdout, a FIFO
        try:
            yield Path(path)
        except OSError as exc:
            raise ParameterError(field, str(path), f"cannot write: {exc.strerror or exc}") from None
        return
    dest = Path(os.path.realpath(path))
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmp = _new_temp(dest, None if st is None else stat.S_IMODE(st.st_mode))
    except OSError as exc:
        raise ParameterError(field, str(path), f"cannot write into {str(dest.parent)!r}: "
                                               f"{exc.strerror or exc}") from None
    try:
        yield tmp
        os.replace(tmp, dest)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        if isinstance(exc, OSError):
            raise ParameterError(field, str(path), f"cannot write: {exc.strerror or exc}") from None
        raise


def atomic_write_bytes(path, data: bytes, field: str = "path") -> Path:
    """Write ``data`` to ``path`` through :func:`atomic_path`; returns ``Path(path)``."""
    with atomic_path(path, field) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
    return Path(path)


def atomic_write_text(path, text: str, field: str = "path", encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` through :func:`atomic_path`; returns ``Path(path)``."""
    return atomic_write_bytes(path, text.encode(encoding), field)
