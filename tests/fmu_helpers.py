"""Run the torsionchain FMUs with fmpy in fresh processes.

pythonfmu 0.7.0 can corrupt the heap at interpreter exit after an FMU was loaded,
FMUs rebuilt in one process silently run the old code, and all FMUs of a process
share one interpreter.  So every FMU run of the tests happens in a fresh process:
the test calls :func:`run_job`, which runs the job through
:func:`torsionchain.hosts.isolated.run_isolated` (:func:`run_pickled`: the job and its
result travel pickled, they hold bytes and arrays).  The job loads the FMU(s) with
fmpy's low-level ``FMU2Slave`` and does its work; the job side imports only the
standard library, numpy and fmpy -- never torsionchain -- so it also runs where
torsionchain is not importable: with ``isolated=True`` this file itself is the
script (``python -S`` with only site-packages on PYTHONPATH, no ``.pth`` processing,
hence no editable torsionchain), and :func:`main` ends it with ``os._exit``.

Jobs (``job["kind"]``):

``simulate``  fixed grid ``t``; inputs ``U[name][k]`` are set at ``t[k]`` (after an event: the value
              the next step holds), outputs are read after that; returns ``out[name]`` over ``t``.
``state``     simulate to ``t[split]``, fmi2GetFMUstate + serialize, run on (A), fmi2SetFMUstate,
              run on again (B), deserialize the bytes and set them, run on (C).
``restore``   fresh instance: deserialize ``bytes``, set, run on from ``t[split]`` (D).
``lockstep``  several instances (any FMUs) stepped interleaved on one grid.
``actions``   a list of single FMI calls, each with its status (for error handling).
``fmpy``      ``fmpy.simulate_fmu`` itself, optionally with an input CSV.
"""
from __future__ import annotations

import base64
import os
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent


# ============================================================================ test side
def run_pickled(target: str, job: dict, timeout: float = 300) -> dict:
    """Run ``target`` (``"module:function"`` of a tests module, see :func:`pickled`) on ``job``
    through ``run_isolated``; return its result dict with the child's ``stdout``/``stderr``."""
    from torsionchain.hosts.isolated import PACKAGE_PARENT, run_isolated  # noqa: PLC0415

    path = [PACKAGE_PARENT, str(HERE)] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else [])
    out = run_isolated(target, {"job": "job.pkl"}, timeout=timeout, prefix="tc-fmu-job-",
                       env={"PYTHONPATH": os.pathsep.join(path)}, files={"job.pkl": pickle.dumps(job)})
    res = pickle.loads(base64.b64decode(out["pickle"]))
    res["stdout"], res["stderr"], res["returncode"] = out["stdout"], out["stderr"], 0
    return res


def pickled(run, spec: dict, workdir: str) -> dict:
    """The child side of :func:`run_pickled`: ``run(job)`` on the pickled job, its result pickled."""
    job = pickle.loads(Path(workdir, spec["job"]).read_bytes())
    return {"pickle": base64.b64encode(pickle.dumps(run(job))).decode("ascii")}


def run_job(job: dict, timeout: float = 240, isolated: bool = False) -> dict:
    """Run ``job`` in a fresh Python process; return its result dict (raises on failure)."""
    if not isolated:
        return run_pickled("fmu_helpers:job_entry", job, timeout)
    import sysconfig  # noqa: PLC0415

    with tempfile.TemporaryDirectory(prefix="tc-fmu-job-") as d:
        jf, rf = Path(d) / "job.pkl", Path(d) / "result.pkl"
        jf.write_bytes(pickle.dumps(job))
        env = dict(os.environ, PYTHONPATH=sysconfig.get_paths()["purelib"], PYTHONNOUSERSITE="1")
        proc = subprocess.run([sys.executable, "-S", str(Path(__file__).resolve()), str(jf), str(rf)],
                              capture_output=True, text=True, timeout=timeout, env=env, cwd=d)
        if proc.returncode != 0 or not rf.exists():
            raise RuntimeError(f"FMU job {job.get('kind')} failed (exit {proc.returncode})\n"
                               f"--- stdout ---\n{proc.stdout[-3000:]}\n--- stderr ---\n{proc.stderr[-6000:]}")
        res = pickle.loads(rf.read_bytes())
        res["stdout"], res["stderr"] = proc.stdout, proc.stderr
        return res


