"""Source FMUs that link anywhere: the native FMUs' ``sources/`` compiled as importers compile them.

``fmpy compile`` and the compliance checker build ``gcc -shared -fPIC sources/*.c`` (no ``-O``, no
``-lm``) and load the library into a process that has no libm.  So the library must leave no
libm symbol undefined: the symbols exported by libm and not by libc (read from the two libraries
themselves) are each checked against ``nm -D --undefined-only``.  The scalar functions written in
place of libm's (tc_expm.h) are checked against independent computations: the square root
against Python's (correctly rounded by IEEE 754), ``tc_expm1``/``tc_exp`` against mpmath at 200
bits rounded once, ``tc_ceil_log2`` against exact rational arithmetic.  The small test library
of those functions is loaded here with ctypes (it is no FMU: nothing of an FMU's is loaded).
"""
from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
from fractions import Fraction
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

native = pytest.importorskip("torsionchain.native")
pytest.importorskip("fmpy")
if native.find_compiler() is None or shutil.which("nm") is None:
    pytest.skip("no C compiler or no nm (binutils)", allow_module_level=True)

from torsionchain.native.description import NATIVE_MODELS, native_description  # noqa: E402

CC = native.find_compiler()
#: the files still calling libm (none: every C file uses tc_expm.h's replacements)
LIBM_USERS: set = set()
CHAIN = ("GearTrainTorque", "GearTrainFixedEnd")


def _defined(lib: str) -> set:
    path = subprocess.run([*CC.split(), f"-print-file-name={lib}"], capture_output=True, text=True).stdout.strip()
    if not Path(path).is_file():
        pytest.skip(f"{lib} not found by {CC}")
    out = subprocess.run(["nm", "-D", "--defined-only", path], capture_output=True, text=True, check=True).stdout
    return {line.split()[-1].split("@")[0] for line in out.splitlines() if line.strip()}


@pytest.fixture(scope="module")
def libm_only() -> set:
    """The functions of libm that libc does not export (frexp, ldexp are libc's too)."""
    only = _defined("libm.so.6") - _defined("libc.so.6")
    assert {"sqrt", "exp", "expm1", "log", "log2", "fmax"} <= only
    return only


def _undefined(path: Path) -> set:
    out = subprocess.run(["nm", "--undefined-only", str(path)], capture_output=True, text=True, check=True).stdout
    return {line.split()[-1].split("@")[0] for line in out.splitlines() if line.strip()}


def _sources(model: str, folder: Path) -> Path:
    src = folder / "sources"
    src.mkdir()
    for name, data in native_description(model)[1].items():
        (src / name).write_bytes(data)
    return src


@pytest.fixture(scope="module")
def sources(tmp_path_factory) -> dict:
    return {m: _sources(m, tmp_path_factory.mktemp(m)) for m in NATIVE_MODELS}


@pytest.mark.parametrize("opt", ["-O0", pytest.param("-O2", marks=pytest.mark.slow)])   # -O0: importers' default
def test_no_c_file_calls_libm(sources, libm_only, opt, tmp_path):
    files = {p.name: p for src in sources.values() for p in src.glob("*.c")}
    calls = {}
    for name, path in sorted(files.items()):
        obj = tmp_path / (name + ".o")
        subprocess.run([*CC.split(), opt, "-fPIC", "-c", f"-I{path.parent}",
                        f"-DMODEL_IDENTIFIER={path.parent.parent.name}", "-o", str(obj), str(path)], check=True)
        calls[name] = sorted(_undefined(obj) & libm_only)
    assert {n for n, c in calls.items() if c} == LIBM_USERS & set(files), calls


@pytest.mark.parametrize("model", NATIVE_MODELS)
def test_importer_build_leaves_no_libm_symbol(sources, libm_only, model, tmp_path):
    src = sources[model]
    lib = tmp_path / f"{model}.so"
    subprocess.run(f"{CC} -shared -fPIC -I{src} -o {lib} {src}/*.c", shell=True, check=True)
    out = subprocess.run(["nm", "-D", "--undefined-only", str(lib)], capture_output=True, text=True,
                         check=True).stdout
    undefined = {line.split()[-1].split("@")[0] for line in out.splitlines() if line.strip()}
    assert "fmi2DoStep" not in undefined and undefined  # (a library with imports, none of them ours)
    assert not undefined & libm_only, sorted(undefined & libm_only)


# ----------------------------------------------------------------------------- the scalar functions
SHIM = """#include "tc_expm.h"
double shim_sqrt(double x) { return tc_sqrt(x); }
double shim_fmax(double a, double b) { return tc_fmax(a, b); }
double shim_fmin(double a, double b) { return tc_fmin(a, b); }
double shim_floor(double x) { return tc_floor(x); }
double shim_ceil(double x) { return tc_ceil(x); }
"""


