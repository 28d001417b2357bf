"""The quick variant of the cross-validation campaign (closed form vs FMU vs Exudyn)."""
import json
import subprocess
import sys

import pytest

pytest.importorskip("exudyn")
pytest.importorskip("pythonfmu")


def test_validate_quick_all_checks_pass(tmp_path):
    out = tmp_path / "report"
    p = subprocess.run([sys.executable, "-m", "torsionchain.cli", "validate", "--quick", "--json",
                        "--out", str(out)], capture_output=True, text=True, timeout=900)
    assert "Traceback" not in p.stderr
    doc = json.loads(p.stdout)
    failed = [c for c in doc["checks"] if not c["passed"]]
    assert not failed, failed
    assert p.returncode == 0
    for c in doc["checks"]:
        assert set(c) >= {"name", "max_abs_error", "max_rel_error", "tolerance", "passed"}
    backends = {c["backend"] for c in doc["checks"]}
    assert backends == {"closed form", "fmu", "exudyn"}
    names = {c["name"] for c in doc["checks"]}
    for expected in ("natural frequencies, fixed-end system", "static deflection under M30",
                     "run-up and braking transient theta_s(t) (Fig. 4)",
                     "energy balance: work = kinetic + potential + dissipated"):
        assert expected in names
    assert (out / "summary.md").read_text().startswith("# torsionchain cross-validation report")
    for png in ("theta_backends.png", "compliance.png", "modes.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert doc["exudyn_sweep"], "the solver/step sweep recorded nothing"
