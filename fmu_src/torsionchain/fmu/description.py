"""The FMI 2.0 modelDescription.xml of every pythonfmu FMU (bundled; the slave's ``to_xml`` calls it).

pythonfmu 0.7.0 writes no units, no min/max and no InitialUnknowns; this module
writes the whole description instead, for every model of :data:`MODELS` and every train
(a chain model's :class:`ModelInfo` comes from its spec: :func:`chain_info`):

* UnitDefinitions for the units the model uses (:data:`torsionchain.fmu.variables.UNITS`:
  rad, rad/s, N.m, kg.m2, ..., Ohm, H, A, V, ...) with display units (deg, rev/min, mm, mH, ...);
* a description, quantity and unit on every Real; ``min``/``max`` where physics sets a bound:
  damping ``min="0"``, strictly positive parameters ``min`` = the smallest positive normal
  double (FMI's ``min`` is inclusive, the physical bound ``> 0`` is exclusive; 0 itself is
  rejected at initialization); the DC servo's profile choice as an Integer with ``min``/``max``;
* ModelStructure with Outputs (their direct dependencies on inputs) and InitialUnknowns
  (dependencies on inputs and parameters), from the model's dependency probe
  (:func:`torsionchain.fmu.model.dependencies`, :func:`torsionchain.fmu.motor_model.motor_dependencies`,
  :func:`torsionchain.fmu.servo_model.servo_dependencies`);
* DefaultExperiment: for the gear train the paper's run-up and braking, 0..8 s, step 1 ms
  (aligned with the switching times 3 s and 6 s); for the servo drive 0..1 s at its sample time.

:func:`model_description_xml` gives the text pythonfmu writes into the FMU (without pythonfmu
or a build); the native FMUs copy that interface.  To add a model: a :class:`ModelInfo` in
:data:`MODELS` and the name in :data:`torsionchain.fmu.build.FMU_MODELS` (the slave base follows).
"""
from __future__ import annotations

import datetime
import uuid
from dataclasses import dataclass
from typing import Callable
from xml.etree.ElementTree import Element, SubElement

from .. import __version__
from .lifecycle import RUNTIME_ID
from .model import FixedEndModel, TorqueModel, dependencies, make_models
from .spec import TrainSpec
from .motor_model import DCServoModel, InductionModel, motor_dependencies
from .servo_model import ServoDriveModel, servo_dependencies
from .variables import UNITS

