"""Tests of the independent Exudyn model (validation/exudyn_model.py, torsionchain.validation.exudyn_model).

Every expected value is computed here, independently of Exudyn:
* eigenvalues of the paper's REDUCED chain (eqs. 4, 6) with scipy.linalg.eigh,
* closed-form statics of the physical chain,
* scipy solve_ivp (Radau, rtol 1e-10) of the PHYSICAL 4-axis ODE written out
  link by link below,
* exact discrete solutions of the trapezoidal rule and of classical RK4 for a
  single undamped mode (mode shape from the reduced chain, mapped back to the
  physical axes with eq. 1).
"""
from __future__ import annotations

import os

import numpy as np
import pytest
import scipy.linalg as sla

from torsionchain.timeresp import TimeResponse

exudyn = pytest.importorskip("exudyn")

from torsionchain.validation.exudyn_model import (  # noqa: E402
    PAPER_PHYSICAL, STATE_LABELS, ExudynGearTrain)
from references import solve_ivp  # noqa: E402 - checked: fails with the solver's message

MESHES = ["spring-damper-ext", "generic-ode2"]
SOLVERS = ["generalized-alpha", "trapezoidal", "RK44"]

# a second, non-paper parameter set (gear ratio 1.8, all values different)
OTHER = dict(J0=0.35, J1=7.0e-3, J2=0.05, J3=4.0, c01=3.0e5, c12=4.0e8,
             c23=2.5e6, b01=0.0, b12=0.0, b23=0.0, rb1=0.05, rb2=0.09)


# --------------------------------------------------------------- references
def reduced(p):
    """Paper eqs. (4), (6), (8): inertia, stiffness, damping on motor axis."""
    i = p["rb2"] / p["rb1"]
    J = np.array([p["J0"], p["J1"], p["J2"] / i**2, p["J3"] / i**2])
    c = np.array([p["c01"], p["rb1"]**2 * p["c12"], p["c23"] / i**2])
    b = np.array([p["b01"], p["rb1"]**2 * p["b12"], p["b23"] / i**2])
    return i, J, c, b


def chain_matrix(k):
    """Tridiagonal chain matrix of 4 masses linked by k[0..2]."""
    K = np.zeros((4, 4))
    for s, ks in enumerate(k):
        K[s:s + 2, s:s + 2] += ks * np.array([[1, -1], [-1, 1]])
    return K


def reduced_frequencies(p, system):
    _, J, c, _ = reduced(p)
    K = chain_matrix(c)
    M = np.diag(J)
    if system == "fixed-end":
        K, M = K[1:, 1:], M[1:, 1:]
    return np.sqrt(np.abs(sla.eigh(K, M, eigvals_only=True)))


def physical_link_torques(p, q, v, M0, Mc):
    """Generalized torques on q0..q3 from the physical links (module doc)."""
    T01 = p["c01"] * (q[1] - q[0]) + p["b01"] * (v[1] - v[0])
    th = p["rb2"] * q[2] - p["rb1"] * q[1]
    thd = p["rb2"] * v[2] - p["rb1"] * v[1]
    F12 = p["c12"] * th + p["b12"] * thd
    T23 = p["c23"] * (q[3] - q[2]) + p["b23"] * (v[3] - v[2])
    return np.array([M0 + T01, -T01 + p["rb1"] * F12,
                     -p["rb2"] * F12 + T23, -T23 + Mc])


