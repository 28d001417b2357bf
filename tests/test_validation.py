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
# the campaign's second train (rb1 = 0.05 m, rb2 = 0.2 m, i12 = 4), its reduced chain written out here
J_SECOND = np.array([0.6, 4e-3, 2e-2, 2.0])
C_SECOND = np.array([6e5, 2e6, 9e5])
TRAINS = {"i12 = 3": (J_PAPER, C_PAPER), "i12 = 4": (J_SECOND, C_SECOND)}
H_EXUDYN = 1e-5          # the campaign's Exudyn step [s]
NU = 350.0               # the harmonic drag's frequency [rad/s]
T_QUICK = 0.2            # length of the quick run-up and free runs [s]


def _stiffness(c, n):
    K = np.zeros((n, n))
    for s, cs in enumerate(c):          # link s joins body s and s+1
        for i, j, v in ((s, s, cs), (s + 1, s + 1, cs), (s, s + 1, -cs), (s + 1, s, -cs)):
            K[i, j] += v
    return K


def _frequencies(free: bool, J=J_PAPER, C=C_PAPER) -> np.ndarray:
    n = J.size
    K = _stiffness(C, n)
    if free:
        w2 = sla.eigh(K, np.diag(J), eigvals_only=True)
        return np.sqrt(np.abs(w2[1:]))
    return np.sqrt(sla.eigh(K[1:, 1:], np.diag(J[1:]), eigvals_only=True))


def _phase_error(k, t, h=H_EXUDYN):
    """Trapezoidal rule: relative phase error (k h)^2 / 12 per radian, accumulated over k t radians."""
    return k * t * (k * h) ** 2 / 12


def _train_tolerances(tag, J, C) -> dict:
    """(check name, backend) -> (tolerance, "rel" or "abs") for the checks of one train."""
    k1 = _frequencies(False, J, C)[0]                # 364.6 rad/s (i12 = 3), 389.6 rad/s (i12 = 4)
    k1_free = _frequencies(True, J, C)[0]
    t_harm = 3 * 2 * math.pi / NU                    # the quick harmonic run: 3 periods
    exact = 1e-9          # exact discretization (FMU) vs closed form: round-off of ~1e4 steps
    n = lambda text: f"{text} ({tag})"  # noqa: E731
    return {
        # Exudyn's eigenvalues: the connector Jacobian by forward differences is exact for linear
        # springs; what is left is the eigen solver's round-off
        (n("natural frequencies, fixed-end system"), "exudyn"): (1e-9, "rel"),
        (n("natural frequencies, free system"), "exudyn"): (1e-9, "rel"),
        # Newton with relative tolerance 1e-10 on a linear static problem
        (n("static deflection under M30"), "exudyn"): (1e-8, "rel"),
        (n("static deflection under M30"), "fmu"): (exact, "rel"),
        # twice the accumulated phase error at nu plus 1e-5 for the stiff modes' start-up
        (n("steady-state harmonic error at nu = 350 rad/s (psi = 0.4)"), "exudyn"):
            (2 * _phase_error(NU, t_harm) + 1e-5, "rel"),
        # the hold's harmonics at 2 pi/h +- nu (h = 1e-4 s) lie above all modes: their relative
        # amplitude nu h / (2 pi) = 6e-3 times the chain's compliance ratio there (< 1e-2)
        (n("steady-state harmonic error at nu = 350 rad/s (psi = 0.4)"), "fmu"): (1e-4, "rel"),
        (n("run-up and braking transient theta_s(t) (Fig. 4)"), "fmu"): (exact, "rel"),
        # the first mode's phase error over the quick run (it dominates theta_s) plus 2e-5
        (n("run-up and braking transient theta_s(t) (Fig. 4)"), "exudyn"):
            (_phase_error(k1, T_QUICK) + 2e-5, "rel"),
        (n("torque-driven free run: torque step and sinusoidal drag"), "fmu"): (exact, "rel"),
        # three times the first elastic mode's phase error plus 1e-4 for the stiff mesh modes
        # (k h ~ 0.3 at 27 000-29 000 rad/s, excited little by the step and damped)
        (n("torque-driven free run: torque step and sinusoidal drag"), "exudyn"):
            (3 * _phase_error(k1_free, T_QUICK) + 1e-4, "rel"),
        # the battery: constant torques, zeta_1 = 0.3; after 0.24 s the transients have decayed
        # to e^{-0.3 k1 0.24} ~ 1e-11 of their start: what is left is the ratio's round-off
        # (w1, w2 ~ 30 rad/s against deformation rates of 1e-3 rad/s), 1e-9 with a margin
        (n("gear kinematic ratio w1/w2 = i12 in steady state"), None): (1e-9, "rel"),
        # trapezoid-rule integrals of the sampled power at h = 1e-4 s (Exudyn: 1e-5 s): error
        # (k h)^2/12 of the oscillating share of the power, which the damping removes within a
        # few periods; 1e-6 of the input work (at k1 h = 0.04: 1.3e-4 of a share below 1 %)
        (n("energy balance: work = kinetic + potential + dissipated"), None): (1e-6, "rel"),
        # zero input from the zero state: every backend's linear map gives exactly zero
        (n("rest under zero input"), None): (0.0, "abs"),
        (n("sign of the reaction torque while accelerating"), None): (0.0, "abs"),
    }


