"""What every FMU runtime model shares (numpy only; bundled into the gear-train and motor FMUs).

:class:`ModelBase` holds the FMI side of a model -- the lifecycle (instantiated ->
initialization -> step | error -> terminated), variable get/set with its messages,
parameter validation at ``fmi2ExitInitializationMode`` (a
:class:`~torsionchain.params.ParameterError` naming the variable), the checks that
discard a step, and the FMU state: :meth:`~ModelBase.snapshot` /
:meth:`~ModelBase.restore` and :meth:`~ModelBase.to_bytes` / :meth:`~ModelBase.from_bytes`
(magic, SHA-256 of the payload, JSON payload with floats as ``float.hex``).  The model
families (:mod:`torsionchain.fmu.model`, :mod:`torsionchain.fmu.motor_model`) add the
variables, what is built from the parameters, the step itself and the outputs.
"""
from __future__ import annotations

import hashlib
import importlib
from abc import ABC, abstractmethod
import json
import math

import numpy as np

from ..errors import TorsionchainError
from ..params import ParameterError, check_finite
from .variables import TINY

__all__ = ["StateError", "ModelBase", "RUNTIME_ID", "TINY", "probe_dependencies"]

_root = importlib.import_module(__name__.split(".")[0])
#: identity of the code that runs: the bundled runtime's content hash ("dev" outside an FMU)
RUNTIME_ID = str(getattr(_root, "RUNTIME_HASH", "dev"))

_PHASES = ("instantiated", "initialization", "step", "error", "terminated")
#: a doStep's currentCommunicationPoint must be the FMU's time to this relative tolerance
#: (masters accumulate or multiply their clock: they differ in the last bits, never more)
TIME_RTOL = 1e-9


class StateError(ValueError, TorsionchainError):
    """A serialized or restored FMU state that does not belong to this model."""


