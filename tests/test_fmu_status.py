"""What a master reads from the FMUs after a refused step, and whom fmi2Instantiate accepts.

All four models, both builds (pythonfmu 0.7.0 and native C), each in its own process
(``reliability_helpers._status_after_discards`` through ``run_rjob``): 500 good 1 ms steps, then a
repeated and a gapped currentCommunicationPoint and a negative step size (each fmi2Discard), then a
good step; after each, fmi2GetRealStatus(fmi2LastSuccessfulTime) and
fmi2GetBooleanStatus(fmi2Terminated).  FMI 2.0 (section 4.2.3) lets a master ask both after a
Discard: the last successful time is the end of the last accepted step, and fmi2Terminated is
false unless the FMU wants the simulation to end (none of these refusals does).

pythonfmu 0.7.0's C++ shim answers these two inquiries and fmi2Instantiate itself, without asking
the Python slave (its ``fmi2.cpp``): after any Discard it sets the last successful time to the
refused step's currentCommunicationPoint and fmi2Terminated to true for good, and it never passes
the GUID to Python.  Those cases are strict expected failures of the pythonfmu build, so they turn
into passes (and fail the run) the day the wrapper answers them.
"""
from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("pythonfmu")
pytest.importorskip("fmpy")

from reliability_helpers import run_rjob  # noqa: E402

MODELS = ("GearTrainTorque", "GearTrainFixedEnd", "DCServoMotor", "InductionMotor")
#: another model's FMU, whose GUID is offered to each model's fmi2Instantiate
OTHER = dict(zip(MODELS, MODELS[1:] + MODELS[:1]))
STEP, N_STEPS = 1e-3, 500
FMI2_DISCARD = 2
#: the FMU's clock against the master's: both are the same sum of the same doubles, so they agree to
#: a few ulps of t (the FMU accepts a currentCommunicationPoint to a relative 1e-9)
TIME_TOL = 1e-12

_SHIM = "pythonfmu 0.7.0's C++ shim answers this itself (fmi2.cpp): "
XFAIL_LAST_TIME = _SHIM + "after a Discard fmi2LastSuccessfulTime is the refused step's currentCommunicationPoint"
XFAIL_TERMINATED = _SHIM + "fmi2Terminated is true after any Discard and stays true"
XFAIL_GUID = _SHIM + "fmi2Instantiate never passes the GUID to the Python slave (kwargs: instance_name, " \
                     "resources, logger, visible), so any GUID instantiates"


def _cases(xfail_pythonfmu: str | None = None):
    out = []
    for impl in ("pythonfmu", "native"):
        for model in MODELS:
            marks = [pytest.mark.xfail(strict=True, reason=xfail_pythonfmu)] \
                if impl == "pythonfmu" and xfail_pythonfmu else []
            out.append(pytest.param(impl, model, marks=marks, id=f"{impl}-{model}"))
    return out


_RESULTS: dict = {}


@pytest.fixture(scope="module")
def status(request, fmu_dir):
    """``status(impl, model)``: the job's result for that FMU, run once per module."""
    def get(impl, model):
        if (impl, model) not in _RESULTS:
            if impl == "pythonfmu":
                folder = Path(fmu_dir)
            else:
                folder = Path(request.getfixturevalue("native_fmu_dir"))
            fmu, other = folder / f"{model}.fmu", folder / f"{OTHER[model]}.fmu"
            if not fmu.is_file():
                pytest.skip(f"{fmu} not built")
            _RESULTS[impl, model] = run_rjob({"kind": "hostile", "case": "status", "fmu": str(fmu),
                                              "other_fmu": str(other), "step": STEP, "n_steps": N_STEPS},
                                             timeout=240)
        r = _RESULTS[impl, model]
        assert r["init"] == 0 and set(r["good"]) == {0}, r
        return r
    yield get
    _RESULTS.clear()


@pytest.mark.parametrize("impl,model", _cases())
def test_refused_steps_are_discards_logged_as_discards(status, impl, model):
    """Each refused step returns fmi2Discard and logs its reason with that status, in the category
    logStatusDiscard (the log and the return value agree)."""
    r = status(impl, model)
    for c in r["refused"]:
        assert c["status"] == FMI2_DISCARD, c
        assert c["logs"], c
        assert {(st, cat) for (_, st, cat, _) in c["logs"]} == {(FMI2_DISCARD, "logStatusDiscard")}, c


