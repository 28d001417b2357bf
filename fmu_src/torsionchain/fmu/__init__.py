"""FMI 2.0 Co-Simulation FMUs of the chain and its motors (built with pythonfmu 0.7.0).

* ``GearTrainTorque`` -- the free, torque-driven chain (eq 11): inputs ``M0``, ``Mc``.
* ``GearTrainFixedEnd`` -- the chain with prescribed rotor motion (eq 13): inputs
  ``phi0``, ``w0``, ``eps0``, ``Mc``; output ``M0``, the drive torque the motion needs.
* ``DCServoMotor``, ``InductionMotor`` -- the motors of :mod:`torsionchain.motor`: input ``w0``,
  output ``M0``.

Modules (all but the last three bundled into every FMU; numpy and the core only, plus pythonfmu
for the slave):

* :mod:`.variables` -- :class:`~torsionchain.fmu.variables.Var`, the one variable type, and the units,
* :mod:`.lifecycle` -- what every runtime model shares (lifecycle, get/set, FMU state),
* :mod:`.model`, :mod:`.motor_model` -- the runtime models of the gear train and the motors,
* :mod:`.description` -- the modelDescription.xml of every model (units, min/max, ModelStructure),
* :mod:`.slave` -- the one pythonfmu ``Fmi2Slave`` glue, a base per model,
* :mod:`.reference` -- closed-form reference results shipped under ``extra/`` (build time only),
* :mod:`.build` -- :func:`~torsionchain.fmu.build.build` (any of the four),
  :func:`~torsionchain.fmu.build.build_all` and ``python -m torsionchain.fmu.build``,
* :mod:`.env` -- :func:`~torsionchain.fmu.env.fmu_env`, the environment a non-Python host needs.

Importing this package imports neither pythonfmu nor fmpy.
"""

__all__ = ["build_all", "fmu_env", "FMU_NAMES"]



def __getattr__(name):
    if name == "FMU_NAMES":             # the FMUs build_all makes, in order (torsionchain.fmu.build)
        from .build import FMU_NAMES  # noqa: PLC0415

        return FMU_NAMES
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def build_all(out_dir="build"):
    """Build the two gear-train FMUs, ``GearTrainTorque`` and ``GearTrainFixedEnd``, into ``out_dir``;
    see :func:`torsionchain.fmu.build.build_all` (and ``build_all_with_motors`` for all four)."""
    from .build import build_all as _build_all  # noqa: PLC0415 (keep pythonfmu out of the import)

    return _build_all(out_dir)


def fmu_env() -> dict:
    """See :func:`torsionchain.fmu.env.fmu_env`."""
    from .env import fmu_env as _fmu_env  # noqa: PLC0415

    return _fmu_env()
