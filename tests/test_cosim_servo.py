"""The servo axis co-simulated: ServoDrive + GearTrainTorque in every engine, against the exact sampled
closed loop computed here independently.

The reference of this file is written from the equations of docs/servo.md, not from
torsionchain.servo: the chain's free system (eq 11) with the current lag ``T_i M0' + M0 = d`` is
discretized at the communication step ``h = Ts/m`` by scipy's ``expm`` of the Van Loan block, and the
controller runs at every ``m``-th point (``e_w = Kv (phi_ref - y_p) + ff_v w_ref - w0``,
``c = Kp (e_w + z/Tn) + ff_a J_tot a_ref``, ``z += Ts e_w``, ``c`` held from the next sample).
The FMUs run in fresh processes (torsionchain.cosim.run).
"""
from __future__ import annotations

import shutil

import numpy as np
import pytest
import scipy.linalg as sla

from torsionchain import cosim
from torsionchain.params import ParameterError

pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

EPS = np.finfo(float).eps
TS = 2.5e-4
#: stiffest to softest free mode of the paper-physical chain (rad/s): the recursion's condition
W_RATIO = 29055.0 / 856.0


def _system(T_i: float, feedback: str, m: int = 1, stop_time: float = 0.03, **run) -> cosim.ServoSystem:
    servo = dict(Kv=80.0, Ts=TS, T_i=T_i, feedback=feedback, ff_velocity=1.0, ff_acceleration=0.5)
    return cosim.ServoSystem(servo=servo, gear=cosim.paper_gear(), motion=dict(eps0=10.0, tp=0.01),
                             Mc=-20.0, stop_time=stop_time, step=TS / m, **run)


