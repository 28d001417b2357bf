"""Tests of torsionchain.motion (motion design without residual vibration).

Independent references:
* the core's closed form (``response.transient_error``) and exact steppers (``response.duhamel``,
  ``stepper.simulate``) for the state at the end of the move;
* ``scipy.integrate.solve_ivp`` (Radau, tight tolerances) on the fixed-end equations written out
  here from J, c, b (eq 14), with modal amplitudes from ``scipy.linalg.eigh`` — nothing from
  torsionchain's modal code;
* root searches (``scipy.optimize.brentq``) on residuals of simulated runs.
"""
from __future__ import annotations

import importlib.util
import json
import math
import sys

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import brentq
from hypothesis import given, settings, strategies as st

import torsionchain.motion as D
from torsionchain.motion import verify as motion_verify
from torsionchain.cli import main as cli_main
from torsionchain.modal import modal_analysis
from torsionchain.presets import PAPER_PHYSICAL, preset_chain
from torsionchain.response import duhamel, transient_error
from torsionchain.stepper import simulate
from references import solve_ivp  # noqa: E402 - checked: fails with the solver's message

TWO_PI = 2 * math.pi

# Regression values: read from the code's own output (paper chain, move 90 rad, 30 rad/s, 10 rad/s^2,
# n1 = 1/s) when the design module was written, not derived independently.  They guard against
# unnoticed changes of the ranking; the independent checks are the assertions next to them.
REGRESSION_ZVD_T1_REDUCTION = 5904          # residual theta_2: trapezoid / ZVD-T1 (8.215e-9 rad)
REGRESSION_ZVD_T1_ROBUST_MAX = 0.0244       # max residual ratio over k1 +-10 %, same perturbed chain
REGRESSION_ZVD_T1_ROBUST_MAX_NOMINAL = 0.0356   # ... against the nominal trapezoid's residual
REGRESSION_ZV_ROBUST_MAX = 0.156
REGRESSION_S_CURVE_REDUCTION = 367


# ----------------------------------------------------------------------------- independent helpers
def matrices(chain):
    """Fixed-end M, B, K of eq 14 built here from the chain's J, c, b."""
    J, c, b = chain.J, chain.c, chain.b
    n = len(J) - 1

    def tri(k):
        A = np.zeros((n, n))
        for s in range(n):            # link s joins body s (0 = rotor) and body s+1
            A[s, s] += k[s]
            if s + 1 < n:
                A[s, s] += k[s + 1]
                A[s, s + 1] -= k[s + 1]
                A[s + 1, s] -= k[s + 1]
        return A

    return np.diag(J[1:]), tri(b), tri(c)


def modal_amplitudes(chain, theta, theta_dot):
    """Principal-coordinate free-vibration amplitudes (mass-normalized modes, proportional damping),
    from scipy's eigh: A_m = |z + (z' + n z)/(j k_d)|; returned in theta_body units via the mode shape."""
    M, B, K = matrices(chain)
    w2, Phi = sla.eigh(K, M)
    k = np.sqrt(w2)
    z = Phi.T @ M @ theta
    zd = Phi.T @ M @ theta_dot
    nm = np.diag(Phi.T @ B @ Phi) / 2
    with np.errstate(invalid="ignore"):
        kd = np.sqrt(k**2 - nm**2)            # NaN for an overdamped mode (only mode 1 is used then)
    A = np.hypot(z, (zd + nm * z) / kd)
    return np.abs(Phi) * A[None, :], k, nm


def solve_fixed_end(chain, profile, t_eval_end, rtol=1e-12):
    """theta, theta_dot at the end of the move by solve_ivp (LSODA), segment by segment between the knots."""
    M, B, K = matrices(chain)
    Minv = np.linalg.inv(M)
    Jv = chain.J[1:]
    n = Jv.size
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -Minv @ K
    A[n:, n:] = -Minv @ B
    knots = np.unique(np.concatenate([[0.0], profile.breakpoints(), [t_eval_end]]))
    x = np.zeros(2 * n)
    for a, b in zip(knots[:-1], knots[1:]):
        # eps is smooth inside a segment: evaluate it strictly inside
        def rhs(t, x, a=a, b=b):
            e = float(profile.eps(min(max(t, a + 1e-12 * (b - a)), b - 1e-12 * (b - a))))
            return A @ x + np.concatenate([np.zeros(n), -Minv @ (Jv * e)])

        sol = solve_ivp(rhs, (a, b), x, method="LSODA", jac=lambda t, x: A, rtol=rtol, atol=1e-16)
        assert sol.success
        x = sol.y[:, -1]
    return x[:n], x[n:]


