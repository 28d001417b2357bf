"""The FMI 2.0 modelDescription.xml of the FMUs (bundled; the builder calls it via ``to_xml``).

pythonfmu 0.7.0 writes no units, no min/max and no InitialUnknowns; this module
writes the whole description instead:

* UnitDefinitions for every unit used (rad, rad/s, rad/s2, N.m, N, kg.m2, N.m/rad,
  N/m, N.m.s/rad, N.s/m, m) with display units deg, rev/min, deg/s, deg/s2, mm;
* a description, quantity and unit on every variable; ``min`` where physics sets a
  bound: damping ``min="0"``, inertias, stiffnesses and radii ``min`` = the smallest
  positive normal double (FMI's ``min`` is inclusive, the physical bound ``> 0`` is
  exclusive; 0 itself is rejected at initialization);
* ModelStructure with Outputs (their direct dependencies on inputs, empty for the
  torque FMU) and InitialUnknowns (dependencies on inputs and parameters), both
  from :func:`torsionchain.fmu.model.dependencies`;
* DefaultExperiment: the paper's run-up and braking, 0..8 s, step 1 ms
  (aligned with the switching times 3 s and 6 s).
"""
from __future__ import annotations

import datetime
import uuid
from xml.etree.ElementTree import Element, SubElement

from .. import __version__
from .model import RUNTIME_ID, UNITS, dependencies

__all__ = ["model_description", "guid_of", "CO_SIMULATION", "DEFAULT_EXPERIMENT"]

#: capability flags (the builder is called with the same values)
CO_SIMULATION = {
    "needsExecutionTool": "false",
    "canHandleVariableCommunicationStepSize": "true",
    "canInterpolateInputs": "false",
    "maxOutputDerivativeOrder": "0",
    "canRunAsynchronuously": "false",
    "canBeInstantiatedOnlyOncePerProcess": "false",
    "canNotUseMemoryManagementFunctions": "true",
    "canGetAndSetFMUstate": "true",
    "canSerializeFMUstate": "true",
    "providesDirectionalDerivative": "false",
}

DEFAULT_EXPERIMENT = {"startTime": "0.0", "stopTime": "8.0", "stepSize": "0.001"}

_NAMESPACE = uuid.UUID("6c1f0a52-58a4-4b8e-9d0e-2f3c6a1b7d90")


def guid_of(model_name: str) -> str:
    """Deterministic GUID: changes exactly when the bundled runtime code changes."""
    return "{" + str(uuid.uuid5(_NAMESPACE, f"{model_name}/{RUNTIME_ID}")) + "}"


def _num(v: float) -> str:
    return repr(float(v))


def model_description(slave) -> Element:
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
        guid=guid_of(name),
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

    used = {v.unit for v in meta.values()}
    units = SubElement(root, "UnitDefinitions")
    for uname, (base, displays) in UNITS.items():
        if uname not in used:
            continue
        u = SubElement(units, "Unit", name=uname)
        SubElement(u, "BaseUnit", {k: str(e) for k, e in base.items()})
        for dname, factor in displays:
            SubElement(u, "DisplayUnit", name=dname, factor=_num(factor))

    cats = SubElement(root, "LogCategories")
    for cname, text in cls.log_categories.items():
        SubElement(cats, "Category", name=cname, description=text)

    SubElement(root, "DefaultExperiment", DEFAULT_EXPERIMENT)

    mv = SubElement(root, "ModelVariables")
    index = {}
    for pos, (vr, var) in enumerate(slave.vars.items(), start=1):
        v = meta[var.name]
        index[v.name] = pos
        attrs = dict(name=v.name, valueReference=str(vr), description=v.description,
                     causality=v.causality,
                     variability="fixed" if v.causality == "parameter" else "continuous")
        if v.causality == "parameter":
            attrs["initial"] = "exact"
        elif v.causality == "output":
            attrs["initial"] = "calculated"
        sv = SubElement(mv, "ScalarVariable", attrs)
        real = dict(quantity=v.quantity, unit=v.unit)
        if v.display_unit:
            real["displayUnit"] = v.display_unit
        if v.min is not None:
            real["min"] = _num(v.min)
        if v.max is not None:
            real["max"] = _num(v.max)
        if v.causality in ("parameter", "input"):
            real["start"] = _num(v.start)
        SubElement(sv, "Real", real)

    step, initial = dependencies(type(model))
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
