"""Hostile command-line input and files: deep nesting, unbounded sweeps, a killed CLI, huge numbers.

* The TOML nesting scan (:func:`torsionchain.files.toml_depth`) is linear and stops at the bound:
  a 240 kB file of 40 000 nested inline tables is refused in a child process that has 20 s
  (a hang, not a slow run, is what the timeout catches); on generated valid files the scan
  agrees exactly with the depth of the dicts and lists ``tomllib`` returns, counted here by a
  recursive walk.
* Sweeps, Monte Carlo studies and populations whose size cannot fit are refused up front with the
  number named, in a child process limited to 2 GB of address space (it cannot eat the machine).
* A CLI killed by SIGKILL takes its co-simulation child (and the child's group) with it.
* A 5000-digit integer and a ``--c-scale`` whose scaled stiffnesses leave ``params.RANGES``
  are refused naming the field; a finite 1.7e308 input to the FMUs (both builds) is discarded.
"""
from __future__ import annotations

import json
import os
import re
import resource
import signal
import subprocess
import sys
import textwrap
import time
import tomllib
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from test_isolated import TARGETS as ISOLATED_TARGETS
from torsionchain.files import MAX_TOML_DEPTH, short_repr, toml_depth

#: the address space of a CLI child that must refuse a huge request before allocating it
CHILD_AS_BYTES = 2 * 1024**3


def _limit_memory():                 # preexec_fn of the CLI children
    resource.setrlimit(resource.RLIMIT_AS, (CHILD_AS_BYTES, CHILD_AS_BYTES))


_MANY = """
import contextlib, io, json, sys, warnings
from torsionchain.cli import main
out = []
for argv in json.loads(sys.argv[1]):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            rc = main(argv)
        except SystemExit as e:
            rc = e.code
    out.append([rc, err.getvalue() + "".join(f"Warning: {w.message}\\n" for w in caught)])
print(json.dumps(out))
"""


def _cli(cases, cwd, timeout=60.0) -> list:
    """``torsionchain ARGV`` for each argv of ``cases``, in one child process with 2 GB of address
    space, bounded in time; ``[(exit code, stderr and any warnings)]``."""
    proc = subprocess.run([sys.executable, "-c", _MANY, json.dumps(cases)], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd, preexec_fn=_limit_memory)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.splitlines()[-1])


def _one_error_line(result) -> str:
    rc, err = result
    assert rc == 2, (rc, err[-3000:])
    assert err.startswith("error: ") and err.count("\n") == 1, err[-3000:]
    assert "Traceback" not in err and "Warning" not in err
    return err.strip()


# ============================================================================ TOML nesting
def test_forty_thousand_nested_inline_tables_are_refused_at_once(tmp_path):
    """The 240 kB file (the old scan summed the open tables' key counts at every character:
    measured 2.5 s at 10 000 levels, 10.4 s at 20 000, quadratic) is refused naming the file
    and the bound; 20 s only catches a hang."""
    n = 40_000
    text = "x = " + "{a = " * n + "1" + "}" * n + "\n"
    assert len(text) < 1_000_000                          # under the size bound: the depth bound must act
    p = tmp_path / "deep.toml"
    p.write_text(text)
    err = _one_error_line(_cli([["modal", "--params", str(p)]], tmp_path, timeout=20)[0])
    assert err.startswith(f"error: file = {short_repr(str(p))}: nested more than {MAX_TOML_DEPTH} deep")
    assert f"at most {MAX_TOML_DEPTH}" in err
    # the scan stops just past the bound, and the full count is the construction's: the document
    # table plus one table per level
    assert toml_depth(text, limit=MAX_TOML_DEPTH) == MAX_TOML_DEPTH + 1
    assert toml_depth(text) == n + 1


def _walk_depth(v) -> int:
    """Nesting of the parsed document: every dict and list is a level, a scalar none."""
    if isinstance(v, dict):
        return 1 + max((_walk_depth(x) for x in v.values()), default=0)
    if isinstance(v, list):
        return 1 + max((_walk_depth(x) for x in v), default=0)
    return 0