@pytest.fixture(scope="module")
def paper_damped():
    """The paper's chain with n1 = 1/s first-mode decay (lambda = 2 n1 / k1^2)."""
    return D.damped_chain(preset_chain("paper"), 1.0)


@pytest.fixture(scope="module")
def paper_design():
    return D.design(preset_chain("paper"), 90.0, 30.0, 10.0, n1=1.0)


# ----------------------------------------------------------------------------- profiles
def test_profiles_kinematics():
    tr = D.trapezoid_profile(90.0, 30.0, 10.0)
    np.testing.assert_allclose(tr.times, [0.0, 3.0, 6.0])
    np.testing.assert_allclose(tr.dA, [10.0, -20.0, 10.0])
    for prof in (tr, D.trapezoid_profile(2.0, 1.0, 5.0), D.s_curve_profile(tr, 0.3),
                 D.cycloidal_profile(90.0, 30.0, 10.0), tr.shaped(D.zvd(364.6, 0.01)),
                 D.ShapedProfile(D.cycloidal_profile(1.0, 30.0, 10.0), D.zv(50.0, 0.1))):
        t = np.linspace(0, prof.end_time * 1.1, 200001)
        e, w, p = prof.eps(t), prof.w(t), prof.phi(t)
        cum = lambda y: np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))])
        h = t[1] - t[0]
        jump = np.max(np.abs(np.diff(e)))                        # trapezoid rule across a jump: h * jump / 2
        assert np.max(np.abs(cum(e) - w)) < 1e-6 * np.max(np.abs(w)) + 2 * h * jump
        assert np.max(np.abs(cum(w) - p)) < 1e-6 * prof.angle
        assert abs(p[-1] - prof.angle) < 1e-12 * prof.angle and abs(w[-1]) < 1e-12 * np.max(np.abs(w))
        assert e[-1] == 0
        f = prof.scalar_motion()
        for tt in (0.1 * prof.end_time, 0.5 * prof.end_time, 0.77 * prof.end_time, 2 * prof.end_time):
            np.testing.assert_allclose(f(tt), (prof.phi(tt), prof.w(tt), prof.eps(tt)), rtol=1e-12, atol=1e-12)
    # trapezoid with cruise: L = v (ta + tc)
    t2 = D.trapezoid_profile(200.0, 30.0, 10.0)
    assert t2.params["cruise_time_s"] == pytest.approx(200 / 30 - 3)
    assert t2.angle == pytest.approx(200.0)


# ----------------------------------------------------------------------------- closed-form residuals
def test_residual_closed_forms_vs_core_transient(paper_damped):
    """Trapezoid: three closed forms vs the core's closed form (transient_error) state at t_e."""
    system = paper_damped.fixed_end()
    md = modal_analysis(system)
    prof = D.trapezoid_profile(90.0, 30.0, 10.0)
    r = D.residual(system, prof, md)
    cf = D.residual_closed_form(md, prof)
    pc = D.residual_piecewise_constant(md, prof.times, prof.dA)
    np.testing.assert_allclose(cf, r.per_mode, rtol=1e-9, atol=1e-22)
    np.testing.assert_allclose(pc, r.per_mode, rtol=1e-9, atol=1e-22)
    te = prof.end_time
    tr = transient_error(system, prof.piecewise_constant(), np.array([te]))
    r_core = D.residual_from_state(system, tr.theta[0], tr.theta_dot[0], md)
    np.testing.assert_allclose(r_core.per_mode, r.per_mode, rtol=1e-8, atol=1e-20)
    amp_ind, _, _ = modal_amplitudes(paper_damped, tr.theta[0], tr.theta_dot[0])
    np.testing.assert_allclose(amp_ind, r.per_mode, rtol=1e-7, atol=1e-20)
    # the free vibration after t_e really has this amplitude: its peak over one period
    t = te + np.linspace(0, TWO_PI / md.k[0], 20001)
    th2 = transient_error(system, prof.piecewise_constant(), t).theta[:, 1]
    assert np.max(np.abs(th2)) <= r.amplitude[1] * (1 + 1e-9)
    assert np.max(np.abs(th2)) >= r.per_mode[1, 0] * math.exp(-md.decay[0] * TWO_PI / md.k[0]) * (1 - 1e-3)
    # the pulse-pair formula is this residual's first mode
    assert D.pulse_pair_residual(md.k[0], md.decay[0], 3.0, 10.0, md.rho[1, 0]) == pytest.approx(
        r.per_mode[1, 0], rel=1e-9)
    # all masses: amplitude = sum over modes, rss <= amplitude
    assert np.all(r.rss <= r.amplitude) and r.amplitude.shape == (3,)


