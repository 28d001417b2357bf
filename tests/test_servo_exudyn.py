"""The exact sampled closed loop (torsionchain.servo) against Exudyn (validation/exudyn_servo.py).

Exudyn integrates the PHYSICAL four-mass train (no reduced quantity) with the controller of
docs/servo.md written as user functions on the rotor node (pre-step sampling at Ts, one sample of
delay, the current lag solved over each sample), RK44 at Ts/4 and Ts/8; the tolerance is Exudyn's
own step convergence (validation/servo_checks.py).
"""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("exudyn")

from torsionchain.profiles import trapezoid  # noqa: E402
from torsionchain.servo import transient_response  # noqa: E402
from torsionchain.validation.campaign import physical_chain, physical_params  # noqa: E402
from torsionchain.validation.exudyn_servo import run_exudyn_servo  # noqa: E402
from torsionchain.validation.servo_checks import LAM, M30, SUBSTEPS, _case, run_servo_case, servo_checks  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore")


@pytest.mark.parametrize("feedback", ["motor", "load"])
def test_short_run_up_agrees_with_exudyn_to_its_convergence(feedback):
    r = run_servo_case(feedback, quick=True)
    for name in ("e_N", "e_0", "M0"):
        d = r[name]
        # RK44 inside each sample: fourth order, so the error at Ts/8 is ~1/15 of the runs' difference
        # and 2x that difference bounds it; the order shows as a ratio of the errors near 16
        assert d["err_h2"] <= d["tol"], (name, d)
        assert d["err_h"] / d["err_h2"] > 4.0, (name, d)      # at least second order: the hold is exact
        assert d["err_h2"] < 1e-6, (name, d)                     # the move's errors, not noise, agree


def test_another_gain_is_told_apart():
    """The check discriminates: the exact loop of a 2 % other Kv is far outside Exudyn's tolerance."""
    p = physical_params(LAM)
    ch = physical_chain(p)
    servo, prof, T = _case("load", quick=True)
    n = int(round(T / servo.Ts))
    t = np.arange(n) * servo.Ts
    runs = [run_exudyn_servo(p, ch, servo, prof, T, m, -M30) for m in SUBSTEPS]
    other = transient_response(ch, servo.with_(Kv=1.02 * servo.Kv), prof, t, M_N=-M30)["e_N"]
    same = transient_response(ch, servo, prof, t, M_N=-M30)["e_N"]
    tol = 2.0 * np.max(np.abs(runs[0]["e_N"] - runs[1]["e_N"]))
    assert np.max(np.abs(runs[1]["e_N"] - same)) <= tol
    assert np.max(np.abs(runs[1]["e_N"] - other)) > 100 * tol


@pytest.mark.slow
def test_named_servo_checks_pass_on_the_papers_run_up():
    checks = servo_checks(quick=False)
    assert len(checks) == 6
    for c in checks:
        assert c.passed, c
