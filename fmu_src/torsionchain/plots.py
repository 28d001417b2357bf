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


def _finish(fig, ax, path, xlabel: str, ylabel: str, title: str, grid_which: str = "major") -> None:
    """Label ``ax``, add its legend and grid, lay the figure out and :func:`save` it."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which=grid_which)
    fig.tight_layout()
    save(fig, path)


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
    _finish(fig, ax, path, "mass s", r"$h_{ms}$ / max $|h_m|$", f"mode shapes, {md.system.kind} system")


def plot_transient(tr, path) -> None:
    """theta_s(t) of a transient (eq 26)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4.2))
    for s in range(tr.theta.shape[1]):
        ax.plot(tr.time, tr.theta[:, s] * 1e6, lw=0.7, label=rf"$\theta_{s + 1}$")
    _finish(fig, ax, path, "t [s]", r"$\theta_s$ [$\mu$rad]", f"transient dynamic error ({tr.method})")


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
    _finish(fig, ax, path, r"$\nu$ [rad/s]", "dynamic compliance [rad/(N m)]",
            "dynamic compliance (eq 22), natural frequencies dashed", grid_which="both")
