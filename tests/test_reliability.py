"""Reliability of the FMUs GearTrainTorque and GearTrainFixedEnd: faults, misuse, long runs.

This module is long because it is the one battery of FMU faults and hostile-master
cases (at the end), each driven from its own process; the jobs live in
reliability_helpers.py.

Every fault is driven from two hosts, for each FMU:

* **fmpy** -- the low-level ``fmpy.fmi2.FMU2Slave`` in a fresh process per job
  (tests/reliability_helpers.py, through ``torsionchain.hosts.isolated.run_isolated``);
* **the C host** -- torsionchain/hosts/c/fmi2_host.c and its fault modes (``badparam``, ``nanstep``,
  ``lifecycle``, ``cycles``, ``interleave``, ``badstate``, ``drift``, plus the older ``badstep`` and
  ``reset``); a host that survives exits with its own status (0 all checks passed, 2 an FMI call
  failed in a plain run, 3 a check failed) -- never with a signal.

What pythonfmu 0.7.0 can report (README, "Bad input"): a Python exception is ``fmi2Fatal`` (4) with
the message logged, ``do_step`` returning False is ``fmi2Discard`` (2); ``fmi2Error`` cannot occur.

Documented behaviour (asserted below):

=====================================  ==========================================================
fault                                  status (both hosts) and message
=====================================  ==========================================================
J0 = -1, c12 = NaN, rb1 = 0            fmi2SetReal OK, fmi2ExitInitializationMode **Fatal**,
                                       logged ``invalid parameter: J0 = -1.0: must be > 0``; a
                                       later fmi2DoStep Discard (``initialization failed (...)``),
                                       fmi2GetReal OK with NaN, fmi2FreeInstance fine; the process
                                       goes on (a new instance runs normally)
NaN / +-inf input mid-run              fmi2SetReal OK (warning logged), fmi2DoStep **Discard**
                                       (``non-finite input (M0 = nan)``), state unchanged; a retry
                                       with the good input equals an undisturbed run bit for bit
step 0, -0, < 0, NaN, inf              **Discard** (``communication step size must be > 0 and
                                       finite``), state unchanged
step 1e6 .. 1e12 s (damped)            OK, the static (closed-form) deflection to 1e-9
doStep before / in initialization      **Discard** (``fmi2ExitInitializationMode has not been
                                       called``); fmi2GetReal before initialization: OK, the
                                       initial outputs from the start values
getReal after fmi2Terminate            OK, the last values (defined behaviour)
doStep after fmi2Terminate             **Discard** (``the instance is terminated``)
corrupted / truncated / foreign state  fmi2DeSerializeFMUstate **Fatal** (checksum, header,
                                       ``belongs to``, runtime, format); a checksum-valid state
                                       with invalid parameters: fmi2SetFMUstate **Fatal**
=====================================  ==========================================================

The parameter fuzz covers the physical four-mass trains through the FMU runtime's own validation
and reduction; random *reduced* chains (2..6 bodies) and the extreme reduced chains are already
fuzzed for the same invariants in tests/test_modal.py (``test_free_system_has_exactly_one_rigid_mode``,
``test_fixed_end_stiffness_is_spd_with_series_spring_inverse``,
``test_extreme_chains_accurate_or_warned``) and are not repeated here.
"""
from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, event, given, settings
from hypothesis import strategies as st

pytest.importorskip("pythonfmu")
pytest.importorskip("fmpy")

from conftest import free_matrices  # noqa: E402
from fmu_helpers import run_job  # noqa: E402
from reliability_helpers import CHost, corrupted_states, run_rjob  # noqa: E402

from torsionchain import hosts  # noqa: E402
from torsionchain.chain import Chain  # noqa: E402
from torsionchain.params import GearTrain  # noqa: E402
from torsionchain.presets import PAPER_PHYSICAL  # noqa: E402
from torsionchain.response import static_error  # noqa: E402

P = dict(PAPER_PHYSICAL)
I12 = P["rb2"] / P["rb1"]
NAN, INF = float("nan"), float("inf")
KEYS = ("torque", "fixed")
MODEL = {"torque": "GearTrainTorque", "fixed": "GearTrainFixedEnd"}
OTHER = {"torque": "fixed", "fixed": "torque"}
BAD_PARAMS = [("J0", -1.0), ("c12", NAN), ("rb1", 0.0)]
PARAMS = {"b12": 2.0e4}                          # mesh damping: a non-proportionally damped chain
PARAMS_B = {"J3": 30.0, "c12": 5.0e8}            # the second instance of the interleaving checks
SPEC = {
    "torque": dict(inputs={"M0": 40.0, "Mc": -20.0}, inputs_b={"M0": -25.0, "Mc": -50.0},
                   fault_input="M0",
                   outputs=["q0", "w0", "q3", "theta1", "theta2", "theta3", "dtheta1", "dtheta3", "T01",
                            "F12", "T23"]),
    "fixed": dict(inputs={"phi0": 0.1, "w0": 2.0, "eps0": 10.0, "Mc": -20.0},
                  inputs_b={"eps0": -5.0, "Mc": -50.0}, fault_input="eps0",
                  outputs=["theta1", "theta2", "theta3", "dtheta1", "dtheta3", "q3", "w3", "T01", "F12",
                           "T23", "M0"]),
}
MB = 1024           # kB


# ------------------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def c_host_exe(tmp_path_factory):
    if shutil.which(os.environ.get("CC", "gcc")) is None:
        pytest.skip("no C compiler (gcc) for the C host")
    return hosts.compile_c_host(tmp_path_factory.mktemp("rel_c_host"))


@pytest.fixture(scope="module")
def chost(fmus, c_host_exe, tmp_path_factory):
    work = tmp_path_factory.mktemp("rel_c_work")
    return {k: CHost(c_host_exe, fmus[k], work / k) for k in KEYS}


_FAULTS: dict = {}


@pytest.fixture(scope="module")
def fmpy_faults(fmus):
    """The whole fmpy fault battery, one subprocess per FMU, run once."""
    def get(key):
        if key not in _FAULTS:
            s = SPEC[key]
            _FAULTS[key] = run_rjob({
                "kind": "faults", "fmu": fmus[key], "foreign_fmu": fmus[OTHER[key]],
                "inputs": s["inputs"], "params": PARAMS, "outputs": s["outputs"],
                "fault_input": s["fault_input"], "step": 1e-3, "n_steps": 40, "bad_params": BAD_PARAMS,
                "params_b": PARAMS_B, "inputs_b": s["inputs_b"]})
        return _FAULTS[key]
    yield get
    _FAULTS.clear()


def _errors(logs, min_status=3):
    return [m for (_, st, _, m) in logs if st >= min_status]


def _not_a_crash(res):
    """The C host ended through its own exit path (0 / 2 / 3), not by a signal or a usage error."""
    assert res.returncode in (hosts.C_HOST_OK, hosts.C_HOST_FMI_ERROR, hosts.C_HOST_CHECK_FAILED), \
        (res.returncode, res.stderr[-3000:])


def _all_pass(res, names=None):
    _not_a_crash(res)
    failed = {n: d for n, (ok, d) in res.checks.items() if not ok}
    assert not failed, (failed, res.stderr[-3000:])
    if names is not None:
        assert sorted(res.checks) == sorted(names), sorted(res.checks)
    assert res.returncode == hosts.C_HOST_OK


def _c_run(chost, key, mode, **kw):
    s = SPEC[key]
    kw.setdefault("params", PARAMS)
    kw.setdefault("inputs", s["inputs"])
    kw.setdefault("outputs", s["outputs"])
    kw.setdefault("stop", 0.04)
    kw.setdefault("step", 1e-3)
    return chost[key].run(mode, **kw)


