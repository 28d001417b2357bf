"""Run an FMI 2.0 Co-Simulation FMU outside fmpy: a C host and libcosimpy.

Three runners with one result type (:class:`HostResult`: ``.time`` and
``.outputs``, a dict name -> array):

* :func:`run_c_host` -- ``tests/c_host/fmi2_host.c``, a plain C program that
  dlopens the FMU's shared library (compile it with :func:`compile_c_host`).
  A pythonfmu FMU embeds CPython, so a non-Python host needs the environment
  :func:`fmu_host_env` returns (see ``tests/c_host/NOTES.md``).
* :func:`run_libcosim` -- libcosimpy 0.0.6 (the C++ engine libcosim).
* :func:`run_fmpy` -- ``fmpy.simulate_fmu`` with ``output_interval = step``, the
  reference the other two are compared with.

Every FMU is loaded in a fresh process (the C host itself, or
``python -m torsionchain.hosts`` for libcosim and fmpy) that ends with
``_exit``: pythonfmu finalizes its interpreter at process exit, which can abort
(glibc, signal 6) after the results are complete.  This module itself imports
only numpy and, inside functions, fmpy's model-description reader.

The communication grid is fmpy's: ``t_n = start + n*step``, each step
``t_{n+1} - t_n``; libcosim works in integer nanoseconds (``t_n = n*step_ns/1e9``,
every step exactly ``step_ns/1e9``), so its times and steps can differ from
fmpy's in the last bit.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

#: the C host's source, in the repository (not part of the installed package)
C_HOST_SOURCE = Path(__file__).resolve().parents[3] / "tests" / "c_host" / "fmi2_host.c"

# exit statuses of fmi2_host
C_HOST_OK, C_HOST_USAGE, C_HOST_FMI_ERROR, C_HOST_CHECK_FAILED = 0, 1, 2, 3


class HostError(RuntimeError):
    """A host process failed; carries its exit status and output."""

    def __init__(self, message: str, returncode: int | None = None,
                 stdout: str = "", stderr: str = ""):
        super().__init__(f"{message}\n--- stderr ---\n{stderr[-4000:]}")
        self.returncode = returncode
        self.stdout = stdout
        self.stderr = stderr


@dataclass
class Check:
    """One ``CHECK`` line of the C host's check modes."""
    passed: bool
    detail: str


@dataclass
class HostResult:
    time: np.ndarray
    outputs: dict[str, np.ndarray]
    host: str = ""
    returncode: int = 0
    stdout: str = ""
    stderr: str = ""
    checks: dict[str, Check] = field(default_factory=dict)
    text: str = ""          # the C host's result file (CSV or CHECK lines)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.time if name == "time" else self.outputs[name]


def fmi2_callbacks(log):
    """fmpy ``fmi2CallbackFunctions`` whose logger calls ``log(instance, status, category, message)``.

    The strings are decoded (``instance`` and ``category`` may be empty).  Keep the returned
    object alive as long as the instance (ctypes does not hold it).
    """
    from ctypes import c_void_p  # noqa: PLC0415

    from fmpy import calloc, free  # noqa: PLC0415
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,  # noqa: PLC0415
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

    def logger(env, inst, status, category, message):
        log(inst.decode(errors="replace") if inst else "", int(status),
            category.decode(errors="replace") if category else "",
            message.decode(errors="replace") if message else "")

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    cb.componentEnvironment = c_void_p(None)
    return cb


# ------------------------------------------------------------ environment --
def libpython_path() -> Path:
    """The shared libpython of the running interpreter (sysconfig LIBDIR/LDLIBRARY)."""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    for key in ("LDLIBRARY", "INSTSONAME"):
        name = sysconfig.get_config_var(key) or ""
        p = Path(libdir) / name
        if name and ".so" in name and p.exists():
            return p
    raise RuntimeError(
        "no shared libpython for this interpreter (LIBDIR=%r, LDLIBRARY=%r): a non-Python "
        "host of a pythonfmu FMU needs Python built with --enable-shared"
        % (libdir, sysconfig.get_config_var("LDLIBRARY")))


