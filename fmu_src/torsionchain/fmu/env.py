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

__all__ = ["fmu_env", "format_exports"]


def fmu_env() -> dict:
    """Environment variables (name -> value) a non-Python host needs for this interpreter.

    Keys: ``LD_PRELOAD`` (libpython), ``PYTHONHOME`` and ``PYTHONPATH``; measured and explained in
    :func:`torsionchain.hosts.fmu_host_env`, which this returns.  Merge them into the host's
    environment (prepend to an existing ``LD_PRELOAD``/``PYTHONPATH``).  Raises RuntimeError if
    numpy, which the FMUs need, is not importable here.
    """
    try:
        import numpy  # noqa: F401, PLC0415
    except ImportError:
        raise RuntimeError("numpy is not installed in this interpreter; the FMUs need it") from None
    from ..hosts import fmu_host_env  # noqa: PLC0415

    return fmu_host_env()


def format_exports(env: dict | None = None) -> str:
    """``export NAME='value'`` lines for a POSIX shell."""
    env = fmu_env() if env is None else env
    return "".join(f"export {k}='{v}'\n" for k, v in env.items())
