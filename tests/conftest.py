"""Shared hypothesis strategies and independent reference computations.

Everything a test compares against is built here (or in the test) from the raw chain
parameters ``J``, ``c``, ``b`` -- never from the library's own matrices:

* :func:`free_matrices` writes the paper's eq 11 matrices entry by entry; :func:`fixed_end_matrices`
  (eq 14) strikes mass 0 from them;
* :func:`state_matrix` is the first-order form ``[x, x']`` of ``M x'' + B x' + K x = F u``;
* :func:`sturm_eigenvalues` is bisection on the chain pencil with ``C`` assembled exactly in
  80-digit decimal arithmetic (a reference for chains whose parameters span many decades).

Fixtures: ``fmu_dir`` (every FMU of the package, built once per session into a temporary
folder) and ``fmus`` (the two gear-train FMUs of it by key, ``"torque"``/``"fixed"``).

Strategies (random *valid* chains, N+1 = 2..6 bodies):

* :func:`reduced_chains` -- ``(J, c, b, damping_kind)`` with inertias in [1e-3, 10] kg m^2 and
  stiffnesses in [1e3, 1e7] N m/rad (a few decades each), damping zero, stiffness-proportional
  (``b = lam c``) or general non-proportional;
* :func:`gear_trains` -- random shaft/mesh sequences for :class:`~torsionchain.params.GearTrain`.
"""
from __future__ import annotations

import os
import subprocess
import sys
from decimal import Decimal, getcontext
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from torsionchain.chain import Chain
from torsionchain.params import GearTrain, Link

settings.register_profile(
    "torsionchain", max_examples=30, deadline=None, derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
settings.load_profile("torsionchain")

DAMPING_KINDS = ("zero", "proportional", "general")

#: the builders of the FMUs of the test session (each ``python -m MODULE --out DIR``)
#: the one builder, all four models in one process (pythonfmu caches slave modules per process)
FMU_BUILD = ("-m", "torsionchain.fmu.build", "--models", "GearTrainTorque", "GearTrainFixedEnd", "DCServoMotor",
             "InductionMotor")


# ------------------------------------------------------------------ the FMUs, built once a session
def built_once(tmp_path_factory, name: str, build) -> Path:
    """The folder ``name`` filled by ``build(folder)`` once per test run.

    Run serially, a session builds it in its own temporary folder.  Under pytest-xdist (the README's
    ``-n 2``) the workers of one run share the base folder's parent: the first worker to take the
    lock builds, the others wait for it and use its folder (a ``.done`` mark says it is complete; a
    build that failed leaves none, and the next worker tries again and fails the same way).
    """
    if os.environ.get("PYTEST_XDIST_WORKER") is None:
        out = tmp_path_factory.mktemp(name)
        build(out)
        return out
    import fcntl  # noqa: PLC0415 (POSIX; the suite runs on Linux)
    import shutil  # noqa: PLC0415

    root = tmp_path_factory.getbasetemp().parent
    out = root / name
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (out / ".done").exists():
            shutil.rmtree(out, ignore_errors=True)
            out.mkdir()
            build(out)
            (out / ".done").write_text("built\n")
    return out


def _build_fmus(out: Path) -> None:
    proc = subprocess.run([sys.executable, *FMU_BUILD, "--out", str(out)], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, f"fmu build:\n{proc.stdout}{proc.stderr}"


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    """A folder with every FMU of the package (gear-train and motor FMUs), built once per run
    (:func:`built_once`).

    The builder runs in its own process (pythonfmu caches the slave modules of a process).
    Every test that needs an FMU takes this fixture (or :func:`fmus`).  ``TORSIONCHAIN_TEST_FMUS``
    names a folder of FMUs built beforehand to use instead.
    """
    pytest.importorskip("pythonfmu")
    pytest.importorskip("fmpy")
    if os.environ.get("TORSIONCHAIN_TEST_FMUS"):
        return Path(os.environ["TORSIONCHAIN_TEST_FMUS"])
    return built_once(tmp_path_factory, "fmus", _build_fmus)


@pytest.fixture(scope="session")
def native_fmu_dir(tmp_path_factory) -> Path:
    """The four native (C) FMUs, built once per run (:func:`built_once`; skipped without a C compiler).
    ``TORSIONCHAIN_NATIVE_FMUS`` names a folder of native FMUs built beforehand to use instead."""
    if os.environ.get("TORSIONCHAIN_NATIVE_FMUS"):
        return Path(os.environ["TORSIONCHAIN_NATIVE_FMUS"])
    native = pytest.importorskip("torsionchain.native")
    if native.find_compiler() is None:
        pytest.skip("no C compiler: the native FMUs cannot be built")
    return built_once(tmp_path_factory, "native_fmus", native.build_native)


@pytest.fixture(scope="session")
def fmus(fmu_dir) -> dict:
    """``{"torque": GearTrainTorque.fmu, "fixed": GearTrainFixedEnd.fmu}`` (paths as str) of :func:`fmu_dir`."""
    return {"torque": str(fmu_dir / "GearTrainTorque.fmu"), "fixed": str(fmu_dir / "GearTrainFixedEnd.fmu")}


# ------------------------------------------------------------------ reference matrices (eqs 11, 14)
def free_matrices(J, c, b=None):
    """``(M, B, K)`` of the free chain, eq 11, written out row by row."""
    J = np.asarray(J, float)
    c = np.asarray(c, float)
    b = np.zeros_like(c) if b is None else np.asarray(b, float)
    n = J.size

    def tri(k):
        K = np.zeros((n, n))
        for s in range(n):
            left = k[s - 1] if s >= 1 else 0.0   # link s-1..s
            right = k[s] if s < n - 1 else 0.0   # link s..s+1
            K[s, s] = left + right
            if s >= 1:
                K[s, s - 1] = -left
            if s < n - 1:
                K[s, s + 1] = -right
        return K

    return np.diag(J), tri(b), tri(c)


def fixed_end_matrices(J, c, b=None):
    """``(J, B, C)`` of the fixed-end chain, eq 14: masses 1..N, ``theta_0 = 0``, i.e. the free
    chain's matrices (eq 11) without the row and column of mass 0."""
    M, B, K = free_matrices(J, c, b)
    return M[1:, 1:], B[1:, 1:], K[1:, 1:]


def state_matrix(M, B, K, F):
    """``(A, Bu)`` of ``d/dt [x, x'] = A [x, x'] + Bu u`` for ``M x'' + B x' + K x = F u``."""
    n = M.shape[0]
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Mi @ K, -Mi @ B]])
    Bu = np.vstack([np.zeros((n, F.shape[1])), Mi @ F])
    return A, Bu


