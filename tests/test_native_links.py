"""Backlash and friction with stiction in the native (C) gear-train FMUs.

References, independent of the C code: the pythonfmu FMUs' runtime models
(:mod:`torsionchain.fmu.model`, stepped here in process: the Python port of the same method,
numpy's exponentials and products), closed forms (the free flight across the mesh gap takes
``g / w``, the bodies move rigidly until then), the native FMU built from a table without the
link variables (the code path of the FMU without links: with every link parameter 0 the
results must be it, bit for bit), the FMU at another communication step, and the pythonfmu
ParameterError messages; for Model Exchange, fmpy's CVode against the exact Co-Simulation steps.
"""
from __future__ import annotations

import re
import subprocess
import zipfile
from pathlib import Path
from xml.etree.ElementTree import fromstring, tostring

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings, strategies as st

from torsionchain.chain import Chain
from torsionchain.hosts.isolated import run_isolated

native = pytest.importorskip("torsionchain.native")
pytest.importorskip("fmpy")
if native.find_compiler() is None:
    pytest.skip("no C compiler", allow_module_level=True)

LINKS = ("backlash", "backlash01", "backlash23", "Mf", "bv", "Mst")
MODES = ["mesh_contact", "stuck3", "contact01", "contact23"]
GAP = 1e-4                      # mesh gap [m]
#: the agreement asked for (measured: 2e-12 .. 1.3e-11 on the angles and loads, see docs/native.md)
RTOL = 1e-9
EVENT_T = re.compile(r"t = (?:np\.float64\()?([-+0-9.e]+)\)? s: ")
#: Model Exchange (fmpy's CVode, rtol 1e-10) against the exact Co-Simulation steps: measured 4.6e-8
#: (free flight, contact) and 6.8e-5 (stiction stop, theta1; 2.2e-5 on theta2, theta3)
ME_RTOL = 2e-4


# ------------------------------------------------------------------ helpers
@pytest.fixture(scope="module")
def native_dir(native_fmu_dir) -> Path:
    return native_fmu_dir


def _params(lam=1e-4, **extra) -> dict:
    from torsionchain.presets import PAPER_PHYSICAL

    p = dict(PAPER_PHYSICAL)
    for k in ("01", "12", "23"):
        p["b" + k] = lam * p["c" + k]
    return dict(p, **extra)


def _half_gap(p) -> float:
    from torsionchain.chain import Chain
    from torsionchain.params import GearTrain

    keys = ("J0", "J1", "J2", "J3", "c01", "c12", "c23", "b01", "b12", "b23", "rb1", "rb2")
    return 0.5 * GAP / Chain.from_train(GearTrain.four_mass(**{k: p[k] for k in keys})).link_factor[1]


def _python(model, params, steps, names):
    """The pythonfmu runtime model (a name, or a runtime class) stepped in this process: rows after
    init and each step, logs."""
    from fmu_helpers import run_runtime_model
    from torsionchain.fmu.model import MODELS

    logs = []
    rows = run_runtime_model(MODELS[model] if isinstance(model, str) else model, params, steps, names, logs)
    return np.array(rows, float), logs


def _native(fmu, params, steps, outputs, ints=MODES, **kw):
    r = run_isolated("torsionchain.native.runners:drive",
                     dict(fmu=str(fmu), parameters=params, outputs=outputs, int_outputs=list(ints), steps=steps,
                          logging=True, **kw))
    assert r.get("init_status") is None, r["log"]
    assert r["status"] == [0] * len(steps), [m for _, _, m in r["log"]][-5:]
    return r


def _rel(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(float(np.max(np.abs(b))), 1e-300))


def _event_times(messages) -> list:
    return [float(m.group(1)) for m in map(EVENT_T.search, messages) if m]


def _fixed_steps(tend, h, Mc=0.0):
    from torsionchain.profiles import trapezoid

    prof = trapezoid(10.0, 0.1, 0.2)          # run-up, braking: the drive reverses at 0.1 s
    return [[h, {"phi0": float(prof.phi(t)), "w0": float(prof.w(t)), "eps0": float(prof.eps(t)), "Mc": Mc}, {}]
            for t in np.arange(0.0, tend - h / 2, h)]


def _torque_steps(tend, h):
    return [[h, {"M0": float(300.0 * np.sin(2 * np.pi * 5.0 * t)), "Mc": -5.0}, {}]
            for t in np.arange(0.0, tend - h / 2, h)]


FIXED_OUT = ["theta1", "theta2", "theta3", "dtheta1", "dtheta3", "phi3", "q3", "w3", "T01", "F12", "T23", "M0",
             "err3"]
TORQUE_OUT = ["q0", "q1", "q3", "w0", "w3", "theta1", "theta2", "theta3", "dtheta3", "T01", "F12", "T23"]
ANGLES = ("theta1", "theta2", "theta3", "phi3", "q0", "q1", "q3")


def _cases():
    p = _params()
    g = _half_gap(p)
    return {
        "mesh-reversal": ("GearTrainFixedEnd", dict(p, backlash=GAP, theta2_start=-g, theta3_start=-g),
                          _fixed_steps(0.3, 1e-3), FIXED_OUT),
        "stiction-stop": ("GearTrainFixedEnd", _params(2e-4, backlash=GAP, Mf=20.0, bv=0.5, Mst=40.0),
                          _fixed_steps(0.35, 1e-3, Mc=-3.0), FIXED_OUT),
        "shaft-backlash": ("GearTrainTorque", dict(p, backlash01=1e-4, backlash23=2e-4), _torque_steps(0.3, 1e-3),
                           TORQUE_OUT),
        "all-links-torque": ("GearTrainTorque", dict(p, backlash=GAP, backlash01=1e-4, backlash23=2e-4, Mf=20.0,
                                                     bv=0.5, Mst=40.0), _torque_steps(0.3, 1e-3), TORQUE_OUT),
    }


