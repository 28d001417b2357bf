"""The coupled system: motor FMU + ``GearTrainTorque`` + run settings, and its scenario files.

The coupling (the paper's free chain, eq 11, driven on the rotor and braked on the
actuating element)::

    motor FMU (DCServoMotor | InductionMotor)  --M0 [N.m]-->  GearTrainTorque.M0
                                               <--w0 [rad/s]-- GearTrainTorque.w0
    GearTrainTorque.Mc = the drag torque on the actuating element (constant)

Only numpy is imported at the top (the motor models and FMU builders on demand).
"""
from __future__ import annotations

import io
import math
import zipfile
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import TorsionchainError
from ..params import (FOUR_MASS_DAMPING_KEYS, FOUR_MASS_KEYS, GearTrain, ParameterError, check_finite,
                      check_positive, reject_unknown)

__all__ = ["ENGINES", "FMPY_MASTERS", "MOTOR_TYPES", "GEAR_FMU", "MOTOR_SIGNALS", "GEAR_SIGNALS",
           "DEFAULT_LAMBDA", "SSP_PARAMETER_SET", "MAX_STEPS", "CosimError", "CoupledSystem", "paper_gear",
           "system_from_mapping", "load_system", "fmu_paths", "read_fmus", "ensure_fmus"]

ENGINES = ("fmpy-jacobi", "fmpy-gauss-seidel", "fmpy-iterative", "ecos", "ecos-proxy", "libcosim")
#: engine -> master of :mod:`torsionchain.cosim.masters`
FMPY_MASTERS = {"fmpy-jacobi": "jacobi", "fmpy-gauss-seidel": "gauss-seidel", "fmpy-iterative": "iterative"}
MOTOR_TYPES = ("DCServoMotor", "InductionMotor")
GEAR_FMU = "GearTrainTorque"
#: signals recorded from each FMU (result labels "motor.<name>", "gear.<name>")
MOTOR_SIGNALS = {"DCServoMotor": ("M0", "i", "u", "w_set", "e"), "InductionMotor": ("M0", "s", "M_st")}
GEAR_SIGNALS = ("w0", "q0", "q3", "theta1", "theta2", "theta3", "err3", "T01", "F12", "T23")
#: default stiffness-proportional damping b = lambda c of every link [s]: damping ratios
#: 0.043, 0.51 and 1.45 of the paper-physical chain's free modes (856, 10 260, 29 055 rad/s)
DEFAULT_LAMBDA = 1e-4
#: the SSP parameter set Ecos must be told to apply (``EcosSimulation.init(t0, name)``)
SSP_PARAMETER_SET = "initialValues"

_MOTOR_KEYS = {"DCServoMotor": ("R", "L", "kt", "Kp", "Ki", "U_max", "profile", "eps0", "tp", "tT",
                                "w_const", "i_start", "z_start"),
               "InductionMotor": ("M_k", "s_k", "w_sync", "T_e", "M_start")}
_RUN_KEYS = ("stop_time", "step", "Mc", "tol", "max_iter", "coupling", "engine")
_LINKS = (("b01", "c01"), ("b12", "c12"), ("b23", "c23"))


class CosimError(RuntimeError, TorsionchainError):
    """A co-simulation run failed (engine error, FMU error); carries the child's output."""


def _motor_fmu_model(motor_type: str):
    from ..fmu.motor_model import MOTOR_MODELS  # noqa: PLC0415 (numpy only)

    if motor_type not in MOTOR_MODELS:
        raise ParameterError("motor.type", motor_type, f"unknown motor; known: {', '.join(MOTOR_TYPES)}")
    return MOTOR_MODELS[motor_type]


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _motor_values(motor_type: str, given: dict) -> dict:
    """The motor FMU's parameter values: its start values updated by ``given`` (validated)."""
    model = _motor_fmu_model(motor_type)
    names = {v.name: v for v in model.PARAMETERS}
    values = {n: float(v.start) for n, v in names.items()}
    for k, v in dict(given).items():
        if k not in names:
            raise ParameterError(f"motor.{k}", v, f"not a parameter of {motor_type}; allowed: {', '.join(names)}")
        if k == "profile" and isinstance(v, str):
            from ..motor import PROFILES  # noqa: PLC0415

            if v not in PROFILES or v == "input":
                raise ParameterError("motor.profile", v, "must be 'trapezoid' or 'constant' (a scenario "
                                                         "has no w_ref source)")
            v = PROFILES[v]
        if not _is_number(v):
            raise ParameterError(f"motor.{k}", v, "must be a number")
        values[k] = float(v)
    if int(values.get("profile", 0)) == 2:
        raise ParameterError("motor.profile", values["profile"],
                             "the 'input' profile (2) needs a w_ref source; use 0 or 1")
    try:
        model._build(values)
    except ParameterError as e:
        raise ParameterError(f"motor.{e.field}", e.value, e.reason) from None
    return values