class ModelBase(ABC):
    """Lifecycle, variable access and FMU state of one FMU instance.

    A subclass sets the class attributes below and implements :meth:`parameters`,
    :meth:`_assemble`, :meth:`_attach`, :meth:`_live`, :meth:`_advance`,
    :meth:`_output_values` and :meth:`summary`; the hooks with a default
    (:meth:`_source`, :meth:`_rebuild`, :meth:`_snapshot_extra`, :meth:`_check_extra_fields`,
    :meth:`_check_state_values`) it overrides where it has more.
    """

    kind = ""
    N_STATE = 0
    INPUTS: tuple = ()
    OUTPUTS: tuple = ()
    #: outputs added later, placed after the parameters so that no earlier value reference moves
    LATE_OUTPUTS: tuple = ()
    #: ``"format"`` of the snapshot and the header of its serialization
    STATE_FORMAT = ""
    MAGIC = b""
    #: the :class:`StateError` (sub)class raised for a state that does not belong here
    STATE_ERROR = StateError
    #: the FMI call named in the messages of :meth:`set`
    SET_CALL = "fmi2Set"
    #: extra snapshot fields (after ``"values"``) that are lists of floats, serialized as ``float.hex``
    EXTRA_STATE_LISTS: tuple = ()

    @classmethod
    @abstractmethod
    def parameters(cls) -> tuple:
        """The parameters (:class:`~torsionchain.fmu.variables.Var`), in value-reference order."""

    @classmethod
    def variables(cls) -> tuple:
        """All variables in value-reference order: inputs, outputs, parameters, late outputs."""
        return cls.INPUTS + cls.OUTPUTS + cls.parameters() + cls.LATE_OUTPUTS

    @classmethod
    def output_variables(cls) -> tuple:
        """Every output, in value-reference order."""
        return cls.OUTPUTS + cls.LATE_OUTPUTS

    @classmethod
    def settable_names(cls) -> tuple:
        return tuple(v.name for v in cls.INPUTS + cls.parameters())

    def __init__(self):
        self.values = {v.name: float(v.start) for v in self.INPUTS + self.parameters()}
        self._meta = {v.name: v for v in self.variables()}
        self._input_names = tuple(v.name for v in self.INPUTS)
        self.phase = "instantiated"   # -> initialization -> step | error -> terminated
        self.start_time = 0.0
        self.time = 0.0
        self.x = np.zeros(self.N_STATE)
        self.init_error = None
        self._provisional = None      # (source, x0) from the current parameters, before initialization
        self._out = None              # cached outputs

    # ------------------------------------------------------------------ to implement
    @classmethod
    @abstractmethod
    def _assemble(cls, values) -> tuple:
        """Validate the parameters; return ``(built, x0)``.  Raises ParameterError."""

    @abstractmethod
    def _attach(self, built, s=None) -> None:
        """Make ``built`` (``None``: nothing) the live model; ``s`` is the snapshot being restored."""

    @abstractmethod
    def _live(self):
        """What the outputs of the initialized instance are computed from (``None``: nothing)."""

    @abstractmethod
    def _advance(self, t: float, h: float):
        """The state at ``t + h`` from ``self.x`` with the held inputs (may be non-finite)."""

    @abstractmethod
    def _output_values(self, source, x) -> dict:
        """``{output name: float}`` from ``source`` (:meth:`_source` / :meth:`_live`) and state ``x``."""

    @abstractmethod
    def summary(self) -> str:
        """One line on what was built (logged at initialization)."""

    def _commit(self) -> list:
        """Called once a step's state is accepted: commit what :meth:`_advance` left pending
        (a mode); return ``[(level, message), ...]`` to log."""
        return []

    def _refuse_step(self, t: float, h: float):
        """Why the step ``(t, h)`` cannot be taken accurately (``None``: it can); a refusal is an
        fmi2Discard with this message, the state unchanged."""
        return None

    @staticmethod
    def _source(built):
        """What the outputs are computed from, given what :meth:`_assemble` built."""
        return built

    def _rebuild(self, values):
        """What :meth:`restore` attaches for the parameters ``values``.  Raises ParameterError."""
        return self._assemble(values)[0]

    def _snapshot_extra(self) -> dict:
        """Snapshot fields beyond the common ones (placed after ``"values"``)."""
        return {}

    @classmethod
    def _check_extra_fields(cls, s) -> None:
        """Structure of the extra fields, checked before the float types."""

    @classmethod
    def _check_state_values(cls, s) -> None:
        """Value checks after the float types: no reachable state has a non-finite state vector
        (initial values are validated, steps with a non-finite result are discarded), nor a
        non-finite time once initialized."""
        err = cls.STATE_ERROR
        if not all(math.isfinite(v) for v in s["x"]):
            raise err(f"state vector holds non-finite values {s['x']}")
        if s["phase"] in ("step", "terminated") and not (math.isfinite(s["time"])
                                                         and math.isfinite(s["start_time"])):
            raise err(f"non-finite time {s['time']!r} (start {s['start_time']!r}) in phase {s['phase']!r}")

    # ------------------------------------------------------------------ provisional / current
    def _current(self):
        """``(source, x)`` used for the outputs now (start values before initialization)."""
        if self.phase in ("instantiated", "initialization"):
            if self._provisional is None:
                try:
                    built, x0 = self._assemble(self.values)
                    self._provisional = (self._source(built), x0)
                except Exception:  # noqa: BLE001
                    self._provisional = (None, None)
            return self._provisional
        return self._live(), self.x

    # ------------------------------------------------------------------ variable access
    def get(self, name: str) -> float:
        if name in self.values:
            v = self.values[name]
            return int(v) if getattr(self._meta[name], "type", "Real") == "Integer" else v
        return self.outputs()[name]

    def set(self, name: str, value) -> list:
        """Set a variable; return ``[(level, message), ...]`` (level "warning" or "error")."""
        meta = self._meta.get(name)
        if meta is None:
            return [("error", f"unknown variable {name!r}; {self.SET_CALL} refused")]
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
                                  f"{self.SET_CALL}({name} = {value!r}) refused")]
            self.values[name] = value
            self._provisional = None
            self._out = None
            return []
        return [("error", f"{name} is an output and cannot be set; {self.SET_CALL} refused")]

    # ------------------------------------------------------------------ lifecycle
    def setup(self, start_time: float):
        self.start_time = float(start_time)
        self.time = self.start_time

    def enter_initialization(self) -> list:
        if self.phase != "instantiated":
            return [("error", f"fmi2EnterInitializationMode called in phase {self.phase!r}; refused")]
        self.phase = "initialization"
        return []

    def exit_initialization(self) -> list:
        """Validate and build; raises :class:`ParameterError` (phase becomes "error")."""
        if self.phase != "initialization":
            return [("error", f"fmi2ExitInitializationMode called in phase {self.phase!r} (only after "
                              "fmi2EnterInitializationMode); refused")]
        try:
            check_finite("startTime", self.start_time)
            built, x0 = self._assemble(self.values)
        except ParameterError as e:
            self.phase = "error"
            self.init_error = str(e)
            raise
        self._attach(built)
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
        bad = [f"{n} = {self.values[n]!r}" for n in self._input_names
               if not math.isfinite(self.values[n])]
        if bad:
            return False, [("error", f"non-finite input ({', '.join(bad)}) at t={t!r}; "
                                     "step discarded, state unchanged")]
        msgs = []
        if abs(t - self.time) > TIME_RTOL * max(1.0, abs(t), abs(self.time)):
            return False, [("error", f"currentCommunicationPoint {t!r} is not the FMU's time {self.time!r} "
                                     f"(a repeated or skipped step); step discarded, state unchanged")]
        why = self._refuse_step(t, h)
        if why is not None:
            return False, [("error", why)]
        x = self._advance(t, h)
        if not np.isfinite(x).all():
            msgs.append(("error", f"the step t={t!r}, h={h!r} gave a non-finite state; "
                                  "step discarded, state unchanged"))
            return False, msgs
        # a finite state whose outputs overflow (an input near the largest float64) is a wrong
        # answer: refused like a non-finite state, never fmi2OK with inf or NaN outputs
        with np.errstate(all="ignore"):
            probe = self._output_values(self._live(), x)
        bad = [n for n, v in probe.items() if isinstance(v, float) and not math.isfinite(v)]
        if bad:
            msgs.append(("error", f"the step t={t!r}, h={h!r} gave non-finite outputs ({', '.join(bad[:4])}): "
                                  "an input too large for float64; step discarded, state unchanged"))
            return False, msgs
        self.x = x
        self.time = t + h
        self._out = None
        msgs += self._commit()
        return True, msgs

    # ------------------------------------------------------------------ outputs
    def outputs(self) -> dict:
        if self._out is None:
            source, x = self._current()
            if source is None:
                self._out = {v.name: float("nan") if v.type == "Real" else 0
                             for v in self.output_variables()}
            else:
                self._out = self._output_values(source, x)
        return self._out

    # ------------------------------------------------------------------ state
    def snapshot(self) -> dict:
        """A deep copy of everything that determines the future of this instance."""
        s = {
            "format": self.STATE_FORMAT,
            "version": 1,
            "model": self.kind,
            "runtime": RUNTIME_ID,
            "phase": self.phase,
            "start_time": float(self.start_time),
            "time": float(self.time),
            "x": [float(v) for v in self.x],
            "values": {k: float(v) for k, v in self.values.items()},
        }
        s.update(self._snapshot_extra())
        s["init_error"] = self.init_error
        return s

    @classmethod
    def check_snapshot(cls, s) -> dict:
        """Raise :attr:`STATE_ERROR` unless ``s`` is a complete state of this model and runtime."""
        err = cls.STATE_ERROR
        if not isinstance(s, dict):
            raise err(f"not an FMU state of {cls.kind} (got {type(s).__name__})")
        expected = {"format", "version", "model", "runtime", "phase", "start_time", "time", "x",
                    "values", "init_error", *cls.EXTRA_STATE_LISTS}
        if s.get("format") != cls.STATE_FORMAT or s.get("version") != 1:
            raise err(f"unknown state format {s.get('format')!r} version {s.get('version')!r}")
        if s.get("model") != cls.kind:
            raise err(f"state belongs to {s.get('model')!r}, not {cls.kind!r}")
        if set(s) != expected:
            raise err(f"state has keys {sorted(s)}, expected {sorted(expected)}")
        if s["runtime"] != RUNTIME_ID:
            raise err(f"state was made by runtime {s['runtime']!r}; this FMU runs {RUNTIME_ID!r}")
        if s["phase"] not in _PHASES:
            raise err(f"unknown phase {s['phase']!r}")
        if not isinstance(s["values"], dict) or set(s["values"]) != set(cls.settable_names()):
            raise err("state does not hold exactly this model's parameters and inputs")
        if not isinstance(s["x"], list) or len(s["x"]) != cls.N_STATE:
            raise err(f"state vector must have {cls.N_STATE} entries")
        cls._check_extra_fields(s)
        floats = [s["start_time"], s["time"], *s["x"], *s["values"].values()]
        for k in cls.EXTRA_STATE_LISTS:
            floats.extend(s[k])
        if not all(isinstance(v, float) for v in floats):
            raise err("state holds non-float numbers")
        cls._check_state_values(s)
        if s["init_error"] is not None and not isinstance(s["init_error"], str):
            raise err("bad init_error")
        return s

    def restore(self, s) -> None:
        """Make this instance continue exactly as the one the snapshot was taken from."""
        s = self.check_snapshot(s)
        values = {k: float(v) for k, v in s["values"].items()}
        built = None
        if s["phase"] in ("step", "terminated"):
            try:
                built = self._rebuild(values)
            except ParameterError as e:
                raise self.STATE_ERROR(f"state holds invalid parameters: {e}") from None
        self.values = values
        self.phase = s["phase"]
        self.start_time = s["start_time"]
        self.time = s["time"]
        self.x = np.array(s["x"], dtype=float)
        self.init_error = s["init_error"]
        self._provisional = None
        self._out = None
        self._attach(built, s)

    @classmethod
    def to_bytes(cls, s) -> bytes:
        """Deterministic serialization: magic, SHA-256 of the payload, JSON payload (floats as hex)."""
        s = cls.check_snapshot(s)
        enc = dict(s)
        enc["start_time"] = s["start_time"].hex()
        enc["time"] = s["time"].hex()
        enc["x"] = [v.hex() for v in s["x"]]
        enc["values"] = {k: v.hex() for k, v in s["values"].items()}
        for k in cls.EXTRA_STATE_LISTS:
            enc[k] = [v.hex() for v in s[k]]
        payload = json.dumps(enc, sort_keys=True, separators=(",", ":"), ensure_ascii=True).encode("ascii")
        return cls.MAGIC + hashlib.sha256(payload).digest() + payload

    @classmethod
    def from_bytes(cls, data) -> dict:
        """Inverse of :meth:`to_bytes`; raises :attr:`STATE_ERROR` for anything corrupted."""
        err = cls.STATE_ERROR
        if not isinstance(data, (bytes, bytearray)):
            raise err(f"serialized state must be bytes, got {type(data).__name__}")
        data = bytes(data)
        head = len(cls.MAGIC) + 32
        if len(data) <= head or not data.startswith(cls.MAGIC):
            raise err(f"not a serialized {cls.kind} state ({len(data)} bytes, bad header)")
        digest, payload = data[len(cls.MAGIC):head], data[head:]
        if hashlib.sha256(payload).digest() != digest:
            raise err(f"serialized {cls.kind} state is corrupted (checksum mismatch)")
        try:
            enc = json.loads(payload.decode("ascii"))
            s = dict(enc)
            s["start_time"] = float.fromhex(enc["start_time"])
            s["time"] = float.fromhex(enc["time"])
            s["x"] = [float.fromhex(v) for v in enc["x"]]
            s["values"] = {k: float.fromhex(v) for k, v in enc["values"].items()}
            for k in cls.EXTRA_STATE_LISTS:
                if k in enc:                  # (a missing one: refused by check_snapshot, naming the model)
                    s[k] = [float.fromhex(v) for v in enc[k]]
        except (ValueError, KeyError, TypeError, AttributeError, UnicodeDecodeError) as e:
            raise err(f"serialized {cls.kind} state is malformed: {e}") from None
        return cls.check_snapshot(s)


