"""Co-simulation of a motor FMU with the torque-driven gear-train FMU: masters, SSP, engines.

The coupled system (the paper's chain closed by an engine characteristic)::

    motor FMU (DCServoMotor | InductionMotor)  --M0 [N.m]-->  GearTrainTorque.M0
                                               <--w0 [rad/s]-- GearTrainTorque.w0
    GearTrainTorque.Mc = the drag torque on the actuating element (constant)

Neither FMU has direct feedthrough on the coupling (``M0 = kt i`` and the lagged induction
torque are states, ``w0`` is a state of the chain), so there is no algebraic loop.

Engines (``ENGINES``; each run in a fresh ``python -m torsionchain.cosim`` process that ends
with ``os._exit``, because pythonfmu can corrupt the heap at interpreter exit):

``fmpy-jacobi``
    our fixed-step master on fmpy's low-level :class:`fmpy.fmi2.FMU2Slave`: both FMUs step
    from the outputs at ``t`` (inputs held, zero-order hold).  First order in the step.
``fmpy-gauss-seidel``
    the motor steps first; the gear train then holds the motor's new ``M0(t+h)``.  First order.
``fmpy-iterative``
    per macro step the FMU states are saved (``fmi2GetFMUstate``) and the coupling is iterated
    as a fixed point, rolling both FMUs back (``fmi2SetFMUstate``) until the held values agree
    to ``tol``.  ``coupling="mean"`` (default) holds the step means ``(u(t) + u(t+h))/2`` of
    ``M0`` and ``w0`` -- the trapezoidal rule of the coupling, second order --;
    ``coupling="end"`` holds the end values (implicit coupling, first order).
``ecos``
    Ecos (PyPI ``ecospy`` 0.7.2) loads the SSP (:func:`write_ssp`) and runs both FMUs in its
    process (fixed-step Jacobi).
``ecos-proxy``
    the same SSP with ``proxyfmu://localhost?file=...`` sources: every FMU in its own
    ``proxyfmu`` process.
``libcosim``
    libcosimpy 0.0.6 (``CosimExecution.from_ssp_file``, fixed-step Jacobi, time in integer
    nanoseconds).

What the engines need (measured here: Linux x86-64, CPython 3.11 with a shared libpython,
ecospy 0.7.2, libcosimpy 0.0.6, pythonfmu 0.7.0, fmpy 0.3.32):

* ecospy's ``libecosc.so`` and ``proxyfmu`` link ``libtbb.so.12`` (``std::execution::par``)
  that the wheel does not ship: the PyPI package ``tbb`` installs it into the environment's
  ``lib/`` (``<prefix>/lib/libtbb.so.12``).  :func:`tbb_library` finds it from the installed
  distribution's file list; the child loads it with ``ctypes.CDLL(..., RTLD_GLOBAL)``
  before importing ecospy (otherwise ``import ecospy`` fails: ``libtbb.so.12: cannot open
  shared object file``) and puts its folder on ``LD_LIBRARY_PATH`` for the proxies.
* ecospy's wheel ships ``ecospy/binaries/proxyfmu`` without the exec bit (``-rw-r--r--``).
  Ecos looks for ``./proxyfmu`` in its working directory, then beside the running
  executable (the Python interpreter's ``bin/``).  The child copies the binary into its
  own working directory with mode 0755 (the installed file is left alone).
* A proxy process is a non-Python host of a pythonfmu FMU: it needs ``LD_PRELOAD`` of
  libpython, ``PYTHONHOME`` and ``PYTHONPATH`` (numpy) -- :func:`torsionchain.hosts.fmu_host_env`
  (see ``tests/c_host/NOTES.md``); Ecos starts the proxies with the child's environment.
  Without ``LD_PRELOAD`` the proxy exits with status 1 and Ecos raises "Unable to
  create/bind proxyfmu process!"; without ``PYTHONHOME`` or ``PYTHONPATH`` it ran here only
  because this interpreter's prefix and base site-packages happen to be found (NOTES.md).
* Ecos applies SSP parameter values only for the parameter set named in
  ``EcosSimulation.init(start_time, parameter_set)`` (here ``"initialValues"``): without a
  name, or with a name that does not exist, it silently runs on the FMUs' start values.  It
  reads the SSD's ``ssd:``/``ssc:``/``ssv:`` prefixes literally; every connection end must be
  a declared ``ssd:Connector``; variables are addressed as ``"instance::variable"`` (``"a.b"``
  is refused: "A '::' must be present!"); its time is the running sum of the steps; it steps
  the instances in parallel (TBB) -- two pythonfmu FMUs in one process worked (the wrapper
  takes the GIL).  It reports outputs after its connection transfer (like our masters).
* libcosim takes the ``.ssp`` zip, applies each component's first parameter set, needs the
  step as whole nanoseconds, starts at t = 0, unpacks FMUs under ``$TMPDIR`` (kept in the
  run's folder) and its observer drops the last sample when a range includes step 0
  (fetched in two ranges, as :func:`torsionchain.hosts.run_libcosim` does).  Its observer
  samples the outputs right after the step, before the connection transfer, so outputs with
  direct feedthrough from ``w0`` (the DC motor's ``u`` and ``e``) use the held ``w0``; the
  states agree with the other engines.
* The three engines above are fixed-step Jacobi masters: on the same grid their states agree
  with ``fmpy-jacobi`` to rounding (tests/test_cosim.py).

The monolithic reference (:func:`monolithic`) is one ODE of motor + free chain (eq 11, from
``Chain.from_train(...).free()``) solved by ``scipy.integrate.solve_ivp`` (Radau, rtol 1e-10;
against the exact matrix-exponential solution of the linear DC-servo case its relative error
is about 5e-11, LSODA's 2e-8).
"""
from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time as _time
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from .params import GearTrain, ParameterError, check_finite, check_positive, reject_unknown

__all__ = ["ENGINES", "MOTOR_TYPES", "GEAR_FMU", "CoupledSystem", "CosimResult", "CosimError",
           "ConvergenceStudy", "run", "monolithic", "write_ssp", "ensure_fmus", "fmu_paths",
           "convergence_study", "relative_error", "observed_order", "system_from_mapping",
           "load_system", "write_csv", "plot_run", "plot_convergence", "register", "tbb_library",
           "DEFAULT_LAMBDA", "paper_gear"]

ENGINES = ("fmpy-jacobi", "fmpy-gauss-seidel", "fmpy-iterative", "ecos", "ecos-proxy", "libcosim")
FMPY_MASTERS = {"fmpy-jacobi": "jacobi", "fmpy-gauss-seidel": "gauss-seidel", "fmpy-iterative": "iterative"}
MOTOR_TYPES = ("DCServoMotor", "InductionMotor")
GEAR_FMU = "GearTrainTorque"
#: signals recorded from each FMU (result keys "motor.<name>", "gear.<name>")
MOTOR_SIGNALS = {"DCServoMotor": ("M0", "i", "u", "w_set", "e"), "InductionMotor": ("M0", "s", "M_st")}
GEAR_SIGNALS = ("w0", "q0", "q3", "theta1", "theta2", "theta3", "err3", "T01", "F12", "T23")
#: default stiffness-proportional damping b = lambda c of every link [s]: damping ratios
#: 0.043, 0.51 and 1.45 of the paper-physical chain's free modes (856, 10 260, 29 055 rad/s)
DEFAULT_LAMBDA = 1e-4
_TRAIN_KEYS = ("J0", "J1", "J2", "J3", "c01", "c12", "c23", "b01", "b12", "b23", "rb1", "rb2")
_SSP_PARAMETER_SET = "initialValues"