def test_residual_s_curve_vs_duhamel(paper_damped):
    """Piecewise-linear acceleration with knots on the grid: duhamel is exact for it."""
    system = paper_damped.fixed_end()
    base = D.triangle_profile(10.0, 0.05)
    prof = D.s_curve_profile(base, 0.01)
    h = 1e-5
    t = np.arange(int(round(0.11 / h)) + 1) * h
    tr = duhamel(system, t, prof.eps(t))
    r_ref = D.residual_from_state(system, tr.theta[-1], tr.theta_dot[-1])
    r = D.residual(system, prof)
    np.testing.assert_allclose(r.per_mode, r_ref.per_mode, rtol=1e-7, atol=1e-17)
    th = D.theta_response(system, prof, t)
    np.testing.assert_allclose(th, tr.theta, rtol=0, atol=1e-9 * np.max(np.abs(tr.theta)))


def test_residual_cycloid_vs_simulate(paper_damped):
    """Cycloidal profile: closed form vs the exact first-order-hold stepper on a fine grid."""
    system = paper_damped.fixed_end()
    prof = D.CycloidalProfile(0.05, 0.1)
    h = 2e-6
    t = np.arange(int(round(0.1 / h)) + 1) * h
    sim = simulate(system, t, np.column_stack([prof.eps(t), 0 * t]), hold="foh")
    r_ref = D.residual_from_state(system, sim.x[-1], sim.xdot[-1])
    r = D.residual(system, prof)
    np.testing.assert_allclose(r.per_mode[:, 0], r_ref.per_mode[:, 0], rtol=1e-6)
    np.testing.assert_allclose(r.amplitude, r_ref.amplitude, rtol=1e-4)
    # undamped, exactly at resonance (T = 2 pi / k1): the limit form stays finite and right
    ch0 = preset_chain("paper")
    s0 = ch0.fixed_end()
    k1 = modal_analysis(s0).k[0]
    pr = D.CycloidalProfile(0.05, TWO_PI / k1)
    t = np.linspace(0, pr.T, 40001)
    sim = simulate(s0, t, np.column_stack([pr.eps(t), 0 * t]), hold="foh")
    np.testing.assert_allclose(D.residual(s0, pr).per_mode[:, 0],
                               D.residual_from_state(s0, sim.x[-1], sim.xdot[-1]).per_mode[:, 0], rtol=1e-6)


def test_coupled_damping_residual_uses_complex_modes():
    """Non-proportional damping: the complex-mode residual vs a long simulation's envelope."""
    ch = preset_chain("paper").with_b([40.0, 0.0, 0.0])
    system = ch.fixed_end()
    md = modal_analysis(system)
    assert not md.decoupled
    prof = D.triangle_profile(10.0, 0.05)
    r = D.residual(system, prof, md)
    assert r.method == "complex-modes"
    t = prof.end_time + np.linspace(0, 2 * TWO_PI / md.k[0], 40001)
    th = transient_error(system, prof.piecewise_constant(), t).theta
    assert np.all(np.max(np.abs(th), axis=0) <= r.amplitude * (1 + 1e-9))
    assert np.all(np.max(np.abs(th), axis=0) >= 0.8 * r.per_mode[:, 0])