def reference_physical(p, system, t_eval, M0=lambda t: 0.0,
                       Mc=lambda t: 0.0, rotor_motion=None):
    """solve_ivp(Radau, rtol=1e-10) of the physical ODE; returns q (n, 4)."""
    J = np.array([p["J0"], p["J1"], p["J2"], p["J3"]])
    T = t_eval[-1]
    if system == "free":
        def rhs(t, y):
            return np.r_[y[4:], physical_link_torques(p, y[:4], y[4:],
                                                       M0(t), Mc(t)) / J]
        n = 8
    else:
        def rhs(t, y):
            phi, w, _ = rotor_motion(t)
            q = np.r_[phi, y[:3]]
            v = np.r_[w, y[3:]]
            return np.r_[y[3:], physical_link_torques(p, q, v, 0.0,
                                                       Mc(t))[1:] / J[1:]]
        n = 6
    # the ODE is linear: constant Jacobian from unit perturbations
    f0 = rhs(0.0, np.zeros(n))
    jac = np.column_stack([rhs(0.0, e) - f0 for e in np.eye(n)])
    sol = solve_ivp(rhs, (0.0, T), np.zeros(n), method="Radau", rtol=1e-10,
                    atol=1e-14, t_eval=t_eval, jac=jac)
    assert sol.success
    if system == "free":
        return sol.y[:4].T
    phi0 = np.array([rotor_motion(t)[0] for t in t_eval])
    return np.column_stack([phi0, sol.y[:3].T])


def deflections(q, i):
    """Reduced link deflections phi_s - phi_{s-1} (eq. 1), (n, 3)."""
    phi = np.column_stack([q[:, 0], q[:, 1], i * q[:, 2], i * q[:, 3]])
    return np.diff(phi, axis=1)


def damped_paper(zeta=0.05):
    """Paper preset with link damping giving roughly zeta on the modes the
    links dominate (mesh ~29048 rad/s, shaft 0-1 ~10243, shaft 2-3 ~364)."""
    p = dict(PAPER_PHYSICAL)
    p["b01"] = 2 * zeta * 8.0e5 / 10243.0
    p["b12"] = 2 * zeta * 1.44e6 / 29048.0 / p["rb1"]**2
    p["b23"] = 2 * zeta * 1.2e6 / 364.0 * 9.0
    return p


# ------------------------------------------------------------------ preset
def test_preset_reduces_to_paper_example():
    assert set(PAPER_PHYSICAL) == {"J0", "J1", "J2", "J3", "c01", "c12",
                                   "c23", "b01", "b12", "b23", "rb1", "rb2"}
    i, J, c, b = reduced(PAPER_PHYSICAL)
    assert i == pytest.approx(3.0)
    np.testing.assert_allclose(J, [0.6, 2.9e-3, 1.5e-2, 2.7], rtol=1e-12)
    np.testing.assert_allclose(c, [8e5, 1.44e6, 1.2e6], rtol=1e-12)
    np.testing.assert_array_equal(b, 0.0)


# ------------------------------------------------------------- eigenvalues
@pytest.mark.parametrize("mesh", MESHES)
@pytest.mark.parametrize("params", [PAPER_PHYSICAL, OTHER],
                         ids=["paper", "other"])
def test_natural_frequencies_fixed_end(mesh, params):
    model = ExudynGearTrain.from_dict(params, mesh=mesh)
    w = model.natural_frequencies("fixed-end")
    ref = reduced_frequencies(params, "fixed-end")
    assert w.shape == (3,)
    np.testing.assert_allclose(w, ref, rtol=1e-6)
    if params is PAPER_PHYSICAL:       # the paper's (rounded) example values
        np.testing.assert_allclose(w, [364.6, 10243.3, 29048.2], rtol=1e-4)


@pytest.mark.parametrize("mesh", MESHES)
@pytest.mark.parametrize("params", [PAPER_PHYSICAL, OTHER],
                         ids=["paper", "other"])
def test_natural_frequencies_free(mesh, params):
    model = ExudynGearTrain.from_dict(params, mesh=mesh)
    w = model.natural_frequencies("free")
    ref = reduced_frequencies(params, "free")
    assert w.shape == (4,)
    assert np.all(np.diff(w) > 0)
    assert abs(w[0]) < 1e-6 * ref[-1]          # rigid-body mode ~0
    np.testing.assert_allclose(w[1:], ref[1:], rtol=1e-6)


def test_damping_does_not_change_undamped_frequencies():
    p = damped_paper()
    w = ExudynGearTrain.from_dict(p).natural_frequencies("fixed-end")
    np.testing.assert_allclose(w, reduced_frequencies(p, "fixed-end"),
                               rtol=1e-6)


# ------------------------------------------------------------------ statics
@pytest.mark.parametrize("mesh", MESHES)
@pytest.mark.parametrize("params", [PAPER_PHYSICAL, OTHER],
                         ids=["paper", "other"])