def _gear_values(given: dict) -> dict:
    """The 12 four-mass parameters (dampings default to 0), validated by :meth:`GearTrain.four_mass`."""
    gear = {k: 0.0 for k in FOUR_MASS_DAMPING_KEYS}
    gear.update(given)
    for k in gear:
        if k not in FOUR_MASS_KEYS:
            raise ParameterError(f"gear_train.{k}", gear[k], f"unknown; allowed: {', '.join(FOUR_MASS_KEYS)}")
    missing = [k for k in FOUR_MASS_KEYS if k not in gear]
    if missing:
        raise ParameterError(f"gear_train.{missing[0]}", None, "missing")
    try:
        GearTrain.four_mass(**gear)
    except ParameterError as e:
        raise ParameterError(f"gear_train.{e.field}", e.value, e.reason) from None
    return {k: float(gear[k]) for k in FOUR_MASS_KEYS}


def _link_values(given: dict) -> dict:
    """The six link parameters of the gear-train FMU (missing: 0), validated as the FMU does."""
    from ..fmu.links import LINK_NAMES, links_from_values  # noqa: PLC0415 (numpy only)

    if not isinstance(given, dict):
        raise ParameterError("links", given, "must be a table")
    for k in given:
        if k not in LINK_NAMES:
            raise ParameterError(f"links.{k}", given[k], f"unknown; allowed: {', '.join(LINK_NAMES)}")
    values = {k: given.get(k, 0.0) for k in LINK_NAMES}
    for k, v in values.items():
        if not _is_number(v):
            raise ParameterError(f"links.{k}", v, "must be a number")
    values = {k: float(v) for k, v in values.items()}
    try:
        links_from_values(values)
    except ParameterError as e:
        raise ParameterError(f"links.{e.field}", e.value, e.reason) from None
    return values


def _links_section(d: dict) -> dict:
    """The FMU link parameters from a scenario's ``[backlash]`` and ``[friction]`` tables (the
    schema of :func:`torsionchain.config.links_from_mapping`; the FMU has friction on the actuator)."""
    from ..config import links_from_mapping  # noqa: PLC0415

    bl, fr = links_from_mapping(d)
    out = {}
    if bl is not None:
        out.update(backlash=bl.mesh, backlash01=bl.shaft01, backlash23=bl.shaft23)
    if fr is not None:
        if fr.on != "actuator" and not fr.is_zero:
            raise ParameterError("friction.on", fr.on, "the gear-train FMU has friction on the actuating "
                                                        "element only (on = \"actuator\")")
        out.update(Mf=fr.Mf, bv=fr.bv, Mst=fr.Mst)
    return out


#: the most communication steps a run may have (1e8 steps of a few microseconds each are hours)
MAX_STEPS = 100_000_000


def _check_grid(stop_time, step) -> tuple:
    """``(T, h)`` validated: finite and positive, ``h <= T``, ``T/h`` a whole number of at most
    :data:`MAX_STEPS` steps (every engine runs ``n = T/h`` equal steps; libcosim in whole ns)."""
    T = check_positive("run.stop_time", stop_time)
    h = check_positive("run.step", step)
    if h > T:
        raise ParameterError("run.step", step, f"must be <= stop_time = {T!r}")
    ratio = T / h
    if ratio > MAX_STEPS:
        raise ParameterError("run.step", step, f"gives {ratio:.3g} steps over stop_time = {T!r}; "
                                               f"at most {MAX_STEPS:.0e} steps are allowed")
    n = round(ratio)
    if abs(n * h - T) > 1e-9 * T:
        raise ParameterError("run.step", step, f"must divide stop_time = {T!r} (stop_time/step = {ratio!r})")
    return T, h


