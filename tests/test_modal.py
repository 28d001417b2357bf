"""Modal analysis (eqs 15-18) against scipy, closed forms and exact arithmetic."""
from __future__ import annotations

import warnings
from fractions import Fraction

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings

from conftest import (chain_of, fixed_end_forcing, fixed_end_matrices, flexibility, free_matrices,
                      reduced_chains, state_matrix, sturm_eigenvalues)
from references import exact_static, link_quadratic_form
from torsionchain.chain import Chain
from torsionchain.modal import frequency_equation, modal_analysis, natural_frequencies
from torsionchain.response import static_error

EPS = np.finfo(float).eps
#: regression bound, not a derived one: the worst relative error of k_m observed for the EXTREME
#: chains below is 2.4e-4 (the 1.8e12 stiffness ratio); the warning's a-priori bound is far looser
REGRESSION_EXTREME_K_RTOL = 1e-3


def quiet_modal(system):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return modal_analysis(system)


def lam_tol(lam_ref):
    """Backward-stable symmetric eigensolvers: |error| <~ n eps lam_max (absolute)."""
    return 50 * lam_ref.size * EPS * np.abs(lam_ref).max()


# ------------------------------------------------------------------ free / fixed-end structure
@given(reduced_chains())
def test_free_system_has_exactly_one_rigid_mode(sample):
    J, c, b, _ = sample
    md = quiet_modal(chain_of(sample).free())
    assert md.k[0] == 0.0
    assert np.all(md.k[1:] > 0)
    np.testing.assert_allclose(md.H[:, 0], 1.0, rtol=1e-9)            # shape 1 (rigid rotation)
    assert md.gamma[0] == 0.0
    assert md.alpha[0] == pytest.approx(np.sum(J), rel=1e-9)          # alpha_0 = sum J
    assert np.isnan(md.rho[:, 0]).all()
    M, _, K = free_matrices(J, c)
    lam = sla.eigh(K, M, eigvals_only=True)
    np.testing.assert_allclose(md.k[1:] ** 2, lam[1:], rtol=1e-9, atol=lam_tol(lam))


@given(reduced_chains())
def test_fixed_end_stiffness_is_spd_with_series_spring_inverse(sample):
    J, c, b, _ = sample
    fx = chain_of(sample).fixed_end()
    np.testing.assert_array_equal(fx.K, fx.K.T)
    np.linalg.cholesky(fx.K)                                          # positive definite
    F = flexibility(c)
    np.testing.assert_allclose(F @ fx.K, np.eye(len(c)), atol=1e-9 * np.abs(F).max() * np.abs(fx.K).max())
    md = quiet_modal(fx)
    assert np.all(md.k > 0)


# ------------------------------------------------------------------ vs scipy
@given(reduced_chains())
def test_modal_analysis_matches_scipy_eigh(sample):
    J, c, b, _ = sample
    ch = chain_of(sample)
    for sysm, (M, _, K) in ((ch.fixed_end(), fixed_end_matrices(J, c)), (ch.free(), free_matrices(J, c))):
        md = quiet_modal(sysm)
        lam, V = sla.eigh(K, M)
        tol = lam_tol(lam)
        if sysm.kind == "free":
            lam[0] = 0.0
        np.testing.assert_allclose(md.k**2, lam, rtol=1e-9, atol=tol)
        assert np.all(np.diff(md.k) > 0)
        # eigenvectors: mass-normalized shapes equal scipy's up to sign, within the gap bound
        gaps = np.array([np.min(np.abs(np.delete(lam, m) - lam[m]), initial=np.inf) for m in range(lam.size)])
        cosang = np.abs(np.sum(md.H_mass * (np.diag(M)[:, None] * V), axis=0))
        assert np.all(np.abs(cosang - 1.0) <= 1e-9 + 1e3 * (tol / gaps) ** 2), (cosang, gaps)
        # each column of H is h_m scaled to first component 1
        assert np.all(np.abs(md.H[0] - 1.0) < 1e-12) or not np.all(np.abs(V[0]) > 1e-6 * np.abs(V).max(axis=0))
        piv = np.argmax(np.abs(md.H_mass), axis=0)
        cols = np.arange(md.H.shape[1])
        scale = md.H[piv, cols] / md.H_mass[piv, cols]
        np.testing.assert_allclose(md.H, md.H_mass * scale, rtol=1e-9, atol=1e-12 * np.abs(md.H).max())
        # the eigen-residual itself, independent of any solver
        res = K @ md.H - (np.diag(M)[:, None] * md.H) * md.k**2
        scale = np.abs(K).max() * np.abs(md.H).max(axis=0)
        assert np.all(np.abs(res).max(axis=0) <= 1e-11 * scale)


