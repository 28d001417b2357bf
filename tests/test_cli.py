"""The command-line interface: JSON contracts, plots, and bad input (exit 2, ``error: ...``, no traceback).

Expected numbers are computed here from the paper's parameters (characteristic cubic by hand,
series-spring statics), not read back from the package.
"""
from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

from conftest import three_mass_by_hand
from torsionchain.cli import main

DATA = Path(__file__).parent / "data"
J = np.array([0.6, 2.9e-3, 1.5e-2, 2.7])
C = np.array([8e5, 1.44e6, 1.2e6])
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def run_json(capsys, *argv):
    rc, out, err = run(capsys, *argv, "--json")
    assert rc == 0, err
    return json.loads(out)


def assert_png(path: Path):
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    # first chunk is IHDR with a valid CRC; last chunk is IEND
    length, ctype = struct.unpack(">I4s", data[8:16])
    assert ctype == b"IHDR" and length == 13
    crc = struct.unpack(">I", data[16 + length:20 + length])[0]
    assert crc == zlib.crc32(data[12:16 + length]) & 0xFFFFFFFF
    w, h = struct.unpack(">II", data[16:24])
    assert w > 100 and h > 100
    assert data[-12:] == b"\x00\x00\x00\x00IEND\xaeB`\x82"          # the IEND chunk closes the file
    assert not list(path.parent.glob(f".{path.name}.*"))      # no temporary file left behind


# ------------------------------------------------------------------ modal
def test_modal_json_fixed_end(capsys):
    d = run_json(capsys, "modal")
    for key in ("natural_frequencies_rad_s", "mode_shapes", "modal_inertia", "modal_stiffness", "participation"):
        assert key in d
    _, k, H = three_mass_by_hand(J, C)
    np.testing.assert_allclose(d["natural_frequencies_rad_s"], k, rtol=1e-12)
    shapes = np.array(d["mode_shapes"])
    assert shapes.shape == (3, 3)                              # one list per mode
    np.testing.assert_allclose(shapes[:, 0], 1.0, rtol=1e-15)  # first component 1
    np.testing.assert_allclose(shapes, H.T, rtol=1e-9)
    alpha = (J[1:, None] * H**2).sum(axis=0)
    np.testing.assert_allclose(d["modal_inertia"], alpha, rtol=1e-9)
    np.testing.assert_allclose(d["modal_stiffness"], k**2 * alpha, rtol=1e-9)
    np.testing.assert_allclose(d["participation"], (J[1:, None] * H).sum(axis=0), rtol=1e-9)
    np.testing.assert_allclose(d["natural_frequencies_hz"], k / (2 * np.pi), rtol=1e-12)


def test_modal_json_free_system_has_one_zero_frequency(capsys):
    d = run_json(capsys, "modal", "--system", "free")
    k = np.array(d["natural_frequencies_rad_s"])
    assert k.size == 4
    assert np.count_nonzero(k == 0.0) == 1 and k[0] == 0.0
    np.testing.assert_allclose(d["mode_shapes"][0], 1.0, rtol=1e-12)   # the rigid rotation
    # elastic frequencies of the free chain from numpy on the matrices written here
    Kf = np.array([[C[0], -C[0], 0, 0], [-C[0], C[0] + C[1], -C[1], 0],
                   [0, -C[1], C[1] + C[2], -C[2]], [0, 0, -C[2], C[2]]])
    lam = np.sort(np.linalg.eigvals(np.linalg.solve(np.diag(J), Kf)).real)
    np.testing.assert_allclose(k[1:], np.sqrt(lam[1:]), rtol=1e-9)


@pytest.mark.parametrize("name", ["paper_gear_train.toml", "paper_train.toml", "paper_chain.toml"])
def test_modal_from_parameter_files(capsys, name):
    d = run_json(capsys, "modal", "--params", str(DATA / name))
    np.testing.assert_allclose(d["natural_frequencies_rad_s"], three_mass_by_hand(J, C)[1], rtol=1e-12)


