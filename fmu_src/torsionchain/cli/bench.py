"""``torsionchain bench``: benchmarks against peers and floors (:mod:`torsionchain.bench`).

Progress goes to stderr with ``--json`` (stdout holds only the JSON document), else to stdout.
``--check`` exits 1 when a measured target is missed (:func:`targets` lists them).
"""
from __future__ import annotations

import sys

from ._output import add_json_option, print_json

__all__ = ["register", "run", "targets"]


def register(subparsers) -> None:
    sp = subparsers.add_parser("bench", help="benchmarks against peers and floors (ratios measured side by side)")
    add_json_option(sp, help="JSON output (keys in docs/cli.md)")
    sp.add_argument("--quick", action="store_true", help="1 s instead of the 8 s run")
    sp.add_argument("--check", action="store_true",
                    help="exit 1 when a target is missed (a part that cannot run is listed, not failed)")
    sp.set_defaults(func=run)


def _stderr(line: str) -> None:
    print(line, file=sys.stderr)


#: (name, part, value key, target key, at least?) of every target in the ``bench`` document
_TARGETS = (
    ("speed-up vs the fastest peer", "peers", "speedup_vs_fastest_peer", "speedup_target", True),
    ("ratio to the numpy fill floor", "peers", "ratio_to_floor", "floor_target", False),
    ("memory over output array", "memory", "ratio", "target_ratio", False),
    ("closed-form points/s (one worker)", "sweep", "closed_form_points_per_s_one_worker",
     "closed_form_target_per_s", True),
    ("FMU sweep speed-up on 2 workers", "sweep", "fmu_speedup_2_workers", "fmu_speedup_target", True),
    ("FMU step via fmpy over floor", "fmu_step.fmpy", "ratio", "target_ratio", False),
    ("FMU step via libcosim over floor", "fmu_step.libcosim", "ratio", "target_ratio", False),
)


def _part(doc: dict, dotted: str):
    d = doc
    for k in dotted.split("."):
        d = d.get(k) if isinstance(d, dict) else None
    return d if isinstance(d, dict) else {}


def targets(doc: dict) -> list:
    """``[(name, value, target, met)]`` of a :func:`torsionchain.bench.run` document.

    ``met`` is True or False, or None when the part could not be measured (its ``error``, or
    no value: e.g. no peer reached the accuracy).  Values compare as ``value >= target`` for a
    speed and ``value <= target`` for a ratio to a floor.
    """
    out = []
    for name, part, key, tkey, at_least in _TARGETS:
        d = _part(doc, part)
        value, target = d.get(key), d.get(tkey)
        if value is None or target is None:
            out.append((name, value, target, None))
        else:
            out.append((name, float(value), float(target), bool(value >= target if at_least else value <= target)))
    return out


def _format_targets(rows) -> str:
    lines = ["targets:"]
    for name, value, target, met in rows:
        flag = {True: "met", False: "MISSED", None: "not measured"}[met]
        v = "-" if value is None else f"{value:.4g}"
        t = "-" if target is None else f"{target:g}"
        lines.append(f"  {name:36s} {v:>10s} (target {t}): {flag}")
    return "\n".join(lines)


def run(args) -> int:
    from .. import bench  # noqa: PLC0415

    doc = bench.run(quick=args.quick, log=_stderr if args.json else print)
    rows = targets(doc)
    if args.json:
        print_json(doc)
    else:
        print(bench.format_report(doc))
        if args.check:
            print(_format_targets(rows))
    missed = [r[0] for r in rows if r[3] is False]
    if args.check and missed:
        _stderr(f"bench --check: {len(missed)} target(s) missed: {', '.join(missed)}")
        return 1
    return 0
