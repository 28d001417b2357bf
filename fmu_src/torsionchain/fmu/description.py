"""The FMI 2.0 modelDescription.xml of the four pythonfmu FMUs (bundled; the slave's ``to_xml`` calls it).

pythonfmu 0.7.0 writes no units, no min/max and no InitialUnknowns; this module
writes the whole description instead, for every model of :data:`MODELS`:

* UnitDefinitions for the units the model uses (:data:`torsionchain.fmu.variables.UNITS`:
  rad, rad/s, N.m, kg.m2, ..., Ohm, H, A, V, ...) with display units (deg, rev/min, mm, mH, ...);
* a description, quantity and unit on every Real; ``min``/``max`` where physics sets a bound:
  damping ``min="0"``, strictly positive parameters ``min`` = the smallest positive normal
  double (FMI's ``min`` is inclusive, the physical bound ``> 0`` is exclusive; 0 itself is
  rejected at initialization); the DC servo's profile choice as an Integer with ``min``/``max``;
* ModelStructure with Outputs (their direct dependencies on inputs) and InitialUnknowns
  (dependencies on inputs and parameters), from the model's dependency probe
  (:func:`torsionchain.fmu.model.dependencies`, :func:`torsionchain.fmu.motor_model.motor_dependencies`);
* DefaultExperiment: for the gear train the paper's run-up and braking, 0..8 s, step 1 ms
  (aligned with the switching times 3 s and 6 s).

:func:`model_description_xml` gives the text pythonfmu writes into the FMU (without pythonfmu
or a build); the native FMUs copy that interface.  To add a model: a :class:`ModelInfo` in
:data:`MODELS`, a slave base in :mod:`.slave`, the name in :data:`torsionchain.fmu.build.FMU_MODELS`.
"""
from __future__ import annotations

import datetime
import uuid
from dataclasses import dataclass
from typing import Callable
from xml.etree.ElementTree import Element, SubElement

from .. import __version__
from .lifecycle import RUNTIME_ID
from .model import FixedEndModel, TorqueModel, dependencies
from .motor_model import DCServoModel, InductionModel, motor_dependencies
from .variables import UNITS

__all__ = ["MODELS", "ModelInfo", "model_description", "model_description_xml", "write_description",
           "unit_definitions", "model_variables", "model_structure", "guid_of", "log_categories",
           "CO_SIMULATION", "DEFAULT_EXPERIMENT", "AUTHOR", "LICENSE"]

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
AUTHOR = "torsionchain"
LICENSE = "MIT"

_LOG_CATEGORIES = {
    "logStatusWarning": "Log messages with fmi2Warning status.",
    "logStatusDiscard": "Log messages with fmi2Discard status.",
    "logStatusError": "Log messages with fmi2Error status.",
    "logStatusFatal": "Log messages with fmi2Fatal status.",
    "logInfo": "",
    "logAll": "Log all messages.",
}


@dataclass(frozen=True)
class ModelInfo:
    """What the description of one FMU needs beyond its model's variables.

    Attributes
    ----------
    model : type
        The runtime model (a :class:`~torsionchain.fmu.lifecycle.ModelBase`): variables, outputs.
    description : str
        The FMU's ``description`` attribute.
    log_info : str
        What the ``logInfo`` category holds.
    dependencies : callable
        ``f(model class) -> (step, initial)``, each output name -> the names it depends on.
    namespace : uuid.UUID
        Namespace of the deterministic GUID (one per model family).
    experiment : dict
        The DefaultExperiment attributes.
    """

    model: type
    description: str
    log_info: str
    dependencies: Callable
    namespace: uuid.UUID
    experiment: dict


_GEAR_NS = uuid.UUID("6c1f0a52-58a4-4b8e-9d0e-2f3c6a1b7d90")
_MOTOR_NS = uuid.UUID("0b7f3c1e-6a2d-4f51-9e8b-5d4c3a2b1f07")
_GEAR_INFO = "Informational messages: reduced chain at initialization, runtime package in use."
_MOTOR_INFO = "Informational messages: motor parameters at initialization, runtime package in use."

#: every pythonfmu FMU, by model name
MODELS = {
    "GearTrainTorque": ModelInfo(
        TorqueModel,
        "Geared drive with elastic links (Semenov & Semenova), free chain (eq 11): rotor, "
        "gear pair, actuating element; torque-driven (M0, Mc); exact zero-order-hold steps",
        _GEAR_INFO, dependencies, _GEAR_NS, DEFAULT_EXPERIMENT),
    "GearTrainFixedEnd": ModelInfo(
        FixedEndModel,
        "Geared drive with elastic links (Semenov & Semenova), chain with fixed left end "
        "(eq 13): prescribed rotor motion (phi0, w0, eps0) and drag Mc in, deformations "
        "and drive torque M0 out; exact zero-order-hold steps",
        _GEAR_INFO, dependencies, _GEAR_NS, DEFAULT_EXPERIMENT),
    "DCServoMotor": ModelInfo(
        DCServoModel,
        "DC servo motor (armature R, L, kt = ke) with a PI speed controller (optional voltage "
        "limit with anti-windup) following a reference speed profile; drives the rotor of the "
        "chain: input w0 (rotor speed), output M0 = kt i; exact steps for held inputs",
        _MOTOR_INFO, motor_dependencies, _MOTOR_NS, DEFAULT_EXPERIMENT),
    "InductionMotor": ModelInfo(
        InductionModel,
        "Induction motor, mechanical characteristic by the Kloss curve "
        "M_st = 2 M_k/(s/s_k + s_k/s) with an electromagnetic lag T_e M' + M = M_st; input w0 "
        "(rotor speed, motor axis), output M0; exact steps for a held speed",
        _MOTOR_INFO, motor_dependencies, _MOTOR_NS,
        {"startTime": "0.0", "stopTime": "4.0", "stepSize": "0.001"}),
}


