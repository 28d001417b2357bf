"""The one pythonfmu ``Fmi2Slave`` glue of every torsionchain FMU (bundled into each FMU).

This module is long because every compensation for pythonfmu 0.7.0's C++ wrapper (the references
it releases too often or never, the calls it attributes to no instance) sits next to the glue it
concerns, so that one file says what the wrapper does to an instance.

:class:`TorsionchainSlave` drives a runtime model (:mod:`torsionchain.fmu.model`,
:mod:`torsionchain.fmu.motor_model`; a :class:`~torsionchain.fmu.lifecycle.ModelBase`) named by
its ``MODEL`` class variable; the FMU's metadata (description, log categories, the whole
modelDescription.xml) comes from its :class:`~torsionchain.fmu.description.ModelInfo`.
A base per registered model (:data:`SLAVE_BASES`, from :data:`torsionchain.fmu.description.MODELS`:
``GearTrainTorqueBase``, ``GearTrainFixedEndBase``, ``DCServoMotorBase``, ``InductionMotorBase``,
``ServoDriveBase``)
and a train's (:func:`chain_slave_base`, from the spec its entry module holds) only plug a model
in; the entry module of each FMU derives its class from one.  Real and Integer variables are typed: Real access to an Integer (the DC servo's
``profile``) and Integer access to a Real are refused with fmi2Fatal and a message naming
the value reference.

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
  Unguarded, that is a use-after-free (measured: segfaults in 5 of 20 runs).  After an
  ``fmi2Reset`` the failed instance is out of its hands: :func:`_retire_previous` frees its
  model and variables and keeps the pinned shell;
* it never releases what it reads: the text of every logged message (given back by
  :func:`_release_read` once the queue has been read) and each class it finds in the entry
  module, which it runs again at every fmi2Instantiate (the entry modules then bind their class
  name to the class made at import, :func:`entry_root`);
* it answers fmi2GetRealStatus(fmi2LastSuccessfulTime), fmi2GetBooleanStatus(fmi2Terminated)
  and fmi2Instantiate's GUID itself: after a Discard the last successful time is the refused
  step's currentCommunicationPoint and fmi2Terminated is true for good, and the slave never
  sees the GUID (``tests/test_fmu_status.py``: strict expected failures).

Hence every entry point here catches everything.  Recoverable problems (a step
size <= 0, a non-finite input, a non-finite result, a currentCommunicationPoint that is
not the FMU's time, a step too long to be exact) are logged with status
``fmi2Discard`` (category ``logStatusDiscard``) and ``do_step`` returns False: ``fmi2Discard``,
state unchanged, so a master may fix the input and retry.  Where only an exception can report a
failure (invalid parameters at ``fmi2ExitInitializationMode``, a corrupted
serialized state, an invalid value reference), the message is logged first and
the objects the wrapper will over-release are pinned (:data:`_PINNED`, a
deliberate small leak) before raising; the host then sees ``fmi2Fatal`` with
the message and does not crash.  A calling-sequence violation (fmi2EnterInitializationMode
twice, fmi2ExitInitializationMode without it, fmi2SetReal of a fixed parameter after
initialization or of an output) is logged as an error and refused with fmi2Fatal: the status
agrees with the log (fmi2Error, the status FMI asks for, is out of pythonfmu's reach).
Class-level failures (state (de)serialization) belong to the calling instance: each instance
has its own class (:func:`_fresh_entry_class`).  Python warnings raised inside an entry point
(numpy's RuntimeWarnings) go to the FMU log, not to the host's stderr.

Log messages carry the categories declared in the model description
(``logStatusError``, ``logStatusWarning``, ``logInfo``, ...); the C++ wrapper
filters them by ``loggingOn`` and the categories given to ``fmi2SetDebugLogging``.
A ``%`` in a message is doubled, since FMI loggers treat the message as a
printf format.
"""
from __future__ import annotations

import ctypes
import sys
import warnings
import weakref
from typing import ClassVar

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from .. import __version__
from ..errors import TorsionchainError
from ..params import ParameterError
from .description import AUTHOR, LICENSE, MODELS, ModelInfo, log_categories, model_description, spec_info
from .lifecycle import RUNTIME_ID, ModelBase, StateError

__all__ = ["TorsionchainSlave", "GearTrainTorqueBase", "GearTrainFixedEndBase", "DCServoMotorBase",
           "InductionMotorBase", "ServoDriveBase", "SLAVE_BASES", "FMUError", "entry_root", "slave_base",
           "chain_slave_base"]