# ------------------------------------------------------------------ the interface
@pytest.mark.parametrize("model", ["GearTrainTorque", "GearTrainFixedEnd"])
def test_link_variables_have_their_roles_after_every_old_variable(model):
    from torsionchain.fmu.description import model_description_xml

    table = native.description.model_table(model, model_description_xml(model))
    rows = {r[0]: r for r in table["rows"]}
    assert [rows[n][2:4] for n in LINKS] == [("TC_R_P_GAP", 1), ("TC_R_P_GAP", 0), ("TC_R_P_GAP", 2),
                                             ("TC_R_P_MF", 3), ("TC_R_P_BV", 3), ("TC_R_P_MST", 3)]
    assert [rows[n][2:4] + (rows[n][7],) for n in MODES] == [
        ("TC_R_O_CONTACT", 1, True), ("TC_R_O_STUCK", 3, True), ("TC_R_O_CONTACT", 0, True),
        ("TC_R_O_CONTACT", 2, True)]
    names = [r[0] for r in table["rows"] if not r[0].startswith("der(")]
    assert names[-10:] == list(LINKS) + MODES          # appended: no old value reference moved


# ------------------------------------------------------------------ links off: the old code, bit for bit
def _without_links(model: str) -> str:
    """The pythonfmu description without the ten link variables (the FMU without links)."""
    from torsionchain.fmu.description import model_description_xml

    root = fromstring(model_description_xml(model).encode())
    mv = root.find("ModelVariables")
    drop = [sv for sv in mv if sv.get("name") in LINKS + tuple(MODES)]
    n_keep = len(mv) - len(drop)
    for sv in drop:
        mv.remove(sv)
    for part in root.find("ModelStructure"):
        for u in list(part):
            if int(u.get("index")) > n_keep:
                part.remove(u)
            elif u.get("dependencies"):
                deps = [d for d in u.get("dependencies").split() if int(d) <= n_keep]
                u.set("dependencies", " ".join(deps))
                if "dependenciesKind" in u.attrib:
                    u.set("dependenciesKind", " ".join(u.get("dependenciesKind").split()[:len(deps)]))
    return tostring(root, encoding="unicode")


@pytest.fixture(scope="module")
def unlinked_dir(tmp_path_factory) -> Path:
    from torsionchain.native.build import write_native_fmu

    out = tmp_path_factory.mktemp("unlinked")
    for model in ("GearTrainTorque", "GearTrainFixedEnd"):
        xml, sources = native.native_description(model, base_xml=_without_links(model))
        assert "tc_links" in " ".join(sources) and b"TC_R_P_GAP" not in sources["tc_model_def.c"]
        write_native_fmu(model, xml, sources, {}, out, validate=False)
    return out


@pytest.mark.parametrize("model, drive", [("GearTrainTorque", "M0"), ("GearTrainFixedEnd", "eps0")])
def test_zero_links_are_the_fmu_without_links_bit_for_bit(native_dir, unlinked_dir, model, drive):
    """Every link parameter 0 (by default and set explicitly): every output of the old interface,
    bit for bit, for random steps with zero- and first-order hold (the linear code path)."""
    rng = np.random.default_rng(11)
    p = _params(theta1_start=1e-5, dtheta3_start=-0.2)
    hs, u = 10 ** rng.uniform(-5, -1, 40), rng.uniform(-50, 50, 40)
    steps = [[float(h), {drive: float(v), "Mc": float(-0.1 * v)}, {drive: float(3 * v)} if k % 3 == 0 else {}]
             for k, (h, v) in enumerate(zip(hs, u))]
    root = fromstring(zipfile.ZipFile(unlinked_dir / f"{model}.fmu").read("modelDescription.xml"))
    outs = [v.get("name") for v in root.find("ModelVariables") if v.get("causality") == "output"]
    old = _native(unlinked_dir / f"{model}.fmu", p, steps, outs, ints=())
    for extra in ({}, {k: 0.0 for k in LINKS}):
        new = _native(native_dir / f"{model}.fmu", dict(p, **extra), steps, outs)
        assert np.array_equal(np.array(new["outputs"])[:, :len(outs)], np.array(old["outputs"]))
        assert {tuple(r[len(outs):]) for r in new["outputs"]} == {(1, 0, 1, 1)}
        assert not _event_times(m for _, _, m in new["log"])


# ------------------------------------------------------------------ links on: the pythonfmu runtime
@pytest.mark.parametrize("case", list(_cases()))
def test_co_simulation_matches_the_pythonfmu_runtime(native_dir, case):
    model, params, steps, outs = _cases()[case]
    ref, logs = _python(model, params, steps, outs + MODES)
    got = _native(native_dir / f"{model}.fmu", params, steps, outs)
    nat = np.array(got["outputs"], float)
    for j, name in enumerate(outs):
        assert _rel(nat[:, j], ref[:, j]) <= RTOL, (name, _rel(nat[:, j], ref[:, j]))
    assert np.array_equal(nat[:, len(outs):], ref[:, len(outs):])      # the modes at every point
    assert len(np.unique(ref[:, len(outs):], axis=0)) >= 3                # ... which do change
    t_py = _event_times(m for lvl, m in logs)
    t_nat = _event_times(m for st, cat, m in got["log"] if cat == "logInfo")
    assert len(t_nat) == len(t_py) >= 5 and np.max(np.abs(np.subtract(t_nat, t_py))) <= 1e-12
    if case == "stiction-stop":                       # the drive stopped: the load sticks, w3 = 0
        assert nat[-1, len(outs) + MODES.index("stuck3")] == 1 and abs(nat[-1, outs.index("w3")]) <= 1e-12


