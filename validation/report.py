"""The campaign's report: a Markdown summary with every check and its tolerance's reason, the
Exudyn solver/step table, the wall times, and PNG plots (each file written atomically)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..modal import modal_analysis

__all__ = ["result_dict", "write_report", "backends_figure"]


def backends_figure(res):
    """The run-up on the three backends: the whole run as each mass's oscillation envelope (a
    line per sample would be a solid band: 58 Hz over 8 s), a zoom after the first switch with
    every backend, and ``max_s |theta_s - closed form|`` per backend on a log scale."""
    from ..plots import _plt  # noqa: PLC0415
    from .campaign import TP  # noqa: PLC0415

    plt = _plt()
    t = res.series["time"]
    cf = res.series["closed form"]
    fig, axes = plt.subplots(3, 1, figsize=(9, 9.5))
    # 1. the whole run: min/max and mean over windows of three first-mode periods (of the paper's
    # chain, the train plotted), so the mean does not beat with the oscillation
    from ..presets import preset_chain  # noqa: PLC0415

    period = 2 * np.pi / modal_analysis(preset_chain("paper").fixed_end()).k[0]
    w = max(1, int(round(3 * period / max(t[1] - t[0], 1e-12)))) if t.size > 1 else 1
    nwin = t.size // w
    for s in range(cf.shape[1]):
        blk = cf[: nwin * w, s].reshape(nwin, w) * 1e6
        tb = t[: nwin * w].reshape(nwin, w).mean(axis=1)
        line, = axes[0].plot(tb, blk.mean(axis=1), lw=1.0, label=f"theta{s + 1}, mean over 3 T1")
        axes[0].fill_between(tb, blk.min(axis=1), blk.max(axis=1), color=line.get_color(), alpha=0.25, lw=0,
                             label=f"theta{s + 1}, oscillation envelope")
    t_sw = TP if t[-1] > TP else 0.0
    axes[0].axvspan(t_sw - 0.01, t_sw + 0.05, color="0.5", alpha=0.3, lw=0, label="zoom below")
    # 2. a few first-mode periods after the first switching time: the three backends
    styles = {"closed form": ("-", 2.2), "fmu": ("--", 1.2), "exudyn": (":", 1.2)}
    win = (t >= t_sw - 0.01) & (t <= t_sw + 0.05)
    for name, (st, lw) in styles.items():
        if name in res.series:
            th = res.series[name]
            for s in range(th.shape[1]):
                axes[1].plot(t[win], th[win, s] * 1e6, st, lw=lw, label=f"{name}, theta{s + 1}")
    # 3. |difference| per backend, log scale (the FMU is exact, Exudyn converges with its step)
    for name in ("fmu", "exudyn"):
        if name in res.series:
            d = np.max(np.abs(res.series[name] - cf), axis=1)
            d = np.where(d > 0, d, np.nan)          # exact agreement (t = 0) has no place on a log axis
            axes[2].semilogy(t, d, lw=0.8, label=f"{name}: max_s |theta_s - closed form|")
    axes[0].set_ylabel(r"$\theta_s$ [$\mu$rad]")
    axes[1].set_ylabel(r"$\theta_s$ [$\mu$rad], zoom")
    axes[2].set_ylabel("|difference| [rad]")
    axes[2].set_yscale("log")
    for a in axes:
        a.set_xlabel("t [s]")
        a.grid(alpha=0.3)
    axes[0].set_title("run-up and braking: closed form vs FMU vs Exudyn")
    axes[0].legend(fontsize=6, ncol=4, loc="upper center", bbox_to_anchor=(0.5, -0.18))
    axes[1].legend(fontsize=6, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.18))
    axes[2].legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=2)
    fig.tight_layout()
    return fig


def _plot_backends(res, path: Path) -> Path:
    from ..plots import save  # noqa: PLC0415

    save(backends_figure(res), path)
    return path


def result_dict(res, paths=()) -> dict:
    """The ``validate --json`` document: ``passed``, ``checks``, ``exudyn_sweep``, ``wall_time_s``, ``report``."""
    return {"passed": res.passed, "checks": [c.as_dict() for c in res.checks],
            "exudyn_sweep": res.exudyn_sweep, "wall_time_s": res.timings,
            "report": [str(p) for p in paths]}


def write_report(res, out_dir) -> list:
    """Markdown summary and PNG plots, each written atomically.  Returns the paths."""
    from ..files import atomic_write_text  # noqa: PLC0415
    from ..plots import plot_compliance, plot_modes  # noqa: PLC0415
    from .campaign import NU, PSI, physical_chain, physical_params  # noqa: PLC0415

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    lines = ["# torsionchain cross-validation report", "",
             f"Variant: {'quick' if res.quick else 'full'}. Gear trains: the paper-physical preset "
             "(rb1 = 0.04 m, rb2 = 0.12 m, i12 = 3; reduced values equal the paper's chain), checks marked "
             "(i12 = 3), and a second train (rb1 = 0.05 m, rb2 = 0.2 m, i12 = 4; reduced J* = 0.6, 4e-3, "
             "2e-2, 2.0 kg m^2, c* = 6e5, 2e6, 9e5 N m/rad), checks marked (i12 = 4). Each tolerance's source "
             "(Exudyn's convergence between 2h and h, round-off, the quadrature's convergence) is in the "
             "Tolerances section; the plots show the paper's train.", "",
             "| check | backend | max abs error | max rel error | tolerance | passed |",
             "|---|---|---|---|---|---|"]
    for c in res.checks:
        lines.append(f"| {c.name} | {c.backend} | {c.max_abs_error:.3e} | {c.max_rel_error:.3e} | "
                     f"{c.tolerance:.2e} | {'yes' if c.passed else '**NO**'} |")
    lines += ["", "## Tolerances", ""]
    seen = set()
    for c in res.checks:
        key = (c.name, c.backend)
        if key not in seen:
            seen.add(key)
            lines.append(f"- **{c.name}** ({c.backend}): {c.note}")
    lines += ["", "## Exudyn error against solver and step (fixed-end run-up, theta_s vs closed form)", "",
              "| solver | h [s] | k3 h | max rel error | wall time [s] |", "|---|---|---|---|---|"]
    for s in res.exudyn_sweep:
        e = "failed" if s.get("max_rel_error") is None else f"{s['max_rel_error']:.2e}"
        w = "-" if s.get("wall_time_s") is None else f"{s['wall_time_s']:.2f}"
        lines.append(f"| {s['solver']} | {s['step_size_s']:g} | {s['k3_h']:.3f} | {e} | {w} |")
    lines += ["", "## Wall time of each backend", "", "| run | wall time [s] |", "|---|---|"]
    for k, v in res.timings.items():
        lines.append(f"| {k} | {v:.3f} |")
    lines += ["", f"Overall: {'PASSED' if res.passed else 'FAILED'} "
                  f"({sum(c.passed for c in res.checks)}/{len(res.checks)} checks)."]
    md = out / "summary.md"
    atomic_write_text(md, "\n".join(lines) + "\n")
    paths.append(md)

    if "time" in res.series:
        paths.append(_plot_backends(res, out / "theta_backends.png"))
    ch = physical_chain(physical_params(PSI / (2 * np.pi * NU)))
    fx = ch.fixed_end()
    mdd = modal_analysis(fx)
    pth = out / "compliance.png"
    plot_compliance(fx, mdd, pth)
    paths.append(pth)
    pth = out / "modes.png"
    plot_modes(mdd, pth)
    paths.append(pth)
    return paths
