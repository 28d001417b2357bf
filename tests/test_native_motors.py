"""The C motor physics (torsionchain/native/c/motors.c) against the Python models.

``motors.c`` is a second implementation, in another language, of :mod:`torsionchain.motor`
(the DC servo with PI speed control, voltage limit, anti-windup and sliding mode; the Kloss
induction motor with its lag) and of the FMU parameters of :mod:`torsionchain.fmu.motor_model`.
The driver ``tests/c_host/test_motors.c`` is compiled here with ``-Wall -Wextra -Werror`` (and once with
``-fsanitize=address,undefined``) and fed step commands; its states and outputs must agree with
the Python models to 1e-12, relative to each signal's largest magnitude over the run.

The DC reference is the Python model with its exponentials from scipy and their rows that are
polynomials in the step length written exactly (:class:`ExactRowsServo`, as motors.c does);
against the stock model C stays within the stock model's own rounding error (its exponentials
are off by 2^s ulp: the integrator z drifts by ~1e-10 over thousands of steps).  Where Python
cannot serve (``Ki = 0``: ZeroDivisionError), a closed-form solution is the reference.  Refusal
and validation messages come from the Python FMU model (:mod:`torsionchain.fmu.motor_model`).
(Past 500 lines: one file per C unit, motors.c, whose two models share one compiled driver.)
"""
from __future__ import annotations

import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as scipy_linalg
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import torsionchain
from torsionchain.motor import PROFILES, DCServoMotor, InductionMotor
from torsionchain.params import ParameterError

C_DIR = Path(torsionchain.__file__).resolve().parent / "native" / "c"
SOURCES = ("motors.c", "tc_expm.c")
DRIVER = Path(__file__).parent / "c_host" / "test_motors.c"
RTOL = 1e-12
DC = dict(R=0.2, L=2e-3, kt=4.0, Kp=10.0, Ki=200.0)

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