@dataclass(frozen=True)
class CoupledSystem:
    """Motor + gear train + run settings, validated on construction.

    Parameters
    ----------
    motor_type : {"DCServoMotor", "InductionMotor"}
    motor : dict
        Values of the motor FMU's parameters (defaults: the FMU start values; the DC
        profile as its code 0/1 or "trapezoid"/"constant").
    gear : dict
        The 12 physical four-mass parameters of ``GearTrainTorque``
        (:data:`~torsionchain.params.FOUR_MASS_KEYS`; dampings default to 0).
    Mc : float
        Drag torque on the actuating element [N.m] (own axis; negative brakes a forward motion).
    links : dict
        Backlash and friction of the gear train: the FMU parameters ``backlash`` [m],
        ``backlash01``, ``backlash23`` [rad], ``Mf``, ``Mst`` [N.m], ``bv`` [N.m.s/rad] (missing: 0).
    stop_time, step : float
        [s]; the step divides the stop time.
    tol, max_iter, coupling :
        The iterative master: fixed-point tolerance, iteration limit, ``"mean"`` or ``"end"``.
    """

    motor_type: str = "DCServoMotor"
    motor: dict = field(default_factory=dict)
    gear: dict = field(default_factory=dict)
    Mc: float = 0.0
    links: dict = field(default_factory=dict)
    stop_time: float = 1.0
    step: float = 1e-3
    tol: float = 1e-10
    max_iter: int = 30
    coupling: str = "mean"

    def __post_init__(self):
        object.__setattr__(self, "motor", _motor_values(self.motor_type, self.motor))
        object.__setattr__(self, "gear", _gear_values(self.gear))
        object.__setattr__(self, "Mc", check_finite("run.Mc", self.Mc))
        object.__setattr__(self, "links", _link_values(self.links))
        T, h = _check_grid(self.stop_time, self.step)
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

    def to_dict(self) -> dict:
        """JSON-able fields; ``CoupledSystem(**d)`` gives the system back (a result's ``info["system"]``)."""
        return asdict(self)

    def motor_model(self):
        """The :mod:`torsionchain.motor` model and its initial state ``(motor, x0)``."""
        return _motor_fmu_model(self.motor_type)._build(self.motor)

    def chain(self):
        """The gear train reduced to the motor axis (:class:`~torsionchain.chain.Chain`, eqs 1-8)."""
        from ..chain import Chain  # noqa: PLC0415

        return Chain.from_train(GearTrain.four_mass(**self.gear))

    @property
    def is_linear(self) -> bool:
        """No backlash and no friction: the paper's linear chain (the monolithic reference applies)."""
        return not any(self.links.values())

    def gear_fmu_values(self) -> dict:
        """The parameters to set on ``GearTrainTorque``: the 12 of the train and the nonzero links."""
        return dict(self.gear, **{k: v for k, v in self.links.items() if v != 0.0})

    def motor_fmu_values(self) -> tuple:
        """``(reals, integers)`` to set on the motor FMU."""
        types = {v.name: v.type for v in _motor_fmu_model(self.motor_type).PARAMETERS}
        reals = {k: v for k, v in self.motor.items() if types[k] == "Real"}
        ints = {k: int(v) for k, v in self.motor.items() if types[k] == "Integer"}
        return reals, ints

    def signals(self) -> list:
        return [f"motor.{n}" for n in MOTOR_SIGNALS[self.motor_type]] + [f"gear.{n}" for n in GEAR_SIGNALS]


def paper_gear(damping_lambda: float = DEFAULT_LAMBDA) -> dict:
    """The paper-physical train with stiffness-proportional damping ``b = lambda c`` per link."""
    from ..presets import PAPER_PHYSICAL  # noqa: PLC0415

    g = dict(PAPER_PHYSICAL)
    g.update({b: damping_lambda * g[c] for b, c in _LINKS})
    return g


# ============================================================================ scenario files
def _section(d: dict, name: str) -> dict:
    if name not in d:
        raise ParameterError(name, None, f"missing table [{name}]")
    if not isinstance(d[name], dict):
        raise ParameterError(name, d[name], "must be a table")
    return dict(d[name])


