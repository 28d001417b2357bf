"""The native (C) FMUs: the same interface and results as the pythonfmu FMUs.

Every FMU runs in its own process (``run_isolated`` with fmpy, or the C host); nothing is
loaded into the pytest process.  References: the pythonfmu FMUs (their model descriptions and
their results), the Python runtime they bundle (``torsionchain.fmu.model``), the closed-form
results shipped under ``extra/``, and the Python core's first-order-hold stepper.
"""
from __future__ import annotations

import io
import math
import os
import re
import shutil
import subprocess
import zipfile
from pathlib import Path
from xml.etree.ElementTree import fromstring

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from torsionchain.hosts.isolated import run_isolated

native = pytest.importorskip("torsionchain.native")
pytest.importorskip("fmpy")
if native.find_compiler() is None:
    pytest.skip("no C compiler", allow_module_level=True)

MODELS = ("GearTrainTorque", "GearTrainFixedEnd")
MOTORS = ("DCServoMotor", "InductionMotor")
ALL = MODELS + MOTORS
REF = "extra/org.fmi-standard.fmi-ls-ref"
#: measured on the 8000-step reference experiments: pythonfmu vs closed form 9.0e-12 (torque,
#: q outputs) and ~4e-12; native vs closed form 4.5e-12; native vs pythonfmu 9.0e-12 / 4.0e-12
LONG_RUN_RTOL = 2e-11
#: ME through fmpy's CVode (rtol 1e-8, 1e-10) against the exact CS steps, damped chain, 0.5 s; with
#: the states' nominals (abstol = rtol x nominal) rtol 1e-12 needs more than CVode's 500 steps per 1 ms
ME_RTOL = (1e-2, 1e-4)


# ------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def native_dir(native_fmu_dir) -> Path:
    return native_fmu_dir


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    from torsionchain.hosts import compile_c_host

    return compile_c_host(tmp_path_factory.mktemp("host"))


def _extract(fmu: Path, dest: Path) -> Path:
    dest.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    return dest


def _xml(fmu) -> str:
    with zipfile.ZipFile(fmu) as z:
        return z.read("modelDescription.xml").decode()


def _vrs(xml: str) -> dict:
    return {sv.get("name"): int(sv.get("valueReference")) for sv in fromstring(xml.encode()).find("ModelVariables")}


def _host(host: Path, fmu_dir: Path, model: str, *args, env=None, timeout=120):
    """Run the C host on an extracted FMU under ``env -i`` (an empty environment)."""
    guid = fromstring((fmu_dir / "modelDescription.xml").read_bytes()).get("guid")
    cmd = [str(host), str(fmu_dir), model, guid, (fmu_dir / "resources").as_uri(), *args]
    return subprocess.run(cmd, capture_output=True, text=True, env=env or {}, timeout=timeout)


def _checks(text: str) -> dict:
    return {m.group(1): m.group(2) == "PASS" for m in re.finditer(r"^CHECK (\S+) (PASS|FAIL)", text, re.M)}


def _rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), 1e-300))


