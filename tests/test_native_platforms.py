"""The native FMUs on other platforms: Windows x86-64 (mingw-w64, run under wine) and aarch64
(cross gcc, run under qemu-aarch64), and the archives' entry modes.

Windows semantics are tested, not assumed: the project's C host (``hosts/c/fmi2_host.c``) is
cross-compiled for Windows and run under wine, where it loads ``binaries/win64/<id>.dll`` with
LoadLibrary, as a Windows tool does (LLP64: 32-bit ``long``; the msvcrt C library).  References: the
linux64 binary of the same FMU run by the Linux host, and the closed-form results bundled under
``extra/``.  A serialized state crosses the platforms in both directions.  The tests skip with one
line where mingw-w64, wine, the aarch64 compiler or qemu are missing (CONTRIBUTING.md says how to
install them).  wine's start is slow: the default tests share one wine session (a wineserver kept
alive, :func:`torsionchain.hosts.cross.keep_wineserver`) and one set of runs (``wine_runs``); the
exhaustive checks are ``slow``.
"""
from __future__ import annotations

import io
import os
import shutil
import stat
import subprocess
import zipfile
from pathlib import Path
from xml.etree.ElementTree import fromstring

import numpy as np
import pytest

native = pytest.importorskip("torsionchain.native")
pytest.importorskip("fmpy")
if native.find_compiler() is None:
    pytest.skip("no C compiler", allow_module_level=True)

from torsionchain.hosts import compile_c_host, run_c_host  # noqa: E402
from torsionchain.hosts.cross import AARCH64, LINUX64, WIN64, compiler, keep_wineserver, missing  # noqa: E402

MODELS = ("GearTrainTorque", "GearTrainFixedEnd", "DCServoMotor", "InductionMotor")
REF = "extra/org.fmi-standard.fmi-ls-ref"
#: win64 and aarch64 against linux64, relative to each output's peak: the issue's target.  The
#: binaries differ only where the C libraries do (exp, log, expm1 of mingw-w64 and glibc may differ
#: in the last bit, and at most a few calls set up the step); the steps are the same IEEE
#: operations in the same order (x86-64 SSE2 has no fused multiply-add; aarch64 is built with
#: -ffp-contract=off).  8000 steps of a stable recursion amplify a setup ulp by < 1e4 eps ~ 2e-12
#: at worst; measured: 0 (three FMUs), 1.4e-16 (InductionMotor's expm1).
PLATFORM_RTOL = 1e-12
#: against the bundled closed form (as tests/test_native.py for linux64): native vs closed form 4.5e-12
LONG_RUN_RTOL = 2e-11


def _skip_unless(platform, run=True):
    why = missing(platform, run=run)
    if why:
        pytest.skip(why)


def _reference(fmu: Path) -> tuple:
    """``(input table, reference rows, stop time)`` of the FMU's bundled reference experiment."""
    with zipfile.ZipFile(fmu) as z:
        inp = np.genfromtxt(io.BytesIO(z.read(f"{REF}/{fmu.stem}_in.csv")), delimiter=",", names=True)
        out = np.genfromtxt(io.BytesIO(z.read(f"{REF}/{fmu.stem}_out.csv")), delimiter=",", names=True)
        stop = float(fromstring(z.read("modelDescription.xml")).find("DefaultExperiment").get("stopTime"))
    return {n: inp[n] for n in inp.dtype.names}, out, stop


def _rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), 1e-300))


def _worst(res, ref, names) -> float:
    return max(_rel(res[n], ref[n]) for n in names)


def _run(fmu, host, platform, **kw):
    table, ref, stop = _reference(fmu)
    outs = list(ref.dtype.names[1:])
    return run_c_host(fmu, outputs=outs, stop_time=stop, step_size=1e-3, input_table=table, host=host,
                      platform=platform, logging=False, **kw)


# ------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def fmus(native_fmu_dir) -> Path:
    return native_fmu_dir


@pytest.fixture(scope="module")
def linux_host(tmp_path_factory) -> Path:
    return compile_c_host(tmp_path_factory.mktemp("host_linux64"))


