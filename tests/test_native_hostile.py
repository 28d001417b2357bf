"""The native (C) FMUs against a hostile master: crafted states, long steps, status queries after a
Discard, a state taken from another instance.

Every FMU runs in its own process, driven through the FMI 2.0 C API by the small harness
``tests/c_host/native_hostile.c`` (its modes are listed at its top).  References, independent of
the C code: the modal closed form of the chain built here from the raw parameters (the reduction to
the motor axis written out by hand, eqs 1-8; the matrices of eq 11 and 14 from ``conftest``; numpy's
eigen-decomposition for the homogeneous part, a linear solve for the particular one), the
momentum balance of the free chain, and the same FMU run by another instance.
"""
from __future__ import annotations

import math
import shutil
import subprocess
import zipfile
from pathlib import Path
from xml.etree.ElementTree import fromstring

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import fixed_end_matrices, free_matrices

native = pytest.importorskip("torsionchain.native")
pytest.importorskip("fmpy")
if native.find_compiler() is None:
    pytest.skip("no C compiler", allow_module_level=True)

HARNESS = Path(__file__).parent / "c_host" / "native_hostile.c"
#: -O0: the sanitizers see the same; the build takes half the time of -O1 (10 s on 2 busy cores)
SANITIZE = ["-fsanitize=address,undefined,float-cast-overflow", "-fno-sanitize-recover=all", "-g", "-O0"]
EPS = float(np.finfo(float).eps)
#: the FMUs' accepted float64 phase uncertainty of an undecayed mode (fmu.model.PHASE_TOL)
PHASE_TOL = 1e-4
PAPER = {"J0": 0.6, "J1": 0.0029, "J2": 0.135, "J3": 24.3, "c01": 8e5, "c12": 9e8, "c23": 1.08e7,
         "b01": 0.0, "b12": 0.0, "b23": 0.0, "rb1": 0.04, "rb2": 0.12}
TH0, DTH0 = (1e-4, -2e-4, 3e-4), (0.01, 0.0, -0.02)        # a transient to decay
Q0, W0 = 0.3, 2.0


