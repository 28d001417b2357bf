"""Parameter validation (params.py, config.py): every bad value is rejected with a message that
names the field and the value; good files reduce to the paper's chain (values typed from the paper).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from torsionchain.chain import Chain
from torsionchain.config import chain_from_mapping, load_chain, load_scenario
from torsionchain.files import load_toml
from torsionchain.params import (Damping, GearTrain, Link, Load, Motion, ParameterError, Scenario, as_array,
                                 check_finite, check_nonnegative, check_positive, reject_unknown)

DATA = Path(__file__).parent / "data"

#: the paper's reduced chain, section 3 (typed from the paper, not taken from the package)
PAPER_J = [0.6, 2.9e-3, 1.5e-2, 2.7]
PAPER_C = [8e5, 1.44e6, 1.2e6]

GOOD_GT = dict(J0=0.6, J1=2.9e-3, J2=0.135, J3=24.3, c01=8e5, c12=9e8, c23=1.08e7, rb1=0.04, rb2=0.12)


def assert_names(exc: ParameterError, field: str, value_text: str):
    msg = str(exc)
    assert field in msg, msg
    assert value_text in msg, msg
    assert exc.field == field or exc.field.endswith(field)


# ------------------------------------------------------------------ scalar checks
@pytest.mark.parametrize("fn", [check_finite, check_positive, check_nonnegative])
@pytest.mark.parametrize("bad, text", [(math.nan, "nan"), (math.inf, "inf"), (-math.inf, "-inf"),
                                       ("1.0", "'1.0'"), (None, "None"), (True, "True"), ([1.0], "[1.0]")])
def test_scalar_checks_reject_non_numbers_and_non_finite(fn, bad, text):
    with pytest.raises(ParameterError) as ei:
        fn("x.field", bad)
    assert_names(ei.value, "x.field", text)


@pytest.mark.parametrize("v", [0.0, -1e-300, -5])
def test_check_positive_rejects_nonpositive(v):
    with pytest.raises(ParameterError, match=r"x = .*must be > 0"):
        check_positive("x", v)


def test_check_nonnegative_accepts_zero_rejects_negative():
    assert check_nonnegative("b", 0) == 0.0
    assert check_nonnegative("b", np.float32(2.5)) == 2.5
    with pytest.raises(ParameterError, match=r"b = -0.1: must be >= 0"):
        check_nonnegative("b", -0.1)


@given(st.floats(allow_nan=False, allow_infinity=False, min_value=1e-300, max_value=1e300))
def test_check_positive_returns_the_float(v):
    assert check_positive("x", v) == v
    assert check_positive("x", np.float64(v)) == v


def test_as_array_names_the_index():
    with pytest.raises(ParameterError) as ei:
        as_array("J", [1.0, 2.0, -3.0])
    assert_names(ei.value, "J[2]", "-3.0")
    with pytest.raises(ParameterError) as ei:
        as_array("J", "1, 2")
    assert_names(ei.value, "J", "'1, 2'")
    np.testing.assert_array_equal(as_array("b", [0, 1.5], positive=False), [0.0, 1.5])


def test_reject_unknown():
    reject_unknown("s", {"a": 1}, {"a", "b"})
    with pytest.raises(ParameterError) as ei:
        reject_unknown("s", {"a": 1, "zz": 3}, {"a", "b"})
    assert_names(ei.value, "s.zz", "3")
    assert "allowed: a, b" in str(ei.value)


# ------------------------------------------------------------------ dataclasses
@pytest.mark.parametrize("kw, field, text", [
    (dict(J1=0.0), "J1", "0.0"), (dict(J3=-2.0), "J3", "-2.0"), (dict(c01=0.0), "c01", "0.0"),
    (dict(c12=-1.0), "c12", "-1.0"), (dict(b23=-1e-3), "b23", "-0.001"), (dict(rb1=0.0), "rb1", "0.0"),
    (dict(rb2=-0.1), "rb2", "-0.1"), (dict(J0=math.nan), "J0", "nan"), (dict(c23=math.inf), "c23", "inf"),
    (dict(J2="0.1"), "J2", "'0.1'"),
])
def test_four_mass_rejects_bad_values(kw, field, text):
    with pytest.raises(ParameterError) as ei:
        GearTrain.four_mass(**{**GOOD_GT, **kw})
    assert_names(ei.value, field, text)


@pytest.mark.parametrize("link, field, text", [
    (Link("belt", 1e5), "links[1].kind", "'belt'"),
    (Link("shaft", 0.0), "links[1].stiffness", "0.0"),
    (Link("shaft", 1e5, -2.0), "links[1].damping", "-2.0"),
    (Link("mesh", 1e8, 0.0, 0.05, None), "links[1].rb_out", "None"),
    (Link("mesh", 1e8, 0.0, -0.05, 0.1), "links[1].rb_in", "-0.05"),
    (Link("mesh", 1e8, 0.0, 0.05, math.nan), "links[1].rb_out", "nan"),
    (Link("shaft", 1e5, 0.0, 0.05, None), "links[1].rb_in", "0.05"),
])
def test_gear_train_rejects_bad_links(link, field, text):
    with pytest.raises(ParameterError) as ei:
        GearTrain((1.0, 1.0, 1.0), (Link("shaft", 1e5), link))
    assert_names(ei.value, field, text)


def test_gear_train_counts():
    with pytest.raises(ParameterError, match=r"links = 1: need exactly len\(J\) - 1 = 2"):
        GearTrain((1.0, 1.0, 1.0), (Link("shaft", 1e5),))
    with pytest.raises(ParameterError, match=r"J = \[1.0\]: need at least 2 bodies"):
        GearTrain((1.0,), ())
    with pytest.raises(ParameterError, match=r"links\[0\] = 'shaft': must be a Link"):
        GearTrain((1.0, 1.0), ("shaft",))


def test_four_mass_dict_round_trip_and_layout_check():
    gt = GearTrain.four_mass(**GOOD_GT, b12=3.0)
    d = gt.four_mass_dict()
    assert d == {**GOOD_GT, "b01": 0.0, "b12": 3.0, "b23": 0.0}
    other = GearTrain((1.0, 1.0, 1.0, 1.0), (Link("shaft", 1.0),) * 3)
    with pytest.raises(ParameterError, match="links"):
        other.four_mass_dict()


@pytest.mark.parametrize("J, c, b, field, text", [
    ([1.0, 2.0, 3.0], [1.0], None, "c", "[1.0]"),
    ([1.0, 2.0, 3.0], [1.0, 1.0], [1.0], "b", "[1.0]"),
    ([1.0], [], None, "J", "[1.0]"),
    ([1.0, 0.0], [1.0], None, "J[1]", "0.0"),
    ([1.0, 2.0], [math.nan], None, "c[0]", "nan"),
    ([1.0, 2.0], [1.0], [-1.0], "b[0]", "-1.0"),
    ([1.0, 2.0], ["1"], None, "c[0]", "'1'"),
])
def test_chain_reduced_rejects(J, c, b, field, text):
    with pytest.raises(ParameterError) as ei:
        Chain.reduced(J, c, b)
    assert_names(ei.value, field, text)
    assert "np.float64" not in str(ei.value)


def test_damping_load_motion_scenario_validation():
    with pytest.raises(ParameterError, match=r"damping.model = 'coulomb'"):
        Damping("coulomb")
    with pytest.raises(ParameterError, match=r"damping.lambda = -1"):
        Damping("proportional", lam=-1)
    with pytest.raises(ParameterError, match=r"damping.psi = nan"):
        Damping("positional", psi=math.nan, nu=350.0)
    with pytest.raises(ParameterError, match=r"damping.nu = 0"):
        Damping("positional", psi=0.4, nu=0)
    with pytest.raises(ParameterError, match=r"load.M31 = inf"):
        Load(M31=math.inf)
    with pytest.raises(ParameterError, match=r"load.nu = -3"):
        Load(nu=-3)
    with pytest.raises(ParameterError, match=r"motion.tT = 3.0: must be > tp = 3.0"):
        Motion(tp=3.0, tT=3.0)
    with pytest.raises(ParameterError, match=r"motion.tp = 0"):
        Motion(tp=0)
    with pytest.raises(ParameterError, match=r"n1 = -1.0"):
        Scenario(n1=-1.0)
    # the positional model is the paper's b = psi c / (2 pi nu)
    assert Damping("positional", psi=0.4, nu=350.0).factor == pytest.approx(0.4 / (2 * math.pi * 350.0), rel=1e-15)
    assert Damping("proportional", lam=2e-5).factor == 2e-5
    assert Damping().factor is None


def test_motion_breakpoints_are_the_paper_profile():
    # eps(t) = eps0 eta(t) - 2 eps0 eta(t - tp) + eps0 eta(t - tT)
    t, lv = Motion(eps0=10.0, tp=3.0, tT=6.0).breakpoints()
    np.testing.assert_array_equal(t, [0.0, 3.0, 6.0])
    np.testing.assert_array_equal(lv, [10.0, 10.0 - 20.0, 10.0 - 20.0 + 10.0])


# ------------------------------------------------------------------ files
@pytest.mark.parametrize("name", ["paper_gear_train.toml", "paper_chain.toml", "paper_train.toml"])
def test_good_files_reduce_to_the_paper_chain(name):
    ch = load_chain(DATA / name)
    np.testing.assert_allclose(ch.J, PAPER_J, rtol=1e-14)
    np.testing.assert_allclose(ch.c, PAPER_C, rtol=1e-14)
    np.testing.assert_array_equal(ch.b, 0.0)


def test_proportional_damping_file():
    ch = load_chain(DATA / "proportional_chain.toml")
    np.testing.assert_allclose(ch.b, 1.5e-5 * np.array(PAPER_C), rtol=1e-15)


def test_two_mesh_file_reduction_by_hand():
    ch = load_chain(DATA / "two_mesh_train.toml")
    i1 = 0.06 / 0.03                 # after mesh 1
    i2 = i1 * 0.03 / 0.045           # after mesh 2
    ratio = np.array([1.0, 1.0, i1, i2, i2])
    np.testing.assert_allclose(ch.ratio, ratio, rtol=1e-15)
    np.testing.assert_allclose(ch.J, np.array([0.5, 0.01, 0.04, 0.02, 3.0]) / ratio**2, rtol=1e-15)
    # eq 6: shaft c/i^2, mesh c (rb_in / i_in)^2
    c_red = [5e5, 4e8 * 0.03**2, 6e8 * (0.045 / i1) ** 2, 2e6 / i2**2]
    b_red = [2.0, 1e3 * 0.03**2, 0.0, 0.0]
    np.testing.assert_allclose(ch.c, c_red, rtol=1e-14)
    np.testing.assert_allclose(ch.b, b_red, rtol=1e-14)


def test_scenario_file():
    sc = load_scenario(DATA / "scenario_ok.toml")
    assert sc.n1 == 2.0
    assert (sc.load.M30, sc.load.M31, sc.load.nu) == (5.0, 20.0, 300.0)
    assert (sc.motion.eps0, sc.motion.tp, sc.motion.tT, sc.motion.t_end) == (4.0, 0.5, 1.0, 1.5)
    assert sc.damping.factor == pytest.approx(0.3 / (2 * math.pi * 300.0))
    assert load_scenario(None) == Scenario()


BAD_CHAIN_FILES = [
    ("bad_malformed.toml", "file", "malformed TOML"),
    ("bad_unknown_key.toml", "chain.colour", "'red'"),
    ("bad_missing_c23.toml", "gear_train.c23", "missing"),
    ("bad_negative_J.toml", "chain.J[1]", "-0.0029"),
    ("bad_zero_J.toml", "chain.J[1]", "0.0"),
    ("bad_zero_c.toml", "chain.c[1]", "0.0"),
    ("bad_negative_b.toml", "chain.b[1]", "-0.5"),
    ("bad_negative_rb1.toml", "gear_train.rb1", "-0.04"),
    ("bad_zero_rb2.toml", "gear_train.rb2", "0.0"),
    ("bad_nan_J1.toml", "gear_train.J1", "nan"),
    ("bad_inf_c12.toml", "gear_train.c12", "inf"),
    ("bad_count_c.toml", "chain.c", "[800000.0, 1440000.0, 1200000.0]"),
    ("bad_string_c.toml", "chain.c[1]", "'stiff'"),
    ("bad_string_J0.toml", "gear_train.J0", "'heavy'"),
    ("bad_train_rb_out.toml", "train.link[1].rb_out", "-0.12"),
    ("bad_train_kind.toml", "train.link[1].kind", "'belt'"),
    ("bad_train_count.toml", "train.link", "1"),
    ("bad_damping_lambda.toml", "damping.lambda", "-1e-05"),
]


@pytest.mark.parametrize("name, field, text", BAD_CHAIN_FILES)
def test_bad_parameter_files(name, field, text):
    with pytest.raises(ParameterError) as ei:
        load_chain(DATA / name)
    msg = str(ei.value)
    assert field in msg and text in msg, msg
    if name == "bad_malformed.toml":
        assert "bad_malformed.toml" in msg       # the file is named


@pytest.mark.parametrize("name, field, text", [
    ("bad_scenario_nan.toml", "load.M31", "nan"),
    ("bad_scenario_tT.toml", "motion.tT", "2.0"),
    ("bad_scenario_unknown.toml", "load.frequency", "350.0"),
])
def test_bad_scenario_files(name, field, text):
    with pytest.raises(ParameterError) as ei:
        load_scenario(DATA / name)
    msg = str(ei.value)
    assert field in msg and text in msg, msg


def test_missing_file_and_table_errors(tmp_path):
    with pytest.raises(ParameterError, match="no such file"):
        load_toml(tmp_path / "nope.toml")
    with pytest.raises(ParameterError, match=r"tables = \[\]"):
        chain_from_mapping({})
    with pytest.raises(ParameterError, match=r"tables = \['gear_train', 'chain'\]"):
        chain_from_mapping({"gear_train": GOOD_GT, "chain": {"J": [1, 1], "c": [1]}})
    with pytest.raises(ParameterError, match=r"chain = 5: must be a table"):
        chain_from_mapping({"chain": 5})
    with pytest.raises(ParameterError, match=r"train.J = None: missing"):
        chain_from_mapping({"train": {"link": []}})
    with pytest.raises(ParameterError, match=r"train.link\[0\]"):
        chain_from_mapping({"train": {"J": [1.0, 1.0], "link": [{"kind": "shaft"}]}})
    bad = tmp_path / "binary.toml"
    bad.write_bytes(b"\xff\xfe[chain]\n")
    with pytest.raises(ParameterError, match="binary.toml"):
        load_toml(bad)


def test_defaults_name_only_the_values_used():
    """A proportional [damping] table replaces the link dampings: they are not listed as defaults;
    a viscous one keeps them (0), so they are."""
    prop, visc = {}, {}
    chain = chain_from_mapping({"chain": {"J": [1.0, 2.0], "c": [1e4]},
                                "damping": {"model": "proportional", "lambda": 1e-3}}, prop)
    assert chain.b.tolist() == [1e-3 * 1e4] and "chain.b" not in prop
    chain_from_mapping({"chain": {"J": [1.0, 2.0], "c": [1e4]}, "damping": {"model": "viscous"}}, visc)
    assert visc.get("chain.b") == 0.0
