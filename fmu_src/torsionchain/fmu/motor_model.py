"""Runtime models of the motor FMUs ``DCServoMotor`` and ``InductionMotor`` (numpy only; bundled).

The physics is :mod:`torsionchain.motor`; this module adds what an FMU instance needs,
with the same interface as :mod:`torsionchain.fmu.model` (so the slave glue of
:mod:`torsionchain.fmu.slave` drives it unchanged): variables with units, min/max and
descriptions, the lifecycle (instantiated -> initialization -> step | error ->
terminated), parameter validation at ``fmi2ExitInitializationMode`` (a
:class:`~torsionchain.params.ParameterError` naming the variable), discarded steps
for bad step sizes or non-finite inputs, and the complete state as plain attributes:
:meth:`snapshot` / :meth:`restore` and :meth:`to_bytes` / :meth:`from_bytes` round-trip
it bit for bit (floats as ``float.hex``).  The cached matrix exponentials are keyed by
the exact step length, so results never depend on the cache and the state need not hold it.

Inputs set before ``doStep(t, h)`` are held over ``[t, t+h]``; the step is exact for
held inputs (see :mod:`torsionchain.motor`).
"""
from __future__ import annotations

import math
from abc import abstractmethod

import numpy as np

from ..motor import (PROFILES, DCServoMotor, DCServoParams, InductionMotor, InductionParams)
from ..params import check_finite
from .lifecycle import RUNTIME_ID, ModelBase, StateError, probe_dependencies
from .variables import TINY, Var, numbered

__all__ = ["MotorStateError", "DCServoModel", "InductionModel", "MOTOR_MODELS",
           "RUNTIME_ID", "motor_dependencies", "TINY"]

class MotorStateError(StateError):
    """A serialized or restored FMU state that does not belong to this model (the slave glue
    reports a :class:`~torsionchain.fmu.model.StateError` as a refused state)."""


# --------------------------------------------------------------------------- variables
_D = DCServoParams()
_W0 = Var("w0", "input", "rad/s", "AngularVelocity",
           "Measured rotor speed w0 (motor axis), from the drive train; held constant over each "
           "communication step", 0.0, display_unit="rev/min", role="TC_R_M_IN_W0")

DC_PARAMETERS = numbered("TC_R_M_PARAM", (
    Var("R", "parameter", "Ohm", "Resistance", "Armature resistance; must be > 0", _D.R, TINY),
    Var("L", "parameter", "H", "Inductance", "Armature inductance; must be > 0", _D.L, TINY),
    Var("kt", "parameter", "N.m/A", "TorqueConstant",
         "Torque constant kt = back-EMF constant ke (N.m/A = V.s/rad); M0 = kt i, back EMF kt w0; "
         "must be > 0", _D.kt, TINY),
    Var("Kp", "parameter", "V.s/rad", None,
         "Proportional gain of the PI speed controller, v = Kp (w_set - w0) + Ki z; must be >= 0",
         _D.Kp, 0.0),
    Var("Ki", "parameter", "V/rad", None,
         "Integral gain of the PI speed controller (z = integral of the speed error, rad); "
         "must be >= 0", _D.Ki, 0.0),
    Var("U_max", "parameter", "V", "Voltage",
         "Voltage limit |u| <= U_max with anti-windup (integrator frozen while the demand exceeds "
         "the limit); 0 = no limit; must be >= 0", 0.0, 0.0),
    Var("profile", "parameter", None, None,
         "Reference speed profile: 0 = trapezoid (eps0, tp, tT), 1 = constant (w_const), "
         "2 = the input w_ref", 0.0, 0.0, 2.0, type="Integer"),
    Var("eps0", "parameter", "rad/s2", "AngularAcceleration",
         "Trapezoid: acceleration of the run-up 0..tp (the speed then ramps down to 0 at tT)",
         _D.eps0),
    Var("tp", "parameter", "s", "Time", "Trapezoid: end of the run-up; must be > 0", _D.tp, TINY),
    Var("tT", "parameter", "s", "Time", "Trapezoid: end of the braking (speed 0); must be > tp",
         _D.tT, TINY),
    Var("w_const", "parameter", "rad/s", "AngularVelocity", "Constant profile: the reference speed",
         0.0, display_unit="rev/min"),
    Var("i_start", "parameter", "A", "ElectricCurrent", "Initial armature current", 0.0),
    Var("z_start", "parameter", "rad", "Angle", "Initial value of the PI integrator state z", 0.0),
))

