"""pythonfmu ``Fmi2Slave`` classes of the two FMUs (bundled into each FMU).

How pythonfmu 0.7.0 turns Python into FMI status codes (read from its C++
wrapper, ``PySlaveInstance.cpp`` / ``fmi2.cpp``):

* ``do_step`` returning False is ``fmi2Discard``; True is ``fmi2OK``;
* the return values of every other method are ignored (``fmi2OK``);
* every fmi2Instantiate over-releases the entry module's ``__dict__`` (findClass DECREFs a
  borrowed reference): a second instance in one process segfaulted.  The entry module and
  :func:`_pin_entry_module` hold compensating references;
* *any* Python exception becomes ``fmi2Fatal`` -- there is no path to ``fmi2Error`` --
  and before that the wrapper DECREFs the instance, its class and its log list
  without clearing its pointers; it DECREFs them again in ``fmi2FreeInstance``.
  Unguarded, that is a use-after-free (measured: segfaults in 5 of 20 runs).

Hence every entry point here catches everything.  Recoverable problems (a step
size <= 0, a non-finite input, a non-finite result) are logged with status
``fmi2Error`` and ``do_step`` returns False: ``fmi2Discard``, state unchanged, so a
master may fix the input and retry.  Where only an exception can report a
failure (invalid parameters at ``fmi2ExitInitializationMode``, a corrupted
serialized state, an invalid value reference), the message is logged first and
the objects the wrapper will over-release are pinned (:data:`_PINNED`, a
deliberate small leak) before raising; the host then sees ``fmi2Fatal`` with
the message and does not crash.

Log messages carry the categories declared in the model description
(``logStatusError``, ``logStatusWarning``, ``logInfo``, ...); the C++ wrapper
filters them by ``loggingOn`` and the categories given to ``fmi2SetDebugLogging``.
A ``%`` in a message is doubled, since FMI loggers treat the message as a
printf format.
"""
from __future__ import annotations

import weakref

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from .. import __version__
from ..params import ParameterError
from .description import model_description
from .model import RUNTIME_ID, FixedEndModel, StateError, TorqueModel

__all__ = ["GearTrainTorqueBase", "GearTrainFixedEndBase", "FMUError"]

#: objects pythonfmu 0.7.0 releases once too often after an exception; kept alive on purpose
_PINNED: list = []
#: live slave instances (for class-level failures, where pythonfmu does not say which instance)
_LIVE = weakref.WeakSet()


class FMUError(RuntimeError):
    """Raised (after logging) where pythonfmu offers no other way to fail: fmi2Fatal."""


def _escape(msg: str) -> str:
    return str(msg).replace("%", "%%")


_CAUSALITY = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input,
              "output": Fmi2Causality.output}


