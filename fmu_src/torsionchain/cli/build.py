"""``torsionchain build``: build the FMUs (gear trains and motors) and print their paths."""
from __future__ import annotations

__all__ = ["register", "run"]


def register(subparsers) -> None:
    sp = subparsers.add_parser("build", help="build the FMUs (gear train and motors) into build/")
    sp.add_argument("--out", default="build")
    sp.set_defaults(func=run)


def run(args) -> int:
    from ..fmu.build import build_all_with_motors  # noqa: PLC0415

    for p in build_all_with_motors(args.out):
        print(p)
    return 0
