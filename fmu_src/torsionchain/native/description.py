"""The native FMUs' model descriptions, variable tables and ``sources/`` (build time only).

:func:`native_description` starts from the pythonfmu FMU's modelDescription.xml
(:func:`torsionchain.fmu.description.model_description_xml`) and adds what the native build
offers: the ModelExchange element, the Model Exchange states and derivatives as locals after the
pythonfmu variables (value references go on from there), ``<SourceFiles>`` in both interfaces
and, for the chain models, ``canInterpolateInputs="true"``; the four-mass chains with the link
parameters (backlash, friction) declare their guards as ``numberOfEventIndicators`` (Model Exchange).
:func:`model_table` copies every variable's role for the C code (tc_chain.h, motor_fmu.h), which the
model's :class:`~torsionchain.fmu.variables.Var` carries from where it is made; the C code knows no
names and no number of bodies, so a chain of any length is a different table (:func:`chain_table`,
the same for the four-mass models and a user's train: :mod:`.train`), described with :func:`describe`.
Every Model Exchange state and derivative gets a ``nominal`` from the model's own scales
(:func:`chain_nominals`, :func:`motor_nominals`; the C table's ``TC_ME_NOMINALS[]`` for
``fmi2GetNominalsOfContinuousStates``), and every output's dependencies list, besides its
Co-Simulation inputs, the ME states it is a function of (:func:`me_dependencies`).
The GUID is a hash of the sources and the table.
"""
from __future__ import annotations

import hashlib
import math
import uuid
from xml.dom.minidom import parseString
from xml.etree.ElementTree import Element, SubElement, fromstring, tostring

from .. import __version__
from .toolchain import COMMON_SOURCES, FMI_HEADERS, NativeBuildError, c_source_dir, fmi_headers_dir

__all__ = ["NATIVE_MODELS", "CHAIN_SOURCES", "MOTOR_SOURCES", "MOTORS", "CHAIN_KIND", "model_table", "native_description",
           "describe", "variable_rows", "chain_table", "add_derivatives", "link_names", "chain_nominals",
           "motor_nominals", "me_dependencies"]

#: the native FMUs this module can build
NATIVE_MODELS = ("GearTrainTorque", "GearTrainFixedEnd", "DCServoMotor", "InductionMotor")
#: the C files of each family (besides the generated tc_model_def.c)
CHAIN_SOURCES = COMMON_SOURCES + ("tc_chain.h", "chain_fmu.c", "tc_links.h", "tc_links.c")
MOTOR_SOURCES = COMMON_SOURCES + ("motors.h", "motors.c", "motor_fmu.h", "motor_fmu.c")
_NAMESPACE = uuid.UUID("3d0c6f38-2b71-4c55-a1f4-8e0f5b9d2c61")
_KIND = {"DCServoMotor": "TC_KIND_DC", "InductionMotor": "TC_KIND_IM"}
#: the C kind of each chain variant (tc_chain.h)
CHAIN_KIND = {"Torque": "TC_KIND_TORQUE", "FixedEnd": "TC_KIND_FIXED_END"}
MOTORS = ("DCServoMotor", "InductionMotor")


# ----------------------------------------------------------------------------- variable table
_DER_UNIT = {"rad": ("rad/s", "AngularVelocity"), "rad/s": ("rad/s2", "AngularAcceleration"),
             "A": ("A/s", None), "N.m": ("N.m/s", None)}
#: the Model Exchange states of the motors (the DC servo's integrator ``z`` is a local added here)
_MOTOR_ME_STATES = {"DCServoMotor": ("i", "z"), "InductionMotor": ("M0",)}


def _start(v) -> float:
    """The start value as the model description writes it (an Integer's through ``int``)."""
    if v.start is None:
        return 0.0
    return float(int(v.start)) if v.type == "Integer" else float(v.start)


def variable_rows(model: str, model_cls, base_xml: str) -> list:
    """The rows ``(name, causality, role, index, start, unit, quantity, integer)`` of the variables of
    the pythonfmu description ``base_xml`` in value-reference order (``0..n-1``), each variable's C
    role and index copied from the model's :class:`~torsionchain.fmu.variables.Var` of that name.
    A variable the model lacks (or of another causality) or one without a role raises
    :class:`NativeBuildError`."""
    by_name = {v.name: v for v in model_cls.variables()}
    rows = []
    for vr, sv in enumerate(fromstring(base_xml.encode()).find("ModelVariables")):
        if int(sv.get("valueReference")) != vr:
            raise NativeBuildError(f"{model}: value references are not 0..n-1 in order")
        name, caus = sv.get("name"), sv.get("causality")
        v = by_name.get(name)
        if v is None or v.causality != caus:
            raise NativeBuildError(f"{model}: the description's {caus} {name!r} is not a variable of the model")
        if v.role is None:
            raise NativeBuildError(f"{model}: no C role for the {caus} {name!r}")
        rows.append((name, caus, v.role, v.index, _start(v), v.unit, v.quantity, v.type == "Integer"))
    return rows


