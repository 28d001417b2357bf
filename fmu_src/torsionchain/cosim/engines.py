"""Run a :class:`~torsionchain.cosim.system.CoupledSystem` with one of :data:`ENGINES`.

:func:`run` checks that the engine can run here, builds the FMUs if needed and runs the
engine in a fresh process through :func:`torsionchain.hosts.isolated.run_isolated`
(pythonfmu can corrupt the heap at interpreter exit, so that process ends with ``os._exit``).
The child side, :func:`_child_run`, is one function per engine family: our fmpy masters
(:mod:`torsionchain.cosim.masters`), Ecos (``ecospy``, in process or with ``proxyfmu``
processes) and libcosim (``libcosimpy``).  What each engine needs is written in
:mod:`torsionchain.cosim`.
"""
from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

import numpy as np

from ..params import ParameterError
from ..timeresp import TimeResponse
from .servo import COMMAND_INPUTS, FEEDBACK_CONNECTIONS, SERVO_GEAR_SIGNALS, SERVO_SIGNALS, command_source, is_servo
from .ssp import ssp_bytes
from .system import (ENGINES, FMPY_MASTERS, GEAR_FMU, GEAR_SIGNALS, MOTOR_SIGNALS, SSP_PARAMETER_SET, CosimError,
                     CoupledSystem, native_dir, read_fmus)
from .scenario import ensure_fmus, ensure_native_fmus

__all__ = ["run", "tbb_library", "engine_available"]

_SSP_FILE = "system.ssp"


def tbb_library() -> Path | None:
    """``libtbb.so.12`` of the PyPI package ``tbb`` (ecospy needs it), or None."""
    try:
        from importlib.metadata import distribution  # noqa: PLC0415

        dist = distribution("tbb")
    except Exception:  # noqa: BLE001 (PackageNotFoundError and broken metadata alike)
        dist = None
    if dist is not None:
        for f in dist.files or ():
            if f.name == "libtbb.so.12":
                p = Path(dist.locate_file(f)).resolve()
                if p.exists():
                    return p
    p = Path(sys.prefix) / "lib" / "libtbb.so.12"
    return p if p.exists() else None


def engine_available(engine: str) -> None:
    """Raise :class:`~torsionchain.params.ParameterError` naming ``engine`` if it cannot run here."""
    import importlib.util  # noqa: PLC0415

    if engine not in ENGINES:
        raise ParameterError("engine", engine, f"unknown engine; known: {', '.join(ENGINES)}")
    need = {"ecos": "ecospy", "ecos-proxy": "ecospy", "libcosim": "libcosimpy"}.get(engine, "fmpy")
    if importlib.util.find_spec(need) is None:
        raise ParameterError("engine", engine, f"needs the Python package {need} (pip install "
                                               f"'torsionchain[cosim]')")
    if need == "ecospy" and tbb_library() is None:
        raise ParameterError("engine", engine, "ecospy needs libtbb.so.12: pip install tbb")
    if need == "ecospy" and not sys.platform.startswith("linux"):
        raise ParameterError("engine", engine, "the ecos runners are set up for Linux only")


def _spec(system: CoupledSystem, engine: str, fmus: dict, native: bool = False) -> dict:
    """The JSON input of :func:`_child_run`; ``fmus`` as :func:`read_fmus` gives them (the child
    gets copies in its own folder: ``spec["fmus"]`` are file names there)."""
    reals, ints = system.motor_fmu_values()
    spec = dict(engine=engine, motor_type=system.motor_type,
                fmus={k: path.name for k, (path, _) in fmus.items()},
                motor_reals=reals, motor_ints=ints, gear=system.gear_fmu_values(), Mc=system.Mc,
                stop_time=system.stop_time, step=system.step, n_steps=system.n_steps,
                tol=system.tol, max_iter=system.max_iter, coupling=system.coupling,
                motor_signals=list(MOTOR_SIGNALS[system.motor_type]) if not is_servo(system) else [],
                gear_signals=list(GEAR_SIGNALS))
    if is_servo(system):        # the position command is set by the master at each communication point
        spec.update(kind="servo", motor_signals=list(SERVO_SIGNALS), gear_signals=list(SERVO_GEAR_SIGNALS),
                    motion=dict(system.motion), command_inputs=list(COMMAND_INPUTS),
                    feedback=[list(f) for f in FEEDBACK_CONNECTIONS], torque_held=system.servo["T_i"] == 0.0)
    if engine == "ecos-proxy" and not native:
        from ..hosts import fmu_host_env  # noqa: PLC0415

        try:
            spec["host_env"] = fmu_host_env()
        except RuntimeError as e:      # no shared libpython: a proxy process cannot host the FMUs
            raise ParameterError("engine", engine, str(e)) from None
    return spec


