"""What a non-Python host needs to run the pythonfmu FMUs with the current interpreter.

A pythonfmu 0.7.0 FMU is a small C++ library that embeds CPython but does not
link ``libpython`` (it resolves the Python C API at load time) and starts a fresh
interpreter when the host has none.  A C/C++ master (or libcosim) therefore needs:

* ``LD_PRELOAD`` -- the shared ``libpython`` of this interpreter (Linux), so the
  FMU's symbols resolve;
* ``PYTHONHOME`` -- this interpreter's base prefix, so the embedded interpreter
  finds the standard library;
* ``PYTHONPATH`` -- the site-packages directory that holds numpy (in a virtual
  environment the embedded interpreter does not know about the venv).  Entries
  of ``PYTHONPATH`` are plain path entries: ``.pth`` files there (such as an
  editable install of torsionchain) are *not* processed, so the FMUs use their
  bundled runtime, as they must.

Python hosts (fmpy, PyFMI) need none of this: the FMU runs in the host's
interpreter.
"""
from __future__ import annotations

import os
import site
import sys
import sysconfig
from pathlib import Path

__all__ = ["fmu_env", "format_exports"]


def _libpython() -> str | None:
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return None
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    for name in (sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")):
        if name:
            p = Path(libdir) / name
            if p.exists():
                return str(p)
    return None


def _numpy_dir() -> str | None:
    try:
        import numpy  # noqa: PLC0415
    except ImportError:
        return None
    return str(Path(numpy.__file__).resolve().parents[1])


def fmu_env() -> dict:
    """Environment variables (name -> value) a non-Python host needs for this interpreter.

    Keys: ``PYTHONHOME`` and ``PYTHONPATH`` always; ``LD_PRELOAD`` on Linux when this
    interpreter has a shared libpython.  Merge them into the host's environment (prepend
    to an existing ``LD_PRELOAD``/``PYTHONPATH`` if the host needs its own entries).
    Raises RuntimeError if numpy, which the FMUs need, is not importable here.
    """
    np_dir = _numpy_dir()
    if np_dir is None:
        raise RuntimeError("numpy is not installed in this interpreter; the FMUs need it")
    paths = [np_dir]
    for p in site.getsitepackages():
        if p not in paths and os.path.isdir(p):
            paths.append(p)
    home = sys.base_prefix
    if sys.base_exec_prefix != sys.base_prefix:
        home = f"{sys.base_prefix}{os.pathsep}{sys.base_exec_prefix}"
    env = {"PYTHONHOME": home, "PYTHONPATH": os.pathsep.join(paths)}
    lib = _libpython()
    if sys.platform.startswith("linux") and lib:
        env["LD_PRELOAD"] = lib
    return env


def format_exports(env: dict | None = None) -> str:
    """``export NAME='value'`` lines for a POSIX shell."""
    env = fmu_env() if env is None else env
    return "".join(f"export {k}='{v}'\n" for k, v in env.items())