def _motor_section(motor: dict) -> tuple:
    mtype = motor.pop("type", None)
    if mtype is None:
        raise ParameterError("motor.type", None, f"missing; one of {', '.join(MOTOR_TYPES)}")
    if mtype not in MOTOR_TYPES:
        raise ParameterError("motor.type", mtype, f"unknown motor; known: {', '.join(MOTOR_TYPES)}")
    reject_unknown("motor", motor, set(_MOTOR_KEYS[mtype]))
    return mtype, motor


def _gear_section(gt: dict) -> dict:
    reject_unknown("gear_train", gt, set(FOUR_MASS_KEYS) | {"preset", "damping_lambda"})
    gear = {}
    if "preset" in gt:
        name = gt.pop("preset")
        if name != "paper-physical":
            raise ParameterError("gear_train.preset", name,
                                 "unknown preset; known: paper-physical (the FMU takes a physical train)")
        from ..presets import PAPER_PHYSICAL  # noqa: PLC0415

        gear.update(PAPER_PHYSICAL)
    lam = gt.pop("damping_lambda", None)
    gear.update(gt)
    if lam is not None:
        if not _is_number(lam):
            raise ParameterError("gear_train.damping_lambda", lam, "must be a number")
        lam = float(lam)
        if not (math.isfinite(lam) and lam >= 0.0):
            raise ParameterError("gear_train.damping_lambda", lam, "must be finite and >= 0")
        for b, c in _LINKS:
            if b in gt:
                raise ParameterError(f"gear_train.{b}", gt[b], "give either b01..b23 or damping_lambda")
            if c in gear and _is_number(gear[c]):
                gear[b] = lam * float(gear[c])
    for k, v in gear.items():
        if not _is_number(v):
            raise ParameterError(f"gear_train.{k}", v, "must be a number")
    return gear


