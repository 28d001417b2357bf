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
    _run(inst, [t[-1] + x for x in t], inputs, names, 0, split)     # on from the end, then reset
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
    return {"faults": job_faults, "cycles": job_cycles, "drift": job_drift,
            "hostile": job_hostile}[job["kind"]](job)


def job_entry(spec: dict, workdir: str) -> dict:
    """The ``run_isolated`` entry of :func:`run_rjob`."""
    return pickled(run, spec, workdir)


# ============================================================================ hostile master
# One case per process (``job["case"]``), on any FMU (pythonfmu or native): the results are
# statuses, values and logs; the tests decide.  The job side still imports no torsionchain.
def _vr(inst, names):
    return [inst.vr[n] for n in names]


def _h17_bystander(job):
    """Item 1: instance A gets corrupted bytes to deserialize; bystander B is freed right after (its
    next call), bystander C steps on and is freed."""
    fmu, log = job["fmu"], job.get("logging", True)
    A, B, C = _instance(fmu, "A", log), _instance(fmu, "B", log), _instance(fmu, "C", log)
    for inst in (A, B, C):
        inst.init({}, {})
    sA, _ = A.call("deSerializeFMUstate", b"TCFMUST1" + bytes(40) + b"not a state")
    sfB = _status(B, "freeInstance")
    sC = _status(C, "doStep", 0.0, 1e-3)
    sC2 = _status(C, "doStep", 1e-3, 1e-3)
    out = C.get(job["outputs"])
    sfC = _status(C, "freeInstance")
    sfA = _status(A, "freeInstance")
    return {"A": sA, "C_steps": [sC, sC2], "C_out": out, "free": [sfA, sfB, sfC], "logs_A": A.logs,
            "logs_B": B.logs, "logs_C": C.logs}


def _h17_free_twice(job):
    """Item 3a: fmi2FreeInstance twice on one instance, then a new instance runs."""
    inst = _instance(job["fmu"], "twice")
    inst.init({}, {})
    comp = inst.fmu.component
    inst.fmu.fmi2FreeInstance(comp)
    inst.fmu.fmi2FreeInstance(comp)
    new = _instance(job["fmu"], "after")
    new.init({}, {})
    return {"step_after": _status(new, "doStep", 0.0, 1e-3)}


def _h17_free_state(job):
    """Item 3b: fmi2FreeFMUstate sets the handle to NULL; freeing the NULL handle again is a no-op and
    another live state still restores."""
    inst = _instance(job["fmu"], "states")
    inst.init({}, job.get("inputs", {}))
    names = job["outputs"]
    keep = inst.fmu.getFMUstate()
    at0 = inst.get(names)
    _status(inst, "doStep", 0.0, 1e-3)
    s = inst.fmu.getFMUstate()
    inst.fmu.freeFMUstate(s)
    nulled = s.value is None
    if nulled:                                  # only a NULL handle is freed twice (else: a double free)
        inst.fmu.freeFMUstate(s)
    st = _status(inst, "setFMUstate", keep)
    return {"nulled": nulled, "set_keep": st, "restored": inst.get(names), "at0": at0}


def _h17_getstate_update(job):
    """Item 3c: fmi2GetFMUstate with a non-NULL handle updates that state (no new allocation)."""
    from ctypes import byref  # noqa: PLC0415

    inst = _instance(job["fmu"], "update", logging=False)
    inst.init({}, job.get("inputs", {}))
    names = job["outputs"]
    s = inst.fmu.getFMUstate()
    first = s.value
    _status(inst, "doStep", 0.0, 1e-3)
    after = inst.get(names)
    st = inst.fmu.fmi2GetFMUstate(inst.fmu.component, byref(s))
    same = s.value == first
    _status(inst, "doStep", 1e-3, 1e-3)
    inst.fmu.setFMUstate(s)
    restored = inst.get(names)
    n = job.get("calls", 2000)
    r0 = _rss_kb()
    for _ in range(n):
        inst.fmu.fmi2GetFMUstate(inst.fmu.component, byref(s))
    growth = _rss_kb() - r0
    return {"status": int(st), "same_handle": same, "after": after, "restored": restored,
            "growth_kb": growth, "calls": n}


