"""FMUs of the user's own gear train: names, runtime models, built FMUs, bad trains.

References: the core's modal analysis (eigh of the reduced chain) for the frequencies, Duhamel's
integral in closed form (:func:`torsionchain.response.transient_error`, eq 26) for the fixed-end
run-up, modal superposition with exact step responses
(:func:`torsionchain.fmu.reference.free_step_response`) for the torque-driven one, the four-mass
models for the special case of the four-mass layout.  Every FMU is built and run in fresh
processes (:func:`torsionchain.fmu.train_build.build_specs_child`, :func:`torsionchain.hosts.run_fmpy`).
"""
from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from torsionchain.chain import Chain
from torsionchain.fmu.model import FixedEndModel, TorqueModel
from torsionchain.fmu.reference import free_step_response
from torsionchain.fmu.model import make_models
from torsionchain.fmu.spec import TrainSpec, default_names, train_variable_names
from torsionchain.fmu.train_build import build_train_fmus, torque_runup
from torsionchain.fmu.train_config import read_train_file
from torsionchain.modal import modal_analysis
from torsionchain.params import GearTrain, Link, ParameterError
from torsionchain.presets import PAPER_PHYSICAL
from torsionchain.profiles import trapezoid
from torsionchain.response import transient_error
from torsionchain.validation.train_campaign import fmu_frequencies, proportional

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


# ----------------------------------------------------------------------------- random trains
@st.composite
def trains(draw, min_bodies=2, max_bodies=12):
    """Physical trains: log-uniform inertias, shafts and meshes mixed, random base radii, b = lam_s c_s."""
    n = draw(st.integers(min_bodies, max_bodies))
    logu = lambda lo, hi: 10.0 ** draw(st.floats(lo, hi))  # noqa: E731
    J = [logu(-3, 0) for _ in range(n)]
    links = []
    for _ in range(n - 1):
        lam = draw(st.sampled_from([0.0, 1e-6, 1e-5]))
        if draw(st.booleans()):
            c = logu(3, 6)
            links.append(Link("shaft", c, lam * c))
        else:
            c = logu(7, 9)
            rin = draw(st.floats(0.01, 0.1))
            links.append(Link("mesh", c, lam * c, rin, rin * draw(st.floats(0.5, 4.0))))
    return GearTrain(tuple(J), tuple(links))


def _spread_ok(train) -> bool:
    k = modal_analysis(Chain.from_train(train).fixed_end()).k
    return k[-1] / k[0] < 2e3


def _step_model(model_cls, values, inputs, t, outputs):
    """Run a runtime model over the grid ``t`` with ``inputs[name][k]`` held over step k."""
    m = model_cls()
    m.setup(float(t[0]))
    for k, v in values.items():
        m.set(k, v)
    m.enter_initialization()
    m.exit_initialization()
    rec = np.empty((t.size, len(outputs)))
    for k in range(t.size):
        for n, u in inputs.items():
            m.set(n, u[k])
        if k == 0:
            o = m.outputs()
            rec[0] = [o[x] for x in outputs]
        if k + 1 < t.size:
            ok, msgs = m.step(float(t[k]), float(t[k + 1] - t[k]))
            assert ok, msgs
            o = m.outputs()
            rec[k + 1] = [o[x] for x in outputs]
    return rec


def _rel(a, ref):
    return float(np.max(np.abs(a - ref)) / np.max(np.abs(ref)))


# ----------------------------------------------------------------------------- names
def test_default_names_and_the_four_mass_special_case():
    tr = GearTrain.four_mass(**PAPER_PHYSICAL)
    nm = train_variable_names(tr)
    assert nm.bodies == ("b0", "b1", "b2", "b3") and nm.links == ("l01", "l12", "l23")
    assert default_names(11).links[0] == "l0_1"
    M = make_models(TrainSpec.from_train(tr, name="Paper"))
    # the four-mass names with the separator dropped and bodies 0..3, links 01, 12, 23 (module docstring)
    for variant, old in (("Torque", TorqueModel), ("FixedEnd", FixedEndModel)):
        mapped = [v.name.replace("_b", "").replace("_l", "").replace("rb_in12", "rb1").replace("rb_out12", "rb2")
                  for v in M[variant].variables()]
        # same order: the same value references, up to the backlash and friction links, last in both, whose
        # names (and order) differ: backlash_l01/l12/l23, Mf_b3 .., contact_l01 .., stuck_b3 there
        n = len(old.LINK_PARAMETERS + old.LATE_OUTPUTS)
        assert mapped[:-n] == [v.name for v in old.variables()][:-n]
        units = [(v.unit, v.causality) for v in M[variant].variables()]
        assert units[:-n] == [(v.unit, v.causality) for v in old.variables()][:-n]
        assert mapped[-n:] == ["backlash01", "backlash12", "backlash23", "Mf3", "bv3", "Mst3",
                               "contact01", "contact12", "contact23", "stuck3"]


