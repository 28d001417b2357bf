"""Files: the one atomic writer (modes, symlinks, device nodes, FIFOs) and the TOML guards
(size, depth, long values, absurd sizes, BOM).

The hostile files are generated in tmp_path; the case that once used 23 GB runs in a child
process under an address-space limit, so a regression fails the test instead of the machine.
"""
from __future__ import annotations

import ast
import os
import stat
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import pytest

import torsionchain
from torsionchain.config import MAX_BODIES, load_chain, read_chain, read_scenario
from torsionchain.files import MAX_TOML_BYTES, MAX_TOML_DEPTH, atomic_path, atomic_write_text, load_toml, toml_depth
from torsionchain.params import ParameterError

PACKAGE = Path(torsionchain.__file__).parent
GOOD_CHAIN = "[chain]\nJ = [0.6, 2.9e-3, 1.5e-2, 2.7]\nc = [8e5, 1.44e6, 1.2e6]\n"


@pytest.fixture
def umask():
    """Set the process umask for one test (restored afterwards)."""
    old = os.umask(0o022)
    os.umask(old)
    yield lambda m: os.umask(m)
    os.umask(old)


def _mode(p) -> int:
    return stat.S_IMODE(os.stat(p).st_mode)


# ------------------------------------------------------------------ modes (readable by others, not 0600)
@pytest.mark.parametrize("mask", [0o022, 0o002, 0o077])
def test_new_file_gets_0666_less_the_umask(tmp_path, umask, mask):
    umask(mask)
    p = atomic_write_text(tmp_path / "a.txt", "x")
    assert _mode(p) == 0o666 & ~mask
    reference = tmp_path / "plain.txt"            # what open() gives, the reference
    reference.write_text("x")
    assert _mode(p) == _mode(reference)


def test_existing_file_keeps_its_mode(tmp_path, umask):
    umask(0o022)
    p = tmp_path / "a.txt"
    p.write_text("old")
    os.chmod(p, 0o640)
    atomic_write_text(p, "new")
    assert p.read_text() == "new" and _mode(p) == 0o640


def test_every_writer_gives_the_usual_mode(tmp_path, umask, capsys):
    """Plots, CSV tables and the CLI's files: 0644 under umask 022 (they were 0600)."""
    import numpy as np

    from torsionchain.cli import main
    from torsionchain.sweep import write_table

    umask(0o022)
    assert main(["modal", "--plot", str(tmp_path / "m.png")]) == 0
    write_table(tmp_path / "t.csv", ["a", "b"], np.ones((2, 2)))
    for name in ("m.png", "t.csv"):
        assert _mode(tmp_path / name) == 0o644, name
    assert not list(tmp_path.glob(".*"))          # no temporary file left


def test_no_other_temp_file_writer_in_my_modules():
    """files.atomic_path is the one atomic writer of the modules that write result files here."""
    for rel in ("plots.py", "paper.py", "sweep.py", *(f"cli/{p.name}" for p in (PACKAGE / "cli").glob("*.py"))):
        tree = ast.parse((PACKAGE / rel).read_text(encoding="utf-8"))
        attrs = [n for n in ast.walk(tree) if isinstance(n, ast.Attribute)]
        names = {n.attr for n in attrs}
        os_calls = {n.attr for n in attrs if isinstance(n.value, ast.Name) and n.value.id == "os"}
        assert not names & {"mkstemp", "NamedTemporaryFile"} and not os_calls & {"replace", "rename"}, rel
        if rel != "plots.py":
            assert "savefig" not in names, f"{rel} saves a figure itself; use plots.save"


# ------------------------------------------------------------------ links, devices, FIFOs (written through, never replaced)
def test_symlink_is_written_through(tmp_path):
    target = tmp_path / "real" / "out.txt"
    target.parent.mkdir()
    target.write_text("old")
    link = tmp_path / "link.txt"
    link.symlink_to(target)
    atomic_write_text(link, "new")
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_text() == "new"
    assert not list(tmp_path.glob(".*")) and not list(target.parent.glob(".*"))


def test_chain_of_links_and_dangling_link(tmp_path):
    target = tmp_path / "t.txt"
    a, b = tmp_path / "a", tmp_path / "b"
    b.symlink_to(target)                          # dangling: the target does not exist yet
    a.symlink_to(b)
    atomic_write_text(a, "made")
    assert a.is_symlink() and b.is_symlink() and target.read_text() == "made"


