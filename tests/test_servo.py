"""The servo axis (torsionchain.servo) against independent computations.

* poles: the loop assembled block by block in python-control (tests/servo_reference.py) and
  closed by ``control.interconnect``; continuous and sampled (``control.c2d``);
* margins: a brute-force frequency grid over that independently assembled loop, every sign change
  refined by Brent's method;
* static error: the series-spring closed form;
* harmonic error: python-control's frequency response of its own closed loop;
* the sampled loop: scipy's ``solve_ivp`` of the continuous plant with the controller written out
  in the test, its output held over each sample;
* the stability limit of the full closed loop: the gain margin of the position loop broken at
  ``Kv``, by brute-force frequency search, and Nyquist's encirclement count either side of it.
"""
from __future__ import annotations

import control as ct
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.optimize import brentq, linear_sum_assignment

import servo_reference as ref
from conftest import reduced_chains
from references import solve_ivp
from torsionchain.chain import Chain
from torsionchain.params import Damping, Load, ParameterError
from torsionchain.presets import preset_chain
from torsionchain.profiles import trapezoid
from torsionchain.servo import (ServoParams, harmonic_error, loop_at_plant_input, margins, poles, static_error,
                                transient_response)
from torsionchain.servo.design import stability_limit

EPS = np.finfo(float).eps
#: the brief's bound for the poles; the eigenvalue perturbation bound eps ||A|| cond(V) / |lambda| of
#: these loops is ~1e-12 (two assemblies of the same matrix differ by rounding only)
POLE_RTOL = 1e-9


def paper_chain():
    """The paper's chain (section 3) with stiffness-proportional damping, zeta_1 ~ 0.014."""
    return preset_chain("paper").with_damping(Damping("proportional", lam=7.5e-5))


CONFIGS = [
    dict(),
    dict(feedback="load"),
    dict(T_i=0.0),
    dict(Tn=0.0),
    dict(current="armature"),
    dict(Ts=1.25e-4),
    dict(Ts=1.25e-4, feedback="load"),
    dict(Ts=1e-4, current="armature", feedback="load"),
    dict(Ts=2.5e-4, T_i=0.0),
]


def _match(a, b):
    """Pairs of ``a`` and ``b`` nearest each other (an assignment, not a sort: conjugates and near-equal
    real parts cannot swap)."""
    D = np.abs(a[:, None] - b[None, :])
    r, c = linear_sum_assignment(D)
    return a[r], b[c]


def _reference_poles(chain, servo):
    p = ct.poles(ref.closed_loop(chain, servo))
    if servo.Tn == 0.0:       # the reference's PI block keeps its idle integrator: pole 0 (1 sampled)
        idle = 1.0 if servo.Ts else 0.0
        j = np.argmin(np.abs(p - idle))
        assert abs(p[j] - idle) < 1e-12
        p = np.delete(p, j)
    return p


@pytest.mark.parametrize("kw", CONFIGS, ids=[",".join(f"{k}={v}" for k, v in c.items()) or "default" for c in CONFIGS])
def test_poles_equal_python_control(kw):
    chain = paper_chain()
    servo = ServoParams(Kv=80.0, ff_velocity=1.0, ff_acceleration=0.9, **kw)
    p = poles(chain, servo)
    mine = p.z if servo.sampled else p.s
    theirs = _reference_poles(chain, servo)
    assert mine.size == theirs.size
    a, b = _match(mine, theirs)
    np.testing.assert_array_less(np.abs(a - b), POLE_RTOL * np.abs(a))
    assert p.stable == bool(np.all(np.abs(theirs) < 1.0) if servo.sampled else np.all(theirs.real < 0))


@given(sample=reduced_chains(damping=("proportional", "general")),
       kv=st.floats(1.0, 300.0), kp_scale=st.floats(10.0, 2000.0), tn=st.floats(1e-3, 0.1),
       feedback=st.sampled_from(("motor", "load")), ts=st.sampled_from((0.0, 1e-4, 5e-4)))