# ------------------------------------------------------------------ harness
@pytest.fixture(scope="module")
def harness(tmp_path_factory) -> Path:
    exe = tmp_path_factory.mktemp("hostile") / "native_hostile"
    cmd = ["gcc", "-O1", "-g", "-Wall", "-Wextra", "-Werror", f"-I{native.toolchain.fmi_headers_dir()}",
           "-o", str(exe), str(HARNESS), "-ldl"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return exe


@pytest.fixture(scope="module")
def fmu(native_fmu_dir, tmp_path_factory):
    """model -> its extracted FMU folder (extracted once)."""
    root = tmp_path_factory.mktemp("fmus")
    cache = {}

    def get(model: str) -> Path:
        if model not in cache:
            with zipfile.ZipFile(native_fmu_dir / f"{model}.fmu") as z:
                z.extractall(root / model)
            cache[model] = root / model
        return cache[model]
    return get


def _description(d: Path):
    md = fromstring((d / "modelDescription.xml").read_bytes())
    return md.get("guid"), {v.get("name"): int(v.get("valueReference")) for v in md.find("ModelVariables")}


def _run(exe, d: Path, model: str, mode: str, *, sets=None, ins=None, dins=None, outs=(), step=None,
         extra=(), env=None):
    """Run one harness mode; returns (returncode, {key: [fields]} of its last line per key, the
    lines as (key, [fields]) in order, stderr)."""
    guid, vr = _description(d)
    args = []
    for opt, values in (("--set", sets), ("--in", ins), ("--din", dins)):
        for k, v in (values or {}).items():
            args += [opt, f"{vr[k]}={float(v)!r}"]
    if outs:
        args += ["--out", ",".join(str(vr[k]) for k in outs)]
    if step is not None:
        args += ["--step", repr(float(step))]
    so = d / "binaries" / native.toolchain.platform_dir() / f"{model}.so"
    r = subprocess.run([str(exe), mode, str(so), model, guid, *args, *extra], capture_output=True, text=True,
                       env=env or {}, timeout=120)
    rows = [(line.split()[0], line.split()[1:]) for line in r.stdout.splitlines() if line.strip()]
    return r.returncode, dict(rows), rows, r.stderr


# ------------------------------------------------------------------ a crafted state entry
def test_crafted_mode_entry_is_refused_without_undefined_behaviour(fmu, tmp_path):
    """A serialized state whose link-mode entry is -1e308, 1e308, NaN, 2.5 or -2 (the checksum made
    to match) is refused with fmi2Error, and the sanitizers (float-cast-overflow included) see no
    undefined behaviour; the untouched bytes and a valid mode (+1) are accepted.  Was a UBSan
    report (-1e308 cast to int) before the range check finished."""
    model = "GearTrainFixedEnd"
    d = tmp_path / "asan"
    shutil.copytree(fmu(model), d)
    native.compile_binary(d / "sources", model, d / "binaries" / native.toolchain.platform_dir() / f"{model}.so",
                          extra_flags=SANITIZE)
    exe = tmp_path / "native_hostile_asan"
    proc = subprocess.run(["gcc", *SANITIZE, f"-I{native.toolchain.fmi_headers_dir()}", "-o", str(exe),
                           str(HARNESS), "-ldl"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    env = {"ASAN_OPTIONS": "detect_leaks=1", "UBSAN_OPTIONS": "print_stacktrace=1"}
    # the state: theta, theta' (6), the mode (4: three links, the friction), the rotor (2)
    first_mode, last_mode = 6, 9
    for entry in (first_mode, last_mode):
        for value, accepted in ((-1e308, False), (1e308, False), (math.nan, False), (2.5, False), (-2.0, False),
                                (1.0, True)):
            rc, out, _, err = _run(exe, d, model, "badentry", ins={"eps0": 10.0}, extra=["--entry", str(entry),
                                                                                     "--value", repr(value)],
                                env=env)
            bad = [s for s in ("runtime error", "Sanitizer") if s in err]
            assert rc == 0 and not bad, (entry, value, err[-2000:])
            assert out["n_state"] == ["12"] and out["control"] == ["0"], out
            assert out["crafted"] == (["0"] if accepted else ["3"]), (entry, value, out, err[-500:])
    # the other hostile modes of this file under the same build: clean
    for mode, kw in (("cross", dict(sets={"J3": 30.0}, ins={"eps0": 10.0}, outs=("theta1",))),
                     ("longstep", dict(sets={"b12": 2e4}, ins={"eps0": 10.0}, outs=("theta1",), step=1e300)),
                     ("status", dict(ins={"eps0": 10.0}, step=1e300))):
        rc, _, _, err = _run(exe, d, model, mode, env=env, **kw)
        assert rc == 0 and "runtime error" not in err and "Sanitizer" not in err, (mode, err[-2000:])


# ------------------------------------------------------------------ status after a Discard
_STATUS_CASES = {"GearTrainFixedEnd": {"eps0": 10.0, "Mc": -30.0}, "GearTrainTorque": {"M0": 10.0, "Mc": -30.0},
                 "DCServoMotor": {"w_ref": 50.0, "w0": 1.0}}


@pytest.mark.parametrize("model", list(_STATUS_CASES))
def test_status_after_a_discard(harness, fmu, model):
    """After each Discard (h = -1, a communication point that is not the FMU's time, a NaN input)
    fmi2GetStatus(fmi2DoStepStatus) is fmi2OK with fmi2Discard, fmi2GetBooleanStatus(fmi2Terminated)
    fmi2OK with false, fmi2GetRealStatus(fmi2LastSuccessfulTime) fmi2OK with the end of the last
    good step (3 steps of 1 ms: 0.003 s); a retry is fmi2OK and moves it to 0.004 s."""
    rc, out, _, err = _run(harness, fmu(model), model, "status", ins=_STATUS_CASES[model])
    assert rc == 0, err[-2000:]
    assert out["good"] == ["0"]
    for what in ("negative", "point", "nan"):
        assert out[f"discard_{what}"] == ["2"], (what, out)
        f = out[f"after_{what}"]
        # dostep <status> <value> terminated <status> <value> last <status> <value>
        assert f[1:3] == ["0", "2"] and f[4:6] == ["0", "0"] and f[7] == "0", (what, f)
        assert abs(float(f[8]) - 3e-3) <= 1e-15, (what, f)        # three sums of 1e-3: a few ulp
    assert out["retry"] == ["0"]
    f = out["after_retry"]
    assert f[1:3] == ["0", "0"] and f[4:6] == ["0", "0"] and f[7] == "0" and abs(float(f[8]) - 4e-3) <= 1e-15


# ------------------------------------------------------------------ a state of another instance
_CROSS = {"GearTrainFixedEnd": (dict(J3=30.0, b12=2e4), {"eps0": 10.0, "Mc": -30.0}, ("theta1", "theta3", "F12")),
          "GearTrainTorque": (dict(J3=30.0, b12=2e4), {"M0": 10.0, "Mc": -30.0}, ("q0", "theta3", "F12")),
          "DCServoMotor": (dict(R=2.0), {"w_ref": 50.0, "w0": 1.0}, ("M0", "i"))}


@pytest.mark.parametrize("model", list(_CROSS))
def test_state_of_another_instance_is_taken(harness, fmu, model):
    """Instance B (start values, 2 ms) takes instance A's state (other parameters, other inputs,
    5 ms) with fmi2SetFMUstate: fmi2OK, and B then runs as A does, the same numbers at every one of
    the next 5 steps (the same code in the same process).  B cannot free A's state (fmi2Error, the
    handle kept), and once A is freed its state is refused (fmi2Error) while B steps on.  Was
    fmi2Error at the set."""
    sets, ins, outs = _CROSS[model]
    rc, out, rows, err = _run(harness, fmu(model), model, "cross", sets=sets, ins=ins, outs=outs)
    assert rc == 0, err[-2000:]
    assert out["set_other"] == ["0"], err[-1000:]
    rows_a = [v for k, v in rows if k == "A"]
    rows_b = [v for k, v in rows if k == "B"]
    assert len(rows_a) == len(rows_b) == 5
    assert rows_a == rows_b
    assert out["free_by_other"] == ["3", "1"] and out["set_freed"] == ["3"] and out["stepB_after"] == ["0"]



# ------------------------------------------------------------------ long steps
def _reduced(p):
    """J*, c*, b* on the motor axis and the ratio (eqs 1-8, written out for the four-mass train)."""
    i = p["rb2"] / p["rb1"]
    J = np.array([p["J0"], p["J1"], p["J2"] / i**2, p["J3"] / i**2])
    c = np.array([p["c01"], p["c12"] * p["rb1"] ** 2, p["c23"] / i**2])
    b = np.array([p["b01"], p["b12"] * p["rb1"] ** 2, p["b23"] / i**2])
    return J, c, b, i


def _modal(A, f0, f1, x0, h):
    """x' = A x + f0 + f1 t from x0 at t = h: the particular solution p0 + p1 t (two solves), the
    homogeneous part V e^{Lambda h} V^-1 (x0 - p0) by numpy's eigen-decomposition; and what float64
    leaves undetermined of the modes that have not decayed, |lambda|_max h eps max e^{Re lambda h}
    (the phase of an undamped mode is |lambda| h eps; scaling and squaring, the FMU's method, takes
    2^s ~ |lambda|_max h rounding steps, the fastest mode's even where that mode has decayed)."""
    lam, V = np.linalg.eig(A)
    p1 = -np.linalg.solve(A, f1)
    p0 = np.linalg.solve(A, p1 - f0)
    decayed = lam.real * h < -745.0                      # e^{Re lambda h} below the smallest double
    with np.errstate(all="ignore"):
        ex = np.where(decayed, 0.0, np.exp(lam * h))
        left = float(np.max(np.where(decayed, 0.0, np.exp(np.minimum(lam.real * h, 0.0)))))
    unc = float(np.abs(lam).max()) * h * EPS * left
    xh = p0 + p1 * h + (V @ (ex * np.linalg.solve(V, (x0 - p0).astype(complex)))).real
    return xh, unc


def _fixed_end_reference(p, u0, du, h):
    """theta, theta' of M theta'' + B theta' + K theta = -M 1 eps0 + e_3 Mc / i (eq 14)."""
    J, c, b, i = _reduced(p)
    M, B, K = fixed_end_matrices(J, c, b)
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Mi @ K, -Mi @ B]])

    def force(eps0, mc):
        return np.concatenate([np.zeros(3), -np.ones(3) * eps0 + Mi @ np.array([0.0, 0.0, mc / i])])

    return _modal(A, force(*u0), force(*du), np.array(TH0 + DTH0), h)