def _compile(out: Path, extra=()) -> Path:
    cmd = ["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{C_DIR}", *extra,
           *[str(C_DIR / s) for s in SOURCES], str(DRIVER), "-lm", "-o", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.fixture(scope="module")
def exe(tmp_path_factory):
    return _compile(tmp_path_factory.mktemp("native_motors") / "test_motors")


@pytest.fixture(scope="module")
def asan_exe(tmp_path_factory):
    return _compile(tmp_path_factory.mktemp("native_motors_asan") / "test_motors",
                    ("-g", "-fsanitize=address,undefined,float-cast-overflow", "-fno-sanitize-recover=all",
                     "-fno-omit-frame-pointer"))


# ============================================================================ driver
def _run(exe, model, params: dict, commands: list, env=None) -> tuple:
    """Run the driver; return ``(first line, [reply fields, ...], stderr)``."""
    args = [str(exe), model] + [f"{k}={float(v)!r}" for k, v in params.items()]
    proc = subprocess.run(args, input="\n".join(commands) + "\n", capture_output=True, text=True,
                          timeout=60, env=env)
    lines = proc.stdout.splitlines()
    assert lines, proc.stderr
    assert proc.returncode == (2 if lines[0].startswith("invalid") else 0), proc.stderr
    return lines[0], [ln.split(" ", 2) if ln.startswith("err") else ln.split() for ln in lines[1:]], \
        proc.stderr


def _floats(reply, tag):
    assert reply[0] == tag, reply
    return [float(v) for v in reply[1:]]


def _dc_params(params):
    """The driver's parameters: the FMU names (profile as its integer code)."""
    out = dict(params)
    if isinstance(out.get("profile"), str):
        out["profile"] = PROFILES[out["profile"]]
    return out


def dc_run_c(exe, params, t, w0, w_ref=None, x0=(0.0, 0.0), **kw):
    """States after each step and outputs at each step's end, from the C driver."""
    p = dict(_dc_params(params), i_start=x0[0], z_start=x0[1])
    wr = np.zeros(len(w0)) if w_ref is None else w_ref
    cmds = []
    for k in range(len(t) - 1):
        a, b, w, r = float(t[k]), float(t[k + 1]), float(w0[k]), float(wr[k])
        cmds += [f"step {a!r} {b - a!r} {w!r} {r!r}", f"out {b!r} {w!r} {r!r}"]
    head, replies, _ = _run(exe, "dc", p, cmds, **kw)
    assert head == "valid"
    x = np.array([_floats(r, "ok") for r in replies[0::2]])
    y = np.array([_floats(r, "out") for r in replies[1::2]])
    return x, y


class ExactRowsServo(DCServoMotor):
    """``DCServoMotor`` (its modes, events and segments) with the exponentials of the augmented
    system ``X = (i, z, e, g, w0, us)`` written out again from the equations and taken by
    ``scipy.linalg.expm``, and their rows that are polynomials in ``d`` set exactly (as motors.c
    does): ``e, g, w0, us`` and ``z = z + e d + g d^2/2`` (linear), ``z`` (saturated),
    ``z - (Kp/Ki) g d`` (sliding).

    The stock model takes them from ``torsionchain.linalg.expm``, whose ``np.linalg.solve`` leaves
    1 - 2^-53 on the unit diagonal of those rows; squared 2^s times that is a relative error of
    2^s ulp -- in the integrator z every step (a drift: ~1e-10 after thousands of steps), and in
    the current's row for stiff steps (1.8e-12 at s = 14, h = 47 ms, L/R = 0.4 ms)."""

    def transition(self, mode, d):
        p = self.p
        A = np.zeros((6, 6))
        A[0, 0], A[0, 4], A[2, 3] = -p.R / p.L, -p.kt / p.L, 1.0      # L i' = u - R i - kt w0; e' = g
        if mode == "linear":
            A[0, 1], A[0, 2], A[1, 2] = p.Ki / p.L, p.Kp / p.L, 1.0   # u = Kp e + Ki z; z' = e
        else:
            A[0, 5] = 1.0 / p.L                                       # u = us
        E = scipy_linalg.expm(A * d)
        E[1:] = 0.0
        E[range(1, 6), range(1, 6)] = 1.0
        E[2, 3] = d
        if mode == "linear":
            E[1, 2], E[1, 3] = d, 0.5 * d * d
        elif mode == "sliding":
            E[1, 3] = -p.Kp / p.Ki * d
        return E


def dc_run_py(params, t, w0, w_ref=None, x0=(0.0, 0.0), cls=ExactRowsServo):
    """The same from torsionchain.motor.DCServoMotor; also the modes it passed through."""
    m = cls(**params)
    modes = []
    mode = m.mode
    m.mode = lambda *a, **k: modes.append(mode(*a, **k)[0]) or mode(*a, **k)
    x, xs, ys = np.array(x0, float), [], []
    for k in range(len(t) - 1):
        wr = None if w_ref is None else w_ref[k]
        x = m.step(x, t[k], t[k + 1] - t[k], w0[k], wr)
        o = m.outputs(t[k + 1], x, w0[k], wr)
        xs.append(x)
        ys.append([o[n] for n in ("M0", "i", "u", "w_set", "e")])
    return np.array(xs), np.array(ys), set(modes)


def assert_close_to_stock(params, t, w0, got, w_ref=None, x0=(0.0, 0.0)):
    """C against the stock Python model: no farther than the stock model is from itself with
    exact rows (ExactRowsServo), plus 1e-12."""
    xs, ys, _ = dc_run_py(params, t, w0, w_ref, x0, cls=DCServoMotor)
    xe, ye, _ = dc_run_py(params, t, w0, w_ref, x0)
    for g, s, e in zip(got, (xs, ys), (xe, ye)):
        scale = np.maximum(np.max(np.abs(s), axis=0), 1e-300)
        drift = np.max(np.abs(e - s), axis=0) / scale
        err = np.max(np.abs(g - s), axis=0) / scale
        assert np.all(err <= 1.01 * drift + RTOL), (err, drift)


def assert_close(got, ref, rtol=RTOL):
    """Columns agree to ``rtol`` relative to each column's largest magnitude."""
    got, ref = np.atleast_2d(got), np.atleast_2d(ref)
    assert got.shape == ref.shape
    scale = np.maximum(np.max(np.abs(ref), axis=0), 1e-300)
    err = np.max(np.abs(got - ref), axis=0) / scale
    assert np.all(err <= rtol), err


def w_trapezoid(t, eps0, tp, tT):
    return np.where((t < 0) | (t >= tT), 0.0,
                    np.where(t < tp, eps0 * t, eps0 * tp - eps0 * tp / (tT - tp) * (t - tp)))


# ============================================================================ DC servo
def test_paper_trapezoid(exe):
    """The paper's run-up and braking (eps0 = 10 rad/s2, tp = 3 s, tT = 6 s), the rotor lagging
    and oscillating; starts before t = 0 and runs past tT, steps not aligned with the breakpoints."""
    params = dict(DC, profile="trapezoid", eps0=10.0, tp=3.0, tT=6.0)
    t = -0.05 + 0.0017 * np.arange(4200)
    w0 = w_trapezoid(t - 0.02, 10.0, 3.0, 6.0) + 0.3 * np.sin(35.0 * t)
    xc, yc = dc_run_c(exe, params, t, w0, x0=(0.5, -0.01))
    xp, yp, modes = dc_run_py(params, t, w0, x0=(0.5, -0.01))
    assert modes == {"linear"}
    assert_close(xc, xp)
    assert_close(yc, yp)
    assert_close_to_stock(params, t, w0, (xc, yc), x0=(0.5, -0.01))


def test_voltage_limit_saturation_and_sliding(exe):
    """A limit the run-up hits: the three modes occur (seen in the Python model), and C agrees."""
    params = dict(DC, Kp=5.0, Ki=400.0, eps0=100.0, tp=0.1, tT=0.25, U_max=30.0)
    t = 0.007 * np.arange(60)
    w0 = 0.5 * w_trapezoid(t, 100.0, 0.1, 0.25)
    xc, yc = dc_run_c(exe, params, t, w0)
    xp, yp, modes = dc_run_py(params, t, w0)
    assert modes == {"linear", "saturated", "sliding"}
    assert np.max(np.abs(yp[:, 2])) == pytest.approx(30.0, rel=1e-12)     # the limit is held
    assert_close(xc, xp)
    assert_close(yc, yp)
    assert_close_to_stock(params, t, w0, (xc, yc))


def test_paper_trapezoid_with_voltage_limit(exe):
    params = dict(DC, profile="trapezoid", eps0=10.0, tp=3.0, tT=6.0, U_max=40.0)
    t = 0.0023 * np.arange(3000)
    w0 = 0.8 * w_trapezoid(t - 0.1, 10.0, 3.0, 6.0) + 2.0 * np.sin(9.0 * t)
    xc, yc = dc_run_c(exe, params, t, w0)
    xp, yp, modes = dc_run_py(params, t, w0)
    assert {"linear", "saturated"} <= modes
    assert_close(xc, xp)
    assert_close(yc, yp)


def test_constant_and_input_reference(exe):
    t = 0.004 * np.arange(400)
    w0 = 60.0 * (1.0 - np.exp(-t / 0.3))
    params = dict(DC, profile="constant", w_const=60.0, U_max=80.0)
    xc, yc = dc_run_c(exe, params, t, w0)
    xp, yp, modes = dc_run_py(params, t, w0)
    assert "saturated" in modes
    assert_close(xc, xp)
    assert_close(yc, yp)
    w_ref = 40.0 + 20.0 * np.sin(3.0 * t)
    params = dict(DC, profile="input")
    xc, yc = dc_run_c(exe, params, t, w0, w_ref=w_ref)
    xp, yp, _ = dc_run_py(params, t, w0, w_ref=w_ref)
    assert_close(xc, xp)
    assert_close(yc, yp)


def test_cache_does_not_change_results(exe):
    params = dict(DC, Kp=5.0, Ki=400.0, eps0=100.0, tp=0.1, tT=0.25, U_max=30.0)
    t = 0.007 * np.arange(60)
    w0 = 0.5 * w_trapezoid(t, 100.0, 0.1, 0.25)
    a = dc_run_c(exe, params, t, w0)
    b = dc_run_c(exe, dict(params, cache=0), t, w0)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_integral_gain_zero_against_closed_form(exe):
    """Ki = 0 is valid (>= 0) but torsionchain.motor divides by it (ZeroDivisionError); the
    reference here is the exact solution of L i' = Kp e - R i - kt w0, z' = e, e constant."""
    R, L, kt, Kp, w_c, w0, i0, z0 = 0.5, 4e-3, 2.0, 3.0, 20.0, 5.0, 1.0, 0.2
    e = w_c - w0
    t = 0.0031 * np.arange(50)
    xc, yc = dc_run_c(exe, dict(R=R, L=L, kt=kt, Kp=Kp, Ki=0.0, profile=1, w_const=w_c), t,
                      np.full(t.size, w0), x0=(i0, z0))
    i_inf = (Kp * e - kt * w0) / R
    i = i_inf + (i0 - i_inf) * np.exp(-R / L * t[1:])
    assert_close(xc, np.column_stack([i, z0 + e * t[1:]]), rtol=1e-13)
    _, y = dc_run_c(exe, dict(R=R, L=L, kt=kt, Kp=Kp, Ki=0.0, profile=1, w_const=w_c, U_max=10.0), t,
                    np.full(t.size, w0), x0=(i0, z0))
    assert np.all(y[:, 2] == 10.0)                  # Kp e = 45 V > 10 V: saturated throughout


def test_derivatives_and_modes_match_rhs(exe):
    """tc_dc_derivatives = DCServoMotor.rhs at states around, on and beyond the limit."""
    rng = np.random.default_rng(7)
    params = dict(DC, Kp=5.0, Ki=400.0, eps0=100.0, tp=0.1, tT=0.25, U_max=30.0)
    m = DCServoMotor(**params)
    cmds, ref = [], []
    for _ in range(300):
        t = float(rng.uniform(-0.05, 0.3))
        w0, w0dot, i = (float(v) for v in rng.uniform(-5, 15, 3))
        e = m.ref.value(t) - w0
        z = float(rng.choice([(30.0 - 5.0 * e) / 400.0, (-30.0 - 5.0 * e) / 400.0,
                              rng.uniform(-0.2, 0.2)]))      # on +-U_max, or anywhere
        cmds += [f"set {float(i)!r} {float(z)!r}", f"der {float(t)!r} {float(w0)!r} 0.0 {float(w0dot)!r}"]
        ref.append(m.rhs(t, [i, z], w0, None, w0dot))
        g = m.ref.slope(t)
        cmds.append(f"mode {float(z)!r} {float(e)!r} {float(g)!r} {float(g - w0dot)!r}")
        ref.append(m.mode(z, e, g, g - w0dot))
    _, replies, _ = _run(exe, "dc", _dc_params(params), cmds)
    replies = [r for r in replies if r[0] != "set"]
    der = np.array([_floats(r, "der") for r in replies[0::2]])
    assert_close(der, np.array(ref[0::2]))
    names = {0: "linear", 1: "saturated", 2: "sliding"}
    got_modes = [(names[int(r[1])], float(r[2])) for r in replies[1::2]]
    assert got_modes == [(md, s) for md, s in ref[1::2]]
    assert {md for md, _ in got_modes} == {"linear", "saturated", "sliding"}


def test_event_indicators(exe):
    params = dict(DC, U_max=30.0, eps0=100.0, tp=0.1, tT=0.25)
    _, replies, _ = _run(exe, "dc", params, ["set 1.0 0.1", "ev 0.2 3.0 0.0"])
    ev = _floats(replies[1], "ev")
    v = 10.0 * (w_trapezoid(np.array(0.2), 100.0, 0.1, 0.25) - 3.0) + 200.0 * 0.1
    assert ev == pytest.approx([5, v - 30.0, v + 30.0, 0.2, 0.1, -0.05], rel=1e-14)
    _, replies, _ = _run(exe, "dc", dict(params, U_max=0.0, profile=1), ["ev 0.2 3.0 0.0"])
    assert _floats(replies[0], "ev") == [0.0]


# ---------------------------------------------------------------------------- first-order hold
def _ramp_cmds(t, w0, wr):
    """``stepr`` commands for w0 (and w_ref) linear between the samples."""
    cmds = []
    for k in range(len(t) - 1):
        h = float(t[k + 1] - t[k])
        cmds.append(f"stepr {float(t[k])!r} {h!r} {float(w0[k])!r} {float((w0[k + 1] - w0[k]) / h)!r} "
                    f"{float(wr[k])!r} {float((wr[k + 1] - wr[k]) / h)!r}")
    return cmds


def test_ramp_step_with_zero_slopes_is_the_held_step(exe):
    params = dict(DC, Kp=5.0, Ki=400.0, eps0=100.0, tp=0.1, tT=0.25, U_max=30.0)
    t = 0.007 * np.arange(60)
    w0 = 0.5 * w_trapezoid(t, 100.0, 0.1, 0.25)
    held = [f"step {float(a)!r} {float(b - a)!r} {float(w)!r} 0.0" for a, b, w in zip(t[:-1], t[1:], w0)]
    ramp = [f"stepr {float(a)!r} {float(b - a)!r} {float(w)!r} 0.0 0.0 0.0"
            for a, b, w in zip(t[:-1], t[1:], w0)]
    assert _run(exe, "dc", params, held)[1] == _run(exe, "dc", params, ramp)[1]


def test_ramp_step_matches_solve_ivp(exe):
    """w0 and w_ref piecewise linear (a first-order hold): against DCServoMotor.rhs with the
    ramps, integrated by scipy's DOP853 between the breakpoints (no limit: a smooth right side)."""
    from references import solve_ivp  # noqa: PLC0415 - checked: fails with the solver's message
    for profile in ("trapezoid", "input"):
        params = dict(DC, profile=profile, eps0=100.0, tp=0.1, tT=0.25)
        m = DCServoMotor(**params)
        t = 0.013 * np.arange(25)
        w0 = 0.8 * w_trapezoid(t - 0.01, 100.0, 0.1, 0.25) + np.sin(20.0 * t)
        wr = 5.0 + 10.0 * np.cos(7.0 * t)
        _, r, _ = _run(exe, "dc", dict(_dc_params(params), i_start=1.0, z_start=0.01), _ramp_cmds(t, w0, wr))
        got = np.array([_floats(x, "ok") for x in r])
        x, ref = np.array([1.0, 0.01]), []
        for k in range(len(t) - 1):
            wd, rd = (w0[k + 1] - w0[k]) / (t[k + 1] - t[k]), (wr[k + 1] - wr[k]) / (t[k + 1] - t[k])

            def f(s, y, k=k, wd=wd, rd=rd):
                w_ref = wr[k] + rd * (s - t[k]) if profile == "input" else None
                return m.rhs(s, y, w0[k] + wd * (s - t[k]), w_ref, wd)
            cuts = [t[k]] + [b for b in (0.0, 0.1, 0.25) if t[k] < b < t[k + 1]] + [t[k + 1]]
            for a, b in zip(cuts[:-1], cuts[1:]):
                x = solve_ivp(f, (a, b), x, method="DOP853", rtol=1e-13, atol=1e-13).y[:, -1]
            ref.append(x)
        assert_close(got, np.array(ref), rtol=1e-10)


def test_ramp_step_is_exact_for_any_split(exe):
    """With the limit (all three modes): one ramp step = seven unequal pieces of it, each started
    with w0 and w_ref on the same lines -- the property that makes the hold exact."""
    # (saturated, sliding, linear) in the trapezoid's run-up; (saturated, sliding, linear,
    # saturated) with the input reference
    for profile, z0, wr, rd in ((0, 0.05, 0.0, 0.0), (2, -0.05, 20.0, -200.0)):
        params = dict(DC, Kp=5.0, Ki=400.0, eps0=100.0, tp=0.1, tT=0.25, U_max=30.0, profile=profile,
                      i_start=2.0, z_start=z0)
        t0, H, w0, wd = 0.05, 0.12, 1.5, 40.0
        one = _run(exe, "dc", params, [f"stepr {t0!r} {H!r} {w0!r} {wd!r} {wr!r} {rd!r}"])[1][0]
        cuts = [t0 + H * (k / 7) ** 1.3 for k in range(8)]
        cmds = [f"stepr {a!r} {b - a!r} {w0 + wd * (a - t0)!r} {wd!r} {wr + rd * (a - t0)!r} {rd!r}"
                for a, b in zip(cuts[:-1], cuts[1:])]
        pieces = _run(exe, "dc", params, cmds)[1][-1]
        assert _floats(pieces, "ok") == pytest.approx(_floats(one, "ok"), rel=1e-12, abs=1e-13)
        held = _run(exe, "dc", params, [f"step {t0!r} {H!r} {w0!r} {wr!r}"])[1][0]
        assert _floats(held, "ok") != pytest.approx(_floats(one, "ok"), rel=1e-6)   # the slope matters


@st.composite
def dc_case(draw):
    profile = draw(st.sampled_from([0, 1, 2]))
    tp = draw(st.floats(0.02, 0.5))
    p = dict(R=draw(st.floats(0.05, 2.0)), L=draw(st.floats(2e-4, 2e-2)), kt=draw(st.floats(0.5, 8.0)),
             Kp=draw(st.floats(0.0, 20.0)), Ki=draw(st.floats(0.0, 600.0)),
             U_max=draw(st.sampled_from([0.0, 0.0, 10.0, 30.0, 80.0])) * draw(st.floats(0.5, 1.5)),
             profile=profile, eps0=draw(st.floats(-200.0, 200.0)), tp=tp,
             tT=tp + draw(st.floats(0.01, 0.5)), w_const=draw(st.floats(-50.0, 50.0)))
    n = draw(st.integers(5, 40))
    h = draw(st.lists(st.floats(1e-4, 0.05), min_size=n, max_size=n))
    t = np.concatenate([[draw(st.floats(-0.1, 0.2))], np.zeros(n)])
    t[1:] = t[0] + np.cumsum(h)
    w0 = np.array(draw(st.lists(st.floats(-30.0, 30.0), min_size=n + 1, max_size=n + 1)))
    w_ref = np.array(draw(st.lists(st.floats(-50.0, 50.0), min_size=n + 1, max_size=n + 1)))
    x0 = (draw(st.floats(-20.0, 20.0)), draw(st.floats(-0.5, 0.5)))
    return p, t, w0, (w_ref if profile == 2 else None), x0


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(dc_case())
def test_random_dc_parameters_and_steps(exe, case):
    p, t, w0, w_ref, x0 = case
    assume(p["Ki"] > 0.0)                    # the Python model cannot build Ki = 0 (see above)
    xc, yc = dc_run_c(exe, p, t, w0, w_ref, x0)
    xp, yp, _ = dc_run_py(p, t, w0, w_ref, x0)
    assert_close(xc, xp)
    assert_close(yc, yp)


# ============================================================================ induction motor
def im_run(exe, params, t, w0, M0=0.0):
    cmds = []
    for k in range(len(t) - 1):
        a, b, w = float(t[k]), float(t[k + 1]), float(w0[k])
        cmds += [f"step {a!r} {float(t[k + 1] - t[k])!r} {w!r}", f"out {b!r} {w!r}", f"der {b!r} {w!r}"]
    head, replies, _ = _run(exe, "im", dict(params, M_start=M0), cmds)
    assert head == "valid"
    got = np.array([_floats(r, "ok") + _floats(o, "out") + _floats(d, "der")
                    for r, o, d in zip(replies[0::3], replies[1::3], replies[2::3])])
    m, x, ref = InductionMotor(**params), np.array([M0]), []
    for k in range(len(t) - 1):
        x = m.step(x, t[k], t[k + 1] - t[k], w0[k])
        o = m.outputs(t[k + 1], x, w0[k])
        ref.append([x[0], o["M0"], o["s"], o["M_st"], m.rhs(t[k + 1], x, w0[k])[0]])
    return got, np.array(ref)


def test_induction_run_up(exe):
    """Run-up from standstill through the breakdown slip past synchronous speed (generator)."""
    params = dict(M_k=400.0, s_k=0.15, w_sync=50.0 * math.pi, T_e=0.01)
    t = 0.0013 * np.arange(600)
    w0 = 170.0 * (1.0 - np.exp(-t / 0.25))
    got, ref = im_run(exe, params, t, w0, M0=3.0)
    assert ref[-1, 0] < 0.0 and np.max(ref[:, 3]) == pytest.approx(400.0, rel=1e-3)
    assert_close(got, ref)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(M_k=st.floats(1.0, 2000.0), s_k=st.floats(0.01, 0.99), w_sync=st.floats(10.0, 400.0),
       T_e=st.floats(1e-4, 0.5), M0=st.floats(-500.0, 500.0),
       h=st.lists(st.floats(1e-5, 0.1), min_size=3, max_size=30), speed=st.floats(0.0, 1.5))
def test_random_induction_parameters(exe, M_k, s_k, w_sync, T_e, M0, h, speed):
    t = np.concatenate([[0.0], np.cumsum(h)])
    w0 = speed * w_sync * np.linspace(0.0, 1.0, t.size)
    got, ref = im_run(exe, dict(M_k=M_k, s_k=s_k, w_sync=w_sync, T_e=T_e), t, w0, M0)
    assert_close(got, ref)


# ============================================================================ validation, refused steps
DC_START = dict(R=0.2, L=2e-3, kt=4.0, Kp=5.0, Ki=50.0, U_max=0.0, profile=0.0, eps0=10.0, tp=3.0,
                tT=6.0, w_const=0.0, i_start=0.0, z_start=0.0)
IM_START = dict(M_k=400.0, s_k=0.15, w_sync=50.0 * math.pi, T_e=0.01, M_start=0.0)
NAN, INF = float("nan"), float("inf")


def _fmu_model(kind, values):
    """The Python FMU model (torsionchain.fmu.motor_model) with these parameter values, through
    exit-initialization; returns ``(model, message)`` (message None if the values are valid)."""
    motor_model = pytest.importorskip("torsionchain.fmu.motor_model")
    m = motor_model.MOTOR_MODELS[kind]()
    for k, v in values.items():
        assert m.set(k, v) == []
    m.setup(0.0)
    m.enter_initialization()
    try:
        m.exit_initialization()
    except ParameterError as e:
        return m, str(e)
    return m, None


@pytest.mark.parametrize("bad", [
    dict(R=-1.0), dict(R=0.0), dict(L=NAN), dict(kt=-INF), dict(Kp=-1.0), dict(Ki=INF),
    dict(U_max=-5.0), dict(U_max=-0.0, Kp=-1e-300), dict(profile=3.0), dict(profile=1.5),
    dict(profile=-1.0), dict(profile=NAN), dict(eps0=NAN), dict(w_const=INF), dict(tp=0.0),
    dict(tp=-2.5e-7), dict(tT=-1.0), dict(tp=3.0, tT=2.0), dict(tp=3.0, tT=3.0), dict(i_start=NAN),
    dict(z_start=-INF), dict(R=-1.0, L=-1.0), dict(profile=1.0, tp=-1.0, tT=-2.0, i_start=NAN),
    dict(profile=2.0, tp=5.0, tT=1.0),
])
def test_dc_bad_parameters_give_the_python_message(exe, bad):
    values = dict(DC_START, **bad)
    _, expected = _fmu_model("DCServoMotor", values)
    head, _, _ = _run(exe, "dc", values, [])
    assert head == ("valid" if expected is None else f"invalid {expected}")


@pytest.mark.parametrize("bad", [
    dict(M_k=0.0), dict(M_k=-1e20), dict(s_k=0.0), dict(s_k=1.0), dict(s_k=-0.1), dict(s_k=NAN),
    dict(w_sync=-1.0), dict(T_e=0.0), dict(T_e=NAN), dict(M_start=INF), dict(s_k=2.0, T_e=-1.0),
])
def test_im_bad_parameters_give_the_python_message(exe, bad):
    values = dict(IM_START, **bad)
    _, expected = _fmu_model("InductionMotor", values)
    assert expected is not None
    assert _run(exe, "im", values, [])[0] == f"invalid {expected}"


def _refusals(kind, values, good, bad, inputs):
    """Messages of the Python FMU model for the steps ``bad`` [(t, h, inputs), ...] after ``good``."""
    m, msg = _fmu_model(kind, values)
    assert msg is None
    for t, h, u in [good] + bad:
        for name, v in zip(inputs, u):
            m.set(name, v)
        ok, msgs = m.step(t, h)
        assert ok == ((t, h, u) == good)
        if not ok:
            yield msgs[-1][1]


def test_refused_steps_leave_the_state_unchanged(exe):
    """h <= 0 or NaN, t or an input not finite, a non-finite result: the messages of the Python
    FMU model (torsionchain.fmu.motor_model), and the next good step continues from the
    unchanged state."""
    good = (0.0, 0.01, (1.0, 5.0))
    bad = [(0.01, 0.0, (1.0, 5.0)), (0.01, -0.001, (1.0, 5.0)), (0.01, NAN, (1.0, 5.0)),
           (INF, 0.01, (1.0, 5.0)), (0.01, 0.01, (NAN, 5.0)), (0.01, 0.01, (1.0, -INF)),
           (0.01, 0.01, (1e308, 5.0))]
    expected = list(_refusals("DCServoMotor", dict(DC, profile=2.0), good, bad, ("w0", "w_ref")))
    cmds = [f"step {t!r} {h!r} {u[0]!r} {u[1]!r}" for t, h, u in [good] + bad]
    _, r, _ = _run(exe, "dc", dict(DC, profile=2), cmds[:1] + ["out 0.01 1.0 5.0"] + cmds[1:]
                   + ["out 0.01 1.0 5.0", "step 0.01 0.01 1.0 5.0"])
    _, ref, _ = _run(exe, "dc", dict(DC, profile=2),
                     cmds[:1] + ["out 0.01 1.0 5.0", "step 0.01 0.01 1.0 5.0"])
    assert r[1] == r[2 + len(bad)] and r[-1] == ref[-1]
    assert [int(x[1]) for x in r[2:2 + len(bad)]] == [1, 1, 1, 2, 3, 3, 4]
    assert [x[2] for x in r[2:2 + len(bad)]] == expected
    # w_ref is no input of the trapezoid's physics: not checked there (the FMI layer checks inputs)
    assert _run(exe, "dc", DC, ["step 0.0 0.01 1.0 nan"])[1][0][0] == "ok"
    bad = [(0.0, -1.0, (10.0,)), (0.01, 0.01, (NAN,))]
    expected = list(_refusals("InductionMotor", IM_START, (0.0, 0.01, (10.0,)), bad, ("w0",)))
    _, r, _ = _run(exe, "im", {}, ["step 0 0.01 10", "step 0 -1 10", "step 0.01 0.01 nan", "out 0.01 10",
                                   "step 0.01 0.01 10"])
    _, ref, _ = _run(exe, "im", {}, ["step 0 0.01 10", "out 0.01 10", "step 0.01 0.01 10"])
    assert [x[0] for x in r] == ["ok", "err", "err", "out", "ok"] and r[3:] == ref[1:]
    assert [x[2] for x in r[1:3]] == expected


# ============================================================================ helpers
@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.floats(allow_nan=False, allow_infinity=False, width=64), min_size=20, max_size=60))
def test_repr_is_pythons(exe, values):
    values = values + [1.0, -1.0, 1e16, 1e15, 1e-4, 1e-5, 0.1, -0.0, 5e-324, 1.7976931348623157e308]
    proc = subprocess.run([str(exe), "repr"] + [repr(v) for v in values], capture_output=True, text=True,
                          timeout=30)
    assert proc.stdout.split() == [repr(v) for v in values]


