"""The native FMUs' model descriptions, variable tables and ``sources/`` (build time only).

:func:`native_description` starts from the pythonfmu FMU's modelDescription.xml
(:func:`torsionchain.fmu.description.model_description_xml`) and adds what the native build
offers: the ModelExchange element, the Model Exchange states and derivatives as locals after the
pythonfmu variables (value references go on from there), ``<SourceFiles>`` in both interfaces
and, for the chain models, ``canInterpolateInputs="true"``; the four-mass chains with the link
parameters (backlash, friction) declare their guards as ``numberOfEventIndicators`` (Model Exchange).  :func:`model_table` gives every
variable a role for the C code (tc_chain.h, motor_fmu.h); the C code knows no names and no number
of bodies, so a chain of any length is a different table (:mod:`.train` builds a user's
train's table with :func:`table_rows`/:func:`add_derivatives` and describes it with :func:`describe`).
The GUID is a hash of the sources and the table.
"""
from __future__ import annotations

import hashlib
import math
import re
import uuid
from xml.dom.minidom import parseString
from xml.etree.ElementTree import Element, SubElement, fromstring, tostring

from .. import __version__
from .toolchain import FMI_HEADERS, NativeBuildError, c_source_dir, fmi_headers_dir

__all__ = ["NATIVE_MODELS", "CHAIN_SOURCES", "MOTOR_SOURCES", "MOTORS", "model_table", "native_description",
           "describe", "table_rows", "add_derivatives", "link_names"]

#: the native FMUs this module can build
NATIVE_MODELS = ("GearTrainTorque", "GearTrainFixedEnd", "DCServoMotor", "InductionMotor")
_COMMON = ("fmi2_common.h", "fmi2_common.c", "tc_expm.h", "tc_expm.c")
#: the C files of each family (besides the generated tc_model_def.c)
CHAIN_SOURCES = _COMMON + ("tc_chain.h", "chain_fmu.c", "tc_links.h", "tc_links.c")
MOTOR_SOURCES = _COMMON + ("motors.h", "motors.c", "motor_fmu.h", "motor_fmu.c")
_NAMESPACE = uuid.UUID("3d0c6f38-2b71-4c55-a1f4-8e0f5b9d2c61")
_KIND = {"GearTrainTorque": "TC_KIND_TORQUE", "GearTrainFixedEnd": "TC_KIND_FIXED_END",
         "DCServoMotor": "TC_KIND_DC", "InductionMotor": "TC_KIND_IM"}
MOTORS = ("DCServoMotor", "InductionMotor")
#: the four-mass train: shaft 0-1, mesh 1-2, shaft 2-3
_FOUR_MASS_LINKS = ("TC_SHAFT", "TC_MESH", "TC_SHAFT")


