"""Fault, endurance and exit-behaviour jobs for tests/test_reliability.py.

Two hosts drive the FMUs:

* **fmpy** (low-level ``fmpy.fmi2.FMU2Slave``), in a fresh Python process per job: the test calls
  :func:`run_rjob`, which runs the job through ``torsionchain.hosts.isolated.run_isolated``
  (:func:`fmu_helpers.run_pickled`); the job loads the FMU(s) through
  :class:`fmu_helpers.Instance` (a logger that records every message);
* the **C host** (``torsionchain/hosts/c/fmi2_host.c``) through :class:`CHost`, a thin layer on
  :func:`torsionchain.hosts.run_c_host` (its fault modes ``badparam``, ``nanstep``, ``lifecycle``,
  ``cycles``, ``interleave``, ``badstate``, ``drift`` print ``CHECK`` lines, see the comment at the
  top of the C file).

The job side imports only the standard library, numpy, fmpy and fmu_helpers -- never
torsionchain.

Jobs (``job["kind"]``), each on one FMU ``job["fmu"]``:

``faults``   bad parameters, NaN/inf inputs mid-run with retry, bad step sizes, lifecycle misuse,
             fmi2Reset reruns, two interleaved instances, corrupted serialized states.
``cycles``   instantiate/free cycles with VmRSS after a warm-up and at the end.
``drift``    many steps with constant inputs; outputs compared bitwise with the initial ones.
"""
from __future__ import annotations

import hashlib
import json
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from fmu_helpers import pickled, run_pickled

NAN, INF = float("nan"), float("inf")


# ============================================================================ test side: fmpy jobs
def run_rjob(job: dict, timeout: float = 300) -> dict:
    """Run ``job`` in a fresh Python process; return its result dict."""
    return run_pickled("reliability_helpers:job_entry", job, timeout)


# ============================================================================ test side: C host
@dataclass
class CHostResult:
    """A C host run as the reliability tests read it (from :func:`torsionchain.hosts.run_c_host`)."""

    returncode: int
    checks: dict = field(default_factory=dict)      # name -> (passed, detail)
    values: dict = field(default_factory=dict)      # VALUE lines: name -> float
    rows: list = field(default_factory=list)        # simulate: CSV rows (floats)
    text: str = ""
    stdout: str = ""
    stderr: str = ""

    @classmethod
    def from_response(cls, res) -> "CHostResult":
        info = res.info
        rows = [[t, *y] for t, y in zip(res.time.tolist(), res.outputs.tolist())] if res.outputs is not None \
            else [[t] for t in res.time.tolist()]
        return cls(info["returncode"], {n: (c["passed"], c["detail"]) for n, c in info["checks"].items()},
                   dict(info["values"]), rows, info["text"], info["stdout"], info["stderr"])

    def detail(self, name: str) -> dict:
        """``key=value`` pairs of a CHECK line's detail (quoted values unquoted)."""
        out, det = {}, self.checks[name][1]
        i = 0
        while i < len(det):
            eq = det.find("=", i)
            if eq < 0:
                break
            key = det[i:eq].strip()
            if det[eq + 1:eq + 2] == '"':
                end = det.find('"', eq + 2)
                while end > 0 and det[end + 1:end + 2] not in ("", " "):
                    end = det.find('"', end + 1)
                out[key] = det[eq + 2:end]
                i = end + 2
            else:
                end = det.find(" ", eq)
                end = len(det) if end < 0 else end
                out[key] = det[eq + 1:end]
                i = end + 1
        return out


class CHost:
    """The compiled C host on one extracted FMU (value references resolved by name)."""

    def __init__(self, exe, fmu, workdir):
        from torsionchain import hosts  # noqa: PLC0415
        from torsionchain.hosts.fmu_files import default_outputs, model_description  # noqa: PLC0415

        self.exe, self.fmu = Path(exe), Path(fmu)
        self.md = model_description(fmu)
        self.workdir = Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.dir = hosts.extract_fmu(fmu, tempfile.mkdtemp(prefix="fmu_", dir=self.workdir))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.outputs = default_outputs(self.md)

    def run(self, mode: str, *, stop: float = 0.01, step: float = 1e-3, params=None, inputs=None,
            outputs=None, extra=(), timeout: float = 300, logging: bool = True) -> CHostResult:
        from torsionchain import hosts  # noqa: PLC0415

        res = hosts.run_c_host(self.dir, inputs, self.outputs if outputs is None else list(outputs), stop, step,
                               parameters=params, mode=mode, extra_args=[str(a) for a in extra], host=self.exe,
                               workdir=self.workdir, logging=logging, timeout=timeout, check=False)
        return CHostResult.from_response(res)

    def set_arg(self, option: str, name: str, value: float) -> list:
        return [option, f"{self.vr[name]}={float(value)!r}"]


