"""Directional derivatives of the native chain FMUs (FMI 2.0 and 3.0, ME and CS).

References, each independent of the C code: the core's ``state_space()`` of the same parameters
(torsionchain.chain: eq 11 for the torque model, eq 14 for the fixed end) moved to the FMU's
Model Exchange coordinates (physical q_s = phi_s / i_0s, eq 1; a physical load torque Mc is
Mc / i_0N on the motor axis, eq 9), the drive torque of eq 13 for the fixed end's M0 row, and
central finite differences of the same FMU's derivatives and outputs along its reference
experiment (with links, in whatever mode each probe finds).  The FMUs run in their own process
(tests/jacobian_target.py through run_isolated).
"""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from torsionchain.hosts.cross import LINUX64
from torsionchain.hosts.isolated import PACKAGE_PARENT, run_isolated

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
pytest.importorskip("fmpy")
EPS = np.finfo(float).eps
#: a handful of roundings per entry (the reduction to the motor axis, the ratio scalings, the
#: sum of products), each within eps of the largest term of its row
STATE_SPACE_RTOL = 16 * EPS
#: central differences of an affine map (the current mode): only the rounding of f (eps |f|)
#: over the step (1e-6 of the state), 1e-10 of the row; the issue's bound is 1e-7
FD_RTOL = 1e-7
#: probes along the reference experiment: the run-up, densely across the torque reversal (the
#: links' gaps are crossed there), the braking
TIMES = [0.05, 1.5] + [round(3.0 + 0.002 * k, 6) for k in range(150)] + [5.5]
STOP = 6.0
#: the fixed end's reference experiment stops fmpy's CVode at t = 3 ms (mxstep, at rtol 1e-8 and
#: 1e-6, with no probe): its probes are along the inputs' start values
FIXED_TIMES, FIXED_STOP = [0.05, 0.2, 0.5, 1.0, 2.0], 2.0
LINKS = dict(backlash=1e-4, backlash01=1e-4, backlash23=2e-4, Mf=20.0, bv=0.5, Mst=40.0)


def _params(**extra) -> dict:
    from torsionchain.presets import PAPER_PHYSICAL

    p = dict(PAPER_PHYSICAL)
    for k in ("01", "12", "23"):
        p["b" + k] = 1e-4 * p["c" + k]      # stiffness-proportional damping: B enters A
    return dict(p, **extra)


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    from torsionchain.native.build import build_one
    from torsionchain.native.fmi3 import build_fmi3

    root, done = tmp_path_factory.mktemp("jac"), {}

    def get(model: str, version: int) -> Path:
        if (model, version) not in done:
            if version == 2:
                done[model, version] = build_one(model, root / "fmi2", validate=False, platforms=(LINUX64,))
            else:
                done[model, version] = build_fmi3(root / "fmi3", models=[model], platforms=(LINUX64,))[0]
        return done[model, version]
    return get


def _run(fmu: Path, kind: str, start_values: dict) -> dict:
    tests = str(Path(__file__).resolve().parent)
    fixed = fmu.stem == "GearTrainFixedEnd"
    times = FIXED_TIMES if fixed else TIMES
    spec = {"fmu": str(fmu), "kind": kind, "times": times, "stop": FIXED_STOP if fixed else STOP,
            "reference_input": not fixed, "rel_step": 1e-6, "start_values": start_values,
            "adjoint_seed": list(np.linspace(-1.0, 1.0, 97))}
    import os  # noqa: PLC0415

    r = run_isolated("jacobian_target:jacobians", spec, timeout=300,
                     env={"PYTHONPATH": os.pathsep.join([PACKAGE_PARENT, tests])})
    assert len(r["probes"]) == len(times), r.get("stderr")
    return r


def _core_state_space(model: str, params: dict, r: dict) -> tuple:
    """(A, B) of the core in the FMU's ME states and inputs (by name), eqs 1, 9, 11, 14."""
    from torsionchain.chain import Chain
    from torsionchain.params import GearTrain

    chain = Chain.from_train(GearTrain.four_mass(**{k: v for k, v in params.items() if not k.endswith("start")}))
    ratio, n = np.asarray(chain.ratio, dtype=float), chain.n_bodies
    if model == "GearTrainTorque":
        A, Bu = chain.free().state_space()                    # phi_0..phi_N, phi'
        T = np.concatenate([1.0 / ratio, 1.0 / ratio])        # q_s = phi_s / i_0s (eq 1)
        A, Bu = T[:, None] * A / T[None, :], T[:, None] * Bu
        names = [f"q{s}" for s in range(n)] + [f"w{s}" for s in range(n)]
        columns = {"M0": Bu[:, 0], "Mc": Bu[:, 1] / ratio[-1]}  # eq 9
    else:
        A, Bu = chain.fixed_end().state_space()               # theta_1..theta_N, theta'
        names = [f"theta{s}" for s in range(1, n)] + [f"dtheta{s}" for s in range(1, n)]
        columns = {"eps0": Bu[:, 0], "Mc": Bu[:, 1] / ratio[-1]}
    order = [names.index(s) for s in r["states"]]
    A = A[np.ix_(order, order)]
    B = np.array([columns.get(u, np.zeros(len(names)))[order] for u in r["inputs"]]).T
    return A, B, chain