# ----------------------------------------------------------------------------- variable table
def _chain_role(name: str, causality: str, kind: str, n_bodies: int) -> tuple:
    """``(role, index)`` of a four-mass chain variable (tc_chain.h), from its name.

    Inputs ``M0``, ``Mc``, ``phi0``, ``w0``, ``eps0``; parameters ``J<s>``, ``c<ab>``, ``b<ab>``
    (link index a), ``rb1``/``rb2`` (the mesh 1-2), ``theta<s>_start``, ``dtheta<s>_start``,
    ``q0_start``, ``w0_start`` (index: the state entry); the backlash and friction links (four-mass only:
    :data:`torsionchain.fmu.links.LINK_PARAMETERS`) ``backlash`` (the mesh, link 1),
    ``backlash01``/``backlash23`` (links 0, 2), ``Mf``, ``bv``, ``Mst`` (the last body); outputs
    ``q/w/phi/theta/dtheta<s>``, ``T01``/``F12``/``T23`` (link index a), ``err3``, ``err3_motor``,
    ``M0``, and the Integer mode outputs ``contact01``/``mesh_contact``/``contact23`` (link index),
    ``stuck3`` (the last body).
    """
    fixed = kind == "TC_KIND_FIXED_END"
    N = n_bodies
    if causality == "input":
        roles = {"M0": "TC_R_IN_M0", "Mc": "TC_R_IN_MLAST", "phi0": "TC_R_IN_PHI0",
                 "w0": "TC_R_IN_W0", "eps0": "TC_R_IN_EPS0"}
        return roles[name], 0
    if causality == "parameter":
        links = {"backlash01": ("TC_R_P_GAP", 0), "backlash": ("TC_R_P_GAP", 1), "backlash23": ("TC_R_P_GAP", 2),
                 "Mf": ("TC_R_P_MF", N - 1), "bv": ("TC_R_P_BV", N - 1), "Mst": ("TC_R_P_MST", N - 1)}
        if name in links:
            if N != 4:
                raise NativeBuildError(f"the link parameter {name!r} needs the four-mass chain")
            return links[name]
        m = re.fullmatch(r"(d?)theta(\d+)_start", name)
        if m:
            s = int(m.group(2))
            base = (N - 1 if fixed else N) if m.group(1) else 0
            return "TC_R_P_X0", base + (s - 1 if fixed else s)
        if name == "q0_start":
            return "TC_R_P_X0", 0
        if name == "w0_start":
            return "TC_R_P_X0", N
        m = re.fullmatch(r"J(\d+)", name)
        if m:
            return "TC_R_P_J", int(m.group(1))
        m = re.fullmatch(r"([cb])(\d)(\d)", name)
        if m:
            return ("TC_R_P_C" if m.group(1) == "c" else "TC_R_P_B"), int(m.group(2))
        if name == "rb1":
            return "TC_R_P_RBIN", 1
        if name == "rb2":
            return "TC_R_P_RBOUT", 1
        raise NativeBuildError(f"no role for parameter {name!r}")
    modes = {"contact01": ("TC_R_O_CONTACT", 0), "mesh_contact": ("TC_R_O_CONTACT", 1),
             "contact23": ("TC_R_O_CONTACT", 2), "stuck3": ("TC_R_O_STUCK", N - 1)}
    if name in modes:
        return modes[name]
    m = re.fullmatch(r"(q|w|phi|theta|dtheta)(\d+)", name)
    if m:
        return {"q": "TC_R_O_Q", "w": "TC_R_O_W", "phi": "TC_R_O_PHI", "theta": "TC_R_O_TH",
                "dtheta": "TC_R_O_DTH"}[m.group(1)], int(m.group(2))
    m = re.fullmatch(r"[TF](\d)(\d)", name)
    if m:
        return "TC_R_O_LOAD", int(m.group(1))
    fixed_roles = {"err3": "TC_R_O_ERR", "err3_motor": "TC_R_O_ERRM", "M0": "TC_R_O_M0"}
    if name in fixed_roles:
        return fixed_roles[name], 0
    raise NativeBuildError(f"no role for output {name!r}")


def _me_states(model: str) -> list:
    """Names of the Model Exchange states: theta, theta' (fixed end); q, w (torque model); i, z
    (DC servo; z a local added here); M0 (induction motor)."""
    if model == "DCServoMotor":
        return ["i", "z"]
    if model == "InductionMotor":
        return ["M0"]
    if model == "GearTrainFixedEnd":
        return [f"theta{s}" for s in (1, 2, 3)] + [f"dtheta{s}" for s in (1, 2, 3)]
    return [f"q{s}" for s in range(4)] + [f"w{s}" for s in range(4)]


_DER_UNIT = {"rad": ("rad/s", "AngularVelocity"), "rad/s": ("rad/s2", "AngularAcceleration"),
             "A": ("A/s", None), "N.m": ("N.m/s", None)}