def fixed_end_forcing(J):
    """``F`` with ``F u = M - J 1 eps0`` for ``u = (eps0, M_N)`` (eq 14)."""
    J = np.asarray(J, float)
    n = J.size - 1
    F = np.zeros((n, 2))
    F[:, 0] = -J[1:]
    F[-1, 1] = 1.0
    return F


def flexibility(c):
    """Closed-form ``C^-1`` of the fixed-end chain (springs in series): ``sum_{s <= min(i,j)} 1/c_s``."""
    c = np.asarray(c, float)
    cum = np.cumsum(1.0 / c)
    n = c.size
    return cum[np.minimum.outer(np.arange(n), np.arange(n))]


def ref_modes(K, M):
    """scipy's generalized symmetric eigensolver, the independent backend."""
    return sla.eigh(K, M)


# ------------------------------------------------------------------ exact reference eigenvalues
def sturm_eigenvalues(J, c, free: bool, iters: int = 260) -> np.ndarray:
    """Eigenvalues ``k^2`` of the chain pencil ``C - k^2 J``, with ``C`` assembled exactly.

    Bisection on Sylvester's inertia (count of negative LDL^T pivots of ``C - lam J``) in
    80-digit decimal arithmetic; the float inputs are taken as exact.  The free chain's rigid
    mode is returned as 0.
    """
    getcontext().prec = 80
    Jd = [Decimal(repr(float(x))) for x in J]
    cd = [Decimal(repr(float(x))) for x in c]
    if free:
        Md, n = Jd, len(Jd)
        Kd = [(cd[i - 1] if i > 0 else 0) + (cd[i] if i < n - 1 else 0) for i in range(n)]
        Ko = cd
    else:
        Md, n = Jd[1:], len(Jd) - 1
        Kd = [cd[i] + (cd[i + 1] if i + 1 < n else 0) for i in range(n)]
        Ko = cd[1:]

    def below(lam):
        cnt, d = 0, None
        for i in range(n):
            v = Kd[i] - lam * Md[i]
            if i > 0:
                v -= Ko[i - 1] ** 2 / d
            if v == 0:
                v = Decimal("1e-500")
            cnt += v < 0
            d = v
        return cnt

    top = 2 * max((Kd[i] + (Ko[i - 1] if i > 0 else 0) + (Ko[i] if i < n - 1 else 0)) / Md[i]
                  for i in range(n))
    out = []
    for j in range(n):
        if free and j == 0:
            out.append(0.0)
            continue
        lo = top
        while below(lo) > j:
            lo /= 4
        hi = lo * 4
        while below(hi) <= j:
            hi *= 4
        for _ in range(iters):
            mid = (lo * hi).sqrt()
            if below(mid) > j:
                hi = mid
            else:
                lo = mid
        out.append(float((lo + hi) / 2))
    return np.array(out)


