"""torsionchain: chain models of geared drives with elastic links.

Implements Semenov & Semenova, *Determination of Dynamic Errors in Machines with
Elastic Links*: the reduction of a geared machine aggregate to the motor axis, the
free (eq 11) and fixed-end (eq 13) chain systems, their modes, and their static,
steady-state and transient dynamic errors; plus FMI 2.0 co-simulation FMUs.

The names a user needs are attributes of this package, loaded from their home module on
first use (PEP 562), so ``import torsionchain`` itself imports nothing but this file::

    >>> import torsionchain as tc
    >>> modes = tc.modal_analysis(tc.preset_chain("paper").fixed_end())
    >>> [round(float(k), 1) for k in modes.k]          # rad/s
    [364.6, 10243.3, 29048.2]

=====================================  ===============================================
chain and parameters                   :func:`preset_chain`, :func:`preset_train`, :func:`preset_names`,
                                       :class:`Chain`, :class:`GearTrain`, :class:`Link`, :class:`Load`
modes                                  :func:`modal_analysis`, :class:`ModalModel`
dynamic errors (linear)                :func:`static_error`, :func:`harmonic_error`,
                                       :func:`transient_error`, :func:`frequency_response`,
                                       :func:`batch_response`, :class:`TimeResponse`; their results
                                       :class:`StaticErrorResult`, :class:`HarmonicErrorResult`,
                                       :class:`TransientErrorResult`, :class:`FrequencyResponse`
motion profiles                        :func:`trapezoid`, :class:`PiecewiseConstantAcceleration`
backlash and friction                  :class:`NonlinearChain`, :class:`Backlash`, :class:`Friction`,
                                       :func:`simulate`, :func:`nonlinear_errors`
FMUs                                   :func:`build_fmus` (the five pythonfmu FMUs, as ``torsionchain build``)
errors                                 :class:`TorsionchainError` (the base of all), :class:`ParameterError`
=====================================  ===============================================

Data path: parameters (:mod:`.params`, :mod:`.presets`) → chain (:mod:`.chain`) →
modes (:mod:`.modal`) / responses (:mod:`.response`, :mod:`.stepper`) → FMU
(:mod:`.fmu`) / report (:mod:`.paper`, :mod:`.cli`).  The exceptions are listed in
:mod:`.errors`.

The modules the FMUs bundle (errors, params, chain, linalg, stepper, profiles, presets, ...)
import only numpy; the FMUs carry their own generated ``__init__``, not this file.
"""

__version__ = "0.1.0"

#: public name -> (home module, attribute there): the package's face, each loaded on first use
_FACE = {
    "preset_chain": ("torsionchain.presets", "preset_chain"),
    "preset_train": ("torsionchain.presets", "preset_train"),
    "preset_names": ("torsionchain.presets", "preset_names"),
    "Chain": ("torsionchain.chain", "Chain"),
    "GearTrain": ("torsionchain.params", "GearTrain"),
    "Link": ("torsionchain.params", "Link"),
    "Load": ("torsionchain.params", "Load"),
    "modal_analysis": ("torsionchain.modal", "modal_analysis"),
    "ModalModel": ("torsionchain.modal", "ModalModel"),
    "static_error": ("torsionchain.response", "static_error"),
    "harmonic_error": ("torsionchain.response", "harmonic_error"),
    "transient_error": ("torsionchain.response", "transient_error"),
    "frequency_response": ("torsionchain.response", "frequency_response"),
    "batch_response": ("torsionchain.response", "batch_response"),
    "StaticErrorResult": ("torsionchain.response", "StaticErrorResult"),
    "HarmonicErrorResult": ("torsionchain.response", "HarmonicErrorResult"),
    "TransientErrorResult": ("torsionchain.response", "TransientErrorResult"),
    "FrequencyResponse": ("torsionchain.response", "FrequencyResponse"),
    "TimeResponse": ("torsionchain.timeresp", "TimeResponse"),
    "trapezoid": ("torsionchain.profiles", "trapezoid"),
    "PiecewiseConstantAcceleration": ("torsionchain.profiles", "PiecewiseConstantAcceleration"),
    "NonlinearChain": ("torsionchain.nonlinear.model", "NonlinearChain"),
    "Backlash": ("torsionchain.nonlinear.links", "Backlash"),
    "Friction": ("torsionchain.nonlinear.links", "Friction"),
    "simulate": ("torsionchain.nonlinear.simulate", "simulate"),
    "nonlinear_errors": ("torsionchain.nonlinear.simulate", "nonlinear_errors"),
    "build_fmus": ("torsionchain.fmu.build", "build_all_with_motors"),
    "TorsionchainError": ("torsionchain.errors", "TorsionchainError"),
    "ParameterError": ("torsionchain.params", "ParameterError"),
}

__all__ = ["__version__", *_FACE]


def __getattr__(name: str):
    """The face's ``name`` from its home module (:data:`_FACE`), imported on first use and kept."""
    try:
        module, attr = _FACE[name]
    except KeyError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    import importlib  # noqa: PLC0415

    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
