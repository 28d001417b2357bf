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
    binaries/<platform>/<model>.so  compiled here with -O2 -fPIC -shared -Wall -Wextra -Werror
    extra/org.fmi-standard.fmi-ls-ref/  the pythonfmu FMU's reference results (closed form)

The variable table gives every variable a role (tc_chain.h): the C code knows no names and no
number of bodies.  The GUID is derived from the sources and the table, so it changes exactly
when the code or the interface does.  Each FMU is written into place by the package's one atomic
writer (:func:`torsionchain.files.atomic_write_bytes`).
"""
from __future__ import annotations

import io
import tempfile
import zipfile
from pathlib import Path
from xml.etree.ElementTree import fromstring

from .description import NATIVE_MODELS, model_table, native_description
from .toolchain import (CFLAGS, NativeBuildError, c_source_dir, compile_binary, find_compiler,
                        fmi_headers_dir, platform_dir)

__all__ = ["NATIVE_MODELS", "NativeBuildError", "build_native", "build_native_for_cli", "build_one",
           "write_native_fmu", "toolchain_note",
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
def _write_fmu(path: Path, members: dict) -> None:
    """The zip of ``members`` written to ``path`` by the package's one atomic writer (usual mode,
    through symlinks: :func:`torsionchain.files.atomic_write_bytes`)."""
    from ..files import atomic_write_bytes  # noqa: PLC0415

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            z.writestr(name, data)
    atomic_write_bytes(path, buf.getvalue(), "--out")


def build_one(model: str, out_dir, cc: str | None = None, validate: bool = True, extra_flags=()) -> Path:
    """Build ``<out_dir>/<model>.fmu`` (see the module docstring); return its path.

    ``extra_flags`` go to the compiler (``-DTC_NULL_STEP``: the bench's FMU whose step does nothing).
    """
    xml, sources = native_description(model)
    outputs = [sv.get("name") for sv in fromstring(xml.encode()).find("ModelVariables")
               if sv.get("causality") == "output"]
    return write_native_fmu(model, xml, sources, reference_files(model, outputs), out_dir, cc=cc,
                            validate=validate, extra_flags=extra_flags)


def write_native_fmu(model: str, xml: str, sources: dict, extra: dict, out_dir, cc: str | None = None,
                     validate: bool = True, extra_flags=()) -> Path:
    """Compile ``sources`` and write ``<out_dir>/<model>.fmu``: ``xml``, ``sources/``, the binary and
    the ``extra`` files (``{zip path: bytes}``); validated with fmpy, moved into place atomically."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="tc-native-") as tmp:
        src = Path(tmp) / "sources"
        src.mkdir()
        for name, data in sources.items():
            (src / name).write_bytes(data)
        lib = compile_binary(src, model, Path(tmp) / f"{model}.so", cc=cc, extra_flags=extra_flags)
        members = {"modelDescription.xml": xml.encode()}
        members.update({f"sources/{n}": d for n, d in sorted(sources.items())})
        members[f"binaries/{platform_dir()}/{model}.so"] = lib.read_bytes()
        members.update(extra)
        final = out / f"{model}.fmu"
        if validate:
            staged = Path(tmp) / f"{model}.fmu"
            with zipfile.ZipFile(staged, "w", zipfile.ZIP_DEFLATED) as z:
                for name, data in members.items():
                    z.writestr(name, data)
            _validate(staged)
        _write_fmu(final, members)
    return final


def _validate(fmu: Path) -> None:
    try:
        from fmpy.validation import validate_fmu  # noqa: PLC0415
    except ImportError:
        return
    problems = validate_fmu(str(fmu))
    if problems:
        raise NativeBuildError(f"{fmu.name} fails fmpy validation:\n" + "\n".join(problems))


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
    passes ``build/native``), or ``[]`` and a one-line note when there is no C compiler or no fmpy
    headers (the pythonfmu FMUs are built anyway and the command exits 0).  A compile or
    validation failure still raises :class:`NativeBuildError`."""
    note = toolchain_note()
    if note:
        return [], note
    return build_native(out_dir, models=models, validate=validate), None