def table_rows(model: str, base_xml: str, role_of) -> list:
    """The rows ``(name, causality, role, index, start, unit, quantity, integer)`` of the pythonfmu
    variables in value-reference order; ``role_of(name, causality, counts)`` gives ``(role, index)``
    (``counts``: the variables of that causality before this one)."""
    root = fromstring(base_xml.encode())
    rows = []
    count = {"parameter": 0, "output": 0, "input": 0}
    for vr, sv in enumerate(root.find("ModelVariables")):
        if int(sv.get("valueReference")) != vr:
            raise NativeBuildError(f"{model}: value references are not 0..n-1 in order")
        integer = sv.find("Integer") is not None
        el = sv.find("Integer") if integer else sv.find("Real")
        name, caus = sv.get("name"), sv.get("causality")
        role, index = role_of(name, caus, count[caus])
        count[caus] += 1
        rows.append((name, caus, role, index, float(el.get("start", "0")), el.get("unit"),
                     el.get("quantity"), integer))
    return rows


def add_derivatives(rows: list, me_states, der_role: str) -> list:
    """Append ``der(<state>)`` (local) for each Model Exchange state; return the states' value references."""
    names = [r[0] for r in rows]
    me = [names.index(n) for n in me_states]
    for k, vr in enumerate(me):
        unit, quantity = _DER_UNIT[rows[vr][5]]
        rows.append((f"der({rows[vr][0]})", "local", der_role, k, 0.0, unit, quantity, False))
    return me


def model_table(model: str, base_xml: str) -> dict:
    """The native FMU's variables from the pythonfmu description: ``{"rows": [...], "me": [...]}``.

    ``rows``: ``(name, causality, role, index, start, unit, quantity)`` in value-reference order,
    the pythonfmu variables first, then the derivatives ``der(<state>)`` (local); ``me``: the
    value references of the Model Exchange states.
    """
    kind = _KIND[model]
    motor = model in MOTORS

    def role_of(name, caus, index):
        if motor:
            role = {"parameter": "TC_R_M_PARAM", "output": "TC_R_M_OUT"}.get(caus) or \
                {"w0": "TC_R_M_IN_W0", "w_ref": "TC_R_M_IN_WREF"}[name]
            return role, index
        return _chain_role(name, caus, kind, 4)

    rows = table_rows(model, base_xml, role_of)
    if model == "DCServoMotor":                       # the integrator state, a local for ME
        rows.append(("z", "local", "TC_R_M_STATE", 1, 0.0, "rad", "Angle", False))
    me = add_derivatives(rows, _me_states(model), "TC_R_M_DER" if motor else "TC_R_O_DER")
    links = () if motor else _FOUR_MASS_LINKS
    table = {"rows": rows, "me": me, "kind": kind, "links": links, "motor": motor}
    if not motor:
        table.update(_four_mass_ranges())
        table.update(link_names(_four_mass_link_names()))
    return table


def _four_mass_link_names():
    from ..fmu.links import FOUR_MASS_LINKS  # noqa: PLC0415

    return FOUR_MASS_LINKS


def link_names(names) -> dict:
    """``{"elements": (...), "body": ...}``: the links' and the friction body's names in the event log
    (:class:`torsionchain.fmu.links.LinkNames`, as the pythonfmu FMU's messages); ``{}`` for None."""
    if names is None:
        return {}
    return {"elements": tuple(names.elements), "body": names.body}


def _four_mass_ranges() -> dict:
    """The core's accurate ranges (``params.RANGES``: where the results are accurate) of the four-mass parameters:
    ``{"ranges": {name: (kind, lo, hi)}, "ratio": (lo, hi)}`` (empty where the core has none)."""
    from .. import params  # noqa: PLC0415

    ranges = getattr(params, "RANGES", None)
    which = getattr(params, "FOUR_MASS_RANGE", None)
    if not ranges or not which:
        return {}
    out = {"ranges": {k: (kind, *map(float, ranges[kind])) for k, kind in which.items()}}
    if "gear_ratio" in ranges:
        out["ratio"] = tuple(map(float, ranges["gear_ratio"]))
    return out


