"""Build the native (C) FMUs: :func:`build_native` (the CLI calls it for ``build/native/``).

Layout of each FMU::

    modelDescription.xml            the pythonfmu FMU's description (same variables, value
                                    references, units, start, min/max, ModelStructure,
                                    DefaultExperiment), plus ModelExchange, the state
                                    derivatives der(...) (locals, after the pythonfmu variables),
                                    <SourceFiles> in both interfaces, canInterpolateInputs="true"
                                    (chain models: first-order hold)
    sources/                        the C code (torsionchain/native/c), the generated variable
                                    table tc_model_def.c and the FMI 2.0 headers from fmpy
    binaries/linux64/<model>.so     compiled here with -O2 -fPIC -shared -Wall -Wextra -Werror
    binaries/win64/<model>.dll      the same sources and flags with mingw-w64 (x86_64-w64-mingw32-gcc),
                                    where it is installed (the compilers run side by side)
    extra/org.fmi-standard.fmi-ls-ref/  the pythonfmu FMU's reference results (closed form)

Every zip entry is a regular file with mode 0644, the binaries 0755
(:func:`torsionchain.hosts.fmu_files.archive_bytes`).  :func:`platform_note` is the one line
per FMU ``torsionchain build`` prints: the platforms it carries, those skipped and why.

The variable table gives every variable a role (tc_chain.h): the C code knows no names and no
number of bodies.  The GUID is derived from the sources and the table, so it changes exactly
when the code or the interface does.  Each FMU is written into place by the package's one atomic
writer (:func:`torsionchain.files.atomic_write_bytes`).
"""
from __future__ import annotations

import tempfile
import zipfile
from pathlib import Path
from xml.etree.ElementTree import fromstring

from ..hosts.cross import LINUX64, compiler, missing
from .description import NATIVE_MODELS, model_table, native_description
from .toolchain import (CFLAGS, FMU_PLATFORMS, NativeBuildError, c_source_dir, compile_binaries,
                        compile_binary, find_compiler, fmi_headers_dir, platform_dir, write_validated_fmu)

__all__ = ["NATIVE_MODELS", "NativeBuildError", "build_native", "build_native_for_cli", "build_one", "build_fmi3_one",
           "write_native_fmu", "toolchain_note", "fmu_platforms", "platform_note", "binary_member",
           "find_compiler", "fmi_headers_dir", "c_source_dir", "compile_binary", "native_description",
           "model_table", "reference_files", "CFLAGS"]

LS_REF_DIR = "extra/org.fmi-standard.fmi-ls-ref"
# ----------------------------------------------------------------------------- reference results
def reference_files(model: str, output_names=None) -> dict:
    """``{zip path: bytes}`` of ``extra/``: the same reference results as the pythonfmu FMU of
    ``model`` (:func:`torsionchain.fmu.build.reference_files`; ``output_names`` is not needed)."""
    from ..fmu.build import reference_files as pythonfmu_reference_files  # noqa: PLC0415

    return dict(pythonfmu_reference_files(model))


# ----------------------------------------------------------------------------- build
def fmu_platforms() -> tuple:
    """The platforms (:data:`~.toolchain.FMU_PLATFORMS`) whose compiler is found here."""
    return tuple(p for p in FMU_PLATFORMS if p is LINUX64 or compiler(p) is not None)


def binary_member(platform, model: str) -> str:
    """The zip path of ``model``'s shared library for ``platform`` (``binaries/win64/<id>.dll``)."""
    folder = platform_dir() if platform is LINUX64 else platform.fmi2_dir
    return f"binaries/{folder}/{model}{platform.lib_ext}"


def platform_note(fmu) -> str:
    """One line: the FMU's name, the platforms its ``binaries/`` carries, and those of
    :data:`~.toolchain.FMU_PLATFORMS` it lacks with the reason (the missing compiler)."""
    with zipfile.ZipFile(fmu) as z:
        have = sorted({n.split("/")[1] for n in z.namelist() if n.startswith("binaries/") and n.count("/") >= 2})
    skipped = [f"{p.fmi2_dir} skipped ({missing(p) or 'not built'})" for p in FMU_PLATFORMS
               if p.fmi2_dir not in have and not (p is LINUX64 and platform_dir() in have)]
    return f"{Path(fmu).name}: binaries for {', '.join(have) or 'no platform'}" + \
        "".join(f"; {s}" for s in skipped)


