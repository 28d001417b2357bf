"""``torsionchain fmu-env``: the environment a non-Python FMI host needs to load the FMUs."""
from __future__ import annotations

from ._output import add_json_option, print_json

__all__ = ["register", "run"]


def register(subparsers) -> None:
    sp = subparsers.add_parser("fmu-env", help="environment a non-Python FMI host needs for the FMUs")
    add_json_option(sp, help="the environment as JSON")
    sp.set_defaults(func=run)


def run(args) -> int:
    from ..fmu.env import fmu_env, format_exports  # noqa: PLC0415

    env = fmu_env()
    if args.json:
        print_json(env)
    else:
        print("# what a non-Python FMI host (C/C++ master, libcosim, Ecos proxy) needs for these FMUs:")
        print(format_exports(env), end="")
    return 0
