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

import hashlib
import importlib
import json
import math
from dataclasses import dataclass

import numpy as np

from ..motor import (PROFILES, DCServoMotor, DCServoParams, InductionMotor, InductionParams)
from ..params import ParameterError, check_finite
from .model import StateError

__all__ = ["MVar", "MOTOR_UNITS", "MotorStateError", "DCServoModel", "InductionModel", "MOTOR_MODELS",
           "RUNTIME_ID", "motor_dependencies", "TINY"]

TINY = 2.2250738585072014e-308

_root = importlib.import_module(__name__.split(".")[0])
#: identity of the code that runs: the bundled runtime's content hash ("dev" outside an FMU)
RUNTIME_ID = str(getattr(_root, "RUNTIME_HASH", "dev"))

_DEG = 180.0 / math.pi
#: unit name -> (SI base-unit exponents, ((display unit, factor), ...)); display = factor * value
MOTOR_UNITS = {
    "rad": ({"rad": 1}, (("deg", _DEG),)),
    "rad/s": ({"rad": 1, "s": -1}, (("rev/min", 30.0 / math.pi), ("deg/s", _DEG))),
    "rad/s2": ({"rad": 1, "s": -2}, (("deg/s2", _DEG),)),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, ()),
    "s": ({"s": 1}, (("ms", 1000.0),)),
    "A": ({"A": 1}, ()),
    "V": ({"kg": 1, "m": 2, "s": -3, "A": -1}, ()),
    "Ohm": ({"kg": 1, "m": 2, "s": -3, "A": -2}, ()),
    "H": ({"kg": 1, "m": 2, "s": -2, "A": -2}, (("mH", 1000.0),)),
    "N.m/A": ({"kg": 1, "m": 2, "s": -2, "A": -1}, ()),
    "V.s/rad": ({"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1}, ()),
    "V/rad": ({"kg": 1, "m": 2, "s": -3, "A": -1, "rad": -1}, ()),
    "1": ({}, (("%", 100.0),)),
}


@dataclass(frozen=True)
class MVar:
    """One motor-FMU variable (Real unless ``type == "Integer"``)."""

    name: str
    causality: str            # "parameter" | "input" | "output"
    unit: str | None
    quantity: str | None
    description: str
    start: float | None = None
    min: float | None = None
    max: float | None = None
    display_unit: str | None = None
    type: str = "Real"


class MotorStateError(StateError):
    """A serialized or restored FMU state that does not belong to this model (the slave glue
    reports a :class:`~torsionchain.fmu.model.StateError` as a refused state)."""


# --------------------------------------------------------------------------- variables
_D = DCServoParams()
_W0 = MVar("w0", "input", "rad/s", "AngularVelocity",
           "Measured rotor speed w0 (motor axis), from the drive train; held constant over each "
           "communication step", 0.0, display_unit="rev/min")

DC_PARAMETERS = (
    MVar("R", "parameter", "Ohm", "Resistance", "Armature resistance; must be > 0", _D.R, TINY),
    MVar("L", "parameter", "H", "Inductance", "Armature inductance; must be > 0", _D.L, TINY),
    MVar("kt", "parameter", "N.m/A", "TorqueConstant",
         "Torque constant kt = back-EMF constant ke (N.m/A = V.s/rad); M0 = kt i, back EMF kt w0; "
         "must be > 0", _D.kt, TINY),
    MVar("Kp", "parameter", "V.s/rad", None,
         "Proportional gain of the PI speed controller, v = Kp (w_set - w0) + Ki z; must be >= 0",
         _D.Kp, 0.0),
    MVar("Ki", "parameter", "V/rad", None,
         "Integral gain of the PI speed controller (z = integral of the speed error, rad); "
         "must be >= 0", _D.Ki, 0.0),
    MVar("U_max", "parameter", "V", "Voltage",
         "Voltage limit |u| <= U_max with anti-windup (integrator frozen while the demand exceeds "
         "the limit); 0 = no limit; must be >= 0", 0.0, 0.0),
    MVar("profile", "parameter", None, None,
         "Reference speed profile: 0 = trapezoid (eps0, tp, tT), 1 = constant (w_const), "
         "2 = the input w_ref", 0.0, 0.0, 2.0, type="Integer"),
    MVar("eps0", "parameter", "rad/s2", "AngularAcceleration",
         "Trapezoid: acceleration of the run-up 0..tp (the speed then ramps down to 0 at tT)",
         _D.eps0),
    MVar("tp", "parameter", "s", "Time", "Trapezoid: end of the run-up; must be > 0", _D.tp, TINY),
    MVar("tT", "parameter", "s", "Time", "Trapezoid: end of the braking (speed 0); must be > tp",
         _D.tT, TINY),
    MVar("w_const", "parameter", "rad/s", "AngularVelocity", "Constant profile: the reference speed",
         0.0, display_unit="rev/min"),
    MVar("i_start", "parameter", "A", "ElectricCurrent", "Initial armature current", 0.0),
    MVar("z_start", "parameter", "rad", "Angle", "Initial value of the PI integrator state z", 0.0),
)

DC_INPUTS = (
    _W0,
    MVar("w_ref", "input", "rad/s", "AngularVelocity",
         "Reference speed, used when profile = 2 (held constant over each communication step)", 0.0,
         display_unit="rev/min"),
)

DC_OUTPUTS = (
    MVar("M0", "output", "N.m", "Torque",
         "Drive torque on the rotor, M0 = kt i (positive along positive q0)"),
    MVar("i", "output", "A", "ElectricCurrent", "Armature current"),
    MVar("u", "output", "V", "Voltage",
         "Terminal voltage from the PI controller (limited to +-U_max when U_max > 0)"),
    MVar("w_set", "output", "rad/s", "AngularVelocity", "Reference speed in use", display_unit="rev/min"),
    MVar("e", "output", "rad/s", "AngularVelocity", "Speed error w_set - w0"),
)

_IM = InductionParams()
IM_PARAMETERS = (
    MVar("M_k", "parameter", "N.m", "Torque", "Breakdown (pull-out) torque of the Kloss curve; "
         "must be > 0", _IM.M_k, TINY),
    MVar("s_k", "parameter", "1", None, "Breakdown slip of the Kloss curve; must be in (0, 1)",
         _IM.s_k, TINY, 1.0),
    MVar("w_sync", "parameter", "rad/s", "AngularVelocity",
         "Synchronous speed in the motor axis (2 pi f / pole pairs); must be > 0", _IM.w_sync, TINY,
         display_unit="rev/min"),
    MVar("T_e", "parameter", "s", "Time",
         "Electromagnetic time constant, T_e dM/dt + M = M_st(w0); must be > 0", _IM.T_e, TINY),
    MVar("M_start", "parameter", "N.m", "Torque", "Initial torque M at the start time", 0.0),
)
IM_INPUTS = (_W0,)
IM_OUTPUTS = (
    MVar("M0", "output", "N.m", "Torque",
         "Drive torque on the rotor (the lagged Kloss torque M; positive along positive q0)"),
    MVar("s", "output", "1", None,
         "Slip s = (w_sync - w0)/w_sync (s < 0: generator region, braking torque)"),
    MVar("M_st", "output", "N.m", "Torque",
         "Static Kloss torque at the current speed, 2 M_k/(s/s_k + s_k/s) (0 at s = 0)"),
)


# --------------------------------------------------------------------------- models
class _MotorModel:
    kind = ""
    N_STATE = 0
    PARAMETERS: tuple = ()
    INPUTS: tuple = ()
    OUTPUTS: tuple = ()
    STARTS: tuple = ()          # parameter names of the initial state, in state order

    @classmethod
    def parameters(cls) -> tuple:
        return cls.PARAMETERS

    @classmethod
    def variables(cls) -> tuple:
        """All variables in value-reference order: inputs, outputs, parameters."""
        return cls.INPUTS + cls.OUTPUTS + cls.PARAMETERS

    @classmethod
    def settable_names(cls) -> tuple:
        return tuple(v.name for v in cls.INPUTS + cls.PARAMETERS)

    def __init__(self):
        self.values = {v.name: float(v.start) for v in self.INPUTS + self.PARAMETERS}
        self._meta = {v.name: v for v in self.variables()}
        self._input_names = tuple(v.name for v in self.INPUTS)
        self.phase = "instantiated"
        self.start_time = 0.0
        self.time = 0.0
        self.x = np.zeros(self.N_STATE)
        self.init_error = None
        self._motor = None
        self._provisional = None
        self._out = None

    # ------------------------------------------------------------------ build
    @classmethod
    def _build(cls, values):
        """Validate; return ``(motor, x0)``.  Raises ParameterError naming the variable."""
        motor = cls._make_motor(values)
        x0 = np.array([check_finite(n, values[n]) for n in cls.STARTS])
        return motor, x0

    def _current(self):
        if self.phase in ("instantiated", "initialization"):
            if self._provisional is None:
                try:
                    self._provisional = self._build(self.values)
                except Exception:  # noqa: BLE001
                    self._provisional = (None, None)
            return self._provisional
        return self._motor, self.x

    # ------------------------------------------------------------------ variable access
    def get(self, name: str) -> float:
        if name in self.values:
            v = self.values[name]
            return int(v) if self._meta[name].type == "Integer" else v
        return self.outputs()[name]

    def set(self, name: str, value) -> list:
        meta = self._meta.get(name)
        if meta is None:
            return [("error", f"unknown variable {name!r}")]
        value = float(value)
        if meta.causality == "input":
            self.values[name] = value
            self._out = None
            if not math.isfinite(value):
                return [("warning", f"input {name} = {value!r} is not finite; the next doStep will be "
                                    "discarded unless it is set to a finite value")]
            return []
        if meta.causality == "parameter":
            if self.phase not in ("instantiated", "initialization"):
                return [("error", f"parameter {name} is fixed after initialization; "
                                  f"fmi2Set({name} = {value!r}) ignored")]
            self.values[name] = value
            self._provisional = None
            self._out = None
            return []
        return [("error", f"{name} is an output and cannot be set; fmi2Set ignored")]

    # ------------------------------------------------------------------ lifecycle
    def setup(self, start_time: float):
        self.start_time = float(start_time)
        self.time = self.start_time

    def enter_initialization(self) -> list:
        if self.phase != "instantiated":
            return [("error", f"fmi2EnterInitializationMode called in phase {self.phase!r}; ignored")]
        self.phase = "initialization"
        return []

    def exit_initialization(self) -> list:
        if self.phase in ("step", "terminated"):
            return [("error", f"fmi2ExitInitializationMode called in phase {self.phase!r}; ignored")]
        try:
            check_finite("startTime", self.start_time)
            motor, x0 = self._build(self.values)
        except ParameterError as e:
            self.phase = "error"
            self.init_error = str(e)
            raise
        self._motor = motor
        self.x = x0
        self.time = self.start_time
        self.phase = "step"
        self.init_error = None
        self._out = None
        return []

    def terminate(self):
        self.phase = "terminated"

    def step(self, t: float, h: float) -> tuple:
        """One communication step; returns ``(ok, [(level, message), ...])``."""
        t, h = float(t), float(h)
        if self.phase != "step":
            why = {"error": f"initialization failed ({self.init_error})",
                   "terminated": "the instance is terminated"}.get(
                self.phase, "fmi2ExitInitializationMode has not been called")
            return False, [("error", f"fmi2DoStep refused: {why}")]
        if not (math.isfinite(h) and h > 0.0):
            return False, [("error", f"communication step size must be > 0 and finite, got {h!r} "
                                     f"at t={t!r}; step discarded, state unchanged")]
        if not math.isfinite(t):
            return False, [("error", f"currentCommunicationPoint = {t!r} is not finite; step discarded")]
        bad = [f"{n} = {self.values[n]!r}" for n in self._input_names if not math.isfinite(self.values[n])]
        if bad:
            return False, [("error", f"non-finite input ({', '.join(bad)}) at t={t!r}; "
                                     "step discarded, state unchanged")]
        msgs = []
        if abs(t - self.time) > 1e-9 * max(1.0, abs(t), abs(self.time)):
            msgs.append(("warning", f"currentCommunicationPoint {t!r} differs from the end of the last "
                                    f"step {self.time!r}; continuing from the current state"))
        with np.errstate(all="ignore"):
            x = self._motor.step(self.x, t, h, self.values["w0"], self._w_ref())
        if not np.all(np.isfinite(x)):
            msgs.append(("error", f"the step t={t!r}, h={h!r} gave a non-finite state; "
                                  "step discarded, state unchanged"))
            return False, msgs
        self.x = x
        self.time = t + h
        self._out = None
        return True, msgs

    def _w_ref(self):
        return self.values.get("w_ref")

    def outputs(self) -> dict:
        if self._out is None:
            motor, x = self._current()
            if motor is None:
                self._out = {v.name: float("nan") for v in self.OUTPUTS}
            else:
                t = self.time if self.phase not in ("instantiated", "initialization") else self.start_time
                with np.errstate(all="ignore"):
                    out = motor.outputs(t, x, self.values["w0"], self._w_ref())
                self._out = {v.name: float(out[v.name]) for v in self.OUTPUTS}
        return self._out

    # ------------------------------------------------------------------ state
    def snapshot(self) -> dict:
        return {
            "format": "torsionchain-motor-fmu-state",
            "version": 1,
            "model": self.kind,
            "runtime": RUNTIME_ID,
            "phase": self.phase,
            "start_time": float(self.start_time),
            "time": float(self.time),
            "x": [float(v) for v in self.x],
            "values": {k: float(v) for k, v in self.values.items()},
            "init_error": self.init_error,
        }

    @classmethod
    def check_snapshot(cls, s) -> dict:
        if not isinstance(s, dict):
            raise MotorStateError(f"not an FMU state of {cls.kind} (got {type(s).__name__})")
        expected = {"format", "version", "model", "runtime", "phase", "start_time", "time", "x",
                    "values", "init_error"}
        if set(s) != expected:
            raise MotorStateError(f"state has keys {sorted(s)}, expected {sorted(expected)}")
        if s["format"] != "torsionchain-motor-fmu-state" or s["version"] != 1:
            raise MotorStateError(f"unknown state format {s['format']!r} version {s['version']!r}")
        if s["model"] != cls.kind:
            raise MotorStateError(f"state belongs to {s['model']!r}, not {cls.kind!r}")
        if s["runtime"] != RUNTIME_ID:
            raise MotorStateError(f"state was made by runtime {s['runtime']!r}; this FMU runs {RUNTIME_ID!r}")
        if s["phase"] not in ("instantiated", "initialization", "step", "error", "terminated"):
            raise MotorStateError(f"unknown phase {s['phase']!r}")
        if not isinstance(s["values"], dict) or set(s["values"]) != set(cls.settable_names()):
            raise MotorStateError("state does not hold exactly this model's parameters and inputs")
        if not isinstance(s["x"], list) or len(s["x"]) != cls.N_STATE:
            raise MotorStateError(f"state vector must have {cls.N_STATE} entries")
        floats = [s["start_time"], s["time"], *s["x"], *s["values"].values()]
        if not all(isinstance(v, float) for v in floats):
            raise MotorStateError("state holds non-float numbers")
        if s["init_error"] is not None and not isinstance(s["init_error"], str):
            raise MotorStateError("bad init_error")
        return s

    def restore(self, s) -> None:
        s = self.check_snapshot(s)
        values = {k: float(v) for k, v in s["values"].items()}
        motor = None
        if s["phase"] in ("step", "terminated"):
            pnames = [v.name for v in self.PARAMETERS]
            if self._motor is not None and all(values[n] == self.values[n] for n in pnames):
                motor = self._motor           # same parameters: keep it (and its exponential cache)
            else:
                try:
                    motor, _ = self._build(values)
                except ParameterError as e:
                    raise MotorStateError(f"state holds invalid parameters: {e}") from None
        self.values = values
        self.phase = s["phase"]
        self.start_time = s["start_time"]
        self.time = s["time"]
        self.x = np.array(s["x"], dtype=float)
        self.init_error = s["init_error"]
        self._provisional = None
        self._out = None
        self._motor = motor

    MAGIC = b"TCMOTST1"

    @classmethod
    def to_bytes(cls, s) -> bytes:
        s = cls.check_snapshot(s)
        enc = dict(s)
        enc["start_time"] = s["start_time"].hex()
        enc["time"] = s["time"].hex()
        enc["x"] = [v.hex() for v in s["x"]]
        enc["values"] = {k: v.hex() for k, v in s["values"].items()}
        payload = json.dumps(enc, sort_keys=True, separators=(",", ":"), ensure_ascii=True).encode("ascii")
        return cls.MAGIC + hashlib.sha256(payload).digest() + payload

    @classmethod
    def from_bytes(cls, data) -> dict:
        if not isinstance(data, (bytes, bytearray)):
            raise MotorStateError(f"serialized state must be bytes, got {type(data).__name__}")
        data = bytes(data)
        head = len(cls.MAGIC) + 32
        if len(data) <= head or not data.startswith(cls.MAGIC):
            raise MotorStateError(f"not a serialized {cls.kind} state ({len(data)} bytes, bad header)")
        digest, payload = data[len(cls.MAGIC):head], data[head:]
        if hashlib.sha256(payload).digest() != digest:
            raise MotorStateError(f"serialized {cls.kind} state is corrupted (checksum mismatch)")
        try:
            enc = json.loads(payload.decode("ascii"))
            s = dict(enc)
            s["start_time"] = float.fromhex(enc["start_time"])
            s["time"] = float.fromhex(enc["time"])
            s["x"] = [float.fromhex(v) for v in enc["x"]]
            s["values"] = {k: float.fromhex(v) for k, v in enc["values"].items()}
        except (ValueError, KeyError, TypeError, AttributeError, UnicodeDecodeError) as e:
            raise MotorStateError(f"serialized {cls.kind} state is malformed: {e}") from None
        return cls.check_snapshot(s)

    # ------------------------------------------------------------------ to implement
    @classmethod
    def _make_motor(cls, values):
        raise NotImplementedError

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

        def initial_outputs(vals):
            m = model_cls()
            m.setup(t0)
            for k, v in vals.items():
                m.set(k, v)
            m.enter_initialization()
            return m.outputs()

        def step_outputs(vals):
            m = model_cls()
            m.setup(t0)
            for k, v in vals.items():
                m.set(k, v)
            m.enter_initialization()
            m.exit_initialization()
            m.x = m.x + state
            m._out = None
            return m.outputs()

        ref_i, ref_s = initial_outputs(base), step_outputs(base)
        for v in model_cls.INPUTS + model_cls.PARAMETERS:
            if v.name in choice:
                continue
            pert = dict(base)
            pert[v.name] = base[v.name] * 1.001 + (1e-3 if v.name != "s_k" else 0.0)
            o = initial_outputs(pert)
            for n in names:
                if o[n] != ref_i[n]:
                    initial[n].add(v.name)
            if v.causality == "input":
                o = step_outputs(pert)
                for n in names:
                    if o[n] != ref_s[n]:
                        step[n].add(v.name)
        if choice:                        # the choice itself is a parameter the outputs may use
            for n in names:
                if initial[n] & {"eps0", "tp", "tT", "w_const", "w_ref"}:
                    initial[n].add("profile")
    order = {v.name: k for k, v in enumerate(model_cls.variables())}
    return ({n: sorted(s, key=order.get) for n, s in step.items()},
            {n: sorted(s, key=order.get) for n, s in initial.items()})
