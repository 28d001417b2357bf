"""``torsionchain errors --servo FILE`` and ``torsionchain design --servo [FILE]``: the servo axis
(:mod:`torsionchain.servo`) -- closed-loop poles, margins and the errors of the actuating element,
and gain proposals with the error-versus-bandwidth figure.

The file holds a ``[servo]`` table, the chain (``[chain]``, ``[gear_train]`` or ``[train]``, with an
optional ``[damping]``) and optionally ``[load]`` and ``[motion]`` (the paper's by default).  Without
FILE, ``design --servo`` uses the packaged example ``presets/servo.toml``.
"""
from __future__ import annotations

import numpy as np

from ._output import check_output, numbers, print_defaults, print_json, progress

__all__ = ["read_servo_file", "example_path", "add_design_options", "run_errors", "run_design", "analysis_dict"]

#: the tables of a servo file besides the chain's
_SERVO_TABLES = ("servo", "load", "motion")


def example_path():
    """The packaged example servo file (``presets/servo.toml``)."""
    from importlib.resources import files  # noqa: PLC0415

    return files("torsionchain") / "presets" / "servo.toml"


def _load_motion(d: dict, defaults: dict):
    from ..params import Load, Motion, ParameterError, check_finite, reject_unknown  # noqa: PLC0415

    out = []
    for name, cls, keys in (("load", Load, ("M30", "M31", "nu")), ("motion", Motion, ("eps0", "tp", "tT", "t_end"))):
        t = d.get(name, {})
        if not isinstance(t, dict):
            raise ParameterError(name, t, "must be a table")
        reject_unknown(name, t, set(keys))
        base = cls()
        vals = {}
        for k in keys:
            if k in t:
                vals[k] = check_finite(f"{name}.{k}", t[k])
            else:
                defaults[f"{name}.{k}"] = getattr(base, k)
        if name == "motion" and "tp" in vals and "tT" not in vals:
            vals["tT"] = defaults["motion.tT"] = 2.0 * vals["tp"]
        if name == "motion" and "t_end" not in vals:
            vals["t_end"] = defaults["motion.t_end"] = max(base.t_end, vals.get("tT", base.tT) + 2.0)
        out.append(cls(**vals))
    return tuple(out)


def read_servo_file(path) -> tuple:
    """``(chain, servo, load, motion, defaults)`` of a servo file; bad input raises
    :class:`~torsionchain.params.ParameterError` naming the field (``servo.Kv``, ``chain.J[1]``)."""
    from ..config import chain_from_mapping  # noqa: PLC0415
    from ..files import load_toml  # noqa: PLC0415
    from ..params import ParameterError  # noqa: PLC0415
    from ..servo import servo_from_mapping  # noqa: PLC0415

    d = load_toml(path)
    if "servo" not in d:
        raise ParameterError("servo", None, f"missing: {path} needs a [servo] table")
    defaults: dict = {}
    servo = servo_from_mapping(d["servo"], defaults)
    chain = chain_from_mapping({k: v for k, v in d.items() if k not in _SERVO_TABLES}, defaults)
    load, motion = _load_motion(d, defaults)
    return chain, servo, load, motion, defaults


def analysis_dict(a, chain) -> dict:
    """The JSON document of a :class:`~torsionchain.servo.ServoAnalysis` (SI units)."""
    lab = list(a.labels)
    return {
        "servo": a.servo.as_dict(),
        "chain": {"J_kg_m2": chain.J, "c_N_m_rad": chain.c, "b_N_m_s_rad": chain.b},
        "poles": a.poles.as_dict(),
        "speed_loop_margins": a.speed_margins.as_dict(),
        "position_loop_margins": a.position_margins.as_dict(),
        "errors_labels": lab,
        "static": {"M30_N_m": None, "values": a.static},
        "steady_state": {"nu_rad_s": a.harmonic.nu, "static": a.harmonic.static,
                         "amplitude": a.harmonic.amplitude, "phase_rad": a.harmonic.phase,
                         "at": "sample instants" if a.servo.sampled else "continuous time"},
        "transient": {"eps0_rad_s2": a.motion.eps0, "tp_s": a.motion.tp, "tT_s": a.motion.tT,
                      "t_end_s": a.motion.t_end, **a.transient_summary()},
        "units": {"e_N": "rad", "e_0": "rad", "theta": "rad", "M0": "N m"},
    }


