"""The command line's rough edges: one-line usage errors, help
with defaults, sweep's FMU and table checks before the work, output paths named with their
flag, ``bench --check``, the report folder of ``validate``, what ``errors`` used, progress."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from torsionchain.cli import build_parser, main
from torsionchain.files import short_repr

DATA = Path(__file__).parent / "data"


def run(capsys, *argv):
    try:
        rc = main(list(argv))
    except SystemExit as e:         # argparse exits (usage errors, --help)
        rc = e.code
    out, err = capsys.readouterr()
    return rc, out, err


def one_error_line(err: str) -> str:
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert "usage:" not in err and "Traceback" not in err
    return err


# ------------------------------------------------------------------ argparse errors in one line
@pytest.mark.parametrize("argv, line", [
    (["modal", "--system", "sideways"], "error: --system = 'sideways': must be one of 'fixed-end', 'free'"),
    (["no-such-command"], "error: command = 'no-such-command': must be one of 'modal', "),
    ([], "error: command = None: required"),
    (["modal", "--bogus"], "error: arguments = '--bogus': unrecognized argument(s)"),
    (["sweep", "--workers", "two"], "error: --workers = 'two': must be an integer"),
    (["design", "--angle", "ninety"], "error: --angle = 'ninety': must be a number"),
    (["sweep", "--workers"], "error: --workers = None: needs a value"),
    (["cosim-study"], "error: SCENARIO.toml = None: required"),
])
def test_usage_errors_are_one_line_exit_2(capsys, argv, line):
    rc, out, err = run(capsys, *argv)
    assert rc == 2 and out == ""
    assert one_error_line(err).startswith(line), err


def test_negative_values_are_values_and_refused_by_name(capsys):
    rc, _, err = run(capsys, "cosim-study", str(DATA / "cosim_dc.toml"), "--steps", "-1e-3")
    assert rc == 2 and one_error_line(err) == "error: --steps = -0.001: must be > 0\n"
    rc, _, err = run(capsys, "cosim-study", str(DATA / "cosim_dc.toml"), "--steps", "1e-3,-5e-4")
    assert rc == 2 and "--steps = -0.0005: must be > 0" in err
    rc, _, err = run(capsys, "cosim-study", str(DATA / "cosim_dc.toml"), "--workers", "-1")
    assert rc == 2 and one_error_line(err) == "error: --workers = -1: must be >= 1\n"
    rc, _, err = run(capsys, "design", "--angle", "-1.5")
    assert rc == 2 and one_error_line(err).startswith("error: angle = -1.5: must be > 0")


def test_every_command_help_shows_text_and_defaults(capsys):
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    for name, parser in sub.choices.items():
        rc, out, _ = run(capsys, name, "--help")
        assert rc == 0 and "usage: torsionchain " + name in out
        for action in parser._actions:
            if action.option_strings and action.dest != "help":
                assert action.help, f"{name} {action.option_strings[0]} has no help text"
                if action.default not in (None, False, "==SUPPRESS=="):
                    flat = " ".join(out.split())
                    assert f"(default: {action.default})" in flat, f"{name} {action.option_strings[0]}"
    rc, out, _ = run(capsys, "cosim-study", "--help")
    flat = " ".join(out.split())
    assert "monolithic" in flat and "(default: 1e-3,5e-4,2.5e-4,1.25e-4)" in flat and "(default: 2)" in flat


# ------------------------------------------------------------------ sweep checks before the work
@pytest.fixture
def no_cluster(monkeypatch):
    """Fail the test if a sweep gets as far as starting its cluster."""
    import torsionchain.sweep as sw

    def boom(*a, **k):
        raise AssertionError("the sweep ran although its input was bad")
    monkeypatch.setattr(sw, "run_sweep", boom)


def test_sweep_without_fmu_and_without_build(capsys, tmp_path, monkeypatch, no_cluster):
    monkeypatch.chdir(tmp_path)
    rc, _, err = run(capsys, "sweep", "--evaluator", "fmu")
    assert rc == 2 and one_error_line(err).startswith(
        "error: --fmu = None: not given, and 'build/GearTrainFixedEnd.fmu' does not exist: run torsionchain build")


@pytest.mark.parametrize("name, content, reason", [
    ("missing.fmu", None, "no such file"),
    ("text.fmu", "not a zip", "not an FMU"),
])
def test_sweep_bad_fmu_path_is_one_line(capsys, tmp_path, no_cluster, name, content, reason):
    pytest.importorskip("fmpy")
    path = tmp_path / name
    if content is not None:
        path.write_text(content)
    rc, _, err = run(capsys, "sweep", "--evaluator", "fmu", "--fmu", str(path))
    # a long path is cut in the middle (files.short_repr), its file name kept
    assert rc == 2 and f"--fmu = {short_repr(str(path))}: {reason}" in one_error_line(err) and name in err


def test_sweep_finds_build_and_refuses_the_wrong_fmu(capsys, tmp_path, monkeypatch, fmu_dir):
    """After ``torsionchain build`` (here: the session's FMUs copied to ./build) the FMU is found
    without --fmu; a motor FMU given as --fmu is refused by its model name, before any cluster."""
    import torsionchain.sweep as sw

    (tmp_path / "build").mkdir()
    shutil.copy(fmu_dir / "GearTrainFixedEnd.fmu", tmp_path / "build")
    monkeypatch.chdir(tmp_path)
    seen = {}

    def fake(grid, **kw):
        seen.update(kw)
        return list(sw.COLUMNS) + ["residual_rad"], np.zeros((1, 5)), {"points": 1, "wall_time_s": 1.0,
                                                                         "points_per_s": 1.0}
    monkeypatch.setattr(sw, "run_sweep", fake)
    rc, _, err = run(capsys, "sweep", "--evaluator", "fmu", "--tp", "0.1", "--c-scale", "1", "--J-scale", "1",
                     "--psi", "0.4", "--out", "t.csv")
    assert rc == 0, err
    assert Path(seen["fmu_path"]) == Path("build") / "GearTrainFixedEnd.fmu"
    monkeypatch.setattr(sw, "run_sweep", lambda *a, **k: pytest.fail("ran"))
    rc, _, err = run(capsys, "sweep", "--evaluator", "fmu", "--fmu", str(fmu_dir / "DCServoMotor.fmu"))
    assert rc == 2 and "is the FMU of 'DCServoMotor'; the sweep needs GearTrainFixedEnd.fmu" in one_error_line(err)


def test_check_fmu_names_missing_variables(tmp_path, fmu_dir):
    """An FMU of the right name without the variables a point needs (an old build) is refused."""
    import zipfile

    from torsionchain.params import ParameterError
    from torsionchain.sweep import check_fmu

    src = fmu_dir / "GearTrainFixedEnd.fmu"
    bad = tmp_path / "GearTrainFixedEnd.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'name="theta2"', b'name="angle2"')
            zout.writestr(item, data)
    assert check_fmu(src) == src
    with pytest.raises(ParameterError, match=r"^fmu = .*lacks the variables theta2"):
        check_fmu(bad)


@pytest.mark.parametrize("out, reason", [
    ("x.xlsx", "unknown table format '.xlsx'; use .csv or .parquet"),
    ("noext", "unknown table format '(no suffix)'"),
])
def test_sweep_table_suffix_refused_before_the_run(capsys, tmp_path, no_cluster, out, reason):
    rc, _, err = run(capsys, "sweep", "--out", str(tmp_path / out))
    assert rc == 2 and reason in one_error_line(err) and "--out = " in err


def test_sweep_parquet_without_pyarrow_refused_before_the_run(capsys, tmp_path, monkeypatch, no_cluster):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pyarrow" else real(name, *a))
    rc, _, err = run(capsys, "sweep", "--out", str(tmp_path / "x.parquet"))
    assert rc == 2 and "writing Parquet needs pyarrow" in one_error_line(err)


def test_sweep_shows_progress_on_stderr(capsys, tmp_path):
    rc, out, err = run(capsys, "sweep", "--c-scale", "1", "--J-scale", "1", "--tp", "0.1:1:5", "--psi", "0.4",
                       "--workers", "1", "--out", str(tmp_path / "s.csv"), "--json")
    assert rc == 0, err
    assert "sweep: 5 points, closed-form evaluator, starting 1 local worker(s)" in err and "1/1 tasks" in err
    assert json.loads(out)["points"] == 5                  # stdout holds only the JSON


# ------------------------------------------------------------------ output paths
def test_plot_into_a_directory_names_flag_and_path(capsys, tmp_path):
    for cmd in ("modal", "errors", "paper"):
        rc, _, err = run(capsys, cmd, "--plot", str(tmp_path))
        assert rc == 2 and one_error_line(err) == f"error: --plot = '{tmp_path}': is a directory; give a file name\n"
        assert ".tmp" not in err and ".png" not in err


def test_build_out_file_names_flag_and_path(capsys, tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    rc, _, err = run(capsys, "build", "--out", str(f))
    assert rc == 2 and one_error_line(err) == f"error: --out = '{f}': is a file; give a folder\n"
    rc, _, err = run(capsys, "build", "--out", str(f / "sub"))
    assert rc == 2 and "lies under the file" in err and "Errno" not in err


# ------------------------------------------------------------------ bench --check
def _bench_doc(speedup=150.0, mem_ratio=1.5):
    return {"machine": {"python": "3", "platform": "p", "processor": "x", "cpus": 2}, "versions": {"numpy": "2"},
            "peers": {"samples": 10, "core_batch": {"wall_time_s": 0.1, "max_rel_error": 1e-9},
                      "speedup_vs_fastest_peer": speedup, "speedup_target": 100.0,
                      "ratio_to_floor": 3.0, "floor_target": 5.0},
            "memory": {"ratio": mem_ratio, "target_ratio": 2.0},
            "sweep": {"error": "no dask"},
            "fmu_step": {"steps": 10, "fmpy": {"per_step_s": 2e-6, "floor_per_step_s": 1.5e-6, "ratio": 1.33,
                                               "target_ratio": 1.5},
                         "libcosim": {"error": "not installed"}}}


def test_bench_targets_are_derived_from_the_document():
    from torsionchain.cli.bench import targets

    rows = {name: (value, target, met) for name, value, target, met in targets(_bench_doc())}
    assert rows["speed-up vs the fastest peer"] == (150.0, 100.0, True)
    assert rows["memory over output array"] == (1.5, 2.0, True)
    assert rows["FMU step via fmpy over floor"] == (1.33, 1.5, True)
    assert rows["closed-form points/s (one worker)"][2] is None        # not measured: not a miss
    assert rows["FMU step via libcosim over floor"][2] is None
    rows = {r[0]: r[3] for r in targets(_bench_doc(speedup=None, mem_ratio=2.5))}
    assert rows["speed-up vs the fastest peer"] is None and rows["memory over output array"] is False


@pytest.mark.parametrize("doc, check, code", [
    (_bench_doc(), True, 0), (_bench_doc(mem_ratio=2.5), True, 1), (_bench_doc(mem_ratio=2.5), False, 0),
])
def test_bench_check_exit_code(capsys, monkeypatch, doc, check, code):
    import torsionchain.bench as bench

    monkeypatch.setattr(bench, "run", lambda quick, log: doc)
    rc, out, err = run(capsys, "bench", "--quick", *(["--check"] if check else []))
    assert rc == code
    assert "machine: Python 3 on p" in out and "{" not in out            # readable lines, not dicts
    if check:
        assert "memory over output array" in out
    if code:
        assert "1 target(s) missed: memory over output array" in err


# ------------------------------------------------------------------ validate's report folder
def test_validate_writes_to_the_default_report_dir_not_the_package(capsys, monkeypatch, tmp_path):
    import torsionchain.validation as V

    seen = {}

    class Res:
        passed, checks = True, []

    def fake(quick=False, out_dir=None, progress=True, fmu_dir=None):
        seen.update(quick=quick, out_dir=out_dir, progress=progress)
        return Res(), [Path(out_dir or V.default_report_dir()) / "summary.md"]
    monkeypatch.setattr(V, "run_campaign", fake)
    monkeypatch.setattr(V, "result_dict", lambda res, paths: {"passed": res.passed, "report": str(paths[0])})
    rc, out, _ = run(capsys, "validate", "--quick")
    assert rc == 0 and seen == {"quick": True, "out_dir": None, "progress": True}
    assert out.strip() == f"report: {V.default_report_dir() / 'summary.md'}"
    rc, out, _ = run(capsys, "validate", "--out", str(tmp_path), "--json")
    assert rc == 0 and seen["out_dir"] == str(tmp_path) and json.loads(out)["report"] == str(tmp_path / "summary.md")


# ------------------------------------------------------------------ errors says what it used
def test_errors_prints_damping_load_and_defaults(capsys, tmp_path):
    s = tmp_path / "s.toml"
    s.write_text("[load]\nM30 = 3.0\n[damping]\nmodel = 'proportional'\nlambda = 2e-5\n")
    rc, out, err = run(capsys, "errors", "--scenario", str(s))
    assert rc == 0, err
    assert f"scenario {s}: load M30 = 3 N m, M31 = 50 N m, nu = 350 rad/s" in out
    assert "damping, steady state: proportional, lambda = 2e-05 s" in out
    assert "damping, transient:    proportional, lambda = 1.504e-05 s, from n1 = 1 1/s" in out
    assert "defaults used: load.M31 = 50, load.nu = 350, motion.eps0 = 10" in out
    d = json.loads(run(capsys, "errors", "--scenario", str(s), "--json")[1])
    sc = d["scenario"]
    assert sc["steady_state_damping"] == {"model": "proportional", "lambda_s": 2e-5}
    k1 = d["transient"]
    assert sc["transient_damping"]["n1_1_s"] == 1.0 and sc["load"] == {"M30_N_m": 3.0, "M31_N_m": 50.0,
                                                                         "nu_rad_s": 350.0}
    assert sc["defaults"]["n1"] == 1.0 and "load.M30" not in sc["defaults"] and k1["tT_s"] == 6.0


def test_errors_without_scenario_says_everything_is_the_default(capsys):
    d = json.loads(run(capsys, "errors", "--json")[1])
    assert d["scenario"]["steady_state_damping"] == {"model": "positional", "lambda_s": 0.4 / (2 * np.pi * 350.0),
                                                     "psi": 0.4, "nu_rad_s": 350.0}
    assert set(d["scenario"]["defaults"]) >= {"damping.model", "load.M30", "motion.tp", "n1"}


def test_parameter_file_defaults_are_printed_on_stderr(capsys, tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("[chain]\nJ = [0.6, 2.9e-3, 1.5e-2, 2.7]\nc = [8e5, 1.44e6, 1.2e6]\n")
    rc, out, err = run(capsys, "modal", "--params", str(p), "--json")
    assert rc == 0 and err == f"--params {p}: defaults used: chain.b = 0.0\n" and json.loads(out)
    rc, _, err = run(capsys, "modal", "--params", str(DATA / "paper_chain.toml"), "--json")
    assert rc == 0 and err == ""                 # every key given: nothing to report


# ------------------------------------------------------------------ progress of long commands
def test_cosim_study_progress_per_engine_and_step(capsys, monkeypatch, tmp_path):
    import torsionchain.cosim as cosim

    class Study:
        def table(self):
            return "table"

    def fake_study(system, steps, engines, fmu_dir, workers=2, progress=None, native=False):
        for e in engines:
            for h in steps:
                progress(e, h)
        return Study()
    monkeypatch.setattr(cosim, "convergence_study", fake_study)
    monkeypatch.setattr(cosim, "plot_convergence", lambda study, path: None)
    rc, out, err = run(capsys, "cosim-study", str(DATA / "cosim_dc.toml"), "--steps", "1e-3,5e-4",
                       "--engines", "fmpy-jacobi,fmpy-gauss-seidel", "--plot", str(tmp_path / "c.png"))
    assert rc == 0, err
    assert "cosim-study: 2 engine(s) x 2 step(s) = 4 runs, 2 at a time" in err
    assert "[1/4] fmpy-jacobi at step 0.001 s done" in err and "[4/4] fmpy-gauss-seidel at step 0.0005 s done" in err
    assert out.startswith("table")


def test_design_verify_progress_per_candidate_and_backend(capsys, monkeypatch):
    import torsionchain.motion as M

    calls = []

    def fake_verify(chain, profile, body=1, backends=("fmu", "exudyn")):
        calls.append(backends)
        return {"closed_form": {"residual_rad": 1e-6}, backends[0]: {"available": False, "reason": "test"}}
    monkeypatch.setattr(M, "verify_with_backends", fake_verify)
    rc, out, err = run(capsys, "design", "--verify")
    assert rc == 0, err
    assert calls == [("fmu",), ("exudyn",)] * 2
    lines = [ln for ln in err.splitlines() if ln.startswith("design --verify:")]
    assert len(lines) == 8 and lines[0].endswith("on fmu ...") and "unavailable (test)" in lines[1]
    assert "unavailable: test" in out
