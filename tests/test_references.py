"""The FMUs' ``extra/`` reference results, read as an FMI importer reads them: one reading of the input, feedthrough outputs, the motor references, fmpy's default step.

* Every FMU's ``<Model>_in.csv``, replayed in fmpy (a fresh process, :func:`torsionchain.hosts.run_fmpy`)
  at the DefaultExperiment's step, reproduces ``<Model>_out.csv`` for **every** output to 1e-9
  relative, recorded the way fmpy records (after ``doStep``, before the next inputs are set).
* The same replay with the pre-switch reading of the table (for each repeated time the first row,
  as FMUComplianceChecker and OMSimulator read it) gives the same answer: the tables have no time
  twice and are linear between rows, so every reading gives the same value at the grid.
* The motor references against an independent solution: ``solve_ivp`` (rtol 1e-12) of the motor
  ODEs written out here from :mod:`torsionchain.motor`'s docstring, the rotor speed held per step.
* The manifest says how the inputs are read and when the outputs are recorded; its list of
  feedthrough outputs is the model description's ModelStructure.
* fmpy without an output interval steps at 8 ms (it doubles the DefaultExperiment's 1 ms until at
  most 1000 steps remain): the reason the docs say ``--output-interval 1e-3``.
"""
from __future__ import annotations

import math
import zipfile
import xml.etree.ElementTree as ET

import numpy as np
import pytest

pytest.importorskip("pythonfmu")
pytest.importorskip("fmpy")

from fmu_helpers import run_job  # noqa: E402

from torsionchain.hosts import run_fmpy  # noqa: E402

LS_REF = "extra/org.fmi-standard.fmi-ls-ref"
MODELS = ("GearTrainTorque", "GearTrainFixedEnd", "DCServoMotor", "InductionMotor")


def rel(a, b) -> float:
    b = np.asarray(b, float)
    return float(np.max(np.abs(np.asarray(a, float) - b)) / max(np.max(np.abs(b)), 1e-300))


def first_row_of_each_time(table):
    """The pre-switch reading: of rows with the same time, the first."""
    _, idx = np.unique(table["time"], return_index=True)
    return table[np.sort(idx)]


def last_row_of_each_time(table):
    """The post-switch reading (fmpy's, after an event): of rows with the same time, the last."""
    t = table["time"]
    keep = np.concatenate([t[1:] != t[:-1], [True]])
    return table[keep]


@pytest.fixture(scope="module")
def shipped(fmu_dir, tmp_path_factory):
    """``{model: dict(fmu, md, inp, out, manifest)}``: each FMU's shipped reference files, read by fmpy."""
    from fmpy import read_model_description
    from fmpy.util import read_csv

    tmp = tmp_path_factory.mktemp("refs")
    res = {}
    for model in MODELS:
        fmu = fmu_dir / f"{model}.fmu"
        with zipfile.ZipFile(fmu) as z:
            for f in (f"{model}_in.csv", f"{model}_out.csv", "fmi-ls-manifest.xml"):
                z.extract(f"{LS_REF}/{f}", tmp / model)
        d = tmp / model / LS_REF
        res[model] = dict(fmu=fmu, md=read_model_description(str(fmu)),
                          inp=read_csv(str(d / f"{model}_in.csv")), out=read_csv(str(d / f"{model}_out.csv")),
                          manifest=(d / "fmi-ls-manifest.xml").read_text())
    return res


@pytest.fixture(scope="module")
def replays(shipped):
    """``{(model, reading): TimeResponse}``: fmpy replays of each FMU's input, read as shipped and
    with the pre-switch reading (one run where the two tables are the same, bit for bit)."""
    res = {}
    for model, s in shipped.items():
        ex = s["md"].defaultExperiment
        tables = {"as shipped": s["inp"], "pre-switch": first_row_of_each_time(s["inp"])}
        for reading, table in tables.items():
            same = reading != "as shipped" and np.array_equal(table, tables["as shipped"])
            res[model, reading] = res[model, "as shipped"] if same else run_fmpy(
                s["fmu"], input_table=table, start_time=float(ex.startTime), stop_time=float(ex.stopTime),
                step_size=float(ex.stepSize), outputs=[n for n in s["out"].dtype.names if n != "time"])
    return res


