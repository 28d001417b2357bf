"""Plots of a co-simulation run and of a convergence study (PNG, via :mod:`torsionchain.plots`)."""
from __future__ import annotations

import numpy as np

from ..timeresp import TimeResponse

__all__ = ["plot_run", "plot_convergence"]

_PANELS = (("gear.w0", 1.0, r"$\omega_0$", "rotor speed [rad/s]"),
           ("motor.M0", 1.0, r"$M_0$", "drive torque [N m]"),
           ("gear.err3", 1e6, r"err$_3 = q_3 - q_0/i_{12}$", r"dynamic error [$\mu$rad]"))


def _title(result: TimeResponse) -> str:
    engine = result.info.get("engine", "")
    system = result.info.get("system") or {}
    drive = system.get("motor_type") or ("ServoDrive" if "servo" in system else "")
    title = f"{drive} + GearTrainTorque, {engine}"
    return title + (f", h = {system['step']:g} s" if "step" in system else "")


def plot_run(result: TimeResponse, path, reference: TimeResponse | None = None) -> None:
    """Rotor speed (and its set value), drive torque and the dynamic error err3 of the actuating
    element against time; ``reference`` (the monolithic solution) dotted."""
    from ..plots import _plt, save  # noqa: PLC0415

    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for ax, (sig, scale, label, ylabel) in zip(axes, _PANELS):
        ax.plot(result.time, result[sig] * scale, lw=1.0 if scale == 1.0 else 0.8,
                label=label + (f" ({result.info.get('engine', '')})" if sig == "gear.w0" else ""))
        if sig == "gear.w0" and "motor.w_set" in result:
            ax.plot(result.time, result["motor.w_set"], "k--", lw=0.8, label=r"$\omega_{set}$")
        if reference is not None:
            ax.plot(reference.time, reference[sig] * scale, ":", lw=1.2, label="monolithic")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(_title(result), fontsize=10)
    fig.tight_layout()
    save(fig, path)


def plot_convergence(study, path) -> None:
    """Relative error against the communication step, per engine and signal (log-log), with
    slopes 1 and 2 for comparison."""
    from ..plots import _plt, save  # noqa: PLC0415

    plt = _plt()
    fig, axes = plt.subplots(1, len(study.signals), figsize=(4.2 * len(study.signals), 4), squeeze=False)
    h = np.array(study.steps)
    for ax, s in zip(axes[0], study.signals):
        for e in study.engines:
            ax.loglog(h, study.errors[e][s], "o-", label=f"{e} (order {study.orders[e][s]:.2f})")
        e0 = study.errors[study.engines[0]][s][0]
        for p, ls in ((1, "--"), (2, ":")):
            ax.loglog(h, e0 * (h / h[0]) ** p, "k" + ls, lw=0.7, label=f"slope {p}")
        ax.set_xticks(h, [f"{v:.3g}" for v in h], fontsize=7)
        ax.minorticks_off()
        ax.set_xlabel("communication step h [s]")
        ax.set_ylabel(f"max rel. error of {s}")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    exact = study.reference.info.get("engine") == "exact-sampled"
    fig.suptitle("co-simulation vs the exact sampled closed loop" if exact else "co-simulation vs monolithic solve_ivp",
                 fontsize=10)
    fig.tight_layout()
    save(fig, path)
