"""Backlash and friction with stiction (torsionchain.nonlinear).

References, all independent of the code under test: the linear code (stepper.simulate,
response.transient_error: bit-identical / closed form), closed forms (a contact that never opens
is the linear response shifted by half the gap; the free-flight time across the gap; the
break-away time under a ramp), the energy balance from Simpson integrals of the sampled power,
and scipy's DOP853 on the physical equations written out here (MSL ElastoBacklash law).
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import simpson

from torsionchain.chain import Chain
from torsionchain.nonlinear import (Backlash, Friction, NonlinearChain, PiecewiseLinearInput,
                                    PiecewiseStepper, nonlinear_errors, simulate)
from torsionchain.params import GearTrain, ParameterError
from torsionchain.presets import PAPER_PHYSICAL
from torsionchain.profiles import trapezoid
from torsionchain.response import transient_error
from torsionchain.stepper import simulate as linear_simulate
from references import backlash_chain_reference

LAM = 2e-4          # stiffness-proportional damping [s] (zeta_1 ~ 0.04, as the paper's psi = 0.4 at 350 rad/s)
GAP = 1e-4          # mesh gap [m]


def chain(lam=LAM) -> Chain:
    p = dict(PAPER_PHYSICAL)
    for k in ("01", "12", "23"):
        p["b" + k] = lam * p["c" + k]
    return Chain.from_train(GearTrain.four_mass(**p))


def in_contact_backward(model):
    """Rest with the mesh closed on its backward flank (a forward drive pushes there: e < -g)."""
    x0 = np.zeros(8)
    x0[2] = x0[3] = -model.half_gap[1] - model.half_gap[0]
    x0[1] = -model.half_gap[0]
    x0[3] -= model.half_gap[2]
    return x0


# ----------------------------------------------------------------------------- parameters
@pytest.mark.parametrize("kw, field", [
    (dict(mesh=-1e-5), "backlash.mesh"), (dict(shaft23=float("nan")), "backlash.shaft23"),
    (dict(shaft01="x"), "backlash.shaft01")])
def test_backlash_refuses_bad_input(kw, field):
    with pytest.raises(ParameterError) as e:
        Backlash(**kw)
    assert e.value.field == field


@pytest.mark.parametrize("kw, field", [
    (dict(Mf=5.0, Mst=4.0), "friction.Mst"), (dict(Mf=-1.0), "friction.Mf"),
    (dict(bv=float("nan")), "friction.bv"), (dict(on="gear"), "friction.on")])
def test_friction_refuses_bad_input(kw, field):
    with pytest.raises(ParameterError) as e:
        Friction(**kw)
    assert e.value.field == field


def test_rotor_friction_needs_the_free_system():
    with pytest.raises(ParameterError, match="friction.on"):
        NonlinearChain(chain(), friction=Friction(Mf=1.0, Mst=1.0, on="rotor"))


# ----------------------------------------------------------------------------- linear path
@pytest.mark.parametrize("system", ["fixed-end", "free"])
def test_zero_parameters_take_the_linear_stepper(system):
    """Fixed end: the very numbers of stepper.simulate; free: the same up to the change to
    y = (phi0, phi_s - phi0) (one rounding)."""
    ch = chain()
    t = np.linspace(0.0, 0.05, 501)
    u = np.column_stack([50 * np.sin(300 * t), -10 + 0 * t])
    r = simulate(NonlinearChain(ch, Backlash(), Friction(), system=system), t, u)
    assert r.info["path"] == "linear"
    if system == "fixed-end":
        lin = linear_simulate(ch.fixed_end(), t, u, hold="foh")
        assert np.array_equal(r.states[:, 1:4], lin.x) and np.array_equal(r.states[:, 5:8], lin.xdot)
    else:
        lin = linear_simulate(ch.free(), t, u, hold="foh")
        phi = r.states[:, :4] + np.r_[0, 1, 1, 1] * r.states[:, :1]
        assert np.allclose(phi, lin.x, rtol=1e-15, atol=4 * np.finfo(float).eps * np.max(np.abs(lin.x)))


def test_zero_parameters_match_the_closed_form_transient():
    ch = chain()
    prof = trapezoid(10.0, 0.2, 0.4)
    t = np.linspace(0.0, 0.5, 251)
    r = simulate(NonlinearChain(ch), t, prof)
    ref = transient_error(ch.fixed_end(), prof, t)
    th = r.states[:, 1:4]
    assert np.max(np.abs(th - ref.theta)) <= 1e-9 * np.max(np.abs(ref.theta))
    assert np.allclose(r["phi0"], prof.phi(t), rtol=1e-13, atol=1e-15)


# ----------------------------------------------------------------------------- closed forms
@pytest.mark.parametrize("bl", [Backlash(mesh=GAP), Backlash(mesh=GAP, shaft01=2e-4, shaft23=3e-4)])
def test_never_reversing_drive_keeps_contact_and_is_the_linear_response_shifted(bl):
    ch = chain()
    model = NonlinearChain(ch, bl)
    prof = trapezoid(10.0, 0.5, 5.0)                 # run-up only: the drive never reverses
    t = np.linspace(0.0, 0.4, 401)
    r = simulate(model, t, prof, M_N=-20.0, x0=in_contact_backward(model), mode0=(-1, -1, -1, 1))
    assert r.info["n_events"] == 0 and np.all(r["mesh_contact"] == -1)
    ref = transient_error(ch.fixed_end(), prof, t, M_N=-20.0).theta
    shift = -np.cumsum(model.half_gap)                # theta_s moves by the half gaps of links 1..s
    err = r.states[:, 1:4] - (ref + shift)
    assert np.max(np.abs(err)) <= 1e-10 * np.max(np.abs(ref))


@pytest.mark.parametrize("h", [1e-4, 1e-3, 1e-2])
def test_free_flight_across_the_gap_takes_the_closed_form_time(h):
    model = NonlinearChain(chain(), Backlash(mesh=GAP), system="free")
    w = 3.7                                           # rotor and gear 1 turn at w, gear 2 and load at rest
    x0 = np.zeros(8)
    x0[4], x0[6], x0[7] = w, -w, -w                   # v = (w0, theta1', theta2', theta3')
    t = np.arange(0.0, 2e-2 + h / 2, h)
    r = simulate(model, t, np.zeros((t.size, 2)), x0=x0)
    closing = [e for e in r.info["events"] if e["element"] == "mesh" and e["after"] == -1][0]
    assert abs(closing["time"] - model.half_gap[1] / w) <= 1e-12
    assert closing["rate"] == pytest.approx(-w * model.chain.link_factor[1], rel=1e-12)


def test_break_away_under_a_ramp_at_the_closed_form_time():
    """Stuck actuator, rotor at rest: the held torque is the drag itself, so it breaks away at
    ``M_N(t) = -Mst*``, the reduced stiction torque."""
    ch = chain()
    fr = Friction(Mf=200.0, Mst=300.0)
    model = NonlinearChain(ch, friction=fr)
    rate = -1e4                                       # N m/s, reduced drag ramp
    t = np.linspace(0.0, 0.05, 51)
    u = np.column_stack([0 * t, rate * t])
    r = simulate(model, t, u)
    assert r.info["mode0"][-1] == 0
    brk = [e for e in r.info["events"] if e["element"] == "friction"][0]
    assert brk["after"] == -1
    assert abs(brk["time"] - (fr.Mst / ch.ratio[-1]) / -rate) <= 1e-12
    before = r.time < brk["time"]
    assert np.all(r["dtheta3"][before] == 0.0) and np.all(r["stuck3"][before] == 1)


def test_rotor_friction_breaks_away_when_the_drive_torque_exceeds_stiction():
    """Free system, stuck rotor, the rest at rest: the held torque is the drive torque M0."""
    ch = chain()
    fr = Friction(Mf=50.0, bv=0.1, Mst=80.0, on="rotor")
    model = NonlinearChain(ch, friction=fr, system="free")
    t = np.linspace(0.0, 0.02, 21)
    r = simulate(model, t, np.column_stack([1e4 * t, 0 * t]))
    brk = [e for e in r.info["events"] if e["element"] == "friction"][0]
    assert brk["after"] == 1 and abs(brk["time"] - fr.Mst / 1e4) <= 1e-12
    assert np.all(r["w0"][r.time < brk["time"]] == 0.0) and r["w0"][-1] > 0


# ----------------------------------------------------------------------------- energy
def _piecewise_simpson(y, t, te, d=1e-9):
    """Simpson's rule between the events, the trapezoid across each 2 ns interval around one."""
    edges = np.unique(np.concatenate([[0], np.searchsorted(t, te + 0.5 * d), [t.size]]))
    total = 0.0
    for i0, i1 in zip(edges[:-1], edges[1:]):       # samples [i0, i1) lie between two events
        seg = slice(i0, i1)
        total += simpson(y[seg], x=t[seg]) if i1 - i0 >= 3 else np.trapezoid(y[seg], t[seg])
        if i1 < t.size:
            total += 0.5 * (y[i1 - 1] + y[i1]) * (t[i1] - t[i1 - 1])
    return total


