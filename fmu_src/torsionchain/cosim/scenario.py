"""Scenario files and FMU files for every coupled system: the motor scenarios and the servo axis.

:func:`system_from_mapping` reads a scenario: one with a ``[servo]`` table is the servo axis
(:class:`~torsionchain.cosim.servo.ServoSystem`, ``ServoDrive`` + ``GearTrainTorque``), any other a
motor scenario (:class:`~torsionchain.cosim.system.CoupledSystem`).  :func:`ensure_fmus` builds
what a system needs, ``ServoDrive.fmu`` as every drive FMU (:func:`torsionchain.fmu.build.build_motor_fmus`).
"""
from __future__ import annotations

from pathlib import Path

from ..params import ParameterError
from .servo import SERVO_FMU, servo_system_from_mapping
from .system import MOTOR_TYPES, _carries
from .system import ensure_fmus as _ensure_motor_fmus
from .system import ensure_native_fmus as _ensure_native_motor_fmus
from .system import system_from_mapping as _motor_system_from_mapping

__all__ = ["system_from_mapping", "load_system", "ensure_fmus", "ensure_native_fmus", "servo_fmu_current"]


def system_from_mapping(d: dict) -> tuple:
    """``(system, engine or None)`` of a parsed scenario: a ``[servo]`` table makes it the servo axis
    (:func:`~torsionchain.cosim.servo.servo_system_from_mapping`), else a motor scenario
    (:func:`torsionchain.cosim.system.system_from_mapping`)."""
    if isinstance(d, dict) and "servo" in d:
        return servo_system_from_mapping(d)
    return _motor_system_from_mapping(d)


def load_system(path) -> tuple:
    """:func:`system_from_mapping` of a TOML file (malformed files name the file)."""
    from ..files import load_toml  # noqa: PLC0415

    return system_from_mapping(load_toml(path))


def servo_fmu_current(fmu: Path) -> bool:
    """``ServoDrive.fmu`` carries the entry module of the runtime installed now (the one runtime every
    pythonfmu FMU carries, :func:`torsionchain.fmu.build.runtime_sources`)."""
    from ..fmu.build import entry_module_name, runtime_hash, runtime_sources  # noqa: PLC0415

    return _carries(fmu, entry_module_name(SERVO_FMU, runtime_hash(runtime_sources())))


def ensure_fmus(fmu_dir="build", motor_types=MOTOR_TYPES) -> dict:
    """:func:`torsionchain.cosim.system.ensure_fmus` for the drives of ``motor_types`` (the motors and
    ``ServoDrive``: each built by the one builder unless it is there and current).  Returns
    ``{name: path}``."""
    return _ensure_motor_fmus(fmu_dir, motor_types)


def ensure_native_fmus(fmu_dir="build", motor_types=MOTOR_TYPES) -> dict:
    """:func:`torsionchain.cosim.system.ensure_native_fmus`; ``ServoDrive`` has no native twin yet."""
    if SERVO_FMU in motor_types:
        raise ParameterError("--native", SERVO_FMU, "the ServoDrive FMU has no native (C) build yet; run "
                                                    "without --native")
    return _ensure_native_motor_fmus(fmu_dir, motor_types)
