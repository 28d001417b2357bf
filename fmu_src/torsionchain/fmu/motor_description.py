"""The modelDescription.xml of the motor FMUs (bundled; the slave's ``to_xml`` calls it).

As :mod:`torsionchain.fmu.description` for the gear-train FMUs: UnitDefinitions for the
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

import datetime
import uuid
from xml.etree.ElementTree import Element, SubElement

from .. import __version__
from .description import CO_SIMULATION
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
    return "{" + str(uuid.uuid5(_NAMESPACE, f"{model_name}/{RUNTIME_ID}")) + "}"


def _num(v: float) -> str:
    return repr(float(v))


def motor_model_description(slave) -> Element:
    cls = type(slave)
    model = slave.model
    name = slave.modelName
    meta = {v.name: v for v in model.variables()}
    try:
        from pythonfmu import __version__ as pfmu  # noqa: PLC0415
    except Exception:  # noqa: BLE001
        pfmu = "?"
    root = Element("fmiModelDescription", dict(
        fmiVersion="2.0",
        modelName=name,
        guid=motor_guid(name),
        description=cls.description,
        author=cls.author,
        version=cls.version,
        license=cls.license,
        generationTool=f"torsionchain {__version__} (runtime {RUNTIME_ID}) with PythonFMU {pfmu}",
        generationDateAndTime=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        variableNamingConvention="structured",
        numberOfEventIndicators="0",
    ))
    SubElement(root, "CoSimulation", dict(modelIdentifier=name, **CO_SIMULATION))

    used = {v.unit for v in meta.values() if v.type == "Real" and v.unit}
    units = SubElement(root, "UnitDefinitions")
    for uname, (base, displays) in MOTOR_UNITS.items():
        if uname not in used:
            continue
        u = SubElement(units, "Unit", name=uname)
        SubElement(u, "BaseUnit", {k: str(e) for k, e in base.items()})
        for dname, factor in displays:
            SubElement(u, "DisplayUnit", name=dname, factor=_num(factor))

    cats = SubElement(root, "LogCategories")
    for cname, text in cls.log_categories.items():
        SubElement(cats, "Category", name=cname, description=text)

    SubElement(root, "DefaultExperiment", MOTOR_EXPERIMENTS[name])

    mv = SubElement(root, "ModelVariables")
    index = {}
    for pos, (vr, var) in enumerate(slave.vars.items(), start=1):
        v = meta[var.name]
        index[v.name] = pos
        attrs = dict(name=v.name, valueReference=str(vr), description=v.description,
                     causality=v.causality,
                     variability="fixed" if v.causality == "parameter" else
                     ("discrete" if v.type == "Integer" else "continuous"))
        if v.causality == "parameter":
            attrs["initial"] = "exact"
        elif v.causality == "output":
            attrs["initial"] = "calculated"
        sv = SubElement(mv, "ScalarVariable", attrs)
        if v.type == "Integer":
            el = {}
            if v.min is not None:
                el["min"] = str(int(v.min))
            if v.max is not None:
                el["max"] = str(int(v.max))
            if v.causality in ("parameter", "input"):
                el["start"] = str(int(v.start))
            SubElement(sv, "Integer", el)
            continue
        real = {}
        if v.quantity:
            real["quantity"] = v.quantity
        if v.unit:
            real["unit"] = v.unit
        if v.display_unit:
            real["displayUnit"] = v.display_unit
        if v.min is not None:
            real["min"] = _num(v.min)
        if v.max is not None:
            real["max"] = _num(v.max)
        if v.causality in ("parameter", "input"):
            real["start"] = _num(v.start)
        SubElement(sv, "Real", real)

    step, initial = motor_dependencies(type(model))
    ms = SubElement(root, "ModelStructure")
    outs = SubElement(ms, "Outputs")
    inits = SubElement(ms, "InitialUnknowns")
    for v in sorted(model.OUTPUTS, key=lambda v: index[v.name]):
        SubElement(outs, "Unknown", index=str(index[v.name]),
                   dependencies=" ".join(str(i) for i in sorted(index[d] for d in step[v.name])))
    for v in sorted(model.OUTPUTS, key=lambda v: index[v.name]):
        SubElement(inits, "Unknown", index=str(index[v.name]),
                   dependencies=" ".join(str(i) for i in sorted(index[d] for d in initial[v.name])))
    return root
