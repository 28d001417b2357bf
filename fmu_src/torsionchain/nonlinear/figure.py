"""The backlash figure: θ_s through a speed reversal with and without backlash.

:func:`plot_reversal` draws the actuator's deformation ``theta3`` (and the mesh deflection) of
the run-up and braking with the linear chain (exact stepper) and with a mesh gap (exact
piecewise solver), and, when given, the Exudyn run of the same case as markers.  matplotlib is
imported inside the function only.
"""
from __future__ import annotations

import numpy as np

from ..chain import Chain
from ..profiles import trapezoid
from .links import Backlash
from .model import NonlinearChain
from .simulate import simulate

__all__ = ["plot_reversal", "reversal_runs"]


def reversal_runs(chain: Chain, gap: float = 1e-4, eps0: float = 10.0, tp: float = 0.1, t_end: float = 0.2,
                  dt: float = 1e-4):
    """``(linear, backlash)`` TimeResponses of the run-up and braking (start at rest, in contact)."""
    prof = trapezoid(eps0, tp, 2 * tp)
    t = np.linspace(0.0, t_end, int(round(t_end / dt)) + 1)
    lin = simulate(NonlinearChain(chain), t, prof)
    model = NonlinearChain(chain, Backlash(mesh=gap))
    x0 = np.zeros(2 * chain.n_bodies)
    x0[2] = x0[3] = -model.half_gap[1]
    nl = simulate(model, t, prof, x0=x0, mode0=(1, -1, 1, 1))
    return lin, nl, model


def plot_reversal(path, chain: Chain, gap: float = 1e-4, exudyn=None, fmu=None, **kw):
    """Write the figure to ``path``.

    Parameters
    ----------
    chain : Chain
        The reduced chain (the ``paper-physical`` preset with damping, say).
    exudyn : dict, optional
        ``{"t": (n,), "theta": (n, 3)}``: Exudyn's run of the same case (reduced ``theta_1..3``).
    fmu : dict, optional
        The same for the fixed-end FMU's run (its communication points).
    """
    import matplotlib  # noqa: PLC0415 - plotting is optional

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    lin, nl, model = reversal_runs(chain, gap, **kw)
    g = model.half_gap[1]
    fig, (ax, axm, ax2) = plt.subplots(3, 1, figsize=(8, 8), sharex=True,
                                       gridspec_kw=dict(height_ratios=[3, 1.8, 1.0]))
    t = lin.time
    ax.plot(t, 1e3 * lin["theta3"], color="0.4", lw=1.5, label="linear chain (exact stepper)")
    ax.plot(t, 1e3 * nl["theta3"], color="C0", lw=1.5, label=f"mesh gap {gap * 1e6:.0f} µm (exact piecewise)")
    opened = [e["time"] for e in nl.info["events"] if e["element"] == "mesh" and e["after"] == 0]
    sel = t <= (opened[0] if opened else t[-1])
    ax.plot(t[sel], 1e3 * (lin["theta3"][sel] - g), color="C2", lw=1.0, ls="--",
            label="linear shifted by half the gap (exact while the mesh stays closed)")

    if exudyn is not None:
        te, th = np.asarray(exudyn["t"]), np.asarray(exudyn["theta"])
        step = max(1, te.size // 120)
        ax.plot(te[::step], 1e3 * th[::step, 2], "o", ms=3.5, mfc="none", color="C3",
                label="Exudyn, physical axes, RK44")
    if fmu is not None:
        tf, thf = np.asarray(fmu["t"]), np.asarray(fmu["theta"])
        sf = max(1, tf.size // 70)
        ax.plot(tf[::sf], 1e3 * thf[::sf, 2], "x", ms=4, color="C4",
                label=f"GearTrainFixedEnd FMU, fmpy, h = {tf[1] - tf[0]:g} s")
    for e in nl.info["events"]:
        if e["element"] == "mesh" and e["after"] != 0:
            ax.axvline(e["time"], color="C1", lw=0.6, alpha=0.6)
    ax.set_ylabel("θ3 = φ3 − φ0 [mrad, motor axis]")
    ax.set_title("Run-up and braking: θ3 through the reversal (orange lines: mesh closings)")
    ax.legend(fontsize=8, loc="upper left", framealpha=0.9)
    ax.grid(alpha=0.3)
    axm.plot(t, 1e3 * (nl["theta2"] - nl["theta1"]), color="C0")
    if exudyn is not None:
        axm.plot(te[::step], 1e3 * (th[::step, 1] - th[::step, 0]), "o", ms=3, mfc="none", color="C3")
    if fmu is not None:
        axm.plot(tf[::sf], 1e3 * (thf[::sf, 1] - thf[::sf, 0]), "x", ms=3.5, color="C4")
    for y, name in ((g, "coast flank (+1)"), (-g, "drive flank (-1)")):
        axm.axhline(1e3 * y, color="k", lw=0.7, ls=":")
        axm.text(t[-1], 1e3 * y, name + " ", fontsize=7, ha="right", va="bottom" if y > 0 else "top")
    axm.set_ylabel("mesh φ2 − φ1\n[mrad, motor axis]")
    axm.grid(alpha=0.3)
    ax2.step(t, nl["mesh_contact"], where="post", color="C0")
    ax2.set_yticks([-1, 0, 1], ["drive −1", "gap 0", "coast +1"])
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("mesh contact")
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path
