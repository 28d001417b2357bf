"""``torsionchain errors``: static (eq 19), steady-state (eqs 22-24) and transient (eqs 25-27)
dynamic errors of the fixed-end system for a scenario."""
from __future__ import annotations

import numpy as np

from ._output import add_chain_options, add_json_option, add_plot_option, chain_from_args, numbers, print_json

__all__ = ["register", "run", "errors_dict"]


def register(subparsers) -> None:
    sp = subparsers.add_parser("errors", help="static, steady-state and transient errors (fixed-end system)")
    add_chain_options(sp)
    add_json_option(sp)
    add_plot_option(sp)
    sp.add_argument("--scenario", metavar="FILE", help="scenario file (TOML): [load], [damping], [motion], n1")
    sp.set_defaults(func=run)


def errors_dict(chain, scenario) -> dict:
    """Static, steady-state and transient errors of the fixed-end system for a scenario.

    The transient's damping is the scenario's, or stiffness-proportional with first-mode decay
    rate ``n1`` when the scenario sets it (``lambda = 2 n1 / k1^2``).  The key ``"_transient"``
    holds the :func:`~torsionchain.response.transient_error` result (for the plot).
    """
    from ..modal import modal_analysis  # noqa: PLC0415
    from ..params import Damping  # noqa: PLC0415
    from ..profiles import PiecewiseConstantAcceleration  # noqa: PLC0415
    from ..response import harmonic_error, static_error, transient_error  # noqa: PLC0415

    fx = chain.fixed_end()
    load, motion = scenario.load, scenario.motion
    st = static_error(fx, np.r_[np.zeros(fx.n_dof - 1), -load.M30])
    he = harmonic_error(chain.with_damping(scenario.damping).fixed_end(), load)
    if scenario.n1 is not None:
        k1 = modal_analysis(fx).k[0]
        chain_t = chain.with_damping(Damping("proportional", lam=2 * scenario.n1 / k1**2))
    else:
        chain_t = chain.with_damping(scenario.damping)
    t = np.linspace(0.0, motion.t_end, int(round(motion.t_end * 2000)) + 1)
    times, levels = motion.breakpoints()
    tr = transient_error(chain_t.fixed_end(), PiecewiseConstantAcceleration(times, levels), t)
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


def run(args) -> int:
    from ..config import load_scenario  # noqa: PLC0415

    chain = chain_from_args(args)
    res = errors_dict(chain, load_scenario(args.scenario))
    tr = res.pop("_transient")
    if args.plot:
        from ..plots import plot_transient  # noqa: PLC0415

        plot_transient(tr, args.plot)
    if args.json:
        print_json(res)
        return 0
    s, h, t = res["static"], res["steady_state"], res["transient"]
    print(f"fixed-end system, masses 1..{chain.n_links} (motor-axis deformations theta_s, rad)")
    print(f"static error under M30 = {s['M30_N_m']} N m:           {numbers(s['theta_rad'], ' .4e')}")
    print(f"steady state at nu = {h['nu_rad_s']} rad/s, M31 = {h['M31_N_m']} N m ({h['method']}):")
    print(f"  amplitude                                   {numbers(h['amplitude_rad'], ' .4e')}")
    print(f"  phase [rad]                                 {numbers(h['phase_rad'], ' .4e')}")
    print(f"transient, eps0 = {t['eps0_rad_s2']} rad/s^2, tp = {t['tp_s']} s, tT = {t['tT_s']} s ({t['method']}):")
    print(f"  peak |theta|                                {numbers(t['peak_abs_rad'], ' .4e')}")
    if t["residual_abs_rad"] is not None:
        print(f"  residual |theta| after tT                   {numbers(t['residual_abs_rad'], ' .4e')}")
    print(f"  first-mode approximation error (eq 27)      {numbers(t['first_mode_max_error_rad'], ' .4e')}")
    return 0