# ------------------------------------------------------------------ the interface
@pytest.mark.parametrize("model", ALL)
def test_description_equals_pythonfmu(native_dir, fmu_dir, model):
    py = fromstring(_xml(fmu_dir / f"{model}.fmu").encode())
    nat = fromstring(_xml(native_dir / f"{model}.fmu").encode())
    skip = {"guid", "generationTool", "generationDateAndTime", "numberOfEventIndicators"}
    assert {k: v for k, v in py.attrib.items() if k not in skip} == \
           {k: v for k, v in nat.attrib.items() if k not in skip}
    # Model Exchange: the chains' backlash and friction guards, two per link and two for the friction
    assert (py.get("numberOfEventIndicators"), nat.get("numberOfEventIndicators")) == \
           ("0", "8" if model in MODELS else "0")
    cs_py, cs_nat = py.find("CoSimulation").attrib, dict(nat.find("CoSimulation").attrib)
    assert cs_nat.pop("canInterpolateInputs") == ("true" if model in MODELS else "false")
    assert {k: v for k, v in cs_py.items() if k != "canInterpolateInputs"} == cs_nat
    for tag in ("LogCategories", "DefaultExperiment"):
        assert [e.attrib for e in py.find(tag).iter()] == [e.attrib for e in nat.find(tag).iter()]
    units_nat = {u.get("name"): [e.attrib for e in u.iter()] for u in nat.find("UnitDefinitions")}
    for u in py.find("UnitDefinitions"):
        assert units_nat[u.get("name")] == [e.attrib for e in u.iter()]
    py_vars, nat_vars = list(py.find("ModelVariables")), list(nat.find("ModelVariables"))
    for a, b in zip(py_vars, nat_vars):             # names, vrs, causality, units, start, min/max
        assert a.attrib == b.attrib                 # (+ the ME states' nominals: tests/test_native_me.py)
        assert [e.attrib for e in a] == [{k: v for k, v in e.attrib.items() if k != "nominal"} for e in b]
    extra = nat_vars[len(py_vars):]                  # the ME states and derivatives, locals, after them
    assert extra and all(v.get("causality") == "local" for v in extra)
    ders = [v for v in extra if v.find("Real").get("derivative")]
    assert all(v.get("name").startswith("der(") for v in ders)
    ms_py, ms_nat = py.find("ModelStructure"), nat.find("ModelStructure")
    # the same outputs; their ME dependencies on states added (checked in tests/test_native_me.py)
    assert [u.get("index") for u in ms_py.find("Outputs")] == [u.get("index") for u in ms_nat.find("Outputs")]
    init_py = [u.attrib for u in ms_py.find("InitialUnknowns")]
    assert [u.attrib for u in ms_nat.find("InitialUnknowns")][:len(init_py)] == init_py
    assert len(ms_nat.find("Derivatives")) == len(ders)
    me = nat.find("ModelExchange")
    assert me is not None and me.get("modelIdentifier") == model
    with zipfile.ZipFile(native_dir / f"{model}.fmu") as z:
        names = z.namelist()
    c_files = sorted(n[len("sources/"):] for n in names if n.startswith("sources/") and n.endswith(".c"))
    for el in (me, nat.find("CoSimulation")):
        assert sorted(f.get("name") for f in el.find("SourceFiles")) == c_files
    assert f"binaries/linux64/{model}.so" in names


@pytest.mark.parametrize("model", ALL)
def test_validates_and_ships_the_same_references(native_dir, fmu_dir, model):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(native_dir / f"{model}.fmu")) == []
    with zipfile.ZipFile(native_dir / f"{model}.fmu") as zn, zipfile.ZipFile(fmu_dir / f"{model}.fmu") as zp:
        ref_n = sorted(n for n in zn.namelist() if n.startswith(REF) and n.endswith(".csv"))
        ref_p = sorted(n for n in zp.namelist() if n.startswith(REF) and n.endswith(".csv"))
        assert ref_n == ref_p
        for name in ref_n:                    # the same closed form (torsionchain.fmu.reference)
            a, b = (np.genfromtxt(io.BytesIO(z.read(name)), delimiter=",", names=True) for z in (zn, zp))
            assert a.dtype.names == b.dtype.names
            for col in a.dtype.names:
                assert _rel(a[col], b[col]) <= 1e-12, (name, col)
        assert not any(n.startswith("resources/") for n in zn.namelist())
    assert (native_dir / f"{model}.fmu").stat().st_mode & 0o777 == 0o666 & ~_umask()


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


# ------------------------------------------------------------------ the results
def _reference_columns(fmu) -> tuple:
    with zipfile.ZipFile(fmu) as z:
        inp = np.genfromtxt(io.BytesIO(z.read(f"{REF}/{Path(fmu).stem}_in.csv")), delimiter=",", names=True)
        out = np.genfromtxt(io.BytesIO(z.read(f"{REF}/{Path(fmu).stem}_out.csv")), delimiter=",", names=True)
    return {n: inp[n].tolist() for n in inp.dtype.names}, out


@pytest.mark.parametrize("model", ALL)
def test_reference_experiment_matches_pythonfmu_and_closed_form(native_dir, fmu_dir, model):
    fmu = native_dir / f"{model}.fmu"
    inputs, closed = _reference_columns(fmu)
    stop = float(fromstring(_xml(fmu).encode()).find("DefaultExperiment").get("stopTime"))
    spec = dict(stop=stop, step=1e-3, input=inputs)
    nat = run_isolated("torsionchain.native.runners:simulate", dict(spec, fmu=str(fmu)))
    py = run_isolated("torsionchain.native.runners:simulate", dict(spec, fmu=str(fmu_dir / f"{model}.fmu")))
    for name in closed.dtype.names[1:]:
        assert _rel(nat[name], py[name]) <= LONG_RUN_RTOL, name
        assert _rel(nat[name], closed[name]) <= LONG_RUN_RTOL, name


def _python_run(model: str, params: dict, steps, outputs):
    """The pythonfmu FMU's runtime (torsionchain.fmu.model), stepped in this process (no FMU)."""
    from fmu_helpers import run_runtime_model
    from torsionchain.fmu.model import MODELS as PY

    return np.array(run_runtime_model(PY[model], params, steps, outputs))


