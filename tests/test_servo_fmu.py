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
    from torsionchain.fmu.build import build

    return build(["ServoDrive"], tmp_path_factory.mktemp("servo_fmu"))[0]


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


def test_shipped_reference_is_replayed_by_fmpy(servo_fmu, tmp_path):
    """``extra/``: the exact sampled closed loop of torsionchain.servo (matrix recursion of the loop's
    state) against the FMU's own stepping, its input table replayed by fmpy at the DefaultExperiment's
    step; the manifest says no output has direct feedthrough, as the ModelStructure."""
    import zipfile

    from fmpy import read_model_description
    from fmpy.util import read_csv

    from torsionchain.hosts import run_fmpy

    ls_ref = "extra/org.fmi-standard.fmi-ls-ref"
    with zipfile.ZipFile(servo_fmu) as z:
        for f in ("ServoDrive_in.csv", "ServoDrive_out.csv", "fmi-ls-manifest.xml"):
            z.extract(f"{ls_ref}/{f}", tmp_path)
    inp, want = (read_csv(str(tmp_path / ls_ref / f"ServoDrive_{k}.csv")) for k in ("in", "out"))
    md = read_model_description(str(servo_fmu))
    ex = md.defaultExperiment
    assert [v.name for v in md.modelVariables if v.causality == "input"] == list(inp.dtype.names[1:])
    assert all(not u.dependencies for u in md.outputs)
    assert "no output has direct feedthrough" in (tmp_path / ls_ref / "fmi-ls-manifest.xml").read_text()
    got = run_fmpy(servo_fmu, input_table=inp, start_time=float(ex.startTime), stop_time=float(ex.stopTime),
                   step_size=float(ex.stepSize), outputs=["M0", "M_cmd"])
    np.testing.assert_array_equal(got.time, want["time"])
    p = {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter"}
    assert float(ex.stepSize) == p["Ts"] and abs(want["M0"]).max() > 1.0        # a real move, one sample a step
    n = want.size
    # M_cmd = Kp (e_w + z / Tn): each sample's e_w rounds by a few eps (Kv max|phi| + max|w0|) in each of the
    # two computations, the integrator sums n of them (times Ts / Tn); 16 eps per operation chain
    ew = p["Kv"] * np.abs(inp["phi_ref"]).max() + np.abs(inp["w0"]).max()
    tol = 16 * EPS * p["Kp"] * ew * (1.0 + n * p["Ts"] / p["Tn"])
    for name in ("M0", "M_cmd"):
        np.testing.assert_allclose(got[name], want[name], rtol=0, atol=tol, err_msg=name)