def test_energy_balance_with_backlash_friction_and_damping():
    """Input work = kinetic + overlap energy + damper and friction work.  As in MSL, while a
    separating contact is clipped (``e > g``, force 0) the damper cancels the spring, so the
    damper's force there is ``-c (e - g)``."""
    ch = chain(1e-4)
    model = NonlinearChain(ch, Backlash(mesh=GAP, shaft23=2e-4), Friction(Mf=30.0, bv=2.0, Mst=60.0),
                           system="free")
    t = np.linspace(0.0, 0.05, 10001)
    pl = PiecewiseLinearInput.from_function(lambda s: (400 * np.sin(120 * s), -5.0), 0.05, 1e-4)
    first = simulate(model, t, pl)
    assert first.info["n_events"] > 4
    # the damping power jumps at a closing: samples 1 ns either side of each event keep Simpson's
    # rule away from the jumps (the trajectory does not depend on the output grid)
    te = np.array([e["time"] for e in first.info["events"]])
    t = np.unique(np.concatenate([t, te - 1e-9, te + 1e-9]))
    r = simulate(model, t, pl)
    phi = r.states[:, :4] + np.r_[0, 1, 1, 1] * r.states[:, :1]
    w = r.states[:, 4:] + np.r_[0, 1, 1, 1] * r.states[:, 4:5]
    T = 0.5 * np.sum(ch.J * w**2, axis=1)
    e, edot = np.diff(phi, axis=1), np.diff(w, axis=1)
    g = model.half_gap
    overlap = np.maximum(e - g, 0.0) + np.minimum(e + g, 0.0)        # tooth overlap beyond the gap
    V = 0.5 * np.sum(ch.c * overlap**2, axis=1)
    f = ch.c * overlap + ch.b * edot                                 # MSL ElastoBacklash, written out:
    tq = np.where(e > g, np.maximum(f, 0.0), np.where(e < -g, np.minimum(f, 0.0), 0.0))
    tq = np.where(g > 0, tq, f)                                      # links without a gap are linear
    damp = np.sum((tq - ch.c * overlap) * edot, axis=1)              # power of the damper's force
    fric = -r["friction_torque"] / ch.ratio[-1] * w[:, 3]
    P_in = r["M0"] * w[:, 0] + r["M_N"] * w[:, 3]
    W, Dd, Df = (_piecewise_simpson(y, t, te) for y in (P_in, damp, fric))
    D = Dd + Df
    assert Df > 0 and Dd > 0
    bal = W - (T[-1] - T[0]) - (V[-1] - V[0]) - D
    # Simpson's error of the sampled power (measured: 4.6e-5, 4.3e-6, 4.2e-7 of W at 5, 2.5 and
    # 1.25 us): the tolerance is 5x the error at this grid; an energy leak would not converge
    assert abs(bal) <= 2e-5 * abs(W)


