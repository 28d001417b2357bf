"""Native (C) builds of the user's own train FMUs : the pythonfmu train FMU's interface
and results.

Trains: the two examples (``examples/two_stage_reducer.toml``: 7 bodies, two meshes; ``examples/robot_joint.toml``:
5 bodies, a harmonic drive of ratio 100) and one random 3-body train with default names.  References: the
pythonfmu train FMUs built from the same files (their model descriptions, their results on the ``extra/``
reference experiment, run in their own processes), the closed form shipped under ``extra/``
(:mod:`torsionchain.fmu.train_build`, independent of both FMUs) and the pythonfmu runtime's own error messages
(:mod:`torsionchain.fmu.train`).  Every FMU runs in a fresh process (``run_isolated`` or the C host).
"""
from __future__ import annotations

import io
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree.ElementTree import fromstring

import numpy as np
import pytest

from torsionchain.hosts.isolated import run_isolated

native = pytest.importorskip("torsionchain.native")
pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")
if native.find_compiler() is None:
    pytest.skip("no C compiler", allow_module_level=True)

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
TRAINS = ("reducer", "robot", "random")
VARIANTS = ("Torque", "FixedEnd")
REF = "extra/org.fmi-standard.fmi-ls-ref"
#: native vs pythonfmu on the 8000-step reference experiment, every output (the target is <= 1e-10;
#: measured <= 9.8e-12: torque models, absolute angles q_*; fixed end <= 1.8e-13)
AGREE_RTOL = 1e-10
#: native vs the closed form of extra/ (complex modes / Duhamel's integral, not exact steps):
#: measured <= 4.9e-12 (pythonfmu vs closed form <= 9.4e-12)
CLOSED_FORM_RTOL = 2e-11


def _random_train(path: Path, seed: int = 16) -> Path:
    """A random valid 3-body train (default names b0..b2, l01, l12; shafts and meshes drawn)."""
    rng = np.random.default_rng(seed)
    lu = lambda lo, hi: float(10.0 ** rng.uniform(np.log10(lo), np.log10(hi)))  # noqa: E731
    lines = ["[train]", 'name = "Random3"', f"J = [{lu(1e-3, 1.0)!r}, {lu(1e-3, 1.0)!r}, {lu(1e-2, 5.0)!r}]"]
    for kind in rng.permutation(["shaft", "mesh"]):
        lines += ["", "[[train.link]]", f'kind = "{kind}"']
        if kind == "shaft":
            c = lu(1e3, 1e6)
            lines += [f"stiffness = {c!r}", f"damping = {c * lu(1e-5, 1e-3)!r}"]
        else:
            c, rin = lu(1e7, 1e9), lu(0.01, 0.05)
            lines += [f"stiffness = {c!r}", f"damping = {c * lu(1e-6, 1e-4)!r}", f"rb_in = {rin!r}",
                      f"rb_out = {rin * lu(0.5, 5.0)!r}"]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """``{train: (spec, toml)}``, the pythonfmu folder and the native folder (every FMU built once)."""
    from torsionchain.fmu.train_build import spec_from_file

    d = tmp_path_factory.mktemp("trains")
    files = {"reducer": EXAMPLES / "two_stage_reducer.toml", "robot": EXAMPLES / "robot_joint.toml",
             "random": _random_train(d / "random3.toml")}
    specs = {k: spec_from_file(f) for k, f in files.items()}
    py, nat = d / "py", d / "native"
    res = run_isolated("torsionchain.fmu.train_build:build_specs_child",
                       {"specs": [s.to_dict() for s in specs.values()], "out_dir": str(py), "validate": False})
    assert len(res["paths"]) == 3, res
    for f in files.values():
        paths = native.build_native_train(f, None, nat, validate=False)   # validated below
        assert [p.name for p in paths] == [f"{specs[k].name}_{v}.fmu" for k in files if files[k] == f
                                           for v in VARIANTS]
    return {k: (specs[k], files[k]) for k in files}, py, nat


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    from torsionchain.hosts import compile_c_host

    return compile_c_host(tmp_path_factory.mktemp("host"))


def _xml(fmu) -> str:
    with zipfile.ZipFile(fmu) as z:
        return z.read("modelDescription.xml").decode()


def _rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), 1e-300))


def _pair(built, train, variant):
    trains, py, nat = built
    model = f"{trains[train][0].name}_{variant}"
    return model, py / f"{model}.fmu", nat / f"{model}.fmu"


