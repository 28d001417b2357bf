"""Teeth rattling in the mesh gap: the exact piecewise stepper misses no contact change.

A drive that reverses every few tens of milliseconds makes the teeth separate and re-close within
a fraction of the fastest period; an event search that only samples the guard misses such a pair
and then steps the wrong mode.  References, independent of the stepper: scipy's DOP853 on the
physical equations in absolute angles with every contact change located as an event and the
integration restarted there (:func:`reference`), at two tolerances whose agreement (1e-10 of the
peak) sets the horizon that is compared; the result at the other communication steps; the guard
itself, evaluated on every output row (no row may be in a mode its state contradicts).
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from scipy.integrate import solve_ivp

from torsionchain.chain import Chain
from torsionchain.fmu.links import LinkedChain
from torsionchain.params import GearTrain
from torsionchain.presets import PAPER_PHYSICAL

#: the agreement asked for, relative to the peak deformation
RTOL = 1e-8
#: two reference tolerances must agree to this (of the peak) over the compared horizon
REF_AGREE = 1e-10
#: a row's mode contradicts its state when the guard is out by more than this share of the half
#: gap (the stepper's own rounding level is 1e-11 of the guard's terms)
GUARD_RTOL = 1e-9
LINKS0 = dict(backlash=0.0, backlash01=0.0, backlash23=0.0, Mf=0.0, bv=0.0, Mst=0.0)


def reduced(p):
    ch = Chain.from_train(GearTrain.four_mass(**{k: p[k] for k in PAPER_PHYSICAL}))
    return ch, 0.5 * p["backlash"] / ch.link_factor[1]


def reference(p, system, amp, period, t_end, rtol, x0=None):
    """The four-mass chain with an ElastoBacklash mesh (MSL: in contact ``c (e -+ g) + b e'`` and
    never pulling; in the gap nothing), in absolute angles on the motor axis, driven by ``±amp``
    (the rotor torque M0, or the rotor acceleration eps0 for the fixed end) switching sign every
    ``period`` s; scipy DOP853 with the mode an explicit state and each mode's leaving condition an
    event; ``x0`` the initial deformations and rates ``(theta_1..3, theta'_1..3)`` (rest by
    default), which start in the gap.  Returns the deformations ``theta_1..3 = phi_s - phi_0`` and
    their rates at every 1 ms."""
    ch, g = reduced(p)
    J, c, b = ch.J, ch.c, ch.b
    n = 4
    mode = [0]                                      # at rest in the middle of the gap

    def mode_system(m):
        """``s' = A s + f`` of mesh mode ``m`` (the input added apart)."""
        K = np.zeros((n, n))
        D = np.zeros((n, n))
        f = np.zeros(2 * n)
        for k in range(n - 1):
            if k == 1 and m == 0:
                continue
            for (i, j), sgn in (((k, k), 1.0), ((k, k + 1), -1.0), ((k + 1, k), -1.0), ((k + 1, k + 1), 1.0)):
                K[i, j] += sgn * c[k]
                D[i, j] += sgn * b[k]
            if k == 1:                              # torque c (e - m g): body 2 gets -, body 1 +
                f[n + 1] -= c[1] * m * g / J[1]
                f[n + 2] += c[1] * m * g / J[2]
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        A[n:, :n] = -K / J[:, None]
        A[n:, n:] = -D / J[:, None]
        if system == "fixed-end":                   # the rotor's motion is prescribed
            A[n] = 0.0
            f[n] = 0.0
        return A, f

    systems = {m: mode_system(m) for m in (-1, 0, 1)}
    drive = np.zeros(2 * n)
    drive[n] = 1.0 if system == "fixed-end" else 1.0 / J[0]

    def rhs(t, s, A, f):
        return A @ s + f

    def guard(m):
        """Crosses 0 upwards where mode ``m`` ends (the stepper's rule: a contact ends when the
        deflection leaves the flank or the force would pull; the gap when both say contact)."""
        def e_f(s, sign):
            e, de = s[2] - s[1], s[n + 2] - s[n + 1]
            return sign * (e - sign * g), sign * (e - sign * g + b[1] / c[1] * de)
        if m == 0:
            out = []
            for sign in (1, -1):
                f = (lambda sign: lambda t, s, *args: min(e_f(s, sign)))(sign)
                f.terminal, f.direction = True, 1.0
                out.append((f, sign))
            return out
        f = lambda t, s, *args: max(-v for v in e_f(s, m))     # noqa: E731
        f.terminal, f.direction = True, 1.0
        return [(f, 0)]

    grid = np.round(np.arange(0.0, t_end + 5e-4, 1e-3), 12)
    out = np.empty((grid.size, 2 * n))
    s = np.zeros(2 * n)
    if x0 is not None:
        s[1:n], s[n + 1:] = x0[:3], x0[3:]
    out[0] = s
    knots = np.unique(np.r_[np.arange(0.0, t_end, period), t_end])
    for a, z in zip(knots[:-1], knots[1:]):
        u = amp if int(round(a / period)) % 2 == 0 else -amp
        t = a
        while t < z:
            evs = guard(mode[0])
            A, f = systems[mode[0]]
            # a guard is 0 where a piece starts (an event, a flank edge): the first step is kept
            # short, so that the guard's first sign is seen before a short flight can end
            sol = solve_ivp(rhs, (t, z), s, method="DOP853", rtol=rtol, atol=rtol * 1e-6, args=(A, f + u * drive),
                            events=[f for f, _ in evs], dense_output=True, first_step=1e-9)
            assert sol.status >= 0, f"reference: {sol.message}"
            end = float(sol.t[-1])
            inside = (grid > t) & (grid <= end)
            if inside.any():
                out[inside] = sol.sol(grid[inside]).T
            if sol.status == 1:
                i = next(i for i, te in enumerate(sol.t_events) if te.size)
                t, s = float(sol.t_events[i][0]), sol.y_events[i][0]
                mode[0] = evs[i][1]
            else:
                t, s = z, sol.y[:, -1]
    th = out[:, 1:n] - out[:, :1]
    dth = out[:, n + 1:] - out[:, n:n + 1]
    return np.hstack([th, dth])


