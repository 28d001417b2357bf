"""Model Exchange of the native FMUs as an importer's solver sees it: the states' nominals, the
outputs' dependencies on states, and CVode converging to the exact Co-Simulation result.

References: the nominals against the static deflection solved from the core's fixed-end
equations (eq 14, ``K theta = J eps``) and the motors' parameters; the ModelStructure against what
the FMU itself does when one state is moved (``fmi2SetContinuousStates``, in its own process); ME
through fmpy's CVode against the closed-form reference shipped in the FMU (``extra/``, eq 26 and the
modal step responses), with the reference experiment's input switches (3 s, 6 s) as time events.
"""
from __future__ import annotations

import io
import zipfile
from xml.etree.ElementTree import fromstring

import numpy as np
import pytest

from torsionchain.hosts.isolated import run_isolated

native = pytest.importorskip("torsionchain.native")
pytest.importorskip("fmpy")
if native.find_compiler() is None:
    pytest.skip("no C compiler", allow_module_level=True)

ALL = ("GearTrainTorque", "GearTrainFixedEnd", "DCServoMotor", "InductionMotor")
REF = "extra/org.fmi-standard.fmi-ls-ref"
#: the link dampings of the dependency probe: nonzero, so that a load moves with the deflection rates
DAMPED = {"b01": 10.0, "b12": 1e4, "b23": 50.0}
#: the drive of each chain's reference experiment: (input, values on [0, 3), [3, 6), [6, 8])
SWITCHES = {"GearTrainTorque": ("M0", (33.179, -33.179, 0.0)), "GearTrainFixedEnd": ("eps0", (10.0, -10.0, 0.0))}
DEFORMATIONS = ("theta1", "theta2", "theta3")
#: the target: at rtol 1e-10 over the 8 s experiment the deformations within 1e-5 of their peak
#: (100x below the 1e-3 that nominals of 1 and absolute-angle states gave)
TARGET = 1e-5


def _xml(fmu) -> str:
    with zipfile.ZipFile(fmu) as z:
        return z.read("modelDescription.xml").decode()


def _variables(xml: str) -> list:
    return list(fromstring(xml.encode()).find("ModelVariables"))


# ------------------------------------------------------------------ nominals
def _chain_scales(model: str) -> dict:
    """Each chain state's scale computed here: ``theta_s`` the static deflection at rest in the
    frame of the rigid acceleration ``eps`` of the start drive, ``K theta = J_{1..} eps`` solved
    (eq 14 with theta'' = theta' = 0; K built here from c*), ``theta_s'`` that times the lowest
    nonzero natural frequency (``K v = w^2 J v``, the fixed or the free chain as the model's), an
    absolute angle and speed the rigid run-up's over the paper's tp = 3 s."""
    from scipy.linalg import eigh

    from torsionchain.fmu.description import MODELS

    model_cls = MODELS[model].model
    values = {v.name: v.start or 0.0 for v in model_cls.variables() if v.causality in ("parameter", "input")}
    chain = model_cls._build(values)[0]
    J, c, ratio = chain.J, chain.c, chain.ratio
    eps = (values["eps0"] if model == "GearTrainFixedEnd" else values["M0"] / J.sum()) or 10.0  # 0: the paper's
    n = len(J)
    K = np.zeros((n, n))
    for k, ck in enumerate(c):
        K[np.ix_([k, k + 1], [k, k + 1])] += ck * np.array([[1.0, -1.0], [-1.0, 1.0]])
    theta = np.linalg.solve(K[1:, 1:], J[1:] * eps)           # body 0 held: deflections from it
    w2 = eigh(K[1:, 1:], np.diag(J[1:]), eigvals_only=True) if model == "GearTrainFixedEnd" \
        else eigh(K, np.diag(J), eigvals_only=True)
    w1 = float(np.sqrt(np.min(w2[w2 > 1e-9 * w2.max()])))
    out = {"phi0": eps * 4.5, "w0": eps * 3.0}
    for s in range(1, n):
        out.update({f"theta{s}": abs(theta[s - 1]), f"dtheta{s}": abs(theta[s - 1]) * w1})
    for s in range(n):
        out.update({f"q{s}": eps * 4.5 / ratio[s], f"w{s}": eps * 3.0 / ratio[s]})
    return out


