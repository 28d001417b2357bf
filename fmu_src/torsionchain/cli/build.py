"""``torsionchain build``: build the FMUs (gear trains and motors) and print their paths.

The four pythonfmu FMUs go to ``--out``; their native (C) builds to ``--out/native`` when a C
compiler is found (``--no-native`` skips them; with no compiler one line says so and the
command still exits 0).  With ``--params`` the train's two FMUs are built instead (and their native
builds into ``--out/native``, with the same switch and note)."""
from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["register", "run"]


def register(subparsers) -> None:
    sp = subparsers.add_parser("build", help="build the FMUs (gear trains and motors) into a folder")
    sp.add_argument("--out", default="build", metavar="DIR", help="folder the FMUs are written to")
    sp.add_argument("--params", default=None, metavar="FILE",
                    help="a [train] parameter file: build <Name>_Torque.fmu and <Name>_FixedEnd.fmu of that "
                         "train instead of the four-mass and motor FMUs")
    sp.add_argument("--name", default=None, metavar="NAME",
                    help="base name of the train FMUs (default: train.name in the file, else the file's stem)")
    sp.add_argument("--no-native", action="store_true",
                    help="do not build the native (C) FMUs into OUT/native")
    sp.set_defaults(func=run)


def _check_folder(flag: str, value: str) -> Path:
    """``value`` as a folder that can be created: not a file, nor under one."""
    from ..params import ParameterError  # noqa: PLC0415

    p = Path(value)
    for q in (p, *p.resolve().parents):
        if q.exists():
            if not q.is_dir():
                what = "is a file" if q == p else f"lies under the file {str(q)!r}"
                raise ParameterError(flag, value, f"{what}; give a folder")
            break
    return p


def run(args) -> int:
    from ..fmu.build import build_all_with_motors  # noqa: PLC0415
    from ..params import ParameterError  # noqa: PLC0415

    out = _check_folder("--out", args.out)
    if args.params is None and args.name is not None:
        raise ParameterError("--name", args.name, "names the FMUs of a train: give --params FILE too")
    try:
        if args.params is None:
            paths = build_all_with_motors(out)
        else:
            from ..fmu.train_build import build_train_fmus  # noqa: PLC0415

            paths = build_train_fmus(args.params, args.name, out)
        if not args.no_native:
            from ..native import build_native_for_cli, build_native_train_for_cli  # noqa: PLC0415

            if args.params is None:
                native, note = build_native_for_cli(out / "native")
            else:
                native, note = build_native_train_for_cli(args.params, args.name, out / "native")
            paths = list(paths) + list(native)
            if note:
                print(note, file=sys.stderr)
    except (FileExistsError, NotADirectoryError, PermissionError) as exc:
        raise ParameterError("--out", args.out, f"cannot write the FMUs there: {exc.strerror or exc}") from None
    for p in paths:
        print(p)
    return 0