@given(reduced_chains())
def test_orthogonality_and_modal_parameters(sample):
    J, c, b, kind = sample
    ch = chain_of(sample)
    md = quiet_modal(ch.fixed_end())
    Jm, Bm, Cm = fixed_end_matrices(J, c, b)
    H = md.H
    HJH, HCH = H.T @ Jm @ H, H.T @ Cm @ H
    d = np.sqrt(np.outer(np.diag(HJH), np.diag(HJH)))
    np.testing.assert_allclose(HJH / d, np.eye(H.shape[1]), atol=1e-10)
    dC = np.sqrt(np.outer(np.diag(HCH), np.diag(HCH)))
    np.testing.assert_allclose(HCH / dC, np.eye(H.shape[1]), atol=1e-8)
    np.testing.assert_allclose(md.H_mass.T @ Jm @ md.H_mass, np.eye(H.shape[1]), atol=1e-10)
    # modal inertia, stiffness and damping from the link-wise energies of the shapes (eqs 3, 5, 7),
    # not from the assembled matrices
    alpha_e, gamma_e = link_quadratic_form(J, c, H)
    _, beta_e = link_quadratic_form(J, b, H)
    np.testing.assert_allclose(md.alpha, alpha_e, rtol=1e-12)
    np.testing.assert_allclose(md.gamma, np.diag(gamma_e), rtol=1e-9)
    np.testing.assert_allclose(md.beta, beta_e, rtol=1e-9, atol=1e-12 * np.abs(beta_e).max())
    np.testing.assert_allclose(md.gamma, md.k**2 * md.alpha, rtol=1e-8)            # gamma = k^2 alpha
    assert md.orthogonality_error < 1e-8
    # sum_m h_m g_m / alpha_m = 1 (completeness: J 1 expanded in the modes); H is a basis, so this
    # fixes g given alpha
    np.testing.assert_allclose((H * md.g / md.alpha).sum(axis=1), 1.0, rtol=1e-8)
    # sum_m rho_s^(m) = sigma_s(0): each link carries the inertia beyond it (series springs, eq 25)
    beyond = np.cumsum(J[1:][::-1])[::-1]
    np.testing.assert_allclose(md.rho.sum(axis=1), np.cumsum(beyond / c), rtol=1e-7)


@given(reduced_chains())
def test_decoupling_flag_and_poles(sample):
    J, c, b, kind = sample
    ch = chain_of(sample)
    fx = ch.fixed_end()
    md = quiet_modal(fx)
    Jm, Bm, Cm = fixed_end_matrices(J, c, b)
    A, _ = state_matrix(Jm, Bm, Cm, fixed_end_forcing(J))
    poles_ref = np.linalg.eigvals(A)
    # every pole is found (match each to the nearest reference pole)
    for p in md.poles:
        assert np.min(np.abs(poles_ref - p)) <= 1e-7 * abs(p) + 1e-9 * np.abs(poles_ref).max()
    if kind == "general" and len(c) >= 2:
        assert md.decoupled is False
        assert md.coupling > 1e-6
    elif kind == "general":            # a single link: any damping is proportional
        assert md.decoupled is True
    else:
        assert md.decoupled is True
        if kind == "proportional":
            lam = b[0] / c[0]
            np.testing.assert_allclose(np.diag(md.beta), lam * md.gamma, rtol=1e-9)
            np.testing.assert_allclose(md.zeta, lam * md.k / 2, rtol=1e-8)          # zeta_m = lam k_m / 2
            np.testing.assert_allclose(md.decay, lam * md.k**2 / 2, rtol=1e-8)
            # poles of alpha p^2 + beta p + gamma (eq 19)
            roots = np.concatenate([np.roots([a, bt, g]) for a, bt, g in
                                    zip(md.alpha, np.diag(md.beta), md.gamma)])
            for r in roots:
                assert np.min(np.abs(poles_ref - r)) <= 1e-7 * abs(r)
        else:
            np.testing.assert_array_equal(md.beta, 0.0)