def _h17_time(job):
    """Item 8: a repeated and a gapped currentCommunicationPoint."""
    inst = _instance(job["fmu"], "time")
    ins = job.get("inputs", {})
    inst.init({}, ins)
    names, h = job["outputs"], 1e-3
    inst.set(ins)
    ok1 = _status(inst, "doStep", 0.0, h)
    after1 = inst.get(names)
    res = {}
    for what, t in (("repeated", 0.0), ("gapped", 2 * h), ("backwards", -h)):
        mark = len(inst.logs)
        inst.set(ins)
        res[what] = dict(status=_status(inst, "doStep", t, h), outputs=inst.get(names), logs=inst.logs[mark:])
    inst.set(ins)
    ok2 = _status(inst, "doStep", h, h)
    return {"first": ok1, "after1": after1, "cases": res, "good": ok2, "after2": inst.get(names)}


def _h17_sequence(job):
    """Item 9: calling-sequence violations, each on a fresh instance; status and what it logged."""
    fmu = job["fmu"]
    out = {}

    def rec(name, inst, fn, *args):
        mark = len(inst.logs)
        out[name] = dict(status=_status(inst, fn, *args), logs=inst.logs[mark:])

    inst = _instance(fmu, "exit_without_enter")
    inst.fmu.setupExperiment(startTime=0.0)
    rec("exit_without_enter", inst, "exitInitializationMode")
    inst = _instance(fmu, "enter_twice")
    inst.fmu.setupExperiment(startTime=0.0)
    inst.fmu.enterInitializationMode()
    rec("enter_twice", inst, "enterInitializationMode")
    inst = _instance(fmu, "exit_twice")
    inst.init({}, {})
    rec("exit_twice", inst, "exitInitializationMode")
    inst = _instance(fmu, "set_fixed")
    inst.init({}, {})
    rec("set_fixed_after_init", inst, "setReal", [inst.vr[job["parameter"]]], [1.5])
    inst = _instance(fmu, "set_output")
    inst.init({}, {})
    rec("set_output", inst, "setReal", [inst.vr[job["outputs"][0]]], [1.5])
    # a recoverable Discard, then fmi2GetBooleanStatus(fmi2Terminated)
    inst = _instance(fmu, "discard")
    inst.init({}, {})
    s_discard = _status(inst, "doStep", 0.0, -1.0)
    s_bool, value = inst.call("getBooleanStatus", 3)
    s_retry = _status(inst, "doStep", 0.0, 1e-3)
    out["terminated_after_discard"] = dict(discard=s_discard, status=s_bool, value=value, retry=s_retry)
    return out


def _h17_instantiate(job):
    """Item 9: a wrong GUID, and fmuType ModelExchange for a Co-Simulation-only FMU: NULL + a message."""
    from fmpy.fmi2 import FMU2Slave  # noqa: PLC0415

    ok = _instance(job["fmu"], "good")
    md, res = ok.md, {}
    from ctypes import byref  # noqa: PLC0415
    from pathlib import Path  # noqa: PLC0415

    uri = Path(ok.dir, "resources").as_uri().encode()
    for what in ("guid",) + (("fmutype",) if md.modelExchange is None else ()):   # CS-only: ME is wrong
        fmu2 = FMU2Slave(guid=md.guid, unzipDirectory=ok.dir, modelIdentifier=md.coSimulation.modelIdentifier,
                         instanceName=what)
        mark = len(ok.logs)
        guid = "{00000000-0000-0000-0000-000000000000}" if what == "guid" else md.guid
        kind = 0 if what == "fmutype" else 1          # fmi2ModelExchange / fmi2CoSimulation
        comp = fmu2.fmi2Instantiate(what.encode(), kind, guid.encode(), uri, byref(ok._cb), 0, 1)
        res[what] = dict(null=comp is None, logs=ok.logs[mark:])
    return res