def _print_analysis(doc: dict, path, defaults: dict) -> None:
    s = doc["servo"]
    print(f"servo axis {path}: {s['feedback']} feedback ({'semi' if s['feedback'] == 'motor' else 'full'} closed loop), "
          + (f"sampled Ts = {s['Ts']:g} s (ZOH, one-sample delay)" if s["Ts"] > 0 else "continuous")
          + f"; Kv = {s['Kv']:g} 1/s, Kp = {s['Kp']:g} N m s/rad, Tn = {s['Tn']:g} s")
    if defaults:
        print("  defaults used: " + ", ".join(f"{k} = {v}" for k, v in defaults.items()))
    p = doc["poles"]
    print(f"closed-loop poles: {'stable' if p['stable'] else 'UNSTABLE'}, max Re s = {p['abscissa_1_s']:.4g} 1/s, "
          f"min damping ratio {p['min_damping']:.4g}")
    for name in ("speed_loop_margins", "position_loop_margins"):
        m = doc[name]
        print(f"  {name.split('_')[0]:8s} loop (broken at the plant input): phase margin {m['phase_margin_deg']:.4g} deg "
              f"at {m['w_gain_crossing_rad_s']:.5g} rad/s, gain margin {m['gain_margin']:.4g} "
              f"at {m['w_phase_crossing_rad_s']:.5g} rad/s")
    lab = doc["errors_labels"]
    print(f"errors ({', '.join(lab)}; rad, M0 in N m):")
    print(f"  static under M30                {numbers(doc['static']['values'], ' .4e')}")
    h = doc["steady_state"]
    print(f"  harmonic amplitude, nu = {h['nu_rad_s']:g}    {numbers(h['amplitude'], ' .4e')}")
    t = doc["transient"]
    print(f"  transient peak |.|              {numbers(t['peak_abs'], ' .4e')}")
    print(f"  residual |.| after tT           {numbers(t['residual_abs_after_tT'], ' .4e')}")
    if t["torque_limit_N_m"] is not None:
        print(f"  peak torque {t['peak_torque_N_m']:.4g} N m, limit {t['torque_limit_N_m']:g} N m"
              + (" EXCEEDED (the linear analysis ignores the limit)" if t["torque_limit_exceeded"] else ""))


def run_errors(args) -> int:
    """``errors --servo FILE``."""
    from ..servo import analyze  # noqa: PLC0415

    chain, servo, load, motion, defaults = read_servo_file(args.servo)
    doc = analysis_dict(analyze(chain, servo, load, motion), chain)
    doc["static"]["M30_N_m"] = load.M30
    doc["defaults"] = defaults
    if args.json:
        print_json(doc)
        return 0
    _print_analysis(doc, args.servo, defaults)
    return 0


def add_design_options(sp) -> None:
    """``--servo [FILE]``, ``--pm``, ``--zeta`` of ``design``."""
    sp.add_argument("--servo", nargs="?", const="", default=None, metavar="FILE",
                    help="propose Kv for the servo axis of FILE (default: the packaged presets/servo.toml) "
                         "instead of ranking motion profiles; --plot draws error vs bandwidth")
    sp.add_argument("--pm", type=float, default=45.0, help="with --servo: target phase margin [deg]")
    sp.add_argument("--zeta", type=float, default=0.05, help="with --servo: least damping ratio of every pole")
    sp.add_argument("--residual-plot", default=None, metavar="PNG",
                    help="with --servo: the residual vibration of the actuating element after the move "
                         "(--angle, --vmax, --amax) for each motion design of `design` as the position "
                         "command, sampled closed loop, semi- and full closed loop (a figure; JSON key 'residual')")


