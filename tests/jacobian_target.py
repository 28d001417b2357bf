"""The child process of tests/test_native_jacobian.py: a native FMU's directional derivatives along
its reference experiment (fmpy), with central finite differences of the same FMU beside them.

:func:`jacobians` runs the FMU (FMI 2.0 or 3.0, ME or CS) through its reference experiment in fmpy (the input of its
``extra/`` reference, up to ``spec["stop"]``; the inputs' start values without
``spec["reference_input"]``)
and, at the first step past each of ``spec["times"]``, returns the Jacobian of the unknowns
(derivatives, outputs, states) with respect to the knowns (states, inputs) column by column from
``GetDirectionalDerivative`` (unit seeds), and -- in Model Exchange, where the states can be set --
the central differences of the same FMU's derivatives and outputs (the states moved by
``setContinuousStates``, the inputs by ``SetReal``, both put back).  FMI 3.0 adds
``GetAdjointDerivative`` with the seed ``spec["adjoint_seed"]``.
"""
from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np


def _interface(md):
    real = ("Real", "Float64")
    states = [d.variable.derivative for d in md.derivatives]
    ders = [d.variable for d in md.derivatives]
    outputs = [v for v in md.modelVariables if v.causality == "output" and v.type in real]
    inputs = [v for v in md.modelVariables if v.causality == "input" and v.type in real]
    return states, ders, outputs, inputs


def _reference_input(spec):
    """The input of the FMU's reference experiment (``extra/org.fmi-standard.fmi-ls-ref/<id>_in.csv``)."""
    import zipfile  # noqa: PLC0415

    from fmpy.util import read_csv  # noqa: PLC0415

    with zipfile.ZipFile(spec["fmu"]) as z:
        name = next(n for n in z.namelist() if n.startswith("extra/org.fmi-standard.fmi-ls-ref/") and n.endswith("_in.csv"))
        data = z.read(name)
    path = Path(spec["workdir"]) / "input.csv"
    path.write_bytes(data)
    return read_csv(str(path))


def jacobians(spec, workdir):
    import fmpy  # noqa: PLC0415

    spec = dict(spec, workdir=str(workdir))
    md = fmpy.read_model_description(spec["fmu"])
    states, ders, outputs, inputs = _interface(md)
    knowns = [v.valueReference for v in states + inputs]
    unknowns = [v.valueReference for v in ders + outputs + states]
    fmi3 = md.fmiVersion.startswith("3")
    todo, found = list(spec["times"]), []

    def get(fmu, vrs):
        return list(fmu.getFloat64(vrs) if fmi3 else fmu.getReal(vrs))

    def put(fmu, vrs, vals):
        (fmu.setFloat64 if fmi3 else fmu.setReal)(vrs, list(vals))

    def probe(fmu, t):
        J = np.array([fmu.getDirectionalDerivative(unknowns, [k], [1.0]) for k in knowns]).T
        out = {"t": t, "J": J.tolist()}
        if fmi3:
            seed = spec["adjoint_seed"][:len(unknowns)]
            out["adjoint"] = list(fmu.getAdjointDerivative(unknowns, knowns, seed, len(knowns)))
            out["seed"] = seed
        if spec["kind"] == "ModelExchange":
            out["FD"] = _differences(fmu, fmi3, len(states), [v.valueReference for v in ders + outputs],
                                     [v.valueReference for v in inputs], get, put, spec["rel_step"])
        return out

    def step_finished(time, recorder):
        while todo and time >= todo[0]:
            todo.pop(0)
            found.append(probe(recorder.fmu, time))
        return True

    fmpy.simulate_fmu(spec["fmu"], fmi_type=spec["kind"], step_finished=step_finished,
                      input=_reference_input(spec) if spec["reference_input"] else None,
                      relative_tolerance=1e-8, start_values=spec.get("start_values", {}), stop_time=spec["stop"])
    return {"probes": found, "knowns": knowns, "unknowns": unknowns, "n_states": len(states),
            "n_ders": len(ders), "n_outputs": len(outputs), "inputs": [v.name for v in inputs],
            "states": [v.name for v in states], "outputs": [v.name for v in outputs]}


def _differences(fmu, fmi3, nx, fvrs, ivrs, get, put, rel):
    """Central differences (step ``rel`` times the value, or ``rel`` where it is 0) of the
    derivatives and outputs ``fvrs`` along each state, then each input; ``[[column], ...]``."""
    x = (ctypes.c_double * nx)()
    fmu.getContinuousStates(x, nx)
    x0 = list(x)
    cols = []
    for j in range(nx):
        h = rel * max(abs(x0[j]), 1e-3)
        f = []
        for sign in (1.0, -1.0):
            xs = list(x0)
            xs[j] += sign * h
            fmu.setContinuousStates((ctypes.c_double * nx)(*xs), nx)
            f.append(np.array(get(fmu, fvrs)))
        cols.append(((f[0] - f[1]) / (2 * h)).tolist())
    fmu.setContinuousStates((ctypes.c_double * nx)(*x0), nx)
    for vr in ivrs:
        u0 = get(fmu, [vr])[0]
        h = rel * max(abs(u0), 1.0)
        f = []
        for sign in (1.0, -1.0):
            put(fmu, [vr], [u0 + sign * h])
            f.append(np.array(get(fmu, fvrs)))
        put(fmu, [vr], [u0])
        cols.append(((f[0] - f[1]) / (2 * h)).tolist())
    return np.array(cols).T.tolist()


def refusals(spec, workdir):
    """Whether ``fmi2GetDirectionalDerivative`` refuses (fmi2Error) a known that is an output, an
    unknown that is an input, and a model that is not affine in a mode; and a valid call's value."""
    import fmpy  # noqa: PLC0415
    from fmpy.fmi2 import FMU2Model  # noqa: PLC0415

    md = fmpy.read_model_description(spec["fmu"])
    states, ders, outputs, inputs = _interface(md)
    fmu = FMU2Model(guid=md.guid, unzipDirectory=fmpy.extract(spec["fmu"], unzipdir=str(Path(workdir) / "u")),
                    modelIdentifier=md.modelExchange.modelIdentifier, instanceName="jac")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()

    def refused(unknown, known):
        try:
            fmu.getDirectionalDerivative([unknown], [known], [1.0])
        except Exception:  # noqa: BLE001 -- fmpy's FMICallException: status fmi2Error
            return True
        return False

    plain = next(v for v in outputs if v not in states)   # (the torque model's q, w are states)
    out = {"output_as_known": refused(ders[0].valueReference, plain.valueReference),
           "input_as_unknown": refused(inputs[0].valueReference, states[0].valueReference),
           "state_by_state": refused(ders[0].valueReference, states[0].valueReference)}
    fmu.terminate()
    fmu.freeInstance()
    return out