# ------------------------------------------------------------------ the interface
@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("train", TRAINS)
def test_description_equals_pythonfmu(built, train, variant):
    model, py_fmu, nat_fmu = _pair(built, train, variant)
    py, nat = fromstring(_xml(py_fmu).encode()), fromstring(_xml(nat_fmu).encode())
    skip = {"guid", "generationTool", "generationDateAndTime", "numberOfEventIndicators"}
    assert {k: v for k, v in py.attrib.items() if k not in skip} == \
           {k: v for k, v in nat.attrib.items() if k not in skip}
    # Model Exchange: the backlash and friction guards, two per link and two for the friction
    n_bodies = built[0][train][0].n_bodies
    assert (py.get("numberOfEventIndicators"), nat.get("numberOfEventIndicators")) == ("0", str(2 * n_bodies))
    cs_py, cs_nat = py.find("CoSimulation").attrib, dict(nat.find("CoSimulation").attrib)
    assert cs_nat.pop("canInterpolateInputs") == "true"          # first-order hold
    assert {k: v for k, v in cs_py.items() if k != "canInterpolateInputs"} == cs_nat
    for tag in ("LogCategories", "DefaultExperiment"):
        assert [e.attrib for e in py.find(tag).iter()] == [e.attrib for e in nat.find(tag).iter()]
    units_nat = {u.get("name"): [e.attrib for e in u.iter()] for u in nat.find("UnitDefinitions")}
    for u in py.find("UnitDefinitions"):
        assert units_nat[u.get("name")] == [e.attrib for e in u.iter()]
    py_vars, nat_vars = list(py.find("ModelVariables")), list(nat.find("ModelVariables"))
    assert len(nat_vars) > len(py_vars)
    for a, b in zip(py_vars, nat_vars):             # names, vrs, causality, units, start, min/max, text
        assert a.attrib == b.attrib                 # (+ the ME states' nominals: tests/test_native_me.py)
        assert [e.attrib for e in a] == [{k: v for k, v in e.attrib.items() if k != "nominal"} for e in b]
    extra = nat_vars[len(py_vars):]                  # the ME derivatives, locals, after them
    names = [v.get("name") for v in py_vars]
    bodies = built[0][train][0].bodies
    states = ([f"theta_{x}" for x in bodies[1:]] + [f"dtheta_{x}" for x in bodies[1:]] if variant == "FixedEnd"
              else [f"q_{x}" for x in bodies] + [f"w_{x}" for x in bodies])
    assert [v.get("name") for v in extra] == [f"der({s})" for s in states]
    assert [int(v.find("Real").get("derivative")) for v in extra] == [names.index(s) + 1 for s in states]
    assert all(v.get("causality") == "local" for v in extra)
    ms_py, ms_nat = py.find("ModelStructure"), nat.find("ModelStructure")
    # the same outputs; their ME dependencies on states added (checked in tests/test_native_me.py)
    assert [u.get("index") for u in ms_py.find("Outputs")] == [u.get("index") for u in ms_nat.find("Outputs")]
    init_py = [u.attrib for u in ms_py.find("InitialUnknowns")]
    assert [u.attrib for u in ms_nat.find("InitialUnknowns")][:len(init_py)] == init_py
    assert [int(u.get("index")) for u in ms_nat.find("Derivatives")] == \
           list(range(len(py_vars) + 1, len(nat_vars) + 1))
    me = nat.find("ModelExchange")
    assert me is not None and me.get("modelIdentifier") == model
    with zipfile.ZipFile(nat_fmu) as z:
        members = z.namelist()
        table = z.read("sources/tc_model_def.c").decode()
    c_files = sorted(n[len("sources/"):] for n in members if n.startswith("sources/") and n.endswith(".c"))
    assert "tc_model_def.c" in c_files and "chain_fmu.c" in c_files
    for el in (me, nat.find("CoSimulation")):
        assert sorted(f.get("name") for f in el.find("SourceFiles")) == c_files
    assert f"binaries/linux64/{model}.so" in members
    assert not any(n.startswith("resources/") for n in members)
    # the generated table: the train's bodies, link kinds and names -> value references
    spec = built[0][train][0]
    kinds = ", ".join("TC_MESH" if k == "mesh" else "TC_SHAFT" for k in spec.kinds)
    assert f"static const int LINKS[] = {{{kinds}}};" in table
    assert f"TC_KIND_{'FIXED_END' if variant == 'FixedEnd' else 'TORQUE'}, {spec.n_bodies}, LINKS" in table
    assert re.findall(r'^    \{"([^"]+)"', table, re.M) == [v.get("name") for v in nat_vars]


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("train", TRAINS)
def test_validates_and_ships_the_same_references(built, train, variant):
    from fmpy.validation import validate_fmu

    _, py_fmu, nat_fmu = _pair(built, train, variant)
    assert validate_fmu(str(nat_fmu)) == []
    with zipfile.ZipFile(nat_fmu) as zn, zipfile.ZipFile(py_fmu) as zp:
        ref_n = sorted(n for n in zn.namelist() if n.startswith(REF))
        assert ref_n == sorted(n for n in zp.namelist() if n.startswith(REF)) and len(ref_n) == 3
        for name in ref_n:
            a, b = zn.read(name), zp.read(name)
            if not name.endswith(".csv"):
                assert a == b, name
                continue
            # built in two processes, so computed twice: numerically the same (one computation in
            # ``torsionchain build`` writes the same bytes into both).  The closed form sums the
            # modes of an eigendecomposition, which BLAS/LAPACK kernels round differently by
            # ~kappa eps, kappa <= (w_max / w_1)^2 ~ 1e4 for these trains: 1e-10 of a column's peak
            # is a 10x margin on that; a wrong reference is off by far more
            ca, cb = (np.genfromtxt(io.BytesIO(x), delimiter=",", names=True) for x in (a, b))
            assert ca.dtype.names == cb.dtype.names and ca.shape == cb.shape, name
            for col in ca.dtype.names:
                peak = max(np.max(np.abs(cb[col])), np.finfo(float).tiny)
                assert np.max(np.abs(ca[col] - cb[col])) <= 1e-10 * peak, (name, col)