def _design_doc(chain, servo, load, motion, pm: float, zeta: float) -> dict:
    from ..servo.design import kv_for_damping, kv_for_phase_margin, stability_limit  # noqa: PLC0415

    doc = {"servo": servo.as_dict(), "target_phase_margin_deg": pm, "target_damping": zeta}
    for fb in ("motor", "load"):
        s = servo.with_(feedback=fb)
        progress(f"design --servo: {fb} feedback ...")
        doc[fb] = {"stability_limit_Kv_1_s": stability_limit(chain, s),
                   "Kv_for_phase_margin_1_s": kv_for_phase_margin(chain, s, pm),
                   "Kv_for_damping_1_s": kv_for_damping(chain, s, zeta)}
    own = doc[servo.feedback]
    cands = [k for k in (own["Kv_for_phase_margin_1_s"], own["Kv_for_damping_1_s"]) if k is not None]
    doc["proposed_Kv_1_s"] = min(cands) if cands else None
    return doc


def run_design(args) -> int:
    """``design --servo [FILE]``: Kv for a phase margin and for a least damping, both loops' stability
    limits, and (``--plot``) the error-versus-bandwidth figure."""
    from ..params import ParameterError, check_finite  # noqa: PLC0415

    check_output("--plot", args.plot)
    pm = check_finite("--pm", args.pm)
    zeta = check_finite("--zeta", args.zeta)
    if not 0.0 < pm < 180.0:
        raise ParameterError("--pm", args.pm, "must be in (0, 180) deg")
    if not 0.0 <= zeta < 1.0:
        raise ParameterError("--zeta", args.zeta, "must be in [0, 1)")
    path = args.servo or example_path()
    chain, servo, load, motion, defaults = read_servo_file(path)
    print_defaults(f"--servo {path}", defaults)
    doc = _design_doc(chain, servo, load, motion, pm, zeta)
    if args.plot:
        from ..servo.design import sweep  # noqa: PLC0415

        lims = [v for fb in ("motor", "load") if (v := doc[fb]["stability_limit_Kv_1_s"]) is not None]
        kv = np.geomspace(2.0, 2.0 * max(lims) if lims else 2e3, 28)
        progress(f"design --servo: error vs bandwidth over {kv.size} gains, both loops ...")
        doc["sweep"] = sweep(chain, servo, kv, load, motion)
        plot_servo_design(doc, args.plot)
    if args.residual_plot:
        check_output("--residual-plot", args.residual_plot)
        doc["residual"] = residual_study(chain, servo, args.angle, args.vmax, args.amax)
        plot_servo_residual(doc["residual"], args.residual_plot)
    if args.json:
        print_json(doc)
        return 0
    if "residual" in doc:
        _print_residual(doc["residual"])
    print(f"servo axis {path}: Kp = {servo.Kp:g} N m s/rad, Tn = {servo.Tn:g} s, "
          + (f"Ts = {servo.Ts:g} s" if servo.sampled else "continuous"))
    for fb, name in (("motor", "semi-closed loop (motor feedback)"), ("load", "full closed loop (load feedback)")):
        d = doc[fb]
        fmt = (lambda v: "none in range" if v is None else f"{v:.5g} 1/s")
        print(f"  {name}: stable up to Kv = {fmt(d['stability_limit_Kv_1_s'])}; phase margin {pm:g} deg up to "
              f"Kv = {fmt(d['Kv_for_phase_margin_1_s'])}; damping >= {zeta:g} up to Kv = {fmt(d['Kv_for_damping_1_s'])}")
    print(f"proposed Kv ({servo.feedback} feedback): "
          + ("none" if doc["proposed_Kv_1_s"] is None else f"{doc['proposed_Kv_1_s']:.5g} 1/s"))
    return 0