@pytest.fixture(scope="module")
def win_host(tmp_path_factory) -> Path:
    _skip_unless(WIN64)
    host = compile_c_host(tmp_path_factory.mktemp("host_win64"), platform=WIN64)
    keep_wineserver(120)                        # one wine session for the module's runs
    return host


@pytest.fixture(scope="module")
def wine_runs(fmus, linux_host, win_host, tmp_path_factory) -> dict:
    """Every FMU's reference experiment on linux64 and on win64 (under wine), and its serialized
    state at the middle step carried across: ``{model: {...}}``."""
    work = tmp_path_factory.mktemp("wine_runs")
    runs = {}
    for model in MODELS:
        fmu = fmus / f"{model}.fmu"
        d = work / model
        d.mkdir()
        r = dict(linux=_run(fmu, linux_host, LINUX64), win=_run(fmu, win_host, WIN64))
        k = (len(r["linux"].time) - 1) // 2
        # each platform serializes its state at step k; the other deserializes it, serializes it
        # again at once (resume --dump-state) and continues to the end
        for src, host, plat in (("linux", linux_host, LINUX64), ("win", win_host, WIN64)):
            _run(fmu, host, plat, mode="serialize", split=k, extra_args=["--dump-state", str(d / f"{src}.state")])
        for dst, src, host, plat in (("win", "linux", win_host, WIN64), ("linux", "win", linux_host, LINUX64)):
            r[f"{dst}_from_{src}"] = _run(fmu, host, plat, mode="resume", split=k, extra_args=[
                "--load-state", str(d / f"{src}.state"), "--dump-state", str(d / f"{dst}_from_{src}.state")])
        r["k"] = k
        r["states"] = {p.stem: p.read_bytes() for p in d.glob("*.state")}
        runs[model] = r
    return runs


# ------------------------------------------------------------------ what the FMUs carry
def test_every_native_fmu_carries_linux64_and_win64(fmus):
    _skip_unless(WIN64, run=False)
    for model in MODELS:
        fmu = fmus / f"{model}.fmu"
        with zipfile.ZipFile(fmu) as z:
            names = set(z.namelist())
            dll = z.read(f"binaries/win64/{model}.dll")
        assert f"binaries/linux64/{model}.so" in names
        # a PE32+ image for x86-64: "MZ", the PE signature at e_lfanew, machine 0x8664 (AMD64)
        pe = int.from_bytes(dll[0x3C:0x40], "little")
        assert dll[:2] == b"MZ" and dll[pe:pe + 4] == b"PE\0\0"
        assert int.from_bytes(dll[pe + 4:pe + 6], "little") == 0x8664
        assert native.build.platform_note(fmu) == f"{model}.fmu: binaries for linux64, win64"


def test_win64_dlls_need_only_windows_system_libraries(fmus, tmp_path):
    """The DLLs import KERNEL32.dll and msvcrt.dll only (every Windows has them; no libgcc or
    winpthread DLL to ship) and export the FMI 2.0 functions (objdump's PE listing)."""
    _skip_unless(WIN64, run=False)
    objdump = shutil.which("x86_64-w64-mingw32-objdump")
    if objdump is None:
        pytest.skip("no x86_64-w64-mingw32-objdump (apt-get install binutils-mingw-w64-x86-64)")
    for model in MODELS:
        with zipfile.ZipFile(fmus / f"{model}.fmu") as z:
            (tmp_path / f"{model}.dll").write_bytes(z.read(f"binaries/win64/{model}.dll"))
        text = subprocess.run([objdump, "-p", str(tmp_path / f"{model}.dll")], capture_output=True, text=True,
                              check=True).stdout
        imports = {ln.split(":", 1)[1].strip() for ln in text.splitlines() if "DLL Name:" in ln}
        assert imports == {"KERNEL32.dll", "msvcrt.dll"}, (model, imports)
        for fn in ("fmi2Instantiate", "fmi2DoStep", "fmi2SerializeFMUstate", "fmi2GetDerivatives"):
            assert f"] {fn}\n" in text, (model, fn)


