"""``torsionchain validate``: the cross-validation campaign (closed form vs FMU vs Exudyn).

The campaign is :mod:`torsionchain.validation.campaign` (the checkout's ``validation/`` folder,
installed as ``torsionchain.validation``); this module runs it, writes its report and prints
the checks.  Exit code 0 when every check passed, 1 otherwise.
"""
from __future__ import annotations

from pathlib import Path

from ._output import CLIError, add_json_option, print_json

__all__ = ["register", "run"]


def register(subparsers) -> None:
    sp = subparsers.add_parser("validate", help="cross-validation: closed form vs FMU vs Exudyn")
    add_json_option(sp, help="print the checks as JSON")
    sp.add_argument("--quick", action="store_true", help="the short variant (as in the tests)")
    sp.add_argument("--out", default=None, help="report directory (default validation/report)")
    sp.set_defaults(func=run)


def _campaign():
    try:
        from ..validation import campaign  # noqa: PLC0415
    except ImportError as exc:
        raise CLIError(f"validation = {exc.name or 'torsionchain.validation'!r}: cannot be imported ({exc}); "
                       "install the extras: pip install 'torsionchain[fmu,validation]'") from None
    return campaign


def run(args) -> int:
    campaign = _campaign()
    res = campaign.run(quick=args.quick, progress=True)
    out = Path(args.out) if args.out else Path(campaign.__file__).resolve().parent / "report"
    paths = campaign.write_report(res, out)
    if args.json:
        print_json(campaign.result_dict(res, paths))
    else:
        for c in res.checks:
            flag = "ok  " if c.passed else "FAIL"
            print(f"{flag} {c.backend:12s} {c.name:62s} rel {c.max_rel_error:.2e} (tol {c.tolerance:.1e})")
        print(f"report: {paths[0]}")
    return 0 if res.passed else 1
