"""Native (C) builds of the user's own train FMUs: ``<Name>_Torque.fmu``, ``<Name>_FixedEnd.fmu``.

The same C code as ``GearTrainTorque``/``GearTrainFixedEnd`` (``chain_fmu.c``: the torque-driven free
chain, eq 11, and the chain with prescribed rotor motion, eqs 13-14, stepped exactly); only the
generated variable table ``sources/tc_model_def.c`` differs: the number of bodies, the kind of each
link (shaft or mesh), every variable's role and index (body, link, state entry), its start value (the
train's value) and the accurate range of each parameter (``params.RANGES``, with the FMU's own names
in the messages: ``c_stage1 = 1e+30: outside the accurate range ...``).

The model description is the pythonfmu train FMU's
(:func:`torsionchain.fmu.description.model_description_xml` of its model) with what the native build adds
(:func:`torsionchain.native.description.describe`: ModelExchange, the states' derivatives as locals
after the pythonfmu variables, ``<SourceFiles>``, ``canInterpolateInputs``); ``extra/`` holds the
pythonfmu train FMU's closed-form reference results
(:func:`torsionchain.fmu.train_build.train_reference_files`).

* :func:`build_native_train` -- a TOML train file to ``<out_dir>/<Name>_Torque.fmu`` and ``_FixedEnd.fmu``;
* :func:`build_native_spec` -- the same from a :class:`~torsionchain.fmu.spec.TrainSpec`;
* :func:`build_native_train_for_cli` -- ``(paths, note)`` for ``torsionchain build --params``;
* :func:`native_train_description`, :func:`train_table` -- the description, sources and table.
"""
from __future__ import annotations

from .build import toolchain_note, write_native_fmu
from .description import CHAIN_KIND, chain_table, describe
from .toolchain import NativeBuildError, find_compiler, fmi_headers_dir

__all__ = ["MAX_NATIVE_BODIES", "train_table", "native_train_description", "build_native_spec", "build_fmi3_spec",
           "build_native_train", "build_native_train_for_cli"]

#: the C chain code's Model Exchange buffers hold 512 states: 256 bodies (torque model, 2 N states)
MAX_NATIVE_BODIES = 256


def _check_size(spec) -> None:
    if spec.n_bodies > MAX_NATIVE_BODIES:
        raise NativeBuildError(f"{spec.name}: {spec.n_bodies} bodies; the native FMUs take at most "
                               f"{MAX_NATIVE_BODIES}")


def train_table(spec, variant: str, base_xml: str) -> dict:
    """The variable table (as :func:`torsionchain.native.description.model_table`) of ``spec``'s
    ``variant`` FMU from its pythonfmu description ``base_xml``: the roles the chain model's variables
    carry (:func:`torsionchain.fmu.spec.chain_variables`), a variable without one raises
    :class:`NativeBuildError`."""
    return chain_table(_model_class(spec, variant), base_xml)


def _model_class(spec, variant: str):
    from ..fmu.model import make_models  # noqa: PLC0415

    if variant not in CHAIN_KIND:
        raise NativeBuildError(f"variant {variant!r}: must be one of {tuple(CHAIN_KIND)}")
    _check_size(spec)
    return make_models(spec)[variant]


def native_train_description(spec, variant: str) -> tuple:
    """``(xml_text, sources)``: the native ``<Name>_<variant>`` FMU's modelDescription.xml (the
    pythonfmu train FMU's plus ModelExchange, derivatives and SourceFiles) and its ``sources/``."""
    from ..fmu.description import model_description_xml  # noqa: PLC0415

    model = _model_class(spec, variant)   # size checked before the pythonfmu description (its dependency probe)
    base = model_description_xml(model)
    return describe(model.kind, base, chain_table(model, base))


def build_native_spec(spec, out_dir, cc: str | None = None, validate: bool = True) -> list:
    """Build ``<out_dir>/<spec.name>_Torque.fmu`` and ``_FixedEnd.fmu`` (compiled with
    ``-Wall -Wextra -Werror``, validated with fmpy, each moved into place atomically); their paths."""
    from ..fmu.train_build import train_reference_files  # noqa: PLC0415

    _check_size(spec)
    cc = cc or find_compiler()
    if cc is None:
        raise NativeBuildError("no C compiler found (set CC, or install gcc); native FMUs not built")
    fmi_headers_dir()
    paths = []
    for variant in ("Torque", "FixedEnd"):
        xml, sources = native_train_description(spec, variant)
        paths.append(write_native_fmu(f"{spec.name}_{variant}", xml, sources,
                                      train_reference_files(spec, variant), out_dir, cc=cc, validate=validate))
    return paths


def build_fmi3_spec(spec, out_dir, validate: bool = True, platforms=None) -> list:
    """The FMI 3.0 native FMUs of a train (``<out_dir>/<spec.name>_Torque.fmu``, ``_FixedEnd.fmu``):
    the FMI 2.0 native description and sources rewritten by :func:`~torsionchain.native.fmi3.write_fmi3_fmu`,
    the same reference results in ``extra/``; their paths."""
    from ..fmu.train_build import train_reference_files  # noqa: PLC0415
    from .fmi3 import write_fmi3_fmu  # noqa: PLC0415

    _check_size(spec)
    if find_compiler() is None:
        raise NativeBuildError("no C compiler found (set CC, or install gcc); native FMUs not built")
    fmi_headers_dir()
    return [write_fmi3_fmu(f"{spec.name}_{variant}", *native_train_description(spec, variant),
                           dict(train_reference_files(spec, variant)), out_dir, platforms=platforms,
                           validate=validate)
            for variant in ("Torque", "FixedEnd")]


def build_native_train(toml_path, name: str | None = None, out_dir="build/native", validate: bool = True) -> list:
    """Native builds of the train FMUs of ``toml_path`` (the FMU base name: ``name``, else the file's
    ``train.name``, else its stem, as :func:`torsionchain.fmu.train_build.build_train_fmus`).

    Returns ``[<out_dir>/<Name>_Torque.fmu, <out_dir>/<Name>_FixedEnd.fmu]``.  A bad file or name
    raises :class:`~torsionchain.params.ParameterError` (one line naming the field); no compiler,
    no FMI headers or a compile error :class:`NativeBuildError`.
    """
    from ..fmu.train_build import spec_from_file  # noqa: PLC0415

    return build_native_spec(spec_from_file(toml_path, name), out_dir, validate=validate)


def build_native_train_for_cli(toml_path, name, out_dir, validate: bool = True) -> tuple:
    """``(paths, note)`` for ``torsionchain build --params``: the native train FMUs in ``out_dir``, or
    ``[]`` and a one-line note (no C compiler, no fmpy headers, more bodies than the C code takes)."""
    from ..fmu.train_build import spec_from_file  # noqa: PLC0415

    note = toolchain_note()
    if note:
        return [], note
    spec = spec_from_file(toml_path, name)
    if spec.n_bodies > MAX_NATIVE_BODIES:
        return [], (f"{spec.n_bodies} bodies: the native FMUs take at most {MAX_NATIVE_BODIES}; "
                    "native FMUs not built")
    from .build import platform_note  # noqa: PLC0415

    paths = build_native_spec(spec, out_dir, validate=validate)
    return paths, "\n".join(platform_note(p) for p in paths)