def site_packages() -> list[str]:
    """purelib and platlib of the running interpreter (a venv's site-packages)."""
    paths = sysconfig.get_paths()
    out: list[str] = []
    for key in ("purelib", "platlib"):
        p = paths.get(key)
        if p and p not in out:
            out.append(p)
    return out


def _pth_paths(site_dirs: Sequence[str]) -> list[str]:
    """Folders named by plain lines of the ``.pth`` files in ``site_dirs``
    (what ``site`` would add; ``import`` lines are not run)."""
    out: list[str] = []
    for d in site_dirs:
        try:
            names = sorted(n for n in os.listdir(d) if n.endswith(".pth"))
        except OSError:
            continue
        for name in names:
            try:
                lines = Path(d, name).read_text().splitlines()
            except (OSError, UnicodeDecodeError):
                continue
            for line in lines:
                line = line.strip()
                if not line or line.startswith(("#", "import ", "import\t")):
                    continue
                p = os.path.join(d, line)
                if os.path.isdir(p) and p not in out:
                    out.append(os.path.normpath(p))
    return out


def fmu_host_env(extra_pythonpath: Sequence[str | os.PathLike] = (),
                 include_pth: bool = False) -> dict[str, str]:
    """Environment variables a non-Python FMI host needs to run this
    interpreter's pythonfmu FMUs on Linux (measured, see tests/c_host/NOTES.md):

    * ``LD_PRELOAD``: libpython (the FMU's .so does not link it; without it
      dlopen fails with ``undefined symbol: _Py_NoneStruct``);
    * ``PYTHONHOME``: the base installation that libpython belongs to
      (``sys.base_prefix``); otherwise the embedded interpreter looks for
      ``python3`` on PATH and takes *its* prefix -- a different installation's
      stdlib (``No module named 'math'``) or, by luck, the right one;
    * ``PYTHONPATH``: this interpreter's site-packages (a venv's), where the
      FMU's runtime dependencies (numpy) are.  The embedded interpreter does
      not process ``.pth`` files of PYTHONPATH entries: editable installs
      (torsionchain itself) stay invisible, which checks that an FMU carries
      its own runtime; ``include_pth`` adds the folders they name after the
      site-packages.  ``extra_pythonpath`` comes last.  An FMU's own
      resources folder is inserted first by pythonfmu, so a bundled copy of a
      module wins over an installed one.

    Never point PYTHONHOME at a venv: it has no stdlib (``Fatal Python error:
    init_fs_encoding``).
    """
    home = sys.base_prefix
    if sys.base_exec_prefix != sys.base_prefix:
        home = f"{sys.base_prefix}{os.pathsep}{sys.base_exec_prefix}"
    paths = site_packages()
    if include_pth:
        paths += [p for p in _pth_paths(paths) if p not in paths]
    paths += [str(p) for p in extra_pythonpath]
    return {
        "LD_PRELOAD": str(libpython_path()),
        "PYTHONHOME": home,
        "PYTHONPATH": os.pathsep.join(paths),
    }


def _merged_env(extra: Mapping[str, str] | None) -> dict[str, str]:
    env = dict(os.environ)
    for key, value in (extra or {}).items():
        old = env.get(key)
        if key == "LD_PRELOAD" and old and value not in old.split():
            env[key] = f"{value} {old}"
        elif key == "PYTHONPATH" and old:
            env[key] = f"{value}{os.pathsep}{old}"
        else:
            env[key] = value
    return env


# ------------------------------------------------------------- FMU files --
def extract_fmu(fmu_path: str | os.PathLike, directory: str | os.PathLike | None = None) -> Path:
    """Extract ``fmu_path`` (a .fmu) into ``directory`` (a new temporary
    folder when None); a folder is returned as it is."""
    fmu_path = Path(fmu_path)
    if fmu_path.is_dir():
        return fmu_path
    from fmpy import extract
    return Path(extract(str(fmu_path), unzipdir=None if directory is None else str(directory)))


def _model_description(fmu_path: str | os.PathLike):
    from fmpy import read_model_description
    return read_model_description(str(fmu_path))


def _real_variables(md) -> dict:
    return {v.name: v for v in md.modelVariables if v.type == "Real"}