def _outputs(md) -> list:
    """The Real outputs (the link mode outputs are Integers: the hosts compare Reals)."""
    return [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]


@pytest.mark.parametrize("reading", ["as shipped", "pre-switch"])
@pytest.mark.parametrize("model", MODELS)
def test_fmpy_replay_reproduces_every_output(shipped, replays, model, reading):
    s, r = shipped[model], replays[model, reading]
    out = s["out"]
    assert list(out.dtype.names[1:]) == _outputs(s["md"])         # every Real output, in the model's order
    np.testing.assert_array_equal(r.time, out["time"])
    for n in out.dtype.names[1:]:
        assert rel(r[n], out[n]) <= 1e-9, (model, reading, n, rel(r[n], out[n]))


@pytest.mark.parametrize("model", MODELS)
def test_every_reading_of_the_inputs_is_the_same(shipped, model):
    """No time twice, one row per communication point: interpolating, the row before, the row
    after, the first or the last row of a time all give the row's value at every t_k."""
    s = shipped[model]
    inp, ex = s["inp"], s["md"].defaultExperiment
    start, stop, h = float(ex.startTime), float(ex.stopTime), float(ex.stepSize)
    tk = np.array([start + k * h for k in range(int(round((stop - start) / h)) + 1)])   # fmpy's grid
    t = inp["time"]
    np.testing.assert_array_equal(t, tk)
    assert np.all(np.diff(t) > 0)
    pre, post = first_row_of_each_time(inp), last_row_of_each_time(inp)
    np.testing.assert_array_equal(pre, inp)
    np.testing.assert_array_equal(post, inp)
    inputs = [v.name for v in s["md"].modelVariables if v.causality == "input"]
    assert sorted(inp.dtype.names[1:]) == sorted(inputs)
    before = np.searchsorted(t, tk, side="right") - 1
    after = np.searchsorted(t, tk, side="left")
    for n in inputs:
        np.testing.assert_array_equal(np.interp(tk, t, inp[n]), inp[n])
        np.testing.assert_array_equal(inp[n][before], inp[n])
        np.testing.assert_array_equal(inp[n][after], inp[n])


def test_gear_train_switches_lie_between_communication_points(shipped):
    """eps0 (M0) changes between 2.999 s and 3 s and between 5.999 s and 6 s; the held input is the
    paper's run-up; phi0, w0 are the exact motion of the held eps0 (independent integration)."""
    fixed = shipped["GearTrainFixedEnd"]["inp"]
    t, eps = fixed["time"], fixed["eps0"]
    k3, k6 = int(np.flatnonzero(t == 3.0)[0]), int(np.flatnonzero(t == 6.0)[0])
    assert (eps[k3 - 1], eps[k3], eps[k6 - 1], eps[k6]) == (10.0, -10.0, -10.0, 0.0)
    assert set(np.flatnonzero(np.diff(eps))) == {k3 - 1, k6 - 1}
    h = np.diff(t)
    w = np.concatenate([[0.0], np.cumsum(eps[:-1] * h)])
    phi = np.concatenate([[0.0], np.cumsum(fixed["w0"][:-1] * h + 0.5 * eps[:-1] * h * h)])
    assert rel(fixed["w0"], w) < 1e-12 and rel(fixed["phi0"], phi) < 1e-12
    torque = shipped["GearTrainTorque"]["inp"]
    np.testing.assert_array_equal(np.sign(torque["M0"]), np.sign(eps))
    assert np.all(torque["Mc"] == 0.0) and np.all(fixed["Mc"] == 0.0)


