"""Native FMI 2.0 FMUs written in C: the same models as the pythonfmu FMUs, nothing to install.

Each native FMU offers Co-Simulation (exact steps, zero- or first-order hold) and Model
Exchange in one binary, carries its C sources under ``sources/`` and a
``binaries/linux64/<model>.so`` compiled at build time, and has exactly the pythonfmu FMU's
interface (names, value references, units, start values, ModelStructure, DefaultExperiment).

The chain FMUs (four-mass and trains) have the backlash and friction links
(``c/tc_links.c``: the exact piecewise stepping of :mod:`torsionchain.nonlinear` in C; in Model
Exchange as event indicators); with every link parameter 0 they are the linear FMUs bit for bit.

* :func:`build_native` -- build the FMUs into a folder (``build/native`` for the CLI);
* :func:`find_compiler` -- the C compiler used (``$CC``, gcc, cc, clang), or None;
* :func:`native_description` -- the native FMU's modelDescription.xml text and its sources;
* :func:`build_native_train` -- the native builds of a user's train FMUs (``<Name>_Torque.fmu``,
  ``<Name>_FixedEnd.fmu``) from its TOML file; :func:`build_native_train_for_cli`;
* :func:`build_native_for_cli` -- ``(paths, note)`` for ``torsionchain build`` (a note, no error,
  without a compiler); :func:`native_fmu` -- ``build/native/<model>.fmu``;
* :mod:`.bench` -- step costs in a C harness and through fmpy (``bench_native``);
* :mod:`.runners` -- child-process functions driving an FMU through fmpy (for ``run_isolated``).

The C code lives in ``torsionchain/native/c/`` (package data); the FMI 2.0 headers are taken
from the installed fmpy package at build time.  Importing this package compiles nothing.
"""
from .build import (NATIVE_MODELS, NativeBuildError, build_native, build_native_for_cli, c_source_dir,
                    compile_binary, find_compiler, fmi_headers_dir, native_description)
from .train import build_fmi3_spec, build_native_spec, build_native_train, build_native_train_for_cli

__all__ = ["NATIVE_MODELS", "NativeBuildError", "build_native", "build_native_for_cli", "c_source_dir",
           "compile_binary", "find_compiler", "fmi_headers_dir", "native_description", "native_fmu",
           "build_native_train", "build_native_spec", "build_fmi3_spec", "build_native_train_for_cli"]


def native_fmu(model: str, build_dir="build"):
    """Path of the native FMU ``model`` in a build folder: ``<build_dir>/native/<model>.fmu``
    (what ``torsionchain cosim --native`` and ``sweep --evaluator fmu --native`` load)."""
    from pathlib import Path  # noqa: PLC0415

    return Path(build_dir) / "native" / f"{model}.fmu"
