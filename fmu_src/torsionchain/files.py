"""Reading and writing files safely: bounded TOML, one-line values, atomic result files.

* :func:`load_toml` reads a TOML file only after bounding it (:data:`MAX_TOML_BYTES`, nesting
  :data:`MAX_TOML_DEPTH`, checked by a linear scan before ``tomllib`` sees it, which stops as
  soon as the bound is passed: ``tomllib``'s memory grows with the square of a dotted key's
  depth and it recurses per nested array); a UTF-8 BOM is accepted.  Errors are one :class:`~torsionchain.params.ParameterError` naming the file.
* :func:`short_repr` cuts a value for an error message (:data:`MAX_VALUE_CHARS`).
* :func:`atomic_path` / :func:`atomic_write_bytes` / :func:`atomic_write_text` write a result
  file atomically with the usual mode (0666 less the umask; an existing file keeps its mode),
  through a symlink to its target, and directly into a device or FIFO.
"""
from __future__ import annotations

import os
import re
import secrets
import stat
import sys
from contextlib import contextmanager
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from .params import ParameterError

__all__ = ["load_toml", "toml_depth", "short_repr", "atomic_path", "atomic_write_text", "atomic_write_bytes",
           "MAX_TOML_BYTES", "MAX_TOML_DEPTH", "MAX_VALUE_CHARS"]

#: the largest parameter or scenario file read (bytes); real ones are below 2 kB
MAX_TOML_BYTES = 1_000_000
#: the deepest nesting of keys, tables and arrays accepted (real files: 3); tomllib's memory grows
#: with the square of a dotted key's depth and it recurses per nested array
MAX_TOML_DEPTH = 32
#: longest value repr quoted in an error message
MAX_VALUE_CHARS = 80

_BOM = b"\xef\xbb\xbf"


def short_repr(value, limit: int = MAX_VALUE_CHARS) -> str:
    """``repr(value)`` cut to ``limit`` characters with ``…`` in the middle: a long value in a message
    is noise, but its end names the file of a long path."""
    if isinstance(value, (str, bytes)) and len(value) > 4 * limit:
        value = value[:2 * limit] + value[-2 * limit:]    # never repr a huge string whole
    r = repr(value)
    if len(r) <= limit:
        return r
    tail = limit // 2
    return r[:limit - tail] + "…" + r[-tail:]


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


_ESCAPE = re.compile(r"\\(u[0-9A-Fa-f]{4}|U[0-9A-Fa-f]{8}|.)", re.S)
_SIMPLE_ESCAPES = {"b": "\b", "t": "\t", "n": "\n", "f": "\f", "r": "\r", '"': '"', "\\": "\\"}


def _key_part(raw: str) -> str:
    """One part of a dotted key as the parser names it: bare, 'literal' or "basic" (escapes decoded)."""
    raw = raw.strip(" \t")
    if len(raw) >= 2 and raw[0] == raw[-1] == "'":
        return raw[1:-1]
    if len(raw) >= 2 and raw[0] == raw[-1] == '"':
        def decode(m):
            e = m.group(1)
            if e[0] in "uU" and len(e) > 1:
                try:
                    return chr(int(e[1:], 16))
                except ValueError:      # beyond U+10FFFF: the parser refuses it
                    return m.group(0)
            return _SIMPLE_ESCAPES.get(e, m.group(0))
        return _ESCAPE.sub(decode, raw[1:-1])
    return raw


def _header(text: str, i: int, tables: dict, limit: int):
    """Read the ``[table]`` or ``[[array of tables]]`` header at ``text[i]``.

    Returns ``(level, end)``: the nesting level of the header's table (the document is 1; every
    part adds a table, and an array of tables adds its array too, for a part that an earlier
    ``[[...]]`` header made one) and the index of its closing ``]`` (or of the line's end).
    ``tables`` is the trie of header parts seen so far (part -> [is array of tables, children]).
    """
    n = len(text)
    aot = text.startswith("[[", i)
    j = i + 2 if aot else i + 1
    parts, start = [], j
    while j < n and text[j] not in "]\n":
        if text[j] in "\"'":
            j = _skip_string(text, j)
            continue
        if text[j] == ".":
            parts.append(text[start:j])
            start = j + 1
            if len(parts) > limit:      # deeper than the limit already: the rest is not needed
                break
        j += 1
    else:
        parts.append(text[start:j])
    level, node = 1, tables
    for k, raw in enumerate(parts):
        entry = node.setdefault(_key_part(raw), [False, {}])
        if aot and k == len(parts) - 1:
            entry[0] = True
        level += 2 if entry[0] else 1   # an array of tables: its array and its last table
        node = entry[1]
    return level, j


