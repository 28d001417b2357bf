"""Co-simulation of the motor FMUs with GearTrainTorque (torsionchain.cosim).

* The monolithic reference (solve_ivp, Radau, rtol 1e-10) is checked against the exact
  solution of the linear DC-servo case: one matrix exponential of the coupled system,
  written out here from the raw parameters.
* Our masters on fmpy converge to it at the expected order (Jacobi and Gauss-Seidel 1,
  the iterative master with step-mean coupling 2).
* The SSP engines (Ecos in process and with proxyfmu processes, libcosim) run the same SSP
  and agree with our Jacobi master (they are Jacobi masters too).
* The physics of the motor-driven run-up: the dynamic error of the actuating element
  settles at the quasi-static value of the fixed-end chain under the acceleration eps0.
* The CLI writes a CSV and a plot; bad scenarios exit 2 naming the field, without a traceback.

Every FMU run is a fresh process (``torsionchain.cosim.run``).
"""
from __future__ import annotations

import importlib.util
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest
import scipy.linalg as sla

from torsionchain import cosim
from torsionchain.cosim import CoupledSystem, paper_gear
from torsionchain.params import ParameterError

from test_motor import build_fmus

DATA = Path(__file__).resolve().parent / "data"
DC_MOTOR = dict(R=0.2, L=2e-3, kt=4.0, Kp=10.0, Ki=200.0, eps0=50.0, tp=0.1, tT=0.2)
STATE_SIGNALS = ("motor.M0", "motor.i", "gear.w0", "gear.q0", "gear.q3", "gear.theta1", "gear.theta2",
                 "gear.theta3", "gear.err3", "gear.T01", "gear.F12", "gear.T23")


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    pytest.importorskip("pythonfmu")
    pytest.importorskip("fmpy")
    return build_fmus(tmp_path_factory.getbasetemp())


def dc_system(**kw):
    base = dict(motor_type="DCServoMotor", motor=dict(DC_MOTOR), gear=paper_gear(), Mc=-20.0,
                stop_time=0.25, step=1e-3)
    base.update(kw)
    return CoupledSystem(**base)


# ============================================================================ exact reference
def exact_linear_dc(system: CoupledSystem) -> dict:
    """Unlimited DC servo + free chain, exactly: X(t+h) = expm(A h) X(t), X = (phi0..3, omega0..3,
    i, z, w_set, slope, 1); the reduction (eqs 4, 6, 8) done here by hand."""
    g, m = system.gear, system.motor
    i12 = g["rb2"] / g["rb1"]
    J = np.array([g["J0"], g["J1"], g["J2"] / i12**2, g["J3"] / i12**2])
    c = np.array([g["c01"], g["c12"] * g["rb1"] ** 2, g["c23"] / i12**2])
    b = np.array([g["b01"], g["b12"] * g["rb1"] ** 2, g["b23"] / i12**2])

    def tri(k):
        K = np.zeros((4, 4))
        for s, ks in enumerate(k):
            K[s, s] += ks
            K[s + 1, s + 1] += ks
            K[s, s + 1] -= ks
            K[s + 1, s] -= ks
        return K

    R, L, kt, Kp, Ki = (m[k] for k in ("R", "L", "kt", "Kp", "Ki"))
    A = np.zeros((13, 13))
    A[0:4, 4:8] = np.eye(4)
    A[4:8, 0:4] = -tri(c) / J[:, None]
    A[4:8, 4:8] = -tri(b) / J[:, None]
    A[4, 8] += kt / J[0]                                    # M0 = kt i on the rotor
    A[7, 12] += system.Mc / i12 / J[3]                       # M3 = Mc / i12 (eq 9)
    A[8, [8, 9, 10, 4]] = [-R / L, Ki / L, Kp / L, -(Kp + kt) / L]
    A[9, [10, 4]] = [1.0, -1.0]
    A[10, 11] = 1.0
    eps0, tp, tT = m["eps0"], m["tp"], m["tT"]
    E = sla.expm(A * system.step)
    X = np.zeros(13)
    X[12] = 1.0
    rows = [X.copy()]
    for tk in system.grid[:-1]:                              # breakpoints are on the grid here
        X[10] = eps0 * tk if tk < tp else (eps0 * tp * (tT - tk) / (tT - tp) if tk < tT else 0.0)
        X[11] = eps0 if tk < tp else (-eps0 * tp / (tT - tp) if tk < tT else 0.0)
        X = E @ X
        rows.append(X.copy())
    Y = np.array(rows)
    return {"gear.w0": Y[:, 4], "gear.err3": (Y[:, 3] - Y[:, 0]) / i12, "gear.theta1": Y[:, 1] - Y[:, 0],
            "motor.M0": kt * Y[:, 8]}