def test_poles_equal_python_control_for_random_axes(sample, kv, kp_scale, tn, feedback, ts):
    J, c, b, _ = sample
    chain = Chain.reduced(J, c, b)
    servo = ServoParams(Kv=kv, Kp=kp_scale * float(np.sum(J)), Tn=tn, feedback=feedback, Ts=ts)
    p = poles(chain, servo)
    mine = p.z if servo.sampled else p.s
    theirs = _reference_poles(chain, servo)
    a, b2 = _match(mine, theirs)
    np.testing.assert_array_less(np.abs(a - b2), POLE_RTOL * np.abs(a) + _pole_bound(chain, servo, a))


def _pole_bound(chain, servo, lam_at):
    """The first-order rounding bound of each pole, ``64 eps ||A_b|| kappa_i`` (``A_b`` the balanced
    closed-loop matrix of the reference, ``kappa_i`` the pole's condition number from its left and
    right eigenvectors), at the poles nearest ``lam_at``."""
    import scipy.linalg as sla

    Ab = sla.matrix_balance(ct.ss(ref.closed_loop(chain, servo)).A, permute=False)[0]
    lam, VL, VR = sla.eig(Ab, left=True, right=True)
    kappa = np.linalg.norm(VL, axis=0) * np.linalg.norm(VR, axis=0) / np.abs(np.sum(VL.conj() * VR, axis=0))
    j = np.argmin(np.abs(lam_at[:, None] - lam[None, :]), axis=1)
    return 64 * EPS * np.linalg.norm(Ab, 2) * kappa[j]


# ----------------------------------------------------------------------------- margins
def _grid_values(sys, pts):
    """A SISO ``sys`` at many points, ``D + C (p I - A)^-1 B`` by one batched solve (a grid to find
    brackets in; every root is then refined with python-control's own evaluation)."""
    A, B, C = (np.asarray(m, dtype=complex) for m in (sys.A, sys.B, sys.C))
    n = A.shape[0]
    M = pts[:, None, None] * np.eye(n)[None] - A[None]
    x = np.linalg.solve(M, np.broadcast_to(B, (pts.size, n, 1)))
    return float(np.asarray(sys.D)[0, 0]) + (C @ x)[:, 0, 0]


def _brute_force_margins(sys, dt):
    """Every gain and negative-real-axis crossing of ``sys`` on a dense log grid, refined by Brent."""
    wmax = np.pi / dt * (1 - 1e-9) if dt else 1e6
    w = np.geomspace(1e-1, wmax, 40001)
    pts = np.exp(1j * w * dt) if dt else 1j * w

    def L(x):
        return complex(sys(np.exp(1j * x * dt) if dt else 1j * x))

    val = _grid_values(sys, pts)
    g = np.abs(val) - 1.0
    im = val.imag

    def root(f, i):
        """Brent in the grid's bracket ``i``, checked with python-control's values at its ends."""
        a, b = w[i], w[i + 1]
        return brentq(f, a, b, xtol=1e-15 * a, rtol=4 * EPS) if f(a) * f(b) < 0 else None

    gains = [x for i in np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)[0]
             if (x := root(lambda x: abs(L(x)) - 1.0, i)) is not None]
    phases = []
    for i in np.nonzero(np.sign(im[:-1]) * np.sign(im[1:]) < 0)[0]:
        x = root(lambda x: L(x).imag, i)
        if x is None:
            continue
        if L(x).real < 0 and abs(L(x).imag) < 1e-8 * abs(L(x)):      # a crossing, not a pole
            phases.append(x)
    return np.array(gains), np.array(phases), L


@pytest.mark.parametrize("kw", [dict(feedback="load", Kv=150.0), dict(Ts=1.25e-4, Kv=80.0),
                                dict(Ts=2.5e-4, feedback="load", Kv=60.0, current="armature")])