def _h17_warnings(job):
    """Item 12: inputs that overflow inside the FMU; what reaches the log (stderr is the test's)."""
    inst = _instance(job["fmu"], "warn")
    inst.init(job.get("params", {}), job.get("inputs", {}))
    st = [_status(inst, "doStep", 0.0, 1e-3)]
    inst.call("getReal", _vr(inst, job["outputs"]))
    st.append(_status(inst, "doStep", 1e-3, 1e-3))
    inst.call("getReal", _vr(inst, job["outputs"]))
    return {"statuses": st, "logs": inst.logs}


def _h17_step(job):
    """Items 6, 7: one instance with ``params`` and ``inputs`` stepped over ``t``; outputs after each."""
    inst = _instance(job["fmu"], "step")
    mark = 0
    init = inst.init(job.get("params", {}), job.get("inputs", {}))
    init_logs = inst.logs[mark:]
    rows, sts = [], []
    if init == 0:
        rows.append(inst.get(job["outputs"]))
        t = job["t"]
        for k in range(len(t) - 1):
            inst.set(job.get("inputs", {}))
            st = _status(inst, "doStep", float(t[k]), float(t[k + 1] - t[k]))
            sts.append(st)
            if st:
                break
            rows.append(inst.get(job["outputs"]))
    return {"init": init, "init_logs": init_logs, "statuses": sts, "rows": rows, "logs": inst.logs}


def _h17_fatal_leak(job):
    """Item 4: fatal -> reset cycles (an invalid parameter at fmi2ExitInitializationMode); VmRSS."""
    import gc  # noqa: PLC0415

    inst = _instance(job["fmu"], "fatal", logging=False)

    def cycle():
        inst.call("reset")
        inst.fmu.setupExperiment(startTime=0.0)
        inst.set({job["parameter"]: job["value"]})
        inst.call("enterInitializationMode")
        return inst.call("exitInitializationMode")[0]

    sts = [cycle() for _ in range(job["warmup"])]
    gc.collect()
    r1 = _rss_kb()
    sts += [cycle() for _ in range(job["cycles"])]
    gc.collect()
    r2 = _rss_kb()
    return {"growth_kb": r2 - r1, "cycles": job["cycles"], "statuses": sorted(set(int(s) for s in sts))}


def _status_after_discards(job):
    """What a master reads after a Discard: ``job["n_steps"]`` good steps of ``job["step"]``, then
    refused steps (a repeated and a gapped currentCommunicationPoint, a step size < 0), each with the
    status, the messages it logged, fmi2GetRealStatus(fmi2LastSuccessfulTime) and
    fmi2GetBooleanStatus(fmi2Terminated); then a good step and the same two; then fmi2Instantiate
    with a wrong GUID and with ``job["other_fmu"]``'s GUID (NULL or not, and the messages)."""
    from ctypes import byref  # noqa: PLC0415
    from pathlib import Path  # noqa: PLC0415

    from fmpy import read_model_description  # noqa: PLC0415
    from fmpy.fmi2 import FMU2Slave  # noqa: PLC0415

    inst = _instance(job["fmu"], "status")
    init = inst.init({}, {})
    h, n = job["step"], job["n_steps"]
    good = [_status(inst, "doStep", k * h, h) for k in range(n)]
    t_end = (n - 1) * h + h                       # the FMU's time: the last point plus the last step

    def ask(what, t, step):
        mark = len(inst.logs)
        st = _status(inst, "doStep", t, step)
        return dict(what=what, t=t, h=step, status=st, logs=inst.logs[mark:],
                    last=inst.call("getRealStatus", 2), terminated=inst.call("getBooleanStatus", 3))

    refused = [ask("repeated", t_end - h, h), ask("gapped", t_end + h, h), ask("negative step", t_end, -h)]
    after = ask("good", t_end, h)
    md, res = inst.md, {}
    uri = Path(inst.dir, "resources").as_uri().encode()
    for what, guid in (("wrong", "{00000000-0000-0000-0000-000000000000}"),
                       ("other model's", read_model_description(job["other_fmu"]).guid)):
        fmu2 = FMU2Slave(guid=md.guid, unzipDirectory=inst.dir, modelIdentifier=md.coSimulation.modelIdentifier,
                         instanceName="guid")
        mark = len(inst.logs)
        comp = fmu2.fmi2Instantiate(b"guid", 1, guid.encode(), uri, byref(inst._cb), 0, 1)
        res[what] = dict(guid=guid, null=comp is None, logs=inst.logs[mark:])
    return {"init": init, "good": good, "t_end": t_end, "refused": refused, "after": after,
            "own_guid": md.guid, "instantiate": res}


