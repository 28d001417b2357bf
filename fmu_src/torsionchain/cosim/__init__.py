"""Co-simulation of a motor FMU with the torque-driven gear-train FMU: masters, SSP, engines.

The coupled system (the paper's chain closed by an engine characteristic)::

    motor FMU (DCServoMotor | InductionMotor)  --M0 [N.m]-->  GearTrainTorque.M0
                                               <--w0 [rad/s]-- GearTrainTorque.w0
    GearTrainTorque.Mc = the drag torque on the actuating element (constant)

The servo axis (a scenario with ``[servo]``, :mod:`~torsionchain.cosim.servo`): ``ServoDrive``
(instance ``motor``) closes its position and speed loops around ``GearTrainTorque``
(``M0`` -> gear; ``phi0``, ``w0``, ``phi3`` -> the drive's ``phi0``, ``w0``, ``phiN``), the position
command set by the master at each communication point; its reference is the exact sampled closed
loop (:func:`~torsionchain.cosim.monolithic.servo_reference`).  :mod:`~torsionchain.cosim.scenario`
reads either kind of scenario and builds the FMUs a system needs.

Neither FMU has direct feedthrough on the coupling (``M0 = kt i`` and the lagged induction
torque are states, ``w0`` is a state of the chain), so there is no algebraic loop.

Modules: :mod:`~torsionchain.cosim.system` (the :class:`CoupledSystem`, scenario files,
the FMU files), :mod:`~torsionchain.cosim.ssp` (the SSP archive),
:mod:`~torsionchain.cosim.masters` (our masters on fmpy), :mod:`~torsionchain.cosim.engines`
(:func:`run`: every engine in a fresh process), :mod:`~torsionchain.cosim.monolithic` (the
reference ODE), :mod:`~torsionchain.cosim.study` (convergence studies, CSV) and
:mod:`~torsionchain.cosim.plots`.  A run returns a :class:`~torsionchain.timeresp.TimeResponse`
with the outputs ``"motor.M0"``, ``"gear.w0"``, ... and ``info["engine"]``, ``info["wall_s"]``,
``info["system"]`` (``CoupledSystem(**info["system"])`` gives the system back).

Engines (:data:`ENGINES`; each run in a fresh process through
:func:`torsionchain.hosts.isolated.run_isolated` that ends with ``os._exit``, because
pythonfmu can corrupt the heap at interpreter exit):

``fmpy-jacobi``
    our fixed-step master on fmpy's low-level :class:`fmpy.fmi2.FMU2Slave`: both FMUs step
    from the outputs at ``t`` (inputs held, zero-order hold).  First order in the step.
``fmpy-gauss-seidel``
    the motor steps first; the gear train then holds the motor's new ``M0(t+h)``.  First order.
``fmpy-iterative``
    per macro step the FMU states are saved (``fmi2GetFMUstate``) and the coupling is iterated
    as a fixed point, rolling both FMUs back (``fmi2SetFMUstate``) until the held values agree
    to ``tol``.  ``coupling="mean"`` (default) holds the step means ``(u(t) + u(t+h))/2`` of
    ``M0`` and ``w0`` -- the trapezoidal rule of the coupling, second order --;
    ``coupling="end"`` holds the end values (implicit coupling, first order).
``ecos``
    Ecos (PyPI ``ecospy`` 0.7.2) loads the SSP (:func:`write_ssp`; :func:`write_ssp_archive`
    writes the same archive for other SSP tools, OMSimulator included) and runs both FMUs in its
    process (fixed-step Jacobi).
``ecos-proxy``
    the same SSP with ``proxyfmu://localhost?file=...`` sources: every FMU in its own
    ``proxyfmu`` process.
``libcosim``
    libcosimpy 0.0.6 (``CosimExecution.from_ssp_file``, fixed-step Jacobi, time in integer
    nanoseconds).

What the engines need (measured here: Linux x86-64, CPython 3.11 with a shared libpython,
ecospy 0.7.2, libcosimpy 0.0.6, pythonfmu 0.7.0, fmpy 0.3.32):

* ecospy's ``libecosc.so`` and ``proxyfmu`` link ``libtbb.so.12`` (``std::execution::par``)
  that the wheel does not ship: the PyPI package ``tbb`` installs it into the environment's
  ``lib/`` (``<prefix>/lib/libtbb.so.12``).  :func:`tbb_library` finds it from the installed
  distribution's file list; the child loads it with ``ctypes.CDLL(..., RTLD_GLOBAL)``
  before importing ecospy (otherwise ``import ecospy`` fails: ``libtbb.so.12: cannot open
  shared object file``) and puts its folder on ``LD_LIBRARY_PATH`` for the proxies.
* ecospy's wheel ships ``ecospy/binaries/proxyfmu`` without the exec bit (``-rw-r--r--``).
  Ecos looks for ``./proxyfmu`` in its working directory, then beside the running
  executable (the Python interpreter's ``bin/``).  The child copies the binary into its
  own working directory with mode 0755 (the installed file is left alone).
* A proxy process is a non-Python host of a pythonfmu FMU: it needs ``LD_PRELOAD`` of
  libpython, ``PYTHONHOME`` and ``PYTHONPATH`` (numpy) -- :func:`torsionchain.hosts.fmu_host_env`;
  Ecos starts the proxies with the child's environment.
  Without ``LD_PRELOAD`` the proxy exits with status 1 and Ecos raises "Unable to
  create/bind proxyfmu process!"; without ``PYTHONHOME`` or ``PYTHONPATH`` it ran here only
  because this interpreter's prefix and base site-packages happen to be found.
* Ecos applies SSP parameter values only for the parameter set named in
  ``EcosSimulation.init(start_time, parameter_set)`` (here ``"initialValues"``): without a
  name, or with a name that does not exist, it silently runs on the FMUs' start values.  It
  reads the SSD's ``ssd:``/``ssc:``/``ssv:`` prefixes literally; every connection end must be
  a declared ``ssd:Connector``; variables are addressed as ``"instance::variable"`` (``"a.b"``
  is refused: "A '::' must be present!"); its time is the running sum of the steps; it steps
  the instances in parallel (TBB) -- two pythonfmu FMUs in one process worked (the wrapper
  takes the GIL).  It reports outputs after its connection transfer (like our masters).
* libcosim takes the ``.ssp`` zip, applies each component's first parameter set, needs the
  step as whole nanoseconds, starts at t = 0, unpacks FMUs under ``$TMPDIR`` (kept in the
  run's folder) and its observer drops the last sample when a range includes step 0
  (fetched in two ranges, :func:`torsionchain.hosts.libcosim.samples`).  Its observer
  samples the outputs right after the step, before the connection transfer, so outputs with
  direct feedthrough from ``w0`` (the DC motor's ``u`` and ``e``) use the held ``w0``; the
  states agree with the other engines.
* The three engines above are fixed-step Jacobi masters: on the same grid their states agree
  with ``fmpy-jacobi`` to rounding (tests/test_cosim.py).

The monolithic reference (:func:`monolithic`) is one ODE of motor + free chain (eq 11, from
``Chain.from_train(...).free()``) solved by ``scipy.integrate.solve_ivp`` (Radau, rtol 1e-10;
against the exact matrix-exponential solution of the linear DC-servo case its relative error
is about 5e-11, LSODA's 2e-8).
"""
from __future__ import annotations