def test_device_node_is_written_not_replaced(tmp_path):
    dev = tmp_path / "null"
    try:
        os.mknod(dev, stat.S_IFCHR | 0o666, os.makedev(1, 3))   # the same device as /dev/null
    except (PermissionError, OSError):
        pytest.skip("cannot create a device node here")
    atomic_write_text(dev, "gone")
    st = os.stat(dev)
    assert stat.S_ISCHR(st.st_mode) and st.st_rdev == os.makedev(1, 3)


@pytest.mark.skipif(os.geteuid() == 0, reason="as root a regression would replace the real /dev/null; "
                                              "the device-node test above covers it")
def test_dev_null_stays_a_device():
    before = os.stat("/dev/null")
    atomic_write_text("/dev/null", "nothing")
    after = os.stat("/dev/null")
    assert stat.S_ISCHR(after.st_mode) and after.st_ino == before.st_ino


def test_fifo_is_written_directly(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_text()), daemon=True)
    reader.start()
    atomic_write_text(fifo, "through the pipe")
    reader.join(timeout=10)
    assert got == ["through the pipe"] and stat.S_ISFIFO(os.stat(fifo).st_mode)


def test_directory_and_failed_write_name_the_path(tmp_path):
    (tmp_path / "d").mkdir()
    with pytest.raises(ParameterError, match=r"^--plot = '.*d': is a directory"):
        with atomic_path(tmp_path / "d", "--plot"):
            pass
    (tmp_path / "f").write_text("a file")
    with pytest.raises(ParameterError, match=r"^out = '.*f/x.csv': cannot write: Not a directory"):
        atomic_write_text(tmp_path / "f" / "x.csv", "", field="out")
    p = tmp_path / "x.txt"
    with pytest.raises(RuntimeError):
        with atomic_path(p) as tmp:
            Path(tmp).write_text("half")
            raise RuntimeError("interrupted")
    assert not p.exists() and not list(tmp_path.glob(".x.txt.*"))


# ------------------------------------------------------------------ TOML guards (size, depth, long values, BOM)
def test_bom_is_accepted(tmp_path):
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf" + GOOD_CHAIN.encode())
    assert load_chain(p).n_links == 3


def test_file_size_is_bounded_before_reading_it_all(tmp_path):
    p = tmp_path / "big.toml"
    p.write_bytes(b'x = "' + b"a" * (MAX_TOML_BYTES + 10) + b'"\n')
    with pytest.raises(ParameterError, match=f"larger than {MAX_TOML_BYTES} bytes") as ei:
        load_toml(p)
    assert len(str(ei.value)) < 300


def test_deep_arrays_are_refused_without_recursion_error(tmp_path):
    p = tmp_path / "deep.toml"
    p.write_text("x = " + "[" * 1000 + "]" * 1000 + "\n")
    with pytest.raises(ParameterError, match=f"nested more than {MAX_TOML_DEPTH} deep.*at most {MAX_TOML_DEPTH}"):
        load_toml(p)
    p.write_text("x = " + "{a = " * 200 + "1" + "}" * 200 + "\n")
    with pytest.raises(ParameterError, match="deep"):
        load_toml(p)