@pytest.mark.parametrize("Mc", [1000.0, -250.0])
def test_static_deflection_closed_form(mesh, params, Mc):
    p = params
    q = ExudynGearTrain.from_dict(p, mesh=mesh).static_deflection(Mc)
    # equilibrium link by link, rotor held (q0 = 0):
    # mass 3: c23 (q3 - q2) = Mc; mass 2: rb2 F12 = c23 (q3 - q2) -> F12 = Mc/rb2
    # mass 1: c01 q1 = rb1 F12; mesh: rb2 q2 - rb1 q1 = F12 / c12
    F12 = Mc / p["rb2"]
    q1 = p["rb1"] * F12 / p["c01"]
    q2 = (F12 / p["c12"] + p["rb1"] * q1) / p["rb2"]
    q3 = q2 + Mc / p["c23"]
    ref = np.array([0.0, q1, q2, q3])
    assert q.shape == (4,)
    assert abs(q[0]) < 1e-12 * abs(q3)
    np.testing.assert_allclose(q[1:], ref[1:], rtol=1e-9)
    assert q[3] - q[2] == pytest.approx(Mc / p["c23"], rel=1e-9)
    # reduced-chain form: phi3 = i q3 = (Mc/i) * sum(1/c*)
    i, _, c, _ = reduced(p)
    assert i * q[3] == pytest.approx(Mc / i * np.sum(1.0 / c), rel=1e-9)


# --------------------------------------------- single-mode discrete solution
def _mode_initial_state(p, mode, amplitude=1e-4):
    _, J, c, _ = reduced(p)
    K = chain_matrix(c)[1:, 1:]
    w2, V = sla.eigh(K, np.diag(J[1:]))
    phi = V[:, mode] / np.abs(V[:, mode]).max() * amplitude
    i = p["rb2"] / p["rb1"]
    return np.sqrt(w2[mode]), np.r_[0.0, phi[0], phi[1] / i, phi[2] / i]


@pytest.mark.parametrize("solver,kw", [
    ("generalized-alpha", dict(spectral_radius=1.0)),
    ("trapezoidal", {}),
    ("RK44", {}),
])
@pytest.mark.parametrize("mode", [0, 2])
def test_single_mode_matches_exact_discrete_solution(solver, kw, mode):
    """Undamped fixed-end system started in a mode shape of the REDUCED chain.

    The exact discrete solution of a linear oscillator is known:
    trapezoidal rule / Newmark(1/4, 1/2) / generalized-alpha(rho=1):
    x_n = x_0 cos(n h w_d), tan(w_d h / 2) = w h / 2;
    classical RK4: x_n = x_0 Re(R(i w h)^n), R(z) = 1 + z + z^2/2 + z^3/6 +
    z^4/24.  Agreement to round-off proves that Exudyn's physical model has
    exactly this mode (frequency AND shape) -- including the stiff mesh mode.
    """
    p = PAPER_PHYSICAL
    w, q0 = _mode_initial_state(p, mode)
    h, T = 1e-5, 0.01
    res = ExudynGearTrain.from_dict(p).simulate_fixed_end(
        lambda t: (0.0, 0.0, 0.0), 0.0, T, h, solver=solver, q_init=q0, **kw)
    x = res.states[:, :4][:, 1:] / q0[1:]
    n = np.arange(len(res.time))
    z = w * h
    if solver == "RK44":
        R = 1 + 1j * z + (1j * z)**2 / 2 + (1j * z)**3 / 6 + (1j * z)**4 / 24
        xd = np.real(R**n)
    else:
        xd = np.cos(n * 2.0 * np.arctan(z / 2.0))
    err = np.abs(x - xd[:, None]).max()
    assert err < 1e-8, err
    np.testing.assert_array_equal(res.states[:, :4][:, 0], 0.0)


# ----------------------------------------------------------- fixed-end run
def _rotor_const_acc(t):
    return 5.0 * t * t, 10.0 * t, 10.0


