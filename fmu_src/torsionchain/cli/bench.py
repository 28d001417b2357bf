"""``torsionchain bench``: benchmarks against peers and floors (:mod:`torsionchain.bench`).

Progress goes to stderr with ``--json`` (stdout holds only the JSON document), else to stdout.
``--check`` exits 1 when a measured target is missed; the targets are the document's own
``targets`` list (:func:`torsionchain.bench.targets`, :func:`torsionchain.bench.missed`): this
module keeps no list of its own.  ``--plot FILE`` writes the cost curves (PNG).
"""
from __future__ import annotations

import sys

from ._output import add_json_option, add_plot_option, check_output, print_json

__all__ = ["register", "run", "targets"]


def register(subparsers) -> None:
    sp = subparsers.add_parser("bench", help="benchmarks against peers and floors (ratios measured side by side)")
    add_json_option(sp, help="JSON output (keys in docs/cli.md)")
    add_plot_option(sp, help="write the cost curves (time vs samples and masses, FMU step vs masses) as PNG")
    sp.add_argument("--quick", action="store_true", help="1 s instead of the 8 s run")
    sp.add_argument("--check", action="store_true",
                    help="exit 1 when a target is missed (a part that cannot run is listed, not failed)")
    sp.set_defaults(func=run)


def _stderr(line: str) -> None:
    print(line, file=sys.stderr)


def _entries(doc: dict) -> list:
    from .. import bench  # noqa: PLC0415

    return doc.get("targets") or bench.targets(doc)


def targets(doc: dict) -> list:
    """``[(label, value, target, met)]`` of a :func:`torsionchain.bench.run` document: its
    ``targets`` list in words (``met`` True, False, or None where the part was not measured)."""
    return [(t["label"], t["value"], t["target"], t["met"]) for t in _entries(doc)]


def _format_targets(entries) -> str:
    lines = ["targets:"]
    for t in entries:
        v = "-" if t["value"] is None else f"{t['value']:.4g}"
        sp = f" spread {t['spread'][0]:.3g}..{t['spread'][1]:.3g}" if t.get("spread") else ""
        lines.append(f"  {t['label']:52s} {v:>10s}{sp} (target {t['sense']} {t['target']:g}): {t['status']}")
    return "\n".join(lines)


def run(args) -> int:
    from .. import bench  # noqa: PLC0415

    plot = getattr(args, "plot", None)
    check_output("--plot", plot)
    kw = {"plot": plot} if plot else {}
    doc = bench.run(quick=args.quick, log=_stderr if args.json else print, **kw)
    entries = _entries(doc)
    if args.json:
        print_json(doc)
    else:
        print(bench.format_report(doc))
        if args.check:
            print(_format_targets(entries))
    missed = set(bench.missed({**doc, "targets": entries}))
    labels = [t["label"] for t in entries if t["name"] in missed]
    if args.check and labels:
        _stderr(f"bench --check: {len(labels)} target(s) missed: {', '.join(labels)}")
        return 1
    return 0
