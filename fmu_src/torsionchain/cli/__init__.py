"""Command-line interface: ``torsionchain COMMAND``.

Bad input (parameter files, values, options) prints ``error: <field> = <value>: <reason>`` on
stderr and exits with code 2, without a traceback (usage errors too: :class:`Parser`).  Set
``TORSIONCHAIN_DEBUG=1`` to see tracebacks of unexpected errors (exit code 1).  ``--json``
output uses SI units; its keys are documented in docs/cli.md.  Work longer than a few seconds
shows progress on stderr.

One module per command, each with ``register(subparsers)`` and ``run(args) -> int``; the
output and error helpers all of them use are in :mod:`._output`.  argparse lives only in this
package: the library below never imports it.
"""
from __future__ import annotations

import os
import sys

from .. import __version__
from ..params import ParameterError
from . import bench, build, cosim, design, errors, fmu_env, modal, paper, sweep, validate
from ._output import EXIT_BAD_INPUT, CLIError, Parser, error_line, jsonable, print_json

__all__ = ["main", "build_parser", "CLIError", "EXIT_BAD_INPUT", "Parser", "jsonable", "print_json", "COMMANDS"]

#: the command modules, in the order ``torsionchain --help`` lists them
COMMANDS = (modal, errors, paper, build, fmu_env, validate, bench, sweep, design, cosim)


def build_parser() -> Parser:
    """The ``torsionchain`` parser with every command of :data:`COMMANDS`."""
    p = Parser(prog="torsionchain", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"torsionchain {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.register(sub)
    for choice in sub._choices_actions:           # `torsionchain X --help` opens with X's one line
        parser = sub.choices[choice.dest]
        parser.description = parser.description or choice.help
    return p


def _debug() -> bool:
    return bool(os.environ.get("TORSIONCHAIN_DEBUG"))


def main(argv=None) -> int:
    """Run ``torsionchain`` with ``argv`` (default ``sys.argv[1:]``); returns the exit code.

    0 success; 1 a failed check (``validate``) or an internal error; 2 bad input; 130 interrupted.
    """
    args = build_parser().parse_args(argv)
    try:
        rc = args.func(args)
        sys.stdout.flush()
    except BrokenPipeError:  # e.g. `torsionchain paper --json | head`: the reader left, not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except (ParameterError, CLIError) as exc:
        print(f"error: {error_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (ValueError, OSError) as exc:
        if _debug():
            raise
        print(f"error: {error_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - the CLI never shows a traceback unless asked
        if _debug():
            raise
        print(f"internal error: {type(exc).__name__}: {error_line(exc)} (set TORSIONCHAIN_DEBUG=1 for a traceback)",
              file=sys.stderr)
        return 1
    return rc