@pytest.mark.parametrize("h", [1e-4, 1e-3, 1e-2])
def test_free_flight_across_the_gap_takes_the_closed_form_time(native_dir, h):
    """Rotor and gear 1 turn at w, gear 2 and the load stand, the mesh in the middle of its gap, no
    torque: rigid motion until the mesh closes at t = g / w, located inside the step (logged)."""
    w = 3.7
    p = _params()
    g = _half_gap(p)
    params = dict(p, backlash=GAP, w0_start=w, dtheta2_start=-w, dtheta3_start=-w)
    steps = [[h, {"M0": 0.0, "Mc": 0.0}, {}] for _ in range(int(round(2e-2 / h)))]
    outs = ["q0", "theta1", "theta2", "theta3"]
    got = _native(native_dir / "GearTrainTorque.fmu", params, steps, outs)
    closing = [m for st, cat, m in got["log"] if cat == "logInfo" and "mesh 1-2 closes on the drive flank" in m]
    assert abs(_event_times(closing)[0] - g / w) <= 1e-12
    rows = np.array(got["outputs"], float)
    t = h * np.arange(len(rows))
    k = int(np.searchsorted(t, g / w))
    assert np.all(rows[:k, 4] == 0) and rows[k, 4] == -1
    free = np.column_stack([w * t, 0 * t, -w * t, -w * t])[:k]           # the closed form before closing
    assert np.max(np.abs(rows[:k, :4] - free)) <= 1e-12 * w * t[k]
    ref, _ = _python("GearTrainTorque", params, steps, outs)
    assert _rel(rows[:, :4], ref) <= RTOL


def test_results_do_not_depend_on_the_communication_step(native_dir):
    """Events are located, not rounded to the grid: 1 ms and 10 ms steps agree at the common points."""
    model, params, _, outs = _cases()["stiction-stop"]
    coarse = np.array(_native(native_dir / f"{model}.fmu", params, _fixed_steps(0.35, 1e-2, -3.0), outs)["outputs"])
    fine = np.array(_native(native_dir / f"{model}.fmu", params, _fixed_steps(0.35, 1e-3, -3.0), outs)["outputs"])
    fine = fine[::10]
    for j, name in enumerate(outs[:5]):
        assert _rel(fine[:, j], coarse[:, j]) <= 1e-10, name
    assert np.array_equal(fine[:, len(outs):], coarse[:, len(outs):])


def test_first_order_hold_with_links_matches_the_nonlinear_solver(native_dir):
    """Input derivatives set (canInterpolateInputs): each step is exact for inputs linear over it,
    events included -- against :func:`torsionchain.nonlinear.simulate` on the same samples (its
    first-order hold), a reversing harmonic drive with backlash and stiction."""
    from torsionchain.chain import Chain
    from torsionchain.nonlinear import simulate
    from torsionchain.nonlinear.links import Backlash, Friction
    from torsionchain.nonlinear.model import NonlinearChain
    from torsionchain.params import GearTrain

    p = _params(2e-4, backlash=GAP, Mf=20.0, bv=0.5, Mst=40.0)
    keys = ("J0", "J1", "J2", "J3", "c01", "c12", "c23", "b01", "b12", "b23", "rb1", "rb2")
    ch = Chain.from_train(GearTrain.four_mass(**{k: p[k] for k in keys}))
    h, t = 2e-3, np.linspace(0.0, 0.3, 151)
    eps = 200.0 * np.sin(2 * np.pi * 8.0 * t)
    Mc = -3.0
    model = NonlinearChain(ch, Backlash(mesh=GAP), Friction(Mf=20.0, bv=0.5, Mst=40.0), system="fixed-end")
    ref = simulate(model, t, np.column_stack([eps, np.full_like(t, Mc / ch.ratio[3])]))
    steps = [[h, {"eps0": float(eps[k]), "Mc": Mc}, {"eps0": float((eps[k + 1] - eps[k]) / h)}] for k in range(150)]
    got = _native(native_dir / "GearTrainFixedEnd.fmu", p, steps, ["theta1", "theta2", "theta3"])
    nat = np.array(got["outputs"], float)
    for j, name in enumerate(["theta1", "theta2", "theta3"]):
        assert _rel(nat[:, j], ref[name]) <= RTOL, name
    assert np.array_equal(nat[:, 3], ref["mesh_contact"]) and np.array_equal(nat[:, 4], ref["stuck3"])
    assert len(set(nat[:, 3])) == 3 and len(set(nat[:, 4])) == 2


