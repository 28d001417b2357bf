"""FMI 2.0 Co-Simulation FMUs of the chain (built with pythonfmu 0.7.0).

* ``GearTrainTorque`` -- the free, torque-driven chain (eq 11): inputs ``M0``, ``Mc``.
* ``GearTrainFixedEnd`` -- the chain with prescribed rotor motion (eq 13): inputs
  ``phi0``, ``w0``, ``eps0``, ``Mc``; output ``M0``, the drive torque the motion needs.

Modules:

* :mod:`.model` -- the runtime model (numpy + the core only; bundled into the FMUs),
* :mod:`.slave` -- the pythonfmu ``Fmi2Slave`` classes (bundled),
* :mod:`.description` -- the modelDescription.xml (units, min/max, ModelStructure; bundled),
* :mod:`.reference` -- closed-form reference results shipped under ``extra/`` (build time only),
* :mod:`.build` -- :func:`~torsionchain.fmu.build.build_all` and ``python -m torsionchain.fmu.build``,
* :mod:`.env` -- :func:`~torsionchain.fmu.env.fmu_env`, the environment a non-Python host needs.

Importing this package imports neither pythonfmu nor fmpy.
"""

__all__ = ["build_all", "fmu_env", "FMU_NAMES"]

#: the FMUs :func:`build_all` makes, in order
FMU_NAMES = ("GearTrainTorque", "GearTrainFixedEnd")


def build_all(out_dir="build"):
    """Build both FMUs into ``out_dir``; see :func:`torsionchain.fmu.build.build_all`."""
    from .build import build_all as _build_all  # noqa: PLC0415 (keep pythonfmu out of the import)

    return _build_all(out_dir)


def fmu_env() -> dict:
    """See :func:`torsionchain.fmu.env.fmu_env`."""
    from .env import fmu_env as _fmu_env  # noqa: PLC0415

    return _fmu_env()