# ------------------------------------------------------------------ the results
def _reference_columns(fmu) -> tuple:
    with zipfile.ZipFile(fmu) as z:
        inp = np.genfromtxt(io.BytesIO(z.read(f"{REF}/{Path(fmu).stem}_in.csv")), delimiter=",", names=True)
        out = np.genfromtxt(io.BytesIO(z.read(f"{REF}/{Path(fmu).stem}_out.csv")), delimiter=",", names=True)
    return {n: inp[n].tolist() for n in inp.dtype.names}, out


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("train", TRAINS)
def test_reference_experiment_matches_pythonfmu_and_closed_form(built, train, variant):
    _, py_fmu, nat_fmu = _pair(built, train, variant)
    inputs, closed = _reference_columns(nat_fmu)
    stop = float(fromstring(_xml(nat_fmu).encode()).find("DefaultExperiment").get("stopTime"))
    spec = dict(stop=stop, step=1e-3, input=inputs)
    nat = run_isolated("torsionchain.native.runners:simulate", dict(spec, fmu=str(nat_fmu)))
    py = run_isolated("torsionchain.native.runners:simulate", dict(spec, fmu=str(py_fmu)))
    variables = [sv for sv in fromstring(_xml(py_fmu).encode()).find("ModelVariables")
                 if sv.get("causality") == "output"]
    outputs = [sv.get("name") for sv in variables if sv.find("Real") is not None]
    modes = [sv.get("name") for sv in variables if sv.find("Integer") is not None]   # no links: linear here
    assert list(closed.dtype.names[1:]) == outputs and len(nat["time"]) == 8001
    for name in outputs:
        assert _rel(nat[name], py[name]) <= AGREE_RTOL, name
        assert _rel(nat[name], closed[name]) <= CLOSED_FORM_RTOL, name
    assert modes and all(nat[n] == py[n] for n in modes)


