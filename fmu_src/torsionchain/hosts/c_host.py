"""The C host: a plain C99 FMI 2.0 Co-Simulation host that dlopens an FMU's shared library.

Its source, ``c/fmi2_host.c``, is package data (read with :mod:`importlib.resources`, so an
installed wheel needs no checkout); :func:`compile_c_host` builds it with the system C compiler,
:func:`run_c_host` runs it on one FMU.  A pythonfmu FMU embeds CPython, so the host process gets
:func:`~torsionchain.hosts.env.fmu_host_env` (see ``tests/c_host/NOTES.md``).  Besides
simulating, the host has check modes that print ``CHECK name PASS|FAIL detail`` lines (the
comment at the top of the C file lists them).

The same source compiles for the platforms of :mod:`.cross` (``platform=``): for Windows with
mingw-w64, run under wine, it loads the FMU's ``binaries/win64/<id>.dll``; for aarch64, run under
qemu, the library named with ``--binary`` (FMI 2.0 has no folder for it).  The ``resume`` mode
continues from a serialized state written by another run (``--load-state``, ``--split``).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from importlib import resources
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from ..timeresp import TimeResponse
from .cross import LINUX64, Platform, compiler, prepare, run_env, run_prefix
from .env import fmu_host_env, merged_env
from .fmu_files import HostError, default_outputs, extract_fmu, input_table_rows, model_description, resolve
from .isolated import safe_tempdir

__all__ = ["compile_c_host", "run_c_host", "c_host_source",
           "C_HOST_OK", "C_HOST_USAGE", "C_HOST_FMI_ERROR", "C_HOST_CHECK_FAILED"]

# exit statuses of fmi2_host
C_HOST_OK, C_HOST_USAGE, C_HOST_FMI_ERROR, C_HOST_CHECK_FAILED = 0, 1, 2, 3
#: the modes that write result rows (CSV); the others write CHECK lines
CSV_MODES = ("simulate", "resume")


def c_host_source() -> str:
    """The text of the C host's source, ``torsionchain/hosts/c/fmi2_host.c`` (package data)."""
    return resources.files(__package__).joinpath("c", "fmi2_host.c").read_text(encoding="utf-8")


def compile_c_host(out_dir: str | os.PathLike, source: str | os.PathLike | None = None,
                   cc: str | None = None, platform: Platform = LINUX64) -> Path:
    """``cc -O2 -o OUT_DIR/fmi2_host fmi2_host.c -ldl``; returns the executable.

    ``source`` defaults to the packaged source (copied into ``out_dir`` first); ``cc`` to
    ``$CC`` or ``gcc``.  ``platform`` (:mod:`.cross`) cross-compiles it: ``fmi2_host.exe`` with
    mingw-w64 (:data:`~.cross.WIN64`), or for aarch64 (:data:`~.cross.AARCH64`), with the
    platform's compiler unless ``cc`` names one.
    """
    if platform is LINUX64:
        cc = cc or os.environ.get("CC") or "gcc"
    else:
        cc = cc or compiler(platform) or platform.cc[0]
    if shutil.which(cc) is None:
        raise FileNotFoundError(f"C compiler {cc!r} not found")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if source is None:
        source = out_dir / "fmi2_host.c"
        source.write_text(c_host_source(), encoding="utf-8")
    source = Path(source)
    if not source.exists():
        raise FileNotFoundError(f"C host source {source} not found")
    suffix = "" if platform is LINUX64 else f"_{platform.name}"
    # absolute: a relative "fmi2_host" would be looked up on PATH
    exe = (out_dir / f"fmi2_host{suffix}{platform.exe_ext}").resolve()
    cmd = [cc, "-O2", *platform.host_flags, "-o", str(exe), str(source), *platform.host_libs]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise HostError(f"compiling the C host failed: {' '.join(cmd)}", proc.returncode,
                        proc.stdout, proc.stderr)
    return exe


def _fmt(x: float) -> str:
    return repr(float(x))


def _command(exe, fmu_dir: Path, md, workdir: Path, *, vrs: dict, values: dict, input_table,
             start_time, stop_time, step_size, mode, split, bad_steps, logging, resource_uri,
             extra_args) -> list[str]:
    """The host's command line (``vrs``/``values``: value references and values of
    ``"set"``, ``"in"``, ``"out"``); an input table goes to ``workdir/inputs.csv``."""
    resources_uri = resource_uri or (fmu_dir / "resources").resolve().as_uri()
    cmd = [str(exe), str(fmu_dir), md.coSimulation.modelIdentifier, md.guid, resources_uri,
           "--start", _fmt(start_time), "--stop", _fmt(stop_time), "--step", _fmt(step_size), "--mode", mode]
    for opt in ("set", "in"):
        for vr, value in zip(vrs[opt], values[opt]):
            cmd += [f"--{opt}", f"{vr}={_fmt(value)}"]
    if vrs["out"]:
        cmd += ["--out", ",".join(str(vr) for vr in vrs["out"])]
    if input_table is not None:
        names, rows = input_table_rows(input_table)
        csv = workdir / "inputs.csv"
        with open(csv, "w") as f:
            f.write(",".join(["time"] + [str(vr) for vr in resolve(md, names, "input_table")]) + "\n")
            for row in rows:
                f.write(",".join(_fmt(x) for x in row) + "\n")
        cmd += ["--input-csv", str(csv)]
    if split is not None:
        cmd += ["--split", str(int(split))]
    for h in bad_steps or ():
        cmd += ["--bad-step", _fmt(h)]
    if not logging:
        cmd.append("--no-logging")
    return cmd + [str(a) for a in extra_args]


