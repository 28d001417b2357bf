"""The campaign's report: a Markdown summary with every check and its tolerance's reason, the
Exudyn solver/step table, the wall times, and PNG plots (each file written atomically)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..modal import modal_analysis

__all__ = ["result_dict", "write_report"]

def _plot_backends(res, path: Path) -> Path:
    """theta_s(t) of the run-up on the three backends, a zoom after the first switch, and the differences."""
    from ..plots import _plt, save  # noqa: PLC0415
    from .campaign import TP  # noqa: PLC0415

    plt = _plt()
    t = res.series["time"]
    fig, axes = plt.subplots(3, 1, figsize=(9, 9))
    styles = {"closed form": "-", "fmu": "--", "exudyn": ":"}
    # a window of a few first-mode periods after the first switching time, where the
    # three curves can be told apart
    t_sw = TP if t[-1] > TP else 0.0
    win = (t >= t_sw - 0.01) & (t <= t_sw + 0.05)
    for name, st in styles.items():
        if name in res.series:
            th = res.series[name]
            for s in range(th.shape[1]):
                axes[0].plot(t, th[:, s] * 1e6, st, lw=0.8, label=f"{name}, theta{s + 1}")
                axes[1].plot(t[win], th[win, s] * 1e6, st, lw=1.0, label=f"{name}, theta{s + 1}")
    for name in ("fmu", "exudyn"):
        if name in res.series:
            d = res.series[name] - res.series["closed form"]
            for s in range(d.shape[1]):
                axes[2].plot(t, d[:, s] * 1e6, lw=0.7, label=f"{name} - closed form, theta{s + 1}")
    axes[0].set_ylabel(r"$\theta_s$ [$\mu$rad]")
    axes[1].set_ylabel(r"$\theta_s$ [$\mu$rad], zoom")
    axes[2].set_ylabel(r"difference [$\mu$rad]")
    for a in axes:
        a.set_xlabel("t [s]")
    axes[0].set_title("run-up and braking: closed form vs FMU vs Exudyn")
    for a in axes:
        a.grid(alpha=0.3)
        a.legend(fontsize=6, ncol=3)
    fig.tight_layout()
    save(fig, path)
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
             f"Variant: {'quick' if res.quick else 'full'}. Gear train: paper-physical preset "
             "(rb1 = 0.04 m, rb2 = 0.12 m, i12 = 3; reduced values equal the paper's chain).", "",
             "| check | backend | max abs error | max rel error | tolerance | passed |",
             "|---|---|---|---|---|---|"]
    for c in res.checks:
        lines.append(f"| {c.name} | {c.backend} | {c.max_abs_error:.3e} | {c.max_rel_error:.3e} | "
                     f"{c.tolerance:.1e} | {'yes' if c.passed else '**NO**'} |")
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