# ================================================================== invalid parameters
@pytest.mark.parametrize("key", KEYS)
def test_invalid_parameters_fmpy(fmpy_faults, key):
    res = fmpy_faults(key)
    for case in res["bad_params"]:
        name, value = case["name"], case["value"]
        # setters accept (the value is checked with the others at initialization) ...
        assert (case["set"], case["enter"]) == (0, 0), case
        # ... fmi2ExitInitializationMode fails: fmi2Fatal, the only failure pythonfmu can report there
        assert case["exit"] == 4, case
        errors = [m for (_, st, cat, m) in case["logs"] if st == 3 and cat == "logStatusError"]
        assert any(f"invalid parameter: {name} = {value!r}" in m for m in errors), case["logs"]
        # the instance is not usable, but answers: a step is discarded, getReal gives NaN
        assert case["step"] == 2 and case["get"] == 0 and math.isnan(case["get_value"][0])
        discards = [m for (_, st, cat, m) in case["logs"] if st == 2 and cat == "logStatusDiscard"]
        assert any("initialization failed" in m and f"{name} = {value!r}" in m for m in discards)
        assert case["free"] == 0
    # the process is healthy: a new instance runs the whole grid
    rows = np.array(res["healthy_after"])
    assert rows.shape == (41, len(SPEC[key]["outputs"])) and np.all(np.isfinite(rows))


@pytest.mark.parametrize("key", KEYS)
def test_invalid_parameters_c_host(chost, key):
    h = chost[key]
    extra = sum((h.set_arg("--bad-set", n, v) for n, v in BAD_PARAMS), [])
    res = _c_run(chost, key, "badparam", extra=extra)
    _all_pass(res, [f"badparam[{h.vr[n]}={'%.17g' % v}]" for n, v in BAD_PARAMS] + ["healthy_after"])
    for name, value in BAD_PARAMS:
        det = res.detail(f"badparam[{h.vr[name]}={'%.17g' % value}]")
        assert det["failed"] == "fmi2ExitInitializationMode" and det["status"] == "fmi2Fatal", det
        assert det["set_status"] == "fmi2OK" and det["step_status"] == "fmi2Discard", det
        assert f"invalid parameter: {name} = {value!r}" in det["first_error"], det
    assert res.checks["healthy_after"][0]
    # a plain simulation with a bad parameter: exit status 2 (an FMI call failed), with the message
    for name, value in BAD_PARAMS:
        sim = _c_run(chost, key, "simulate", params={**PARAMS, name: value})
        assert sim.returncode == hosts.C_HOST_FMI_ERROR, (sim.returncode, sim.stderr[-2000:])
        assert "fmi2ExitInitializationMode returned fmi2Fatal" in sim.stderr
        assert f"[fmu fmi2Error] instance logStatusError: {MODEL[key]} (instance): invalid parameter: " \
               f"{name} = {value!r}" in sim.stderr
        assert len(sim.rows) == 0


# ================================================================== NaN inputs mid-run
@pytest.mark.parametrize("key", KEYS)
def test_nan_input_mid_run_fmpy(fmpy_faults, key):
    res = fmpy_faults(key)["nan"]
    u = SPEC[key]["fault_input"]
    for tr in res["tries"]:
        assert tr["set"] == 0, tr                        # accepted, with a warning ...
        assert tr["step"] == 2, tr                       # ... the step is discarded
        assert tr["outputs"] == res["at_k"]              # state unchanged (good input set again)
        warn = [m for (_, st, _, m) in tr["logs"] if st == 1]
        err = _errors(tr["logs"], 2)                    # the reason, logged with the status: fmi2Discard
        assert any(f"input {u} = {tr['value']!r} is not finite" in m for m in warn), tr["logs"]
        assert any(f"non-finite input ({u} = {tr['value']!r})" in m and "state unchanged" in m
                   for m in err), tr["logs"]
    if key == "fixed":      # M0 = J0 eps0 - ... feeds the bad input through while it is set
        assert math.isnan(res["tries"][0]["outputs_bad_input"][-1])
    # the retry with the good input continues exactly like an undisturbed run
    np.testing.assert_array_equal(np.array(res["retry"]), np.array(res["reference"]))


@pytest.mark.parametrize("key", KEYS)
def test_nan_input_mid_run_c_host(chost, key):
    h, u = chost[key], SPEC[key]["fault_input"]
    extra = sum((h.set_arg("--fault-in", u, v) for v in (NAN, INF, -INF)), []) + ["--split", "17"]
    res = _c_run(chost, key, "nanstep", extra=extra)
    _all_pass(res)
    names = [n for n in res.checks if n.startswith("nanstep[")]
    assert len(names) == 3
    for n in names:
        det = res.detail(n)
        assert det["status"] == "fmi2Discard" and det["outputs_unchanged"] == "1", det
        assert det["set_status"] == "fmi2OK" and det["worst_logged"] == "fmi2Discard"   # as returned
        assert f"non-finite input ({u} = " in det["first_error"] and "state unchanged" in det["first_error"]
    assert res.checks["nan_retry"][0] and "first_difference=-1" in res.checks["nan_retry"][1]


# ================================================================== step sizes
@pytest.mark.parametrize("key", KEYS)
def test_bad_step_sizes_fmpy(fmpy_faults, key):
    res = fmpy_faults(key)["steps"]
    assert [tr["h"] for tr in res["tries"]][:4] == [0.0, -0.0, -1e-3, -1e6]
    for tr in res["tries"]:
        assert tr["status"] == 2, tr
        assert tr["outputs"] == res["before"]
        assert any("communication step size must be > 0 and finite" in m and "state unchanged" in m
                   for m in _errors(tr["logs"], 2)), tr["logs"]
    assert res["before"] == res["reference_before"]
    assert res["good_status"] == 0 and res["after_good"] == res["reference"]


@pytest.mark.parametrize("key", KEYS)
def test_bad_step_sizes_c_host(chost, key):
    res = _c_run(chost, key, "badstep",
                 extra=sum((["--bad-step", repr(hh)] for hh in (0.0, -0.0, -1e-3, -1e6, NAN, INF)), []))
    _all_pass(res)
    assert len(res.checks) == 6
    for n, (_, d) in res.checks.items():
        assert "status=fmi2Discard" in d and "worst_logged=fmi2Discard" in d, d
        assert "step size must be > 0 and finite" in d


def _static_case():
    """Damped (b = 1e-3 c), Mc = -30 N m held; the rotor balanced (torque FMU: M0 = -Mc/i12)."""
    ch0 = Chain.from_train(GearTrain.four_mass(**P))
    b = 1e-3 * ch0.c / ch0.link_factor**2
    params = dict(P, b01=b[0], b12=b[1], b23=b[2])
    Mc = -30.0
    st_ = static_error(Chain.from_train(GearTrain.four_mass(**params)).fixed_end(),
                       np.array([0.0, 0.0, Mc / I12]))
    inputs = {"torque": {"M0": -Mc / I12, "Mc": Mc}, "fixed": {"phi0": 0.0, "w0": 0.0, "eps0": 0.0, "Mc": Mc}}
    return params, inputs, st_.theta


