"""The face's functions document themselves: numpydoc sections, and examples that run.

* every function of ``tc.__all__`` has the numpydoc sections ``Parameters`` (where it takes any),
  ``Returns`` and ``Examples``, and its examples (and those of :data:`CLASSES_WITH_EXAMPLES`) pass
  under :mod:`doctest` (their printed values are the paper's, or closed forms said beside them:
  springs in series, ``w = eps0 tp``);
* the result types' old names (``StaticError``, ``HarmonicError``, ``TransientError``) still
  resolve, to the renamed classes, with a :class:`DeprecationWarning`, and only on request.
"""
from __future__ import annotations

import doctest
import inspect
import warnings

import pytest

import torsionchain as tc
from torsionchain import response

#: face functions whose home modules (nonlinear/, fmu/) have no examples yet
NO_EXAMPLES_YET = {"simulate", "nonlinear_errors", "build_fmus"}

FUNCTIONS = sorted(n for n in tc.__all__ if n != "__version__" and inspect.isfunction(getattr(tc, n)))
#: face classes whose docstrings carry examples
CLASSES_WITH_EXAMPLES = ("Chain", "GearTrain")


def _marked(names):
    return [pytest.param(n, marks=pytest.mark.xfail(strict=True, reason="no numpydoc examples yet"))
            if n in NO_EXAMPLES_YET else n for n in names]


def _sections(doc: str) -> set:
    lines = [ln.strip() for ln in doc.splitlines()]
    return {a for a, b in zip(lines, lines[1:]) if a and b and set(b) == {"-"} and len(b) >= len(a)}


@pytest.mark.parametrize("name", _marked(FUNCTIONS))
def test_face_function_has_numpydoc_sections(name):
    fn = getattr(tc, name)
    found = _sections(inspect.getdoc(fn) or "")
    need = {"Returns", "Examples"} | ({"Parameters"} if inspect.signature(fn).parameters else set())
    assert need <= found, f"{name}: missing {sorted(need - found)}"


@pytest.mark.parametrize("name", _marked(FUNCTIONS) + list(CLASSES_WITH_EXAMPLES))
def test_face_examples_run(name):
    obj = getattr(tc, name)
    tests = doctest.DocTestFinder(recurse=False).find(obj, name, globs={})
    runner = doctest.DocTestRunner(optionflags=doctest.NORMALIZE_WHITESPACE)
    for t in tests:
        runner.run(t)
    result = runner.summarize(verbose=False)
    assert result.attempted > 0, f"{name} has no examples"
    assert result.failed == 0, f"{name}: {result.failed} of {result.attempted} examples failed"


@pytest.mark.parametrize("old, new", sorted(response._DEPRECATED_NAMES.items()))
def test_old_result_names_warn_and_are_the_new_classes(old, new):
    with pytest.warns(DeprecationWarning, match=f"{old} is renamed {new}"):
        cls = getattr(response, old)
    assert cls is getattr(tc, new) is getattr(response, new)
    assert old not in response.__all__ and new in response.__all__
    assert not new.endswith("Error") and old.endswith("Error")


def test_results_are_the_new_classes_and_star_import_is_quiet():
    res = tc.static_error(tc.preset_chain("paper").fixed_end(), [0.0, 0.0, -10.0])
    with pytest.warns(DeprecationWarning):
        assert isinstance(res, response.StaticError)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        namespace: dict = {}
        exec("from torsionchain.response import *", namespace)  # noqa: S102 - the star import itself
    assert "StaticErrorResult" in namespace and "StaticError" not in namespace
    with pytest.raises(AttributeError, match="no attribute 'NoSuchResult'"):
        response.NoSuchResult  # noqa: B018