# ============================================================================ runner side
class Instance:
    """One FMU instance through fmpy's FMU2Slave, with a logger that records every message."""

    _extracted: dict = {}

    def __init__(self, fmu: str, name: str = "inst", logging: bool = True, categories=None):
        from ctypes import c_void_p  # noqa: PLC0415

        from fmpy import extract, read_model_description  # noqa: PLC0415
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE  # noqa: PLC0415
        from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE  # noqa: PLC0415
        from fmpy import calloc, free  # noqa: PLC0415

        self.md = read_model_description(fmu)
        if fmu not in Instance._extracted:
            Instance._extracted[fmu] = extract(fmu)
        self.dir = Instance._extracted[fmu]
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.integer = {v.name for v in self.md.modelVariables if v.type == "Integer"}
        self.name = name
        self.logs = []

        # fmpy callbacks written out here, not torsionchain.hosts.fmi2_callbacks: this runner
        # also runs where torsionchain is not importable (the bundled-runtime test)
        def logger(env, inst, status, category, message):
            self.logs.append((inst.decode() if inst else "", int(status),
                              category.decode() if category else "", message.decode()))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        cb.componentEnvironment = c_void_p(None)
        self._cb = cb
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=cb, loggingOn=logging)
        if categories is not None:
            self.fmu.setDebugLogging(True, list(categories))

    def call(self, fn: str, *args):
        """``(status, value)``; status 0 unless fmpy raised FMICallException."""
        from fmpy.fmi1 import FMICallException  # noqa: PLC0415

        try:
            return 0, getattr(self.fmu, fn)(*args)
        except FMICallException as e:
            return int(e.status), None

    def set(self, values: dict) -> int:
        if not values:
            return 0
        names = list(values)
        return self.call("setReal", [self.vr[n] for n in names], [float(values[n]) for n in names])[0]

    def get(self, names) -> list:
        """The values of ``names`` (Reals by fmi2GetReal, Integers by fmi2GetInteger), in order."""
        out = {}
        for fn, group in (("getReal", [n for n in names if n not in self.integer]),
                          ("getInteger", [n for n in names if n in self.integer])):
            if not group:
                continue
            st, val = self.call(fn, [self.vr[n] for n in group])
            if st:
                raise RuntimeError(f"{fn} failed with status {st}")
            out.update(zip(group, val))
        return [out[n] for n in names]

    def init(self, params=None, inputs=None, start: float = 0.0) -> int:
        self.fmu.setupExperiment(startTime=start)
        self.set(params or {})
        self.fmu.enterInitializationMode()
        self.set(inputs or {})
        return self.call("exitInitializationMode")[0]

    def outputs(self):
        return [v.name for v in self.md.modelVariables if v.causality == "output"]


def _row(U: dict, k: int) -> dict:
    return {n: U[n][k] for n in U}


def _sim(inst: Instance, t, U, names, k0: int, k1: int, out: dict):
    """Steps k0 -> k1 (inputs of row k set before stepping from t[k]); append outputs after each."""
    import numpy as np  # noqa: PLC0415

    statuses = []
    for k in range(k0, k1):
        st, _ = inst.call("doStep", float(t[k]), float(t[k + 1] - t[k]))
        statuses.append(st)
        if st:
            break
        inst.set(_row(U, k + 1))
        for n, v in zip(names, inst.get(names)):
            out.setdefault(n, []).append(v)
    return {n: np.array(v) for n, v in out.items()}, statuses


def job_simulate(job):
    import numpy as np  # noqa: PLC0415

    inst = Instance(job["fmu"], logging=job.get("logging", True))
    t, U = np.asarray(job["t"], float), job.get("inputs", {})
    names = job.get("outputs") or inst.outputs()
    st = inst.init(job.get("params"), _row(U, 0), start=float(t[0]))
    out = {n: [v] for n, v in zip(names, inst.get(names))}
    res, statuses = _sim(inst, t, U, names, 0, t.size - 1, out)
    inst.fmu.terminate()
    inst.fmu.freeInstance()
    return {"init_status": st, "out": res, "statuses": statuses, "logs": inst.logs}