@pytest.fixture(scope="module")
def fixed_end_reference():
    p = damped_paper()
    t_eval = np.linspace(0.0, 0.05, 501)
    q = reference_physical(p, "fixed-end", t_eval, Mc=lambda t: -200.0,
                           rotor_motion=_rotor_const_acc)
    return p, t_eval, q


def _run_error(res, t_eval, q_ref, i):
    idx = np.rint(t_eval / res.info["step_size"]).astype(int)
    np.testing.assert_allclose(res.time[idx], t_eval, atol=1e-12)
    D, Dr = deflections(res.states[:, :4][idx], i), deflections(q_ref, i)
    return np.max(np.abs(D - Dr).max(axis=0) / np.abs(Dr).max(axis=0))


# error bounds at h = 1e-5 (relative to the max deflection of each link);
# measured: GA(0.8) 7.9e-6, trapezoidal 7.5e-6, RK44 2.1e-8.  Second-order
# schemes: error ~ (w h)^2 for the excited modes (verified order 2 below),
# RK44: ~ (w h)^4 plus the 1e-10 reference tolerance.
TOL_H1E5 = {"generalized-alpha": 3e-5, "trapezoidal": 3e-5, "RK44": 3e-7}


@pytest.mark.parametrize("solver", SOLVERS)
def test_fixed_end_runup_vs_solve_ivp(fixed_end_reference, solver):
    p, t_eval, q_ref = fixed_end_reference
    model = ExudynGearTrain.from_dict(p)
    res = model.simulate_fixed_end(_rotor_const_acc, lambda t: -200.0,
                                   0.05, 1e-5, solver=solver)
    assert isinstance(res, TimeResponse) and res.state_labels == STATE_LABELS
    assert res.info["solver"] == solver and res.info["step_size"] == 1e-5
    assert res.states[:, :4].shape == res.states[:, 4:].shape == (5001, 4)
    assert res.time.shape == (5001,)
    np.testing.assert_allclose(res.time, np.arange(5001) * 1e-5, atol=1e-12)
    # prescribed rotor motion is reproduced
    np.testing.assert_allclose(res.states[:, :4][:, 0], 5.0 * res.time**2, atol=1e-12)
    werr = np.abs(res.states[:, 4:][:, 0] - 10.0 * res.time)
    if solver == "generalized-alpha":
        # index-3 generalized-alpha (rho_inf = 0.8) enforces the constraint on
        # position level only; the rotor velocity shows the known, decaying
        # start-up oscillation (measured 2e-6 rad/s at step 4, 1e-12 at end)
        assert werr.max() < 1e-5
        assert werr[len(werr) // 2:].max() < 1e-9
    else:
        assert werr.max() < 1e-8
    err = _run_error(res, t_eval, q_ref, model.i12)
    print(f"fixed-end {solver} h=1e-5: rel. deflection error {err:.2e}, "
          f"wall {res.info['wall_s']:.3f} s")
    assert err < TOL_H1E5[solver]
    # absolute angles as well
    idx = np.rint(t_eval / 1e-5).astype(int)
    assert np.abs(res.states[:, :4][idx] - q_ref).max() < 1e-7


@pytest.mark.parametrize("solver", ["generalized-alpha", "trapezoidal"])
def test_fixed_end_second_order_convergence(fixed_end_reference, solver):
    p, t_eval, q_ref = fixed_end_reference
    model = ExudynGearTrain.from_dict(p)
    errs = [_run_error(model.simulate_fixed_end(
        _rotor_const_acc, -200.0, 0.05, h, solver=solver), t_eval, q_ref,
        model.i12) for h in (5e-5, 2.5e-5)]
    assert 3.0 < errs[0] / errs[1] < 5.0, errs


def test_fixed_end_mesh_models_agree(fixed_end_reference):
    p, t_eval, q_ref = fixed_end_reference
    r = [ExudynGearTrain.from_dict(p, mesh=m).simulate_fixed_end(
        _rotor_const_acc, -200.0, 0.05, 1e-5) for m in MESHES]
    assert np.abs(r[0].states - r[1].states).max() < 1e-10


# ---------------------------------------------------------------- free run
M0_STEP, MC_CONST = 300.0, -150.0


def _M0(t):
    return M0_STEP if t >= 0.0 else 0.0


def _Mc(t):
    return MC_CONST


@pytest.fixture(scope="module")
def free_reference():
    p = damped_paper()
    t_eval = np.linspace(0.0, 0.05, 501)
    q = reference_physical(p, "free", t_eval, M0=_M0, Mc=_Mc)
    return p, t_eval, q


TOL_FREE_H1E5 = {"generalized-alpha": 1e-4, "trapezoidal": 1e-4,
                 "RK44": 1e-6}   # measured 3.4e-5, 3.3e-5, 1.1e-7


@pytest.mark.parametrize("solver", SOLVERS)
def test_free_torque_step_vs_solve_ivp(free_reference, solver):
    p, t_eval, q_ref = free_reference
    model = ExudynGearTrain.from_dict(p)
    i = model.i12
    res = model.simulate_free(_M0, _Mc, 0.05, 1e-5, solver=solver)
    assert res.states[:, :4].shape == (5001, 4)
    err = _run_error(res, t_eval, q_ref, i)
    print(f"free {solver} h=1e-5: rel. deflection error {err:.2e}, "
          f"wall {res.info['wall_s']:.3f} s")
    assert err < TOL_FREE_H1E5[solver]
    idx = np.rint(t_eval / 1e-5).astype(int)
    assert np.abs(res.states[:, :4][idx] - q_ref).max() < 1e-6

    # rigid-body motion: sum_s J_s* phi_s'' = M0 + Mc / i12 holds exactly for
    # the physical equations (internal link torques cancel), so the inertia
    # weighted mean angle on the motor axis moves with constant acceleration
    _, Jr, _, _ = reduced(p)
    a = (M0_STEP + MC_CONST / i) / Jr.sum()
    phi = np.column_stack([res.states[:, :4][:, 0], res.states[:, :4][:, 1], i * res.states[:, :4][:, 2],
                           i * res.states[:, :4][:, 3]])
    phic = phi @ Jr / Jr.sum()
    assert np.abs(phic - 0.5 * a * res.time**2).max() < 1e-9 * 0.5 * a * 0.05**2
    wc = np.column_stack([res.states[:, 4:][:, 0], res.states[:, 4:][:, 1], i * res.states[:, 4:][:, 2],
                          i * res.states[:, 4:][:, 3]]) @ Jr / Jr.sum()
    assert np.abs(wc - a * res.time).max() < 1e-8 * a * 0.05

    # gear kinematics: q1 ~ i12 q2 up to the (small) mesh deflection, whose
    # quasi-static value under the rigid acceleration a is
    # phi1 - phi2 = (M0 - (J0* + J1*) a) / c2*   (free body of masses 0, 1)
    _, _, c, _ = reduced(p)
    d12_qs = (M0_STEP - (Jr[0] + Jr[1]) * a) / c[1]
    d12 = res.states[:, :4][:, 1] - i * res.states[:, :4][:, 2]
    assert np.abs(d12).max() < 0.01 * res.states[:, :4][-1, 1]
    late = res.time > 0.04
    assert np.mean(d12[late]) == pytest.approx(d12_qs, rel=0.05)


# ------------------------------------------------------------ housekeeping
def test_no_files_written_and_calls_independent(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    model = ExudynGearTrain.from_dict(PAPER_PHYSICAL)
    r1 = model.simulate_free(100.0, 0.0, 1e-3, 1e-5)
    model.natural_frequencies()
    model.static_deflection(10.0)
    r2 = model.simulate_free(100.0, 0.0, 1e-3, 1e-5)
    np.testing.assert_array_equal(r1.states, r2.states)
    assert os.listdir(tmp_path) == []


def test_invalid_arguments():
    model = ExudynGearTrain.from_dict(PAPER_PHYSICAL)
    with pytest.raises(ValueError):
        model.simulate_free(1.0, 0.0, 1e-3, 1e-5, solver="euler")
    with pytest.raises(ValueError):
        model.natural_frequencies("clamped")
    with pytest.raises(ValueError):
        ExudynGearTrain.from_dict(PAPER_PHYSICAL, mesh="rigid")
