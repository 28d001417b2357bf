"""Fixed-step co-simulation masters on fmpy's low-level :class:`fmpy.fmi2.FMU2Slave`.

All masters exchange ``M0`` (motor -> gear) and ``w0`` (gear -> motor) at the communication
points ``t_k = k h`` and hold the inputs over a step (zero-order hold):

``jacobi``
    both FMUs step from the outputs at ``t``.  First order in ``h``.
``gauss-seidel``
    the motor steps first; the gear train then holds the motor's new ``M0(t+h)``.  First order.
``iterative``
    the FMU states are saved (``fmi2GetFMUstate``) and the coupling iterated as a fixed
    point, both FMUs rolled back (``fmi2SetFMUstate``) until the held values agree to
    ``tol``.  ``coupling="mean"`` holds the step means ``(u(t) + u(t+h))/2`` (trapezoidal
    rule of the coupling, second order); ``"end"`` the end values (implicit, first order).

The outputs at ``t+h`` are read after the coupling inputs at ``t+h`` are set, as the SSP
engines report them after their connection transfer.  Run only in a fresh process
(:func:`torsionchain.cosim.engines.run`): the FMUs are pythonfmu FMUs.
"""
from __future__ import annotations

import os
import tempfile
import time as _time
from pathlib import Path

import numpy as np

from .system import FMPY_MASTERS, CosimError

__all__ = ["Slave", "Coupling", "co_simulate", "ServoCoupling"]


class Slave:
    """One FMU instance through fmpy's ``FMU2Slave``; its log messages collected.

    Each FMU file is extracted once per process (re-extracting over a loaded shared library
    would crash the process).
    """

    _extracted: dict = {}

    def __init__(self, path: str, name: str, workdir: str):
        from fmpy import extract, read_model_description  # noqa: PLC0415
        from fmpy.fmi2 import FMU2Slave  # noqa: PLC0415

        from ..hosts import fmi2_callbacks  # noqa: PLC0415

        self.md = read_model_description(path)
        self.name = name
        key = os.path.realpath(path)
        if key not in Slave._extracted:
            d = tempfile.mkdtemp(prefix=f"fmu_{Path(path).stem}_", dir=workdir)
            Slave._extracted[key] = extract(path, unzipdir=d)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages = []
        self._cb = fmi2_callbacks(
            lambda inst, status, category, message: self.messages.append(f"[{name} status {status}] {message}"))
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=Slave._extracted[key],
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=self._cb, loggingOn=True)

    def set(self, reals: dict | None = None, ints: dict | None = None) -> None:
        if reals:
            self.fmu.setReal([self.vr[k] for k in reals], [float(v) for v in reals.values()])
        if ints:
            self.fmu.setInteger([self.vr[k] for k in ints], [int(v) for v in ints.values()])

    def getter(self, names):
        vrs = [self.vr[n] for n in names]
        return lambda: self.fmu.getReal(vrs)


class _Pair:
    """The two slaves of a run (instances ``motor`` and ``gear``), their recorded signals and the
    torque ``M0`` the gear train takes from the motor side."""

    def __init__(self, spec: dict, workdir: str):
        # spec["fmus"]: file names in the run's folder (engines.run copies the FMUs there)
        self.motor = Slave(os.path.join(workdir, spec["fmus"]["motor"]), "motor", workdir)
        self.gear = Slave(os.path.join(workdir, spec["fmus"]["gear"]), "gear", workdir)
        self.read_motor = self.motor.getter(spec["motor_signals"])
        self.read_gear = self.gear.getter(spec["gear_signals"])
        self.iM0 = spec["motor_signals"].index("M0")
        self._vM0 = [self.gear.vr["M0"]]

    @property
    def slaves(self) -> tuple:
        return self.motor, self.gear

    def set_M0(self, M: float) -> None:
        self.gear.fmu.setReal(self._vM0, [M])

    def messages(self, n: int = 20) -> str:
        return "\n".join(self.motor.messages[-n:] + self.gear.messages[-n:])

    def _enter_initialization(self, spec: dict) -> None:
        """Both slaves' experiment and parameters, into initialization mode, the load torque set."""
        for s in self.slaves:
            s.fmu.setupExperiment(startTime=0.0)
        self.motor.set(spec["motor_reals"], spec["motor_ints"])
        self.gear.set(spec["gear"])
        for s in self.slaves:
            s.fmu.enterInitializationMode()
        self.gear.set({"Mc": spec["Mc"]})