_KEYS = st.sampled_from(["a", "b", "k1", "x-y", "_", "a.b", "[x]", "#c", "q'q", 'd"q', "sp ace", "é", "=", "{"])
_SCALARS = st.one_of(st.integers(-10**6, 10**6), st.booleans(),
                     st.floats(allow_nan=False, allow_infinity=False),
                     st.text(alphabet=" a.[]{}#\"'\\,=é\n\t", max_size=6))
_VALUES = st.recursive(_SCALARS, lambda ch: st.one_of(st.lists(ch, max_size=3),
                                                      st.dictionaries(_KEYS, ch, max_size=3)), max_leaves=12)

_ESC = {'"': '\\"', "\\": "\\\\", "\n": "\\n", "\t": "\\t"}


def _basic(s: str, draw) -> str:
    out = []
    for ch in s:
        if ch in _ESC:
            out.append(_ESC[ch])
        elif ch.isalpha() and draw(st.booleans()):
            out.append(f"\\u{ord(ch):04x}")         # the same character, escaped
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _key(k: str, draw) -> str:
    bare = all(c.isascii() and (c.isalnum() or c in "_-") for c in k)
    style = draw(st.sampled_from(["bare", "literal", "basic"] if bare else ["literal", "basic"]))
    if style == "bare":
        return k
    if style == "literal" and "'" not in k and "\n" not in k:
        return f"'{k}'"
    return _basic(k, draw)


def _string(s: str, draw) -> str:
    style = draw(st.sampled_from(["basic", "literal", "multi"]))
    if style == "literal" and "'" not in s and "\n" not in s and "\t" not in s:
        return f"'{s}'"
    if style == "multi":          # every quote and backslash escaped, the newlines written out
        body = "".join(_ESC[c] if c in '"\\' else c for c in s)
        return '"""' + ("\\n" + body[1:] if body.startswith("\n") else body) + '"""'
    return _basic(s, draw)


def _inline(v, draw) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return _string(v, draw)
    if isinstance(v, list):
        sep = draw(st.sampled_from([", ", ",\n  ", ",  # ] [[a.b]] {\n  "]))   # multi-line arrays, comments
        return "[" + sep.join(_inline(x, draw) for x in v) + "]"
    return "{" + ", ".join(_entries([], v, draw)) + "}"


def _entries(prefix: list, d: dict, draw) -> list:
    """``key = value`` texts of ``d``; a non-empty sub-dict may become dotted keys."""
    out = []
    for k, v in d.items():
        path = prefix + [_key(k, draw)]
        if isinstance(v, dict) and v and draw(st.booleans()):
            out += _entries(path, v, draw)
        else:
            sp = draw(st.sampled_from([".", " . "]))
            out.append(f"{sp.join(path)} = {_inline(v, draw)}")
    return out


def _table(path: list, d: dict, draw, lines: list) -> None:
    """``d`` as the body of the table at ``path``: its entries, then sub-tables as [headers] and
    lists of tables as [[arrays of tables]] (each element's own sub-tables after it)."""
    subs = []
    for k, v in d.items():
        if isinstance(v, dict) and draw(st.booleans()):
            subs.append(("table", k, v))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v) and draw(st.booleans()):
            subs.append(("array", k, v))
        else:
            lines += _entries([], {k: v}, draw)
            if draw(st.booleans()):
                lines.append("# [[not.a.header]] {{ a.b.c")
    for kind, k, v in subs:
        sub = path + [_key(k, draw)]
        head = draw(st.sampled_from([".", " . "])).join(sub)
        for elem in (v if kind == "array" else [v]):
            lines.append(f"[[ {head} ]]" if kind == "array" else f"[{head}]")
            _table(sub, elem, draw, lines)


@st.composite
def toml_documents(draw):
    doc = draw(st.dictionaries(_KEYS, _VALUES, max_size=4))
    lines: list = []
    _table([], doc, draw, lines)
    return doc, "\n".join(lines) + "\n"