def add_derivatives(rows: list, me_states, der_role: str) -> list:
    """Append ``der(<state>)`` (local) for each Model Exchange state; return the states' value references."""
    names = [r[0] for r in rows]
    me = [names.index(n) for n in me_states]
    for k, vr in enumerate(me):
        unit, quantity = _DER_UNIT[rows[vr][5]]
        rows.append((f"der({rows[vr][0]})", "local", der_role, k, 0.0, unit, quantity, False))
    return me


def _chain_me_states(rows: list, kind: str, n_bodies: int) -> list:
    """The chain's Model Exchange states by role: ``q``, ``w`` of every body (torque model; tc_chain.h's
    state ``(phi_0, theta_1.., phi_0', theta_1'..)`` read back through them), ``theta``, ``dtheta`` of
    bodies 1..N (fixed end)."""
    by_role = {(r[2], r[3]): r[0] for r in rows if r[1] == "output"}
    if kind == "TC_KIND_FIXED_END":
        pairs = [("TC_R_O_TH", s) for s in range(1, n_bodies)] + [("TC_R_O_DTH", s) for s in range(1, n_bodies)]
    else:
        pairs = [("TC_R_O_Q", s) for s in range(n_bodies)] + [("TC_R_O_W", s) for s in range(n_bodies)]
    return [by_role[p] for p in pairs]


def chain_table(model_cls, base_xml: str) -> dict:
    """The native variable table of a chain model (:func:`torsionchain.fmu.model.make_models`: the
    four-mass models and a user's train): the rows (:func:`variable_rows`) and the derivatives of the
    Model Exchange states, the C kind of its variant, the link kinds (``"shaft"``/``"mesh"``) of its
    spec, the core's accurate ranges and the links' names in the event log."""
    model, kind, link_kinds = model_cls.kind, CHAIN_KIND[model_cls.VARIANT], model_cls.SPEC.kinds
    rows = variable_rows(model, model_cls, base_xml)
    me = add_derivatives(rows, _chain_me_states(rows, kind, len(link_kinds) + 1), "TC_R_O_DER")
    table = {"rows": rows, "me": me, "kind": kind, "motor": False,
             "links": tuple("TC_MESH" if k == "mesh" else "TC_SHAFT" for k in link_kinds)}
    table.update(chain_nominals(model_cls, rows, me))
    table.update(_ranges(rows, link_kinds))
    table.update(link_names(model_cls.LINKS))
    return table


def model_table(model: str, base_xml: str) -> dict:
    """The native FMU's variables: ``{"rows": [...], "me": [...], ...}``.

    ``rows``: ``(name, causality, role, index, start, unit, quantity, integer)`` in value-reference
    order, the pythonfmu variables first (roles copied from the model's variables), then the
    derivatives ``der(<state>)`` (local); ``me``: the value references of the Model Exchange states.
    """
    if model not in NATIVE_MODELS:
        raise NativeBuildError(f"no native FMU {model!r} (have {', '.join(NATIVE_MODELS)})")
    model_cls = _model_class(model)
    if model not in MOTORS:
        return chain_table(model_cls, base_xml)
    rows = variable_rows(model, model_cls, base_xml)
    if model == "DCServoMotor":                       # the integrator state, a local for ME
        rows.append(("z", "local", "TC_R_M_STATE", 1, 0.0, "rad", "Angle", False))
    me = add_derivatives(rows, _MOTOR_ME_STATES[model], "TC_R_M_DER")
    table = {"rows": rows, "me": me, "kind": _KIND[model], "links": (), "motor": True}
    table.update(motor_nominals(model, rows, me))
    return table


# ----------------------------------------------------------------------------- nominals
def _positive(value: float) -> float:
    """A nominal must be finite and > 0 (FMI 2.0 2.2.7): 1 where the model's scale is not."""
    return float(value) if math.isfinite(value) and value > 0.0 else 1.0


