"""The cost of a Co-Simulation step in a plain C host (``native/c/step_bench.c``), for the bench.

:func:`step_cost` compiles the harness once into a folder and times ``fmi2SetReal`` of the inputs,
``fmi2DoStep`` and ``fmi2GetReal`` of the outputs per step, best of a few repeats, in its own
process.  It works for any FMI 2.0 CS FMU with a linux64 binary; a pythonfmu FMU needs the
environment of :func:`torsionchain.hosts.env.fmu_host_env` (pass it as ``env``).
"""
from __future__ import annotations

import subprocess
import tempfile
import zipfile
from pathlib import Path
from xml.etree.ElementTree import fromstring

import numpy as np

from .build import NativeBuildError, c_source_dir, find_compiler, fmi_headers_dir

__all__ = ["compile_step_bench", "step_cost", "bench_native", "format_native_bench", "BENCH_INPUTS", "BENCH_OUTPUTS"]


def compile_step_bench(out_dir) -> Path:
    """Compile ``step_bench.c`` into ``out_dir/step_bench`` (the FMI headers from fmpy)."""
    cc = find_compiler()
    if cc is None:
        raise NativeBuildError("no C compiler found")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    exe = out / "step_bench"
    cmd = [cc, "-O2", f"-I{fmi_headers_dir()}", "-o", str(exe), str(c_source_dir() / "step_bench.c"), "-ldl"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise NativeBuildError(f"compiling step_bench failed:\n{proc.stderr}")
    return exe


def step_cost(fmu, inputs, outputs, n_steps: int = 200_000, step: float = 1e-3, repeats: int = 3,
              env: dict | None = None, exe=None, timeout: float = 600.0) -> float:
    """Nanoseconds per step (inputs set, one step, outputs read) of the FMU ``fmu`` (a .fmu file)."""
    with tempfile.TemporaryDirectory(prefix="tc-bench-") as tmp:
        d = Path(tmp) / "fmu"
        with zipfile.ZipFile(fmu) as z:
            z.extractall(d)
        root = fromstring((d / "modelDescription.xml").read_bytes())
        vrs = {sv.get("name"): sv.get("valueReference") for sv in root.find("ModelVariables")}
        model = root.find("CoSimulation").get("modelIdentifier")
        exe = exe or compile_step_bench(tmp)
        cmd = [str(exe), str(d.resolve()), model, root.get("guid"), str(int(n_steps)), repr(float(step)),
               ",".join(vrs[n] for n in inputs) or "-", ",".join(vrs[n] for n in outputs) or "-", str(repeats)]
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env or {}, timeout=timeout)
    if proc.returncode != 0:
        raise NativeBuildError(f"step_bench failed ({proc.returncode}): {proc.stderr[-2000:]}")
    for line in proc.stdout.splitlines():
        if line.startswith("ns_per_step"):
            return float(line.split()[1])
    raise NativeBuildError(f"step_bench printed no timing: {proc.stdout[-500:]}")


#: the native FMUs' speed bench: the fixed-end FMU with its 4 inputs set and 12 outputs read per step
BENCH_INPUTS = ("phi0", "w0", "eps0", "Mc")
BENCH_OUTPUTS = ("theta1", "theta2", "theta3", "dtheta1", "dtheta2", "dtheta3", "q1", "q2", "q3",
                 "T01", "F12", "M0")


def bench_native(pythonfmu_fmu=None, quick: bool = True) -> dict:
    """Step costs of ``GearTrainFixedEnd`` measured in one run (for ``torsionchain bench``).

    Returns ``{"c_host_native_ns", "c_host_null_ns", "c_host_pythonfmu_ns" (or None),
    "pythonfmu_over_native" (median of 3 alternating rounds) and its ``_spread``, "fmpy_native_us",
    "fmpy_null_us", "fmpy_native_over_null" (median of 5 rounds) and its ``_spread``}``: the
    C harness (:func:`step_cost`) on the native FMU, on a native FMU whose step does nothing
    (``-DTC_NULL_STEP``) and on the pythonfmu FMU ``pythonfmu_fmu`` (with
    :func:`torsionchain.hosts.env.fmu_host_env`), and fmpy's FMU2Slave on the native and null FMUs,
    timed in turns in one process.
    """
    from ..hosts.isolated import run_isolated  # noqa: PLC0415
    from .build import build_one  # noqa: PLC0415

    n_c, n_py, n_fmpy = (100_000, 2_000, 5_000) if quick else (1_000_000, 20_000, 50_000)
    with tempfile.TemporaryDirectory(prefix="tc-native-bench-") as tmp:
        real = build_one("GearTrainFixedEnd", Path(tmp) / "real", validate=False)
        null = build_one("GearTrainFixedEnd", Path(tmp) / "null", validate=False, extra_flags=("-DTC_NULL_STEP",))
        exe = compile_step_bench(Path(tmp) / "bench")
        out = {"c_host_native_ns": step_cost(real, BENCH_INPUTS, BENCH_OUTPUTS, n_c, exe=exe),
               "c_host_null_ns": step_cost(null, BENCH_INPUTS, BENCH_OUTPUTS, n_c, exe=exe),
               "c_host_pythonfmu_ns": None, "pythonfmu_over_native": None}
        if pythonfmu_fmu is not None:
            from ..hosts.env import fmu_host_env  # noqa: PLC0415

            # alternating rounds (pythonfmu, native): the ratio is their median, with its spread
            env = fmu_host_env()
            pairs = [(step_cost(pythonfmu_fmu, BENCH_INPUTS, BENCH_OUTPUTS, n_py, env=env, exe=exe),
                      step_cost(real, BENCH_INPUTS, BENCH_OUTPUTS, n_c, exe=exe)) for _ in range(3)]
            ratios = [py / nat for py, nat in pairs]
            out["c_host_pythonfmu_ns"] = float(np.median([py for py, _ in pairs]))
            out["pythonfmu_over_native"] = float(np.median(ratios))
            out["pythonfmu_over_native_spread"] = [min(ratios), max(ratios)]
        r = run_isolated("torsionchain.native.runners:fmpy_step_cost",
                         dict(fmus=[str(real), str(null)], inputs=list(BENCH_INPUTS), outputs=list(BENCH_OUTPUTS),
                              n=n_fmpy, repeats=5))
    a, b = r["s_per_step"]
    ratios = [x / y for x, y in r["rounds"]]           # each round timed both, in turn
    out.update(fmpy_native_us=a * 1e6, fmpy_null_us=b * 1e6, fmpy_native_over_null=float(np.median(ratios)),
               fmpy_native_over_null_spread=[min(ratios), max(ratios)])
    return out


def format_native_bench(d: dict) -> str:
    """The lines ``torsionchain bench`` prints for :func:`bench_native`."""
    lines = [f"native CS step (4 inputs set, 12 outputs read), C host: {d['c_host_native_ns'] / 1e3:.3f} us "
             f"(a step that does nothing: {d['c_host_null_ns'] / 1e3:.3f} us)"]
    if d.get("c_host_pythonfmu_ns") is not None:
        lines.append(f"pythonfmu FMU in the same host: {d['c_host_pythonfmu_ns'] / 1e3:.1f} us "
                     f"= {d['pythonfmu_over_native']:.0f}x the native step")
    lines.append(f"through fmpy: native {d['fmpy_native_us']:.2f} us, null FMU {d['fmpy_null_us']:.2f} us "
                 f"= {d['fmpy_native_over_null']:.3f}x")
    return "\n".join(lines)
