"""The FMI 2.0 Co-Simulation FMUs GearTrainTorque and GearTrainFixedEnd (torsionchain.fmu).

The FMUs are built once per session (fixture ``fmus`` of tests/conftest.py).  Every FMU simulation runs in a fresh subprocess (tests/fmu_helpers.py) that
ends with ``os._exit``.  Expected values come from the core's closed forms
(response.transient_error / static_error / harmonic_error, modal superposition) or
from an independent scipy matrix exponential -- never from the FMU code.
"""
from __future__ import annotations

import ast
import math
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pythonfmu")
pytest.importorskip("fmpy")

from fmu_helpers import run_job  # noqa: E402

from torsionchain.chain import Chain  # noqa: E402
from torsionchain.params import FOUR_MASS_DAMPING_KEYS, FOUR_MASS_KEYS, GearTrain, Load  # noqa: E402
from torsionchain.presets import PAPER_PHYSICAL  # noqa: E402
from torsionchain.profiles import trapezoid  # noqa: E402
from torsionchain.response import harmonic_error, static_error, transient_error  # noqa: E402

P = dict(PAPER_PHYSICAL)
I12 = P["rb2"] / P["rb1"]
LS_REF = "extra/org.fmi-standard.fmi-ls-ref"

TORQUE_IO = {
    "input": ["M0", "Mc"],
    "output": ["q0", "q1", "q2", "q3", "w0", "w1", "w2", "w3", "phi0", "phi1", "phi2", "phi3",
               "theta1", "theta2", "theta3", "dtheta1", "dtheta2", "dtheta3", "T01", "F12", "T23",
               "err3", "err3_motor"],
}
FIXED_IO = {
    "input": ["phi0", "w0", "eps0", "Mc"],
    "output": ["theta1", "theta2", "theta3", "dtheta1", "dtheta2", "dtheta3", "phi1", "phi2", "phi3",
               "q0", "q1", "q2", "q3", "w1", "w2", "w3", "T01", "F12", "T23", "M0", "err3", "err3_motor"],
}
TRAIN = list(FOUR_MASS_KEYS)
STARTS = [f"theta{s}_start" for s in (1, 2, 3)] + [f"dtheta{s}_start" for s in (1, 2, 3)]
#: backlash and friction: the link parameters and the mode outputs come after everything else (no value reference moved)
LINKS = ["backlash", "backlash01", "backlash23", "Mf", "bv", "Mst"]
MODES = ["mesh_contact", "stuck3", "contact01", "contact23"]
TORQUE_IO["parameter"] = TRAIN + ["q0_start", "w0_start"] + STARTS + LINKS
FIXED_IO["parameter"] = TRAIN + STARTS + LINKS
for _io in (TORQUE_IO, FIXED_IO):
    _io["output"] = _io["output"] + MODES


# ------------------------------------------------------------------------------ fixtures
# ``fmus`` ({"torque": path, "fixed": path}, built once per session): tests/conftest.py


# ------------------------------------------------------------------------------ helpers
def grid(step, stop, start=0.0):
    n = int(round((stop - start) / step))
    return np.array([start + k * step for k in range(n + 1)])      # fmpy's communication points


def rel(a, b):
    b = np.asarray(b, float)
    return float(np.max(np.abs(np.asarray(a, float) - b)) / np.max(np.abs(b)))


def chain_of(params):
    return Chain.from_train(GearTrain.four_mass(**params))


def fixed_inputs(t, eps0=10.0, tp=3.0, Mc=0.0):
    prof = trapezoid(eps0, tp)
    return {"phi0": prof.phi(t), "w0": prof.w(t), "eps0": prof.eps(t), "Mc": np.full_like(t, Mc)}


def positional(psi=0.4, nu=350.0, params=P):
    """The paper's b_s = psi c_s / (2 pi nu) in REDUCED terms, converted to physical b via d_s."""
    ch = chain_of(params)
    b_red = psi * ch.c / (2 * math.pi * nu)
    b = b_red / ch.link_factor**2
    return dict(params, b01=b[0], b12=b[1], b23=b[2])


def simulate(fmu, t, inputs, params=None, outputs=None, isolated=False, preimport=()):
    res = run_job({"kind": "simulate", "fmu": fmu, "t": t, "inputs": inputs, "params": params or {},
                   "outputs": outputs, "preimport": list(preimport)}, isolated=isolated)
    assert res["init_status"] == 0 and set(res["statuses"]) <= {0}, res["logs"]
    return res