def test_margins_equal_a_brute_force_frequency_search(kw):
    chain = paper_chain()
    servo = ServoParams(**kw)
    for position in (False, True):
        m = margins(loop_at_plant_input(chain, servo, position=position))
        gains, phases, L = _brute_force_margins(ref.loop_at_plant_input(chain, servo, position=position), servo.Ts)
        assert gains.size >= 1
        # Brent ends within 4 eps relative on both sides: 1e-9 is far above both
        np.testing.assert_allclose(m.gain_crossings, gains, rtol=1e-9)
        np.testing.assert_allclose(m.phase_crossings, phases, rtol=1e-9)
        pm = [np.remainder(np.degrees(np.angle(L(x))), 360.0) - 180.0 for x in gains]
        assert m.phase_margin_deg == pytest.approx(min(pm, key=abs), rel=1e-9)
        upper = [1 / abs(L(x)) for x in phases if abs(L(x)) < 1]
        assert m.gain_margin == (pytest.approx(min(upper), rel=1e-9) if upper else np.inf)


# ----------------------------------------------------------------------------- errors
def test_static_error_is_the_series_springs_or_zero():
    """Under a constant drag M30 the speed integrator drives the fed-back angle to the command:
    semi-closed, the rotor stays and the load lags by M30 sum(1/c); full closed, the load stays."""
    chain = paper_chain()
    M30 = 10.0
    series = M30 * np.sum(1.0 / chain.c)
    for Ts in (0.0, 1.25e-4):
        semi, labels = static_error(chain, ServoParams(Ts=Ts), M30)
        full, _ = static_error(chain, ServoParams(Ts=Ts, feedback="load"), M30)
        d, f = dict(zip(labels, semi)), dict(zip(labels, full))
        tol = 64 * EPS * series * np.max(chain.c) / np.min(chain.c)   # a solve of the closed loop's DC gain
        assert d["e_0"] == pytest.approx(0.0, abs=tol) and d["e_N"] == pytest.approx(-series, abs=tol)
        assert f["e_N"] == pytest.approx(0.0, abs=tol) and f["e_0"] == pytest.approx(series, abs=tol)
        assert d["M0"] == pytest.approx(M30, rel=1e-12) and f["M0"] == pytest.approx(M30, rel=1e-12)


def test_harmonic_error_equals_python_controls_frequency_response():
    chain = paper_chain()
    load = Load(M30=10.0, M31=50.0, nu=350.0)
    for fb in ("motor", "load"):
        servo = ServoParams(feedback=fb)
        he = harmonic_error(chain, servo, load)
        T = ref.closed_loop(chain, servo)
        g = np.asarray(T(1j * load.nu))[:, 3]           # from MN to phi0, w0, phiN, Mcmd
        e_N = load.M31 * g[2]
        assert he["e_N"][1] == pytest.approx(abs(e_N), rel=1e-10)
        assert he["e_N"][2] == pytest.approx(np.angle(e_N), abs=1e-10)
        assert he["e_0"][1] == pytest.approx(load.M31 * abs(g[0]), rel=1e-10)


def test_sampled_harmonic_error_equals_the_reference_loop_at_the_samples():
    """The sampled steady state at the sample instants: the reference discretizes the plant and an
    oscillator for the drag together with control.c2d, and solves the periodic steady state of its
    own interconnection."""
    chain = paper_chain()
    load = Load(M30=0.0, M31=50.0, nu=350.0)
    servo = ServoParams(Ts=2.5e-4, feedback="load")
    he = harmonic_error(chain, servo, load)
    Ts, nu = servo.Ts, load.nu
    pl = ref.plant_block(chain, servo)
    n = pl.nstates
    A = np.zeros((n + 2, n + 2))                        # plant + oscillator (sin, cos), MN = M31 sin
    A[:n, :n], A[:n, n] = pl.A, pl.B[:, 1] * load.M31
    A[n, n + 1], A[n + 1, n] = nu, -nu
    B = np.zeros((n + 2, 1))
    B[:n, 0] = pl.B[:, 0]
    C = np.hstack([pl.C, np.zeros((3, 2))])
    d = ct.c2d(ct.ss(A, B, C, 0), Ts, "zoh")
    # the controller (as in the reference loop): e = -(Kv phiN + w0), c = Kp e + Kp/Tn z, z+ = z + Ts e, d+ = c
    kz = servo.Kp / servo.Tn
    row = servo.Kv * d.C[2] + d.C[1]
    m = n + 2
    Acl = np.zeros((m + 2, m + 2))
    Acl[:m, :m], Acl[:m, m + 1] = d.A, d.B[:, 0]
    Acl[m, :m], Acl[m, m] = -Ts * row, 1.0
    Acl[m + 1, :m], Acl[m + 1, m] = -servo.Kp * row, kz
    # the oscillator is part of the state: its (sin, cos) at t_k = k Ts; the rest is the forced response
    # X_k = Im(Xhat e^{j nu t_k}) with the oscillator's part fixed at (1, j)
    z = np.exp(1j * nu * Ts)
    osc = np.array([1.0, 1j])
    rest = np.r_[0:n, m, m + 1]
    M = z * np.eye(rest.size) - Acl[np.ix_(rest, rest)]
    xhat = np.linalg.solve(M, Acl[np.ix_(rest, [n, n + 1])] @ osc)
    e_N = d.C[2, :n] @ xhat[:n]
    assert he["e_N"][1] == pytest.approx(abs(e_N), rel=1e-9)
    assert he["e_N"][2] == pytest.approx(np.angle(e_N), abs=1e-9)