@pytest.fixture(scope="module", params=["-O0", "-O2"])
def scalar(request, tmp_path_factory):
    """tc_expm.c and the inline functions of tc_expm.h in a small library (no -lm)."""
    src = native.c_source_dir()
    d = tmp_path_factory.mktemp("scalar")
    (d / "shim.c").write_text(SHIM)
    lib = d / "scalar.so"
    subprocess.run([*CC.split(), request.param, "-shared", "-fPIC", "-Wall", "-Wextra", "-Werror", f"-I{src}",
                    "-o", str(lib), str(d / "shim.c"), str(src / "tc_expm.c")], check=True)
    dll = ctypes.CDLL(str(lib))
    for name in ("tc_expm1", "tc_exp", "shim_sqrt", "shim_floor", "shim_ceil"):
        getattr(dll, name).restype = ctypes.c_double
        getattr(dll, name).argtypes = [ctypes.c_double]
    for name in ("shim_fmax", "shim_fmin"):
        getattr(dll, name).restype = ctypes.c_double
        getattr(dll, name).argtypes = [ctypes.c_double, ctypes.c_double]
    dll.tc_ceil_log2.restype = ctypes.c_int
    dll.tc_ceil_log2.argtypes = [ctypes.c_double]
    return dll


def _rounded(f, x: float) -> float:
    import mpmath  # noqa: PLC0415

    with mpmath.workprec(200):
        return float(f(mpmath.mpf(x)))   # 200 bits, then one rounding to the nearest double


@given(st.floats(-40.0, 40.0) | st.floats(-1e-6, 1e-6) | st.floats(-700.0, 709.0))
def test_expm1_and_exp_correctly_rounded(scalar, x):
    import mpmath  # noqa: PLC0415

    assert scalar.tc_expm1(x) == _rounded(mpmath.expm1, x)
    if x > -708.0:   # (normal results: one rounding)
        assert scalar.tc_exp(x) == _rounded(mpmath.exp, x)


@pytest.mark.parametrize("x", [0.0, -0.0, 1e-310, -1e-310, 5e-324, -38.5, -745.0, 709.78, 710.0, math.inf,
                               -math.inf, math.nan, -0.34657359027997264, 0.34657359027997264,
                               -2e-4 / 0.02, -1.25e-3])
def test_expm1_edges(scalar, x):
    import mpmath  # noqa: PLC0415

    got = scalar.tc_expm1(x)
    want = x if math.isnan(x) or x == 0.0 else (math.inf if x >= 710.0 else -1.0 if x == -math.inf else
                                                _rounded(mpmath.expm1, x))
    assert (math.isnan(got) and math.isnan(want)) or (got == want and math.copysign(1, got) == math.copysign(1, want))


@given(st.floats(0.0, 1e300) | st.floats(0.0, 1e-300))
def test_sqrt_is_the_correctly_rounded_root(scalar, x):
    assert scalar.shim_sqrt(x) == math.sqrt(x)   # both IEEE 754 square roots
    assert math.isnan(scalar.shim_sqrt(-1.0))


@given(st.floats(allow_nan=True), st.floats(allow_nan=True))
def test_fmax_fmin_follow_c99(scalar, a, b):
    if math.isnan(a) and math.isnan(b):
        assert math.isnan(scalar.shim_fmax(a, b)) and math.isnan(scalar.shim_fmin(a, b))
        return
    nums = [v for v in (a, b) if not math.isnan(v)]
    assert scalar.shim_fmax(a, b) == max(nums) and scalar.shim_fmin(a, b) == min(nums)


@given(st.floats(allow_nan=True) | st.floats(-1e6, 1e6) | st.sampled_from([-0.5, 0.5, -1.0, 2.0 ** 52 - 0.5,
                                                                          -(2.0 ** 52) + 0.5, 2.0 ** 53]))
def test_floor_and_ceil_are_exact(scalar, x):
    if math.isnan(x):
        assert math.isnan(scalar.shim_floor(x)) and math.isnan(scalar.shim_ceil(x))
    elif math.isinf(x):
        assert scalar.shim_floor(x) == x and scalar.shim_ceil(x) == x
    else:
        assert scalar.shim_floor(x) == math.floor(x) and scalar.shim_ceil(x) == math.ceil(x)   # Python's exact ints


@given(st.floats(1e-300, 1e300) | st.sampled_from([2.0 ** k for k in range(-60, 60)]) |
       st.sampled_from([math.nextafter(2.0 ** k, math.inf) for k in range(-60, 60)]))
def test_ceil_log2_exact(scalar, q):
    e = 0
    while Fraction(2) ** e < Fraction(q):
        e += 1
    while e > -1100 and Fraction(2) ** (e - 1) >= Fraction(q):
        e -= 1
    assert scalar.tc_ceil_log2(q) == e


def test_expm1_correctly_rounded_on_a_sample(scalar):
    """3000 arguments of the motors' lag factor e^(-h/T) - 1 (h/T in (0, 1]: glibc's expm1 is one
    ulp off for 8 % of them, measured) and of the whole range: every one the rounded value."""
    import mpmath  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    rng = np.random.default_rng(12)
    xs = np.concatenate([-rng.random(2000), rng.uniform(-40.0, 40.0, 1000)])
    wrong = [x for x in map(float, xs) if scalar.tc_expm1(x) != _rounded(mpmath.expm1, x)]
    assert not wrong, wrong[:5]