def _memory_cycles(job):
    """What ``job["cycles"]`` cycles leave in memory, after ``job["warmup"]`` cycles.

    A cycle (``job["cycle"]``): ``"full"`` -- fmi2Instantiate (logging off), setup, initialization,
    a good step, a refused step (a negative step size, its reason logged), terminate, free;
    ``"fatal_reset"`` -- fmi2Reset of one instance, ``J0 = -1``, initialization (refused: fmi2Fatal
    or fmi2Error).  With ``job["trace"]``, tracemalloc runs over the measured cycles and the growth
    is split by where it was allocated: in the FMU's own Python (its resources folder), or elsewhere
    (pythonfmu's C++ wrapper, the host); without, VmRSS only (tracemalloc's own records grow it).
    Works on any FMU (a native one allocates no Python).
    """
    import gc  # noqa: PLC0415
    import tracemalloc  # noqa: PLC0415

    from fmpy.fmi1 import FMICallException  # noqa: PLC0415
    from fmpy.fmi2 import FMU2Slave  # noqa: PLC0415

    first = _instance(job["fmu"], "first", logging=False)
    md = first.md
    fmu2 = FMU2Slave(guid=md.guid, unzipDirectory=first.dir, modelIdentifier=md.coSimulation.modelIdentifier,
                     instanceName="cycle")
    statuses = set()

    def call(fn, *args):
        try:
            getattr(fmu2, fn)(*args)
            return 0
        except FMICallException as e:
            return int(e.status)

    def full():
        fmu2.instantiate(loggingOn=False)
        fmu2.setupExperiment(startTime=0.0)
        fmu2.enterInitializationMode()
        fmu2.exitInitializationMode()
        statuses.update((call("doStep", 0.0, 1e-3), call("doStep", 1e-3, -1e-3)))
        fmu2.terminate()
        fmu2.fmi2FreeInstance(fmu2.component)     # (fmpy's freeInstance also unloads the library)

    if job["cycle"] == "fatal_reset":
        fmu2.instantiate(loggingOn=False)

    def fatal_reset():
        fmu2.reset()
        fmu2.setupExperiment(startTime=0.0)
        fmu2.setReal([first.vr["J0"]], [-1.0])
        fmu2.enterInitializationMode()
        statuses.add(call("exitInitializationMode"))

    cycle = {"full": full, "fatal_reset": fatal_reset}[job["cycle"]]
    for _ in range(job["warmup"]):
        cycle()
    gc.collect()
    if job.get("trace"):
        tracemalloc.start(16)
        before = tracemalloc.take_snapshot()
    r1 = _rss_kb()
    for _ in range(job["cycles"]):
        cycle()
    gc.collect()
    r2 = _rss_kb()
    res = {"rss_growth_kb": r2 - r1, "cycles": job["cycles"], "statuses": sorted(statuses)}
    if job.get("trace"):
        after = tracemalloc.take_snapshot()
        tracemalloc.stop()
        resources = Path(first.dir, "resources")
        entry = Path(resources, "slavemodule.txt")       # pythonfmu compiles the entry module under its name
        entry = entry.read_text().strip() if entry.is_file() else None
        own = other = 0
        top = []
        for st in after.compare_to(before, "traceback"):
            mine = any(f.filename.startswith(str(resources)) or f.filename == entry for f in st.traceback)
            if mine:
                own += st.size_diff
                if st.size_diff > 0:
                    top.append([st.size_diff, [f"{Path(f.filename).name}:{f.lineno}" for f in st.traceback][-4:]])
            else:
                other += st.size_diff
        res.update(fmu_python_bytes=own, other_bytes=other, top=sorted(top, reverse=True)[:5])
    return res


