"""Cross-validation on random trains (:mod:`torsionchain.validation.population`).

The references are the other backends: Exudyn on physical coordinates at two step sizes, the
fixed-end FMU through fmpy, Duhamel's integral in closed form.  The tolerances are per train
(from Exudyn's own step-size convergence); a perturbed backend must fail them.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("exudyn")
pytest.importorskip("pythonfmu")

from torsionchain.chain import Chain  # noqa: E402
from torsionchain.params import GearTrain, ParameterError  # noqa: E402
from torsionchain.validation import population as P  # noqa: E402


def test_random_trains_cover_the_stated_space():
    trains = [P.random_train(7, i) for i in range(300)]
    ratios = {round(t["params"]["rb2"] / t["params"]["rb1"], 9) for t in trains}
    assert ratios == set(P.RATIOS)
    assert {t["damping"] for t in trains} == set(P.DAMPING_MODELS)
    spread = []
    for t in trains:
        ch = Chain.from_train(GearTrain.four_mass(**t["params"]))     # valid: no ParameterError
        spread.append(ch.c.max() / ch.c.min())
        if t["damping"] == "proportional":
            assert np.allclose(ch.b / ch.c, (ch.b / ch.c)[0], rtol=1e-12)
        if t["damping"] == "none":
            assert not ch.b.any()
    assert max(spread) <= 1e4 * (1 + 1e-9) and max(spread) > 1e3
    assert P.random_train(7, 3) == trains[3]                          # reproducible by (seed, index)


def test_quick_population_of_four(fmus):
    res = P.run_population(4, seed=2, n_workers=0, quick=True, fmu=fmus["fixed"], progress=False)
    assert res.passed, P.format_population(res)
    assert len(res.trains) == 4 and all(len(t["checks"]) == 3 for t in res.trains)
    for t in res.trains:
        for c in t["checks"]:
            assert 0 < c["tolerance_rad"] < 1e-2 * t["peak_theta_rad"]   # per train, far below the signal
    text = P.format_population(res)
    assert text.count("params J0=") == 4 and "worst" in text
    doc = P.population_dict(res)
    assert doc["trains"] == 4 and len(doc["worst"]) == 4
    # a worst train reruns to the same numbers from its printed parameters
    w = doc["worst"][0]
    again = P.run_train({**w, "params": dict(w["params"])}, fmus["fixed"], quick=True)
    assert again["margin"] == pytest.approx(w["margin"], rel=1e-6)


def test_a_perturbed_backend_fails_its_train(fmus, monkeypatch):
    """A 1e-6 relative error in the FMU's output is caught by the round-off tolerance."""
    real = P._fmu

    def wrong(*a, **k):
        th, wall = real(*a, **k)
        return th * (1 + 1e-6), wall

    monkeypatch.setattr(P, "_fmu", wrong)
    r = P.run_train(P.random_train(2, 0), fmus["fixed"], quick=True)
    names = {c["name"]: c["passed"] for c in r["checks"]}
    assert not r["passed"] and not names["fmu vs closed form"] and names["exudyn vs closed form"]


def test_bad_population_size():
    with pytest.raises(ParameterError, match="population"):
        P.run_population(0, n_workers=0)


@pytest.mark.slow
def test_population_of_200_on_a_local_cluster(fmus):
    """200 trains on a two-process LocalCluster within about 10 minutes; the report lists five."""
    res = P.run_population(200, seed=0, n_workers=2, fmu=fmus["fixed"], progress=False)
    assert res.passed, P.format_population(res)
    assert res.workers == 2 and res.wall_time_s < 600
    assert len(res.worst(5)) == 5 and math.isfinite(res.worst(1)[0]["margin"])


def test_cli_validate_population(fmus, tmp_path, capsys):
    import json

    from torsionchain.cli import main

    rc = main(["validate", "--population", "2", "--seed", "3", "--quick", "--workers", "1", "--fmu", fmus["fixed"],
               "--out", str(tmp_path / "rep"), "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    doc = json.loads(out)
    assert doc["trains"] == 2 and doc["passed"] and len(doc["worst"]) == 2 and "2/2 trains" in err
    saved = json.loads((tmp_path / "rep" / "population.json").read_text())
    assert len(saved["all"]) == 2 and saved["worst"][0]["params"] == doc["worst"][0]["params"]
    assert "params J0=" in (tmp_path / "rep" / "population.txt").read_text()