from .engines import engine_available, run, tbb_library
from .monolithic import monolithic, servo_reference
from .plots import plot_convergence, plot_run
from .ssp import ssd_text, ssp_bytes, write_ssp, write_ssp_archive
from .study import ConvergenceStudy, convergence_study, observed_order, relative_error, write_csv
from .scenario import ensure_fmus, ensure_native_fmus, load_system, system_from_mapping
from .servo import SERVO_FMU, SERVO_GEAR_SIGNALS, SERVO_SIGNALS, ServoSystem
from .system import (DEFAULT_LAMBDA, ENGINES, GEAR_FMU, GEAR_SIGNALS, MAX_STEPS, MOTOR_SIGNALS, MOTOR_TYPES,
                     CosimError, CoupledSystem, fmu_paths, native_dir, paper_gear, read_fmus)

__all__ = ["ENGINES", "MOTOR_TYPES", "GEAR_FMU", "MOTOR_SIGNALS", "GEAR_SIGNALS", "DEFAULT_LAMBDA",
           "CoupledSystem", "CosimError", "ConvergenceStudy", "run", "monolithic", "write_ssp", "write_ssp_archive",
           "ssd_text", "ssp_bytes", "ensure_fmus", "ensure_native_fmus", "native_dir", "fmu_paths", "read_fmus",
           "MAX_STEPS", "convergence_study", "relative_error", "observed_order",
           "system_from_mapping", "load_system", "write_csv", "plot_run", "plot_convergence", "tbb_library",
           "engine_available", "paper_gear", "ServoSystem", "servo_reference", "SERVO_FMU", "SERVO_SIGNALS",
           "SERVO_GEAR_SIGNALS"]