def _resolve(md, names: Sequence[str], what: str) -> list[int]:
    reals = _real_variables(md)
    missing = [n for n in names if n not in reals]
    if missing:
        raise KeyError(f"{what}: no Real variable {missing} in {md.modelName} "
                       f"(Real variables: {sorted(reals)})")
    return [reals[n].valueReference for n in names]


def _default_outputs(md) -> list[str]:
    return [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]


# ----------------------------------------------------------------- C host --
def compile_c_host(out_dir: str | os.PathLike, source: str | os.PathLike | None = None,
                   cc: str | None = None) -> Path:
    """``gcc -O2 -o OUT_DIR/fmi2_host fmi2_host.c -ldl``; returns the executable."""
    source = Path(source) if source is not None else C_HOST_SOURCE
    if not source.exists():
        raise FileNotFoundError(f"C host source {source} not found")
    cc = cc or os.environ.get("CC") or "gcc"
    if shutil.which(cc) is None:
        raise FileNotFoundError(f"C compiler {cc!r} not found")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    exe = out_dir / "fmi2_host"
    cmd = [cc, "-O2", "-o", str(exe), str(source), "-ldl"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise HostError(f"compiling the C host failed: {' '.join(cmd)}", proc.returncode,
                        proc.stdout, proc.stderr)
    return exe


def _fmt(x: float) -> str:
    return repr(float(x))


def _input_table_rows(input_table) -> tuple[list[str], np.ndarray]:
    """(names, rows) from an fmpy-style structured array or a mapping with a
    'time' entry; rows[:, 0] is time."""
    if isinstance(input_table, np.ndarray) and input_table.dtype.names:
        names = list(input_table.dtype.names)
        cols = [np.asarray(input_table[n], dtype=float) for n in names]
    else:
        names = list(input_table.keys())
        cols = [np.asarray(input_table[n], dtype=float) for n in names]
    if names[0] != "time":
        raise ValueError("the first column of the input table must be 'time'")
    return names[1:], np.column_stack(cols)


def run_c_host(fmu_path: str | os.PathLike,
               inputs: Mapping[str, float] | None = None,
               outputs: Sequence[str] | None = None,
               stop_time: float = 1.0,
               step_size: float = 1e-3,
               *,
               start_time: float = 0.0,
               parameters: Mapping[str, float] | None = None,
               input_table=None,
               mode: str = "simulate",
               split: int | None = None,
               bad_steps: Sequence[float] | None = None,
               host: str | os.PathLike | None = None,
               workdir: str | os.PathLike | None = None,
               logging: bool = True,
               resource_uri: str | None = None,
               env: Mapping[str, str] | None = None,
               timeout: float = 120.0,
               check: bool = True) -> HostResult:
    """Run ``fmu_path`` (a .fmu or an extracted folder) through the C host.

    ``inputs``: constant real inputs (name -> value), set in initialization
    mode and before every step; ``parameters``: reals set once before
    initialization; ``input_table``: time-varying inputs, an fmpy-style
    structured array (first field 'time') or a mapping, interpolated linearly
    as fmpy does.  ``mode``: 'simulate' (result rows at start and after each
    step) or one of the checks 'state', 'serialize', 'reset', 'badstep' (then
    ``.checks`` holds the C host's verdicts).  ``resource_uri`` overrides
    ``file://<extracted>/resources``.  ``env`` defaults to
    :func:`fmu_host_env`.  With ``check`` a failing run raises
    :class:`HostError` (in check modes only a usage/loading error does).
    """
    md = _model_description(fmu_path)
    if md.coSimulation is None:
        raise ValueError(f"{fmu_path} has no CoSimulation interface")
    inputs = dict(inputs or {})
    parameters = dict(parameters or {})
    outputs = list(outputs) if outputs is not None else _default_outputs(md)
    out_vrs = _resolve(md, outputs, "outputs")
    in_vrs = _resolve(md, list(inputs), "inputs")
    par_vrs = _resolve(md, list(parameters), "parameters")

    own_tmp = None
    if workdir is None:
        own_tmp = tempfile.mkdtemp(prefix="fmi2_host_")
        workdir = own_tmp
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    try:
        fmu_dir = extract_fmu(fmu_path, None if Path(fmu_path).is_dir()
                              else tempfile.mkdtemp(prefix="fmu_", dir=workdir))
        exe = Path(host) if host is not None else compile_c_host(workdir)
        model_id = md.coSimulation.modelIdentifier
        resources = resource_uri or (fmu_dir / "resources").resolve().as_uri()
        cmd = [str(exe), str(fmu_dir), model_id, md.guid, resources,
               "--start", _fmt(start_time), "--stop", _fmt(stop_time), "--step", _fmt(step_size),
               "--mode", mode]
        for vr, value in zip(par_vrs, parameters.values()):
            cmd += ["--set", f"{vr}={_fmt(value)}"]
        for vr, value in zip(in_vrs, inputs.values()):
            cmd += ["--in", f"{vr}={_fmt(value)}"]
        if out_vrs:
            cmd += ["--out", ",".join(str(vr) for vr in out_vrs)]
        if input_table is not None:
            names, rows = _input_table_rows(input_table)
            vrs = _resolve(md, names, "input_table")
            csv = workdir / "inputs.csv"
            with open(csv, "w") as f:
                f.write(",".join(["time"] + [str(vr) for vr in vrs]) + "\n")
                for row in rows:
                    f.write(",".join(_fmt(x) for x in row) + "\n")
            cmd += ["--input-csv", str(csv)]
        if split is not None:
            cmd += ["--split", str(int(split))]
        for h in bad_steps or ():
            cmd += ["--bad-step", _fmt(h)]
        if not logging:
            cmd.append("--no-logging")
        # results in a file: what the FMU's Python prints goes to stdout
        result_file = workdir / f"result_{os.getpid()}_{id(cmd)}.txt"
        cmd += ["--output", str(result_file)]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                              env=_merged_env(fmu_host_env() if env is None else env))
        text = result_file.read_text() if result_file.exists() else ""
    finally:
        if own_tmp is not None:
            shutil.rmtree(own_tmp, ignore_errors=True)

    result = HostResult(time=np.empty(0), outputs={n: np.empty(0) for n in outputs}, host="c",
                        returncode=proc.returncode, stdout=proc.stdout, stderr=proc.stderr,
                        text=text)
    if mode == "simulate":
        if proc.returncode != 0:
            if check:
                raise HostError(f"C host exited with {proc.returncode}", proc.returncode,
                                proc.stdout, proc.stderr)
            return result
        lines = [ln for ln in text.splitlines() if ln.strip()]
        if not lines or not lines[0].startswith("time"):
            raise HostError("C host wrote no CSV header", proc.returncode, proc.stdout, proc.stderr)
        hi = 0
        data = np.array([[float(x) for x in ln.split(",")] for ln in lines[hi + 1:]], dtype=float)
        data = data.reshape(-1, 1 + len(outputs))
        result.time = data[:, 0].copy()
        result.outputs = {n: data[:, 1 + j].copy() for j, n in enumerate(outputs)}
        return result
    for ln in text.splitlines():
        parts = ln.split(" ", 3)
        if len(parts) >= 3 and parts[0] == "CHECK":
            result.checks[parts[1]] = Check(parts[2] == "PASS", parts[3] if len(parts) > 3 else "")
    if check and (proc.returncode not in (C_HOST_OK, C_HOST_CHECK_FAILED) or not result.checks):
        raise HostError(f"C host ({mode}) exited with {proc.returncode}", proc.returncode,
                        proc.stdout, proc.stderr)
    return result