DC_INPUTS = (
    _W0,
    Var("w_ref", "input", "rad/s", "AngularVelocity",
         "Reference speed, used when profile = 2 (held constant over each communication step)", 0.0,
         display_unit="rev/min", role="TC_R_M_IN_WREF", index=1),
)

DC_OUTPUTS = numbered("TC_R_M_OUT", (
    Var("M0", "output", "N.m", "Torque",
         "Drive torque on the rotor, M0 = kt i (positive along positive q0)"),
    Var("i", "output", "A", "ElectricCurrent", "Armature current"),
    Var("u", "output", "V", "Voltage",
         "Terminal voltage from the PI controller (limited to +-U_max when U_max > 0)"),
    Var("w_set", "output", "rad/s", "AngularVelocity", "Reference speed in use", display_unit="rev/min"),
    Var("e", "output", "rad/s", "AngularVelocity", "Speed error w_set - w0"),
))

_IM = InductionParams()
IM_PARAMETERS = numbered("TC_R_M_PARAM", (
    Var("M_k", "parameter", "N.m", "Torque", "Breakdown (pull-out) torque of the Kloss curve; "
         "must be > 0", _IM.M_k, TINY),
    Var("s_k", "parameter", "1", None, "Breakdown slip of the Kloss curve; must be in (0, 1)",
         _IM.s_k, TINY, 1.0),
    Var("w_sync", "parameter", "rad/s", "AngularVelocity",
         "Synchronous speed in the motor axis (2 pi f / pole pairs); must be > 0", _IM.w_sync, TINY,
         display_unit="rev/min"),
    Var("T_e", "parameter", "s", "Time",
         "Electromagnetic time constant, T_e dM/dt + M = M_st(w0); must be > 0", _IM.T_e, TINY),
    Var("M_start", "parameter", "N.m", "Torque", "Initial torque M at the start time", 0.0),
))
IM_INPUTS = (_W0,)
IM_OUTPUTS = numbered("TC_R_M_OUT", (
    Var("M0", "output", "N.m", "Torque",
         "Drive torque on the rotor (the lagged Kloss torque M; positive along positive q0)"),
    Var("s", "output", "1", None,
         "Slip s = (w_sync - w0)/w_sync (s < 0: generator region, braking torque)"),
    Var("M_st", "output", "N.m", "Torque",
         "Static Kloss torque at the current speed, 2 M_k/(s/s_k + s_k/s) (0 at s = 0)"),
))


# --------------------------------------------------------------------------- models
class _MotorModel(ModelBase):
    PARAMETERS: tuple = ()
    STARTS: tuple = ()          # parameter names of the initial state, in state order
    STATE_FORMAT = "torsionchain-motor-fmu-state"
    MAGIC = b"TCMOTST1"
    STATE_ERROR = MotorStateError
    SET_CALL = "fmi2Set"

    @classmethod
    def parameters(cls) -> tuple:
        return cls.PARAMETERS

    def __init__(self):
        super().__init__()
        self._motor = None

    # ------------------------------------------------------------------ build
    @classmethod
    def _build(cls, values):
        """Validate; return ``(motor, x0)``.  Raises ParameterError naming the variable."""
        motor = cls._make_motor(values)
        x0 = np.array([check_finite(n, values[n]) for n in cls.STARTS])
        return motor, x0

    @classmethod
    def _assemble(cls, values):
        return cls._build(values)

    def _attach(self, motor, s=None):
        self._motor = motor

    def _live(self):
        return self._motor

    def _rebuild(self, values):
        pnames = [v.name for v in self.PARAMETERS]
        if self._motor is not None and all(values[n] == self.values[n] for n in pnames):
            return self._motor            # same parameters: keep it (and its exponential cache)
        return self._build(values)[0]

    # ------------------------------------------------------------------ stepping / outputs
    def _advance(self, t, h):
        with np.errstate(all="ignore"):
            return self._motor.step(self.x, t, h, self.values["w0"], self._w_ref())

    def _w_ref(self):
        return self.values.get("w_ref")

    def _output_values(self, motor, x) -> dict:
        t = self.time if self.phase not in ("instantiated", "initialization") else self.start_time
        with np.errstate(all="ignore"):
            out = motor.outputs(t, x, self.values["w0"], self._w_ref())
        return {v.name: float(out[v.name]) for v in self.OUTPUTS}

    # ------------------------------------------------------------------ to implement
    @classmethod
    @abstractmethod
    def _make_motor(cls, values):
        """The :mod:`torsionchain.motor` motor of the parameters ``values``.  Raises ParameterError."""

    def summary(self) -> str:
        if self._motor is None:
            return f"{self.kind}: not initialized"
        p = self._motor.p.as_dict()
        return f"{self.kind}: " + ", ".join(f"{k} = {v!r}" for k, v in p.items()) + "; exact steps, inputs held"