@pytest.mark.parametrize("variant", VARIANTS)
def test_start_values_and_random_steps_match_python_runtime(built, variant):
    """Nonzero start values (every state entry), a changed inertia, random step sizes and inputs: the
    native FMU against the pythonfmu train runtime (torsionchain.fmu.train) stepped in this process."""
    from torsionchain.fmu.train import make_models

    spec = built[0]["random"][0]
    model = make_models(spec)[variant]
    rng = np.random.default_rng(11)
    params = {v.name: float(rng.uniform(-1e-3, 1e-3)) for v in model.STARTS}
    params[f"J_{spec.bodies[1]}"] = spec.J[1] * 1.7
    n = 30
    hs, u = 10.0 ** rng.uniform(-5.0, -1.0, n), rng.uniform(-50.0, 50.0, n)
    drive = {"eps0": 1.0, "phi0": 0.3, "w0": -2.0} if variant == "FixedEnd" else {"M0": 1.0}
    steps = [[float(h), {**{k: float(f * v) for k, f in drive.items()}, "Mc": float(-0.1 * v)}, {}]
             for h, v in zip(hs, u)]
    outputs = [v.name for v in model.OUTPUTS]
    got = run_isolated("torsionchain.native.runners:drive", dict(fmu=str(_pair(built, "random", variant)[2]),
                                                                 parameters=params, outputs=outputs, steps=steps))
    assert got["status"] == [0] * n
    from fmu_helpers import run_runtime_model

    ref = run_runtime_model(model, params, steps, outputs)
    nat, ref = np.array(got["outputs"]), np.array(ref)
    starts = {f"{p}theta_{x}": params[f"{p}theta_{x}_start"] for x in spec.bodies[1:] for p in ("", "d")}
    if variant == "Torque":
        starts.update({f"{p}_{spec.bodies[0]}": params[f"{p}_{spec.bodies[0]}_start"] for p in ("q", "w")})
    assert {k: nat[0][outputs.index(k)] for k in starts} == pytest.approx(starts, rel=1e-15, abs=0.0)
    for j, name in enumerate(outputs):
        assert _rel(nat[:, j], ref[:, j]) <= 1e-12, name


def test_model_exchange_agrees_with_co_simulation(built):
    _, _, fmu = _pair(built, "robot", "FixedEnd")
    spec = dict(fmu=str(fmu), stop=0.3, step=1e-3, input={"time": [0.0, 1.0], "eps0": [10.0, 10.0]})
    cs = run_isolated("torsionchain.native.runners:simulate", spec)
    me = run_isolated("torsionchain.native.runners:simulate", dict(spec, fmi_type="ModelExchange", rtol=1e-12))
    worst = max(_rel(np.interp(cs["time"], me["time"], me[n]), cs[n]) for n in cs
                if isinstance(cs[n], list) and n not in ("time", "eps0") and np.any(cs[n]))
    assert worst <= 1e-5, worst


# ------------------------------------------------------------------ errors
def _vrs(xml: str) -> dict:
    return {sv.get("name"): int(sv.get("valueReference")) for sv in fromstring(xml.encode()).find("ModelVariables")}


def _python_error(spec, variant, field, value) -> str:
    """The pythonfmu runtime's message for the same bad value (torsionchain.fmu.train, in this process)."""
    from torsionchain.fmu.train import make_models
    from torsionchain.params import ParameterError

    m = make_models(spec)[variant]()
    m.set(field, value)
    m.setup(0.0)
    m.enter_initialization()
    with pytest.raises(ParameterError) as e:
        m.exit_initialization()
    return str(e.value)


@pytest.mark.parametrize("train, variant, field, value, message", [
    ("robot", "FixedEnd", "J_wave_gen", -1.0, "J_wave_gen = -1.0: must be > 0"),
    ("robot", "Torque", "c_harmonic_drive", 0.0, "c_harmonic_drive = 0.0: must be > 0"),
    ("reducer", "FixedEnd", "b_countershaft", -2.0, "b_countershaft = -2.0: must be >= 0"),
    ("reducer", "Torque", "rb_out_stage2", float("nan"), "rb_out_stage2 = nan: must be finite"),
    ("random", "FixedEnd", "theta_b2_start", float("inf"), "theta_b2_start = inf: must be finite"),
    ("robot", "FixedEnd", "c_harmonic_drive", 1e30,
     "c_harmonic_drive = 1e+30: outside the accurate range [0.001, 1e+13] for mesh stiffness (params.RANGES)"),
    ("robot", "Torque", "rb_in_harmonic_drive", 5e-6, "rb_out_harmonic_drive/rb_in_harmonic_drive = 20000.0: "
     "outside the accurate range [0.01, 10000] for gear ratio (params.RANGES)")])
