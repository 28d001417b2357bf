"""Child-process functions that drive an FMU through fmpy (for :func:`torsionchain.hosts.isolated.run_isolated`).

Each takes ``(spec, workdir)`` and returns a JSON-able dict; it is meant to run in a fresh
process (``run_isolated("torsionchain.native.runners:drive", spec)``), never in the caller's.

* :func:`simulate` -- ``fmpy.simulate_fmu`` (Co-Simulation or Model Exchange), all outputs;
* :func:`drive` -- a Co-Simulation run call by call: per step its size, the inputs and (optionally)
  their first derivatives; the outputs after initialization and after each step;
* :func:`me_initialize` -- a Model Exchange instance initialized with given parameters: the
  statuses, the event indicators, the log;
* :func:`tampered_state` -- a serialized FMU state with one state entry rewritten (and a valid
  checksum), deserialized;
* :func:`sequences` -- wrong calling sequences and hostile calls, each one's FMI status;
* :func:`fmpy_step_cost` -- seconds per step through fmpy's FMU2Slave (inputs set, step, outputs read).
"""
from __future__ import annotations

import math

__all__ = ["simulate", "drive", "sequences", "fmpy_step_cost", "me_initialize", "tampered_state"]

OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4


def _table(columns):
    import numpy as np  # noqa: PLC0415

    names = list(columns)
    rows = list(zip(*[columns[n] for n in names]))
    return np.array(rows, dtype=[(n, float) for n in names])


def simulate(spec, workdir):
    """``spec``: fmu, fmi_type ("CoSimulation"), stop, step, input (columns incl. "time"),
    start_values, rtol (ME), outputs (names; default all).  Returns ``{"time": [...], name: [...]}``."""
    from fmpy import simulate_fmu  # noqa: PLC0415

    kw = dict(stop_time=spec["stop"], step_size=spec["step"], output_interval=spec["step"],
              fmi_type=spec.get("fmi_type", "CoSimulation"), start_values=spec.get("start_values", {}),
              output=spec.get("outputs"))
    if spec.get("input"):
        kw["input"] = _table(spec["input"])
    if kw["fmi_type"] == "ModelExchange":
        kw.update(solver="CVode", relative_tolerance=spec.get("rtol", 1e-10))
    r = simulate_fmu(spec["fmu"], **kw)
    return {n: r[n].tolist() for n in r.dtype.names}


def _slave(fmu, instance="drive"):
    from fmpy import extract, read_model_description  # noqa: PLC0415
    from fmpy.fmi2 import FMU2Slave  # noqa: PLC0415

    md = read_model_description(fmu)
    d = extract(fmu)
    s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=instance)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return md, s, vr


def _callbacks(log):
    """fmpy callbacks whose logger appends ``[status, category, message]`` to ``log``."""
    from ..hosts.fmpy_runner import fmi2_callbacks  # noqa: PLC0415

    return fmi2_callbacks(lambda inst, status, category, message: log.append([status, category, message]))


def _read(s, out_vrs, int_vrs):
    return s.getReal(out_vrs) + ([int(v) for v in s.getInteger(int_vrs)] if int_vrs else [])


def _run_steps(s, vr, steps, t, out_vrs, int_vrs):
    from fmpy.fmi1 import FMICallException  # noqa: PLC0415

    status, outs = [], []
    for h, inputs, derivs in steps:
        for k, v in inputs.items():
            s.setReal([vr[k]], [float(v)])
        if derivs:
            names = list(derivs)
            s.setRealInputDerivatives([vr[n] for n in names], [1] * len(names), [float(derivs[n]) for n in names])
        try:
            s.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            status.append(OK)
            t += h
        except FMICallException as e:
            status.append(int(e.status))
        outs.append(_read(s, out_vrs, int_vrs))
    return status, outs, t