@given(toml_documents())
def test_depth_scan_agrees_with_the_parsed_depth(case):
    """On generated valid files (headers, arrays of tables with sub-tables, dotted and quoted keys
    with escapes, inline tables, multi-line arrays, comments and strings full of brackets) the
    linear scan gives exactly the depth of what tomllib returns; with a limit it stops above it."""
    doc, text = case
    parsed = tomllib.loads(text)
    assert parsed == doc                                  # the generator wrote what it meant
    depth = _walk_depth(parsed)
    assert toml_depth(text) == depth
    assert toml_depth(text, limit=depth) == depth
    assert toml_depth(text, limit=depth - 1) > depth - 1


# ============================================================================ sizes that cannot fit
SIZES = [
    (["sweep", "--c-scale", "1", "--J-scale", "1", "--tp", "0.1:1:1000000000", "--psi", "0.4"], "tp",
     "1000000000 values"),
    (["sweep", "--c-scale", "0.5:2:1000", "--J-scale", "0.5:2:1000", "--tp", "0.1:1:1000", "--psi", "0.4"],
     "grid", str(1000 * 1000 * 1000)),
    (["sweep", "--monte-carlo", "1000000000", "--vary", "c12=10%"], "--monte-carlo", "1000000000"),
    (["validate", "--population", "1000000000"], "--population", "1000000000"),
]


def test_a_size_that_cannot_fit_is_refused_up_front(tmp_path):
    """Before: the 1e9-value tp range reached 7.85 GB in 60 s; here the child has 2 GB, so an
    attempt ends in MemoryError (exit 1), not in the one line naming the number.  The sweep
    given ``--c-scale 1e308`` (before: a numpy overflow warning and 'Eigenvalues did not
    converge', no field) goes in the same child."""
    out = str(tmp_path / "out.csv")
    cases = [[*a, "--out", out] if a[0] == "sweep" else a for a, _, _ in SIZES]
    results = _cli(cases + [["sweep", "--c-scale", "1e308", "--out", out]], tmp_path)
    for (args, field, number), res in zip(SIZES, results):
        err = _one_error_line(res)
        assert err.startswith(f"error: {field} = ") and number in err and "at most" in err, (args, err)
    err = _one_error_line(results[-1])
    assert err.startswith("error: c_scale = 1e+308: outside [") and "params.RANGES" in err
    assert "Eigenvalues" not in err
    assert not (tmp_path / "out.csv").exists()


def test_fmu_sweep_steps_are_bounded(tmp_path):
    """The FMU evaluator: 10 x 10 x 200 x 3 points of round(2 tp / dt) steps each (tp 0.1..6 s at
    dt = 1 ms), counted here point by point, is over the 1e8 steps ``cosim`` allows too; the
    closed form takes the same grid."""
    from torsionchain.params import ParameterError
    from torsionchain.sweep import MAX_FMU_STEPS, SweepGrid, check_sweep_size, parse_range

    grid = SweepGrid(parse_range("c", "0.5:2:10"), parse_range("J", "0.5:2:10"), parse_range("tp", "0.1:6:200"),
                     parse_range("psi", "0.2,0.4,0.6"))
    tp = [0.1 + k * (6 - 0.1) / 199 for k in range(200)]
    steps = sum(round(2 * x / 1e-3) for x in tp) * 300     # counted here point by point
    assert steps > MAX_FMU_STEPS
    with pytest.raises(ParameterError, match=re.escape(f"grid = 60000: points take {steps:.3g} FMU steps")):
        check_sweep_size(grid, "fmu", dt=1e-3)
    assert check_sweep_size(grid, "closed-form") == 60000


# ============================================================================ a killed parent
def _proc_stat(pid: int):
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat[stat.rindex(")") + 2:].split()          # state, ppid, pgrp, ...


def _live(pids) -> list:
    return [p for p in pids if (s := _proc_stat(p)) is not None and s[0] != "Z"]


def _children(pid: int) -> list:
    return [int(p.name) for p in Path("/proc").iterdir()
            if p.name.isdigit() and (s := _proc_stat(int(p.name))) is not None and s[1] == str(pid) and s[0] != "Z"]


