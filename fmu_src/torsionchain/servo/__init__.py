"""The servo axis: the elastic chain under cascade position control, analysed exactly.

A cascade controller (position P ``Kv``, speed PI ``Kp``, ``Tn``, velocity and acceleration
feedforward, the current loop as a lag ``T_i`` or the DC armature under a PI) drives the rotor of
the free chain (eq 11), with the position fed back from the motor (semi-closed loop) or from the
actuating element (full closed loop), continuous or sampled at ``Ts`` with a zero-order hold and
one sample of computation delay.  Below the torque limit the loop is linear, so its poles,
margins and the errors of the actuating element for the paper's load and motions follow exactly:

* :mod:`.params` -- :class:`ServoParams` and the ``[servo]`` table;
* :mod:`.model` -- the plant, the closed loop and the loop broken at the plant input;
* :mod:`.margins` -- gain and phase margins (Hamiltonian and pencil eigenvalues, refined);
* :mod:`.analysis` -- poles, damping, static, harmonic and transient errors (:func:`analyze`);
* :mod:`.design` -- the full-closed-loop stability limit and gain proposals;
* :mod:`.residual` -- the residual vibration after a move for any position command.

Only numpy and scipy are imported.
"""
from __future__ import annotations

from .analysis import (ClosedLoopPoles, HarmonicServoErrorResult, ServoAnalysis, ServoResponse, analyze, harmonic_error,
                       poles, static_error, transient_response)
from .margins import Margins, margins
from .model import StateSpace, closed_loop, discretize_zoh, loop_at_plant_input, plant
from .params import ServoParams, servo_from_mapping

__all__ = ["ServoParams", "servo_from_mapping", "StateSpace", "plant", "closed_loop", "loop_at_plant_input",
           "discretize_zoh", "Margins", "margins", "ClosedLoopPoles", "HarmonicServoErrorResult", "ServoResponse",
           "ServoAnalysis", "analyze", "poles", "static_error", "harmonic_error", "transient_response"]
