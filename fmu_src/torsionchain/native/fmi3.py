"""FMI 3.0 native FMUs: ``build/fmi3/<Model>.fmu``, Co-Simulation and Model Exchange in one FMU.

The same C model and core as the FMI 2.0 native FMU (:mod:`.build`), with the FMI 3.0 API
``fmi3Functions.c`` in place of ``fmi2Functions.c``; the same variable table (its roles and
indices from :func:`torsionchain.native.description.model_table` or a train's
:func:`~torsionchain.native.description.chain_table`), so the same names, value references,
units, causalities, start values, bounds and ModelStructure.  What FMI 3.0 words differently:

* the FMI 2.0 description (:func:`~torsionchain.native.description.native_description`, or a
  train's :func:`~torsionchain.native.train.native_train_description`) is rewritten element by
  element (:func:`fmi3_description`): ``<Real>``/``<Integer>`` become ``<Float64>``/``<Int32>``,
  ``derivative`` and the ModelStructure's dependencies name value references instead of indices;
* the links' guards (FMI 2.0's ``numberOfEventIndicators``) are the Float64 locals
  ``eventIndicator_<k>`` after the table's variables, listed as ``<EventIndicator>``, and the
  independent variable ``time`` after them;
* ``instantiationToken``: a hash of the FMU's sources, as the FMI 2.0 GUID is;
* ``sources/buildDescription.xml`` (FMI 3.0 source FMUs) names the C files and the math library;
* binaries for ``x86_64-linux``, and ``x86_64-windows`` and ``aarch64-linux`` where their
  compilers are found (:mod:`torsionchain.hosts.cross`).

Co-Simulation steps exactly with the inputs held (FMI 3.0 has no input derivatives); Model
Exchange has Event Mode (the links' mode changes, the motors' time events).  No clocks, no early
return, no Scheduled Execution.
"""
from __future__ import annotations

import hashlib
import tempfile
import uuid
from pathlib import Path
from xml.dom.minidom import parseString
from xml.etree.ElementTree import Element, SubElement, fromstring, tostring

from .. import __version__
from ..hosts.cross import AARCH64, LINUX64, WIN64, compiler
from .toolchain import (FMI3_HEADERS, FMI_HEADERS, NativeBuildError, c_source_dir, compile_binaries, fmi_headers_dir,
                        write_validated_fmu)

__all__ = ["FMI3_PLATFORMS", "FMI3_DIRS", "fmi3_description", "fmi3_sources", "build_description_xml",
           "fmi3_platforms", "write_fmi3_fmu", "build_fmi3"]

#: the platforms of an FMI 3.0 FMU's binaries/ (each where its compiler is found) and their folders
FMI3_PLATFORMS = (LINUX64, WIN64, AARCH64)
FMI3_DIRS = {LINUX64: "x86_64-linux", WIN64: "x86_64-windows", AARCH64: "aarch64-linux"}
_NAMESPACE = uuid.UUID("8a4f3b52-6c1e-4d0a-9b7e-2f5c8d1e3a94")
_TYPES = {"Real": "Float64", "Integer": "Int32"}
_VAR_KEYS = ("name", "valueReference", "description", "causality", "variability", "initial")


def fmi3_platforms() -> tuple:
    """The platforms of :data:`FMI3_PLATFORMS` whose compiler is found here."""
    return tuple(p for p in FMI3_PLATFORMS if p is LINUX64 or compiler(p) is not None)


