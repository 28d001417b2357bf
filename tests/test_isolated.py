"""torsionchain.hosts.isolated.run_isolated: the fresh-process runner.

The targets are a small module written into ``tmp_path`` (put on the child's PYTHONPATH);
every expected value is written out here by hand.  The signal tests start a parent process
(a short script that calls ``run_isolated`` on a target that sleeps and leaves a grandchild
in its process group), send it SIGTERM or SIGHUP, and check -- bounded in time -- that the
parent ends by that signal and that no process of the child's group is left.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from torsionchain.hosts.isolated import PACKAGE_PARENT, IsolatedError, run_isolated
from torsionchain.timeresp import TimeResponse

TARGETS = '''
import os, subprocess, sys, time
import numpy as np
from torsionchain.timeresp import TimeResponse

def response(spec, workdir):
    k = spec["k"]
    return TimeResponse(np.array([0.0, 0.5, 1.0]), np.array([[1.0, 2.0], [3.0, 4.0], [5.0, k]]), ["a", "b"],
                        title="hand", info={"k": k, "workdir": workdir})

def as_dict(spec, workdir):
    return {"twice": [2 * x for x in spec["x"]], "name": spec["name"], "files": sorted(os.listdir(workdir))}

def fails(spec, workdir):
    raise ValueError("no good: " + spec["why"])

def sleeps(spec, workdir):
    # a grandchild in the child's process group, then our pid and its pid for the test
    grand = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    with open(spec["pidfile"] + ".tmp", "w") as f:
        f.write(f"{os.getpid()} {grand.pid}")
    os.replace(spec["pidfile"] + ".tmp", spec["pidfile"])
    time.sleep(120)
    return {}
'''


@pytest.fixture()
def targets(tmp_path):
    d = tmp_path / "targets"
    d.mkdir()
    (d / "iso_targets.py").write_text(TARGETS)
    return {"PYTHONPATH": os.pathsep.join([PACKAGE_PARENT, str(d)])}


def test_time_response_round_trip(targets):
    r = run_isolated("iso_targets:response", {"k": 6.25}, env=targets, timeout=120)
    assert isinstance(r, TimeResponse) and r.output_labels == ("a", "b") and r.title == "hand"
    assert np.array_equal(r.time, [0.0, 0.5, 1.0])
    assert np.array_equal(r["a"], [1.0, 3.0, 5.0]) and np.array_equal(r["b"], [2.0, 4.0, 6.25])
    assert r.info["k"] == 6.25 and r.info["wall_s"] > 0 and "Traceback" not in r.info["stderr"]
    assert not Path(r.info["workdir"]).exists()          # the run's folder is removed


def test_dict_round_trip_and_files(targets):
    r = run_isolated("iso_targets:as_dict", {"x": [1, 2.5], "name": "é%#"}, env=targets, timeout=120,
                     files={"blob.bin": b"\x00\x01"})
    assert r["twice"] == [2, 5.0] and r["name"] == "é%#"
    assert r["files"] == ["blob.bin", "spec.json"]
    assert set(r) == {"twice", "name", "files", "wall_s", "stdout", "stderr"}


def test_a_raising_child_gives_its_traceback(targets):
    with pytest.raises(IsolatedError) as e:
        run_isolated("iso_targets:fails", {"why": "by design"}, env=targets, timeout=120)
    assert e.value.returncode == 1
    assert "Traceback" in e.value.stderr and "ValueError: no good: by design" in e.value.stderr
    assert "in fails" in e.value.stderr


def test_a_timeout_kills_the_child(targets, tmp_path):
    pidfile = tmp_path / "pids"
    t0 = time.monotonic()
    with pytest.raises(IsolatedError, match="timed out after 3 s") as e:
        run_isolated("iso_targets:sleeps", {"pidfile": str(pidfile)}, env=targets, timeout=3)
    assert e.value.returncode is None and time.monotonic() - t0 < 30
    child, grand = map(int, pidfile.read_text().split())
    assert _wait_gone(child) == []                       # the whole group, the grandchild too
    assert not _alive(grand)


# ============================================================================ signals
PARENT = '''
import sys
from torsionchain.hosts.isolated import run_isolated
run_isolated("iso_targets:sleeps", {"pidfile": sys.argv[1]}, timeout=300)
print("returned", flush=True)
'''


def _group(pgid: int) -> list:
    """Live (non-zombie) processes whose process group is ``pgid``, from /proc."""
    found = []
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            stat = (p / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()        # after "pid (comm) "
        if int(fields[2]) == pgid and fields[0] != "Z":
            found.append(int(p.name))
    return found


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2:].split()[0] != "Z"


def _wait_gone(pgid: int, limit: float = 15.0) -> list:
    end = time.monotonic() + limit
    while _group(pgid) and time.monotonic() < end:
        time.sleep(0.05)
    return _group(pgid)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_a_signal_to_the_parent_ends_the_child_group(targets, tmp_path, sig):
    pidfile = tmp_path / "pids"
    script = tmp_path / "parent.py"
    script.write_text(textwrap.dedent(PARENT))
    env = dict(os.environ, **targets)
    parent = subprocess.Popen([sys.executable, str(script), str(pidfile)], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 60
        while not pidfile.exists() and time.monotonic() < end and parent.poll() is None:
            time.sleep(0.05)
        assert pidfile.exists(), parent.communicate(timeout=10)
        child, grand = map(int, pidfile.read_text().split())
        assert _group(child) and _alive(grand)              # the child's own group is running
        assert os.getpgid(child) != os.getpgid(parent.pid)  # its own session: our signal does not reach it
        parent.send_signal(sig)
        out, err = parent.communicate(timeout=20)
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
    assert parent.returncode == -sig, (parent.returncode, out, err)   # ended by the signal (shell: 128+sig)
    assert "returned" not in out
    assert _wait_gone(child) == [] and not _alive(grand)
    assert "Traceback" not in err, err


def test_handlers_are_restored_after_a_run(targets):
    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP)}
    run_isolated("iso_targets:as_dict", {"x": [], "name": ""}, env=targets, timeout=120)
    assert {s: signal.getsignal(s) for s in before} == before