@pytest.mark.parametrize("key", KEYS)
def test_huge_step_is_finite_and_reaches_the_static_limit(fmus, chost, key):
    params, inputs, theta_static = _static_case()
    inputs = inputs[key]
    names = ["theta1", "theta2", "theta3", "dtheta1", "dtheta2", "dtheta3"] + (["q0", "w0"] if key == "torque"
                                                                                 else ["M0"])
    t = np.array([0.0, 1e6, 2e6])
    res = run_job({"kind": "simulate", "fmu": fmus[key], "t": t, "params": params, "outputs": names,
                   "inputs": {n: np.full(t.size, v) for n, v in inputs.items()}})
    assert res["init_status"] == 0 and res["statuses"] == [0, 0], res["logs"]
    out = res["out"]
    for n in names:
        assert np.all(np.isfinite(out[n])), n
    for s in (1, 2, 3):
        for k in (1, 2):
            # exact with the split long step (was 3e-5 off at h = 1e6 s)
            assert abs(out[f"theta{s}"][k] / theta_static[s - 1] - 1) < 1e-9, (s, k)
    if key == "torque":
        assert np.max(np.abs(out["w0"])) < 1e-6
    else:
        assert out["M0"][-1] == pytest.approx(30.0 / I12, rel=1e-4)      # M0 = -Mc/i12 (static)
    # the C host on the same grid: OK, and the same numbers bit for bit
    c = chost[key].run("simulate", stop=2e6, step=1e6, params=params, inputs=inputs, outputs=names)
    assert c.returncode == 0, c.stderr[-2000:]
    rows = np.array(c.rows)
    np.testing.assert_array_equal(rows[:, 0], t)
    for j, n in enumerate(names):
        np.testing.assert_array_equal(rows[:, 1 + j], out[n], err_msg=n)


# ================================================================== lifecycle misuse
@pytest.mark.parametrize("key", KEYS)
def test_lifecycle_misuse_fmpy(fmpy_faults, key):
    life = fmpy_faults(key)["lifecycle"]
    st, logs = life["dostep_before_init"]
    assert st == 2 and any("fmi2ExitInitializationMode has not been called" in m for m in _errors(logs, 2))
    st, vals = life["getreal_before_init"]
    assert st == 0 and np.all(np.isfinite(vals))               # initial outputs of the start values
    st, logs = life["dostep_in_initialization_mode"]
    assert st == 2 and any("has not been called" in m for m in _errors(logs, 2))
    assert life["exit_after_refused_step"] == 0 and life["terminate"] == 0
    st, vals, last = life["getreal_after_terminate"]
    assert st == 0 and vals == last                            # defined: the last values
    st, logs = life["dostep_after_terminate"]
    assert st == 2 and any("the instance is terminated" in m for m in _errors(logs, 2))
    st, vals = life["getreal_after_refused_step"]
    assert st == 0 and vals == last
    assert life["terminate_twice"] == 0 and life["free"] == 0


@pytest.mark.parametrize("key", KEYS)
def test_lifecycle_misuse_c_host(chost, key):
    res = _c_run(chost, key, "lifecycle")
    _all_pass(res, ["dostep_before_init", "getreal_before_init", "dostep_in_initialization_mode",
                    "init_after_refused_step", "terminate", "getreal_after_terminate",
                    "setreal_after_terminate", "dostep_after_terminate", "getreal_after_refused_step"])
    assert res.detail("dostep_before_init")["status"] == "fmi2Discard"
    assert "has not been called" in res.detail("dostep_before_init")["first_error"]
    assert res.detail("getreal_before_init")["status"] == "fmi2OK"
    assert res.detail("dostep_in_initialization_mode")["status"] == "fmi2Discard"
    assert res.detail("getreal_after_terminate") == {"status": "fmi2OK", "values_equal_last": "1",
                                                     "messages": "0"}
    assert "the instance is terminated" in res.detail("dostep_after_terminate")["first_error"]


# ================================================================== memory: instantiate/free cycles
@pytest.mark.parametrize("key", KEYS)
def test_instantiate_free_cycles_memory_fmpy(fmus, key, record_property):
    res = run_rjob({"kind": "cycles", "fmu": fmus[key], "cycles": 1000, "warmup": 50})
    record_property("fmpy_cycles", res)
    print(f"\n{key} fmpy: VmRSS {res['rss_warm_kb']} kB after 50 cycles, {res['rss_end_kb']} kB after "
          f"1000 more: +{res['growth_kb']} kB (trace {res['trace_kb']})")
    assert res["growth_kb"] < 10 * MB, res


@pytest.mark.parametrize("key", KEYS)
def test_instantiate_free_cycles_memory_c_host(chost, key, record_property):
    for full in ([], ["--full-cycle"]):
        res = chost[key].run("cycles", logging=False, outputs=[],
                             extra=["--cycles", "1000", "--warmup", "50", "--max-growth-kb", str(10 * MB)] + full)
        _all_pass(res, ["cycles"])
        det = res.detail("cycles")
        record_property(f"c_host_cycles{'_full' if full else ''}", det)
        print(f"\n{key} C host {'full ' if full else ''}cycles: VmRSS {det['rss_warm_kb']} -> "
              f"{det['rss_end_kb']} kB: +{det['growth_kb']} kB ({det['per_cycle_bytes']} B/cycle)")
        assert int(det["growth_kb"]) < 10 * MB


# ================================================================== two instances interleaved
@pytest.mark.parametrize("key", KEYS)
def test_interleaved_instances_fmpy(fmpy_faults, key):
    r = fmpy_faults(key)["interleave"]
    assert r["solo_a"] != r["solo_b"]                          # they really differ
    np.testing.assert_array_equal(np.array(r["int_a"]), np.array(r["solo_a"]))
    np.testing.assert_array_equal(np.array(r["int_b"]), np.array(r["solo_b"]))


@pytest.mark.parametrize("key", KEYS)
def test_interleaved_instances_c_host(chost, key):
    h = chost[key]
    extra = sum((h.set_arg("--set2", n, v) for n, v in {**PARAMS, **PARAMS_B}.items()), [])
    extra += sum((h.set_arg("--in2", n, v) for n, v in {**SPEC[key]["inputs"], **SPEC[key]["inputs_b"]}.items()), [])
    res = _c_run(chost, key, "interleave", extra=extra)
    _all_pass(res, ["interleave_A", "interleave_B", "instances_differ"])


# ================================================================== fmi2Reset
@pytest.mark.parametrize("key", KEYS)
def test_reset_rerun_bit_identical_fmpy(fmpy_faults, key):
    r = fmpy_faults(key)["reset"]
    assert r["status"] == 0 and r["status_mid"] == 0
    first = np.array(r["first"])
    np.testing.assert_array_equal(np.array(r["second"]), first)     # reset after terminate
    np.testing.assert_array_equal(np.array(r["third"]), first)      # reset in the middle of a run


@pytest.mark.parametrize("key", KEYS)
def test_reset_rerun_bit_identical_c_host(chost, key):
    res = _c_run(chost, key, "reset")
    _all_pass(res, ["reset_rerun"])


# ================================================================== corrupted serialized state
def _check_state_messages(messages: dict, key):
    """``messages[name]`` = the logged error text of the refusal of case ``name``."""
    other = MODEL[OTHER[key]]
    expect = {"flip@40": "checksum mismatch", "truncate@0": "bad header", "zeros": "bad header",
              "foreign_fmu": f"belongs to '{other}'", "sealed_other_model": f"belongs to '{other}'",
              "sealed_other_runtime": "made by runtime", "sealed_version_2": "unknown state format",
              "sealed_short_x": "state vector must have", "sealed_nan_x": "non-finite values",
              "sealed_inf_time": "non-finite time", "sealed_negative_J0": "J0 = -1.0: must be > 0",
              "sealed_nan_c12": "c12 = nan", "sealed_zero_rb1": "rb1 = 0.0", "sealed_not_json": "malformed"}
    for name, text in expect.items():
        assert text in messages[name], (name, messages[name])


