"""Build the FMUs of the user's own train: ``<Name>_Torque.fmu`` and ``<Name>_FixedEnd.fmu``.

``python -m torsionchain.fmu.train_build --params mytrain.toml [--name MyDrive] [--out build]``, or
:func:`build_train_fmus`.  The FMUs carry the runtime every FMU carries
(:func:`torsionchain.fmu.build.runtime_sources`); the train itself (a
:class:`~torsionchain.fmu.spec.TrainSpec`) is a literal in the entry module, whose name carries a hash of runtime and spec (two trains of one name never share a module in one
process).  The build is :func:`torsionchain.fmu.build.build_jobs`'s, as for every pythonfmu FMU
(:func:`train_job` says what a train's entry module holds).

``extra/`` reference results (:func:`train_reference_files`), computed independently of the FMU
code, over the four-mass FMUs' DefaultExperiment (0..8 s, 1 ms; run-up ``eps0 = 10 rad/s2`` to
``tp = 3 s``, braking to ``6 s``):

* ``<Name>_FixedEnd``: :func:`torsionchain.response.transient_error` (eq 26, Duhamel's integral of the
  piecewise-constant acceleration in closed form);
* ``<Name>_Torque``: the drive ``M0 = sum(J*) eps0(t)``, ``Mc = 0``; the deformation subsystem
  in complex modes (eigendecomposition) with the step responses ``tau phi_1(p tau)`` and the rotor's
  motion by their exact integrals ``tau^2 phi_2``, ``tau^3 phi_3`` (:func:`torque_runup`).
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from ..chain import Chain
from ..params import ParameterError
from ..profiles import PiecewiseConstantAcceleration, trapezoid
from ..response import transient_error
from . import build as _B
from . import reference as R
from .model import make_models
from .spec import TrainSpec

__all__ = ["build_train_fmus", "build_spec_fmus", "train_job", "train_runtime_sources", "train_reference_files",
           "train_reference_experiment", "torque_runup", "phi_k", "fmu_names", "spec_from_file", "build_isolated",
           "build_child", "build_specs_child", "main"]



def fmu_names(name: str) -> tuple:
    """``(<name>_Torque, <name>_FixedEnd)``."""
    return (f"{name}_Torque", f"{name}_FixedEnd")


def train_runtime_sources() -> dict:
    """``{relative path: bytes}``: the runtime every FMU carries (:func:`torsionchain.fmu.build.runtime_sources`)."""
    return _B.runtime_sources()


# ----------------------------------------------------------------------------- references
def phi_k(z, k: int) -> np.ndarray:
    """``phi_k(z) = sum_j z^j / (j + k)!`` (``phi_1 = (e^z - 1)/z``, ...), complex, no cancellation."""
    z = np.asarray(z, complex)
    out = np.empty_like(z)
    small = np.abs(z) < 1.0
    zs = z[small]
    acc = np.zeros_like(zs)
    term = np.full_like(zs, 1.0 / math.factorial(k))
    for j in range(40):
        acc = acc + term
        term = term * zs / (j + k + 1)
    out[small] = acc
    zl = z[~small]
    v = np.exp(zl)
    for m in range(1, k + 1):                       # phi_m = (phi_{m-1} - 1/(m-1)!) / z
        v = (v - 1.0 / math.factorial(m - 1)) / zl
    out[~small] = v
    return out


def torque_runup(chain: Chain, t, times, M0_levels, M3_levels):
    """Free chain (eq 11) from rest under piecewise-constant ``M0`` (rotor) and generalized ``M3``
    (last body), ``levels[i]`` from ``times[i]`` on: ``(phi0, theta, w0, theta_dot)``.

    The deformations ``theta_s = phi_s - phi_0`` obey ``z' = A z + B u`` (the rigid-body mode drops
    out, ``K 1 = B 1 = 0``); ``A = V diag(p) V^-1``; a jump ``du`` at ``t_i`` adds
    ``V diag(tau phi_1(p tau)) V^-1 B du``, and ``w0' = a z + g u`` integrates to
    ``g du tau + a V diag(tau^2 phi_2) V^-1 B du`` (``phi0``: ``tau^2/2``, ``tau^3 phi_3``).
    """
    free = chain.free()
    n = chain.n_bodies
    Minv = 1.0 / chain.J
    K1, B1 = free.K[:, 1:], free.B[:, 1:]
    S = np.hstack([-np.ones((n - 1, 1)), np.eye(n - 1)])          # theta'' = S phi''
    m = n - 1
    A = np.zeros((2 * m, 2 * m))
    A[:m, m:] = np.eye(m)
    A[m:, :m] = -S @ (Minv[:, None] * K1)
    A[m:, m:] = -S @ (Minv[:, None] * B1)
    Bz = np.zeros((2 * m, 2))
    Bz[m:] = S @ (Minv[:, None] * free.F)
    a = -np.concatenate([K1[0], B1[0]]) * Minv[0]
    g = free.F[0] * Minv[0]
    p, V = np.linalg.eig(A)
    t = np.asarray(t, float)
    U = np.column_stack([M0_levels, M3_levels]).astype(float)
    dU = np.diff(np.vstack([np.zeros(2), U]), axis=0)
    z = np.zeros((t.size, 2 * m))
    w0 = np.zeros(t.size)
    phi0 = np.zeros(t.size)
    for ti, du in zip(times, dU):
        if not np.any(du):
            continue
        tau = np.maximum(t - ti, 0.0)[:, None]
        bq = np.linalg.solve(V, (Bz @ du).astype(complex))
        pt = p[None, :] * tau
        z += ((tau * phi_k(pt, 1) * bq) @ V.T).real
        aV = a @ V
        w0 += float(g @ du) * tau[:, 0] + ((tau**2 * phi_k(pt, 2) * bq) @ aV).real
        phi0 += 0.5 * float(g @ du) * tau[:, 0] ** 2 + ((tau**3 * phi_k(pt, 3) * bq) @ aV).real
    return phi0, z[:, :m], w0, z[:, m:]


def _derived(spec: TrainSpec, chain: Chain, phi0, th, w0, dth) -> dict:
    """The outputs from rotor motion and deformations, written out again (independent of the model)."""
    r, d = chain.ratio, chain.link_factor
    z = np.zeros((th.shape[0], 1))
    dphi, dphid = np.diff(np.hstack([z, th]), axis=1), np.diff(np.hstack([z, dth]), axis=1)
    load = (chain.c * dphi + chain.b * dphid) / d
    out = {}
    for s, b in enumerate(spec.bodies):
        ph = phi0 if s == 0 else phi0 + th[:, s - 1]
        wd = w0 if s == 0 else w0 + dth[:, s - 1]
        out[f"q_{b}"], out[f"w_{b}"], out[f"phi_{b}"] = ph / r[s], wd / r[s], ph
        if s:
            out[f"theta_{b}"], out[f"dtheta_{b}"] = th[:, s - 1], dth[:, s - 1]
    for s, (l, k) in enumerate(zip(spec.links, spec.kinds)):
        out[("T_" if k == "shaft" else "F_") + l] = load[:, s]
    out[f"err_{spec.bodies[-1]}"] = th[:, -1] / r[-1]
    out[f"err_{spec.bodies[-1]}_motor"] = th[:, -1]
    return out


def train_reference_experiment(spec: TrainSpec, variant: str, t=None):
    """``(inputs, outputs)`` column dicts of the variant's default experiment (module docstring)."""
    t = R.experiment_grid("GearTrainTorque") if t is None else np.asarray(t, float)
    chain = Chain.from_train(spec.train())
    model = make_models(spec)[variant]
    if variant == "FixedEnd":
        table = R.fixed_end_input_table(t, R.EPS0, R.TP, 0.0)
        times, lv = R.held_levels(t, table["eps0"])
        tr = transient_error(chain.fixed_end(), PiecewiseConstantAcceleration(times, lv[:, 0]), t)
        phi0, w0, eps = (R.in_force(table[n]) for n in ("phi0", "w0", "eps0"))
        out = _derived(spec, chain, phi0, tr.theta, w0, tr.theta_dot)
        out["M0"] = chain.J[0] * eps - chain.b[0] * tr.theta_dot[:, 0] - chain.c[0] * tr.theta[:, 0]  # eq 13
    else:
        eps = trapezoid(R.EPS0, R.TP).eps(t)
        table = {"time": t, "M0": float(np.sum(chain.J)) * eps, "Mc": np.zeros_like(t)}
        times, lv = R.held_levels(t, np.column_stack([table["M0"], table["Mc"]]))
        phi0, th, w0, dth = torque_runup(chain, t, times, lv[:, 0], lv[:, 1] / chain.ratio[-1])
        out = _derived(spec, chain, phi0, th, w0, dth)
    cols = {"time": t}
    cols.update({v.name: np.asarray(out[v.name], float) for v in model.OUTPUTS})
    return table, cols