#: objects pythonfmu 0.7.0 releases once too often after an exception; kept alive on purpose
_PINNED: list = []
#: live slave instances (for class-level failures, where pythonfmu does not say which instance)
_LIVE = weakref.WeakSet()


def _refcount_calls():
    """``(Py_IncRef, Py_DecRef)`` of the interpreter the FMU runs in (pythonfmu embeds CPython),
    private prototypes (``ctypes.pythonapi``'s own are left as they are); ``(None, None)``
    where there is no such API."""
    try:
        proto = ctypes.PYFUNCTYPE(None, ctypes.py_object)
        return proto(("Py_IncRef", ctypes.pythonapi)), proto(("Py_DecRef", ctypes.pythonapi))
    except (AttributeError, OSError, TypeError):
        return None, None


_INCREF, _DECREF = _refcount_calls()


def _refcounts(texts) -> list:
    """``sys.getrefcount`` of each of ``texts`` as seen in this loop."""
    return [sys.getrefcount(t) for t in texts]


#: what :func:`_refcounts` sees for a string that only its list holds
_ALONE = _refcounts(["".join(("a message nobody else holds ", str(id(_LIVE))))])[0]


def _release_read(sent: list) -> None:
    """Give back the reference pythonfmu 0.7.0 keeps of every message text it has read.

    Its ``clearLogBuffer`` takes each queued message's text with ``PyObject_GetAttr`` and never
    releases it, so every logged message stayed in memory for good (with logging on or off:
    the queue is read either way).  Once the wrapper has emptied the queue (``sent`` holds what
    was queued since), a text with exactly one reference more than ``sent``'s own has only that
    one: it is released.  A wrapper that does not keep it leaves the count as it is, and nothing
    is released.
    """
    if _DECREF is not None:
        for text, n in zip(sent, _refcounts(sent)):
            if n == _ALONE + 1:
                _DECREF(text)
    sent.clear()


class FMUError(RuntimeError, TorsionchainError):
    """Raised (after logging) where pythonfmu offers no other way to fail: fmi2Fatal."""


def _escape(msg: str) -> str:
    return str(msg).replace("%", "%%")


#: the instance whose FMI entry point runs now (warnings raised meanwhile go to its log)
_CURRENT: list = [None]


def _routes_warnings(method):
    """Mark an FMI entry point: Python warnings raised while it runs (numpy's RuntimeWarnings
    included) go to the FMU's logger (logStatusWarning), not to the host's stderr.
    The routing itself is :func:`_install_warning_route`, installed once; per call this
    costs one assignment (``warnings.catch_warnings`` per call measured 9 us, as much as a step)."""
    def routed(self, *args):
        _CURRENT[0] = self
        if self._sent and not self.log_queue:      # the wrapper has read what was queued
            _release_read(self._sent)
        try:
            return method(self, *args)
        finally:
            _CURRENT[0] = None
    routed.__name__, routed.__qualname__, routed.__doc__ = method.__name__, method.__qualname__, method.__doc__
    return routed


def _install_warning_route():
    """Wrap ``warnings.showwarning`` once: a warning shown while an entry point runs is logged by
    that instance, any other goes to the previous handler.  Inside an FMU (bundled runtime) the
    runtime's own warnings are shown every time ("always"), so each lands in the log."""
    if getattr(warnings.showwarning, "_torsionchain_route", False):
        return
    previous = warnings.showwarning

    def showwarning(message, category, filename, lineno, file=None, line=None):
        inst = _CURRENT[0]
        if inst is None:
            return previous(message, category, filename, lineno, file, line)
        where = str(filename).replace("\\", "/").rsplit("/", 1)[-1]
        inst._log("warning", f"{category.__name__}: {message} ({where}:{lineno})")

    showwarning._torsionchain_route = True
    warnings.showwarning = showwarning
    root = __name__.split(".")[0]
    if root != "torsionchain":
        warnings.filterwarnings("always", module=root)


_install_warning_route()


#: log level -> (FMI status, log category) of the message
_LEVELS = {"info": (Fmi2Status.ok, "logInfo"), "warning": (Fmi2Status.warning, "logStatusWarning"),
           "discard": (Fmi2Status.discard, "logStatusDiscard"), "error": (Fmi2Status.error, "logStatusError")}

_CAUSALITY = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input,
              "output": Fmi2Causality.output}
_INITIAL = {"parameter": Fmi2Initial.exact, "output": Fmi2Initial.calculated}


