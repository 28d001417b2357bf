"""Closed-form responses (response.py, eqs 21-27) against independent references.

References: Holzer's transfer method and Cramer's rule written out (frequency domain), the
equation of motion itself (the harmonic steady state is plugged into it), exact rational statics,
scipy's Radau solver, the first mode integrated by hand, and -- as a second method of the library
-- the exact stepper.
"""
from __future__ import annotations


import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from conftest import (chain_of, fixed_end_forcing, fixed_end_matrices, flexibility, reduced_chains,
                      state_matrix, three_mass_by_hand)
from references import exact_static, holzer_compliance, holzer_response, solve_ivp, two_dof_compliance_by_hand
from torsionchain.chain import Chain
from torsionchain.modal import modal_analysis
from torsionchain.params import Damping, Load
from torsionchain.profiles import PiecewiseConstantAcceleration, trapezoid
from torsionchain.response import (duhamel, dynamic_compliance, dynamic_compliance_modal, frequency_response,
                                   harmonic_error, kinematic_transfer, static_error, transient_error)
from torsionchain.stepper import simulate

pytestmark = [pytest.mark.filterwarnings("ignore:eigenvalue spread:RuntimeWarning"),
              pytest.mark.filterwarnings("ignore:a mode has a first component:RuntimeWarning")]


def direct_compliance(J, c, b, nu):
    """``(C - nu^2 J + j nu B)^-1`` with the matrices written in the test (numpy inv).

    The same formula as :func:`dynamic_compliance`: used only as the reference of the *modal*
    sum (another method), never of ``dynamic_compliance`` itself.
    """
    Jm, Bm, Cm = fixed_end_matrices(J, c, b)
    return np.array([np.linalg.inv(Cm - w**2 * Jm + 1j * w * Bm) for w in np.atleast_1d(nu)])


def probe_frequencies(k):
    """0, below, between and above the natural frequencies.

    The points between are ``k_m^0.4 k_{m+1}^0.6``, not the geometric midpoints: in symmetric
    chains (J = 1, 1, 1; c = c, c) the midpoint is exactly a resonance of a sub-chain, where
    Holzer's recursion divides 0 by 0.
    """
    mids = k[:-1] ** 0.4 * k[1:] ** 0.6
    return np.concatenate([[0.0, 0.3 * k[0]], mids, [3.0 * k[-1]]])


def slowest_period(J, c):
    Jm, _, Cm = fixed_end_matrices(J, c)
    lam = np.linalg.eigvalsh(np.diag(1 / np.sqrt(np.diag(Jm))) @ Cm @ np.diag(1 / np.sqrt(np.diag(Jm))))
    return 2 * np.pi / np.sqrt(lam[0]), np.sqrt(lam)


# ------------------------------------------------------------------ frequency domain (eqs 21-23)
@given(reduced_chains())
def test_modal_compliance_equals_direct_solve_or_refuses(sample):
    J, c, b, kind = sample
    fx = chain_of(sample).fixed_end()
    md = modal_analysis(fx)
    nu = probe_frequencies(md.k)
    e_ref = holzer_compliance(J, c, b, nu)                 # Holzer's method, not a matrix inverse
    e_lib = dynamic_compliance(fx, nu)
    scale = np.abs(e_ref).max(axis=(1, 2))[:, None, None]
    np.testing.assert_allclose(e_lib, e_ref, rtol=0, atol=1e-9 * scale.max())
    # reciprocity (Maxwell-Betti): e_sr = e_rs
    np.testing.assert_allclose(e_lib, np.swapaxes(e_lib, 1, 2), rtol=0, atol=1e-12 * scale.max())
    if kind == "general" and len(c) >= 2:
        assert not md.decoupled
        with pytest.raises(ValueError, match="couples the modes"):
            dynamic_compliance_modal(md, nu)
    else:
        assert md.decoupled
        e_mod = dynamic_compliance_modal(md, nu)
        assert np.all(np.abs(e_mod - e_ref) <= 1e-8 * scale)


@given(reduced_chains(min_bodies=2, max_bodies=3), st.floats(0.0, 3.0))
def test_compliance_one_and_two_dof_closed_form(sample, ratio):
    """1 dof: ``e = 1 / (c1 - nu^2 J1 + j nu b1)``; 2 dof: Cramer's rule (references.py)."""
    J, c, b, _ = sample
    fx = chain_of(sample).fixed_end()
    k_top = np.sqrt((c[0] + (c[1] if len(c) > 1 else 0.0)) / J[1:].min()) * 1.3
    nu = ratio * k_top
    e = dynamic_compliance(fx, nu)[0]
    ref = (np.array([[1.0 / (c[0] - nu**2 * J[1] + 1j * nu * b[0])]]) if len(c) == 1
           else two_dof_compliance_by_hand(J, c, b, nu))
    np.testing.assert_allclose(e, ref, rtol=0, atol=1e-10 * np.abs(ref).max())