@pytest.mark.parametrize("impl,model", _cases(XFAIL_LAST_TIME))
def test_last_successful_time_after_a_discard_is_the_end_of_the_last_good_step(status, impl, model):
    """fmi2LastSuccessfulTime after each Discard: the time the 500 good steps reached (the refused
    step changed nothing); after the next good step, one step further."""
    r = status(impl, model)
    t_end = N_STEPS * STEP
    for c in r["refused"]:
        assert c["last"][0] == 0 and abs(c["last"][1] - t_end) <= TIME_TOL * t_end, c
    st, last = r["after"]["last"]
    assert r["after"]["status"] == 0 and st == 0 and abs(last - (t_end + STEP)) <= TIME_TOL * t_end, r["after"]


@pytest.mark.parametrize("impl,model", _cases(XFAIL_TERMINATED))
def test_terminated_is_false_after_a_discard_and_after_good_steps(status, impl, model):
    """fmi2Terminated after each Discard and after the good step that follows: fmi2OK, false."""
    r = status(impl, model)
    for c in r["refused"] + [r["after"]]:
        assert c["terminated"] == (0, False), c


@pytest.mark.parametrize("impl,model", _cases(XFAIL_GUID))
def test_wrong_or_foreign_guid_is_refused_at_instantiate(status, impl, model):
    """fmi2Instantiate with a made-up GUID, or with another model's GUID, returns NULL and logs why."""
    r = status(impl, model)
    for what, c in r["instantiate"].items():
        assert c["guid"] != r["own_guid"], (what, c)
        assert c["null"], (what, c)
        assert any(st >= 3 for (_, st, _, _) in c["logs"]), (what, c)


# ------------------------------------------------------------------ memory held per cycle (slow: ~10 s each)
MEM_CYCLES = 400


def _memory(fmu, cycle, trace):
    return run_rjob({"kind": "hostile", "case": "memory", "fmu": str(fmu), "cycle": cycle, "warmup": 20,
                     "cycles": MEM_CYCLES, "trace": trace}, timeout=240)


@pytest.mark.slow
def test_full_cycles_leave_nothing_of_the_fmus_python(fmu_dir, record_property):
    """400 instantiate -> initialize -> good step -> refused step -> terminate -> free cycles:
    what the FMU's own Python allocated and still holds (tracemalloc, fresh process) is what lives at
    one time (the entry class of the next instance, the live-instance set), not a per-cycle amount:
    any object kept per cycle (>= 40 B) would be >= 16 kB.  pythonfmu's C++ wrapper still keeps
    about 1.4 kB per fmi2Instantiate of its own (the reprs it makes of each class's __mro__)."""
    r = _memory(Path(fmu_dir) / "GearTrainFixedEnd.fmu", "full", True)
    record_property("fmu_python_bytes", r["fmu_python_bytes"])
    record_property("wrapper_bytes_per_cycle", r["other_bytes"] / MEM_CYCLES)
    print(f"\nFMU Python: {r['fmu_python_bytes']} B held after {MEM_CYCLES} cycles; elsewhere "
          f"{r['other_bytes'] / MEM_CYCLES:.0f} B per cycle")
    assert r["statuses"] == [0, FMI2_DISCARD], r
    assert r["fmu_python_bytes"] < 16 * 1024, r["top"]


@pytest.mark.slow
def test_fatal_then_reset_keeps_only_a_shell(fmu_dir, record_property):
    """400 fmi2Reset -> J0 = -1 -> fmi2Fatal cycles on one instance: the failed instance stays pinned
    (pythonfmu 0.7.0 releases it once too often) but its model and variables (70 kB) are freed at the
    reset; what stays per Fatal is the shell (the pin, an empty instance and its empty log list),
    well under 1 kB."""
    r = _memory(Path(fmu_dir) / "GearTrainFixedEnd.fmu", "fatal_reset", True)
    per = r["fmu_python_bytes"] / MEM_CYCLES
    record_property("fmu_python_bytes_per_fatal", per)
    print(f"\nFMU Python: {per:.0f} B held per fmi2Fatal -> fmi2Reset")
    assert r["statuses"] == [4], r
    assert per < 1024, r["top"]


@pytest.mark.slow
@pytest.mark.parametrize("cycle", ["full", "fatal_reset"])
def test_native_cycles_hold_no_memory(request, cycle):
    """The same cycles on the native FMU (fmi2Error instead of fmi2Fatal): VmRSS does not grow; any
    allocation kept per cycle (>= 160 B) would show as >= 64 kB over 400 cycles."""
    fmu = Path(request.getfixturevalue("native_fmu_dir")) / "GearTrainFixedEnd.fmu"
    r = _memory(fmu, cycle, False)
    assert set(r["statuses"]) <= {0, FMI2_DISCARD, 3} and r["statuses"], r
    assert r["rss_growth_kb"] < 64, r