# ------------------------------------------------------------------ strategies
def _log_uniform(lo_exp, hi_exp):
    return st.floats(lo_exp, hi_exp, allow_nan=False, allow_infinity=False).map(lambda e: 10.0 ** e)


@st.composite
def reduced_chains(draw, min_bodies=2, max_bodies=6, damping=DAMPING_KINDS, zeta=(1e-3, 0.3)):
    """``(J, c, b, kind)``: a random valid reduced chain.

    ``kind`` is ``"zero"``, ``"proportional"`` (``b = lam c``, lam chosen so that the lowest
    fixed-end mode has damping ratio in ``zeta``) or ``"general"`` (link factors ``b_s/c_s``
    spread over a decade and at least a factor 2 apart when there are two or more links).
    """
    n = draw(st.integers(min_bodies, max_bodies))
    J = np.array([draw(_log_uniform(-3, 1)) for _ in range(n)])
    c = np.array([draw(_log_uniform(3, 7)) for _ in range(n - 1)])
    kind = draw(st.sampled_from(damping))
    if kind == "zero":
        b = np.zeros(n - 1)
    else:
        Mf, _, Kf = fixed_end_matrices(J, c)
        k1 = float(np.sqrt(sla.eigh(Kf, Mf, eigvals_only=True)[0]))
        z = draw(st.floats(*zeta))
        lam = 2.0 * z / k1                       # zeta_1 = lam k_1 / 2
        if kind == "proportional":
            b = lam * c
        else:
            f = np.array([draw(st.floats(-0.5, 0.5)) for _ in range(n - 1)])
            if n - 1 >= 2 and np.ptp(f) < np.log10(2.0):
                f[0], f[-1] = -0.25, 0.25        # keep it clearly non-proportional
            b = lam * 10.0 ** f * c
    return J, c, b, kind


def chain_of(sample) -> Chain:
    J, c, b, _ = sample
    return Chain.reduced(J, c, b)


@st.composite
def gear_trains(draw, min_bodies=2, max_bodies=6, damped=True):
    """A random physical train: any sequence of shafts (N m/rad) and meshes (N/m, base radii in m)."""
    n = draw(st.integers(min_bodies, max_bodies))
    J = [draw(_log_uniform(-3, 1)) for _ in range(n)]
    links = []
    for _ in range(n - 1):
        if draw(st.booleans()):
            rin, rout = draw(_log_uniform(-2, -0.5)), draw(_log_uniform(-2, -0.5))
            k = draw(_log_uniform(7, 10))            # N/m along the line of action
            b = draw(_log_uniform(1, 4)) if damped and draw(st.booleans()) else 0.0
            links.append(Link("mesh", k, b, rin, rout))
        else:
            k = draw(_log_uniform(3, 7))             # N m/rad
            b = draw(_log_uniform(-2, 1)) if damped and draw(st.booleans()) else 0.0
            links.append(Link("shaft", k, b))
    return GearTrain(tuple(J), tuple(links))


@pytest.fixture
def paper_params():
    """The paper's reduced example (section 3), typed from the paper."""
    return dict(J=np.array([0.6, 2.9e-3, 1.5e-2, 2.7]), c=np.array([8e5, 1.44e6, 1.2e6]))


# ------------------------------------------------------------------ the 3-mass chain by hand
def three_mass_by_hand(J, c):
    """Modes of the 3-mass fixed-end chain from its characteristic cubic, written out by hand.

    Returns ``(coef, k, H)``: the coefficients of ``det(C - lam J)`` (highest first), the natural
    frequencies (numpy roots of the cubic in ``lam = k^2``) and the mode shapes with first
    component 1 (columns), from rows 1 and 3 of ``(C - lam J) h = 0`` (no cancellation).
    """
    J1, J2, J3 = (float(x) for x in J[1:])
    c1, c2, c3 = (float(x) for x in c)
    a, d, f = c1 + c2, c2 + c3, c3
    coef = np.array([-J1 * J2 * J3,
                     J1 * J2 * f + J1 * J3 * d + J2 * J3 * a,
                     -(J1 * (d * f - c3**2) + J2 * a * f + J3 * (a * d - c2**2)),
                     a * (d * f - c3**2) - c2**2 * f])
    lam = np.sort(np.roots(coef).real)
    H = np.empty((3, 3))
    for m, lm in enumerate(lam):
        h1 = 1.0
        h2 = (a - lm * J1) * h1 / c2                      # row 1
        h3 = c3 * h2 / (f - lm * J3)                      # row 3
        H[:, m] = (h1, h2, h3)
    return coef, np.sqrt(lam), H
