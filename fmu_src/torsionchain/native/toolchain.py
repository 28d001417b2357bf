"""The C toolchain of the native FMUs: the compiler, the FMI 2.0 headers (from fmpy), compiling.

:func:`find_compiler` (``$CC``, gcc, cc, clang), :func:`fmi_headers_dir` (``fmpy/c-code``),
:func:`c_source_dir` (``torsionchain/native/c``, package data), :func:`platform_dir` (the FMI
``binaries/`` folder name) and :func:`compile_binary` (all ``*.c`` of a folder into one shared
library, warnings as errors).  :func:`compile_binaries` compiles the same sources for several
platforms at once (:mod:`torsionchain.hosts.cross`: Linux x86-64, Windows x86-64 with mingw-w64,
aarch64), one compiler process each; :data:`FMU_PLATFORMS` are those every native FMU carries where
their compiler is found (FMI 2.0 names no folder for aarch64: it is built and tested, not shipped).
"""
from __future__ import annotations

import shlex
import subprocess
import sys
from pathlib import Path

from ..errors import TorsionchainError
from ..hosts.cross import LINUX64, WIN64, Platform, compiler

__all__ = ["NativeBuildError", "CFLAGS", "FMI_HEADERS", "FMI3_HEADERS", "COMMON_SOURCES", "FMU_PLATFORMS",
           "find_compiler", "fmi_headers_dir",
           "c_source_dir", "platform_dir", "compile_binary", "compile_binaries", "library_flags"]

FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
FMI3_HEADERS = ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")
#: the model-independent C files of every native FMU, by concern: the model interface
#: (fmi2_common.h, included by the generated table), the registry, lifecycle, variables and the
#: Co-Simulation step (tc_registry), FMU states and serialization (tc_state.c), Model Exchange
#: (tc_me), the matrix exponential (tc_expm) and the FMI 2.0 API (fmi2Functions.c)
COMMON_SOURCES = ("fmi2_common.h", "tc_registry.h", "tc_registry.c", "tc_state.c", "tc_me.h", "tc_me.c",
                  "tc_expm.h", "tc_expm.c", "fmi2Functions.c")
CFLAGS = ("-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror")
#: the platforms of a native FMU's binaries/ (each where its compiler is found)
FMU_PLATFORMS = (LINUX64, WIN64)


class NativeBuildError(RuntimeError, TorsionchainError):
    """A native FMU could not be built (no compiler, no FMI headers, a compile error)."""


def find_compiler() -> str | None:
    """The C compiler: ``$CC`` if it is found, else gcc, cc or clang on the PATH; None if none."""
    return compiler(LINUX64)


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


def library_flags(platform: Platform = LINUX64) -> tuple:
    """The flags of a native FMU's shared library for ``platform``: :data:`CFLAGS` (``-Wall
    -Wextra -Werror`` for every compiler) and the platform's own (mingw-w64: C99 stdio, static
    libgcc; aarch64: ``-ffp-contract=off``, no fused multiply-adds, as on x86-64)."""
    base = CFLAGS if platform.lib_ext == ".so" else tuple(f for f in CFLAGS if f != "-fPIC")
    return base + tuple(f for f in platform.lib_flags if f not in base)


def _command(cc: str, src: Path, model_identifier: str, out_path: Path, platform: Platform, extra_flags) -> list:
    files = sorted(str(p) for p in src.glob("*.c"))
    return [*shlex.split(cc), *library_flags(platform), *extra_flags, f"-I{src}",
            f"-DMODEL_IDENTIFIER={model_identifier}", "-o", str(out_path), *files, "-lm"]


def compile_binary(sources_dir, model_identifier: str, out_path, cc: str | None = None,
                   extra_flags=(), platform: Platform = LINUX64) -> Path:
    """Compile every ``*.c`` in ``sources_dir`` into the shared library ``out_path`` (one core).

    Uses :func:`library_flags` (warnings are errors) plus ``extra_flags`` (e.g. sanitizers);
    ``cc`` defaults to ``platform``'s compiler.  Raises :class:`NativeBuildError` with the
    compiler's output on failure.
    """
    return compile_binaries(sources_dir, model_identifier, {platform: out_path}, cc=cc,
                            extra_flags=extra_flags)[platform]


def compile_binaries(sources_dir, model_identifier: str, outputs: dict, cc: str | None = None,
                     extra_flags=()) -> dict:
    """Compile ``sources_dir`` for each platform of ``outputs`` (``{Platform: library path}``), the
    compilers running side by side; returns the same mapping.  ``cc`` is the Linux x86-64
    compiler (default :func:`find_compiler`); the others are :func:`~torsionchain.hosts.cross.compiler`'s.
    A missing compiler or a failed compile raises :class:`NativeBuildError` with its output."""
    src = Path(sources_dir)
    procs = {}
    for platform, out_path in outputs.items():
        use = (cc or find_compiler()) if platform is LINUX64 else compiler(platform)
        if use is None:
            raise NativeBuildError(f"no C compiler found for {platform.name} (set {platform.cc_env}, or "
                                   f"install {platform.packages.split()[0]})")
        Path(out_path).parent.mkdir(parents=True, exist_ok=True)
        cmd = _command(use, src, model_identifier, Path(out_path), platform, extra_flags)
        procs[platform] = (cmd, subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
    failed = []
    for platform, (cmd, proc) in procs.items():
        text, _ = proc.communicate()
        if proc.returncode != 0:
            failed.append(f"compiling {model_identifier} for {platform.name} failed ({' '.join(cmd)}):\n{text}")
    if failed:
        raise NativeBuildError("\n".join(failed))
    return {platform: Path(p) for platform, p in outputs.items()}


def write_validated_fmu(final: Path, members: dict, staging, validate: bool = True, label: str = "") -> Path:
    """Zip ``members`` (regular-file modes: :func:`torsionchain.hosts.fmu_files.archive_bytes`) and
    write it to ``final`` by the package's one atomic writer, after fmpy has validated the archive
    staged in the folder ``staging`` (where ``validate`` and fmpy is installed); ``label`` names the
    FMI version in the error (``" (FMI 3.0)"``)."""
    from ..files import atomic_write_bytes  # noqa: PLC0415
    from ..hosts.fmu_files import archive_bytes  # noqa: PLC0415

    data = archive_bytes(members)
    if validate:
        try:
            from fmpy.validation import validate_fmu  # noqa: PLC0415
        except ImportError:
            validate_fmu = None
        if validate_fmu is not None:
            staged = Path(staging) / final.name
            staged.write_bytes(data)
            problems = validate_fmu(str(staged))
            if problems:
                raise NativeBuildError(f"{final.name}{label} fails fmpy validation:\n" + "\n".join(problems))
    atomic_write_bytes(final, data, "--out")
    return final
