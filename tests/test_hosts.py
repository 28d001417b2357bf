"""The FMUs in hosts other than fmpy: a C program (torsionchain/hosts/c/fmi2_host.c,
package data) and libcosimpy, both compared with fmpy.simulate_fmu (output_interval = step).

Every FMU is loaded in a fresh process (the C host, or ``hosts.isolated.run_isolated``
for fmpy and libcosim) that ends with _exit.  The hosts are tested on a small pythonfmu
FMU built here (tests/c_host/msd_fmu.py) and on the real FMUs (conftest's ``fmus``).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pythonfmu")
pytest.importorskip("fmpy")

from torsionchain import hosts  # noqa: E402
from torsionchain.hosts.fmu_files import default_outputs, model_description  # noqa: E402
from torsionchain.timeresp import TimeResponse  # noqa: E402

HERE = Path(__file__).resolve().parent
MSD_SOURCE = HERE / "c_host" / "msd_fmu.py"
MSD_OUT = ["x", "v", "a"]
STOP, STEP = 1.0, 1e-3
TOL = 1e-12          # agreement with fmpy, relative to max(1, peak |value|)


def assert_agrees(res: TimeResponse, ref: TimeResponse, names, tol=TOL, exact_time=True):
    assert res.time.shape == ref.time.shape, (res.info["host"], res.time.shape, ref.time.shape)
    if exact_time:
        np.testing.assert_array_equal(res.time, ref.time)
    else:
        np.testing.assert_allclose(res.time, ref.time, rtol=0, atol=1e-12 * max(1.0, ref.time[-1]))
    for n in names:
        scale = max(1.0, float(np.max(np.abs(ref[n]))))
        err = float(np.max(np.abs(res[n] - ref[n])))
        assert np.all(np.isfinite(res[n])), (res.info["host"], n)
        assert err <= tol * scale, f"{res.info['host']} {n}: max |diff| {err:.3e} > {tol * scale:.3e}"


# ------------------------------------------------------------------ fixtures --
@pytest.fixture(scope="session")
def c_host(tmp_path_factory) -> Path:
    if shutil.which(os.environ.get("CC", "gcc")) is None:
        pytest.skip("no C compiler (gcc) for the C host")
    return hosts.compile_c_host(tmp_path_factory.mktemp("c_host"))


@pytest.fixture(scope="session")
def msd_fmu(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("msd_fmu")
    proc = subprocess.run(
        [sys.executable, "-m", "pythonfmu", "build", "-f", str(MSD_SOURCE), "-d", str(out),
         "--no-external-tool", "--handle-state", "--serialize-state"],
        capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    fmu = out / "MassSpringDamper.fmu"
    assert fmu.exists()
    return fmu


@pytest.fixture(scope="session")
def msd_dir(msd_fmu, tmp_path_factory) -> Path:
    return hosts.extract_fmu(msd_fmu, tmp_path_factory.mktemp("msd_extracted"))


MSD_RUN = dict(inputs={"F": 1.5}, outputs=MSD_OUT, stop_time=STOP, step_size=STEP,
               parameters={"k": 30.0})


@pytest.fixture(scope="session")
def msd_fmpy(msd_fmu) -> TimeResponse:
    return hosts.run_fmpy(msd_fmu, **MSD_RUN)


# ------------------------------------------------------------- environment --
def test_fmu_host_env_describes_this_interpreter():
    env = hosts.fmu_host_env()
    assert set(env) == {"LD_PRELOAD", "PYTHONHOME", "PYTHONPATH"}
    lib = Path(env["LD_PRELOAD"])
    assert lib.exists() and lib.name.startswith("libpython")
    assert env["PYTHONHOME"].split(os.pathsep)[0] == sys.base_prefix
    import numpy
    numpy_dir = str(Path(numpy.__file__).resolve().parents[1])
    assert numpy_dir in [str(Path(p).resolve()) for p in env["PYTHONPATH"].split(os.pathsep)]


def test_c_host_source_is_package_data(tmp_path):
    """The installed package carries the C host; compiling it needs no checkout."""
    text = hosts.c_host.c_host_source()
    assert "fmi2Instantiate" in text and "int main" in text
    assert not (HERE / "c_host" / "fmi2_host.c").exists()


def test_c_host_without_libpython_preload_fails_to_load(c_host, msd_dir):
    if "LD_PRELOAD" in os.environ:
        pytest.skip("LD_PRELOAD is set in this environment")
    env = hosts.fmu_host_env()
    del env["LD_PRELOAD"]
    res = hosts.run_c_host(msd_dir, host=c_host, env=env, check=False, **MSD_RUN)
    assert res.info["returncode"] == hosts.C_HOST_USAGE
    assert "undefined symbol" in res.info["stderr"] and "dlopen" in res.info["stderr"]


# ------------------------------------------------------------------ C host --
def test_c_host_matches_fmpy(c_host, msd_dir, msd_fmpy):
    res = hosts.run_c_host(msd_dir, host=c_host, **MSD_RUN)
    assert res.time[0] == 0.0 and res.time.size == round(STOP / STEP) + 1
    assert "MassSpringDamper: initialized" in res.info["stdout"]     # the FMU's print, kept apart
    assert_agrees(res, msd_fmpy, MSD_OUT)
    # same grid, same inputs, same FMU: fmpy and the C host agree bit for bit
    for n in MSD_OUT:
        np.testing.assert_array_equal(res[n], msd_fmpy[n])


def test_c_host_input_table_matches_fmpy(c_host, msd_fmu, msd_dir):
    t = np.linspace(0.0, STOP, 14)                     # nodes between communication points
    table = {"time": t, "F": 2.0 + np.sin(5.0 * t)}
    ref = hosts.run_fmpy(msd_fmu, outputs=MSD_OUT, stop_time=STOP, step_size=STEP,
                         input_table=table)
    res = hosts.run_c_host(msd_dir, outputs=MSD_OUT, stop_time=STOP, step_size=STEP,
                           input_table=table, host=c_host)
    assert_agrees(res, ref, MSD_OUT)
    # the input is really used: a = F - c v - k x at t = 0
    assert res["a"][0] == pytest.approx(2.0 - 40.0 * 0.1, abs=1e-15)


@pytest.mark.parametrize("mode, names", [
    ("state", ["restored_outputs", "state_roundtrip"]),
    ("serialize", ["reserialize", "restored_outputs", "serialize_roundtrip"]),
    ("reset", ["reset_rerun"]),
])
def test_c_host_bit_identical_reruns(c_host, msd_dir, mode, names):
    res = hosts.run_c_host(msd_dir, host=c_host, mode=mode, **MSD_RUN)
    assert sorted(res.info["checks"]) == sorted(names), res.info["text"] + res.info["stderr"]
    for name in names:
        chk = res.info["checks"][name]
        assert chk["passed"], f"{name}: {chk['detail']}\n{res.info['stderr']}"
    assert res.info["returncode"] == 0


def test_c_host_state_split_is_honoured(c_host, msd_dir):
    res = hosts.run_c_host(msd_dir, host=c_host, mode="state", split=137, **MSD_RUN)
    assert res.info["checks"]["state_roundtrip"]["passed"]
    assert "split=137 steps_after=863" in res.info["checks"]["state_roundtrip"]["detail"]


def test_c_host_rejects_bad_step_sizes(c_host, msd_dir):
    res = hosts.run_c_host(msd_dir, host=c_host, mode="badstep", bad_steps=[0.0, -STEP, -1.0],
                           **MSD_RUN)
    assert len(res.info["checks"]) == 3 and res.info["returncode"] == 0, res.info["text"] + res.info["stderr"]
    for name, chk in res.info["checks"].items():
        assert chk["passed"], f"{name}: {chk['detail']}"
        # pythonfmu 0.7.0: do_step returning False is fmi2Discard
        assert "status=fmi2Discard" in chk["detail"] and "step size must be > 0" in chk["detail"]
        assert "worst_logged=fmi2Error" in chk["detail"]
    assert res.info["stderr"].count("[fmu fmi2Error]") == 3


def _failing(what: str) -> dict[str, str]:
    """The host environment plus the test FMU's failure switch."""
    return {**hosts.fmu_host_env(), "MSD_FMU_FAIL": what}


