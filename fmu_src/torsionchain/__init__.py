"""torsionchain: chain models of geared drives with elastic links.

Implements Semenov & Semenova, *Determination of Dynamic Errors in Machines with
Elastic Links*: the reduction of a geared machine aggregate to the motor axis, the
free (eq 11) and fixed-end (eq 13) chain systems, their modes, and their static,
steady-state and transient dynamic errors; plus FMI 2.0 co-simulation FMUs.

Data path: parameters (:mod:`.params`, :mod:`.presets`) → chain (:mod:`.chain`) →
modes (:mod:`.modal`) / responses (:mod:`.response`, :mod:`.stepper`) → FMU
(:mod:`.fmu`) / report (:mod:`.paper`, :mod:`.cli`).

The modules the FMUs bundle (params, chain, linalg, stepper, profiles, presets)
import only numpy; this file imports nothing else on purpose.
"""

__version__ = "0.1.0"
