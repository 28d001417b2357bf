"""``torsionchain errors`` and ``design --backlash`` with the nonlinear links (backlash, friction).

References are independent of the solver: the lost motion of a slow reversal is the gap
(geometry), the stop error of a stuck actuator is bounded by ``Mst`` over the series stiffness
(statics), and a vanishing gap gives back the linear chain's reduction.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from torsionchain.cli import main

DATA = Path(__file__).parent / "data"

#: the paper's aggregate in physical units (tests/data/paper_gear_train.toml)
RB1, RB2 = 0.04, 0.12
I03 = RB2 / RB1                  # ratio motor -> actuator (i01 = 1, i12 = rb2/rb1, i23 = 1)
C01, C12, C23 = 8e5, 9e8, 1.08e7


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def series_stiffness_motor_axis() -> float:
    """``1 / sum 1/c*_s`` with each link reduced to the motor axis by hand (eq 6: c* = c / i^2,
    the mesh c12 along the line of action at rb1: c12* = c12 rb1^2)."""
    return 1.0 / (1.0 / C01 + 1.0 / (C12 * RB1**2) + 1.0 / (C23 / I03**2))


def test_errors_output_unchanged_without_link_tables(capsys, tmp_path):
    rc, out, _ = run(capsys, "errors", "--scenario", DATA / "scenario_ok.toml", "--json")
    assert rc == 0
    plain = json.loads(out)
    assert set(plain) == {"static", "steady_state", "transient", "scenario"}
    sc = write(tmp_path / "sc.toml", (DATA / "scenario_ok.toml").read_text() + "[backlash]\nmesh = 1e-4\n")
    rc, out, _ = run(capsys, "errors", "--scenario", sc, "--json")
    assert rc == 0
    with_links = json.loads(out)
    nl = with_links.pop("nonlinear")
    assert {"lost_motion_rad", "impact_force_N", "impact_speed_m_s", "n_impacts"} <= set(nl)
    assert "stop_error_rad" not in nl                      # no [friction] table: no friction keys
    dflt = with_links["scenario"]["defaults"]
    assert dflt.pop("backlash.shaft01") == 0.0 and dflt.pop("backlash.shaft23") == 0.0
    assert with_links == plain                             # everything else as without the table
    assert nl["n_impacts"] >= 1 and nl["impact_force_N"] > 0


def test_errors_lost_motion_of_a_slow_reversal_is_the_gap(capsys, tmp_path):
    b, Mf = 1e-4, 3.0
    params = write(tmp_path / "p.toml", (DATA / "paper_gear_train.toml").read_text()
                   + f"[backlash]\nmesh = {b}\n[friction]\nMf = {Mf}\nMst = {Mf}\n")
    # slow: the friction alone brakes the actuator side faster than the rotor (Mf/i03 > (J2*+J3*) eps0),
    # so the mesh opens only where the rotor reverses (tT = 3 tp: the speed changes sign at 2 tp)
    sc = write(tmp_path / "s.toml", "n1 = 5.0\n[load]\nM30 = 0.0\nM31 = 0.0\n"
                                    "[motion]\neps0 = 0.1\ntp = 0.2\ntT = 0.6\nt_end = 1.0\n")
    rc, out, err = run(capsys, "errors", "--params", params, "--scenario", sc, "--json")
    assert rc == 0, err
    nl = json.loads(out)["nonlinear"]
    # while the actuator stands (stuck), gear 1 turns through the whole gap: b along the line of action
    # is b / rb2 at gear 2, i.e. b / rb2 * i12 = b / rb1 at gear 1 and on the motor axis (i01 = 1)
    expected = b / RB2 * (RB2 / RB1)
    # before it opens the mesh unloads the chain's deflection under Mf/i03 (a few µrad): the tolerance
    tol = 2 * (Mf / I03) / series_stiffness_motor_axis()
    assert nl["gap_motor_rad"] == pytest.approx(expected, rel=1e-12)
    assert abs(nl["lost_motion_rad"] - expected) <= tol, (nl["lost_motion_rad"], expected, tol)
    assert nl["n_impacts"] >= 1 and nl["stick_time_s"] > 0
    assert nl["chatter"] == 0


def test_errors_stop_error_within_the_stiction_bound(capsys, tmp_path):
    Mst = 30.0
    params = write(tmp_path / "p.toml", (DATA / "paper_gear_train.toml").read_text()
                   + f"[friction]\nMf = 20.0\nMst = {Mst}\n")
    sc = write(tmp_path / "s.toml", "n1 = 20.0\n[load]\nM30 = 0.0\n"
                                    "[motion]\neps0 = 50.0\ntp = 0.1\ntT = 0.2\nt_end = 0.6\n")
    rc, out, err = run(capsys, "errors", "--params", params, "--scenario", sc, "--json")
    assert rc == 0, err
    doc = json.loads(out)
    nl = doc["nonlinear"]
    assert "lost_motion_rad" not in nl and "friction.bv = 0.0" in err     # the parameter file's defaults
    # at rest the stuck actuator holds the chain's torque T <= Mst (its own axis), Mst / i03 on the
    # motor axis; the links in series deflect theta_3* = T* / c_series, theta_3 = theta_3* / i03
    bound = Mst / I03 / series_stiffness_motor_axis() / I03
    assert 0.0 < abs(nl["stop_error_rad"]) <= bound * (1 + 1e-9), (nl["stop_error_rad"], bound)
    assert nl["stick_time_s"] > 0.1                   # stuck from the stop on


@pytest.mark.parametrize("table, field", [
    ("[backlash]\nmesh = -1e-4\n", "backlash.mesh"),
    ("[backlash]\nmesh = nan\n", "backlash.mesh"),
    ("[backlash]\nmesh = \"wide\"\n", "backlash.mesh"),
    ("[backlash]\ngap = 1e-4\n", "backlash.gap"),
    ("[friction]\nMf = 2.0\nMst = 1.0\n", "friction.Mst"),
    ("[friction]\nMf = 2.0\nMst = 3.0\nbias = 1\n", "friction.bias"),
    ("[friction]\nMf = 2.0\nMst = 3.0\non = \"rotor\"\n", "friction.on"),
    ("backlash = 1e-4\n", "backlash"),
])
def test_errors_bad_link_tables_one_line_with_the_field(capsys, tmp_path, table, field):
    base = (DATA / "scenario_ok.toml").read_text()
    sc = write(tmp_path / "s.toml", base + table if table.startswith("[") else table + base)
    rc, out, err = run(capsys, "errors", "--scenario", sc)
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {field} = "), err


def test_link_table_in_both_files_refused(capsys, tmp_path):
    params = write(tmp_path / "p.toml", (DATA / "paper_gear_train.toml").read_text() + "[backlash]\nmesh = 1e-4\n")
    sc = write(tmp_path / "s.toml", "[backlash]\nmesh = 2e-4\n")
    rc, _, err = run(capsys, "errors", "--params", params, "--scenario", sc)
    errors = [ln for ln in err.splitlines() if ln.startswith("error:")]   # (the other line: defaults used)
    assert rc == 2 and len(errors) == 1 and errors[0].startswith("error: backlash = "), err


def _design(capsys, params, gap):
    rc, out, err = run(capsys, "design", "--params", params, "--chain-damping", "--angle", "1",
                       "--backlash", gap, "--json")
    assert rc == 0, err
    return json.loads(out)["verification"]["backlash"]


def test_design_backlash_reduction_survives_at_most_and_fully_for_a_vanishing_gap(capsys, tmp_path):
    # dampings in the shafts only: in contact the mesh force is the spring's, so a gap -> 0 is the linear
    # mesh (a damped mesh never pulls, a one-sided force even for a zero gap)
    params = write(tmp_path / "p.toml", (DATA / "paper_gear_train.toml").read_text().replace(
        "rb1 = 0.04", "rb1 = 0.04\nb01 = 160.0\nb23 = 2160.0"))
    tiny = _design(capsys, params, 1e-18)
    lin, nl = tiny["linear"]["reduction"], tiny["with_backlash"]["reduction"]
    assert lin > 100
    assert nl == pytest.approx(lin, rel=1e-6)
    wide = _design(capsys, params, 1e-5)
    assert wide["linear"]["reduction"] == pytest.approx(lin, rel=1e-12)
    assert wide["with_backlash"]["reduction"] <= wide["linear"]["reduction"]
    assert wide["surviving_fraction"] < 1.0 and wide["gap_motor_rad"] == pytest.approx(1e-5 / RB1)
    assert wide["with_backlash"]["baseline"]["n_impacts"] >= 1


def test_design_without_backlash_option_has_no_backlash_key(capsys):
    rc, out, _ = run(capsys, "design", "--angle", "1", "--json")
    assert rc == 0 and "verification" not in json.loads(out)


def test_errors_with_four_mass_backlash_on_a_train_file_exits_2_naming_the_field(capsys, tmp_path):
    """A [train] file's chain has its own links: [backlash] mesh/shaft01/shaft23 is refused in one line."""
    train = Path(__file__).resolve().parents[1] / "examples" / "two_stage_reducer.toml"
    f = write(tmp_path / "r.toml", train.read_text() + "\n[backlash]\nmesh = 1e-5\n")
    rc, out, err = run(capsys, "errors", "--params", str(f))
    assert rc == 2 and "error: backlash = 'mesh = 1e-05'" in err and "6 links" in err and "Traceback" not in err