# ================================================================== build, description, validation
def test_build_layout_and_bundled_runtime(fmus):
    digests = set()
    for key, model in (("torque", "GearTrainTorque"), ("fixed", "GearTrainFixedEnd")):
        with zipfile.ZipFile(fmus[key]) as z:
            names = set(z.namelist())
            module = z.read("resources/slavemodule.txt").decode().strip()
            digest = module.rsplit("_", 1)[1]
            digests.add(digest)
            assert module == f"{model.lower()}_{digest}"
            assert f"resources/{module}.py" in names
            assert f"binaries/linux64/{model}.so" in names
            pkg = f"resources/_tc_rt_{digest}"
            for f in ("params", "chain", "linalg", "stepper", "presets", "profiles", "fmu/model",
                      "fmu/slave", "fmu/description", "__init__", "fmu/__init__"):
                assert f"{pkg}/{f}.py" in names, f
            assert not any("/torsionchain/" in n or n.startswith("resources/torsionchain") for n in names)
            for n in names:
                if n.startswith(pkg) and n.endswith(".py"):   # no import of an installed torsionchain
                    tree = ast.parse(z.read(n).decode())
                    mods = [a.name for node in ast.walk(tree) if isinstance(node, ast.Import) for a in node.names]
                    mods += [node.module or "" for node in ast.walk(tree)
                             if isinstance(node, ast.ImportFrom) and node.level == 0]
                    assert not any(m.split(".")[0] == "torsionchain" for m in mods), n
            req = [ln.strip() for ln in z.read("resources/requirements.txt").decode().splitlines()
                   if ln.strip() and not ln.startswith("#")]
            assert len(req) == 1 and req[0].startswith("numpy")
            manifest = z.read(f"{LS_REF}/fmi-ls-manifest.xml").decode()
            assert 'fmi-ls:fmi-ls-name="org.fmi-standard.fmi-ls-ref"' in manifest
            for csv in (f"{model}_out.csv", f"{model}_in.csv"):
                assert f'source="{csv}"' in manifest and f"{LS_REF}/{csv}" in names
            assert z.getinfo("modelDescription.xml").compress_type == zipfile.ZIP_DEFLATED
    assert len(digests) == 1          # one runtime, two entry modules


def test_zip_entries_are_regular_files_with_the_usual_modes(fmu_dir, tmp_path):
    """Every entry of every built FMU is a regular file (S_IFREG in the upper half of external_attr),
    rw-r--r-- (0644), the shared libraries under binaries/ rwxr-xr-x (0755); unzipped with the modes
    the archive gives, the library is executable and modelDescription.xml readable by all."""
    import stat

    fmu_files = sorted(fmu_dir.glob("*.fmu"))
    assert len(fmu_files) == 4
    for f in fmu_files:
        with zipfile.ZipFile(f) as z:
            for info in z.infolist():
                mode = info.external_attr >> 16
                assert info.create_system == 3, (f.name, info.filename)        # Unix: the modes count
                if info.filename.endswith("/"):
                    assert stat.S_ISDIR(mode), (f.name, info.filename)
                    continue
                want = 0o755 if info.filename.startswith("binaries/") else 0o644
                assert stat.S_ISREG(mode) and stat.S_IMODE(mode) == want, (f.name, info.filename, oct(mode))
    with zipfile.ZipFile(fmu_files[0]) as z:
        lib = next(i for i in z.infolist() if i.filename.startswith("binaries/") and i.filename.endswith(".so"))
        out = Path(z.extract(lib, tmp_path))
        out.chmod(stat.S_IMODE(lib.external_attr >> 16))
    assert os.access(out, os.X_OK)


def test_fmpy_validate_reports_no_problems(fmus):
    from fmpy.validation import validate_fmu

    for f in fmus.values():
        assert validate_fmu(f) == []
        proc = subprocess.run([sys.executable, "-m", "fmpy", "validate", f], capture_output=True,
                              text=True, timeout=120)
        assert proc.returncode == 0 and "No problems found" in proc.stdout, proc.stdout + proc.stderr