def drive(spec, workdir):
    """``spec``: fmu, parameters {name: value}, outputs [names], steps [[h, {input: value},
    {input: derivative}], ...], start (0); optional: int_outputs [Integer names, appended to each
    row], logging (capture the log: ``"log"`` [[status, category, message], ...]), rewind_at ``k``
    (after step ``k``: fmi2GetFMUstate, serialize; at the end deserialize, fmi2SetFMUstate and run
    steps ``k+1..`` again: ``"replay"``).  Returns ``{"status": [...], "outputs": [[...], ...]}``
    (outputs after initialization, then after each step); ``"init_status"`` when the
    initialization fails (then nothing is stepped)."""
    from fmpy.fmi1 import FMICallException  # noqa: PLC0415

    md, s, vr = _slave(spec["fmu"])
    log = []
    cb = _callbacks(log) if spec.get("logging") else None
    s.instantiate(loggingOn=bool(spec.get("logging")), callbacks=cb)
    for k, v in spec.get("parameters", {}).items():
        s.setReal([vr[k]], [float(v)])
    t = float(spec.get("start", 0.0))
    out_vrs = [vr[n] for n in spec["outputs"]]
    int_vrs = [vr[n] for n in spec.get("int_outputs", [])]
    s.setupExperiment(startTime=t)
    s.enterInitializationMode()
    try:
        s.exitInitializationMode()
    except FMICallException as e:
        res = {"init_status": int(e.status), "log": log, "outputs_after": _read(s, out_vrs, int_vrs)}
        s.freeInstance()
        return res
    outs = [_read(s, out_vrs, int_vrs)]
    steps = spec["steps"]
    k = spec.get("rewind_at")
    res = {}
    if k is None:
        status, more, t = _run_steps(s, vr, steps, t, out_vrs, int_vrs)
    else:
        status, more, t1 = _run_steps(s, vr, steps[:k], t, out_vrs, int_vrs)
        state = s.getFMUstate()
        data = s.serializeFMUstate(state)
        st2, more2, t = _run_steps(s, vr, steps[k:], t1, out_vrs, int_vrs)
        status, more = status + st2, more + more2
        s.setFMUstate(state)
        res["replay_direct"] = _run_steps(s, vr, steps[k:], t1, out_vrs, int_vrs)[1]
        restored = s.deSerializeFMUstate(data)
        s.setFMUstate(restored)
        res["replay"] = _run_steps(s, vr, steps[k:], t1, out_vrs, int_vrs)[1]
        s.freeFMUstate(restored)
        s.freeFMUstate(state)
    outs += more
    s.terminate()
    s.freeInstance()
    res.update(status=status, outputs=outs)
    if spec.get("logging"):
        res["log"] = log
    del cb
    return res


def me_initialize(spec, workdir):
    """``spec``: fmu, parameters.  A Model Exchange instance (logging on) set up and initialized:
    ``{"status": <fmi2ExitInitializationMode>, "indicators": [...] (numberOfEventIndicators of
    them), "wrong_count": <status of fmi2GetEventIndicators with one too few>, "after": <status of
    fmi2EnterContinuousTimeMode>, "log": [[status, category, message], ...]}``."""
    from ctypes import c_double, c_size_t  # noqa: PLC0415

    from fmpy import extract, read_model_description  # noqa: PLC0415
    from fmpy.fmi2 import FMU2Model  # noqa: PLC0415

    md = read_model_description(spec["fmu"])
    d = extract(spec["fmu"])
    m = FMU2Model(guid=md.guid, unzipDirectory=d, modelIdentifier=md.modelExchange.modelIdentifier,
                  instanceName="me")
    log = []
    cb = _callbacks(log)
    m.instantiate(loggingOn=True, callbacks=cb)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    for k, v in spec.get("parameters", {}).items():
        m.setReal([vr[k]], [float(v)])
    m.setupExperiment(startTime=0.0)
    m.enterInitializationMode()
    res = {"status": _call(m.exitInitializationMode)}
    n = md.numberOfEventIndicators
    z = (c_double * max(n, 1))()
    res["indicators_status"] = int(m.dll.fmi2GetEventIndicators(m.component, z, c_size_t(n)))
    res["indicators"] = list(z)[:n]
    res["wrong_count"] = int(m.dll.fmi2GetEventIndicators(m.component, z, c_size_t(max(n - 1, 0))))
    res["after"] = _call(m.enterContinuousTimeMode)
    m.freeInstance()
    res["log"] = log
    del cb
    return res


def _fnv1a(data: bytes) -> int:
    h = 1469598103934665603
    for b in data:
        h = ((h ^ b) * 1099511628211) & 0xFFFFFFFFFFFFFFFF
    return h


def tampered_state(spec, workdir):
    """``spec``: fmu, parameters, steps (as :func:`drive`), entry (index into the state vector),
    value.  Serializes the FMU state after the steps, writes ``value`` into state entry ``entry``
    with a valid checksum and deserializes it: ``{"intact": status, "tampered": status, "log": [...]}``
    (the serialized layout of fmi2_common.c: header 24 bytes, 7 ints, 2 times, values, derivatives,
    state, ...)."""
    import struct  # noqa: PLC0415

    from fmpy.fmi1 import FMICallException  # noqa: PLC0415

    md, s, vr = _slave(spec["fmu"])
    log = []
    cb = _callbacks(log)
    s.instantiate(loggingOn=True, callbacks=cb)
    for k, v in spec.get("parameters", {}).items():
        s.setReal([vr[k]], [float(v)])
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    _run_steps(s, vr, spec["steps"], 0.0, [], [])
    data = bytearray(s.serializeFMUstate(s.getFMUstate()))
    nv = struct.unpack_from("<i", data, 24 + 8)[0]
    off = 24 + 7 * 4 + 16 + 16 * nv + 8 * int(spec["entry"])
    res = {}
    for key, value in (("intact", None), ("tampered", float(spec["value"]))):
        b = bytearray(data)
        if value is not None:
            struct.pack_into("<d", b, off, value)
            struct.pack_into("<Q", b, len(b) - 8, _fnv1a(bytes(b[:-8])))
        try:
            st = s.deSerializeFMUstate(bytes(b))
            res[key] = OK
            s.freeFMUstate(st)
        except FMICallException as e:
            res[key] = int(e.status)
    s.terminate()
    s.freeInstance()
    res["log"] = log
    del cb
    return res


