"""Backlash and friction in the pythonfmu gear-train FMUs.

References, independent of the FMU's link code: the linear ExactStepper stepped here (the FMU with
every link parameter 0 must be it, bit for bit), closed forms (a drive that never reverses is the
linear FMU shifted by half the gap; the free flight across the gap takes ``g / w``), the FMU at
other communication steps (events are located, so the step does not matter), and Exudyn's RK44 on
the physical gear train with the same backlash (tolerance from Exudyn's own step convergence).
"""
from __future__ import annotations

import re

import numpy as np
import pytest

from fmu_helpers import drive_runtime_model, run_job
from torsionchain.chain import Chain
from torsionchain.fmu.model import FixedEndModel, TorqueModel, _FreeDeformationSystem
from torsionchain.params import GearTrain, ParameterError
from torsionchain.presets import PAPER_PHYSICAL
from torsionchain.profiles import trapezoid
from torsionchain.stepper import ExactStepper

LAM = 1e-4                     # stiffness-proportional damping b = LAM c [s]
GAP = 1e-4                     # mesh gap [m]
LINKS = ("backlash", "backlash01", "backlash23", "Mf", "bv", "Mst")
MODES = ("mesh_contact", "stuck3", "contact01", "contact23")


def damped(lam=LAM) -> dict:
    p = dict(PAPER_PHYSICAL)
    for k in ("01", "12", "23"):
        p["b" + k] = lam * p["c" + k]
    return p


def chain_of(p) -> Chain:
    return Chain.from_train(GearTrain.four_mass(**p))


def half_gap(p, gap=GAP) -> float:
    """The mesh's half gap reduced to the motor axis [rad]: (b/2) / rb1 (eq 2, d_12 = rb1 on the motor axis)."""
    return 0.5 * gap / chain_of(p).link_factor[1]


def run_model(cls, params, t, inputs, outputs):
    """Drive a runtime model directly (in process, :func:`fmu_helpers.drive_runtime_model`): the
    inputs of row k held over [t_k, t_k+1], row 0 set before initialization."""
    first = {n: v[0] for n, v in inputs.items()}
    steps = [(t[k + 1] - t[k], {n: v[k] for n, v in inputs.items()}, None) for k in range(t.size - 1)]
    rows, logs, m = drive_runtime_model(cls, dict(params, **first), steps, outputs)
    return dict(zip(outputs, np.array(rows, dtype=float).T)), logs, m


def fixed_inputs(t, prof, Mc=0.0):
    return {"phi0": prof.phi(t), "w0": prof.w(t), "eps0": prof.eps(t), "Mc": np.full_like(t, Mc)}


# ----------------------------------------------------------------------------- links off
@pytest.mark.parametrize("cls", [FixedEndModel, TorqueModel])
def test_zero_links_step_exactly_as_the_linear_stepper(cls):
    """All six link parameters 0 (set explicitly): the state is the linear ExactStepper's, bit for bit."""
    p = damped()
    ch = chain_of(p)
    t = np.arange(0.0, 0.3 + 5e-4, 1e-3)
    rng = np.random.default_rng(3)
    if cls is FixedEndModel:
        ins = {"eps0": rng.uniform(-50, 50, t.size), "Mc": rng.uniform(-5, 5, t.size)}
        system = ch.fixed_end()
        u = np.column_stack([ins["eps0"], ins["Mc"] / ch.ratio[3]])
    else:
        ins = {"M0": rng.uniform(-50, 50, t.size), "Mc": rng.uniform(-5, 5, t.size)}
        system = _FreeDeformationSystem(ch)
        u = np.column_stack([ins["M0"], ins["Mc"] / ch.ratio[3]])
    out, logs, m = run_model(cls, dict(p, **{k: 0.0 for k in LINKS}), t, ins, ["theta3", "F12"] + list(MODES))
    st = ExactStepper(system, hold="zoh", rtol=1e-10)
    x = np.zeros(system.state_space()[0].shape[0])
    for k in range(t.size - 1):
        x = st.step(x, u[k], u[k], t[k + 1] - t[k])
    assert np.array_equal(m.x, x) and logs == []
    assert [out[n][-1] for n in MODES] == [1, 0, 1, 1]