def test_modal_text_and_plot(capsys, tmp_path):
    png = tmp_path / "sub" / "modes.png"
    rc, out, err = run(capsys, "modal", "--plot", str(png))
    assert rc == 0, err
    assert "364.6" in out and "orthogonality" in out
    assert_png(png)


# ------------------------------------------------------------------ errors
def test_errors_json_and_plot(capsys, tmp_path):
    png = tmp_path / "errors.png"
    d = run_json(capsys, "errors", "--plot", str(png))
    assert_png(png)
    assert set(d) >= {"static", "steady_state", "transient"}
    np.testing.assert_allclose(d["static"]["theta_rad"], -10.0 * np.cumsum(1 / C), rtol=1e-12)
    np.testing.assert_allclose(d["steady_state"]["static_rad"], -10.0 * np.cumsum(1 / C), rtol=1e-12)
    assert d["steady_state"]["nu_rad_s"] == 350.0
    assert len(d["transient"]["peak_abs_rad"]) == 3
    assert "_transient" not in d


def test_errors_with_scenario_file(capsys):
    d = run_json(capsys, "errors", "--scenario", str(DATA / "scenario_ok.toml"))
    np.testing.assert_allclose(d["static"]["theta_rad"], -5.0 * np.cumsum(1 / C), rtol=1e-12)
    assert d["steady_state"]["nu_rad_s"] == 300.0 and d["steady_state"]["M31_N_m"] == 20.0
    assert d["transient"]["tT_s"] == 1.0
    # steady-state amplitude at nu with positional damping b = psi c / (2 pi nu), solved here directly
    nu, lam = 300.0, 0.3 / (2 * np.pi * 300.0)
    Cm = np.array([[C[0] + C[1], -C[1], 0], [-C[1], C[1] + C[2], -C[2]], [0, -C[2], C[2]]])
    e = np.linalg.solve(Cm * (1 + 1j * nu * lam) - nu**2 * np.diag(J[1:]), [0, 0, 1.0])
    np.testing.assert_allclose(d["steady_state"]["amplitude_rad"], 20.0 * np.abs(e), rtol=1e-9)


def test_errors_text(capsys):
    rc, out, err = run(capsys, "errors")
    assert rc == 0, err
    assert "static error" in out and "steady state" in out and "transient" in out


# ------------------------------------------------------------------ paper
def test_paper_json_rows_and_plot(capsys, tmp_path):
    png = tmp_path / "fig4.png"
    rows = run_json(capsys, "paper", "--plot", str(png))
    assert_png(png)
    assert isinstance(rows, list) and len(rows) > 30
    for r in rows:
        assert set(r) == {"quantity", "paper", "computed", "status", "note"}
        assert r["status"] in ("agrees", "inconsistent", "not printed")
    by = {r["quantity"]: r for r in rows}
    k1 = next(r for q, r in by.items() if q.startswith("k_1"))
    assert k1["status"] == "agrees"
    assert k1["computed"] == pytest.approx(three_mass_by_hand(J, C)[1][0], rel=1e-12)
    k0 = next(r for q, r in by.items() if q.endswith("k^0"))
    assert k0["status"] == "inconsistent" and k0["paper"] == "-1.3834e18"


def test_paper_text(capsys):
    rc, out, err = run(capsys, "paper")
    assert rc == 0, err
    assert "printed values inconsistent" in out


# ------------------------------------------------------------------ bad input
BAD = [
    ("bad_malformed.toml", "malformed TOML"),
    ("bad_unknown_key.toml", "chain.colour = 'red'"),
    ("bad_missing_c23.toml", "gear_train.c23"),
    ("bad_negative_J.toml", "chain.J[1] = -0.0029"),
    ("bad_zero_J.toml", "chain.J[1] = 0.0"),
    ("bad_zero_c.toml", "chain.c[1] = 0.0"),
    ("bad_negative_b.toml", "chain.b[1] = -0.5"),
    ("bad_negative_rb1.toml", "gear_train.rb1 = -0.04"),
    ("bad_zero_rb2.toml", "gear_train.rb2 = 0.0"),
    ("bad_nan_J1.toml", "gear_train.J1 = nan"),
    ("bad_inf_c12.toml", "gear_train.c12 = inf"),
    ("bad_count_c.toml", "chain.c = [800000.0, 1440000.0, 1200000.0]"),
    ("bad_string_c.toml", "chain.c[1] = 'stiff'"),
    ("bad_string_J0.toml", "gear_train.J0 = 'heavy'"),
    ("bad_train_rb_out.toml", "train.link[1].rb_out = -0.12"),
    ("bad_train_kind.toml", "train.link[1].kind = 'belt'"),
    ("bad_train_count.toml", "train.link = 1"),
    ("bad_damping_lambda.toml", "damping.lambda = -1e-05"),
]


