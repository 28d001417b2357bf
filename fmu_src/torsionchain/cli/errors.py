"""``torsionchain errors``: static (eq 19), steady-state (eqs 22-24) and transient (eqs 25-27)
dynamic errors of the fixed-end system for a scenario."""
from __future__ import annotations

import numpy as np

from ._output import (add_chain_options, add_json_option, add_plot_option, chain_from_args, check_output,
                      numbers, print_json)

__all__ = ["register", "run", "errors_dict", "damping_dict"]


def register(subparsers) -> None:
    sp = subparsers.add_parser("errors", help="static, steady-state and transient errors (fixed-end system)")
    add_chain_options(sp)
    add_json_option(sp)
    add_plot_option(sp)
    sp.add_argument("--scenario", metavar="FILE",
                    help="scenario file (TOML): [load], [damping], [motion], n1; a missing key takes the "
                         "paper's value, and the values used are printed (default: the paper's scenario)")
    sp.set_defaults(func=run)


def damping_dict(damping, n1=None) -> dict:
    """The damping a result used: ``model``, ``psi`` and ``nu_rad_s`` (positional), ``lambda_s``
    (``b = lambda c``; null for viscous link dampings), and ``n1_1_s`` when it comes from ``n1``."""
    d = {"model": damping.model, "lambda_s": damping.factor}
    if damping.model == "positional":
        d.update(psi=float(damping.psi), nu_rad_s=float(damping.nu))
    if n1 is not None:
        d["n1_1_s"] = float(n1)
    return d


def errors_dict(chain, scenario, defaults=None) -> dict:
    """Static, steady-state and transient errors of the fixed-end system for a scenario.

    The transient's damping is the scenario's, or stiffness-proportional with first-mode decay
    rate ``n1`` when the scenario sets it (``lambda = 2 n1 / k1^2``).  The key ``"scenario"``
    holds the damping of each part, the load and the values taken from ``defaults`` (field →
    value); ``"_transient"`` the :func:`~torsionchain.response.transient_error` result (for the plot).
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
        damping_t = Damping("proportional", lam=2 * scenario.n1 / k1**2)
    else:
        damping_t = scenario.damping
    chain_t = chain.with_damping(damping_t)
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
        "scenario": {
            "steady_state_damping": damping_dict(scenario.damping),
            "transient_damping": damping_dict(damping_t, scenario.n1),
            "load": {"M30_N_m": load.M30, "M31_N_m": load.M31, "nu_rad_s": load.nu},
            "defaults": dict(defaults or {}),
        },
        "_transient": tr,
    }


def _damping_text(d: dict) -> str:
    if d["model"] == "positional":
        text = f"positional, psi = {d['psi']:g} at nu = {d['nu_rad_s']:g} rad/s (lambda = {d['lambda_s']:.4g} s)"
    elif d["model"] == "proportional":
        text = f"proportional, lambda = {d['lambda_s']:.4g} s"
    else:
        text = "viscous (the link dampings of the parameters)"
    return text + (f", from n1 = {d['n1_1_s']:g} 1/s" if "n1_1_s" in d else "")


def _print_scenario(sc: dict, path) -> None:
    ld = sc["load"]
    print(f"scenario {path or '(none: the paper section 3/4 case)'}: load M30 = {ld['M30_N_m']:g} N m, "
          f"M31 = {ld['M31_N_m']:g} N m, nu = {ld['nu_rad_s']:g} rad/s")
    print(f"  damping, steady state: {_damping_text(sc['steady_state_damping'])}")
    print(f"  damping, transient:    {_damping_text(sc['transient_damping'])}")
    if sc["defaults"]:
        print("  defaults used: " + ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}"
                                            for k, v in sc["defaults"].items()))


def run(args) -> int:
    from ..config import read_scenario  # noqa: PLC0415

    check_output("--plot", args.plot)
    chain = chain_from_args(args)
    scenario, defaults = read_scenario(args.scenario)
    res = errors_dict(chain, scenario, defaults)
    tr = res.pop("_transient")
    if args.plot:
        from ..plots import plot_transient  # noqa: PLC0415

        from ..modal import modal_analysis  # noqa: PLC0415

        T1 = 2 * np.pi / modal_analysis(chain.fixed_end()).k[0]
        tp = res["transient"]["tp_s"]
        plot_transient(tr, args.plot, zoom=(max(tp - 2 * T1, 0.0), tp + 4 * T1))
    if args.json:
        print_json(res)
        return 0
    s, h, t = res["static"], res["steady_state"], res["transient"]
    _print_scenario(res["scenario"], args.scenario)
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