def _c_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _table_c(model: str, guid: str, table: dict) -> str:
    caus = {"parameter": "TC_PARAMETER", "input": "TC_INPUT", "output": "TC_OUTPUT", "local": "TC_LOCAL"}
    header = "motor_fmu.h" if table["motor"] else "tc_chain.h"
    lines = [f"/* tc_model_def.c -- the variable table of {model} (generated by torsionchain.native.build) */",
             '#include "fmi2_common.h"', f'#include "{header}"', "",
             "static const tc_var VARS[] = {"]
    ranges = table.get("ranges", {})
    for name, c, role, index, start, _, _, *integer in table["rows"]:
        rng = ranges.get(name)
        tail = f"{_c_string(rng[0].replace('_', ' '))}, {rng[1]!r}, {rng[2]!r}" if rng else "NULL, 0.0, 0.0"
        lines.append(f"    {{{_c_string(name)}, {caus[c]}, {role}, {index}, {start!r}, "
                     f"{int(bool(integer and integer[0]))}, {tail}}},")
    lines += ["};", f"static const int LINKS[] = {{{', '.join(table['links']) or '0'}}};",
              f"static const int ME_STATES[] = {{{', '.join(str(v) for v in table['me'])}}};", "",
              *(["static const char *const LINK_NAMES[] = {" + ", ".join(_c_string(e) for e in table["elements"])
                 + "};"] if table.get("elements") else []),
              "const tc_model_def TC_MODEL_DEF = {",
              f"    {_c_string(model)}, {_c_string(guid)}, (int)(sizeof VARS / sizeof VARS[0]), VARS,",
              f"    {table['kind']}, {len(table['links']) + 1 if table['links'] else 0}, LINKS,",
              "    (int)(sizeof ME_STATES / sizeof ME_STATES[0]), ME_STATES,",
              f"    {table.get('ratio', (0.0, 0.0))[0]!r}, {table.get('ratio', (0.0, 0.0))[1]!r},",
              f"    {'LINK_NAMES' if table.get('elements') else 'NULL'}, "
              f"{_c_string(table['body']) if table.get('body') else 'NULL'},", "};", ""]
    return "\n".join(lines)


# ----------------------------------------------------------------------------- description
def _base_xml(model: str) -> str:
    from ..fmu.description import model_description_xml  # noqa: PLC0415

    return model_description_xml(model)


def _sources(model: str, table: dict, guid: str) -> dict:
    """``{file name: bytes}`` of the FMU's ``sources/`` (the headers from fmpy)."""
    files = MOTOR_SOURCES if table["motor"] else CHAIN_SOURCES
    src = {name: (c_source_dir() / name).read_bytes() for name in files}
    hdr = fmi_headers_dir()
    src.update({name: (hdr / name).read_bytes() for name in FMI_HEADERS})
    src["tc_model_def.c"] = _table_c(model, guid, table).encode()
    return src


def _guid(model: str, table: dict) -> str:
    h = hashlib.sha256()
    for name, data in sorted(_sources(model, table, "{}").items()):
        h.update(name.encode() + b"\0" + data + b"\0")
    return "{" + str(uuid.uuid5(_NAMESPACE, f"{model}/{h.hexdigest()}")) + "}"


def native_description(model: str, base_xml: str | None = None) -> tuple:
    """``(xml_text, sources)``: the native FMU's modelDescription.xml and its ``sources/`` files.

    ``base_xml``: the pythonfmu description (default
    :func:`torsionchain.fmu.description.model_description_xml`).
    """
    if model not in NATIVE_MODELS:
        raise NativeBuildError(f"no native FMU {model!r} (have {', '.join(NATIVE_MODELS)})")
    base_xml = base_xml or _base_xml(model)
    return describe(model, base_xml, model_table(model, base_xml))