class CosimError(RuntimeError):
    """A co-simulation run failed (engine error, FMU error); carries the child's output."""


# ============================================================================ system
def _motor_fmu_model(motor_type: str):
    from .fmu.motor_model import MOTOR_MODELS  # noqa: PLC0415 (numpy only)

    if motor_type not in MOTOR_MODELS:
        raise ParameterError("motor.type", motor_type, f"unknown motor; known: {', '.join(MOTOR_TYPES)}")
    return MOTOR_MODELS[motor_type]


@dataclass(frozen=True)
class CoupledSystem:
    """Motor + gear train + run settings, validated on construction.

    ``motor``: values of the motor FMU's parameters (defaults: the FMU start values; the DC
    profile as its code 0/1); ``gear``: the 12 physical four-mass parameters of
    ``GearTrainTorque`` (J0..J3, c01, c12, c23, b01, b12, b23, rb1, rb2); ``Mc``: drag torque on
    the actuating element [N.m] (own axis; negative brakes a forward motion); ``stop_time``
    and ``step`` [s] (the step divides the stop time); ``tol``/``max_iter``/``coupling``: the
    iterative master.
    """

    motor_type: str = "DCServoMotor"
    motor: dict = field(default_factory=dict)
    gear: dict = field(default_factory=dict)
    Mc: float = 0.0
    stop_time: float = 1.0
    step: float = 1e-3
    tol: float = 1e-10
    max_iter: int = 30
    coupling: str = "mean"

    def __post_init__(self):
        model = _motor_fmu_model(self.motor_type)
        names = {v.name: v for v in model.PARAMETERS}
        values = {n: float(v.start) for n, v in names.items()}
        for k, v in dict(self.motor).items():
            if k not in names:
                raise ParameterError(f"motor.{k}", v, f"not a parameter of {self.motor_type}; "
                                                      f"allowed: {', '.join(names)}")
            if k == "profile" and isinstance(v, str):
                from .motor import PROFILES  # noqa: PLC0415

                if v not in PROFILES or v == "input":
                    raise ParameterError("motor.profile", v, "must be 'trapezoid' or 'constant' (a "
                                                             "scenario has no w_ref source)")
                v = PROFILES[v]
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ParameterError(f"motor.{k}", v, "must be a number")
            values[k] = float(v)
        if int(values.get("profile", 0)) == 2:
            raise ParameterError("motor.profile", values["profile"],
                                 "the 'input' profile (2) needs a w_ref source; use 0 or 1")
        try:
            model._build(values)
        except ParameterError as e:
            raise ParameterError(f"motor.{e.field}", e.value, e.reason) from None
        gear = {k: 0.0 for k in ("b01", "b12", "b23")}
        gear.update(self.gear)
        for k in gear:
            if k not in _TRAIN_KEYS:
                raise ParameterError(f"gear_train.{k}", gear[k], f"unknown; allowed: {', '.join(_TRAIN_KEYS)}")
        missing = [k for k in _TRAIN_KEYS if k not in gear]
        if missing:
            raise ParameterError(f"gear_train.{missing[0]}", None, "missing")
        try:
            GearTrain.four_mass(**gear)
        except ParameterError as e:
            raise ParameterError(f"gear_train.{e.field}", e.value, e.reason) from None
        object.__setattr__(self, "motor", values)
        object.__setattr__(self, "gear", {k: float(gear[k]) for k in _TRAIN_KEYS})
        object.__setattr__(self, "Mc", check_finite("run.Mc", self.Mc))
        T = check_positive("run.stop_time", self.stop_time)
        h = check_positive("run.step", self.step)
        if h > T:
            raise ParameterError("run.step", self.step, f"must be <= stop_time = {T!r}")
        n = round(T / h)
        if abs(n * h - T) > 1e-9 * T:
            raise ParameterError("run.step", self.step, f"must divide stop_time = {T!r} "
                                                        f"(stop_time/step = {T / h!r})")
        object.__setattr__(self, "stop_time", T)
        object.__setattr__(self, "step", h)
        object.__setattr__(self, "tol", check_positive("run.tol", self.tol))
        if isinstance(self.max_iter, bool) or not isinstance(self.max_iter, int) or self.max_iter < 1:
            raise ParameterError("run.max_iter", self.max_iter, "must be an integer >= 1")
        if self.coupling not in ("mean", "end"):
            raise ParameterError("run.coupling", self.coupling, "must be 'mean' or 'end'")

    # ------------------------------------------------------------------ derived
    @property
    def n_steps(self) -> int:
        return int(round(self.stop_time / self.step))

    @property
    def grid(self) -> np.ndarray:
        """Communication points ``k * step`` (fmpy's rule)."""
        return np.array([k * self.step for k in range(self.n_steps + 1)])

    def with_step(self, step: float) -> "CoupledSystem":
        return replace(self, step=step)

    def motor_model(self):
        """The :mod:`torsionchain.motor` model and its initial state ``(motor, x0)``."""
        return _motor_fmu_model(self.motor_type)._build(self.motor)

    def chain(self):
        from .chain import Chain  # noqa: PLC0415

        return Chain.from_train(GearTrain.four_mass(**self.gear))

    def motor_fmu_values(self) -> tuple:
        """``(reals, integers)`` to set on the motor FMU."""
        model = _motor_fmu_model(self.motor_type)
        types = {v.name: v.type for v in model.PARAMETERS}
        reals = {k: v for k, v in self.motor.items() if types[k] == "Real"}
        ints = {k: int(v) for k, v in self.motor.items() if types[k] == "Integer"}
        return reals, ints

    def signals(self) -> list:
        return ([f"motor.{n}" for n in MOTOR_SIGNALS[self.motor_type]]
                + [f"gear.{n}" for n in GEAR_SIGNALS])


def paper_gear(damping_lambda: float = DEFAULT_LAMBDA) -> dict:
    """The paper-physical train with stiffness-proportional damping ``b = lambda c`` per link."""
    from .presets import PAPER_PHYSICAL  # noqa: PLC0415

    g = dict(PAPER_PHYSICAL)
    g.update(b01=damping_lambda * g["c01"], b12=damping_lambda * g["c12"], b23=damping_lambda * g["c23"])
    return g


# ============================================================================ scenario files
_MOTOR_KEYS = {"DCServoMotor": ("R", "L", "kt", "Kp", "Ki", "U_max", "profile", "eps0", "tp", "tT",
                                "w_const", "i_start", "z_start"),
               "InductionMotor": ("M_k", "s_k", "w_sync", "T_e", "M_start")}
_RUN_KEYS = ("stop_time", "step", "Mc", "tol", "max_iter", "coupling", "engine")