# ------------------------------------------------ Python-hosted runners --
def _run_child(kind: str, spec: dict, timeout: float, env: Mapping[str, str] | None) -> HostResult:
    """Run ``python -m torsionchain.hosts KIND SPEC RESULT`` in a fresh process."""
    with tempfile.TemporaryDirectory(prefix=f"{kind}_run_") as tmp:
        spec_file = Path(tmp) / "spec.json"
        result_file = Path(tmp) / "result.npy"
        spec_file.write_text(json.dumps(spec))
        child_env = dict(os.environ)
        pkg_parent = str(Path(__file__).resolve().parents[2])
        child_env["PYTHONPATH"] = os.pathsep.join(
            [pkg_parent] + ([child_env["PYTHONPATH"]] if child_env.get("PYTHONPATH") else []))
        # libcosim unpacks the FMU under TMPDIR (/tmp/libcosim_<uuid>) and only
        # removes it in destructors that os._exit skips: keep it in our folder
        child_env["TMPDIR"] = tmp
        child_env.update(env or {})
        cmd = [sys.executable, "-m", "torsionchain.hosts", kind, str(spec_file), str(result_file)]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=child_env)
        if proc.returncode != 0 or not result_file.exists():
            raise HostError(f"{kind} run exited with {proc.returncode}", proc.returncode,
                            proc.stdout, proc.stderr)
        rec = np.load(result_file, allow_pickle=False)
    names = [n for n in rec.dtype.names if n != "time"]
    return HostResult(time=np.array(rec["time"], dtype=float),
                      outputs={n: np.array(rec[n], dtype=float) for n in names},
                      host=kind, returncode=proc.returncode, stdout=proc.stdout, stderr=proc.stderr)


