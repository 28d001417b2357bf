"""The stacked chain builders of :mod:`torsionchain.chain` (the Monte Carlo and sweep kernels use them).

* :func:`~torsionchain.chain.reduce_to_motor_axis` over ``P`` samples of one link layout equals
  :meth:`Chain.from_train` sample by sample, and an independent reduction written here from the
  physical link deflections (eq 2) and the rigid gear kinematics;
* :func:`~torsionchain.chain.chain_matrix` (free, eq 11, and fixed-end, eq 14) and
  :func:`~torsionchain.chain.state_matrix` over the samples equal conftest's matrices written
  entry by entry (:func:`free_matrices`, :func:`fixed_end_matrices`, :func:`state_matrix`);
* the Monte Carlo kernel's reduction of four-mass samples equals the per-sample chains;
* :func:`~torsionchain.modal.modal_poles` gives the roots of ``alpha p^2 + beta p + gamma`` and
  separates a double pole as its docstring says.
"""
from __future__ import annotations

from decimal import Decimal, getcontext

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from conftest import fixed_end_forcing, fixed_end_matrices, free_matrices, state_matrix
from torsionchain import tolerance
from torsionchain.chain import Chain, chain_matrix, reduce_to_motor_axis
from torsionchain.chain import state_matrix as stacked_state_matrix
from torsionchain.modal import DOUBLE_POLE_RTOL, modal_poles
from torsionchain.params import GearTrain, Link
from torsionchain.presets import PAPER_PHYSICAL

EPS = np.finfo(float).eps


def _log(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False).map(lambda e: 10.0 ** e)


@st.composite
def stacked_trains(draw, max_bodies=6, max_samples=4):
    """``(kinds, J (P, N+1), c, b, rb_in, rb_out (P, N))``: P random trains of one link layout
    (the shafts' radii are NaN: the reduction must not read them)."""
    n = draw(st.integers(2, max_bodies))
    kinds = tuple(draw(st.sampled_from(("shaft", "mesh"))) for _ in range(n - 1))
    P = draw(st.integers(1, max_samples))

    def rows(width, value):
        return np.array([[draw(value(i)) for i in range(width)] for _ in range(P)])

    J = rows(n, lambda i: _log(-3, 1))
    c = rows(n - 1, lambda i: _log(7, 10) if kinds[i] == "mesh" else _log(3, 7))
    b = rows(n - 1, lambda i: st.one_of(st.just(0.0), _log(1, 4) if kinds[i] == "mesh" else _log(-2, 1)))
    radius = lambda i: _log(-2, -0.5) if kinds[i] == "mesh" else st.just(np.nan)  # noqa: E731
    return kinds, J, c, b, rows(n - 1, radius), rows(n - 1, radius)


def _train(kinds, J, c, b, rin, rout) -> GearTrain:
    return GearTrain(tuple(J), tuple(Link("mesh", ci, bi, ri, ro) if k == "mesh" else Link("shaft", ci, bi)
                                     for k, ci, bi, ri, ro in zip(kinds, c, b, rin, rout)))


def _reduced_by_hand(kinds, J, c, b, rin, rout):
    """Eqs 1-8 from the physics: ``q_s = phi_s / i_0s`` with ``i_0s`` from ``rb_in q_in = rb_out q_out``;
    a link's physical deflection is ``q_s - q_{s-1}`` (shaft) or ``rb_out q_s - rb_in q_{s-1}`` (mesh),
    so in ``phi`` it is ``d_s (phi_s - phi_{s-1})`` with ``d_s`` the coefficient of ``phi_s``."""
    i = [1.0]
    for k, ri, ro in zip(kinds, rin, rout):
        i.append(i[-1] * (ro / ri) if k == "mesh" else i[-1])
    i = np.array(i)
    d = np.array([(ro if k == "mesh" else 1.0) / i[s + 1] for s, (k, ro) in enumerate(zip(kinds, rout))])
    return J / i**2, c * d**2, b * d**2, i, d


@given(stacked_trains())
def test_stacked_reduction_equals_each_chain(sample):
    kinds, J, c, b, rin, rout = sample
    stacked = reduce_to_motor_axis(kinds, J, c, b, rin, rout)
    N = len(kinds)
    # i_0s: at most N rounded ratio products, squared into J* and c*: (2N + 4) eps with margin 2
    rtol = 2 * (2 * N + 4) * EPS
    for p in range(J.shape[0]):
        ch = Chain.from_train(_train(kinds, J[p], c[p], b[p], rin[p], rout[p]))
        # the same elementwise operations on the same numbers: equal to the last bit
        for got, want in zip(stacked, (ch.J, ch.c, ch.b, ch.ratio, ch.link_factor)):
            np.testing.assert_array_equal(got[p], want)
        for got, want in zip(stacked, _reduced_by_hand(kinds, J[p], c[p], b[p], rin[p], rout[p])):
            np.testing.assert_allclose(got[p], want, rtol=rtol, atol=0)