def core_run(p, system, amp, period, t_end, h, x0=None):
    """The FMU's stepping (:class:`LinkedChain`, zero-order hold) at step ``h``: deformations and
    rates at every 1 ms, the modes, and the worst guard violation of any row."""
    ch, g = reduced(p)
    lc = LinkedChain(ch, dict(LINKS0, backlash=p["backlash"]), system)
    m = lc.model
    x = np.zeros(8)
    if x0 is not None:
        x[1:4], x[5:8] = x0[:3], x0[3:]
    u = np.array([amp, 0.0])
    mode = lc.initial_mode(x, u)
    n = int(round(t_end / h))
    every = int(round(1e-3 / h))
    rows, modes, worst = [np.r_[x[1:4], x[5:8]]], [mode[1]], 0.0
    for k in range(n):
        t = k * h
        u = np.array([amp if int(np.floor(t / period + 1e-9)) % 2 == 0 else -amp, 0.0])
        x, mode, _ = lc.step(x, mode, u, h, t)
        worst = max(worst, guard_violation(m, x[1:4], x[5:8], mode[1]) / g)
        if (k + 1) % every == 0:
            rows.append(np.r_[x[1:4], x[5:8]])
            modes.append(mode[1])
    return np.array(rows), np.array(modes), worst


def guard_violation(m, th, dth, mesh):
    """How far a state is out of its mesh mode [rad, motor axis] (0 inside): the gap with the
    teeth overlapping and the force pushing, a contact off its flank or pulling."""
    g, c, b = m.half_gap[1], m.chain.c[1], m.chain.b[1]
    e, de = th[1] - th[0], dth[1] - dth[0]
    if mesh == 0:
        return max(0.0, min(e - g, e - g + b / c * de), min(-e - g, -(e + g) - b / c * de))
    return max(0.0, -mesh * (e - mesh * g), -mesh * (e - mesh * g + b / c * de))


def agreeing_horizon(p, system, amp, period, t_end, x0=None):
    """The reference and the 1 ms rows over which two tolerances agree to :data:`REF_AGREE`."""
    a = reference(p, system, amp, period, t_end, 1e-11, x0)
    b = reference(p, system, amp, period, t_end, 1e-12, x0)
    peak = np.max(np.abs(b[:, :3]))
    diff = np.max(np.abs(a[:, :3] - b[:, :3]), axis=1) / peak
    n = int(np.argmax(diff > REF_AGREE)) if np.any(diff > REF_AGREE) else diff.size
    return b, n, peak