# ----------------------------------------------------------------------------- step independence
def test_results_do_not_depend_on_the_communication_step():
    model = NonlinearChain(chain(), Backlash(mesh=GAP), Friction(Mf=20.0, bv=0.5, Mst=40.0))
    prof = trapezoid(10.0, 0.3, 0.6)
    res = {}
    for h in (1e-4, 1e-3, 1e-2):
        t = np.linspace(0.0, 0.5, int(round(0.5 / h)) + 1)
        res[h] = simulate(model, t, prof, M_N=-3.0, x0=in_contact_backward(model), mode0=(1, -1, 1, 0))
    ref = res[1e-2]
    assert ref.info["n_events"] >= 6
    for h in (1e-4, 1e-3):
        got = res[h].at(ref.time).states
        for cols in (slice(1, 4), slice(5, 8)):        # angles, rates: relative to their peak
            err = np.max(np.abs(got[:, cols] - ref.states[:, cols])) / np.max(np.abs(ref.states[:, cols]))
            assert err <= 1e-10, (h, cols, err)
        ev_h = [e["time"] for e in res[h].info["events"]]
        assert np.max(np.abs(np.array(ev_h) - [e["time"] for e in ref.info["events"]])) <= 1e-11


# ----------------------------------------------------------------------------- scipy reference
def test_run_up_and_braking_with_backlash_matches_scipy():
    """The exact piecewise stepper against scipy's DOP853 with every contact change located as an
    event (:func:`references.backlash_chain_reference`), on the run-up and braking that closes the
    forward flank at the reversal."""
    ch = chain()
    model = NonlinearChain(ch, Backlash(mesh=GAP))
    prof = trapezoid(10.0, 0.1, 0.2)
    t = np.linspace(0.0, 0.25, 251)
    x0 = in_contact_backward(model)
    r = simulate(model, t, prof, x0=x0, mode0=(1, -1, 1, 1))
    closings = [e for e in r.info["events"] if e["element"] == "mesh" and e["after"] == 1]
    assert closings, "the braking must close the forward flank (the reversal impact)"
    s0 = np.r_[x0[0], x0[1:4] + x0[0], np.zeros(4)]
    refs = [backlash_chain_reference(ch.J, ch.c, ch.b, model.half_gap, prof.eps, t, s0, (1, -1, 1),
                                     breaks=(0.1, 0.2), rtol=rtol, atol=1e-4 * rtol) for rtol in (1e-9, 1e-10)]
    th = [ref[:, 1:4] - ref[:, :1] for ref, _ in refs]
    peak = np.max(np.abs(th[1]))
    # DOP853's global error over the ~10^4 steps the damped fast modes force on it is ~10 rtol of
    # the peak, so the two references (rtol 1e-9, 1e-10) must agree to 1e-8 of it: they converge
    assert np.max(np.abs(th[0] - th[1])) <= 1e-8 * peak
    # the stepper is exact (matrix exponentials, events to 1e-14 s): the bound is the finer
    # reference's own error, ~10 rtol = 1e-9, with a 10x margin
    err = np.max(np.abs(r.states[:, 1:4] - th[1])) / peak
    assert err <= 1e-8, err
    ev_ref = [te for te, k, new in refs[1][1] if k == 1]
    ev = [e["time"] for e in r.info["events"] if e["element"] == "mesh"]
    # an event time is off by the angle error over the approach speed: ~1e-9 peak / (w_1 peak)
    assert len(ev) == len(ev_ref) and np.max(np.abs(np.array(ev) - ev_ref)) <= 1e-9


