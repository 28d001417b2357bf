"""Native (C) builds of the user's own train FMUs: ``<Name>_Torque.fmu``, ``<Name>_FixedEnd.fmu``.

The same C code as ``GearTrainTorque``/``GearTrainFixedEnd`` (``chain_fmu.c``: the torque-driven free
chain, eq 11, and the chain with prescribed rotor motion, eqs 13-14, stepped exactly); only the
generated variable table ``sources/tc_model_def.c`` differs: the number of bodies, the kind of each
link (shaft or mesh), every variable's role and index (body, link, state entry), its start value (the
train's value) and the accurate range of each parameter (``params.RANGES``, with the FMU's own names
in the messages: ``c_stage1 = 1e+30: outside the accurate range ...``).

The model description is the pythonfmu train FMU's
(:func:`torsionchain.fmu.train_description.train_description_xml`) with what the native build adds
(:func:`torsionchain.native.description.describe`: ModelExchange, the states' derivatives as locals
after the pythonfmu variables, ``<SourceFiles>``, ``canInterpolateInputs``); ``extra/`` holds the
pythonfmu train FMU's closed-form reference results
(:func:`torsionchain.fmu.train_build.train_reference_files`).

* :func:`build_native_train` -- a TOML train file to ``<out_dir>/<Name>_Torque.fmu`` and ``_FixedEnd.fmu``;
* :func:`build_native_spec` -- the same from a :class:`~torsionchain.fmu.train.TrainSpec`;
* :func:`build_native_train_for_cli` -- ``(paths, note)`` for ``torsionchain build --params``;
* :func:`native_train_description`, :func:`train_table` -- the description, sources and table.
"""
from __future__ import annotations

from .build import toolchain_note, write_native_fmu
from .description import add_derivatives, describe, link_names, table_rows
from .toolchain import NativeBuildError, find_compiler, fmi_headers_dir

__all__ = ["MAX_NATIVE_BODIES", "train_roles", "train_table", "native_train_description", "build_native_spec",
           "build_native_train", "build_native_train_for_cli"]

#: the C chain code's Model Exchange buffers hold 512 states: 256 bodies (torque model, 2 N states)
MAX_NATIVE_BODIES = 256
_KIND = {"Torque": "TC_KIND_TORQUE", "FixedEnd": "TC_KIND_FIXED_END"}


def train_roles(spec, variant: str) -> dict:
    """``{(name, causality): (role, index)}`` of every variable of ``spec``'s ``variant`` FMU
    (tc_chain.h roles; naming scheme of :mod:`torsionchain.fmu.train`).

    Index: the body ``s`` (``J_``, ``q_``, ``w_``, ``phi_``, ``theta_``, ``dtheta_``; the friction
    ``Mf_``/``bv_``/``Mst_`` and ``stuck_`` of the last body), the link ``s`` joining bodies ``s`` and
    ``s+1`` (``c_``, ``b_``, ``rb_in_``, ``rb_out_``, ``T_``/``F_``; the backlash and friction links,
    ``backlash_``, ``contact_``: :class:`torsionchain.fmu.links.LinkNames`), or the
    entry of the state vector a start value initializes (tc_chain.h: torque ``(phi_0, theta_1..,
    phi_0', theta_1'..)``, fixed end ``(theta_1.., theta_1'..)``).
    """
    if variant not in _KIND:
        raise NativeBuildError(f"variant {variant!r}: must be one of {tuple(_KIND)}")
    b, N, fixed = spec.bodies, spec.n_bodies, variant == "FixedEnd"
    P, O, I = "parameter", "output", "input"    # noqa: E741
    if fixed:
        r = {("phi0", I): ("TC_R_IN_PHI0", 0), ("w0", I): ("TC_R_IN_W0", 0), ("eps0", I): ("TC_R_IN_EPS0", 0),
             ("M0", O): ("TC_R_O_M0", 0)}
    else:
        r = {("M0", I): ("TC_R_IN_M0", 0), (f"q_{b[0]}_start", P): ("TC_R_P_X0", 0),
             (f"w_{b[0]}_start", P): ("TC_R_P_X0", N)}
    r[("Mc", I)] = ("TC_R_IN_MLAST", 0)
    for s, x in enumerate(b):
        r[(f"J_{x}", P)] = ("TC_R_P_J", s)
        r[(f"q_{x}", O)] = ("TC_R_O_Q", s)
        if s or not fixed:                      # the fixed end's rotor motion is its input
            r[(f"w_{x}", O)] = ("TC_R_O_W", s)
            r[(f"phi_{x}", O)] = ("TC_R_O_PHI", s)
        if s:
            r[(f"theta_{x}", O)] = ("TC_R_O_TH", s)
            r[(f"dtheta_{x}", O)] = ("TC_R_O_DTH", s)
            r[(f"theta_{x}_start", P)] = ("TC_R_P_X0", s - 1 if fixed else s)
            r[(f"dtheta_{x}_start", P)] = ("TC_R_P_X0", (N - 1) + (s - 1) if fixed else N + s)
    for s, (l, k) in enumerate(zip(spec.links, spec.kinds)):
        r[(f"c_{l}", P)] = ("TC_R_P_C", s)
        r[(f"b_{l}", P)] = ("TC_R_P_B", s)
        r[(("T_" if k == "shaft" else "F_") + l, O)] = ("TC_R_O_LOAD", s)
        if k == "mesh":
            r[(f"rb_in_{l}", P)] = ("TC_R_P_RBIN", s)
            r[(f"rb_out_{l}", P)] = ("TC_R_P_RBOUT", s)
    r[(f"err_{b[-1]}", O)] = ("TC_R_O_ERR", 0)
    r[(f"err_{b[-1]}_motor", O)] = ("TC_R_O_ERRM", 0)
    names = getattr(_model_class(spec, variant), "LINKS", None)    # the backlash and friction links, if any
    if names is not None:
        for s, (g, c) in enumerate(zip(names.gaps, names.contacts)):
            r[(g, P)] = ("TC_R_P_GAP", s)
            r[(c, O)] = ("TC_R_O_CONTACT", s)
        for name, role in zip(names.friction, ("TC_R_P_MF", "TC_R_P_BV", "TC_R_P_MST")):
            r[(name, P)] = (role, N - 1)
        r[(names.stuck, O)] = ("TC_R_O_STUCK", N - 1)
    return r


