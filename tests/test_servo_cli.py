"""``torsionchain errors --servo FILE`` and ``design --servo``: JSON in SI units, bad input in one line."""
from __future__ import annotations

import json

import numpy as np
import pytest

from torsionchain.cli import main
from torsionchain.cli.servo import example_path

EXAMPLE = str(example_path())


def _run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_errors_servo_json_reports_the_closed_form_static_error(capsys):
    rc, out, _ = _run(capsys, "errors", "--servo", EXAMPLE, "--json")
    assert rc == 0
    doc = json.loads(out)
    st = dict(zip(doc["errors_labels"], doc["static"]["values"]))
    c = np.array(doc["chain"]["c_N_m_rad"])
    series = doc["static"]["M30_N_m"] * np.sum(1.0 / c)          # semi-closed loop: the load lags by the springs
    assert st["e_N"] == pytest.approx(-series, rel=1e-9)
    assert doc["poles"]["stable"] is True
    assert doc["steady_state"]["at"] == "sample instants"
    assert doc["transient"]["torque_limit_N_m"] == 60.0


@pytest.mark.parametrize("body, field", [
    ("[servo]\nKv = -1.0\n", "servo.Kv"),
    ("[servo]\nfeedback = 'tool'\n", "servo.feedback"),
    ("[servo]\nKp = 'fast'\n", "servo.Kp"),
    ("[servo]\ngain = 1.0\n", "servo.gain"),
    ("[chain]\nJ = [1.0, 2.0]\nc = [1e5]\n", "servo"),
    ("[servo]\n[chain]\nJ = [1.0, -2.0]\nc = [1e5]\n", "chain.J[1]"),
    ("[servo]\n[chain]\nJ = [1.0, 2.0]\nc = [1e5]\n[motion]\ntp = 0.0\n", "motion.tp"),
])
def test_bad_servo_file_is_one_line_naming_the_field(tmp_path, capsys, body, field):
    f = tmp_path / "servo.toml"
    f.write_text(body if "[chain]" in body else body + "[chain]\nJ = [1.0, 2.0]\nc = [1e5]\n")
    rc, out, err = _run(capsys, "errors", "--servo", str(f))
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith(f"error: {field} = "), err


def test_design_servo_finds_the_full_closed_loop_limit_below_the_semi_closed(capsys):
    rc, out, _ = _run(capsys, "design", "--servo", "--json")
    assert rc == 0
    doc = json.loads(out)
    full, semi = doc["load"]["stability_limit_Kv_1_s"], doc["motor"]["stability_limit_Kv_1_s"]
    assert full is not None and (semi is None or semi > full)
    assert doc["proposed_Kv_1_s"] <= doc["motor"]["Kv_for_phase_margin_1_s"]


def test_design_servo_refuses_a_bad_target(capsys):
    rc, _, err = _run(capsys, "design", "--servo", "--pm", "200")
    assert rc == 2 and err.startswith("error: --pm = ")