# ----------------------------------------------------------------------------- zeros of the trapezoid residual
def _sim_mode1_amplitude(chain, tp, eps0=10.0, N=2000):
    """Mode-1 residual amplitude (theta_2) of the pulse pair by stepper.simulate (input held, grid on tp)."""
    system = chain.fixed_end()
    t = np.arange(2 * N + 1) * (tp / N)
    e = np.where(np.arange(t.size) < N, eps0, -eps0)
    e[-1] = 0.0
    sim = simulate(system, t, np.column_stack([e, 0 * t]), hold="zoh")
    amp, k, nm = modal_amplitudes(chain, sim.x[-1], sim.xdot[-1])
    return amp[1, 0]


@pytest.mark.parametrize("n", [1, 2, 3])
def test_trapezoid_zero_at_k1_tp_2pi_n_undamped(n):
    chain = preset_chain("paper")
    k1 = modal_analysis(chain.fixed_end()).k[0]
    d = 1e-7

    def slope(tp):
        return _sim_mode1_amplitude(chain, tp + d) - _sim_mode1_amplitude(chain, tp - d)

    lo, hi = TWO_PI * (n - 0.25) / k1, TWO_PI * (n + 0.25) / k1
    tp_star = brentq(slope, lo, hi, xtol=1e-13)
    assert abs(k1 * tp_star - TWO_PI * n) < 1e-6
    assert _sim_mode1_amplitude(chain, tp_star) < 1e-9 * _sim_mode1_amplitude(chain, TWO_PI * (n + 0.5) / k1)
    np.testing.assert_allclose(D.pulse_pair_minima(k1, 0.0, 3), TWO_PI * np.arange(1, 4) / k1, rtol=1e-14)


@pytest.mark.parametrize("n1,m", [(1.0, 1), (20.0, 1), (20.0, 2)])
def test_damping_shifts_the_minima(n1, m):
    """Damped: no zero; the minimum moves to k_d tp = 2 pi m - atan(n/k_d) + asin(zeta e^{-n tp})
    and its depth is ~ (1 - e^{-n tp})^2 — both against a root search on simulated residuals."""
    chain = D.damped_chain(preset_chain("paper"), n1)
    md = modal_analysis(chain.fixed_end())
    k1, nn = md.k[0], md.decay[0]
    kd = math.sqrt(k1**2 - nn**2)
    d = 1e-7
    slope = lambda tp: _sim_mode1_amplitude(chain, tp + d) - _sim_mode1_amplitude(chain, tp - d)
    tp_sim = brentq(slope, TWO_PI * (m - 0.25) / kd, TWO_PI * (m + 0.25) / kd, xtol=1e-14)
    tp_cf = D.pulse_pair_minima(k1, nn, 1, start=m)[0]
    shift = tp_cf - TWO_PI * m / kd
    assert shift < 0
    assert abs(tp_sim - tp_cf) < max(1e-3 * abs(shift), 2e-10)
    a_min = _sim_mode1_amplitude(chain, tp_sim)
    assert a_min == pytest.approx(D.pulse_pair_residual(k1, nn, tp_cf, 10.0, md.rho[1, 0]), rel=1e-6)
    floor = abs(md.rho[1, 0]) * 10.0 * (1 - math.exp(-nn * tp_cf)) ** 2
    assert floor <= a_min < 1.01 * floor / math.sqrt(1 - (nn / k1) ** 2) + 1e-3 * a_min