def test_chattering_is_capped_and_warned_as_in_the_pythonfmu_runtime(native_dir):
    """An undamped, very stiff mesh (c12 = 1e13 N/m) bouncing in a 1 nm gap: more than
    min(200, 8 + ceil(1e5 h)) = 9 events in a 10 us step; the mode is held for the rest of the step
    and a warning logged, at the same times as the pythonfmu runtime's; the states still agree."""
    from torsionchain.presets import PAPER_PHYSICAL

    params = dict(PAPER_PHYSICAL, c12=1e13, backlash=1e-9, w0_start=1.0, dtheta2_start=-1.0, dtheta3_start=-1.0)
    steps = [[1e-5, {"M0": 0.0, "Mc": 0.0}, {}]] * 5
    outs = ["theta1", "theta2", "theta3"]
    ref, logs = _python("GearTrainTorque", params, steps, outs + MODES)
    got = _native(native_dir / "GearTrainTorque.fmu", params, steps, outs)
    warned = [m for st, cat, m in got["log"] if st == 1 and cat == "logStatusWarning"]
    py_warned = [m for lvl, m in logs if lvl == "warning"]
    assert len(warned) == len(py_warned) >= 3 and all("more than 9 events in one step" in m for m in warned)
    assert np.max(np.abs(np.subtract(_event_times(warned), _event_times(py_warned)))) <= 1e-18
    nat = np.array(got["outputs"], float)
    assert _rel(nat[:, :3], ref[:, :3]) <= RTOL and np.array_equal(nat[:, 3:], ref[:, 3:])


@pytest.fixture(scope="module")
def reducer(tmp_path_factory):
    """The native train FMUs of the two-stage reducer example (7 bodies, two meshes) and its spec."""
    from torsionchain.fmu.train_build import spec_from_file

    toml = Path(__file__).resolve().parents[1] / "examples" / "two_stage_reducer.toml"
    out = tmp_path_factory.mktemp("reducer")
    native.build_native_train(toml, None, out, validate=False)
    return spec_from_file(toml), out


@pytest.mark.parametrize("variant", ["Torque", "FixedEnd"])
def test_train_fmu_with_links_matches_the_pythonfmu_train_runtime(reducer, variant):
    """A train of any length with the links: gaps in both meshes and the motor coupling,
    stiction on the load; the reversing drive through the gaps, against the pythonfmu train runtime."""
    from torsionchain.fmu.train import make_models

    spec, out = reducer
    params = {"backlash_coupling": 2e-3, "backlash_stage1": 5e-5, "backlash_stage2": 5e-5,
              "Mf_load": 0.5, "bv_load": 0.1, "Mst_load": 1.0}
    h = 1e-3
    if variant == "Torque":
        steps = [[h, {"M0": float(0.6 * np.sin(2 * np.pi * 5.0 * t)), "Mc": 0.0}, {}] for t in np.arange(0.0, 0.3, h)]
    else:
        steps = _fixed_steps(0.3, h, Mc=-0.2)
    outs = ["q_motor", "q_load", "theta_hub", "theta_gear1", "theta_load", "T_coupling", "F_stage1", "F_stage2"]
    ints = [f"contact_{l}" for l in spec.links] + ["stuck_load"]
    ref, logs = _python(make_models(spec)[variant], params, steps, outs + ints)
    got = _native(out / f"{spec.name}_{variant}.fmu", params, steps, outs, ints=ints)
    nat = np.array(got["outputs"], float)
    for j, name in enumerate(outs):
        assert _rel(nat[:, j], ref[:, j]) <= RTOL, (name, _rel(nat[:, j], ref[:, j]))
    assert np.array_equal(nat[:, len(outs):], ref[:, len(outs):])
    assert len(np.unique(ref[:, len(outs):], axis=0)) >= 3
    events = [m for st, cat, m in got["log"] if cat in ("logInfo", "logStatusWarning") and " s: " in m]
    t_py, t_nat = _event_times(m for lvl, m in logs), _event_times(events)     # events and chatter warnings
    # each side locates its events to 1e-14 s on its own trajectory; over ~200 events of this stiff
    # chain the trajectories part by rounding: each walks its event-search grid with products of
    # e^{Z dt} in its own order (numpy's stacked powers, C's one product per interval), 1e-15 at
    # the first events, 1.2e-11 s at the end of the run (measured); the bound is 4x that, as the
    # impacts amplify a rounding difference by a factor that depends on the machine's summation order
    assert len(t_nat) == len(t_py) >= 5 and np.max(np.abs(np.subtract(t_nat, t_py))) <= 5e-11
    what = [m.split(" s: ")[1].split(" (")[0] for m in events]
    assert what == [m.split(" s: ")[1].split(" (")[0] for lvl, m in logs]     # the same words, element names


def test_train_model_exchange_with_links_matches_co_simulation(reducer):
    """The reducer's Model Exchange interface (14 event indicators) run up through its gaps and
    sliding: CVode against the exact Co-Simulation steps, the modes equal at every point."""
    spec, out = reducer
    params = {"backlash_coupling": 2e-3, "backlash_stage1": 5e-5, "backlash_stage2": 5e-5,
              "Mf_load": 0.5, "bv_load": 0.1, "Mst_load": 1.0}
    outs = ["q_motor", "q_load", "theta_gear1", "theta_load"]
    ints = [f"contact_{l}" for l in spec.links] + ["stuck_load"]
    fmu = out / f"{spec.name}_Torque.fmu"
    cs = np.array(_native(fmu, params, [[1e-3, {"M0": 0.3, "Mc": 0.0}, {}]] * 100, outs, ints=ints)["outputs"], float)
    me = _me_rows(fmu, dict(params, M0=0.3, Mc=0.0), 0.1, 1e-3, outs + ints)
    for j, name in enumerate(outs):
        assert _rel(me[:, j], cs[:, j]) <= ME_RTOL, (name, _rel(me[:, j], cs[:, j]))
    assert np.array_equal(me[:, len(outs):], cs[:, len(outs):]) and len(np.unique(cs[:, len(outs):], axis=0)) >= 4