def exact_loop(system: cosim.ServoSystem) -> dict:
    """The sampled closed loop on the communication grid, from the equations (module docstring)."""
    chain = system.chain()
    A_c, B_c = chain.free().state_space()              # x = [phi_0..phi_N, w_0..w_N], u = (M0, M_N)
    nb, nx = chain.n_bodies, A_c.shape[0]
    p = system.servo
    lag = p["T_i"] > 0.0
    n = nx + lag
    A = np.zeros((n, n))
    A[:nx, :nx] = A_c
    B = np.zeros((n, 2))                               # inputs (d, M_N)
    if lag:
        A[:nx, nx] = B_c[:, 0]
        A[nx, nx] = -1.0 / p["T_i"]
        B[nx, 0] = 1.0 / p["T_i"]
    else:
        B[:nx, 0] = B_c[:, 0]
    B[:nx, 1] = B_c[:, 1]
    h, m = system.step, system.substeps
    big = np.zeros((n + 2, n + 2))
    big[:n, :n], big[:n, n:] = A * h, B * h
    E = sla.expm(big)
    Phi, Gam = E[:n, :n], E[:n, n:]
    M_N = float(chain.generalized_torque(nb - 1, system.Mc))
    J_tot = float(np.sum(chain.J))
    prof = system.profile()
    x, z, d, pending = np.zeros(n), 0.0, 0.0, 0.0
    rows = []
    for k in range(system.n_steps + 1):
        if k % m == 0:                                  # sample instant: switch, then compute
            d = pending
            ts = float(k // m) * p["Ts"]
            yp = x[0] if p["feedback"] == "motor" else x[nb - 1]
            e_w = p["Kv"] * (float(prof.phi(ts)) - yp) + p["ff_velocity"] * float(prof.w(ts)) - x[nb]
            pending = p["Kp"] * (e_w + z / p["Tn"]) + p["ff_acceleration"] * J_tot * float(prof.eps(ts))
            z += p["Ts"] * e_w
        rows.append([x[nx] if lag else d, x[nb], x[0], x[nb - 1], x[nb - 1] - x[0]])
        x = Phi @ x + Gam @ np.array([d, M_N])
    r = np.array(rows)
    return {"motor.M0": r[:, 0], "gear.w0": r[:, 1], "gear.phi0": r[:, 2], "gear.phi3": r[:, 3],
            "gear.theta3": r[:, 4]}


def _rounding_tol(system) -> float:
    """Two exact recursions of n steps whose angles grow to max|phi_ref| while the compared deformations
    are (k_N / k_1)^2 stiffer: 1e3 eps (k_N/k_1)^2 per step (as tests/test_servo_fmu.py), relative."""
    return (system.n_steps + 64) * 1e3 * EPS * W_RATIO ** 2


def _max_rel(result, ref: dict, name: str) -> float:
    x, want = np.asarray(result[name]), ref[name]
    return float(np.max(np.abs(x - want)) / np.max(np.abs(want)))


@pytest.fixture(scope="module")
def servo_dir(fmu_dir, tmp_path_factory):
    """GearTrainTorque from the session's build and ServoDrive built by :func:`cosim.ensure_fmus` (the one
    builder; the copied GearTrainTorque is current, so only ServoDrive is built)."""
    d = tmp_path_factory.mktemp("servo_cosim")
    shutil.copy(fmu_dir / f"{cosim.GEAR_FMU}.fmu", d)
    before = (d / f"{cosim.GEAR_FMU}.fmu").stat().st_mtime_ns
    paths = cosim.ensure_fmus(d, (cosim.SERVO_FMU,))
    assert paths[cosim.SERVO_FMU] == d / f"{cosim.SERVO_FMU}.fmu" and paths[cosim.SERVO_FMU].is_file()
    assert (d / f"{cosim.GEAR_FMU}.fmu").stat().st_mtime_ns == before
    return d


# ------------------------------------------------------------------ the reference, no FMU
@pytest.mark.parametrize("T_i, feedback, m", [(0.0, "load", 2), (2e-4, "motor", 4), (2e-4, "load", 1)])
def test_reference_is_the_exact_sampled_loop_between_the_samples_too(T_i, feedback, m):
    s = _system(T_i, feedback, m)
    ref = cosim.monolithic(s)                          # the servo system's reference: exact, sampled
    want = exact_loop(s)
    assert ref.info["engine"] == "exact-sampled"
    for name in want:
        assert _max_rel(ref, want, name) <= _rounding_tol(s), name


def test_scenario_table_and_bad_input():
    d = {"servo": {"Kv": 50.0, "Ts": 1.25e-4, "T_i": 0.0, "feedback": "load"},
         "motion": {"eps0": 10.0, "tp": 0.02}, "gear_train": {"preset": "paper-physical", "damping_lambda": 1e-4},
         "run": {"stop_time": 0.05, "step": 6.25e-5, "Mc": -20.0, "engine": "fmpy-iterative"}}
    s, engine = cosim.system_from_mapping(d)
    assert isinstance(s, cosim.ServoSystem) and engine == "fmpy-iterative" and s.substeps == 2
    assert s.motion["tT"] == 0.04 and s.motor_type == cosim.SERVO_FMU and s.is_linear
    assert cosim.ServoSystem(**s.to_dict()) == s
    for field, change in (("run.step", {"run": dict(d["run"], step=5e-5)}),          # Ts/step = 2.5
                          ("servo.Ts", {"servo": dict(d["servo"], Ts=0.0)}),
                          ("servo.current", {"servo": dict(d["servo"], current="armature")}),
                          ("servo.M_max", {"servo": dict(d["servo"], M_max=60.0)}),
                          ("motion.tT", {"motion": {"tp": 0.02, "tT": 0.01}}),
                          ("servo.Kvv", {"servo": dict(d["servo"], Kvv=1.0)})):
        with pytest.raises(ParameterError) as e:
            cosim.system_from_mapping(dict(d, **change))
        assert e.value.field == field


def test_ssd_is_valid_ssp_1_0_and_connects_the_loops():
    etree = pytest.importorskip("lxml.etree")
    import fmpy
    from pathlib import Path

    xsd = Path(fmpy.__file__).parent / "ssp" / "schema" / "SystemStructureDescription.xsd"
    schema = etree.XMLSchema(etree.parse(str(xsd)))
    s = _system(2e-4, "load")
    doc = etree.fromstring(cosim.ssd_text(s, "resources/ServoDrive.fmu", "resources/GearTrainTorque.fmu").encode())
    assert schema.validate(doc), schema.error_log
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription"}
    links = {(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
             for c in doc.iterfind(".//ssd:Connection", ns)}
    assert links == {("motor", "M0", "gear", "M0"), ("gear", "phi0", "motor", "phi0"), ("gear", "w0", "motor", "w0"),
                     ("gear", "phi3", "motor", "phiN")}


# ------------------------------------------------------------------ co-simulation
@pytest.mark.parametrize("engine, feedback, m", [("fmpy-iterative", "load", 1), ("fmpy-jacobi", "motor", 2)])
def test_ideal_current_loop_cosim_is_the_exact_sampled_loop(servo_dir, engine, feedback, m):
    """T_i = 0: the drive's torque is constant over each sample, the chain FMU steps exactly: every
    master is the exact sampled loop to rounding, at h = Ts and below."""
    s = _system(0.0, feedback, m)
    r = cosim.run(s, engine, fmu_dir=servo_dir)
    want = exact_loop(s)
    for name in want:
        assert _max_rel(r, want, name) <= _rounding_tol(s), name


def test_iterative_master_converges_with_order_2_below_Ts(servo_dir):
    """T_i > 0: the gear train holds the step mean of the lagged torque (trapezoidal rule), second
    order in h = Ts/m; at h = Ts the error is within what its own convergence estimates."""
    steps = (1, 2, 4)
    errs, runs = [], {}
    for m in steps:
        s = _system(2e-4, "load", m)
        runs[m] = cosim.run(s, "fmpy-iterative", fmu_dir=servo_dir)
        errs.append(_max_rel(runs[m], exact_loop(s), "gear.theta3"))
    order = cosim.observed_order([TS / m for m in steps], errs)
    assert abs(order - 2.0) < 0.5, (order, errs)       # 0.5 separates order 2 from its neighbours
    # Richardson: E(h) = D / (1 - 2^-p) with D = |x(h) - x(h/2)| at the samples; p >= 1 bounds it by 2 D
    t = runs[1].time
    D = np.max(np.abs(runs[1]["gear.theta3"] - runs[2].at(t)["gear.theta3"])) / np.max(
        np.abs(exact_loop(_system(2e-4, "load", 1))["gear.theta3"]))
    assert errs[0] <= 2.0 * D


# ------------------------------------------------------------------ slow: every engine, every master
def _engines():
    out = []
    for e in cosim.ENGINES:
        try:
            cosim.engine_available(e)
        except ParameterError:
            continue
        out.append(e)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("feedback", ["motor", "load"])
def test_every_engine_exact_with_an_ideal_current_loop(servo_dir, feedback):
    for m in (1, 2):
        s = _system(0.0, feedback, m, stop_time=0.06)
        want = exact_loop(s)
        for engine in _engines():
            r = cosim.run(s, engine, fmu_dir=servo_dir)
            for name in want:
                assert _max_rel(r, want, name) <= _rounding_tol(s), (engine, m, name)


@pytest.mark.slow
def test_orders_of_every_master_and_the_ssp_engines_agree_with_jacobi(servo_dir):
    """Jacobi and Gauss-Seidel first order, iterative (mean) second; the SSP engines are Jacobi masters."""
    steps = (1, 2, 4, 8)
    expected = {"fmpy-jacobi": 1.0, "fmpy-gauss-seidel": 1.0, "fmpy-iterative": 2.0}
    for engine, p in expected.items():
        errs = []
        for m in steps:
            s = _system(2e-4, "motor", m, stop_time=0.06)
            errs.append(_max_rel(cosim.run(s, engine, fmu_dir=servo_dir), exact_loop(s), "gear.theta3"))
        assert abs(cosim.observed_order([TS / m for m in steps], errs) - p) < 0.5, (engine, errs)
    s = _system(2e-4, "load", 2, stop_time=0.06)
    jac = cosim.run(s, "fmpy-jacobi", fmu_dir=servo_dir)
    for engine in set(_engines()) - set(expected):
        r = cosim.run(s, engine, fmu_dir=servo_dir)
        for name in ("gear.theta3", "gear.w0", "motor.M0"):
            ref = np.asarray(jac[name])
            assert np.max(np.abs(np.asarray(r[name]) - ref)) <= _rounding_tol(s) * np.max(np.abs(ref)), (engine, name)