# ----------------------------------------------------------------------------- sources
def fmi3_sources(sources2: dict, guid2: str, model: str) -> tuple:
    """``(sources, token)``: the FMI 3.0 FMU's ``sources/`` from the FMI 2.0 FMU's ``sources2``
    (``fmi2Functions.c`` and the FMI 2.0 headers replaced by ``fmi3Functions.c`` and the FMI 3.0
    headers) and its instantiation token, a hash of those sources with the table's GUID ``guid2``
    blanked, written into the table ``tc_model_def.c``; ``buildDescription.xml`` added."""
    src = {n: d for n, d in sources2.items() if n != "fmi2Functions.c" and n not in FMI_HEADERS}
    src["fmi3Functions.c"] = (c_source_dir() / "fmi3Functions.c").read_bytes()
    hdr = fmi_headers_dir()
    missing = [h for h in FMI3_HEADERS if not (hdr / h).is_file()]
    if missing:
        raise NativeBuildError(f"fmpy at {hdr.parent} has no FMI 3.0 headers {missing}")
    src.update({h: (hdr / h).read_bytes() for h in FMI3_HEADERS})
    table = src["tc_model_def.c"]
    if guid2.encode() not in table:
        raise NativeBuildError(f"{model}: the table tc_model_def.c does not hold the GUID {guid2}")
    src["tc_model_def.c"] = table.replace(guid2.encode(), b"{}")
    h = hashlib.sha256()
    for name, data in sorted(src.items()):
        h.update(name.encode() + b"\0" + data + b"\0")
    token = "{" + str(uuid.uuid5(_NAMESPACE, f"{model}/{h.hexdigest()}")) + "}"
    src["tc_model_def.c"] = table.replace(guid2.encode(), token.encode())
    src["buildDescription.xml"] = build_description_xml(model, sorted(n for n in src if n.endswith(".c")))
    return src, token


def build_description_xml(model: str, c_files) -> bytes:
    """``sources/buildDescription.xml`` (FMI 3.0, 2.5.2): one build configuration, the C files
    (C99; the headers beside them) and the C math library, which the code calls (``exp``, ``sqrt``)."""
    root = Element("fmiBuildDescription", fmiVersion="3.0")
    cfg = SubElement(root, "BuildConfiguration", modelIdentifier=model)
    files = SubElement(cfg, "SourceFileSet", language="C99")
    for f in c_files:
        SubElement(files, "SourceFile", name=f)
    SubElement(cfg, "Library", name="m", description="the C math library (libm; in the C library on Windows)")
    return _pretty(root)


def _pretty(root: Element) -> bytes:
    text = parseString(tostring(root, "UTF-8")).toprettyxml(indent="  ", encoding="UTF-8")
    return b"\n".join(ln for ln in text.splitlines() if ln.strip()) + b"\n"


# ----------------------------------------------------------------------------- description
def _vrs(index_list: str) -> str:
    """FMI 2.0 indices (1-based, ModelVariables order = value reference + 1) to value references."""
    return " ".join(str(int(i) - 1) for i in index_list.split())


def _variables(root2: Element, mv: Element) -> None:
    for vr, sv in enumerate(root2.find("ModelVariables")):
        if int(sv.get("valueReference")) != vr:
            raise NativeBuildError("value references are not 0..n-1 in order")
        typ = sv[0]
        if typ.tag not in _TYPES:
            raise NativeBuildError(f"{sv.get('name')}: a {typ.tag} variable has no FMI 3.0 native twin here")
        attrs = {k: sv.get(k) for k in _VAR_KEYS if sv.get(k) is not None}
        attrs.update({k: v for k, v in typ.attrib.items() if k != "derivative"})
        if typ.get("derivative"):
            attrs["derivative"] = str(int(typ.get("derivative")) - 1)
        SubElement(mv, _TYPES[typ.tag], attrs)


def _structure(ms2: Element, ms: Element, indicators) -> None:
    for tag2, tag3 in (("Outputs", "Output"), ("Derivatives", "ContinuousStateDerivative"),
                       ("InitialUnknowns", "InitialUnknown")):
        for u in ms2.find(tag2) if ms2.find(tag2) is not None else ():
            attrs = {"valueReference": str(int(u.get("index")) - 1)}
            if u.get("dependencies") is not None:
                attrs["dependencies"] = _vrs(u.get("dependencies"))
            if u.get("dependenciesKind") is not None:
                attrs["dependenciesKind"] = u.get("dependenciesKind")
            SubElement(ms, tag3, attrs)
    for vr in indicators:
        SubElement(ms, "EventIndicator", valueReference=str(vr))