def _call(fn, *args):
    from fmpy.fmi1 import FMICallException  # noqa: PLC0415

    try:
        r = fn(*args)
        return OK if r is None or not isinstance(r, int) else r
    except FMICallException as e:
        return int(e.status)


def sequences(spec, workdir):
    """Hostile calls on the FMU ``spec["fmu"]`` (Co-Simulation); ``{check: status or value}``."""
    from ctypes import byref, c_char, c_size_t, c_void_p  # noqa: PLC0415

    from fmpy.fmi2 import fmi2Terminated  # noqa: PLC0415

    md, s, vr = _slave(spec["fmu"])
    res = {}
    s.instantiate(loggingOn=False)
    res["logging_unknown_category"] = _call(s.setDebugLogging, True, ["noSuchCategory"])
    res["logging_known_category"] = _call(s.setDebugLogging, True, ["logInfo", "logStatusError"])
    res["exit_without_enter"] = _call(s.exitInitializationMode)
    res["step_before_init"] = _call(s.doStep, 0.0, 1e-3)
    s.setupExperiment(startTime=0.0)
    res["enter"] = _call(s.enterInitializationMode)
    res["enter_twice"] = _call(s.enterInitializationMode)
    res["exit"] = _call(s.exitInitializationMode)
    first_param = next(v for v in md.modelVariables if v.causality == "parameter")
    res["set_parameter_after_init"] = _call(s.setReal, [first_param.valueReference], [1.0])
    res["step"] = _call(s.doStep, 0.0, 1e-3)
    res["repeated_step"] = _call(s.doStep, 0.0, 1e-3)
    res["gapped_step"] = _call(s.doStep, 5e-3, 1e-3)
    res["terminated_after_discard"] = bool(s.getBooleanStatus(fmi2Terminated))
    res["huge_step"] = _call(s.doStep, 1e-3, 1e12)
    res["nan_step"] = _call(s.doStep, 1e-3, math.nan)
    res["step_after"] = _call(s.doStep, 1e-3, 1e-3)
    # FMU states: in-place update, free sets NULL, a second free is refused
    st = s.getFMUstate()
    handle = c_void_p(st.value if hasattr(st, "value") else st)
    same = c_void_p(handle.value)
    res["get_state_in_place"] = int(s.dll.fmi2GetFMUstate(s.component, byref(same)))
    res["in_place_same_handle"] = same.value == handle.value
    res["free_state"] = int(s.dll.fmi2FreeFMUstate(s.component, byref(same)))
    res["free_state_sets_null"] = same.value is None
    stale = c_void_p(handle.value)
    res["free_state_twice"] = int(s.dll.fmi2FreeFMUstate(s.component, byref(stale)))
    bad = b"\0" * 64
    buf = (c_char * len(bad)).from_buffer_copy(bad)
    out = c_void_p()
    res["deserialize_garbage"] = int(s.dll.fmi2DeSerializeFMUstate(s.component, buf, c_size_t(len(bad)), byref(out)))
    comp = s.component
    s.dll.fmi2FreeInstance(comp)
    s.dll.fmi2FreeInstance(comp)          # a second free of the same pointer
    res["double_free_survived"] = True
    res["call_after_free"] = int(s.dll.fmi2Terminate(comp))
    return res


def fmpy_step_cost(spec, workdir):
    """``spec``: fmus [paths], inputs, outputs [names], n (steps), repeats.  The FMUs are timed
    in turns (best of ``repeats``), so that they share the machine's state; ``{"s_per_step": [...],
    "rounds": [[s per step of each FMU] per round]}``."""
    import time  # noqa: PLC0415

    slaves = []
    for fmu in spec["fmus"]:
        md, s, vr = _slave(fmu, "bench")
        s.instantiate(loggingOn=False)
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        slaves.append((s, [vr[n] for n in spec["inputs"]], [vr[n] for n in spec["outputs"]], [0.0]))
    best = [math.inf] * len(slaves)
    rounds = []
    n, h = int(spec.get("n", 20000)), 1e-3
    for _ in range(int(spec.get("repeats", 3))):
        row = []
        for j, (s, ivr, ovr, t) in enumerate(slaves):
            vals = [1.0] * len(ivr)
            t0 = time.perf_counter()
            for k in range(n):
                vals[0] = 1.0 + 1e-3 * (k & 7)
                s.setReal(ivr, vals)
                s.doStep(t[0], h)
                t[0] += h
                s.getReal(ovr)
            row.append((time.perf_counter() - t0) / n)
            best[j] = min(best[j], row[-1])
        rounds.append(row)
    return {"s_per_step": best, "rounds": rounds}
