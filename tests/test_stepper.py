"""The exact stepper (linalg.expm, stepper.discretize / ExactStepper / simulate).

References: scipy.linalg.expm, scipy.integrate.solve_ivp, one scipy exponential of a differently
assembled block (the input rate as a state, references.augmented_step), energy conservation and
the energy balance, exact rational statics, the closed-form steady states of response.py (a
second method, checked elsewhere against Holzer's method), and the closed-form dissipated energy
of a zero-order-hold step (Van Loan's integral with scipy).
"""
from __future__ import annotations


import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import (chain_of, fixed_end_forcing, fixed_end_matrices, free_matrices, reduced_chains,
                      state_matrix)
from references import augmented_step, exact_static, solve_ivp
from torsionchain.chain import Chain
from torsionchain.linalg import expm
from torsionchain.params import Load
from torsionchain.presets import preset_chain
from torsionchain.response import harmonic_error, static_error
from torsionchain.stepper import Discretization, ExactStepper, discretize, propagate, simulate
from torsionchain.timeresp import TimeResponse

pytestmark = [pytest.mark.filterwarnings("ignore:eigenvalue spread:RuntimeWarning"),
              pytest.mark.filterwarnings("ignore:a mode has a first component:RuntimeWarning")]
EPS = np.finfo(float).eps


def ref_system(sample, free=False):
    J, c, b, _ = sample
    if free:
        M, B, K = free_matrices(J, c, b)
        F = np.zeros((len(J), 2))
        F[0, 0] = F[-1, 1] = 1.0
    else:
        M, B, K = fixed_end_matrices(J, c, b)
        F = fixed_end_forcing(J)
    A, Bu = state_matrix(M, B, K, F)
    return M, B, K, A, Bu


def slowest_decay(A):
    re = -np.linalg.eigvals(A).real
    return re[re > 1e-12 * np.abs(np.linalg.eigvals(A)).max()].min()


# ------------------------------------------------------------------ matrix exponential
@given(st.integers(1, 8), st.floats(-6, 3), st.integers(0, 2**31))
def test_expm_vs_scipy_random(n, log_norm, seed):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    A *= 10.0**log_norm / np.linalg.norm(A, 1)
    E, R = expm(A), sla.expm(A)
    np.testing.assert_allclose(E, R, rtol=0, atol=1e-12 * np.linalg.norm(R, 1) * max(1.0, 10.0**log_norm))


@settings(max_examples=25)
@given(reduced_chains(), st.floats(-5, 1))
def test_expm_vs_scipy_stiff_chain_matrices(sample, log_h):
    _, _, _, A, _ = ref_system(sample)
    Ah = A * 10.0**log_h
    # balanced like the stepper does (velocities scaled by the largest uncoupled frequency)
    n = A.shape[0] // 2
    w = np.sqrt(np.abs(np.diag(A[n:, :n])).max())
    s = np.r_[np.ones(n), np.full(n, 1 / w)]
    As = s[:, None] * Ah / s[None, :]
    E, R = expm(As), sla.expm(As)
    np.testing.assert_allclose(E, R, rtol=0, atol=1e-10 * np.linalg.norm(R, 2) * max(1.0, np.linalg.norm(As, 1)) ** 0.5)


def test_expm_closed_forms_and_errors():
    np.testing.assert_array_equal(expm(np.zeros((3, 3))), np.eye(3))
    d = np.array([-30.0, -1.0, 0.5, 4.0])
    np.testing.assert_allclose(expm(np.diag(d)), np.diag(np.exp(d)), rtol=1e-12)
    w = 1e4                                       # rotation: e^{[[0, w], [-w, 0]]} = [[cos, sin], [-sin, cos]]
    R = expm(np.array([[0.0, w], [-w, 0.0]]))
    np.testing.assert_allclose(R, [[np.cos(w), np.sin(w)], [-np.sin(w), np.cos(w)]], atol=1e-11)
    N = np.triu(np.ones((4, 4)), 1)               # nilpotent: I + N + N^2/2 + N^3/6
    np.testing.assert_allclose(expm(N), np.eye(4) + N + N @ N / 2 + N @ N @ N / 6, rtol=1e-15)
    with pytest.raises(ValueError, match="square"):
        expm(np.ones((2, 3)))
    with pytest.raises(ValueError, match="NaN"):
        expm(np.array([[np.nan]]))


