"""``torsionchain sweep``: design sweeps (closed form or FMU) on Dask (:mod:`torsionchain.sweep`).

Everything that can be checked is checked before the cluster starts: the ranges, the worker
count, the table's suffix (and pyarrow for Parquet), the plot path and, for ``--evaluator fmu``,
the FMU (``--fmu``, default ``build/GearTrainFixedEnd.fmu`` as ``torsionchain build`` writes it).

``--monte-carlo N --vary c12=10%,J3=5%`` runs a tolerance study instead
(:func:`torsionchain.tolerance.monte_carlo`): the table holds the drawn parameters and each
sample's metrics, ``--plot`` the histograms with their percentiles, and the summary the
percentiles 50/95/99/99.9 of every metric.
"""
from __future__ import annotations

from pathlib import Path

from ._output import add_chain_options, add_json_option, chain_from_args, check_output, print_json

__all__ = ["register", "run", "DEFAULT_FMU", "MAX_MONTE_CARLO"]

#: where ``torsionchain build`` (default ``--out build``) puts the fixed-end FMU
DEFAULT_FMU = Path("build") / "GearTrainFixedEnd.fmu"
#: the most samples of a Monte Carlo study: every sample's parameters and metrics are held for the
#: percentiles (about 16 float64 a sample, a few copies: ~0.5 GB at 1e6), and at about 5e3
#: samples/s per core 1e6 samples are some 200 core-seconds; 1e6 samples put the 99.9th
#: percentile on 1000 samples beyond it
MAX_MONTE_CARLO = 1_000_000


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
    sp.add_argument("--plot", help="PNG of the residual against tp, c and J (Monte Carlo: histograms)")
    sp.add_argument("--timeout", type=float, default=60.0, help="seconds to wait for a worker of --scheduler")
    mc = sp.add_argument_group("Monte Carlo tolerance study (replaces the grid)")
    mc.add_argument("--monte-carlo", type=int, metavar="N", help="samples of a tolerance study (needs --vary)")
    mc.add_argument("--vary", metavar="SPEC", help="tolerances name=rel, e.g. c12=10%%,J3=5%% (names: J0.., c01.., "
                                                   "b01.. of the chain; rb1, rb2 too for a physical train)")
    mc.add_argument("--distribution", choices=("uniform", "normal"), default="uniform",
                    help="uniform: x0 (1 +- rel); normal: rel is the relative sigma")
    mc.add_argument("--seed", type=int, default=0, help="random seed (the samples do not depend on --workers)")
    mc.add_argument("--shaped", action="store_true", help="move with the motion design's recommended shaping")
    mc.add_argument("--move", default="90,30,10", metavar="ANGLE,VMAX,AMAX",
                    help="the move: angle [rad], speed [rad/s] and acceleration [rad/s^2] limits")
    mc.add_argument("--n1", type=float, default=1.0, help="first-mode decay rate [1/s] of b = lambda c "
                                                          "(negative: the chain's own damping)")
    add_chain_options(mc)
    add_json_option(sp, help="the summary as JSON")
    sp.set_defaults(func=run)


def _check_outputs(args) -> None:
    """The table's suffix and both output paths, before any work (one line naming the flag)."""
    from ..params import ParameterError  # noqa: PLC0415
    from ..sweep import check_table_path  # noqa: PLC0415

    try:
        check_table_path(args.out)
    except ParameterError as e:
        raise ParameterError("--out", e.value, e.reason) from None
    check_output("--out", args.out)
    check_output("--plot", args.plot)


def _monte_carlo(args) -> int:
    from ..params import ParameterError  # noqa: PLC0415
    from ..sweep import write_table  # noqa: PLC0415
    from ..tolerance import monte_carlo, parse_vary, plot_monte_carlo  # noqa: PLC0415

    if args.monte_carlo > MAX_MONTE_CARLO:
        raise ParameterError("--monte-carlo", args.monte_carlo, f"samples; at most {MAX_MONTE_CARLO:.0e} "
                                                                "(every sample is held for the percentiles)")
    if args.vary is None:
        raise ParameterError("--vary", None, "a Monte Carlo study needs tolerances, e.g. --vary c12=10%,J3=5%")
    chain = chain_from_args(args)
    model = chain.train if chain.train is not None and [lk.kind for lk in chain.train.links] == \
        ["shaft", "mesh", "shaft"] else chain
    vary = parse_vary(args.vary, args.distribution, model)
    try:
        angle, vmax, amax = (float(x) for x in args.move.split(","))
    except ValueError:
        raise ParameterError("--move", args.move, "must be ANGLE,VMAX,AMAX, e.g. 90,30,10") from None
    _check_outputs(args)
    res = monte_carlo(model, vary, n=args.monte_carlo, seed=args.seed, move=dict(angle=angle, vmax=vmax, amax=amax),
                      shaped=args.shaped, scheduler=args.scheduler, n_workers=args.workers,
                      n1=None if args.n1 < 0 else args.n1, progress=True, timeout=args.timeout)
    out = write_table(args.out, *res.table())
    if args.plot:
        plot_monte_carlo(res, args.plot)
    doc = {**res.as_dict(), "table": str(out)}
    if args.json:
        print_json(doc)
        return 0
    print(f"{doc['samples']} samples in {doc['wall_time_s']:.2f} s ({doc['samples_per_s']:.3g} samples/s), "
          f"move '{doc['profile']}' ({doc['move_time_s']:.3g} s), mass {doc['body']} -> {out}")
    print(f"{'metric':16s} {'nominal':>11s} " + " ".join(f"{'P' + format(p, 'g'):>11s}" for p in (50, 95, 99, 99.9)))
    for name, m in doc["metrics"].items():
        print(f"{name:16s} {m['nominal']:11.4g} " + " ".join(f"{v:11.4g}" for v in m["percentiles"].values()))
    return 0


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
    from ..sweep import SweepGrid, parse_range, plot_sweep, run_sweep  # noqa: PLC0415

    if args.workers < 1:
        raise ParameterError("workers", args.workers, "must be >= 1")
    if args.monte_carlo is not None:
        return _monte_carlo(args)
    for flag, given in (("--vary", args.vary), ("--params", args.params), ("--shaped", args.shaped or None)):
        if given is not None:
            raise ParameterError(flag, given, "belongs to a Monte Carlo study: add --monte-carlo N "
                                              "(the grid sweep scales the paper's chain)")

    grid = SweepGrid(parse_range("c_scale", args.c_scale), parse_range("J_scale", args.J_scale),
                     parse_range("tp", args.tp), parse_range("psi", args.psi))
    check_positive("speed", args.speed)
    _check_outputs(args)
    fmu = _fmu_path(args)
    cols, table, info = run_sweep(grid, evaluator=args.evaluator, scheduler=args.scheduler,
                                  n_workers=args.workers, fmu_path=fmu, speed=args.speed, out=args.out,
                                  timeout=args.timeout)
    out = info.setdefault("table", str(args.out))
    if args.plot:
        if table is None:
            raise ParameterError("--plot", args.plot, f"the table ({info['points']} points) was streamed to "
                                                      f"{out} and not kept: plot it from there")
        plot_sweep(args.plot, cols, table)
    if args.json:
        print_json(info)
    else:
        print(f"{info['points']} points in {info['wall_time_s']:.2f} s "
              f"({info['points_per_s']:.3g} points/s) -> {out}")
    return 0