def _spec(fmu_path, inputs, outputs, stop_time, step_size, start_time, parameters, input_table):
    md = _model_description(fmu_path)
    outputs = list(outputs) if outputs is not None else _default_outputs(md)
    spec = dict(fmu=str(Path(fmu_path).resolve()), inputs={k: float(v) for k, v in (inputs or {}).items()},
                outputs=outputs, stop_time=float(stop_time), step_size=float(step_size),
                start_time=float(start_time),
                parameters={k: float(v) for k, v in (parameters or {}).items()},
                input_table=None)
    if input_table is not None:
        names, rows = _input_table_rows(input_table)
        spec["input_table"] = dict(names=names, rows=rows.tolist())
    # name checks in the parent, before a process is spent
    _resolve(md, outputs, "outputs")
    _resolve(md, list(spec["inputs"]), "inputs")
    _resolve(md, list(spec["parameters"]), "parameters")
    return spec, md


def run_fmpy(fmu_path: str | os.PathLike,
             inputs: Mapping[str, float] | None = None,
             outputs: Sequence[str] | None = None,
             stop_time: float = 1.0,
             step_size: float = 1e-3,
             *,
             start_time: float = 0.0,
             parameters: Mapping[str, float] | None = None,
             input_table=None,
             timeout: float = 120.0) -> HostResult:
    """``fmpy.simulate_fmu`` (Co-Simulation, ``output_interval = step_size``)
    in a fresh subprocess.  Constant ``inputs`` are a one-row input signal
    (held exactly); ``parameters`` go in as start values."""
    spec, _ = _spec(fmu_path, inputs, outputs, stop_time, step_size, start_time, parameters,
                    input_table)
    return _run_child("fmpy", spec, timeout, None)


def run_libcosim(fmu_path: str | os.PathLike,
                 inputs: Mapping[str, float] | None = None,
                 outputs: Sequence[str] | None = None,
                 stop_time: float = 1.0,
                 step_size: float = 1e-3,
                 *,
                 parameters: Mapping[str, float] | None = None,
                 input_table=None,
                 log_level: str = "WARNING",
                 timeout: float = 120.0) -> HostResult:
    """Run one FMU in libcosimpy 0.0.6 in a fresh subprocess.

    Fixed-step execution from t = 0 (``CosimExecution.from_step_size``, step
    in integer ns: ``step_size`` must be a whole number of nanoseconds);
    ``inputs`` and ``parameters`` are initial values, the inputs also held by
    an override manipulator every step; outputs recorded by a buffered
    time-series observer, one sample after initialization and one per step.
    With ``input_table`` (as for :func:`run_c_host`) the execution is stepped
    one step at a time, the override set before each step to the table
    interpolated at the step's start (fmpy's rule, ``fmpy.simulation.Input``).
    """
    spec, _ = _spec(fmu_path, inputs, outputs, stop_time, step_size, 0.0, parameters,
                    input_table)
    spec["log_level"] = log_level.upper()
    return _run_child("libcosim", spec, timeout, None)