def _manifest(model: str, variant: str) -> str:
    from xml.sax.saxutils import quoteattr  # noqa: PLC0415

    method = ("eq 26, the exact response to piecewise-constant rotor acceleration" if variant == "FixedEnd" else
              "drive M0 = sum(J*) eps0(t), Mc = 0; complex modes of the deformation subsystem with exact "
              "step responses and their integrals for the rotor")
    result = (f"Outputs of the default experiment (0..8 s, step 1 ms), computed independently of the FMU: "
              f"{method}. {R.OUTPUT_RECORDING[0].upper()}{R.OUTPUT_RECORDING[1:]}")
    inputs = f"Inputs of the default experiment, {R.INPUT_READING}. {R._SWITCHES}"  # noqa: SLF001
    return "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>', "<fmiReferences",
        '    xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"',
        '    xmlns:fmi-ls="http://fmi-standard.org/fmi-ls-manifest"',
        '    fmi-ls:fmi-ls-name="org.fmi-standard.fmi-ls-ref"', '    fmi-ls:fmi-ls-version="1.0.0-alpha.1">',
        f'    <Related type="text/csv" source="{model}_out.csv" role="result" description={quoteattr(result)}/>',
        f'    <Related type="text/csv" source="{model}_in.csv" role="input" description={quoteattr(inputs)}/>',
        "</fmiReferences>", ""])


