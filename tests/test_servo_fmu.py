"""The ServoDrive FMU (pythonfmu) coupled with the chain's exact stepper by an fmpy master at h = Ts
equals the exact sampled closed loop of torsionchain.servo.

The chain's stepper is discretized here with scipy's expm of the Van Loan block (not the servo's
code); the FMU runs in a fresh process (tests/servo_fmu_target.py).
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

from torsionchain.hosts.isolated import PACKAGE_PARENT, run_isolated  # noqa: E402
from torsionchain.presets import preset_chain  # noqa: E402
from torsionchain.params import Damping  # noqa: E402
from torsionchain.profiles import trapezoid  # noqa: E402
from torsionchain.servo import ServoParams, transient_response  # noqa: E402

EPS = np.finfo(float).eps
HERE = __import__("pathlib").Path(__file__).resolve().parent


@pytest.fixture(scope="module")
def servo_fmu(tmp_path_factory):
    from torsionchain.fmu.servo_build import build_servo_drive

    return build_servo_drive(tmp_path_factory.mktemp("servo_fmu"))


def _zoh(A, B, h):
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A * h, B * h
    E = sla.expm(M)
    return E[:n, :n], E[:n, n:]


@pytest.mark.parametrize("feedback, m", [("motor", 1), ("load", 1), ("load", 4)])
def test_fmu_in_a_master_loop_is_the_exact_sampled_loop(servo_fmu, feedback, m):
    """At h = Ts and at h = Ts/4 (the FMU samples inside: its torque is constant over a sample with
    T_i = 0, so the chain stepped at Ts/4 reaches the same states at the samples)."""
    chain = preset_chain("paper").with_damping(Damping("proportional", lam=7.5e-5))
    servo = ServoParams(Kv=80.0, Ts=2.5e-4, T_i=0.0, feedback=feedback, ff_velocity=1.0, ff_acceleration=0.5)
    prof = trapezoid(10.0, 0.02, 0.04)
    n, M_N = 240, -5.0
    t = np.arange(n) * servo.Ts
    h = servo.Ts / m
    tc = np.arange(n * m) * h
    A, B = chain.free().state_space()
    Phi, Gam = _zoh(A, B, h)
    params = dict(Kv=servo.Kv, Kp=servo.Kp, Tn=servo.Tn, ff_velocity=servo.ff_velocity,
                  ff_acceleration=servo.ff_acceleration, J_tot=float(np.sum(chain.J)), T_i=0.0, Ts=servo.Ts,
                  feedback=0 if feedback == "motor" else 1)
    spec = dict(fmu=str(servo_fmu), Phi=Phi.tolist(), Gamma=Gam.tolist(), nb=chain.n_bodies, h=h, n=n * m,
                M_N=M_N, params=params, command=np.column_stack([prof.phi(tc), prof.w(tc), prof.eps(tc)]).tolist())
    out = run_isolated("servo_fmu_target:loop", spec, timeout=300,
                       env={"PYTHONPATH": f"{PACKAGE_PARENT}:{HERE}"})
    got = np.array(out["rows"])[::m]
    want = transient_response(chain, servo, prof, t, M_N=M_N)
    for j, name in enumerate(("e_N", "e_0", "M0")):
        scale = np.abs(want[name]).max()
        # two exact recursions of n steps; the angles reach max|phi_ref| (e is their difference), the
        # chain's exponential balanced in one and not the other: 1e3 eps (k_N/k_1)^2 per step bound
        tol = (n * m + 64) * 1e3 * EPS * (29048.0 / 364.6) ** 2 * max(np.abs(prof.phi(t)).max() / scale, 1.0)
        np.testing.assert_allclose(got[:, j], want[name], rtol=0, atol=tol * scale, err_msg=name)