# ----------------------------------------------------------------------------- stop, chatter, API
def test_stop_with_stiction_holds_the_actuator():
    ch = chain()
    fr = Friction(Mf=100.0, bv=1.0, Mst=400.0)
    model = NonlinearChain(ch, friction=fr)
    prof = trapezoid(10.0, 0.1, 0.2)
    t = np.linspace(0.0, 0.4, 401)
    r = simulate(model, t, prof)
    err = nonlinear_errors(r, model)
    assert r["stuck3"][-1] == 1 and err["stick_time"] > 0.1
    ev = [e for e in r.info["events"] if e["element"] == "friction"]
    assert r.info["mode0"][-1] == 0 and [e["after"] for e in ev] == [1, 0]    # stuck, breaks away, sticks
    assert err["stick_time"] == pytest.approx(ev[0]["time"] + t[-1] - ev[1]["time"], rel=1e-12)
    last = [e for e in r.info["events"] if e["element"] == "friction"][-1]
    after = r.time > last["time"]
    assert np.all(r["dtheta3"][after] + r["w0"][after] == 0.0)          # the body's speed is exactly 0
    phi3 = (r["theta3"] + r["phi0"])[after]
    assert np.ptp(phi3) <= 1e-11 * np.max(np.abs(phi3))     # theta3 = phi3 - phi0: one rounding a step
    assert np.all(np.abs(r["friction_torque"][after]) <= fr.Mst * (1 + 1e-12))
    assert err["stop_error"] == pytest.approx(r["theta3"][-1] / ch.ratio[-1])