def job_state(job):
    import numpy as np  # noqa: PLC0415

    inst = Instance(job["fmu"])
    t, U = np.asarray(job["t"], float), job.get("inputs", {})
    names = job.get("outputs") or inst.outputs()
    k = int(job["split"])
    inst.init(job.get("params"), _row(U, 0), start=float(t[0]))
    _sim(inst, t, U, names, 0, k, {})
    at_k = inst.get(names)
    state = inst.fmu.getFMUstate()
    data = inst.fmu.serializeFMUstate(state)
    A, _ = _sim(inst, t, U, names, k, t.size - 1, {})
    inst.fmu.setFMUstate(state)
    restored = inst.get(names)          # held inputs are part of the state
    B, _ = _sim(inst, t, U, names, k, t.size - 1, {})
    state2 = inst.fmu.deSerializeFMUstate(data)
    data2 = inst.fmu.serializeFMUstate(state2)
    inst.fmu.setFMUstate(state2)
    C, _ = _sim(inst, t, U, names, k, t.size - 1, {})
    inst.fmu.freeFMUstate(state)
    inst.fmu.freeFMUstate(state2)
    inst.fmu.terminate()
    inst.fmu.freeInstance()
    return {"at_k": at_k, "restored": restored, "A": A, "B": B, "C": C, "bytes": data,
            "bytes_again": data2, "logs": inst.logs}


def job_restore(job):
    import numpy as np  # noqa: PLC0415

    inst = Instance(job["fmu"])
    t, U = np.asarray(job["t"], float), job.get("inputs", {})
    names = job.get("outputs") or inst.outputs()
    k = int(job["split"])
    inst.init(None, _row(U, 0), start=float(t[0]))     # default parameters: the state brings its own
    state = inst.fmu.deSerializeFMUstate(job["bytes"])
    inst.fmu.setFMUstate(state)
    restored = inst.get(names)
    D, _ = _sim(inst, t, U, names, k, t.size - 1, {})
    inst.fmu.freeFMUstate(state)
    inst.fmu.freeInstance()
    return {"restored": restored, "D": D, "logs": inst.logs}


def job_lockstep(job):
    import numpy as np  # noqa: PLC0415

    t = np.asarray(job["t"], float)
    insts, outs, names = [], [], []
    for i, spec in enumerate(job["instances"]):
        inst = Instance(spec["fmu"], name=f"i{i}")
        U = spec.get("inputs", {})
        nm = spec.get("outputs") or inst.outputs()
        inst.init(spec.get("params"), _row(U, 0), start=float(t[0]))
        insts.append((inst, U))
        names.append(nm)
        outs.append({n: [v] for n, v in zip(nm, inst.get(nm))})
    for k in range(t.size - 1):
        for (inst, U), nm, out in zip(insts, names, outs):
            st, _ = inst.call("doStep", float(t[k]), float(t[k + 1] - t[k]))
            assert st == 0, st
            inst.set(_row(U, k + 1))
            for n, v in zip(nm, inst.get(nm)):
                out[n].append(v)
    res = [{n: np.array(v) for n, v in out.items()} for out in outs]
    for inst, _ in insts:
        inst.fmu.freeInstance()
    return {"out": res}


def job_actions(job):
    """``job["cases"]``: lists of actions on a fresh instance each; every action's status is recorded.

    Actions: ``["init", params, inputs]``, ``["set", {name: value}]``, ``["get", [names]]``,
    ``["step", t, h]``, ``["getvr", [vr...]]``, ``["setvr", [vr...], [values]]``,
    ``["serialize"]`` (keeps the bytes), ``["deserialize", bytes]``, ``["deserialize_set", bytes]``,
    ``["getstate_set"]``, ``["terminate"]``.
    """
    results = []
    for case in job["cases"]:
        inst = Instance(case["fmu"], name=case.get("name", "inst"), logging=case.get("logging", True),
                        categories=case.get("categories"))
        rec = []
        for a in case["actions"]:
            op = a[0]
            if op == "init":
                st = inst.init(a[1], a[2])
                val = None
            elif op == "set":
                st, val = inst.set(a[1]), None
            elif op == "get":
                st, val = inst.call("getReal", [inst.vr[n] for n in a[1]])
                val = list(val) if val is not None else None
            elif op == "getvr":
                st, val = inst.call("getReal", list(a[1]))
            elif op == "setvr":
                st, val = inst.call("setReal", list(a[1]), list(a[2]))
            elif op == "step":
                st, val = inst.call("doStep", float(a[1]), float(a[2]))
            elif op == "serialize":
                st, s = inst.call("getFMUstate")
                st, val = inst.call("serializeFMUstate", s)
            elif op == "deserialize":
                st, val = inst.call("deSerializeFMUstate", a[1])
                val = None
            elif op == "deserialize_set":
                st, s = inst.call("deSerializeFMUstate", a[1])
                if st == 0:
                    st, _ = inst.call("setFMUstate", s)
                val = None
            elif op == "terminate":
                st, val = inst.call("terminate")
            else:
                raise ValueError(op)
            rec.append((op, st, val))
        inst.fmu.freeInstance()
        results.append({"actions": rec, "logs": inst.logs})
    return {"cases": results}


