"""FMU step cost against the wrapper's floor (fmpy and libcosim).

The floor is an FMU built by the same pythonfmu from the same slave class, with the same
variables, whose ``do_step`` does nothing.  Both are driven the way a master drives them: set
the inputs, ``doStep``, get the outputs, once per step.  Each fmpy measurement runs in a fresh
process (:func:`torsionchain.hosts.isolated.run_isolated`: pythonfmu FMUs share one interpreter
per process).
"""
from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

from ..hosts.isolated import run_isolated, safe_tempdir
from .ratios import paired_ratio

__all__ = ["build_null_fmu", "bench_fmu_step", "fmpy_step_child", "fmpy_train_step_child"]

_OUTPUTS = ("q0", "q1", "q2", "q3", "w0", "theta1", "theta2", "theta3", "T01", "F12", "T23", "err3")

_NULL_ENTRY = '''"""Floor FMU for benchmarks: GearTrainTorque's variables, a do_step that does nothing."""
from {pkg}.fmu.description import model_description
from {pkg}.fmu.slave import GearTrainTorqueBase as _Base


class GearTrainTorqueNull(_Base):
    """GearTrainTorque with an empty do_step (the wrapper's floor)."""

    def do_step(self, current_time, step_size):
        return True

    def to_xml(self, model_options=None):
        root = model_description("GearTrainTorque")      # the same variables, renamed
        root.set("modelName", "GearTrainTorqueNull")
        for cs in root.iter("CoSimulation"):
            cs.set("modelIdentifier", "GearTrainTorqueNull")
        return root
'''


def _initialized_slave(path: str, workdir: str):
    """``(FMU2Slave, model description, {name: value reference})`` of ``path``, extracted into
    ``workdir`` and initialized at t = 0 (in a child process of :func:`run_isolated`)."""
    from fmpy import extract, read_model_description  # noqa: PLC0415
    from fmpy.fmi2 import FMU2Slave  # noqa: PLC0415

    md = read_model_description(path)
    d = extract(path, unzipdir=os.path.join(workdir, "fmu"))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="bench")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu, md, {v.name: v.valueReference for v in md.modelVariables}


def fmpy_step_child(spec, workdir) -> dict:
    """In a fresh process: seconds per set-inputs/doStep/get-outputs cycle of ``spec["fmu"]`` via fmpy."""
    n = int(spec["steps"])
    fmu, _, vr = _initialized_slave(spec["fmu"], workdir)
    vin = [vr["M0"], vr["Mc"]]
    vout = [vr[k] for k in _OUTPUTS]
    h, t = 1e-4, 0.0
    for _ in range(200):   # warm-up: caches, first discretization
        fmu.setReal(vin, [100.0, -30.0])
        fmu.doStep(t, h)
        fmu.getReal(vout)
        t += h
    t0 = time.perf_counter()
    for _ in range(n):
        fmu.setReal(vin, [100.0, -30.0])
        fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        fmu.getReal(vout)
        t += h
    return {"per_step_s": (time.perf_counter() - t0) / n, "steps": n}


def fmpy_train_step_child(spec, workdir) -> dict:
    """In a fresh process: seconds per step of a train's fixed-end FMU ``spec["fmu"]`` via fmpy.

    One step: set ``eps0`` and ``Mc``, ``doStep``, get every output (a master reading the whole
    train).  ``spec["repeats"]`` blocks of ``spec["steps"]`` steps after a warm-up; returns
    ``per_step_s`` (one per block) and ``outputs`` (how many are read per step).
    """
    n = int(spec["steps"])
    fmu, md, vr = _initialized_slave(spec["fmu"], workdir)
    vout = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    vin = [vr["eps0"], vr["Mc"]]
    h, t = 1e-4, 0.0
    per_step = []
    for block in range(int(spec.get("repeats", 5)) + 1):
        t0 = time.perf_counter()
        for _ in range(n if block else 200):       # block 0: warm-up (caches, first discretization)
            fmu.setReal(vin, [10.0, -3.0])
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            fmu.getReal(vout)
            t += h
        if block:
            per_step.append((time.perf_counter() - t0) / n)
    return {"per_step_s": per_step, "steps": n, "outputs": len(vout)}