# ----------------------------------------------------------------------------- shapers
def test_shaper_impulse_sums_and_design_frequency():
    k, z = 364.6, 0.0274
    shapers = [D.zv(k, z), D.zvd(k, z), D.ei(k, z, 0.05), D.zv(k, z) * D.zv(10243.0, 0.077),
               D.zvd(k, z) * D.zv(10243.0, 0.077), D.ei(k, 0.0, 0.05)]
    for s in shapers:
        assert s.amplitudes.sum() == pytest.approx(1.0, abs=1e-14)
        assert np.all(s.amplitudes > 0) and s.times[0] == 0.0
    zvs, zvds, eis = shapers[:3]
    assert zvs.vibration(k, z) < 1e-14 and zvds.vibration(k, z) < 1e-14
    assert zvs.duration == pytest.approx(math.pi / (k * math.sqrt(1 - z * z)), rel=1e-14)
    # ZVD: zero derivative at the design frequency
    dk = 1e-4 * k
    assert (zvds.vibration(k + dk, z) + zvds.vibration(k - dk, z)) / 2 < 1e-6
    # EI: V = Vtol at the hump with zero slope, zeros either side
    assert eis.vibration(k, z) == pytest.approx(0.05, rel=1e-9)
    assert abs(eis.vibration(k + dk, z) - eis.vibration(k - dk, z)) < 1e-9
    for kz in eis.info["zero_frequencies_rad_s"]:
        assert eis.vibration(kz, z) < 1e-12
    f = np.linspace(0.85, 1.15, 301)
    assert np.max(eis.vibration(f * k, z)) <= 0.05 * (1 + 1e-9)
    # undamped EI is the classical ((1+V)/4, (1-V)/2, (1+V)/4) at 0, T/2, T
    np.testing.assert_allclose(shapers[5].amplitudes, [0.2625, 0.475, 0.2625], rtol=1e-10)
    np.testing.assert_allclose(shapers[5].times, [0, math.pi / k, TWO_PI / k], rtol=1e-10)
    # multi-mode product zeroes both modes
    assert shapers[3].vibration(10243.0, 0.077) < 1e-14 and shapers[3].vibration(k, z) < 1e-14


def test_zv_residual_zero_by_independent_simulation():
    """ZV designed from the modes: mode-1 residual of the shaped move ~0 in a solve_ivp run."""
    chain = D.damped_chain(preset_chain("paper"), 20.0)     # zeta1 = 0.055: the damped form matters
    md = modal_analysis(chain.fixed_end())
    base = D.triangle_profile(10.0, 0.04)
    shaped = base.shaped(D.zv(md.k[0], md.zeta[0]))
    undamped_timing = base.shaped(D.zv(md.k[0], 0.0))
    amps = {}
    for name, prof in (("base", base), ("zv", shaped), ("zv0", undamped_timing)):
        th, thd = solve_fixed_end(chain, prof, prof.end_time)
        amps[name], _, _ = modal_amplitudes(chain, th, thd)
        r = D.residual(chain.fixed_end(), prof, md)
        # modes 2 and 3 are overdamped at this damping: compare mode 1
        np.testing.assert_allclose(r.per_mode[:, 0], amps[name][:, 0], rtol=1e-5, atol=1e-6 * amps["base"][1, 0])
    assert amps["zv"][1, 0] < 1e-7 * amps["base"][1, 0]
    assert amps["zv0"][1, 0] > 1e-2 * amps["base"][1, 0]      # without the damping terms it is not zero


@settings(max_examples=25)
@given(f=st.floats(0.5, 2.0), n1=st.floats(0.0, 30.0), tp=st.floats(0.005, 0.2),
       which=st.sampled_from(["zv", "zvd", "ei"]))
def test_shaping_multiplies_the_residual_by_the_vibration_ratio(f, n1, tp, which):
    """Convolution identity: residual(shaped) = residual(unshaped) x V(k, zeta) of the shaper, per mode."""
    chain = D.with_frequency_scale(D.damped_chain(preset_chain("paper"), n1), f)
    system = chain.fixed_end()
    md = modal_analysis(system)
    base = D.triangle_profile(10.0, tp)
    sh = {"zv": D.zv, "zvd": D.zvd, "ei": D.ei}[which](364.6, 0.01)      # deliberately off-design
    r0 = D.residual(system, base, md).per_mode[1]
    r1 = D.residual(system, base.shaped(sh), md).per_mode[1]
    for m in range(3):
        if md.zeta[m] < 0.99:
            V = sh.vibration(md.k[m], md.zeta[m])
            assert r1[m] == pytest.approx(r0[m] * V, rel=1e-7, abs=1e-13 * r0[0])


