"""Plot of a :class:`~torsionchain.motion.ranking.DesignResult` (PNG, atomic)."""
from __future__ import annotations

import numpy as np

from ..response import pole_form
from ._common import TWO_PI
from .ranking import DesignResult
from .residual import theta_response

__all__ = ["plot_design"]


def plot_design(res: DesignResult, path, n_samples: int = 6000) -> None:
    """theta_body(t) of each candidate, residual vs tp, robustness curve (PNG, atomic)."""
    from ..plots import _plt, save

    plt = _plt()
    b = res.body
    system = res.chain.fixed_end()
    pf = pole_form(system, res.modal)
    fig, ax = plt.subplots(2, 2, figsize=(13, 8.5))
    t_base = res.baseline.move_time
    t_hi = max(c.move_time for c in res.candidates if c.kind != "cycloidal") + 3 * res.T1
    t = np.linspace(t_base - 3 * res.T1, t_hi, n_samples)
    for c in res.candidates:
        if c.kind == "cycloidal":
            continue
        th = theta_response(system, c.profile, t, pf)[:, b]
        ax[0, 0].plot((t - t_base) * 1e3, th * 1e6, lw=0.8, label=f"{c.name} (#{c.rank})",
                      ls="--" if c.name.endswith("-zv") or c.name.endswith("-tuned") else "-")
    ax[0, 0].set_xlabel(r"$t - t_e$(trapezoid) [ms]")
    ax[0, 0].set_ylabel(rf"$\theta_{b + 1}$ [$\mu$rad]")
    ax[0, 0].set_title("end of the move: residual vibration")
    ax[0, 0].legend(fontsize=7, ncol=2)
    ax[0, 0].grid(alpha=0.3)
    rec = res.recommendation
    for c in (res.baseline, rec) + tuple(c for c in res.candidates if c.kind == "cycloidal"):
        tt = np.linspace(0, c.move_time + 0.1 * res.baseline.move_time, n_samples)
        ax[0, 1].plot(tt, theta_response(system, c.profile, tt, pf)[:, b] * 1e6, lw=0.7, label=c.name)
    ax[0, 1].set_xlabel("t [s]")
    ax[0, 1].set_ylabel(rf"$\theta_{b + 1}$ [$\mu$rad]")
    ax[0, 1].set_title("whole move")
    ax[0, 1].legend(fontsize=7)
    ax[0, 1].grid(alpha=0.3)
    sc = res.tp_scan
    x = res.modal.k[0] * sc["tp_s"] / TWO_PI
    ax[1, 0].semilogy(x, sc["residual_undamped_rad"], lw=0.8, label="undamped")
    ax[1, 0].semilogy(x, sc["residual_rad"], lw=0.8, label=f"damped (n1 = {res.modal.decay[0]:.3g}/s)"
                      if res.modal.decoupled else "damped (complex modes)")
    ax[1, 0].plot(res.modal.k[0] * sc["minima_damped_s"] / TWO_PI, sc["minima_damped_residual_rad"], "kv", ms=4,
                  label="damped minima (closed form)")
    ax[1, 0].set_xlabel(r"$k_1 t_p / 2\pi$")
    ax[1, 0].set_ylabel(rf"residual $\theta_{b + 1}$, mode 1 [rad]")
    ax[1, 0].set_title(rf"run-up + braking at $\varepsilon_0$ = {sc['eps0_rad_s2']:g} rad/s$^2$: residual vs $t_p$")
    ax[1, 0].legend(fontsize=7)
    ax[1, 0].grid(alpha=0.3, which="both")
    for c in res.candidates:
        if c is res.baseline:
            continue
        ax[1, 1].semilogy(res.freq_ratio, np.maximum(c.robust_ratio, 1e-12), lw=0.8, label=c.name,
                          ls="--" if c.name.endswith("-zv") or c.name.endswith("-tuned") else "-")
    ax[1, 1].axhline(res.targets["robust_ratio_max"], color="k", ls="--", lw=0.7)
    for f in (1 - res.freq_error, 1 + res.freq_error):
        ax[1, 1].axvline(f, color="0.5", ls=":", lw=0.7)
    ax[1, 1].set_xlabel(r"actual $k_1$ / design $k_1$")
    ax[1, 1].set_ylabel("residual / trapezoid residual (same chain)")
    ax[1, 1].set_title("robustness to a frequency error")
    ax[1, 1].legend(fontsize=7, ncol=2)
    ax[1, 1].grid(alpha=0.3, which="both")
    fig.tight_layout()
    save(fig, path)
