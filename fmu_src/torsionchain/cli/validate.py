"""``torsionchain validate``: the cross-validation campaign (closed form vs FMU vs Exudyn).

The campaign is :mod:`torsionchain.validation` (the checkout's ``validation/`` folder, installed
as ``torsionchain.validation``): :func:`~torsionchain.validation.run_campaign` runs it and writes
its report (default folder :func:`~torsionchain.validation.default_report_dir`: ``validation/report``
in a checkout, ``./validation_report`` for an installed wheel, never the installed package);
this module prints the checks.  Exit code 0 when every check passed, 1 otherwise.

``--population N [--seed S]`` validates N random trains instead
(:func:`torsionchain.validation.population.run_population`, on a LocalCluster or ``--scheduler``),
with per-train tolerances; it writes ``population.json`` and ``population.txt`` (the worst five
trains with their parameters) into ``<report dir>/population``.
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
    pop = sp.add_argument_group("cross-validation on random trains")
    pop.add_argument("--population", type=int, metavar="N", help="validate N random four-mass trains")
    pop.add_argument("--seed", type=int, default=0, help="seed of the population (train i: rng([seed, i]))")
    pop.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes")
    pop.add_argument("--scheduler", help="address of an existing dask.distributed scheduler")
    pop.add_argument("--fmu", metavar="FMU", help="GearTrainFixedEnd.fmu (default: built into a temporary folder)")
    sp.set_defaults(func=run)


#: the most trains of ``--population``: one Dask task and one result each, all submitted at once;
#: at 1.4-1.8 s a train (measured, one core) 1e4 trains are some 5 core-hours
MAX_POPULATION = 10_000


def _population(args, validation) -> int:
    import json  # noqa: PLC0415
    from pathlib import Path  # noqa: PLC0415

    from ..files import atomic_path  # noqa: PLC0415
    from ..params import ParameterError  # noqa: PLC0415
    from ..validation import population as pop  # noqa: PLC0415
    from ._output import jsonable  # noqa: PLC0415

    if args.params is not None:
        raise ParameterError("--params", args.params, "cannot be combined with --population")
    if args.workers < 1:
        raise ParameterError("--workers", args.workers, "must be >= 1")
    if args.population > MAX_POPULATION:
        raise ParameterError("--population", args.population, f"trains; at most {MAX_POPULATION:.0e} "
                                                              "(one task and one result each)")
    out = Path(args.out) if args.out else validation.default_report_dir() / "population"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError("--out", str(out), f"cannot create the report folder: {exc.strerror}") from None
    res = pop.run_population(args.population, seed=args.seed, scheduler=args.scheduler, n_workers=args.workers,
                             quick=args.quick, fmu=args.fmu, progress=True)
    doc = pop.population_dict(res)
    text = pop.format_population(res)
    with atomic_path(out / "population.json", "--out") as tmp:
        Path(tmp).write_text(json.dumps(jsonable(doc), indent=1) + "\n", encoding="utf-8")
    with atomic_path(out / "population.txt", "--out") as tmp:
        Path(tmp).write_text(text + "\n", encoding="utf-8")
    if args.json:
        print_json({k: v for k, v in doc.items() if k != "all"} | {"report": str(out / "population.json")})
    else:
        print(text)
        print(f"report: {out / 'population.json'}")
    return 0 if res.passed else 1


def _validation():
    try:
        from .. import validation  # noqa: PLC0415
    except ImportError as exc:
        raise CLIError(f"validation = {exc.name or 'torsionchain.validation'!r}: cannot be imported ({exc}); "
                       "install the extras: pip install 'torsionchain[fmu,validation]'") from None
    return validation


def run(args) -> int:
    validation = _validation()
    if args.population is not None:
        return _population(args, validation)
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
