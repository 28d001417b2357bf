"""The servo axis as a co-simulation: ``ServoDrive`` + ``GearTrainTorque``, and its exact reference.

The coupled system (the sampled cascade controller of :mod:`torsionchain.servo` closing its loops
around the free chain, eq 11)::

    master: phi_ref, w_ref, a_ref (the position command) --> ServoDrive
    ServoDrive.M0 [N.m]   --> GearTrainTorque.M0
    GearTrainTorque.phi0  --> ServoDrive.phi0     (motor encoder, motor axis)
    GearTrainTorque.w0    --> ServoDrive.w0
    GearTrainTorque.phi3  --> ServoDrive.phiN     (the actuating element on the motor axis, eq 1)
    GearTrainTorque.Mc = the drag torque on the actuating element (constant)

The drive's instance is named ``motor`` as in every scenario (result labels ``motor.M0``,
``motor.M_cmd``).  The command is the system's input: every engine's master sets it at each
communication point from the paper's run-up and braking (:func:`torsionchain.profiles.trapezoid`).
``ServoDrive`` samples its inputs at ``k Ts`` inside and has no direct feedthrough (one sample of
computation delay), so the communication step must be ``Ts / m`` (``m`` a whole number): then every
sample instant is a communication point, and the inputs the drive samples are the gear train's
outputs there.

The reference (:func:`torsionchain.cosim.monolithic.servo_reference`) is the exact sampled closed loop of
:func:`torsionchain.servo.closed_loop` (the chain and the current lag discretized exactly at ``Ts``,
the delay as a state), carried between the samples by the plant's exact zero-order hold of the held
command: exact at every point of the grid ``k Ts / m``.  Only numpy is imported at the top.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np

from ..params import ParameterError, check_finite, check_positive, reject_unknown
from .system import GEAR_SIGNALS, _check_grid, _gear_section, _gear_values, _run_section, _section

__all__ = ["SERVO_FMU", "SERVO_SIGNALS", "SERVO_GEAR_SIGNALS", "ServoSystem", "servo_system_from_mapping",
           "is_servo", "command_source", "COMMAND_INPUTS", "FEEDBACK_CONNECTIONS"]

SERVO_FMU = "ServoDrive"
#: signals recorded from the drive (labels "motor.<name>") and from the gear train ("gear.<name>")
SERVO_SIGNALS = ("M0", "M_cmd")
SERVO_GEAR_SIGNALS = (*GEAR_SIGNALS, "phi0", "phi3")
#: the ServoDrive inputs the master sets (the position command) and those the gear train feeds
COMMAND_INPUTS = ("phi_ref", "w_ref", "a_ref")
#: (gear output, drive input) of the feedback connections
FEEDBACK_CONNECTIONS = (("phi0", "phi0"), ("w0", "w0"), ("phi3", "phiN"))
_MOTION_KEYS = ("eps0", "tp", "tT")


def is_servo(system) -> bool:
    return isinstance(system, ServoSystem)


def command_source(motion: dict, Ts: float):
    """``command(t) -> [phi_ref, w_ref, a_ref]``: the position command of ``motion`` at the sample
    instant ``k Ts`` nearest to ``t`` (the drive reads it only there; ``k Ts`` is the float the
    reference evaluates, so a switching time on the grid falls on the same side in both)."""
    from ..profiles import trapezoid  # noqa: PLC0415

    prof = trapezoid(motion["eps0"], motion["tp"], motion["tT"])

    def command(t: float) -> list:
        ts = float(round(t / Ts)) * Ts
        return [float(prof.phi(ts)), float(prof.w(ts)), float(prof.eps(ts))]
    return command


def _servo_values(given: dict) -> dict:
    """The ``[servo]`` table as :class:`~torsionchain.servo.ServoParams` fields, checked for the FMU."""
    from ..servo import ServoParams, servo_from_mapping  # noqa: PLC0415

    p = given if isinstance(given, ServoParams) else servo_from_mapping(dict(given))
    if p.Ts <= 0.0:
        raise ParameterError("servo.Ts", p.Ts, "must be > 0: the ServoDrive FMU is the sampled controller")
    if p.current != "lag":
        raise ParameterError("servo.current", p.current, "the ServoDrive FMU has the current loop as the lag "
                                                         "T_i only (current = \"lag\")")
    if p.M_max != 0.0:
        raise ParameterError("servo.M_max", p.M_max, "the ServoDrive FMU has no torque limit (the loop is "
                                                     "linear); leave M_max out")
    return p.as_dict()


def _motion_values(given: dict) -> dict:
    from ..params import Motion  # noqa: PLC0415

    if not isinstance(given, dict):
        raise ParameterError("motion", given, "must be a table")
    reject_unknown("motion", given, set(_MOTION_KEYS))
    base = Motion()
    vals = {k: check_finite(f"motion.{k}", given.get(k, getattr(base, k))) for k in _MOTION_KEYS}
    if "tp" in given and "tT" not in given:
        vals["tT"] = 2.0 * vals["tp"]
    Motion(**vals, t_end=max(vals["tT"], 1.0))           # validates tp, tT > 0, tT > tp
    return vals


@dataclass(frozen=True)
class ServoSystem:
    """``ServoDrive`` + ``GearTrainTorque`` + the position command + run settings, validated.

    Parameters
    ----------
    servo : dict
        :class:`~torsionchain.servo.ServoParams` fields (``Ts > 0``, ``current = "lag"``, no ``M_max``).
    gear : dict
        The 12 physical four-mass parameters of ``GearTrainTorque`` (dampings default to 0).
    motion : dict
        The position command, the paper's run-up and braking: ``eps0`` [rad/s^2], ``tp``, ``tT`` [s]
        (:func:`torsionchain.profiles.trapezoid`; defaults :class:`~torsionchain.params.Motion`'s).
    Mc : float
        Drag torque on the actuating element [N.m] (own axis).
    stop_time, step : float
        [s]; the step divides the stop time and is ``Ts / m`` for a whole ``m``.
    tol, max_iter, coupling :
        As :class:`~torsionchain.cosim.system.CoupledSystem` (``coupling`` of the iterative master).
    """

    servo: dict = field(default_factory=dict)
    gear: dict = field(default_factory=dict)
    motion: dict = field(default_factory=dict)
    Mc: float = 0.0
    stop_time: float = 1.0
    step: float = 1.25e-4
    tol: float = 1e-10
    max_iter: int = 30
    coupling: str = "mean"

    def __post_init__(self):
        object.__setattr__(self, "servo", _servo_values(self.servo))
        object.__setattr__(self, "gear", _gear_values(self.gear))
        object.__setattr__(self, "motion", _motion_values(self.motion))
        object.__setattr__(self, "Mc", check_finite("run.Mc", self.Mc))
        T, h = _check_grid(self.stop_time, self.step)
        Ts = self.servo["Ts"]
        m = Ts / h
        if abs(m - round(m)) > 1e-9 * max(m, 1.0) or round(m) < 1:
            raise ParameterError("run.step", self.step, f"must be Ts/m for a whole m >= 1 (Ts = {Ts!r}): the "
                                                        "drive samples its inputs at communication points")
        object.__setattr__(self, "stop_time", T)
        object.__setattr__(self, "step", h)
        object.__setattr__(self, "tol", check_positive("run.tol", self.tol))
        if isinstance(self.max_iter, bool) or not isinstance(self.max_iter, int) or self.max_iter < 1:
            raise ParameterError("run.max_iter", self.max_iter, "must be an integer >= 1")
        if self.coupling not in ("mean", "end"):
            raise ParameterError("run.coupling", self.coupling, "must be 'mean' or 'end'")

    # ------------------------------------------------------------------ what the engines and the CLI use
    motor_type = SERVO_FMU
    #: no backlash or friction: the linear chain (the exact reference applies)
    is_linear = True

    @property
    def links(self) -> dict:
        return {}

    @property
    def n_steps(self) -> int:
        return int(round(self.stop_time / self.step))

    @property
    def grid(self) -> np.ndarray:
        return np.array([k * self.step for k in range(self.n_steps + 1)])

    @property
    def substeps(self) -> int:
        """``m = Ts / step``: communication steps per controller sample."""
        return int(round(self.servo["Ts"] / self.step))

    def with_step(self, step: float) -> "ServoSystem":
        return replace(self, step=step)

    def to_dict(self) -> dict:
        """JSON-able fields; ``ServoSystem(**d)`` gives the system back."""
        return asdict(self)

    def params(self):
        """The controller as :class:`~torsionchain.servo.ServoParams`."""
        from ..servo import ServoParams  # noqa: PLC0415

        return ServoParams(**self.servo)

    def chain(self):
        """The gear train reduced to the motor axis (eqs 1-8), the plant of the controller."""
        from ..chain import Chain  # noqa: PLC0415
        from ..params import GearTrain  # noqa: PLC0415

        return Chain.from_train(GearTrain.four_mass(**self.gear))

    def profile(self):
        """The position command (:class:`~torsionchain.profiles.PiecewiseConstantAcceleration`)."""
        from ..profiles import trapezoid  # noqa: PLC0415

        return trapezoid(self.motion["eps0"], self.motion["tp"], self.motion["tT"])

    def M_N(self) -> float:
        """The drag on the motor axis, ``Mc`` by eq 9."""
        ch = self.chain()
        return float(ch.generalized_torque(ch.n_bodies - 1, self.Mc))

    def gear_fmu_values(self) -> dict:
        return dict(self.gear)

    def motor_fmu_values(self) -> tuple:
        """``(reals, integers)`` to set on ``ServoDrive`` (``J_tot`` the chain's whole reduced inertia)."""
        p = self.servo
        reals = {k: p[k] for k in ("Kv", "Kp", "Tn", "ff_velocity", "ff_acceleration", "T_i", "Ts")}
        reals["J_tot"] = float(np.sum(self.chain().J))
        return reals, {"feedback": 0 if p["feedback"] == "motor" else 1}

    def signals(self) -> list:
        return [f"motor.{n}" for n in SERVO_SIGNALS] + [f"gear.{n}" for n in SERVO_GEAR_SIGNALS]


def servo_system_from_mapping(d: dict) -> tuple:
    """``(ServoSystem, engine or None)`` from a parsed scenario with a ``[servo]`` table::

        [servo]                      # torsionchain.servo.ServoParams: Kv, Kp, Tn, ff_*, T_i, feedback, Ts
        Kv = 50.0
        Ts = 1.25e-4
        feedback = "load"            # full closed loop; "motor": semi-closed
        [motion]                     # the position command: the paper's run-up and braking
        eps0 = 10.0
        tp = 0.05
        [gear_train]                 # as every scenario
        preset = "paper-physical"
        [run]                        # stop_time, step (Ts/m), Mc, tol, max_iter, coupling, engine
        stop_time = 0.2
        step = 1.25e-4
    """
    reject_unknown("", d, {"servo", "motion", "gear_train", "run"})
    servo = _section(d, "servo")
    gear = _gear_section(_section(d, "gear_train"))
    kw, engine = _run_section(_section(d, "run"))
    motion = d.get("motion", {})
    return ServoSystem(servo=servo, gear=gear, motion=motion, **kw), engine
