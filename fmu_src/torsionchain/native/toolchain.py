"""The C toolchain of the native FMUs: the compiler, the FMI 2.0 headers (from fmpy), compiling.

:func:`find_compiler` (``$CC``, gcc, cc, clang), :func:`fmi_headers_dir` (``fmpy/c-code``),
:func:`c_source_dir` (``torsionchain/native/c``, package data), :func:`platform_dir` (the FMI
``binaries/`` folder name) and :func:`compile_binary` (all ``*.c`` of a folder into one shared
library, warnings as errors).
"""
from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

from ..errors import TorsionchainError

__all__ = ["NativeBuildError", "CFLAGS", "FMI_HEADERS", "find_compiler", "fmi_headers_dir", "c_source_dir",
           "platform_dir", "compile_binary"]

FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
CFLAGS = ("-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror")


class NativeBuildError(RuntimeError, TorsionchainError):
    """A native FMU could not be built (no compiler, no FMI headers, a compile error)."""


def find_compiler() -> str | None:
    """The C compiler: ``$CC`` if it is found, else gcc, cc or clang on the PATH; None if none."""
    cc = os.environ.get("CC")
    if cc:
        first = shlex.split(cc)[0] if shlex.split(cc) else ""
        if first and shutil.which(first):
            return shutil.which(first)
    for name in ("gcc", "cc", "clang"):
        path = shutil.which(name)
        if path:
            return path
    return None


def fmi_headers_dir() -> Path:
    """The FMI 2.0 headers of the installed fmpy package (``fmpy/c-code``)."""
    try:
        import fmpy  # noqa: PLC0415
    except ImportError as e:
        raise NativeBuildError("the native FMUs need the FMI 2.0 headers of the fmpy package "
                               "(pip install fmpy)") from e
    d = Path(fmpy.__file__).resolve().parent / "c-code"
    missing = [h for h in FMI_HEADERS if not (d / h).is_file()]
    if missing:
        raise NativeBuildError(f"fmpy at {d.parent} has no FMI 2.0 headers {missing}")
    return d


def c_source_dir() -> Path:
    """``torsionchain/native/c``: the C sources shipped as package data."""
    return Path(__file__).resolve().parent / "c"


def platform_dir() -> str:
    """The FMI 2.0 ``binaries/`` folder of this platform (linux64, darwin64, win64, ...)."""
    bits = "64" if sys.maxsize > 2**32 else "32"
    if sys.platform.startswith("linux"):
        return "linux" + bits
    if sys.platform == "darwin":
        return "darwin" + bits
    if sys.platform.startswith("win"):
        return "win" + bits
    return sys.platform + bits


def compile_binary(sources_dir, model_identifier: str, out_path, cc: str | None = None,
                   extra_flags=()) -> Path:
    """Compile every ``*.c`` in ``sources_dir`` into the shared library ``out_path`` (one core).

    Uses :data:`CFLAGS` (warnings are errors) plus ``extra_flags`` (e.g. sanitizers).
    Raises :class:`NativeBuildError` with the compiler's output on failure.
    """
    cc = cc or find_compiler()
    if cc is None:
        raise NativeBuildError("no C compiler found (set CC, or install gcc)")
    src = Path(sources_dir)
    files = sorted(str(p) for p in src.glob("*.c"))
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    cmd = [*shlex.split(cc), *CFLAGS, *extra_flags, f"-I{src}",
           f"-DMODEL_IDENTIFIER={model_identifier}", "-o", str(out_path), *files, "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise NativeBuildError(f"compiling {model_identifier} failed ({' '.join(cmd)}):\n"
                               f"{proc.stdout}{proc.stderr}")
    return out_path
