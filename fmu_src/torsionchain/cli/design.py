"""``torsionchain design``: rank rotor motion profiles of a positioning move (:mod:`torsionchain.motion`)."""
from __future__ import annotations

from ._output import (add_chain_options, add_json_option, add_plot_option, chain_from_args, check_output,
                      print_json, progress)

__all__ = ["register", "run"]


def register(subparsers) -> None:
    """Add the ``design`` command to an argparse subparsers object."""
    sp = subparsers.add_parser(
        "design", help="motion profiles that leave no residual vibration (fixed-end system)",
        description="Rank rotor motion profiles for a positioning move by move time and residual "
                    "vibration: trapezoid (time-optimal and tuned), S-curve, cycloidal, ZV/ZVD/EI-shaped.")
    add_chain_options(sp)
    sp.add_argument("--angle", type=float, default=90.0, help="move angle on the motor axis [rad]")
    sp.add_argument("--vmax", type=float, default=30.0, help="speed limit on the motor axis [rad/s]")
    sp.add_argument("--amax", type=float, default=10.0, help="acceleration limit [rad/s^2]")
    sp.add_argument("--n1", type=float, default=1.0,
                    help="first-mode decay rate [1/s] of stiffness-proportional damping (paper: 1)")
    sp.add_argument("--chain-damping", action="store_true",
                    help="use the damping of the parameter file instead of --n1")
    sp.add_argument("--body", type=int, default=2, help="mass s of the reported theta_s")
    sp.add_argument("--freq-error", type=float, default=0.1, help="relative k1 error for robustness")
    sp.add_argument("--vtol", type=float, default=0.05, help="EI shaper vibration tolerance")
    sp.add_argument("--verify", action="store_true",
                    help="check the recommendation and the baseline on the FMU and Exudyn (slow)")
    sp.add_argument("--backlash", type=float, default=None, metavar="B",
                    help="also run the recommendation and the baseline with a mesh gap B [m] (exact "
                         "nonlinear solver) and report how much of the residual reduction survives "
                         "(verification key 'backlash'; without --verify only this check runs)")
    add_json_option(sp)
    add_plot_option(sp)
    from .servo import add_design_options  # noqa: PLC0415

    add_design_options(sp)
    sp.set_defaults(func=run)


def _verify(res) -> dict:
    """:func:`~torsionchain.motion.verify_with_backends` for the recommendation and the baseline."""
    from ..motion import verify_with_backends  # noqa: PLC0415
    from ..params import ParameterError  # noqa: PLC0415

    out = {}
    for c in (res.recommendation, res.baseline):
        try:
            out[c.name] = {}
            for backend in ("fmu", "exudyn"):       # one backend at a time: a progress line each
                progress(f"design --verify: {c.name} on {backend} ...")
                doc = verify_with_backends(res.chain, c.profile, body=res.body, backends=(backend,))
                out[c.name].update(doc)
                d = doc.get(backend, {})
                progress(f"design --verify: {c.name} on {backend}: "
                         + (f"{d.get('wall_time_s', 0.0):.1f} s" if d.get("available") else
                            f"unavailable ({d.get('reason')})"))
        except ParameterError as exc:   # e.g. not a four-mass train: the backends cannot run it
            out[c.name] = {"closed_form": None, "error": str(exc),
                           "fmu": {"available": False, "reason": str(exc)},
                           "exudyn": {"available": False, "reason": str(exc)}}
    return out


def _backlash(res, gap: float) -> dict:
    """:func:`~torsionchain.motion.backlash.reduction_with_backlash` of the recommendation vs the baseline."""
    from ..motion.backlash import reduction_with_backlash  # noqa: PLC0415

    progress(f"design --backlash {gap:g}: {res.recommendation.name} and {res.baseline.name} with and without "
             f"the gap ...")
    return reduction_with_backlash(res.chain, res.recommendation.profile, res.baseline.profile, gap, res.body)