def test_chattering_is_bounded_and_reported():
    model = NonlinearChain(chain(0.0), Backlash(mesh=GAP))
    st = PiecewiseStepper(model, max_events=5)
    x = np.zeros(8)
    x[4], x[5], x[6], x[7] = 0.0, 0.0, -3.0, -3.0
    x, mode, ev = st.step(x, (1, 0, 1, 1), np.zeros(2), np.zeros(2), 0.2)   # undamped: bounces forever
    assert ev[-1]["element"] == "chatter" and len(ev) == 6
    assert np.all(np.isfinite(x))


def test_stepper_step_reports_events_inside_the_step():
    model = NonlinearChain(chain(), Backlash(mesh=GAP), system="free")
    st = PiecewiseStepper(model)
    x0 = np.zeros(8)
    x0[4], x0[6], x0[7] = 2.0, -2.0, -2.0
    x, mode, ev = st.step(x0, model.initial_mode(x0, np.zeros(2)), np.zeros(2), np.zeros(2), 1e-3, t0=5.0)
    assert mode[1] == -1 and len(ev) == 1 and 5.0 < ev[0]["time"] < 5.001


def test_a_gap_below_the_msl_minimum_is_the_linear_link():
    """MSL ElastoBacklash: a total gap below 1e-10 rad (reduced to the motor axis) is ignored, so a
    damped mesh with a vanishing gap is the linear chain exactly (transient_error, eq 26)."""
    ch = chain()
    d = ch.link_factor[1]
    prof = trapezoid(10.0, 0.1, 0.2)
    t = np.linspace(0.0, 0.3, 301)
    ref = transient_error(ch.fixed_end(), prof, t).theta
    tiny = NonlinearChain(ch, Backlash(mesh=0.5e-10 * d))
    assert tiny.gap_links == () and tiny.is_linear
    r = simulate(tiny, t, prof)
    assert np.max(np.abs(r.states[:, 1:4] - ref)) <= 1e-12 * np.max(np.abs(ref))
    small = NonlinearChain(ch, Backlash(mesh=2e-10 * d))    # above the minimum: a real gap
    assert small.gap_links == (1,) and small.half_gap[1] == pytest.approx(1e-10, rel=1e-12)