@given(stacked_trains())
def test_stacked_matrices_equal_the_papers(sample):
    kinds, J, c, b, rin, rout = sample
    Jr, cr, br, _, _ = reduce_to_motor_axis(kinds, J, c, b, rin, rout)
    K, B = chain_matrix(cr), chain_matrix(br)
    Kf, Bf = chain_matrix(cr, fixed_end=True), chain_matrix(br, fixed_end=True)
    A = stacked_state_matrix(Jr[:, 1:], Bf, Kf)
    assert K.shape == (J.shape[0], J.shape[1], J.shape[1]) and Kf.shape == (J.shape[0], len(kinds), len(kinds))
    for p in range(J.shape[0]):
        M_ref, B_ref, K_ref = free_matrices(Jr[p], cr[p], br[p])
        # each entry is one link coefficient or the sum of two: exact in both
        np.testing.assert_array_equal(K[p], K_ref)
        np.testing.assert_array_equal(B[p], B_ref)
        Mf_ref, Bf_ref, Kf_ref = fixed_end_matrices(Jr[p], cr[p], br[p])
        np.testing.assert_array_equal(Kf[p], Kf_ref)
        np.testing.assert_array_equal(Bf[p], Bf_ref)
        A_ref, _ = state_matrix(Mf_ref, Bf_ref, Kf_ref, fixed_end_forcing(Jr[p]))
        # one division and one product per entry (the reference inverts M): 1 ulp each
        np.testing.assert_allclose(A[p], A_ref, rtol=4 * EPS, atol=0)
        fx = Chain.reduced(Jr[p], cr[p], br[p]).fixed_end()
        np.testing.assert_array_equal(fx.state_space()[0], A[p])
    # more leading axes: the same matrices
    np.testing.assert_array_equal(chain_matrix(cr[None, :, :], fixed_end=True)[0], Kf)


@given(st.lists(st.floats(0.05, 0.9), min_size=1, max_size=5), st.integers(0, 2**31))
def test_monte_carlo_reduction_equals_each_four_mass_chain(rels, seed):
    rng = np.random.default_rng(seed)
    names = list(PAPER_PHYSICAL)[: len(rels)] + ["rb2"]
    x = np.array([[PAPER_PHYSICAL[k] * (1 + r * z) for k, r, z in zip(names, rels + [0.3], rng.uniform(-1, 1, 6))]
                  for _ in range(3)])
    base = {**PAPER_PHYSICAL, "b01": 2.0, "b12": 3e3, "b23": 40.0}
    J, c, b = tolerance._reduced("train", base, names, x, None)
    for p in range(x.shape[0]):
        ch = Chain.from_train(GearTrain.four_mass(**{**base, **dict(zip(names, x[p]))}))
        for got, want in zip((J, c, b), (ch.J, ch.c, ch.b)):
            np.testing.assert_array_equal(got[p], want)


def _poles_reference(alpha, beta, gamma):
    """The roots of ``alpha p^2 + beta p + gamma`` in 60-digit decimals, without cancellation
    (the larger real root first, the smaller from ``p1 p2 = gamma / alpha``)."""
    getcontext().prec = 60
    a, b, g = Decimal(alpha), Decimal(beta), Decimal(gamma)
    D = b * b - 4 * a * g
    if D >= 0:
        p2 = (-b - D.sqrt()) / (2 * a)
        return complex(float(g / (a * p2))), complex(float(p2))
    re, im = float(-b / (2 * a)), float((-D).sqrt() / (2 * a))
    return complex(re, im), complex(re, -im)


@given(st.floats(1e-3, 1e3), st.floats(0.0, 1e3), st.floats(1e-3, 1e6))
def test_modal_poles_are_the_roots(alpha, beta, gamma):
    p1, p2 = modal_poles(alpha, beta, gamma)
    size = beta * beta + 4 * alpha * gamma
    for p, ref in zip((p1, p2), _poles_reference(alpha, beta, gamma)):
        disc = abs(2 * alpha * ref + beta)                 # |sqrt(beta^2 - 4 alpha gamma)|
        # the discriminant is rounded by eps * size, its square root then by that / (2 disc), at
        # most sqrt(eps * size) at a double root; -beta + disc cancels: eps (beta + disc); a
        # separated double pole moves by DOUBLE_POLE_RTOL |p|
        d_err = min(2 * EPS * size / max(disc, 1e-300), np.sqrt(2 * EPS * size))
        bound = 4 * (EPS * (beta + disc) + d_err) / (2 * alpha) + 2 * DOUBLE_POLE_RTOL * abs(ref)
        assert abs(p - ref) <= bound, (p, ref, bound)
    assert abs(p1 - p2) >= DOUBLE_POLE_RTOL * abs(p1) * (1 - 1e-6)


def test_double_pole_is_separated_and_stacked():
    # critical damping beta^2 = 4 alpha gamma exactly (alpha = 1, gamma = 4, beta = 4): p = -2
    p1, p2 = modal_poles(np.array([1.0, 1.0]), np.array([4.0, 0.0]), np.array([4.0, 4.0]))
    np.testing.assert_array_equal(p1, [-2 * (1 + DOUBLE_POLE_RTOL), 2j])
    np.testing.assert_array_equal(p2, [-2 * (1 - DOUBLE_POLE_RTOL), -2j])