class Coupling(_Pair):
    """The motor and gear-train slaves of a run, and the two coupling variables."""

    def __init__(self, spec: dict, workdir: str):
        super().__init__(spec, workdir)
        self.iw0 = spec["gear_signals"].index("w0")
        self._vw0 = [self.motor.vr["w0"]]

    def set_w0(self, w: float) -> None:
        self.motor.fmu.setReal(self._vw0, [w])

    def initialize(self, spec: dict) -> tuple:
        """Parameters, initialization mode, consistent coupling at t = 0; returns ``(M0, w0)``."""
        motor, gear = self.motor, self.gear
        self._enter_initialization(spec)
        w = gear.fmu.getReal([gear.vr["w0"]])[0]
        motor.set({"w0": w})
        M = motor.fmu.getReal([motor.vr["M0"]])[0]
        gear.set({"M0": M})
        for s in self.slaves:
            s.fmu.exitInitializationMode()
        return M, w


# ------------------------------------------------------------------------- one macro step each
def jacobi_step(c: Coupling, t: float, dt: float, M: float, w: float) -> tuple:
    """Both FMUs step from the outputs at ``t``; returns ``(motor row, gear row)`` at ``t + dt``."""
    c.set_w0(w)
    c.set_M0(M)
    c.motor.fmu.doStep(t, dt)
    c.gear.fmu.doStep(t, dt)
    return c.read_motor(), c.read_gear()


def gauss_seidel_step(c: Coupling, t: float, dt: float, M: float, w: float) -> tuple:
    """The motor steps from ``w(t)``, the gear train from the motor's new ``M0(t + dt)``."""
    c.set_w0(w)
    c.motor.fmu.doStep(t, dt)
    mv = c.read_motor()
    c.set_M0(mv[c.iM0])
    c.gear.fmu.doStep(t, dt)
    return mv, c.read_gear()


def iterative_step(c: Coupling, t: float, dt: float, hist: tuple, tol: float, max_iter: int,
                   mean: bool) -> tuple:
    """Fixed-point iteration of the held coupling values with state rollback.

    ``hist = (M, w, M_prev, w_prev, M_prev2, w_prev2)``: the coupling values at the last
    three communication points.  Returns ``(motor row, gear row, iterations, converged)``.
    """
    M, w, M_prev, w_prev, M_prev2, w_prev2 = hist
    sm, sg = c.motor.fmu.getFMUstate(), c.gear.fmu.getFMUstate()
    # first guess: the quadratic through the last three communication points,
    # averaged over the step (mean) or at its end
    c1, c2 = (0.5, 5.0 / 12.0) if mean else (1.0, 1.0)
    Mb = M + c1 * (M - M_prev) + c2 * (M - 2.0 * M_prev + M_prev2)
    wb = w + c1 * (w - w_prev) + c2 * (w - 2.0 * w_prev + w_prev2)
    for it in range(1, max_iter + 1):
        # one Gauss-Seidel sweep of the fixed point: motor with w_b, gear with the new M_b
        c.set_w0(wb)
        c.motor.fmu.doStep(t, dt, 0)
        mv = c.read_motor()
        Mb_new = 0.5 * (M + mv[c.iM0]) if mean else mv[c.iM0]
        c.set_M0(Mb_new)
        c.gear.fmu.doStep(t, dt, 0)
        gv = c.read_gear()
        wb_new = 0.5 * (w + gv[c.iw0]) if mean else gv[c.iw0]
        done = (abs(Mb_new - Mb) <= tol * (abs(Mb_new) + 1.0)
                and abs(wb_new - wb) <= tol * (abs(wb_new) + 1.0))
        if done or it == max_iter:
            break
        c.motor.fmu.setFMUstate(sm)
        c.gear.fmu.setFMUstate(sg)
        Mb, wb = Mb_new, wb_new
    c.motor.fmu.freeFMUstate(sm)
    c.gear.fmu.freeFMUstate(sg)
    return mv, gv, it, done


