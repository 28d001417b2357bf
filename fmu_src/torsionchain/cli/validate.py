"""``torsionchain validate``: the cross-validation campaign (closed form vs FMU vs Exudyn).

The campaign is :mod:`torsionchain.validation` (the checkout's ``validation/`` folder, installed
as ``torsionchain.validation``): :func:`~torsionchain.validation.run_campaign` runs it and writes
its report (default folder :func:`~torsionchain.validation.default_report_dir`: ``validation/report``
in a checkout, ``./validation_report`` for an installed wheel, never the installed package);
this module prints the checks.  Exit code 0 when every check passed, 1 otherwise.
"""
from __future__ import annotations

from ._output import CLIError, add_json_option, print_json

__all__ = ["register", "run"]


def register(subparsers) -> None:
    sp = subparsers.add_parser("validate", help="cross-validation: closed form vs FMU vs Exudyn")
    add_json_option(sp, help="print the checks as JSON")
    sp.add_argument("--quick", action="store_true", help="the short variant (as in the tests)")
    sp.add_argument("--out", default=None, metavar="DIR",
                    help="report directory (default: validation/report in a checkout, else ./validation_report)")
    sp.add_argument("--params", default=None, metavar="FILE",
                    help="run the campaign for the train in this [train] file (its FMUs, its Exudyn model); "
                         "report in <report dir>/train_<Name> unless --out is given")
    sp.set_defaults(func=run)


def _validation():
    try:
        from .. import validation  # noqa: PLC0415
    except ImportError as exc:
        raise CLIError(f"validation = {exc.name or 'torsionchain.validation'!r}: cannot be imported ({exc}); "
                       "install the extras: pip install 'torsionchain[fmu,validation]'") from None
    return validation


def run(args) -> int:
    validation = _validation()
    if args.params is not None:
        from ..validation.train_campaign import run_train_campaign  # noqa: PLC0415

        res, paths = run_train_campaign(args.params, quick=args.quick, out_dir=args.out, progress=True)
    else:
        res, paths = validation.run_campaign(quick=args.quick, out_dir=args.out, progress=True)
    if args.json:
        print_json(validation.result_dict(res, paths))
    else:
        for c in res.checks:
            flag = "ok  " if c.passed else "FAIL"
            print(f"{flag} {c.backend:12s} {c.name:62s} rel {c.max_rel_error:.2e} (tol {c.tolerance:.1e})")
        print(f"report: {paths[0]}")
    return 0 if res.passed else 1
