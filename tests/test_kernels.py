"""The compiled kernel of the batch path (kernels.py) against independent references.

References: scipy's ``lsim`` (its own augmented-matrix exponential, zero- and first-order hold,
stepped one sample at a time), the closed form of eq 26 (``transient_error``, exact for the
run-up's piecewise-constant acceleration) and the numpy block products the batch path falls back
to without numba.  No timings here: ``torsionchain bench`` measures them.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import lsim

import torsionchain.kernels as kernels
import torsionchain.response as response
from torsionchain.bench.peers import DT, setup_case
from torsionchain.presets import preset_chain
from torsionchain.profiles import trapezoid

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")

PANEL = kernels.LANES * kernels.BLOCK
#: sample counts that reach every part of the kernel: the plain tail alone, whole panels, whole
#: panels with a shorter panel and a tail, and a shorter panel that ends on the last sample
SIZES = [3, 40, 1000, PANEL, 3 * PANEL + 1234, 2 * PANEL + kernels.LANES * 50]


def _case(n, seed=0):
    fx = preset_chain("paper").fixed_end()
    t = np.arange(n) * 1e-5
    rng = np.random.default_rng(seed)
    eps = trapezoid(10.0, 0.4 * t[-1] + 1e-9).eps(t) + 0.5 * np.sin(2 * np.pi * 37.0 * t)
    mn = 3.0 * np.cos(2 * np.pi * 11.0 * t) + 0.1 * rng.standard_normal(n)
    return fx, t, eps, mn


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


EPS = np.finfo(float).eps


def recursion_rtol(fx, n: int, rates: bool = False) -> float:
    """How far two float64 runs of the same recursion ``x_{k+1} = Phi x_k + f_k`` may be apart,
    relative to the peak, on any IEEE machine (BLAS kernels, FMA or not, numba or numpy).

    Each of the ``n`` steps rounds the state by a few eps of the peak (4 eps: the product, the
    sum, the forcing and the hold's second term), and a stable recursion (|eig Phi| <= 1, here
    lightly damped) carries each rounding on undamped at worst, so the gap grows at most as
    ``4 (n + 64) eps`` (64: the discretization's own rounding).  The velocity rows feel the
    fastest mode's share of that error ``w_max / w_1`` times more than the peak rate, which the
    slowest mode sets.  (Measured on AMD EPYC, Haswell and Sandybridge kernels, numba host and
    generic: 0.5-0.7 n eps for the rates, 20x below the bound for the positions.)
    """
    from torsionchain.modal import modal_analysis  # noqa: PLC0415

    k = modal_analysis(fx).k
    return 4.0 * (n + 64) * EPS * (float(k[-1] / k[0]) if rates else 1.0)


def _numpy_path(monkeypatch, *args, **kw):
    """The same call with numba out of the picture (the fallback)."""
    with monkeypatch.context() as m:
        m.setattr(kernels, "AVAILABLE", False)
        assert response.batch_method(args[0]) == "numpy-blocks"
        return response.batch_response(*args, **kw)


@pytest.mark.parametrize("hold", ["zoh", "foh"])
@pytest.mark.parametrize("rates", [False, True])
@pytest.mark.parametrize("with_mn", [False, True])
def test_kernel_matches_lsim(hold, rates, with_mn):
    n = 3 * PANEL + 1234
    fx, t, eps, mn = _case(n)
    assert response.batch_method(fx) == kernels.METHOD
    out = response.batch_response(fx, t, eps, M_N=mn if with_mn else None, rates=rates, hold=hold)
    A, Bu = fx.state_space()
    u = np.column_stack([eps, mn]) if with_mn else eps[:, None]
    B = Bu[:, : u.shape[1]]
    _, _, x = lsim((A, B, np.eye(A.shape[0]), np.zeros((A.shape[0], B.shape[1]))), u, t,
                   interp=(hold == "foh"))
    dof = fx.n_dof
    if rates:
        th, thd = out
        assert _rel(th, x[:, :dof]) <= 1e-10 and _rel(thd, x[:, dof:]) <= 1e-10
    else:
        assert out.shape == (n, dof)
        assert _rel(out, x[:, :dof]) <= 1e-10


def test_kernel_matches_eq26_on_the_bench_case():
    """The bench's run-up (paper chain, n1 = 1/s) at 200 001 samples against the closed form."""
    ch, prof, _ = setup_case()
    fx = ch.fixed_end()
    t = np.arange(200_001) * DT
    th = response.batch_response(fx, t, prof.eps(t), hold="zoh")
    assert _rel(th, response.transient_error(fx, prof, t).theta) <= 1e-10


def _extended_recursion(fx, eps, mn, hold):
    """``x_{k+1} = Phi x_k + G0 u_k + G1 u_{k+1}`` stepped in 80-bit floats (numpy longdouble)."""
    A, Bu = fx.state_space()
    d = response._cached_discretization(A, Bu, 1e-5, hold)        # noqa: SLF001 - the same maps
    Phi, G0, G1 = (a.astype(np.longdouble) for a in (d.Phi, d.G0, d.G1))
    u = np.column_stack([eps, mn]).astype(np.longdouble)
    forced = u[:-1] @ G0.T + u[1:] @ G1.T
    xs = np.zeros((u.shape[0], Phi.shape[0]), np.longdouble)
    for k in range(u.shape[0] - 1):
        xs[k + 1] = Phi @ xs[k] + forced[k]
    return xs.astype(float)


@pytest.mark.parametrize("n", SIZES)
@pytest.mark.parametrize("hold", ["zoh", "foh"])
def test_fallback_gives_the_same(monkeypatch, n, hold):
    """The compiled lanes and numpy's block products, and both against the same recursion stepped
    in 80-bit floats, agree within the rounding bound of the recursion (:func:`recursion_rtol`)."""
    fx, t, eps, mn = _case(max(n, 2), seed=n)
    tol, tol_rates = recursion_rtol(fx, t.size), recursion_rtol(fx, t.size, rates=True)
    a = response.batch_response(fx, t, eps, hold=hold)
    b = _numpy_path(monkeypatch, fx, t, eps, hold=hold)
    assert a.shape == b.shape == (t.size, fx.n_dof)
    assert _rel(a, b) <= 2 * tol                     # each within tol of the exact recursion
    (th, thd), (th_n, thd_n) = (response.batch_response(fx, t, eps, M_N=mn, rates=True, hold=hold),
                                _numpy_path(monkeypatch, fx, t, eps, M_N=mn, rates=True, hold=hold))
    assert _rel(th, th_n) <= 2 * tol
    assert _rel(thd, thd_n) <= 2 * tol_rates
    if n >= 1000:
        ref = _extended_recursion(fx, eps, mn, hold)
        assert _rel(th, ref[:, :fx.n_dof]) <= tol and _rel(th_n, ref[:, :fx.n_dof]) <= tol
        assert _rel(thd, ref[:, fx.n_dof:]) <= tol_rates and _rel(thd_n, ref[:, fx.n_dof:]) <= tol_rates


def test_a_general_damping_and_other_sizes(monkeypatch):
    """Non-proportional damping (complex modes), 2 and 8 states: the same as the numpy path."""
    from torsionchain.chain import Chain  # noqa: PLC0415

    for J, c, b in (([1e-3, 2e-3], [500.0], [0.3]),
                    ([1e-3, 2e-3, 5e-4, 1e-3, 3e-3], [800.0, 200.0, 1500.0, 300.0], [0.5, 0.01, 2.0, 0.1])):
        fx = Chain.reduced(np.array(J), np.array(c), b=np.array(b)).fixed_end()
        t = np.arange(PANEL + 777) * 1e-5
        eps = np.sign(np.sin(2 * np.pi * 5.0 * t))
        assert response.batch_method(fx) == kernels.METHOD
        a = response.batch_response(fx, t, eps, hold="foh")
        assert _rel(a, _numpy_path(monkeypatch, fx, t, eps, hold="foh")) <= 2 * recursion_rtol(fx, t.size)


@pytest.mark.parametrize("where", ["first", "block_end", "middle", "last"])
@pytest.mark.parametrize("field", ["eps", "M_N"])
@pytest.mark.parametrize("hold", ["zoh", "foh"])
def test_non_finite_input_refused_with_the_field(where, field, hold):
    n = 2 * PANEL + 999
    fx, t, eps, mn = _case(n)
    k = {"first": 0, "block_end": kernels.BLOCK - 1, "middle": n // 2, "last": n - 1}[where]
    bad = (eps if field == "eps" else mn).copy()
    bad[k] = np.nan if where != "middle" else np.inf
    kw = {"eps": bad, "M_N": mn} if field == "eps" else {"eps": eps, "M_N": bad}
    with pytest.raises(ValueError, match=f"^{field}: inputs must be finite"):
        response.batch_response(fx, t, kw["eps"], M_N=kw["M_N"], hold=hold)


@pytest.mark.parametrize("n", [1000, 3 * PANEL + 1234])
def test_subnormal_inputs(monkeypatch, n):
    """Subnormal inputs give the scaled response to the subnormals' resolution, as numpy does;
    a run that decays towards zero after its input stops (the subnormal guard's case) agrees
    with numpy to rounding; zero inputs give zeros."""
    fx, t, eps, _ = _case(n)
    ref = response.batch_response(fx, t, eps, hold="zoh")
    tiny = response.batch_response(fx, t, eps * 1e-310, hold="zoh")
    assert np.all(np.isfinite(tiny))
    assert np.max(np.abs(tiny / 1e-310 - ref)) <= 1e-6 * np.max(np.abs(ref))   # ~1e-9: 1e-310 has ~7 digits
    other = _numpy_path(monkeypatch, fx, t, eps * 1e-310, hold="zoh")
    assert np.max(np.abs(tiny - other)) <= 1e-6 * np.max(np.abs(other))
    stop = np.where(t < 0.3 * t[-1], 1e-300, 0.0)                      # then only the decay
    a, b = (response.batch_response(fx, t, stop, hold="foh"), _numpy_path(monkeypatch, fx, t, stop, hold="foh"))
    assert np.all(np.isfinite(a)) and _rel(a, b) <= 2 * recursion_rtol(fx, n)
    assert not np.any(response.batch_response(fx, t, np.zeros(n), hold="foh"))


def test_large_systems_keep_the_numpy_products():
    from torsionchain.bench.scaling import random_chain  # noqa: PLC0415

    fx = random_chain(kernels.MAX_STATES // 2 + 2, np.random.default_rng(1)).fixed_end()
    assert 2 * fx.n_dof > kernels.MAX_STATES
    assert response.batch_method(fx) == "numpy-blocks"


def _python(code: str, env: dict | None = None, cwd=None) -> str:
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                         env={**os.environ, **(env or {})}, cwd=cwd)
    assert run.returncode == 0, run.stderr[-2000:]
    return run.stdout


def test_without_numba_the_numpy_path_runs():
    out = _python(
        "import sys; sys.modules['numba'] = None\n"
        "import numpy as np\n"
        "import torsionchain.kernels as k, torsionchain.response as r\n"
        "from torsionchain.presets import preset_chain\n"
        "fx = preset_chain('paper').fixed_end(); t = np.arange(20000) * 1e-5\n"
        "y = r.batch_response(fx, t, np.ones(t.size), hold='zoh')\n"
        "print(k.AVAILABLE, r.batch_method(fx), y.shape, bool(np.isfinite(y).all()))\n")
    assert out.split() == ["False", "numpy-blocks", "(20000,", "3)", "True"]


def test_runs_where_no_cache_folder_can_be_written(tmp_path):
    """A read-only install without a user cache: numba finds no cache folder (here a file sits
    where each folder would go, which stops root too) and the kernel runs uncached."""
    src = Path(kernels.__file__).read_text()
    mod = tmp_path / "pkg"
    mod.mkdir()
    (mod / "kernels_copy.py").write_text(src)
    (mod / "__pycache__").write_text("not a folder")
    (tmp_path / "cache").write_text("not a folder")
    env = {"XDG_CACHE_HOME": str(tmp_path / "cache" / "x"), "HOME": str(tmp_path / "cache"),
           "NUMBA_CACHE_DIR": "", "PYTHONDONTWRITEBYTECODE": "1"}
    out = _python(
        "import numpy as np, kernels_copy as k\n"
        "Phi = np.array([[0.9, 0.1], [-0.1, 0.9]]); G0 = np.array([[0.01], [0.1]]); G1 = np.zeros((2, 1))\n"
        "mp = k.lane_maps(Phi, G0, G1)\n"
        "u = np.ones((5000, 1)); y = k.lanes_response(mp, u, 2, 1e-250)\n"
        "x = np.zeros(2); err = 0.0\n"
        "for i in range(5000):\n"
        "    err = max(err, abs(y[i] - x).max()); x = Phi @ x + G0[:, 0]\n"
        "print(' '.join(sorted(k.cache_info()['disabled'])), err < 1e-12)\n", env=env, cwd=mod)
    assert out.split() == ["_maps_kernel", "_panels", "_sums", "_tail", "True"], out