@given(reduced_chains())
def test_kinematic_transfer_and_static_limit(sample):
    J, c, b, _ = sample
    fx = chain_of(sample).fixed_end()
    nu = probe_frequencies(modal_analysis(fx).k)
    sig = kinematic_transfer(fx, nu)
    # sigma = e J 1 (eq 23): the response to the loads J 1, by Holzer's method
    ref = np.array([holzer_response(J, c, b, w, J[1:]) for w in nu])
    np.testing.assert_allclose(sig, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
    # nu = 0: each link carries the inertia beyond it, sigma_s(0) = sum_{i<=s} (sum_{j>=i} J_j) / c_i
    beyond = np.cumsum(J[1:][::-1])[::-1]
    np.testing.assert_allclose(sig[0].real, np.cumsum(beyond / c), rtol=1e-9)
    fr = frequency_response(fx, nu)
    np.testing.assert_allclose(fr.sigma, sig, rtol=1e-14)
    np.testing.assert_allclose(fr.e, dynamic_compliance(fx, nu), rtol=1e-14)


# ------------------------------------------------------------------ static and harmonic (eq 24)
@given(reduced_chains(), st.floats(-100, 100), st.integers(0, 2**31))
def test_static_error_closed_form(sample, M30, seed):
    J, c, b, _ = sample
    fx = chain_of(sample).fixed_end()
    M = np.r_[np.zeros(len(c) - 1), -M30]
    st_ = static_error(fx, M)
    # C theta = M solved in exact rational arithmetic (the library sums series springs)
    np.testing.assert_allclose(st_.theta, exact_static(c, M), rtol=1e-13, atol=1e-300)
    md = modal_analysis(fx)
    # the principal coordinates rebuild theta = sum_m h_m z_m0 (H is a basis: this fixes z)
    np.testing.assert_allclose(md.H @ st_.z, st_.theta, rtol=1e-7, atol=1e-9 * abs(M30) * np.sum(1 / c))
    # any load vector
    Mr = np.random.default_rng(seed).normal(size=len(c))
    ref = exact_static(c, Mr)
    np.testing.assert_allclose(static_error(fx, Mr).theta, ref, rtol=1e-12,
                               atol=1e-12 * np.abs(flexibility(c)).max() * np.abs(Mr).max())


@given(reduced_chains(), st.floats(0.2, 3.0))
def test_harmonic_error_vs_direct_solve(sample, ratio):
    J, c, b, kind = sample
    fx = chain_of(sample).fixed_end()
    md = modal_analysis(fx)
    nu = ratio * md.k[0] * 1.0001
    load = Load(M30=7.0, M31=25.0, nu=nu)
    he = harmonic_error(fx, load)
    e = holzer_response(J, c, b, nu, np.eye(len(c))[-1])         # unit load on the last mass
    np.testing.assert_allclose(he.static, exact_static(c, np.r_[np.zeros(len(c) - 1), -7.0]), rtol=1e-13)
    np.testing.assert_allclose(he.amplitude * np.exp(1j * he.phase), 25.0 * e, rtol=1e-8,
                               atol=1e-10 * 25.0 * np.abs(e).max())
    # the time function solves the equation of motion (eq 14) with M_N = -M30 + M31 sin(nu t):
    # J theta'' + B theta' + C theta = M, derivatives of static + amp sin(nu t + phase) by hand
    t = np.linspace(0, 3 / nu, 7)
    Jm, Bm, Cm = fixed_end_matrices(J, c, b)
    arg = nu * t[:, None] + he.phase
    th, thd, thdd = he(t), nu * he.amplitude * np.cos(arg), -nu**2 * he.amplitude * np.sin(arg)
    load_t = np.zeros((t.size, len(c)))
    load_t[:, -1] = -7.0 + 25.0 * np.sin(nu * t)
    terms = (thdd @ Jm, thd @ Bm, th @ Cm, load_t)
    resid = terms[0] + terms[1] + terms[2] - terms[3]
    np.testing.assert_allclose(resid, 0.0, atol=1e-8 * max(np.abs(x).max() for x in terms))
    if md.decoupled:
        assert he.method == "modal"
        zc = he.z_amplitude * np.exp(1j * he.z_phase)
        # theta~_s = sum_m h_ms z~_m (section 3): the principal coordinates rebuild the direct answer
        np.testing.assert_allclose(md.H @ zc, 25.0 * e, rtol=1e-6, atol=1e-8 * 25.0 * np.abs(e).max())
    else:
        assert he.method == "direct"
        assert np.isnan(he.z_amplitude).all()


# ------------------------------------------------------------------ transients (eqs 25-27)
def rhs_fixed_end(J, c, b, eps_fn, MN=0.0):
    Jm, Bm, Cm = fixed_end_matrices(J, c, b)
    A, Bu = state_matrix(Jm, Bm, Cm, fixed_end_forcing(J))

    def f(t, x):
        return A @ x + Bu @ np.array([eps_fn(t), MN])
    return f, A


def radau_piecewise(J, c, b, profile, t_eval, MN=0.0):
    """scipy Radau (rtol 1e-10), restarted at every acceleration jump."""
    n = len(c)
    x = np.zeros(2 * n)
    out = np.full((t_eval.size, 2 * n), np.nan)
    edges = np.concatenate([profile.times, [t_eval[-1]]])
    for lo, hi, level in zip(edges[:-1], edges[1:], profile.levels):
        if hi <= lo:
            continue
        f, A = rhs_fixed_end(J, c, b, lambda t, lv=level: lv, MN)
        sel = (t_eval >= lo) & (t_eval <= hi)
        pts = np.union1d(t_eval[sel], [hi])
        sol = solve_ivp(f, (lo, hi), x, method="Radau", rtol=1e-10, atol=1e-16, jac=lambda t, y: A, t_eval=pts)
        assert sol.success
        out[sel] = sol.y.T[np.isin(pts, t_eval[sel])]
        x = sol.y[:, -1]
    return out[:, :n], out[:, n:]


def grid_profile(T1, h, seed):
    """Random piecewise-constant acceleration with its jumps on grid points ``k h``."""
    rng = np.random.default_rng(seed)
    steps = np.sort(rng.choice(np.arange(1, int(2.5 * T1 / h)), size=3, replace=False))
    times = np.concatenate([[0.0], steps * h])
    levels = rng.uniform(-10, 10, size=times.size)
    return PiecewiseConstantAcceleration(times, levels)


@settings(max_examples=10)
@given(reduced_chains(max_bodies=4, damping=("proportional",), zeta=(0.05, 0.3)), st.integers(0, 2**31))
def test_transient_closed_form_vs_radau(sample, seed):
    J, c, b, _ = sample
    T1, k = slowest_period(J, c)
    assume(k[-1] / k[0] <= 30)  # keep Radau cheap: the fast modes must be resolved (rejects about 1 in 3)
    h = T1 / 50
    prof = grid_profile(T1, h, seed)
    t = np.arange(0, int(3 * T1 / h) + 1) * h
    tr = transient_error(chain_of(sample).fixed_end(), prof, t)
    th_ref, thd_ref = radau_piecewise(J, c, b, prof, t)
    scale = np.abs(th_ref).max()
    np.testing.assert_allclose(tr.theta, th_ref, atol=1e-7 * scale)
    np.testing.assert_allclose(tr.theta_dot, thd_ref, atol=1e-7 * np.abs(thd_ref).max())


@given(reduced_chains(), st.integers(0, 2**31), st.floats(-50, 50))
def test_transient_closed_form_vs_exact_zoh_stepper(sample, seed, MN):
    """Piecewise-constant acceleration (and constant M_N) is exactly a zero-order hold on a grid
    containing the jumps: closed form and stepper agree to rounding."""
    J, c, b, kind = sample
    T1, _ = slowest_period(J, c)
    h = T1 / 37
    prof = grid_profile(T1, h, seed)
    t = np.arange(0, int(4 * T1 / h) + 1) * h
    fx = chain_of(sample).fixed_end()
    tr = transient_error(fx, prof, t, M_N=MN)
    u = np.column_stack([prof.eps(t), np.full(t.size, MN)])
    sim = simulate(fx, t, u, hold="zoh")
    scale = np.abs(sim.x).max()
    np.testing.assert_allclose(tr.theta, sim.x, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(tr.theta_dot, sim.xdot, rtol=0, atol=1e-9 * np.abs(sim.xdot).max())
    assert tr.method == ("modal" if (kind != "general" or len(c) == 1) else "complex-modes")


@given(reduced_chains(), st.integers(0, 2**31))
def test_duhamel_vs_exact_foh_stepper(sample, seed):
    """duhamel() is exact for the piecewise-linear interpolant of the samples, like hold='foh'."""
    J, c, b, _ = sample
    T1, _ = slowest_period(J, c)
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 4 * T1, 301)
    w = rng.uniform(0.3, 3.0, size=3) * 2 * np.pi / T1
    eps = sum(rng.normal() * np.sin(wi * t + rng.uniform(0, 6)) for wi in w)
    MN = rng.normal() * 10 * np.cos(w[0] * t)
    fx = chain_of(sample).fixed_end()
    du = duhamel(fx, t, eps, M_N=MN)
    sim = simulate(fx, t, np.column_stack([eps - eps[0] * 0, MN]), hold="foh")
    # both start at rest
    scale = np.abs(sim.x).max()
    np.testing.assert_allclose(du.theta, sim.x, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(du.theta_dot, sim.xdot, rtol=0, atol=1e-9 * np.abs(sim.xdot).max())


@settings(max_examples=8)
@given(reduced_chains(max_bodies=4, damping=("proportional", "general"), zeta=(0.05, 0.3)), st.integers(0, 2**31))
def test_duhamel_vs_solve_ivp_smooth_input(sample, seed):
    J, c, b, _ = sample
    T1, k = slowest_period(J, c)
    assume(k[-1] / k[0] <= 30)  # keep the reference cheap (rejects about 1 in 3)
    w = np.random.default_rng(seed).uniform(0.5, 2.0) * 2 * np.pi / T1
    t = np.linspace(0.0, 3 * T1, 6001)          # fine grid: the linear interpolant of sin is ~1e-7 off
    eps_fn = lambda s: 5.0 * np.sin(w * s) ** 2  # starts at 0 with zero slope
    du = duhamel(chain_of(sample).fixed_end(), t, eps_fn(t))
    f, A = rhs_fixed_end(J, c, b, eps_fn)
    # explicit DOP853, ~10x cheaper than Radau here (the spread k_max / k_1 <= 30 keeps it non-stiff);
    # its error in theta (~1e-9 relative, dense output included) is far below the 2e-6 asserted
    sol = solve_ivp(f, (0, t[-1]), np.zeros(2 * len(c)), method="DOP853", rtol=1e-11, atol=1e-16, t_eval=t)
    assert sol.success
    np.testing.assert_allclose(du.theta, sol.y[:len(c)].T, atol=2e-6 * np.abs(sol.y[:len(c)]).max())


def test_duhamel_rejects_non_uniform_grid():
    fx = Chain.reduced([1.0, 1.0, 1.0], [1e4, 1e4]).fixed_end()
    with pytest.raises(ValueError, match="uniform"):
        duhamel(fx, np.array([0.0, 0.1, 0.3]), np.ones(3))


# ------------------------------------------------------------------ first mode (eq 27)
def first_mode_by_hand(J, c, n1, profile, t):
    """eq 27 for a piecewise-constant acceleration, integrated by hand: each jump d_eps at t_i adds
    -rho_s d_eps [1 - e^{-n tau} (cos w_d tau + n/w_d sin w_d tau)], tau = t - t_i >= 0."""
    _, k, H = three_mass_by_hand(J, c)
    k1, h1 = k[0], H[:, 0]
    alpha = np.sum(J[1:] * h1**2)
    gamma = k1**2 * alpha
    g1 = np.sum(J[1:] * h1)
    rho = g1 * h1 / gamma                      # rho_s^(1), eq 25
    wd = np.sqrt(k1**2 - n1**2)
    out = np.zeros((t.size, 3))
    for ti, de in zip(profile.times, np.diff(np.concatenate([[0.0], profile.levels]))):
        tau = np.maximum(t - ti, 0.0)
        step = 1.0 - np.exp(-n1 * tau) * (np.cos(wd * tau) + n1 / wd * np.sin(wd * tau))
        out -= de * step[:, None] * rho[None, :]
    return out, rho, k1


def test_first_mode_approximation_paper_chain(paper_params):
    J, c = paper_params["J"], paper_params["c"]
    n1 = 1.0
    k1 = three_mass_by_hand(J, c)[1][0]
    lam = 2 * n1 / k1**2                                     # b = lam c  ->  n_1 = lam k_1^2 / 2
    fx = Chain.reduced(J, c).with_damping(Damping("proportional", lam=lam)).fixed_end()
    prof = trapezoid(10.0, 3.0)
    t = np.linspace(0.0, 8.0, 4001)
    tr = transient_error(fx, prof, t)
    ref, rho, _ = first_mode_by_hand(J, c, n1, prof, t)
    np.testing.assert_allclose(tr.theta_first_mode, ref, rtol=0, atol=1e-10 * np.abs(ref).max())
    # the other modes are tiny: rho_s^(m) falls off with m (section 4)
    np.testing.assert_allclose(tr.first_mode_error, np.abs(tr.theta - ref).max(axis=0), rtol=0,
                               atol=2e-10 * np.abs(ref).max())
    assert np.all(tr.first_mode_error < 1e-2 * np.abs(ref).max(axis=0))
    # quasi-static level in run-up: theta -> -eps0 sigma(0) = -eps0 sum_i<=s (sum_j>=i J_j)/c_i
    beyond = np.cumsum(J[1:][::-1])[::-1]
    late_runup = (t > 2.5) & (t < 3.0)
    np.testing.assert_allclose(tr.theta[late_runup].mean(axis=0), -10.0 * np.cumsum(beyond / c),
                               rtol=0.02)


def test_paper_I1_form_has_the_opposite_sign():
    """The paper's theta_2 = -rho k1 I_1 with I_1 = eps0/k1 (e^{-n1 t} cos k1 t - 1) is the Duhamel
    integral of eq 27 with the opposite sign (up to the n1/k1 ~ 3e-3 sine term)."""
    J = np.array([0.6, 2.9e-3, 1.5e-2, 2.7])
    c = np.array([8e5, 1.44e6, 1.2e6])
    prof = trapezoid(10.0, 3.0)
    t = np.linspace(0.0, 2.9, 3001)                   # run-up only
    ref, rho, k1 = first_mode_by_hand(J, c, 1.0, prof, t)
    I1 = 10.0 / k1 * (np.exp(-t) * np.cos(k1 * t) - 1.0)
    paper = -rho[1] * k1 * I1
    np.testing.assert_allclose(-paper, ref[:, 1], atol=5e-3 * np.abs(ref[:, 1]).max())
    assert paper.mean() > 0 > ref[:, 1].mean()


# ------------------------------------------------------------------ extreme but valid chains
EXTREME_FIXED = {
    "stiffness ratio 1e12": ([1.0, 1.0, 1.0, 1.0], [1.0, 1e12, 1.0]),
    "inertia 1e-12": ([1.0, 1e-12, 1.0, 1.0], [1.0, 1.0, 1.0]),
    "paper with 1e12 stiffer mesh": ([0.6, 2.9e-3, 1.5e-2, 2.7], [8e5, 1.44e18, 1.2e6]),
    "both": ([1.0, 1e-12, 1.0, 1.0], [1.0, 1e12, 1.0]),
}


@pytest.mark.parametrize("name", list(EXTREME_FIXED))
def test_extreme_chain_compliance(name):
    """Assembling C (c_s + c_{s+1}) already costs eps * c_max / c_min; the frequency-domain results
    (direct and modal) are within a small multiple of that, the statics are exact."""
    J, c = (np.array(v) for v in EXTREME_FIXED[name])
    fx = Chain.reduced(J, c).fixed_end()
    md = modal_analysis(fx)
    tol = 10 * np.finfo(float).eps * c.max() / c.min() + 1e-12
    F = flexibility(c)
    for e in (dynamic_compliance(fx, 0.0)[0], dynamic_compliance_modal(md, 0.0)[0]):
        assert np.abs(e.real - F).max() <= tol * np.abs(F).max()
    nu = np.sqrt(md.k[0] * md.k[1])
    ref = direct_compliance(J, c, np.zeros_like(c), nu)[0]
    assert np.abs(dynamic_compliance_modal(md, nu)[0] - ref).max() <= tol * np.abs(ref).max()
    he = harmonic_error(fx, Load(M30=3.0, M31=1.0, nu=nu))
    np.testing.assert_allclose(he.static, exact_static(c, np.r_[np.zeros(len(c) - 1), -3.0]), rtol=1e-14)


@pytest.mark.slow
def test_paper_fig4_transient_vs_radau_full_run(paper_params):
    """The paper's run-up and braking (eps0 = 10, tp = 3 s, tT = 6 s, n1 = 1/s) over 8 s, closed form
    vs scipy Radau restarted at the jumps (slow: ~460 periods of mode 1 at rtol 1e-10)."""
    J, c = paper_params["J"], paper_params["c"]
    k1 = three_mass_by_hand(J, c)[1][0]
    lam = 2.0 / k1**2
    b = lam * c
    prof = trapezoid(10.0, 3.0)
    t = np.linspace(0.0, 8.0, 801)
    tr = transient_error(Chain.reduced(J, c, b).fixed_end(), prof, t)
    th_ref, _ = radau_piecewise(J, c, b, prof, t)
    np.testing.assert_allclose(tr.theta, th_ref, atol=1e-6 * np.abs(th_ref).max())