class _GearTrainSlave(Fmi2Slave):
    """Common FMI glue around a :mod:`torsionchain.fmu.model` model."""

    MODEL = None
    author = "torsionchain"
    license = "MIT"
    version = __version__
    log_categories = {
        "logStatusWarning": "Log messages with fmi2Warning status.",
        "logStatusDiscard": "Log messages with fmi2Discard status.",
        "logStatusError": "Log messages with fmi2Error status (also the reason of a discarded step).",
        "logStatusFatal": "Log messages with fmi2Fatal status.",
        "logInfo": "Informational messages: reduced chain at initialization, runtime package in use.",
        "logAll": "Log all messages.",
    }

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        _pin_entry_module(type(self))
        self.model = self.MODEL()
        for v in self.model.variables():
            self._register(v)
        self._names = {vr: var.name for vr, var in self.vars.items()}
        _LIVE.add(self)

    def _register(self, v):
        name = v.name
        getter = lambda: self.model.get(name)  # noqa: E731
        setter = lambda value: self._set(name, value)  # noqa: E731
        var = Real(name, causality=_CAUSALITY[v.causality],
                   variability=(Fmi2Variability.fixed if v.causality == "parameter"
                                else Fmi2Variability.continuous),
                   initial={"parameter": Fmi2Initial.exact, "output": Fmi2Initial.calculated}.get(v.causality),
                   description=v.description, getter=getter, setter=setter)
        self.register_variable(var, nested=False)

    # ------------------------------------------------------------------ logging / failing
    def _log(self, level: str, msg: str):
        status = {"info": Fmi2Status.ok, "warning": Fmi2Status.warning,
                  "error": Fmi2Status.error}[level]
        category = {"info": "logInfo", "warning": "logStatusWarning", "error": "logStatusError"}[level]
        self.log(_escape(f"{self.modelName} ({self.instance_name}): {msg}"), status, category)

    def _pin(self):
        _PINNED.append((self, type(self), self.log_queue))

    def _fatal(self, msg: str):
        self._log("error", msg)
        self._pin()
        raise FMUError(msg)

    def _set(self, name, value):
        for level, msg in self.model.set(name, value):
            self._log(level, msg)

    # ------------------------------------------------------------------ FMI entry points
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        try:
            self.model.setup(start_time)
        except Exception as e:  # noqa: BLE001
            self._fatal(f"fmi2SetupExperiment failed: {e!r}")

    def enter_initialization_mode(self):
        try:
            msgs = self.model.enter_initialization()
        except Exception as e:  # noqa: BLE001
            self._fatal(f"fmi2EnterInitializationMode failed: {e!r}")
        for level, msg in msgs:
            self._log(level, msg)

    def exit_initialization_mode(self):
        try:
            msgs = self.model.exit_initialization()
            if msgs:
                for level, msg in msgs:
                    self._log(level, msg)
                return
        except ParameterError as e:
            self._fatal(f"invalid parameter: {e}; fmi2ExitInitializationMode failed")
        except Exception as e:  # noqa: BLE001
            self._fatal(f"fmi2ExitInitializationMode failed: {e!r}")
        self._log("info", self.model.summary())
        self._log("info", f"runtime {RUNTIME_ID} loaded from {_runtime_location()}")

    def do_step(self, current_time, step_size):
        try:
            ok, msgs = self.model.step(current_time, step_size)
        except Exception as e:  # noqa: BLE001
            ok, msgs = False, [("error", f"fmi2DoStep failed: {e!r}; step discarded")]
        for level, msg in msgs:
            self._log(level, msg)
        return bool(ok)

    def terminate(self):
        try:
            self.model.terminate()
        except Exception as e:  # noqa: BLE001
            self._fatal(f"fmi2Terminate failed: {e!r}")

    def _lookup(self, vrs, what):
        try:
            return [self._names[int(vr)] for vr in vrs]
        except (KeyError, TypeError, ValueError):
            bad = [vr for vr in vrs if not isinstance(vr, int) or vr not in self._names]
            self._fatal(f"{what}: invalid value reference(s) {bad} (valid: 0..{len(self._names) - 1})")

    def get_real(self, vrs):
        names = self._lookup(vrs, "fmi2GetReal")
        try:
            return [float(self.model.get(n)) for n in names]
        except Exception as e:  # noqa: BLE001
            self._fatal(f"fmi2GetReal failed: {e!r}")

    def set_real(self, vrs, values):
        names = self._lookup(vrs, "fmi2SetReal")
        try:
            for n, v in zip(names, values):
                self._set(n, v)
        except Exception as e:  # noqa: BLE001
            self._fatal(f"fmi2SetReal failed: {e!r}")

    def _no_such(self, vrs, what):
        if len(vrs):
            self._fatal(f"{what}: this FMU has only Real variables (value references {list(vrs)})")
        return []

    def get_integer(self, vrs):
        return self._no_such(vrs, "fmi2GetInteger")

    def get_boolean(self, vrs):
        return self._no_such(vrs, "fmi2GetBoolean")

    def get_string(self, vrs):
        return self._no_such(vrs, "fmi2GetString")

    def set_integer(self, vrs, values):
        self._no_such(vrs, "fmi2SetInteger")

    def set_boolean(self, vrs, values):
        self._no_such(vrs, "fmi2SetBoolean")

    def set_string(self, vrs, values):
        self._no_such(vrs, "fmi2SetString")

    # ------------------------------------------------------------------ FMU state
    def _get_fmu_state(self):
        try:
            return self.model.snapshot()
        except Exception as e:  # noqa: BLE001
            self._fatal(f"fmi2GetFMUstate failed: {e!r}")

    def _set_fmu_state(self, state):
        try:
            self.model.restore(state)
        except StateError as e:
            self._fatal(f"fmi2SetFMUstate refused: {e}")
        except Exception as e:  # noqa: BLE001
            self._fatal(f"fmi2SetFMUstate failed: {e!r}")

    @classmethod
    def _class_fatal(cls, msg: str):
        # pythonfmu calls these on the class and releases the calling instance after an
        # exception without saying which one: pin every live instance of this FMU and queue the
        # message on each (it is logged by the caller now, by the others on their next call).
        for inst in list(_LIVE):
            if isinstance(inst, cls):
                inst._log("error", msg)
                inst._pin()
        _PINNED.append(cls)
        raise FMUError(msg)

    @classmethod
    def _fmu_state_to_bytes(cls, state) -> bytes:
        try:
            return cls.MODEL.to_bytes(state)
        except Exception as e:  # noqa: BLE001
            cls._class_fatal(f"fmi2SerializeFMUstate failed: {e}")

    @classmethod
    def _fmu_state_from_bytes(cls, data):
        try:
            return cls.MODEL.from_bytes(data)
        except Exception as e:  # noqa: BLE001
            cls._class_fatal(f"fmi2DeSerializeFMUstate refused the bytes: {e}")

    # ------------------------------------------------------------------ model description
    def to_xml(self, model_options=None):
        """The complete modelDescription.xml (the builder calls this; see :mod:`.description`)."""
        return model_description(self)


def _pin_entry_module(cls):
    """pythonfmu 0.7.0's findClass DECREFs the entry module's ``__dict__`` (a borrowed reference)
    on every fmi2Instantiate; without this the second instance of an FMU in a process segfaults."""
    import sys  # noqa: PLC0415

    mod = sys.modules.get(cls.__module__)
    if mod is not None:
        _PINNED.append(mod.__dict__)


def _runtime_location() -> str:
    import sys  # noqa: PLC0415

    pkg = sys.modules.get(__name__.split(".")[0])
    return str(getattr(pkg, "__file__", "?"))


class GearTrainTorqueBase(_GearTrainSlave):
    """Free geared drive, torque-driven (eq 11)."""

    MODEL = TorqueModel
    description = ("Geared drive with elastic links (Semenov & Semenova), free chain (eq 11): rotor, "
                   "gear pair, actuating element; torque-driven (M0, Mc); exact zero-order-hold steps")


class GearTrainFixedEndBase(_GearTrainSlave):
    """Geared drive with prescribed rotor motion (eq 13)."""

    MODEL = FixedEndModel
    description = ("Geared drive with elastic links (Semenov & Semenova), chain with fixed left end "
                   "(eq 13): prescribed rotor motion (phi0, w0, eps0) and drag Mc in, deformations "
                   "and drive torque M0 out; exact zero-order-hold steps")

