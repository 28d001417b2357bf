"""``torsionchain build``: build the FMUs (gear trains and motors) and print their paths.

The five pythonfmu FMUs (the two gear trains, the two motors, the servo drive) go to ``--out``;
the native (C) builds of the gear trains and motors to ``--out/native`` when a C compiler is found
(``--no-native`` skips them; with no compiler one line says so and the command still exits 0), and
with ``--fmi3`` their FMI 3.0 builds to ``--out/fmi3``.  With ``--params`` the train's two FMUs are
built instead (and their native and FMI 3.0 builds, with the same switches and note)."""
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
    sp.add_argument("--fmi3", action="store_true",
                    help="also build the native FMUs as FMI 3.0 (Co-Simulation and Model Exchange) into OUT/fmi3")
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


def _build_fmi3(args, out_dir) -> list:
    """The FMI 3.0 native FMUs of the models (or of the train of ``--params``) in ``out_dir``."""
    from ..native import build_fmi3_spec  # noqa: PLC0415
    from ..native.build import NATIVE_MODELS, build_fmi3_one, toolchain_note  # noqa: PLC0415

    note = toolchain_note()
    if note:
        print(f"--fmi3: {note}", file=sys.stderr)
        return []
    if args.params is None:
        return [build_fmi3_one(m, out_dir) for m in NATIVE_MODELS]
    from ..fmu.train_build import spec_from_file  # noqa: PLC0415

    return build_fmi3_spec(spec_from_file(args.params, args.name), out_dir)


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
        if args.fmi3:
            paths = list(paths) + _build_fmi3(args, out / "fmi3")
    except (FileExistsError, NotADirectoryError, PermissionError) as exc:
        raise ParameterError("--out", args.out, f"cannot write the FMUs there: {exc.strerror or exc}") from None
    for p in paths:
        print(p)
    return 0