# ------------------------------------------------------------------------- the run
def _loop(c: Coupling, spec: dict, master: str, M: float, w: float) -> tuple:
    """The macro steps; returns ``(rows, info)``."""
    h, n = float(spec["step"]), int(spec["n_steps"])
    tol, max_iter, mean = float(spec["tol"]), int(spec["max_iter"]), spec["coupling"] == "mean"
    rows = [c.read_motor() + c.read_gear()]
    iters, max_it, unconverged = 0, 0, 0
    M_prev, w_prev = M_prev2, w_prev2 = M, w
    for k in range(n):
        t, t1 = k * h, (k + 1) * h
        dt = t1 - t
        if master == "jacobi":
            mv, gv = jacobi_step(c, t, dt, M, w)
        elif master == "gauss-seidel":
            mv, gv = gauss_seidel_step(c, t, dt, M, w)
        else:
            mv, gv, it, done = iterative_step(c, t, dt, (M, w, M_prev, w_prev, M_prev2, w_prev2),
                                              tol, max_iter, mean)
            iters, max_it, unconverged = iters + it, max(max_it, it), unconverged + (not done)
        M_prev2, w_prev2 = M_prev, w_prev
        M_prev, w_prev = M, w
        M, w = mv[c.iM0], gv[c.iw0]
        # outputs at t+h with the coupling inputs at t+h (the motor's u and e feed w0 through)
        c.set_w0(w)
        c.set_M0(M)
        rows.append(c.read_motor() + gv)
    info = {}
    if master == "iterative":
        info.update(iterations=iters, mean_iterations=iters / max(n, 1), max_iterations=max_it,
                    unconverged_steps=unconverged)
    return rows, info


def co_simulate(spec: dict, workdir: str) -> tuple:
    """Run the master ``FMPY_MASTERS[spec["engine"]]`` on the spec's two FMUs (a servo spec,
    ``kind == "servo"``: :class:`ServoCoupling` and its loop).

    Returns ``(time, rows, info)``: the communication points, one row per point (motor
    signals then gear signals, as ``spec["motor_signals"]``/``["gear_signals"]``) and what
    the master reports (``master``, ``coupling``, ``loop_s``; iteration counts for ``iterative``).
    """
    master = FMPY_MASTERS[spec["engine"]]
    servo = spec.get("kind") == "servo"              # the servo axis: ServoDrive + GearTrainTorque
    c = (ServoCoupling if servo else Coupling)(spec, workdir)
    try:
        M, w = c.initialize(spec)
        loop_t0 = _time.perf_counter()
        rows, info = (_servo_loop if servo else _loop)(c, spec, master, M, w)
        loop_s = _time.perf_counter() - loop_t0
        for s in c.slaves:
            s.fmu.terminate()
    except Exception as e:
        raise CosimError(f"{spec['engine']}: {e!r}\nFMU messages:\n{c.messages()}") from None
    info = {"master": master, "coupling": spec["coupling"] if master == "iterative" else "zoh",
            "loop_s": loop_s, **info}
    h, n = float(spec["step"]), int(spec["n_steps"])
    return np.array([k * h for k in range(n + 1)]), np.array(rows), info