@pytest.mark.parametrize("command", ["modal", "errors"])
@pytest.mark.parametrize("name, text", BAD)
def test_bad_parameter_file_exits_2(capsys, command, name, text):
    rc, out, err = run(capsys, command, "--params", str(DATA / name))
    assert rc == 2
    assert err.startswith("error: ")
    assert text in err
    assert "Traceback" not in err and out == ""


@pytest.mark.parametrize("name, text", [
    ("bad_scenario_nan.toml", "load.M31 = nan"),
    ("bad_scenario_tT.toml", "motion.tT = 2.0"),
    ("bad_scenario_unknown.toml", "load.frequency = 350.0"),
    ("paper_chain.toml", "unknown key"),          # a parameter file is not a scenario file
])
def test_bad_scenario_file_exits_2(capsys, name, text):
    rc, out, err = run(capsys, "errors", "--scenario", str(DATA / name))
    assert rc == 2 and err.startswith("error: ") and text in err
    assert "Traceback" not in err


def test_missing_file_and_bad_preset(capsys, tmp_path):
    rc, _, err = run(capsys, "modal", "--params", str(tmp_path / "missing.toml"))
    assert rc == 2 and "no such file" in err and "missing.toml" in err
    rc, _, err = run(capsys, "modal", "--preset", "unicorn")
    assert rc == 2 and "preset = 'unicorn'" in err


def test_argparse_errors_exit_2(capsys):
    for argv in (["modal", "--system", "sideways"], ["no-such-command"], [], ["modal", "--bogus"]):
        with pytest.raises(SystemExit) as ei:
            main(argv)
        assert ei.value.code == 2
        assert "error:" in capsys.readouterr().err


def _env():
    env = dict(os.environ)
    env.pop("TORSIONCHAIN_DEBUG", None)
    env["MPLBACKEND"] = "Agg"
    return env


def test_real_subprocess_bad_value_and_happy_path():
    bad = subprocess.run([sys.executable, "-m", "torsionchain.cli", "modal", "--params", str(DATA / "bad_nan_J1.toml")],
                         capture_output=True, text=True, env=_env(), timeout=60)
    assert bad.returncode == 2
    assert bad.stderr.startswith("error: gear_train.J1 = nan")
    assert "Traceback" not in bad.stderr and bad.stdout == ""
    ok = subprocess.run([sys.executable, "-m", "torsionchain.cli", "modal", "--system", "free", "--json"],
                        capture_output=True, text=True, env=_env(), timeout=60)
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["natural_frequencies_rad_s"][0] == 0.0


# ------------------------------------------------------------------ the package layout
def test_every_command_module_registers_and_runs():
    """One module per command (``register(subparsers)``, ``run(args)``); ``--help`` of each exits 0."""
    from torsionchain import cli

    for mod in cli.COMMANDS:
        assert callable(mod.register) and callable(mod.run), mod.__name__
    sub = next(a for a in cli.build_parser()._actions if a.dest == "command")
    names = list(sub.choices)
    assert names == ["modal", "errors", "paper", "build", "fmu-env", "validate", "bench", "sweep", "design",
                     "cosim", "cosim-study"]
    for name in names:
        with pytest.raises(SystemExit) as ei:
            main([name, "--help"])
        assert ei.value.code == 0