@pytest.mark.parametrize("key, io", [("torque", TORQUE_IO), ("fixed", FIXED_IO)])
def test_model_description(fmus, key, io):
    from fmpy import read_model_description

    md = read_model_description(fmus[key])
    cs = md.coSimulation
    assert not cs.needsExecutionTool and cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    assert cs.canHandleVariableCommunicationStepSize and not cs.canInterpolateInputs
    de = md.defaultExperiment
    assert (float(de.startTime), float(de.stopTime), float(de.stepSize)) == (0.0, 8.0, 0.001)
    by = {v.name: v for v in md.modelVariables}
    for c in ("input", "output", "parameter"):
        assert [v.name for v in md.modelVariables if v.causality == c] == io[c]
    units = {u.name: [d.name for d in u.displayUnits] for u in md.unitDefinitions}
    assert "deg" in units["rad"] and "rev/min" in units["rad/s"]
    for v in md.modelVariables:
        if v.name in MODES:
            assert v.description and v.type == "Integer" and v.variability == "discrete", v.name
            continue
        assert v.description and v.unit in units and v.type == "Real", v.name
    vrs = [v.valueReference for v in md.modelVariables]
    assert vrs == list(range(len(vrs))) and [v.name for v in md.modelVariables][-10:] == LINKS + MODES
    for n in TRAIN:
        assert float(by[n].start) == P[n], n
        if n in FOUR_MASS_DAMPING_KEYS:
            assert float(by[n].min) == 0.0
        else:
            assert 0.0 < float(by[n].min) < 1e-300
    assert by["J0"].unit == "kg.m2" and by["c12"].unit == "N/m" and by["b12"].unit == "N.s/m"
    assert by["c01"].unit == "N.m/rad" and by["b23"].unit == "N.m.s/rad" and by["rb1"].unit == "m"
    assert by["Mc"].unit == "N.m" and by["T01"].unit == "N.m" and by["F12"].unit == "N"
    # ModelStructure: outputs and their direct dependencies on inputs
    deps = {u.variable.name: sorted(d.name for d in (u.dependencies or [])) for u in md.outputs}
    assert sorted(deps) == sorted(io["output"])
    init = {u.variable.name: sorted(d.name for d in (u.dependencies or [])) for u in md.initialUnknowns}
    assert sorted(init) == sorted(io["output"])
    if key == "torque":
        assert all(d == [] for d in deps.values())             # no direct feedthrough
        assert init["theta3"] == ["theta3_start"]
        assert init["F12"] == sorted(["c12", "b12", "rb1", "theta1_start", "theta2_start",
                                      "dtheta1_start", "dtheta2_start", "backlash"])
    else:
        assert deps["M0"] == ["eps0"]
        for s in (1, 2, 3):
            assert deps[f"q{s}"] == deps[f"phi{s}"] == ["phi0"] and deps[f"w{s}"] == ["w0"]
            assert deps[f"theta{s}"] == deps[f"dtheta{s}"] == []
        assert deps["T01"] == deps["err3"] == []
        assert init["M0"] == sorted(["eps0", "J0", "c01", "b01", "theta1_start", "dtheta1_start", "backlash01"])
    knowns = [v.name for v in md.modelVariables if v.causality in ("input", "parameter")]
    for m in MODES:                      # a mode may depend on every known at the start
        assert deps[m] == [] and init[m] == sorted(knowns)