def toml_depth(text: str, limit: int | None = None) -> int:
    """The deepest nesting in a TOML text, found by a linear scan (strings and comments skipped)
    *before* parsing.

    The level counted is that of the parsed document: the document table is 1, every table
    (header part, dotted-key part, inline table), array and array of tables adds one, so for a
    valid file the result is the depth of the nested dicts and lists that ``tomllib`` returns
    (a scalar adds nothing).  On malformed text it over-estimates rather than under-estimates
    (the parser then reports the error).

    Parameters
    ----------
    text : str
        The TOML text.
    limit : int, optional
        Stop as soon as the depth exceeds ``limit`` and return a value above it (the exact depth
        is not needed to refuse a file): a hostile file is refused after reading only as far as
        its nesting exceeds the bound.

    Returns
    -------
    int
        The depth; with ``limit``, any value above ``limit`` means "deeper than ``limit``".
    """
    bound = len(text) + 2 if limit is None else limit
    depth = base = 1          # the document; base: the level of the current [table]
    tables: dict = {}         # header parts seen (for arrays of tables)
    kinds: list = []          # open containers in a value: "[" or "{"
    levels: list = []         # their levels
    value_level = 0           # the level a container opened as the value of the last key has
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
        level = 0
        if ch == "\n" and not kinds:
            in_key, dots = True, 0
        elif in_key:
            if ch == ".":
                dots += 1
                level = (levels[-1] if kinds else base) + dots
            elif ch == "[" and not kinds:          # a [table] or [[array]] header
                base, i = _header(text, i, tables, bound)
                level = base
            elif ch == "=":
                value_level = (levels[-1] if kinds else base) + dots + 1
                in_key = False
            elif ch == "}" and kinds and kinds[-1] == "{":   # an empty inline table
                kinds.pop()
                levels.pop()
                in_key = False
        elif ch in "[{":
            level = levels[-1] + 1 if kinds and kinds[-1] == "[" else value_level
            kinds.append(ch)
            levels.append(level)
            if ch == "{":
                in_key, dots = True, 0
        elif ch in "]}" and kinds:
            kinds.pop()
            levels.pop()
        elif ch == "," and kinds and kinds[-1] == "{":
            in_key, dots = True, 0
        if level > depth:
            depth = level
            if depth > bound:
                return depth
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
    if toml_depth(text, limit=MAX_TOML_DEPTH) > MAX_TOML_DEPTH:
        raise ParameterError("file", str(p), f"nested more than {MAX_TOML_DEPTH} deep (tables, dotted keys, "
                                             f"arrays); at most {MAX_TOML_DEPTH}")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError("file", str(p), f"malformed TOML: {str(exc)[:200]}") from None
    except ValueError as exc:               # an integer beyond Python's int-conversion limit
        raise _value_error(text, p, exc) from None
    except RecursionError:  # pragma: no cover - the depth bound comes first
        raise ParameterError("file", str(p), "nested too deep") from None


_LONG_DIGITS = re.compile(r"(?<![\w.])[+-]?[0-9][0-9_]{%d,}" % 4300)
_HEADER = re.compile(r"^[ \t]*\[+[ \t]*([^\]\n]*?)[ \t]*\]", re.M)
_KEY = re.compile(r"[ \t]*([A-Za-z0-9_.\- \t\"']+?)[ \t]*=")


def _value_error(text: str, path: Path, exc: ValueError) -> ParameterError:
    """The :class:`ParameterError` of a value ``tomllib`` refused with a bare ``ValueError``:
    an integer of more than 4300 digits (``sys.get_int_max_str_digits``), named by its key
    (the table header above it and the key on its line) and its line."""
    m = _LONG_DIGITS.search(text)
    if m is None:                           # pragma: no cover - no other ValueError is known
        return ParameterError("file", str(path), f"cannot read a value: {str(exc)[:200]}")
    line = text.count("\n", 0, m.start()) + 1
    start = text.rfind("\n", 0, m.start()) + 1
    key = _KEY.match(text, start)
    headers = [h for h in _HEADER.finditer(text, 0, start)]
    parts = [headers[-1].group(1)] if headers else []
    parts += [key.group(1).strip()] if key else []
    digits = sum(ch.isdigit() for ch in m.group(0))
    limit = sys.get_int_max_str_digits() if hasattr(sys, "get_int_max_str_digits") else 4300
    return ParameterError(".".join(parts) or "file", m.group(0),
                          f"an integer of {digits} digits ({path}, line {line}); at most {limit} digits are read")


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
