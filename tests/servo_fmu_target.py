"""Child side of tests/test_servo_fmu.py: a master loop in a fresh process (numpy and fmpy only).

``ServoDrive.fmu`` (fmpy's FMU2Slave) coupled with the chain's exact ZOH stepper
``x_{k+1} = Phi x_k + Gamma (M0, M_N)`` (its matrices from the test side) at the step ``h``: at each
communication point the master sets the FMU's inputs from the chain's state and the command, reads
its torque ``M0`` (the one acting from that point on), steps the FMU and then the chain with it.
"""
from __future__ import annotations

import numpy as np


def loop(spec, workdir):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(spec["fmu"])
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(spec["fmu"]), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="servo")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    for k, v in spec["params"].items():
        if k == "feedback":
            fmu.setInteger([vr[k]], [int(v)])
        else:
            fmu.setReal([vr[k]], [float(v)])
    fmu.exitInitializationMode()
    Phi, Gam = np.array(spec["Phi"]), np.array(spec["Gamma"])
    nb, h, n, M_N = spec["nb"], spec["h"], spec["n"], spec["M_N"]
    cmd = np.array(spec["command"])                       # (n, 3): phi_ref, w_ref, a_ref at t_k
    x = np.zeros(Phi.shape[0])
    ins = [vr[k] for k in ("phi_ref", "w_ref", "a_ref", "phi0", "w0", "phiN")]
    rows = []
    for k in range(n):
        fmu.setReal(ins, [cmd[k, 0], cmd[k, 1], cmd[k, 2], x[0], x[nb], x[nb - 1]])
        M0 = fmu.getReal([vr["M0"]])[0]
        rows.append([x[nb - 1] - cmd[k, 0], x[0] - cmd[k, 0], M0])
        fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        x = Phi @ x + Gam @ np.array([M0, M_N])
    fmu.terminate()
    fmu.freeInstance()
    return {"rows": np.array(rows).tolist()}