# ------------------------------------------------------------------ FMU state
def test_fmu_state_round_trip_with_the_mesh_open(native_dir):
    """fmi2GetFMUstate mid-run with the mesh open (and serialized): the run from there again, bit for bit."""
    model, params, steps, outs = _cases()["mesh-reversal"]
    ref, _ = _python(model, params, steps, outs + MODES)
    k = int(np.flatnonzero(ref[:, len(outs)] == 0)[3])                   # a row with the mesh open
    got = _native(native_dir / f"{model}.fmu", params, steps, outs, rewind_at=k)
    assert got["outputs"][k][len(outs)] == 0
    assert got["replay"] == got["outputs"][k + 1:] and got["replay_direct"] == got["outputs"][k + 1:]


def test_tampered_mode_in_a_serialized_state_is_refused(native_dir):
    """A serialized state whose mode the parameters cannot have (a checksum made to match) is refused."""
    model, params, steps, _ = _cases()["mesh-reversal"]
    fmu = str(native_dir / f"{model}.fmu")
    for entry, value, ok in ((7, 0.5, False), (6, 0.0, False), (7, 1.0, True), (9, 2.0, False)):
        r = run_isolated("torsionchain.native.runners:tampered_state",
                         dict(fmu=fmu, parameters=params, steps=steps[:20], entry=entry, value=value))
        assert r["intact"] == 0 and r["tampered"] == (0 if ok else 3), (entry, value, r)
        assert ok or any("bad link mode" in m for _, _, m in r["log"])


def test_a_step_too_long_for_the_event_search_is_discarded(native_dir):
    """More than a million pieces in one step: fmi2Discard with the longest step named, state kept."""
    model, params, steps, outs = _cases()["mesh-reversal"]
    r = run_isolated("torsionchain.native.runners:drive",
                     dict(fmu=str(native_dir / f"{model}.fmu"), parameters=params, outputs=outs, int_outputs=MODES,
                          steps=[[1e5, {}, {}], [1e-3, {}, {}]], logging=True))
    assert r["status"] == [2, 0] and r["outputs"][1] == r["outputs"][0]
    assert any("too long for the event search" in m and "take steps up to" in m for _, _, m in r["log"])


def test_model_exchange_event_indicators_at_initialization(native_dir):
    """Eight indicators: the mesh's two closing guards (negative in the middle of its gap), -1 for
    the links without a gap and the absent friction; a wrong count is fmi2Error; -1 without links."""
    fmu = str(native_dir / "GearTrainTorque.fmu")
    w = 3.7
    r = run_isolated("torsionchain.native.runners:me_initialize",
                     dict(fmu=fmu, parameters=_params(backlash=GAP, w0_start=w, dtheta2_start=-w, dtheta3_start=-w)))
    assert (r["status"], r["indicators_status"], r["wrong_count"], r["after"]) == (0, 0, 3, 0)
    z = r["indicators"]
    assert len(z) == 8 and z[2] < 0 and z[3] < 0 and [z[k] for k in (0, 1, 4, 5, 6, 7)] == [-1.0] * 6
    lin = run_isolated("torsionchain.native.runners:me_initialize", dict(fmu=fmu, parameters={}))
    assert lin["indicators"] == [-1.0] * 8 and lin["status"] == 0


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize("values, message", [
    (dict(backlash=-1e-5), "backlash = -1e-05: must be >= 0"),
    (dict(backlash23=float("nan")), "backlash23 = nan: must be finite"),
    (dict(bv=-1.0), "bv = -1.0: must be >= 0"),
    (dict(Mf=2.0, Mst=1.0), "Mst = 1.0: must be >= Mf = 2.0"),
    (dict(Mst=float("inf")), "Mst = inf: must be finite")])
@pytest.mark.parametrize("model", ["GearTrainFixedEnd", "GearTrainTorque"])
def test_bad_link_parameters_are_fmi2Error_naming_the_variable(native_dir, model, values, message):
    from torsionchain.fmu.model import MODELS
    from torsionchain.params import ParameterError

    r = run_isolated("torsionchain.native.runners:drive",
                     dict(fmu=str(native_dir / f"{model}.fmu"), parameters=values, outputs=["theta1"],
                          int_outputs=MODES, steps=[], logging=True))
    assert r["init_status"] == 3
    assert any(st == 3 and message in m for st, _, m in r["log"]), r["log"]
    m = MODELS[model]()                                  # the pythonfmu runtime says the same
    for k, v in values.items():
        m.set(k, v)
    m.enter_initialization()
    with pytest.raises(ParameterError) as e:
        m.exit_initialization()
    assert str(e.value).startswith(message.split(":")[0] + ":")


def _me_rows(fmu, params, tend, h, names, inputs=None):
    """fmpy's CVode run of the Model Exchange interface (rtol 1e-10), the rows at the grid points
    (fmpy also records the rows before and after each event: the last one at each point)."""
    me = run_isolated("torsionchain.native.runners:simulate",
                      dict(fmu=str(fmu), fmi_type="ModelExchange", stop=tend, step=h, start_values=params,
                           input=inputs, outputs=names, rtol=1e-10))
    t = np.array(me["time"])
    idx = [int(np.flatnonzero(np.abs(t - g) < 1e-9)[-1]) for g in h * np.arange(int(round(tend / h)) + 1)]
    return np.column_stack([me[n] for n in names])[idx]


