"""Build the pythonfmu FMUs: ``python -m torsionchain.fmu.build [--out DIR] [--models NAME ...]``.

One builder for every model (:data:`FMU_MODELS`): ``GearTrainTorque``, ``GearTrainFixedEnd``
(:func:`build_all`, the default of the command line), ``DCServoMotor``, ``InductionMotor``
(:func:`build_motor_fmus`), ``ServoDrive``; :func:`build_all_with_motors` builds the five.  Each is pythonfmu
0.7.0's ``FmuBuilder`` with ``needsExecutionTool=False`` (pythonfmu's ``--no-external-tool``)
and the capability flags of :data:`torsionchain.fmu.description.CO_SIMULATION`.

Layout of each FMU (besides what pythonfmu adds: ``binaries/``, ``resources/pythonfmu/``)::

    modelDescription.xml                      units, min/max, ModelStructure (see .description)
    resources/<model>_<hash>.py               entry module pythonfmu imports by name
    resources/_tc_rt_<hash>/                  the bundled runtime (:data:`RUNTIME_CORE`, :data:`RUNTIME_FMU`)
    resources/requirements.txt                numpy only
    extra/org.fmi-standard.fmi-ls-ref/        fmi-ls-manifest.xml, <model>_out.csv, <model>_in.csv
                                              (every model; computed by .reference)

pythonfmu imports the entry module *by name* and every FMU in a process shares one
interpreter, so both names carry ``<hash>``, the SHA-256 (12 hex digits) of the
bundled sources: an FMU never picks up a ``torsionchain`` (or another build of
itself) found elsewhere on ``sys.path``, and a rebuilt FMU with changed code gets new
module names instead of silently running the old ones.  The GUID is derived from
the same hash.

The FMUs are built in a temporary directory inside ``out_dir`` and moved into place
with :func:`torsionchain.files.atomic_write_bytes` (atomic, usual mode), then validated with fmpy when it is installed.
"""
from __future__ import annotations

import argparse
import ast
import hashlib
import shutil
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

from ..files import atomic_write_bytes
from ..hosts.fmu_files import zip_entry
from .reference import LS_REF_DIR, manifest_xml
from .reference import reference_files as _reference_files

__all__ = ["build", "build_jobs", "EntryJob", "model_job", "entry_script", "build_all", "build_motor_fmus", "build_all_with_motors", "runtime_sources",
           "runtime_hash", "motor_runtime_hash", "entry_module_name", "main", "FMU_MODELS", "FMU_NAMES",
           "MOTOR_FMU_NAMES", "CONTROLLER_FMU_NAMES", "LS_REF_DIR", "REQUIREMENTS", "manifest", "reference_files"]

_PKG_DIR = Path(__file__).resolve().parents[1]          # .../torsionchain
#: the core modules and the ``fmu/`` modules every FMU carries (one runtime, one hash, for every FMU)
RUNTIME_CORE = ("errors.py", "params.py", "chain.py", "linalg.py", "timeresp.py", "stepper.py", "presets.py", "profiles.py", "motor.py",
                "nonlinear/links.py", "nonlinear/model.py", "nonlinear/stepper.py")
RUNTIME_FMU = ("variables.py", "lifecycle.py", "links.py", "four_mass.py", "spec.py", "model.py", "motor_model.py",
               "servo_model.py", "slave.py", "description.py")
#: the gear-train FMUs :func:`build_all` makes, in order
FMU_NAMES = ("GearTrainTorque", "GearTrainFixedEnd")
#: the motor FMUs :func:`build_motor_fmus` makes, in order
MOTOR_FMU_NAMES = ("DCServoMotor", "InductionMotor")
#: the controller FMUs (the servo drive's sampled cascade controller), built with the others
CONTROLLER_FMU_NAMES = ("ServoDrive",)
#: every model the builder knows -> the slave base (in ``fmu/slave.py``) its entry class derives from
FMU_MODELS = {m: f"{m}Base" for m in FMU_NAMES + MOTOR_FMU_NAMES + CONTROLLER_FMU_NAMES}
REQUIREMENTS = "numpy>=1.24\n"
#: absolute imports the bundled runtime may use (anything else would not be in the FMU)
_ALLOWED_IMPORTS = {"__future__", "abc", "numpy", "math", "dataclasses", "typing", "json", "hashlib",
                    "importlib", "uuid", "datetime", "xml", "weakref", "sys", "warnings", "pythonfmu",
                    "ctypes"}


def runtime_sources() -> dict:
    """``{relative path: bytes}`` of the modules bundled into the FMUs."""
    return _collect_sources(RUNTIME_CORE, RUNTIME_FMU)


