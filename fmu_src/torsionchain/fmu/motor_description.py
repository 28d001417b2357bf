"""The modelDescription.xml of the motor FMUs (bundled; the slave's ``to_xml`` calls it).

As :mod:`torsionchain.fmu.description` for the gear-train FMUs, written by its
:func:`~torsionchain.fmu.description.write_description`: UnitDefinitions for the
units used (Ohm, H, A, V, N.m/A, V.s/rad, V/rad, s, rad/s, ...) with display units, a
description, quantity and unit on every Real, ``min``/``max`` where physics sets a bound
(strictly positive parameters get ``min`` = the smallest positive normal double, since
FMI's ``min`` is inclusive; 0 itself is rejected at initialization), the profile choice
as an Integer with ``min``/``max``, ModelStructure (Outputs with their direct
dependencies on inputs, InitialUnknowns with their dependencies on inputs and
parameters) from :func:`torsionchain.fmu.motor_model.motor_dependencies`, and a
DefaultExperiment.  The capability flags are the gear-train FMUs' (the builder is called
with the same values).
"""
from __future__ import annotations

import uuid
from xml.etree.ElementTree import Element

from .description import _guid, write_description
from .motor_model import MOTOR_UNITS, RUNTIME_ID, motor_dependencies

__all__ = ["motor_model_description", "motor_guid", "MOTOR_EXPERIMENTS"]

#: DefaultExperiment per motor FMU
MOTOR_EXPERIMENTS = {
    "DCServoMotor": {"startTime": "0.0", "stopTime": "8.0", "stepSize": "0.001"},
    "InductionMotor": {"startTime": "0.0", "stopTime": "4.0", "stepSize": "0.001"},
}

_NAMESPACE = uuid.UUID("0b7f3c1e-6a2d-4f51-9e8b-5d4c3a2b1f07")


def motor_guid(model_name: str) -> str:
    """Deterministic GUID: changes exactly when the bundled runtime code changes."""
    return _guid(_NAMESPACE, model_name, RUNTIME_ID)


def motor_model_description(slave) -> Element:
    """The motor FMUs' description (see :func:`torsionchain.fmu.description.write_description`)."""
    name = slave.modelName
    return write_description(slave, guid=motor_guid(name), runtime_id=RUNTIME_ID, units=MOTOR_UNITS,
                             dependencies=motor_dependencies, experiment=MOTOR_EXPERIMENTS[name])