def _torque_reference(p, u0, du, h):
    """theta, theta' of the free chain (eq 11) in deformation coordinates theta_s = phi_s - phi_0
    (K 1 = B 1 = 0, so the rigid motion drops out); the total torque, reduced, at t = 0 and its rate."""
    J, c, b, i = _reduced(p)
    M, B, K = free_matrices(J, c, b)
    Mi = np.linalg.inv(M)
    acc_th, acc_dth = -Mi @ K[:, 1:], -Mi @ B[:, 1:]        # phi'' per unit theta, theta'
    A = np.zeros((6, 6))
    A[:3, 3:] = np.eye(3)
    A[3:, :3] = acc_th[1:] - acc_th[0]
    A[3:, 3:] = acc_dth[1:] - acc_dth[0]

    def force(m0, mc):
        F = Mi @ np.array([m0, 0.0, 0.0, mc / i])
        return np.concatenate([np.zeros(3), F[1:] - F[0]])

    xh, unc = _modal(A, force(*u0), force(*du), np.array(TH0 + DTH0), h)
    return xh, unc, J, i, (u0[0] + u0[1] / i, du[0] + du[1] / i)


_STARTS = {"GearTrainFixedEnd": {}, "GearTrainTorque": {"q0_start": Q0, "w0_start": W0}}
_DRIVE = {"GearTrainFixedEnd": "eps0", "GearTrainTorque": "M0"}
_THETA = ("theta1", "theta2", "theta3", "dtheta1", "dtheta2", "dtheta3")
_RIGID = ("q0", "q1", "q2", "q3", "w0", "w1", "w2", "w3")