@pytest.mark.parametrize("key", KEYS)
def test_corrupted_state_bytes_fmpy(fmpy_faults, key):
    r = fmpy_faults(key)["badstate"]
    assert r["good"].startswith(b"TCFMUST1")
    messages = {}
    for name, case in r["cases"].items():
        # refused by fmi2DeSerializeFMUstate, or (valid checksum, invalid parameters) by fmi2SetFMUstate
        assert case["deserialize"] == 4 or (case["deserialize"] == 0 and case["set"] == 4), (name, case)
        errs = _errors(case["logs"])
        assert errs, name
        messages[name] = " ".join(errs)
    assert all(r["cases"][n]["set"] == 4 for n in ("sealed_negative_J0", "sealed_nan_c12", "sealed_zero_rb1"))
    _check_state_messages(messages, key)
    # the good bytes still restore the state exactly
    assert r["restored"] == r["at_k"] and r["again"] == r["cont"]


@pytest.fixture(scope="module")
def good_states(chost, tmp_path_factory):
    """The serialized state at step 20 of each FMU, written by the C host itself."""
    d = tmp_path_factory.mktemp("rel_states")
    out = {}
    for key in KEYS:
        f = d / f"{key}.state"
        res = _c_run(chost, key, "serialize", extra=["--split", "20", "--dump-state", str(f)])
        _all_pass(res)
        out[key] = f.read_bytes()
    return out


@pytest.mark.parametrize("key", KEYS)
def test_corrupted_state_bytes_c_host(chost, good_states, key, tmp_path):
    cases = corrupted_states(good_states[key], good_states[OTHER[key]])
    extra = ["--split", "20"]
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
        extra += ["--try-state", str(tmp_path / name)]
    res = _c_run(chost, key, "badstate", extra=extra)
    _all_pass(res)
    assert res.checks["badstate_recovery"][0]
    assert f"bytes={len(good_states[key])}" in res.checks["badstate_recovery"][1]
    files = {n[len("badstate[file:"):-1]: n for n in res.checks if n.startswith("badstate[file:")}
    assert sorted(files) == sorted(cases)
    messages = {}
    for name, check in files.items():
        det = res.detail(check)
        assert det["deserialize"] == "fmi2Fatal" or det["set"] == "fmi2Fatal", (name, det)
        messages[name] = det["first_error"]
    _check_state_messages(messages, key)
    builtin = [n for n in res.checks if n.startswith("badstate[") and "file:" not in n]
    assert len(builtin) == 14          # 7 flips, 5 truncations, an extra byte, zeros


# ================================================================== long runs: drift
REST_OUT = ["q0", "q1", "q2", "q3", "w0", "w1", "w2", "w3", "theta1", "theta2", "theta3",
            "dtheta1", "dtheta2", "dtheta3", "T01", "F12", "T23", "err3"]


#: the long campaigns' step counts: 10^4 in the default suite, 10^5 (100 s at 1 ms) with -m slow
LONG_RUNS = [pytest.param(10_000, id="1e4"), pytest.param(100_000, marks=pytest.mark.slow, id="1e5")]


@pytest.mark.parametrize("n_steps", LONG_RUNS)
def test_torque_fmu_at_rest_no_drift(fmus, n_steps):
    """n steps (h = 1 ms) at rest, inputs M0 = Mc = 0 set before every step: every output stays 0.0."""
    res = run_rjob({"kind": "drift", "fmu": fmus["torque"], "inputs": {"M0": 0.0, "Mc": 0.0},
                    "params": PARAMS, "outputs": REST_OUT, "step": 1e-3, "n_steps": n_steps, "every": 100})
    print(f"\nat rest, {n_steps} steps: {res['samples']} samples, {res['differing']} differ, "
          f"{res['wall_s']:.1f} s")
    assert res["ref"] == [0.0] * len(REST_OUT)
    assert res["differing"] == 0 and res["last"] == res["ref"] and res["samples"] == n_steps // 100
    assert not res["warnings"]


@pytest.mark.parametrize("n_steps", LONG_RUNS)
def test_torque_fmu_in_loaded_equilibrium(fmus, n_steps):
    """Static equilibrium under load (Mc = -30, M0 = -Mc/i12, starting at the static deflection):
    not exactly representable, so it is a measurement: the deformations stay at the static values to
    ~1e-13 relative; the rotor picks up a rounding drift (measured after 100 s: w0 ~ 1e-12 rad/s,
    q0 ~ 6e-11 rad)."""
    params, inputs, theta = _static_case()
    start = {f"theta{s}_start": float(theta[s - 1]) for s in (1, 2, 3)}
    res = run_rjob({"kind": "drift", "fmu": fmus["torque"], "inputs": inputs["torque"],
                    "params": {**params, **start}, "outputs": REST_OUT, "step": 1e-3, "n_steps": n_steps,
                    "every": 100})
    dev = res["dev"]
    print(f"\nloaded equilibrium, {n_steps} steps: max |deviation| " +
          ", ".join(f"{n} {dev[n]:.2e}" for n in ("q0", "w0", "theta1", "theta3", "dtheta3", "T23")))
    for s in (1, 2, 3):
        assert dev[f"theta{s}"] <= 1e-12 * abs(theta[s - 1]), (s, dev)
        assert dev[f"dtheta{s}"] < 1e-12
    assert dev["w0"] < 1e-10 and dev["q0"] < 1e-8
    assert dev["T23"] < 1e-9 * 30.0


@pytest.mark.slow
def test_torque_fmu_at_rest_1e7_steps_no_drift_c_host(chost):
    """10^7 steps (h = 1 ms, 10^4 s) in the C host at rest; outputs read every 1000 steps.
    Measured: ~5.5 min (21 us/step + 11 us for fmi2SetReal of the inputs), every output exactly 0."""
    res = chost["torque"].run("drift", stop=1e4, step=1e-3, params=PARAMS, inputs={"M0": 0.0, "Mc": 0.0},
                              outputs=REST_OUT, extra=["--every", "1000"], timeout=1800)
    _all_pass(res, ["drift"])
    det = res.detail("drift")
    assert det["steps"] == "10000000" and det["samples"] == "10000" and det["differing_samples"] == "0"
    assert all(v == 0.0 for v in res.values.values())


# ================================================================== long runs: energy balance
def _expm_ld(A):
    """exp(A) in extended precision (numpy longdouble, 64-bit mantissa): scaling, Taylor, squaring."""
    A = np.asarray(A, dtype=np.longdouble)
    nrm = float(np.max(np.sum(np.abs(A), axis=1)))
    s = max(0, int(np.ceil(np.log2(nrm / 0.25)))) if nrm > 0 else 0
    A = A / np.longdouble(2) ** s
    X = np.eye(A.shape[0], dtype=np.longdouble)
    term = X.copy()
    for j in range(1, 40):
        term = term @ A / j
        X = X + term
    for _ in range(s):
        X = X @ X
    return X


def _van_loan(F, Q, h, scale):
    """``int_0^h exp(F' s) Q exp(F s) ds`` by Van Loan's block exponential, in the coordinates
    ``z~ = scale * z`` (a diagonal similarity that only improves the conditioning)."""
    from scipy.linalg import expm

    Fs = scale[:, None] * F / scale[None, :]
    Qs = Q / scale[:, None] / scale[None, :]
    n = F.shape[0]
    C = np.zeros((2 * n, 2 * n))
    C[:n, :n], C[:n, n:], C[n:, n:] = -Fs.T, Qs, Fs
    X = expm(C * h)
    W = X[n:, n:].T @ X[:n, n:]
    W = 0.5 * (W + W.T)
    return W * scale[:, None] * scale[None, :]