_H17 = {"bystander": _h17_bystander, "free_twice": _h17_free_twice, "free_state": _h17_free_state,
        "getstate_update": _h17_getstate_update, "time": _h17_time, "sequence": _h17_sequence,
        "instantiate": _h17_instantiate, "warnings": _h17_warnings, "step": _h17_step,
        "fatal_leak": _h17_fatal_leak, "status": _status_after_discards,
        "memory": _memory_cycles}


def job_hostile(job):
    """One hostile-master case ``job["case"]`` (see the ``_h17_*`` functions)."""
    return _H17[job["case"]](job)


# ============================================================================ test side: references
def reduced_four_mass(p: dict) -> tuple:
    """``(J*, c*, b*, i12)`` of a four-mass train on the motor axis, written out here (eq 3):
    J2/i^2, J3/i^2, c12 rb1^2, c23/i^2 (and the same for the dampings), i = rb2/rb1."""
    i = p["rb2"] / p["rb1"]
    J = [p["J0"], p["J1"], p["J2"] / i**2, p["J3"] / i**2]
    c = [p["c01"], p["c12"] * p["rb1"] ** 2, p["c23"] / i**2]
    b = [p["b01"], p["b12"] * p["rb1"] ** 2, p["b23"] / i**2]
    return J, c, b, i


def mp_fixed_end_steps(p: dict, eps0: float, Mc: float, h: float, n: int, dps: int = 60):
    """``n`` steps of ``h`` from rest of the fixed-end chain (eq 13) with held ``eps0``, ``Mc``, in
    ``dps``-digit arithmetic (mpmath's expm of the augmented matrix [A, Bu; 0, 0]); rows
    ``(theta1..3, dtheta1..3)`` as floats."""
    import mpmath as mp  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    with mp.workdps(dps):
        J, c, b, i = (list(map(mp.mpf, v)) if isinstance(v, list) else mp.mpf(v)
                      for v in reduced_four_mass(p))

        def tri(k):                          # fixed-end stiffness/damping (body 0 held)
            K = mp.zeros(3, 3)
            K[0, 0] += k[0]
            for s in (1, 2):
                K[s - 1, s - 1] += k[s]
                K[s, s] += k[s]
                K[s - 1, s] -= k[s]
                K[s, s - 1] -= k[s]
            return K

        K, B = tri(c), tri(b)
        A = mp.zeros(7, 7)
        for r in range(3):
            A[r, 3 + r] = 1
            for q in range(3):
                A[3 + r, q] = -K[r, q] / J[r + 1]
                A[3 + r, 3 + q] = -B[r, q] / J[r + 1]
            A[3 + r, 6] = (-J[r + 1] * mp.mpf(eps0) + (mp.mpf(Mc) / i if r == 2 else 0)) / J[r + 1]
        E = mp.expm(A * mp.mpf(h))
        x = mp.matrix([0] * 6 + [1])
        rows = []
        for _ in range(n):
            x = E * x
            rows.append([float(x[k]) for k in range(6)])
    return np.array(rows)


def static_deflection(p: dict, Mc: float):
    """The static deformation ``theta`` (motor axis) of the fixed-end chain under ``Mc`` on body 3:
    springs in series, ``theta_s = M3 sum_{r <= s} 1/c_r`` with ``M3 = Mc/i12`` (eq 14 at rest)."""
    J, c, b, i = reduced_four_mass(p)
    M3 = Mc / i
    out, acc = [], 0.0
    for cs in c:
        acc += 1.0 / cs
        out.append(M3 * acc)
    return out