class TorsionchainSlave(Fmi2Slave):
    """The FMI glue around one runtime model; a base (:func:`slave_base`) sets :attr:`INFO`,
    :attr:`MODEL` and :attr:`NAME`."""

    #: what the description says (:class:`~torsionchain.fmu.description.ModelInfo`)
    INFO: ClassVar[ModelInfo]
    #: the runtime model class (a :class:`~torsionchain.fmu.lifecycle.ModelBase`)
    MODEL: ClassVar[type[ModelBase]]
    #: the FMU's model name
    NAME: ClassVar[str]
    author: ClassVar[str] = AUTHOR
    license: ClassVar[str] = LICENSE
    version: ClassVar[str] = __version__
    description: ClassVar[str]
    log_categories: ClassVar[dict]

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "NAME" in cls.__dict__:          # a base plugging a model in: its metadata from its INFO
            cls.description = cls.INFO.description
            cls.log_categories = log_categories(cls.INFO)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._sent = []                     # texts queued for the wrapper (see _release_read)
        self._pins = 0                      # times pinned after a failure (see _pin)
        _pin_entry_module(type(self))
        _retire_previous(type(self))
        self.model = self.MODEL()
        for v in self.model.variables():
            self._register(v)
        self._names = {vr: var.name for vr, var in self.vars.items()}
        self._types = {v.name: v.type for v in self.model.variables()}
        _LIVE.add(self)
        # the class pythonfmu instantiated is this instance's own: its class-level calls (state
        # (de)serialization) are attributed to it, and the next fmi2Instantiate gets a fresh one
        type(self)._owner = weakref.ref(self)
        _fresh_entry_class(type(self))

    def _register(self, v):
        name = v.name
        getter = lambda: self.model.get(name)  # noqa: E731
        setter = lambda value: self._set(name, value)  # noqa: E731
        kind = Integer if v.type == "Integer" else Real
        variability = (Fmi2Variability.fixed if v.causality == "parameter" else
                       Fmi2Variability.discrete if v.type == "Integer" else Fmi2Variability.continuous)
        var = kind(name, causality=_CAUSALITY[v.causality], variability=variability,
                   initial=_INITIAL.get(v.causality), description=v.description, getter=getter,
                   setter=setter)
        self.register_variable(var, nested=False)

    # ------------------------------------------------------------------ logging / failing
    def _log(self, level: str, msg: str):
        status, category = _LEVELS[level]
        text = _escape(f"{self.modelName} ({self.instance_name}): {msg}")
        self.log(text, status, category)
        self._sent.append(text)

    def _pin(self):
        self._pins += 1
        _PINNED.append((self, type(self), self.log_queue))

    def _retire(self):
        """Free what a failed (pinned) instance holds once pythonfmu has replaced it (fmi2Reset).

        By then the wrapper has released the instance and its log list once per pin (once per
        failure, once more at the reset): the pins' references are spent, and the instance lived
        on its own cycles (the variables' closures).  Each pin's reference is taken again (the
        log list's once more: a failing re-instantiation releases it again), then the model and
        the variables are let go; the empty shell and its list stay pinned.
        """
        if _INCREF is None:
            return
        queue = self.log_queue
        for _ in range(self._pins):
            _INCREF(self)
            _INCREF(queue)
        _INCREF(queue)
        _release_read(self._sent)
        _LIVE.discard(self)
        self.__dict__.clear()

    def _fatal(self, msg: str):
        self._log("error", msg)
        self._pin()
        raise FMUError(msg)

    def _set(self, name, value):
        self._report(self.model.set(name, value))

    def _report(self, msgs):
        """Log ``msgs``; an "error" among them is a refused call: fmi2Fatal (pythonfmu can return
        neither fmi2Error nor fmi2Warning here), so the status agrees with the log."""
        for level, msg in msgs:
            if level == "error":
                self._fatal(msg)
            self._log(level, msg)

    # ------------------------------------------------------------------ FMI entry points
    @_routes_warnings
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        try:
            self.model.setup(start_time)
        except Exception as e:  # noqa: BLE001
            self._fatal(f"fmi2SetupExperiment failed: {e!r}")

    @_routes_warnings
    def enter_initialization_mode(self):
        try:
            msgs = self.model.enter_initialization()
        except Exception as e:  # noqa: BLE001
            self._fatal(f"fmi2EnterInitializationMode failed: {e!r}")
        self._report(msgs)

    @_routes_warnings
    def exit_initialization_mode(self):
        try:
            msgs = self.model.exit_initialization()
        except ParameterError as e:
            self._fatal(f"invalid parameter: {e}; fmi2ExitInitializationMode failed")
        except Exception as e:  # noqa: BLE001
            self._fatal(f"fmi2ExitInitializationMode failed: {e!r}")
        if msgs:
            self._report(msgs)
            return
        self._log("info", self.model.summary())
        self._log("info", f"runtime {RUNTIME_ID} loaded from {_runtime_location()}")

    @_routes_warnings
    def do_step(self, current_time, step_size):
        try:
            ok, msgs = self.model.step(current_time, step_size)
        except Exception as e:  # noqa: BLE001
            ok, msgs = False, [("error", f"fmi2DoStep failed: {e!r}; step discarded")]
        for level, msg in msgs:
            # the reason of a refused step is logged with the status the step returns (fmi2Discard)
            self._log("discard" if level == "error" and not ok else level, msg)
        return bool(ok)

    @_routes_warnings
    def terminate(self):
        try:
            self.model.terminate()
        except Exception as e:  # noqa: BLE001
            self._fatal(f"fmi2Terminate failed: {e!r}")

    # ------------------------------------------------------------------ variable access
    def _lookup(self, vrs, what):
        try:
            return [self._names[int(vr)] for vr in vrs]
        except (KeyError, TypeError, ValueError):
            bad = [vr for vr in vrs if not isinstance(vr, int) or vr not in self._names]
            self._fatal(f"{what}: invalid value reference(s) {bad} (valid: 0..{len(self._names) - 1})")

    def _typed(self, vrs, what, want):
        """The names of ``vrs``, refused (fmi2Fatal) unless all are of type ``want``."""
        if len(vrs) and want not in self._types.values():
            self._fatal(f"{what}: this FMU has only Real variables (value references {list(vrs)})")
        names = self._lookup(vrs, what)
        wrong = [(vr, n) for vr, n in zip(vrs, names) if self._types[n] != want]
        if wrong:
            self._fatal(f"{what}: value reference(s) {[vr for vr, _ in wrong]} "
                        f"({', '.join(n for _, n in wrong)}) are not of type {want}")
        return names

    def _get(self, vrs, what, want, cast):
        names = self._typed(vrs, what, want)
        try:
            return [cast(self.model.get(n)) for n in names]
        except Exception as e:  # noqa: BLE001
            self._fatal(f"{what} failed: {e!r}")

    def _put(self, vrs, values, what, want, cast):
        names = self._typed(vrs, what, want)
        try:
            for n, v in zip(names, values):
                self._set(n, cast(v))
        except FMUError:
            raise
        except Exception as e:  # noqa: BLE001
            self._fatal(f"{what} failed: {e!r}")

    @_routes_warnings
    def get_real(self, vrs):
        return self._get(vrs, "fmi2GetReal", "Real", float)

    @_routes_warnings
    def set_real(self, vrs, values):
        self._put(vrs, values, "fmi2SetReal", "Real", lambda v: v)

    @_routes_warnings
    def get_integer(self, vrs):
        return self._get(vrs, "fmi2GetInteger", "Integer", int)

    @_routes_warnings
    def set_integer(self, vrs, values):
        self._put(vrs, values, "fmi2SetInteger", "Integer", int)

    def _no_such(self, vrs, what):
        if len(vrs):
            self._fatal(f"{what}: this FMU has only Real variables (value references {list(vrs)})")
        return []

    def get_boolean(self, vrs):
        return self._no_such(vrs, "fmi2GetBoolean")

    def get_string(self, vrs):
        return self._no_such(vrs, "fmi2GetString")

    def set_boolean(self, vrs, values):
        self._no_such(vrs, "fmi2SetBoolean")

    def set_string(self, vrs, values):
        self._no_such(vrs, "fmi2SetString")

    # ------------------------------------------------------------------ FMU state
    @_routes_warnings
    def _get_fmu_state(self):
        try:
            return self.model.snapshot()
        except Exception as e:  # noqa: BLE001
            self._fatal(f"fmi2GetFMUstate failed: {e!r}")

    @_routes_warnings
    def _set_fmu_state(self, state):
        try:
            self.model.restore(state)
        except StateError as e:
            self._fatal(f"fmi2SetFMUstate refused: {e}")
        except Exception as e:  # noqa: BLE001
            self._fatal(f"fmi2SetFMUstate failed: {e!r}")

    @classmethod
    def _class_fatal(cls, msg: str):
        # pythonfmu calls these on the class it instantiated (pClass_) and releases the calling
        # instance after an exception.  Every instance has its own class (_fresh_entry_class), so
        # the caller is cls._owner: the message and the pins are its own, never a bystander's
        # (a bystander's queued message crashed its fmi2FreeInstance with SIGSEGV).
        owner = cls.__dict__.get("_owner")
        inst = owner() if owner is not None else None
        if inst is not None:
            inst._log("error", msg)
            inst._pin()
        else:                                   # not attributable: pin (never log on) candidates
            for other in list(_LIVE):
                if type(other) is cls:
                    other._pin()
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
        return model_description(self.INFO)