@pytest.mark.parametrize("n", [pytest.param(20_000, id="20s"), pytest.param(100_000, marks=pytest.mark.slow, id="100s")])
def test_energy_balance_with_damping(fmus, record_property, n):
    """Work in = change of stored energy + dissipated energy, step by step, over n steps of 1 ms
    (20 s in the default suite, 100 s with -m slow).

    * reduced chain written out from the physical parameters here (J* = J2/i12^2, c12* = c12 rb1^2,
      ...), matrices from conftest.free_matrices -- nothing from torsionchain's chain or stepper;
    * input work over a step with held torques: exactly M0 dphi0 + M3 dphi3 (M3 = Mc/i12);
    * kinetic and potential energy exact at the samples (phi, w outputs -> reduced coordinates);
    * dissipated energy over each step: int (dtheta' Qb dtheta) dt exactly, by Van Loan's block
      exponential (scipy.linalg.expm) of the augmented system [theta, dtheta; M0, M3] (inputs constant
      over the step) from the sampled states.

    Damping b = 1e-5 c (every mode: |Re pole| h <= 4.2, so the Van Loan exponential is well
    conditioned; heavier damping makes exp(-F' h) overflow).  Inputs switch every step (cosines and a
    square wave, zero-mean net torque so the rotor stays within a few radians).

    Measured: max |cumulative residual| = 4.4e-9 J, 1.4e-10 of the energy scale (max stored energy
    30.6 J + dissipated 0.38 J); it grows linearly (4.4e-14 J per step).  The same balance on an
    independent extended-precision trajectory closes to 4.4e-11 J (1.4e-12): the residual is the FMU's
    float64 discretization of the rigid-body motion (phi0 differs from the extended-precision one by
    3.6e-10 rad after 100 s), not the check.
    """
    lam = 1e-5
    J = np.array([P["J0"], P["J1"], P["J2"] / I12**2, P["J3"] / I12**2])
    c = np.array([P["c01"], P["c12"] * P["rb1"]**2, P["c23"] / I12**2])
    b = lam * c
    params = dict(P, b01=b[0], b12=b[1] / P["rb1"]**2, b23=b[2] * I12**2)
    ratio = np.array([1.0, 1.0, I12, I12])
    h = 1e-3
    t = np.array([k * h for k in range(n + 1)])
    Mc = -20.0 + 10.0 * np.cos(2 * np.pi * 0.7 * t)
    M0 = 20.0 / I12 + 40.0 * np.cos(np.pi * t) + 15.0 * np.sign(np.cos(6 * np.pi * t)) \
        + 8.0 * np.cos(2 * np.pi * 11.3 * t)
    M3 = Mc / I12
    names = [f"phi{s}" for s in range(4)] + [f"w{s}" for s in range(4)]
    res = run_job({"kind": "simulate", "fmu": fmus["torque"], "t": t, "inputs": {"M0": M0, "Mc": Mc},
                   "params": params, "outputs": names}, timeout=600)
    assert res["init_status"] == 0 and set(res["statuses"]) == {0}
    o = res["out"]
    phi = np.column_stack([o[f"phi{s}"] for s in range(4)])
    phid = np.column_stack([o[f"w{s}"] for s in range(4)]) * ratio

    # the chain's matrices and the deformation subsystem, y = (theta1..3, dtheta1..3), theta_s = phi_s - phi0
    Mm, Bm, Km = free_matrices(J, c, b)
    E_ = np.zeros((4, 3))
    E_[1:] = np.eye(3)                                   # phi = phi0 1 + E theta
    Dm = np.hstack([-np.ones((3, 1)), np.eye(3)])        # theta'' = Dm phi''
    Fu = np.zeros((4, 2))
    Fu[0, 0] = Fu[3, 1] = 1.0                            # generalized torques of (M0, M3)
    Mi = np.diag(1.0 / J)
    Ay = np.block([[np.zeros((3, 3)), np.eye(3)], [-Dm @ Mi @ Km @ E_, -Dm @ Mi @ Bm @ E_]])
    By = np.vstack([np.zeros((3, 2)), Dm @ Mi @ Fu])
    Fz = np.zeros((8, 8))
    Fz[:6, :6], Fz[:6, 6:] = Ay, By                      # augmented [y; u], u' = 0
    Qz = np.zeros((8, 8))
    Qz[3:6, 3:6] = E_.T @ Bm @ E_                        # dissipation power dtheta' (E' B E) dtheta
    poles = np.linalg.eigvals(Ay)
    assert np.max(-poles.real) * h < 5                   # well conditioned (see docstring)
    w_hi = math.sqrt(np.max(np.abs(poles)))
    W = _van_loan(Fz, Qz, h, np.r_[np.ones(3), np.full(3, 1 / w_hi), np.full(2, 1 / (w_hi**2 * J.min()))])

    def balance(phi0, th, w0, thd):
        pd = np.column_stack([w0, w0[:, None] + thd])
        T = 0.5 * np.einsum("ki,ij,kj->k", pd, Mm, pd)
        d = np.column_stack([th[:, 0], np.diff(th, axis=1)])
        V = 0.5 * (d**2) @ c
        E = T + V
        work = M0[:-1] * np.diff(phi0) + M3[:-1] * (np.diff(phi0) + np.diff(th[:, 2]))
        z = np.column_stack([th, thd, M0, M3])[:-1]
        diss = np.einsum("ki,ij,kj->k", z, W, z)
        R = np.cumsum(work - np.diff(E) - diss)
        return R, E, diss, work

    th, thd = phi[:, 1:] - phi[:, :1], phid[:, 1:] - phid[:, :1]
    R, E, diss, work = balance(phi[:, 0], th, phid[:, 0], thd)
    scale = E.max() + diss.sum()
    rel = float(np.max(np.abs(R)) / scale)

    # the check itself, on an independent trajectory: the same chain propagated with its exact
    # discretization computed and applied in extended precision
    A8 = np.zeros((8, 8))
    A8[:4, 4:] = np.eye(4)
    G = np.vstack([np.eye(1, 4), Dm])                    # (phi0'', theta'') = G phi''
    A8[4:, 1:4], A8[4:, 5:] = -G @ Mi @ Km @ E_, -G @ Mi @ Bm @ E_
    aug = np.zeros((10, 10))
    aug[:8, :8], aug[:8, 8:] = A8 * h, np.vstack([np.zeros((4, 2)), G @ Mi @ Fu]) * h
    X = _expm_ld(aug)
    Phi, Gam = X[:8, :8], X[:8, 8:]
    U = np.column_stack([M0, M3]).astype(np.longdouble)
    xs = np.zeros((n + 1, 8), dtype=np.longdouble)
    for k in range(n):
        xs[k + 1] = Phi @ xs[k] + Gam @ U[k]
    xs = xs.astype(float)
    R_ref, E_ref, diss_ref, _ = balance(xs[:, 0], xs[:, 1:4], xs[:, 4], xs[:, 5:])
    rel_ref = float(np.max(np.abs(R_ref)) / (E_ref.max() + diss_ref.sum()))

    numbers = dict(rel_error=rel, max_abs_residual_J=float(np.max(np.abs(R))), final_residual_J=float(R[-1]),
                   max_stored_J=float(E.max()), dissipated_J=float(diss.sum()), net_work_J=float(work.sum()),
                   abs_work_J=float(np.abs(work).sum()), rel_to_dissipated=float(np.max(np.abs(R)) / diss.sum()),
                   reference_rel_error=rel_ref, phi0_vs_reference_rad=float(np.max(np.abs(xs[:, 0] - phi[:, 0]))))
    record_property("energy_balance", numbers)
    print("\nenergy balance: " + ", ".join(f"{k} {v:.3g}" for k, v in numbers.items()))
    assert diss.sum() > 1e-3 * E.max()                   # the damping matters (0.38 J of 30.6 J in 100 s)
    assert rel < 1e-9, numbers
    assert rel_ref < 1e-11, numbers                      # the check closes on an exact trajectory
    # the FMU's deformations agree with the extended-precision trajectory
    assert np.max(np.abs(xs[:, 1:4] - th)) < 1e-9 * np.max(np.abs(xs[:, 1:4]))