def _group(pgid: int) -> list:
    return [int(p.name) for p in Path("/proc").iterdir()
            if p.name.isdigit() and (s := _proc_stat(int(p.name))) is not None and s[2] == str(pgid) and s[0] != "Z"]


def _wait_until(cond, limit: float) -> bool:
    end = time.monotonic() + limit
    while not cond():
        if time.monotonic() > end:
            return False
        time.sleep(0.02)
    return True


#: the isolated targets of test_isolated.py (``sleeps``: a child with a grandchild, both pids in a file)
_SLEEPER = ISOLATED_TARGETS
_PARENT = '''
import sys
from torsionchain.hosts.isolated import run_isolated
run_isolated("kill9_targets:sleeps", {"pidfile": sys.argv[1]}, timeout=300)
'''


def _kill_all(pids) -> None:
    for p in _live(pids):
        try:
            os.kill(p, signal.SIGKILL)
        except OSError:
            pass


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc; PR_SET_PDEATHSIG")
def test_sigkill_of_the_parent_ends_the_child_and_its_group(tmp_path):
    """A parent of run_isolated killed by SIGKILL (no handler runs): its child and the child's
    grandchild are gone within 5 s (before: both still ran 10 s later, reparented)."""
    from torsionchain.hosts.isolated import PACKAGE_PARENT

    (tmp_path / "kill9_targets.py").write_text(_SLEEPER)
    (tmp_path / "parent.py").write_text(textwrap.dedent(_PARENT))
    pidfile = tmp_path / "pids"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([PACKAGE_PARENT, str(tmp_path)]))
    parent = subprocess.Popen([sys.executable, str(tmp_path / "parent.py"), str(pidfile)], env=env)
    pids = []
    try:
        assert _wait_until(lambda: pidfile.exists() or parent.poll() is not None, 60) and pidfile.exists()
        child, grand = pids = list(map(int, pidfile.read_text().split()))
        assert _live(pids) == pids and int(_proc_stat(child)[1]) == parent.pid
        parent.kill()
        parent.wait(timeout=10)
        assert _wait_until(lambda: not _live(pids) and not _group(child), 5.0), (_live(pids), _group(child))
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        _kill_all(pids)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG")
def test_a_child_whose_parent_is_already_gone_ends_at_once(tmp_path):
    """The race: the parent dies before the child has set its death signal.  A child told that its
    parent is another process (so getppid differs, as after a reparenting) ends with status 1
    before running its target: no result file."""
    from torsionchain.hosts.isolated import _CHILD_ENTRY, PACKAGE_PARENT

    (tmp_path / "kill9_targets.py").write_text(_SLEEPER)
    (tmp_path / "spec.json").write_text('{"pidfile": "%s"}' % (tmp_path / "pids"))
    r, w = os.pipe()
    not_parent = os.getppid()                  # alive, and not the child's parent
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([PACKAGE_PARENT, str(tmp_path)]),
               TORSIONCHAIN_WATCH_FD=str(r), TORSIONCHAIN_PARENT_PID=str(not_parent))
    try:
        proc = subprocess.run([sys.executable, "-c", _CHILD_ENTRY, "kill9_targets:sleeps", str(tmp_path / "spec.json"),
                               str(tmp_path / "result.npz")], env=env, pass_fds=(r,), timeout=60,
                              capture_output=True, text=True)
    finally:
        os.close(r)
        os.close(w)
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert not (tmp_path / "pids").exists() and not (tmp_path / "result.npz").exists()