def _long_step(harness, fmu, model, p, h, u0=(10.0, -30.0), du=(0.0, 0.0)):
    """One step of h from a transient; (status, outputs before, after, stderr)."""
    starts = dict(_STARTS[model], **dict(zip([f"{k}_start" for k in _THETA], TH0 + DTH0)))
    drive = _DRIVE[model]
    outs = _THETA + (_RIGID if model == "GearTrainTorque" else ())
    dins = {drive: du[0], "Mc": du[1]} if any(du) else None
    rc, out, _, err = _run(harness, fmu(model), model, "longstep", sets=dict(p, **starts),
                           ins={drive: u0[0], "Mc": u0[1]}, dins=dins, outs=outs, step=h)
    assert rc == 0, err[-2000:]
    return int(out["status"][0]), np.array(out["out0"][1:], float), np.array(out["out"][1:], float), err


def _check_long_step(harness, fmu, model, p, h, u0=(10.0, -30.0), du=(0.0, 0.0)):
    """The step is refused only where float64 cannot fix an undecayed mode's phase, and else equals
    the modal closed form (and, torque model, the momentum balance).  Returns the status."""
    status, y0, y, err = _long_step(harness, fmu, model, p, h, u0, du)
    if model == "GearTrainFixedEnd":
        ref, unc = _fixed_end_reference(p, u0, du, h)
    else:
        ref, unc, J, i, (F0, dF) = _torque_reference(p, u0, du, h)
    if status != 0:
        # refused: the FMU's measure is the same (through spectral radii, within 2 %); a factor 10
        assert status == 2 and "undetermined" in err, err[-1500:]
        assert unc > PHASE_TOL / 10, (model, h, unc, err[-800:])
        return status
    assert unc <= PHASE_TOL * 10, (model, h, unc)
    # both computations carry each undecayed mode's phase uncertainty (|lambda| h eps) times its
    # eigenvector condition; 1e-12: the modal reference's own rounding (eigenvector condition)
    tol = 1e-12 + 30.0 * unc
    th = y[:6]
    s_th = max(np.abs(ref[:3]).max(), np.abs(TH0).max())
    s_w = max(np.abs(ref[3:]).max(), np.abs(DTH0).max())
    assert np.abs(th[:3] - ref[:3]).max() <= tol * s_th, (model, h, th, ref)
    assert np.abs(th[3:] - ref[3:]).max() <= tol * s_w, (model, h, th, ref)
    if model == "GearTrainTorque":
        # the free chain's momentum and the motion of its centre of inertia (reduced to the motor
        # axis, from the q and w outputs): p' = F0 + dF t, exactly
        ratio = np.array([1.0, 1.0, i, i])
        mom = lambda v: float(J @ (v[10:14] * ratio))      # noqa: E731
        com = lambda v: float(J @ (v[6:10] * ratio))       # noqa: E731
        p0, c0 = mom(y0), com(y0)
        p_terms = [p0, _hterm(F0, h, 1), _hterm(dF, h, 2)]
        c_terms = [c0, _hterm(p0, h, 1), _hterm(F0, h, 2), _hterm(dF, h, 3)]
        # relative to the largest term (float64 adds them with eps each)
        assert abs(mom(y) - sum(p_terms)) <= tol * max(map(abs, p_terms)), (h, mom(y), p_terms)
        assert abs(com(y) - sum(c_terms)) <= tol * max(map(abs, c_terms)), (h, com(y), c_terms)
    return status