def _modes(data: bytes) -> dict:
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        return {i.filename: (i.create_system, i.external_attr >> 16) for i in z.infolist()}


def _check_modes(modes: dict, what: str):
    for name, (system, mode) in modes.items():
        assert system == 3 and stat.S_ISREG(mode), (what, name, system, oct(mode))
        want = 0o755 if name.startswith("binaries/") else 0o644
        assert stat.S_IMODE(mode) == want, (what, name, oct(mode))


def test_archive_entries_are_regular_files_with_modes(fmus, tmp_path):
    """Native FMUs: 0755 for the binaries, 0644 for the rest; the SSP archive and the FMUs in it
    likewise; unzip applies them."""
    from torsionchain.cosim import CoupledSystem, paper_gear
    from torsionchain.cosim.ssp import ssp_bytes

    for model in MODELS:
        _check_modes(_modes((fmus / f"{model}.fmu").read_bytes()), model)
    chosen = {"motor": fmus / "DCServoMotor.fmu", "gear": fmus / "GearTrainTorque.fmu"}
    ssp = ssp_bytes(CoupledSystem("DCServoMotor", {}, paper_gear(), stop_time=0.01, step=1e-3),
                    fmus={k: (p, p.read_bytes()) for k, p in chosen.items()})
    modes = _modes(ssp)
    assert set(modes) == {"SystemStructure.ssd", "resources/DCServoMotor.fmu", "resources/GearTrainTorque.fmu"}
    _check_modes(modes, "ssp")
    with zipfile.ZipFile(io.BytesIO(ssp)) as z:
        _check_modes(_modes(z.read("resources/GearTrainTorque.fmu")), "GearTrainTorque.fmu in the ssp")
    if shutil.which("unzip"):                    # Info-ZIP applies the modes, less the umask
        umask = os.umask(0)
        os.umask(umask)
        subprocess.run(["unzip", "-q", str(fmus / "GearTrainTorque.fmu"), "-d", str(tmp_path)], check=True)
        lib = tmp_path / "binaries" / "linux64" / "GearTrainTorque.so"
        assert stat.S_IMODE(lib.stat().st_mode) == 0o755 & ~umask
        assert stat.S_IMODE((tmp_path / "modelDescription.xml").stat().st_mode) == 0o644 & ~umask


# ------------------------------------------------------------------ Windows, under wine
@pytest.mark.parametrize("model", MODELS)
def test_win64_reproduces_linux64_and_the_reference(wine_runs, fmus, model):
    r = wine_runs[model]
    _, ref, _ = _reference(fmus / f"{model}.fmu")
    names = list(ref.dtype.names[1:])
    np.testing.assert_array_equal(r["win"].time, r["linux"].time)
    assert len(r["win"].time) == len(ref["time"])
    assert _worst(r["win"], r["linux"], names) <= PLATFORM_RTOL
    assert _worst(r["win"], {n: ref[n] for n in names}, names) <= LONG_RUN_RTOL
    assert _worst(r["linux"], {n: ref[n] for n in names}, names) <= LONG_RUN_RTOL


@pytest.mark.parametrize("model", MODELS)
def test_a_serialized_state_crosses_platforms(wine_runs, model):
    """linux64's state at step k, deserialized by win64, serialized again: the same bytes (and the
    same the other way); its outputs at k are linux64's bit for bit (the state's bits are all they
    depend on, computed in the same IEEE operations); the continuation agrees with the platform the
    state came from as the whole runs do."""
    r, s = wine_runs[model], wine_runs[model]["states"]
    k = r["k"]
    assert len(s["linux"]) == len(s["win"]) and s["linux"][:52] == s["win"][:52]   # header and counts
    assert s["win_from_linux"] == s["linux"]
    assert s["linux_from_win"] == s["win"]
    for dst, src in (("win", "linux"), ("linux", "win")):
        cont = r[f"{dst}_from_{src}"]
        names = list(cont.output_labels)
        np.testing.assert_array_equal(cont.time, r[src].time[k:])
        for n in names:
            assert cont[n][0] == r[src][n][k] or (np.isnan(cont[n][0]) and np.isnan(r[src][n][k])), n
        assert max(_rel(cont[n], r[src][n][k:]) for n in names) <= PLATFORM_RTOL


