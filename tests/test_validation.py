"""The quick variant of the cross-validation campaign (closed form vs FMU vs Exudyn).

The campaign reports, for each comparison, its measured maximum error.  The tolerances the errors
are held to here are this test's own: fixed numbers justified next to them, or bounds derived
here from the paper's reduced chain (section 3) with scipy's ``eigh`` -- never the campaign's
``tolerance`` or ``passed`` fields.
"""
import math

import numpy as np
import pytest
import scipy.linalg as sla

pytest.importorskip("exudyn")
pytest.importorskip("pythonfmu")

from torsionchain.validation import result_dict, run_campaign  # noqa: E402

# the paper's reduced chain (section 3), written out here
J_PAPER = np.array([0.6, 2.9e-3, 1.5e-2, 2.7])
C_PAPER = np.array([8e5, 1.44e6, 1.2e6])
H_EXUDYN = 1e-5          # the campaign's Exudyn step [s]
NU = 350.0               # the harmonic drag's frequency [rad/s]
T_QUICK = 0.2            # length of the quick run-up and free runs [s]


def _stiffness(c, n):
    K = np.zeros((n, n))
    for s, cs in enumerate(c):          # link s joins body s and s+1
        for i, j, v in ((s, s, cs), (s + 1, s + 1, cs), (s, s + 1, -cs), (s + 1, s, -cs)):
            K[i, j] += v
    return K


def _frequencies(free: bool) -> np.ndarray:
    n = J_PAPER.size
    K = _stiffness(C_PAPER, n)
    if free:
        w2 = sla.eigh(K, np.diag(J_PAPER), eigvals_only=True)
        return np.sqrt(np.abs(w2[1:]))
    return np.sqrt(sla.eigh(K[1:, 1:], np.diag(J_PAPER[1:]), eigvals_only=True))


def _phase_error(k, t, h=H_EXUDYN):
    """Trapezoidal rule: relative phase error (k h)^2 / 12 per radian, accumulated over k t radians."""
    return k * t * (k * h) ** 2 / 12


def _tolerances() -> dict:
    """(check name, backend) -> (tolerance, which error: "rel" or "abs")."""
    k1 = _frequencies(False)[0]                      # 364.6 rad/s
    k1_free = _frequencies(True)[0]
    t_harm = 3 * 2 * math.pi / NU                    # the quick harmonic run: 3 periods
    exact = 1e-9          # exact discretization (FMU) vs closed form: round-off of ~1e4 steps
    return {
        ("FMUs build", "fmu"): (0.0, "abs"),
        # Exudyn's eigenvalues: the connector Jacobian by forward differences is exact for linear
        # springs; what is left is the eigen solver's round-off
        ("natural frequencies, fixed-end system", "exudyn"): (1e-9, "rel"),
        ("natural frequencies, free system", "exudyn"): (1e-9, "rel"),
        # Newton with relative tolerance 1e-10 on a linear static problem
        ("static deflection under M30", "exudyn"): (1e-8, "rel"),
        ("static deflection under M30", "fmu"): (exact, "rel"),
        # twice the accumulated phase error at nu plus 1e-5 for the stiff modes' start-up
        ("steady-state harmonic error at nu = 350 rad/s (psi = 0.4)", "exudyn"):
            (2 * _phase_error(NU, t_harm) + 1e-5, "rel"),
        # the hold's harmonics at 2 pi/h +- nu (h = 1e-4 s) lie above all modes: their relative
        # amplitude nu h / (2 pi) = 6e-3 times the chain's compliance ratio there (< 1e-2)
        ("steady-state harmonic error at nu = 350 rad/s (psi = 0.4)", "fmu"): (1e-4, "rel"),
        ("run-up and braking transient theta_s(t) (Fig. 4)", "fmu"): (exact, "rel"),
        # the first mode's phase error over the quick run (it dominates theta_s) plus 2e-5
        ("run-up and braking transient theta_s(t) (Fig. 4)", "exudyn"):
            (_phase_error(k1, T_QUICK) + 2e-5, "rel"),
        ("torque-driven free run: torque step and sinusoidal drag", "fmu"): (exact, "rel"),
        # three times the first elastic mode's phase error plus 1e-4 for the stiff mesh modes
        # (k h ~ 0.3 at 29 000 rad/s, excited little by the step and damped)
        ("torque-driven free run: torque step and sinusoidal drag", "exudyn"):
            (3 * _phase_error(k1_free, T_QUICK) + 1e-4, "rel"),
        # the battery: constant torques, zeta_1 = 0.3; after 0.24 s the transients have decayed
        # to e^{-0.3 k1 0.24} ~ 1e-11 of their start
        ("gear kinematic ratio w1/w2 = i12 in steady state", None): (1e-6, "rel"),
        # trapezoid-rule integrals of the sampled power at h = 1e-4 s: error (k h)^2/12 of the
        # oscillating share of the power, which the damping removes within a few periods
        ("energy balance: work = kinetic + potential + dissipated", None): (1e-5, "rel"),
        ("rest under zero input", None): (1e-12, "abs"),
        ("sign of the reaction torque while accelerating", None): (0.0, "abs"),
    }


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    res, paths = run_campaign(quick=True, out_dir=out, progress=False)
    return res, paths, out


def test_quick_campaign_within_the_tests_tolerances(campaign):
    res, _, _ = campaign
    tol = _tolerances()
    failed, unknown = [], []
    for c in res.checks:
        key = (c.name, c.backend) if (c.name, c.backend) in tol else (c.name, None)
        if key not in tol:
            unknown.append((c.name, c.backend))
            continue
        limit, which = tol[key]
        err = c.max_rel_error if which == "rel" else c.max_abs_error
        if not (np.isfinite(err) and err <= limit):
            failed.append((c.name, c.backend, which, err, limit))
    assert not unknown, f"checks without a tolerance of this test: {unknown}"
    assert not failed, failed
    assert {c.backend for c in res.checks} == {"closed form", "fmu", "exudyn"}
    # every comparison ran on the backends it names (none left out by a failed run)
    keys = {(c.name, c.backend) for c in res.checks}
    for key in tol:
        if key[1] is not None:
            assert key in keys, key
        else:
            assert {(key[0], b) for b in ("closed form", "fmu", "exudyn")} <= keys, key[0]


def test_quick_campaign_report_and_document(campaign):
    res, paths, out = campaign
    assert paths[0] == out / "summary.md"
    assert (out / "summary.md").read_text().startswith("# torsionchain cross-validation report")
    for png in ("theta_backends.png", "compliance.png", "modes.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    doc = result_dict(res, paths)
    assert set(doc) == {"passed", "checks", "exudyn_sweep", "wall_time_s", "report"}
    for c in doc["checks"]:
        assert set(c) >= {"name", "backend", "max_abs_error", "max_rel_error", "tolerance", "passed"}
    assert doc["exudyn_sweep"], "the solver/step sweep recorded nothing"
    for s in doc["exudyn_sweep"]:
        assert s.get("max_rel_error") is not None, s
