"""Motor models (torsionchain.motor) and the motor FMUs DCServoMotor / InductionMotor.

The expected values come from the motor ODEs written out again here and solved by
``scipy.integrate.solve_ivp`` (w0 held over each communication step), from the Kloss
formula as printed, and from the FMU models stepped in this process (the FMUs must
reproduce them bit for bit).  Every FMU run happens in a fresh subprocess (the runner
below) that ends with ``os._exit``.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from torsionchain.motor import (DCServoMotor, DCServoParams, InductionMotor, InductionParams,
                                ReferenceProfile, kloss_torque)
from torsionchain.params import ParameterError
from torsionchain.profiles import trapezoid
from references import solve_ivp  # checked: fails with the solver's message

DC = dict(R=0.2, L=2e-3, kt=4.0, Kp=10.0, Ki=200.0)
REPO = Path(__file__).resolve().parents[1]


# ============================================================================ FMUs
# ``fmu_dir`` (every FMU of the package, built once per session): tests/conftest.py


RUNNER = r'''
import json, os, sys
import numpy as np
from torsionchain.cosim.masters import Slave as _Slave
from fmpy.fmi1 import FMICallException

def call(slave, fn, *a):
    try:
        return 0, getattr(slave.fmu, fn)(*a)
    except FMICallException as e:
        return int(e.status), None

def init(slave, reals, ints):
    slave.fmu.setupExperiment(startTime=0.0)
    st = 0
    try:
        slave.set(reals, ints)
    except FMICallException as e:
        st = int(e.status)
    st = st or call(slave, "enterInitializationMode")[0]
    return st or call(slave, "exitInitializationMode")[0]

def simulate(slave, job, k0, k1, out):
    names = job["outputs"]
    vrs = [slave.vr[n] for n in names]
    for k in range(k0, k1):
        slave.set({"w0": job["w0"][k]})
        slave.fmu.doStep(job["t"][k], job["t"][k + 1] - job["t"][k])
        out.append(slave.fmu.getReal(vrs))
    return out

job = json.load(open(sys.argv[1]))
res = {}
if job["kind"] in ("simulate", "state"):
    s = _Slave(job["fmu"], "m", os.path.dirname(sys.argv[1]))
    assert init(s, job["reals"], job["ints"]) == 0, s.messages
    n = len(job["t"]) - 1
    if job["kind"] == "simulate":
        res["out"] = simulate(s, job, 0, n, [])
    else:
        k = job["split"]
        simulate(s, job, 0, k, [])
        state = s.fmu.getFMUstate()
        data = s.fmu.serializeFMUstate(state)
        res["A"] = simulate(s, job, k, n, [])
        s.fmu.setFMUstate(state)
        res["B"] = simulate(s, job, k, n, [])
        s.fmu.setFMUstate(s.fmu.deSerializeFMUstate(data))
        res["C"] = simulate(s, job, k, n, [])
        res["nbytes"] = len(data)
else:
    res["cases"] = []
    for case in job["cases"]:
        s = _Slave(job["fmu"], "m", os.path.dirname(sys.argv[1]))
        rec = []
        for a in case:
            if a[0] == "init":
                rec.append(init(s, a[1], a[2]))
            elif a[0] == "step":
                rec.append(call(s, "doStep", a[1], a[2])[0])
            elif a[0] == "set":
                try:
                    s.set(a[1]); rec.append(0)
                except FMICallException as e:
                    rec.append(int(e.status))
            elif a[0] == "getint":
                st, v = call(s, "getInteger", [s.vr[a[1]]])
                rec.append([st, v])
        res["cases"].append({"statuses": rec, "messages": s.messages})
json.dump(res, open(sys.argv[2], "w"))
sys.stdout.flush(); sys.stderr.flush()
os._exit(0)
'''


def run_fmu_job(job: dict, tmp_path: Path) -> dict:
    jf, rf = tmp_path / "job.json", tmp_path / "result.json"
    jf.write_text(json.dumps(job))
    proc = subprocess.run([sys.executable, "-c", RUNNER, str(jf), str(rf)], capture_output=True, text=True,
                          timeout=120, cwd=tmp_path)
    assert proc.returncode == 0 and rf.exists(), proc.stdout[-3000:] + proc.stderr[-6000:]
    return json.loads(rf.read_text())


# ============================================================================ references (written out here)
def w_trapezoid(t, eps0, tp, tT):
    if t < 0 or t >= tT:
        return 0.0
    return eps0 * t if t < tp else eps0 * tp * (tT - t) / (tT - tp)


def dc_reference(p: dict, t, w0, x0, U_max=0.0, profile=("trapezoid", 10.0, 3.0, 6.0)):
    """The DC servo ODE, w0[k] held on [t_k, t_k+1], solved by solve_ivp (DOP853, rtol 1e-12),
    each interval split at the trapezoid's breakpoints.  With a limit: the clamped PI of the
    docstring, integrated mode by mode (linear: u = v, z' = e; saturated: u = +-U_max, z' = 0;
    sliding: u = +-U_max, z' = -Kp g/Ki so that v stays on the limit), each mode ended by a
    solve_ivp event and the next one chosen from the signs of v' with and without integration."""
    R, L, kt, Kp, Ki = (p[k] for k in ("R", "L", "kt", "Kp", "Ki"))
    kind, eps0, tp, tT = profile

    def wset(s):
        return w_trapezoid(s, eps0, tp, tT) if kind == "trapezoid" else eps0

    def slope(s):
        if kind != "trapezoid" or s < 0 or s >= tT:
            return 0.0
        return eps0 if s < tp else -eps0 * tp / (tT - tp)

    def choose(s, y, w, g):
        e = wset(s) - w
        v = Kp * e + Ki * y[1]
        if U_max <= 0 or abs(v) < U_max * (1 - 1e-9):
            return "linear", 0.0
        sig = math.copysign(1.0, v)
        if abs(v) > U_max * (1 + 1e-9):
            return "saturated", sig
        if sig * (Kp * g + Ki * e) <= 0:
            return "linear", 0.0
        return ("saturated", sig) if (sig * Kp * g >= 0 or Ki == 0) else ("sliding", sig)

    def integrate(a, b, y, w):
        g = slope(a)
        s0 = a
        for _ in range(200):
            mode, sig = choose(s0, y, w, g)

            def rhs(s, yy):
                e = wset(s) - w
                if mode == "linear":
                    u, dz = Kp * e + Ki * yy[1], e
                else:
                    u, dz = sig * U_max, (0.0 if mode == "saturated" else -Kp * g / Ki)
                return [(u - R * yy[0] - kt * w) / L, dz]

            events = []
            if U_max > 0:
                if mode == "linear":
                    for level, d in ((U_max, 1), (-U_max, -1)):
                        ev = (lambda s, yy, lv=level: Kp * (wset(s) - w) + Ki * yy[1] - lv)
                        ev.terminal, ev.direction = True, d
                        events.append(ev)
                elif mode == "saturated":
                    ev = lambda s, yy: sig * (Kp * (wset(s) - w) + Ki * yy[1]) - U_max  # noqa: E731
                    ev.terminal, ev.direction = True, -1
                    events.append(ev)
                else:
                    ev = lambda s, yy: sig * (Kp * g + Ki * (wset(s) - w))  # noqa: E731
                    ev.terminal, ev.direction = True, -1
                    events.append(ev)
            sol = solve_ivp(rhs, (s0, b), y, method="DOP853", rtol=1e-12, atol=[1e-10, 1e-13],
                            events=events or None)
            assert sol.success
            y = sol.y[:, -1]
            if sol.status == 0:
                return y
            s0 = sol.t[-1]
        raise AssertionError("too many mode switches")

    y = np.array(x0, float)
    out = [y.copy()]
    bps = (tp, tT) if kind == "trapezoid" else ()
    for k in range(len(t) - 1):
        cuts = [t[k]] + [b for b in bps if t[k] < b < t[k + 1]] + [t[k + 1]]
        for a, b in zip(cuts[:-1], cuts[1:]):
            y = integrate(a, b, y, w0[k])
        out.append(y.copy())
    return np.array(out)


# ============================================================================ profile, Kloss
def test_trapezoid_reference_is_the_papers_run_up_and_braking():
    ref = ReferenceProfile("trapezoid", eps0=10.0, tp=3.0, tT=6.0)
    t = np.linspace(-1.0, 8.0, 901)
    assert np.allclose(ref.value(t), np.where(t < 0, 0.0, trapezoid(10.0, 3.0).w(t)), rtol=0, atol=1e-12)
    ref2 = ReferenceProfile("trapezoid", eps0=4.0, tp=1.0, tT=5.0)      # ramps down to 0 at tT
    assert ref2.value(1.0) == 4.0 and ref2.value(3.0) == pytest.approx(2.0) and ref2.value(5.0) == 0.0
    assert ref2.slope(0.5) == 4.0 and ref2.slope(2.0) == -1.0 and ref2.slope(6.0) == 0.0
    segs = ref2.segments(0.9, 1.3)
    assert [s[:2] for s in segs] == [(0.9, 1.0), (1.0, 1.3)] and segs[1][3] == -1.0
    assert ReferenceProfile("constant", w_const=7.0).value(3.0) == 7.0


def test_kloss_curve():
    Mk, sk, ws = 400.0, 0.15, 157.0
    s = np.linspace(-1.5, 1.5, 3001)
    w = ws * (1 - s)
    M = kloss_torque(w, Mk, sk, ws)
    nz = s != 0
    assert np.allclose(M[nz], 2 * Mk / (s[nz] / sk + sk / s[nz]), rtol=1e-14)   # the printed formula
    assert kloss_torque(ws, Mk, sk, ws) == 0.0                                    # s = 0: no torque
    assert np.allclose(M, -M[::-1], atol=1e-12)                                    # odd in s
    assert np.all(M[s < 0] < 0) and np.all(M[s > 0] > 0)                           # generator region brakes
    assert kloss_torque(ws * (1 - sk), Mk, sk, ws) == pytest.approx(Mk, rel=1e-14) # breakdown torque at s_k
    assert M.max() == pytest.approx(Mk, rel=1e-5)


# ============================================================================ DC servo stepping
def test_dc_step_matches_solve_ivp_without_limit():
    rng = np.random.default_rng(1)
    p = dict(DC, eps0=100.0, tp=0.1, tT=0.25)
    m = DCServoMotor(**p)
    h = 0.013                                   # the breakpoints fall inside steps
    t = np.array([k * h for k in range(31)])
    w0 = np.cumsum(rng.uniform(-0.5, 1.5, t.size))
    x = np.array([3.0, -0.01])
    ref = dc_reference(p, t, w0, x, profile=("trapezoid", 100.0, 0.1, 0.25))
    got = [x]
    for k in range(t.size - 1):
        got.append(m.step(got[-1], t[k], t[k + 1] - t[k], w0[k]))
    got = np.array(got)
    assert np.max(np.abs(got - ref), axis=0) / np.max(np.abs(ref), axis=0) == pytest.approx([0, 0], abs=2e-10)


def test_dc_step_with_voltage_limit_saturation_and_sliding():
    p = dict(DC, Kp=5.0, Ki=400.0, eps0=100.0, tp=0.1, tT=0.25)
    U = 30.0
    m = DCServoMotor(**p, U_max=U)
    h = 0.007
    t = np.array([k * h for k in range(45)])
    w0 = np.array([0.5 * w_trapezoid(s, 100.0, 0.1, 0.25) for s in t])   # the rotor lags behind
    x = np.array([0.0, 0.0])
    ref = dc_reference(p, t, w0, x, U_max=U, profile=("trapezoid", 100.0, 0.1, 0.25))
    got, modes = [x], set()
    for k in range(t.size - 1):
        xk = got[-1]
        got.append(m.step(xk, t[k], t[k + 1] - t[k], w0[k]))
        for s in np.linspace(t[k], t[k + 1], 30, endpoint=False)[1:]:      # modes along the reference
            y = m.step(xk, t[k], s - t[k], w0[k])
            modes.add(m.mode(y[1], m.ref.value(s) - w0[k], m.ref.slope(s))[0])
    got = np.array(got)
    assert modes == {"linear", "saturated", "sliding"}
    err = np.max(np.abs(got - ref), axis=0) / np.max(np.abs(ref), axis=0)
    assert np.all(err < 1e-8), err
    u = [m.voltage(xk[1], m.ref.value(tk) - wk) for xk, tk, wk in zip(got, t, w0)]
    assert max(abs(v) for v in u) == pytest.approx(U, rel=1e-12)          # the limit is reached and held


def test_dc_step_is_exact_for_any_split_of_the_step():
    m = DCServoMotor(**DC, eps0=50.0, tp=0.1, tT=0.2, U_max=25.0)
    x0 = np.array([2.0, 0.05])
    one = m.step(x0, 0.05, 0.1, 1.5)
    x = x0
    for k in range(7):                          # 7 unequal pieces with the same held w0
        a, b = 0.05 + 0.1 * (k / 7) ** 1.3, 0.05 + 0.1 * ((k + 1) / 7) ** 1.3
        x = m.step(x, a, b - a, 1.5)
    assert np.allclose(x, one, rtol=1e-12, atol=1e-13)


def test_dc_reference_from_input_and_constant_profile():
    m = DCServoMotor(**DC, profile="input")
    a = m.step([0.0, 0.0], 0.0, 0.01, 1.0, w_ref=5.0)
    c = DCServoMotor(**DC, profile="constant", w_const=5.0).step([0.0, 0.0], 0.0, 0.01, 1.0)
    assert np.array_equal(a, c)
    with pytest.raises(ValueError, match="w_ref"):
        m.step([0.0, 0.0], 0.0, 0.01, 1.0)


# ============================================================================ induction motor stepping
def test_induction_step_matches_solve_ivp():
    p = InductionParams(M_k=400.0, s_k=0.15, w_sync=157.0, T_e=0.01)
    m = InductionMotor(p)
    t = np.array([k * 0.004 for k in range(40)])
    w0 = np.linspace(0.0, 180.0, t.size)        # through s = 0 into the generator region
    M = [np.array([5.0])]
    for k in range(t.size - 1):
        M.append(m.step(M[-1], t[k], t[k + 1] - t[k], w0[k]))
    ref = [5.0]
    for k in range(t.size - 1):
        sk, ws, Mk = 0.15, 157.0, 400.0
        s = (ws - w0[k]) / ws
        Mst = 0.0 if s == 0 else 2 * Mk / (s / sk + sk / s)
        sol = solve_ivp(lambda _, y: [(Mst - y[0]) / 0.01], (t[k], t[k + 1]), [ref[-1]], method="DOP853",
                        rtol=1e-13, atol=1e-12)
        ref.append(sol.y[0, -1])
    assert np.allclose(np.ravel(M), ref, rtol=1e-11, atol=1e-9)
    assert M[-1][0] < 0                         # above synchronous speed: braking torque


# ============================================================================ validation
@pytest.mark.parametrize("kw, field", [
    (dict(R=-1.0), "R"), (dict(L=0.0), "L"), (dict(kt=float("nan")), "kt"), (dict(Kp=-1.0), "Kp"),
    (dict(Ki=float("inf")), "Ki"), (dict(U_max=-5.0), "U_max"), (dict(tp=0.0), "tp"),
    (dict(tp=3.0, tT=2.0), "tT"), (dict(profile="sine"), "profile"), (dict(profile=7), "profile"),
    (dict(eps0="fast"), "eps0"),
])
def test_dc_parameters_are_validated(kw, field):
    with pytest.raises(ParameterError) as e:
        DCServoParams(**kw)
    assert e.value.field == field and str(kw[field])[:3] in str(e.value)


@pytest.mark.parametrize("kw, field", [
    (dict(M_k=0.0), "M_k"), (dict(s_k=0.0), "s_k"), (dict(s_k=1.0), "s_k"), (dict(s_k=-0.1), "s_k"),
    (dict(w_sync=-1.0), "w_sync"), (dict(T_e=0.0), "T_e"), (dict(T_e=float("nan")), "T_e"),
])
def test_induction_parameters_are_validated(kw, field):
    with pytest.raises(ParameterError) as e:
        InductionParams(**kw)
    assert e.value.field == field


# ============================================================================ the FMUs
def _md(fmu):
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def test_motor_fmus_validate_and_have_a_complete_description(fmu_dir):
    from fmpy.validation import validate_fmu

    for name in ("DCServoMotor", "InductionMotor"):
        fmu = fmu_dir / f"{name}.fmu"
        assert validate_fmu(str(fmu)) == []
        root = _md(fmu)
        cs = root.find("CoSimulation").attrib
        assert cs["needsExecutionTool"] == "false" and cs["canGetAndSetFMUstate"] == "true"
        assert cs["canSerializeFMUstate"] == "true"
        units = {u.get("name") for u in root.find("UnitDefinitions")}
        svs = root.find("ModelVariables")
        by_name = {}
        for sv in svs:
            assert sv.get("description"), sv.get("name")
            el = sv[0]
            by_name[sv.get("name")] = (sv, el)
            if el.tag == "Real":
                assert el.get("unit") in units, sv.get("name")
        outs = [int(u.get("index")) for u in root.find("ModelStructure/Outputs")]
        names = [sv.get("name") for sv in svs]
        assert "M0" in [names[i - 1] for i in outs]
        deps = {names[int(u.get("index")) - 1]: u.get("dependencies")
                for u in root.find("ModelStructure/Outputs")}
        assert deps["M0"] == ""                 # no direct feedthrough on the coupling
        with zipfile.ZipFile(fmu) as z:
            entries = z.namelist()
        assert any(n.startswith(f"resources/{name.lower()}_") for n in entries)
        assert any("/motor.py" in n for n in entries) and "resources/requirements.txt" in entries
    dc = {sv.get("name"): el for sv, el in
          [(sv, sv[0]) for sv in _md(fmu_dir / "DCServoMotor.fmu").find("ModelVariables")]}
    assert dc["R"].get("unit") == "Ohm" and float(dc["R"].get("min")) > 0
    assert dc["kt"].get("unit") == "N.m/A" and dc["L"].get("unit") == "H" and dc["Ki"].get("unit") == "V/rad"
    assert dc["profile"].tag == "Integer" and (dc["profile"].get("min"), dc["profile"].get("max")) == ("0", "2")
    im = {sv.get("name"): sv[0] for sv in _md(fmu_dir / "InductionMotor.fmu").find("ModelVariables")}
    assert (float(im["s_k"].get("min")), float(im["s_k"].get("max"))) == (2.2250738585072014e-308, 1.0)


def _model_run(model_cls, reals, ints, t, w0, outputs):
    m = model_cls()
    for k, v in {**reals, **ints}.items():
        assert m.set(k, v) == []
    m.setup(0.0)
    m.enter_initialization()
    m.exit_initialization()
    out = []
    for k in range(len(t) - 1):
        m.set("w0", w0[k])
        ok, _ = m.step(t[k], t[k + 1] - t[k])
        assert ok
        out.append([m.get(n) for n in outputs])
    return np.array(out)


@pytest.mark.parametrize("name", ["DCServoMotor", "InductionMotor"])
def test_motor_fmu_reproduces_the_model_bit_for_bit(fmu_dir, tmp_path, name):
    from torsionchain.fmu.motor_model import DCServoModel, InductionModel

    t = [k * 0.002 for k in range(101)]
    if name == "DCServoMotor":
        reals, ints = dict(DC, U_max=40.0, w_const=8.0, i_start=1.0), {"profile": 1}
        w0 = list(np.linspace(0.0, 9.0, 101))
        outputs, cls = ["M0", "i", "u", "w_set", "e"], DCServoModel
    else:
        reals, ints = dict(M_k=300.0, s_k=0.2, w_sync=100.0, T_e=0.02, M_start=10.0), {}
        w0 = list(np.linspace(0.0, 110.0, 101))
        outputs, cls = ["M0", "s", "M_st"], InductionModel
    res = run_fmu_job({"kind": "simulate", "fmu": str(fmu_dir / f"{name}.fmu"), "reals": reals, "ints": ints,
                       "t": t, "w0": w0, "outputs": outputs}, tmp_path)
    got = np.array(res["out"])
    want = _model_run(cls, reals, ints, t, w0, outputs)
    assert np.array_equal(got, want)
    if name == "DCServoMotor":
        assert np.max(np.abs(got[:, 2])) == pytest.approx(40.0)       # saturated at U_max
        assert np.all(got[:, 3] == 8.0)                               # constant profile via the Integer


@pytest.mark.parametrize("name", ["DCServoMotor", "InductionMotor"])
def test_motor_fmu_state_get_set_serialize_bit_identical(fmu_dir, tmp_path, name):
    t = [k * 0.003 for k in range(61)]
    w0 = list(np.linspace(0.0, 20.0, 61))
    reals = dict(DC, eps0=100.0, tp=0.05, tT=0.12, U_max=30.0) if name == "DCServoMotor" else {}
    res = run_fmu_job({"kind": "state", "fmu": str(fmu_dir / f"{name}.fmu"), "reals": reals, "ints": {},
                       "t": t, "w0": w0, "outputs": ["M0"], "split": 25}, tmp_path)
    assert res["A"] == res["B"] == res["C"] and res["nbytes"] > 40


def test_motor_fmus_refuse_bad_parameters_naming_the_variable(fmu_dir, tmp_path):
    bad_dc = [({"R": -1.0}, {}, "R = -1.0"), ({"L": 0.0}, {}, "L = 0.0"), ({"kt": float("nan")}, {}, "kt = nan"),
              ({"tp": 3.0, "tT": 1.0}, {}, "tT = 1.0"), ({}, {"profile": 5}, "profile = 5"),
              ({"U_max": -2.0}, {}, "U_max = -2.0")]
    bad_im = [({"s_k": 1.0}, {}, "s_k = 1.0"), ({"T_e": 0.0}, {}, "T_e = 0.0"), ({"M_k": -3.0}, {}, "M_k = -3.0"),
              ({"w_sync": float("inf")}, {}, "w_sync = inf")]
    for name, bad in (("DCServoMotor", bad_dc), ("InductionMotor", bad_im)):
        cases = [[["init", r, i], ["step", 0.0, 1e-3]] for r, i, _ in bad]
        cases.append([["init", {}, {}], ["step", 0.0, 1e-3], ["step", 1e-3, 0.0], ["step", 1e-3, -1e-3],
                      ["set", {"w0": float("nan")}], ["step", 1e-3, 1e-3]])
        res = run_fmu_job({"kind": "actions", "fmu": str(fmu_dir / f"{name}.fmu"), "cases": cases}, tmp_path)
        for (_, _, text), case in zip(bad, res["cases"]):
            init_status, step_status = case["statuses"]
            assert init_status >= 3 and step_status >= 2, case      # pythonfmu 0.7.0: fmi2Fatal
            assert any(text in m and "invalid parameter" in m for m in case["messages"]), case["messages"]
        good = res["cases"][-1]
        assert good["statuses"][:2] == [0, 0]
        assert all(s >= 1 for s in good["statuses"][2:4])           # h = 0, h < 0: discarded
        assert good["statuses"][-1] >= 1                             # NaN input: discarded
        assert any("step size must be > 0" in m for m in good["messages"])
        assert any("non-finite input" in m for m in good["messages"])


def test_dc_servo_without_integrator_closed_form():
    """Ki = 0 (P control; allowed by validation) with a constant reference and w0 held: the armature
    is first order, L i' = Kp e - R i - kt w0, so i(t) = i_inf + (i0 - i_inf) exp(-R t / L).
    With a voltage limit the saturated branch is the same with Kp e replaced by +-U_max."""
    import math

    from torsionchain.motor import DCServoMotor

    for U_max in (0.0, 20.0):
        m = DCServoMotor(R=0.2, L=2e-3, kt=4.0, Kp=5.0, Ki=0.0, U_max=U_max, profile="constant", w_const=10.0)
        w0, h = 2.0, 1e-3
        e = 10.0 - w0
        u = 5.0 * e if U_max == 0.0 else math.copysign(min(abs(5.0 * e), U_max), e)
        i_inf = (u - 4.0 * w0) / 0.2
        x = np.array([0.0, 0.0])
        for k in range(1, 51):
            x = m.step(x, (k - 1) * h, h, w0)
            i_exact = i_inf * (1.0 - math.exp(-0.2 * k * h / 2e-3))
            assert abs(x[0] - i_exact) <= 1e-10 * abs(i_inf)