def rattle_params(gap, c12, lam12, J1, J2=1.0, c01=4e5, c23=5e6):
    p = dict(PAPER_PHYSICAL, c12=c12, J1=J1, J2=J2, c01=c01, c23=c23, backlash=gap)
    p["b12"] = lam12 * c12
    return p


@st.composite
def rattling_cases(draw):
    """A four-mass train softer than the paper's (the reference stays cheap: w_max 2-5e3 rad/s),
    a random gap, an undamped or damped mesh, a drive reversing every 10..40 ms."""
    p = rattle_params(gap=draw(st.floats(1e-5, 2e-4)), c12=draw(st.floats(1e6, 2e7)),
                      lam12=draw(st.sampled_from([0.0, 0.0, 1e-5, 1e-4])), J1=draw(st.floats(0.02, 0.1)),
                      J2=draw(st.floats(0.5, 2.0)), c01=draw(st.floats(1e5, 8e5)), c23=draw(st.floats(2e6, 1e7)))
    system = draw(st.sampled_from(["free", "fixed-end"]))
    amp = draw(st.floats(20.0, 200.0))
    period = draw(st.sampled_from([0.01, 0.02, 0.03, 0.04]))
    return p, system, amp, period


def _check_case(p, system, amp, period, t_end, steps, x0=None, min_rows=10):
    ref, n, peak = agreeing_horizon(p, system, amp, period, t_end, x0)
    assert n >= min_rows, f"the reference converges over {n} ms only"
    runs = {h: core_run(p, system, amp, period, t_end, h, x0) for h in steps}
    for h, (rows, modes, worst) in runs.items():
        err = np.max(np.abs(rows[:n, :3] - ref[:n, :3])) / peak
        assert err <= RTOL, (h, err, n)
        assert worst <= GUARD_RTOL, (h, worst)
    return runs, n


def micro_separation(p, pull, rate):
    """Teeth just touching on the drive flank (``e = -g``) and parting at ``rate`` [rad/s, motor
    axis] while shaft 0-1, twisted by ``pull`` [rad], throws gear 1 back: the flight lasts about
    ``2 rate J1* / (c01* pull)``, a few microseconds, inside one grid interval."""
    _, g = reduced(p)
    return np.array([-pull, -pull - g, -pull - g, -rate, 0.0, 0.0])


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(gap=st.sampled_from([2e-5, 1e-4]), pull=st.floats(2e-5, 2e-4), rate=st.floats(0.02, 0.5),
       system=st.sampled_from(["free", "fixed-end"]), h=st.sampled_from([1e-3, 1e-4, 1e-5]))
def test_a_flight_shorter_than_a_grid_interval_is_located(gap, pull, rate, system, h):
    """The paper-physical train: a separation and re-closing within one grid interval, then the
    impacts that follow, against the reference over 3 ms."""
    p = dict(PAPER_PHYSICAL, backlash=gap)
    _check_case(p, system, 0.0, 1.0, 0.003, (h,), micro_separation(p, pull, rate), min_rows=3)