# ================================================================== fuzzing the FMU runtime's parameters
def _logu(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False).map(lambda e: 10.0 ** e)


@st.composite
def four_mass_trains(draw):
    """A physical four-mass train (shaft, mesh, shaft), wide but valid: J 1e-5..1e3 kg m2, shafts
    1e2..1e9 N m/rad, mesh 1e5..1e12 N/m, base radii 3 mm..0.5 m, damping 0 or 1e-3..1e3."""
    v = {f"J{s}": draw(_logu(-5, 3)) for s in range(4)}
    v.update(c01=draw(_logu(2, 9)), c12=draw(_logu(5, 12)), c23=draw(_logu(2, 9)),
             rb1=draw(_logu(-2.5, -0.3)), rb2=draw(_logu(-2.5, -0.3)))
    for k in ("b01", "b12", "b23"):
        v[k] = draw(st.one_of(st.just(0.0), _logu(-3, 3)))
    return v


@settings(max_examples=60)
@given(four_mass_trains())
def test_fuzz_four_mass_parameters_through_the_fmu_runtime(v):
    """The FMU runtime's own validation and reduction (torsionchain.fmu.model) accept every valid
    set; the fixed-end stiffness is symmetric positive definite; the free chain has exactly one
    rigid-body mode, and the torque FMU's state matrix decouples it exactly (zero rotor columns).
    Reduced stiffnesses spanning more than 1e12 are left out: there float Cholesky of the (positive
    definite) chain matrix can fail -- see test_modal's extreme chains for that regime."""
    from torsionchain.fmu.model import FixedEndModel, TorqueModel
    from torsionchain.modal import modal_analysis

    assume(RANGES["gear_ratio"][0] <= v["rb2"] / v["rb1"] <= RANGES["gear_ratio"][1])   # else refused (outside params.RANGES)
    values = {x.name: float(x.start) for x in FixedEndModel.parameters() + FixedEndModel.INPUTS}
    values.update(v)
    chain, fx, x0 = FixedEndModel._build(values)
    assume(chain.c.max() / chain.c.min() <= 1e12)
    K = fx.K
    np.testing.assert_array_equal(K, K.T)
    L = np.linalg.cholesky(K)
    assert np.all(np.diag(L) > 0)
    assert np.all(np.isfinite(x0))
    tv = {x.name: float(x.start) for x in TorqueModel.parameters() + TorqueModel.INPUTS}
    tv.update(v)
    tchain, system, _ = TorqueModel._build(tv)
    A, Bu = system.state_space()
    N = system.n_dof
    # the rotor angle enters nothing, the rotor speed only phi0' = w0: one rigid mode, exactly decoupled
    assert np.all(A[:, 0] == 0.0) and A[0, N] == 1.0 and np.all(A[1:, N] == 0.0)
    assert np.all(np.isfinite(A)) and np.all(np.isfinite(Bu))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            md = modal_analysis(tchain.free())
        except ValueError as exc:                  # documented refusal for chains spanning too many decades
            assert "decades" in str(exc)
            event("modal analysis refused (decades)")
            return
    event("modes computed")
    assert np.count_nonzero(md.k == 0.0) == 1 and md.k[0] == 0.0
    assert np.all(md.k[1:] > 0)


# ================================================================== known limit: exit-time abort
_PLAIN_FMPY = textwrap.dedent("""
    import sys
    from fmpy import simulate_fmu
    r = simulate_fmu(sys.argv[1], stop_time=0.1, output_interval=1e-3, start_values={"b12": 2e4})
    print("rows", len(r), flush=True)
""")


@pytest.mark.slow
def test_exit_time_abort_is_measured(chost, fmus, tmp_path, record_property):
    """30 plain fmpy runs (normal interpreter exit, no os._exit) and 30 C host runs with
    ``--plain-exit`` (exit() after fmi2FreeInstance) per FMU.  Results are complete in every run; the
    exit either succeeds or aborts with SIGABRT (the known limit), nothing else.

    Measured (pythonfmu 0.7.0, CPython 3.11.7, numpy's bundled libgfortran): fmpy 0/30 aborts for both
    FMUs; C host with exit(): 30/30 SIGABRT for both FMUs in this test ("free(): corrupted unsorted
    chunks" in libgfortran's close_units destructor) -- GearTrainTorque with default parameters and
    all 23 outputs gave 0/30, GearTrainFixedEnd 30/30, so it depends on the heap layout; with _exit
    (the default) 0/30.  valgrind shows the cause in both FMUs: pythonfmu's finalizePythonInterpreter
    (a library destructor) reads the PyState object that a static destructor already freed."""
    script = tmp_path / "plain.py"
    script.write_text(_PLAIN_FMPY)
    counts = {}
    for key in KEYS:
        fm = {}
        for _ in range(30):
            p = subprocess.run([sys.executable, str(script), fmus[key]], capture_output=True, text=True,
                               timeout=120)
            assert "rows 101" in p.stdout, p.stderr[-2000:]
            fm[p.returncode] = fm.get(p.returncode, 0) + 1
        ch = {}
        for _ in range(30):
            r = chost[key].run("simulate", stop=0.1, step=1e-3, params=PARAMS, outputs=["theta3"],
                               extra=["--plain-exit"])
            assert len(r.rows) == 101
            ch[r.returncode] = ch.get(r.returncode, 0) + 1
        counts[key] = {"fmpy": fm, "c_host_exit": ch}
        assert set(fm) <= {0, -6} and set(ch) <= {0, -6}, counts
    record_property("exit_abort_counts", counts)
    print(f"\nexit-time aborts (return code: runs): {counts}")


# ================================================================== a hostile master
# Every case runs in its own process (reliability_helpers.job_hostile) on the pythonfmu FMUs and,
# where a C compiler builds them, on the native ones (conftest's native_fmu_dir):
# the same test must pass for both.  What only pythonfmu 0.7.0's C++ wrapper can fix is an
# expected failure of the pythonfmu FMU (strict), with what was measured (tests/c_host/NOTES.md).
NATIVE_DIR: Path | None = None       # conftest's native_fmu_dir, set for this module below


@pytest.fixture(autouse=True, scope="module")
def _native_fmus_for_issue_17(request):
    """The native FMUs of the session (built once; without a C compiler their cases skip)."""
    global NATIVE_DIR
    try:
        NATIVE_DIR = request.getfixturevalue("native_fmu_dir")
    except pytest.skip.Exception:
        NATIVE_DIR = None
OUT17 = ["theta1", "theta2", "theta3"]


def _impls(xfail_pythonfmu: str | None = None):
    """``(impl, key)`` parameters: the pythonfmu FMUs (an expected failure with this reason) and the native ones."""
    out = []
    for impl in ("pythonfmu", "native"):
        for key in KEYS:
            marks = [pytest.mark.xfail(strict=True, reason=xfail_pythonfmu)] \
                if impl == "pythonfmu" and xfail_pythonfmu else []
            out.append(pytest.param(impl, key, marks=marks, id=f"{impl}-{key}"))
    return out


def _fmu17(impl, key, fmus) -> str:
    if impl == "pythonfmu":
        return fmus[key]
    f = NATIVE_DIR / f"{MODEL[key]}.fmu" if NATIVE_DIR is not None else Path("native-not-built")
    if not f.is_file():
        pytest.skip(f"native FMU {f} not built")
    return str(f)


def _hostile(case, fmu, **kw):
    return run_rjob({"kind": "hostile", "case": case, "fmu": fmu, **kw}, timeout=240)


def _worst(logs):
    return max((st for (_, st, _, _) in logs), default=0)


def _texts(logs, min_status=3):
    return " | ".join(m for (_, st, _, m) in logs if st >= min_status)