def chain_nominals(model_cls, rows: list, me: list) -> dict:
    """``{"nominals": [...], "der_nominals": [...]}``: the scale of each Model Exchange state of a
    chain and of its derivative, from the parameters' and inputs' start values (build time).

    ``eps`` is the rigid-body acceleration of the rated drive: the start of ``eps0`` (fixed end) or
    ``M0 / sum(J*)`` (torque model, eq 11), the paper's 10 rad/s2 where that start is 0.  A link's
    deflection is the static one under the inertial load of the bodies behind it, ``theta_s =
    sum_{k<s} eps sum_{j>k} J*_j / c*_k`` (eqs 4, 6 reduced); a deflection rate is ``theta_s w_1``
    with ``w_1`` the smallest nonzero ``|lambda|`` of the chain's state matrix; an absolute angle
    ``eps tp^2 / 2 / i_0s`` and speed ``eps tp / i_0s``: the end of the paper's run-up (tp = 3 s).
    The derivative of a state has the nominal of the state it equals (``der(theta) = dtheta``), else
    the state's times ``w_1`` (``eps / i_0s`` for a speed)."""
    import numpy as np  # noqa: PLC0415

    from ..fmu.reference import EPS0, TP  # noqa: PLC0415

    values = {r[0]: r[4] for r in rows}
    chain, system, _ = model_cls._build(values)
    J, c, ratio = chain.J, chain.c, chain.ratio
    start = {r[2]: r[4] for r in rows if r[1] == "input"}
    eps = start.get("TC_R_IN_EPS0", start.get("TC_R_IN_M0", 0.0) / float(np.sum(J)))
    eps = abs(eps) or EPS0
    theta = np.concatenate(([0.0], np.cumsum([eps * np.sum(J[k + 1:]) / c[k] for k in range(len(c))])))
    lam = np.abs(np.linalg.eigvals(system.state_space()[0]))
    w1 = float(np.min(lam[lam > 1e-9 * np.max(lam)]))
    scale = {"TC_R_O_TH": lambda s: (theta[s], theta[s] * w1),
             "TC_R_O_DTH": lambda s: (theta[s] * w1, theta[s] * w1 ** 2),
             "TC_R_O_Q": lambda s: (eps * TP ** 2 / 2 / ratio[s], eps * TP / ratio[s]),
             "TC_R_O_PHI": lambda s: (eps * TP ** 2 / 2, eps * TP),
             "TC_R_O_W": lambda s: (eps * TP / ratio[s], eps / ratio[s])}
    pairs = [scale[rows[vr][2]](rows[vr][3]) for vr in me]
    return {"nominals": [_positive(a) for a, _ in pairs], "der_nominals": [_positive(b) for _, b in pairs]}


def motor_nominals(model: str, rows: list, me: list) -> dict:
    """``{"nominals": [...], "der_nominals": [...]}`` of a motor's Model Exchange states, from its
    parameters' start values.  DC servo: the voltage scale ``U`` is ``U_max`` (``kt w_end``, the
    back-EMF at the speed ``w_end = eps0 tp`` of the end of the run-up, where ``U_max = 0``: no
    limit); the current ``U / R`` (``U`` on the resistance) and its derivative over ``L / R``, the PI
    integrator ``z`` ``U / Ki`` (its part of the voltage reaching ``U``) and ``der(z) = e``
    ``w_end``.  Induction motor: the torque ``M_k`` (Kloss's breakdown torque), its derivative over
    ``T_e``."""
    p = {r[0]: abs(r[4]) for r in rows if r[1] == "parameter"}
    if model == "DCServoMotor":
        w_end = p["eps0"] * p["tp"]
        u = p["U_max"] or p["kt"] * w_end
        scales = {"i": (u / p["R"], u / p["L"]), "z": (u / p["Ki"], w_end)}
    else:
        scales = {"M0": (p["M_k"], p["M_k"] / p["T_e"])}
    pairs = [scales[rows[vr][0]] for vr in me]
    return {"nominals": [_positive(a) for a, _ in pairs], "der_nominals": [_positive(b) for _, b in pairs]}


def _model_class(model: str):
    from ..fmu.description import MODELS  # noqa: PLC0415

    return MODELS[model].model


def link_names(names) -> dict:
    """``{"elements": (...), "body": ...}``: the links' and the friction body's names in the event log
    (:class:`torsionchain.fmu.links.LinkNames`, as the pythonfmu FMU's messages); ``{}`` for None."""
    if names is None:
        return {}
    return {"elements": tuple(names.elements), "body": names.body}