@settings(max_examples=2, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(rattling_cases())
def test_rattling_agrees_with_the_event_located_reference_at_every_step(case):
    p, system, amp, period = case
    _check_case(p, system, amp, period, 0.04, (1e-3, 1e-4))


@pytest.mark.slow
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(rattling_cases(), st.sampled_from([2e-3, 5e-4, 2.5e-4]))
def test_rattling_campaign(case, h):
    """The larger campaign: random cases, a random third step, 10 us included."""
    p, system, amp, period = case
    _check_case(p, system, amp, period, 0.06, (1e-3, 1e-4, 1e-5, h))


@pytest.mark.slow
def test_fixed_end_paper_reversal_rattles_and_is_step_independent():
    """The paper-physical fixed-end chain with a 0.1 mm gap and eps0 = +-200 rad/s^2 alternating
    every 40 ms (the case the earlier sub-grid search got wrong by 0.4 of the peak at 1 ms)."""
    p = dict(PAPER_PHYSICAL, backlash=1e-4)
    runs, n = _check_case(p, "fixed-end", 200.0, 0.04, 0.1, (1e-3, 1e-4, 1e-5))
    assert n >= 40


# ----------------------------------------------------------------------------- both FMUs
#: the torque-driven train of the long FMU check: undamped mesh, 0.1 mm gap, M0 = +-100 N m every 20 ms
FMU_CASE = (rattle_params(1e-4, 1e7, 0.0, 0.05), "free", 100.0, 0.02)
FMU_OUT = ["theta1", "theta2", "theta3", "dtheta1", "dtheta2", "dtheta3"]
FMU_MODEL = {"free": ("torque", "GearTrainTorque", "M0"), "fixed-end": ("fixed", "GearTrainFixedEnd", "eps0")}


def _fmu_rows(fmu, p, system, amp, period, t_end, h, x0=None):
    from torsionchain.hosts.isolated import run_isolated

    n = int(round(t_end / h))
    drive = FMU_MODEL[system][2]
    steps = [[h, {drive: amp if int(np.floor(k * h / period + 1e-9)) % 2 == 0 else -amp}, {}] for k in range(n)]
    params = {k: p[k] for k in PAPER_PHYSICAL}
    params["backlash"] = p["backlash"]
    if x0 is not None:
        names = ("theta1", "theta2", "theta3", "dtheta1", "dtheta2", "dtheta3")
        params.update({f"{k}_start": float(v) for k, v in zip(names, x0)})
    r = run_isolated("torsionchain.native.runners:drive",
                     dict(fmu=str(fmu), parameters=params, outputs=FMU_OUT, int_outputs=["mesh_contact"],
                          steps=steps), timeout=600)
    assert r.get("init_status") is None and r["status"] == [0] * n
    rows = np.array(r["outputs"], float)[::int(round(1e-3 / h))]
    return rows[:, :6], rows[:, 6]


def _fmu_check(build, fmus, native_fmu_dir, p, system, amp, period, t_end, ref, n, peak, x0=None):
    key, name, _ = FMU_MODEL[system]
    fmu = fmus[key] if build == "pythonfmu" else native_fmu_dir / f"{name}.fmu"
    ch, g = reduced(p)
    model = LinkedChain(ch, dict(LINKS0, backlash=p["backlash"]), system).model
    for h in (1e-3, 1e-4, 1e-5):
        rows, mesh = _fmu_rows(fmu, p, system, amp, period, t_end, h, x0)
        err = np.max(np.abs(rows[:n, :3] - ref[:n, :3])) / peak
        assert err <= RTOL, (build, h, err)
        worst = max(guard_violation(model, r[:3], r[3:], int(m)) for r, m in zip(rows, mesh)) / g
        assert worst <= GUARD_RTOL, (build, h, worst)


@pytest.mark.parametrize("system", ["free", "fixed-end"])
@pytest.mark.parametrize("build", ["pythonfmu", "native"])
def test_both_fmus_locate_a_flight_inside_one_grid_interval(build, system, fmus, native_fmu_dir):
    """Both gear-train FMUs through fmpy at 1 ms, 0.1 ms and 10 us, started just parted on the
    drive flank (:func:`micro_separation`, a 5 us flight): every 1 ms row against the reference,
    and every row's mesh_contact consistent with its deformation."""
    p = dict(PAPER_PHYSICAL, backlash=1e-4)
    x0 = micro_separation(p, 1e-4, 0.1)
    ref, n, peak = agreeing_horizon(p, system, 0.0, 1.0, 0.003, x0)
    assert n == 4
    _fmu_check(build, fmus, native_fmu_dir, p, system, 0.0, 1.0, 0.003, ref, n, peak, x0)


@pytest.mark.slow
@pytest.mark.parametrize("build", ["pythonfmu", "native"])
def test_both_fmus_follow_the_rattling_reference_at_every_step(build, fmus, native_fmu_dir):
    """GearTrainTorque through fmpy at 1 ms, 0.1 ms and 10 us over 40 ms of rattling."""
    p, system, amp, period = FMU_CASE
    ref, n, peak = agreeing_horizon(p, system, amp, period, 0.04)
    assert n >= 30
    _fmu_check(build, fmus, native_fmu_dir, p, system, amp, period, 0.04, ref, n, peak)