def test_model_exchange_free_flight_and_contact_match_co_simulation(native_dir):
    """Model Exchange, the guards as event indicators: the free flight across the mesh gap and the
    contact after it, CVode against the exact Co-Simulation steps; the modes equal at every point."""
    w, h = 3.7, 1e-3
    params = _params(backlash=GAP, w0_start=w, dtheta2_start=-w, dtheta3_start=-w)
    outs = ["theta1", "theta2", "theta3"]
    cs = np.array(_native(native_dir / "GearTrainTorque.fmu", params, [[h, {}, {}]] * 50, outs)["outputs"], float)
    me = _me_rows(native_dir / "GearTrainTorque.fmu", params, 0.05, h, outs + MODES)
    for j, name in enumerate(outs):
        assert _rel(me[:, j], cs[:, j]) <= ME_RTOL, (name, _rel(me[:, j], cs[:, j]))
    assert np.array_equal(me[:, 3:], cs[:, 3:]) and set(cs[:, 3]) == {-1.0, 0.0, 1.0}


def test_model_exchange_stop_with_stiction_matches_co_simulation(native_dir):
    """The stiction-stop case through Model Exchange: the prescribed motion as fmpy inputs (the
    acceleration's jumps as repeated knots), sticking with the speed projected, breaking away."""
    from torsionchain.profiles import trapezoid

    model, params, steps, outs = _cases()["stiction-stop"]
    outs = ["theta1", "theta2", "theta3", "dtheta3"]
    cs = np.array(_native(native_dir / f"{model}.fmu", params, steps, outs)["outputs"], float)
    prof = trapezoid(10.0, 0.1, 0.2)
    t = np.sort(np.concatenate([np.linspace(0.0, 0.35, 701), [0.1, 0.2]]))
    eps = np.array([prof.eps(v) for v in t])
    eps[[int(np.flatnonzero(t == k)[0]) for k in (0.1, 0.2)]] = (10.0, -10.0)     # left values of the jumps
    inputs = {"time": t.tolist(), "phi0": [float(prof.phi(v)) for v in t], "w0": [float(prof.w(v)) for v in t],
              "eps0": eps.tolist(), "Mc": [-3.0] * t.size}
    me = _me_rows(native_dir / f"{model}.fmu", params, 0.35, 1e-3, outs + MODES, inputs)
    for j, name in enumerate(outs):
        assert _rel(me[:, j], cs[:, j]) <= ME_RTOL, (name, _rel(me[:, j], cs[:, j]))
    assert np.array_equal(me[:, 4:], cs[:, 4:]) and set(cs[:, 5]) == {0.0, 1.0} and len(set(cs[:, 4])) == 3


# ------------------------------------------------------------------ sanitizers
def _host_run(exe, d, model, args, env, cmd_prefix=()):
    guid = fromstring((d / "modelDescription.xml").read_bytes()).get("guid")
    cmd = [*cmd_prefix, str(exe), str(d), model, guid, (d / "resources").as_uri(), *args]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)


def _link_args(d, model):
    vr = {sv.get("name"): sv.get("valueReference")
          for sv in fromstring((d / "modelDescription.xml").read_bytes()).find("ModelVariables")}
    sets = [f"{vr[k]}={v!r}" for k, v in (("backlash", GAP), ("backlash23", 1e-4), ("Mf", 5.0), ("Mst", 8.0))]
    drive = ("eps0", 40.0) if model == "GearTrainFixedEnd" else ("M0", 200.0)
    args = [a for s in sets for a in ("--set", s)]
    return args + ["--in", f"{vr[drive[0]]}={drive[1]!r}", "--in", f"{vr['Mc']}=-3.0",
                   "--out", f"{vr['theta3']},{vr['F12']}"]


