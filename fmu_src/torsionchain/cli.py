"""Command-line interface: ``torsionchain COMMAND``.

Bad input (parameter files, values, options) prints ``error: <field> = <value>: <reason>`` on
stderr and exits with code 2, without a traceback.  Set ``TORSIONCHAIN_DEBUG=1`` to see
tracebacks of unexpected errors (exit code 1).  ``--json`` output uses SI units; its keys are
documented in the README.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from . import __version__
from .params import ParameterError

EXIT_BAD_INPUT = 2


class CLIError(Exception):
    """A user-facing error: printed without traceback, exit code 2."""


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if np.isfinite(v) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def _print_json(obj) -> None:
    print(json.dumps(_jsonable(obj), indent=2))


def _chain(args):
    from .config import load_chain

    return load_chain(args.params, preset=args.preset)


def _system(chain, kind):
    return chain.fixed_end() if kind == "fixed-end" else chain.free()


# ---------------------------------------------------------------------------------- modal
def modal_dict(md, system_kind: str) -> dict:
    """The ``modal --json`` document (keys documented in the README)."""
    out = {
        "system": system_kind,
        "natural_frequencies_rad_s": md.k,
        "natural_frequencies_hz": md.k / (2 * np.pi),
        "mode_shapes": md.H.T,                    # one list per mode, first component 1
        "mode_shapes_mass_normalized": md.H_mass.T,
        "modal_inertia": md.alpha,                # kg m^2
        "modal_stiffness": md.gamma,              # N m/rad
        "participation": md.g,                    # kg m^2
        "damping_ratio": md.zeta,
        "decoupled": md.decoupled,
        "modal_damping_coupling": md.coupling,
        "orthogonality_error": md.orthogonality_error,
        "poles_real_1_s": md.poles.real,
        "poles_imag_rad_s": md.poles.imag,
    }
    if system_kind == "fixed-end":
        out["rho_s2"] = md.rho                    # rho[s][m] = g_m h_ms / gamma_m, s^2
    return out


def cmd_modal(args) -> int:
    from .modal import modal_analysis

    chain = _chain(args)
    sys_ = _system(chain, args.system)
    md = modal_analysis(sys_)
    if args.plot:
        from .plots import plot_modes

        plot_modes(md, args.plot)
    if args.json:
        _print_json(modal_dict(md, args.system))
        return 0
    print(f"{args.system} system, {md.n_modes} modes "
          f"({'damping decouples the modes' if md.decoupled else 'damping couples the modes: complex modes used'})")
    print(f"{'m':>2} {'k_m [rad/s]':>14} {'f_m [Hz]':>11} {'alpha_m [kg m2]':>16} {'gamma_m [N m/rad]':>18} "
          f"{'g_m [kg m2]':>13}  h_m (first component 1)")
    for m in range(md.n_modes):
        shape = ", ".join(f"{v:.5g}" for v in md.H[:, m])
        print(f"{m + 1:>2} {md.k[m]:14.6g} {md.k[m] / 2 / np.pi:11.5g} {md.alpha[m]:16.6g} "
              f"{md.gamma[m]:18.6g} {md.g[m]:13.5g}  ({shape})")
    print(f"orthogonality error {md.orthogonality_error:.2e}")
    return 0


# ---------------------------------------------------------------------------------- errors
def errors_dict(chain, scenario) -> dict:
    """Static, steady-state and transient errors of the fixed-end system for a scenario."""
    from .modal import modal_analysis
    from .params import Damping
    from .profiles import PiecewiseConstantAcceleration
    from .response import harmonic_error, static_error, transient_error

    fx = chain.fixed_end()
    load, motion = scenario.load, scenario.motion
    st = static_error(fx, np.r_[np.zeros(fx.n_dof - 1), -load.M30])
    fxh = chain.with_damping(scenario.damping).fixed_end()
    he = harmonic_error(fxh, load)
    if scenario.n1 is not None:
        k1 = modal_analysis(fx).k[0]
        chain_t = chain.with_damping(Damping("proportional", lam=2 * scenario.n1 / k1**2))
    else:
        chain_t = chain.with_damping(scenario.damping)
    fxt = chain_t.fixed_end()
    t = np.linspace(0.0, motion.t_end, int(round(motion.t_end * 2000)) + 1)
    times, levels = motion.breakpoints()
    tr = transient_error(fxt, PiecewiseConstantAcceleration(times, levels), t)
    late = t >= motion.tT
    return {
        "static": {"M30_N_m": load.M30, "theta_rad": st.theta, "z_rad": st.z},
        "steady_state": {
            "nu_rad_s": he.nu, "M31_N_m": load.M31, "static_rad": he.static, "amplitude_rad": he.amplitude,
            "phase_rad": he.phase, "z_amplitude_rad": he.z_amplitude, "z_phase_rad": he.z_phase,
            "method": he.method,
        },
        "transient": {
            "eps0_rad_s2": motion.eps0, "tp_s": motion.tp, "tT_s": motion.tT, "t_end_s": motion.t_end,
            "peak_abs_rad": np.abs(tr.theta).max(axis=0),
            "residual_abs_rad": np.abs(tr.theta[late]).max(axis=0) if late.any() else None,
            "first_mode_max_error_rad": tr.first_mode_error,
            "method": tr.method,
        },
        "_transient": tr,
    }


def cmd_errors(args) -> int:
    from .config import load_scenario

    chain = _chain(args)
    scenario = load_scenario(args.scenario)
    res = errors_dict(chain, scenario)
    tr = res.pop("_transient")
    if args.plot:
        from .plots import plot_transient

        plot_transient(tr, args.plot)
    if args.json:
        _print_json(res)
        return 0
    n = chain.n_links
    fmt = lambda v: "  ".join(f"{x: .4e}" for x in v)
    s, h, t = res["static"], res["steady_state"], res["transient"]
    print(f"fixed-end system, masses 1..{n} (motor-axis deformations theta_s, rad)")
    print(f"static error under M30 = {s['M30_N_m']} N m:           {fmt(s['theta_rad'])}")
    print(f"steady state at nu = {h['nu_rad_s']} rad/s, M31 = {h['M31_N_m']} N m ({h['method']}):")
    print(f"  amplitude                                   {fmt(h['amplitude_rad'])}")
    print(f"  phase [rad]                                 {fmt(h['phase_rad'])}")
    print(f"transient, eps0 = {t['eps0_rad_s2']} rad/s^2, tp = {t['tp_s']} s, tT = {t['tT_s']} s ({t['method']}):")
    print(f"  peak |theta|                                {fmt(t['peak_abs_rad'])}")
    if t["residual_abs_rad"] is not None:
        print(f"  residual |theta| after tT                   {fmt(t['residual_abs_rad'])}")
    print(f"  first-mode approximation error (eq 27)      {fmt(t['first_mode_max_error_rad'])}")
    return 0


# ---------------------------------------------------------------------------------- paper
def cmd_paper(args) -> int:
    from .paper import format_table, plot_fig4, reproduce

    ex = reproduce()
    if args.plot:
        plot_fig4(ex, args.plot)
    if args.json:
        _print_json(ex.as_dicts())
        return 0
    print(format_table(ex.rows))
    n_bad = sum(r.status == "inconsistent" for r in ex.rows)
    print(f"\n{len(ex.rows)} rows, {n_bad} printed values inconsistent with first principles")
    return 0


# ---------------------------------------------------------------------------------- fmu
def cmd_build(args) -> int:
    from .fmu.motor_build import build_all_with_motors as build_all

    for p in build_all(args.out):
        print(p)
    return 0


def cmd_fmu_env(args) -> int:
    from .fmu.env import fmu_env, format_exports

    env = fmu_env()
    if args.json:
        _print_json(env)
    else:
        print("# what a non-Python FMI host (C/C++ master, libcosim, Ecos proxy) needs for these FMUs:")
        print(format_exports(env), end="")
    return 0


def cmd_validate(args) -> int:
    from .validate import run_campaign

    return run_campaign(quick=args.quick, json_out=args.json, out_dir=args.out)


def cmd_bench(args) -> int:
    from .bench import run_bench

    return run_bench(quick=args.quick, json_out=args.json)


def cmd_sweep(args) -> int:
    from .sweep import SweepGrid, parse_range, plot_sweep, run_sweep, write_table

    grid = SweepGrid(parse_range("c_scale", args.c_scale), parse_range("J_scale", args.J_scale),
                     parse_range("tp", args.tp), parse_range("psi", args.psi))
    if args.workers < 1:
        raise ParameterError("workers", args.workers, "must be >= 1")
    cols, table, info = run_sweep(grid, evaluator=args.evaluator, scheduler=args.scheduler,
                                  n_workers=args.workers, fmu_path=args.fmu, speed=args.speed)
    out = write_table(args.out, cols, table)
    if args.plot:
        plot_sweep(args.plot, cols, table)
    info["table"] = str(out)
    if args.json:
        _print_json(info)
    else:
        print(f"{info['points']} points in {info['wall_time_s']:.2f} s "
              f"({info['points_per_s']:.3g} points/s) -> {out}")
    return 0


# ---------------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="torsionchain", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"torsionchain {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    def common(sp, system=True):
        sp.add_argument("--params", metavar="FILE", help="parameter file (TOML, SI units)")
        sp.add_argument("--preset", default="paper", help="preset when --params is not given "
                                                          "(paper, paper-physical)")
        if system:
            sp.add_argument("--system", choices=("fixed-end", "free"), default="fixed-end")
        sp.add_argument("--json", action="store_true", help="JSON output (SI units)")
        sp.add_argument("--plot", metavar="FILE", help="write a PNG plot")

    sp = sub.add_parser("modal", help="natural frequencies and modes")
    common(sp)
    sp.set_defaults(func=cmd_modal)
    sp = sub.add_parser("errors", help="static, steady-state and transient errors (fixed-end system)")
    common(sp, system=False)
    sp.add_argument("--scenario", metavar="FILE", help="scenario file (TOML): [load], [damping], [motion], n1")
    sp.set_defaults(func=cmd_errors)
    sp = sub.add_parser("paper", help="reproduce the paper's worked example")
    sp.add_argument("--json", action="store_true")
    sp.add_argument("--plot", metavar="FILE", help="write Fig. 4 as PNG")
    sp.set_defaults(func=cmd_paper)
    sp = sub.add_parser("build", help="build the FMUs (gear train and motors) into build/")
    sp.add_argument("--out", default="build")
    sp.set_defaults(func=cmd_build)
    sp = sub.add_parser("fmu-env", help="environment a non-Python FMI host needs for the FMUs")
    sp.add_argument("--json", action="store_true")
    sp.set_defaults(func=cmd_fmu_env)
    sp = sub.add_parser("validate", help="cross-validation: closed form vs FMU vs Exudyn")
    sp.add_argument("--json", action="store_true", help="print the checks as JSON")
    sp.add_argument("--quick", action="store_true", help="the short variant (as in the tests)")
    sp.add_argument("--out", default=None, help="report directory (default validation/report)")
    sp.set_defaults(func=cmd_validate)
    sp = sub.add_parser("bench", help="benchmarks against peers and floors (ratios measured side by side)")
    sp.add_argument("--json", action="store_true", help="JSON output (keys in the README)")
    sp.add_argument("--quick", action="store_true", help="1 s instead of the 8 s run")
    sp.set_defaults(func=cmd_bench)
    sp = sub.add_parser("sweep", help="design sweeps (closed form or FMU) on Dask")
    sp.add_argument("--c-scale", default="0.5:2:7", help="stiffness scale: a, a,b,c or start:stop:count")
    sp.add_argument("--J-scale", default="0.5:2:7", help="scale of the driven inertias J1..JN")
    sp.add_argument("--tp", default="0.05:3:400", help="run-up time [s] (braking tT = 2 tp)")
    sp.add_argument("--psi", default="0.2,0.4,0.6", help="absorption coefficient psi")
    sp.add_argument("--speed", type=float, default=30.0, help="speed at the end of the run-up [rad/s]")
    sp.add_argument("--evaluator", choices=("closed-form", "fmu"), default="closed-form")
    sp.add_argument("--fmu", help="GearTrainFixedEnd.fmu for --evaluator fmu")
    sp.add_argument("--scheduler", help="address of an existing dask.distributed scheduler")
    sp.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes")
    sp.add_argument("--out", default="sweep.csv", help="table (.csv, or .parquet with pyarrow)")
    sp.add_argument("--plot", help="PNG of the residual against tp, c and J")
    sp.add_argument("--json", action="store_true")
    sp.set_defaults(func=cmd_sweep)
    from .design import register as register_design  # noqa: PLC0415

    register_design(sub)
    from .cosim import register as register_cosim  # noqa: PLC0415

    register_cosim(sub)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        rc = args.func(args)
        sys.stdout.flush()
    except BrokenPipeError:  # e.g. `torsionchain paper --json | head`: the reader left, not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except (ParameterError, CLIError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (ValueError, OSError) as exc:
        if os.environ.get("TORSIONCHAIN_DEBUG"):
            raise
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - the CLI never shows a traceback unless asked
        if os.environ.get("TORSIONCHAIN_DEBUG"):
            raise
        print(f"internal error: {type(exc).__name__}: {exc} (set TORSIONCHAIN_DEBUG=1 for a traceback)",
              file=sys.stderr)
        return 1
    sys.stdout.flush()
    return rc


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
