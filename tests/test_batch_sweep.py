"""The batch path and the closed-form sweep against independent computations."""
import numpy as np
import pytest

from torsionchain.chain import Chain
from torsionchain.modal import modal_analysis
from torsionchain.params import Damping, GearTrain
from torsionchain.presets import preset_chain
from torsionchain.profiles import trapezoid
from torsionchain.response import batch_response, transient_error
from torsionchain.stepper import simulate
from torsionchain.sweep import SweepGrid, closed_form_points, parse_range


def _paper(lam_n1=True):
    ch = preset_chain("paper")
    k1 = modal_analysis(ch.fixed_end()).k[0]
    return ch.with_damping(Damping("proportional", lam=2 / k1**2)), k1


@pytest.mark.parametrize("hold", ["zoh", "foh"])
def test_batch_equals_exact_stepper(hold):
    ch, _ = _paper()
    t = np.arange(20001) * 1e-5
    eps = 10 * np.sin(40 * t) + 3.0
    mn = -5 + np.cos(300 * t)
    th, thd = batch_response(ch.fixed_end(), t, eps, M_N=mn, rates=True, hold=hold)
    ref = simulate(ch.fixed_end(), t, np.c_[eps, mn], hold=hold)
    assert np.abs(th - ref.x).max() <= 1e-9 * np.abs(ref.x).max()
    assert np.abs(thd - ref.xdot).max() <= 1e-9 * np.abs(ref.xdot).max()


def test_batch_nonproportional_damping():
    ch = preset_chain("paper").with_b([10.0, 50.0, 1.0])
    t = np.arange(5001) * 1e-5
    eps = np.where(t < 0.02, 10.0, -10.0)
    th = batch_response(ch.fixed_end(), t, eps, hold="zoh")
    ref = simulate(ch.fixed_end(), t, np.c_[eps, 0 * t], hold="zoh")
    assert np.abs(th - ref.x).max() <= 1e-10 * np.abs(ref.x).max()


def test_batch_zoh_is_exact_for_the_paper_trapezoid():
    ch, _ = _paper()
    t = np.arange(700001) * 1e-5       # 7 s: run-up, braking, rest
    prof = trapezoid(10.0, 3.0)
    th = batch_response(ch.fixed_end(), t, prof.eps(t), hold="zoh")
    ref = transient_error(ch.fixed_end(), prof, t[::50]).theta
    assert np.abs(th[::50] - ref).max() <= 1e-9 * np.abs(ref).max()


def test_closed_form_sweep_matches_transient_solution():
    base = preset_chain("paper")
    pts = np.array([[1.0, 1.0, 0.5, 0.0], [2.0, 0.5, 0.1, 0.0], [0.7, 1.3, 0.037, 0.0], [1.0, 1.0, 0.3, 0.02]])
    res = closed_form_points(pts, base.J, base.c, speed=30.0)
    for (cs, js, tp, psi), row in zip(pts, res):
        ch = Chain.reduced(np.r_[base.J[0], base.J[1:] * js], base.c * cs)
        k1 = np.sqrt(np.linalg.eigvalsh(np.diag(1 / np.sqrt(ch.J[1:])) @ ch.fixed_end().K
                                        @ np.diag(1 / np.sqrt(ch.J[1:])))[0])
        assert row[0] == pytest.approx(k1, rel=1e-12)
        chd = ch.with_damping(Damping("proportional", lam=psi / (2 * np.pi * k1)))
        t = np.linspace(2 * tp, 2 * tp + 2 * np.pi / k1, 20001)
        tr = transient_error(chd.fixed_end(), trapezoid(30 / tp, tp), t)
        # right after braking the first mode dominates; the sum over modes bounds the peak
        assert row[1] == pytest.approx(np.abs(tr.theta[:, 1]).max(), rel=5e-3)


