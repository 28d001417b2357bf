"""Child-process probes of a native FMU's Model Exchange interface (for
:func:`torsionchain.hosts.isolated.run_isolated`; each takes ``(spec, workdir)``, returns JSON).

* :func:`state_dependencies` -- which outputs move when one continuous state is moved: the
  FMU's own answer to the ModelStructure's output dependencies on states, measured through
  ``fmi2SetContinuousStates`` / ``fmi2GetReal``;
* :func:`nominals` -- ``fmi2GetNominalsOfContinuousStates`` after initialization;
* :func:`nominals3` -- ``fmi3GetNominalsOfContinuousStates`` of an FMI 3.0 FMU after initialization.
"""
from __future__ import annotations

__all__ = ["state_dependencies", "nominals", "nominals3"]


def _model(fmu: str, start_values: dict):
    from fmpy import extract, read_model_description  # noqa: PLC0415
    from fmpy.fmi2 import FMU2Model  # noqa: PLC0415

    md = read_model_description(fmu)
    m = FMU2Model(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier=md.modelExchange.modelIdentifier,
                  instanceName="probe")
    m.instantiate()
    m.setupExperiment(startTime=0.0)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    for name, value in start_values.items():
        m.setReal([vr[name]], [float(value)])
    m.enterInitializationMode()
    m.exitInitializationMode()
    m.newDiscreteStates()
    m.enterContinuousTimeMode()
    return md, m


def state_dependencies(spec, workdir):
    """``spec``: fmu, start_values, x (the continuous states to probe at; default the initial
    ones), rel (the size of each probe move relative to the state or its nominal, default 1e-3).
    Returns ``{"states": [names], "outputs": {output name: [names of the states that move it]}}``
    over the Real outputs.  An output moves when its value differs at all: one that does not depend
    on the moved state is computed from bit-identical numbers by the same code."""
    import numpy as np  # noqa: PLC0415

    md, m = _model(spec["fmu"], spec.get("start_values", {}))
    try:
        nx = md.numberOfContinuousStates
        states = [d.variable.derivative.name for d in md.derivatives]
        outs = [v for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
        vrs = [v.valueReference for v in outs]
        x0 = np.array(spec["x"], dtype=float) if spec.get("x") else np.array(_get_x(m, nx))
        nominal = _get_nominals(m, nx)
        m.setContinuousStates(_c(x0), nx)
        y0 = m.getReal(vrs)
        moved = {v.name: [] for v in outs}
        for j in range(nx):
            x = x0.copy()
            x[j] += spec.get("rel", 1e-3) * max(abs(x0[j]), nominal[j])
            m.setContinuousStates(_c(x), nx)
            for k, y in enumerate(m.getReal(vrs)):
                if y != y0[k]:
                    moved[outs[k].name].append(states[j])
        return {"states": states, "outputs": moved}
    finally:
        m.terminate()
        m.freeInstance()


def _c(x):
    import ctypes  # noqa: PLC0415

    return (ctypes.c_double * len(x))(*x)


def _get_x(m, nx):
    import ctypes  # noqa: PLC0415

    buf = (ctypes.c_double * nx)()
    m.getContinuousStates(buf, nx)
    return list(buf)


def _get_nominals(m, nx):
    import ctypes  # noqa: PLC0415

    buf = (ctypes.c_double * nx)()
    m.getNominalsOfContinuousStates(buf, nx)
    return list(buf)


def nominals(spec, workdir):
    """``spec``: fmu, start_values.  Returns ``{"nominals": [...]}``."""
    md, m = _model(spec["fmu"], spec.get("start_values", {}))
    try:
        return {"nominals": _get_nominals(m, md.numberOfContinuousStates)}
    finally:
        m.terminate()
        m.freeInstance()


def nominals3(spec, workdir):
    """``spec``: fmu (FMI 3.0).  Returns ``{"nominals": [...]}`` after initialization."""
    import ctypes  # noqa: PLC0415

    from fmpy import extract, read_model_description  # noqa: PLC0415
    from fmpy.fmi3 import FMU3Model  # noqa: PLC0415

    md = read_model_description(spec["fmu"])
    m = FMU3Model(guid=md.guid, unzipDirectory=extract(spec["fmu"]),
                  modelIdentifier=md.modelExchange.modelIdentifier, instanceName="probe3")
    m.instantiate()
    try:
        m.enterInitializationMode(startTime=0.0)
        m.exitInitializationMode()
        nx = m.getNumberOfContinuousStates()
        buf = (ctypes.c_double * nx)()
        m.getNominalsOfContinuousStates(buf, nx)
        return {"nominals": list(buf)}
    finally:
        m.terminate()
        m.freeInstance()