@pytest.mark.parametrize("bodies, links, field", [
    (["motor", "motor", "c", "d"], None, "body[1].name"),       # duplicate
    (["motor", "1x", "c", "d"], None, "body[1].name"),          # not an identifier
    (["motor", "a.b", "c", "d"], None, "body[1].name"),         # structured-name character
    (["a", "c", "c_start", "d"], None, "body[2].name"),         # theta_c_start twice
    (None, ["s", "s", "t"], "link[1].name"),                    # duplicate
])
def test_bad_names_raise_naming_the_field(bodies, links, field):
    tr = GearTrain.four_mass(**PAPER_PHYSICAL)
    with pytest.raises(ParameterError) as e:
        train_variable_names(tr, {"bodies": bodies, "links": links})
    assert e.value.field == field and "\n" not in str(e.value)


def test_four_mass_layout_equals_the_four_mass_models_bit_for_bit():
    p = dict(PAPER_PHYSICAL, b01=10.0, b12=1e4, b23=50.0)
    M = make_models(TrainSpec.from_train(GearTrain.four_mass(**p), name="Paper"))
    t = np.arange(301) * 1e-3
    for new, old, ins, pairs in (
            (M["Torque"], TorqueModel, {"M0": 300.0 + 0 * t, "Mc": -100.0 + 0 * t},
             [("q_b3", "q3"), ("w_b2", "w2"), ("theta_b3", "theta3"), ("F_l12", "F12"), ("err_b3", "err3")]),
            (M["FixedEnd"], FixedEndModel, {"eps0": 10.0 + 0 * t, "Mc": -100.0 + 0 * t, "phi0": t, "w0": 1 + 0 * t},
             [("M0", "M0"), ("q_b3", "q3"), ("T_l23", "T23"), ("err_b3_motor", "err3_motor")])):
        a = _step_model(new, {}, ins, t, [x for x, _ in pairs])
        b = _step_model(old, {k: p[k] for k in ("b01", "b12", "b23")}, ins, t, [y for _, y in pairs])
        assert np.array_equal(a, b)


# ----------------------------------------------------------------------------- runtime models
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(trains())
def test_runtime_models_against_the_core(train):
    """Free-vibration frequencies = eigh of the reduced chain; fixed-end run-up = eq 26 to 1e-9."""
    assume(_spread_ok(train))
    M = make_models(TrainSpec.from_train(train, name="T"))
    b = train_variable_names(train).bodies
    ch = Chain.from_train(train)
    # run-up and braking on a 1 ms grid, switching at 20 and 40 ms
    prof = trapezoid(10.0, 0.02)
    t = np.arange(61) * 1e-3
    th_names = [f"theta_{x}" for x in b[1:]]
    rec = _step_model(M["FixedEnd"], {}, {"eps0": prof.eps(t), "phi0": prof.phi(t), "w0": prof.w(t),
                                         "Mc": 0 * t}, t, th_names)
    ref = transient_error(ch.fixed_end(), prof, t).theta
    assert _rel(rec, ref) <= 1e-9
    # undamped free vibration of the torque model
    ch0 = Chain.from_train(proportional(train, 0.0))
    kf = modal_analysis(ch0.free()).k[1:]
    h = 0.5 / kf[-1]
    n = int(min(4e4, max(40 * len(kf), np.ceil(8.0 / (kf[0] * h)))))
    rng = np.random.default_rng(len(b))
    vals = {f"b_{lk}": 0.0 for lk in train_variable_names(train).links}
    vals.update({f"theta_{x}_start": float(rng.uniform(-1, 1)) * 1e-3 for x in b[1:]})
    vals.update({f"dtheta_{x}_start": float(rng.uniform(-1, 1)) * 1e-3 * kf[-1] for x in b[1:]})
    tt = np.arange(n + 1) * h
    outs = th_names + [f"dtheta_{x}" for x in b[1:]]
    rec = _step_model(M["Torque"], vals, {"M0": 0 * tt, "Mc": 0 * tt}, tt, outs)
    resp = {k: rec[:, i] for i, k in enumerate(outs)}
    wf = fmu_frequencies(resp, th_names, outs[len(th_names):], h)
    assert np.max(np.abs(wf - kf) / kf) <= 1e-7


