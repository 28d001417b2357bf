"""The one output and error helper of the command line: errors, JSON, text columns, shared options.

Every command prints through these helpers, so that ``--json`` means the same everywhere
(SI units, numpy values as plain JSON, non-finite numbers as ``null``) and bad input is one
line ``error: <field> = <value>: <reason>`` with exit code :data:`EXIT_BAD_INPUT`.
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import numpy as np

from ..errors import TorsionchainError

__all__ = ["EXIT_BAD_INPUT", "CLIError", "Parser", "error_line", "jsonable", "print_json", "numbers",
           "progress", "check_output", "add_chain_options", "add_json_option", "add_plot_option",
           "chain_from_args", "print_defaults"]

#: exit code of bad input (parameter files, values, options), as argparse's own
EXIT_BAD_INPUT = 2


class CLIError(TorsionchainError):
    """A user-facing error: printed without traceback, exit code 2."""


#: the longest error line printed (a message never floods the terminal)
MAX_LINE = 400


def error_line(exc) -> str:
    """The one line ``<field> = <value>: <reason>`` of an error, long values cut (``…``)."""
    from ..files import short_repr  # noqa: PLC0415
    from ..params import ParameterError  # noqa: PLC0415

    if isinstance(exc, ParameterError):
        text = f"{exc.field} = {short_repr(exc.value)}: {exc.reason}"
    else:
        text = str(exc)
    text = " ".join(text.split())                   # one line
    return text if len(text) <= MAX_LINE else text[:MAX_LINE] + "…"


# ------------------------------------------------------------------------ argparse, one line
_ARGPARSE_MESSAGES = (
    (re.compile(r"argument (?P<f>[^:]+): invalid choice: '?(?P<v>.*?)'? \(choose from (?P<c>.*)\)$"),
     lambda m: (m["v"], f"must be one of {m['c']}")),
    (re.compile(r"argument (?P<f>[^:]+): invalid (?P<t>\w+) value: '?(?P<v>.*?)'?$"),
     lambda m: (m["v"], {"int": "must be an integer", "float": "must be a number"}.get(m["t"], f"must be {m['t']}"))),
    (re.compile(r"argument (?P<f>[^:]+): expected (?P<n>.*) arguments?$"),
     lambda m: (None, "needs a value" if m["n"] == "one" else f"needs {m['n']} values")),
    (re.compile(r"the following arguments are required: (?P<f>.*)$"), lambda m: (None, "required")),
    (re.compile(r"argument (?P<f>[^:]+): (?P<r>.*)$"), lambda m: (None, m["r"])),
    (re.compile(r"unrecognized arguments: (?P<v>.*)$"), lambda m: (m["v"], "unrecognized argument(s)")),
)


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Help with each option's default, except where there is none to say (None, a flag's False)."""

    def _get_help_string(self, action):
        if action.default is None or action.default is False:
            return action.help
        return super()._get_help_string(action)


class Parser(argparse.ArgumentParser):
    """The command line's parser: a usage error is the project's one line
    ``error: <field> = <value>: <reason>`` (exit 2); help shows each option's default.

    Sub-command parsers are of this class too (``add_subparsers`` uses the parent's class).
    Arguments such as ``-1e-3`` or ``-1,2`` are values, not options (then refused by name).
    """

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-\.?\d")

    def error(self, message):  # noqa: D102 - argparse's hook
        field, value, reason = "arguments", None, message
        for pattern, parts in _ARGPARSE_MESSAGES:
            m = pattern.match(message)
            if m:
                value, reason = parts(m)
                field = m.groupdict().get("f") or field
                break
        from ..files import short_repr  # noqa: PLC0415

        field = field.split("/")[0].strip()
        if isinstance(value, str) and reason == "must be an integer" and value.lstrip("+-").isdigit() \
                and hasattr(sys, "get_int_max_str_digits") and len(value.lstrip("+-")) > sys.get_int_max_str_digits():
            reason = f"an integer of {len(value.lstrip('+-'))} digits; at most {sys.get_int_max_str_digits()} are read"
        shown = "None" if value is None else short_repr(value)
        print(f"error: {field} = {shown}: {reason} (see: {self.prog} --help)", file=sys.stderr)
        self.exit(2)


def progress(line: str) -> None:
    """A progress line on stderr (stdout stays for results and JSON)."""
    print(line, file=sys.stderr, flush=True)


def jsonable(x):
    """``x`` with numpy arrays and scalars as plain Python values; NaN and inf become ``None``."""
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if np.isfinite(v) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def print_json(obj) -> None:
    """Print ``obj`` as indented JSON (through :func:`jsonable`)."""
    print(json.dumps(jsonable(obj), indent=2))


def numbers(values, fmt: str, sep: str = "  ") -> str:
    """``values`` formatted with ``fmt`` (a format spec such as ``" .4e"``) and joined by ``sep``."""
    return sep.join(format(float(v), fmt) for v in values)


def check_output(flag: str, path) -> Path | None:
    """Refuse an output path that cannot be written, *before* the work: a directory, or a file
    where its folder should be.  ``None`` passes through (the option not given)."""
    from ..params import ParameterError  # noqa: PLC0415

    if path is None:
        return None
    p = Path(path)
    if p.is_dir():
        raise ParameterError(flag, str(path), "is a directory; give a file name")
    for parent in p.resolve().parents:
        if parent.exists():
            if not parent.is_dir():
                raise ParameterError(flag, str(path), f"{str(parent)!r} is not a directory")
            break
    return p


# ------------------------------------------------------------------------ shared options
def add_chain_options(sp) -> None:
    """``--params FILE`` and ``--preset NAME``: the chain a command works on."""
    sp.add_argument("--params", metavar="FILE", help="parameter file (TOML, SI units)")
    sp.add_argument("--preset", default="paper", help="preset when --params is not given "
                                                      "(paper, paper-physical)")


def add_json_option(sp, help: str = "JSON output (SI units)") -> None:  # noqa: A002 - argparse's name
    sp.add_argument("--json", action="store_true", help=help)


def add_plot_option(sp, help: str = "write a PNG plot") -> None:  # noqa: A002
    sp.add_argument("--plot", metavar="FILE", help=help)


def print_defaults(what: str, defaults: dict) -> None:
    """One stderr line naming the values a file left to their defaults (nothing when none)."""
    if defaults:
        progress(f"{what}: defaults used: " + ", ".join(f"{k} = {v!r}" for k, v in defaults.items()))


def chain_from_args(args):
    """The :class:`~torsionchain.chain.Chain` of ``--params`` (or of ``--preset``); the values
    the parameter file left to their defaults are printed on stderr."""
    from ..config import read_chain  # noqa: PLC0415

    chain, defaults = read_chain(args.params, preset=args.preset)
    print_defaults(f"--params {args.params}", defaults)
    return chain