def test_bad_parameter_message_is_the_same_on_windows(fmus, linux_host, win_host):
    """A refused parameter gives the same fmi2Error message from both binaries (the log's numbers
    are formatted by C99 printf and strtod on both: mingw-w64's, not msvcrt's)."""
    fmu = fmus / "GearTrainFixedEnd.fmu"
    md = fromstring(zipfile.ZipFile(fmu).read("modelDescription.xml"))
    vr = {sv.get("name"): sv.get("valueReference") for sv in md.find("ModelVariables")}
    args = ["--bad-set", f"{vr['c12']}=1e+30", "--bad-set", f"{vr['J0']}=-1.5"]
    got = {}
    for plat, host in ((LINUX64, linux_host), (WIN64, win_host)):
        res = run_c_host(fmu, outputs=["theta1"], stop_time=0.01, step_size=1e-3, host=host, platform=plat,
                         mode="badparam", extra_args=args)
        got[plat.name] = {k: v["detail"] for k, v in res.info["checks"].items()}
        assert all(v["passed"] for v in res.info["checks"].values()), res.info["text"]
    assert got["win64"] == got["linux64"]
    assert any("c12 = 1e+30: outside the accurate range" in d for d in got["win64"].values())


@pytest.mark.parametrize("platform", [LINUX64, WIN64], ids=lambda p: p.name)
def test_instance_registry_is_thread_safe(fmus, tmp_path, platform):
    """4 threads run 5000 instance lifecycles each at once on the same binary, three times
    (tests/c_host/registry_threads.c): every call OK.  With the registry's lock a no-op (as it was
    on Windows) the same program under wine failed 2 of 6 such runs (a crash in the registry's
    list, three refused calls of instances lost from it)."""
    _skip_unless(platform)
    from torsionchain.hosts.cross import prepare, run_env, run_prefix

    model = "GearTrainFixedEnd"
    with zipfile.ZipFile(fmus / f"{model}.fmu") as z:
        lib = tmp_path / f"{model}{platform.lib_ext}"
        lib.write_bytes(z.read(native.build.binary_member(platform, model)))
        guid = fromstring(z.read("modelDescription.xml")).get("guid")
    exe = tmp_path / f"registry_threads{platform.exe_ext}"
    libs = ["-ldl", "-lpthread"] if platform is LINUX64 else []
    subprocess.run([compiler(platform), "-O2", "-Wall", "-Wextra", "-Werror", "-o", str(exe),
                    str(Path(__file__).parent / "c_host" / "registry_threads.c"), *libs], check=True)
    prepare(platform)
    for _ in range(3):
        r = subprocess.run([*run_prefix(platform), str(exe), str(lib), guid, "4", "5000"], capture_output=True,
                           text=True, timeout=300, env={**os.environ, **run_env(platform)})
        assert r.returncode == 0 and "cycles=20000 failures=0" in r.stdout, r.stdout + r.stderr[-2000:]


# ------------------------------------------------------------------ exhaustive (slow)
@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_win64_host_check_modes_under_wine(fmus, win_host, model):
    """Every check mode of the C host (state, serialize, reset, bad steps, NaN inputs, corrupted
    states, calling sequences, two interleaved instances, instance cycles) passes under wine."""
    fmu = fmus / f"{model}.fmu"
    md = fromstring(zipfile.ZipFile(fmu).read("modelDescription.xml"))
    drive = next(sv for sv in md.find("ModelVariables") if sv.get("causality") == "input")
    name, vr, value = drive.get("name"), drive.get("valueReference"), 10.0
    for mode in ("state", "serialize", "reset", "badstep", "nanstep", "badstate", "lifecycle", "interleave",
                 "cycles"):
        extra = {"nanstep": ["--fault-in", f"{vr}=nan"], "cycles": ["--cycles", "300"],
                 "interleave": ["--in2", f"{vr}={2 * value!r}"]}.get(mode, [])
        # the lifecycle mode sets the inputs after fmi2Terminate, which FMI 2.0 does not allow
        inputs = {} if mode in ("lifecycle", "cycles") else {name: value}
        res = run_c_host(fmu, inputs=inputs, stop_time=0.2, step_size=1e-3, host=win_host, platform=WIN64,
                         mode=mode, extra_args=extra, timeout=300)
        checks = res.info["checks"]
        assert checks and all(v["passed"] for v in checks.values()), f"{mode}: {res.info['text']}"