def _log_uniform(lo, hi):
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: 10.0 ** e)


@st.composite
def _cases(draw):
    from torsionchain.presets import PAPER_PHYSICAL

    p = {k: v * draw(_log_uniform(0.3, 3.0)) for k, v in PAPER_PHYSICAL.items() if not k.startswith("b")}
    for k, scale in (("b01", 10.0), ("b12", 1e4), ("b23", 50.0)):
        p[k] = draw(st.sampled_from([0.0, scale])) * draw(_log_uniform(0.1, 10.0))
    p["theta1_start"] = draw(st.floats(-1e-4, 1e-4))
    n = draw(st.integers(3, 25))
    hs = draw(st.lists(_log_uniform(1e-5, 1e-1), min_size=n, max_size=n))
    u = draw(st.lists(st.floats(-50.0, 50.0), min_size=n, max_size=n))
    return p, hs, u


@pytest.mark.parametrize("model", MODELS)
@settings(max_examples=4)
@given(case=_cases())
def test_random_parameters_and_steps_match_python_runtime(native_dir, model, case):
    params, hs, u = case
    drive = "M0" if model == "GearTrainTorque" else "eps0"
    steps = [[h, {drive: v, "Mc": -0.1 * v}, {}] for h, v in zip(hs, u)]
    outputs = [n for n, vr in _vrs(_xml(native_dir / f"{model}.fmu")).items()
               if n in ("theta1", "theta3", "dtheta2", "q3", "w3", "F12", "T23", "err3", "M0")
               and not (model == "GearTrainTorque" and n == "M0")]
    got = run_isolated("torsionchain.native.runners:drive",
                       dict(fmu=str(native_dir / f"{model}.fmu"), parameters=params, outputs=outputs, steps=steps))
    assert got["status"] == [0] * len(steps)
    ref = _python_run(model, params, steps, outputs)
    nat = np.array(got["outputs"])
    for j, name in enumerate(outputs):
        assert _rel(nat[:, j], ref[:, j]) <= 1e-12, name


def test_first_order_hold_is_exact_for_ramps(native_dir):
    """Inputs linear over each step through fmi2SetRealInputDerivatives == the core's FOH stepper."""
    from torsionchain.chain import Chain
    from torsionchain.params import GearTrain
    from torsionchain.presets import PAPER_PHYSICAL
    from torsionchain.stepper import ExactStepper

    params = dict(PAPER_PHYSICAL, b01=10.0, b12=1e4, b23=50.0)
    h, n, a = 2e-3, 60, 40.0                        # eps0(t) = a t, Mc(t) = -a t / 10
    steps = [[h, {"eps0": a * k * h, "Mc": -a * k * h / 10} if k == 0 else {}, {"eps0": a, "Mc": -a / 10}]
             for k in range(n)]
    got = run_isolated("torsionchain.native.runners:drive",
                       dict(fmu=str(native_dir / "GearTrainFixedEnd.fmu"), parameters=params,
                            outputs=["theta1", "theta2", "theta3", "dtheta1", "dtheta2", "dtheta3", "eps0"],
                            steps=steps))
    chain = Chain.from_train(GearTrain.four_mass(**{k: v for k, v in params.items() if not k.endswith("start")}))
    stepper = ExactStepper(chain.fixed_end(), hold="foh")
    x, ref = np.zeros(6), [np.zeros(6)]
    for k in range(n):
        t0, t1 = k * h, (k + 1) * h
        x = stepper.step(x, [a * t0, -a * t0 / 10 / chain.ratio[3]], [a * t1, -a * t1 / 10 / chain.ratio[3]], h)
        ref.append(x)
    nat = np.array(got["outputs"])
    for j in range(6):
        assert _rel(nat[:, j], np.array(ref)[:, j]) <= 1e-12
    assert nat[-1, 6] == pytest.approx(a * n * h, rel=1e-14)   # the input moved on with its slope


@pytest.mark.parametrize("model, drive, value", [("GearTrainFixedEnd", "eps0", 10.0),
                                                 ("GearTrainTorque", "M0", 100.0)])
