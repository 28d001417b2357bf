"""``torsionchain sweep``: design sweeps (closed form or FMU) on Dask (:mod:`torsionchain.sweep`).

Everything that can be checked is checked before the cluster starts: the ranges, the worker
count, the table's suffix (and pyarrow for Parquet), the plot path and, for ``--evaluator fmu``,
the FMU (``--fmu``, default ``build/GearTrainFixedEnd.fmu`` as ``torsionchain build`` writes it).
"""
from __future__ import annotations

from pathlib import Path

from ._output import add_json_option, check_output, print_json

__all__ = ["register", "run", "DEFAULT_FMU"]

#: where ``torsionchain build`` (default ``--out build``) puts the fixed-end FMU
DEFAULT_FMU = Path("build") / "GearTrainFixedEnd.fmu"


def register(subparsers) -> None:
    sp = subparsers.add_parser("sweep", help="design sweeps (closed form or FMU) on Dask")
    sp.add_argument("--c-scale", default="0.5:2:7", help="stiffness scale: a, a,b,c or start:stop:count")
    sp.add_argument("--J-scale", default="0.5:2:7", help="scale of the driven inertias J1..JN")
    sp.add_argument("--tp", default="0.05:3:400", help="run-up time [s] (braking tT = 2 tp)")
    sp.add_argument("--psi", default="0.2,0.4,0.6", help="absorption coefficient psi")
    sp.add_argument("--speed", type=float, default=30.0, help="speed at the end of the run-up [rad/s]")
    sp.add_argument("--evaluator", choices=("closed-form", "fmu"), default="closed-form",
                    help="closed form (vectorized) or the fixed-end FMU per point")
    sp.add_argument("--fmu", default=None, metavar="FMU",
                    help=f"GearTrainFixedEnd.fmu for --evaluator fmu (default: {DEFAULT_FMU}, "
                         "from torsionchain build)")
    sp.add_argument("--scheduler", help="address of an existing dask.distributed scheduler")
    sp.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes")
    sp.add_argument("--out", default="sweep.csv", help="table (.csv, or .parquet with pyarrow)")
    sp.add_argument("--plot", help="PNG of the residual against tp, c and J")
    add_json_option(sp, help="the summary as JSON")
    sp.set_defaults(func=run)


def _fmu_path(args):
    from ..params import ParameterError  # noqa: PLC0415
    from ..sweep import check_fmu  # noqa: PLC0415

    if args.evaluator != "fmu":
        return None
    path = Path(args.fmu) if args.fmu else DEFAULT_FMU
    if args.fmu is None and not path.is_file():
        raise ParameterError("--fmu", None, f"not given, and {str(path)!r} does not exist: run "
                                            "torsionchain build, or pass --fmu PATH")
    try:
        return check_fmu(path)
    except ParameterError as e:
        raise ParameterError("--fmu", e.value, e.reason) from None


def run(args) -> int:
    from ..params import ParameterError, check_positive  # noqa: PLC0415
    from ..sweep import SweepGrid, check_table_path, parse_range, plot_sweep, run_sweep, write_table  # noqa: PLC0415

    grid = SweepGrid(parse_range("c_scale", args.c_scale), parse_range("J_scale", args.J_scale),
                     parse_range("tp", args.tp), parse_range("psi", args.psi))
    if args.workers < 1:
        raise ParameterError("workers", args.workers, "must be >= 1")
    check_positive("speed", args.speed)
    try:
        check_table_path(args.out)
    except ParameterError as e:
        raise ParameterError("--out", e.value, e.reason) from None
    check_output("--out", args.out)
    check_output("--plot", args.plot)
    fmu = _fmu_path(args)
    cols, table, info = run_sweep(grid, evaluator=args.evaluator, scheduler=args.scheduler,
                                  n_workers=args.workers, fmu_path=fmu, speed=args.speed)
    out = write_table(args.out, cols, table)
    if args.plot:
        plot_sweep(args.plot, cols, table)
    info["table"] = str(out)
    if args.json:
        print_json(info)
    else:
        print(f"{info['points']} points in {info['wall_time_s']:.2f} s "
              f"({info['points_per_s']:.3g} points/s) -> {out}")
    return 0
