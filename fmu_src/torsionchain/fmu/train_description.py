"""The modelDescription.xml of a train FMU (bundled; the train slave's ``to_xml`` calls it).

The four-mass FMUs' writer (:mod:`.description`) applied to a train model of :mod:`.train`: units
(:data:`torsionchain.fmu.variables.UNITS`), min/max, the same capability flags, log categories and
DefaultExperiment, ModelStructure with Outputs and InitialUnknowns from the dependency probe
(:func:`torsionchain.fmu.lifecycle.probe_dependencies`), a GUID from runtime and train.
"""
from __future__ import annotations

import uuid

import numpy as np

from . import description as D
from .lifecycle import RUNTIME_ID, probe_dependencies
from .model import link_base_values, link_dependencies

__all__ = ["train_dependencies", "train_description", "train_description_xml", "train_guid",
           "train_log_categories", "fmu_description"]


def train_dependencies(model_cls, seed: int = 20200117):
    """``(step, initial)`` dependencies of a train model's outputs, by perturbation at a random valid
    point (as :func:`torsionchain.fmu.model.dependencies`; the dampings made nonzero there)."""
    rng = np.random.default_rng(seed)
    state = rng.uniform(-1.0, 1.0, model_cls.N_STATE)
    base = {}
    starts = {v.name for v in model_cls.STARTS}
    for v in model_cls.INPUTS + model_cls.parameters():
        if v.causality == "input" or v.name in starts:
            base[v.name] = float(rng.uniform(0.1, 1.0)) * (1 if rng.random() < 0.5 else -1)
        else:
            base[v.name] = (v.start if v.start else 1.0) * float(rng.uniform(0.5, 2.0))
    spec = model_cls.SPEC
    for s, l in enumerate(spec.links):
        base[f"b_{l}"] = spec.c[s] * 1e-5 * float(rng.uniform(0.5, 2.0))
    link_base_values(model_cls, base, rng)
    return link_dependencies(model_cls, *probe_dependencies(model_cls, base, state))


_TRAIN_NS = uuid.UUID("3d0b7a2e-9c41-4f6a-8e1d-5a7c2b9f0e13")


def train_guid(model_cls, runtime_id: str = RUNTIME_ID) -> str:
    """Deterministic GUID: changes with the runtime code and with the train (spec digest)."""
    return "{" + str(uuid.uuid5(_TRAIN_NS, f"{model_cls.kind}/{model_cls.SPEC.digest()}/{runtime_id}")) + "}"


def fmu_description(model_cls) -> str:
    spec = model_cls.SPEC
    kinds = "-".join(spec.kinds)
    what = ("free chain (eq 11), torque-driven (M0, Mc)" if model_cls.kind.endswith("_Torque") else
            "chain with fixed left end (eq 13): prescribed rotor motion (phi0, w0, eps0) and drag Mc in, "
            "deformations and drive torque M0 out")
    text = f"Gear train {spec.name} ({spec.n_bodies} bodies {', '.join(spec.bodies)}; links {kinds}): {what}; " \
           "exact zero-order-hold steps"
    return f"{spec.description}. {text}" if spec.description else text


def train_description(model_cls, runtime_id: str = RUNTIME_ID):
    """The ``fmiModelDescription`` element of a train model (units, min/max, ModelStructure with
    dependencies, the four-mass FMUs' log categories and DefaultExperiment)."""
    from xml.etree.ElementTree import SubElement  # noqa: PLC0415

    variables = model_cls.variables()
    root = D._description_root(model_cls.kind, fmu_description(model_cls), train_guid(model_cls, runtime_id),
                               runtime_id)  # noqa: SLF001
    D.unit_definitions(root, variables, D.UNITS)
    cats = SubElement(root, "LogCategories")
    for cname, text in train_log_categories().items():
        SubElement(cats, "Category", name=cname, description=text)
    SubElement(root, "DefaultExperiment", D.DEFAULT_EXPERIMENT)
    index = D.model_variables(root, variables)
    step, initial = train_dependencies(model_cls)
    D.model_structure(root, model_cls.output_variables(), index, step, initial)
    return root


def train_log_categories() -> dict:
    """The LogCategories of a train FMU (those of ``GearTrainTorque``)."""
    return D.log_categories("GearTrainTorque")


def train_description_xml(model_cls, runtime_id: str = RUNTIME_ID) -> str:
    """The modelDescription.xml text as pythonfmu writes it (minidom ``toprettyxml``)."""
    from xml.dom.minidom import parseString  # noqa: PLC0415
    from xml.etree.ElementTree import tostring  # noqa: PLC0415

    root = train_description(model_cls, runtime_id)
    return parseString(tostring(root, "UTF-8")).toprettyxml(encoding="UTF-8").decode("utf-8")