def run(system: CoupledSystem, engine: str = "fmpy-jacobi", fmu_dir="build", timeout: float = 600.0,
        build: bool = True, native: bool = False) -> TimeResponse:
    """Co-simulate ``system`` with ``engine`` (one of :data:`ENGINES`) in a fresh process.

    Parameters
    ----------
    system : CoupledSystem
    engine : str
        One of :data:`~torsionchain.cosim.system.ENGINES`.
    fmu_dir : path
        Where the FMUs are; built there if missing or stale unless ``build`` is False.  They
        are read once here (a missing or broken FMU raises
        :class:`~torsionchain.params.ParameterError` naming its path) and the child runs on
        copies in its own folder, so deleting or rebuilding them during a run does no harm.
    timeout : float
        Seconds before the run is killed (:class:`CosimError`).
    native : bool
        Run the native (C) FMUs of ``<fmu_dir>/native`` (same names and value references; no
        Python needed in the host, so the Ecos proxy needs no interpreter environment).

    Returns
    -------
    TimeResponse
        Outputs ``"motor.<signal>"`` then ``"gear.<signal>"`` at the communication points;
        ``info``: ``engine``, ``wall_s``, ``system`` (:meth:`CoupledSystem.to_dict`), what the
        engine reports, and the child's ``stdout``/``stderr``.
    """
    from ..hosts.isolated import IsolatedError, run_isolated  # noqa: PLC0415

    engine_available(engine)
    step_ns = system.step * 1e9
    if engine == "libcosim" and abs(step_ns - round(step_ns)) > 1e-6:
        raise ParameterError("run.step", system.step, "libcosim needs a whole number of nanoseconds")
    if native:
        if build:
            ensure_native_fmus(fmu_dir, (system.motor_type,))
        fmu_dir = native_dir(fmu_dir)
    elif build:
        ensure_fmus(fmu_dir, (system.motor_type,))
    fmus = read_fmus(fmu_dir, system.motor_type)     # checked here, copied to the child's folder
    spec = _spec(system, engine, fmus, native)
    if engine in ("ecos", "ecos-proxy", "libcosim"):
        files = {_SSP_FILE: ssp_bytes(system, fmu_dir, proxy=engine == "ecos-proxy", fmus=fmus)}
        spec["ssp"] = _SSP_FILE
    else:
        files = {path.name: data for path, data in fmus.values()}
    try:
        resp = run_isolated("torsionchain.cosim.engines:_child_run", spec, timeout=timeout,
                            prefix=f"tc-cosim-{engine}-", files=files)
    except IsolatedError as e:
        what = "timed out" if e.returncode is None else f"failed (exit {e.returncode})"
        raise CosimError(f"{engine} run {what}\n--- stderr ---\n{e.stderr[-6000:]}"
                         f"\n--- stdout ---\n{e.stdout[-2000:]}") from None
    resp.info.update(engine=engine, system=system.to_dict(), native=native)
    return resp


# ============================================================================ child side
def _child_run(spec: dict, workdir: str) -> TimeResponse:
    """The child process: run ``spec["engine"]``, return its signals as a response."""
    engine = spec["engine"]
    if engine in FMPY_MASTERS:
        from .masters import co_simulate  # noqa: PLC0415

        time, data, info = co_simulate(spec, workdir)
    elif engine in ("ecos", "ecos-proxy"):
        time, data, info = _child_ecos(spec, workdir)
    else:
        time, data, info = _child_libcosim(spec, workdir)
    names = [f"motor.{s}" for s in spec["motor_signals"]] + [f"gear.{s}" for s in spec["gear_signals"]]
    return TimeResponse(time, data, names, title=f"{spec['motor_type']} + {GEAR_FMU}, {engine}", info=info)


def _load_tbb() -> Path:
    import ctypes  # noqa: PLC0415

    lib = tbb_library()
    if lib is None:
        raise CosimError("libtbb.so.12 not found: pip install tbb")
    ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)
    return lib


def _prepare_proxies(spec: dict, workdir: str, tbb: Path) -> None:
    """``./proxyfmu`` with its exec bit in the working directory; the proxies' environment."""
    import ecospy  # noqa: PLC0415

    binary = Path(ecospy.__file__).resolve().parent / "binaries" / "proxyfmu"
    exe = Path(workdir) / "proxyfmu"       # Ecos runs ./proxyfmu from its working directory
    shutil.copyfile(binary, exe)
    exe.chmod(0o755)
    old = os.environ.get("LD_LIBRARY_PATH")
    os.environ["LD_LIBRARY_PATH"] = os.pathsep.join([str(tbb.parent)] + ([old] if old else []))
    for k, v in dict(spec.get("host_env", {})).items():   # none for native FMUs
        old = os.environ.get(k)
        os.environ[k] = f"{v}{os.pathsep}{old}" if k == "PYTHONPATH" and old else v


def _command_setter(spec: dict, set_reals):
    """``command(t)``: the servo's position command at ``t`` set through ``set_reals(names, values)``
    (the master's part of a servo run); a no-op for the motor scenarios."""
    if spec.get("kind") != "servo":
        return lambda t: None
    source = command_source(spec["motion"], float(spec["motor_reals"]["Ts"]))
    names = spec["command_inputs"]
    return lambda t: set_reals(names, source(t))


