"""The paper's worked example (paper.reproduce) against first principles computed here.

The independent values come from the 3x3 characteristic cubic written out by hand (numpy roots),
mode shapes from its rows, and the series-spring statics -- never from the package's modal code.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import three_mass_by_hand
from torsionchain.paper import PRINTED, format_table, printed_tolerance, reproduce

J = np.array([0.6, 2.9e-3, 1.5e-2, 2.7])
C = np.array([8e5, 1.44e6, 1.2e6])
M30, M31, PSI, NU = 10.0, 50.0, 0.4, 350.0


@pytest.fixture(scope="module")
def example():
    return reproduce(n_time=2001)


@pytest.fixture(scope="module")
def rows(example):
    return {r.quantity: r for r in example.rows}


@pytest.fixture(scope="module")
def hand():
    coef, k, H = three_mass_by_hand(J, C)
    alpha = (J[1:, None] * H**2).sum(axis=0)
    gamma = k**2 * alpha
    g = (J[1:, None] * H).sum(axis=0)
    return dict(coef=coef, k=k, H=H, alpha=alpha, gamma=gamma, g=g)


def row(rows, prefix):
    hits = [r for q, r in rows.items() if q.startswith(prefix)]
    assert len(hits) == 1, (prefix, [r.quantity for r in hits])
    return hits[0]


# ------------------------------------------------------------------ recomputed values
def test_frequency_equation_rows(rows, hand):
    # the paper prints -det(C - k^2 J)
    for nm, ref in zip(("k^6", "k^4", "k^2", "k^0"), -hand["coef"]):
        r = row(rows, f"frequency equation, coefficient of {nm}")
        assert r.computed == pytest.approx(ref, rel=1e-12)
    assert row(rows, "frequency equation, coefficient of k^0").computed == pytest.approx(-np.prod(C), rel=1e-13)


def test_natural_frequencies_and_modes(rows, hand, example):
    for m in range(3):
        assert row(rows, f"k_{m + 1} [rad/s]").computed == pytest.approx(hand["k"][m], rel=1e-12)
        for s in range(3):
            r = row(rows, f"h_{m + 1}[{s + 1}]")
            assert r.computed == pytest.approx(hand["H"][s, m], rel=1e-9)
    np.testing.assert_allclose(example.modal.k, hand["k"], rtol=1e-12)


def test_modal_stiffness_static_and_participation(rows, hand):
    H, gamma, g = hand["H"], hand["gamma"], hand["g"]
    for m in range(3):
        assert row(rows, f"gamma_{m + 1} ").computed == pytest.approx(gamma[m], rel=1e-9)
        assert row(rows, f"z_{m + 1},0").computed == pytest.approx(-M30 * H[2, m] / gamma[m], rel=1e-9)
        assert row(rows, f"g_{m + 1} ").computed == pytest.approx(g[m], rel=1e-9)
    # theta_30 = -M30 sum 1/c (springs in series)
    assert row(rows, "theta_3,0").computed == pytest.approx(-M30 * np.sum(1 / C), rel=1e-12)
    rho = g * H / gamma
    assert row(rows, "rho_2^(1)").computed == pytest.approx(rho[1, 0], rel=1e-9)
    assert row(rows, "rho_2^(2)").computed == pytest.approx(rho[1, 1], rel=1e-9)
    assert row(rows, "rho_2^(3)").computed == pytest.approx(rho[1, 2], rel=1e-8)


def test_harmonic_rows(rows, hand):
    """Positional damping b = psi c / (2 pi nu): modal loss factor psi / 2 pi at nu for every mode."""
    H, k, gamma = hand["H"], hand["k"], hand["gamma"]
    loss = PSI / (2 * math.pi)
    for m in range(3):
        r2 = (NU / k[m]) ** 2
        amp = M31 * H[2, m] / (gamma[m] * math.hypot(1 - r2, loss))      # signed, as printed
        phase = -math.atan2(loss, 1 - r2)                                 # xi_m
        assert row(rows, f"amplitude of z~_{m + 1}").computed == pytest.approx(amp, rel=1e-9)
        assert row(rows, f"phase xi_{m + 1}").computed == pytest.approx(phase, rel=1e-9, abs=1e-12)
    # theta~_3 amplitude: |sum_m h_m3 z~_m| with the complex z~_m
    z = M31 * H[2] / (gamma * ((1 - (NU / k) ** 2) + 1j * loss))
    assert row(rows, "eq 24 amplitude of theta_3").computed == pytest.approx(abs(H[2] @ z), rel=1e-9)


def test_transient_rows(rows, hand, example):
    H, k, gamma, g = hand["H"], hand["k"], hand["gamma"], hand["g"]
    assert example.damping_lambda == pytest.approx(2.0 / k[0] ** 2, rel=1e-12)   # n1 = 1/s
    assert row(rows, "n_1 = zeta_1 k_1").computed == pytest.approx(1.0, rel=1e-9)
    rho2 = g * H[1] / gamma
    assert row(rows, "Fig. 4: theta_2 quasi-static").computed == pytest.approx(-10.0 * rho2.sum(), rel=1e-9)
    # = -eps0 sigma_2(0): links 1 and 2 carry the inertia beyond them
    sigma2 = (J[1:].sum()) / C[0] + (J[2:].sum()) / C[1]
    assert rho2.sum() == pytest.approx(sigma2, rel=1e-9)
    peak = row(rows, "Fig. 4: peak |theta_2|").computed
    assert 1.9 * 10 * rho2[0] < peak < 2.05 * 10 * rho2.sum()         # a step overshoots by its own size
    assert row(rows, "Fig. 4: sign of theta_2").computed == -1.0


# ------------------------------------------------------------------ statuses
def test_misprints_are_flagged_inconsistent(rows):
    bad = {
        "frequency equation, coefficient of k^0": "1.3824",     # det constant: -c1 c2 c3 = -1.3824e18
        "h_1[2]": "transposed", "h_1[3]": "transposed", "h_2[1]": "transposed", "h_2[3]": "transposed",
        "h_3[1]": "transposed", "h_3[2]": "transposed",
        "gamma_1 ": "printed (transposed) vector",                 # 8e5 = c1 = (C 1)^T 1
        "g_3 ": "exponent three lower",
        "z_1,0": "", "amplitude of z~_1": "", "rho_2^(1)": "", "Fig. 4: sign of theta_2": "",
    }
    for prefix, note in bad.items():
        r = row(rows, prefix)
        assert r.status == "inconsistent", (prefix, r)
        assert note in r.note, (prefix, r.note)
    # gamma_1 printed = c1: what the printed h_1 = (1, 1, 1) gives
    assert float(row(rows, "gamma_1 ").paper) == C[0]


def test_correct_prints_agree(rows):
    for prefix in ("k_1 ", "k_2 ", "k_3 ", "g_1 ", "g_2 ", "phase xi_1", "phase xi_2", "phase xi_3",
                   "frequency equation, coefficient of k^6", "frequency equation, coefficient of k^4",
                   "frequency equation, coefficient of k^2", "h_1[1]", "h_2[2]", "h_3[3]", "n_1"):
        r = row(rows, prefix)
        assert r.status == "agrees", (prefix, r)
        if r.paper not in (None, "1"):
            assert abs(r.computed - float(r.paper)) <= printed_tolerance(r.paper) * (1 + 1e-9)


def test_every_printed_value_is_checked(example):
    printed = [r.paper for r in example.rows if r.paper is not None]
    flat = [PRINTED["freq_eq"], PRINTED["k"], *PRINTED["h"], PRINTED["gamma"], PRINTED["z0"],
            PRINTED["z_amp"], PRINTED["z_phase"], PRINTED["g"]]
    for group in flat:
        for p in group:
            assert p in printed
    for key in ("rho_2_1", "rho_2_2", "rho_3_2"):
        assert PRINTED[key] in printed
    statuses = {r.status for r in example.rows}
    assert statuses <= {"agrees", "inconsistent", "not printed"}
    # "agrees" means within one unit of the last printed digit
    for r in example.rows:
        if r.status == "agrees" and r.paper not in (None, "1", "+"):
            assert abs(r.computed - float(r.paper)) <= printed_tolerance(r.paper) * (1 + 1e-9), r
        if r.status == "inconsistent" and r.paper not in (None, "+"):
            assert abs(r.computed - float(r.paper)) > printed_tolerance(r.paper), r


@pytest.mark.parametrize("text, unit", [
    ("0.137e-2", 1e-5), ("364", 1.0), ("10243", 1.0), ("1.041333e13", 1e7), ("-1.3834e18", 1e14),
    ("0.00007", 1e-5), ("8e5", 1e5), ("6.017", 1e-3), ("-0.126e-10", 1e-13), ("4.656289e6", 1.0),
    ("-111443", 1.0), ("0.00011745", 1e-8), ("-0.063", 1e-3), ("+2.5", 0.1),
])
def test_printed_tolerance(text, unit):
    assert printed_tolerance(text) == pytest.approx(unit, rel=1e-12)


def test_printed_tolerance_normalization_is_exact():
    # a small integer such as the normalization "1" is exact, not +-1
    assert printed_tolerance("1") < 1e-9


def test_format_table(example):
    text = format_table(example.rows)
    lines = text.splitlines()
    assert len(lines) == len(example.rows) + 2
    assert "inconsistent" in text and "agrees" in text and "not printed" in text
