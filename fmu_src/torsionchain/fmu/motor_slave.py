"""pythonfmu ``Fmi2Slave`` classes of the motor FMUs (bundled into each motor FMU).

They reuse the gear-train FMUs' glue, :class:`torsionchain.fmu.slave._GearTrainSlave`
(every entry point guarded, status mapping, logging categories, the pythonfmu 0.7.0
reference-count workarounds, FMU state through the model's snapshot and bytes), around
a :mod:`torsionchain.fmu.motor_model` model, and add what the motors have beyond Reals:
the Integer parameter ``profile`` of the DC servo (``fmi2GetInteger``/``fmi2SetInteger``;
Real access to it and Integer access to a Real are refused with fmi2Fatal and a
message naming the value reference).  The model description is
:func:`torsionchain.fmu.motor_description.motor_model_description`.

Invalid parameters fail ``fmi2ExitInitializationMode``: the message (logged with status
fmi2Error, category ``logStatusError``) names the variable and value, e.g.
``invalid parameter: R = -1.0: must be > 0``; pythonfmu 0.7.0 then returns fmi2Fatal
(it has no path to fmi2Error from a Python exception).
"""
from __future__ import annotations

from pythonfmu import Fmi2Causality, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Initial

from .motor_description import motor_model_description
from .motor_model import DCServoModel, InductionModel
from .slave import _GearTrainSlave

__all__ = ["DCServoMotorBase", "InductionMotorBase"]

_CAUSALITY = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input,
              "output": Fmi2Causality.output}


class _MotorSlave(_GearTrainSlave):
    """Common FMI glue of the motor FMUs."""

    log_categories = dict(_GearTrainSlave.log_categories,
                          logInfo="Informational messages: motor parameters at initialization, "
                                  "runtime package in use.")

    def _register(self, v):
        name = v.name
        getter = lambda: self.model.get(name)  # noqa: E731
        setter = lambda value: self._set(name, value)  # noqa: E731
        kind = Integer if v.type == "Integer" else Real
        variability = (Fmi2Variability.fixed if v.causality == "parameter" else
                       Fmi2Variability.discrete if v.type == "Integer" else Fmi2Variability.continuous)
        var = kind(name, causality=_CAUSALITY[v.causality], variability=variability,
                   initial={"parameter": Fmi2Initial.exact, "output": Fmi2Initial.calculated}.get(v.causality),
                   description=v.description, getter=getter, setter=setter)
        self.register_variable(var, nested=False)

    def _typed(self, vrs, what, want):
        names = self._lookup(vrs, what)
        wrong = [(vr, n) for vr, n in zip(vrs, names) if self._types[n] != want]
        if wrong:
            self._fatal(f"{what}: value reference(s) {[vr for vr, _ in wrong]} "
                        f"({', '.join(n for _, n in wrong)}) are not of type {want}")
        return names

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._types = {v.name: v.type for v in self.model.variables()}

    def get_real(self, vrs):
        names = self._typed(vrs, "fmi2GetReal", "Real")
        try:
            return [float(self.model.get(n)) for n in names]
        except Exception as e:  # noqa: BLE001
            self._fatal(f"fmi2GetReal failed: {e!r}")

    def set_real(self, vrs, values):
        names = self._typed(vrs, "fmi2SetReal", "Real")
        try:
            for n, v in zip(names, values):
                self._set(n, v)
        except Exception as e:  # noqa: BLE001
            self._fatal(f"fmi2SetReal failed: {e!r}")

    def get_integer(self, vrs):
        names = self._typed(vrs, "fmi2GetInteger", "Integer")
        try:
            return [int(self.model.get(n)) for n in names]
        except Exception as e:  # noqa: BLE001
            self._fatal(f"fmi2GetInteger failed: {e!r}")

    def set_integer(self, vrs, values):
        names = self._typed(vrs, "fmi2SetInteger", "Integer")
        try:
            for n, v in zip(names, values):
                self._set(n, int(v))
        except Exception as e:  # noqa: BLE001
            self._fatal(f"fmi2SetInteger failed: {e!r}")

    def to_xml(self, model_options=None):
        """The complete modelDescription.xml (see :mod:`.motor_description`)."""
        return motor_model_description(self)


class DCServoMotorBase(_MotorSlave):
    """PI speed-controlled DC servo motor."""

    MODEL = DCServoModel
    description = ("DC servo motor (armature R, L, kt = ke) with a PI speed controller (optional voltage "
                   "limit with anti-windup) following a reference speed profile; drives the rotor of the "
                   "chain: input w0 (rotor speed), output M0 = kt i; exact steps for held inputs")


class InductionMotorBase(_MotorSlave):
    """Induction motor: Kloss characteristic with an electromagnetic lag."""

    MODEL = InductionModel
    description = ("Induction motor, mechanical characteristic by the Kloss curve "
                   "M_st = 2 M_k/(s/s_k + s_k/s) with an electromagnetic lag T_e M' + M = M_st; input w0 "
                   "(rotor speed, motor axis), output M0; exact steps for a held speed")