# ------------------------------------------------------------------------- the servo axis
class ServoCoupling(_Pair):
    """``ServoDrive`` (instance ``motor``) and ``GearTrainTorque`` (``gear``) of a servo run.

    The drive's feedback inputs are the gear train's outputs ``phi0``, ``w0``, ``phi3`` (as ``phiN``)
    at the communication points, its command inputs the position command there (``spec["motion"]``).
    """

    def __init__(self, spec: dict, workdir: str):
        from .servo import command_source  # noqa: PLC0415

        super().__init__(spec, workdir)
        gs = spec["gear_signals"]
        self._ifb = [gs.index(g) for g, _ in spec["feedback"]]
        self._vfb = [self.motor.vr[d] for _, d in spec["feedback"]]
        self._vcmd = [self.motor.vr[n] for n in spec["command_inputs"]]
        self.command = command_source(spec["motion"], float(spec["motor_reals"]["Ts"]))

    def set_inputs(self, t: float, gv) -> None:
        """The drive's command at ``t`` and its feedback from the gear row ``gv`` (values at ``t``)."""
        self.motor.fmu.setReal(self._vcmd + self._vfb, self.command(t) + [gv[i] for i in self._ifb])

    def initialize(self, spec: dict) -> tuple:
        """Parameters, initialization mode, the coupling at t = 0; returns ``(M0, gear row)``."""
        motor = self.motor
        self._enter_initialization(spec)
        gv = self.read_gear()
        self.set_inputs(0.0, gv)
        M = motor.fmu.getReal([motor.vr["M0"]])[0]
        self.set_M0(M)
        for s in self.slaves:
            s.fmu.exitInitializationMode()
        return M, self.read_gear()


def _servo_loop(c: ServoCoupling, spec: dict, master: str, M: float, gv) -> tuple:
    """The macro steps of a servo run; returns ``(rows, info)``.

    The drive samples its inputs at the sample instants, which are communication points (``h = Ts/m``),
    so what it reads is the gear train's outputs at the step's start ``t`` whatever the master: the
    masters differ in the torque the gear train holds over ``[t, t + h]`` -- ``M0(t)`` (jacobi),
    ``M0(t + h)`` (gauss-seidel; iterative with ``coupling = "end"``), ``(M0(t) + M0(t + h))/2``
    (iterative, ``"mean"``: the trapezoidal rule of the current lag's torque).  The drive's step does
    not depend on the gear train's step (its inputs are the values at ``t``), so the iterative master's
    fixed point is reached by its first sweep: no rollback, one iteration per step.

    With an ideal current loop (``T_i = 0``, ``spec["torque_held"]``) the drive's torque is a sampled
    signal: constant between communication points, it jumps at the sample instants, and its value
    read at ``t + h`` is the one acting *after* ``t + h``.  Every master then holds ``M0(t)``, the
    torque that acts over the step (averaging or taking the end value would mix two samples).
    """
    h, n = float(spec["step"]), int(spec["n_steps"])
    mean = spec["coupling"] == "mean"
    held = bool(spec["torque_held"])
    rows = [c.read_motor() + gv]
    for k in range(n):
        t, t1 = k * h, (k + 1) * h
        dt = t1 - t
        c.set_inputs(t, gv)
        if master == "jacobi" or held:
            c.set_M0(M)
            c.motor.fmu.doStep(t, dt)
            c.gear.fmu.doStep(t, dt)
            mv = c.read_motor()
        else:
            c.motor.fmu.doStep(t, dt)
            mv = c.read_motor()
            M1 = mv[c.iM0]
            c.set_M0(0.5 * (M + M1) if (master == "iterative" and mean) else M1)
            c.gear.fmu.doStep(t, dt)
        gv = c.read_gear()
        M = mv[c.iM0]
        rows.append(mv + gv)
    info = {}
    if master == "iterative":
        info.update(iterations=n, mean_iterations=1.0, max_iterations=1, unconverged_steps=0)
    return rows, info

