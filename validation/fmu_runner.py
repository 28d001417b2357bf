"""Run an FMU with fmpy in a fresh subprocess and return its outputs.

pythonfmu FMUs share one interpreter per process, an FMU rebuilt inside one
process runs its old code, and the heap can be corrupted at interpreter exit
after an FMU was loaded.  So every simulation runs in its own child process,
which writes its results to an ``.npz`` file, flushes and ends with
``os._exit``.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["FMURun", "run_fmu"]

_CHILD = r"""
import json, os, sys
import numpy as np
from fmpy import simulate_fmu
spec = json.load(open(sys.argv[1]))
inp = None
if spec["inputs"]:
    names = ["time"] + list(spec["inputs"])
    data = np.load(spec["input_file"])
    inp = np.zeros(data["time"].size, dtype=[(n, np.float64) for n in names])
    for n in names:
        inp[n] = data[n]
res = simulate_fmu(spec["fmu"], start_time=0.0, stop_time=spec["stop_time"],
                   output_interval=spec["step"], start_values=spec["start_values"],
                   input=inp, output=spec["outputs"], fmi_type="CoSimulation",
                   validate=False)
np.savez(spec["out"], time=res["time"], **{n: res[n] for n in spec["outputs"]})
sys.stdout.flush(); sys.stderr.flush()
os._exit(0)
"""


@dataclass
class FMURun:
    """Outputs of one FMU run: ``time`` and ``outputs[name]``; ``wall_time_s`` of the child."""

    time: np.ndarray
    outputs: dict
    wall_time_s: float


def run_fmu(fmu, stop_time: float, step: float, outputs, start_values=None, inputs=None,
            timeout: float = 600.0) -> FMURun:
    """Simulate ``fmu`` with fmpy in a fresh process.

    ``inputs`` is ``{"time": t, name: values, ...}`` (sampled; fmpy sets them at every
    communication point).  ``step`` is both the output interval and the communication step.
    """
    with tempfile.TemporaryDirectory(prefix="tc_fmu_") as tmp:
        tmp = Path(tmp)
        spec = {"fmu": str(fmu), "stop_time": float(stop_time), "step": float(step),
                "outputs": list(outputs), "start_values": dict(start_values or {}),
                "inputs": [k for k in (inputs or {}) if k != "time"], "out": str(tmp / "out.npz"),
                "input_file": str(tmp / "in.npz")}
        if inputs:
            np.savez(tmp / "in.npz", **{k: np.asarray(v, float) for k, v in inputs.items()})
        (tmp / "spec.json").write_text(json.dumps(spec))
        (tmp / "child.py").write_text(_CHILD)
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, str(tmp / "child.py"), str(tmp / "spec.json")],
                              capture_output=True, text=True, timeout=timeout,
                              env={**os.environ, "PYTHONUNBUFFERED": "1"})
        wall = time.perf_counter() - t0
        if proc.returncode != 0 or not (tmp / "out.npz").exists():
            raise RuntimeError(f"FMU run failed (exit {proc.returncode}): {proc.stderr[-2000:]}")
        d = np.load(tmp / "out.npz")
        return FMURun(d["time"].copy(), {n: d[n].copy() for n in outputs}, wall)