def _held_loop_reference(chain, servo, profile, t_end, M_N):
    """The sampled loop by scipy: the chain and its current lag integrated between samples with the
    held command; at each sample the controller of docs/servo.md, written out here."""
    A, B = chain.free().state_space()
    nb = chain.n_bodies
    Ti = servo.T_i
    jt = servo.ff_acceleration * float(np.sum(chain.J))
    Ts = servo.Ts
    N = int(round(t_end / Ts))

    def rhs(t, x, d):
        M0 = x[-1]
        dx = np.empty_like(x)
        dx[:-1] = A @ x[:-1] + B[:, 0] * M0 + B[:, 1] * M_N
        dx[-1] = (d - M0) / Ti
        return dx

    x = np.zeros(2 * nb + 1)
    zi, d = 0.0, 0.0
    rows = []
    for k in range(N + 1):
        tk = k * Ts
        phi_ref, w_ref, a_ref = (float(v) for v in profile(tk))
        yp = x[0] if servo.feedback == "motor" else x[nb - 1]
        rows.append([x[nb - 1] - phi_ref, x[0] - phi_ref, x[-1]])
        if k == N:
            break
        e = servo.Kv * (phi_ref - yp) + servo.ff_velocity * w_ref - x[nb]
        c = servo.Kp * (e + zi / servo.Tn) + jt * a_ref
        zi += Ts * e
        sol = solve_ivp(rhs, (tk, tk + Ts), x, args=(d,), method="DOP853", rtol=1e-12, atol=1e-15)
        x = sol.y[:, -1]
        d = c
    return np.array(rows)


@pytest.mark.parametrize("feedback", ["motor", "load"])
def test_sampled_loop_equals_a_held_simulation(feedback):
    chain = paper_chain()
    servo = ServoParams(Kv=80.0, Ts=2.5e-4, feedback=feedback, ff_velocity=1.0, ff_acceleration=0.5)
    profile = trapezoid(eps0=10.0, tp=0.02, tT=0.04)
    t_end, M_N = 0.06, -5.0
    t = np.arange(int(round(t_end / servo.Ts)) + 1) * servo.Ts
    resp = transient_response(chain, servo, profile, t, M_N=M_N)
    want = _held_loop_reference(chain, servo, profile, t_end, M_N)
    # the reference's own error: rtol 1e-12 over ~240 pieces; the angle errors relative to the move's
    # peak following error, the torque to its peak
    for j, name in enumerate(("e_N", "e_0", "M0")):
        scale = np.abs(want[:, j]).max()
        np.testing.assert_allclose(resp[name], want[:, j], rtol=0, atol=1e-8 * scale, err_msg=name)