def build_one(model: str, out_dir, cc: str | None = None, validate: bool = True, extra_flags=(),
              platforms=None) -> Path:
    """Build ``<out_dir>/<model>.fmu`` (see the module docstring); return its path.

    ``extra_flags`` go to the compiler (``-DTC_NULL_STEP``: the bench's FMU whose step does nothing);
    ``platforms``: the binaries built (default :func:`fmu_platforms`).
    """
    xml, sources = native_description(model)
    outputs = [sv.get("name") for sv in fromstring(xml.encode()).find("ModelVariables")
               if sv.get("causality") == "output"]
    return write_native_fmu(model, xml, sources, reference_files(model, outputs), out_dir, cc=cc,
                            validate=validate, extra_flags=extra_flags, platforms=platforms)


def write_native_fmu(model: str, xml: str, sources: dict, extra: dict, out_dir, cc: str | None = None,
                     validate: bool = True, extra_flags=(), platforms=None) -> Path:
    """Compile ``sources`` and write ``<out_dir>/<model>.fmu``: ``xml``, ``sources/``, a binary for
    each of ``platforms`` (default :func:`fmu_platforms`: linux64, and win64 where mingw-w64 is
    found) and the ``extra`` files (``{zip path: bytes}``); validated with fmpy, moved into place
    atomically."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    platforms = fmu_platforms() if platforms is None else tuple(platforms)
    with tempfile.TemporaryDirectory(prefix="tc-native-") as tmp:
        src = Path(tmp) / "sources"
        src.mkdir()
        for name, data in sources.items():
            (src / name).write_bytes(data)
        libs = compile_binaries(src, model, {p: Path(tmp) / p.name / f"{model}{p.lib_ext}" for p in platforms},
                                cc=cc, extra_flags=extra_flags)
        members = {"modelDescription.xml": xml.encode()}
        members.update({f"sources/{n}": d for n, d in sorted(sources.items())})
        members.update({binary_member(p, model): lib.read_bytes() for p, lib in libs.items()})
        members.update(extra)
        return write_validated_fmu(out / f"{model}.fmu", members, tmp, validate)


def build_native(out_dir, models=None, validate: bool = True, cc: str | None = None) -> list:
    """Build the native FMUs ``models`` (default :data:`NATIVE_MODELS`) into ``out_dir``.

    Returns the paths written.  Raises :class:`NativeBuildError` when no C compiler or no FMI
    headers are found (the CLI checks :func:`find_compiler` first and says so in one line).
    """
    models = list(NATIVE_MODELS if models is None else models)
    unknown = [m for m in models if m not in NATIVE_MODELS]
    if unknown:
        raise NativeBuildError(f"no native FMU {unknown} (have {', '.join(NATIVE_MODELS)})")
    cc = cc or find_compiler()
    if cc is None:
        raise NativeBuildError("no C compiler found (set CC, or install gcc); native FMUs not built")
    fmi_headers_dir()
    return [build_one(m, out_dir, cc=cc, validate=validate) for m in models]


def build_fmi3_one(model: str, out_dir, validate: bool = True, platforms=None) -> Path:
    """The FMI 3.0 native FMU of ``model`` in ``out_dir`` (``build/fmi3``): :mod:`.fmi3`, the same
    C model and core as :func:`build_one`'s with the FMI 3.0 API; binaries for x86_64-linux and,
    where their compilers are found, x86_64-windows and aarch64-linux."""
    from .fmi3 import build_fmi3  # noqa: PLC0415

    return build_fmi3(out_dir, models=[model], validate=validate, platforms=platforms)[0]


def toolchain_note() -> str | None:
    """The one-line note of ``torsionchain build`` when native FMUs cannot be built here (no C
    compiler, no fmpy headers); None when they can."""
    if find_compiler() is None:
        return "no C compiler found (set CC or install gcc): native FMUs not built"
    try:
        fmi_headers_dir()
    except NativeBuildError as e:
        return f"{e}: native FMUs not built"
    return None


def build_native_for_cli(out_dir, models=None, validate: bool = True) -> tuple:
    """``(paths, note)`` for ``torsionchain build``: the native FMUs built into ``out_dir`` (the CLI
    passes ``build/native``) and a note of one :func:`platform_note` line per FMU, or ``[]`` and a
    one-line note when there is no C compiler or no fmpy headers (the pythonfmu FMUs are built
    anyway and the command exits 0).  A compile or validation failure still raises
    :class:`NativeBuildError`."""
    note = toolchain_note()
    if note:
        return [], note
    paths = build_native(out_dir, models=models, validate=validate)
    return paths, "\n".join(platform_note(p) for p in paths)