def test_model_exchange_agrees_with_co_simulation(native_dir, model, drive, value):
    spec = dict(fmu=str(native_dir / f"{model}.fmu"), stop=0.5, step=1e-3,
                input={"time": [0.0, 1.0], drive: [value, value]},
                start_values={"b01": 10.0, "b12": 1e4, "b23": 50.0})   # damped: the solver's error stays bounded
    cs = run_isolated("torsionchain.native.runners:simulate", spec)
    worst = {}
    for rtol in (1e-8, 1e-10):
        me = run_isolated("torsionchain.native.runners:simulate", dict(spec, fmi_type="ModelExchange", rtol=rtol))
        worst[rtol] = max(_rel(np.interp(cs["time"], me["time"], me[n]), cs[n]) for n in cs
                          if isinstance(cs[n], list) and n not in ("time", drive) and np.any(cs[n]))
    # measured: 4.5e-6 / 9.9e-8 (fixed end), 1.4e-3 / 1.7e-5 (torque: absolute-angle states); the error
    # follows the tolerance: CVode's global error ~ rtol^(q/(q+1)), q >= 1, so >= 10x per 100x
    assert worst[1e-8] <= ME_RTOL[0] and worst[1e-10] <= ME_RTOL[1]
    assert worst[1e-10] < worst[1e-8] / 10


#: (model, parameters, constant inputs) of the motor runs; native vs pythonfmu measured <= 1.7e-12
MOTOR_CASES = [
    ("DCServoMotor", {}, {"w0": 20.0}),
    ("DCServoMotor", {"U_max": 60.0}, {"w0": 20.0}),
    ("DCServoMotor", {"profile": 1, "w_const": 30.0, "U_max": 80.0}, {"w0": 10.0}),
    ("DCServoMotor", {"profile": 2, "U_max": 100.0}, {"w0": 5.0, "w_ref": 25.0}),
    ("InductionMotor", {}, {"w0": 120.0}),
    ("InductionMotor", {"M_start": 50.0, "T_e": 0.05}, {"w0": 160.0}),
]


@pytest.mark.parametrize("model, params, inputs", MOTOR_CASES)
def test_motors_match_pythonfmu(native_dir, fmu_dir, model, params, inputs):
    table = {"time": [0.0, 10.0], **{k: [v, v] for k, v in inputs.items()}}
    spec = dict(stop=4.0, step=1e-3, input=table, start_values=params)
    nat = run_isolated("torsionchain.native.runners:simulate", dict(spec, fmu=str(native_dir / f"{model}.fmu")))
    py = run_isolated("torsionchain.native.runners:simulate", dict(spec, fmu=str(fmu_dir / f"{model}.fmu")))
    for name, col in py.items():
        if isinstance(col, list) and name != "time":
            assert _rel(nat[name], col) <= 5e-12, name


@pytest.mark.parametrize("model, params, inputs", [MOTOR_CASES[0], MOTOR_CASES[4]])
def test_motor_model_exchange_converges_to_co_simulation(native_dir, model, params, inputs):
    table = {"time": [0.0, 10.0], **{k: [v, v] for k, v in inputs.items()}}
    spec = dict(fmu=str(native_dir / f"{model}.fmu"), stop=4.0, step=1e-3, input=table, start_values=params)
    cs = run_isolated("torsionchain.native.runners:simulate", spec)
    worst = {}
    for rtol in (1e-6, 1e-8):
        me = run_isolated("torsionchain.native.runners:simulate", dict(spec, fmi_type="ModelExchange", rtol=rtol))
        worst[rtol] = max(_rel(np.interp(cs["time"], me["time"], me[n]), cs[n]) for n in cs
                          if isinstance(cs[n], list) and n != "time" and np.any(cs[n]))
    assert worst[1e-8] <= 1e-5 and worst[1e-8] < worst[1e-6]


@pytest.mark.parametrize("model, inputs", [("GearTrainFixedEnd", {"eps0": 10.0}), ("GearTrainTorque", {"M0": 100.0}),
                                           ("DCServoMotor", {"w0": 20.0}), ("InductionMotor", {"w0": 100.0})])
def test_libcosim_runs_them_like_fmpy(native_dir, model, inputs):
    pytest.importorskip("libcosimpy")
    from torsionchain.hosts import run_fmpy, run_libcosim

    a = run_libcosim(str(native_dir / f"{model}.fmu"), inputs=inputs, stop_time=0.3, step_size=1e-3)
    b = run_fmpy(str(native_dir / f"{model}.fmu"), inputs=inputs, stop_time=0.3, step_size=1e-3)
    assert a.outputs.shape == b.outputs.shape
    assert _rel(a.outputs, b.outputs) <= 1e-13      # libcosim's integer-ns grid: steps differ in the last bit