def test_bad_parameter_is_fmi2Error_naming_it(built, host, tmp_path, train, variant, field, value, message):
    model, _, fmu = _pair(built, train, variant)
    with zipfile.ZipFile(fmu) as z:
        z.extractall(tmp_path / "fmu")
    d = tmp_path / "fmu"
    vr = _vrs((d / "modelDescription.xml").read_text())[field]
    guid = fromstring((d / "modelDescription.xml").read_bytes()).get("guid")
    r = subprocess.run([str(host), str(d), model, guid, (d / "resources").as_uri(), "--stop", "0.01", "--step",
                        "1e-3", "--mode", "badparam", "--bad-set", f"{vr}={value!r}"],
                       capture_output=True, text=True, env={}, timeout=120)
    checks = {m.group(1): m.group(2) == "PASS" for m in re.finditer(r"^CHECK (\S+) (PASS|FAIL)", r.stdout, re.M)}
    assert [v for k, v in checks.items() if k.startswith(f"badparam[{vr}=")] == [True], r.stdout + r.stderr
    assert "status=fmi2Error" in r.stdout and message in r.stdout, r.stdout
    assert checks.get("healthy_after") is True
    py = _python_error(built[0][train][0], variant, field, value)      # the pythonfmu runtime refuses it too
    if "accurate range" in message:     # ... naming the core's field (links[1].stiffness, J3) instead of the FMU's
        assert py.endswith(message.split(" = ", 1)[1]), py
    else:
        assert message in py


@pytest.mark.parametrize("variant", VARIANTS)
def test_c_host_checks_without_any_environment(built, host, tmp_path, variant):
    """The 7-body reducer under ``env -i``: FMU state get/set, serialization (checksummed), reset, refused
    steps and NaN inputs leave the state unchanged, the lifecycle (the four-mass native FMUs' checks, this train's table)."""
    model, _, fmu = _pair(built, "reducer", variant)
    with zipfile.ZipFile(fmu) as z:
        z.extractall(tmp_path / "fmu")
    d = tmp_path / "fmu"
    vrs = _vrs((d / "modelDescription.xml").read_text())
    guid = fromstring((d / "modelDescription.xml").read_bytes()).get("guid")
    drive = f"{vrs['eps0' if variant == 'FixedEnd' else 'M0']}=10"
    outs = ",".join(str(vrs[n]) for n in ("q_load", "T_output_shaft", "F_stage1"))
    for mode in ("state", "serialize", "reset", "badstep", "nanstep", "badstate", "lifecycle"):
        extra = ["--fault-in", f"{drive.split('=')[0]}=nan"] if mode == "nanstep" else []
        inputs = [] if mode == "lifecycle" else ["--in", drive]   # lifecycle sets inputs after terminate
        r = subprocess.run([str(host), str(d), model, guid, (d / "resources").as_uri(), "--stop", "0.2", "--step",
                            "1e-3", *inputs, "--out", outs, "--mode", mode, *extra],
                           capture_output=True, text=True, env={}, timeout=120)
        checks = {m.group(1): m.group(2) == "PASS" for m in re.finditer(r"^CHECK (\S+) (PASS|FAIL)", r.stdout, re.M)}
        assert r.returncode == 0 and checks and all(checks.values()), f"{mode}: {r.stdout}{r.stderr}"