def _check_size(spec) -> None:
    if spec.n_bodies > MAX_NATIVE_BODIES:
        raise NativeBuildError(f"{spec.name}: {spec.n_bodies} bodies; the native FMUs take at most "
                               f"{MAX_NATIVE_BODIES}")


def _ranges(spec) -> dict:
    """``{"ranges": {name: (kind, lo, hi)}, "ratio": (lo, hi)}`` from ``params.RANGES`` (empty without)."""
    from .. import params  # noqa: PLC0415

    ranges = getattr(params, "RANGES", None)
    if not ranges:
        return {}
    which = {f"J_{x}": "inertia" for x in spec.bodies}
    for l, k in zip(spec.links, spec.kinds):
        which[f"c_{l}"], which[f"b_{l}"] = f"{k}_stiffness", f"{k}_damping"
        if k == "mesh":
            which[f"rb_in_{l}"] = which[f"rb_out_{l}"] = "base_radius"
    out = {"ranges": {n: (kind, *map(float, ranges[kind])) for n, kind in which.items() if kind in ranges}}
    if "gear_ratio" in ranges:
        out["ratio"] = tuple(map(float, ranges["gear_ratio"]))
    return out


def _me_states(spec, variant: str) -> list:
    """The Model Exchange states: ``q_<b>``, ``w_<b>`` of every body (torque model);
    ``theta_<b>``, ``dtheta_<b>`` of bodies 1..N (fixed end)."""
    if variant == "FixedEnd":
        return [f"theta_{x}" for x in spec.bodies[1:]] + [f"dtheta_{x}" for x in spec.bodies[1:]]
    return [f"q_{x}" for x in spec.bodies] + [f"w_{x}" for x in spec.bodies]


def train_table(spec, variant: str, base_xml: str) -> dict:
    """The variable table (as :func:`torsionchain.native.description.model_table`) of ``spec``'s
    ``variant`` FMU from its pythonfmu description ``base_xml``; a variable without a role (the
    naming scheme changed) raises :class:`NativeBuildError`."""
    _check_size(spec)
    roles = train_roles(spec, variant)
    model = f"{spec.name}_{variant}"

    def role_of(name, caus, _count):
        try:
            return roles[(name, caus)]
        except KeyError:
            raise NativeBuildError(f"{model}: no role for the {caus} {name!r}") from None

    rows = table_rows(model, base_xml, role_of)
    if len(rows) != len(roles):
        missing = sorted(n for n, c in set(roles) - {(r[0], r[1]) for r in rows})
        raise NativeBuildError(f"{model}: the pythonfmu description lacks {missing}")
    me = add_derivatives(rows, _me_states(spec, variant), "TC_R_O_DER")
    table = {"rows": rows, "me": me, "kind": _KIND[variant], "motor": False,
             "links": tuple("TC_MESH" if k == "mesh" else "TC_SHAFT" for k in spec.kinds)}
    table.update(_ranges(spec))
    table.update(link_names(getattr(_model_class(spec, variant), "LINKS", None)))
    return table


def _model_class(spec, variant: str):
    from ..fmu.train import make_models  # noqa: PLC0415

    return make_models(spec)[variant]


def native_train_description(spec, variant: str) -> tuple:
    """``(xml_text, sources)``: the native ``<Name>_<variant>`` FMU's modelDescription.xml (the
    pythonfmu train FMU's plus ModelExchange, derivatives and SourceFiles) and its ``sources/``."""
    from ..fmu.train_description import train_description_xml  # noqa: PLC0415

    _check_size(spec)                     # before the pythonfmu description (its dependency probe)
    base = train_description_xml(_model_class(spec, variant))
    return describe(f"{spec.name}_{variant}", base, train_table(spec, variant, base))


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
    return build_native_spec(spec, out_dir, validate=validate), None