def train_reference_files(spec: TrainSpec, variant: str) -> dict:
    """``{zip path: bytes}``: the variant's ``extra/`` reference results with their manifest.

    Computed once per process, train and variant, so the pythonfmu train FMU and its native twin
    built in one run carry the same bytes (two computations may round differently on another CPU
    or BLAS kernel)."""
    key = (spec.name, spec.digest(), variant)
    if key not in _REFERENCES:
        model = f"{spec.name}_{variant}"
        table, cols = train_reference_experiment(spec, variant)
        while len(_REFERENCES) >= 8:                # a few trains' worth (~2 MB each)
            _REFERENCES.pop(next(iter(_REFERENCES)))
        _REFERENCES[key] = {f"{R.LS_REF_DIR}/fmi-ls-manifest.xml": _manifest(model, variant).encode(),
                            f"{R.LS_REF_DIR}/{model}_out.csv": R.csv_text(cols).encode(),
                            f"{R.LS_REF_DIR}/{model}_in.csv": R.csv_text(table).encode()}
    return dict(_REFERENCES[key])


#: the reference files computed in this process, oldest first
_REFERENCES: dict = {}


# ----------------------------------------------------------------------------- build
def train_job(spec: TrainSpec, variant: str) -> _B.EntryJob:
    """The :class:`~torsionchain.fmu.build.EntryJob` of ``spec``'s ``variant`` FMU: the spec a literal
    in its entry module (its digest in the module's name), the class on :func:`.slave.chain_slave_base`."""
    cls = f"{spec.name}_{variant}"
    return _B.EntryJob(cls, f"_slave.chain_slave_base(SPEC, {variant!r})", train_reference_files(spec, variant),
                       key=spec.digest(), preamble=f"SPEC = {spec.to_dict()!r}\n\n",
                       doc=f"{cls}: the train {spec.name!r} ({variant}); see {{pkg}}.fmu.slave.chain_slave_base.")


def build_spec_fmus(spec: TrainSpec, out_dir="build", validate: bool = True) -> list:
    """Build ``spec``'s two FMUs into ``out_dir`` (:func:`torsionchain.fmu.build.build_jobs`: staged,
    validated, moved into place); their paths."""
    return _B.build_jobs([train_job(spec, v) for v in ("Torque", "FixedEnd")], out_dir, validate)