def probe_dependencies(model_cls, base: dict, state, *, t0=None, perturb=None, fixed=()) -> tuple:
    """Which inputs and parameters the outputs use, found by perturbing them one at a time at ``base``.

    Returns ``(step, initial)``, ``{output: [names]}`` in variable order: ``initial[out]`` the
    inputs and parameters whose perturbation changes the initial value of ``out``, ``step[out]``
    the inputs that change it in step mode (the state there: the initial one plus ``state``).  A
    quantity a variable does not use gives a bit-identical result, so the test is exact.
    ``t0``: the start time (``None``: the model's default); ``perturb(name, value)``: the perturbed
    value (default ``value * 1.001 + 1e-3``); names in ``fixed`` are not perturbed.
    """
    def outputs(vals, stepping: bool):
        m = model_cls()
        if t0 is not None:
            m.setup(t0)
        for k, v in vals.items():
            m.set(k, v)
        m.enter_initialization()
        if stepping:
            m.exit_initialization()
            m.x = m.x + state                 # a generic state
            m._out = None
        return m.outputs()

    names = [v.name for v in model_cls.output_variables()]
    ref_init, ref_step = outputs(base, False), outputs(base, True)
    initial = {n: [] for n in names}
    step = {n: [] for n in names}
    for v in model_cls.INPUTS + model_cls.parameters():
        if v.name in fixed:
            continue
        pert = dict(base)
        pert[v.name] = perturb(v.name, base[v.name]) if perturb else base[v.name] * 1.001 + 1e-3
        o = outputs(pert, False)
        for n in names:
            if o[n] != ref_init[n]:
                initial[n].append(v.name)
        if v.causality == "input":
            o = outputs(pert, True)
            for n in names:
                if o[n] != ref_step[n]:
                    step[n].append(v.name)
    return step, initial