@pytest.mark.parametrize("model", ALL)
def test_nominals_are_the_models_scales(native_fmu_dir, model):
    fmu = native_fmu_dir / f"{model}.fmu"
    got = run_isolated("torsionchain.native.me_probe:nominals", dict(fmu=str(fmu)))["nominals"]
    by_vr = {int(v.get("valueReference")): v for v in _variables(_xml(fmu))}
    ders = [v for v in by_vr.values() if v[0].get("derivative")]
    states = [by_vr[int(d[0].get("derivative")) - 1] for d in ders]
    # the C table and the description carry the same nominals (the same repr'd doubles)
    assert got == [float(s[0].get("nominal")) for s in states]
    assert all(float(d[0].get("nominal")) > 0 for d in ders)
    nominal = {s.get("name"): n for s, n in zip(states, got)}
    if model in SWITCHES:
        scales = _chain_scales(model)           # a sum and an eigenvalue vs a solve and eigh: rounding
        assert nominal == pytest.approx({k: scales[k] for k in nominal}, rel=1e-9)
    elif model == "DCServoMotor":                   # U_max = 0: the back-EMF kt eps0 tp at the run-up's end
        assert nominal == pytest.approx({"i": 4.0 * 10.0 * 3.0 / 0.2, "z": 4.0 * 10.0 * 3.0 / 50.0}, rel=1e-15)
    else:
        assert nominal == pytest.approx({"M0": 400.0}, rel=1e-15)   # Kloss's breakdown torque M_k


@pytest.mark.parametrize("model", ["DCServoMotor", pytest.param("GearTrainFixedEnd", marks=pytest.mark.slow)])
def test_fmi3_carries_the_same_nominals(tmp_path, model):
    from torsionchain.hosts.cross import LINUX64
    from torsionchain.native.fmi3 import build_fmi3

    fmu3 = build_fmi3(tmp_path, models=[model], platforms=(LINUX64,))[0]
    root = fromstring(_xml(fmu3).encode())
    by_vr = {v.get("valueReference"): v for v in root.find("ModelVariables")}
    states = [by_vr[v.get("derivative")] for v in root.find("ModelVariables") if v.get("derivative")]
    got = run_isolated("torsionchain.native.me_probe:nominals3", dict(fmu=str(fmu3)))["nominals"]
    assert got == [float(s.get("nominal")) for s in states] and all(g != 1.0 for g in got)
    deps = {u.get("valueReference"): u.get("dependencies") for u in root.find("ModelStructure").iter("Output")}
    if model == "DCServoMotor":                    # M0 = kt i: the state i's value reference
        i_vr = next(vr for vr, v in by_vr.items() if v.get("name") == "i")
        m0_vr = next(vr for vr, v in by_vr.items() if v.get("name") == "M0")
        assert deps[m0_vr].split() == [i_vr]


# ------------------------------------------------------------------ ModelStructure
@pytest.mark.parametrize("model", ALL)
def test_output_dependencies_on_states_are_what_the_fmu_does(native_fmu_dir, model):
    from fmpy.validation import validate_fmu

    from torsionchain.fmu.description import model_description_xml

    fmu = native_fmu_dir / f"{model}.fmu"
    assert validate_fmu(str(fmu)) == []
    xml = _xml(fmu)
    names = [v.get("name") for v in _variables(xml)]
    start = DAMPED if model in SWITCHES else {}
    probe = run_isolated("torsionchain.native.me_probe:state_dependencies", dict(fmu=str(fmu), start_values=start))
    states = set(probe["states"])
    base = {u.get("index"): u.get("dependencies")
            for u in fromstring(model_description_xml(model).encode()).find("ModelStructure").find("Outputs")}
    outputs = fromstring(xml.encode()).find("ModelStructure").find("Outputs")
    assert [u.get("index") for u in outputs] == list(base)
    moved_any = False
    for u in outputs:
        listed = {names[int(i) - 1] for i in u.get("dependencies").split()}
        name = names[int(u.get("index")) - 1]
        # Co-Simulation's input dependencies stay; Model Exchange's states are added, exactly those
        # that move the output (Integer outputs change at events only and list none)
        assert listed - states == {names[int(i) - 1] for i in base[u.get("index")].split()}
        assert listed & states == set(probe["outputs"].get(name, [])), name
        moved_any |= bool(listed & states)
    assert moved_any