def _fresh_entry_class(cls):
    """Give the entry module a fresh class of the same name for the next fmi2Instantiate.

    pythonfmu looks the slave class up by name in the entry module at every fmi2Instantiate and
    calls the class-level methods (``_fmu_state_to_bytes`` / ``_fmu_state_from_bytes``) on it,
    never on the instance.  A fresh subclass of the entry class per instance makes ``cls``
    identify the calling instance (its ``_owner``); fmi2Reset instantiates the same class again,
    and the new instance becomes its owner.
    """
    mod = sys.modules.get(cls.__module__)
    if "NAME" in cls.__dict__ or mod is None or getattr(mod, cls.__name__, None) is not cls:
        return                              # a base, or not the class pythonfmu took (a reset)
    root = cls.__dict__.get("_entry_root", cls)
    fresh = type(cls.__name__, (root,), {"__module__": cls.__module__, "__qualname__": cls.__qualname__,
                                         "__doc__": root.__doc__, "_entry_root": root})
    setattr(mod, cls.__name__, fresh)


def _pin_entry_module(cls):
    """pythonfmu 0.7.0's findClass DECREFs the entry module's ``__dict__`` (a borrowed reference)
    on every fmi2Instantiate; without this the second instance of an FMU in a process segfaults.
    The compensating reference is taken with ``Py_IncRef`` (a list of pins grew by 8 bytes per
    instance)."""
    mod = sys.modules.get(cls.__module__)
    if mod is None:
        return
    if _INCREF is not None:
        _INCREF(mod.__dict__)
    else:
        _PINNED.append(mod.__dict__)