def _check_state_space(model: str, r: dict, params: dict) -> None:
    A, B, chain = _core_state_space(model, params, r)
    nx, nd = r["n_states"], r["n_ders"]
    for probe in r["probes"]:
        J = np.array(probe["J"])
        AB = np.hstack([A, B])
        scale = np.abs(AB).max(axis=1, keepdims=True)
        assert np.all(np.abs(J[:nd] - AB) <= STATE_SPACE_RTOL * scale), np.abs(J[:nd] - AB).max()
        assert np.array_equal(J[-nx:], np.hstack([np.eye(nx), np.zeros((nx, len(r["inputs"])))]))
        if model == "GearTrainFixedEnd":                     # M0 = J0 eps0 - b1 theta1' - c1 theta1 (eq 13)
            row = J[nd + r["outputs"].index("M0")]
            want = np.zeros(len(r["knowns"]))
            want[r["states"].index("theta1")] = -chain.c[0]
            want[r["states"].index("dtheta1")] = -chain.b[0]
            want[nx + r["inputs"].index("eps0")] = chain.J[0]
            assert np.all(np.abs(row - want) <= STATE_SPACE_RTOL * np.abs(want).max())


def _check_differences(r: dict) -> None:
    for probe in r["probes"]:
        J, FD = np.array(probe["J"]), np.array(probe["FD"])
        rows = J[:FD.shape[0]]
        scale = np.maximum(np.abs(rows).max(axis=1, keepdims=True), np.abs(FD).max(axis=1, keepdims=True))
        assert np.all(np.abs(rows - FD) <= FD_RTOL * scale + 1e-300), (probe["t"], np.abs(rows - FD).max())


def _check_adjoint(r: dict) -> None:
    for probe in r["probes"]:
        J, seed = np.array(probe["J"]), np.array(probe["seed"])
        bound = len(seed) * EPS * (np.abs(seed) @ np.abs(J))   # the sum of products, n roundings
        assert np.all(np.abs(np.array(probe["adjoint"]) - seed @ J) <= bound)


@pytest.mark.parametrize("model,version", [("GearTrainTorque", 2),
                                           pytest.param("GearTrainFixedEnd", 3, marks=pytest.mark.slow),
                                           pytest.param("GearTrainTorque", 3, marks=pytest.mark.slow),
                                           pytest.param("GearTrainFixedEnd", 2, marks=pytest.mark.slow)])
def test_linear_chain_is_the_core_state_space(fmus, model, version):
    params = _params()
    r = _run(fmus(model, version), "ModelExchange", params)
    _check_state_space(model, r, params)
    _check_differences(r)
    if version == 3:
        _check_adjoint(r)


@pytest.mark.parametrize("version", [3, pytest.param(2, marks=pytest.mark.slow)])
def test_modes_with_links_match_central_differences(fmus, version):
    r = _run(fmus("GearTrainTorque", version), "ModelExchange", _params(**LINKS))
    _check_differences(r)
    if version == 3:
        _check_adjoint(r)
    modes = {tuple(np.round(np.array(p["J"]).ravel(), 6)) for p in r["probes"]}
    assert len(modes) >= 2          # the probes find more than one mode (contact, gap, sticking)


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
def test_co_simulation_has_the_same_jacobian(fmus, version):
    params = _params()
    r = _run(fmus("GearTrainTorque", version), "CoSimulation", params)
    _check_state_space("GearTrainTorque", r, params)


@pytest.mark.parametrize("model,affine", [("GearTrainTorque", True), ("DCServoMotor", False)])
def test_refusals(fmus, model, affine):
    """A known that is no state or input, an unknown that is an input: fmi2Error; a motor (not
    affine in a mode) refuses every call, a chain answers a valid one."""
    import os  # noqa: PLC0415

    tests = str(Path(__file__).resolve().parent)
    r = run_isolated("jacobian_target:refusals", {"fmu": str(fmus(model, 2))}, timeout=300,
                     env={"PYTHONPATH": os.pathsep.join([PACKAGE_PARENT, tests])})
    assert r["output_as_known"] and r["input_as_unknown"]
    assert r["state_by_state"] is not affine