# ----------------------------------------------------------------------------- design and targets
def test_design_targets_paper(paper_design):
    """The motion-design targets against the paper's trapezoid (eps0 = 10, tp = 3 s, n1 = 1/s)."""
    res = paper_design
    by = {c.name: c for c in res.candidates}
    base = res.baseline
    assert base.name == "trapezoid"
    np.testing.assert_allclose(base.profile.times, [0, 3, 6])
    np.testing.assert_allclose(base.profile.dA, [10, -20, 10])
    assert res.modal.decay[0] == pytest.approx(1.0, rel=1e-12)
    # baseline residual of theta_2: end state from the core's Fig. 4 transient, amplitudes from scipy's eigh
    r0 = base.residual.amplitude[1]
    tr = transient_error(res.chain.fixed_end(), base.profile.piecewise_constant(), np.array([6.0]))
    amp0, k_eigh, _ = modal_amplitudes(res.chain, tr.theta[0], tr.theta_dot[0])
    assert r0 == pytest.approx(amp0[1].sum(), rel=1e-6)
    t = 6.0 + np.linspace(0, res.T1, 4001)
    late = transient_error(res.chain.fixed_end(), base.profile.piecewise_constant(), t).theta[:, 1]
    assert 0.99 * r0 < np.max(np.abs(late)) <= r0
    rec = res.recommendation
    assert rec.name == "zvd-T1" and rec.rank == 1
    # target 1: residual theta_2 reduced >= 100x, the reduction recomputed the same independent way
    assert rec.reduction >= 100
    te = rec.profile.end_time
    trr = transient_error(res.chain.fixed_end(), rec.profile.piecewise_constant(), np.array([te]))
    amp_r, _, _ = modal_amplitudes(res.chain, trr.theta[0], trr.theta_dot[0])
    assert rec.reduction == pytest.approx(amp0[1].sum() / amp_r[1].sum(), rel=1e-4)
    assert rec.reduction == pytest.approx(REGRESSION_ZVD_T1_REDUCTION, rel=1e-3)
    # target 2: the ZVD timed on T1 = 2 pi/k1 makes the move exactly T1 longer
    assert rec.extension == pytest.approx(res.T1, rel=1e-9)
    assert rec.meets["move_extension"]
    # the ZVD timed on the damped period T_d1 = T1 / sqrt(1 - zeta1^2), zeta1 = n1 / k1 (k1 from eigh)
    zd = by["zvd"]
    assert zd.extension == pytest.approx(res.T1_damped, rel=1e-9)
    zeta1 = 1.0 / k_eigh[0]
    assert zd.extension / res.T1 == pytest.approx(1.0 / math.sqrt(1.0 - zeta1**2), rel=1e-12)
    assert zd.meets["move_extension_damped_period"] and not zd.meets["move_extension"]
    assert zd.reduction == pytest.approx(rec.reduction, rel=1e-5)
    # target 3: at k1 +-10 %, residual <= 5 % of the trapezoid's (the ratio at the band's ends is
    # recomputed independently in test_robustness_numbers_independent)
    assert rec.robust_max <= 0.05 and rec.robust_max == pytest.approx(REGRESSION_ZVD_T1_ROBUST_MAX, abs=5e-4)
    assert rec.robust_max_nominal <= 0.05 and rec.robust_max_nominal == pytest.approx(
        REGRESSION_ZVD_T1_ROBUST_MAX_NOMINAL, abs=5e-4)
    assert rec.meets["robustness"] and rec.meets["residual_reduction"] and rec.meets["all"]
    # the others
    assert by["zv"].meets["residual_reduction"] and by["zv"].robust_max == pytest.approx(
        REGRESSION_ZV_ROBUST_MAX, abs=2e-3)
    assert by["s-curve"].reduction == pytest.approx(REGRESSION_S_CURVE_REDUCTION, rel=0.01)
    assert not by["s-curve"].meets["robustness"]
    assert by["s-curve"].extension == pytest.approx(res.T1, rel=1e-12)
    assert by["ei"].reduction == pytest.approx(1 / 0.05, rel=0.01)   # EI leaves V = vtol = 5 % by design
    assert by["trapezoid-tuned"].reduction < 1.1                     # n1 tp = 3: the minima are shallow
    assert by["cycloidal"].move_time > 7.5 and by["cycloidal"].reduction > 100
    assert by["zvd-zv"].reduction > 1e5
    for c in res.candidates:
        assert c.meets["speed_limit"] and c.meets["acceleration_limit"]


