"""Reading and writing files safely: bounded TOML, one-line values, atomic result files.

* :func:`load_toml` reads a TOML file only after bounding it (:data:`MAX_TOML_BYTES`, nesting
  :data:`MAX_TOML_DEPTH`, checked by a linear scan before ``tomllib`` sees it: its memory grows
  with the square of a dotted key's depth and it recurses per nested array); a UTF-8 BOM is
  accepted.  Errors are one :class:`~torsionchain.params.ParameterError` naming the file.
* :func:`short_repr` cuts a value for an error message (:data:`MAX_VALUE_CHARS`).
* :func:`atomic_path` / :func:`atomic_write_bytes` / :func:`atomic_write_text` write a result
  file atomically with the usual mode (0666 less the umask; an existing file keeps its mode),
  through a symlink to its target, and directly into a device or FIFO.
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