def test_c_host_exits_nonzero_when_a_step_fails(c_host, msd_dir):
    res = hosts.run_c_host(msd_dir, host=c_host, check=False, env=_failing("step:0.25"), **MSD_RUN)
    assert res.info["returncode"] == hosts.C_HOST_FMI_ERROR
    # pythonfmu 0.7.0 turns a Python exception into fmi2Fatal, with the message logged
    assert "fmi2DoStep returned fmi2Fatal at t=0.25" in res.info["stderr"]
    assert "[fmu fmi2Fatal]" in res.info["stderr"] and "failing at t=0.25" in res.info["stderr"]
    rows = [ln for ln in res.info["text"].splitlines() if ln and ln[0].isdigit()]
    assert len(rows) == 251                          # t = 0 .. 0.25; the step from 0.25 fails
    with pytest.raises(hosts.HostError, match="exited with 2"):
        hosts.run_c_host(msd_dir, host=c_host, env=_failing("step:0.25"), **MSD_RUN)


@pytest.mark.parametrize("logging", [True, False])
def test_c_host_instantiate_failure_logged_only_with_logging_on(c_host, msd_dir, logging):
    res = hosts.run_c_host(msd_dir, host=c_host, check=False, logging=logging,
                           env=_failing("instantiate"), **MSD_RUN)
    assert res.info["returncode"] == hosts.C_HOST_FMI_ERROR
    assert "fmi2Instantiate returned NULL" in res.info["stderr"]
    if logging:
        assert "[fmu fmi2Fatal]" in res.info["stderr"] and "refusing to instantiate" in res.info["stderr"]
    else:
        assert "[fmu" not in res.info["stderr"] and "logging is off" in res.info["stderr"]


