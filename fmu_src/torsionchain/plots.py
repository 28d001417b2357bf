"""PNG plots (matplotlib, Agg backend), written atomically."""
from __future__ import annotations

import numpy as np

from .config import atomic_path

__all__ = ["plot_modes", "plot_transient", "plot_compliance", "save"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, path) -> None:
    """Save a figure as PNG atomically (an interrupted run leaves no half-written file)."""
    plt = _plt()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)


def plot_modes(md, path) -> None:
    """Mode shapes h_m (first component 1) against the mass index."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4))
    n = md.H.shape[0]
    first = 0 if md.system.kind == "free" else 1
    idx = np.arange(first, first + n)
    for m in range(md.n_modes):
        ax.plot(idx, md.H[:, m] / np.abs(md.H[:, m]).max(), "o-", label=f"mode {m + 1}: k = {md.k[m]:.5g} rad/s")
    ax.axhline(0, color="0.5", lw=0.6)
    ax.set_xticks(idx)
    ax.set_xlabel("mass s")
    ax.set_ylabel(r"$h_{ms}$ / max $|h_m|$")
    ax.set_title(f"mode shapes, {md.system.kind} system")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save(fig, path)


def plot_transient(tr, path) -> None:
    """theta_s(t) of a transient (eq 26)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4.2))
    for s in range(tr.theta.shape[1]):
        ax.plot(tr.time, tr.theta[:, s] * 1e6, lw=0.7, label=rf"$\theta_{s + 1}$")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$\theta_s$ [$\mu$rad]")
    ax.set_title(f"transient dynamic error ({tr.method})")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save(fig, path)


def plot_compliance(system, md, path, body: int | None = None, nu=None) -> None:
    """|e_s,r(j nu)| for r = last mass, with the natural frequencies marked."""
    from .response import dynamic_compliance

    plt = _plt()
    r = system.n_dof - 1 if body is None else body
    if nu is None:
        nu = np.geomspace(max(md.k[md.k > 0].min() / 10, 1.0), md.k.max() * 3, 3000)
    e = dynamic_compliance(system, nu)[:, :, r]
    fig, ax = plt.subplots(figsize=(8, 4.2))
    for s in range(e.shape[1]):
        ax.loglog(nu, np.abs(e[:, s]), lw=0.8, label=rf"$|e_{{{s + 1},{r + 1}}}(j\nu)|$")
    for k in md.k:
        if k > 0:
            ax.axvline(k, color="0.6", lw=0.6, ls="--")
    ax.set_xlabel(r"$\nu$ [rad/s]")
    ax.set_ylabel("dynamic compliance [rad/(N m)]")
    ax.set_title("dynamic compliance (eq 22), natural frequencies dashed")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    save(fig, path)