# ----------------------------------------------------------------------------- closed forms
def test_drive_that_never_reverses_is_the_linear_fmu_shifted_by_half_the_gap():
    """Starting on the drive flank (delta = -b/2, theta2 = theta3 = -g), a run-up that never
    reverses keeps the mesh closed: theta2, theta3 are the linear FMU's shifted by -g, F12 equal."""
    p = damped()
    g = half_gap(p)
    prof = trapezoid(10.0, 1.0, 2.0)               # run-up only within the run
    t = np.arange(0.0, 0.4 + 5e-4, 1e-3)
    names = ["theta1", "theta2", "theta3", "F12", "T23", "mesh_contact"]
    lin, _, _ = run_model(FixedEndModel, p, t, fixed_inputs(t, prof, Mc=-20.0), names)
    bl, logs, _ = run_model(FixedEndModel, dict(p, backlash=GAP, theta2_start=-g, theta3_start=-g), t,
                            fixed_inputs(t, prof, Mc=-20.0), names)
    assert not [m for _, m in logs if "opens" in m] and np.all(bl["mesh_contact"][1:] == -1)
    ref = np.max(np.abs(lin["theta3"]))
    assert np.max(np.abs(bl["theta1"] - lin["theta1"])) <= 1e-10 * ref
    for n in ("theta2", "theta3"):
        assert np.max(np.abs(bl[n] - (lin[n] - g))) <= 1e-10 * ref, n
    for n in ("F12", "T23"):
        assert np.max(np.abs(bl[n] - lin[n])) <= 1e-9 * np.max(np.abs(lin[n])), n


@pytest.mark.parametrize("h", [1e-4, 1e-3, 1e-2])
def test_free_flight_across_the_gap_takes_the_closed_form_time(h):
    """Rotor and gear 1 turn at w, gear 2 and the load stand, the mesh in the middle of its gap and
    no torque: the mesh closes at t = g / w exactly (located inside the step and logged)."""
    p = damped()
    w = 3.7
    params = dict(p, backlash=GAP, w0_start=w, dtheta2_start=-w, dtheta3_start=-w)
    t = np.arange(0.0, 2e-2 + h / 2, h)
    zero = np.zeros_like(t)
    out, logs, _ = run_model(TorqueModel, params, t, {"M0": zero, "Mc": zero}, ["mesh_contact"])
    closing = [m for lvl, m in logs if lvl == "info" and "mesh 1-2 closes on the drive flank" in m]
    t_event = float(re.match(r"t = (\S+) s", closing[0]).group(1))
    assert abs(t_event - half_gap(p) / w) <= 1e-12
    k = int(np.searchsorted(t, half_gap(p) / w))
    assert np.all(out["mesh_contact"][:k] == 0) and out["mesh_contact"][k] != 0


# ----------------------------------------------------------------------------- step independence
def test_results_do_not_depend_on_the_communication_step():
    """Backlash and stiction, a run-up and braking against a drag: the FMU at h = 1e-4, 1e-3 s and
    with 10 ms steps agrees at the common points (events located exactly, not on the grid)."""
    p = damped(2e-4)
    params = dict(p, backlash=GAP, Mf=20.0, bv=0.5, Mst=40.0)
    prof = trapezoid(10.0, 0.3, 0.6)
    names = ["theta1", "theta2", "theta3", "dtheta3", "F12", "mesh_contact", "stuck3"]
    res = {}
    for h in (1e-4, 1e-3, 1e-2):
        t = np.linspace(0.0, 0.7, int(round(0.7 / h)) + 1)
        res[h] = run_model(FixedEndModel, params, t, fixed_inputs(t, prof, Mc=-3.0), names)
    ref, ref_logs, _ = res[1e-2]
    assert len(ref_logs) >= 6 and {"opens", "sticks"} <= {w for _, m in ref_logs for w in m.split()}
    for h in (1e-4, 1e-3):
        got = {n: v[::int(round(1e-2 / h))] for n, v in res[h][0].items()}
        for n in ("theta1", "theta2", "theta3", "dtheta3"):
            err = np.max(np.abs(got[n] - ref[n])) / np.max(np.abs(ref[n]))
            assert err <= 1e-10, (h, n, err)
        assert np.array_equal(got["mesh_contact"], ref["mesh_contact"])
        assert np.array_equal(got["stuck3"], ref["stuck3"])


