"""The plots, read back: axes, scales, labels with units, the series drawn and
where the legend sits.  Every plot function returns its figure; the PNG is read back too.

References are independent of the plotting code: the mode shapes of the paper's three-mass
chain by hand (``conftest.three_mass_by_hand``), the transient from
:func:`torsionchain.response.transient_error` evaluated here, the sweep's table as written.
"""
from __future__ import annotations

import numpy as np
import pytest

from conftest import three_mass_by_hand

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
from matplotlib.image import imread  # noqa: E402

J = np.array([0.6, 2.9e-3, 1.5e-2, 2.7])
C = np.array([8e5, 1.44e6, 1.2e6])


def data_lines(ax):
    """The lines that carry data (not the zero line, the grid or the event markers)."""
    return [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]


def assert_legend_clear_of_data(fig):
    """No data point of any axes is drawn under a legend."""
    fig.canvas.draw()
    for ax in fig.axes:
        leg = ax.get_legend()
        if leg is None:
            continue
        box = leg.get_window_extent()
        for other in fig.axes:
            for ln in data_lines(other):
                xy = other.transData.transform(np.column_stack(ln.get_data()).astype(float))
                inside = ((xy[:, 0] > box.x0) & (xy[:, 0] < box.x1) & (xy[:, 1] > box.y0) & (xy[:, 1] < box.y1))
                assert not inside.any(), f"legend of {ax.get_title()!r} covers {ln.get_label()!r}"


def assert_png(path, fig):
    img = imread(path)
    w, h = fig.get_size_inches() * 120
    assert img.shape[0] == pytest.approx(h, abs=2) and img.shape[1] == pytest.approx(w, abs=2)


# ------------------------------------------------------------------ modes.png
def test_modes_plot_first_component_one_legend_outside(tmp_path):
    from torsionchain.modal import modal_analysis
    from torsionchain.plots import plot_modes
    from torsionchain.presets import preset_chain

    md = modal_analysis(preset_chain("paper").fixed_end())
    fig = plot_modes(md, tmp_path / "modes.png")
    assert_png(tmp_path / "modes.png", fig)
    (ax,) = fig.axes
    assert ax.get_xscale() == "linear" and ax.get_yscale() == "linear"
    assert "first component 1" in ax.get_title() and "= 1" in ax.get_ylabel()
    lines = data_lines(ax)
    assert [ln.get_label().split(":")[0] for ln in lines] == ["mode 1", "mode 2", "mode 3"]
    _, k, H = three_mass_by_hand(J, C)                  # first component 1, by hand
    for m, ln in enumerate(lines):
        x, y = ln.get_data()
        np.testing.assert_array_equal(x, [1, 2, 3])
        np.testing.assert_allclose(y, H[:, m], rtol=1e-9)
        assert f"{k[m]:.5g}" in ln.get_label()
    assert len({ln.get_marker() for ln in lines}) == 3  # each mode its own marker
    assert list(ax.get_xticks()) == [1, 2, 3] and ax.get_xlabel() == "mass s"
    assert_legend_clear_of_data(fig)
    assert ax.get_legend().get_window_extent().x0 >= ax.get_window_extent().x1   # beside the axes


def test_free_system_modes_start_at_mass_zero(tmp_path):
    from torsionchain.modal import modal_analysis
    from torsionchain.plots import plot_modes
    from torsionchain.presets import preset_chain

    fig = plot_modes(modal_analysis(preset_chain("paper").free()), tmp_path / "free.png")
    ax = fig.axes[0]
    x, y = data_lines(ax)[0].get_data()
    assert list(x) == [0, 1, 2, 3] and np.allclose(y, 1.0)     # the rigid rotation
    assert "h_{m0}" in ax.get_ylabel()


# ------------------------------------------------------------------ errors.png
def test_transient_plot_one_panel_per_mass_and_a_zoom(tmp_path):
    from torsionchain.plots import plot_transient
    from torsionchain.presets import preset_chain
    from torsionchain.profiles import trapezoid
    from torsionchain.response import transient_error

    t = np.linspace(0, 2.0, 4001)
    tr = transient_error(preset_chain("paper").fixed_end(), trapezoid(10.0, 0.5, 1.0), t)
    fig = plot_transient(tr, tmp_path / "errors.png", zoom=(0.49, 0.56))
    assert_png(tmp_path / "errors.png", fig)
    axes = np.array(fig.axes).reshape(3, 2)
    for s in range(3):
        full, zoom = axes[s]
        (ln,) = data_lines(full)                        # one series per panel: nothing hides it
        assert ln.get_label() == rf"$\theta_{s + 1}$"
        np.testing.assert_allclose(ln.get_ydata(), tr.theta[:, s] * 1e6)
        assert r"[$\mu$rad]" in full.get_ylabel() and rf"\theta_{s + 1}" in full.get_ylabel()
        (lz,) = zoom.get_lines()
        assert lz.get_xdata().min() >= 0.49 and lz.get_xdata().max() <= 0.56
        assert full.get_yscale() == "linear"
    assert axes[-1, 0].get_xlabel() == "t [s]" and axes[-1, 1].get_xlabel() == "t [s]"
    # each panel scaled to its own mass: theta_1 is not squeezed by theta_3's range
    assert axes[0, 0].get_ylim()[1] < 0.8 * axes[2, 0].get_ylim()[1]