def plot_servo_design(doc: dict, path):
    """Error vs bandwidth (``Kv``) for both loops, and the least damping ratio with the stability limits."""
    from ..plots import _plt, legend_outside, save  # noqa: PLC0415

    plt = _plt()
    sw = doc["sweep"]
    kv = sw["Kv_1_s"]
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    styles = {"motor": ("C0", "semi-closed loop (motor)"), "load": ("C3", "full closed loop (load)")}
    for fb, (col, name) in styles.items():
        r = sw[fb]
        ax1.loglog(kv, r["peak_e_N_rad"], "-o", color=col, ms=3, label=f"{name}: peak |e_N| of the move")
        ax1.loglog(kv, r["harmonic_e_N_rad"], "--", color=col, label=f"{name}: harmonic amplitude of e_N")
        ax2.semilogx(kv, r["min_damping"], "-o", color=col, ms=3, label=f"{name}: least damping ratio")
        lim = doc[fb]["stability_limit_Kv_1_s"]
        if lim is not None:
            for ax in (ax1, ax2):
                ax.axvline(lim, color=col, ls=":", lw=1.5)
            y, side = (0.75, "right") if fb == "load" else (0.45, "left")
            ax2.annotate(f"stability limit,\n{name.split(' (')[0]}:\nKv = {lim:.4g} 1/s", (lim, y), color=col,
                         fontsize=8, ha=side, xytext=(-4 if side == "right" else 4, 0), textcoords="offset points")
    if doc.get("proposed_Kv_1_s"):
        for ax in (ax1, ax2):
            ax.axvline(doc["proposed_Kv_1_s"], color="k", ls="-.", lw=1)
        ax2.annotate(f"proposed\nKv = {doc['proposed_Kv_1_s']:.4g} 1/s", (doc["proposed_Kv_1_s"], 0.75), fontsize=8,
                     ha="right", xytext=(-4, 0), textcoords="offset points")
    ax2.axhline(0.0, color="0.5", lw=0.8)
    ax2.axhline(doc["target_damping"], color="0.5", lw=0.8, ls="--")
    ax1.set_ylabel("error of the actuating element [rad]")
    ax2.set_ylabel("least damping ratio [-]")
    ax2.set_xlabel("position loop gain Kv [1/s] (~ position bandwidth [rad/s])")
    s = doc["servo"]
    ax1.set_title(f"servo axis, Kp = {s['Kp']:g} N m s/rad, Tn = {s['Tn']:g} s, "
                  + (f"Ts = {s['Ts']:g} s" if s["Ts"] > 0 else "continuous")
                  + "\nerrors for the paper's run-up and braking and load; unstable gains not drawn", fontsize=10)
    ax2.set_ylim(min(-0.05, float(np.nanmin([np.nanmin(sw[f]["min_damping"]) for f in styles])) - 0.02), 1.0)
    legend_outside(ax1)
    legend_outside(ax2)
    fig.tight_layout()
    return save(fig, path, "--plot")


#: how long after the move the residual is looked for [s]: 14 time constants of the example's slowest
#: closed-loop pole (35 rad/s)
RESIDUAL_WINDOW = 0.4


def residual_study(chain, servo, angle: float, vmax: float, amax: float, window: float = RESIDUAL_WINDOW) -> dict:
    """The motion designs of ``design`` (:func:`torsionchain.motion.design` on ``chain`` with its own
    damping) as position commands of the sampled closed loop: per feedback, per feedforward (the
    file's, and full velocity and torque feedforward) and per profile the residual ``max |e_N|``
    after the move (:func:`torsionchain.servo.residual.residual_after_move`)."""
    from ..motion import design  # noqa: PLC0415
    from ..params import ParameterError  # noqa: PLC0415
    from ..servo.residual import residual_of_commands  # noqa: PLC0415

    if not servo.sampled:
        raise ParameterError("servo.Ts", servo.Ts, "--residual-plot needs the sampled loop (Ts > 0)")
    progress("design --servo --residual-plot: motion designs ...")
    res = design(chain, angle, vmax, amax, n1=None)
    cands = sorted(res.candidates, key=lambda c: c.move_time)
    commands = {c.name: c.profile for c in cands}
    out = {"move": {"angle_rad": angle, "vmax_rad_s": vmax, "amax_rad_s2": amax}, "window_s": window,
           "profiles": [c.name for c in cands], "move_time_s": [c.move_time for c in cands],
           "fixed_end_residual_rad": [float(c.residual.amplitude[res.body]) for c in cands],
           "recommendation": res.recommendation.name, "baseline": res.baseline.name, "loops": []}
    ffs = [("the file's feedforward", servo.ff_velocity, servo.ff_acceleration)]
    if (servo.ff_velocity, servo.ff_acceleration) != (1.0, 1.0):
        ffs.append(("full feedforward", 1.0, 1.0))
    for fb in ("motor", "load"):
        for label, fv, fa in ffs:
            progress(f"design --servo --residual-plot: {fb} feedback, {label} ...")
            s = servo.with_(feedback=fb, ff_velocity=fv, ff_acceleration=fa)
            rs = residual_of_commands(chain, s, commands, window)
            out["loops"].append({"feedback": fb, "feedforward": label, "ff_velocity": fv, "ff_acceleration": fa,
                                 "residual_e_N_rad": [r.residual_rad for r in rs],
                                 "peak_e_N_during_move_rad": [r.peak_rad for r in rs],
                                 "trace": {r.name: _after(r) for r in rs if r.name in (res.baseline.name,
                                                                                        res.recommendation.name,
                                                                                        "cycloidal")}})
    return out