def test_build_all_api_replaces_atomically(tmp_path):
    from torsionchain.fmu import build_all

    (tmp_path / "GearTrainTorque.fmu").write_text("stale")
    paths = build_all(tmp_path)
    assert [p.name for p in paths] == ["GearTrainTorque.fmu", "GearTrainFixedEnd.fmu"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["GearTrainFixedEnd.fmu", "GearTrainTorque.fmu"]
    assert zipfile.is_zipfile(paths[0])
    assert not any(m.startswith("_tc_rt_") for m in sys.modules)        # builder cleaned up


def test_build_command_line_prints_the_paths(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "torsionchain.fmu.build", "--out", str(tmp_path),
                           "--no-validate"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    paths = [tmp_path / "GearTrainTorque.fmu", tmp_path / "GearTrainFixedEnd.fmu"]
    assert [Path(p) for p in proc.stdout.split()] == paths
    assert sorted(p.name for p in tmp_path.iterdir()) == ["GearTrainFixedEnd.fmu", "GearTrainTorque.fmu"]
    bad = subprocess.run([sys.executable, "-m", "torsionchain.fmu.build", "--out", str(tmp_path),
                          "--models", "NoSuchModel"], capture_output=True, text=True, timeout=60)
    assert bad.returncode != 0 and "NoSuchModel" in bad.stderr


def test_builder_refuses_runtime_imports_the_fmu_does_not_carry():
    from torsionchain.fmu.build import _check_imports, runtime_sources

    bundled = set(runtime_sources())
    _check_imports("stepper.py", b"import numpy as np\nfrom .linalg import expm\n", bundled)
    with pytest.raises(RuntimeError, match="scipy"):
        _check_imports("stepper.py", b"from scipy.linalg import expm\n", bundled)
    with pytest.raises(RuntimeError, match="not bundled"):
        _check_imports("fmu/model.py", b"from ..modal import modal_analysis\n", bundled)


def test_fmu_env():
    from torsionchain.fmu import fmu_env

    env = fmu_env()
    assert set(env) >= {"PYTHONHOME", "PYTHONPATH"}
    if sys.platform.startswith("linux"):
        assert Path(env["LD_PRELOAD"]).is_file() and "libpython" in env["LD_PRELOAD"]
    base = Path(env["PYTHONHOME"].split(os.pathsep)[0]) / "bin" / f"python{sys.version_info.major}.{sys.version_info.minor}"
    if not base.exists():
        pytest.skip(f"no base interpreter at {base}")
    # the base interpreter with exactly this environment finds numpy but not torsionchain
    clean = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON") and k != "VIRTUAL_ENV"}
    proc = subprocess.run(
        [str(base), "-c", "import numpy, importlib.util as u; print(numpy.__version__, "
                          "u.find_spec('torsionchain') is None)"],
        capture_output=True, text=True, env={**clean, **{k: v for k, v in env.items() if k != "LD_PRELOAD"}},
        timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split()[1] == "True"


# ================================================================== against the closed form
DAMPINGS = {
    "undamped": P,
    "positional": positional(),
    "mesh-only": dict(P, b12=2.0e4),        # non-proportional: complex modes
}


@pytest.mark.parametrize("damping", sorted(DAMPINGS))
def test_fixed_end_trapezoid_matches_transient_error(fmus, damping):
    params = DAMPINGS[damping]
    t = grid(1e-3, 8.0)
    res = simulate(fmus["fixed"], t, fixed_inputs(t), params)["out"]
    ch = chain_of(params)
    fx = ch.fixed_end()
    prof = trapezoid(10.0, 3.0)
    tr = transient_error(fx, prof, t)
    for s in (1, 2, 3):
        assert rel(res[f"theta{s}"], tr.theta[:, s - 1]) < 1e-9, s
        assert rel(res[f"dtheta{s}"], tr.theta_dot[:, s - 1]) < 1e-9, s
    M0 = fx.drive_torque(tr.theta[:, 0], tr.theta_dot[:, 0], prof.eps(t))
    assert rel(res["M0"], M0) < 1e-9
    loads = ch.link_forces(np.column_stack([np.zeros_like(t), tr.theta]),
                           np.column_stack([np.zeros_like(t), tr.theta_dot]))
    for j, n in enumerate(("T01", "F12", "T23")):
        assert rel(res[n], loads[:, j]) < 1e-9, n
    phi3 = prof.phi(t) + tr.theta[:, 2]
    assert rel(res["q3"], phi3 / I12) < 1e-12 and rel(res["err3"], tr.theta[:, 2] / I12) < 1e-9
    assert rel(res["w3"], (prof.w(t) + tr.theta_dot[:, 2]) / I12) < 1e-12
    assert np.array_equal(res["q0"], prof.phi(t)) and np.array_equal(res["err3_motor"], res["theta3"])


def _scipy_zoh(A, B, h, x0, U):
    """Exact ZOH propagation with scipy's expm (independent of the core's linalg.expm)."""
    from scipy.linalg import expm

    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A * h, B * h
    E = expm(M)
    Phi, G = E[:n, :n], E[:n, n:]
    X = [x0]
    for u in U[:-1]:
        X.append(Phi @ X[-1] + G @ u)
    return np.array(X)


def test_torque_default_experiment_matches_closed_form_and_scipy(fmus):
    from torsionchain.fmu import reference

    t = grid(1e-3, 8.0)
    times, M0l, _ = reference.torque_drive_levels()
    M0 = M0l[np.searchsorted(times, t, side="right") - 1]
    res = simulate(fmus["torque"], t, {"M0": M0, "Mc": np.zeros_like(t)})["out"]
    _, closed = reference.torque_default(t=t)                  # modal superposition (core's modes)
    for n in TORQUE_IO["output"]:
        if n in MODES:                  # the linear chain: every link always in contact, nothing sticks
            assert np.all(res[n] == (0 if n == "stuck3" else 1)), n
            continue
        assert rel(res[n], closed[n]) < 1e-9, n
    # an independent check of both: scipy expm on the free chain in absolute coordinates (eq 11);
    # there the rigid-body input gain is a tiny entry of a big exponential (~2e-9 relative error in
    # the speeds, ~5e-8 absolute), which also limits the deformation rates taken as differences
    ch = chain_of(P)
    A, B = ch.free().state_space()
    X = _scipy_zoh(A, B, 1e-3, np.zeros(8), np.column_stack([M0, np.zeros_like(t)]))
    assert rel(res["q0"], X[:, 0]) < 1e-8 and rel(res["w0"], X[:, 4]) < 1e-8
    for s in (1, 2, 3):
        assert rel(res[f"theta{s}"], X[:, s] - X[:, 0]) < 5e-8, s
        assert rel(res[f"dtheta{s}"], X[:, 4 + s] - X[:, 4]) < 2e-6, s


def test_shipped_reference_csv_reproduced(fmus, tmp_path):
    """The extra/ reference: closed form; the FMU reproduces it from the shipped inputs, also via fmpy."""
    from fmpy.util import read_csv

    from torsionchain.fmu import reference

    for key, model in (("fixed", "GearTrainFixedEnd"), ("torque", "GearTrainTorque")):
        with zipfile.ZipFile(fmus[key]) as z:
            z.extract(f"{LS_REF}/{model}_out.csv", tmp_path)
            z.extract(f"{LS_REF}/{model}_in.csv", tmp_path)
        out = read_csv(str(tmp_path / LS_REF / f"{model}_out.csv"))
        inp_csv = str(tmp_path / LS_REF / f"{model}_in.csv")
        inp = read_csv(inp_csv)
        t = out["time"]
        np.testing.assert_array_equal(t, grid(1e-3, 8.0))
        # one row per communication point (no time twice): the rows are the inputs at t
        np.testing.assert_array_equal(inp["time"], t)
        U = {n: inp[n] for n in inp.dtype.names if n != "time"}
        if key == "fixed":
            np.testing.assert_allclose(U["phi0"], trapezoid(10, 3).phi(t), rtol=1e-15, atol=1e-13)
            tr = transient_error(chain_of(P).fixed_end(), trapezoid(10, 3), t)
            assert rel(out["theta3"], tr.theta[:, 2]) < 1e-12
        res = simulate(fmus[key], t, U)["out"]        # outputs read after the inputs of t are set
        for n in out.dtype.names[1:]:
            if n not in reference.FEEDTHROUGH[model]:   # the reference records them before
                assert rel(res[n], out[n]) < 1e-9, (model, n)
        # a standard master: fmpy.simulate_fmu with the shipped input file (outputs without feedthrough)
        names = list(out.dtype.names[1:])           # every output, recorded as fmpy records
        r = run_job({"kind": "fmpy", "fmu": fmus[key], "start": 0.0, "stop": 8.0, "step": 1e-3,
                     "input_csv": inp_csv, "outputs": names})["out"]
        np.testing.assert_array_equal(r["time"], t)
        for n in names:
            assert rel(r[n], out[n]) < 1e-9, (model, "fmpy", n)


def test_static_deflection_under_constant_drag(fmus):
    """Rotor at rest, constant Mc, strong damping: the deformation settles to C^-1 M (static_error)."""
    lam = 1e-3                                  # b = lam c: first-mode decay ~ 66 1/s
    ch0 = chain_of(P)
    b = lam * ch0.c / ch0.link_factor**2
    params = dict(P, b01=b[0], b12=b[1], b23=b[2])
    Mc = -30.0
    ch = chain_of(params)
    st = static_error(ch.fixed_end(), np.array([0.0, 0.0, Mc / ch.ratio[3]]))
    t = np.concatenate([grid(0.5, 5.0), [1e6]])         # then one huge step
    fixed = simulate(fmus["fixed"], t, {"Mc": np.full_like(t, Mc)}, params)["out"]
    for s in (1, 2, 3):
        assert abs(fixed[f"theta{s}"][-2] / st.theta[s - 1] - 1) < 1e-9
        # scaling and squaring loses ~1e-12 * h relative (h = 1e6 s: 3e-5), but stays stable
        assert abs(fixed[f"theta{s}"][-1] / st.theta[s - 1] - 1) < 1e-4
    # link loads in equilibrium: T23 = Mc, F12 = Mc/rb2, T01 = Mc/i12, M0 = -Mc/i12
    assert fixed["T23"][-2] == pytest.approx(Mc, rel=1e-9)
    assert fixed["F12"][-2] == pytest.approx(Mc / P["rb2"], rel=1e-9)
    assert fixed["T01"][-2] == pytest.approx(Mc / I12, rel=1e-9)
    assert fixed["M0"][-2] == pytest.approx(-Mc / I12, rel=1e-9)
    # the torque FMU with the balancing drive torque settles to the same deformation
    torque = simulate(fmus["torque"], t, {"M0": np.full_like(t, -Mc / I12), "Mc": np.full_like(t, Mc)},
                      params)["out"]
    for s in (1, 2, 3):
        assert abs(torque[f"theta{s}"][-2] / st.theta[s - 1] - 1) < 1e-9
        assert abs(torque[f"theta{s}"][-1] / st.theta[s - 1] - 1) < 1e-4
    assert abs(torque["w0"][-2]) < 1e-12 and abs(torque["w0"][-1]) < 1e-6


def test_harmonic_steady_state_matches_harmonic_error(fmus):
    """M3 = -M30 + M31 sin(nu t), nu = 350, psi = 0.4: eq 24.  The FMU holds the input over a step;
    sampled at mid-step the hold error is (nu h)^2/24 (here 512 steps per period: 4.7e-6)."""
    nu, N = 350.0, 512
    params = positional(0.4, nu)
    fx = chain_of(params).fixed_end()
    he = harmonic_error(fx, Load(M30=10.0, M31=50.0, nu=nu))
    h = 2 * math.pi / nu / N
    t = np.arange(3 * N + 1) * h
    th0 = he.static + he.amplitude * np.sin(he.phase)        # start on the steady state
    dth0 = he.amplitude * nu * np.cos(he.phase)
    start = {**{f"theta{s}_start": th0[s - 1] for s in (1, 2, 3)},
             **{f"dtheta{s}_start": dth0[s - 1] for s in (1, 2, 3)}}
    Mc = I12 * (-10.0 + 50.0 * np.sin(nu * (t + h / 2)))
    res = simulate(fmus["fixed"], t, {"Mc": Mc}, {**params, **start})["out"]
    expected = he(t)
    for s in (1, 2, 3):
        err = np.max(np.abs(res[f"theta{s}"] - expected[:, s - 1])) / he.amplitude[s - 1]
        assert err < 1e-5, (s, err)


def test_torque_fmu_follows_motion_prescribed_to_fixed_end_fmu(fmus):
    """Drive GearTrainTorque with the M0 that GearTrainFixedEnd reports (sampled mid-step):
    the rotor follows the prescribed run-up and braking, the deformations agree."""
    h, T = 2e-4, 3.5
    tf = grid(h / 2, T)
    fixed = simulate(fmus["fixed"], tf, fixed_inputs(tf),
                     outputs=["M0", "theta1", "theta2", "theta3"])["out"]
    t = tf[::2]
    M0 = np.append(fixed["M0"][1::2], fixed["M0"][-1])
    torque = simulate(fmus["torque"], t, {"M0": M0, "Mc": np.zeros_like(t)},
                      outputs=["q0", "w0", "theta1", "theta2", "theta3"])["out"]
    prof = trapezoid(10.0, 3.0)
    assert rel(torque["q0"], prof.phi(t)) < 1e-8
    assert rel(torque["w0"], prof.w(t)) < 2e-5
    for s in (1, 2, 3):
        assert rel(torque[f"theta{s}"], fixed[f"theta{s}"][::2]) < 3e-3, s


# ================================================================== steps
@pytest.mark.parametrize("key", ["fixed", "torque"])
def test_results_do_not_depend_on_the_step(fmus, key):
    t1, t2 = grid(1e-3, 8.0), grid(1e-2, 8.0)

    def inputs(t):
        if key == "fixed":
            return fixed_inputs(t, Mc=-5.0)
        lv = np.array([33.0, -33.0, 0.0])
        return {"M0": lv[np.searchsorted([0, 3, 6], t, side="right") - 1], "Mc": np.full_like(t, -5.0)}

    params = positional()
    a = simulate(fmus[key], t1, inputs(t1), params)["out"]
    b = simulate(fmus[key], t2, inputs(t2), params)["out"]
    for n in a:
        if n in MODES:
            assert np.array_equal(a[n][::10], b[n]), n
            continue
        assert rel(a[n][::10], b[n]) < 1e-10, n


def test_huge_and_tiny_steps(fmus):
    # undamped, from an initial deformation: bounded, energy conserved over steps of 1e6 s
    start = {"theta1_start": 1e-5, "theta2_start": 3e-5, "theta3_start": -2e-5, "dtheta2_start": 0.01}
    t = np.array([0.0, 1e6, 2e6, 3e6, 3e6 + 1e-6])
    ch = chain_of(P)

    def energy(o, k):
        th = np.array([o[f"theta{s}"][k] for s in (1, 2, 3)])
        dth = np.array([o[f"dtheta{s}"][k] for s in (1, 2, 3)])
        fx = ch.fixed_end()
        return 0.5 * th @ fx.K @ th + 0.5 * dth @ fx.M @ dth

    fixed = simulate(fmus["fixed"], t, {}, start)["out"]
    E0 = energy(fixed, 0)
    for k in range(1, t.size):
        assert abs(energy(fixed, k) / E0 - 1) < 1e-4, k
    # the free chain: rotor turning at 1 rad/s, no torque; steps of 1e6 s (accuracy ~1e-12 * h)
    torque = simulate(fmus["torque"], t, {}, {"w0_start": 1.0})["out"]
    assert torque["q0"][1] == pytest.approx(1e6, rel=1e-5) and torque["w0"][3] == pytest.approx(1.0, rel=1e-5)
    torque = simulate(fmus["torque"], t, {}, {**start, "w0_start": 1.0})["out"]
    assert np.all(np.isfinite(np.column_stack(list(torque.values()))))
    assert torque["q0"][3] == pytest.approx(3e6, rel=1e-3)
    assert np.max(np.abs(torque["theta2"])) < 1e-3
    # one step of 1 ms == 1000 steps of 1 us
    t_fine = grid(1e-6, 1e-3)
    for key, ins in (("fixed", {"eps0": 10.0, "Mc": -30.0}), ("torque", {"M0": 40.0, "Mc": -30.0})):
        coarse = simulate(fmus[key], np.array([0.0, 1e-3]), {n: np.full(2, v) for n, v in ins.items()},
                          start)["out"]
        fine = simulate(fmus[key], t_fine, {n: np.full(t_fine.size, v) for n, v in ins.items()},
                        start)["out"]
        for s in (1, 2, 3):
            assert fine[f"theta{s}"][-1] == pytest.approx(coarse[f"theta{s}"][-1], rel=1e-9, abs=1e-15)


# ================================================================== instances and state
def test_two_instances_in_one_process(fmus):
    t = grid(1e-3, 1.0)
    prm_b = dict(positional(), J3=30.0, c12=5e8)
    M0 = np.where(t < 0.5, 40.0, -40.0)
    specs = [
        {"fmu": fmus["torque"], "inputs": {"M0": M0, "Mc": np.zeros_like(t)}},
        {"fmu": fmus["torque"], "params": prm_b, "inputs": {"M0": M0, "Mc": np.full_like(t, -20.0)}},
        {"fmu": fmus["fixed"], "inputs": fixed_inputs(t, tp=0.5)},
    ]
    both = run_job({"kind": "lockstep", "t": t, "instances": specs})["out"]
    for spec, res in zip(specs, both):
        solo = simulate(spec["fmu"], t, spec["inputs"], spec.get("params"))["out"]
        for n in solo:
            np.testing.assert_array_equal(res[n], solo[n], err_msg=n)
    assert not np.array_equal(both[0]["theta3"], both[1]["theta3"])


@pytest.mark.parametrize("key", ["fixed", "torque"])
def test_state_get_set_and_serialize_in_fresh_process_bit_identical(fmus, key):
    # steps that differ in the last bit (k*h), then a new step size: the discretization cache matters
    t = np.concatenate([grid(1e-3, 0.6), 0.6 + grid(2e-3, 0.4)[1:]])
    ins = fixed_inputs(t, tp=0.25, Mc=-7.0) if key == "fixed" else \
        {"M0": np.where(t < 0.3, 50.0, -20.0), "Mc": np.full_like(t, -7.0)}
    params = dict(positional(), theta2_start=1e-6)
    split = 400
    res = run_job({"kind": "state", "fmu": fmus[key], "t": t, "inputs": ins, "params": params,
                   "split": split})
    assert res["restored"] == res["at_k"]
    assert res["bytes"] == res["bytes_again"]                  # deterministic serialization
    for n in res["A"]:
        np.testing.assert_array_equal(res["B"][n], res["A"][n], err_msg=n)
        np.testing.assert_array_equal(res["C"][n], res["A"][n], err_msg=n)
    fresh = run_job({"kind": "restore", "fmu": fmus[key], "t": t, "inputs": ins, "split": split,
                     "bytes": res["bytes"]})
    assert fresh["restored"] == res["at_k"]
    for n in res["A"]:
        np.testing.assert_array_equal(fresh["D"][n], res["A"][n], err_msg=n)
    # and the continued run is the uninterrupted one
    full = simulate(fmus[key], t, ins, params)["out"]
    for n in full:
        np.testing.assert_array_equal(full[n][split + 1:], res["A"][n], err_msg=n)


# ================================================================== bad input
def _msgs(case, min_status=0):
    return [m for (_, st, _, m) in case["logs"] if st >= min_status]


@pytest.mark.parametrize("key", ["fixed", "torque"])
def test_bad_parameters_fail_initialization_with_the_variable_named(fmus, key):
    bad = [("J0", -1.0), ("J2", 0.0), ("c12", float("nan")), ("b23", -1e-3), ("rb1", float("inf")),
           ("theta2_start", float("nan"))]
    if key == "torque":
        bad.append(("w0_start", float("inf")))
    cases = [{"fmu": fmus[key], "actions": [["init", {n: v}, {}], ["step", 0.0, 1e-3]]} for n, v in bad]
    cases.append({"fmu": fmus[key], "actions": [["init", {}, {}], ["step", 0.0, 1e-3]]})
    res = run_job({"kind": "actions", "cases": cases})["cases"]
    for (name, value), case in zip(bad, res):
        (_, st_init, _), (_, st_step, _) = case["actions"]
        assert st_init >= 3, (name, st_init)            # pythonfmu 0.7.0: fmi2Fatal (no fmi2Error path)
        assert st_step >= 2
        errors = [m for (_, st, cat, m) in case["logs"] if st == 3 and cat == "logStatusError"]
        assert any(f"{name} = {value!r}" in m for m in errors), case["logs"]
    # the process is healthy afterwards: a good instance initializes and steps
    assert [a[1] for a in res[-1]["actions"]] == [0, 0]


@pytest.mark.parametrize("key", ["fixed", "torque"])
def test_nan_input_and_nonpositive_steps_are_discarded(fmus, key):
    u = "eps0" if key == "fixed" else "M0"
    f = fmus[key]
    nan, inf = float("nan"), float("inf")
    cases = [
        {"fmu": f, "actions": [["init", {}, {u: 10.0}], ["step", 0.0, 1e-3], ["get", ["theta1"]]]},
        {"fmu": f, "actions": [["init", {}, {}], ["set", {u: nan}], ["step", 0.0, 1e-3],
                               ["set", {u: inf}], ["step", 0.0, 1e-3],
                               ["set", {u: 10.0}], ["step", 0.0, 1e-3], ["get", ["theta1"]]]},
        {"fmu": f, "actions": [["init", {}, {}], ["step", 0.0, 0.0], ["step", 0.0, -1e-3],
                               ["step", 0.0, nan], ["step", 0.0, inf], ["step", 0.0, 1e-3]]},
        {"fmu": f, "actions": [["init", {}, {}], ["set", {"J0": 5.0}], ["get", ["J0"]],
                               ["set", {"theta1": 1.0}], ["getvr", [9999]]]},
        {"fmu": f, "actions": [["step", 0.0, 1e-3]]},                           # before initialization
        {"fmu": f, "actions": [["init", {}, {}], ["terminate"], ["step", 0.0, 1e-3]]},
    ]
    clean, nan_case, steps, misuse, early, term = run_job({"kind": "actions", "cases": cases})["cases"]
    st = [a[1] for a in nan_case["actions"]]
    assert st == [0, 0, 2, 0, 2, 0, 0, 0]                 # discard, discard, then recovers
    assert nan_case["actions"][-1][2] == clean["actions"][-1][2]   # the discarded steps changed nothing
    errs = _msgs(nan_case, 2)                             # a discard's reason: status fmi2Discard
    assert any(f"{u} = nan" in m for m in errs) and any(f"{u} = inf" in m for m in errs)
    assert [a[1] for a in steps["actions"]] == [0, 2, 2, 2, 2, 0]
    assert sum("step size must be > 0" in m for m in _msgs(steps, 2)) == 4
    (_, s0, _), (_, s1, _), (_, s2, v2), (_, s3, _), (_, s4, _) = misuse["actions"]
    # fixed parameter / output after init: refused, fmi2Fatal (pythonfmu cannot return fmi2Error: the status agrees with the log)
    assert (s0, s1, s2, s3) == (0, 4, 0, 4) and v2 == [P["J0"]]
    assert s4 == 4                                                          # invalid vr: fmi2Fatal
    m = " ".join(_msgs(misuse, 3))
    assert "fixed after initialization" in m and "is an output" in m and "invalid value reference" in m
    assert early["actions"][0][1] == 2 and term["actions"][-1][1] == 2


def test_log_categories_are_honoured(fmus):
    acts = [["init", {}, {}], ["step", 0.0, -1.0]]
    cases = [{"fmu": fmus["fixed"], "actions": acts},
             {"fmu": fmus["fixed"], "actions": acts, "categories": ["logStatusDiscard"]},
             {"fmu": fmus["fixed"], "actions": acts, "logging": False}]
    every, errors_only, silent = run_job({"kind": "actions", "cases": cases})["cases"]
    assert {c for (_, _, c, _) in every["logs"]} == {"logInfo", "logStatusDiscard"}
    assert {(s, c) for (_, s, c, _) in errors_only["logs"]} == {(2, "logStatusDiscard")}
    assert silent["logs"] == []
    assert all(a[1] == b[1] for a, b in zip(every["actions"], silent["actions"]))


def test_corrupted_or_foreign_state_bytes_are_refused(fmus):
    f, g = fmus["fixed"], fmus["torque"]
    res = run_job({"kind": "actions", "cases": [
        {"fmu": f, "actions": [["init", {}, {"eps0": 5.0}], ["step", 0.0, 1e-3], ["serialize"]]},
        {"fmu": g, "actions": [["init", {}, {}], ["serialize"]]},
    ]})["cases"]
    good, foreign = res[0]["actions"][-1][2], res[1]["actions"][-1][2]
    assert good.startswith(b"TCFMUST1")
    flipped = bytearray(good)
    flipped[60] ^= 0x01
    bad = {"flipped": bytes(flipped), "truncated": good[:-7], "garbage": b"hello world",
           "empty-payload": good[:40], "foreign": foreign}
    cases = [{"fmu": f, "actions": [["init", {}, {}], ["deserialize_set", data]]} for data in bad.values()]
    cases.append({"fmu": f, "actions": [["init", {}, {}], ["deserialize_set", good], ["get", ["theta1"]],
                                        ["step", 0.001, 1e-3]]})
    out = run_job({"kind": "actions", "cases": cases})["cases"]
    for (what, _), case in zip(bad.items(), out):
        assert case["actions"][1][1] >= 3, what
        assert _msgs(case, 3), what
    assert "checksum" in " ".join(_msgs(out[0], 3))
    assert "belongs to 'GearTrainTorque'" in " ".join(_msgs(out[4], 3))
    assert [a[1] for a in out[-1]["actions"]] == [0, 0, 0, 0] and out[-1]["actions"][2][2][0] != 0.0


# ================================================================== isolation
def test_fmus_run_without_torsionchain_installed_using_their_bundled_runtime(fmus):
    t = grid(1e-3, 0.5)
    ins = fixed_inputs(t, tp=0.2)
    iso = simulate(fmus["fixed"], t, ins, isolated=True)
    assert iso["torsionchain_importable"] is False
    rt = {n: p for n, p in iso["modules"].items() if n.startswith("_tc_rt_")}
    assert rt and all("/resources/_tc_rt_" in p for p in rt.values())
    assert not any(n.startswith("torsionchain") for n in iso["modules"])
    # a host that already imported torsionchain itself: the FMU still runs its bundled copy
    normal = simulate(fmus["fixed"], t, ins, preimport=["torsionchain.stepper", "torsionchain.chain"])
    assert normal["torsionchain_importable"] is True
    assert "torsionchain.stepper" in normal["modules"]
    assert {n: p for n, p in normal["modules"].items() if n.startswith("_tc_rt_")}.keys() == rt.keys()
    assert all("/resources/_tc_rt_" in p for n, p in normal["modules"].items() if n.startswith("_tc_rt_"))
    for n in normal["out"]:
        np.testing.assert_array_equal(iso["out"][n], normal["out"][n])
    info = [m for (_, _, c, m) in iso["logs"] if c == "logInfo" and "runtime" in m]
    assert info and "/resources/_tc_rt_" in info[0]
    iso_t = simulate(fmus["torque"], t, {"M0": np.full_like(t, 10.0)}, isolated=True)
    assert iso_t["torsionchain_importable"] is False and iso_t["out"]["q0"][-1] > 0