# ------------------------------------------------------------------ sources, errors, sequences
@pytest.mark.parametrize("model", ["GearTrainFixedEnd", "DCServoMotor"])
@pytest.mark.parametrize("builder", ["gcc", "fmpy"])
def test_rebuild_from_the_fmus_own_sources(native_dir, host, tmp_path, monkeypatch, model, builder):
    """Delete the binary, compile the FMU's sources/ (the files its model description declares)
    with gcc or with fmpy's CMake helper, and get the same results."""
    orig = _extract(native_dir / f"{model}.fmu", tmp_path / "orig")
    rebuilt = _extract(native_dir / f"{model}.fmu", tmp_path / "rebuilt")
    lib = rebuilt / "binaries" / "linux64" / f"{model}.so"
    lib.unlink()
    src = rebuilt / "sources"
    if builder == "fmpy":
        if shutil.which("cmake") is None:
            pytest.skip("cmake not installed")
        from fmpy.build import build_platform_binary

        (tmp_path / "cmake").mkdir()
        monkeypatch.setenv("CMAKE_BUILD_PARALLEL_LEVEL", "1")
        # fmpy's CMakeLists links no libm; the sources use it (exp, sqrt): name it, as any C FMU needs
        build_platform_binary(rebuilt, build_dir=tmp_path / "cmake", all_warnings=True,
                              cmake_options={"CMAKE_C_STANDARD_LIBRARIES:STRING": "-lm"})
    else:
        files = [str(src / f.get("name")) for f in
                 fromstring((rebuilt / "modelDescription.xml").read_bytes()).find("CoSimulation/SourceFiles")]
        proc = subprocess.run(["gcc", "-O2", "-fPIC", "-shared", f"-I{src}", "-o", str(lib), *files, "-lm"],
                              capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
    assert lib.is_file()
    drive = "2=10" if model == "GearTrainFixedEnd" else "0=20"
    args = ["--stop", "0.5", "--step", "1e-3", "--in", drive, "--out", "4,5,6"]
    a, b = _host(host, orig, model, *args), _host(host, rebuilt, model, *args)
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    assert len(a.stdout.splitlines()) == 502
    ra = np.array([[float(x) for x in ln.split(",")] for ln in a.stdout.splitlines()[1:]])
    rb_ = np.array([[float(x) for x in ln.split(",")] for ln in b.stdout.splitlines()[1:]])
    assert _rel(rb_, ra) <= 1e-14          # the same code; another compiler's flags may round differently


@pytest.mark.parametrize("field, value, message", [
    ("J0", -1.0, "J0 = -1.0: must be > 0"), ("c12", 0.0, "c12 = 0.0: must be > 0"),
    ("b23", -2.0, "b23 = -2.0: must be >= 0"), ("rb2", float("nan"), "rb2 = nan: must be finite"),
    ("theta2_start", float("inf"), "theta2_start = inf: must be finite"),
    ("c12", 1e30, "c12 = 1e+30: outside the accurate range [0.001, 1e+13] for mesh stiffness (params.RANGES)"),
    ("rb1", 2e-6, "rb2/rb1 = 60000.0: outside the accurate range [0.01, 10000] for gear ratio (params.RANGES)"),
    ("R", -1.0, "R = -1.0: must be > 0"), ("tT", 2.0, "tT = 2.0: must be > tp = 3.0"),
    ("s_k", 1.5, "s_k = 1.5")])
def test_bad_parameter_is_fmi2Error_naming_it(native_dir, host, tmp_path, field, value, message):
    model = "DCServoMotor" if field in ("R", "tT") else "InductionMotor" if field == "s_k" else "GearTrainFixedEnd"
    d = _extract(native_dir / f"{model}.fmu", tmp_path / "fmu")
    vr = _vrs((d / "modelDescription.xml").read_text())[field]
    r = _host(host, d, model, "--stop", "0.01", "--step", "1e-3", "--mode", "badparam",
              "--bad-set", f"{vr}={value!r}")
    checks = _checks(r.stdout)
    assert [v for k, v in checks.items() if k.startswith(f"badparam[{vr}=")] == [True], r.stdout + r.stderr
    assert "status=fmi2Error" in r.stdout and message in r.stdout
    assert checks.get("healthy_after") is True


@pytest.mark.parametrize("model", ALL)
def test_c_host_checks_without_any_environment(native_dir, host, tmp_path, model):
    d = _extract(native_dir / f"{model}.fmu", tmp_path / "fmu")
    drive = {"GearTrainTorque": "0=100", "GearTrainFixedEnd": "2=10"}.get(model, "0=20")
    for mode in ("state", "serialize", "reset", "badstep", "nanstep", "badstate", "lifecycle"):
        extra = ["--fault-in", f"{drive.split('=')[0]}=nan"] if mode == "nanstep" else []
        # the lifecycle mode sets the inputs after fmi2Terminate, which FMI 2.0 does not allow
        inputs = [] if mode == "lifecycle" else ["--in", drive]
        r = _host(host, d, model, "--stop", "0.2", "--step", "1e-3", *inputs, "--out", "2,3,4",
                  "--mode", mode, *extra)
        checks = _checks(r.stdout)
        assert r.returncode == 0 and checks and all(checks.values()), f"{mode}: {r.stdout}{r.stderr}"


def test_hostile_calling_sequences(native_dir):
    r = run_isolated("torsionchain.native.runners:sequences", {"fmu": str(native_dir / "GearTrainFixedEnd.fmu")})
    OK, DISCARD, ERROR = 0, 2, 3
    assert r["logging_unknown_category"] == ERROR and r["logging_known_category"] == OK
    assert r["exit_without_enter"] == ERROR and r["step_before_init"] == ERROR
    assert r["enter_twice"] == ERROR and r["set_parameter_after_init"] == ERROR
    assert r["step"] == OK
    assert r["repeated_step"] == DISCARD and r["gapped_step"] == DISCARD
    assert r["terminated_after_discard"] is False
    assert r["huge_step"] == DISCARD and r["nan_step"] == DISCARD and r["step_after"] == OK
    assert r["get_state_in_place"] == OK and r["in_place_same_handle"]
    assert r["free_state"] == OK and r["free_state_sets_null"] and r["free_state_twice"] == ERROR
    assert r["deserialize_garbage"] == ERROR
    assert r["double_free_survived"] and r["call_after_free"] == ERROR


def test_odd_resource_uris_and_instance_names(native_dir, host, tmp_path):
    """Hostile resource paths: the native FMU never parses its resource location; any instance name is copied."""
    d = _extract(native_dir / "GearTrainFixedEnd.fmu", tmp_path / "fmu")
    guid = fromstring((d / "modelDescription.xml").read_bytes()).get("guid")
    lines = None
    for uri, name in (("file:///t%C3%A9st%20%25%23/resources", b"inst"), ("file:/x#y", b"\xff\xfe bad utf-8"),
                      ("file://localhost/%", b"n\xc3\xa4me"), ("", b"")):
        cmd = [str(host).encode(), str(d).encode(), b"GearTrainFixedEnd", guid.encode(), uri.encode(),
               b"--stop", b"0.01", b"--step", b"1e-3", b"--in", b"2=10", b"--out", b"4", b"--instance", name]
        r = subprocess.run(cmd, capture_output=True, env={}, timeout=60)
        assert r.returncode == 0, r.stderr
        lines = lines or r.stdout
        assert r.stdout == lines


def test_wrong_guid_gives_no_instance(native_dir, host, tmp_path):
    d = _extract(native_dir / "GearTrainTorque.fmu", tmp_path / "fmu")
    cmd = [str(host), str(d), "GearTrainTorque", "{00000000-0000-0000-0000-000000000000}",
           (d / "resources").as_uri(), "--stop", "0.01", "--step", "1e-3"]
    r = subprocess.run(cmd, capture_output=True, text=True, env={}, timeout=60)
    assert r.returncode != 0 and "does not match" in (r.stdout + r.stderr)


# ------------------------------------------------------------------ sanitizers, memory, exits
def _asan_build(native_dir, tmp_path, model):
    d = _extract(native_dir / f"{model}.fmu", tmp_path / "asan")
    lib = d / "binaries" / "linux64" / f"{model}.so"
    flags = ["-fsanitize=address,undefined,float-cast-overflow", "-fno-sanitize-recover=undefined", "-g", "-O1"]
    native.compile_binary(d / "sources", model, lib, extra_flags=flags)
    from torsionchain.hosts.c_host import c_host_source

    src = tmp_path / "fmi2_host.c"
    src.write_text(c_host_source())
    exe = tmp_path / "fmi2_host_asan"
    proc = subprocess.run(["gcc", *flags, "-o", str(exe), str(src), "-ldl"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return d, exe


@pytest.mark.parametrize("model", ["GearTrainFixedEnd", "DCServoMotor",       # both families quickly
                                   pytest.param("GearTrainTorque", marks=pytest.mark.slow),
                                   pytest.param("InductionMotor", marks=pytest.mark.slow)])
def test_under_address_and_undefined_sanitizers(native_dir, tmp_path, model):
    d, exe = _asan_build(native_dir, tmp_path, model)
    env = {"ASAN_OPTIONS": "detect_leaks=0:abort_on_error=0", "UBSAN_OPTIONS": "print_stacktrace=1"}
    for mode in ("simulate", "state", "serialize", "badstate", "badstep", "nanstep", "lifecycle", "reset"):
        extra = ["--fault-in", "0=nan"] if mode == "nanstep" else []
        inputs = [] if mode == "lifecycle" else ["--in", "0=3"]   # lifecycle sets them after terminate
        r = _host(exe, d, model, "--stop", "0.05", "--step", "1e-3", *inputs, "--out", "2,3",
                  "--mode", mode, *extra, env=env)
        bad = [s for s in ("AddressSanitizer", "runtime error", "LeakSanitizer") if s in r.stderr]
        assert not bad and r.returncode in (0, 3), f"{mode}: {r.stderr[-3000:]}"


@pytest.mark.slow
def test_valgrind_clean(native_dir, host, tmp_path):
    if shutil.which("valgrind") is None:
        pytest.skip("valgrind not installed")
    for model, mode in [(m, mode) for m in ("GearTrainFixedEnd", "DCServoMotor")
                        for mode in ("state", "serialize", "badstate", "lifecycle", "reset")]:
        d = _extract(native_dir / f"{model}.fmu", tmp_path / model)
        guid = fromstring((d / "modelDescription.xml").read_bytes()).get("guid")
        inputs = [] if mode == "lifecycle" else ["--in", "0=10"]
        cmd = ["valgrind", "--leak-check=full", "--error-exitcode=99",
               str(host), str(d), model, guid, "file:///x", "--stop", "0.05", "--step", "1e-3",
               *inputs, "--mode", mode, "--plain-exit"]
        r = subprocess.run(cmd, capture_output=True, text=True, env={}, timeout=300)
        assert "Invalid read" not in r.stderr and "Invalid write" not in r.stderr, r.stderr[-3000:]
        assert "uninitialised" not in r.stderr, r.stderr[-3000:]
        # definite leaks whose allocation stack passes through the FMU (the host's own are not ours)
        records = re.findall(r"definitely lost in loss record.*?\n((?:==\d+==\s+(?:at|by) .*\n)+)", r.stderr)
        assert not [rec for rec in records if f"{model}.so" in rec], r.stderr[-3000:]


@pytest.mark.slow
def test_1000_instantiate_cycles_and_100_plain_exits(native_dir, host, tmp_path):
    d = _extract(native_dir / "GearTrainTorque.fmu", tmp_path / "fmu")
    r = _host(host, d, "GearTrainTorque", "--stop", "0.01", "--step", "1e-3", "--mode", "cycles",
              "--cycles", "1000", "--full-cycle", "--max-growth-kb", "100", "--no-logging")
    assert _checks(r.stdout).get("cycles") is True, r.stdout
    codes = [_host(host, d, "GearTrainTorque", "--stop", "0.05", "--step", "1e-3", "--in", "0=100",
                   "--out", "4", "--plain-exit", "--no-logging").returncode for _ in range(100)]
    assert codes.count(0) == 100, codes


@pytest.mark.slow
def test_step_cost(fmu_dir):
    """The native FMUs' speed targets: <= 1 us per step in a C host, >= 50x cheaper than pythonfmu, <= 1.2x a null FMU
    through fmpy (measured 0.19 us, 267x, 1.01x on 2 shared cores)."""
    from torsionchain.native.bench import bench_native

    d = bench_native(str(fmu_dir / "GearTrainFixedEnd.fmu"), quick=True)
    assert d["c_host_native_ns"] <= 1000.0
    assert d["pythonfmu_over_native"] >= 50.0
    assert d["fmpy_native_over_null"] <= 1.2


def test_chain_code_takes_any_number_of_bodies(host, tmp_path):
    """Any train: the C chain model reads the number of bodies and the link kinds from its table: a
    six-body, two-stage train (shaft, mesh, shaft, mesh, shaft) against the core's exact stepper."""
    from torsionchain.chain import Chain
    from torsionchain.native.description import CHAIN_SOURCES, _table_c
    from torsionchain.params import GearTrain, Link
    from torsionchain.stepper import ExactStepper

    kinds = ["shaft", "mesh", "shaft", "mesh", "shaft"]
    J = [0.5, 0.004, 0.01, 0.003, 0.02, 2.0]
    c = [8e5, 2e8, 5e5, 1e8, 3e5]
    b = [5.0, 2e3, 4.0, 1e3, 3.0]
    rb = {1: (0.02, 0.06), 3: (0.03, 0.09)}
    rows = [(n, "input", r, 0, 0.0, None, None, False) for n, r in
            (("phi0", "TC_R_IN_PHI0"), ("w0", "TC_R_IN_W0"), ("eps0", "TC_R_IN_EPS0"), ("Mc", "TC_R_IN_MLAST"))]
    rows += [(f"theta{s}", "output", "TC_R_O_TH", s, 0.0, None, None, False) for s in range(1, 6)]
    rows += [(f"load{k}", "output", "TC_R_O_LOAD", k, 0.0, None, None, False) for k in range(5)]
    rows += [("M0", "output", "TC_R_O_M0", 0, 0.0, None, None, False)]
    params = {}
    for s, v in enumerate(J):
        params[len(rows)] = v
        rows.append((f"J{s}", "parameter", "TC_R_P_J", s, v, None, None, False))
    for k in range(5):
        for role, v in (("TC_R_P_C", c[k]), ("TC_R_P_B", b[k])):
            params[len(rows)] = v
            rows.append((f"{role}{k}", "parameter", role, k, v, None, None, False))
        if k in rb:
            for role, v in (("TC_R_P_RBIN", rb[k][0]), ("TC_R_P_RBOUT", rb[k][1])):
                params[len(rows)] = v
                rows.append((f"{role}{k}", "parameter", role, k, v, None, None, False))
    table = {"rows": rows, "me": [4, 5, 6, 7, 8, 4, 5, 6, 7, 8], "kind": "TC_KIND_FIXED_END",
             "links": ["TC_MESH" if k == "mesh" else "TC_SHAFT" for k in kinds], "motor": False}
    fmu = tmp_path / "six"
    src = fmu / "sources"
    src.mkdir(parents=True)
    for name in CHAIN_SOURCES:
        shutil.copy(native.c_source_dir() / name, src / name)
    for name in ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"):
        shutil.copy(native.fmi_headers_dir() / name, src / name)
    (src / "tc_model_def.c").write_text(_table_c("SixBody", "{six}", table))
    native.compile_binary(src, "SixBody", fmu / "binaries" / "linux64" / "SixBody.so")
    (fmu / "modelDescription.xml").write_text('<fmiModelDescription guid="{six}"/>')
    args = ["--stop", "0.2", "--step", "1e-3", "--in", "2=10", "--in", "3=-3", "--out", "4,5,6,7,8,9,13,14"]
    for vr, v in params.items():
        args += ["--set", f"{vr}={v!r}"]
    r = _host(host, fmu, "SixBody", *args)
    assert r.returncode == 0, r.stderr
    got = np.array([[float(x) for x in ln.split(",")] for ln in r.stdout.splitlines()[1:]])
    links = [Link("mesh", c[k], b[k], *rb[k]) if kinds[k] == "mesh" else Link("shaft", c[k], b[k])
             for k in range(5)]
    chain = Chain.from_train(GearTrain(tuple(J), tuple(links)))
    fx = chain.fixed_end()
    stepper = ExactStepper(fx, hold="zoh", rtol=1e-10)
    x, ref = np.zeros(10), [np.zeros(10)]
    u = np.array([10.0, -3.0 / chain.ratio[-1]])
    for _ in range(200):
        x = stepper.step(x, u, u, 1e-3)
        ref.append(x)
    ref = np.array(ref)
    for j in range(5):
        assert _rel(got[:, 1 + j], ref[:, j]) <= 1e-12
    loads = chain.link_forces(np.column_stack([np.zeros(len(ref)), ref[:, :5]]),
                              np.column_stack([np.zeros(len(ref)), ref[:, 5:]]))
    assert _rel(got[:, 6], loads[:, 0]) <= 1e-12 and _rel(got[:, 7], loads[:, 4]) <= 1e-12
    m0 = chain.J[0] * 10.0 - chain.b[0] * ref[:, 5] - chain.c[0] * ref[:, 0]
    assert _rel(got[:, 8], m0) <= 1e-12


def test_build_command_native_switches(tmp_path):
    """``torsionchain build``: native FMUs in OUT/native; ``--no-native`` skips them; with no C compiler
    one line says so on stderr and the pythonfmu FMUs are still built (exit 0)."""
    import subprocess
    import sys

    exe = [sys.executable, "-m", "torsionchain.cli", "build"]
    r = subprocess.run(exe + ["--out", str(tmp_path / "a"), "--no-native"], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    pythonfmu = {"GearTrainTorque.fmu", "GearTrainFixedEnd.fmu", "DCServoMotor.fmu", "InductionMotor.fmu",
                 "ServoDrive.fmu"}
    assert not (tmp_path / "a" / "native").exists() and {p.name for p in (tmp_path / "a").glob("*.fmu")} == pythonfmu
    env = {k: v for k, v in os.environ.items() if k != "CC"}
    env["PATH"] = str(Path(sys.executable).parent)          # python, but no gcc/cc/clang
    r = subprocess.run(exe + ["--out", str(tmp_path / "b")], capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr
    assert r.stderr.strip().splitlines() == ["no C compiler found (set CC or install gcc): native FMUs not built"]
    assert {p.name for p in (tmp_path / "b").glob("*.fmu")} == pythonfmu and not list((tmp_path / "b").glob("native/*.fmu"))