def _info(model_name: str) -> ModelInfo:
    try:
        return MODELS[model_name]
    except KeyError:
        raise ValueError(f"unknown FMU model {model_name!r}; known: {tuple(MODELS)}") from None


def log_categories(model_name: str) -> dict:
    """The LogCategories of an FMU: name -> description."""
    return dict(_LOG_CATEGORIES, logInfo=_info(model_name).log_info)


def guid_of(model_name: str, runtime_id: str = RUNTIME_ID) -> str:
    """Deterministic GUID: changes exactly when the bundled runtime code changes."""
    return "{" + str(uuid.uuid5(_info(model_name).namespace, f"{model_name}/{runtime_id}")) + "}"


def _num(v: float) -> str:
    return repr(float(v))


def _int(v: float) -> str:
    return str(int(v))


def model_description(model_name: str, runtime_id: str = RUNTIME_ID) -> Element:
    """The complete ``fmiModelDescription`` element of the FMU ``model_name`` (a key of :data:`MODELS`)."""
    return write_description(model_name, guid=guid_of(model_name, runtime_id), runtime_id=runtime_id)


def model_description_xml(model_name: str, runtime_id: str = RUNTIME_ID) -> str:
    """The modelDescription.xml text of the pythonfmu FMU ``model_name``, as the builder writes it
    (pythonfmu 0.7.0: ``minidom`` ``toprettyxml``); ``generationDateAndTime`` is now and ``guid``
    and ``generationTool`` name ``runtime_id`` (default: this runtime's, ``"dev"`` outside an FMU)."""
    from xml.dom.minidom import parseString  # noqa: PLC0415
    from xml.etree.ElementTree import tostring  # noqa: PLC0415

    root = model_description(model_name, runtime_id)
    return parseString(tostring(root, "UTF-8")).toprettyxml(encoding="UTF-8").decode("utf-8")


def write_description(model_name: str, *, guid: str, runtime_id: str) -> Element:
    """The ``fmiModelDescription`` element of ``model_name``; value references are the positions
    in ``model.variables()`` (the order the slave registers them with pythonfmu)."""
    info = _info(model_name)
    model = info.model
    variables = model.variables()
    root = _description_root(model_name, info.description, guid, runtime_id)
    unit_definitions(root, variables, UNITS)
    cats = SubElement(root, "LogCategories")
    for cname, text in log_categories(model_name).items():
        SubElement(cats, "Category", name=cname, description=text)
    SubElement(root, "DefaultExperiment", info.experiment)
    index = model_variables(root, variables)
    step, initial = info.dependencies(model)
    model_structure(root, model.output_variables(), index, step, initial)
    return root


def _description_root(name: str, description: str, guid: str, runtime_id: str) -> Element:
    """``fmiModelDescription`` with its attributes and the CoSimulation element."""
    try:
        from pythonfmu import __version__ as pfmu  # noqa: PLC0415
    except Exception:  # noqa: BLE001
        pfmu = "?"
    root = Element("fmiModelDescription", dict(
        fmiVersion="2.0",
        modelName=name,
        guid=guid,
        description=description,
        author=AUTHOR,
        version=__version__,
        license=LICENSE,
        generationTool=f"torsionchain {__version__} (runtime {runtime_id}) with PythonFMU {pfmu}",
        generationDateAndTime=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        variableNamingConvention="structured",
        numberOfEventIndicators="0",
    ))
    SubElement(root, "CoSimulation", dict(modelIdentifier=name, **CO_SIMULATION))
    return root


def unit_definitions(root: Element, variables, units: dict) -> Element:
    """UnitDefinitions: those of ``units`` (in its order) that a Real of ``variables`` uses."""
    used = {v.unit for v in variables if v.type == "Real" and v.unit}
    el = SubElement(root, "UnitDefinitions")
    for uname, (base, displays) in units.items():
        if uname not in used:
            continue
        u = SubElement(el, "Unit", name=uname)
        SubElement(u, "BaseUnit", {k: str(e) for k, e in base.items()})
        for dname, factor in displays:
            SubElement(u, "DisplayUnit", name=dname, factor=_num(factor))
    return el


def model_variables(root: Element, variables) -> dict:
    """ModelVariables, value reference = position in ``variables``; return name -> (1-based) index.

    Each variable is a Real, or an Integer where its ``type`` says so; no quantity or unit where
    they are empty.
    """
    mv = SubElement(root, "ModelVariables")
    index = {}
    for vr, v in enumerate(variables):
        index[v.name] = vr + 1
        integer = v.type == "Integer"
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