def _tolerances() -> dict:
    """(check name, backend) -> (tolerance, which error: "rel" or "abs"), both trains."""
    tol = {("FMUs build", "fmu"): (0.0, "abs")}
    for tag, (J, C) in TRAINS.items():
        tol.update(_train_tolerances(tag, J, C))
    return tol


def test_second_train_is_another_chain_with_ratio_4():
    """The second train reduces to the chain written out above (eqs 1-8, by hand here), not the paper's."""
    from torsionchain.validation.campaign import TRAINS as CAMPAIGN_TRAINS

    p = CAMPAIGN_TRAINS["i12 = 4"]
    i12 = p["rb2"] / p["rb1"]
    assert i12 == pytest.approx(4.0, rel=1e-15)
    J_red = np.array([p["J0"], p["J1"], p["J2"] / i12**2, p["J3"] / i12**2])
    C_red = np.array([p["c01"], p["c12"] * p["rb1"] ** 2, p["c23"] / i12**2])
    np.testing.assert_allclose(J_red, J_SECOND, rtol=1e-14)
    np.testing.assert_allclose(C_red, C_SECOND, rtol=1e-14)
    assert not np.allclose(_frequencies(False, J_SECOND, C_SECOND), _frequencies(False))


def test_convergence_tolerance_bounds_a_second_order_error():
    """x(h) = x* + a h^2 (+ a smaller h^3 term): factor 2 of |x_h - x_h/2| bounds the error at h/2."""
    from torsionchain.validation.tolerances import convergence_tolerance, roundoff_tolerance

    t = np.linspace(0.0, 1.0, 11)
    exact = np.sin(t)
    x = lambda h: exact + 3.0 * h**2 * np.cos(t) + 5.0 * h**3  # noqa: E731
    h = 1e-2
    tol = convergence_tolerance(x(h) - exact, x(h / 2) - exact)
    err = float(np.max(np.abs(x(h / 2) - exact)))
    assert err < tol < 7 * err                   # d = 3 err (h^2), factor 2: 6 err
    assert convergence_tolerance(x(h), x(h / 2), ref=10 * exact) == pytest.approx(tol / (10 * np.sin(1.0)))
    assert convergence_tolerance(x(h), x(h / 2), floor=1.0) == pytest.approx(tol + 1.0)
    with pytest.raises(ValueError, match="same grid"):
        convergence_tolerance(x(h), x(h / 2)[:-1])
    assert roundoff_tolerance(100.0) == pytest.approx(1e3 * np.finfo(float).eps * 100.0)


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