# ------------------------------------------------------- child processes --
def _child_fmpy(spec: dict) -> np.ndarray:
    from fmpy import simulate_fmu
    names = list(spec["inputs"])
    signals = None
    if spec["input_table"] is not None:
        tnames = spec["input_table"]["names"]
        rows = np.array(spec["input_table"]["rows"], dtype=float)
        extra = [n for n in names if n not in tnames]
        dtype = [("time", np.float64)] + [(n, np.float64) for n in tnames + extra]
        signals = np.zeros(rows.shape[0], dtype=dtype)
        signals["time"] = rows[:, 0]
        for j, n in enumerate(tnames):
            signals[n] = rows[:, 1 + j]
        for n in extra:
            signals[n] = spec["inputs"][n]
    elif names:
        # one row: fmpy holds it exactly (no interpolation arithmetic)
        signals = np.zeros(1, dtype=[("time", np.float64)] + [(n, np.float64) for n in names])
        signals["time"] = spec["start_time"]
        for n in names:
            signals[n] = spec["inputs"][n]
    return simulate_fmu(spec["fmu"], fmi_type="CoSimulation", start_time=spec["start_time"],
                        stop_time=spec["stop_time"], output_interval=spec["step_size"],
                        input=signals, output=spec["outputs"], start_values=spec["parameters"])