def _run_section(r: dict) -> tuple:
    reject_unknown("run", r, set(_RUN_KEYS))
    for k in ("stop_time", "step"):
        if k not in r:
            raise ParameterError(f"run.{k}", None, "missing")
    for k in ("stop_time", "step", "Mc", "tol"):
        if k in r and not _is_number(r[k]):
            raise ParameterError(f"run.{k}", r[k], "must be a number")
    engine = r.pop("engine", None)
    if engine is not None and engine not in ENGINES:
        raise ParameterError("run.engine", engine, f"unknown engine; known: {', '.join(ENGINES)}")
    return {k: r[k] for k in ("stop_time", "step", "Mc", "tol", "max_iter", "coupling") if k in r}, engine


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
        [backlash]                   # optional: mesh [m], shaft01, shaft23 [rad]
        mesh = 1e-5
        [friction]                   # optional: on the actuating element, Mf, bv, Mst (>= Mf)
        Mst = 30.0

    Every problem raises :class:`~torsionchain.params.ParameterError` naming the field.
    """
    if not isinstance(d, dict):
        raise ParameterError("scenario", d, "must be a table")
    reject_unknown("", d, {"motor", "gear_train", "run", "backlash", "friction"})
    sections = {name: _section(d, name) for name in ("motor", "gear_train", "run")}
    mtype, motor = _motor_section(sections["motor"])
    gear = _gear_section(sections["gear_train"])
    kw, engine = _run_section(sections["run"])
    return CoupledSystem(motor_type=mtype, motor=motor, gear=gear, links=_links_section(d), **kw), engine


def load_system(path) -> tuple:
    """:func:`system_from_mapping` of a TOML file (malformed files name the file)."""
    from ..files import load_toml  # noqa: PLC0415

    return system_from_mapping(load_toml(path))


# ============================================================================ FMU files
def fmu_paths(fmu_dir, motor_type: str) -> dict:
    """``{"motor": <dir>/<motor_type>.fmu, "gear": <dir>/GearTrainTorque.fmu}``."""
    d = Path(fmu_dir)
    return {"motor": d / f"{motor_type}.fmu", "gear": d / f"{GEAR_FMU}.fmu"}


def read_fmus(fmu_dir, motor_type: str) -> dict:
    """``{"motor": (path, bytes), "gear": (path, bytes)}``: the two FMU files, read and checked.

    A run hands these bytes to its child process (it never reads ``fmu_dir`` again), so an
    FMU deleted or rebuilt while a run goes on cannot break it.  A missing, unreadable or
    non-FMU file raises :class:`~torsionchain.params.ParameterError` naming its path
    (field ``fmu_dir``).
    """
    out = {}
    for key, path in fmu_paths(fmu_dir, motor_type).items():
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            raise ParameterError("fmu_dir", str(path), "FMU not found (build it: torsionchain build, "
                                                       "or torsionchain.cosim.ensure_fmus)") from None
        except OSError as e:
            raise ParameterError("fmu_dir", str(path), f"FMU not readable: {e.strerror or e}") from None
        try:
            with zipfile.ZipFile(io.BytesIO(data)) as z:
                ok = "modelDescription.xml" in z.namelist()
        except zipfile.BadZipFile:
            ok = False
        if not ok:
            raise ParameterError("fmu_dir", str(path), "not an FMU (no zip with modelDescription.xml); "
                                                       "rebuild it: torsionchain build")
        out[key] = (path, data)
    return out


def _carries(fmu: Path, entry: str) -> bool:
    try:
        with zipfile.ZipFile(fmu) as z:
            return entry in z.namelist()
    except (OSError, zipfile.BadZipFile):
        return False


def native_dir(fmu_dir) -> Path:
    """Where ``torsionchain build`` puts the native (C) FMUs: ``<fmu_dir>/native``."""
    return Path(fmu_dir) / "native"


def _native_current(fmu: Path) -> bool:
    """The native FMU is what a build would write now: its ``sources/`` are exactly the sources the
    builder generates for it (the C files, the generated variable table ``tc_model_def.c`` and the
    FMI headers: :func:`torsionchain.native.description.native_description`, some 0.05-0.4 s against
    a rebuild's seconds) and it carries this machine's binary.  (Comparing them with the installed
    C files alone always failed: the table and the headers are not among them.)"""
    from ..native.build import binary_member  # noqa: PLC0415
    from ..native.description import native_description  # noqa: PLC0415
    from ..hosts.cross import LINUX64  # noqa: PLC0415

    if not fmu.is_file():
        return False
    try:
        with zipfile.ZipFile(fmu) as z:
            names = set(z.namelist())
            shipped = {n[len("sources/"):]: z.read(n) for n in names if n.startswith("sources/")}
    except (OSError, zipfile.BadZipFile):
        return False
    try:
        _, sources = native_description(fmu.stem)
    except Exception:      # noqa: BLE001 -- no fmpy headers, not a model of ours: build it again
        return False
    return binary_member(LINUX64, fmu.stem) in names and shipped == sources


def ensure_native_fmus(fmu_dir="build", motor_types=MOTOR_TYPES) -> dict:
    """Build the native gear-train and motor FMUs into ``<fmu_dir>/native`` unless they are there and
    built from the installed C sources.  Returns ``{name: path}``; no C compiler: ParameterError."""
    from ..native import build_native, find_compiler  # noqa: PLC0415

    d = native_dir(fmu_dir)
    names = (GEAR_FMU, *motor_types)
    stale = [m for m in names if not _native_current(d / f"{m}.fmu")]
    if stale:
        if find_compiler() is None:
            raise ParameterError("--native", str(d), "no C compiler found to build the native FMUs (set CC or "
                                                      "install gcc)")
        build_native(d, models=stale)
    return {m: d / f"{m}.fmu" for m in names}


def ensure_fmus(fmu_dir="build", motor_types=MOTOR_TYPES) -> dict:
    """Build the gear-train and motor FMUs into ``fmu_dir`` unless they are there and current.

    "Current" means the FMU carries the entry module ``resources/<model>_<hash>.py`` of the
    sources installed now (the builders' content hash).  Returns ``{name: path}``.
    """
    from ..fmu.build import build_all, runtime_hash, runtime_sources  # noqa: PLC0415
    from ..fmu.build import build_motor_fmus, entry_module_name, motor_runtime_hash  # noqa: PLC0415

    d = Path(fmu_dir)
    gear = d / f"{GEAR_FMU}.fmu"
    if not _carries(gear, entry_module_name(GEAR_FMU, runtime_hash(runtime_sources()))):
        build_all(d)
    digest = motor_runtime_hash()
    stale = [m for m in motor_types if not _carries(d / f"{m}.fmu", entry_module_name(m, digest))]
    if stale:
        build_motor_fmus(d, models=tuple(stale))
    return {GEAR_FMU: gear, **{m: d / f"{m}.fmu" for m in motor_types}}