def test_trapezoid_residual_zero_at_k1_tp_2pi():
    base = preset_chain("paper")
    k1 = modal_analysis(base.fixed_end()).k[0]
    tp0 = 2 * np.pi * 5 / k1
    tps = np.linspace(tp0 * 0.98, tp0 * 1.02, 2001)
    pts = np.column_stack([np.ones_like(tps), np.ones_like(tps), tps, np.zeros_like(tps)])
    res = closed_form_points(pts, base.J, base.c)[:, 1]
    i = np.argmin(res)
    # the higher modes' small residuals shift the minimum of the sum slightly off mode 1's zero
    assert tps[i] == pytest.approx(tp0, rel=5e-4)
    assert res[i] < 1e-2 * res.max()   # what remains there is the modes 2 and 3


def test_sweep_grid_validation():
    from torsionchain.params import ParameterError

    with pytest.raises(ParameterError, match="tp"):
        SweepGrid(np.array([1.0]), np.array([1.0]), np.array([-1.0]), np.array([0.4]))
    with pytest.raises(ParameterError, match="c_scale"):
        parse_range("c_scale", "1:x:3")


def test_fmu_point_parameters_match_the_closed_form_grid():
    """The FMU evaluator's design point (scaled four-mass parameters, b = lambda c) against the
    closed-form evaluator's stacked eigenproblem: the same k1, and zeta_1 = psi / (4 pi)."""
    from torsionchain.presets import PAPER_PHYSICAL
    from torsionchain.sweep import _point_params

    base = preset_chain("paper")
    for cs, js, psi in ((1.0, 1.0, 0.4), (2.0, 0.5, 0.2), (0.7, 1.6, 0.6)):
        p, k1 = _point_params(PAPER_PHYSICAL, cs, js, psi)
        ref = closed_form_points(np.array([[cs, js, 1.0, psi]]), base.J, base.c)[0, 0]
        assert k1 == pytest.approx(ref, rel=1e-10)
        md = modal_analysis(Chain.from_train(GearTrain.four_mass(**p)).fixed_end())
        assert md.zeta[0] == pytest.approx(psi / (4 * np.pi), rel=1e-9)


def test_sweep_cli_bad_workers_exits_2(capsys):
    from torsionchain.cli import main

    assert main(["sweep", "--workers", "0"]) == 2
    assert capsys.readouterr().err.startswith("error: workers = 0")


def test_sweep_cli_on_dask(tmp_path):
    from torsionchain.cli import main

    out = tmp_path / "s.csv"
    rc = main(["sweep", "--c-scale", "1", "--J-scale", "1", "--tp", "0.1:1:50", "--psi", "0.4",
               "--workers", "1", "--out", str(out), "--plot", str(tmp_path / "s.png")])
    assert rc == 0
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape == (50, 8)
    assert (tmp_path / "s.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_fmu_sweep_matches_closed_form_sweep(tmp_path):
    """The FMU evaluator (fixed-end FMU per worker process) against the closed-form evaluator."""
    pytest.importorskip("pythonfmu")
    from torsionchain.fmu.build import build_all
    from torsionchain.sweep import run_sweep

    fmu = {p.stem: p for p in build_all(tmp_path)}["GearTrainFixedEnd"]
    grid = SweepGrid(np.array([1.0]), np.array([0.8, 1.2]), np.array([0.05, 0.1, 0.2]), np.array([0.4]))
    _, t_fmu, _ = run_sweep(grid, "fmu", n_workers=1, fmu_path=fmu, progress=False)
    _, t_cf, _ = run_sweep(grid, "closed-form", n_workers=1, progress=False)
    np.testing.assert_array_equal(t_fmu[:, :4], t_cf[:, :4])
    # FMU: first-mode amplitude from the state after braking (1 ms steps, switch on the grid);
    # closed form: the sum over the modes (modes 2 and 3 add ~1e-3 relative)
    np.testing.assert_allclose(t_fmu[:, 4], t_cf[:, 5], rtol=5e-3)


def test_batch_undamped_chain_vs_closed_form():
    """No damping at all (no decaying recursion): the batch path still equals eq 26."""
    fx = preset_chain("paper").fixed_end()
    t = np.arange(400001) * 1e-5
    prof = trapezoid(10.0, 1.0)
    th = batch_response(fx, t, prof.eps(t), hold="zoh")
    ref = transient_error(fx, prof, t[::97]).theta
    assert np.abs(th[::97] - ref).max() <= 1e-9 * np.abs(ref).max()