def test_robustness_numbers_independent(paper_design):
    """The robustness ratio at k1 x 0.9 and x 1.1 recomputed with the core's transient_error."""
    res = paper_design
    rec, base = res.recommendation, res.baseline
    for f in (0.9, 1.1):
        j = int(np.argmin(np.abs(res.freq_ratio - f)))
        assert res.freq_ratio[j] == pytest.approx(f, abs=1e-12)
        ch = res.chain.with_b(res.chain.b * f * f)
        from dataclasses import replace

        ch = replace(ch, c=res.chain.c * f * f)
        vals = []
        for prof in (rec.profile, base.profile):
            te = prof.end_time
            tr = transient_error(ch.fixed_end(), prof.piecewise_constant(), np.array([te]))
            amp, _, _ = modal_amplitudes(ch, tr.theta[0], tr.theta_dot[0])
            vals.append(amp[1].sum())
        assert vals[0] / vals[1] == pytest.approx(rec.robust_ratio[j], rel=1e-6)


# ----------------------------------------------------------------------------- CLI
JSON_KEYS = {"chain", "move", "targets", "baseline", "recommendation", "candidates", "frequency_ratio",
             "residual_vs_tp"}
CAND_KEYS = {"rank", "name", "kind", "move_time_s", "extension_s", "extension_over_T1", "residual_rad",
             "residual_all_rad", "residual_per_mode_rad", "reduction", "peak_error_rad", "peak_speed_rad_s",
             "peak_acceleration_rad_s2", "robust_max_ratio", "robust_max_ratio_vs_nominal", "robust_ratio",
             "meets", "parameters"}


def test_cli_design_json_and_plot(capsys, tmp_path):
    png = tmp_path / "design.png"
    rc = cli_main(["design", "--json", "--plot", str(png)])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert JSON_KEYS <= set(doc)
    assert doc["recommendation"] == "zvd-T1" and doc["baseline"] == "trapezoid"
    assert {"angle_rad", "vmax_rad_s", "amax_rad_s2", "n1_1_s", "body"} <= set(doc["move"])
    assert {"natural_frequencies_rad_s", "T1_s", "T1_damped_s", "damping_ratio"} <= set(doc["chain"])
    assert {"tp_s", "residual_rad", "residual_undamped_rad", "zeros_undamped_s", "minima_damped_s"} <= set(
        doc["residual_vs_tp"])
    for c in doc["candidates"]:
        assert CAND_KEYS <= set(c)
    assert [c["rank"] for c in doc["candidates"]] == list(range(1, len(doc["candidates"]) + 1))
    assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*"))                       # atomic write left nothing behind


def test_cli_design_text(capsys):
    assert cli_main(["design", "--angle", "1", "--chain-damping"]) == 0
    out = capsys.readouterr().out
    assert "recommendation:" in out and "zvd" in out and "trapezoid" in out


@pytest.mark.parametrize("argv", [
    ["--angle", "-1"], ["--vmax", "0"], ["--amax", "nan"], ["--n1", "-2"], ["--body", "7"],
    ["--params", "/nonexistent/chain.toml"], ["--preset", "nope"], ["--freq-error", "0.7"],
])
def test_cli_design_bad_input_exit_2(argv, capsys):
    rc = cli_main(["design", "--json"] + argv)
    assert rc == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "Traceback" not in err