def test_expm_against_scipy(exe):
    """tc_expm (used for the 6 x 6 mode matrices) against scipy, across the Pade degrees."""
    rng = np.random.default_rng(3)
    for n, scale in [(1, 0.5), (2, 0.01), (3, 0.2), (6, 0.5), (6, 1.5), (6, 4.0), (6, 60.0), (9, 300.0)]:
        A = rng.standard_normal((n, n))
        A *= scale / np.linalg.norm(A, 1)
        proc = subprocess.run([str(exe), "expm"], input=f"{n} " + " ".join(repr(float(v)) for v in A.ravel()),
                              capture_output=True, text=True, timeout=30)
        vals = proc.stdout.split()
        assert int(vals[0]) >= 0
        E = np.array([float(v) for v in vals[1:]]).reshape(n, n)
        ref = scipy_linalg.expm(A)
        assert np.max(np.abs(E - ref)) <= 1e-13 * max(1.0, np.max(np.abs(ref))) * max(1.0, scale)


# ============================================================================ sanitizers
def test_under_address_and_undefined_sanitizers(asan_exe):
    """The limit run (all three modes), refused steps and a bad parameter set under ASan/UBSan:
    no report, same results as the Python model."""
    env = {"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0:exitcode=97",
           "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1:exitcode=98", "PATH": "/usr/bin:/bin"}
    params = dict(DC, Kp=5.0, Ki=400.0, eps0=100.0, tp=0.1, tT=0.25, U_max=30.0)
    t = 0.007 * np.arange(60)
    w0 = 0.5 * w_trapezoid(t, 100.0, 0.1, 0.25)
    xc, yc = dc_run_c(asan_exe, params, t, w0, env=env)
    xp, yp, _ = dc_run_py(params, t, w0)
    assert_close(xc, xp)
    assert_close(yc, yp)
    _, r, err = _run(asan_exe, "dc", dict(DC, profile=2), ["step 0 nan 1 1", "step 0 0.01 nan nan",
                                                           "step 0 0.01 1e308 1", "der 0 1 1 0", "ev 0 1 1",
                                                           "stepr 0 0.01 1 40 1 -20"],
                     env=env)
    assert [x[0] for x in r] == ["err", "err", "err", "der", "ev", "ok"] and err == ""
    head, _, err = _run(asan_exe, "dc", dict(tp=3.0, tT=2.0), [], env=env)
    assert head == "invalid tT = 2.0: must be > tp = 3.0" and err == ""
    got, ref = im_run(asan_exe, dict(M_k=400.0, s_k=0.15, w_sync=157.0, T_e=0.01),
                      0.01 * np.arange(20), np.linspace(0, 200, 20))
    assert_close(got, ref)