LONG_COSIM = '''
[motor]
type = "DCServoMotor"
R = 0.2
L = 2e-3
kt = 4.0
Kp = 10.0
Ki = 200.0
U_max = 200.0
profile = "trapezoid"
eps0 = 50.0
tp = 0.1
tT = 0.2

[gear_train]
preset = "paper-physical"
damping_lambda = 1e-4

[run]
stop_time = 10000.0
step = 1e-3
Mc = -20.0
'''


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc; PR_SET_PDEATHSIG")
def test_kill_9_of_the_cli_ends_its_cosim_child(tmp_path, fmu_dir):
    """``torsionchain cosim`` on a 1e7-step run, killed by SIGKILL once its co-simulation child
    runs: the child and its process group are gone within 5 s (before: the child ran on).
    Slow: 5-30 s on two shared cores, mostly the CLI's start; the default suite has the same
    mechanism in :func:`test_sigkill_of_the_parent_ends_the_child_and_its_group`."""
    (tmp_path / "long.toml").write_text(LONG_COSIM)
    cli = subprocess.Popen([sys.executable, "-c", "import sys; from torsionchain.cli import main; "
                                                  "sys.exit(main(sys.argv[1:]))",
                            "cosim", "long.toml", "--fmu-dir", str(fmu_dir), "--out", "c.csv", "--plot", "c.png"],
                           cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    kids, groups = [], []
    try:
        assert _wait_until(lambda: bool(_children(cli.pid)) or cli.poll() is not None, 120), "no child started"
        assert cli.poll() is None, cli.stderr.read()
        kids = _children(cli.pid)
        time.sleep(0.5)                                   # the child's own start (imports, FMUs loading)
        groups = [p for k in kids for p in _group(k)]
        assert _live(kids) == kids
        cli.kill()
        cli.wait(timeout=10)
        assert _wait_until(lambda: not _live(kids + groups) and not any(_group(k) for k in kids), 5.0), \
            (_live(kids + groups), [_group(k) for k in kids])
    finally:
        if cli.poll() is None:
            cli.kill()
            cli.wait()
        _kill_all(kids + groups + [p for k in kids for p in _group(k)])


# ============================================================================ huge numbers
def test_a_5000_digit_integer_in_a_file_names_its_key(tmp_path, capsys):
    """Before: ``error: Exceeds the limit (4300 digits) for integer string conversion`` (Python's
    words, no field)."""
    from torsionchain.cli import main

    p = tmp_path / "big.toml"
    p.write_text("[chain]\nJ = [1.0, 1.0]\nc = [" + "7" * 5000 + "]\n")
    assert main(["modal", "--params", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: chain.c = '7777") and "…" in err, err[:400]
    assert "5000 digits" in err and "line 3" in err and err.count("\n") == 1 and len(err) < 400


def test_a_5000_digit_integer_on_the_command_line_is_cut_and_named(capsys):
    """Before: the whole 5000-character value in the message, and 'must be an integer' for one."""
    from torsionchain.cli import main

    with pytest.raises(SystemExit) as ei:
        main(["sweep", "--workers", "7" * 5000])
    assert ei.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --workers = '7777") and "an integer of 5000 digits" in err
    assert err.count("\n") == 1 and len(err) < 400


def _scaled(cs: float, js: float) -> dict:
    from torsionchain.presets import PAPER_PHYSICAL

    p = dict(PAPER_PHYSICAL)
    for k in ("c01", "c12", "c23"):
        p[k] *= cs
    for k in ("J1", "J2", "J3"):
        p[k] *= js
    return p


@pytest.mark.parametrize("field", ["c_scale", "J_scale"])
def test_scale_bounds_match_what_a_train_accepts(field):
    """The grid's design check refuses a scale exactly where GearTrain.four_mass (the parameters'
    own range check, the oracle here) refuses the scaled train, on both sides of each edge
    bracketed to 1e-9 relative (the two computations of an edge differ by a few ulps, 1e-16)."""
    import math

    import numpy as np

    from torsionchain.params import GearTrain, ParameterError
    from torsionchain.sweep import SweepGrid

    def grid_ok(x):
        kw = dict(c_scale=np.array([1.0]), J_scale=np.array([1.0]), tp=np.array([0.5]), psi=np.array([0.0]))
        kw[field] = np.array([x])
        try:
            SweepGrid(**kw).check_design()
            return True
        except ParameterError as e:
            assert e.field == field
            return False

    def train_ok(x):
        try:
            GearTrain.four_mass(**(_scaled(x, 1.0) if field == "c_scale" else _scaled(1.0, x)))
            return True
        except ParameterError:
            return False

    xs = np.logspace(-15, 15, 3001)
    ok = [train_ok(x) for x in xs]
    brackets = [(xs[i], xs[i + 1]) for i in range(len(xs) - 1) if ok[i] != ok[i + 1]]
    assert len(brackets) == 2                            # one lower and one upper edge
    for a, b in brackets:
        while b / a > 1 + 1e-9:                          # bisect the edge to 1e-9 relative
            m = math.sqrt(a * b)
            a, b = (m, b) if train_ok(m) == train_ok(a) else (a, m)
        assert train_ok(a) != train_ok(b)
        for x in (a, b):
            assert grid_ok(x) == train_ok(x), x
    assert grid_ok(1e308) is False and grid_ok(1.0) is True


def test_psi_whose_dampings_leave_the_ranges_is_refused():
    """b = psi c / (2 pi k1): at psi = 1e6 the shaft damping b01 exceeds 1e5 (params.RANGES)."""
    import numpy as np

    from torsionchain.params import ParameterError
    from torsionchain.sweep import SweepGrid

    grid = SweepGrid(np.array([1.0]), np.array([1.0]), np.array([0.5]), np.array([0.4, 1e6]))
    with pytest.raises(ParameterError, match=r"psi = 1000000\.0: gives b01 = .*shaft damping") as ei:
        grid.check_design()
    assert ei.value.field == "psi"
    SweepGrid(np.array([1.0]), np.array([1.0]), np.array([0.5]), np.array([0.4])).check_design()


# ============================================================================ a finite 1.8e308 input
#: the issue's "1.8e308" is above DBL_MAX (it parses to inf, which both builds refuse); the largest
#: finite inputs are what a master can send
HUGE = 1.7e308


def _huge_input_case(fmu: str, model: str) -> dict:
    from fmpy import read_model_description       # the XML only: the FMU is loaded in the child

    inputs = {"GearTrainFixedEnd": "eps0", "GearTrainTorque": "M0"}[model]
    outs = [v.name for v in read_model_description(fmu).modelVariables
            if v.causality == "output" and v.type == "Real"]
    return {"fmu": fmu, "name": "huge", "actions": [["init", {}, {}], ["step", 0.0, 1e-3], ["set", {inputs: HUGE}],
                                                   ["step", 1e-3, 1e-3], ["get", outs]]}


@pytest.mark.parametrize("build", ["pythonfmu", "native"])
def test_a_finite_huge_input_is_discarded_or_stays_finite(request, build):
    """A finite input of 1.7e308 (eps0 of the fixed-end FMU, M0 of the torque-driven one): the step
    must return fmi2Discard (2) with a log message, or fmi2OK with finite outputs; fmi2OK with
    infinite outputs is a silent wrong answer (both builds gave it before their steps checked the
    candidate outputs)."""
    import math

    from fmu_helpers import run_job

    folder = Path(request.getfixturevalue("fmu_dir" if build == "pythonfmu" else "native_fmu_dir"))
    models = ["GearTrainFixedEnd", "GearTrainTorque"]
    specs = [_huge_input_case(str(folder / f"{m}.fmu"), m) for m in models]
    res = run_job({"kind": "actions", "cases": specs})
    silent = []
    for model, spec, case in zip(models, specs, res["cases"]):
        (_, s_init, _), (_, s_step0, _), (_, s_set, _), (_, s_step, _), (_, s_get, vals) = case["actions"]
        assert s_init == 0 and s_step0 == 0, (model, case["logs"])
        if s_set == 0 and s_step == 0:
            if not all(math.isfinite(v) for v in vals):
                bad = {n: v for n, v in zip(spec["actions"][-1][1], vals) if not math.isfinite(v)}
                silent.append(f"{model}: fmi2OK, {len(bad)} of {len(vals)} outputs not finite {bad}")
            continue
        assert 2 in (s_set, s_step) and max(s_set, s_step) <= 2, (model, s_set, s_step)   # a Discard
        assert any(st >= 2 for _, st, _, _ in case["logs"]), (model, case["logs"])       # with a message
    assert not silent, f"{build}: a {HUGE:g} input is accepted with non-finite outputs: {'; '.join(silent)}"