def _hterm(c, h, k):
    """c h^k / k! (0 for c = 0, where h^k alone would overflow)."""
    return 0.0 if c == 0.0 else c * h**k / math.factorial(k) if k * math.log10(h) < 300 else c * h * h**(k - 1) / math.factorial(k)


def _damped(kind, p=PAPER):
    return {"undamped": dict(p), "b12=2e4": dict(p, b12=2e4),
            "b=1e-4c": dict(p, b01=1e-4 * p["c01"], b12=1e-4 * p["c12"], b23=1e-4 * p["c23"]),
            "heavy": dict(p, b01=8e3, b12=9e6, b23=1e5)}[kind]


#: the largest accepted step of the native FMU before the split form (issue measurements, paper chain)
OLD_LIMITS = {"undamped": 1.8e5, "b12=2e4": 1e5, "b=1e-4c": 3.2e4, "heavy": 1e2}


@pytest.mark.parametrize("model", ["GearTrainFixedEnd", "GearTrainTorque"])
@pytest.mark.parametrize("kind", list(OLD_LIMITS))
def test_long_steps_are_exact_or_refused_for_float64(harness, fmu, model, kind):
    """One step of 1e2 .. 1e12 s (and 1e300 s) of the paper chain from a transient, zero- and
    first-order hold: equal to the modal closed form (to 1e-12 where every mode has decayed), or
    refused only where an undecayed mode's phase is undetermined in float64 beyond 1e-4.  Damped,
    every step is taken (was refused from the OLD_LIMITS steps on: "more than 30 squarings");
    undamped, exactly the steps up to PHASE_TOL / (|lambda|_max eps) = 1.55e7 s are."""
    p = _damped(kind)
    for h in (1e2, 1e4, 1e5, 1e6, 1e9, 1e12):
        for du in ((0.0, 0.0), (0.5, -2.0)):
            status = _check_long_step(harness, fmu, model, p, h, du=du)
            if kind != "undamped":
                assert status == 0, (kind, h)
    if kind == "undamped":
        lam = np.linalg.eigvals(np.array(_fixed_end_A(p)))
        h_max = PHASE_TOL / (np.abs(lam).max() * EPS)
        assert _check_long_step(harness, fmu, model, p, 0.95 * h_max) == 0     # (the FMU: an upper bound)
        assert _check_long_step(harness, fmu, model, p, 1.05 * h_max) == 2
    elif model == "GearTrainFixedEnd":
        assert _check_long_step(harness, fmu, model, p, 1e300) == 0       # the static deflection
    else:
        # a balanced drive (M0 = -Mc / i, the default inputs): no acceleration, the rigid motion
        # w0 h = 2e300 rad is representable, and taken
        assert _check_long_step(harness, fmu, model, p, 1e300) == 0


def _fixed_end_A(p):
    J, c, b, _ = _reduced(p)
    M, B, K = fixed_end_matrices(J, c, b)
    Mi = np.linalg.inv(M)
    return np.block([[np.zeros((3, 3)), np.eye(3)], [-Mi @ K, -Mi @ B]])


@settings(max_examples=40)
@given(model=st.sampled_from(["GearTrainFixedEnd", "GearTrainTorque"]),
       beta=st.lists(st.one_of(st.just(0.0), st.floats(-7.0, -2.5)), min_size=3, max_size=3),
       log_h=st.floats(2.0, 12.0), foh=st.booleans())
def test_long_steps_with_random_damping(harness, fmu, model, beta, log_h, foh):
    """Random damping per link (b = 10^beta c, or 0: from nearly undamped to heavily damped, every
    link its own), a step of 1e2 .. 1e12 s, zero- or first-order hold: the modal closed form, or a
    refusal where float64 cannot fix the modes that have not decayed."""
    p = dict(PAPER)
    for k, e in zip(("01", "12", "23"), beta):
        p["b" + k] = 0.0 if e == 0.0 else min(10.0**e * p["c" + k], 1e5 if k != "12" else 1e9)
    _check_long_step(harness, fmu, model, p, 10.0**log_h, du=(0.5, -2.0) if foh else (0.0, 0.0))