def _retire_previous(cls):
    """An ``fmi2Reset`` instantiates the instance's own class again (:func:`_fresh_entry_class`):
    the previous instance of that class is then out of pythonfmu's hands.  If it failed (pinned),
    what it holds is freed (was 71 kB kept per fmi2Fatal -> fmi2Reset)."""
    owner = cls.__dict__.get("_owner")
    prev = owner() if owner is not None else None
    if prev is not None and prev.__dict__.get("_pins"):
        prev._retire()


def entry_root(cls) -> type:
    """The entry class its module defined at import (:func:`_fresh_entry_class` puts a fresh
    subclass of it in the module for each fmi2Instantiate).  The entry modules bind their class
    name to it when pythonfmu runs them again."""
    return cls.__dict__.get("_entry_root", cls)


def _runtime_location() -> str:
    import sys  # noqa: PLC0415

    pkg = sys.modules.get(__name__.split(".")[0])
    return str(getattr(pkg, "__file__", "?"))


def slave_base(info: ModelInfo) -> type:
    """The slave base of the FMU ``info`` describes: :class:`TorsionchainSlave` with its model plugged in."""
    name = info.name
    return type(f"{name}Base", (TorsionchainSlave,),
                {"INFO": info, "MODEL": info.model, "NAME": name, "__module__": __name__,
                 "__qualname__": f"{name}Base", "__doc__": f"Slave base of the {name} FMU: {info.description}."})


def chain_slave_base(spec: dict, variant: str) -> type:
    """The slave base of a chain FMU from its spec (a :class:`~torsionchain.fmu.spec.TrainSpec` dict,
    the literal in a train FMU's entry module) and variant ("Torque" or "FixedEnd")."""
    return slave_base(spec_info(spec, variant))


#: model name -> the slave base its entry class derives from (``<name>Base``), one per registered model
SLAVE_BASES = {name: slave_base(info) for name, info in MODELS.items()}
GearTrainTorqueBase = SLAVE_BASES["GearTrainTorque"]
GearTrainFixedEndBase = SLAVE_BASES["GearTrainFixedEnd"]
DCServoMotorBase = SLAVE_BASES["DCServoMotor"]
InductionMotorBase = SLAVE_BASES["InductionMotor"]
ServoDriveBase = SLAVE_BASES["ServoDrive"]
