"""The Exudyn model of any train against the core, and the campaign on the example trains.

Exudyn assembles the PHYSICAL bodies, shafts and meshes itself; the references are the core's
eigh of the reduced chain, its static solution ``C^-1 M`` and the four-mass Exudyn model of
:mod:`torsionchain.validation.exudyn_model` (an independently written model of the special case).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

pytest.importorskip("exudyn")

from test_train_fmu import trains  # noqa: E402

from torsionchain.chain import Chain  # noqa: E402
from torsionchain.modal import modal_analysis  # noqa: E402
from torsionchain.params import GearTrain  # noqa: E402
from torsionchain.presets import PAPER_PHYSICAL  # noqa: E402
from torsionchain.response import static_error  # noqa: E402
from torsionchain.validation.exudyn_model import ExudynGearTrain  # noqa: E402
from torsionchain.validation.exudyn_train import ExudynTrain  # noqa: E402
from torsionchain.validation.train_campaign import proportional, run_train_campaign  # noqa: E402

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(trains())
def test_exudyn_train_frequencies_and_statics(train):
    ch = Chain.from_train(train)
    for mesh in ("spring-damper-ext", "generic-ode2"):
        ex = ExudynTrain(proportional(train, 0.0), mesh=mesh)
        for kind, system in (("fixed-end", ch.fixed_end()), ("free", ch.free())):
            kc = modal_analysis(system).k
            ke = ex.natural_frequencies(kind)
            sl = slice(1, None) if kind == "free" else slice(None)
            assert np.max(np.abs(ke[sl] - kc[sl]) / kc[sl]) <= 1e-6
    Mc = -7.0
    th = static_error(ch.fixed_end(), np.r_[np.zeros(ch.n_bodies - 2), Mc / ch.ratio[-1]]).theta
    q = np.r_[0.0, th] / ch.ratio
    qe = ExudynTrain(train).static_deflection(Mc)
    assert np.max(np.abs(qe - q)) <= 1e-8 * np.max(np.abs(q))


def test_four_mass_special_case_equals_the_four_mass_exudyn_model():
    p = dict(PAPER_PHYSICAL, b01=5.0, b12=2e3, b23=30.0)
    a = ExudynTrain(GearTrain.four_mass(**p)).simulate_free(300.0, -150.0, 0.02, 1e-5)
    b = ExudynGearTrain.from_dict(p).simulate_free(300.0, -150.0, 0.02, 1e-5, solver="trapezoidal")
    assert np.max(np.abs(a.states - b.states)) <= 1e-12 * np.max(np.abs(b.states))


@pytest.mark.parametrize("example", ["two_stage_reducer.toml",
                                     pytest.param("robot_joint.toml", marks=pytest.mark.slow)])
def test_campaign_passes_on_the_example_trains(tmp_path, example):
    pytest.importorskip("pythonfmu")
    pytest.importorskip("fmpy")
    res, paths = run_train_campaign(EXAMPLES / example, quick=True, out_dir=tmp_path / "report",
                                    fmu_dir=tmp_path / "fmus")
    failed = [(c.name, c.backend, c.max_rel_error, c.tolerance) for c in res.checks if not c.passed]
    assert res.passed, failed
    assert len(res.checks) == 11
    assert paths[0].name == "summary.md" and "PASSED (11/11" in paths[0].read_text()
    orders = [s["observed_order"] for s in res.exudyn_sweep if "observed_order" in s]
    assert all(1.8 <= o <= 2.2 for o in orders), orders     # the trapezoidal rule converges at order 2


@pytest.mark.slow
@pytest.mark.parametrize("example", ["two_stage_reducer.toml", "robot_joint.toml"])
def test_full_campaign_on_the_example_trains(tmp_path, example):
    res, _ = run_train_campaign(EXAMPLES / example, quick=False, out_dir=tmp_path / "report",
                                fmu_dir=tmp_path / "fmus")
    assert res.passed, [(c.name, c.backend, c.max_rel_error, c.tolerance) for c in res.checks if not c.passed]