def _print_backlash(d: dict, rec: str, base: str) -> None:
    lin, nl = d["linear"], d["with_backlash"]
    print(f"backlash {d['gap_m']:g} m in the mesh ({d['gap_motor_rad']:.4g} rad on the motor axis): residual = "
          f"{d['measure']} theta_{d['body']} over {d['window_s'] * 1e3:.4g} ms")
    for name, key in ((rec, "recommended"), (base, "baseline")):
        print(f"  {name:16s} residual {lin[key]['residual_half_range_rad']:.4e} rad linear, "
              f"{nl[key]['residual_half_range_rad']:.4e} rad with backlash "
              f"({nl[key].get('n_impacts', 0)} impacts)")
    print(f"  reduction {lin['reduction']:.4g} linear, {nl['reduction']:.4g} with backlash: "
          f"{100 * d['surviving_fraction']:.3g} % survives")


def _print_table(res) -> None:
    b = res.body
    print(f"move {res.angle:g} rad, vmax {res.vmax:g} rad/s, amax {res.amax:g} rad/s^2; "
          f"k1 = {res.modal.k[0]:.6g} rad/s, T1 = {res.T1 * 1e3:.4f} ms"
          + (f", zeta1 = {res.modal.zeta[0]:.3g}" if res.modal.decoupled else ""))
    print(f"residual = free-vibration amplitude of theta_{b + 1} after the move (sum over modes); "
          f"robust = max residual / trapezoid residual (same perturbed chain or nominal, the larger) "
          f"for k1 off by up to +-{res.freq_error:g}")
    print(f"{'#':>2} {'profile':16s} {'move [s]':>10} {'+[T1]':>7} {'residual [rad]':>14} {'reduction':>10} "
          f"{'robust':>8}  targets (reduction, extension, robustness)")
    for c in res.candidates:
        m = c.meets
        flags = " ".join("y" if m[k] else "n" for k in ("residual_reduction", "move_extension_damped_period",
                                                        "robustness"))
        print(f"{c.rank:>2} {c.name:16s} {c.move_time:10.5f} {c.extension / res.T1:7.3f} "
              f"{c.residual.amplitude[b]:14.4e} {c.reduction:10.3g} {max(c.robust_max, c.robust_max_nominal):8.3g}"
              f"  {flags}")
    print(f"recommendation: {res.recommendation.name}")


def _print_verification(verification: dict) -> None:
    for name, v in verification.items():
        for be in ("fmu", "exudyn"):
            d = v.get(be, {})
            if d.get("available"):
                print(f"  {name:12s} {be:7s} residual fit {d['residual_fit_rad']:.4e} rad "
                      f"(closed form {v['closed_form']['residual_rad']:.4e}), wall {d['wall_time_s']:.1f} s")
            else:
                print(f"  {name:12s} {be:7s} unavailable: {d.get('reason')}")


def run(args) -> int:
    from ..motion import design, design_dict, plot_design  # noqa: PLC0415
    from ..params import ParameterError, check_nonnegative, check_positive  # noqa: PLC0415

    if args.servo is not None:
        from .servo import run_design  # noqa: PLC0415

        return run_design(args)
    check_output("--plot", args.plot)
    chain = chain_from_args(args)
    body = args.body
    if isinstance(body, bool) or not isinstance(body, int):
        raise ParameterError("body", body, "must be an integer")
    n1 = None if args.chain_damping else args.n1
    for name in ("angle", "vmax", "amax"):
        check_positive(name, getattr(args, name))
    if n1 is not None:
        check_nonnegative("n1", n1)
    if args.backlash is not None:
        check_nonnegative("--backlash", args.backlash)
    res = design(chain, args.angle, args.vmax, args.amax, n1=n1, body=body - 1, freq_error=args.freq_error,
                 vtol=args.vtol)
    doc = design_dict(res)
    if args.verify:
        doc["verification"] = _verify(res)
    if args.backlash is not None:
        doc.setdefault("verification", {})["backlash"] = _backlash(res, args.backlash)
    if args.plot:
        plot_design(res, args.plot)
    if args.json:
        print_json(doc)
        return 0
    _print_table(res)
    if args.verify:
        _print_verification({k: v for k, v in doc["verification"].items() if k != "backlash"})
    if args.backlash is not None:
        _print_backlash(doc["verification"]["backlash"], res.recommendation.name, res.baseline.name)
    return 0