def spec_from_file(toml_path, name: str | None = None) -> TrainSpec:
    """The :class:`TrainSpec` of a train file; the FMU base name: ``name``, else the file's
    ``train.name``, else the file's stem (made an identifier)."""
    from .train_config import read_train_file  # noqa: PLC0415

    tf = read_train_file(toml_path)
    if name is None:
        name = tf.name or _identifier(Path(toml_path).stem)
    return TrainSpec.from_train(tf.train, tf.names, name, tf.description)


def _identifier(stem: str) -> str:
    s = "".join(ch if (ch.isascii() and ch.isalnum()) else "_" for ch in stem)
    return s if s[:1].isalpha() else f"Train_{s}"


def build_train_fmus(toml_path, name: str | None = None, out_dir="build", validate: bool = True) -> list:
    """Build ``<name>_Torque.fmu`` and ``<name>_FixedEnd.fmu`` of the train in ``toml_path``.

    Raises :class:`~torsionchain.params.ParameterError` (one line naming the field) for a bad file
    or name.
    """
    return build_spec_fmus(spec_from_file(toml_path, name), out_dir, validate)


class _Repr(str):
    """A value already written as its repr (a child's ParameterError re-raised here)."""

    def __repr__(self):
        return str(self)


def build_child(spec: dict, workdir) -> dict:
    """:func:`torsionchain.hosts.isolated.run_isolated` target: build ``spec["params"]``'s FMUs
    (``name``, ``out_dir``, ``validate``) in a fresh process; ``{"paths": [...]}`` or ``{"error": line}``."""
    try:
        paths = build_train_fmus(spec["params"], spec.get("name"), spec["out_dir"], spec.get("validate", True))
    except ParameterError as e:
        return {"error": str(e), "field": e.field, "value": repr(e.value), "reason": e.reason}
    return {"paths": [str(p) for p in paths]}


def build_specs_child(spec: dict, workdir) -> dict:
    """:func:`torsionchain.hosts.isolated.run_isolated` target: build the FMUs of every
    :class:`TrainSpec` dict of ``spec["specs"]`` into ``spec["out_dir"]`` (one process, one pythonfmu
    import); ``{"paths": [[torque, fixed end], ...], "wall_s": [...]}``."""
    import time  # noqa: PLC0415

    paths, walls = [], []
    for d in spec["specs"]:
        t0 = time.perf_counter()
        paths.append([str(p) for p in build_spec_fmus(TrainSpec.from_dict(d), spec["out_dir"],
                                                      spec.get("validate", True))])
        walls.append(time.perf_counter() - t0)
    return {"paths": paths, "wall_s": walls}


def build_isolated(toml_path, name: str | None = None, out_dir="build", validate: bool = True,
                   timeout: float = 600.0) -> list:
    """:func:`build_train_fmus` in a fresh process (pythonfmu imports the built runtime to write the
    description; the caller's process stays clean).  A bad file raises ParameterError here."""
    from ..hosts.isolated import run_isolated  # noqa: PLC0415

    res = run_isolated("torsionchain.fmu.train_build:build_child",
                       {"params": str(Path(toml_path).resolve()), "name": name,
                        "out_dir": str(Path(out_dir).resolve()), "validate": validate},
                       timeout=timeout, prefix="tc-train-build-")
    if "error" in res:
        raise ParameterError(res["field"], _Repr(res["value"]), res["reason"])
    return [Path(p) for p in res["paths"]]


def main(argv=None) -> int:
    """``--params FILE [--name NAME] [--out DIR] [--no-validate]``; prints the paths (0) or the error (1)."""
    ap = argparse.ArgumentParser(prog="python -m torsionchain.fmu.train_build",
                                 description="Build the FMUs of a gear train given in a TOML file.")
    ap.add_argument("--params", required=True)
    ap.add_argument("--name", default=None)
    ap.add_argument("--out", default="build")
    ap.add_argument("--no-validate", action="store_true")
    args = ap.parse_args(argv)
    try:
        paths = build_train_fmus(args.params, args.name, args.out, validate=not args.no_validate)
    except ParameterError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except Exception as e:  # noqa: BLE001
        print(f"error: {e}", file=sys.stderr)
        return 1
    for p in paths:
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