def test_c_host_rejects_nonpositive_step_in_simulate(c_host, msd_dir):
    for h in (0.0, -STEP):
        res = hosts.run_c_host(msd_dir, host=c_host, check=False,
                               **{**MSD_RUN, "step_size": h})
        assert res.info["returncode"] == hosts.C_HOST_USAGE
        assert "--step must be > 0" in res.info["stderr"]


# ---------------------------------------------------------------- libcosim --
def test_libcosim_matches_fmpy(msd_fmu, msd_fmpy):
    pytest.importorskip("libcosimpy")
    res = hosts.run_libcosim(msd_fmu, **MSD_RUN)
    # libcosim's grid is integer nanoseconds: times and steps may differ in the last bit
    assert_agrees(res, msd_fmpy, MSD_OUT, exact_time=False)


def test_libcosim_input_table_matches_fmpy(msd_fmu):
    pytest.importorskip("libcosimpy")
    t = np.linspace(0.0, 0.5, 9)
    table = {"time": t, "F": 1.0 + t ** 2}
    kw = dict(outputs=MSD_OUT, stop_time=0.5, step_size=STEP, input_table=table)
    assert_agrees(hosts.run_libcosim(msd_fmu, **kw), hosts.run_fmpy(msd_fmu, **kw), MSD_OUT,
                  exact_time=False)


# --------------------------------------------------------------- real FMUs --
REAL_STOP, REAL_STEP = 0.05, 1e-4


@pytest.fixture(scope="session")
def real_fmus(fmus) -> dict[str, Path]:
    """The gear-train FMUs of the session (conftest's ``fmus``) as paths."""
    return {k: Path(v) for k, v in fmus.items()}