def _after(r) -> dict:
    """``e_N`` of a :class:`~torsionchain.servo.residual.ServoResidual` from a tenth of the window before
    the move's end to the window's end (every sample)."""
    t = r.response.time
    m = t >= r.end_time_s - 0.1 * r.window_s
    return {"t_s": t[m], "e_N_rad": r.response["e_N"][m]}


def _print_residual(doc: dict) -> None:
    print(f"residual vibration of the actuating element after the move (max |e_N| over {doc['window_s']:g} s "
          "after its end, sampled closed loop):")
    for lp in doc["loops"]:
        print(f"  {lp['feedback']} feedback, {lp['feedforward']}:")
        for name, T, r, fe in zip(doc["profiles"], doc["move_time_s"], lp["residual_e_N_rad"],
                                  doc["fixed_end_residual_rad"]):
            print(f"    {name:18s} move {T:.4f} s  residual {r:.3e} rad  (fixed end {fe:.3e} rad)")


def plot_servo_residual(doc: dict, path):
    """Residual ``|e_N|`` after the move per motion design and loop (bars), and ``e_N`` after the move
    for the baseline, the recommendation and the cycloid."""
    from ..plots import _plt, legend_outside, save  # noqa: PLC0415

    plt = _plt()
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(10, 8.5))
    names = doc["profiles"]
    x = np.arange(len(names))
    loops = doc["loops"]
    wdt = 0.8 / (len(loops) + 1)
    ax1.bar(x - 0.4 + wdt / 2, doc["fixed_end_residual_rad"], wdt, color="0.6", label="fixed end (rotor prescribed)")
    for i, lp in enumerate(loops):
        ax1.bar(x - 0.4 + (i + 1.5) * wdt, lp["residual_e_N_rad"], wdt, color=f"C{i}",
                label=f"{'semi' if lp['feedback'] == 'motor' else 'full'} closed loop, {lp['feedforward']}")
    ax1.set_yscale("log")
    ax1.set_xticks(x, [f"{n}\n{t:.3f} s" for n, t in zip(names, doc["move_time_s"])], fontsize=7, rotation=30,
                   ha="right")
    ax1.set_ylabel(f"max |e_N| after the move [rad]\n(window {doc['window_s']:g} s)")
    mv = doc["move"]
    ax1.set_title(f"residual after a move of {mv['angle_rad']:g} rad (vmax {mv['vmax_rad_s']:g} rad/s, "
                  f"amax {mv['amax_rad_s2']:g} rad/s^2),\nthe motion designs of `design` as the position command, "
                  "sampled closed loop (exact at the samples)", fontsize=10)
    legend_outside(ax1)
    styles = {doc["baseline"]: "-", doc["recommendation"]: "--", "cycloidal": ":"}
    lp = next((lp for lp in loops if lp["feedback"] == "motor" and lp["ff_velocity"] == 1.0), loops[0])
    for j, lp2 in enumerate(lp2 for lp2 in loops if lp2["feedforward"] == lp["feedforward"]):
        for name, tr in lp2["trace"].items():
            t0 = doc["move_time_s"][names.index(name)]
            ax2.plot(np.asarray(tr["t_s"]) - t0, tr["e_N_rad"], styles.get(name, "-"), color=f"C{j}", lw=1,
                     label=f"{name}, {'semi' if lp2['feedback'] == 'motor' else 'full'} closed loop")
    ax2.axvline(0.0, color="0.5", lw=0.8)
    ax2.set_xlabel("time after the end of the command [s]")
    ax2.set_ylabel(f"e_N = phi_N - phi_ref [rad]\n({lp['feedforward']})")
    legend_outside(ax2)
    fig.tight_layout()
    return save(fig, path, "--residual-plot")