def test_a_long_step_is_taken_in_bounded_pieces():
    """One 2 s step with backlash equals 2000 steps of 1 ms (the long step is cut into pieces)."""
    p = damped()
    params = dict(p, backlash=GAP)
    names = ["theta3", "mesh_contact"]
    fine, _, _ = run_model(FixedEndModel, params, np.linspace(0, 2, 2001),
                           {"eps0": np.zeros(2001), "Mc": np.full(2001, -5.0)}, names)
    one, _, _ = run_model(FixedEndModel, params, np.array([0.0, 2.0]),
                          {"eps0": np.zeros(2), "Mc": np.full(2, -5.0)}, names)
    assert abs(one["theta3"][-1] - fine["theta3"][-1]) <= 1e-10 * np.max(np.abs(fine["theta3"]))
    assert one["mesh_contact"][-1] == fine["mesh_contact"][-1]


# ----------------------------------------------------------------------------- bad input
def _reducer(variant):
    """A train FMU's runtime model: the two-stage reducer of examples/ (links named after the train)."""
    from pathlib import Path

    from torsionchain.fmu.model import make_models
    from torsionchain.fmu.train_build import spec_from_file

    return make_models(spec_from_file(Path(__file__).resolve().parents[1] / "examples"
                                      / "two_stage_reducer.toml"))[variant]


_FOUR_MASS_BAD = [(dict(backlash=-1e-5), "backlash"), (dict(backlash23=float("nan")), "backlash23"),
                  (dict(bv=-1.0), "bv"), (dict(Mf=2.0, Mst=1.0), "Mst"), (dict(Mst=float("inf")), "Mst")]
_TRAIN_BAD = [(dict(backlash_stage1=-1e-6), "backlash_stage1"), (dict(Mf_load=2.0, Mst_load=1.0), "Mst_load"),
              (dict(bv_load=float("nan")), "bv_load")]


@pytest.mark.parametrize("model, values, field",
                         [(m, v, f) for m in ("FixedEnd", "Torque") for v, f in _FOUR_MASS_BAD]
                         + [("reducer-" + m, v, f) for m in ("FixedEnd", "Torque") for v, f in _TRAIN_BAD])
def test_bad_link_parameters_are_refused_naming_the_variable(model, values, field):
    cls = ({"FixedEnd": FixedEndModel, "Torque": TorqueModel}[model] if not model.startswith("reducer")
           else _reducer(model.split("-")[1]))
    m = cls()
    for k, v in values.items():
        m.set(k, v)
    m.enter_initialization()
    with pytest.raises(ParameterError, match=rf"^{field} = "):
        m.exit_initialization()
    assert m.phase == "error"
    ok, msgs = m.step(0.0, 1e-3)
    assert not ok and "initialization failed" in msgs[0][1]


# ----------------------------------------------------------------------------- through fmpy
def _reversal_job(fmu, p, t, prof, extra=None):
    g = half_gap(p)
    params = dict(p, backlash=GAP, theta2_start=-g, theta3_start=-g, **(extra or {}))
    return {"kind": "simulate", "fmu": fmu, "t": t, "inputs": fixed_inputs(t, prof), "params": params,
            "outputs": ["theta1", "theta2", "theta3", "F12", "mesh_contact", "stuck3"]}


