"""Hosts that run an FMI 2.0 Co-Simulation FMU: fmpy, a C program and libcosim.

Every runner returns a :class:`~torsionchain.timeresp.TimeResponse` (outputs named as asked;
``info["host"]``, ``info["returncode"]``, ``info["stdout"]``, ``info["stderr"]``; the C host
also ``info["checks"]`` and ``info["text"]``) and raises :class:`HostError` when the host fails.
One module per capability:

* :mod:`.isolated` -- :func:`~.isolated.run_isolated`, the one way to run an FMU in a fresh
  Python process that ends with ``os._exit`` (pythonfmu's limits; see there);
* :mod:`.fmpy_runner` -- :func:`run_fmpy` (``fmpy.simulate_fmu``, the reference) and
  :func:`fmi2_callbacks`;
* :mod:`.c_host` -- :func:`compile_c_host`, :func:`run_c_host`: ``c/fmi2_host.c`` (package data),
  a plain C host that dlopens the FMU;
* :mod:`.libcosim` -- :func:`run_libcosim` (libcosimpy 0.0.6) and its observer helpers;
* :mod:`.env` -- :func:`fmu_host_env`, the environment a non-Python host of a pythonfmu FMU needs;
* :mod:`.fmu_files` -- :func:`extract_fmu`, model descriptions, names to value references.

The communication grid is fmpy's, ``t_n = start + n*step``; libcosim's is in integer
nanoseconds, so its times can differ from fmpy's in the last bit.  Importing this package
imports only numpy (fmpy and libcosimpy inside functions).
"""
from .c_host import C_HOST_CHECK_FAILED, C_HOST_FMI_ERROR, C_HOST_OK, C_HOST_USAGE, compile_c_host, run_c_host
from .env import fmu_host_env, libpython_path, site_packages
from .fmpy_runner import fmi2_callbacks, run_fmpy
from .fmu_files import HostError, extract_fmu
from .libcosim import run_libcosim

__all__ = ["run_fmpy", "run_c_host", "compile_c_host", "run_libcosim", "fmu_host_env", "libpython_path",
           "site_packages", "fmi2_callbacks", "extract_fmu", "HostError",
           "C_HOST_OK", "C_HOST_USAGE", "C_HOST_FMI_ERROR", "C_HOST_CHECK_FAILED"]