def test_monolithic_reference_matches_the_exact_solution():
    s = dc_system(stop_time=0.3)
    ref = cosim.monolithic(s)
    ex = exact_linear_dc(s)
    for k, v in ex.items():
        assert np.max(np.abs(ref.signals[k] - v)) / np.max(np.abs(v)) < 1e-9, k


# ============================================================================ masters: order
def _check_orders(study, expect):
    for engine, (lo, hi, signals) in expect.items():
        for sig in signals:
            order = study.orders[engine][sig]
            assert lo <= order <= hi, (engine, sig, order, study.table())
            errs = study.errors[engine][sig]
            assert all(a > b for a, b in zip(errs, errs[1:])), (engine, sig, errs)


def test_masters_converge_at_their_order_dc_servo(fmu_dir, tmp_path):
    study = cosim.convergence_study(dc_system(), steps=(1e-3, 5e-4, 2.5e-4, 1.25e-4), fmu_dir=fmu_dir)
    _check_orders(study, {"fmpy-jacobi": (0.9, 1.15, ("gear.w0", "gear.err3", "motor.M0")),
                          "fmpy-gauss-seidel": (0.9, 1.15, ("gear.w0", "gear.err3")),
                          "fmpy-iterative": (1.85, 2.15, ("gear.w0", "gear.err3", "motor.M0"))})
    for sig in study.signals:
        assert study.errors["fmpy-iterative"][sig][-1] < 0.05 * study.errors["fmpy-jacobi"][sig][-1]
    it = study.results[("fmpy-iterative", 1.25e-4)].info
    assert it["unconverged_steps"] == 0 and it["mean_iterations"] < 5
    cosim.plot_convergence(study, tmp_path / "conv.png")
    assert (tmp_path / "conv.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_masters_converge_at_their_order_induction_motor(fmu_dir):
    s = CoupledSystem("InductionMotor", {}, paper_gear(), Mc=-20.0, stop_time=0.2, step=1e-3)
    study = cosim.convergence_study(s, steps=(1e-3, 5e-4, 2.5e-4), engines=("fmpy-jacobi", "fmpy-iterative"),
                                    fmu_dir=fmu_dir, signals=("gear.w0", "gear.err3"))
    _check_orders(study, {"fmpy-jacobi": (0.9, 1.15, ("gear.w0", "gear.err3")),
                          "fmpy-iterative": (1.85, 2.15, ("gear.w0", "gear.err3"))})


# ============================================================================ run-up physics
def test_dynamic_error_of_a_motor_driven_run_up(fmu_dir, tmp_path):
    """Paper's run-up (eps0 = 10, tp = 3 s) followed by the PI-controlled motor, drag Mc: once the
    transients have died out, err3 = theta3/i12 with theta the fixed-end chain's deflection under
    the forcing -J eps0 + M3 (eq 14, springs in series)."""
    motor = dict(DC_MOTOR, eps0=10.0, tp=3.0, tT=6.0, U_max=200.0)
    s = dc_system(motor=motor, stop_time=3.0, step=2e-3)
    r = cosim.run(s, "fmpy-gauss-seidel", fmu_dir)
    g = s.gear
    i12 = g["rb2"] / g["rb1"]
    J = np.array([g["J0"], g["J1"], g["J2"] / i12**2, g["J3"] / i12**2])
    c = np.array([g["c01"], g["c12"] * g["rb1"] ** 2, g["c23"] / i12**2])
    link_force = [-(J[k:].sum()) * 10.0 + s.Mc / i12 for k in (1, 2, 3)]   # through link k
    err3 = sum(f / ck for f, ck in zip(link_force, c)) / i12
    k = np.searchsorted(r.time, 2.5)
    assert r.signals["gear.err3"][k] == pytest.approx(err3, rel=2e-3)
    assert abs(err3) > 3e-5                                                 # about -31 urad
    lag = r.signals["motor.w_set"][k] - r.signals["gear.w0"][k]
    assert 0 < lag < 0.5                                                    # the PI tracks the ramp
    cosim.plot_run(r, tmp_path / "runup.png")
    assert (tmp_path / "runup.png").stat().st_size > 10_000


# ============================================================================ SSP and engines
def test_ssp_archive(fmu_dir, tmp_path):
    s = dc_system()
    for proxy in (False, True):
        p = cosim.write_ssp(tmp_path / f"s{proxy}.ssp", s, fmu_dir, proxy=proxy)
        with zipfile.ZipFile(p) as z:
            names = set(z.namelist())
            root = ET.fromstring(z.read("SystemStructure.ssd"))
        assert names == {"SystemStructure.ssd", "resources/DCServoMotor.fmu", "resources/GearTrainTorque.fmu"}
        ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
              "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
        comps = {c.get("name"): c for c in root.iterfind(".//ssd:Component", ns)}
        prefix = "proxyfmu://localhost?file=" if proxy else ""
        assert comps["motor"].get("source") == prefix + "resources/DCServoMotor.fmu"
        assert comps["gear"].get("source") == prefix + "resources/GearTrainTorque.fmu"
        conns = {(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
                 for c in root.iterfind(".//ssd:Connection", ns)}
        assert conns == {("motor", "M0", "gear", "M0"), ("gear", "w0", "motor", "w0")}
        params = {(c.get("name"), p.get("name")): p[0] for c in comps.values()
                  for p in c.iterfind(".//ssv:Parameter", ns)}
        assert float(params[("motor", "R")].get("value")) == 0.2 and params[("motor", "R")].get("unit") == "Ohm"
        assert params[("motor", "profile")].tag.endswith("Integer")
        assert float(params[("gear", "c12")].get("value")) == s.gear["c12"]
        assert float(params[("gear", "Mc")].get("value")) == -20.0


def _engine_or_skip(engine):
    need = {"ecos": "ecospy", "ecos-proxy": "ecospy", "libcosim": "libcosimpy"}[engine]
    if importlib.util.find_spec(need) is None:
        pytest.skip(f"{engine}: the Python package {need} is not installed (pip install '.[cosim]')")
    if need == "ecospy" and cosim.tbb_library() is None:
        pytest.skip("ecospy needs libtbb.so.12 from the PyPI package tbb, which is not installed")


@pytest.fixture(scope="module")
def jacobi_run(fmu_dir):
    return cosim.run(dc_system(motor=dict(DC_MOTOR, U_max=20.0), stop_time=0.1), "fmpy-jacobi", fmu_dir)


@pytest.mark.parametrize("engine", ["ecos", "ecos-proxy", "libcosim"])
def test_ssp_engines_agree_with_our_jacobi_master(fmu_dir, jacobi_run, engine):
    _engine_or_skip(engine)
    r = cosim.run(jacobi_run.system, engine, fmu_dir)
    assert np.allclose(r.time, jacobi_run.time, rtol=0, atol=1e-12)
    for sig in STATE_SIGNALS:
        a, b = r.signals[sig], jacobi_run.signals[sig]
        assert np.max(np.abs(a - b)) <= 1e-10 * np.max(np.abs(b)), (engine, sig)
    if engine.startswith("ecos"):
        # Ecos reads outputs after its connection transfer, as our masters report them
        for sig in ("motor.u", "motor.e"):
            assert np.max(np.abs(r.signals[sig] - jacobi_run.signals[sig])) <= 1e-9, sig
    assert np.max(np.abs(jacobi_run.signals["motor.u"])) == pytest.approx(20.0)   # the limit acts


def test_libcosim_refuses_steps_that_are_not_whole_nanoseconds(fmu_dir):
    s = dc_system(step=1e-3 / 3, stop_time=1e-3)
    with pytest.raises(ParameterError, match="nanoseconds"):
        cosim.run(s, "libcosim", fmu_dir)


# ============================================================================ system validation
@pytest.mark.parametrize("kw, field", [
    (dict(motor_type="Diesel"), "motor.type"), (dict(motor={"R": 0.0}), "motor.R"),
    (dict(motor={"Rx": 1.0}), "motor.Rx"), (dict(motor={"profile": "input"}), "motor.profile"),
    (dict(gear=dict(paper_gear(), c12=-1.0)), "gear_train.c12"), (dict(Mc=float("nan")), "run.Mc"),
    (dict(step=0.0), "run.step"), (dict(step=0.3), "run.step"), (dict(stop_time=float("inf")), "run.stop_time"),
    (dict(coupling="cubic"), "run.coupling"),
])
def test_coupled_system_is_validated(kw, field):
    with pytest.raises(ParameterError) as e:
        dc_system(**kw)
    assert e.value.field == field


def test_scenario_files():
    s, engine = cosim.load_system(DATA / "cosim_induction.toml")
    assert s.motor_type == "InductionMotor" and engine == "fmpy-iterative" and s.n_steps == 3000
    assert s.gear["b12"] == pytest.approx(1e-4 * s.gear["c12"])
    s, engine = cosim.load_system(DATA / "cosim_dc.toml")
    assert s.motor["profile"] == 0 and s.motor["U_max"] == 200.0 and engine is None


# ============================================================================ CLI
def _cli_cmd():
    """``torsionchain cosim`` (run as a module, so the test's interpreter is used)."""
    return [sys.executable, "-m", "torsionchain.cli", "cosim"]


def test_cli_cosim_writes_csv_and_plot(fmu_dir, tmp_path):
    out, png = tmp_path / "r.csv", tmp_path / "r.png"
    proc = subprocess.run(_cli_cmd() + [str(DATA / "cosim_dc.toml"), "--fmu-dir", str(fmu_dir), "--out", str(out),
                                        "--plot", str(png)], capture_output=True, text=True, timeout=300,
                          cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = out.read_text().splitlines()
    assert lines[0].split(",")[:2] == ["time", "motor.M0"] and "gear.err3" in lines[0]
    assert len(lines) == 1 + 51
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert "fmpy-jacobi" in proc.stdout and not list(tmp_path.glob(".r.*"))


@pytest.mark.parametrize("name, text", [
    ("cosim_bad_motor_type", "motor.type = 'SteamEngine'"), ("cosim_bad_R", "motor.R = -0.5"),
    ("cosim_bad_s_k", "motor.s_k = 1.5"), ("cosim_bad_step", "run.step = 0.003"),
    ("cosim_bad_stop_time", "run.stop_time = -1.0"), ("cosim_bad_preset", "gear_train.preset = 'paper-reduced-typo'"),
    ("cosim_bad_gear_J2", "gear_train.J2 = 0.0"), ("cosim_bad_drag", "run.Mc = 'heavy'"),
    ("cosim_bad_unknown_key", "motor.Rr = 0.2"), ("cosim_bad_profile", "motor.profile = 'sine'"),
])
def test_bad_scenarios_name_the_field(name, text):
    with pytest.raises(ParameterError) as e:
        cosim.load_system(DATA / f"{name}.toml")
    assert text in str(e.value)


@pytest.mark.parametrize("name, text", [("cosim_bad_R", "motor.R = -0.5: must be > 0"),
                                        ("cosim_bad_step", "run.step = 0.003: must divide stop_time")])
def test_cli_bad_scenario_exits_2_without_traceback(tmp_path, name, text):
    proc = subprocess.run(_cli_cmd() + [str(DATA / f"{name}.toml"), "--out", str(tmp_path / "x.csv")],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert text in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "x.csv").exists() and not (tmp_path / "build").exists()
