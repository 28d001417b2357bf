"""A user's own gear train as FMUs: its spec (:mod:`.spec`) and its runtime models (:mod:`.model`).

The names a train's FMUs are built from, gathered in one place for the train tools
(:mod:`.train_config`, :mod:`.train_build`, ``torsionchain bench``): :class:`TrainSpec` and the name
checks of :mod:`torsionchain.fmu.spec`, :func:`make_models` of :mod:`torsionchain.fmu.model`.  The
four-mass FMUs are the same spec and models (:meth:`TrainSpec.four_mass`).
"""
from __future__ import annotations

from .model import make_models
from .spec import (NAME_CHARS, VARIANTS, TrainNames, TrainSpec, chain_variables, default_names,
                   train_variable_names)

__all__ = ["TrainNames", "TrainSpec", "train_variable_names", "default_names", "make_models", "chain_variables",
           "VARIANTS", "NAME_CHARS"]
