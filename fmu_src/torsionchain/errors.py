"""The exceptions of torsionchain: one base, :class:`TorsionchainError`, and where each class lives.

Every exception the package raises on purpose derives from :class:`TorsionchainError`, so
``except torsionchain.TorsionchainError`` catches any of them.  Each class keeps its built-in
base too (``ParameterError`` is still a ``ValueError``, ``NativeBuildError`` a ``RuntimeError``),
so code that catches those keeps working.

The classes live beside the code that raises them; this module names them all and loads each
on first access (PEP 562), so importing it imports nothing else of the package:

================  ==========================================  ==================================
class             defined in                                  raised when
================  ==========================================  ==================================
ParameterError    :mod:`torsionchain.params`                  a parameter is invalid (names it)
NonFiniteInput    :mod:`torsionchain.stepper`                 a stepped input is NaN or infinite
StateError        :mod:`torsionchain.fmu.lifecycle`           an FMU state is not this model's
MotorStateError   :mod:`torsionchain.fmu.motor_model`         the same, for a motor FMU
FMUError          :mod:`torsionchain.fmu.slave`               a pythonfmu FMU fails (fmi2Fatal)
IsolatedError     :mod:`torsionchain.hosts.isolated`          a child process fails or times out
HostError         :mod:`torsionchain.hosts.fmu_files`         an FMU host process fails
CosimError        :mod:`torsionchain.cosim.system`            a co-simulation run fails
NativeBuildError  :mod:`torsionchain.native.toolchain`        a native FMU cannot be built
CLIError          :mod:`torsionchain.cli._output`             a command-line input is refused
================  ==========================================  ==================================

This module imports only the standard library: it is bundled into the pythonfmu FMUs.
"""
from __future__ import annotations

import importlib

#: exception class name -> the module that defines it
HOMES = {
    "ParameterError": "torsionchain.params",
    "NonFiniteInput": "torsionchain.stepper",
    "StateError": "torsionchain.fmu.lifecycle",
    "MotorStateError": "torsionchain.fmu.motor_model",
    "ServoStateError": "torsionchain.fmu.servo_model",
    "FMUError": "torsionchain.fmu.slave",
    "IsolatedError": "torsionchain.hosts.isolated",
    "HostError": "torsionchain.hosts.fmu_files",
    "CosimError": "torsionchain.cosim.system",
    "NativeBuildError": "torsionchain.native.toolchain",
    "CLIError": "torsionchain.cli._output",
}

__all__ = ["TorsionchainError", *HOMES]


class TorsionchainError(Exception):
    """The base of every exception torsionchain raises on purpose."""


def __getattr__(name: str):
    """The exception class ``name`` from its home module (see :data:`HOMES`), imported on first use."""
    home = HOMES.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    # a bundled copy of this module (inside an FMU) runs under the runtime's package name
    return getattr(importlib.import_module(home.replace("torsionchain", __package__, 1)), name)


def __dir__():
    return sorted(set(globals()) | set(__all__))