def test_continuous_transient_equals_solve_ivp_of_the_reference_loop():
    chain = paper_chain()
    servo = ServoParams(Kv=80.0, ff_velocity=1.0, ff_acceleration=0.8)
    profile = trapezoid(eps0=10.0, tp=0.015, tT=0.03)
    t = np.linspace(0.0, 0.04, 161)
    resp = transient_response(chain, servo, profile, t, M_N=-3.0)
    T = ref.closed_loop(chain, servo)

    def rhs(tt, x):
        phi, w, a = (float(v) for v in profile(tt))
        return T.A @ x + T.B @ np.array([phi, w, a, -3.0])

    sol = solve_ivp(rhs, (0.0, 0.04), np.zeros(T.nstates), t_eval=t, method="DOP853", rtol=1e-11, atol=1e-16,
                    max_step=0.005)  # the kinks at tp, tT: a bounded step cannot step over them
    y = T.C @ sol.y
    e_N = y[2] - profile.phi(t)
    scale = np.abs(e_N).max()
    # rtol 1e-11 of states ~ the command angle (~1e-3 rad), 100 times that for the error's cancellation
    np.testing.assert_allclose(resp["e_N"], e_N, rtol=0, atol=1e-6 * scale)


# ----------------------------------------------------------------------------- stability limit
def _winding(L_of_w, w):
    """Clockwise encirclements of -1 by the Nyquist curve of a real loop, from its positive-frequency
    half (doubled); the grid must start below and end above every feature of ``L``."""
    v = 1.0 + L_of_w(w)
    ang = np.unwrap(np.angle(v))
    return -(ang[-1] - ang[0]) / np.pi


def test_full_closed_loop_goes_unstable_where_the_semi_closed_loop_does_not():
    chain = paper_chain()
    servo = ServoParams(feedback="load")
    kv_full = stability_limit(chain, servo)
    kv_semi = stability_limit(chain, servo.with_(feedback="motor"))
    assert kv_full is not None and (kv_semi is None or kv_semi > 1.5 * kv_full)
    # independent: the gain margin of the position loop broken at Kv (speed loop closed), python-control
    Tpos = ref.closed_loop(chain, servo.with_(Kv=1.0))[2, 0]            # phi_ref -> phiN at Kv = 1 ...
    # ... is Kv G / (1 + Kv G): recover the open loop G = T / (1 - T) and search its -180 deg crossing
    w = np.geomspace(10.0, 1e4, 30001)
    T_w = _grid_values(Tpos, 1j * w)
    G_w = T_w / (1.0 - T_w)
    s = np.nonzero((np.sign(G_w.imag[:-1]) != np.sign(G_w.imag[1:])) & (G_w.real[:-1] < 0))[0]

    def G(x):
        t = complex(Tpos(1j * x))
        return t / (1.0 - t)

    cands = [brentq(lambda x: G(x).imag, w[i], w[i + 1], xtol=1e-15 * w[i], rtol=4 * EPS) for i in s]
    gm = min(1.0 / abs(G(x)) for x in cands if G(x).real < 0 and abs(G(x).imag) < 1e-8 * abs(G(x)))
    assert kv_full == pytest.approx(gm, rel=1e-9)
    # and Nyquist either side: the loop broken at the plant input encircles -1 only above the limit
    wgrid = np.geomspace(1e-3, 1e6, 90001)
    for kv, unstable in ((0.9 * kv_full, False), (1.1 * kv_full, True)):
        Lp = ref.loop_at_plant_input(chain, servo.with_(Kv=kv))
        n_open_rhp = int(np.sum(ct.poles(Lp).real > 1e-9))
        turns = _winding(lambda x: _grid_values(Lp, 1j * x), wgrid)
        # the poles at s = 0 (rigid body, integrator) are passed on the right: their quarter turns are
        # the same below and above the limit; what changes is the encirclement of -1 by 2 turns
        assert n_open_rhp == 0
        assert poles(chain, servo.with_(Kv=kv)).stable is (not unstable)
        if unstable:
            assert abs(turns - turns_below) == pytest.approx(2.0, abs=1e-3)
        else:
            turns_below = turns
    assert poles(chain, servo.with_(feedback="motor", Kv=1.2 * kv_full)).stable


def test_bad_parameters_name_the_field():
    with pytest.raises(ParameterError, match=r"servo\.Kp"):
        ServoParams(Kp=0.0)
    with pytest.raises(ParameterError, match=r"servo\.feedback"):
        ServoParams(feedback="tool")
    with pytest.raises(ParameterError, match=r"servo\.Ts"):
        ServoParams(Ts=float("nan"))
