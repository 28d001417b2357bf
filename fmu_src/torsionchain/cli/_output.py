"""The one output and error helper of the command line: errors, JSON, text columns, shared options.

Every command prints through these helpers, so that ``--json`` means the same everywhere
(SI units, numpy values as plain JSON, non-finite numbers as ``null``) and bad input is one
line ``error: <field> = <value>: <reason>`` with exit code :data:`EXIT_BAD_INPUT`.
"""
from __future__ import annotations

import json

import numpy as np

__all__ = ["EXIT_BAD_INPUT", "CLIError", "jsonable", "print_json", "numbers", "add_chain_options",
           "add_json_option", "add_plot_option", "chain_from_args"]

#: exit code of bad input (parameter files, values, options), as argparse's own
EXIT_BAD_INPUT = 2


class CLIError(Exception):
    """A user-facing error: printed without traceback, exit code 2."""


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


def chain_from_args(args):
    """The :class:`~torsionchain.chain.Chain` of ``--params`` (or of ``--preset``)."""
    from ..config import load_chain  # noqa: PLC0415

    return load_chain(args.params, preset=args.preset)