def describe(model: str, base_xml: str, table: dict) -> tuple:
    """``(xml_text, sources)`` of a native FMU from the pythonfmu description ``base_xml`` and the
    variable table (:func:`model_table`, or a train's: :mod:`.train`)."""
    guid = _guid(model, table)
    sources = _sources(model, table, guid)
    root = fromstring(base_xml.encode())
    root.set("guid", guid)
    root.set("generationTool", f"torsionchain {__version__} native C FMU (sources/, FMI 2.0 CS + ME)")
    cs = root.find("CoSimulation")
    if not table["motor"]:                          # the chain's steps take a first-order hold
        cs.set("canInterpolateInputs", "true")
    if any(r[2] == "TC_R_P_GAP" for r in table["rows"]):  # the links' guards (Model Exchange, tc_links.h)
        root.set("numberOfEventIndicators", str(2 * (len(table["links"]) + 1)))
    files = [n for n in sorted(sources) if n.endswith(".c")]
    me = Element("ModelExchange", dict(
        modelIdentifier=cs.get("modelIdentifier"), needsExecutionTool="false",
        completedIntegratorStepNotNeeded="true", canBeInstantiatedOnlyOncePerProcess="false",
        canNotUseMemoryManagementFunctions="true", canGetAndSetFMUstate="true",
        canSerializeFMUstate="true", providesDirectionalDerivative="false"))
    for el in (me, cs):
        sf = SubElement(el, "SourceFiles")
        for f in files:
            SubElement(sf, "File", name=f)
    root.insert(list(root).index(cs), me)
    _add_units(root, {r[5] for r in table["rows"]})
    mv = root.find("ModelVariables")
    n_base = len(mv)
    ders_vr = []
    for vr, (name, caus, role, index, _, unit, quantity, _) in enumerate(table["rows"]):
        if vr < n_base:
            continue
        attrs = {"quantity": quantity} if quantity else {}
        attrs["unit"] = unit
        if role in ("TC_R_O_DER", "TC_R_M_DER"):
            ders_vr.append(vr)
            state = table["rows"][table["me"][index]][0]
            text = f"Time derivative of the continuous state {state} (Model Exchange)"
            attrs["derivative"] = str(table["me"][index] + 1)
        else:
            text = f"Continuous state {name} (Model Exchange; the integral of the speed error e)"
        sv = SubElement(mv, "ScalarVariable", dict(
            name=name, valueReference=str(vr), description=text,
            causality="local", variability="continuous", initial="calculated"))
        SubElement(sv, "Real", attrs)
    ms = root.find("ModelStructure")
    ders = Element("Derivatives")
    for vr in ders_vr:
        SubElement(ders, "Unknown", index=str(vr + 1))
    ms.insert(list(ms).index(ms.find("InitialUnknowns")), ders)
    init = ms.find("InitialUnknowns")
    for vr in range(n_base, len(table["rows"])):
        SubElement(init, "Unknown", index=str(vr + 1))
    text = parseString(tostring(root, "UTF-8")).toprettyxml(encoding="UTF-8").decode("utf-8")
    return text, sources


def _add_units(root: Element, used: set) -> None:
    """Add the derivatives' units that the pythonfmu description lacks (in the core's unit order)."""
    deg = 180.0 / math.pi
    known = {"rad": ({"rad": "1"}, (("deg", deg),)),
             "rad/s": ({"rad": "1", "s": "-1"}, (("rev/min", 30.0 / math.pi), ("deg/s", deg))),
             "rad/s2": ({"rad": "1", "s": "-2"}, (("deg/s2", deg),)),
             "A/s": ({"A": "1", "s": "-1"}, ()), "N.m/s": ({"kg": "1", "m": "2", "s": "-3"}, ())}
    ud = root.find("UnitDefinitions")
    have = [u.get("name") for u in ud]
    for name in known:
        if name in used and name not in have:
            u = Element("Unit", name=name)
            SubElement(u, "BaseUnit", known[name][0])
            for dname, factor in known[name][1]:
                SubElement(u, "DisplayUnit", name=dname, factor=repr(factor))
            pos = len(have)
            ud.insert(pos, u)
            have.insert(pos, name)
