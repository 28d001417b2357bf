"""``torsionchain paper``: the paper's worked example beside the values recomputed from first principles."""
from __future__ import annotations

from ._output import add_json_option, add_plot_option, check_output, print_json

__all__ = ["register", "run"]


def register(subparsers) -> None:
    sp = subparsers.add_parser("paper", help="reproduce the paper's worked example")
    add_json_option(sp, help="the rows as JSON (SI units)")
    add_plot_option(sp, help="write Fig. 4 as PNG")
    sp.set_defaults(func=run)


def run(args) -> int:
    from ..paper import format_table, plot_fig4, reproduce  # noqa: PLC0415

    check_output("--plot", args.plot)
    ex = reproduce()
    if args.plot:
        plot_fig4(ex, args.plot)
    if args.json:
        print_json(ex.as_dicts())
        return 0
    print(format_table(ex.rows))
    n_bad = sum(r.status == "inconsistent" for r in ex.rows)
    print(f"\n{len(ex.rows)} rows, {n_bad} printed values inconsistent with first principles")
    return 0