def fmi3_description(xml2: str, token: str) -> str:
    """The FMI 3.0 modelDescription.xml of the FMI 2.0 native description ``xml2`` (see the module
    docstring), with the instantiation token ``token``."""
    root2 = fromstring(xml2.encode())
    attrs = {k: root2.get(k) for k in ("modelName", "description", "author", "version", "license",
                                        "generationDateAndTime", "variableNamingConvention") if root2.get(k)}
    root = Element("fmiModelDescription", dict(fmiVersion="3.0", instantiationToken=token, **attrs))
    root.set("generationTool", f"torsionchain {__version__} native C FMU (sources/, FMI 3.0 CS + ME)")
    model = root2.find("CoSimulation").get("modelIdentifier")
    common = dict(modelIdentifier=model, canGetAndSetFMUState="true", canSerializeFMUState="true",
                  providesDirectionalDerivatives=root2.find("ModelExchange").get("providesDirectionalDerivative", "false"),
                  providesAdjointDerivatives=root2.find("ModelExchange").get("providesDirectionalDerivative", "false"))
    SubElement(root, "ModelExchange", dict(common, needsCompletedIntegratorStep="false"))
    SubElement(root, "CoSimulation", dict(common, canHandleVariableCommunicationStepSize="true",
                                          hasEventMode="false", maxOutputDerivativeOrder="0"))
    for tag in ("UnitDefinitions", "LogCategories", "DefaultExperiment"):
        if root2.find(tag) is not None:
            root.append(_strip(root2.find(tag)))
    for cat in root.iter("Category"):
        cat.set("description", cat.get("description", "").replace("fmi2", "fmi3"))
    mv = SubElement(root, "ModelVariables")
    _variables(root2, mv)
    n_ind = int(root2.get("numberOfEventIndicators") or 0)
    first = len(mv)
    for k in range(n_ind):
        SubElement(mv, "Float64", name=f"eventIndicator_{k + 1}", valueReference=str(first + k),
                   description=f"Event indicator {k + 1} of the links' guards (Model Exchange)",
                   causality="local", variability="continuous")
    SubElement(mv, "Float64", name="time", valueReference=str(first + n_ind), description="Simulation time",
               causality="independent", variability="continuous")
    _structure(root2.find("ModelStructure"), SubElement(root, "ModelStructure"), range(first, first + n_ind))
    return _pretty(root).decode("utf-8")


def _strip(el: Element) -> Element:
    """A copy of ``el`` without the whitespace text of its pretty-printed source."""
    out = Element(el.tag, dict(el.attrib))
    for child in el:
        out.append(_strip(child))
    return out


# ----------------------------------------------------------------------------- build
def write_fmi3_fmu(model: str, xml2: str, sources2: dict, extra: dict, out_dir, platforms=None,
                   validate: bool = True) -> Path:
    """Write ``<out_dir>/<model>.fmu`` (FMI 3.0) from the FMI 2.0 native FMU's description ``xml2``
    and ``sources2``: compiled for ``platforms`` (default :func:`fmi3_platforms`), the ``extra``
    files (``{zip path: bytes}``), validated with fmpy, written atomically."""
    guid2 = fromstring(xml2.encode()).get("guid")
    sources, token = fmi3_sources(sources2, guid2, model)
    xml = fmi3_description(xml2, token)
    platforms = fmi3_platforms() if platforms is None else tuple(platforms)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="tc-fmi3-") as tmp:
        src = Path(tmp) / "sources"
        src.mkdir()
        for name, data in sources.items():
            (src / name).write_bytes(data)
        libs = compile_binaries(src, model, {p: Path(tmp) / p.name / f"{model}{p.lib_ext}" for p in platforms})
        members = {"modelDescription.xml": xml.encode()}
        members.update({f"sources/{n}": d for n, d in sorted(sources.items())})
        members.update({f"binaries/{FMI3_DIRS[p]}/{model}{p.lib_ext}": lib.read_bytes() for p, lib in libs.items()})
        members.update(extra)
        return write_validated_fmu(out / f"{model}.fmu", members, tmp, validate, " (FMI 3.0)")


def build_fmi3(out_dir, models=None, validate: bool = True, platforms=None) -> list:
    """Build the FMI 3.0 FMUs of ``models`` (default the four native models) into ``out_dir``
    (``build/fmi3``), each with the FMI 2.0 native FMU's reference results in ``extra/``."""
    from ..fmu.build import reference_files  # noqa: PLC0415
    from .description import NATIVE_MODELS, native_description  # noqa: PLC0415

    paths = []
    for model in NATIVE_MODELS if models is None else models:
        xml2, sources2 = native_description(model)
        paths.append(write_fmi3_fmu(model, xml2, sources2, dict(reference_files(model)), out_dir,
                                    platforms=platforms, validate=validate))
    return paths