def _child_libcosim(spec: dict) -> np.ndarray:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    from libcosimpy._internal import get_last_error_message

    log_output_level(CosimLogLevel[spec["log_level"]])
    step_ns = int(round(spec["step_size"] * 1e9))
    if step_ns <= 0 or abs(step_ns * 1e-9 - spec["step_size"]) > 1e-6 * spec["step_size"]:
        raise ValueError(f"step_size {spec['step_size']} is not a whole number of nanoseconds")
    stop_ns = int(round(spec["stop_time"] * 1e9))
    n_steps = -(-stop_ns // step_ns)                     # ceil
    if n_steps < 1:
        raise ValueError("stop_time must be at least one step")

    execution = CosimExecution.from_step_size(step_size=step_ns)
    slave = CosimLocalSlave(fmu_path=spec["fmu"], instance_name="fmu")
    idx = execution.add_local_slave(local_slave=slave)
    if idx < 0:
        raise RuntimeError(f"libcosim refused the FMU: {get_last_error_message()}")
    vr = {v.name.decode(): v.reference for v in execution.slave_variables(idx)}

    table = spec["input_table"]
    if table is not None:
        from fmpy.simulation import Input
        tnames = list(table["names"])
        rows = np.array(table["rows"], dtype=float)
        t_grid, values = rows[:, 0].copy(), rows[:, 1:].T.copy()

        def table_at(t: float) -> list[float]:
            v, _ = Input.interpolate(time=t, t=t_grid, table=values, after_event=True)
            return [float(x) for x in np.ravel(v)]
    else:
        tnames = []

    initial = {**spec["parameters"], **spec["inputs"]}
    if tnames:
        initial.update(zip(tnames, table_at(0.0)))
    for name, value in initial.items():
        if not execution.real_initial_value(idx, vr[name], float(value)):
            raise RuntimeError(f"initial value {name}: {get_last_error_message()}")
    manipulator = None
    if spec["inputs"] or tnames:
        manipulator = CosimManipulator.create_override()
        execution.add_manipulator(manipulator=manipulator)
    if spec["inputs"]:
        names = list(spec["inputs"])
        if not manipulator.slave_real_values(idx, [vr[n] for n in names],
                                             [float(spec["inputs"][n]) for n in names]):
            raise RuntimeError(f"override {names}: {get_last_error_message()}")
    observer = CosimObserver.create_time_series(buffer_size=n_steps + 1)
    execution.add_observer(observer=observer)
    _libcosim_observe(observer, [(name, idx, vr[name]) for name in spec["outputs"]])

    if tnames:
        tvrs = [vr[n] for n in tnames]
        for k in range(n_steps):
            if not manipulator.slave_real_values(idx, tvrs, table_at(k * step_ns / 1e9)):
                raise RuntimeError(f"override {tnames}: {get_last_error_message()}")
            if not execution.step(1):
                raise RuntimeError(f"step {k} failed: {get_last_error_message()}")
    elif not execution.simulate_until(target_time=n_steps * step_ns):
        raise RuntimeError(f"simulate_until failed: {get_last_error_message()}")
    _libcosim_check_end(execution, n_steps * step_ns)

    out = np.zeros(n_steps + 1, dtype=[("time", np.float64)] + [(n, np.float64) for n in spec["outputs"]])
    times_ns = None
    for name in spec["outputs"]:
        tn, out[name] = _libcosim_samples(observer, idx, vr[name], n_steps, name)
        if times_ns is not None and tn != times_ns:
            raise RuntimeError("observer time points differ between variables")
        times_ns = tn
    if times_ns is None:
        times_ns = [k * step_ns for k in range(n_steps + 1)]
    out["time"] = np.array(times_ns, dtype=np.float64) / 1e9   # libcosim's to_double_time_point
    return out


def _libcosim_observe(observer, series, error: type = RuntimeError) -> None:
    """Start a time series on ``observer`` for each real ``(label, slave index, reference)``
    of ``series``; raise ``error`` if libcosim refuses one.  Also used by :mod:`torsionchain.cosim`."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy._internal import get_last_error_message

    for label, idx, ref in series:
        if not observer.start_time_series(idx, ref, CosimVariableType.REAL):
            raise error(f"observe {label}: {get_last_error_message()}")


def _libcosim_check_end(execution, end_ns: int, error: type = RuntimeError) -> None:
    """Raise ``error`` unless ``execution`` ended without error at ``end_ns`` (ns)."""
    from libcosimpy._internal import get_last_error_message

    status = execution.status()
    if status.error_code != 0 or status.current_time != end_ns:
        raise error(f"execution ended at {status.current_time} ns with error "
                    f"{status.error_code}: {get_last_error_message()}")


def _libcosim_samples(observer, idx: int, ref: int, n_steps: int, label: str,
                      error: type = RuntimeError) -> tuple[list, list]:
    """``(times_ns, values)`` of one real recorded by a libcosim time-series observer, steps 0..n_steps.

    Raises ``error`` (its message starting with ``label``) when the observer's steps are not
    0..n_steps.  Also used by :mod:`torsionchain.cosim`.
    """
    # libcosimpy 0.0.6 trims its arrays by counting zero step numbers, which
    # also drops the sample of step 0: fetch step 0 and steps 1..N apart.
    t0, s0, v0 = observer.time_series_real_samples(idx, ref, from_step=0, sample_count=2)
    t1, s1, v1 = observer.time_series_real_samples(idx, ref, from_step=1, sample_count=n_steps)
    steps = list(s0[:1]) + list(s1)
    if steps != list(range(n_steps + 1)):
        raise error(f"{label}: observer returned steps {steps[:5]}...{steps[-3:]} for 0..{n_steps}")
    return list(t0[:1]) + list(t1), list(v0[:1]) + list(v1)


def _child_main(argv: Sequence[str]) -> int:
    kind, spec_file, result_file = argv
    spec = json.loads(Path(spec_file).read_text())
    rec = {"fmpy": _child_fmpy, "libcosim": _child_libcosim}[kind](spec)
    arr = np.zeros(len(rec), dtype=[("time", np.float64)] + [(n, np.float64) for n in spec["outputs"]])
    for n in arr.dtype.names:
        arr[n] = rec[n]
    tmp = result_file + ".tmp.npy"
    np.save(tmp, arr, allow_pickle=False)
    os.replace(tmp, result_file)
    return 0


def _run_child_main(child_main, argv: Sequence[str]):
    """Run ``child_main(argv)`` and end the process with ``os._exit`` (its status; 1 and the
    traceback on stderr if it raises).  Also the child entry of :mod:`torsionchain.cosim`.

    A process that loaded an FMU ends with os._exit after flushing: pythonfmu finalizes its
    interpreter at process exit, which can abort (glibc, signal 6) after the results are complete.
    """
    code = 1
    try:
        code = child_main(argv)
    except BaseException:
        import traceback
        traceback.print_exc()
        code = 1
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


if __name__ == "__main__":
    _run_child_main(_child_main, sys.argv[1:])