def motor_runtime_hash() -> str:
    """The runtime hash of the motor FMUs: since every FMU carries the same runtime, the
    gear-train FMUs' ``runtime_hash(runtime_sources())``."""
    return runtime_hash(runtime_sources())


def entry_module_name(model: str, digest: str) -> str:
    """``resources/<model>_<hash>.py`` inside the FMU: tells which runtime a built FMU carries."""
    return f"resources/{model.lower()}_{digest}.py"


def _collect_sources(core: tuple, fmu: tuple) -> dict:
    """``{relative path: bytes}`` of the package modules ``core`` and the ``fmu/`` modules ``fmu``,
    their imports checked (:func:`_check_imports`)."""
    src = {name: (_PKG_DIR / name).read_bytes() for name in core}
    src.update({f"fmu/{name}": (_PKG_DIR / "fmu" / name).read_bytes() for name in fmu})
    for rel, data in src.items():
        _check_imports(rel, data, set(src))
    return src


def _check_imports(rel: str, data: bytes, bundled: set):
    """Fail the build if a bundled module imports something the FMU does not carry."""
    tree = ast.parse(data, filename=rel)
    pkg_parts = rel.split("/")[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            absolute = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            absolute = [node.module or ""]
        elif isinstance(node, ast.ImportFrom):
            up = node.level - 1
            if up > len(pkg_parts):
                raise RuntimeError(f"{rel}: relative import beyond the package")
            base = pkg_parts[:len(pkg_parts) - up]
            if node.module:
                target = "/".join(base + node.module.split(".")) + ".py"
                if target not in bundled:
                    raise RuntimeError(f"{rel}: imports {'.' * node.level}{node.module}, which is not bundled")
            else:
                for a in node.names:
                    if a.name not in ("__version__", "RUNTIME_HASH") and \
                            "/".join(base + [a.name]) + ".py" not in bundled:
                        raise RuntimeError(f"{rel}: imports {a.name} from its package, which is not bundled")
            continue
        else:
            continue
        for m in absolute:
            if m.split(".")[0] not in _ALLOWED_IMPORTS:
                raise RuntimeError(f"{rel}: imports {m!r}, which the FMU runtime does not provide")


def runtime_hash(sources: dict) -> str:
    """SHA-256 (12 hex digits) of the runtime ``sources`` and the requirements."""
    h = hashlib.sha256()
    for rel in sorted(sources):
        h.update(rel.encode() + b"\0" + sources[rel] + b"\0")
    h.update(REQUIREMENTS.encode())
    return h.hexdigest()[:12]


def _write_runtime(dest: Path, sources: dict, digest: str) -> Path:
    """Write the runtime package ``_tc_rt_<digest>`` with ``sources`` into ``dest``."""
    from .. import __version__  # noqa: PLC0415

    pkg = dest / f"_tc_rt_{digest}"
    (pkg / "fmu").mkdir(parents=True)
    (pkg / "__init__.py").write_text(
        f'"""torsionchain {__version__} FMU runtime (bundled copy, content hash {digest}).\n\n'
        "Generated by torsionchain.fmu.build: " + ", ".join(sorted(sources)) + ".\n"
        'Imports numpy only (plus pythonfmu for the slaves)."""\n\n'
        f'__version__ = "{__version__}"\nRUNTIME_HASH = "{digest}"\n')
    (pkg / "fmu" / "__init__.py").write_text('"""FMU runtime (bundled)."""\n')
    (pkg / "nonlinear").mkdir()
    (pkg / "nonlinear" / "__init__.py").write_text('"""Backlash and friction: the stepper (bundled)."""\n')
    for rel, data in sources.items():
        (pkg / rel).write_bytes(data)
    return pkg


@dataclass(frozen=True)
class EntryJob:
    """One FMU for :func:`build_jobs`: what its entry module holds besides the common lines.

    Attributes
    ----------
    model : str
        The FMU's model name (its entry class and ``modelIdentifier``).
    base : str
        The entry class's base, an expression over the bundled slave module ``_slave``.
    extra : dict
        ``{zip path: bytes}`` added under ``extra/`` (the reference results).
    key : str
        Hashed with the runtime hash into the entry module's name (a train's spec digest; ``""``:
        the runtime hash alone).
    preamble : str
        Lines of the entry module before its class (a train's ``SPEC`` literal).
    doc : str
        The entry class's docstring (``{pkg}`` in it: the bundled runtime package's name).
    """

    model: str
    base: str
    extra: dict
    key: str = ""
    preamble: str = ""
    doc: str = ""

    def module_digest(self, digest: str) -> str:
        """The hash in the entry module's name: the runtime's, or that of runtime and :attr:`key`."""
        return hashlib.sha256(f"{digest}/{self.key}".encode()).hexdigest()[:12] if self.key else digest


def model_job(model: str) -> EntryJob:
    """The :class:`EntryJob` of a model of :data:`FMU_MODELS` (its slave base, its reference files)."""
    base = FMU_MODELS[model]
    return EntryJob(model, f"_slave.{base}", reference_files(model),
                    doc=f"{model}: see {{pkg}}.fmu.slave.{base}.")


def entry_script(job: EntryJob, pkg: str, digest: str) -> str:
    """Source of ``job``'s entry module: ``class <model>`` derived from ``job.base`` of ``<pkg>.fmu.slave``."""
    return (f'"""Entry module of the {job.model} FMU (generated by torsionchain.fmu.build, runtime {digest})."""\n'
            f"from {pkg}.fmu import slave as _slave\n\n"
            + job.preamble +
            "# pythonfmu 0.7.0 (findClass) releases this module's __dict__ once per fmi2Instantiate\n"
            "# without owning a reference; these references (and one more per instance, taken by the\n"
            "# slave) keep it alive.\n"
            "_DICT_PINS = [globals()] * 4\n\n"
            + RERUN_GUARD.format(cls=job.model) +
            f"    class {job.model}({job.base}):\n"
            f'        """{job.doc.replace("{pkg}", pkg)}"""\n')


#: the entry modules' class statement, guarded: pythonfmu 0.7.0 runs the entry module again at every
#: fmi2Instantiate and never releases the classes it finds there (findClass keeps the list of each
#: one's ``__mro__``); on a rerun the name is bound to the class made at import (a module holds no
#: other class, so only that one's list is kept)
RERUN_GUARD = ("# pythonfmu 0.7.0 runs this file again at every fmi2Instantiate and keeps every class it\n"
               "# finds here: a rerun names the class made at import instead of making one more.\n"
               "if {cls!r} in globals():\n"
               "    {cls} = _slave.entry_root(globals()[{cls!r}])\n"
               "else:\n")


def manifest(model: str) -> str:
    """The fmi-ls-manifest.xml of ``model``'s ``extra/`` reference results: the output and the input
    CSV, each saying how it is to be read (:func:`torsionchain.fmu.reference.manifest_xml`)."""
    return manifest_xml(model)


def reference_files(model: str) -> dict:
    """``{zip path: bytes}``: the ``extra/`` reference results of ``model`` (any of :data:`FMU_MODELS`; computed
    independently of the FMU, see :mod:`.reference`) with their manifest."""
    return _reference_files(model)


def _entry(name: str, like: zipfile.ZipInfo | None = None) -> zipfile.ZipInfo:
    """A deflated zip entry named ``name`` with the usual modes
    (:func:`torsionchain.hosts.fmu_files.zip_entry`), dated as ``like`` (else 1980-01-01)."""
    return zip_entry(name, like.date_time if like is not None else (1980, 1, 1, 0, 0, 0))


def _finish_zip(raw: Path, final: Path, extra: dict):
    """Copy pythonfmu's (stored) zip deflated, every entry with the usual modes (pythonfmu copies the
    build folder's, 0600 for its own files), and add the reference files."""
    with zipfile.ZipFile(raw) as zin, zipfile.ZipFile(final, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            zout.writestr(_entry(info.filename, info), zin.read(info.filename))
        for name, data in extra.items():
            zout.writestr(_entry(name), data)


def build(models, out_dir="build", validate: bool = True) -> list:
    """Build the FMUs ``models`` (names of :data:`FMU_MODELS`, in order) into ``out_dir``; return their paths
    (:func:`build_jobs` of their :func:`model_job`)."""
    models = list(models)
    unknown = [m for m in models if m not in FMU_MODELS]
    if unknown:
        raise ValueError(f"unknown FMU model(s) {unknown}; known: {tuple(FMU_MODELS)}")
    return build_jobs([model_job(m) for m in models], out_dir, validate)


def build_jobs(jobs, out_dir="build", validate: bool = True) -> list:
    """Build the FMUs of ``jobs`` (:class:`EntryJob`, in order) into ``out_dir``; return their paths.
    Every pythonfmu FMU of the package (the registered models, the trains of :mod:`.train_build`) is
    built here.

    Every FMU carries the same runtime (:func:`runtime_sources`; its hash names the modules).  The
    FMUs are built in a temporary directory inside ``out_dir``, validated with fmpy (when installed
    and ``validate``) and then each written into place by :func:`torsionchain.files.atomic_write_bytes`.
    """
    jobs = list(jobs)
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    sources = runtime_sources()
    digest = runtime_hash(sources)
    staging = Path(tempfile.mkdtemp(prefix=".tc-fmu-build-", dir=out))
    saved_path, saved_modules = list(sys.path), set(sys.modules)
    try:
        done = [_build_one(job, staging, sources, digest, validate) for job in jobs]
        paths = []
        for f in done:            # one writer for every result file: modes, links, devices as everywhere
            paths.append(atomic_write_bytes(out / f.name, f.read_bytes(), "--out"))
        return paths
    finally:
        # pythonfmu imported the runtime and the entry modules to call to_xml: forget them
        sys.path[:] = saved_path
        prefixes = ("_tc_rt_",) + tuple(job.model.lower() for job in jobs)
        for name in set(sys.modules) - saved_modules:
            if name.startswith(prefixes):
                sys.modules.pop(name, None)
        shutil.rmtree(staging, ignore_errors=True)


def _build_one(job: EntryJob, staging: Path, sources: dict, digest: str, validate: bool) -> Path:
    """Build ``<model>.fmu`` of ``job`` in ``staging`` (its runtime written there once); return its path."""
    src = staging / "src"
    pkg = src / f"_tc_rt_{digest}"
    if not pkg.exists():
        src.mkdir(exist_ok=True)
        _write_runtime(src, sources, digest)
        (src / "requirements.txt").write_text(REQUIREMENTS)
    script = src / f"{job.model.lower()}_{job.module_digest(digest)}.py"
    script.write_text(entry_script(job, pkg.name, digest))
    return package_fmu(script, job.model, staging, [pkg, src / "requirements.txt"], job.extra, validate)


def package_fmu(script: Path, model: str, staging: Path, project_files, extra_files, validate: bool) -> Path:
    """pythonfmu's build of the entry ``script`` (with its capability flags), the ``extra/``
    ``extra_files`` added and fmpy's validation: ``staging/<model>.fmu`` (for :func:`build_jobs`)."""
    from pythonfmu import FmuBuilder  # noqa: PLC0415

    raw = FmuBuilder.build_FMU(
        script, dest=staging / "raw" / f"{model}.fmu", project_files=list(project_files),
        needsExecutionTool=False, canHandleVariableCommunicationStepSize=True,
        canInterpolateInputs=False, canBeInstantiatedOnlyOncePerProcess=False,
        canGetAndSetFMUstate=True, canSerializeFMUstate=True)
    final = staging / f"{model}.fmu"
    _finish_zip(Path(raw), final, extra_files)
    if validate:
        _validate(final)
    return final


def build_all(out_dir="build", validate: bool = True) -> list:
    """Build ``GearTrainTorque.fmu`` and ``GearTrainFixedEnd.fmu`` into ``out_dir``; return their paths."""
    return build(FMU_NAMES, out_dir, validate)


def build_motor_fmus(out_dir="build", validate: bool = True, models=MOTOR_FMU_NAMES) -> list:
    """Build ``DCServoMotor.fmu`` and ``InductionMotor.fmu`` (or those of ``models``, any of the rotor's
    drives: the motors and ``ServoDrive``) into ``out_dir``."""
    drives = MOTOR_FMU_NAMES + CONTROLLER_FMU_NAMES
    unknown = [m for m in models if m not in drives]
    if unknown:
        raise ValueError(f"unknown drive FMU(s) {unknown}; known: {drives}")
    return build(models, out_dir, validate)


def build_all_with_motors(out_dir="build", validate: bool = True) -> list:
    """Every FMU of :data:`FMU_MODELS`: the gear-train ones (:func:`build_all`), the motors, ``ServoDrive``."""
    return build(tuple(FMU_MODELS), out_dir, validate)


def _validate(fmu: Path):
    try:
        from fmpy.validation import validate_fmu  # noqa: PLC0415
    except ImportError:
        return
    problems = validate_fmu(str(fmu))
    if problems:
        raise RuntimeError(f"{fmu.name} fails fmpy validation:\n" + "\n".join(problems))


def main(argv=None, prog: str = "python -m torsionchain.fmu.build", default=FMU_NAMES) -> int:
    """Command line ``[--out DIR] [--no-validate] [--models NAME ...]`` (default: ``default``);
    prints the paths built (exit status 0) or the error (1)."""
    ap = argparse.ArgumentParser(prog=prog, description="Build torsionchain's pythonfmu FMUs.")
    ap.add_argument("--out", default="build", help="output directory (default: build)")
    ap.add_argument("--no-validate", action="store_true", help="skip fmpy validation")
    ap.add_argument("--models", nargs="+", choices=tuple(FMU_MODELS), default=list(default),
                    help=f"the FMUs to build (default: {' '.join(default)})")
    args = ap.parse_args(argv)
    try:
        paths = build(args.models, args.out, validate=not args.no_validate)
    except Exception as e:  # noqa: BLE001
        print(f"error: {e}", file=sys.stderr)
        return 1
    for p in paths:
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
