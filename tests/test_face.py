"""The package's face (``import torsionchain as tc``) and its one exception base.

* ``import torsionchain`` stays light: in a fresh interpreter it loads no submodule and none of
  scipy, numba, matplotlib, pythonfmu;
* every name of ``tc.__all__`` is the object of its home module (identity), and the home module is
  where the object is defined;
* the README's one-liner prints the fixed-end natural frequencies, checked against an eigen-solve
  written here from the paper's reduced chain (and against the paper's printed values);
* every exception class the package defines (found by importing every module) derives from
  :class:`torsionchain.errors.TorsionchainError`, and :mod:`torsionchain.errors` names them all.
"""
from __future__ import annotations

import importlib
import inspect
import json
import re
import subprocess
import sys

import numpy as np
import pytest

import torsionchain as tc
from torsionchain import errors

#: modules a bare ``import torsionchain`` must not load
HEAVY = ("scipy", "numba", "matplotlib", "pythonfmu", "fmpy", "torsionchain.fmu", "torsionchain.native")

#: the paper's reduced four-mass chain (section 3): inertias [kg m^2], shaft stiffnesses [N m/rad]
PAPER_J = (0.6, 2.9e-3, 1.5e-2, 2.7)
PAPER_C = (8e5, 1.44e6, 1.2e6)
#: the natural frequencies the paper prints for the fixed-end system [1/s] (whole numbers, truncated)
PAPER_K = (364, 10243, 29048)


def _python(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_import_is_light():
    loaded = json.loads(_python("import json, sys, torsionchain; print(json.dumps(sorted(sys.modules)))"))
    heavy = [m for m in loaded if any(m == h or m.startswith(h + ".") for h in HEAVY)]
    assert not heavy, f"import torsionchain loads {heavy}"
    own = [m for m in loaded if m.startswith("torsionchain.")]
    assert not own, f"import torsionchain loads its submodules {own}"


@pytest.mark.parametrize("name", [n for n in tc.__all__ if n != "__version__"])
def test_face_name_is_its_home_object(name):
    module, attr = tc._FACE[name]
    home = importlib.import_module(module)
    obj = getattr(tc, name)
    assert obj is getattr(home, attr)
    if inspect.isclass(obj) or inspect.isfunction(obj):
        assert obj.__module__ == module, f"{name} is defined in {obj.__module__}, not in {module}"


def test_face_lists_and_refuses():
    assert set(tc.__all__) <= set(dir(tc))
    assert len(set(tc.__all__)) == len(tc.__all__)
    assert re.fullmatch(r"\d+\.\d+\.\d+", tc.__version__)
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        tc.no_such_name  # noqa: B018
    assert tc.build_fmus is importlib.import_module("torsionchain.fmu.build").build_all_with_motors


def test_readme_one_liner_gives_the_papers_frequencies():
    out = _python("import torsionchain as tc; print(tc.modal_analysis(tc.preset_chain('paper').fixed_end()).k)")
    k = np.array([float(v) for v in re.findall(r"[-+0-9.eE]+", out)])
    # the fixed-end system (eq 13): body 1 follows the prescribed motion, bodies 2..4 on shafts c1..c3
    J = np.array(PAPER_J[1:])
    c1, c2, c3 = PAPER_C
    K = np.array([[c1 + c2, -c2, 0.0], [-c2, c2 + c3, -c3], [0.0, -c3, c3]])
    Minv_half = np.diag(1.0 / np.sqrt(J))
    expected = np.sqrt(np.linalg.eigvalsh(Minv_half @ K @ Minv_half))
    # numpy prints 8 decimals (5e-9); the eigenvalues' rounding is eps k3^2 / (2 k1) ~ 3e-10 rad/s
    np.testing.assert_allclose(k, expected, rtol=0, atol=1e-6)
    # the paper prints the frequencies cut to whole 1/s
    assert tuple(int(v) for v in k) == PAPER_K


_WALK = r"""
import importlib, inspect, json, pkgutil
import torsionchain
names = [m.name for m in pkgutil.walk_packages(torsionchain.__path__, "torsionchain.")
         if not m.name.endswith("__main__")]
try:
    import torsionchain.validation as v
    names += [m.name for m in pkgutil.walk_packages(v.__path__, "torsionchain.validation.")
              if not m.name.endswith("__main__")]
except ImportError:
    pass
found = {}
for name in names:
    mod = importlib.import_module(name)
    for attr, obj in vars(mod).items():
        if inspect.isclass(obj) and issubclass(obj, BaseException) and obj.__module__ == name:
            found[name + "." + attr] = {
                "exception": issubclass(obj, Exception),
                "tc": issubclass(obj, importlib.import_module("torsionchain.errors").TorsionchainError),
                "bases": [b.__name__ for b in obj.__mro__]}
errors = importlib.import_module("torsionchain.errors")
same = {n: getattr(errors, n) is getattr(importlib.import_module(m), n) for n, m in errors.HOMES.items()}
print(json.dumps({"modules": len(names), "found": found, "same": same}))
"""


@pytest.fixture(scope="module")
def exception_classes():
    """Every exception class defined in a module of the package: imported module by module in a
    fresh interpreter (the walk imports pythonfmu and every module, which this process need not)."""
    return json.loads(_python(_WALK))


def test_every_exception_derives_from_torsionchain_error(exception_classes):
    found = exception_classes["found"]
    assert exception_classes["modules"] > 50 and "torsionchain.params.ParameterError" in found
    # a BaseException that is not an Exception is a control-flow signal (like KeyboardInterrupt) that
    # ``except Exception`` must let through; TorsionchainError is an Exception, so it cannot be its base
    outside = sorted(n for n, c in found.items() if c["exception"] and not c["tc"])
    assert not outside, f"exception classes without the TorsionchainError base: {outside}"


def test_errors_module_names_every_exception(exception_classes):
    found = {n.rsplit(".", 1)[1]: n.rsplit(".", 1)[0] for n, c in exception_classes["found"].items()
             if c["tc"] and n != "torsionchain.errors.TorsionchainError"}
    assert found == errors.HOMES
    assert exception_classes["same"] == {n: True for n in errors.HOMES}
    assert set(errors.__all__) == {"TorsionchainError", *errors.HOMES}


def test_old_bases_kept():
    """Code that catches the built-in bases keeps working."""
    from torsionchain.params import ParameterError

    assert issubclass(ParameterError, ValueError) and issubclass(ParameterError, tc.TorsionchainError)
    with pytest.raises(tc.TorsionchainError, match="J1 = -1.0: must be > 0"):
        importlib.import_module("torsionchain.params").check_positive("J1", -1.0)