# ------------------------------------------------------------------ one instance's failed deserialization, another freed
@pytest.mark.parametrize("impl,key", _impls())
@pytest.mark.parametrize("logging", [True, False], ids=["log", "nolog"])
def test_failed_deserialization_belongs_to_its_instance(fmus, impl, key, logging):
    """Instance A is offered corrupted bytes; bystanders B (freed next) and C (steps on)
    must neither report A's error nor crash when freed (was: SIGSEGV, 5 of 5, also with logging
    off; the bystanders logged A's message as their own)."""
    r = _hostile("bystander", _fmu17(impl, key, fmus), outputs=OUT17, logging=logging)
    assert r["A"] in (3, 4), r                                   # fmi2Error or fmi2Fatal
    if logging:
        assert "deserial" in _texts(r["logs_A"]).lower(), r["logs_A"]
    assert r["C_steps"] == [0, 0] and r["free"][1:] == [0, 0], r
    assert _worst(r["logs_B"]) < 2 and _worst(r["logs_C"]) < 2, r   # nothing of A's in theirs
    assert all(np.isfinite(r["C_out"]))


# ------------------------------------------------------------------ double frees and FMU state handles (pythonfmu's C++ only)
@pytest.mark.parametrize("impl,key", _impls(
    "pythonfmu 0.7.0 frees the C++ instance twice: 'double free or corruption (fasttop)', SIGABRT"))
def test_free_instance_twice_does_not_crash(fmus, impl, key):
    """A second fmi2FreeInstance of the same instance is harmless; a new instance runs."""
    assert _hostile("free_twice", _fmu17(impl, key, fmus))["step_after"] == 0


@pytest.mark.parametrize("impl,key", _impls(
    "pythonfmu 0.7.0's fmi2FreeFMUstate Py_XDECREFs the state but leaves the handle set (a second "
    "free would release another object)"))
def test_free_fmu_state_sets_the_handle_to_null(fmus, impl, key):
    """Fmi2FreeFMUstate sets ``*FMUstate = NULL``; a second free of it is a no-op."""
    r = _hostile("free_state", _fmu17(impl, key, fmus), outputs=OUT17, inputs=_INPUTS17[key])
    assert r["nulled"], r
    assert r["set_keep"] == 0 and r["restored"] == r["at0"]


@pytest.mark.parametrize("impl,key", _impls(
    "pythonfmu 0.7.0's fmi2GetFMUstate always allocates a new state (1.1 kB per call leaked)"))
def test_get_fmu_state_updates_the_given_state(fmus, impl, key):
    """Fmi2GetFMUstate with a non-NULL handle updates that state in place."""
    r = _hostile("getstate_update", _fmu17(impl, key, fmus), outputs=OUT17, inputs=_INPUTS17[key])
    assert r["status"] == 0 and r["same_handle"], r
    assert r["restored"] == r["after"]
    assert r["growth_kb"] < 200, r                                # 2000 calls


_INPUTS17 = {"torque": {"M0": 10.0, "Mc": -30.0}, "fixed": {"eps0": 10.0, "Mc": -30.0}}


# ------------------------------------------------------------------ memory per fmi2Fatal (measured)
@pytest.mark.slow
@pytest.mark.parametrize("key", KEYS)
def test_leak_per_fatal_is_measured(fmus, key, record_property):
    """500 fmi2Fatal -> fmi2Reset cycles (J0 = -1 at fmi2ExitInitializationMode).  Measured
    (pythonfmu 0.7.0): 0.3-1.0 kB per Fatal (the pinned shell of the failed instance, see fmu/slave.py);
    was 72.7 kB while the pinned instance kept its model and variables, so more than 10 kB fails;
    a sweep validates its parameters before instantiating (params.RANGES)."""
    r = _hostile("fatal_leak", fmus[key], parameter="J0", value=-1.0, warmup=20, cycles=500)
    per = r["growth_kb"] / r["cycles"]
    record_property("kb_per_fatal", per)
    print(f"\n{key}: {per:.1f} kB per fmi2Fatal ({r['growth_kb']} kB over {r['cycles']})")
    assert r["statuses"] == [4] and per < 10


# ------------------------------------------------------------------ one huge communication step
@pytest.mark.parametrize("impl,key", _impls())
@pytest.mark.parametrize("h", [1e6, 1e9, 1e12])
def test_huge_step_is_exact_or_refused(fmus, impl, key, h):
    """One step of ``h`` toward the static deflection of the damped chain (b = 1e-3 c) is
    exact (the static solution, springs in series, to 1e-9) or refused with fmi2Discard and a
    message; was 3e-5 off at 1e6, 3 % at 1e9, theta = 0 from 1e12 on, all fmi2OK."""
    params, inputs, _ = _static_case()
    theta = static_deflection(params, inputs["fixed"]["Mc"])
    names = OUT17 + (["w0"] if key == "torque" else [])
    r = _hostile("step", _fmu17(impl, key, fmus), params=params, inputs=inputs[key], outputs=names,
                 t=[0.0, h])
    assert r["init"] == 0, r["init_logs"]
    if r["statuses"] == [0]:
        got = r["rows"][-1]
        for s in range(3):
            assert abs(got[s] / theta[s] - 1) < 1e-9, (h, s, got, theta)
        if key == "torque":
            assert abs(got[3]) < 1e-9
    else:
        assert r["statuses"] == [2] and _texts(r["logs"], 2), r["logs"]     # a message >= fmi2Discard


# ------------------------------------------------------------------ extreme parameters
from reliability_helpers import mp_fixed_end_steps, reduced_four_mass, static_deflection  # noqa: E402
from torsionchain.params import FOUR_MASS_RANGE, RANGES, ParameterError  # noqa: E402

BASE7 = dict(P, b01=10.0, b12=2.0e4, b23=50.0)
#: each accepted edge (params.RANGES), alone, the others at BASE7
EDGES7 = {
    **{f"{k}={v:g}": {k: v} for k in ("J0", "J1", "J2", "J3") for v in RANGES["inertia"]},
    "J=1e-6": {k: 1e-6 for k in ("J0", "J1", "J2", "J3")}, "J=1e12": {k: 1e12 for k in ("J0", "J1", "J2", "J3")},
    **{f"{k}={v:g}": {k: v} for k in ("c01", "c23") for v in RANGES["shaft_stiffness"]},
    **{f"c12={v:g}": {"c12": v} for v in RANGES["mesh_stiffness"]},
    "c=1e-3": {"c01": 1e-3, "c12": 1e-3, "c23": 1e-3},
    **{f"{k}=1e5": {k: RANGES["shaft_damping"][1]} for k in ("b01", "b23")},
    "b12=1e9": {"b12": RANGES["mesh_damping"][1]}, "b=0": {"b01": 0.0, "b12": 0.0, "b23": 0.0},
    "rb=1e-6": {"rb1": 1e-6, "rb2": 1e-6}, "rb=10": {"rb1": 10.0, "rb2": 10.0},
    "i12=1e-2": {"rb1": 0.12, "rb2": 1.2e-3}, "i12=1e4": {"rb1": 1.2e-5, "rb2": 0.12},
}
#: the issue's cases (wrong by 40 % .. 1e33, or a Discard) and each edge crossed: refused, field named
REFUSED7 = {
    "J1=1e-30": ({"J1": 1e-30}, "J1"), "J3=1e-30": ({"J3": 1e-30}, "J3"),
    "J=1e-30": ({k: 1e-30 for k in ("J0", "J1", "J2", "J3")}, "J0"),
    "rb1=1e-9,rb2=1e9": ({"rb1": 1e-9, "rb2": 1e9}, "rb1"), "c12=1e30": ({"c12": 1e30}, "c12"),
    "c01=1e30": ({"c01": 1e30}, "c01"), "b12=1e30": ({"b12": 1e30}, "b12"), "b23=1e30": ({"b23": 1e30}, "b23"),
    **{f"{k} x10": ({k: RANGES[FOUR_MASS_RANGE[k]][1] * 10}, k) for k in FOUR_MASS_RANGE},
    **{f"{k} /10": ({k: RANGES[FOUR_MASS_RANGE[k]][0] / 10}, k) for k in FOUR_MASS_RANGE
       if RANGES[FOUR_MASS_RANGE[k]][0] > 0},
    "i12=1e-3": ({"rb1": 0.12, "rb2": 1.2e-4}, "rb2/rb1"), "i12=1e5": ({"rb1": 1.2e-6, "rb2": 0.12}, "rb2/rb1"),
}