def test_natural_frequencies_helper():
    ch = Chain.reduced([1.0, 1.0], [4.0])
    assert natural_frequencies(ch.fixed_end()) == pytest.approx([2.0])          # sqrt(c/J)
    assert natural_frequencies(ch.free()) == pytest.approx([0.0, np.sqrt(8.0)])  # sqrt(c (1/J0 + 1/J1))


# ------------------------------------------------------------------ frequency equation
def exact_char_poly(J, c, free):
    """Coefficients (highest first) of det(C - lam J) in exact rational arithmetic (three-term recurrence)."""
    M, _, K = free_matrices(J, c) if free else fixed_end_matrices(J, c)
    n = M.shape[0]
    F = lambda x: Fraction(float(x))

    def mul_lin(p, a0, a1):  # p(lam) * (a0 + a1 lam), p lowest-first
        out = [Fraction(0)] * (len(p) + 1)
        for i, v in enumerate(p):
            out[i] += v * a0
            out[i + 1] += v * a1
        return out

    p_prev, p = [Fraction(1)], mul_lin([Fraction(1)], F(K[0, 0]), -F(M[0, 0]))
    for i in range(1, n):
        nxt = mul_lin(p, F(K[i, i]), -F(M[i, i]))
        off = F(K[i, i - 1]) ** 2
        for j, v in enumerate(p_prev):
            nxt[j] -= off * v
        p_prev, p = p, nxt
    return np.array([float(v) for v in reversed(p)])


@given(reduced_chains(damping=("zero",)))
def test_frequency_equation_exact_coefficients(sample):
    J, c, _, _ = sample
    ch = chain_of(sample)
    for free in (False, True):
        sysm = ch.free() if free else ch.fixed_end()
        coef = frequency_equation(sysm)
        ref = exact_char_poly(J, c, free)
        lam = sla.eigh(sysm.K, sysm.M, eigvals_only=True)
        spread = lam[-1] / lam[1 if free else 0]
        rtol = 1e-12 + 20 * lam.size * EPS * spread
        if free:   # constant term is exactly 0 (rigid mode); the rest as for fixed end
            assert abs(coef[-1]) <= 1e-11 * abs(ref[-2]) * lam[-1]
            coef, ref = coef[:-1], ref[:-1]
        np.testing.assert_allclose(coef, ref, rtol=rtol)


@settings(max_examples=20)
@given(reduced_chains(max_bodies=5, damping=("zero",)))
def test_frequency_equation_vs_polyfit_of_det(sample):
    J, c, _, _ = sample
    fx = chain_of(sample).fixed_end()
    n = fx.n_dof
    lam = sla.eigh(fx.K, fx.M, eigvals_only=True)
    s = lam[-1]
    x = np.linspace(0.0, 1.3, n + 1)                      # scaled lam / lam_max
    dets = np.array([np.linalg.det(fx.K - xi * s * fx.M) for xi in x])
    fit = np.polyfit(x, dets, n)                          # interpolation: n+1 points, degree n
    coef = frequency_equation(fx) * s ** np.arange(n, -1, -1)
    scale = np.abs(coef).max()
    np.testing.assert_allclose(coef, fit, atol=1e-8 * scale)