def test_dc_servo_torque_depends_on_the_current_state(native_fmu_dir):
    xml = _xml(native_fmu_dir / "DCServoMotor.fmu")
    names = [v.get("name") for v in _variables(xml)]
    deps = {names[int(u.get("index")) - 1]: {names[int(i) - 1] for i in u.get("dependencies").split()}
            for u in fromstring(xml.encode()).find("ModelStructure").find("Outputs")}
    assert deps["M0"] == {"i"} and deps["u"] >= {"z"}          # M0 = kt i; u = Kp e + Ki z


# ------------------------------------------------------------------ CVode converging to CS
def _reference(fmu, model: str, stop: float) -> dict:
    with zipfile.ZipFile(fmu) as z:
        ref = np.genfromtxt(io.BytesIO(z.read(f"{REF}/{model}_out.csv")), delimiter=",", names=True)
    keep = ref["time"] <= stop + 1e-9
    return {n: ref[n][keep] for n in ref.dtype.names}


def me_errors(fmu, model: str, stop: float, rtols) -> dict:
    """``{rtol: {deformation: max |ME - reference| / max |reference|}}`` over ``[0, stop]``."""
    name, (a, b, c) = SWITCHES[model]
    inputs = {"time": [0.0, 3.0, 3.0, 6.0, 6.0, 8.0], name: [a, a, b, b, c, c]}   # the switches: time events
    ref = _reference(fmu, model, stop)
    out = {}
    for rtol in rtols:
        me = run_isolated("torsionchain.native.runners:simulate", dict(
            fmu=str(fmu), stop=stop, step=1e-3, input=inputs, fmi_type="ModelExchange", rtol=rtol,
            outputs=list(DEFORMATIONS)), timeout=1200)
        out[rtol] = {v: float(np.max(np.abs(np.interp(ref["time"], me["time"], me[v]) - ref[v]))
                              / np.max(np.abs(ref[v]))) for v in DEFORMATIONS}
    return out


def _check_convergence(err: dict, target: dict, gain: float) -> None:
    worst = {r: max(e.values()) for r, e in err.items()}
    assert worst[1e-8] <= worst[1e-6] / gain and worst[1e-10] <= worst[1e-8] / gain, worst
    for v, bound in target.items():
        assert err[1e-10][v] <= bound, (v, err[1e-10])


_TORQUE_STATES = pytest.mark.xfail(strict=True, reason="the torque model's ME states are absolute angles "
                                   "q_s (~90 rad): a deformation is a difference of two, CVode's error weight "
                                   "rtol |q| on each; needs chain_fmu.c's ME states to be phi0, theta_s, w0, theta_s'")


@pytest.mark.parametrize("model", ["GearTrainFixedEnd", pytest.param("GearTrainTorque",
                                                                      marks=(_TORQUE_STATES, pytest.mark.slow))])
def test_model_exchange_converges_to_co_simulation_short(native_fmu_dir, model):
    # each 100x smaller tolerance gives >= 10x: CVode's global error ~ rtol^(q/(q+1)), q >= 1 its order
    _check_convergence(me_errors(native_fmu_dir / f"{model}.fmu", model, 0.1, (1e-6, 1e-8, 1e-10)),
                       dict.fromkeys(DEFORMATIONS, TARGET), gain=10.0)


#: over 8 s the stiff mesh mode's phase error (CVode's own, growing with the number of periods)
#: keeps theta1 above TARGET (docs/native.md); the bound there is 10x below the 1e-3 of before
THETA1_8S = 1e-4


@pytest.mark.slow
@pytest.mark.parametrize("model", ["GearTrainFixedEnd", pytest.param("GearTrainTorque", marks=_TORQUE_STATES)])
def test_model_exchange_converges_to_co_simulation_8s(native_fmu_dir, model):
    # over 8 s the stiff mode's phase error at rtol 1e-6 is of the order of its amplitude (the error
    # saturates), so the error only has to fall there
    _check_convergence(me_errors(native_fmu_dir / f"{model}.fmu", model, 8.0, (1e-6, 1e-8, 1e-10)),
                       {"theta1": THETA1_8S, "theta2": TARGET, "theta3": TARGET}, gain=1.0)