def job_fmpy(job):
    """``fmpy.simulate_fmu`` with the FMU's own reference input CSV (if any), output_interval = step."""
    import numpy as np  # noqa: PLC0415
    from fmpy import simulate_fmu  # noqa: PLC0415
    from fmpy.util import read_csv  # noqa: PLC0415

    inp = read_csv(job["input_csv"]) if job.get("input_csv") else None
    r = simulate_fmu(job["fmu"], start_time=job["start"], stop_time=job["stop"],
                     output_interval=job["step"], input=inp, output=job.get("outputs"))
    return {"out": {n: np.array(r[n]) for n in r.dtype.names}}


def _runtime_modules() -> dict:
    return {n: getattr(m, "__file__", None) for n, m in list(sys.modules.items())
            if n.startswith(("_tc_rt_", "geartrain", "torsionchain"))}


def run(job: dict) -> dict:
    """Do ``job`` in this process (the FMU's process)."""
    import importlib  # noqa: PLC0415
    import importlib.util  # noqa: PLC0415

    for name in job.get("preimport", ()):      # e.g. a torsionchain the host already uses
        importlib.import_module(name)
    res = {"simulate": job_simulate, "state": job_state, "restore": job_restore,
           "lockstep": job_lockstep, "actions": job_actions, "fmpy": job_fmpy}[job["kind"]](job)
    res["modules"] = _runtime_modules()
    res["torsionchain_importable"] = importlib.util.find_spec("torsionchain") is not None
    return res


def job_entry(spec: dict, workdir: str) -> dict:
    """The ``run_isolated`` entry of :func:`run_job`."""
    return pickled(run, spec, workdir)


def main(argv) -> None:
    """The script of ``run_job(isolated=True)``, where torsionchain (and its ``child_exit``) is not
    importable: do the job, pickle the result, end with ``os._exit``."""
    code = 1
    try:
        Path(argv[2]).write_bytes(pickle.dumps(run(pickle.loads(Path(argv[1]).read_bytes()))))
        code = 0
    except BaseException:  # noqa: BLE001
        import traceback  # noqa: PLC0415

        traceback.print_exc()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    main(sys.argv)


def drive_runtime_model(model_cls, params: dict, steps, outputs) -> tuple:
    """The pythonfmu FMUs' runtime model ``model_cls`` (a ``fmu.lifecycle.ModelBase``) stepped in this
    process, no FMU: ``params`` (parameters, and inputs' initial values) set, initialized at t = 0,
    then ``steps`` = ``[(h, inputs, _), ...]``.  Returns ``(rows, logs, model)``: the rows of
    ``outputs`` at t = 0 and after each step (a refused step fails the test), the steps' messages,
    the instance."""
    m = model_cls()
    for k, v in params.items():
        m.set(k, v)
    m.setup(0.0)
    m.enter_initialization()
    m.exit_initialization()
    rows, logs, t = [[m.get(n) for n in outputs]], [], 0.0
    for h, inputs, _ in steps:
        for k, v in inputs.items():
            m.set(k, v)
        ok, msgs = m.step(t, h)
        assert ok, msgs
        logs += msgs
        t += h
        rows.append([m.get(n) for n in outputs])
    return rows, logs, m


def run_runtime_model(model_cls, params: dict, steps, outputs, logs: list | None = None) -> list:
    """The rows of :func:`drive_runtime_model`; its messages appended to ``logs`` if given."""
    rows, msgs, _ = drive_runtime_model(model_cls, params, steps, outputs)
    if logs is not None:
        logs += msgs
    return rows