@pytest.mark.slow
def test_a_train_fmu_carries_win64_and_runs_under_wine(tmp_path, linux_host, win_host):
    """A user's train (the native train builder) gets its win64 DLL too, and it reproduces linux64
    on its reference experiment."""
    paths = native.build_native_train(Path(__file__).parent / "data" / "two_mesh_train.toml", "TwoMesh",
                                      tmp_path / "out")
    for fmu in paths:
        assert native.build.platform_note(fmu) == f"{fmu.name}: binaries for linux64, win64"
        a, b = _run(fmu, linux_host, LINUX64), _run(fmu, win_host, WIN64)
        assert _worst(b, a, list(a.output_labels)) <= PLATFORM_RTOL


# ------------------------------------------------------------------ aarch64, under qemu
def _aarch64_run(fmu: Path, work: Path, host: Path) -> tuple:
    """The FMU's sources/ compiled for aarch64 (-ffp-contract=off), its reference experiment run
    by the aarch64 C host under qemu-aarch64 (``--binary``: FMI 2.0 names no folder for it)."""
    d = work / fmu.stem
    with zipfile.ZipFile(fmu) as z:
        z.extractall(d)
    lib = native.compile_binary(d / "sources", fmu.stem, d / "aarch64" / f"{fmu.stem}.so", platform=AARCH64)
    return _run(fmu, host, AARCH64, extra_args=["--binary", str(lib)])


@pytest.fixture(scope="module")
def aarch64_host(tmp_path_factory) -> Path:
    _skip_unless(AARCH64)
    return compile_c_host(tmp_path_factory.mktemp("host_aarch64"), platform=AARCH64)


def _check_aarch64(fmus, linux_host, aarch64_host, tmp_path, model):
    fmu = fmus / f"{model}.fmu"
    a = _aarch64_run(fmu, tmp_path, aarch64_host)
    x = _run(fmu, linux_host, LINUX64)
    np.testing.assert_array_equal(a.time, x.time)
    assert _worst(a, x, list(x.output_labels)) <= PLATFORM_RTOL


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_aarch64_build_under_qemu_matches_x86_64(fmus, linux_host, aarch64_host, tmp_path, model):
    """Slow: a cross-compile (some 3 s of CPU) and a qemu run (about 1 s) per model."""
    _check_aarch64(fmus, linux_host, aarch64_host, tmp_path, model)


def test_platform_note_says_what_is_skipped_and_why(monkeypatch, tmp_path):
    """Without mingw-w64 an FMU gets linux64 only, and its note names the missing compiler and the
    packages to install."""
    import torsionchain.hosts.cross as cross
    from torsionchain.hosts.fmu_files import archive_bytes

    which = shutil.which
    monkeypatch.delenv("TC_CC_WIN64", raising=False)
    monkeypatch.setattr(cross.shutil, "which", lambda name: None if "mingw" in str(name) else which(name))
    assert compiler(WIN64) is None
    assert native.build.fmu_platforms() == (LINUX64,)
    (tmp_path / "M.fmu").write_bytes(archive_bytes({"modelDescription.xml": b"<x/>", "binaries/linux64/M.so": b""}))
    assert native.build.platform_note(tmp_path / "M.fmu") == (
        "M.fmu: binaries for linux64; win64 skipped (win64: no x86_64-w64-mingw32-gcc "
        "(apt-get install gcc-mingw-w64-x86-64 wine64))")