def test_frequency_equation_three_mass_closed_form(paper_params):
    J, c = paper_params["J"], paper_params["c"]
    J1, J2, J3 = J[1:]
    c1, c2, c3 = c
    a, d, f = c1 + c2, c2 + c3, c3
    # det([[a - lJ1, -c2, 0], [-c2, d - lJ2, -c3], [0, -c3, f - lJ3]]) expanded by hand
    ref = [-J1 * J2 * J3,
           J1 * J2 * f + J1 * J3 * d + J2 * J3 * a,
           -(J1 * (d * f - c3**2) + J2 * a * f + J3 * (a * d - c2**2)),
           a * (d * f - c3**2) - c2**2 * f]
    coef = frequency_equation(Chain.reduced(J, c).fixed_end())
    np.testing.assert_allclose(coef, ref, rtol=1e-12)
    assert ref[-1] == pytest.approx(c1 * c2 * c3, rel=1e-15)


# ------------------------------------------------------------------ extreme but valid chains
EXTREME = {
    "stiffness ratio 1e12": ([1.0, 1.0, 1.0, 1.0], [1.0, 1e12, 1.0]),
    "stiff first link": ([1.0, 1.0, 1.0, 1.0], [1e12, 1e12, 1.0]),
    "inertia 1e-12": ([1.0, 1e-12, 1.0, 1.0], [1.0, 1.0, 1.0]),
    "tiny rotor and end": ([1e-12, 1.0, 1.0, 1e-12], [1.0, 2.0, 3.0]),
    "paper with 1e12 stiffer mesh": ([0.6, 2.9e-3, 1.5e-2, 2.7], [8e5, 1.44e18, 1.2e6]),
    "both (ratio 1e12, inertia 1e-12)": ([1.0, 1e-12, 1.0, 1.0], [1.0, 1e12, 1.0]),
    "both, alternating": ([1.0, 1.0, 1e-12, 1.0], [1e12, 1.0, 1e12]),
}


@pytest.mark.parametrize("name", list(EXTREME))
@pytest.mark.parametrize("free", [False, True], ids=["fixed-end", "free"])
def test_extreme_chains_accurate_or_warned(name, free):
    """Never a spurious rigid mode; k_m within the accuracy the warning claims, else a clear error.

    Reference: bisection with C assembled exactly in 80-digit arithmetic.
    """
    J, c = EXTREME[name]
    ch = Chain.reduced(J, c)
    sysm = ch.free() if free else ch.fixed_end()
    ref = np.sqrt(sturm_eigenvalues(J, c, free))
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        try:
            md = modal_analysis(sysm)
        except ValueError as exc:
            assert "decades" in str(exc)
            return
    msgs = [str(w.message) for w in rec if "spread" in str(w.message)]
    i0 = 1 if free else 0
    assert np.count_nonzero(md.k == 0.0) == i0            # regression: genuine low modes were zeroed
    rel = np.abs(md.k[i0:] - ref[i0:]) / ref[i0:]
    if msgs:
        bound = float(msgs[0].split("up to ")[1].split(" ")[0])
        assert rel.max() <= bound, (rel, msgs)
    else:
        assert rel.max() <= 1e-6, rel
    assert rel.max() <= REGRESSION_EXTREME_K_RTOL, rel
    # the highest mode is always accurate
    assert rel[-1] <= 1e-10


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("name", list(EXTREME))
def test_extreme_chains_static_error_exact(name):
    """The statics to rounding however stiff the chain (reference: C theta = M in exact arithmetic)."""
    J, c = EXTREME[name]
    fx = Chain.reduced(J, c).fixed_end()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            st = static_error(fx, np.r_[np.zeros(len(c) - 1), -10.0])
        except ValueError:
            pytest.skip("modal analysis refused (documented)")
    np.testing.assert_allclose(st.theta, exact_static(c, np.r_[np.zeros(len(c) - 1), -10.0]), rtol=1e-14)


def test_no_warning_for_the_paper_chain(paper_params):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        md = modal_analysis(Chain.reduced(paper_params["J"], paper_params["c"]).fixed_end())
    ref = np.sqrt(sturm_eigenvalues(paper_params["J"], paper_params["c"], False))
    np.testing.assert_allclose(md.k, ref, rtol=1e-13)
