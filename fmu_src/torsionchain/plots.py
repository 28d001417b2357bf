"""PNG plots (matplotlib, Agg backend), written atomically (:func:`save`).

Every plot function returns its (closed) :class:`matplotlib.figure.Figure`, so that a test can
read back what was drawn: axes, scales, labels with units, the series and the legend's place.
Legends sit outside the data (beside the axes, or where a test finds no data point under them).
"""
from __future__ import annotations

import numpy as np

from .files import atomic_write_bytes

__all__ = ["plot_modes", "plot_transient", "plot_compliance", "save", "legend_outside", "label_log_axis"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, path, field: str = "path"):
    """Save a figure as PNG atomically (an interrupted run leaves no half-written file, the mode
    is the usual one, links are written through: :func:`~torsionchain.files.atomic_path`).

    Returns the figure (closed: no longer shown, still readable)."""
    import io  # noqa: PLC0415

    plt = _plt()
    buf = io.BytesIO()                 # rendered first: a pipe or /dev/stdout cannot seek
    try:
        fig.savefig(buf, dpi=120, format="png")
    finally:
        plt.close(fig)
    atomic_write_bytes(path, buf.getvalue(), field)
    return fig


def legend_outside(ax, **kw) -> None:
    """The legend to the right of ``ax``, outside the data (the figure is laid out around it)."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8, **kw)


def label_log_axis(axis) -> None:
    """A log axis that spans less than about two decades gets its minor ticks labelled too, so
    that no axis is left with one label (or none)."""
    from matplotlib.ticker import LogFormatterSciNotation  # noqa: PLC0415

    axis.set_minor_formatter(LogFormatterSciNotation(labelOnlyBase=False, minor_thresholds=(2.0, 1.2)))


def plot_modes(md, path):
    """Mode shapes ``h_m`` against the mass index, normalised as ``modal --json`` reports them:
    first component 1 (eq 16: ``h_m1 = 1``); the plot says so."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4.2))
    n = md.H.shape[0]
    first = 0 if md.system.kind == "free" else 1
    idx = np.arange(first, first + n)
    markers = "osD^v<>p*h"
    for m in range(md.n_modes):
        ax.plot(idx, md.H[:, m], marker=markers[m % len(markers)], lw=1.2,
                label=f"mode {m + 1}: k = {md.k[m]:.5g} rad/s")
    ax.axhline(0, color="0.5", lw=0.6)
    ax.set_xticks(idx)
    ax.set_xlabel("mass s")
    ax.set_ylabel(rf"$h_{{ms}}$ [-] (normalised: $h_{{m{first}}}$ = 1)")
    ax.set_title(f"mode shapes, {md.system.kind} system (first component 1, as in modal --json)")
    ax.grid(alpha=0.3)
    legend_outside(ax)
    fig.tight_layout()
    return save(fig, path)


def plot_transient(tr, path, zoom=None):
    """``theta_s(t)`` of a transient (eq 26), one panel per mass (their scales differ, so none
    hides another).  ``zoom=(t0, t1)``: a second column with that window, where the oscillation
    the full panels draw as a band is resolved."""
    plt = _plt()
    n = tr.theta.shape[1]
    ncol = 1 if zoom is None else 2
    fig, axes = plt.subplots(n, ncol, figsize=(8 + 4 * (ncol - 1), 1.9 + 1.5 * n), sharex="col",
                             squeeze=False, width_ratios=(2, 1)[:ncol])
    for s in range(n):
        ax = axes[s, 0]
        ax.plot(tr.time, tr.theta[:, s] * 1e6, lw=0.7, color=f"C{s}", label=rf"$\theta_{s + 1}$")
        ax.set_ylabel(rf"$\theta_{s + 1}$ [$\mu$rad]")
        if zoom is not None:
            az = axes[s, 1]
            w = (tr.time >= zoom[0]) & (tr.time <= zoom[1])
            az.plot(tr.time[w], tr.theta[w, s] * 1e6, lw=1.0, color=f"C{s}")
            az.set_ylabel(rf"$\theta_{s + 1}$ [$\mu$rad]")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    axes[0, 0].set_title(f"transient dynamic error of masses 1..{n} ({tr.method})", fontsize=10)
    if zoom is not None:
        axes[-1, 1].set_xlabel("t [s]")
        axes[0, 1].set_title(f"zoom {zoom[0]:.3f}..{zoom[1]:.3f} s (shaded left)", fontsize=10)
        for ax in axes[:, 0]:
            ax.axvspan(zoom[0], zoom[1], color="0.5", alpha=0.25, lw=0)
    fig.tight_layout()
    return save(fig, path)


def plot_compliance(system, md, path, body: int | None = None, nu=None):
    """|e_s,r(j nu)| for r = last mass, with the natural frequencies marked."""
    from .response import dynamic_compliance

    plt = _plt()
    r = system.n_dof - 1 if body is None else body
    if nu is None:
        nu = np.geomspace(max(md.k[md.k > 0].min() / 10, 1.0), md.k.max() * 3, 3000)
    e = dynamic_compliance(system, nu)[:, :, r]
    fig, ax = plt.subplots(figsize=(8.5, 4.2))
    for s in range(e.shape[1]):
        ax.loglog(nu, np.abs(e[:, s]), lw=0.8, label=rf"$|e_{{{s + 1},{r + 1}}}(j\nu)|$")
    for k in md.k:
        if k > 0:
            ax.axvline(k, color="0.6", lw=0.6, ls="--")
    ax.set_xlabel(r"$\nu$ [rad/s]")
    ax.set_ylabel("dynamic compliance [rad/(N m)]")
    ax.set_title("dynamic compliance (eq 22), natural frequencies dashed")
    ax.grid(alpha=0.3, which="both")
    legend_outside(ax)
    fig.tight_layout()
    return save(fig, path)