def test_fmu_reversal_through_fmpy_matches_exudyn(fmus):
    """The run-up and braking of validate's reversal check, the FixedEnd FMU run by fmpy (1 ms
    steps, eps0 held), against Exudyn's RK44 on the physical train with the same mesh gap."""
    pytest.importorskip("exudyn")
    from torsionchain.validation.nonlinear_checks import _exudyn

    p = damped()
    prof = trapezoid(10.0, 0.1, 0.2)
    t = np.arange(0.0, 0.2 + 5e-4, 1e-3)
    res = run_job(_reversal_job(fmus["fixed"], p, t, prof))
    assert res["init_status"] == 0 and set(res["statuses"]) <= {0}
    fmu = np.column_stack([res["out"][f"theta{s}"] for s in (1, 2, 3)])
    runs = {}
    for h in (2e-5, 1e-5):
        _, te, th = _exudyn("reversal", h)
        runs[h] = th[np.searchsorted(te, t - 1e-9)]
    tol = 3.0 * np.max(np.abs(runs[2e-5] - runs[1e-5]))
    err = np.max(np.abs(fmu - runs[1e-5]))
    print(f"FMU vs Exudyn: max |theta err| = {err:.3e} rad, tolerance {tol:.3e} rad, peak {np.max(np.abs(fmu)):.3e} rad")
    assert err <= tol, (err, tol)
    mc = res["out"]["mesh_contact"]
    assert {-1, 0, 1} <= set(mc.tolist())             # drive flank, the gap at the reversal, coast flank
    events = [m for (_, st, cat, m) in res["logs"] if cat == "logInfo" and "mesh 1-2" in m]
    assert any("opens" in m for m in events) and any("coast flank" in m for m in events)


def test_fmu_state_round_trip_with_the_mesh_open(fmus):
    """fmi2GetFMUstate/SetFMUstate and (de)serialization while the mesh is in its gap: the run
    continues bit for bit (the mode and the integrated rotor are part of the state)."""
    p = damped()
    prof = trapezoid(10.0, 0.1, 0.2)
    t = np.arange(0.0, 0.2 + 5e-4, 1e-3)
    full = run_job(_reversal_job(fmus["fixed"], p, t, prof, dict(Mf=5.0, Mst=10.0)))["out"]
    open_ = np.flatnonzero(full["mesh_contact"][:-20] == 0)
    split = int(open_[open_ > 10][0])             # the mesh opens at the reversal
    job = dict(_reversal_job(fmus["fixed"], p, t, prof, dict(Mf=5.0, Mst=10.0)), kind="state", split=split)
    res = run_job(job)
    for n in job["outputs"]:
        np.testing.assert_array_equal(res["A"][n], full[n][split + 1:], err_msg=n)
        np.testing.assert_array_equal(res["B"][n], res["A"][n], err_msg=n)
        np.testing.assert_array_equal(res["C"][n], res["A"][n], err_msg=n)
    assert res["bytes"] == res["bytes_again"]


def test_bad_link_parameters_through_fmpy(fmus):
    cases = [{"fmu": fmus["fixed"], "actions": [["init", {"Mf": 2.0, "Mst": 1.0}, {}], ["step", 0.0, 1e-3]]},
             {"fmu": fmus["torque"], "actions": [["init", {"backlash": -1e-5}, {}], ["step", 0.0, 1e-3]]},
             {"fmu": fmus["torque"], "actions": [["init", {"backlash": 1e-5}, {}], ["step", 0.0, 1e-3]]}]
    bad_mst, bad_gap, good = run_job({"kind": "actions", "cases": cases})["cases"]
    for case, field in ((bad_mst, "Mst = 1.0"), (bad_gap, "backlash = -1e-05")):
        (_, st_init, _), (_, st_step, _) = case["actions"]
        assert st_init >= 3 and st_step >= 2           # pythonfmu 0.7.0: fmi2Fatal (no fmi2Error path)
        assert any(field in m for (_, st, _, m) in case["logs"] if st == 3), case["logs"]
    assert [a[1] for a in good["actions"]] == [0, 0]


def test_a_step_too_long_for_the_event_search_is_refused():
    """More than a million pieces (the native FMUs' limit too): fmi2Discard with the longest step
    named, the state unchanged; a step of half that length is taken."""
    from torsionchain.fmu.links import MAX_PIECES

    m = FixedEndModel()
    m.set("backlash", GAP)
    m.enter_initialization()
    m.exit_initialization()
    x0 = m.x.copy()
    longest = MAX_PIECES * m._linked.piece
    ok, msgs = m.step(0.0, 2.0 * longest)
    assert not ok and "too long for the event search" in msgs[0][1] and f"{longest:.6g} s" in msgs[0][1]
    assert np.array_equal(m.x, x0) and m.time == 0.0
    assert m._linked.refusal(0.5 * longest) is None