def system_from_mapping(d: dict) -> tuple:
    """``(CoupledSystem, engine or None)`` from a parsed scenario (TOML) file::

        [motor]
        type = "DCServoMotor"        # or "InductionMotor"; then its parameters (SI)
        R = 0.2
        profile = "trapezoid"        # or "constant" (w_const)
        [gear_train]
        preset = "paper-physical"    # or J0..J3, c01, c12, c23, b01, b12, b23, rb1, rb2
        damping_lambda = 1e-4        # optional: b = lambda c on every link [s]
        [run]
        stop_time = 0.5
        step = 1e-4
        Mc = -20.0                   # drag torque on the actuating element [N.m]
        engine = "fmpy-jacobi"       # optional; --engine overrides

    Every problem raises :class:`~torsionchain.params.ParameterError` naming the field.
    """
    if not isinstance(d, dict):
        raise ParameterError("scenario", d, "must be a table")
    reject_unknown("", d, {"motor", "gear_train", "run"})
    for sec in ("motor", "gear_train", "run"):
        if sec not in d:
            raise ParameterError(sec, None, f"missing table [{sec}]")
        if not isinstance(d[sec], dict):
            raise ParameterError(sec, d[sec], "must be a table")
    motor = dict(d["motor"])
    mtype = motor.pop("type", None)
    if mtype is None:
        raise ParameterError("motor.type", None, f"missing; one of {', '.join(MOTOR_TYPES)}")
    if mtype not in MOTOR_TYPES:
        raise ParameterError("motor.type", mtype, f"unknown motor; known: {', '.join(MOTOR_TYPES)}")
    reject_unknown("motor", motor, set(_MOTOR_KEYS[mtype]))

    gt = dict(d["gear_train"])
    reject_unknown("gear_train", gt, set(_TRAIN_KEYS) | {"preset", "damping_lambda"})
    gear = {}
    if "preset" in gt:
        name = gt.pop("preset")
        if name != "paper-physical":
            raise ParameterError("gear_train.preset", name,
                                 "unknown preset; known: paper-physical (the FMU takes a physical train)")
        from .presets import PAPER_PHYSICAL  # noqa: PLC0415

        gear.update(PAPER_PHYSICAL)
    lam = gt.pop("damping_lambda", None)
    gear.update(gt)
    if lam is not None:
        if isinstance(lam, bool) or not isinstance(lam, (int, float)):
            raise ParameterError("gear_train.damping_lambda", lam, "must be a number")
        lam = float(lam)
        if not (math.isfinite(lam) and lam >= 0.0):
            raise ParameterError("gear_train.damping_lambda", lam, "must be finite and >= 0")
        for b, c in (("b01", "c01"), ("b12", "c12"), ("b23", "c23")):
            if b in gt:
                raise ParameterError(f"gear_train.{b}", gt[b], "give either b01..b23 or damping_lambda")
            if c in gear and isinstance(gear[c], (int, float)) and not isinstance(gear[c], bool):
                gear[b] = lam * float(gear[c])
    for k, v in gear.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ParameterError(f"gear_train.{k}", v, "must be a number")

    r = dict(d["run"])
    reject_unknown("run", r, set(_RUN_KEYS))
    for k in ("stop_time", "step"):
        if k not in r:
            raise ParameterError(f"run.{k}", None, "missing")
    for k in ("stop_time", "step", "Mc", "tol"):
        if k in r and (isinstance(r[k], bool) or not isinstance(r[k], (int, float))):
            raise ParameterError(f"run.{k}", r[k], "must be a number")
    engine = r.pop("engine", None)
    if engine is not None and engine not in ENGINES:
        raise ParameterError("run.engine", engine, f"unknown engine; known: {', '.join(ENGINES)}")
    kw = {k: r[k] for k in ("stop_time", "step", "Mc", "tol", "max_iter", "coupling") if k in r}
    system = CoupledSystem(motor_type=mtype, motor=motor, gear=gear, **kw)
    return system, engine


def load_system(path) -> tuple:
    """:func:`system_from_mapping` of a TOML file (malformed files name the file)."""
    from .config import load_toml  # noqa: PLC0415

    return system_from_mapping(load_toml(path))


# ============================================================================ results
@dataclass
class CosimResult:
    """A run: ``time`` [s] and ``signals`` (``"motor.M0"``, ``"gear.w0"``, ``"gear.err3"``, ...)."""

    time: np.ndarray
    signals: dict
    engine: str
    system: CoupledSystem | None = None
    info: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.time if name == "time" else self.signals[name]

    def at(self, times) -> "CosimResult":
        """The samples at ``times`` (nearest communication points; they must be on the grid)."""
        times = np.asarray(times, float)
        idx = np.searchsorted(self.time, times - 1e-9 * max(1.0, float(np.max(np.abs(times)))))
        idx = np.clip(idx, 0, self.time.size - 1)
        if np.max(np.abs(self.time[idx] - times)) > 1e-9 * max(1.0, float(times.max())):
            raise ValueError("at(): times are not communication points of this result")
        return CosimResult(self.time[idx], {k: v[idx] for k, v in self.signals.items()}, self.engine,
                           self.system, dict(self.info))


def relative_error(result: CosimResult, reference: CosimResult, signal: str) -> float:
    """``max |x - x_ref| / max |x_ref|`` over the reference's times (on the result's grid)."""
    r = result.at(reference.time)
    ref = np.asarray(reference.signals[signal], float)
    scale = float(np.max(np.abs(ref)))
    return float(np.max(np.abs(np.asarray(r.signals[signal]) - ref)) / (scale if scale > 0 else 1.0))


def observed_order(steps, errors) -> float:
    """Least-squares slope of ``log(error)`` against ``log(step)``."""
    h = np.log(np.asarray(steps, float))
    e = np.log(np.asarray(errors, float))
    return float(np.polyfit(h, e, 1)[0])


def write_csv(path, result: CosimResult) -> Path:
    """CSV ``time,<signals>`` (17 significant digits), written atomically."""
    from .config import atomic_write_text  # noqa: PLC0415

    names = list(result.signals)
    lines = [",".join(["time"] + names)]
    cols = [result.time] + [np.asarray(result.signals[n], float) for n in names]
    for row in zip(*cols):
        lines.append(",".join(repr(float(v)) for v in row))
    atomic_write_text(path, "\n".join(lines) + "\n")
    return Path(path)


# ============================================================================ FMUs
def fmu_paths(fmu_dir, motor_type: str) -> dict:
    d = Path(fmu_dir)
    return {"motor": d / f"{motor_type}.fmu", "gear": d / f"{GEAR_FMU}.fmu"}


def _carries(fmu: Path, entry: str) -> bool:
    try:
        with zipfile.ZipFile(fmu) as z:
            return entry in z.namelist()
    except (OSError, zipfile.BadZipFile):
        return False


def ensure_fmus(fmu_dir="build", motor_types=MOTOR_TYPES) -> dict:
    """Build the gear-train and motor FMUs into ``fmu_dir`` unless they are there and current.

    "Current" means the FMU carries the entry module ``resources/<model>_<hash>.py`` of the
    sources installed now (the builders' content hash).  Returns ``{name: path}``.
    """
    from .fmu.build import build_all, runtime_hash, runtime_sources  # noqa: PLC0415
    from .fmu.motor_build import build_motor_fmus, entry_module_name, motor_runtime_hash  # noqa: PLC0415

    d = Path(fmu_dir)
    gear_digest = runtime_hash(runtime_sources())
    gear = d / f"{GEAR_FMU}.fmu"
    if not _carries(gear, entry_module_name(GEAR_FMU, gear_digest)):
        build_all(d)
    digest = motor_runtime_hash()
    stale = [m for m in motor_types if not _carries(d / f"{m}.fmu", entry_module_name(m, digest))]
    if stale:
        build_motor_fmus(d, models=tuple(stale))
    out = {GEAR_FMU: gear}
    out.update({m: d / f"{m}.fmu" for m in motor_types})
    return out


