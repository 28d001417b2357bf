"""``torsionchain modal``: natural frequencies and modes (eqs 14-18) of the fixed-end or free system."""
from __future__ import annotations

import numpy as np

from ._output import (add_chain_options, add_json_option, add_plot_option, chain_from_args, check_output,
                      numbers, print_json)

__all__ = ["register", "run", "modal_dict"]


def register(subparsers) -> None:
    sp = subparsers.add_parser("modal", help="natural frequencies and modes")
    add_chain_options(sp)
    sp.add_argument("--system", choices=("fixed-end", "free"), default="fixed-end",
                    help="fixed-end (rotor held, masses 1..N) or free (masses 0..N) system")
    add_json_option(sp)
    add_plot_option(sp)
    sp.set_defaults(func=run)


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


def run(args) -> int:
    from ..modal import modal_analysis  # noqa: PLC0415

    check_output("--plot", args.plot)
    chain = chain_from_args(args)
    md = modal_analysis(chain.fixed_end() if args.system == "fixed-end" else chain.free())
    if args.plot:
        from ..plots import plot_modes  # noqa: PLC0415

        plot_modes(md, args.plot)
    if args.json:
        print_json(modal_dict(md, args.system))
        return 0
    print(f"{args.system} system, {md.n_modes} modes "
          f"({'damping decouples the modes' if md.decoupled else 'damping couples the modes: complex modes used'})")
    print(f"{'m':>2} {'k_m [rad/s]':>14} {'f_m [Hz]':>11} {'alpha_m [kg m2]':>16} {'gamma_m [N m/rad]':>18} "
          f"{'g_m [kg m2]':>13}  h_m (first component 1)")
    for m in range(md.n_modes):
        print(f"{m + 1:>2} {md.k[m]:14.6g} {md.k[m] / 2 / np.pi:11.5g} {md.alpha[m]:16.6g} "
              f"{md.gamma[m]:18.6g} {md.g[m]:13.5g}  ({numbers(md.H[:, m], '.5g', ', ')})")
    print(f"orthogonality error {md.orthogonality_error:.2e}")
    return 0