def _parse(text: str, outputs: list[str], mode: str, info: dict) -> TimeResponse:
    """The result file: CSV rows (simulate) or ``CHECK``/``VALUE`` lines into ``info``."""
    checks, values, rows = {}, {}, []
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if mode in CSV_MODES:
        rows = [[float(x) for x in ln.split(",")] for ln in lines[1:]]       # after the header
        lines = []
    for ln in lines:
        parts = ln.split(" ", 3)
        if len(parts) >= 3 and parts[0] == "CHECK":
            checks[parts[1]] = {"passed": parts[2] == "PASS", "detail": parts[3] if len(parts) > 3 else ""}
        elif len(parts) == 3 and parts[0] == "VALUE":
            values[parts[1]] = float(parts[2])
    info.update(checks=checks, values=values)
    data = np.array(rows, dtype=float).reshape(-1, 1 + len(outputs))
    return TimeResponse(data[:, 0], data[:, 1:] if outputs else None, outputs or None,
                        title=f"{info['fmu']} in the C host ({mode})", info=info)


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
               extra_args: Sequence[str] = (),
               host: str | os.PathLike | None = None,
               workdir: str | os.PathLike | None = None,
               logging: bool = True,
               resource_uri: str | None = None,
               env: Mapping[str, str] | None = None,
               timeout: float = 120.0,
               check: bool = True,
               platform: Platform = LINUX64) -> TimeResponse:
    """Run ``fmu_path`` (a .fmu or an extracted folder) through the C host.

    ``inputs``: constant real inputs (name -> value), set in initialization mode and before
    every step; ``parameters``: reals set once before initialization; ``input_table``:
    time-varying inputs, an fmpy-style structured array (first field 'time') or a mapping,
    interpolated linearly as fmpy does.  ``mode``: 'simulate' (result rows at start and after
    each step) or one of the check modes ('state', 'serialize', 'reset', 'badstep', and the
    fault modes of ``tests/c_host/NOTES.md``); ``extra_args`` are appended to the command line.
    ``resource_uri`` overrides ``file://<extracted>/resources``; ``env`` defaults to
    :func:`~torsionchain.hosts.env.fmu_host_env`; ``host`` is a compiled host (default: compile
    one into the work folder).  ``platform`` (:mod:`.cross`): the host is that platform's program,
    run under its runner (wine, qemu) with its environment (``env`` defaults to none besides it:
    a pythonfmu FMU's Linux interpreter cannot serve it); mode ``resume`` writes rows as simulate.

    Returns
    -------
    TimeResponse
        The rows (simulate; empty otherwise or after a failure); ``info``: ``host = "c"``,
        ``returncode``, ``stdout``, ``stderr``, ``text`` (the result file), ``checks``
        ``{name: {"passed": bool, "detail": str}}``, ``values`` (``VALUE`` lines).  With ``check``
        a failing run raises :class:`HostError` (in check modes only a usage/loading error does).
    """
    md = model_description(fmu_path)
    if md.coSimulation is None:
        raise ValueError(f"{fmu_path} has no CoSimulation interface")
    inputs, parameters = dict(inputs or {}), dict(parameters or {})
    outputs = list(outputs) if outputs is not None else default_outputs(md)
    vrs = {"out": resolve(md, outputs, "outputs"), "in": resolve(md, list(inputs), "inputs"),
           "set": resolve(md, list(parameters), "parameters")}
    with safe_tempdir("fmi2_host_") as own_tmp:
        work = Path(workdir if workdir is not None else own_tmp)
        work.mkdir(parents=True, exist_ok=True)
        fmu_dir = extract_fmu(fmu_path, None if Path(fmu_path).is_dir() else tempfile.mkdtemp(prefix="fmu_", dir=work))
        exe = Path(host) if host is not None else compile_c_host(work, platform=platform)
        cmd = run_prefix(platform) + _command(exe, fmu_dir, md, work, vrs=vrs, values={"in": inputs.values(), "set": parameters.values()},
                       input_table=input_table, start_time=start_time, stop_time=stop_time, step_size=step_size,
                       mode=mode, split=split, bad_steps=bad_steps, logging=logging, resource_uri=resource_uri,
                       extra_args=extra_args)
        # results in a file: what the FMU's Python prints goes to stdout
        result_file = Path(tempfile.mkstemp(prefix="result_", suffix=".txt", dir=work)[1])
        env = (fmu_host_env() if platform is LINUX64 else {}) if env is None else env
        prepare(platform)
        proc = subprocess.run(cmd + ["--output", str(result_file)], capture_output=True, text=True,
                              timeout=timeout, env=merged_env({**run_env(platform), **env}))
        text = result_file.read_text()
    info = dict(host="c", fmu=Path(fmu_path).name, mode=mode, returncode=proc.returncode,
                stdout=proc.stdout, stderr=proc.stderr, text=text)
    failed = proc.returncode != C_HOST_OK
    if mode in CSV_MODES and failed:
        text = ""
    elif mode in CSV_MODES and not text.lstrip().startswith("time"):
        raise HostError("C host wrote no CSV header", proc.returncode, proc.stdout, proc.stderr)
    res = _parse(text, outputs, mode, info)
    if mode not in CSV_MODES:
        failed = proc.returncode not in (C_HOST_OK, C_HOST_CHECK_FAILED) or not res.info["checks"]
    if check and failed:
        what = "C host" if mode in CSV_MODES else f"C host ({mode})"
        raise HostError(f"{what} exited with {proc.returncode}", proc.returncode, proc.stdout, proc.stderr)
    return res