def _model_steps(values, eps0, Mc, h, n):
    """``n`` steps of the FMUs' runtime model (torsionchain.fmu.model, no FMU loaded) from rest."""
    from torsionchain.fmu.model import FixedEndModel  # noqa: PLC0415

    m = FixedEndModel()
    for k, v in {**values, "eps0": eps0, "Mc": Mc}.items():
        m.set(k, v)
    m.enter_initialization()
    m.exit_initialization()
    rows = []
    for _ in range(n):
        ok, msgs = m.step(m.time, h)
        assert ok, msgs
        o = m.outputs()
        rows.append([o[f"theta{s}"] for s in (1, 2, 3)] + [o[f"dtheta{s}"] for s in (1, 2, 3)])
    return np.array(rows)


@pytest.mark.parametrize("edge", list(EDGES7))
def test_parameter_range_edges_are_accurate(edge):
    """At each edge of params.RANGES (alone, the others at the paper's values with
    damping) five 1 ms steps agree with a 60-digit reference (mpmath) to 1e-8 (measured <= 4.4e-10).
    Deformations relative to their peak, rates relative to max(peak rate, peak deformation / h)."""
    pytest.importorskip("mpmath")
    p = dict(BASE7, **EDGES7[edge])
    GearTrain.four_mass(**p)                                     # accepted by the core
    h, n = 1e-3, 5
    got = _model_steps(p, 10.0, -30.0, h, n)
    ref = mp_fixed_end_steps(p, 10.0, -30.0, h, n)
    sth = np.max(np.abs(ref[:, :3]))
    sdth = max(np.max(np.abs(ref[:, 3:])), sth / h)
    err = max(np.max(np.abs(got[:, :3] - ref[:, :3])) / sth, np.max(np.abs(got[:, 3:] - ref[:, 3:])) / sdth)
    assert err < 1e-8, (edge, err)


@pytest.mark.parametrize("case", list(REFUSED7))
def test_parameters_outside_the_range_are_refused_by_the_core(case):
    """Outside params.RANGES the core refuses with the field named."""
    values, field = REFUSED7[case]
    with pytest.raises(ParameterError) as exc:
        GearTrain.four_mass(**dict(BASE7, **values))
    assert exc.value.field == field and str(exc.value).startswith(f"{field} = ")


@pytest.mark.parametrize("impl,key", _impls())
def test_parameters_outside_the_range_are_refused_by_the_fmu(fmus, impl, key):
    """The FMU refuses them at fmi2ExitInitializationMode (pythonfmu: fmi2Fatal, its only
    failure there; native: fmi2Error) with the field in the logged message (each case a process)."""
    f = _fmu17(impl, key, fmus)
    for case in ("J1=1e-30", "J=1e-30", "rb1=1e-9,rb2=1e9", "c12=1e30", "b01 x10"):
        values, field = REFUSED7[case]
        r = _hostile("step", f, params=values, outputs=OUT17, t=[0.0, 1e-3])
        assert r["init"] in (3, 4), (case, r["init"])
        assert f"{field} = " in _texts(r["init_logs"]), (case, r["init_logs"])


# ------------------------------------------------------------------ a repeated or gapped currentCommunicationPoint
@pytest.mark.parametrize("impl,key", _impls())
def test_step_not_starting_at_the_fmu_time_is_refused(fmus, impl, key):
    """A repeated, gapped or backwards currentCommunicationPoint is fmi2Discard, state
    unchanged, with a message; the right one then continues (was: fmi2OK, a repeated doStep(0, h)
    advanced the state twice)."""
    r = _hostile("time", _fmu17(impl, key, fmus), outputs=OUT17, inputs=_INPUTS17[key])
    assert r["first"] == 0
    for what, c in r["cases"].items():
        assert c["status"] == 2, (what, c)
        assert c["outputs"] == r["after1"], what
        assert _texts(c["logs"], 2), (what, c["logs"])
    assert r["good"] == 0 and r["after2"] != r["after1"]


# ------------------------------------------------------------------ calling-sequence violations
_SEQ = ("exit_without_enter", "enter_twice", "exit_twice", "set_fixed_after_init", "set_output")


@pytest.mark.parametrize("impl,key", _impls())
def test_calling_sequence_violation_status_agrees_with_the_log(fmus, impl, key):
    """Each violation is refused with a status >= fmi2Error and an error logged (pythonfmu
    can return no fmi2Error: fmi2Fatal, the instance is then unusable; native: fmi2Error); was
    fmi2OK with an error logged."""
    r = _hostile("sequence", _fmu17(impl, key, fmus), outputs=OUT17, parameter="J0")
    for name in _SEQ:
        c = r[name]
        assert c["status"] >= 3, (name, c)
        assert _texts(c["logs"]), (name, c)
        assert c["status"] >= _worst(c["logs"]), (name, c)


@pytest.mark.parametrize("impl,key", _impls(
    "pythonfmu 0.7.0 (cppfmu) answers fmi2GetBooleanStatus(fmi2Terminated) with fmi2OK, true, after a "
    "recoverable Discard"))
def test_terminated_status_is_false_after_a_discard(fmus, impl, key):
    """After a recoverable Discard fmi2GetBooleanStatus(fmi2Terminated) says false, so a
    master may retry; the retry works."""
    c = _hostile("sequence", _fmu17(impl, key, fmus), outputs=OUT17, parameter="J0")["terminated_after_discard"]
    assert c["discard"] == 2 and c["retry"] == 0
    assert c["status"] == 0 and c["value"] is False, c


@pytest.mark.parametrize("impl,key", _impls(
    "pythonfmu 0.7.0 never sees the GUID or the fmuType (the C++ shim instantiates anyway)"))
def test_wrong_guid_or_fmu_type_is_refused_at_instantiate(fmus, impl, key):
    """Fmi2Instantiate with a wrong GUID, or fmuType ModelExchange for a Co-Simulation-only
    FMU, returns NULL with a message."""
    r = _hostile("instantiate", _fmu17(impl, key, fmus))
    assert "guid" in r
    for what in [w for w in ("guid", "fmutype") if w in r]:     # (fmutype: Co-Simulation-only FMUs)
        assert r[what]["null"], (what, r[what])
        assert _texts(r[what]["logs"]), (what, r[what])


# ------------------------------------------------------------------ the step cache tolerance, numpy warnings
@pytest.mark.parametrize("impl,key", _impls())
def test_runtime_warnings_go_to_the_fmu_log(fmus, impl, key):
    """An initial state that overflows in the step: no warning on the host's stderr;
    a pythonfmu FMU logs numpy's RuntimeWarning (logStatusWarning) instead."""
    r = _hostile("warnings", _fmu17(impl, key, fmus), params={"theta1_start": 1e308}, outputs=OUT17)
    assert "Warning" not in r["stderr"], r["stderr"][-2000:]
    assert r["statuses"][0] == 2                                 # the non-finite result is discarded
    if impl == "pythonfmu":
        assert "RuntimeWarning" in _texts(r["logs"], 1), r["logs"]
