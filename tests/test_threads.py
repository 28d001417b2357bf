"""BLAS thread use of the batch path: one thread inside, the caller's setting outside, the same
numbers either way (to reordered sums), and nothing of it in the FMU runtime."""
import ast
from pathlib import Path

import numpy as np
import pytest

threadpoolctl = pytest.importorskip("threadpoolctl")

import torsionchain.response as response  # noqa: E402
from torsionchain import threads  # noqa: E402
from torsionchain.presets import preset_chain  # noqa: E402
from torsionchain.profiles import trapezoid  # noqa: E402
from torsionchain.stepper import discretize, propagate  # noqa: E402

PKG = Path(response.__file__).parent


def _blas_threads():
    """Thread counts of the loaded BLAS pools, as threadpoolctl reports them (independent of
    :mod:`torsionchain.threads`)."""
    return [p["num_threads"] for p in threadpoolctl.threadpool_info() if p["user_api"] == "blas"]


def _case(n=60001):
    fx = preset_chain("paper").fixed_end()
    t = np.arange(n) * 1e-5
    return fx, t, trapezoid(10.0, 0.2).eps(t)


@pytest.mark.parametrize("kernel", ["lanes", "numpy"])
def test_batch_runs_with_one_blas_thread_and_restores_the_pool(monkeypatch, kernel):
    """numpy's block products (the path without numba) run with one BLAS thread; the compiled
    lanes call no BLAS at all, so they set no limit.  Either way the caller's pool is restored."""
    fx, t, eps = _case(5001)
    seen, limits = [], []
    real_limit = response.single_blas_thread

    def counting_limit():
        limits.append(1)
        return real_limit()

    monkeypatch.setattr(response, "single_blas_thread", counting_limit)
    if kernel == "lanes":
        pytest.importorskip("numba")
        run = response.kernels.lanes_response

        def spy(*args, **kw):
            seen.append(_blas_threads())
            return run(*args, **kw)

        monkeypatch.setattr(response.kernels, "lanes_response", spy)
    else:
        monkeypatch.setattr(response.kernels, "AVAILABLE", False)

        def spy(*args, **kw):
            seen.append(_blas_threads())
            return propagate(*args, **kw)

        monkeypatch.setattr(response, "propagate", spy)
    with threadpoolctl.threadpool_limits(2, "blas"):     # a pool with threads, as by default on 2+ cores
        before = _blas_threads()
        response.batch_response(fx, t, eps, hold="zoh")
        after = _blas_threads()
    assert seen and after == before
    if kernel == "lanes":
        assert not limits                                # no BLAS in the compiled path
    else:
        assert limits and all(n == 1 for n in seen[0]), seen


def test_the_compiled_kernel_starts_no_threads():
    """A busy machine must not slow the batch path, so it needs a kernel without threads of its own: no
    ``parallel=True`` in :mod:`torsionchain.kernels`, and no thread more after a run."""
    import threading  # noqa: PLC0415

    src = (PKG / "kernels.py").read_text()
    assert "parallel=True" not in src and "prange" not in src
    fx, t, eps = _case(50001)
    response.batch_response(fx, t, eps, hold="zoh")
    before = threading.active_count()
    response.batch_response(fx, t, eps, hold="foh")
    assert threading.active_count() == before


#: Two BLAS thread counts split a block product's sums differently, so the results may differ in
#: the last bits (measured 2.8e-16 of the peak on an AMD EPYC).  Reordering a sum of k terms moves it
#: by at most ~2 k eps of its magnitude; k <= 256 (the block length) and the recursion is stable
#: (|eig Phi| <= 1), so 256 * 2 * 2.2e-16 ~ 1.1e-13 bounds the gap on any IEEE machine.
THREAD_SPLIT_RTOL = 1.2e-13
#: The batch path against eq 26 (the closed form, independent of BLAS): the bound of
#: test_kernels.test_kernel_matches_eq26_on_the_bench_case.
EQ26_RTOL = 1e-10


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def test_results_the_same_with_and_without_the_limit():
    """The thread limit changes no result beyond reordered sums, and both agree with eq 26."""
    fx, t, eps = _case()
    ref = response.transient_error(fx, trapezoid(10.0, 0.2), t).theta
    A, Bu = fx.state_space()
    d = discretize(A, Bu[:, :1], 1e-5, "zoh")
    u = eps[:, None]
    C = np.eye(6)[:3]
    with threadpoolctl.threadpool_limits(2, "blas"):
        free = propagate(d, u, C, u_offset=1e-250)
    with threadpoolctl.threadpool_limits(1, "blas"):
        one = propagate(d, u, C, u_offset=1e-250)
    assert _rel(free, one) <= THREAD_SPLIT_RTOL
    assert _rel(free, ref) <= EQ26_RTOL and _rel(one, ref) <= EQ26_RTOL
    with threadpoolctl.threadpool_limits(2, "blas"):
        y2 = response.batch_response(fx, t, eps, hold="zoh")
    with threadpoolctl.threadpool_limits(1, "blas"):
        y1 = response.batch_response(fx, t, eps, hold="zoh")
    assert _rel(y1, y2) <= THREAD_SPLIT_RTOL
    assert _rel(y1, ref) <= EQ26_RTOL and _rel(y2, ref) <= EQ26_RTOL


def test_single_blas_thread_nests_and_restores():
    with threadpoolctl.threadpool_limits(2, "blas"):
        outer = _blas_threads()
        with threads.single_blas_thread():
            assert set(_blas_threads()) == {1}
            with threads.single_blas_thread():
                assert set(_blas_threads()) == {1}
            assert set(_blas_threads()) == {1}
        assert _blas_threads() == outer


def test_sees_a_blas_loaded_after_first_use():
    """scipy brings its own OpenBLAS: pools loaded after the first use are limited too."""
    with threads.single_blas_thread():
        pass
    import scipy.linalg  # noqa: F401, PLC0415

    with threadpoolctl.threadpool_limits(2, "blas"), threads.single_blas_thread():
        assert set(_blas_threads()) == {1}
        assert threads.blas_threads() == _blas_threads()


def test_no_op_without_threadpoolctl(monkeypatch):
    monkeypatch.setattr(threads, "_Controller", None)
    monkeypatch.setattr(threads, "_controller", None)
    with threads.single_blas_thread():
        pass
    assert threads.blas_threads() == []
    fx, t, eps = _case(3001)
    ref = propagate(discretize(*[m[:, :1] if i else m for i, m in enumerate(fx.state_space())], 1e-5, "zoh"),
                    eps[:, None], np.eye(6)[:3], u_offset=None)
    # relative to the peak: the compiled kernel fuses multiply-adds, so values crossing zero
    # differ by rounding (~1e-19 rad) that an element-wise rtol would count
    np.testing.assert_allclose(response.batch_response(fx, t, eps, hold="zoh"), ref, rtol=0,
                               atol=1e-12 * np.abs(ref).max())


def _imports(path: Path) -> set:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            names.add("." * node.level + (node.module or ""))
    return names


@pytest.mark.parametrize("module", ["stepper.py", "linalg.py"])
def test_fmu_runtime_modules_do_not_import_threadpoolctl(module):
    """The FMUs bundle these with numpy only (``fmu/build.py``): the limit lives in the callers."""
    names = _imports(PKG / module)
    assert not any("threadpoolctl" in n or n.endswith("threads") for n in names), names
    build = (PKG / "fmu" / "build.py").read_text()
    assert f'"{module}"' in build and '"threads.py"' not in build