def test_links_under_address_and_undefined_sanitizers(native_dir, tmp_path):
    from torsionchain.hosts.c_host import c_host_source

    model = "GearTrainFixedEnd"
    d = tmp_path / "asan"
    with zipfile.ZipFile(native_dir / f"{model}.fmu") as z:
        z.extractall(d)
    flags = ["-fsanitize=address,undefined,float-cast-overflow", "-fno-sanitize-recover=undefined", "-g", "-O1"]
    native.compile_binary(d / "sources", model, d / "binaries" / "linux64" / f"{model}.so", extra_flags=flags)
    src = tmp_path / "fmi2_host.c"
    src.write_text(c_host_source())
    exe = tmp_path / "fmi2_host_asan"
    proc = subprocess.run(["gcc", *flags, "-o", str(exe), str(src), "-ldl"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    env = {"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0", "UBSAN_OPTIONS": "print_stacktrace=1"}
    for mode in ("simulate", "state", "serialize", "badstate", "reset"):
        r = _host_run(exe, d, model, ["--stop", "0.05", "--step", "1e-3", *_link_args(d, model), "--mode", mode], env)
        bad = [s for s in ("AddressSanitizer", "runtime error", "LeakSanitizer") if s in r.stderr]
        assert not bad and r.returncode in (0, 3), f"{mode}: {r.stderr[-3000:]}"
        if mode == "simulate":
            assert "mesh 1-2 closes" in r.stdout + r.stderr, (r.stdout + r.stderr)[-2000:]
    # Model Exchange (event indicators, discrete updates) through fmpy, the sanitizer runtimes preloaded
    runtimes = [subprocess.run(["gcc", f"-print-file-name={n}"], capture_output=True, text=True).stdout.strip()
                for n in ("libasan.so", "libubsan.so")]
    me = run_isolated("torsionchain.native.runners:simulate",
                      dict(fmu=str(d), fmi_type="ModelExchange", stop=0.05, step=1e-3, outputs=MODES,
                           start_values=_params(backlash=GAP, backlash23=1e-4, Mf=5.0, Mst=8.0, eps0=40.0, Mc=-3.0)),
                      env={"LD_PRELOAD": " ".join(runtimes), "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=1"})
    assert set(me["mesh_contact"]) >= {-1, 0}


@pytest.mark.slow
def test_links_valgrind_clean(native_dir, tmp_path):
    import shutil

    if shutil.which("valgrind") is None:
        pytest.skip("valgrind not installed")
    from torsionchain.hosts import compile_c_host

    host = compile_c_host(tmp_path / "host")
    for model in ("GearTrainFixedEnd", "GearTrainTorque"):
        d = tmp_path / model
        with zipfile.ZipFile(native_dir / f"{model}.fmu") as z:
            z.extractall(d)
        for mode in ("state", "serialize"):
            r = _host_run(host, d, model, ["--stop", "0.03", "--step", "1e-3", *_link_args(d, model), "--mode", mode,
                                           "--plain-exit"], {},
                          cmd_prefix=("valgrind", "--leak-check=full", "--error-exitcode=99"))
            assert r.returncode != 99 and "Invalid read" not in r.stderr and "Invalid write" not in r.stderr, \
                r.stderr[-3000:]
            assert "uninitialised" not in r.stderr, r.stderr[-3000:]


# ------------------------------------------------------------------ the flow without a fresh exponential
FLOW_HARNESS = r"""
#include <stdio.h>
#include "tc_links.h"
/* per line: fixed n J[n] c[n-1] b[n-1] gaps[n-1] Mf bv Mst mode[n] x[2n] u[2] du[2] tau
   -> "dt", then the fast and the exact flow (rc, x) */
int main(void)
{
    int fixed, n, i, f, mode[16];
    while (scanf("%d %d", &fixed, &n) == 2) {
        double J[16], c[16], b[16], g[16], one[16], Mf, bv, Mst, x[32], y[32], u[2], du[2], tau;
        tl_chain *ch;
        for (i = 0; i < n; i++) { if (scanf("%lf", &J[i]) != 1) return 1; one[i] = 1.0; }
        for (i = 0; i < n - 1; i++) if (scanf("%lf", &c[i]) != 1) return 1;
        for (i = 0; i < n - 1; i++) if (scanf("%lf", &b[i]) != 1) return 1;
        for (i = 0; i < n - 1; i++) if (scanf("%lf", &g[i]) != 1) return 1;
        if (scanf("%lf %lf %lf", &Mf, &bv, &Mst) != 3) return 1;
        for (i = 0; i < n; i++) if (scanf("%d", &mode[i]) != 1) return 1;
        for (i = 0; i < 2 * n; i++) if (scanf("%lf", &x[i]) != 1) return 1;
        if (scanf("%lf %lf %lf %lf %lf", &u[0], &u[1], &du[0], &du[1], &tau) != 5) return 1;
        ch = tl_new(fixed, n, J, c, b, one, one, g, Mf, bv, Mst);
        if (!ch || !tl_mode_valid(ch, mode)) return 2;
        printf("%.17g\n", tl_grid_interval(ch));
        for (f = 1; f >= 0; f--) {
            for (i = 0; i < 2 * n; i++) y[i] = x[i];
            printf("%d", tl_flow(ch, mode, y, u, du, tau, f));
            for (i = 0; i < 2 * n; i++) printf(" %.17g", y[i]);
            printf("\n");
        }
        tl_free(ch);
    }
    return 0;
}
"""
U = 2.0 ** -53


@pytest.fixture(scope="module")
def flow_exe(tmp_path_factory) -> Path:
    from torsionchain.native.build import c_source_dir

    d = tmp_path_factory.mktemp("flow")
    (d / "flow.c").write_text(FLOW_HARNESS)
    src = c_source_dir()
    exe = d / "flow"
    proc = subprocess.run([native.find_compiler(), "-O2", "-Wall", "-Wextra", "-Werror", f"-I{src}", "-o", str(exe),
                           str(d / "flow.c"), str(src / "tc_links.c"), str(src / "tc_expm.c"), "-lm"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return exe


@st.composite
def flow_cases(draw):
    """A random chain (2-5 bodies, stiffness and inertia over decades, damping 0 or up to 1e-3 c,
    gaps and friction or none), a mode it can be in, a state of order 1 in the scaled coordinates
    (angles, velocities over w, inputs: the constant entry of z is 1) with a large rotor angle
    (phi0 grows while the rotor turns), and tau: part of one grid interval (``grid`` 0) or
    ``grid`` whole intervals and a part."""
    n = draw(st.integers(2, 5))
    logs = lambda lo, hi, k: [10.0 ** draw(st.floats(lo, hi)) for _ in range(k)]  # noqa: E731
    J, c = logs(-3, 1, n), logs(4, 9, n - 1)
    b = [draw(st.sampled_from([0.0, 1.0])) * 10.0 ** draw(st.floats(-7, -3)) * ci for ci in c]
    gaps = [draw(st.sampled_from([0.0, 1.0])) * 10.0 ** draw(st.floats(-6, -3)) for _ in c]
    Mf = draw(st.sampled_from([0.0, 2.0]))
    bv, Mst = draw(st.floats(0.0, 1.0)), Mf * draw(st.floats(1.0, 2.0))
    mode = [draw(st.sampled_from([-1, 0, 1])) if g > 0 else 1 for g in gaps]
    mode.append(draw(st.sampled_from([-1, 0, 1])) if Mf > 0 else 1)
    w = float(np.sqrt(max(((c[i - 1] if i else 0.0) + (c[i] if i < n - 1 else 0.0)) / J[i] for i in range(n))))
    q = draw(st.lists(st.floats(-1.0, 1.0), min_size=2 * n + 4, max_size=2 * n + 4))
    x = [draw(st.floats(-100.0, 100.0))] + q[1:n] + [v * w for v in q[n:2 * n]]
    u, du = q[2 * n:2 * n + 2], q[2 * n + 2:]
    grid = draw(st.sampled_from([0, 0, 1, 7, 30]))
    return dict(fixed=draw(st.sampled_from([0, 1])), n=n, J=J, c=c, b=b, gaps=gaps, Mf=Mf, bv=bv, Mst=Mst,
                mode=mode, x=x, u=u, du=du, grid=grid, frac=draw(st.floats(0.0, 1.0)))


def _flow_run(exe, case, tau):
    k = case
    line = " ".join(map(repr, [k["fixed"], k["n"], *k["J"], *k["c"], *k["b"], *k["gaps"], k["Mf"], k["bv"], k["Mst"],
                               *k["mode"], *k["x"], *k["u"], *k["du"], tau]))
    proc = subprocess.run([str(exe)], input=line + "\n", capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    rows = [ln.split() for ln in proc.stdout.splitlines()]
    assert rows[1][0] == "0" and rows[2][0] == "0", proc.stdout
    return float(rows[0][0]), np.array(rows[1][1:], float), np.array(rows[2][1:], float)


def _taylor_bound(theta, nz):
    """The a-priori error of the partial-interval Taylor flow relative to ||S z||_inf (tc_links.c
    flow_taylor, derived there): p pieces of norm a <= 2, m + 1 terms each with the truncation
    a^{m+1}/(m+1)!/(1 - a/(m+2)) <= u, the Horner rounding m (nz + 2) u e^a, grown by e^theta."""
    p = max(1, int(np.ceil(theta / 2.0)))
    a, m, term = theta / p, 0, 1.0
    while True:
        term *= a / (m + 1)
        if term <= U * (1.0 - a / (m + 2)):
            break
        m += 1
    return p * (1.0 + m * (nz + 2) * np.exp(a)) * U * np.exp(theta)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=flow_cases())
def test_the_flow_without_a_fresh_exponential_is_the_exponential(flow_exe, case):
    """The steps' propagation inside a grid interval (the Taylor sum of the mode's own matrix: at an
    event, and for the rest of a step after one) against one fresh exponential e^{Z tau} (tc_expm,
    Pade scaling and squaring), to the a-priori bound of both: twice the Taylor bound, times the
    growth of the grid walk (``max ||e^{Z dt k}||`` over its intervals, in the scaled norm, from
    scipy's exponential) for ``grid`` whole intervals before the part, each product adding
    ``(nz + 2) u`` of its state."""
    from scipy.linalg import expm

    from torsionchain.nonlinear import Friction, LinkGaps, NonlinearChain, PiecewiseStepper

    k = case
    model = NonlinearChain(Chain.reduced(k["J"], k["c"], k["b"]), LinkGaps(k["gaps"]),
                           Friction(k["Mf"], k["bv"], k["Mst"]), system="fixed-end" if k["fixed"] else "free")
    dt = PiecewiseStepper(model).dt_sub
    Z = model.mode_system(tuple(k["mode"])).Z.copy()
    Z[:, 0] = 0.0                               # no link acts on phi0 itself (tc_links.c mode_system)
    n, nz = k["n"], Z.shape[0]
    s = np.ones(nz)
    s[n:2 * n] = 1.0 / model.velocity_scale
    P = s[:, None] * Z / s[None, :] * dt
    theta = float(np.max(np.sum(np.abs(P), axis=1)))
    assume(theta <= 16.0)                       # flow_taylor's own range (beyond: the exponential itself)
    tau = (k["grid"] + k["frac"]) * dt
    dt_c, fast, exact = _flow_run(flow_exe, case, tau)
    assert dt_c == pytest.approx(dt, rel=1e-14)   # the same grid (one formula in C and Python)
    E0 = expm(P)
    growth, Ek = 1.0, np.eye(nz)
    for _ in range(k["grid"]):
        Ek = E0 @ Ek
        growth = max(growth, float(np.max(np.sum(np.abs(Ek), axis=1))))
    y0 = np.concatenate([k["x"], k["u"], [1.0], k["du"], [0.0]]) * s
    bound = 2.0 * (growth * _taylor_bound(k["frac"] * theta, nz)
                   + k["grid"] * growth ** 2 * (nz + 2 + theta * np.exp(theta)) * U)
    dy = np.abs(fast - exact) * s[:2 * n]
    # phi0 acts on nothing: the rest is bounded relative to the rest of the state, phi0 to all of it
    err = float(np.max(dy[1:]) / np.max(np.abs(y0[1:])))
    err0 = float(dy[0] / np.max(np.abs(y0)))
    assert err <= bound and err0 <= bound, (err, err0, bound, theta, k["grid"])

