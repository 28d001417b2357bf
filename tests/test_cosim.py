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
* The SSD is valid against the SSP 1.0 schema shipped with fmpy (lxml) and carries the
  OMSimulator and OSP annotations; the archive for other tools holds the SSD, the FMUs as
  built and the parameter values, and libcosim runs it with no step given (the step comes
  from the SSD's annotation).
* The CLI writes a CSV and a plot; bad scenarios exit 2 naming the field, without a traceback;
  absurd grids (1e-300 s steps) are refused; a TMPDIR with an accent and a ``%`` runs; the FMUs
  are read once before the child starts (a missing one is a one-line error naming it, one
  deleted during the run does no harm).

Every FMU run is a fresh process (``torsionchain.cosim.run``); the FMUs come from the session's
``fmu_dir`` fixture (tests/conftest.py), built once.  A run is a
:class:`~torsionchain.timeresp.TimeResponse` labelled ``motor.*``/``gear.*``.
"""
from __future__ import annotations

import importlib.util
import io
import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest
import scipy.linalg as sla

from conftest import free_matrices
from torsionchain import cosim
from torsionchain.chain import Chain
from torsionchain.cosim import CosimError, CoupledSystem, paper_gear
from torsionchain.cosim.monolithic import relative_coordinates
from torsionchain.params import GearTrain, ParameterError
from torsionchain.timeresp import TimeResponse

DATA = Path(__file__).resolve().parent / "data"
DC_MOTOR = dict(R=0.2, L=2e-3, kt=4.0, Kp=10.0, Ki=200.0, eps0=50.0, tp=0.1, tT=0.2)
STATE_SIGNALS = ("motor.M0", "motor.i", "gear.w0", "gear.q0", "gear.q3", "gear.theta1", "gear.theta2",
                 "gear.theta3", "gear.err3", "gear.T01", "gear.F12", "gear.T23")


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
        assert np.max(np.abs(ref[k] - v)) / np.max(np.abs(v)) < 1e-9, k
    assert ref.output_labels == tuple(s.signals()) and ref.info["engine"] == "monolithic-Radau"
    assert CoupledSystem(**json.loads(json.dumps(ref.info["system"]))) == s


def test_relative_coordinates_match_the_free_chain_in_absolute_coordinates():
    """y = (phi0, theta): the accelerations from the absolute form phi'' = M^-1 (F u - B phi' - K phi)
    of eq 11 (matrices written out in conftest), at a random state, with theta = phi - phi0."""
    ch = Chain.from_train(GearTrain.four_mass(**paper_gear()))
    Ay, Av, Fy = relative_coordinates(ch.free())
    M, B, K = free_matrices(ch.J, ch.c, ch.b)
    rng = np.random.default_rng(3)
    phi, dphi, u = rng.normal(size=4) * [50.0, 1e-5, 1e-5, 1e-5], rng.normal(size=4), rng.normal(size=2) * 100
    phi[1:] += phi[0]                                    # a large rotor angle, small deformations
    dphi[1:] += dphi[0]
    F = np.zeros((4, 2))
    F[0, 0] = F[3, 1] = 1.0
    acc = np.linalg.solve(M, F @ u - B @ dphi - K @ phi)
    y = np.concatenate([[phi[0]], phi[1:] - phi[0]])
    v = np.concatenate([[dphi[0]], dphi[1:] - dphi[0]])
    got = Ay @ y + Av @ v + Fy @ u
    want = np.concatenate([[acc[0]], acc[1:] - acc[0]])
    assert np.allclose(got, want, rtol=1e-6, atol=1e-9 * np.max(np.abs(want)))
    assert np.all(Ay[:, 0] == 0.0) and np.all(Av[:, 0] == 0.0)     # the rotor angle never enters


def test_relative_error_and_observed_order_by_hand():
    t = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    ref = TimeResponse(t[::2], np.array([1.0, -4.0, 2.0]), ["x"])
    res = TimeResponse(t, np.array([1.0, 9.0, -3.0, 9.0, 2.5]), ["x"])
    assert cosim.relative_error(res, ref, "x") == pytest.approx(0.25)     # |-3 - -4| / 4
    with pytest.raises(ValueError):
        cosim.relative_error(ref, res, "x")                               # 0.5 is not on ref's grid
    h = np.array([1e-3, 5e-4, 2.5e-4])
    assert cosim.observed_order(h, 3.0 * h**2) == pytest.approx(2.0)


# ============================================================================ masters: order
def _check_orders(study, expect):
    for engine, (lo, hi, signals) in expect.items():
        for sig in signals:
            order = study.orders[engine][sig]
            assert lo <= order <= hi, (engine, sig, order, study.table())
            errs = study.errors[engine][sig]
            assert all(a > b for a, b in zip(errs, errs[1:])), (engine, sig, errs)


def test_masters_converge_at_their_order_dc_servo(fmu_dir, tmp_path):
    done = []
    steps = (1e-3, 5e-4, 2.5e-4, 1.25e-4)
    study = cosim.convergence_study(dc_system(), steps=steps, fmu_dir=fmu_dir,
                                    progress=lambda engine, step: done.append((engine, step)))
    assert sorted(done) == sorted((e, h) for e in study.engines for h in steps)   # one call per run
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
    assert isinstance(r, TimeResponse) and r.info["engine"] == "fmpy-gauss-seidel" and r.info["wall_s"] > 0
    g = s.gear
    i12 = g["rb2"] / g["rb1"]
    J = np.array([g["J0"], g["J1"], g["J2"] / i12**2, g["J3"] / i12**2])
    c = np.array([g["c01"], g["c12"] * g["rb1"] ** 2, g["c23"] / i12**2])
    link_force = [-(J[k:].sum()) * 10.0 + s.Mc / i12 for k in (1, 2, 3)]   # through link k
    err3 = sum(f / ck for f, ck in zip(link_force, c)) / i12
    k = np.searchsorted(r.time, 2.5)
    assert r["gear.err3"][k] == pytest.approx(err3, rel=2e-3)
    assert abs(err3) > 3e-5                                                 # about -31 urad
    lag = r["motor.w_set"][k] - r["gear.w0"][k]
    assert 0 < lag < 0.5                                                    # the PI tracks the ramp
    cosim.plot_run(r, tmp_path / "runup.png")
    assert (tmp_path / "runup.png").stat().st_size > 10_000


def test_run_up_with_backlash_and_friction_settles_at_the_shifted_closed_form(fmu_dir):
    """Backlash and friction in a co-simulation: the same run-up with a mesh gap b and Coulomb friction Mf on the
    actuating element.  The run starts at rest in the gap (F12 = 0 exactly until the teeth meet);
    once the transients have died out the mesh sits on its drive flank, so err3 is the linear
    closed form with the drag Mc - Mf, shifted by the half gap: -(b/2)/rb1 on the motor axis."""
    gap, Mf = 1e-4, 2.0
    motor = dict(DC_MOTOR, eps0=10.0, tp=3.0, tT=6.0, U_max=200.0)
    s = dc_system(motor=motor, stop_time=3.0, step=2e-3, links=dict(backlash=gap, Mf=Mf, Mst=2 * Mf))
    assert s.gear_fmu_values()["backlash"] == gap and not s.is_linear
    r = cosim.run(s, "fmpy-gauss-seidel", fmu_dir)
    g = s.gear
    i12 = g["rb2"] / g["rb1"]
    J = np.array([g["J0"], g["J1"], g["J2"] / i12**2, g["J3"] / i12**2])
    c = np.array([g["c01"], g["c12"] * g["rb1"] ** 2, g["c23"] / i12**2])
    link_force = [-(J[k:].sum()) * 10.0 + (s.Mc - Mf) / i12 for k in (1, 2, 3)]
    err3 = (sum(f / ck for f, ck in zip(link_force, c)) - 0.5 * gap / g["rb1"]) / i12
    k = np.searchsorted(r.time, 2.5)
    assert r["gear.err3"][k] == pytest.approx(err3, rel=2e-3)
    first_contact = int(np.flatnonzero(r["gear.F12"] != 0.0)[0])
    assert first_contact > 1 and np.all(r["gear.F12"][:first_contact] == 0.0)
    with pytest.raises(ParameterError, match="friction.on"):
        cosim.system_from_mapping({"motor": {"type": "DCServoMotor"}, "gear_train": {"preset": "paper-physical"},
                                   "run": {"stop_time": 0.1, "step": 1e-3}, "friction": {"Mf": 1.0, "Mst": 1.0,
                                                                                         "on": "rotor"}})
    with pytest.raises(ParameterError, match="Mst"):
        dc_system(links=dict(Mf=2.0, Mst=1.0))
    with pytest.raises(CosimError, match="linear chain only"):
        cosim.monolithic(s)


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


SSP_NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
          "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
          "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
          "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations"}


def _ssd_schema():
    """The SSP 1.0 SystemStructureDescription schema that fmpy ships, read by lxml."""
    etree = pytest.importorskip("lxml.etree")
    fmpy = pytest.importorskip("fmpy")
    xsd = Path(fmpy.__file__).parent / "ssp" / "schema" / "SystemStructureDescription.xsd"
    return etree, etree.XMLSchema(etree.parse(str(xsd)))


@pytest.mark.parametrize("motor_type", ["DCServoMotor", "InductionMotor"])
def test_ssd_is_valid_ssp_1_0_with_the_tools_annotations(motor_type):
    etree, schema = _ssd_schema()
    motor = dict(DC_MOTOR) if motor_type == "DCServoMotor" else {}
    s = CoupledSystem(motor_type, motor, paper_gear(), Mc=-20.0, stop_time=0.25, step=2.5e-4)
    text = cosim.ssd_text(s, f"resources/{motor_type}.fmu", "resources/GearTrainTorque.fmu")
    doc = etree.fromstring(text.encode())
    assert schema.validate(doc), schema.error_log
    broken = etree.fromstring(text.encode())               # the schema does check: a negative control
    del broken.attrib["version"]
    assert not schema.validate(broken)
    # OMSimulator: a fixed-step master with the step on the system; libcosim: the OSP algorithm
    fsm = doc.find("ssd:System/ssd:Annotations/ssc:Annotation[@type='org.openmodelica']/oms:Annotations/"
                   "oms:SimulationInformation/oms:FixedStepMaster", SSP_NS)
    assert fsm is not None and float(fsm.get("stepSize")) == 2.5e-4
    exp = doc.find("ssd:DefaultExperiment", SSP_NS)
    assert float(exp.get("startTime")) == 0.0 and float(exp.get("stopTime")) == 0.25
    assert exp.find("ssd:Annotations/ssc:Annotation[@type='org.openmodelica']/oms:Annotations/"
                    "oms:SimulationInformation", SSP_NS) is not None
    osp = exp.find("ssd:Annotations/ssc:Annotation[@type='com.opensimulationplatform']/osp:Algorithm/"
                   "osp:FixedStepAlgorithm", SSP_NS)
    assert float(osp.get("baseStepSize")) == 2.5e-4
    # every unit a connector or parameter names is defined (SSP 1.0 requires it)
    defined = {u.get("name"): u.find("ssc:BaseUnit", SSP_NS).attrib for u in doc.iterfind("ssd:Units/ssc:Unit", SSP_NS)}
    used = {e.get("unit") for e in doc.iter() if e.get("unit")}
    assert used and used <= set(defined)
    for pset in doc.iterfind(".//ssv:ParameterSet", SSP_NS):
        own = {u.get("name") for u in pset.iterfind("ssv:Units/ssc:Unit", SSP_NS)}
        assert {e.get("unit") for e in pset.iter() if e.get("unit")} <= own
    # dimensions by hand: N.m = kg m2 s-2, rad/s = rad s-1
    assert defined["N.m"] == {"kg": "1", "m": "2", "s": "-2"} and defined["rad/s"] == {"rad": "1", "s": "-1"}


def test_ssp_archive_for_other_tools(fmu_dir, tmp_path):
    """The archive ``cosim --write-ssp DIR`` writes: SSD + the FMUs as built + the values; libcosim
    runs it with no step given (so from the SSD's annotation) to the same states as our Jacobi master."""
    etree, schema = _ssd_schema()
    s = dc_system(motor=dict(DC_MOTOR, U_max=20.0), stop_time=0.1)
    p = cosim.write_ssp_archive(tmp_path / "out" / "ssp", s, fmu_dir)
    assert p == tmp_path / "out" / "ssp" / "MotorGearTrain_DCServoMotor.ssp"
    assert cosim.write_ssp_archive(tmp_path / "x.ssp", s, fmu_dir) == tmp_path / "x.ssp"
    with zipfile.ZipFile(p) as z:
        assert set(z.namelist()) == {"SystemStructure.ssd", "resources/DCServoMotor.fmu",
                                     "resources/GearTrainTorque.fmu"}
        for name in ("DCServoMotor", "GearTrainTorque"):
            assert z.read(f"resources/{name}.fmu") == (fmu_dir / f"{name}.fmu").read_bytes()
        doc = etree.fromstring(z.read("SystemStructure.ssd"))
    assert schema.validate(doc), schema.error_log
    values = {(c.get("name"), q.get("name")): q[0].get("value") for c in doc.iterfind(".//ssd:Component", SSP_NS)
              for q in c.iterfind(".//ssv:Parameter", SSP_NS)}
    assert float(values[("motor", "U_max")]) == 20.0 and float(values[("motor", "Ki")]) == 200.0
    assert float(values[("gear", "c01")]) == s.gear["c01"] and float(values[("gear", "Mc")]) == -20.0
    assert {c.get("source") for c in doc.iterfind(".//ssd:Component", SSP_NS)} == {
        "resources/DCServoMotor.fmu", "resources/GearTrainTorque.fmu"}
    if importlib.util.find_spec("libcosimpy") is None:
        pytest.skip("libcosimpy is not installed (pip install '.[cosim]')")
    from torsionchain.hosts.isolated import PACKAGE_PARENT, run_isolated

    (tmp_path / "t").mkdir()
    (tmp_path / "t" / "ssp_target.py").write_text(LIBCOSIM_ARCHIVE)
    r = run_isolated("ssp_target:run", {"ssp": str(p), "stop_ns": 100_000_000}, timeout=300,
                     env={"PYTHONPATH": os.pathsep.join([PACKAGE_PARENT, str(tmp_path / "t")])})
    assert r["first_step_ns"] == 1_000_000                   # 1 ms, from the annotation
    ref = cosim.run(s, "fmpy-jacobi", fmu_dir)
    for sig in ("gear.w0", "gear.err3", "motor.M0", "motor.i"):
        assert r[sig] == pytest.approx(ref[sig][-1], rel=1e-10, abs=1e-12 * np.max(np.abs(ref[sig]))), sig


LIBCOSIM_ARCHIVE = """
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimObserver import CosimObserver

def run(spec, workdir):
    ex = CosimExecution.from_ssp_file(spec["ssp"])           # no step: the SSD's annotation gives it
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    ex.step()
    first = ex.status().current_time
    assert ex.simulate_until(target_time=spec["stop_ns"])
    out = {"first_step_ns": first}
    for inst, names in (("motor", ("M0", "i")), ("gear", ("w0", "err3"))):
        idx = ex.slave_index_from_instance_name(inst)
        vr = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}
        for n, v in zip(names, obs.last_real_values(idx, [vr[n] for n in names])):
            out[f"{inst}.{n}"] = v
    return out
"""


def _engine_or_skip(engine):
    need = {"ecos": "ecospy", "ecos-proxy": "ecospy", "libcosim": "libcosimpy"}.get(engine, "fmpy")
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
    r = cosim.run(CoupledSystem(**jacobi_run.info["system"]), engine, fmu_dir)
    assert r.info["engine"] == engine and r.output_labels == jacobi_run.output_labels
    assert np.allclose(r.time, jacobi_run.time, rtol=0, atol=1e-12)
    for sig in STATE_SIGNALS:
        a, b = r[sig], jacobi_run[sig]
        assert np.max(np.abs(a - b)) <= 1e-10 * np.max(np.abs(b)), (engine, sig)
    if engine.startswith("ecos"):
        # Ecos reads outputs after its connection transfer, as our masters report them
        for sig in ("motor.u", "motor.e"):
            assert np.max(np.abs(r[sig] - jacobi_run[sig])) <= 1e-9, sig
    assert np.max(np.abs(jacobi_run["motor.u"])) == pytest.approx(20.0)   # the limit acts


def test_run_result_and_csv(jacobi_run, tmp_path):
    s = CoupledSystem(**jacobi_run.info["system"])
    assert s.motor["U_max"] == 20.0 and s.stop_time == 0.1
    assert jacobi_run.output_labels == tuple(s.signals()) and len(jacobi_run) == s.n_steps + 1
    assert np.array_equal(jacobi_run.time, s.grid)
    json.dumps(jacobi_run.info)                                             # the info stays JSON-able
    path = cosim.write_csv(tmp_path / "r.csv", jacobi_run)
    head = path.read_text().splitlines()[0].split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    assert head == ["time", *s.signals()]
    assert np.array_equal(data[:, 0], jacobi_run.time)                      # 17 digits: exact round trip
    assert np.array_equal(data[:, head.index("gear.err3")], jacobi_run["gear.err3"])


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
    assert s.gear["b12"] == pytest.approx(9e4)         # damping_lambda 1e-4 s * c12 = 9e8 N/m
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


# ============================================================================ robustness (hostile paths, signals, absurd steps)
@pytest.mark.parametrize("kw, text", [
    (dict(step=1e-300), "steps over stop_time"),                  # 2.5e297 steps
    (dict(stop_time=1e3, step=1e-6), "at most 1e+08 steps"),      # 1e9 steps
    (dict(step=5e-324, stop_time=1.0), "steps over stop_time"),   # T/h overflows to inf
    (dict(step=float("nan")), "must be finite"), (dict(step=float("inf")), "must be finite"),
    (dict(step=-1e-3), "must be > 0"), (dict(step=1e-3 * (1 + 1e-6)), "must divide stop_time"),
])
def test_absurd_grids_are_refused(kw, text):
    with pytest.raises(ParameterError) as e:
        dc_system(**kw)
    assert e.value.field == "run.step" and text in str(e.value) and "\n" not in str(e.value)


def test_a_scenario_with_an_absurd_step_is_refused_quickly():
    d = {"motor": {"type": "DCServoMotor"}, "gear_train": {"preset": "paper-physical"},
         "run": {"stop_time": 0.5, "step": 1e-300}}
    with pytest.raises(ParameterError, match=r"run.step = 1e-300: gives 5e\+299 steps"):
        cosim.system_from_mapping(d)
    s = dc_system(stop_time=1.0, step=1e-8)                        # 1e8 steps: the limit itself is allowed
    assert s.n_steps == cosim.MAX_STEPS


def test_cosim_runs_with_a_tmpdir_with_an_accent_and_a_percent(fmu_dir, tmp_path):
    """pythonfmu crashes on resource paths with non-ASCII, % or #: the runs
    keep their FMUs in folders of isolated.safe_tempdir whatever TMPDIR is."""
    odd = tmp_path / "tmp é%20#x"
    odd.mkdir()
    env = dict(os.environ, TMPDIR=str(odd))
    engines = ["fmpy-jacobi"] + (["libcosim"] if importlib.util.find_spec("libcosimpy") else [])
    for engine in engines:
        out = tmp_path / f"{engine}.csv"
        proc = subprocess.run(_cli_cmd() + [str(DATA / "cosim_dc.toml"), "--fmu-dir", str(fmu_dir), "--engine",
                                            engine, "--out", str(out), "--plot", str(tmp_path / f"{engine}.png")],
                              capture_output=True, text=True, timeout=300, cwd=tmp_path, env=env)
        assert proc.returncode == 0, (engine, proc.stdout + proc.stderr)
        assert len(out.read_text().splitlines()) == 1 + 51
    assert not list(odd.iterdir())                                 # nothing was kept there


def test_a_missing_or_broken_fmu_is_one_line_naming_it(fmu_dir, tmp_path):
    d = tmp_path / "fmus"
    d.mkdir()
    shutil.copy(fmu_dir / "GearTrainTorque.fmu", d)
    s = dc_system(stop_time=0.01)
    with pytest.raises(ParameterError) as e:
        cosim.run(s, "fmpy-jacobi", d, build=False)
    assert e.value.field == "fmu_dir" and e.value.value == str(d / "DCServoMotor.fmu")
    assert "FMU not found" in str(e.value) and "\n" not in str(e.value)
    (d / "DCServoMotor.fmu").write_bytes(b"not a zip")
    with pytest.raises(ParameterError, match="not an FMU"):
        cosim.run(s, "libcosim", d, build=False)
    with pytest.raises(ParameterError, match="DCServoMotor.fmu"):
        cosim.write_ssp_archive(tmp_path / "o", s, d)


@pytest.mark.parametrize("engine", ["fmpy-jacobi", "libcosim"])
def test_an_fmu_deleted_during_the_run_does_no_harm(fmu_dir, tmp_path, monkeypatch, engine):
    """The FMUs are read once before the child starts; the child runs on its own copies."""
    if engine == "libcosim":
        _engine_or_skip(engine)
    from torsionchain.hosts import isolated

    d = tmp_path / "fmus"
    shutil.copytree(fmu_dir, d)
    real = isolated.run_isolated

    def delete_then_run(*a, **kw):                 # the FMUs vanish as the child starts
        for f in d.glob("*.fmu"):
            f.unlink()
        return real(*a, **kw)

    monkeypatch.setattr(isolated, "run_isolated", delete_then_run)
    s = dc_system(stop_time=0.02)
    r = cosim.run(s, engine, d, build=False)
    assert not list(d.glob("*.fmu")) and len(r) == s.n_steps + 1
    ref = cosim.run(s, engine, fmu_dir, build=False)
    assert np.array_equal(r["gear.w0"], ref["gear.w0"])


def test_cli_write_ssp_writes_the_archive_and_does_not_run(fmu_dir, tmp_path, capsys):
    """``cosim --write-ssp DIR``: the .ssp archive (SSD and both FMUs, byte-equal to the built ones),
    no result CSV or plot, exit 0."""
    import zipfile

    from torsionchain.cli import main

    out = tmp_path / "ssp"
    rc = main(["cosim", str(DATA / "cosim_dc.toml"), "--fmu-dir", str(fmu_dir), "--write-ssp", str(out),
               "--out", str(tmp_path / "x.csv"), "--plot", str(tmp_path / "x.png")])
    assert rc == 0
    archives = list(out.glob("*.ssp"))
    assert len(archives) == 1 and str(archives[0]) in capsys.readouterr().out
    with zipfile.ZipFile(archives[0]) as z:
        names = set(z.namelist())
        assert "SystemStructure.ssd" in names
        fmus = {n for n in names if n.endswith(".fmu")}
        assert {Path(n).name for n in fmus} == {"DCServoMotor.fmu", "GearTrainTorque.fmu"}
        for n in fmus:
            assert z.read(n) == (fmu_dir / Path(n).name).read_bytes()
    assert not (tmp_path / "x.csv").exists() and not (tmp_path / "x.png").exists()


def test_cli_native_write_ssp_packs_the_native_fmus(fmu_dir, native_fmu_dir, tmp_path, capsys):
    """``cosim --native --write-ssp``: the archive carries the C FMUs of ``<fmu-dir>/native`` (no
    Python needed where it runs), byte-equal to them, and finds them fresh (no rebuild)."""
    import shutil
    import zipfile

    from torsionchain.cli import main

    d = tmp_path / "fmus"
    shutil.copytree(native_fmu_dir, d / "native")
    before = {p.name: p.stat().st_mtime_ns for p in (d / "native").glob("*.fmu")}
    rc = main(["cosim", str(DATA / "cosim_dc.toml"), "--fmu-dir", str(d), "--native", "--write-ssp", str(tmp_path / "o")])
    assert rc == 0
    (archive,) = list((tmp_path / "o").glob("*.ssp"))
    with zipfile.ZipFile(archive) as z:
        fmus = {Path(n).name: z.read(n) for n in z.namelist() if n.endswith(".fmu")}
    assert set(fmus) == {"DCServoMotor.fmu", "GearTrainTorque.fmu"}
    for name, data in fmus.items():
        assert data == (d / "native" / name).read_bytes()
        with zipfile.ZipFile(io.BytesIO(data)) as inner:
            assert not [n for n in inner.namelist() if n.endswith(".py")]     # not a pythonfmu FMU
    assert {p.name: p.stat().st_mtime_ns for p in (d / "native").glob("*.fmu")} == before
    assert not list(d.glob("*.fmu"))                                        # no pythonfmu build either


@pytest.mark.parametrize("engine", ["fmpy-jacobi", "fmpy-iterative", "libcosim", "ecos-proxy"])
def test_native_fmus_give_the_pythonfmu_results(fmu_dir, jacobi_run, engine):
    """``run(..., native=True)``: the C FMUs (same names and value references) in every master and
    engine, the Ecos proxy without any Python environment, agree with the pythonfmu run."""
    _engine_or_skip(engine)
    system = CoupledSystem(**jacobi_run.info["system"])
    ref = jacobi_run if engine == "fmpy-jacobi" else cosim.run(system, engine, fmu_dir)
    r = cosim.run(system, engine, fmu_dir, native=True)
    assert r.info["native"] is True and r.output_labels == ref.output_labels
    np.testing.assert_array_equal(r.time, ref.time)
    for name in r.output_labels:
        scale = float(np.max(np.abs(ref[name]))) or 1.0
        assert float(np.max(np.abs(r[name] - ref[name]))) <= 1e-9 * scale, (engine, name)