__all__ = ["MODELS", "ModelInfo", "model_description", "model_description_xml", "write_description",
           "unit_definitions", "model_variables", "model_structure", "guid_of", "log_categories",
           "chain_info", "spec_info", "CO_SIMULATION", "DEFAULT_EXPERIMENT", "AUTHOR", "LICENSE"]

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
    guid_key : str
        Hashed into the GUID besides the model name and the runtime (a train's spec digest); ``""``: none.
    """

    model: type
    description: str
    log_info: str
    dependencies: Callable
    namespace: uuid.UUID
    experiment: dict
    guid_key: str = ""

    @property
    def name(self) -> str:
        """The FMU's model name."""
        return self.model.kind


_MOTOR_NS = uuid.UUID("0b7f3c1e-6a2d-4f51-9e8b-5d4c3a2b1f07")
_GEAR_INFO = "Informational messages: reduced chain at initialization, runtime package in use."
_MOTOR_INFO = "Informational messages: motor parameters at initialization, runtime package in use."


def chain_info(model_cls) -> ModelInfo:
    """The :class:`ModelInfo` of a chain model (:func:`torsionchain.fmu.model.make_models`), all from
    its spec: the description (the naming's, or said from the train), the GUID's namespace and key."""
    spec, naming = model_cls.SPEC, model_cls.SPEC.naming_table
    if naming.descriptions:
        text = naming.descriptions[model_cls.VARIANT]
    else:
        what = ("free chain (eq 11), torque-driven (M0, Mc)" if model_cls.VARIANT == "Torque" else
                "chain with fixed left end (eq 13): prescribed rotor motion (phi0, w0, eps0) and drag Mc in, "
                "deformations and drive torque M0 out")
        text = (f"Gear train {spec.name} ({spec.n_bodies} bodies {', '.join(spec.bodies)}; links "
                f"{'-'.join(spec.kinds)}): {what}; exact zero-order-hold steps")
        text = f"{spec.description}. {text}" if spec.description else text
    return ModelInfo(model_cls, text, _GEAR_INFO, dependencies, uuid.UUID(naming.guid_namespace),
                     DEFAULT_EXPERIMENT, spec.digest() if naming.guid_digest else "")


def spec_info(spec, variant: str) -> ModelInfo:
    """:func:`chain_info` of ``spec``'s ``variant`` model (``spec``: a TrainSpec or its dict)."""
    spec = spec if isinstance(spec, TrainSpec) else TrainSpec.from_dict(spec)
    return chain_info(make_models(spec)[variant])


#: every registered pythonfmu FMU, by model name (the chain models from their spec)
MODELS = {
    "GearTrainTorque": chain_info(TorqueModel),
    "GearTrainFixedEnd": chain_info(FixedEndModel),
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
    "ServoDrive": ModelInfo(
        ServoDriveModel,
        "Servo drive: sampled cascade position (P, Kv) and speed (PI, Kp, Tn) controller with velocity and torque "
        "feedforward, one sample of computation delay, zero-order hold and a current lag T_i; inputs the position "
        "command and the measured motor angle and speed and load angle, output the rotor torque M0; sampled at Ts "
        "inside whatever the communication step",
        "Informational messages: controller parameters at initialization, runtime package in use.",
        servo_dependencies, uuid.UUID("5e7a1c2b-3d4f-4a6b-8c9d-0e1f2a3b4c5d"),
        {"startTime": "0.0", "stopTime": "1.0", "stepSize": "0.000125"}),
}


def _info(model) -> ModelInfo:
    """``model``: a :class:`ModelInfo`, a chain model class or a name of :data:`MODELS`."""
    if isinstance(model, ModelInfo):
        return model
    if isinstance(model, type):
        return chain_info(model)
    try:
        return MODELS[model]
    except KeyError:
        raise ValueError(f"unknown FMU model {model!r}; known: {tuple(MODELS)}") from None


def log_categories(model) -> dict:
    """The LogCategories of an FMU (``model`` as :func:`model_description`): name -> description."""
    return dict(_LOG_CATEGORIES, logInfo=_info(model).log_info)


def guid_of(model, runtime_id: str = RUNTIME_ID) -> str:
    """Deterministic GUID: changes exactly when the bundled runtime code changes (and a train's spec)."""
    info = _info(model)
    key = f"{info.name}/{info.guid_key}/{runtime_id}" if info.guid_key else f"{info.name}/{runtime_id}"
    return "{" + str(uuid.uuid5(info.namespace, key)) + "}"


def _num(v: float) -> str:
    return repr(float(v))


def _int(v: float) -> str:
    return str(int(v))


def model_description(model, runtime_id: str = RUNTIME_ID) -> Element:
    """The complete ``fmiModelDescription`` element of the FMU ``model``: a name of :data:`MODELS`, a
    chain model class (a train's, :func:`torsionchain.fmu.model.make_models`) or a :class:`ModelInfo`."""
    return write_description(model, guid=guid_of(model, runtime_id), runtime_id=runtime_id)


def model_description_xml(model, runtime_id: str = RUNTIME_ID) -> str:
    """The modelDescription.xml text of the pythonfmu FMU ``model`` (as :func:`model_description`), as
    the builder writes it (pythonfmu 0.7.0: ``minidom`` ``toprettyxml``); ``generationDateAndTime`` is
    now and ``guid`` and ``generationTool`` name ``runtime_id`` (default: this runtime's, ``"dev"``
    outside an FMU)."""
    from xml.dom.minidom import parseString  # noqa: PLC0415
    from xml.etree.ElementTree import tostring  # noqa: PLC0415

    root = model_description(model, runtime_id)
    return parseString(tostring(root, "UTF-8")).toprettyxml(encoding="UTF-8").decode("utf-8")


def write_description(model, *, guid: str, runtime_id: str) -> Element:
    """The ``fmiModelDescription`` element of ``model``; value references are the positions
    in ``model.variables()`` (the order the slave registers them with pythonfmu)."""
    info = _info(model)
    cls = info.model
    variables = cls.variables()
    root = _description_root(info.name, info.description, guid, runtime_id)
    unit_definitions(root, variables, UNITS)
    cats = SubElement(root, "LogCategories")
    for cname, text in log_categories(info).items():
        SubElement(cats, "Category", name=cname, description=text)
    SubElement(root, "DefaultExperiment", info.experiment)
    index = model_variables(root, variables)
    step, initial = info.dependencies(cls)
    model_structure(root, cls.output_variables(), index, step, initial)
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