# ------------------------------------------------------------------ one step vs solve_ivp
@settings(max_examples=20)
@given(reduced_chains(max_bodies=4), st.floats(-4, -1), st.sampled_from(["zoh", "foh"]), st.integers(0, 2**31))
def test_discretize_one_step_vs_solve_ivp(sample, log_h_rel, hold, seed):
    _, _, _, A, Bu = ref_system(sample)
    T1 = 2 * np.pi / np.sqrt(np.linalg.eigvals(-A[A.shape[0] // 2:, :A.shape[0] // 2]).real.min())
    h = T1 * 10.0**log_h_rel * 3
    rng = np.random.default_rng(seed)
    n2 = A.shape[0]
    x0 = rng.normal(size=n2) * np.r_[np.full(n2 // 2, 1e-4), np.full(n2 // 2, 1e-2)]
    u0, u1 = rng.normal(size=(2, 2)) * [10.0, 5.0]
    uf = (lambda t: u0) if hold == "zoh" else (lambda t: u0 + (u1 - u0) * t / h)
    sol = solve_ivp(lambda t, x: A @ x + Bu @ uf(t), (0, h), x0, method="DOP853", rtol=1e-12, atol=1e-20)
    d = discretize(A, Bu, h, hold)
    x1 = d.Phi @ x0 + d.G0 @ u0 + d.G1 @ u1
    ref = sol.y[:, -1]
    for part in (slice(0, n2 // 2), slice(n2 // 2, n2)):
        np.testing.assert_allclose(x1[part], ref[part], rtol=0, atol=1e-8 * np.abs(ref[part]).max())
    if hold == "zoh":
        np.testing.assert_array_equal(d.G1, 0.0)
    # the blocks against scipy: Phi = e^{Ah}, G0 + G1 = int_0^h e^{As} ds Bu
    np.testing.assert_allclose(d.Phi, sla.expm(A * h), atol=1e-9 * np.abs(sla.expm(A * h)).max())


# ------------------------------------------------------------------ stability for huge steps
def energy_factor(M, K):
    """L with x^T L^T L x = 2 (kinetic + potential) of the state [x, x']."""
    n = M.shape[0]
    L = np.zeros((2 * n, 2 * n))
    L[:n, :n] = np.linalg.cholesky(K).T
    L[n:, n:] = np.diag(np.sqrt(np.diag(M)))
    return L


@settings(max_examples=20)
@given(reduced_chains(damping=("zero",)))
def test_undamped_huge_steps_conserve_energy(sample):
    """Undamped: Phi is orthogonal in the energy norm, so its spectral radius is 1.

    Scaling and squaring loses about eps * k_max h in the amplitude (2^s squarings of rounding
    error); the bound below is that, with the brief's 1e-9 as the floor.
    """
    M, B, K, A, Bu = ref_system(sample)
    L = energy_factor(M, K)
    Li = np.linalg.inv(L)
    kmax = np.sqrt(np.linalg.eigvals(np.linalg.solve(M, K)).real.max())
    for h in (1e-3, 1.0, 1e2, 1e3):
        Phi = discretize(A, Bu, h, "zoh").Phi
        PE = L @ Phi @ Li
        assert np.all(np.isfinite(Phi))
        rho = np.abs(np.linalg.eigvals(PE)).max()
        tol = max(1e-9, 0.5 * EPS * kmax * h)
        assert abs(rho - 1.0) <= tol, (h, rho - 1, tol)
        assert np.linalg.norm(PE, 2) <= 1 + tol


@settings(max_examples=20)
@given(reduced_chains(damping=("proportional", "general"), zeta=(1e-3, 0.3)))
def test_damped_huge_steps_contract_and_reach_statics(sample):
    J, c, b, _ = sample
    M, B, K, A, Bu = ref_system(sample)
    L = energy_factor(M, K)
    Li = np.linalg.inv(L)
    for h in (1e-2, 1.0, 1e2, 1e3):
        d = discretize(A, Bu, h, "zoh")
        rho = np.abs(np.linalg.eigvals(L @ d.Phi @ Li)).max()
        assert rho < 1.0
        # reference decay of the slowest pole over the step
        assert rho == pytest.approx(np.exp(-slowest_decay(A) * h), rel=1e-6, abs=1e-300)
    # for a step much longer than the slowest decay the ZOH input block is the static solution
    # [C^-1 F, 0] (positions, zero velocities)
    h = 60.0 / slowest_decay(A)
    n = len(c)
    static = -np.linalg.solve(A, Bu)
    kmax = np.sqrt(np.linalg.eigvals(np.linalg.solve(M, K)).real.max())
    for hold in ("zoh", "foh"):
        d = discretize(A, Bu, h, hold)
        G = d.G0 + d.G1
        np.testing.assert_allclose(G[:n], static[:n], rtol=1e-8, atol=1e-10 * np.abs(static[:n]).max())
        np.testing.assert_allclose(G[n:], 0.0, atol=1e-9 * kmax * np.abs(static[:n]).max())


def test_paper_chain_huge_step_spectral_radius():
    ch = preset_chain("paper")
    fx = ch.fixed_end()
    A, Bu = fx.state_space()
    L = energy_factor(fx.M, fx.K)
    for h in (1e-4, 1.0, 1e3):
        rho = np.abs(np.linalg.eigvals(L @ discretize(A, Bu, h).Phi @ np.linalg.inv(L))).max()
        assert rho <= 1 + 1e-9


# ------------------------------------------------------------------ steady states
def run_until_settled(fx, A, u_fn, nu, per=100, settle=18.4):
    """FOH run of a sinusoidal load from rest until the slowest pole has decayed by e^-settle."""
    sigma = slowest_decay(A)
    h = 2 * np.pi / nu / per
    n_steps = int(np.ceil(settle / sigma / h))
    assert n_steps < 60000
    n_steps += per
    t = np.arange(n_steps + 1) * h
    return t, simulate(fx, t, u_fn(t), hold="foh")


@settings(max_examples=20)
@given(reduced_chains(damping=("proportional", "general"), zeta=(0.1, 0.3)), st.floats(0.3, 2.0))
def test_converges_to_closed_form_harmonic_steady_state(sample, r):
    J, c, b, _ = sample
    fx = chain_of(sample).fixed_end()
    _, _, _, A, _ = ref_system(sample)
    k1 = np.sqrt(np.linalg.eigvals(np.linalg.solve(fx.M, fx.K)).real.min())
    nu = r * k1
    load = Load(M30=8.0, M31=30.0, nu=nu)
    t, sim = run_until_settled(fx, A, lambda t: np.column_stack([np.zeros(t.size), -8.0 + 30.0 * np.sin(nu * t)]),
                               nu=nu, per=100)
    he = harmonic_error(fx, load)
    last = slice(-101, None)
    # FOH interpolation of a sampled sinusoid has fundamental gain sinc^2(nu h / 2) (exact property of
    # linear interpolation); its harmonics sit at >= 2 pi / h - nu, far above every mode here
    hstep = t[1] - t[0]
    g = np.sinc(nu * hstep / 2 / np.pi) ** 2
    expected = he.static + g * he.amplitude * np.sin(nu * t[last, None] + he.phase)
    scale = np.abs(he.static).max() + np.abs(he.amplitude).max()
    np.testing.assert_allclose(sim.x[last], expected, atol=2e-6 * scale)


@settings(max_examples=20)
@given(reduced_chains(damping=("proportional", "general"), zeta=(0.05, 0.3)), st.floats(-100, 100),
       st.floats(-50, 50))
def test_converges_to_static_error_and_quasi_static_runup(sample, M30, eps0):
    J, c, b, _ = sample
    fx = chain_of(sample).fixed_end()
    _, _, _, A, _ = ref_system(sample)
    # constant inputs: the zero-order hold is exact for any step, so 40 steps of 1/sigma suffice
    t = np.linspace(0.0, 40.0 / slowest_decay(A), 41)
    sim = simulate(fx, t, np.column_stack([np.full(t.size, eps0), np.full(t.size, -M30)]), hold="zoh")
    st_ = static_error(fx, np.r_[np.zeros(len(c) - 1), -M30])
    # constant rotor acceleration: every link carries the inertia torque of the masses beyond it
    beyond = np.cumsum(J[1:][::-1])[::-1]
    quasi = -eps0 * np.cumsum(beyond / c)
    ref = -M30 * np.cumsum(1 / c) + quasi
    np.testing.assert_allclose(st_.theta, exact_static(c, np.r_[np.zeros(len(c) - 1), -M30]), rtol=1e-12,
                               atol=1e-300)
    np.testing.assert_allclose(sim.x[-1], ref, rtol=0, atol=1e-9 * (np.abs(ref).max() + 1e-300))
    np.testing.assert_allclose(sim.xdot[-1], 0.0, atol=1e-9 * np.abs(ref).max() * np.sqrt(c.max() / J.min()))


# ------------------------------------------------------------------ energy balance (free system)
def zoh_dissipation_matrix(A, Bu, Bdamp, h):
    """W with int_0^h v^T B v dt = y0^T W y0, y0 = [x0, v0, u], input held.

    Van Loan's block exponential (scipy) over h / 2^levels with |eig(A)| h / 2^levels <= 1 -- so
    that its e^{-A^T s} block stays tame for heavily damped modes -- then doubled:
    W(2s) = W(s) + e^{A^T s} W(s) e^{A s}.
    """
    levels = max(4, int(np.ceil(np.log2(h * np.abs(np.linalg.eigvals(A)).max()))) + 1)
    n2, m = Bu.shape
    n = n2 // 2
    At = np.zeros((n2 + m, n2 + m))
    At[:n2, :n2] = A
    At[:n2, n2:] = Bu
    Q = np.zeros_like(At)
    Q[n:n2, n:n2] = Bdamp
    h0 = h / 2**levels
    N = n2 + m
    big = sla.expm(np.block([[-At.T, Q], [np.zeros_like(At), At]]) * h0)
    W = big[N:, N:].T @ big[:N, N:]
    E = sla.expm(At * h0)
    for _ in range(levels):
        W = W + E.T @ W @ E
        E = E @ E
    return W


@settings(max_examples=20)
@given(reduced_chains(damping=("zero", "proportional", "general")), st.integers(0, 2**31))
def test_energy_balance_free_system(sample, seed):
    """Input work = kinetic + potential + dissipated, with everything computed from the states."""
    J, c, b, kind = sample
    ch = chain_of(sample)
    fr = ch.free()
    M, B, K, A, Bu = ref_system(sample, free=True)
    rng = np.random.default_rng(seed)
    kmax = np.sqrt(np.abs(np.linalg.eigvals(np.linalg.solve(M, K))).max())
    k1 = np.sort(np.sqrt(np.abs(np.linalg.eigvals(np.linalg.solve(M, K)))))[1]
    h = 2 * np.pi / k1 / 40
    n = 200
    t = np.arange(n + 1) * h
    u = np.repeat(rng.normal(size=(n // 20 + 1, 2)) * [20.0, 10.0], 20, axis=0)[: n + 1]
    sim = simulate(fr, t, u, hold="zoh")
    x, v = sim.x, sim.xdot
    work = np.sum(u[:-1, 0] * np.diff(x[:, 0]) + u[:-1, 1] * np.diff(x[:, -1]))    # ZOH: exact
    # energies from the states: kinetic 1/2 sum J v^2, potential 1/2 sum c (x_s - x_{s-1})^2
    energy = 0.5 * np.sum(J * v**2, axis=1) + 0.5 * np.sum(c * (x[:, 1:] - x[:, :-1]) ** 2, axis=1)
    W = zoh_dissipation_matrix(A, Bu, B, h)
    # the rigid rotation dissipates nothing (B 1 = 0, and it stays rigid when unforced): take it out
    # of the state before the quadratic form, which would otherwise cancel catastrophically
    xr = x - (x @ J / J.sum())[:, None]
    vr = v - (v @ J / J.sum())[:, None]
    y = np.hstack([xr[:-1], vr[:-1], u[:-1]])
    dissipated = np.einsum("ki,ij,kj->", y, W, y)
    scale = np.sum(np.abs(u[:-1, 0] * np.diff(x[:, 0])) + np.abs(u[:-1, 1] * np.diff(x[:, -1])))
    assert work == pytest.approx(energy[-1] - energy[0] + dissipated, abs=1e-8 * scale)
    if kind == "zero":
        assert dissipated == 0.0
    else:
        assert dissipated > 0
    # the same balance with the library's energy functions (eqs 3, 5)
    stored = ch.kinetic_energy(v) + ch.potential_energy(x)
    assert work == pytest.approx(stored[-1] - stored[0] + dissipated, abs=1e-8 * scale)
    # and its dissipation_rate, integrated by the trapezoid rule on a 64x finer grid, gives the same loss
    # (trapezoid error ~ (k h)^2 / 3 for an integrand oscillating at up to 2 k_max)
    sub = 64
    tf = np.arange(n * sub + 1) * (h / sub)
    uf = np.repeat(u[:-1], sub, axis=0)
    uf = np.vstack([uf, u[-1:]])
    fine = simulate(fr, tf, uf, hold="zoh")
    np.testing.assert_allclose(fine.x[::sub], x, atol=1e-9 * np.abs(x).max())
    trap = np.trapezoid(ch.dissipation_rate(fine.xdot), tf)
    assert trap == pytest.approx(dissipated, rel=(kmax * h / sub) ** 2 / 3 + 1e-9, abs=1e-12 * scale)


# ------------------------------------------------------------------ API behaviour
def test_stepper_cache_and_steps():
    fx = preset_chain("paper").fixed_end()
    st_ = ExactStepper(fx, hold="foh", max_cache=2)
    h = 1e-4
    d1 = st_.discretization(h)
    assert st_.discretization(h * (1 + 1e-14)) is d1          # last-bit differences share one entry
    st_.discretization(2e-4)
    st_.discretization(3e-4)                                 # evicts the oldest (h)
    assert len(st_._cache) == 2 and st_.discretization(h) is not d1
    A, Bu = fx.state_space()
    x = np.r_[np.full(3, 1e-5), np.full(3, 1e-3)]
    # reference: one scipy exponential with the input rate as a state (no Van Loan split, no
    # balancing), of the matrices written in the test from the chain's J and c
    Jc, cc = fx.chain.J, fx.chain.c
    Ar, Bur = state_matrix(*fixed_end_matrices(Jc, cc), fixed_end_forcing(Jc))
    x1 = augmented_step(Ar, Bur, x, [1.0, 2.0], [3.0, 4.0], h)
    y1 = st_.step(x, [1.0, 2.0], [3.0, 4.0], h)
    n = A.shape[0] // 2
    for part in (slice(0, n), slice(n, 2 * n)):
        np.testing.assert_allclose(y1[part], x1[part], rtol=0, atol=1e-9 * np.abs(x1[part]).max())
    z0 = ExactStepper(fx, hold="zoh").step(x, [1.0, 2.0], [9.0, 9.0], h)      # zoh ignores u1
    np.testing.assert_allclose(z0, augmented_step(Ar, Bur, x, [1.0, 2.0], [1.0, 2.0], h), rtol=0,
                               atol=1e-9 * np.abs(x1).max())
    with pytest.raises(ValueError, match="hold"):
        ExactStepper(fx, hold="rk4")
    with pytest.raises(ValueError, match="hold"):
        discretize(A, Bu, h, "midpoint")
    for bad in (0.0, -1.0, np.nan, np.inf):
        with pytest.raises(ValueError, match="step size"):
            discretize(A, Bu, bad)


@settings(max_examples=10)
@given(reduced_chains(max_bodies=4, damping=("general",)), st.integers(0, 2**31))
def test_non_uniform_grid_vs_solve_ivp(sample, seed):
    J, c, b, _ = sample
    fx = chain_of(sample).fixed_end()
    _, _, _, A, Bu = ref_system(sample)
    T1 = 2 * np.pi / np.sqrt(np.linalg.eigvals(np.linalg.solve(fx.M, fx.K)).real.min())
    rng = np.random.default_rng(seed)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.2, 1.0, 40))]) * T1 / 20
    u = np.column_stack([np.sin(t / T1 * 5), np.cos(t / T1 * 3)]) * [3.0, 7.0]
    sim = simulate(fx, t, u, hold="foh")
    uf = lambda s: np.array([np.interp(s, t, u[:, 0]), np.interp(s, t, u[:, 1])])
    ref = np.zeros((t.size, A.shape[0]))
    x = np.zeros(A.shape[0])
    for k in range(t.size - 1):     # integrate piece by piece (the input has kinks at the samples)
        x = solve_ivp(lambda s, y: A @ y + Bu @ uf(s), (t[k], t[k + 1]), x, method="DOP853",
                      rtol=1e-12, atol=1e-22).y[:, -1]
        ref[k + 1] = x
    n = len(c)
    np.testing.assert_allclose(sim.x, ref[:, :n], atol=1e-8 * np.abs(ref[:, :n]).max())


def test_simulate_validation_and_initial_state():
    fx = Chain.reduced([1.0, 1.0, 1.0], [1e4, 2e4]).fixed_end()
    t = np.linspace(0, 0.1, 11)
    with pytest.raises(ValueError, match="inputs"):
        simulate(fx, t, np.zeros((11, 3)))
    with pytest.raises(ValueError, match="increasing"):
        simulate(fx, t[::-1], np.zeros((11, 2)))
    # free vibration from an initial deflection of the 1-dof chain: theta = theta0 cos(k t)
    one = Chain.reduced([1.0, 2.0], [8.0]).fixed_end()
    tt = np.linspace(0, 5, 501)
    r = simulate(one, tt, np.zeros((tt.size, 2)), x0=[0.3], v0=[0.0])
    np.testing.assert_allclose(r.x[:, 0], 0.3 * np.cos(2.0 * tt), atol=1e-13)
    np.testing.assert_allclose(r.xdot[:, 0], -0.6 * np.sin(2.0 * tt), atol=1e-12)
    np.testing.assert_allclose(r.states, np.hstack([r.x, r.xdot]))
    # the one result type: named signals, in the FMUs' naming
    assert isinstance(r, TimeResponse) and r.state_labels == ("theta1", "dtheta1")
    np.testing.assert_allclose(r["theta1"], 0.3 * np.cos(2.0 * tt), atol=1e-13)
    assert r.input_labels == ("eps0", "M_N")
    assert simulate(Chain.reduced([1.0, 2.0], [8.0]).free(), tt[:3], np.zeros((3, 2))).state_labels == (
        "phi0", "phi1", "dphi0", "dphi1")
    # inputs may be given transposed (m, n)
    r2 = simulate(one, tt, np.zeros((2, tt.size)), x0=[0.3])
    np.testing.assert_allclose(r2.x, r.x, rtol=1e-15)


def _loop(d, u, x0):
    """The recursion x_{k+1} = Phi x_k + G0 u_k + G1 u_{k+1}, one step at a time."""
    x, out = np.array(x0, float), []
    for k in range(u.shape[0]):
        out.append(x.copy())
        if k + 1 < u.shape[0]:
            x = d.Phi @ x + d.G0 @ u[k] + d.G1 @ u[k + 1]
    return np.array(out)


@settings(max_examples=40, deadline=None)
@given(n2=st.integers(1, 8), m=st.integers(1, 3), N=st.integers(1, 6000), block=st.integers(2, 24),
       inner=st.integers(2, 16), chunk=st.integers(1, 300), foh=st.booleans(), seed=st.integers(0, 2**31))
def test_propagate_blocks_equal_the_plain_recursion(n2, m, N, block, inner, chunk, foh, seed):
    """Any block sizes, partial last blocks, several levels, an initial state, both holds."""
    rng = np.random.default_rng(seed)
    Phi = rng.standard_normal((n2, n2))
    Phi *= rng.uniform(0.5, 1.0) / max(np.abs(np.linalg.eigvals(Phi)).max(), 1e-12)  # stable, up to 1
    d = Discretization(1.0, "foh" if foh else "zoh", Phi, rng.standard_normal((n2, m)),
                       rng.standard_normal((n2, m)) if foh else np.zeros((n2, m)))
    u = rng.standard_normal((N, m))
    x0 = rng.standard_normal(n2)
    C = rng.standard_normal((rng.integers(1, 4), n2))
    ref = _loop(d, u, x0) @ C.T
    y = propagate(d, u, C, x0=x0, block=block, inner_block=inner, chunk=chunk)
    assert y.shape == ref.shape
    assert np.abs(y - ref).max() <= 1e-11 * max(np.abs(ref).max(), 1.0)


@pytest.mark.parametrize("hold", ["zoh", "foh"])
def test_propagate_paper_chain_stiff_mesh_mode(hold):
    """The paper's chain at dt = 1e-5 (mesh mode 29 000 rad/s), undamped: the same states as the loop."""
    fx = preset_chain("paper").fixed_end()
    A, Bu = fx.state_space()
    d = discretize(A, Bu, 1e-5, hold)
    t = np.arange(30001) * 1e-5
    u = np.c_[10 * np.sign(np.sin(7 * t)), -3 + np.cos(500 * t)]
    ref = _loop(d, u, np.zeros(A.shape[0]))
    y = propagate(d, u)
    assert np.abs(y - ref).max() <= 1e-10 * np.abs(ref).max()


def test_propagate_bad_shape():
    d = discretize(*preset_chain("paper").fixed_end().state_space(), 1e-3)
    with pytest.raises(ValueError, match=r"u: shape \(5, 3\)"):
        propagate(d, np.zeros((5, 3)))


def test_adopt_reuses_only_the_same_system():
    """adopt() takes another stepper's discretizations only for the same system and key."""
    fx = preset_chain("paper").fixed_end()
    other = ExactStepper(preset_chain("paper").with_b([10.0, 50.0, 1.0]).fixed_end(), hold="zoh")
    same = ExactStepper(fx, hold="zoh")
    for h in (1e-4, 3e-4):
        other.discretization(h)
        same.discretization(h)
    a = ExactStepper(fx, hold="zoh")
    a.adopt(same, [3e-4, 1e-4, 2e-4])
    assert a.cache_keys() == [3e-4, 1e-4, 2e-4]
    assert a.discretization(3e-4) is same.discretization(3e-4)
    b = ExactStepper(fx, hold="zoh")
    b.adopt(other, [1e-4])                      # another system: recomputed, not copied
    ref = discretize(*fx.state_space(), 1e-4, "zoh")
    assert b.discretization(1e-4) is not other.discretization(1e-4)
    assert np.array_equal(b.discretization(1e-4).Phi, ref.Phi)