#: the core's range (``params.RANGES``) of each parameter role; ``{}``: by the link's kind
_RANGE_OF_ROLE = {"TC_R_P_J": "inertia", "TC_R_P_C": "{}_stiffness", "TC_R_P_B": "{}_damping",
                  "TC_R_P_RBIN": "base_radius", "TC_R_P_RBOUT": "base_radius"}


def _ranges(rows: list, link_kinds) -> dict:
    """The core's accurate ranges (``params.RANGES``: where the results are accurate) of the chain's
    parameters, by role: ``{"ranges": {name: (kind, lo, hi)}, "ratio": (lo, hi)}`` (empty without)."""
    from .. import params  # noqa: PLC0415

    ranges = getattr(params, "RANGES", None)
    if not ranges:
        return {}
    out = {}
    for name, caus, role, index, *_ in rows:
        kind = _RANGE_OF_ROLE.get(role) if caus == "parameter" else None
        kind = kind and kind.format(link_kinds[index] if "{}" in kind else "")
        if kind in ranges:
            out[name] = (kind, *map(float, ranges[kind]))
    table = {"ranges": out}
    if "gear_ratio" in ranges:
        table["ratio"] = tuple(map(float, ranges["gear_ratio"]))
    return table


def _c_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _table_c(model: str, guid: str, table: dict) -> str:
    caus = {"parameter": "TC_PARAMETER", "input": "TC_INPUT", "output": "TC_OUTPUT", "local": "TC_LOCAL"}
    header = "motor_fmu.h" if table["motor"] else "tc_chain.h"
    lines = [f"/* tc_model_def.c -- the variable table of {model} (generated by torsionchain.native.build) */",
             '#include "fmi2_common.h"', '#include "tc_me.h"', f'#include "{header}"', "",
             "static const tc_var VARS[] = {"]
    ranges = table.get("ranges", {})
    for name, c, role, index, start, _, _, *integer in table["rows"]:
        rng = ranges.get(name)
        tail = f"{_c_string(rng[0].replace('_', ' '))}, {rng[1]!r}, {rng[2]!r}" if rng else "NULL, 0.0, 0.0"
        lines.append(f"    {{{_c_string(name)}, {caus[c]}, {role}, {index}, {start!r}, "
                     f"{int(bool(integer and integer[0]))}, {tail}}},")
    lines += ["};", f"static const int LINKS[] = {{{', '.join(table['links']) or '0'}}};",
              f"static const int ME_STATES[] = {{{', '.join(str(v) for v in table['me'])}}};",
              "/* the Model Exchange states' nominal values (fmi2GetNominalsOfContinuousStates) */",
              f"const double TC_ME_NOMINALS[] = {{{', '.join(map(repr, _nominals(table))) or '1.0'}}};", "",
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


def _nominals(table: dict) -> list:
    """The ME states' nominals of ``table`` (1 each for a table without them)."""
    return [float(v) for v in table.get("nominals", [1.0] * len(table["me"]))]


# ----------------------------------------------------------------------------- ME dependencies
#: each chain output as a linear form in tc_chain.h's state (``phi0``, ``theta_s``, ``w0``, ``dtheta_s``;
#: ``theta_0 = 0``; the fixed end's ``phi0``, ``w0`` are inputs) up to its factors (a ratio, a
#: stiffness), by role and body/link index ``s``: ``{symbol: sign}``; a link's load ``c (theta_{s+1} -
#: theta_s) + b (dtheta_{s+1} - dtheta_s)``, the fixed end's ``M0`` eq 13
_CHAIN_OUTPUT_OF = {
    "TC_R_O_PHI": lambda s, last: {"phi0": 1, ("th", s): 1}, "TC_R_O_Q": lambda s, last: {"phi0": 1, ("th", s): 1},
    "TC_R_O_W": lambda s, last: {"w0": 1, ("dth", s): 1}, "TC_R_O_TH": lambda s, last: {("th", s): 1},
    "TC_R_O_DTH": lambda s, last: {("dth", s): 1},
    "TC_R_O_LOAD": lambda s, last: {("th", s + 1): 1, ("th", s): -1, ("dth", s + 1): 1, ("dth", s): -1},
    "TC_R_O_ERR": lambda s, last: {("th", last): 1}, "TC_R_O_ERRM": lambda s, last: {("th", last): 1},
    "TC_R_O_M0": lambda s, last: {("th", 1): -1, ("dth", 1): -1}}
#: the motors' outputs as functions of their Model Exchange states (motors.c: M0 = kt i, u(z, e))
_MOTOR_OUTPUT_OF = {"DCServoMotor": {"M0": {"i"}, "i": {"i"}, "u": {"z"}}, "InductionMotor": {"M0": {"M0"}}}


def _chain_form(role: str, s: int, last: int, fixed_end: bool) -> dict:
    """The output's linear form without the zero ``theta_0`` and (fixed end) the inputs ``phi0``, ``w0``."""
    form = _CHAIN_OUTPUT_OF.get(role, lambda s, last: {})(s, last)
    return {k: v for k, v in form.items()
            if not (k in ("phi0", "w0") and fixed_end) and not (k not in ("phi0", "w0") and k[1] == 0)}


def _chain_dependencies(table: dict, outputs: list) -> dict:
    """The chain's outputs' Model Exchange states: each output's form times the inverse of the map
    from the state to the ME states (the torque model's ``q_s = (phi0 + theta_s) / i_0s``), its
    nonzero pattern; the ratios, one per ME state, scale rows and so do not change that pattern."""
    import numpy as np  # noqa: PLC0415

    rows, me = table["rows"], table["me"]
    fixed_end, last = table["kind"] == "TC_KIND_FIXED_END", len(table["links"])
    forms = {vr: _chain_form(rows[vr][2], rows[vr][3], 0, fixed_end) for vr in me}
    symbols = sorted({k for f in forms.values() for k in f}, key=str)
    if len(symbols) != len(me):
        raise NativeBuildError(f"{len(me)} Model Exchange states over {len(symbols)} state entries")
    T = np.array([[forms[vr].get(k, 0) for k in symbols] for vr in me], dtype=float)
    inv = np.linalg.inv(T)                          # state entries from the ME states
    deps = {}
    for vr in outputs:
        form = _chain_form(rows[vr][2], rows[vr][3], last, fixed_end)
        c = np.array([form.get(k, 0) for k in symbols], dtype=float) @ inv
        deps[vr] = {me[j] for j in np.flatnonzero(np.abs(c) > 1e-12)}
    return deps


def me_dependencies(model: str, table: dict) -> dict:
    """``{output vr: Model Exchange state vrs}``: the continuous states each continuous output is a
    function of in Model Exchange (where the states are knowns), added to the outputs' input
    dependencies of Co-Simulation in the one ModelStructure FMI 2.0 has (2.2.8)."""
    rows, me = table["rows"], table["me"]
    outputs = [vr for vr, r in enumerate(rows) if r[1] == "output" and not r[7]]
    if table["motor"]:
        by_name = {rows[vr][0]: vr for vr in me}
        fn = _MOTOR_OUTPUT_OF.get(model, {})
        return {vr: {by_name[n] for n in fn.get(rows[vr][0], ())} for vr in outputs}
    return _chain_dependencies(table, outputs)


def _add_state_dependencies(ms: Element, deps: dict) -> None:
    """Extend each output's ``dependencies`` (1-based indices, sorted) by its Model Exchange states."""
    for u in ms.find("Outputs"):
        vr = int(u.get("index")) - 1
        if deps.get(vr):
            have = {int(i) for i in (u.get("dependencies") or "").split()}
            u.set("dependencies", " ".join(str(i) for i in sorted(have | {v + 1 for v in deps[vr]})))
            if u.get("dependenciesKind") is not None:
                raise NativeBuildError(f"output {vr}: dependenciesKind is not extended here")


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
        canSerializeFMUstate="true", providesDirectionalDerivative="false" if table["motor"] else "true"))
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
            if "der_nominals" in table:
                attrs["nominal"] = repr(float(table["der_nominals"][index]))
        else:
            text = f"Continuous state {name} (Model Exchange; the integral of the speed error e)"
        sv = SubElement(mv, "ScalarVariable", dict(
            name=name, valueReference=str(vr), description=text,
            causality="local", variability="continuous", initial="calculated"))
        SubElement(sv, "Real", attrs)
    for vr, nominal in zip(table["me"], _nominals(table)):     # the states' scales (chain_nominals)
        mv[vr][0].set("nominal", repr(nominal))
    ms = root.find("ModelStructure")
    _add_state_dependencies(ms, me_dependencies(model, table))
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
