"""What every host needs from an FMU file: extraction, the model description, names to value references.

Also :class:`HostError` (a failed host run), :func:`run_spec`, the JSON run description the
fresh-process runners (:mod:`.fmpy_runner`, :mod:`.libcosim`) hand to their child, and
:func:`archive_bytes`, the zip of an FMU or SSP archive with regular-file modes.  fmpy is
imported inside functions only.
"""
from __future__ import annotations

import io
import os
import stat
import time
import zipfile
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from .isolated import IsolatedError

__all__ = ["HostError", "extract_fmu", "model_description", "resolve", "default_outputs",
           "input_table_rows", "run_spec", "archive_bytes", "entry_mode", "zip_entry"]


class HostError(IsolatedError):
    """A host process failed; carries its exit status and output (``returncode``, ``stdout``, ``stderr``)."""

    def __init__(self, message: str, returncode: int | None = None, stdout: str = "", stderr: str = ""):
        super().__init__(f"{message}\n--- stderr ---\n{stderr[-4000:]}", returncode, stdout, stderr)

    @classmethod
    def from_isolated(cls, err: IsolatedError, what: str) -> "HostError":
        return cls(f"{what} exited with {err.returncode}", err.returncode, err.stdout, err.stderr)


def entry_mode(name: str) -> int:
    """The permission bits of an archive entry: 0755 for a program or library under ``binaries/``,
    0644 for every other file (what unzip gives them, and what a packaging tool expects)."""
    return 0o755 if name.startswith("binaries/") else 0o644


def zip_entry(name: str, date_time=None) -> zipfile.ZipInfo:
    """A deflated archive entry ``name`` made on Unix (so that unzip and Python's zipfile apply its
    mode): a regular file (``S_IFREG``) with the mode of :func:`entry_mode`, or for a name ending in
    ``/`` a folder 0755 (with the MS-DOS directory flag 0x10); ``date_time`` default now (local)."""
    info = zipfile.ZipInfo(name, date_time=time.localtime(time.time())[:6] if date_time is None else date_time)
    info.compress_type = zipfile.ZIP_DEFLATED
    info.create_system = 3                                       # Unix: external_attr holds st_mode
    if name.endswith("/"):
        info.external_attr = (stat.S_IFDIR | 0o755) << 16 | 0x10
    else:
        info.external_attr = (stat.S_IFREG | entry_mode(name)) << 16
    return info


def archive_bytes(members: dict) -> bytes:
    """The deflated zip of ``members`` (``{name: bytes}``, in that order), each entry a
    :func:`zip_entry` stamped with the current local time (as ``writestr``)."""
    buf = io.BytesIO()
    now = time.localtime(time.time())[:6]
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            z.writestr(zip_entry(name, now), data)
    return buf.getvalue()


def extract_fmu(fmu_path: str | os.PathLike, directory: str | os.PathLike | None = None) -> Path:
    """Extract ``fmu_path`` (a .fmu) into ``directory`` (a new temporary
    folder when None); a folder is returned as it is."""
    fmu_path = Path(fmu_path)
    if fmu_path.is_dir():
        return fmu_path
    from fmpy import extract  # noqa: PLC0415
    return Path(extract(str(fmu_path), unzipdir=None if directory is None else str(directory)))


def model_description(fmu_path: str | os.PathLike):
    """fmpy's ``ModelDescription`` of a .fmu or an extracted folder."""
    from fmpy import read_model_description  # noqa: PLC0415
    return read_model_description(str(fmu_path))


def resolve(md, names: Sequence[str], what: str, types: tuple = ("Real",)) -> list[int]:
    """Value references of the variables ``names`` of the ``types`` (default: Reals); ``KeyError``
    naming ``what`` and the missing ones."""
    known = {v.name: v for v in md.modelVariables if v.type in types}
    missing = [n for n in names if n not in known]
    if missing:
        kind = "/".join(types)
        raise KeyError(f"{what}: no {kind} variable {missing} in {md.modelName} "
                       f"({kind} variables: {sorted(known)})")
    return [known[n].valueReference for n in names]


def default_outputs(md) -> list[str]:
    """The Real outputs of the model, in model-description order."""
    return [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]


def input_table_rows(input_table) -> tuple[list[str], np.ndarray]:
    """``(names, rows)`` from an fmpy-style structured array or a mapping whose first key is
    ``'time'``; ``rows[:, 0]`` is time, the names are those of the other columns."""
    if isinstance(input_table, np.ndarray) and input_table.dtype.names:
        names = list(input_table.dtype.names)
    else:
        names = list(input_table.keys())
    if names[0] != "time":
        raise ValueError("the first column of the input table must be 'time'")
    return names[1:], np.column_stack([np.asarray(input_table[n], dtype=float) for n in names])


def run_spec(fmu_path, inputs: Mapping[str, float] | None, outputs: Sequence[str] | None,
             stop_time: float, step_size: float, start_time: float,
             parameters: Mapping[str, float] | None, input_table) -> dict:
    """The JSON-able run description of a fresh-process runner; names are checked here, in the
    parent, before a process is spent.  ``outputs=None`` means all Real outputs."""
    md = model_description(fmu_path)
    outputs = list(outputs) if outputs is not None else default_outputs(md)
    spec = dict(fmu=str(Path(fmu_path).resolve()), inputs={k: float(v) for k, v in (inputs or {}).items()},
                outputs=outputs, stop_time=float(stop_time), step_size=float(step_size),
                start_time=float(start_time),
                parameters={k: float(v) for k, v in (parameters or {}).items()},
                input_table=None)
    if input_table is not None:
        names, rows = input_table_rows(input_table)
        spec["input_table"] = dict(names=names, rows=rows.tolist())
    resolve(md, outputs, "outputs", ("Real", "Integer"))     # fmpy records both
    resolve(md, list(spec["inputs"]), "inputs")
    resolve(md, list(spec["parameters"]), "parameters")
    return spec