# ============================================================================ SSP
def _ssv(name: str, value, unit: str | None = None) -> str:
    if isinstance(value, int) and not isinstance(value, bool):
        return f'<ssv:Parameter name={quoteattr(name)}><ssv:Integer value="{value}"/></ssv:Parameter>'
    u = f" unit={quoteattr(unit)}" if unit else ""
    return f'<ssv:Parameter name={quoteattr(name)}><ssv:Real value="{float(value)!r}"{u}/></ssv:Parameter>'


def ssd_text(system: CoupledSystem, motor_source: str, gear_source: str) -> str:
    """``SystemStructure.ssd`` (SSP 1.0) of the coupled system, parameter values inline."""
    from .fmu.model import TorqueModel  # noqa: PLC0415

    mmodel = _motor_fmu_model(system.motor_type)
    munits = {v.name: v.unit for v in mmodel.variables()}
    gunits = {v.name: v.unit for v in TorqueModel.variables()}
    reals, ints = system.motor_fmu_values()
    motor_params = [_ssv(k, v, munits.get(k)) for k, v in reals.items()] + [_ssv(k, v) for k, v in ints.items()]
    gear_params = [_ssv(k, v, gunits.get(k)) for k, v in system.gear.items()] + [_ssv("Mc", system.Mc, "N.m")]

    def component(name, source, connectors, params):
        conns = "\n".join(f'          <ssd:Connector name="{c}" kind="{k}"><ssc:Real unit="{u}"/></ssd:Connector>'
                          for c, k, u in connectors)
        ps = "\n".join(f"                  {p}" for p in params)
        return f"""      <ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" source={quoteattr(source)}>
        <ssd:Connectors>
{conns}
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="{_SSP_PARAMETER_SET}">
                <ssv:Parameters>
{ps}
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>"""

    motor = component("motor", motor_source, [("w0", "input", "rad/s"), ("M0", "output", "N.m")], motor_params)
    gear = component("gear", gear_source, [("M0", "input", "N.m"), ("Mc", "input", "N.m"),
                                           ("w0", "output", "rad/s")], gear_params)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    name="MotorGearTrain" version="1.0">
  <ssd:System name="MotorGearTrain" description="{system.motor_type} driving the rotor of GearTrainTorque">
    <ssd:Elements>
{motor}
{gear}
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="motor" startConnector="M0" endElement="gear" endConnector="M0"/>
      <ssd:Connection startElement="gear" startConnector="w0" endElement="motor" endConnector="w0"/>
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0.0" stopTime="{system.stop_time!r}"/>
</ssd:SystemStructureDescription>
"""


def write_ssp(path, system: CoupledSystem, fmu_dir="build", proxy: bool = False) -> Path:
    """Write the SSP archive (``SystemStructure.ssd`` + ``resources/<FMU>.fmu``) atomically.

    ``proxy``: component sources ``proxyfmu://localhost?file=resources/<FMU>.fmu`` (Ecos runs
    each FMU in its own process) instead of ``resources/<FMU>.fmu``.
    """
    from .config import atomic_path  # noqa: PLC0415

    fmus = fmu_paths(fmu_dir, system.motor_type)
    for f in fmus.values():
        if not f.exists():
            raise FileNotFoundError(f"{f} not found (build it: torsionchain.cosim.ensure_fmus)")
    rel = {k: f"resources/{f.name}" for k, f in fmus.items()}
    src = {k: (f"proxyfmu://localhost?file={r}" if proxy else r) for k, r in rel.items()}
    text = ssd_text(system, src["motor"], src["gear"])
    with atomic_path(path) as tmp:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", text)
            for k, f in fmus.items():
                z.write(f, rel[k])
    return Path(path)


# ============================================================================ running
def tbb_library() -> Path | None:
    """``libtbb.so.12`` of the PyPI package ``tbb`` (ecospy needs it), or None."""
    try:
        from importlib.metadata import distribution  # noqa: PLC0415

        dist = distribution("tbb")
    except Exception:  # noqa: BLE001 (PackageNotFoundError and broken metadata alike)
        dist = None
    if dist is not None:
        for f in dist.files or ():
            if f.name == "libtbb.so.12":
                p = Path(dist.locate_file(f)).resolve()
                if p.exists():
                    return p
    p = Path(sys.prefix) / "lib" / "libtbb.so.12"
    return p if p.exists() else None


def _engine_available(engine: str) -> None:
    """Raise ParameterError naming ``--engine`` if its Python package is missing."""
    import importlib.util  # noqa: PLC0415

    need = {"ecos": "ecospy", "ecos-proxy": "ecospy", "libcosim": "libcosimpy"}.get(engine, "fmpy")
    if importlib.util.find_spec(need) is None:
        raise ParameterError("engine", engine, f"needs the Python package {need} (pip install "
                                               f"'torsionchain[cosim]')")
    if need == "ecospy" and tbb_library() is None:
        raise ParameterError("engine", engine, "ecospy needs libtbb.so.12: pip install tbb")
    if need == "ecospy" and not sys.platform.startswith("linux"):
        raise ParameterError("engine", engine, "the ecos runners are set up for Linux only")


def run(system: CoupledSystem, engine: str = "fmpy-jacobi", fmu_dir="build", timeout: float = 600.0,
        build: bool = True) -> CosimResult:
    """Co-simulate ``system`` with ``engine`` (one of :data:`ENGINES`) in a fresh process."""
    if engine not in ENGINES:
        raise ParameterError("engine", engine, f"unknown engine; known: {', '.join(ENGINES)}")
    _engine_available(engine)
    step_ns = system.step * 1e9
    if engine == "libcosim" and abs(step_ns - round(step_ns)) > 1e-6:
        raise ParameterError("run.step", system.step, "libcosim needs a whole number of nanoseconds")
    if build:
        ensure_fmus(fmu_dir, (system.motor_type,))
    fmus = fmu_paths(fmu_dir, system.motor_type)
    reals, ints = system.motor_fmu_values()
    spec = dict(engine=engine, motor_type=system.motor_type,
                fmus={k: str(Path(v).resolve()) for k, v in fmus.items()},
                motor_reals=reals, motor_ints=ints, gear=system.gear, Mc=system.Mc,
                stop_time=system.stop_time, step=system.step, n_steps=system.n_steps,
                tol=system.tol, max_iter=system.max_iter, coupling=system.coupling,
                motor_signals=list(MOTOR_SIGNALS[system.motor_type]), gear_signals=list(GEAR_SIGNALS))
    with tempfile.TemporaryDirectory(prefix=f"tc-cosim-{engine}-") as tmp:
        spec_file, result_file = Path(tmp) / "spec.json", Path(tmp) / "result.npz"
        if engine in ("ecos", "ecos-proxy", "libcosim"):
            spec["ssp"] = str(write_ssp(Path(tmp) / "system.ssp", system, fmu_dir, proxy=engine == "ecos-proxy"))
        if engine == "ecos-proxy":
            from .hosts import fmu_host_env  # noqa: PLC0415

            try:
                spec["host_env"] = fmu_host_env()
            except RuntimeError as e:      # no shared libpython: a proxy process cannot host the FMUs
                raise ParameterError("engine", engine, str(e)) from None
        spec_file.write_text(json.dumps(spec))
        env = dict(os.environ)
        pkg_parent = str(Path(__file__).resolve().parents[1])
        env["PYTHONPATH"] = os.pathsep.join([pkg_parent] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
        env["TMPDIR"] = tmp            # libcosim and Ecos unpack FMUs under TMPDIR
        cmd = [sys.executable, "-m", "torsionchain.cosim", "_child", str(spec_file), str(result_file)]
        t0 = _time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                                cwd=tmp, start_new_session=True)
        try:
            out, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            _kill_group(proc.pid)
            out, err = proc.communicate()
            raise CosimError(f"{engine} run timed out after {timeout} s\n{err[-4000:]}") from None
        finally:
            _kill_group(proc.pid)      # Ecos proxy processes left behind, if any
        wall = _time.perf_counter() - t0
        if proc.returncode != 0 or not result_file.exists():
            raise CosimError(f"{engine} run failed (exit {proc.returncode})\n--- stderr ---\n{err[-6000:]}"
                             f"\n--- stdout ---\n{out[-2000:]}")
        with np.load(result_file, allow_pickle=False) as z:
            names = json.loads(str(z["names"]))
            info = json.loads(str(z["info"]))
            time = np.array(z["time"])
            data = np.array(z["data"])
    info["wall_s"] = wall
    signals = {n: data[:, j].copy() for j, n in enumerate(names)}
    return CosimResult(time, signals, engine, system, info)


def _kill_group(pid: int) -> None:
    try:
        os.killpg(pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError, OSError):
        pass


# ============================================================================ child side
class _Slave:
    """One FMU instance through fmpy's ``FMU2Slave``; log messages collected.

    Each FMU file is extracted once per process (re-extracting over a loaded shared library
    would crash the process)."""

    _extracted: dict = {}

    def __init__(self, path: str, name: str, workdir: str):
        from fmpy import extract, read_model_description  # noqa: PLC0415
        from fmpy.fmi2 import FMU2Slave  # noqa: PLC0415

        from .hosts import fmi2_callbacks  # noqa: PLC0415

        self.md = read_model_description(path)
        self.name = name
        key = os.path.realpath(path)
        if key not in _Slave._extracted:
            d = tempfile.mkdtemp(prefix=f"fmu_{Path(path).stem}_", dir=workdir)
            _Slave._extracted[key] = extract(path, unzipdir=d)
        unzip = _Slave._extracted[key]
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.type = {v.name: v.type for v in self.md.modelVariables}
        self.messages = []

        self._cb = cb = fmi2_callbacks(
            lambda inst, status, category, message: self.messages.append(f"[{name} status {status}] {message}"))
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=unzip,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=cb, loggingOn=True)

    def set(self, reals: dict | None = None, ints: dict | None = None):
        if reals:
            self.fmu.setReal([self.vr[k] for k in reals], [float(v) for v in reals.values()])
        if ints:
            self.fmu.setInteger([self.vr[k] for k in ints], [int(v) for v in ints.values()])

    def getter(self, names):
        vrs = [self.vr[n] for n in names]
        return lambda: self.fmu.getReal(vrs)


def _child_fmpy(spec: dict, workdir: str) -> tuple:
    master = FMPY_MASTERS[spec["engine"]]
    h, n = float(spec["step"]), int(spec["n_steps"])
    motor = _Slave(spec["fmus"]["motor"], "motor", workdir)
    gear = _Slave(spec["fmus"]["gear"], "gear", workdir)
    slaves = (motor, gear)
    try:
        for s in slaves:
            s.fmu.setupExperiment(startTime=0.0)
        motor.set(spec["motor_reals"], spec["motor_ints"])
        gear.set(spec["gear"])
        for s in slaves:
            s.fmu.enterInitializationMode()
        gear.set({"Mc": spec["Mc"]})
        vw, vM = [gear.vr["w0"]], [motor.vr["M0"]]
        w = gear.fmu.getReal(vw)[0]
        motor.set({"w0": w})
        M = motor.fmu.getReal(vM)[0]
        gear.set({"M0": M})
        for s in slaves:
            s.fmu.exitInitializationMode()
        read_m = motor.getter(spec["motor_signals"])
        read_g = gear.getter(spec["gear_signals"])
        iw0 = spec["gear_signals"].index("w0")
        iM0 = spec["motor_signals"].index("M0")
        rows = [read_m() + read_g()]
        set_w0 = lambda v: motor.fmu.setReal([motor.vr["w0"]], [v])  # noqa: E731
        set_M0 = lambda v: gear.fmu.setReal([gear.vr["M0"]], [v])  # noqa: E731
        iters, max_it, unconverged = 0, 0, 0
        tol, max_iter, mean = float(spec["tol"]), int(spec["max_iter"]), spec["coupling"] == "mean"
        M_prev, w_prev = M_prev2, w_prev2 = M, w
        loop_t0 = _time.perf_counter()
        for k in range(n):
            t, t1 = k * h, (k + 1) * h
            dt = t1 - t
            if master == "jacobi":
                set_w0(w)
                set_M0(M)
                motor.fmu.doStep(t, dt)
                gear.fmu.doStep(t, dt)
                mv, gv = read_m(), read_g()
            elif master == "gauss-seidel":
                set_w0(w)
                motor.fmu.doStep(t, dt)
                mv = read_m()
                set_M0(mv[iM0])
                gear.fmu.doStep(t, dt)
                gv = read_g()
            else:
                sm, sg = motor.fmu.getFMUstate(), gear.fmu.getFMUstate()
                # first guess: the quadratic through the last three communication points,
                # averaged over the step (mean) or at its end
                c1, c2 = (0.5, 5.0 / 12.0) if mean else (1.0, 1.0)
                Mb = M + c1 * (M - M_prev) + c2 * (M - 2.0 * M_prev + M_prev2)
                wb = w + c1 * (w - w_prev) + c2 * (w - 2.0 * w_prev + w_prev2)
                for it in range(1, max_iter + 1):
                    # one Gauss-Seidel sweep of the fixed point: motor with w_b, gear with the new M_b
                    set_w0(wb)
                    motor.fmu.doStep(t, dt, 0)
                    mv = read_m()
                    Mb_new = 0.5 * (M + mv[iM0]) if mean else mv[iM0]
                    set_M0(Mb_new)
                    gear.fmu.doStep(t, dt, 0)
                    gv = read_g()
                    wb_new = 0.5 * (w + gv[iw0]) if mean else gv[iw0]
                    done = (abs(Mb_new - Mb) <= tol * (abs(Mb_new) + 1.0)
                            and abs(wb_new - wb) <= tol * (abs(wb_new) + 1.0))
                    if done or it == max_iter:
                        unconverged += not done
                        break
                    motor.fmu.setFMUstate(sm)
                    gear.fmu.setFMUstate(sg)
                    Mb, wb = Mb_new, wb_new
                iters += it
                max_it = max(max_it, it)
                motor.fmu.freeFMUstate(sm)
                gear.fmu.freeFMUstate(sg)
            M_prev2, w_prev2 = M_prev, w_prev
            M_prev, w_prev = M, w
            M, w = mv[iM0], gv[iw0]
            # outputs at t+h with the coupling inputs at t+h (the motor's u and e feed w0
            # through), as the SSP engines report them after their connection transfer
            set_w0(w)
            set_M0(M)
            rows.append(read_m() + gv)
        for s in slaves:
            s.fmu.terminate()
    except Exception as e:
        msgs = "\n".join(motor.messages[-20:] + gear.messages[-20:])
        raise CosimError(f"{spec['engine']}: {e!r}\nFMU messages:\n{msgs}") from None
    info = {"master": master, "coupling": spec["coupling"] if master == "iterative" else "zoh",
            "loop_s": _time.perf_counter() - loop_t0}
    if master == "iterative":
        info.update(iterations=iters, mean_iterations=iters / max(n, 1), max_iterations=max_it,
                    unconverged_steps=unconverged)
    time = np.array([k * h for k in range(n + 1)])
    return time, np.array(rows), info


def _load_tbb():
    import ctypes  # noqa: PLC0415

    lib = tbb_library()
    if lib is None:
        raise CosimError("libtbb.so.12 not found: pip install tbb")
    ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)
    return lib


def _child_ecos(spec: dict, workdir: str) -> tuple:
    lib = _load_tbb()
    proxy = spec["engine"] == "ecos-proxy"
    import ecospy  # noqa: PLC0415

    if proxy:
        binary = Path(ecospy.__file__).resolve().parent / "binaries" / "proxyfmu"
        exe = Path(workdir) / "proxyfmu"       # Ecos runs ./proxyfmu from its working directory
        shutil.copyfile(binary, exe)
        exe.chmod(0o755)
        env = dict(spec["host_env"])
        os.environ["LD_LIBRARY_PATH"] = os.pathsep.join(
            [str(lib.parent)] + ([os.environ["LD_LIBRARY_PATH"]] if os.environ.get("LD_LIBRARY_PATH") else []))
        for k, v in env.items():
            old = os.environ.get(k)
            if k == "PYTHONPATH" and old:
                v = f"{v}{os.pathsep}{old}"
            os.environ[k] = v
    from ecospy import EcosLib, EcosSimulation  # noqa: PLC0415

    EcosLib.set_log_level("warn")
    h, n = float(spec["step"]), int(spec["n_steps"])
    ids = ([f"motor::{s}" for s in spec["motor_signals"]] + [f"gear::{s}" for s in spec["gear_signals"]])
    sim = EcosSimulation(ssp_path=spec["ssp"], step_size=h)
    try:
        if sim.init(0.0, _SSP_PARAMETER_SET) is False:
            raise CosimError(f"ecos init failed: {EcosLib.get_last_error()}")
        rows = [[sim.get_real(i) for i in ids]]
        times = [sim.get_time()]
        for _ in range(n):
            sim.step(1)
            rows.append([sim.get_real(i) for i in ids])
            times.append(sim.get_time())
        sim.terminate()
    finally:
        if proxy:
            sim.free()           # ends the proxy processes
    info = {"ecos_version": str(EcosLib.version()), "proxy": proxy, "engine_time_end": times[-1]}
    return np.array([k * h for k in range(n + 1)]), np.array(rows), info


def _child_libcosim(spec: dict, workdir: str) -> tuple:
    from libcosimpy.CosimExecution import CosimExecution  # noqa: PLC0415
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level  # noqa: PLC0415
    from libcosimpy.CosimObserver import CosimObserver  # noqa: PLC0415
    from libcosimpy._internal import get_last_error_message  # noqa: PLC0415

    from .hosts import _libcosim_check_end, _libcosim_observe, _libcosim_samples  # noqa: PLC0415

    log_output_level(CosimLogLevel.WARNING)
    n = int(spec["n_steps"])
    step_ns = int(round(float(spec["step"]) * 1e9))
    execution = CosimExecution.from_ssp_file(spec["ssp"], step_size=step_ns)
    observer = CosimObserver.create_time_series(buffer_size=n + 1)
    execution.add_observer(observer=observer)
    wanted = [("motor", s) for s in spec["motor_signals"]] + [("gear", s) for s in spec["gear_signals"]]
    refs = {}
    for inst in ("motor", "gear"):
        idx = execution.slave_index_from_instance_name(inst)
        vr = {v.name.decode(): v.reference for v in execution.slave_variables(idx)}
        refs[inst] = (idx, vr)
    _libcosim_observe(observer, [(f"{inst}.{name}", refs[inst][0], refs[inst][1][name])
                                 for inst, name in wanted], CosimError)
    if not execution.simulate_until(target_time=n * step_ns):
        raise CosimError(f"libcosim simulate_until failed: {get_last_error_message()}")
    _libcosim_check_end(execution, n * step_ns, CosimError)
    cols, times_ns = [], None
    for inst, name in wanted:
        idx, vr = refs[inst]
        # steps 0 and 1..n fetched apart (libcosimpy 0.0.6 quirk, see hosts._libcosim_samples)
        times_ns, values = _libcosim_samples(observer, idx, vr[name], n, f"{inst}.{name}", CosimError)
        cols.append(values)
    info = {"step_ns": step_ns}
    return np.array(times_ns, dtype=float) / 1e9, np.array(cols).T, info


def _child_main(argv) -> int:
    spec_file, result_file = argv
    spec = json.loads(Path(spec_file).read_text())
    workdir = str(Path(spec_file).parent)
    engine = spec["engine"]
    if engine in FMPY_MASTERS:
        time, data, info = _child_fmpy(spec, workdir)
    elif engine in ("ecos", "ecos-proxy"):
        time, data, info = _child_ecos(spec, workdir)
    else:
        time, data, info = _child_libcosim(spec, workdir)
    names = [f"motor.{s}" for s in spec["motor_signals"]] + [f"gear.{s}" for s in spec["gear_signals"]]
    tmp = result_file + ".tmp.npz"
    np.savez(tmp, time=time, data=data, names=np.array(json.dumps(names)), info=np.array(json.dumps(info)))
    os.replace(tmp, result_file)
    return 0


# ============================================================================ monolithic
def _coupled_ode(system: CoupledSystem):
    """``(rhs, y0, outputs)`` of the monolithic ODE: free chain (eq 11) + motor.

    State ``Y = (phi0, theta1..3, w0, dtheta1..3, motor state)`` with ``theta_s = phi_s - phi0``
    (``phi = T y``): the chain's ``J phi'' + B phi' + K phi = F (M0, Mc/i12)`` becomes
    ``(J T) y'' = F u - (B T) y' - (K T) y``; the first columns of ``K T`` and ``B T`` (the
    rigid-body mode, ``K 1 = B 1 = 0``) are exactly zero, so the rotor angle never enters.
    """
    chain = system.chain()
    free = chain.free()
    n = free.n_dof
    T = np.eye(n)
    T[:, 0] = 1.0
    MTinv = np.linalg.inv(free.M @ T)
    KT, BT = free.K @ T, free.B @ T
    KT[:, 0] = 0.0
    BT[:, 0] = 0.0
    Ay, Av, Fu = -MTinv @ KT, -MTinv @ BT, MTinv @ free.F
    MN = system.Mc / chain.ratio[-1]
    motor, xm0 = system.motor_model()
    nm = xm0.size

    def rhs(t, Y):
        y, v, xm = Y[:n], Y[n:2 * n], Y[2 * n:]
        M0 = motor.torque(xm)
        acc = Ay @ y + Av @ v + Fu @ np.array([M0, MN])
        dxm = motor.rhs(t, xm, v[0], None, w0dot=acc[0])
        return np.concatenate([v, acc, dxm])

    def outputs(t, Y) -> dict:
        y, v, xm = Y[:n], Y[n:2 * n], Y[2 * n:]
        r = chain.ratio
        out = {f"motor.{k}": val for k, val in motor.outputs(t, xm, v[0]).items()}
        th, dth = y[1:], v[1:]
        loads = chain.link_forces(np.concatenate([[0.0], th]), np.concatenate([[0.0], dth]))
        out.update({"gear.w0": v[0], "gear.q0": y[0] / r[0], "gear.q3": (y[0] + y[3]) / r[3],
                    "gear.theta1": th[0], "gear.theta2": th[1], "gear.theta3": th[2],
                    "gear.err3": th[2] / r[3], "gear.T01": loads[0], "gear.F12": loads[1],
                    "gear.T23": loads[2]})
        return out

    y0 = np.concatenate([np.zeros(2 * n), xm0])
    return rhs, y0, outputs, motor, nm


def monolithic(system: CoupledSystem, t=None, rtol: float = 1e-10, method: str = "Radau",
               atol_scale: float = 1.0) -> CosimResult:
    """The coupled system as one ODE, ``scipy.integrate.solve_ivp`` at ``rtol``, sampled at ``t``
    (default: the system's communication grid).  The integration restarts at the reference
    profile's breakpoints (where the motor's right-hand side has kinks)."""
    from scipy.integrate import solve_ivp  # noqa: PLC0415

    t = system.grid if t is None else np.asarray(t, float)
    rhs, y0, outputs, motor, nm = _coupled_ode(system)
    chain = system.chain()
    c_min = float(np.min(chain.c))
    torque_scale = 100.0
    th = torque_scale / c_min
    k_max = math.sqrt(float(np.max(chain.c)) / float(np.min(chain.J)))
    scale = np.concatenate([[1.0], [th] * 3, [1.0], [th * k_max] * 3,
                            [10.0, 1.0] if nm == 2 else [torque_scale]])
    atol = rtol * scale * atol_scale
    cuts = [0.0]
    bps = motor.ref.breakpoints() if hasattr(motor, "ref") else ()
    cuts += [b for b in bps if 0.0 < b < t[-1]]
    cuts.append(float(t[-1]))
    Y = np.empty((t.size, y0.size))
    y = y0.copy()
    nfev = 0
    t0 = _time.perf_counter()
    for a, b in zip(cuts[:-1], cuts[1:]):
        sel = np.flatnonzero((t >= a) & (t <= b))
        te = t[sel]
        if te.size == 0 or te[-1] != b:
            te = np.append(te, b)
        sol = solve_ivp(rhs, (a, b), y, method=method, t_eval=te, rtol=rtol, atol=atol)
        if sol.status != 0:
            raise CosimError(f"monolithic solve_ivp failed on [{a}, {b}]: {sol.message}")
        Y[sel] = sol.y.T[:sel.size]
        nfev += sol.nfev
        y = sol.y[:, -1].copy()
    rows = [outputs(tk, Yk) for tk, Yk in zip(t, Y)]
    signals = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    return CosimResult(t.copy(), signals, f"monolithic-{method}", system,
                       {"rtol": rtol, "nfev": nfev, "wall_s": _time.perf_counter() - t0})


# ============================================================================ studies
@dataclass
class ConvergenceStudy:
    """Errors of each engine against the monolithic reference, per communication step."""

    steps: list
    engines: list
    signals: list
    errors: dict        # engine -> signal -> list over steps
    orders: dict        # engine -> signal -> fitted order
    reference: CosimResult
    results: dict       # (engine, step) -> CosimResult
    info: dict = field(default_factory=dict)

    def table(self) -> str:
        lines = [f"{'engine':20s} {'signal':12s} " + " ".join(f"h={h:<10.3g}" for h in self.steps) + "  order"]
        for e in self.engines:
            for s in self.signals:
                lines.append(f"{e:20s} {s:12s} " + " ".join(f"{v:<12.3e}" for v in self.errors[e][s])
                             + f"  {self.orders[e][s]:.2f}")
        return "\n".join(lines)


def convergence_study(system: CoupledSystem, steps=(1e-3, 5e-4, 2.5e-4, 1.25e-4),
                      engines=("fmpy-jacobi", "fmpy-gauss-seidel", "fmpy-iterative"),
                      fmu_dir="build", signals=("gear.w0", "gear.err3", "motor.M0"), workers: int = 2,
                      reference: CosimResult | None = None, rtol: float = 1e-10) -> ConvergenceStudy:
    """Run every engine at every step (each run its own process, ``workers`` at a time) and
    compare with :func:`monolithic` on the coarsest grid (every step must divide it)."""
    from concurrent.futures import ThreadPoolExecutor  # noqa: PLC0415

    steps = sorted((float(h) for h in steps), reverse=True)
    coarse = system.with_step(steps[0])
    for h in steps:
        r = steps[0] / h
        if abs(r - round(r)) > 1e-9:
            raise ParameterError("steps", h, f"must divide the coarsest step {steps[0]!r}")
        system.with_step(h)            # validates that h divides the stop time
    ensure_fmus(fmu_dir, (system.motor_type,))
    if reference is None:
        reference = monolithic(coarse, rtol=rtol)
    jobs = [(e, h) for e in engines for h in steps]
    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        futs = {job: pool.submit(run, system.with_step(job[1]), job[0], fmu_dir, 600.0, False) for job in jobs}
        results = {job: f.result() for job, f in futs.items()}
    errors = {e: {s: [relative_error(results[(e, h)], reference, s) for h in steps] for s in signals}
              for e in engines}
    orders = {e: {s: observed_order(steps, errors[e][s]) for s in signals} for e in engines}
    return ConvergenceStudy(list(steps), list(engines), list(signals), errors, orders, reference, results)


# ============================================================================ plots
def plot_run(result: CosimResult, path, reference: CosimResult | None = None) -> None:
    """Rotor speed (and reference), drive torque, dynamic error err3 of the actuating element."""
    from .plots import _plt, save  # noqa: PLC0415

    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    t = result.time
    ax = axes[0]
    ax.plot(t, result.signals["gear.w0"], lw=1.0, label=r"$\omega_0$ (" + result.engine + ")")
    if "motor.w_set" in result.signals:
        ax.plot(t, result.signals["motor.w_set"], "k--", lw=0.8, label=r"$\omega_{set}$")
    if reference is not None:
        ax.plot(reference.time, reference.signals["gear.w0"], ":", lw=1.2, label="monolithic")
    ax.set_ylabel("rotor speed [rad/s]")
    ax.legend(fontsize=8)
    ax = axes[1]
    ax.plot(t, result.signals["motor.M0"], lw=1.0, label=r"$M_0$")
    if reference is not None:
        ax.plot(reference.time, reference.signals["motor.M0"], ":", lw=1.2, label="monolithic")
    ax.set_ylabel("drive torque [N m]")
    ax.legend(fontsize=8)
    ax = axes[2]
    ax.plot(t, result.signals["gear.err3"] * 1e6, lw=0.8, label=r"err$_3 = q_3 - q_0/i_{12}$")
    if reference is not None:
        ax.plot(reference.time, reference.signals["gear.err3"] * 1e6, ":", lw=1.2, label="monolithic")
    ax.set_ylabel(r"dynamic error [$\mu$rad]")
    ax.set_xlabel("t [s]")
    ax.legend(fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3)
    sys_ = result.system
    title = f"{sys_.motor_type if sys_ else ''} + GearTrainTorque, {result.engine}"
    if sys_ is not None:
        title += f", h = {sys_.step:g} s"
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save(fig, path)


def plot_convergence(study: ConvergenceStudy, path) -> None:
    """Relative error against the communication step, per engine and signal (log-log)."""
    from .plots import _plt, save  # noqa: PLC0415

    plt = _plt()
    fig, axes = plt.subplots(1, len(study.signals), figsize=(4.2 * len(study.signals), 4), squeeze=False)
    h = np.array(study.steps)
    for ax, s in zip(axes[0], study.signals):
        for e in study.engines:
            ax.loglog(h, study.errors[e][s], "o-", label=f"{e} (order {study.orders[e][s]:.2f})")
        e0 = study.errors[study.engines[0]][s][0]
        for p, ls in ((1, "--"), (2, ":")):
            ax.loglog(h, e0 * (h / h[0]) ** p, "k" + ls, lw=0.7, label=f"slope {p}")
        ax.set_xticks(h, [f"{v:.3g}" for v in h], fontsize=7)
        ax.minorticks_off()
        ax.set_xlabel("communication step h [s]")
        ax.set_ylabel(f"max rel. error of {s}")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.suptitle("co-simulation vs monolithic solve_ivp", fontsize=10)
    fig.tight_layout()
    save(fig, path)


# ============================================================================ CLI
def register(subparsers) -> None:
    """Add ``cosim SCENARIO.toml [--engine E] [--out CSV] [--plot PNG]`` to the torsionchain CLI."""
    sp = subparsers.add_parser("cosim", help="co-simulate a motor FMU with the gear-train FMU",
                               description="Co-simulate a motor FMU (DCServoMotor, InductionMotor) with "
                                           "GearTrainTorque from a scenario file; writes a CSV and a plot.")
    sp.add_argument("scenario", metavar="SCENARIO.toml",
                    help="[motor] type and parameters, [gear_train] preset or parameters, "
                         "[run] stop_time, step, Mc")
    sp.add_argument("--engine", choices=ENGINES, default=None,
                    help="master/engine (default: the scenario's run.engine, else fmpy-jacobi)")
    sp.add_argument("--out", default="cosim.csv", metavar="CSV", help="result table (default cosim.csv)")
    sp.add_argument("--plot", default="cosim.png", metavar="PNG", help="plot (default cosim.png)")
    sp.add_argument("--fmu-dir", default="build", help="where the FMUs are (built there if missing "
                                                        "or stale; default build)")
    sp.add_argument("--compare", action="store_true",
                    help="also solve the monolithic ODE (solve_ivp, rtol 1e-10) and report the errors")
    sp.add_argument("--json", action="store_true", help="print the summary as JSON")
    sp.set_defaults(func=cmd_cosim)
    _add_study(subparsers)


def cmd_cosim(args) -> int:
    system, engine = load_system(args.scenario)
    engine = args.engine or engine or "fmpy-jacobi"
    result = run(system, engine, args.fmu_dir)
    write_csv(args.out, result)
    reference = monolithic(system) if args.compare else None
    plot_run(result, args.plot, reference)
    summary = {"engine": engine, "motor": system.motor_type, "steps": system.n_steps,
               "step_s": system.step, "stop_time_s": system.stop_time,
               "w0_end_rad_s": float(result.signals["gear.w0"][-1]),
               "M0_max_N_m": float(np.max(np.abs(result.signals["motor.M0"]))),
               "err3_max_rad": float(np.max(np.abs(result.signals["gear.err3"]))),
               "wall_s": result.info.get("wall_s"), "csv": str(args.out), "plot": str(args.plot)}
    if reference is not None:
        summary["relative_error"] = {s: relative_error(result, reference, s)
                                     for s in ("gear.w0", "gear.err3", "motor.M0")}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"{system.motor_type} + {GEAR_FMU}, {engine}: {system.n_steps} steps of {system.step:g} s "
              f"in {summary['wall_s']:.2f} s; w0(end) = {summary['w0_end_rad_s']:.6g} rad/s, "
              f"max|M0| = {summary['M0_max_N_m']:.6g} N.m, max|err3| = {summary['err3_max_rad']:.4g} rad")
        if reference is not None:
            print("relative error vs monolithic: " + ", ".join(
                f"{k} {v:.3e}" for k, v in summary["relative_error"].items()))
        print(f"-> {args.out}, {args.plot}")
    return 0


def _add_study(subparsers, name: str = "cosim-study") -> None:
    sp = subparsers.add_parser(name, help="co-simulation error against the communication step, per master")
    sp.add_argument("scenario", metavar="SCENARIO.toml")
    sp.add_argument("--steps", default="1e-3,5e-4,2.5e-4,1.25e-4", help="communication steps [s]")
    sp.add_argument("--engines", default="fmpy-jacobi,fmpy-gauss-seidel,fmpy-iterative")
    sp.add_argument("--fmu-dir", default="build")
    sp.add_argument("--plot", default="cosim_convergence.png", metavar="PNG")
    sp.add_argument("--workers", type=int, default=2)
    sp.set_defaults(func=cmd_study)


def cmd_study(args) -> int:
    system, _ = load_system(args.scenario)
    try:
        steps = [float(s) for s in args.steps.split(",")]
    except ValueError:
        raise ParameterError("--steps", args.steps, "must be comma-separated numbers") from None
    engines = args.engines.split(",")
    for e in engines:
        if e not in ENGINES:
            raise ParameterError("--engines", e, f"unknown engine; known: {', '.join(ENGINES)}")
    study = convergence_study(system, steps, engines, args.fmu_dir, workers=args.workers)
    print(study.table())
    plot_convergence(study, args.plot)
    print(f"-> {args.plot}")
    return 0


def main(argv=None) -> int:
    """``python -m torsionchain.cosim cosim|study ...``: the same as ``torsionchain cosim`` and
    ``torsionchain cosim-study`` (one CLI, one error handling)."""
    from .cli import main as cli_main  # noqa: PLC0415

    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "study":
        argv[0] = "cosim-study"
    return cli_main(argv)

if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "_child":
        # a process that loaded an FMU ends with os._exit after flushing
        from .hosts import _run_child_main  # noqa: PLC0415

        _run_child_main(_child_main, sys.argv[2:])
    else:
        sys.exit(main())