class DCServoModel(_MotorModel):
    """PI speed-controlled DC motor (``torsionchain.motor.DCServoMotor``)."""

    kind = "DCServoMotor"
    N_STATE = 2
    PARAMETERS = DC_PARAMETERS
    INPUTS = DC_INPUTS
    OUTPUTS = DC_OUTPUTS
    STARTS = ("i_start", "z_start")

    @classmethod
    def _make_motor(cls, v):
        return DCServoMotor(DCServoParams(
            R=v["R"], L=v["L"], kt=v["kt"], Kp=v["Kp"], Ki=v["Ki"], U_max=v["U_max"],
            profile=v["profile"], eps0=v["eps0"], tp=v["tp"], tT=v["tT"], w_const=v["w_const"]))

    def _w_ref(self):
        return self.values["w_ref"] if int(self.values["profile"]) == PROFILES["input"] else None


class InductionModel(_MotorModel):
    """Kloss-curve induction motor with an electromagnetic lag (``torsionchain.motor.InductionMotor``)."""

    kind = "InductionMotor"
    N_STATE = 1
    PARAMETERS = IM_PARAMETERS
    INPUTS = IM_INPUTS
    OUTPUTS = IM_OUTPUTS
    STARTS = ("M_start",)

    @classmethod
    def _make_motor(cls, v):
        return InductionMotor(InductionParams(M_k=v["M_k"], s_k=v["s_k"], w_sync=v["w_sync"], T_e=v["T_e"]))

    def _w_ref(self):
        return None


MOTOR_MODELS = {m.kind: m for m in (DCServoModel, InductionModel)}


def motor_dependencies(model_cls, seed: int = 20240607):
    """Structural dependencies of the outputs, found by perturbation at random valid points.

    Returns ``(step, initial)`` as :func:`torsionchain.fmu.model.dependencies`: ``step[out]``
    the inputs ``out`` depends on directly in step mode, ``initial[out]`` the inputs and
    parameters of its initial value.  Every integer choice (the DC profile) is tried and the
    union taken, so the lists hold for any parameter values.
    """
    rng = np.random.default_rng(seed)
    choices = [{}]
    if "profile" in model_cls.settable_names():
        # every profile, and start times in the run-up and in the braking of the trapezoid
        choices = [{"profile": float(c), "_t0": f} for c in sorted(PROFILES.values()) for f in (0.5, 1.5)]
    names = [v.name for v in model_cls.OUTPUTS]
    step = {n: set() for n in names}
    initial = {n: set() for n in names}
    for choice in choices:
        choice = dict(choice)
        t0_factor = choice.pop("_t0", 0.5)
        base = {}
        for v in model_cls.INPUTS + model_cls.PARAMETERS:
            if v.name in choice:
                base[v.name] = choice[v.name]
            elif v.min is not None and v.min > 0.0:
                lo = float(v.start) * 0.5
                hi = min(float(v.start) * 2.0, v.max * 0.999 if v.max is not None else math.inf)
                base[v.name] = float(rng.uniform(lo, hi))
            else:
                base[v.name] = float(rng.uniform(0.5, 2.0)) * (1.0 if v.min is not None else
                                                                 (1 if rng.random() < 0.5 else -1))
        base["tT"] = base["tp"] * 2.5 if "tT" in base else None
        if base.get("tT") is None:
            base.pop("tT", None)
        if "U_max" in base:
            base["U_max"] = 0.0          # the limit would hide dependencies where it clips
        t0 = t0_factor * float(rng.uniform(0.8, 1.2)) * base.get("tp", 1.0)
        state = rng.uniform(-1.0, 1.0, model_cls.N_STATE)

        st, ini = probe_dependencies(model_cls, base, state, t0=t0, fixed=choice,
                                     perturb=lambda n, x: x * 1.001 + (1e-3 if n != "s_k" else 0.0))
        for n in names:
            step[n].update(st[n])
            initial[n].update(ini[n])
        if choice:                        # the choice itself is a parameter the outputs may use
            for n in names:
                if initial[n] & {"eps0", "tp", "tT", "w_const", "w_ref"}:
                    initial[n].add("profile")
    order = {v.name: k for k, v in enumerate(model_cls.variables())}
    return ({n: sorted(s, key=order.get) for n, s in step.items()},
            {n: sorted(s, key=order.get) for n, s in initial.items()})