def _child_ecos(spec: dict, workdir: str) -> tuple:
    tbb = _load_tbb()               # before importing ecospy (its libecosc.so links libtbb.so.12)
    proxy = spec["engine"] == "ecos-proxy"
    if proxy:
        _prepare_proxies(spec, workdir, tbb)
    from ecospy import EcosLib, EcosSimulation  # noqa: PLC0415

    EcosLib.set_log_level("warn")
    h, n = float(spec["step"]), int(spec["n_steps"])
    ids = [f"motor::{s}" for s in spec["motor_signals"]] + [f"gear::{s}" for s in spec["gear_signals"]]
    sim = EcosSimulation(ssp_path=str(Path(workdir) / spec["ssp"]), step_size=h)
    try:
        if sim.init(0.0, SSP_PARAMETER_SET) is False:
            raise CosimError(f"ecos init failed: {EcosLib.get_last_error()}")
        command = _command_setter(spec, lambda names, vals: [sim.set_real(f"motor::{a}", v)
                                                             for a, v in zip(names, vals)])
        rows = [[sim.get_real(i) for i in ids]]
        times = [sim.get_time()]
        for k in range(n):
            command(k * h)
            sim.step(1)
            rows.append([sim.get_real(i) for i in ids])
            times.append(sim.get_time())
        sim.terminate()
    finally:
        if proxy:
            sim.free()           # ends the proxy processes
    info = {"ecos_version": str(EcosLib.version()), "proxy": proxy, "engine_time_end": times[-1]}
    return np.array([k * h for k in range(n + 1)]), np.array(rows), info


def _child_libcosim(spec: dict, workdir: str) -> tuple:
    from libcosimpy.CosimExecution import CosimExecution  # noqa: PLC0415
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level  # noqa: PLC0415
    from libcosimpy.CosimObserver import CosimObserver  # noqa: PLC0415
    from libcosimpy._internal import get_last_error_message  # noqa: PLC0415

    from ..hosts.libcosim import check_end, observe, samples  # noqa: PLC0415

    log_output_level(CosimLogLevel.WARNING)
    n = int(spec["n_steps"])
    step_ns = int(round(float(spec["step"]) * 1e9))
    execution = CosimExecution.from_ssp_file(str(Path(workdir) / spec["ssp"]), step_size=step_ns)
    observer = CosimObserver.create_time_series(buffer_size=n + 1)
    execution.add_observer(observer=observer)
    wanted = [("motor", s) for s in spec["motor_signals"]] + [("gear", s) for s in spec["gear_signals"]]
    refs = {}
    for inst in ("motor", "gear"):
        idx = execution.slave_index_from_instance_name(inst)
        refs[inst] = (idx, {v.name.decode(): v.reference for v in execution.slave_variables(idx)})
    observe(observer, [(f"{inst}.{name}", refs[inst][0], refs[inst][1][name]) for inst, name in wanted], CosimError)
    if spec.get("kind") == "servo":
        _libcosim_commanded(execution, spec, refs["motor"], n, step_ns)
    elif not execution.simulate_until(target_time=n * step_ns):
        raise CosimError(f"libcosim simulate_until failed: {get_last_error_message()}")
    check_end(execution, n * step_ns, CosimError)
    cols, times_ns = [], None
    for inst, name in wanted:
        idx, vr = refs[inst]
        # steps 0 and 1..n fetched apart (libcosimpy 0.0.6 quirk, see hosts.libcosim.samples)
        times_ns, values = samples(observer, idx, vr[name], n, f"{inst}.{name}", CosimError)
        cols.append(values)
    return np.array(times_ns, dtype=float) / 1e9, np.array(cols).T, {"step_ns": step_ns}


def _libcosim_commanded(execution, spec: dict, motor_refs: tuple, n: int, step_ns: int) -> None:
    """Step libcosim one communication step at a time, the servo's command at ``t_k`` set before each
    step by an override manipulator (it applies the values to the drive's inputs as the step starts)."""
    from libcosimpy.CosimManipulator import CosimManipulator  # noqa: PLC0415
    from libcosimpy._internal import get_last_error_message  # noqa: PLC0415

    idx, vr = motor_refs
    manipulator = CosimManipulator.create_override()
    if not execution.add_manipulator(manipulator=manipulator):
        raise CosimError(f"libcosim add_manipulator failed: {get_last_error_message()}")
    refs = [vr[name] for name in spec["command_inputs"]]

    def set_reals(_names, values):
        if not manipulator.slave_real_values(idx, refs, values):
            raise CosimError(f"libcosim override failed: {get_last_error_message()}")

    command = _command_setter(spec, set_reals)
    for k in range(n):
        command(k * step_ns / 1e9)
        if not execution.step():
            raise CosimError(f"libcosim step {k} failed: {get_last_error_message()}")
