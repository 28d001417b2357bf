"""``torsionchain cosim`` and ``torsionchain cosim-study``: a motor FMU co-simulated with the
gear-train FMU (:mod:`torsionchain.cosim`), and its error against the communication step."""
from __future__ import annotations

import numpy as np


from ._output import add_json_option, check_output, print_json, progress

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
                         "[run] stop_time, step, Mc; optional [backlash], [friction] (the links of the gear-train FMU)")
    sp.add_argument("--engine", choices=ENGINES, default=None,
                    help="master/engine (default: the scenario's run.engine, else fmpy-jacobi)")
    sp.add_argument("--out", default="cosim.csv", metavar="CSV", help="result table")
    sp.add_argument("--plot", default="cosim.png", metavar="PNG", help="plot")
    sp.add_argument("--fmu-dir", default="build", help="where the FMUs are (built there if missing or stale)")
    sp.add_argument("--compare", action="store_true",
                    help="also solve the monolithic ODE (solve_ivp, rtol 1e-10) and report the errors")
    sp.add_argument("--native", action="store_true",
                    help="run the native (C) FMUs of FMU_DIR/native (built there if missing or stale)")
    sp.add_argument("--write-ssp", metavar="DIR", default=None,
                    help="write the scenario as a complete SSP archive (SSD + FMUs, for OMSimulator, libcosim, "
                         "Ecos) into DIR (or to DIR if it ends in .ssp) and exit without running")
    add_json_option(sp, help="print the summary as JSON")
    sp.set_defaults(func=run)

    sp = subparsers.add_parser(
        "cosim-study", help="co-simulation error against the communication step, per master",
        description="Run each engine at each communication step (one process per run, --workers at a "
                    "time), compare with the monolithic ODE solution (solve_ivp, rtol 1e-10) and "
                    "print the relative errors and the observed convergence order; writes a plot.")
    sp.add_argument("scenario", metavar="SCENARIO.toml", help="the scenario, as for torsionchain cosim")
    sp.add_argument("--steps", default="1e-3,5e-4,2.5e-4,1.25e-4",
                    help="communication steps [s], comma-separated; each must divide the largest")
    sp.add_argument("--engines", default="fmpy-jacobi,fmpy-gauss-seidel,fmpy-iterative",
                    help=f"engines, comma-separated (known: {', '.join(ENGINES)})")
    sp.add_argument("--fmu-dir", default="build", help="where the FMUs are (built there if missing or stale)")
    sp.add_argument("--plot", default="cosim_convergence.png", metavar="PNG", help="convergence plot")
    sp.add_argument("--workers", type=int, default=2, help="runs at a time (processes)")
    sp.add_argument("--native", action="store_true", help="run the native (C) FMUs of FMU_DIR/native")
    sp.set_defaults(func=run_study)


def run(args) -> int:
    from ..cosim import GEAR_FMU, load_system, monolithic, plot_run, relative_error, write_csv  # noqa: PLC0415
    from ..cosim import run as cosim_run  # noqa: PLC0415

    system, engine = load_system(args.scenario)
    if args.compare:
        _linear_only(system, "--compare")
    if args.write_ssp:
        from ..cosim import ensure_fmus, write_ssp_archive  # noqa: PLC0415

        if not args.native:             # the native FMUs are made ready by write_ssp_archive itself
            ensure_fmus(args.fmu_dir, (system.motor_type,))
        print(f"-> {write_ssp_archive(args.write_ssp, system, args.fmu_dir, native=args.native)}")
        return 0
    check_output("--out", args.out)
    check_output("--plot", args.plot)
    engine = args.engine or engine or "fmpy-jacobi"
    result = cosim_run(system, engine, args.fmu_dir, native=args.native)
    write_csv(args.out, result)
    reference = monolithic(system) if args.compare else None
    plot_run(result, args.plot, reference)
    summary = {"engine": engine, "native": bool(args.native), "motor": system.motor_type, "steps": system.n_steps,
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


def _steps(text: str) -> list:
    from ..params import ParameterError, check_positive  # noqa: PLC0415

    try:
        steps = [float(x) for x in text.split(",")]
    except ValueError:
        raise ParameterError("--steps", text, "must be comma-separated numbers") from None
    for h in steps:
        check_positive("--steps", h)
    return steps


def _study_progress(n_runs: int):
    """A callback ``(engine, step)`` printing ``[k/n] engine at step`` as each run ends."""
    done = [0]

    def report(engine, step, *_):
        done[0] += 1
        progress(f"cosim-study: [{done[0]}/{n_runs}] {engine} at step {step:g} s done")
    return report


def _linear_only(system, what: str) -> None:
    """The monolithic reference is the linear chain's: refuse it for a system with links."""
    from ..params import ParameterError  # noqa: PLC0415

    if not system.is_linear:
        links = ", ".join(f"{k} = {v!r}" for k, v in system.links.items() if v)
        raise ParameterError(what, links, "the monolithic reference covers the linear chain only "
                                          "(no [backlash], no [friction])")


def run_study(args) -> int:
    from ..cosim import ENGINES, convergence_study, load_system, plot_convergence  # noqa: PLC0415
    from ..params import ParameterError  # noqa: PLC0415

    steps = _steps(args.steps)
    engines = args.engines.split(",")
    for e in engines:
        if e not in ENGINES:
            raise ParameterError("--engines", e, f"unknown engine; known: {', '.join(ENGINES)}")
    if args.workers < 1:
        raise ParameterError("--workers", args.workers, "must be >= 1")
    check_output("--plot", args.plot)
    system, _ = load_system(args.scenario)
    _linear_only(system, "cosim-study")
    n_runs = len(engines) * len(steps)
    progress(f"cosim-study: {len(engines)} engine(s) x {len(steps)} step(s) = {n_runs} runs, {args.workers} at "
             "a time, after the monolithic reference ...")
    study = convergence_study(system, steps, engines, args.fmu_dir, workers=args.workers,
                              progress=_study_progress(n_runs), native=args.native)
    print(study.table())
    plot_convergence(study, args.plot)
    print(f"-> {args.plot}")
    return 0
