"""The Exudyn model with backlash and friction (validation/exudyn_nonlinear.py) against the core.

Exudyn integrates the PHYSICAL four-mass train (user-function links, RK44, no events); the
tolerance of every comparison is Exudyn's own step-size convergence (3x the difference of the
runs at h and h/2), see validation/nonlinear_checks.py.
"""
from __future__ import annotations

import pytest

pytest.importorskip("exudyn")

from torsionchain.validation.exudyn_nonlinear import backlash_force  # noqa: E402
from torsionchain.validation.nonlinear_checks import nonlinear_checks, run_case  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore")


def test_backlash_force_is_msl_elastobacklash():
    c, d, gap = 100.0, 2.0, 0.2
    assert backlash_force(c, d, gap, 0.05, 5.0) == 0.0                      # inside the gap
    assert backlash_force(c, d, gap, 0.15, 1.0) == pytest.approx(100 * 0.05 + 2.0)
    assert backlash_force(c, d, gap, 0.15, -5.0) == 0.0                     # damping never pulls
    assert backlash_force(c, d, gap, -0.15, 5.0) == 0.0
    assert backlash_force(c, d, gap, -0.15, -1.0) == pytest.approx(-100 * 0.05 - 2.0)
    assert backlash_force(c, d, 0.0, -0.15, 5.0) == pytest.approx(-15 + 10)  # no gap: linear


def test_reversing_harmonic_drive_through_the_gap_agrees_with_exudyn():
    r = run_case("harmonic", 2e-5)
    assert r["n_events"] >= 4                       # the mesh crosses the gap at each reversal
    assert r["err"] <= 3.0 * r["diff"], (r["err"], r["diff"])
    assert r["err"] <= 1e-3 * r["ref"]


@pytest.mark.slow
def test_named_nonlinear_checks_pass():
    checks = nonlinear_checks(quick=True)
    assert len(checks) == 4
    for c in checks:
        assert c.passed, c
