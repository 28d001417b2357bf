"""``torsionchain bench``: benchmarks against peers and floors (:mod:`torsionchain.bench`).

Progress goes to stderr with ``--json`` (stdout holds only the JSON document), else to stdout.
"""
from __future__ import annotations

import sys

from ._output import add_json_option, print_json

__all__ = ["register", "run"]


def register(subparsers) -> None:
    sp = subparsers.add_parser("bench", help="benchmarks against peers and floors (ratios measured side by side)")
    add_json_option(sp, help="JSON output (keys in the README)")
    sp.add_argument("--quick", action="store_true", help="1 s instead of the 8 s run")
    sp.set_defaults(func=run)


def _stderr(line: str) -> None:
    print(line, file=sys.stderr)


def run(args) -> int:
    from .. import bench  # noqa: PLC0415

    doc = bench.run(quick=args.quick, log=_stderr if args.json else print)
    if args.json:
        print_json(doc)
    else:
        print(bench.format_report(doc))
    return 0