# ------------------------------------------------------------------ fig4.png
def test_fig4_first_mode_does_not_hide_all_modes(tmp_path):
    from torsionchain.paper import plot_fig4, reproduce

    ex = reproduce(n_time=2001)
    fig = plot_fig4(ex, tmp_path / "fig4.png")
    assert_png(tmp_path / "fig4.png", fig)
    top, zoom, diff = fig.axes
    (all_z, first_z) = data_lines(zoom)
    assert "all modes" in all_z.get_label() and "first mode" in first_z.get_label()
    assert all_z.get_linestyle() == "-" and first_z.get_linestyle() == "--"
    assert all_z.get_linewidth() >= 2 * first_z.get_linewidth()        # the wide one stays visible
    assert all_z.get_color() != first_z.get_color()
    (d,) = data_lines(diff)
    tr = ex.transient
    np.testing.assert_allclose(d.get_ydata(), (tr.theta[:, 1] - tr.theta_first_mode[:, 1]) * 1e6, atol=1e-12)
    assert np.abs(d.get_ydata()).max() > 0                              # the difference is drawn, not zero
    for ax in (top, zoom, diff):
        assert "[$\\mu$rad]" in ax.get_ylabel() and ax.get_xlabel() == "t [s]"
    T1 = 2 * np.pi / ex.modal.k[0]
    x = all_z.get_xdata()
    assert x.min() < 3.0 < x.max() and x.max() - x.min() == pytest.approx(6 * T1)
    assert_legend_clear_of_data(fig)


# ------------------------------------------------------------------ sweep.png
def _sweep_table(c, j, tp, psi):
    from torsionchain.sweep import COLUMNS, SweepGrid, closed_form_points
    from torsionchain.presets import preset_chain

    base = preset_chain("paper")
    pts = SweepGrid(np.array(c, float), np.array(j, float), np.array(tp, float), np.array(psi, float)).points()
    cols = list(COLUMNS) + ["k1_rad_s", "residual_rad", "quasi_static_rad", "harmonic_rad"]
    return cols, np.hstack([pts, closed_form_points(pts, base.J, base.c)])


def test_sweep_plot_full_grid(tmp_path):
    from torsionchain.sweep import plot_sweep

    scales = [0.5, 0.75, 1.0, 1.5, 2.0]
    cols, table = _sweep_table(scales, scales, np.linspace(0.05, 1.0, 60), [0.2, 0.4])
    fig = plot_sweep(tmp_path / "sweep.png", cols, table)
    assert_png(tmp_path / "sweep.png", fig)
    left, right = fig.axes
    assert left.get_yscale() == "log" and left.get_xlabel() == "run-up time tp [s]"
    assert left.get_ylabel() == "residual vibration [rad]"
    labels = [ln.get_label() for ln in data_lines(left)]
    assert labels[:2] == ["psi = 0.2", "psi = 0.4"] and "envelope" in labels[2]
    assert right.get_xscale() == "log" and right.get_yscale() == "log" and "[rad]" in right.get_ylabel()
    fig.canvas.draw()
    ticks = [t.get_text() for t in right.get_xticklabels()]
    assert ticks == ["0.5", "0.75", "1", "1.5", "2"]                    # every swept value labelled
    for ax in (left, right):
        assert sum(bool(t.get_text()) for t in ax.get_yticklabels(which="both")) >= 2
    ci = {c: i for i, c in enumerate(cols)}
    for ln, col in zip(data_lines(right), ("c_scale", "J_scale")):
        vals = np.unique(table[:, ci[col]])
        worst = [table[table[:, ci[col]] == v, ci["residual_rad"]].max() for v in vals]
        np.testing.assert_allclose(ln.get_xdata(), vals)
        np.testing.assert_allclose(ln.get_ydata(), worst)
    assert_legend_clear_of_data(fig)


@pytest.mark.parametrize("grid, n_axes", [
    (([1.0], [1.0], np.linspace(0.1, 0.3, 4), [0.4]), 1),      # tp only: no single-point scale panel
    (([1.0], [1.0], [0.5], [0.2, 0.4, 0.6]), 1),                  # psi only
    (([1.0], [1.0], [0.5], [0.4]), 1),                            # one point: said in words
    (([0.5, 2.0], [1.0], [0.5], [0.4]), 1),                       # c only
])
def test_sweep_plot_draws_no_single_point_panel(tmp_path, grid, n_axes):
    from torsionchain.sweep import plot_sweep

    cols, table = _sweep_table(*grid)
    fig = plot_sweep(tmp_path / "s.png", cols, table)
    assert len(fig.axes) == n_axes
    for ax in fig.axes:
        if not ax.axison:
            assert "one design point" in ax.texts[0].get_text()
            continue
        for ln in data_lines(ax):
            assert len(ln.get_xdata()) >= 2, f"{ln.get_label()} is a single point"
        fig.canvas.draw()
        assert sum(bool(t.get_text()) for t in ax.get_yticklabels(which="both")) >= 2
        assert sum(bool(t.get_text()) for t in ax.get_xticklabels(which="both")) >= 2


# ------------------------------------------------------------------ compliance (validation's report)
def test_compliance_plot_loglog_legend_outside(tmp_path):
    from torsionchain.modal import modal_analysis
    from torsionchain.plots import plot_compliance
    from torsionchain.presets import preset_chain

    fx = preset_chain("paper").fixed_end()
    fig = plot_compliance(fx, modal_analysis(fx), tmp_path / "c.png")
    (ax,) = fig.axes
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    assert "[rad/s]" in ax.get_xlabel() and "[rad/(N m)]" in ax.get_ylabel()
    assert len(data_lines(ax)) == 3
    assert_legend_clear_of_data(fig)
