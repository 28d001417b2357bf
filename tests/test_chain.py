"""The reduction to the motor axis (eqs 1-9) and the chain formulations (eqs 11, 13, 14).

References are computed here from the *physical* coordinates ``q_s`` of a random gear train:
kinetic energy ``1/2 sum J_s q_s'^2``, link potentials ``1/2 c (q_s - q_{s-1})^2`` (shaft) and
``1/2 c (rb_out q_s - rb_in q_{s-1})^2`` (mesh, eq 2), virtual work of a physical torque, and the
physical stiffness/inertia matrices (Hessians of those energies) solved with scipy.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import (chain_of, fixed_end_forcing, fixed_end_matrices, free_matrices, gear_trains,
                      reduced_chains, state_matrix)
from torsionchain.chain import Chain, chain_matrix
from torsionchain.params import GearTrain, Link
from torsionchain.presets import PAPER_PHYSICAL, preset_chain, preset_train


# ------------------------------------------------------------------ physical references
def physical_ratios(train: GearTrain) -> np.ndarray:
    """``i_0s`` from rigid gear kinematics ``rb_in q_in = rb_out q_out`` (paper sign convention)."""
    i = [1.0]
    for lk in train.links:
        i.append(i[-1] * (lk.rb_out / lk.rb_in if lk.kind == "mesh" else 1.0))
    return np.array(i)


def link_vectors(train: GearTrain) -> np.ndarray:
    """Row s: the physical deflection of link s is ``a_s . q`` (rad for shafts, m for meshes)."""
    n = train.n_bodies
    a = np.zeros((n - 1, n))
    for s, lk in enumerate(train.links):
        if lk.kind == "mesh":
            a[s, s], a[s, s + 1] = -lk.rb_in, lk.rb_out      # theta = rb2 q2 - rb1 q1
        else:
            a[s, s], a[s, s + 1] = -1.0, 1.0
    return a


def physical_energies(train, q, qd):
    J = np.array(train.inertias)
    a = link_vectors(train)
    c = np.array([lk.stiffness for lk in train.links])
    b = np.array([lk.damping for lk in train.links])
    T = 0.5 * np.sum(J * qd**2)
    V = 0.5 * np.sum(c * (a @ q) ** 2)
    P = np.sum(b * (a @ qd) ** 2)            # dissipated power, 2 x Rayleigh function
    forces = c * (a @ q) + b * (a @ qd)       # shaft torque [N m] / mesh force [N]
    return T, V, P, forces


def vectors(n, seed):
    rng = np.random.default_rng(seed)
    return rng.normal(size=n), rng.normal(size=n) * 10


# ------------------------------------------------------------------ reduction (eqs 1-8)
@given(gear_trains(), st.integers(0, 2**31))
def test_reduction_preserves_energies_and_link_loads(train, seed):
    ch = Chain.from_train(train)
    q, qd = vectors(train.n_bodies, seed)
    phi, phid = ch.to_reduced(q), ch.to_reduced(qd)
    T, V, P, forces = physical_energies(train, q, qd)
    assert ch.kinetic_energy(phid) == pytest.approx(T, rel=1e-12)
    assert ch.potential_energy(phi) == pytest.approx(V, rel=1e-12, abs=1e-14 * V)
    assert ch.dissipation_rate(phid) == pytest.approx(P, rel=1e-12, abs=1e-300)
    np.testing.assert_allclose(ch.link_forces(phi, phid), forces, rtol=1e-10, atol=1e-12 * np.abs(forces).max())
    np.testing.assert_allclose(ch.link_deflections(phi), link_vectors(train) @ q, rtol=1e-10,
                               atol=1e-13 * np.abs(phi).max())
    # the reduced quadratic forms are the paper's matrices (eqs 3-8)
    M, B, K = free_matrices(ch.J, ch.c, ch.b)
    assert 0.5 * phid @ M @ phid == pytest.approx(T, rel=1e-12)
    assert 0.5 * phi @ K @ phi == pytest.approx(V, rel=1e-9, abs=1e-12 * (0.5 * np.abs(phi) @ np.abs(K) @ np.abs(phi)))


@given(gear_trains(), st.integers(0, 2**31))
def test_round_trip_and_ratios(train, seed):
    ch = Chain.from_train(train)
    q, _ = vectors(train.n_bodies, seed)
    # the library's ratios describe a rigid rotation: phi = 1 maps to q with every link undeformed
    q_lib = ch.to_physical(np.ones(train.n_bodies))
    np.testing.assert_allclose(link_vectors(train) @ q_lib, 0.0, atol=1e-13 * np.abs(q_lib).max())
    np.testing.assert_allclose(q_lib[0], 1.0, rtol=0)                  # the rotor is the reference axis
    np.testing.assert_allclose(ch.to_physical(ch.to_reduced(q)), q, rtol=1e-14)
    np.testing.assert_allclose(ch.to_reduced(ch.to_physical(q)), q, rtol=1e-14)
    # rigid rotation of the whole train: q_s = Omega / i_0s (every link undeformed) <-> phi = Omega 1
    q_rigid = 1.7 / physical_ratios(train)
    np.testing.assert_allclose(link_vectors(train) @ q_rigid, 0.0, atol=1e-13)
    np.testing.assert_allclose(ch.to_reduced(q_rigid), 1.7, rtol=1e-14)


@given(gear_trains(), st.integers(0, 2**31))
def test_generalized_torque_by_virtual_work(train, seed):
    ch = Chain.from_train(train)
    rng = np.random.default_rng(seed)
    dq = rng.normal(size=train.n_bodies)
    dphi = ch.to_reduced(dq)
    for body in range(train.n_bodies):
        Mc = rng.normal() * 100
        # delta W = Mc delta q_body = M_body delta phi_body  (eq 9)
        assert ch.generalized_torque(body, Mc) * dphi[body] == pytest.approx(Mc * dq[body], rel=1e-12)


def test_generalized_drag_torque_is_Mc_over_i12():
    train = preset_train("paper-physical")
    ch = Chain.from_train(train)
    i12 = PAPER_PHYSICAL["rb2"] / PAPER_PHYSICAL["rb1"]
    assert ch.generalized_torque(3, 30.0) == pytest.approx(30.0 / i12, rel=1e-15)   # M3 = Mc / i12
    assert ch.generalized_torque(0, 30.0) == 30.0


@settings(max_examples=20)
@given(gear_trains(damped=False))
def test_reduced_free_modes_equal_physical_modes(train):
    """Natural frequencies are coordinate-free: the physical Hessians give the same k."""
    ch = Chain.from_train(train)
    a = link_vectors(train)
    c = np.array([lk.stiffness for lk in train.links])
    Kq = a.T @ (c[:, None] * a)
    Mq = np.diag(train.inertias)
    lam_q = sla.eigh(Kq, Mq, eigvals_only=True)
    M, _, K = free_matrices(ch.J, ch.c)
    lam_phi = sla.eigh(K, M, eigvals_only=True)
    tol = 1e-10 * lam_q.max()
    np.testing.assert_allclose(lam_phi, lam_q, rtol=1e-8, atol=tol)


def test_paper_physical_preset_reduces_to_paper_chain():
    ch = preset_chain("paper-physical")
    np.testing.assert_allclose(ch.J, [0.6, 2.9e-3, 1.5e-2, 2.7], rtol=1e-14)
    np.testing.assert_allclose(ch.c, [8e5, 1.44e6, 1.2e6], rtol=1e-14)
    assert ch.kinds == ("shaft", "mesh", "shaft")
    # eq 2: theta12 = rb1 (phi2 - phi1); theta23 = (phi3 - phi2) / i12
    np.testing.assert_allclose(ch.link_factor, [1.0, 0.04, 1.0 / 3.0], rtol=1e-14)


# ------------------------------------------------------------------ formulations (eqs 11, 13, 14)
@given(reduced_chains())
def test_system_matrices_are_the_papers(sample):
    J, c, b, _ = sample
    ch = chain_of(sample)
    M, B, K = free_matrices(J, c, b)
    fr = ch.free()
    np.testing.assert_array_equal(fr.M, M)
    np.testing.assert_allclose(fr.B, B, rtol=0, atol=0)
    np.testing.assert_allclose(fr.K, K, rtol=0, atol=0)
    np.testing.assert_array_equal(chain_matrix(c, len(J)), K)
    Mf, Bf, Kf = fixed_end_matrices(J, c, b)
    fx = ch.fixed_end()
    np.testing.assert_array_equal(fx.M, Mf)
    np.testing.assert_array_equal(fx.B, Bf)
    np.testing.assert_array_equal(fx.K, Kf)
    np.testing.assert_array_equal(fx.F, fixed_end_forcing(J))
    for sysm, (Mx, Bx, Kx, F) in ((fr, (M, B, K, fr.F)), (fx, (Mf, Bf, Kf, fixed_end_forcing(J)))):
        A, Bu = sysm.state_space()
        A_ref, Bu_ref = state_matrix(Mx, Bx, Kx, F)
        np.testing.assert_allclose(A, A_ref, rtol=1e-15, atol=0)
        np.testing.assert_allclose(Bu, Bu_ref, rtol=1e-15, atol=0)
    # free-system inputs: M0 on the rotor, M_N on the last body
    np.testing.assert_array_equal(fr.F[:, 0], np.eye(len(J))[0])
    np.testing.assert_array_equal(fr.F[:, 1], np.eye(len(J))[-1])


@given(reduced_chains(), st.integers(0, 2**31))
def test_fixed_end_equals_free_system_with_prescribed_rotor(sample, seed):
    """eq 13 is eq 11 rewritten in theta_s = phi_s - phi_0: the residuals agree for any state."""
    J, c, b, _ = sample
    ch = chain_of(sample)
    n = len(J)
    rng = np.random.default_rng(seed)
    phi, phid, phidd = rng.normal(size=(3, n))
    MN = rng.normal()
    M, B, K = free_matrices(J, c, b)
    # torques the free system needs for this motion (eq 11)
    torques = M @ phidd + B @ phid + K @ phi
    fx = ch.fixed_end()
    th, thd, thdd = phi[1:] - phi[0], phid[1:] - phid[0], phidd[1:] - phidd[0]
    rhs = fx.F @ np.array([phidd[0], MN])
    lhs = fx.M @ thdd + fx.B @ thd + fx.K @ th
    # eq 13: J theta'' + B theta' + C theta = M - J 1 phi0'', with M the torques on masses 1..N
    # (M_N on the last one); so lhs - rhs = torques[1:] - (0, .., M_N)
    np.testing.assert_allclose(lhs - rhs + np.r_[np.zeros(n - 2), MN] - torques[1:], 0.0,
                               atol=1e-9 * (np.abs(torques).max() + np.abs(lhs).max()))
    # the rotor equation of eq 13: M0 = J0 phi0'' - b1 theta1' - c1 theta1
    M0 = fx.drive_torque(th[0], thd[0], phidd[0])
    assert M0 == pytest.approx(torques[0], rel=1e-9, abs=1e-9 * np.abs(torques).max())


def test_damping_factor_and_models():
    ch = Chain.reduced([1.0, 2.0, 3.0], [10.0, 20.0], [1.0, 2.0])
    assert ch.damping_factor == pytest.approx(0.1)
    assert Chain.reduced([1.0, 2.0, 3.0], [10.0, 20.0], [1.0, 1.0]).damping_factor is None
    from torsionchain.params import Damping
    d = ch.with_damping(Damping("positional", psi=0.4, nu=350.0))
    np.testing.assert_allclose(d.b, 0.4 / (2 * np.pi * 350.0) * np.array([10.0, 20.0]), rtol=1e-15)
    assert ch.with_damping(Damping("viscous")) is ch
    assert ch.with_damping(None) is ch
    np.testing.assert_array_equal(ch.with_b([0.0, 5.0]).b, [0.0, 5.0])
    from torsionchain.params import ParameterError
    with pytest.raises(ParameterError, match=r"b = \[1.0\]"):
        ch.with_b([1.0])


def test_mesh_between_meshes_uses_incoming_ratio():
    """Hand example: shaft, mesh (x2), mesh (x1/4), shaft -- each link factor from eq 2."""
    train = GearTrain((1.0, 2.0, 3.0, 4.0, 5.0),
                      (Link("shaft", 10.0), Link("mesh", 1e6, 0.0, 0.1, 0.2),
                       Link("mesh", 2e6, 0.0, 0.2, 0.05), Link("shaft", 30.0)))
    ch = Chain.from_train(train)
    np.testing.assert_allclose(ch.ratio, [1, 1, 2, 0.5, 0.5])
    np.testing.assert_allclose(ch.J, [1, 2, 3 / 4, 4 / 0.25, 5 / 0.25])
    np.testing.assert_allclose(ch.link_factor, [1.0, 0.1, 0.2 / 2, 1 / 0.5])
    np.testing.assert_allclose(ch.c, [10.0, 1e6 * 0.01, 2e6 * 0.01, 30.0 * 4])
