"""``torsionchain errors``: static (eq 19), steady-state (eqs 22-24) and transient (eqs 25-27)
dynamic errors of the fixed-end system for a scenario; with ``[backlash]`` or ``[friction]`` in
the scenario or parameter file also the errors of the nonlinear links: lost motion and
impact at the reversal of the run-up and braking, stop error and stick time."""
from __future__ import annotations

import numpy as np

from ._output import (add_chain_options, add_json_option, add_plot_option, chain_from_args, check_output,
                      numbers, print_json)

__all__ = ["register", "run", "errors_dict", "damping_dict", "nonlinear_dict"]


def register(subparsers) -> None:
    sp = subparsers.add_parser("errors", help="static, steady-state and transient errors (fixed-end system)")
    add_chain_options(sp)
    add_json_option(sp)
    add_plot_option(sp)
    sp.add_argument("--scenario", metavar="FILE",
                    help="scenario file (TOML): [load], [damping], [motion], n1, and optionally [backlash], "
                         "[friction]; a missing key takes the paper's value (0 for the links), and the "
                         "values used are printed (default: the paper's scenario)")
    sp.add_argument("--servo", metavar="FILE", help="the servo axis of FILE ([servo] and the chain, optionally "
                                                    "[load], [motion]): closed-loop poles, margins and errors")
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


def nonlinear_dict(chain, motion, M30: float, backlash=None, friction=None) -> dict:
    """The scenario's run-up and braking against the drag ``M30`` on the chain with backlash and
    friction, through :func:`torsionchain.nonlinear.simulate` (exact pieces, located events).

    The run starts at rest in static equilibrium under the drag, every gap closed on the loaded
    flank (:func:`~torsionchain.motion.backlash.loaded_start`), so the impacts are those of the
    reversals; the grid is refined after each closing for the peak force.  Keys: the links as
    given, ``drag_M30_N_m``; with backlash ``lost_motion_rad`` (rotor travel while the mesh is
    open, motor axis), ``gap_motor_rad`` (the mesh gap there), ``impact_force_N``,
    ``impact_speed_m_s``, ``n_impacts``; with friction ``stop_error_rad`` (``theta_N`` on the
    actuator axis at ``t_end``), ``stick_time_s``; ``n_events``, ``chatter``, ``method``.
    """
    from ..motion.backlash import loaded_start, move_errors, physical_chain, run_move  # noqa: PLC0415
    from ..nonlinear import NonlinearChain, PiecewiseLinearInput  # noqa: PLC0415
    from ..profiles import PiecewiseConstantAcceleration  # noqa: PLC0415

    if backlash is not None and not backlash.is_zero and chain.n_links != 3:
        from ..params import ParameterError  # noqa: PLC0415

        raise ParameterError("backlash", ", ".join(f"{k} = {v!r}" for k, v in zip(("shaft01", "mesh", "shaft23"),
                                                                            backlash.gaps) if v),
                             f"[backlash] (mesh, shaft01, shaft23) is the four-mass chain's; this chain has "
                             f"{chain.n_links} links: give a train's gaps to its FMUs (backlash_<link>, "
                             "torsionchain build --params)")
    ch = physical_chain(chain, backlash)
    model = NonlinearChain(ch, backlash, friction, system="fixed-end")
    times, levels = motion.breakpoints()
    M_N = -float(M30)
    inputs = PiecewiseLinearInput.from_profile(PiecewiseConstantAcceleration(times, levels), motion.t_end, M_N)
    x0, mode0 = loaded_start(model, float(levels[0]), M_N)
    resp = run_move(model, inputs, motion.t_end, x0=x0, mode0=mode0, dt=min(1e-3, motion.t_end / 2000))
    out: dict = {}
    if backlash is not None:
        out["backlash"] = {"mesh_m": backlash.mesh, "shaft01_rad": backlash.shaft01, "shaft23_rad": backlash.shaft23}
    if friction is not None:
        out["friction"] = {"Mf_N_m": friction.Mf, "bv_N_m_s_rad": friction.bv, "Mst_N_m": friction.Mst,
                           "on": friction.on}
    out["drag_M30_N_m"] = float(M30)
    ne = move_errors(resp, model)
    if model.gap_links:
        out["gap_motor_rad"] = float(2.0 * model.half_gap[1])
    out.update(ne)
    out["method"] = resp.info.get("path", "piecewise-exact")
    return out


def errors_dict(chain, scenario, defaults=None, links=(None, None)) -> dict:
    """Static, steady-state and transient errors of the fixed-end system for a scenario.

    The transient's damping is the scenario's, or stiffness-proportional with first-mode decay
    rate ``n1`` when the scenario sets it (``lambda = 2 n1 / k1^2``).  The key ``"scenario"``
    holds the damping of each part, the load and the values taken from ``defaults`` (field →
    value); ``"_transient"`` the :func:`~torsionchain.response.transient_error` result (for the plot).
    ``links = (backlash, friction)``: when either is given, ``"nonlinear"`` holds
    :func:`nonlinear_dict` of the transient's chain (absent otherwise: the output is unchanged).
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
    out = {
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
    if any(v is not None for v in links):
        out["nonlinear"] = nonlinear_dict(chain_t, motion, load.M30, *links)
    return out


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


def _print_nonlinear(d: dict) -> None:
    parts = []
    if "backlash" in d:
        b = d["backlash"]
        parts.append(f"backlash mesh = {b['mesh_m']:g} m, shaft01 = {b['shaft01_rad']:g} rad, "
                     f"shaft23 = {b['shaft23_rad']:g} rad")
    if "friction" in d:
        f = d["friction"]
        parts.append(f"friction on the {f['on']}: Mf = {f['Mf_N_m']:g} N m, bv = {f['bv_N_m_s_rad']:g} N m s/rad, "
                     f"Mst = {f['Mst_N_m']:g} N m")
    print(f"nonlinear links ({'; '.join(parts)}), run-up and braking against M30 = {d['drag_M30_N_m']:g} N m "
          f"({d['method']}, {d['n_events']} events" + (f", {d['chatter']} chatter" if d["chatter"] else "") + "):")
    if "lost_motion_rad" in d:
        print(f"  lost motion (rotor travel, mesh open)       {d['lost_motion_rad']: .4e} rad "
              f"(mesh gap on the motor axis {d['gap_motor_rad']:.4e} rad)")
        print(f"  impacts {d['n_impacts']:<4d} peak mesh force            {d['impact_force_N']: .4e} N, "
              f"closing speed {d['impact_speed_m_s']:.4e} m/s")
    if "stop_error_rad" in d:
        print(f"  stop error theta_N (actuator axis)          {d['stop_error_rad']: .4e} rad, "
              f"stuck {d['stick_time_s']:.4g} s")


def run(args) -> int:
    from ..config import read_links, read_scenario  # noqa: PLC0415

    if args.servo is not None:
        from .servo import run_errors  # noqa: PLC0415

        return run_errors(args)

    check_output("--plot", args.plot)
    chain = chain_from_args(args)
    scenario, defaults = read_scenario(args.scenario)
    res = errors_dict(chain, scenario, defaults, read_links(args.params, args.scenario))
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
    if "nonlinear" in res:
        _print_nonlinear(res["nonlinear"])
    return 0
