"""The residual vibration after a move falls with the motion design applied to the position command.

The sampled closed loop (torsionchain.servo.residual) against the loop assembled block by block in
python-control (tests/servo_reference.py, control.c2d, control.forced_response), with the
command sampled here from the profiles of ``torsionchain.motion.design``.
"""
from __future__ import annotations

import control as ct
import numpy as np
import pytest

import servo_reference as ref
from torsionchain.cli.servo import example_path, read_servo_file, residual_study
from torsionchain.motion import design
from torsionchain.params import ParameterError
from torsionchain.servo.residual import residual_after_move

EPS = np.finfo(float).eps
WINDOW = 0.4


@pytest.fixture(scope="module")
def axis():
    chain, servo, *_ = read_servo_file(example_path())
    res = design(chain, 90.0, 30.0, 10.0, n1=None, n_freq=3)
    profiles = {c.name: c.profile for c in res.candidates}
    return chain, servo.with_(ff_velocity=1.0, ff_acceleration=1.0), res, profiles


def _reference_residual(chain, servo, prof):
    """max |phi_N - phi_ref| after the move by python-control's own discrete closed loop."""
    n = int(np.ceil((prof.end_time + WINDOW) / servo.Ts - 1e-9))
    t = np.arange(n + 1) * servo.Ts
    T = ref.closed_loop(chain, servo)
    U = np.vstack([prof.phi(t), prof.w(t), prof.eps(t), np.zeros(t.size)])
    y = ct.forced_response(T, T=t, U=U).outputs
    e = y[2] - prof.phi(t)
    return float(np.max(np.abs(e[t >= prof.end_time - 1e-9 * servo.Ts]))), n, float(np.max(np.abs(prof.phi(t))))


@pytest.mark.parametrize("feedback", ["motor", "load"])
def test_residual_falls_with_the_motion_design(axis, feedback):
    chain, servo, res, profiles = axis
    servo = servo.with_(feedback=feedback)
    got = {}
    for name in (res.baseline.name, res.recommendation.name, "cycloidal"):
        r = residual_after_move(chain, servo, profiles[name], WINDOW, name)
        want, n, phi_max = _reference_residual(chain, servo, profiles[name])
        # two exact recursions of n samples: 4 (n + 64) eps of the angles (up to phi_max), which e_N
        # is the difference of
        assert r.residual_rad == pytest.approx(want, abs=4 * (n + 64) * EPS * phi_max), name
        got[name] = want
    base = got[res.baseline.name]
    assert got[res.recommendation.name] < base             # the shaped command leaves less
    assert got["cycloidal"] < 0.1 * base                    # no acceleration step: far less


@pytest.mark.slow
def test_the_study_covers_every_design_and_both_loops(axis):
    chain, servo, res, _ = axis
    doc = residual_study(chain, servo.with_(ff_velocity=0.0, ff_acceleration=0.0), 90.0, 30.0, 10.0)
    assert set(doc["profiles"]) == {c.name for c in res.candidates}
    assert [(lp["feedback"], lp["ff_velocity"]) for lp in doc["loops"]] == [("motor", 0.0), ("motor", 1.0),
                                                                             ("load", 0.0), ("load", 1.0)]
    assert doc["move_time_s"] == sorted(doc["move_time_s"])


def test_continuous_loop_is_refused(axis):
    chain, servo, _, profiles = axis
    with pytest.raises(ParameterError, match=r"servo\.Ts"):
        residual_after_move(chain, servo.with_(Ts=0.0), profiles["trapezoid"], WINDOW)
