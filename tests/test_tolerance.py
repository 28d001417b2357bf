"""Monte Carlo tolerance studies (:mod:`torsionchain.tolerance`).

References: the first-order (sensitivity) distribution of k1 derived here from the mode shape
(``d k^2 / d c_s = (Delta h_s)^2 / alpha``), and for the nominal chain the library's other
paths (modal residual, static solve, direct harmonic solve, a fine time grid).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from torsionchain import tolerance as T
from torsionchain.motion import damped_chain, residual, theta_response, trapezoid_profile
from torsionchain.params import Load, ParameterError
from torsionchain.presets import preset_chain, preset_train
from torsionchain.response import harmonic_error, static_error


@pytest.fixture(scope="module")
def paper():
    return preset_chain("paper")


def _first_order_k1(chain, s: int):
    """k1 and dk1/dc_s of the undamped fixed-end chain from its first mode (link s, 1-based).

    The Rayleigh quotient of the fixed-end chain is ``k^2 = sum_s c_s (h_s - h_{s-1})^2 / alpha``
    (``h_0 = 0``: the rotor is held), so ``d k^2 / d c_s = (Delta h_s)^2 / alpha`` at an eigenvector.
    """
    J, c = chain.J[1:], chain.c
    n = c.size
    K = np.zeros((n, n))
    for i in range(n):
        K[i, i] += c[i]
        if i + 1 < n:
            K[i, i] += c[i + 1]
            K[i, i + 1] -= c[i + 1]
            K[i + 1, i] -= c[i + 1]
    r = 1 / np.sqrt(J)
    lam, W = np.linalg.eigh(r[:, None] * K * r[None, :])
    h = r * W[:, 0]
    alpha = float(h @ (J * h))
    dh = np.diff(np.r_[0.0, h])
    k1 = math.sqrt(lam[0])
    return k1, dh[s - 1] ** 2 / alpha / (2 * k1)


def test_k1_distribution_matches_first_order_sensitivity(paper):
    """Normal variation of c01 (sigma 1 %): the sampled k1 has the mean and the standard deviation of
    the linearized model ``k1 + dk1/dc01 * dc01`` within 4 standard errors (N = 4000)."""
    N, sigma = 4000, 0.01
    res = T.monte_carlo(paper, {"c01": ("normal", sigma)}, n=N, seed=11, n_workers=0)
    k1, dk = _first_order_k1(paper, 1)
    std = abs(dk) * paper.c[0] * sigma
    k = res["k1_rad_s"]
    assert abs(k.mean() - k1) <= 4 * std / math.sqrt(N)
    assert abs(k.std(ddof=1) - std) <= 4 * std / math.sqrt(2 * (N - 1))
    # and the drawn stiffness itself is the stated normal distribution
    c = res.samples[:, 0]
    assert abs(c.mean() - paper.c[0]) <= 4 * sigma * paper.c[0] / math.sqrt(N)


def test_percentiles_reproducible_with_a_seed(paper):
    vary = T.parse_vary("c12=10%,J3=5%", "uniform", paper)
    a = T.monte_carlo(paper, vary, n=2500, seed=3, n_workers=0)
    b = T.monte_carlo(paper, vary, n=2500, seed=3, n_workers=0)
    c = T.monte_carlo(paper, vary, n=2500, seed=4, n_workers=0)
    assert a.percentiles == b.percentiles
    assert np.array_equal(a.values, b.values)
    assert a.percentiles["k1_rad_s"][50.0] != c.percentiles["k1_rad_s"][50.0]
    # uniform: every draw inside x0 (1 +- rel)
    x0 = np.array([paper.c[1], paper.J[3]])
    assert np.all(np.abs(a.samples / x0 - 1) <= np.array([0.1, 0.05]) + 1e-15)
    assert set(a.percentiles["residual_rad"]) == set(T.PERCENTILES)


def test_samples_do_not_depend_on_the_split(paper):
    """The samples of a LocalCluster run equal the in-process ones (blocks drawn by index)."""
    vary = {"c12": ("normal", 0.05)}
    a = T.monte_carlo(paper, vary, n=3000, seed=5, n_workers=0)
    b = T.monte_carlo(paper, vary, n=3000, seed=5, n_workers=2)
    assert np.array_equal(a.samples, b.samples)
    assert np.array_equal(a.values, b.values)
    assert b.info["workers"] == 2


def test_nominal_metrics_match_the_library(paper):
    """The vectorized kernel on the nominal chain vs the modal residual, static solve, direct
    harmonic solve and a 1e-5 s time grid of the closed-form response."""
    chd = damped_chain(paper, 1.0)
    res = T.monte_carlo(paper, {"c12": ("normal", 1e-9)}, n=2, seed=0, n_workers=0)
    nom = dict(zip(res.columns, res.nominal))
    sys_ = chd.fixed_end()
    prof = trapezoid_profile(90.0, 30.0, 10.0)
    assert nom["residual_rad"] == pytest.approx(residual(sys_, prof).amplitude[1], rel=1e-9)
    assert nom["static_rad"] == pytest.approx(abs(static_error(sys_, [0, 0, -10.0]).theta[1]), rel=1e-12)
    assert nom["steady_rad"] == pytest.approx(harmonic_error(sys_, Load()).amplitude[1], rel=1e-9)
    t = np.linspace(0.0, prof.end_time, 600_001)
    fine = np.abs(theta_response(sys_, prof, t)[:, 1]).max()
    assert nom["peak_rad"] == pytest.approx(fine, rel=2e-5)
    assert nom["peak_rad"] >= fine * (1 - 1e-9)
    assert nom["k1_rad_s"] == pytest.approx(364.612, rel=1e-5)   # regression value (paper: 365 rad/s)


def test_shaped_move_on_the_physical_train():
    """The design's recommended shaping, tuned on the nominal train, keeps the residual of 99.9 %
    of the trains (c12 +-10 %) far below the unshaped nominal one."""
    tr = preset_train("paper-physical")
    plain = T.monte_carlo(tr, {"c12": ("uniform", 0.1)}, n=1500, seed=2, n_workers=0)
    shaped = T.monte_carlo(tr, {"c12": ("uniform", 0.1)}, n=1500, seed=2, n_workers=0, shaped=True)
    assert shaped.info["profile"] != plain.info["profile"]
    assert shaped.percentiles["residual_rad"][99.9] < 0.05 * plain.nominal[plain.columns.index("residual_rad")]
    assert np.array_equal(shaped["k1_rad_s"], plain["k1_rad_s"])      # same trains


@pytest.mark.parametrize("text, field", [("c12=abc", "vary.c12"), ("c99=5%", "vary.c99"), ("c12", "vary"),
                                         ("c12=150%", "vary.c12"), ("J3=-5%", "vary.J3"), ("", "vary")])
def test_bad_vary_names_the_field(paper, text, field):
    with pytest.raises(ParameterError) as ei:
        T.parse_vary(text, "uniform", paper)
    msg = str(ei.value)
    assert "\n" not in msg and field in msg


def test_bad_distribution_and_n(paper):
    with pytest.raises(ParameterError, match="distribution"):
        T.parse_vary("c12=5%", "lognormal", paper)
    with pytest.raises(ParameterError, match="n"):
        T.monte_carlo(paper, {"c12": ("normal", 0.05)}, n=1, n_workers=0)
    with pytest.raises(ParameterError, match="vary"):
        T.monte_carlo(paper, {"b12": ("normal", 0.05)}, n=10, n_workers=0)   # damping follows n1


def test_histogram_png(paper, tmp_path):
    res = T.monte_carlo(paper, {"c12": ("normal", 0.05)}, n=500, seed=1, n_workers=0)
    out = tmp_path / "mc.png"
    T.plot_monte_carlo(res, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    d = res.as_dict()
    assert d["samples"] == 500 and set(d["metrics"]["peak_rad"]["percentiles"]) == {"p50", "p95", "p99", "p99.9"}


# ------------------------------------------------------------------ the CLI: sweep --monte-carlo
def _cli(capsys, *argv):
    from torsionchain.cli import main

    try:
        rc = main(list(argv))
    except SystemExit as e:
        rc = e.code
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("vary, field", [("c12=abc", "vary.c12"), ("k9=5%", "vary.k9"), ("c12=5", "vary.c12"),
                                         ("c12", "vary")])
def test_cli_bad_vary_is_one_line(capsys, tmp_path, vary, field):
    rc, out, err = _cli(capsys, "sweep", "--monte-carlo", "100", "--vary", vary, "--out", str(tmp_path / "m.csv"))
    assert rc == 2 and err.startswith("error: ") and err.count("\n") == 1 and field in err, err
    assert not (tmp_path / "m.csv").exists()


def test_cli_monte_carlo_table_plot_and_json(capsys, tmp_path):
    """Normal c12 (sigma 5 %) on one LocalCluster worker: the CSV reads back to the library's
    in-process values exactly (repr floats), the JSON holds the percentiles, the PNG exists."""
    import json

    csv, png = tmp_path / "mc.csv", tmp_path / "mc.png"
    rc, out, err = _cli(capsys, "sweep", "--monte-carlo", "1500", "--vary", "c12=5%", "--distribution", "normal",
                        "--seed", "4", "--workers", "1", "--out", str(csv), "--plot", str(png), "--json")
    assert rc == 0, err
    doc = json.loads(out)
    ref = T.monte_carlo(preset_chain("paper"), {"c12": ("normal", 0.05)}, n=1500, seed=4, n_workers=0)
    assert doc["vary"] == {"c12": {"distribution": "normal", "rel": 0.05}}
    assert doc["metrics"]["k1_rad_s"]["percentiles"]["p99.9"] == ref.percentiles["k1_rad_s"][99.9]
    cols, tab = ref.table()
    assert csv.read_text().splitlines()[0] == ",".join(cols)
    assert np.array_equal(np.loadtxt(csv, delimiter=",", skiprows=1), tab)
    assert png.read_bytes()[:4] == b"\x89PNG" and "samples/s" in err
    rc, out, err = _cli(capsys, "sweep", "--monte-carlo", "600", "--vary", "J3=5%", "--workers", "1", "--out",
                        str(tmp_path / "m2.csv"), "--shaped", "--preset", "paper-physical")
    assert rc == 0, err
    assert "P99.9" in out and "residual_rad" in out and "zv" in out


def test_cli_grid_sweep_refuses_monte_carlo_flags(capsys, tmp_path):
    rc, _, err = _cli(capsys, "sweep", "--vary", "c12=5%", "--out", str(tmp_path / "s.csv"))
    assert rc == 2 and "--vary" in err and "--monte-carlo" in err and err.count("\n") == 1