def test_deep_dotted_key_refused_in_bounded_memory(tmp_path):
    """The 200 kB file with one 100 000-part dotted key (tomllib took 23 GB): refused by a
    child process limited to 1.5 GB of address space, in a few seconds."""
    p = tmp_path / "dotted.toml"
    p.write_text("a" + ".a" * 100_000 + " = 1\n")
    code = textwrap.dedent(f"""
        import resource, sys
        resource.setrlimit(resource.RLIMIT_AS, (1_500_000_000, 1_500_000_000))
        from torsionchain.cli import main
        sys.exit(main(["modal", "--params", {str(p)!r}]))
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert proc.stderr.startswith("error: file = ") and f"nested more than {MAX_TOML_DEPTH} deep" in proc.stderr
    assert proc.stderr.count("\n") == 1


@pytest.mark.parametrize("text", [
    GOOD_CHAIN,
    "[gear_train]\nJ0 = 1\n[damping]\nmodel = 'proportional'\nlambda = 1e-5\n",
    "a.b.c = 1\n[x.y]\nz = {p = [1, [2, 3]], q = 'a.b.c.d'}\n[[t.u]]\nv = \"\"\"[[[[\n{{{\"\"\"\n",
    "# [[[[ a.b.c.d.e\nk = 'a.b[[' # {{{\n",
])
def test_depth_scan_bounds_the_parsed_depth(text):
    """toml_depth never under-counts the nesting of what tomllib parses (depth counted on the
    parsed dict here, independently)."""
    import tomllib

    def depth(v):
        if isinstance(v, dict):
            return 1 + max((depth(x) for x in v.values()), default=0)
        if isinstance(v, list):
            return 1 + max((depth(x) for x in v), default=0)
        return 0

    assert toml_depth(text) >= depth(tomllib.loads(text)) - 1     # the document table is not a level
    assert toml_depth(text) <= 12                                 # and real files stay far below the bound


def test_long_values_are_cut_in_messages(tmp_path, capsys):
    from torsionchain.cli import main

    p = tmp_path / "long.toml"
    p.write_text('[chain]\nJ = [1.0, 1.0]\nc = [1.0]\ncolour = "' + "r" * 500_000 + '"\n')
    assert main(["modal", "--params", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: chain.colour = 'rrrr") and "…" in err
    assert len(err) < 500 and err.count("\n") == 1


@pytest.mark.parametrize("table, field", [
    ("[chain]\nJ = {J}\nc = {c}\n", "chain.J"),
    ("[train]\nJ = {J}\n", "train.J"),
])
def test_absurd_body_counts_are_refused_by_name(tmp_path, capsys, table, field):
    from torsionchain.cli import main

    n = 20_000
    p = tmp_path / "many.toml"
    p.write_text(table.format(J=[1.0] * n, c=[1.0] * (n - 1)))
    assert main(["modal", "--params", str(p)]) == 2
    err = capsys.readouterr().err
    assert err == f"error: {field} = '<{n} values>': at most {MAX_BODIES} (bodies of one chain)\n"


def test_a_chain_at_the_bound_is_accepted(tmp_path):
    p = tmp_path / "ok.toml"
    p.write_text(f"[chain]\nJ = {[1.0] * MAX_BODIES}\nc = {[1.0] * (MAX_BODIES - 1)}\n")
    assert load_chain(p).n_links == MAX_BODIES - 1


# ------------------------------------------------------------------ defaults allowed and reported
def test_defaults_are_reported_for_every_file_kind(tmp_path):
    p = tmp_path / "gt.toml"
    p.write_text("[gear_train]\nJ0 = 0.6\nJ1 = 2.9e-3\nJ2 = 0.135\nJ3 = 24.3\nc01 = 8e5\nc12 = 9e8\nc23 = 1.08e7\n"
                 "rb1 = 0.04\nrb2 = 0.12\nb12 = 3.0\n")
    _, d = read_chain(p)
    assert d == {"gear_train.b01": 0.0, "gear_train.b23": 0.0}
    p.write_text(GOOD_CHAIN + "[damping]\nmodel = 'proportional'\n")
    _, d = read_chain(p)
    assert d == {"damping.lambda": 0.0}             # b = lambda c: the chain's b defaults were not used
    _, d = read_chain(None, "paper")
    assert d == {}
    s = tmp_path / "s.toml"
    s.write_text("[load]\nM30 = 3.0\n[motion]\ntp = 0.5\n")
    sc, d = read_scenario(s)
    assert sc.motion.tT == 1.0 and d["motion.tT"] == 1.0 and d["motion.t_end"] == 8.0
    assert "load.M30" not in d and d["load.M31"] == 50.0 and d["n1"] == 1.0
    assert d["damping.model"] == "positional" and d["damping.psi"] == 0.4
    empty = tmp_path / "empty.toml"
    empty.write_text("")
    assert read_scenario(empty)[0] == read_scenario(None)[0]


def test_a_damping_key_the_model_ignores_is_refused(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text("[damping]\nmodel = 'viscous'\npsi = 0.3\n")
    with pytest.raises(ParameterError, match=r"damping.psi = 0.3: not used by model = 'viscous'"):
        read_scenario(p)


def test_a_long_value_is_cut_in_the_middle_keeping_the_file_name():
    from torsionchain.files import MAX_VALUE_CHARS, short_repr
    path = "/tmp/" + "deep/" * 40 + "missing.toml"
    r = short_repr(path)
    assert len(r) == MAX_VALUE_CHARS + 1 and r.startswith("'/tmp/deep/") and r.endswith("missing.toml'") and "…" in r
    huge = "a" * 10**6 + "END"
    assert short_repr(huge).endswith("END'") and len(short_repr(huge)) == MAX_VALUE_CHARS + 1
    assert short_repr("short") == "'short'"
