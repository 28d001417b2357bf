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

:func:`write_description` and its parts (:func:`unit_definitions`, :func:`model_variables`,
:func:`model_structure`) take the units, dependencies and experiment as arguments; the motor
FMUs' :mod:`torsionchain.fmu.motor_description` uses them too.
"""
from __future__ import annotations

import datetime
import uuid
from xml.etree.ElementTree import Element, SubElement

from .. import __version__
from .model import RUNTIME_ID, UNITS, dependencies

__all__ = ["model_description", "write_description", "unit_definitions", "model_variables",
           "model_structure", "guid_of", "CO_SIMULATION", "DEFAULT_EXPERIMENT"]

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
    return _guid(_NAMESPACE, model_name, RUNTIME_ID)


def _guid(namespace: uuid.UUID, model_name: str, runtime_id: str) -> str:
    return "{" + str(uuid.uuid5(namespace, f"{model_name}/{runtime_id}")) + "}"


def _num(v: float) -> str:
    return repr(float(v))


def _int(v: float) -> str:
    return str(int(v))


def model_description(slave) -> Element:
    """The gear-train FMUs' description (see :func:`write_description`)."""
    return write_description(slave, guid=guid_of(slave.modelName), runtime_id=RUNTIME_ID,
                             units=UNITS, dependencies=dependencies, experiment=DEFAULT_EXPERIMENT)


def write_description(slave, *, guid: str, runtime_id: str, units: dict, dependencies,
                      experiment: dict) -> Element:
    """The complete ``fmiModelDescription`` element of a torsionchain slave.

    Parameters
    ----------
    slave : Fmi2Slave
        Its ``model`` lists the variables (``variables()``, ``OUTPUTS``).
    guid : str
        The FMU's GUID.
    runtime_id : str
        The bundled runtime's content hash, named in ``generationTool``.
    units : dict
        Unit name -> (SI base-unit exponents, ((display unit, factor), ...)).
    dependencies : callable
        ``f(model class) -> (step, initial)``, each output name -> the names it depends on.
    experiment : dict
        The DefaultExperiment attributes.
    """
    cls = type(slave)
    model = slave.model
    meta = {v.name: v for v in model.variables()}
    root = _description_root(slave, guid, runtime_id)
    unit_definitions(root, meta.values(), units)
    cats = SubElement(root, "LogCategories")
    for cname, text in cls.log_categories.items():
        SubElement(cats, "Category", name=cname, description=text)
    SubElement(root, "DefaultExperiment", experiment)
    index = model_variables(root, slave.vars, meta)
    step, initial = dependencies(type(model))
    model_structure(root, model.OUTPUTS, index, step, initial)
    return root


def _description_root(slave, guid: str, runtime_id: str) -> Element:
    """``fmiModelDescription`` with its attributes and the CoSimulation element."""
    cls = type(slave)
    name = slave.modelName
    try:
        from pythonfmu import __version__ as pfmu  # noqa: PLC0415
    except Exception:  # noqa: BLE001
        pfmu = "?"
    root = Element("fmiModelDescription", dict(
        fmiVersion="2.0",
        modelName=name,
        guid=guid,
        description=cls.description,
        author=cls.author,
        version=cls.version,
        license=cls.license,
        generationTool=f"torsionchain {__version__} (runtime {runtime_id}) with PythonFMU {pfmu}",
        generationDateAndTime=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        variableNamingConvention="structured",
        numberOfEventIndicators="0",
    ))
    SubElement(root, "CoSimulation", dict(modelIdentifier=name, **CO_SIMULATION))
    return root


def unit_definitions(root: Element, variables, units: dict) -> Element:
    """UnitDefinitions: those of ``units`` (in its order) that a Real of ``variables`` uses."""
    used = {v.unit for v in variables if getattr(v, "type", "Real") == "Real" and v.unit}
    el = SubElement(root, "UnitDefinitions")
    for uname, (base, displays) in units.items():
        if uname not in used:
            continue
        u = SubElement(el, "Unit", name=uname)
        SubElement(u, "BaseUnit", {k: str(e) for k, e in base.items()})
        for dname, factor in displays:
            SubElement(u, "DisplayUnit", name=dname, factor=_num(factor))
    return el


def model_variables(root: Element, slave_vars: dict, meta: dict) -> dict:
    """ModelVariables in value-reference order; return name -> (1-based) index.

    ``slave_vars`` is the slave's ``{value reference: ScalarVariable}``, ``meta`` name -> variable
    (a Real, or an Integer where its ``type`` says so; no quantity or unit where they are empty).
    """
    mv = SubElement(root, "ModelVariables")
    index = {}
    for pos, (vr, var) in enumerate(slave_vars.items(), start=1):
        v = meta[var.name]
        index[v.name] = pos
        integer = getattr(v, "type", "Real") == "Integer"
        attrs = dict(name=v.name, valueReference=str(vr), description=v.description,
                     causality=v.causality,
                     variability="fixed" if v.causality == "parameter" else
                     ("discrete" if integer else "continuous"))
        if v.causality == "parameter":
            attrs["initial"] = "exact"
        elif v.causality == "output":
            attrs["initial"] = "calculated"
        sv = SubElement(mv, "ScalarVariable", attrs)
        fmt = _int if integer else _num
        el = {}
        if not integer:
            if v.quantity:
                el["quantity"] = v.quantity
            if v.unit:
                el["unit"] = v.unit
            if v.display_unit:
                el["displayUnit"] = v.display_unit
        if v.min is not None:
            el["min"] = fmt(v.min)
        if v.max is not None:
            el["max"] = fmt(v.max)
        if v.causality in ("parameter", "input"):
            el["start"] = fmt(v.start)
        SubElement(sv, "Integer" if integer else "Real", el)
    return index


def model_structure(root: Element, outputs, index: dict, step: dict, initial: dict) -> Element:
    """ModelStructure: the ``outputs`` (in index order) as Outputs with their ``step``
    dependencies and as InitialUnknowns with their ``initial`` ones (name -> names)."""
    ms = SubElement(root, "ModelStructure")
    for tag, deps in (("Outputs", step), ("InitialUnknowns", initial)):
        el = SubElement(ms, tag)
        for v in sorted(outputs, key=lambda v: index[v.name]):
            SubElement(el, "Unknown", index=str(index[v.name]),
                       dependencies=" ".join(str(i) for i in sorted(index[d] for d in deps[v.name])))
    return ms