@settings(max_examples=15, deadline=None)
@given(trains(max_bodies=8))
def test_torque_runup_closed_forms_agree(train):
    """The complex-mode closed form of the torque-driven run-up (the Torque FMU's reference) equals
    modal superposition of the undamped-mode form for proportional damping, and the runtime model."""
    tr = proportional(train, 1e-5)
    ch = Chain.from_train(tr)
    t = np.arange(81) * 1e-3
    times, M0 = np.array([0.0, 0.02, 0.04]), float(np.sum(ch.J)) * np.array([10.0, -10.0, 0.0])
    a = torque_runup(ch, t, times, M0, np.zeros(3))
    b = free_step_response(ch, times, M0, np.zeros(3), t)
    assert _rel(a[1], b[1]) <= 1e-9 and _rel(a[0], b[0]) <= 1e-9
    spec = TrainSpec.from_train(tr, name="T")
    bodies = spec.bodies
    idx = np.searchsorted(times, t, side="right") - 1
    rec = _step_model(make_models(spec)["Torque"], {}, {"M0": M0[idx], "Mc": 0 * t}, t,
                      [f"theta_{x}" for x in bodies[1:]])
    assert _rel(rec, a[1]) <= 1e-9


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(trains())
def test_model_descriptions_validate(tmp_path, train):
    """fmpy's schema, variable-name and model-structure checks on the description of random trains."""
    read_model_description = pytest.importorskip("fmpy.model_description").read_model_description
    from torsionchain.fmu.description import model_description_xml

    for variant, model in make_models(TrainSpec.from_train(train, name="Rnd")).items():
        p = tmp_path / f"{variant}.xml"
        p.write_text(model_description_xml(model))
        md = read_model_description(str(p), validate=True, validate_variable_names=True,
                                    validate_model_structure=True)
        assert len(md.modelVariables) == len(model.variables())
        units = {v.name: v.unit for v in md.modelVariables}
        assert all(units[f"J_{b}"] == "kg.m2" for b in model.SPEC.bodies)


def test_state_round_trip_and_parameter_errors():
    tf = read_train_file(EXAMPLES / "two_stage_reducer.toml")
    M = make_models(TrainSpec.from_train(tf.train, tf.names, "R"))["Torque"]
    m = M()
    m.setup(0.0)
    m.enter_initialization()
    m.exit_initialization()
    m.set("M0", 5.0)
    for k in range(10):
        m.step(k * 1e-3, 1e-3)
    s = M.from_bytes(M.to_bytes(m.snapshot()))
    m2 = M()
    m2.restore(s)
    m.step(0.01, 1e-3)
    m2.step(0.01, 1e-3)
    assert m.outputs() == m2.outputs()
    bad = M()
    bad.set("J_hub", 0.0)
    bad.enter_initialization()
    with pytest.raises(ParameterError) as e:
        bad.exit_initialization()
    assert e.value.field == "J_hub"
    bad = M()
    bad.set("rb_in_stage1", -1.0)
    bad.enter_initialization()
    with pytest.raises(ParameterError, match="rb_in_stage1"):
        bad.exit_initialization()


# ----------------------------------------------------------------------------- bad files
_GOOD = """
[train]
J = [0.1, 0.01, 0.5]
names = ["motor", "pinion", "wheel"]
[[train.link]]
name = "shaft1"
bodies = ["motor", "pinion"]
kind = "shaft"
stiffness = 1e4
[[train.link]]
name = "mesh1"
bodies = ["pinion", "wheel"]
kind = "mesh"
stiffness = 1e8
rb_in = 0.02
rb_out = 0.06
"""

BAD = [
    ("mesh without radii", ("rb_in = 0.02\n", ""), "train.link[1].rb_in"),
    ("link to an unknown body", ('bodies = ["pinion", "wheel"]', 'bodies = ["pinion", "gear"]'),
     "train.link[1].bodies"),
    ("cycle", ('bodies = ["pinion", "wheel"]', 'bodies = ["pinion", "motor"]'), "train.link[1].bodies"),
    ("duplicate body names", ('"pinion", "wheel"]\n[[', '"pinion", "pinion"]\n[['), "train.names[2]"),
    ("duplicate link names", ('name = "mesh1"', 'name = "shaft1"'), "train.link[1].name"),
    ("zero inertia", ("J = [0.1, 0.01, 0.5]", "J = [0.1, 0.0, 0.5]"), "train.J[1]"),
]


