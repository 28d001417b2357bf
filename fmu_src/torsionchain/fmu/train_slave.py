"""The pythonfmu slave of a train FMU (bundled): :class:`~torsionchain.fmu.slave.TorsionchainSlave`
with a model made from the train's spec (:func:`torsionchain.fmu.train.make_models`).

The entry module of ``<Name>_Torque.fmu`` / ``<Name>_FixedEnd.fmu`` holds the spec as a literal and
derives its class from :func:`train_slave_base` ``(spec, variant)``; everything else -- the glue, the
error reporting, the FMU state -- is the four-mass FMUs' own.
"""
from __future__ import annotations

from .slave import TorsionchainSlave
from .train import VARIANTS, TrainSpec, make_models
from .train_description import fmu_description, train_description, train_log_categories

__all__ = ["train_slave_base"]


def train_slave_base(spec: dict, variant: str) -> type:
    """The slave base of ``spec``'s ``variant`` ("Torque" or "FixedEnd") FMU."""
    if variant not in VARIANTS:
        raise ValueError(f"variant {variant!r}: must be one of {VARIANTS}")
    model = make_models(TrainSpec.from_dict(spec))[variant]

    def to_xml(self, model_options=None):
        """The complete modelDescription.xml (see :func:`torsionchain.fmu.train.train_description`)."""
        return train_description(self.MODEL)

    return type(f"{model.kind}Base", (TorsionchainSlave,), {
        "MODEL": model, "description": fmu_description(model), "log_categories": train_log_categories(),
        "to_xml": to_xml, "__module__": __name__, "__qualname__": f"{model.kind}Base",
        "__doc__": f"Slave base of the {model.kind} FMU."})