@pytest.mark.slow
def test_under_address_and_undefined_sanitizers_rebuilt_from_own_sources(built, tmp_path):
    """The reducer's binary deleted and rebuilt from its own ``sources/`` with ASan/UBSan: the same
    outputs as the shipped binary, no sanitizer report in any mode (sizes come from this train's table)."""
    from torsionchain.hosts.c_host import c_host_source

    flags = ["-fsanitize=address,undefined,float-cast-overflow", "-fno-sanitize-recover=undefined", "-g", "-O1"]
    src = tmp_path / "fmi2_host.c"
    src.write_text(c_host_source())
    exe = tmp_path / "fmi2_host_asan"
    proc = subprocess.run(["gcc", *flags, "-o", str(exe), str(src), "-ldl"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    env = {"ASAN_OPTIONS": "detect_leaks=0:abort_on_error=0", "UBSAN_OPTIONS": "print_stacktrace=1"}
    for variant in VARIANTS:
        model, _, fmu = _pair(built, "reducer", variant)
        d = tmp_path / variant
        with zipfile.ZipFile(fmu) as z:
            z.extractall(d)
        lib = d / "binaries" / "linux64" / f"{model}.so"
        guid = fromstring((d / "modelDescription.xml").read_bytes()).get("guid")
        base = [str(d), model, guid, (d / "resources").as_uri(), "--stop", "0.05", "--step", "1e-3"]
        shipped = subprocess.run([str(exe), *base, "--in", "0=3", "--out", "2,3,30"], capture_output=True,
                                 text=True, env=env, timeout=120)
        lib.unlink()
        native.compile_binary(d / "sources", model, lib, extra_flags=flags)
        for mode in ("simulate", "state", "serialize", "badstate", "badstep", "nanstep", "lifecycle", "reset"):
            extra = ["--fault-in", "0=nan"] if mode == "nanstep" else []
            inputs = [] if mode == "lifecycle" else ["--in", "0=3"]
            r = subprocess.run([str(exe), *base, *inputs, "--out", "2,3,30", "--mode", mode, *extra],
                               capture_output=True, text=True, env=env, timeout=300)
            bad = [x for x in ("AddressSanitizer", "runtime error", "LeakSanitizer") if x in r.stderr]
            assert not bad and r.returncode in (0, 3), f"{variant} {mode}: {r.stderr[-3000:]}"
            if mode == "simulate":                  # the same code; other flags may round differently
                a, b = ([[float(x) for x in ln.split(",")] for ln in o.stdout.splitlines()[1:]] for o in (r, shipped))
                assert len(a) == 51 and _rel(a, b) <= 1e-14


def test_bad_train_file_and_too_many_bodies(tmp_path):
    """A bad file: one ParameterError naming the field, nothing written; more bodies than the C code's
    buffers take: NativeBuildError from the builder, a one-line note (no FMU) for the CLI."""
    from torsionchain.native.train import MAX_NATIVE_BODIES
    from torsionchain.params import ParameterError

    bad = tmp_path / "bad.toml"
    bad.write_text('[train]\nJ = [1.0, 2.0]\n[[train.link]]\nkind = "mesh"\nstiffness = 1e8\n')
    with pytest.raises(ParameterError) as e:
        native.build_native_train(bad, None, tmp_path / "out")
    assert e.value.field == "train.link[0].rb_in" and "\n" not in str(e.value)
    n = MAX_NATIVE_BODIES + 1
    big = tmp_path / "big.toml"
    big.write_text(f"[train]\nJ = {[1.0] * n}\n" + '[[train.link]]\nkind = "shaft"\nstiffness = 1e4\n' * (n - 1))
    with pytest.raises(native.NativeBuildError, match=f"{n} bodies; the native FMUs take at most"):
        native.build_native_train(big, None, tmp_path / "out")
    paths, note = native.build_native_train_for_cli(big, None, tmp_path / "out")
    assert paths == [] and note == f"{n} bodies: the native FMUs take at most {MAX_NATIVE_BODIES}; native FMUs not built"
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------ the CLI
def test_build_params_native_and_no_native(built, tmp_path):
    """``build --params F`` writes OUT/native/<Name>_*.fmu; ``--no-native`` builds no native FMU."""
    exe = [sys.executable, "-m", "torsionchain.cli", "build", "--params", str(built[0]["random"][1])]
    r = subprocess.run(exe + ["--out", str(tmp_path / "a"), "--no-native"], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["Random3_FixedEnd.fmu", "Random3_Torque.fmu"]
    r = subprocess.run(exe + ["--out", str(tmp_path / "b"), "--name", "Joint"], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    printed = [Path(p) for p in r.stdout.split()]
    assert [p.relative_to(tmp_path / "b").as_posix() for p in printed] == [
        "Joint_Torque.fmu", "Joint_FixedEnd.fmu", "native/Joint_Torque.fmu", "native/Joint_FixedEnd.fmu"]
    assert fromstring(_xml(tmp_path / "b" / "native" / "Joint_Torque.fmu").encode()).get("modelName") == \
           "Joint_Torque"
    # one line per native FMU on stderr: the platforms its binaries/ carries (read here from the zip)
    for name in ("Joint_Torque.fmu", "Joint_FixedEnd.fmu"):
        with zipfile.ZipFile(tmp_path / "b" / "native" / name) as z:
            folders = sorted({n.split("/")[1] for n in z.namelist() if n.startswith("binaries/") and n.count("/") == 2})
        assert any(line.startswith(f"{name}: binaries for {', '.join(folders)}") for line in r.stderr.splitlines()), \
            r.stderr


@pytest.mark.slow
def test_build_params_without_a_compiler_says_so_in_one_line(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "CC"}
    env["PATH"] = str(Path(sys.executable).parent)          # python, but no gcc/cc/clang
    r = subprocess.run([sys.executable, "-m", "torsionchain.cli", "build", "--params",
                        str(EXAMPLES / "robot_joint.toml"), "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr
    assert r.stderr.strip().splitlines() == ["no C compiler found (set CC or install gcc): native FMUs not built"]
    assert len(list(tmp_path.glob("*.fmu"))) == 2 and not list(tmp_path.glob("native/*.fmu"))