def _bad_file(tmp_path, old_new) -> Path:
    old, new = old_new
    assert old in _GOOD
    p = tmp_path / "bad.toml"
    p.write_text(_GOOD.replace(old, new, 1))
    return p


@pytest.mark.parametrize("what, edit, field", BAD, ids=[b[0] for b in BAD])
def test_bad_trains_one_line_naming_the_field(tmp_path, what, edit, field):
    p = _bad_file(tmp_path, edit)
    with pytest.raises(ParameterError) as e:
        read_train_file(p)
    assert e.value.field == field, str(e.value)
    assert "\n" not in str(e.value)
    with pytest.raises(ParameterError) as e2:          # the builder: before anything is built
        build_train_fmus(p, "Bad", tmp_path / "out")
    assert e2.value.field == field
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").glob("*.fmu"))


def test_bad_train_command_line_prints_one_line(tmp_path):
    p = _bad_file(tmp_path, BAD[0][1])
    proc = subprocess.run([sys.executable, "-m", "torsionchain.fmu.train_build", "--params", str(p),
                           "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "train.link[1].rb_in" in lines[0]


# ----------------------------------------------------------------------------- built FMUs
def _fmu_trains():
    """Three random trains (a fixed seed, 3, 7 and 12 bodies) and their specs."""
    rng = np.random.default_rng(1616)
    out = []
    for n in (3, 7, 12):
        while True:
            links = []
            for s in range(n - 1):
                if s % 2 == 0 or rng.random() < 0.3:
                    c = 10 ** rng.uniform(3, 6)
                    links.append(Link("shaft", c, 1e-5 * c))
                else:
                    c = 10 ** rng.uniform(7, 9)
                    rin = rng.uniform(0.01, 0.1)
                    links.append(Link("mesh", c, 1e-5 * c, rin, rin * rng.uniform(0.5, 4)))
            tr = GearTrain(tuple(10 ** rng.uniform(-3, 0, n)), tuple(links))
            if _spread_ok(tr):
                break
        out.append(TrainSpec.from_train(tr, name=f"Random{n}"))
    return out


@pytest.fixture(scope="session")
def train_fmus(tmp_path_factory):
    """The FMUs of the three random trains, built in one fresh process."""
    pytest.importorskip("pythonfmu")
    pytest.importorskip("fmpy")
    from torsionchain.hosts.isolated import run_isolated

    specs = _fmu_trains()
    out = tmp_path_factory.mktemp("train_fmus")
    res = run_isolated("torsionchain.fmu.train_build:build_specs_child",
                       {"specs": [s.to_dict() for s in specs], "out_dir": str(out)}, timeout=600)
    return [(s, {Path(p).stem.rsplit("_", 1)[1]: Path(p) for p in paths}) for s, paths in zip(specs, res["paths"])]


def test_built_fmus_validate_and_describe_the_train(train_fmus):
    from fmpy.validation import validate_fmu

    for spec, fmus in train_fmus:
        for variant, path in fmus.items():
            assert path.name == f"{spec.name}_{variant}.fmu"
            assert validate_fmu(str(path)) == []
            with zipfile.ZipFile(path) as z:
                root = ET.fromstring(z.read("modelDescription.xml"))
                names = {sv.get("name"): sv for sv in root.iter("ScalarVariable")}
                assert any(n.startswith(f"extra/org.fmi-standard.fmi-ls-ref/{spec.name}_{variant}_out")
                           for n in z.namelist())
            assert root.get("modelName") == f"{spec.name}_{variant}"
            for b in spec.bodies:
                assert names[f"J_{b}"].find("Real").get("unit") == "kg.m2"
                assert names[f"q_{b}"].find("Real").get("unit") == "rad"
            for lk, kind in zip(spec.links, spec.kinds):
                assert (f"T_{lk}" if kind == "shaft" else f"F_{lk}") in names
                assert names[f"c_{lk}"].find("Real").get("unit") == ("N.m/rad" if kind == "shaft" else "N/m")
            assert f"err_{spec.bodies[-1]}" in names
            if variant == "FixedEnd":      # M0 depends directly on eps0 (eq 13)
                vr = {sv.get("name"): i + 1 for i, sv in enumerate(root.iter("ScalarVariable"))}
                outs = {u.get("index"): u.get("dependencies") for u in root.find("ModelStructure/Outputs")}
                assert outs[str(vr["M0"])].split() == [str(vr["eps0"])]


def test_fmu_frequencies_and_runup(train_fmus):
    from torsionchain.hosts import run_fmpy

    for spec, fmus in train_fmus:
        train = spec.train()
        b = spec.bodies
        th = [f"theta_{x}" for x in b[1:]]
        dth = [f"dtheta_{x}" for x in b[1:]]
        # free vibration of the undamped Torque FMU
        ch0 = Chain.from_train(proportional(train, 0.0))
        kf = modal_analysis(ch0.free()).k[1:]
        h = 0.5 / kf[-1]
        n = int(min(4e4, max(40 * len(kf), np.ceil(8.0 / (kf[0] * h)))))
        rng = np.random.default_rng(3)
        par = {f"b_{lk}": 0.0 for lk in spec.links}
        par.update({f"theta_{x}_start": float(rng.uniform(-1, 1)) * 1e-3 for x in b[1:]})
        par.update({f"dtheta_{x}_start": float(rng.uniform(-1, 1)) * 1e-3 * kf[-1] for x in b[1:]})
        r = run_fmpy(fmus["Torque"], outputs=th + dth, stop_time=n * h, step_size=h, parameters=par)
        wf = fmu_frequencies(r, th, dth, h)
        assert np.max(np.abs(wf - kf) / kf) <= 1e-7
        # run-up and braking, the FixedEnd FMU vs eq 26
        prof = trapezoid(10.0, 0.05)
        t = np.arange(151) * 1e-3
        r = run_fmpy(fmus["FixedEnd"], outputs=th, stop_time=0.15, step_size=1e-3,
                     input_table={"time": t, "phi0": prof.phi(t), "w0": prof.w(t), "eps0": prof.eps(t),
                                  "Mc": 0 * t})
        ref = transient_error(Chain.from_train(train).fixed_end(), prof, t).theta
        assert _rel(np.column_stack([r[x] for x in th]), ref) <= 1e-9


def test_fmu_reports_a_bad_parameter_by_name(train_fmus):
    """A zero inertia: fmi2ExitInitializationMode fails and the FMU's log names the variable."""
    from fmu_helpers import run_job

    spec, fmus = train_fmus[0]
    name = f"J_{spec.bodies[1]}"
    res = run_job({"kind": "simulate", "fmu": str(fmus["FixedEnd"]), "t": [0.0],
                   "params": {name: 0.0}, "outputs": [f"q_{spec.bodies[-1]}"]})
    assert res["init_status"] != 0
    text = " ".join(str(m) for m in res["logs"])
    assert f"invalid parameter: {name} = 0.0: must be > 0" in text


def test_fmu_state_get_set_serialize(train_fmus):
    """fmi2GetFMUstate / SetFMUstate / (De)SerializeFMUstate continue the run bit for bit."""
    from fmu_helpers import run_job

    spec, fmus = train_fmus[1]
    t = np.arange(41) * 1e-3
    outs = [f"theta_{spec.bodies[-1]}", f"q_{spec.bodies[-1]}", "M0"]
    res = run_job({"kind": "state", "fmu": str(fmus["FixedEnd"]), "t": t.tolist(), "split": 20, "outputs": outs,
                   "inputs": {"eps0": [10.0] * 41, "phi0": (5 * t**2).tolist(), "w0": (10 * t).tolist(),
                              "Mc": [-1.0] * 41}})
    assert res["at_k"] == res["restored"]
    for k in ("B", "C"):
        assert all(np.array_equal(res["A"][n], res[k][n]) for n in outs)
    assert res["bytes"] == res["bytes_again"]


# ----------------------------------------------------------------------------- links (backlash, friction)
GAP = 2e-5                                          # [m] in every mesh


def _reducer():
    from torsionchain.fmu.train_build import spec_from_file

    return spec_from_file(Path(__file__).resolve().parents[1] / "examples" / "two_stage_reducer.toml")


def test_four_mass_train_with_links_equals_the_four_mass_fmu():
    """The links of a train FMU are the four-mass FMU's under other names (backlash_l12 = backlash, ...)."""
    p = dict(PAPER_PHYSICAL, b01=10.0, b12=1e4, b23=50.0)
    M = make_models(TrainSpec.from_train(GearTrain.four_mass(**p), name="Paper"))
    t = np.arange(301) * 1e-3
    prof = trapezoid(10.0, 0.1, 0.2)
    ins = {"eps0": prof.eps(t), "Mc": -5.0 + 0 * t, "phi0": prof.phi(t), "w0": prof.w(t)}
    links = dict(backlash=1e-4, backlash23=1e-3, Mf=5.0, Mst=8.0)
    new = dict(backlash_l12=1e-4, backlash_l23=1e-3, Mf_b3=5.0, Mst_b3=8.0)
    a = _step_model(M["FixedEnd"], new, ins, t, ["theta_b3", "F_l12", "M0", "contact_l12", "stuck_b3"])
    b = _step_model(FixedEndModel, dict({k: p[k] for k in ("b01", "b12", "b23")}, **links), ins, t,
                    ["theta3", "F12", "M0", "mesh_contact", "stuck3"])
    assert np.array_equal(a, b) and set(a[:, 3]) == {-1.0, 0.0, 1.0}


@pytest.mark.parametrize("variant", ["FixedEnd", "Torque"])
def test_train_drive_that_never_reverses_is_the_linear_train_shifted_by_its_half_gaps(variant):
    """The two-stage reducer with a gap in both meshes, started at rest on the drive flanks: a run-up
    that never reverses keeps both meshes closed, and theta_s is the linear train's shifted by the half
    gaps (b/2)/d of the meshes between the rotor and body s (closed form)."""
    spec = _reducer()
    M = make_models(spec)[variant]
    ch = Chain.from_train(spec.train())
    g = np.where(np.array(spec.kinds) == "mesh", 0.5 * GAP / ch.link_factor, 0.0)
    shift = -np.cumsum(g)                             # theta of bodies 1..N
    bodies = spec.bodies[1:]
    starts = {f"theta_{b}_start": float(shift[s]) for s, b in enumerate(bodies)}
    gaps = {f"backlash_{l}": GAP for l, k in zip(spec.links, spec.kinds) if k == "mesh"}
    t = np.arange(201) * 1e-3
    if variant == "FixedEnd":
        prof = trapezoid(20.0, 1.0, 2.0)
        ins = {"eps0": prof.eps(t), "Mc": -2.0 + 0 * t, "phi0": prof.phi(t), "w0": prof.w(t)}
    else:
        ins = {"M0": 2.0 + 0 * t, "Mc": -2.0 + 0 * t}
    names = [f"theta_{b}" for b in bodies] + [f"contact_{l}" for l in spec.links]
    lin = _step_model(M, {}, ins, t, names)
    nl = _step_model(M, dict(starts, **gaps), ins, t, names)
    n = len(bodies)
    th_lin, th_nl = lin[:, :n], nl[:, :n]
    assert np.all(nl[1:, n:][:, np.array(spec.kinds) == "mesh"] == -1)
    assert np.max(np.abs(th_nl - (th_lin + shift))) <= 1e-9 * np.max(np.abs(th_lin))


def test_built_train_fmu_runs_its_links_through_fmpy(train_fmus):
    """A built random train (7 bodies) with a gap in each link and stiction on the last body, run by
    fmpy: every step accepted, the Integer mode outputs read, events logged, the state continues
    bit for bit after a serialized round trip."""
    from fmu_helpers import run_job

    spec, fmus = train_fmus[1]
    last = spec.bodies[-1]
    params = {f"backlash_{l}": (GAP if k == "mesh" else 1e-3) for l, k in zip(spec.links, spec.kinds)}
    params.update({f"Mf_{last}": 0.05, f"Mst_{last}": 0.1})
    t = np.arange(101) * 1e-3
    prof = trapezoid(50.0, 0.05, 0.1)
    job = {"kind": "state", "fmu": str(fmus["FixedEnd"]), "t": t, "split": 50, "params": params,
           "inputs": {"eps0": prof.eps(t), "phi0": prof.phi(t), "w0": prof.w(t), "Mc": 0 * t},
           "outputs": [f"theta_{last}", f"contact_{spec.links[-1]}", f"stuck_{last}"]}
    res = run_job(job)
    for n in job["outputs"]:
        np.testing.assert_array_equal(res["B"][n], res["A"][n], err_msg=n)
        np.testing.assert_array_equal(res["C"][n], res["A"][n], err_msg=n)
    assert any("opens" in m or "closes" in m for (_, _, cat, m) in res["logs"] if cat == "logInfo")
