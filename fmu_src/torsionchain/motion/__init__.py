"""Motion design that leaves no residual vibration (beyond the paper's section 4).

The paper ends (section 4) with: dynamic errors after positioning fall only with a stiffer
transmission or a longer transient.  This package designs the rotor motion ``phi_0(t)`` of the
fixed-end system instead: for a given chain and move (angle, speed and acceleration limits on
the motor axis) it ranks profiles that arrive quickly and leave almost no free vibration.

Modules, one capability each:

* :mod:`.profiles` -- rotor motions (trapezoid, S-curve, cycloidal, shaped) with their exact
  modal integrals (Duhamel, eq 26);
* :mod:`.shapers` -- ZV, ZVD, EI input shapers and their products;
* :mod:`.residual` -- residual vibration from the end state, in closed form, for the paper's
  pulse pair (its minima in ``tp``);
* :mod:`.ranking` -- :func:`design` (candidates, robustness to a frequency error, ranking) and
  its JSON document :func:`design_dict`;
* :mod:`.plots` -- :func:`plot_design`;
* :mod:`.verify` -- :func:`verify_with_backends` on the fixed-end FMU and the Exudyn model.

The ``design`` command of the CLI (``torsionchain.cli``) is built on these.
"""
from ._common import TWO_PI
from .plots import plot_design
from .profiles import (CycloidalProfile, KnotProfile, Profile, ShapedProfile, cycloidal_profile, s_curve_profile,
                       trapezoid_profile, triangle_profile)
from .ranking import Candidate, DesignResult, design, design_dict
from .residual import (Residual, damped_chain, end_state, pulse_pair_minima, pulse_pair_residual, residual,
                       residual_closed_form, residual_from_state, residual_piecewise_constant, theta_response,
                       with_frequency_scale)
from .shapers import Shaper, ei, impulse, vibration_ratio, zv, zvd
from .verify import fit_free_vibration, physical_params, verify_with_backends

__all__ = [
    "Profile", "KnotProfile", "CycloidalProfile", "ShapedProfile",
    "trapezoid_profile", "triangle_profile", "s_curve_profile", "cycloidal_profile",
    "Shaper", "zv", "zvd", "ei", "impulse", "vibration_ratio",
    "Residual", "residual_from_state", "end_state", "residual", "residual_closed_form",
    "residual_piecewise_constant", "pulse_pair_residual", "pulse_pair_minima", "theta_response",
    "with_frequency_scale", "damped_chain", "Candidate", "DesignResult", "design", "physical_params",
    "fit_free_vibration", "verify_with_backends", "plot_design", "design_dict", "TWO_PI",
]
