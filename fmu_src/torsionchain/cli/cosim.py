"""``torsionchain cosim`` and ``torsionchain cosim-study``: a motor FMU co-simulated with the
gear-train FMU (:mod:`torsionchain.cosim`), and its error against the communication step."""
from __future__ import annotations

import numpy as np

from ._output import add_json_option, print_json

__all__ = ["register", "run", "run_study"]

#: the signals compared with the monolithic reference
COMPARED = ("gear.w0", "gear.err3", "motor.M0")


def register(subparsers) -> None:
    """Add ``cosim SCENARIO.toml [--engine E] [--out CSV] [--plot PNG]`` and ``cosim-study``."""
    from ..cosim import ENGINES  # noqa: PLC0415

    sp = subparsers.add_parser("cosim", help="co-simulate a motor FMU with the gear-train FMU",
                               description="Co-simulate a motor FMU (DCServoMotor, InductionMotor) with "
                                           "GearTrainTorque from a scenario file; writes a CSV and a plot.")
    sp.add_argument("scenario", metavar="SCENARIO.toml",
                    help="[motor] type and parameters, [gear_train] preset or parameters, "
                         "[run] stop_time, step, Mc")
    sp.add_argument("--engine", choices=ENGINES, default=None,
                    help="master/engine (default: the scenario's run.engine, else fmpy-jacobi)")
    sp.add_argument("--out", default="cosim.csv", metavar="CSV", help="result table (default cosim.csv)")
    sp.add_argument("--plot", default="cosim.png", metavar="PNG", help="plot (default cosim.png)")
    sp.add_argument("--fmu-dir", default="build", help="where the FMUs are (built there if missing "
                                                        "or stale; default build)")
    sp.add_argument("--compare", action="store_true",
                    help="also solve the monolithic ODE (solve_ivp, rtol 1e-10) and report the errors")
    add_json_option(sp, help="print the summary as JSON")
    sp.set_defaults(func=run)

    sp = subparsers.add_parser("cosim-study", help="co-simulation error against the communication step, per master")
    sp.add_argument("scenario", metavar="SCENARIO.toml")
    sp.add_argument("--steps", default="1e-3,5e-4,2.5e-4,1.25e-4", help="communication steps [s]")
    sp.add_argument("--engines", default="fmpy-jacobi,fmpy-gauss-seidel,fmpy-iterative")
    sp.add_argument("--fmu-dir", default="build")
    sp.add_argument("--plot", default="cosim_convergence.png", metavar="PNG")
    sp.add_argument("--workers", type=int, default=2)
    sp.set_defaults(func=run_study)


def run(args) -> int:
    from ..cosim import GEAR_FMU, load_system, monolithic, plot_run, relative_error, write_csv  # noqa: PLC0415
    from ..cosim import run as cosim_run  # noqa: PLC0415

    system, engine = load_system(args.scenario)
    engine = args.engine or engine or "fmpy-jacobi"
    result = cosim_run(system, engine, args.fmu_dir)
    write_csv(args.out, result)
    reference = monolithic(system) if args.compare else None
    plot_run(result, args.plot, reference)
    summary = {"engine": engine, "motor": system.motor_type, "steps": system.n_steps,
               "step_s": system.step, "stop_time_s": system.stop_time,
               "w0_end_rad_s": float(result["gear.w0"][-1]),
               "M0_max_N_m": float(np.max(np.abs(result["motor.M0"]))),
               "err3_max_rad": float(np.max(np.abs(result["gear.err3"]))),
               "wall_s": result.info.get("wall_s"), "csv": str(args.out), "plot": str(args.plot)}
    if reference is not None:
        summary["relative_error"] = {s: relative_error(result, reference, s) for s in COMPARED}
    if args.json:
        print_json(summary)
        return 0
    print(f"{system.motor_type} + {GEAR_FMU}, {engine}: {system.n_steps} steps of {system.step:g} s "
          f"in {summary['wall_s']:.2f} s; w0(end) = {summary['w0_end_rad_s']:.6g} rad/s, "
          f"max|M0| = {summary['M0_max_N_m']:.6g} N.m, max|err3| = {summary['err3_max_rad']:.4g} rad")
    if reference is not None:
        print("relative error vs monolithic: " + ", ".join(
            f"{k} {v:.3e}" for k, v in summary["relative_error"].items()))
    print(f"-> {args.out}, {args.plot}")
    return 0


def run_study(args) -> int:
    from ..cosim import ENGINES, convergence_study, load_system, plot_convergence  # noqa: PLC0415
    from ..params import ParameterError  # noqa: PLC0415

    system, _ = load_system(args.scenario)
    try:
        steps = [float(s) for s in args.steps.split(",")]
    except ValueError:
        raise ParameterError("--steps", args.steps, "must be comma-separated numbers") from None
    engines = args.engines.split(",")
    for e in engines:
        if e not in ENGINES:
            raise ParameterError("--engines", e, f"unknown engine; known: {', '.join(ENGINES)}")
    study = convergence_study(system, steps, engines, args.fmu_dir, workers=args.workers)
    print(study.table())
    plot_convergence(study, args.plot)
    print(f"-> {args.plot}")
    return 0