# ============================================================================ state bytes
MAGIC = b"TCFMUST1"


def reseal(payload: dict) -> bytes:
    """Serialize ``payload`` (the JSON dict inside a state) with a *valid* checksum, as the FMU does."""
    raw = json.dumps(payload, sort_keys=True, separators=(",", ":"), ensure_ascii=True).encode("ascii")
    return MAGIC + hashlib.sha256(raw).digest() + raw


def open_state(data: bytes) -> dict:
    return json.loads(data[len(MAGIC) + 32:].decode("ascii"))


def corrupted_states(good: bytes, foreign: bytes | None = None) -> dict:
    """Name -> bytes: raw corruptions (flips, truncations) and, with a valid checksum, semantic ones."""
    out = {}
    for pos in (0, 7, 8, 39, 40, len(good) // 2, len(good) - 1):
        b = bytearray(good)
        b[pos] ^= 0x01
        out[f"flip@{pos}"] = bytes(b)
    for cut in (len(good) - 1, len(good) // 2, 40, 8, 0):
        out[f"truncate@{cut}"] = good[:cut]
    out["extra_byte"] = good + b"}"
    out["zeros"] = bytes(len(good))
    out["garbage"] = b"hello world" * 10
    if foreign is not None:
        out["foreign_fmu"] = foreign
    p = open_state(good)
    sem = {
        "sealed_other_model": dict(p, model="GearTrainTorque" if p["model"] != "GearTrainTorque"
                                   else "GearTrainFixedEnd"),
        "sealed_other_runtime": dict(p, runtime="000000000000"),
        "sealed_version_2": dict(p, version=2),
        "sealed_bad_phase": dict(p, phase="flying"),
        "sealed_short_x": dict(p, x=p["x"][:-1]),
        "sealed_nan_x": dict(p, x=[float("nan").hex()] + p["x"][1:]),
        "sealed_inf_time": dict(p, time=float("inf").hex()),
        "sealed_negative_J0": dict(p, values=dict(p["values"], J0=(-1.0).hex())),
        "sealed_nan_c12": dict(p, values=dict(p["values"], c12=float("nan").hex())),
        "sealed_zero_rb1": dict(p, values=dict(p["values"], rb1=(0.0).hex())),
        "sealed_missing_key": {k: v for k, v in p.items() if k != "h_cache"},
        "sealed_bad_h_cache": dict(p, h_cache=[(-1e-3).hex()]),
        "sealed_not_hex": dict(p, time="one second"),
    }
    for name, d in sem.items():
        out[name] = reseal(d)
    out["sealed_not_json"] = MAGIC + hashlib.sha256(b"{not json").digest() + b"{not json"
    return out


# ============================================================================ runner side
def _instance(fmu, name="inst", logging=True):
    from fmu_helpers import Instance  # noqa: PLC0415

    return Instance(fmu, name=name, logging=logging)


def _status(inst, fn, *args):
    return inst.call(fn, *args)[0]


def _run(inst, t, inputs, names, k0, k1):
    """Steps k0 -> k1 on grid t with constant ``inputs`` (set before every step); rows after each."""
    rows = []
    for k in range(k0, k1):
        inst.set(inputs)
        st = _status(inst, "doStep", float(t[k]), float(t[k + 1] - t[k]))
        if st:
            raise RuntimeError(f"doStep {k} failed with {st}: {inst.logs[-3:]}")
        rows.append(inst.get(names))
    return rows


def _solo(fmu, t, params, inputs, names, name="solo"):
    inst = _instance(fmu, name)
    assert inst.init(params, inputs) == 0, inst.logs
    rows = [inst.get(names)] + _run(inst, t, inputs, names, 0, len(t) - 1)
    inst.fmu.terminate()
    inst.fmu.freeInstance()
    return rows


def _to_split(fmu, name, t, params, inputs, names, split):
    """A fresh instance run to ``t[split]``; ``(instance, outputs there)``."""
    inst = _instance(fmu, name)
    inst.init(params, inputs)
    _run(inst, t, inputs, names, 0, split)
    return inst, inst.get(names)


def _new_logs(inst, mark):
    return inst.logs[mark:]


def _faults_bad_params(job, fmu, t, split, params, inputs, names, u):
    """Fault battery: invalid parameters at initialization (a fresh instance each), then a healthy one."""
    bad = []
    for pname, value in job["bad_params"]:
        inst = _instance(fmu, f"bad_{pname}")
        inst.fmu.setupExperiment(startTime=0.0)
        s_set = inst.set({**params, pname: value})
        s_enter = _status(inst, "enterInitializationMode")
        inst.set(inputs)
        s_exit = _status(inst, "exitInitializationMode")
        s_step = _status(inst, "doStep", 0.0, job["step"])
        s_get, val = inst.call("getReal", [inst.vr[names[0]]])
        s_free = _status(inst, "freeInstance")
        bad.append(dict(name=pname, value=value, set=s_set, enter=s_enter, exit=s_exit, step=s_step,
                        get=s_get, get_value=None if val is None else list(val), free=s_free,
                        logs=inst.logs))
    return {"bad_params": bad, "healthy_after": _solo(fmu, t, params, inputs, names, "healthy")}


def _faults_nan(job, fmu, t, split, params, inputs, names, u):
    """Fault battery: NaN / inf inputs in the middle of a run; retry with the good input."""
    inst, at_k = _to_split(fmu, "nan", t, params, inputs, names, split)
    tries = []
    for value in (NAN, INF, -INF):
        mark = len(inst.logs)
        inst.set(inputs)
        s_set = inst.set({u: value})
        s_step = _status(inst, "doStep", float(t[split]), float(t[split + 1] - t[split]))
        with_bad = inst.get(names)          # outputs with direct feedthrough see the bad input
        inst.set(inputs)
        tries.append(dict(value=value, set=s_set, step=s_step, outputs_bad_input=with_bad,
                          outputs=inst.get(names), logs=_new_logs(inst, mark)))
    rest = _run(inst, t, inputs, names, split, len(t) - 1)
    inst.fmu.terminate()
    inst.fmu.freeInstance()
    ref = _solo(fmu, t, params, inputs, names, "undisturbed")
    return {"nan": dict(at_k=at_k, tries=tries, retry=rest, reference=ref[split + 1:], split=split)}


def _faults_steps(job, fmu, t, split, params, inputs, names, u):
    """Fault battery: step sizes 0, negative, non-finite; then a good step."""
    inst = _instance(fmu, "steps")
    inst.init(params, inputs)
    _run(inst, t, inputs, names, 0, 3)
    before = inst.get(names)
    steps = []
    for h in (0.0, -0.0, -job["step"], -1e6, NAN, INF):
        mark = len(inst.logs)
        s = _status(inst, "doStep", float(t[3]), h)
        steps.append(dict(h=h, status=s, outputs=inst.get(names), logs=_new_logs(inst, mark)))
    good = _status(inst, "doStep", float(t[3]), float(t[4] - t[3]))
    after_good = inst.get(names)
    inst.fmu.freeInstance()
    ref = _solo(fmu, t[:5], params, inputs, names, "steps_ref")
    return {"steps": dict(before=before, tries=steps, good_status=good, after_good=after_good,
                          reference=ref[4], reference_before=ref[3])}


def _faults_lifecycle(job, fmu, t, split, params, inputs, names, u):
    """Fault battery: lifecycle misuse."""
    life = {}
    inst = _instance(fmu, "early")
    mark = len(inst.logs)
    life["dostep_before_init"] = (_status(inst, "doStep", 0.0, job["step"]), _new_logs(inst, mark))
    s, val = inst.call("getReal", [inst.vr[n] for n in names])
    life["getreal_before_init"] = (s, None if val is None else list(val))
    inst.fmu.freeInstance()
    inst = _instance(fmu, "initmode")
    inst.fmu.setupExperiment(startTime=0.0)
    inst.set(params)
    inst.fmu.enterInitializationMode()
    mark = len(inst.logs)
    life["dostep_in_initialization_mode"] = (_status(inst, "doStep", 0.0, job["step"]),
                                             _new_logs(inst, mark))
    inst.set(inputs)
    life["exit_after_refused_step"] = _status(inst, "exitInitializationMode")
    _run(inst, t, inputs, names, 0, 5)
    last = inst.get(names)
    life["terminate"] = _status(inst, "terminate")
    s, val = inst.call("getReal", [inst.vr[n] for n in names])
    life["getreal_after_terminate"] = (s, None if val is None else list(val), last)
    mark = len(inst.logs)
    life["dostep_after_terminate"] = (_status(inst, "doStep", float(t[5]), job["step"]),
                                      _new_logs(inst, mark))
    s, val = inst.call("getReal", [inst.vr[n] for n in names])
    life["getreal_after_refused_step"] = (s, None if val is None else list(val))
    life["terminate_twice"] = _status(inst, "terminate")
    life["free"] = _status(inst, "freeInstance")
    return {"lifecycle": life}


def _faults_reset(job, fmu, t, split, params, inputs, names, u):
    """Fault battery: fmi2Reset: after terminate, and in the middle of a run (no terminate)."""
    inst = _instance(fmu, "reset")
    inst.init(params, inputs)
    first = [inst.get(names)] + _run(inst, t, inputs, names, 0, len(t) - 1)
    inst.fmu.terminate()
    s_reset = _status(inst, "reset")
    inst.init(params, inputs)
    second = [inst.get(names)] + _run(inst, t, inputs, names, 0, len(t) - 1)
    _run(inst, t, inputs, names, 0, split)          # (time restarts at 0: warnings only)
    s_reset_mid = _status(inst, "reset")
    inst.init(params, inputs)
    third = [inst.get(names)] + _run(inst, t, inputs, names, 0, len(t) - 1)
    inst.fmu.terminate()
    inst.fmu.freeInstance()
    return {"reset": dict(first=first, second=second, third=third, status=s_reset, status_mid=s_reset_mid)}


def _faults_interleave(job, fmu, t, split, params, inputs, names, u):
    """Fault battery: two instances interleaved vs each alone."""
    pa, ua = params, inputs
    pb, ub = dict(params, **job["params_b"]), dict(inputs, **job["inputs_b"])
    solo_a = _solo(fmu, t, pa, ua, names, "A")
    solo_b = _solo(fmu, t, pb, ub, names, "B")
    A, B = _instance(fmu, "A"), _instance(fmu, "B")
    A.init(pa, ua)
    B.init(pb, ub)
    ra, rb = [A.get(names)], [B.get(names)]
    for k in range(len(t) - 1):
        ra += _run(A, t, ua, names, k, k + 1)
        rb += _run(B, t, ub, names, k, k + 1)
    A.fmu.freeInstance()
    B.fmu.freeInstance()
    return {"interleave": dict(solo_a=solo_a, solo_b=solo_b, int_a=ra, int_b=rb)}


def _faults_badstate(job, fmu, t, split, params, inputs, names, u):
    """Fault battery: corrupted serialized states, each offered to a fresh initialized instance."""
    inst, at_k = _to_split(fmu, "state", t, params, inputs, names, split)
    good = inst.fmu.serializeFMUstate(inst.fmu.getFMUstate())
    cont = _run(inst, t, inputs, names, split, len(t) - 1)
    inst.fmu.freeInstance()
    other = _instance(job["foreign_fmu"], "other")
    other.init({}, {})
    foreign = other.fmu.serializeFMUstate(other.fmu.getFMUstate())
    other.fmu.freeInstance()
    cases = {}
    for cname, data in corrupted_states(good, foreign).items():
        inst = _instance(fmu, "bad_state")
        inst.init(params, inputs)
        mark = len(inst.logs)
        s_de, st = inst.call("deSerializeFMUstate", data)
        s_set = None
        if s_de == 0:
            s_set = _status(inst, "setFMUstate", st)
        cases[cname] = dict(deserialize=s_de, set=s_set, logs=_new_logs(inst, mark))
        inst.fmu.freeInstance()
    inst = _instance(fmu, "restore")
    inst.init(params, inputs)
    inst.fmu.setFMUstate(inst.fmu.deSerializeFMUstate(good))
    restored = inst.get(names)
    again = _run(inst, t, inputs, names, split, len(t) - 1)
    inst.fmu.freeInstance()
    return {"badstate": dict(good=good, cases=cases, at_k=at_k, restored=restored, cont=cont, again=again)}


_FAULT_SECTIONS = (_faults_bad_params, _faults_nan, _faults_steps, _faults_lifecycle, _faults_reset,
                   _faults_interleave, _faults_badstate)


def job_faults(job):
    """The whole fmpy fault battery on ``job["fmu"]`` (one section after another, one result dict)."""
    import numpy as np  # noqa: PLC0415

    ctx = dict(job=job, fmu=job["fmu"], t=[k * job["step"] for k in range(job["n_steps"] + 1)],
               split=job["n_steps"] // 2, params=dict(job.get("params", {})), inputs=dict(job["inputs"]),
               names=job["outputs"], u=job["fault_input"])
    res = {}
    for section in _FAULT_SECTIONS:
        res.update(section(**ctx))
    res["np"] = np.__version__
    return res


def _rss_kb() -> int:
    with open("/proc/self/status") as f:
        for ln in f:
            if ln.startswith("VmRSS:"):
                return int(ln.split()[1])
    return -1


def job_cycles(job):
    import gc  # noqa: PLC0415

    from fmpy.fmi2 import FMU2Slave  # noqa: PLC0415

    inst = _instance(job["fmu"], "first", logging=False)
    inst.init({}, {})
    inst.fmu.terminate()
    inst.fmu.freeInstance()
    fmu2 = FMU2Slave(guid=inst.md.guid, unzipDirectory=inst.dir,
                     modelIdentifier=inst.md.coSimulation.modelIdentifier, instanceName="cycle")
    full = job.get("full", False)

    def cycle():
        fmu2.instantiate(loggingOn=False)
        if full:
            fmu2.setupExperiment(startTime=0.0)
            fmu2.enterInitializationMode()
            fmu2.exitInitializationMode()
            fmu2.doStep(0.0, 1e-3)
            fmu2.terminate()
        fmu2.freeInstance()

    for _ in range(job["warmup"]):
        cycle()
    gc.collect()
    r1 = _rss_kb()
    trace = []
    for i in range(job["cycles"]):
        cycle()
        if (i + 1) % max(1, job["cycles"] // 10) == 0:
            trace.append(_rss_kb() - r1)
    gc.collect()
    r2 = _rss_kb()
    return {"rss_warm_kb": r1, "rss_end_kb": r2, "growth_kb": r2 - r1, "trace_kb": trace,
            "cycles": job["cycles"], "warmup": job["warmup"]}


def job_drift(job):
    import time  # noqa: PLC0415

    inst = _instance(job["fmu"], "drift", logging=True)
    inputs, names = job.get("inputs", {}), job["outputs"]
    assert inst.init(job.get("params", {}), inputs) == 0, inst.logs
    ref = inst.get(names)
    h, n, every = job["step"], job["n_steps"], job.get("every", 1)
    vrs = [inst.vr[x] for x in names]
    step, get = inst.fmu.doStep, inst.fmu.getReal
    dev = [0.0] * len(names)
    differing, first, samples = 0, -1, 0
    t0 = time.perf_counter()
    for k in range(n):
        if inputs:
            inst.set(inputs)
        step(k * h, (k + 1) * h - k * h)
        if (k + 1) % every == 0 or k + 1 == n:
            row = list(get(vrs))
            samples += 1
            if row != ref:
                differing += 1
                first = k + 1 if first < 0 else first
                dev = [max(d, abs(a - b)) for d, a, b in zip(dev, row, ref)]
    wall = time.perf_counter() - t0
    last = list(get(vrs))
    inst.fmu.terminate()
    inst.fmu.freeInstance()
    return {"ref": ref, "last": last, "dev": dict(zip(names, dev)), "differing": differing,
            "first": first, "samples": samples, "wall_s": wall, "warnings": [m for m in inst.logs if m[1] >= 1]}


def run(job: dict) -> dict:
    """Do ``job`` in this process (the FMU's process)."""
    return {"faults": job_faults, "cycles": job_cycles, "drift": job_drift}[job["kind"]](job)


def job_entry(spec: dict, workdir: str) -> dict:
    """The ``run_isolated`` entry of :func:`run_rjob`."""
    return pickled(run, spec, workdir)