def _outputs(fmu: Path, wanted: list[str]) -> list[str]:
    names = set(default_outputs(model_description(fmu)))
    missing = [n for n in wanted if n not in names]
    assert not missing, f"{fmu.name} lacks outputs {missing} (has {sorted(names)})"
    return wanted


def _fixed_end_table(eps0: float, stop: float, step: float) -> dict[str, np.ndarray]:
    n = int(round(stop / step))
    t = np.array([k * step for k in range(n + 1)])     # fmpy's communication points
    return {"time": t, "phi0": 0.5 * eps0 * t ** 2, "w0": eps0 * t, "eps0": np.full_like(t, eps0)}


def test_real_torque_fmu_in_c_host_and_libcosim(real_fmus, c_host):
    fmu = real_fmus["torque"]
    names = _outputs(fmu, ["q0", "q1", "q2", "q3", "theta1", "theta2", "theta3"])
    run = dict(inputs={"M0": 50.0, "Mc": 0.0}, outputs=names, stop_time=REAL_STOP,
               step_size=REAL_STEP)
    ref = hosts.run_fmpy(fmu, **run)
    assert np.max(np.abs(ref["q0"])) > 0, "constant M0 moves nothing"
    assert_agrees(hosts.run_c_host(fmu, host=c_host, **run), ref, names)
    pytest.importorskip("libcosimpy")
    assert_agrees(hosts.run_libcosim(fmu, **run), ref, names, exact_time=False)


def test_real_fixed_end_fmu_in_c_host_and_libcosim(real_fmus, c_host):
    fmu = real_fmus["fixed"]
    names = _outputs(fmu, ["theta1", "theta2", "theta3", "M0"])
    table = _fixed_end_table(200.0, REAL_STOP, REAL_STEP)
    run = dict(inputs={"Mc": 0.0}, outputs=names, stop_time=REAL_STOP, step_size=REAL_STEP,
               input_table=table)
    ref = hosts.run_fmpy(fmu, **run)
    assert np.max(np.abs(ref["M0"])) > 0
    assert_agrees(hosts.run_c_host(fmu, host=c_host, **run), ref, names)
    pytest.importorskip("libcosimpy")
    assert_agrees(hosts.run_libcosim(fmu, **run), ref, names, exact_time=False)


@pytest.mark.parametrize("which", ["torque", "fixed"])
def test_real_fmus_state_reset_and_bad_steps_in_c_host(real_fmus, c_host, which):
    fmu = real_fmus[which]
    md = model_description(fmu)
    ins = {"torque": {"M0": 50.0, "Mc": 0.0},
           "fixed": {"phi0": 0.0, "w0": 0.0, "eps0": 0.0, "Mc": 10.0}}[which]
    run = dict(inputs=ins, outputs=default_outputs(md), stop_time=0.01, step_size=REAL_STEP)
    modes = ["reset", "badstep"]
    if md.coSimulation.canGetAndSetFMUstate:
        modes.append("state")
    if md.coSimulation.canSerializeFMUstate:
        modes.append("serialize")
    failures = []
    for mode in modes:
        res = hosts.run_c_host(fmu, host=c_host, mode=mode, **run)
        failures += [f"{mode}/{n}: {c['detail']}" for n, c in res.info["checks"].items() if not c["passed"]]
    assert not failures, "\n".join(failures)


def test_compile_c_host_into_a_relative_folder(tmp_path, monkeypatch):
    """``compile_c_host(".")`` returns a path that runs from anywhere (a bare "fmi2_host" would be
    looked up on PATH by subprocess): found by a user of the installed wheel."""
    from torsionchain.hosts import compile_c_host

    monkeypatch.chdir(tmp_path)
    exe = compile_c_host(".")
    assert exe.is_absolute() and exe == (tmp_path / "fmi2_host").resolve() and exe.is_file()