def test_fixed_end_feedthrough_follows_the_recorded_inputs(shipped):
    """Recorded after doStep: q0 at t_k is the phi0 of row k-1 (row 0 at the start), M0 the eps0 of it."""
    inp, out = shipped["GearTrainFixedEnd"]["inp"], shipped["GearTrainFixedEnd"]["out"]
    np.testing.assert_array_equal(out["q0"][1:], inp["phi0"][:-1])
    assert out["q0"][0] == inp["phi0"][0]
    # eq 13: M0 = J0 eps0 - b01 dtheta1 - c01 theta1 (link 0-1 on the motor axis), eps0 of row k-1
    p = _params(shipped["GearTrainFixedEnd"]["md"])
    eps_rec = np.concatenate([inp["eps0"][:1], inp["eps0"][:-1]])
    m0 = p["J0"] * eps_rec - p["b01"] * out["dtheta1"] - p["c01"] * out["theta1"]
    assert rel(out["M0"], m0) < 1e-12
    k3 = int(np.flatnonzero(inp["time"] == 3.0)[0])
    assert eps_rec[k3] == 10.0 and eps_rec[k3 + 1] == -10.0       # the step 2.999..3 s had +10


def _params(md) -> dict:
    return {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter"}


def _w_set(t, p):
    """The DC servo's trapezoid reference: eps0 t up to tp, linear down to 0 at tT, then 0."""
    if t < 0.0 or t >= p["tT"]:
        return 0.0
    if t < p["tp"]:
        return p["eps0"] * t
    return p["eps0"] * p["tp"] * (p["tT"] - t) / (p["tT"] - p["tp"])


def _windows(n, starts, width=25):
    return [k for k0 in starts for k in range(max(k0, 0), min(k0 + width, n - 1))]


def test_dc_servo_reference_matches_solve_ivp(shipped):
    """L di/dt = u - R i - kt w0, u = Kp e + Ki z, z' = e, e = w_set(t) - w0 (w0 held per step)."""
    from references import solve_ivp  # noqa: PLC0415 - checked: fails with the solver's message

    s = shipped["DCServoMotor"]
    p, inp, out = _params(s["md"]), s["inp"], s["out"]
    assert p["U_max"] == 0.0 and p["profile"] == 0
    t, w0 = inp["time"], inp["w0"]
    z = (out["u"] - p["Kp"] * out["e"]) / p["Ki"]               # the PI state from the recorded outputs
    w_rec = np.concatenate([w0[:1], w0[:-1]])
    np.testing.assert_allclose(out["w_set"], [_w_set(x, p) for x in t], rtol=1e-14, atol=1e-12)
    np.testing.assert_allclose(out["e"], out["w_set"] - w_rec, rtol=1e-14, atol=1e-13)
    np.testing.assert_allclose(out["M0"], p["kt"] * out["i"], rtol=1e-15)
    ks = _windows(t.size, (0, 2990, 5990, 7970))
    got = []
    for k in ks:
        def rhs(tt, y, w=w0[k]):
            e = _w_set(tt, p) - w
            return [(p["Kp"] * e + p["Ki"] * y[1] - p["R"] * y[0] - p["kt"] * w) / p["L"], e]
        sol = solve_ivp(rhs, (t[k], t[k + 1]), [out["i"][k], z[k]], method="DOP853", rtol=1e-12,
                        atol=1e-12)
        got.append(sol.y[:, -1])
    got = np.array(got)
    k1 = np.array(ks) + 1
    assert rel(got[:, 0], out["i"][k1]) < 1e-9
    assert rel(got[:, 1], z[k1]) < 1e-9


def test_induction_reference_matches_solve_ivp(shipped):
    """T_e M' + M = M_st(w0), M_st = 2 M_k/(s/s_k + s_k/s), s = (w_sync - w0)/w_sync (w0 held)."""
    from references import solve_ivp  # noqa: PLC0415 - checked: fails with the solver's message

    s = shipped["InductionMotor"]
    p, inp, out = _params(s["md"]), s["inp"], s["out"]
    t, w0 = inp["time"], inp["w0"]

    def kloss(w):
        sl = (p["w_sync"] - w) / p["w_sync"]
        return 0.0 if sl == 0.0 else 2.0 * p["M_k"] / (sl / p["s_k"] + p["s_k"] / sl)

    w_rec = np.concatenate([w0[:1], w0[:-1]])
    np.testing.assert_allclose(out["s"], (p["w_sync"] - w_rec) / p["w_sync"], rtol=1e-14, atol=1e-15)
    assert rel(out["M_st"], [kloss(w) for w in w_rec]) < 1e-14
    assert np.any(out["s"] < 0) and np.any(out["s"] > 0.5)      # motor and generator regions
    ks = _windows(t.size, (0, 1990, int(np.argmin(np.abs(w0 - p["w_sync"]))) - 10, t.size - 25))
    got = [solve_ivp(lambda tt, y, m=kloss(w0[k]): [(m - y[0]) / p["T_e"]], (t[k], t[k + 1]),
                     [out["M0"][k]], method="DOP853", rtol=1e-12, atol=1e-12).y[0, -1] for k in ks]
    assert rel(got, out["M0"][np.array(ks) + 1]) < 1e-9


@pytest.mark.parametrize("model", MODELS)
def test_manifest_states_the_reading_and_the_recording(shipped, model):
    s = shipped[model]
    root = ET.fromstring(s["manifest"])
    rel_ = {e.get("role"): e for e in root if e.tag == "Related"}
    assert set(rel_) == {"result", "input"}
    assert rel_["result"].get("source") == f"{model}_out.csv"
    assert rel_["input"].get("source") == f"{model}_in.csv"
    inp, res = rel_["input"].get("description"), rel_["result"].get("description")
    for phrase in ("sampled at the communication points", "held over each step", "no time twice",
                   "canInterpolateInputs=false"):
        assert phrase in inp, phrase
    for phrase in ("after doStep(t_k-1, h) and before the inputs of t_k are set",
                   "uses the inputs of row t_k-1", "at the start time, after the inputs of row t_0 are set",
                   "fmpy", "fmusim", "compliance checker", "independently of the FMU"):
        assert phrase in res, phrase
    ex = s["md"].defaultExperiment
    assert f"step {float(ex.stepSize) * 1e3:g} ms" in res
    # the feedthrough outputs named are those the model description gives input dependencies
    inputs = {v.name for v in s["md"].modelVariables if v.causality == "input"}
    ft = [u.variable.name for u in s["md"].outputs
          if any(d.name in inputs for d in (u.dependencies or []))]
    if ft:
        assert res.endswith("direct feedthrough: " + ", ".join(ft))
    else:
        assert res.endswith("no output has direct feedthrough")
    if model.startswith("GearTrain"):
        assert "between 2.999 s and 3 s and between 5.999 s and 6 s" in inp


def test_bare_fmpy_simulate_steps_at_8_ms(shipped):
    """fmpy 0.3.32 ``simulate_fmu`` without ``output_interval`` takes the DefaultExperiment's stepSize
    and doubles it while more than 1000 steps remain (8 s: 1 -> 8 ms); ``output_interval`` = 1e-3
    (``fmpy simulate --output-interval 1e-3``) gives the 1 ms grid."""
    s = shipped["GearTrainTorque"]
    r = run_job({"kind": "fmpy", "fmu": str(s["fmu"]), "start": 0.0, "stop": 8.0, "step": None,
                 "outputs": ["theta3"]})["out"]
    assert float(s["md"].defaultExperiment.stepSize) == 1e-3
    np.testing.assert_allclose(np.diff(r["time"]), 8e-3, rtol=1e-9)
    assert math.isclose(r["time"][-1], 8.0)