def test_jsonable_maps_numpy_and_non_finite():
    from torsionchain.cli import jsonable

    doc = jsonable({"a": np.array([1.0, np.nan, np.inf]), "b": np.int64(3), "c": (np.bool_(True), np.float32(0.5)),
                    "d": float("-inf"), "e": "x"})
    assert doc == {"a": [1.0, None, None], "b": 3, "c": [True, 0.5], "d": None, "e": "x"}
    assert json.loads(json.dumps(doc)) == doc                  # strict JSON: no NaN tokens


@pytest.mark.parametrize("exc, code, text", [
    (RuntimeError("boom"), 1, "internal error: RuntimeError: boom (set TORSIONCHAIN_DEBUG=1"),
    (KeyboardInterrupt(), 130, "interrupted"),
    (ValueError("bad value"), 2, "error: bad value"),
])
def test_one_error_handling_for_every_command(capsys, monkeypatch, exc, code, text):
    from torsionchain.cli import paper as paper_cmd

    def boom(args):
        raise exc

    monkeypatch.delenv("TORSIONCHAIN_DEBUG", raising=False)
    monkeypatch.setattr(paper_cmd, "run", boom)
    rc, out, err = run(capsys, "paper")
    assert rc == code and err.startswith(text) and "Traceback" not in err and out == ""


def test_debug_env_shows_the_internal_error(monkeypatch):
    from torsionchain.cli import paper as paper_cmd

    def boom(args):
        raise RuntimeError("boom")

    monkeypatch.setenv("TORSIONCHAIN_DEBUG", "1")
    monkeypatch.setattr(paper_cmd, "run", boom)
    with pytest.raises(RuntimeError, match="boom"):
        main(["paper"])


def test_cli_error_exits_2(capsys, monkeypatch):
    from torsionchain.cli import CLIError
    from torsionchain.cli import modal as modal_cmd

    def refuse(args):
        raise CLIError("plot = 'x': cannot write")

    monkeypatch.setattr(modal_cmd, "run", refuse)
    rc, out, err = run(capsys, "modal")
    assert rc == 2 and err == "error: plot = 'x': cannot write\n"


def test_broken_pipe_is_not_an_error():
    """``torsionchain paper --json | head -1``: the reader leaves early; exit 0, no traceback."""
    p = subprocess.run(f"{sys.executable} -m torsionchain.cli paper --json | head -c 1", shell=True,
                       capture_output=True, text=True, env=_env(), timeout=60)
    assert p.stdout == "[" and "Traceback" not in p.stderr and "error" not in p.stderr


def test_library_never_imports_the_cli():
    """No module outside ``torsionchain/cli/`` imports ``torsionchain.cli`` (AST, imports in functions too)."""
    import ast

    import torsionchain

    root = Path(torsionchain.__file__).parent
    bad = []
    for path in root.rglob("*.py"):
        rel = path.relative_to(root)
        if rel.parts[0] == "cli":
            continue
        package = ["torsionchain", *rel.parent.parts]       # the package a relative import starts from
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = ".".join(package[:len(package) - node.level + 1]) if node.level else ""
                mod = ".".join(x for x in (base, node.module) if x)
                mods = [mod] + [f"{mod}.{a.name}" for a in node.names]
            else:
                continue
            if any(m == "torsionchain.cli" or m.startswith("torsionchain.cli.") for m in mods):
                bad.append(f"{rel}:{node.lineno}")
    assert not bad, bad


def test_cosim_compare_is_refused_for_a_system_with_links(capsys, tmp_path):
    """The monolithic reference is the linear chain's: --compare with [backlash] exits 2, naming the links."""
    f = tmp_path / "bl.toml"
    f.write_text('[motor]\ntype = "DCServoMotor"\n[gear_train]\npreset = "paper-physical"\n'
                 '[run]\nstop_time = 0.1\nstep = 1e-3\n[backlash]\nmesh = 1e-4\n')
    rc, out, err = run(capsys, "cosim", str(f), "--compare", "--fmu-dir", str(tmp_path / "fmus"))
    assert rc == 2 and err.startswith("error: --compare = 'backlash = 0.0001'") and "linear chain only" in err
    assert "Traceback" not in err and not (tmp_path / "fmus").exists()