def build_null_fmu(out_dir) -> Path:
    """Build ``GearTrainTorqueNull.fmu`` (same variables, empty ``do_step``) into ``out_dir``."""
    from pythonfmu import FmuBuilder  # noqa: PLC0415

    from ..fmu.build import REQUIREMENTS, _write_runtime, runtime_hash, runtime_sources  # noqa: PLC0415

    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".tc-null-", dir=out))
    try:
        sources = runtime_sources()
        digest = runtime_hash(sources)
        src = staging / "src"
        src.mkdir()
        pkg = _write_runtime(src, sources, digest)
        (src / "requirements.txt").write_text(REQUIREMENTS)
        script = src / f"geartraintorquenull_{digest}.py"
        script.write_text(_NULL_ENTRY.format(pkg=pkg.name))
        raw = FmuBuilder.build_FMU(script, dest=staging / "GearTrainTorqueNull.fmu",
                                   project_files=[pkg, src / "requirements.txt"], needsExecutionTool=False,
                                   canGetAndSetFMUstate=True, canSerializeFMUstate=True)
        dest = out / "GearTrainTorqueNull.fmu"
        os.replace(raw, dest)
        return dest
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _per_step_fmpy(fmu: Path, n: int) -> float:
    res = run_isolated("torsionchain.bench.fmu_step:fmpy_step_child", {"fmu": str(fmu), "steps": n},
                       timeout=600, prefix="tc-bench-step-")
    return res["per_step_s"]


def _per_step_libcosim(fmu: Path, n: int) -> float:
    """Per-step cost in libcosim: the difference of two run lengths (load time cancels)."""
    from ..hosts import run_libcosim  # noqa: PLC0415

    def wall(steps):
        t0 = time.perf_counter()
        run_libcosim(fmu, inputs={"M0": 100.0, "Mc": -30.0}, outputs=["q0", "theta2"],
                     stop_time=steps * 1e-4, step_size=1e-4)
        return time.perf_counter() - t0

    short, long_ = wall(n // 10), wall(n)
    return (long_ - short) / (n - n // 10)


def bench_fmu_step(quick: bool = False, log=print) -> dict:
    """Per-step cost of GearTrainTorque vs the null FMU through fmpy and libcosim; ratios.

    Each host runs the two FMUs alternately, 5 pairs (also with ``quick``); ``ratio`` is the
    median of the pair ratios, ``ratio_spread`` their [min, max] (:func:`.ratios.paired_ratio`).
    """
    from ..fmu.build import build_all  # noqa: PLC0415

    n = 5000 if quick else 50000
    pairs = 5
    with safe_tempdir("tc_bench_") as tmp:
        real = {Path(p).stem: Path(p) for p in build_all(tmp)}["GearTrainTorque"]
        null = build_null_fmu(tmp)
        out = {"steps": n}
        for host, f in (("fmpy", _per_step_fmpy), ("libcosim", _per_step_libcosim)):
            try:
                # alternating pairs: the two FMUs are measured under the same conditions
                m = paired_ratio(lambda: f(real, n), lambda: f(null, n), pairs)
                out[host] = {"per_step_s": m["a_s"], "floor_per_step_s": m["b_s"], "ratio": m["ratio"],
                             "ratio_spread": m["ratio_spread"], "ratio_runs": m["ratio_runs"], "target_ratio": 1.5}
                log(f"fmu step via {host}: {m['a_s'] * 1e6:.1f} us vs floor {m['b_s'] * 1e6:.1f} us, ratio "
                    f"{m['ratio']:.2f} (median of {pairs}, {m['ratio_spread'][0]:.2f}..{m['ratio_spread'][1]:.2f})")
            except Exception as exc:  # noqa: BLE001 - an unavailable host is a result
                out[host] = {"error": str(exc)[:300]}
    return out