def test_cli_integration(capsys):
    from torsionchain import cli

    assert cli.main(["design", "--angle", "-1"]) == 2
    assert cli.main(["design", "--angle", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["move"]["angle_rad"] == 1.0


# ----------------------------------------------------------------------------- backends
def test_physical_params_mapping(paper_damped):
    p = D.physical_params(paper_damped)
    for k in ("J0", "J1", "J2", "J3", "c01", "c12", "c23", "rb1", "rb2"):
        assert p[k] == pytest.approx(PAPER_PHYSICAL[k], rel=1e-12)
    lam = paper_damped.b[0] / paper_damped.c[0]
    for b, c in (("b01", "c01"), ("b12", "c12"), ("b23", "c23")):
        assert p[b] == pytest.approx(lam * PAPER_PHYSICAL[c], rel=1e-9)
    assert D.physical_params(dict(PAPER_PHYSICAL)) == pytest.approx(dict(PAPER_PHYSICAL))


def test_verify_backends_short_move(paper_damped):
    """A short move (0.5 rad): trapezoid vs ZVD on the fixed-end FMU and Exudyn, residuals fitted
    from the backends' samples."""
    md = modal_analysis(paper_damped.fixed_end())
    base = D.trapezoid_profile(0.5, 30.0, 10.0)
    zvd_p = base.shaped(D.zvd(md.k[0], md.zeta[0]), "zvd")
    rb = D.verify_with_backends(paper_damped, base)
    rz = D.verify_with_backends(paper_damped, zvd_p)
    fmu_ok = importlib.util.find_spec("torsionchain.fmu.build") is not None
    for r in (rb, rz):
        ex = r["exudyn"]
        assert ex["available"], ex.get("reason")
        assert ex["rel_diff_vs_exact"] < 2e-3
        if fmu_ok:
            assert r["fmu"]["available"], r["fmu"].get("reason")
            # same held input: the FMU and the core's exact stepper agree to rounding
            assert r["fmu"]["rel_diff_vs_core_same_input"] < 1e-9
        else:
            assert not r["fmu"]["available"]
    cf_b = rb["closed_form"]["residual_rad"]
    assert rb["exudyn"]["residual_fit_rad"] == pytest.approx(cf_b, rel=1e-2)
    assert rb["exudyn"]["residual_fit_rad"] / rz["exudyn"]["residual_fit_rad"] >= 100
    assert rz["exudyn"]["residual_fit_rad"] == pytest.approx(rz["closed_form"]["residual_rad"], rel=0.05)
    if fmu_ok:
        assert rb["fmu"]["residual_fit_rad"] == pytest.approx(cf_b, rel=1e-2)
        assert rb["fmu"]["residual_fit_rad"] / rz["fmu"]["residual_fit_rad"] >= 100


def test_verify_reports_fmu_unavailable(paper_damped, monkeypatch):
    """Without an importable FMU builder the FMU is reported unavailable and Exudyn still runs."""
    monkeypatch.setitem(sys.modules, "torsionchain.fmu.build", None)   # import -> ImportError
    monkeypatch.setattr(motion_verify, "_FMU_CACHE", {})
    prof = D.trapezoid_profile(0.2, 30.0, 10.0)
    r = D.verify_with_backends(paper_damped, prof)
    assert r["fmu"]["available"] is False and "not importable" in r["fmu"]["reason"]
    assert r["exudyn"]["available"]


@pytest.mark.slow
def test_verify_paper_move_both_backends(paper_design):
    """The recommendation (ZVD timed on T1) and the paper's trapezoid on the fixed-end FMU and Exudyn."""
    res = paper_design
    out = {c.name: D.verify_with_backends(res.chain, c.profile) for c in (res.recommendation, res.baseline)}
    rec = res.recommendation.name
    ex_red = out["trapezoid"]["exudyn"]["residual_fit_rad"] / out[rec]["exudyn"]["residual_fit_rad"]
    assert ex_red >= 100
    for name, r in out.items():
        assert r["exudyn"]["rel_diff_vs_exact"] < 5e-3
        f = r["fmu"]
        if not f["available"]:
            assert "not importable" in f["reason"] or "failed" in f["reason"]
            continue
        assert f["rel_diff_vs_core_same_input"] < 1e-8
    if out[rec]["fmu"]["available"]:
        assert out["trapezoid"]["fmu"]["residual_fit_rad"] / out[rec]["fmu"]["residual_fit_rad"] >= 100


@pytest.mark.slow
def test_cli_design_verify(capsys):
    assert cli_main(["design", "--angle", "0.5", "--verify", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    v = doc["verification"]
    assert set(v) == {doc["recommendation"], "trapezoid"}
    for r in v.values():
        assert r["exudyn"]["available"]
        assert {"closed_form", "fmu", "exudyn"} <= set(r)
