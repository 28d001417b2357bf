"""Cross-validation campaign for the user's own train: ``torsionchain validate --params FILE``.

Closed form (the core on the reduced chain) vs the train's FMUs (built from the file, run by fmpy in
fresh processes) vs Exudyn on the PHYSICAL, unreduced bodies (:mod:`.exudyn_train`):

* natural frequencies: Exudyn's eigenvalues (fixed end, free) and the Torque FMU's free vibration
  (the one-step map ``Phi`` fitted to the sampled deformation state, ``lambda = log(mu)/h``) vs
  :func:`torsionchain.modal.modal_analysis`;
* static deflection under a drag on the last body: Exudyn's static solver, the FixedEnd FMU settled
  with heavy damping, vs ``C^-1 M``;
* steady-state harmonic error (positional damping, eq 24) at ``nu = 0.8 k1``: Exudyn, the FMU;
* run-up (``eps0 = 10 rad/s2``, eq 26): the FixedEnd FMU and Exudyn vs Duhamel's integral, the Torque
  FMU vs the complex-mode closed form (:func:`torsionchain.fmu.train_build.torque_runup`).

Exudyn's tolerance is its own convergence: each Exudyn run is made at ``h`` and ``h/2`` (trapezoidal
rule, second order), ``est = |x_h - x_h/2| / 3`` is Richardson's estimate of the error at ``h/2``,
and the check is ``|x_h/2 - closed form| <= 2 est + floor`` (relative to the peak; ``floor`` 1e-9 for
the round-off of a converged run).  The observed order ``log2(e_h / e_h/2)`` is reported.
"""
from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path

import numpy as np

from ..chain import Chain
from ..modal import modal_analysis
from ..params import GearTrain, Load, ParameterError
from ..profiles import trapezoid
from ..response import harmonic_error, static_error, transient_error
from .campaign import CampaignResult, Check, scalar_motion
from .tolerances import convergence_tolerance

__all__ = ["run_train_campaign", "write_train_report", "fmu_frequencies", "proportional"]

EPS0, TP, N1, PSI = 10.0, 3.0, 1.0, 0.4


def proportional(train: GearTrain, lam: float) -> GearTrain:
    """``train`` with ``b = lam c`` on every link (invariant under the reduction, eqs 6, 8)."""
    from dataclasses import replace  # noqa: PLC0415

    return GearTrain(train.inertias, tuple(replace(lk, damping=lam * lk.stiffness) for lk in train.links))


def _rel(err, ref) -> float:
    r = float(np.max(np.abs(ref)))
    return float(np.max(np.abs(err))) / r if r > 0 else float(np.max(np.abs(err)))


def _add(res, name, backend, err, ref, tol, note):
    a, r = float(np.max(np.abs(err))), _rel(err, ref)
    res.checks.append(Check(name, backend, a, r, tol, bool(r <= tol), note))


def _converged(res, name, x_h, x_h2, ref, h, floor=1e-9):
    """The Exudyn check with its tolerance from the step-size convergence (module docstring)."""
    e_h, e_h2 = _rel(x_h - ref, ref), _rel(x_h2 - ref, ref)
    tol = convergence_tolerance(x_h, x_h2, factor=2.0 / 3.0, floor=floor, ref=ref)
    order = math.log2(e_h / e_h2) if e_h2 > 0 and e_h > 0 else float("nan")
    _add(res, name, "exudyn", x_h2 - ref, ref, tol,
         f"trapezoidal rule at h = {h / 2:g} s; tolerance 2x Richardson's estimate |x_h - x_h/2|/3 "
         f"(h = {h:g} s) + {floor:g}; errors {e_h:.2e} (h), {e_h2:.2e} (h/2), observed order {order:.2f}")
    res.exudyn_sweep.append({"check": name, "solver": "trapezoidal", "step_size_s": h, "max_rel_error": e_h})
    res.exudyn_sweep.append({"check": name, "solver": "trapezoidal", "step_size_s": h / 2, "max_rel_error": e_h2,
                             "observed_order": order})


def _theta(chain: Chain, q) -> np.ndarray:
    phi = np.asarray(q) * chain.ratio
    return phi[:, 1:] - phi[:, :1]


# ----------------------------------------------------------------------------- FMU plumbing
class _Ctx:
    def __init__(self, tf, spec, fmus, quick, res):
        self.tf, self.spec, self.fmus, self.quick, self.res = tf, spec, fmus, quick, res
        self.b, self.l = spec.bodies, spec.links
        self.ch0 = Chain.from_train(proportional(tf.train, 0.0))
        self.k = modal_analysis(self.ch0.fixed_end()).k
        self.k1, self.kmax = float(self.k[0]), float(self.k[-1])
        # Exudyn's step: the stiffest mode resolved (k_max h <= 0.3), at most 1e-5 s, dividing 1 ms
        self.h_ex = 1e-3 / max(100, math.ceil(1e-3 * self.kmax / 0.3))

    def params(self, train: GearTrain) -> dict:
        p = {f"J_{b}": float(J) for b, J in zip(self.b, train.inertias)}
        for l, lk in zip(self.l, train.links):
            p[f"c_{l}"], p[f"b_{l}"] = float(lk.stiffness), float(lk.damping)
            if lk.kind == "mesh":
                p[f"rb_in_{l}"], p[f"rb_out_{l}"] = float(lk.rb_in), float(lk.rb_out)
        return p

    def run(self, variant, train, stop, h, inputs, outputs, starts=None):
        from .fmu_runner import run_fmu  # noqa: PLC0415

        sv = dict(self.params(train), **(starts or {}))
        return run_fmu(self.fmus[variant], stop, h, outputs, sv, inputs)


def fmu_frequencies(resp, names_theta, names_dtheta, h) -> np.ndarray:
    """Natural frequencies [rad/s] from an undamped free-vibration run: the one-step map ``Phi``
    of the sampled deformation state ``z_k = (theta, dtheta)`` by least squares
    (``Z1 = Phi Z0``), its eigenvalues ``mu = exp(lambda h)``, ``|Im log(mu)| / h``, ascending, one per pair."""
    Z = np.column_stack([resp[n] for n in names_theta] + [resp[n] for n in names_dtheta])
    scale = np.max(np.abs(Z), axis=0)
    Z = Z / scale
    Phi = np.linalg.lstsq(Z[:-1], Z[1:], rcond=None)[0].T
    lam = np.log(np.linalg.eigvals(Phi).astype(complex)) / h
    w = np.sort(np.abs(lam.imag))
    return w[1::2]


# ----------------------------------------------------------------------------- parts
def _frequencies(c: _Ctx, ex) -> None:
    res = c.res
    for kind in ("fixed-end", "free"):
        kc = modal_analysis(c.ch0.fixed_end() if kind == "fixed-end" else c.ch0.free()).k
        ke = ex.with_train(proportional(c.tf.train, 0.0)).natural_frequencies(kind)
        sl = slice(1, None) if kind == "free" else slice(None)
        _add(res, f"natural frequencies, {kind} system", "exudyn", ke[sl] - kc[sl], kc[sl], 1e-6,
             "Exudyn ComputeODE2Eigenvalues on physical coordinates (connector Jacobians by numerical "
             "differentiation) vs eigh of the reduced chain")
    if c.fmus is None:
        return
    kf = modal_analysis(c.ch0.free()).k[1:]
    h = 0.5 / float(kf[-1])                    # the fastest mode at 0.5 rad per step: no aliasing
    n = 40 * len(kf) + 40
    rng = np.random.default_rng(16)
    starts = {f"theta_{b}_start": float(rng.uniform(-1e-3, 1e-3)) for b in c.b[1:]}
    starts.update({f"dtheta_{b}_start": float(rng.uniform(-1e-3, 1e-3)) * float(kf[-1]) for b in c.b[1:]})
    th, dth = [f"theta_{b}" for b in c.b[1:]], [f"dtheta_{b}" for b in c.b[1:]]
    t = np.arange(n + 1) * h
    r = c.run("Torque", proportional(c.tf.train, 0.0), n * h, h,
              {"time": t, "M0": 0 * t, "Mc": 0 * t}, th + dth, starts)
    wf = fmu_frequencies(r, th, dth, h)
    _add(res, "natural frequencies from a free-vibration run (torque model)", "fmu", wf - kf, kf, 1e-8,
         f"undamped Torque FMU from random initial deformations, {n} steps of h = {h:.3g} s; one-step map "
         "fitted to the sampled (theta, dtheta) by least squares, lambda = log(mu)/h, vs eigh of the reduced chain")


def _static(c: _Ctx, ex) -> None:
    res, ch0 = c.res, c.ch0
    Mc = -10.0 * ch0.ratio[-1]                     # physical drag on the last body: 10 N m on the motor axis
    th = static_error(ch0.fixed_end(), np.r_[np.zeros(ch0.n_bodies - 2), Mc / ch0.ratio[-1]]).theta
    q_cf = np.r_[0.0, th] / ch0.ratio
    q_ex = ex.with_train(proportional(c.tf.train, 0.0)).static_deflection(Mc)
    _add(res, "static deflection under a drag on the last body", "exudyn", q_ex - q_cf, q_cf, 1e-8,
         "Exudyn static solver (Newton, relative tolerance 1e-10) on physical angles vs C^-1 M")
    if c.fmus is None:
        return
    heavy = proportional(c.tf.train, 1.0 / c.k1)   # zeta_1 = 0.5; every mode decays at least like exp(-k1 t)
    stop = max(2.0, 40.0 / c.k1)
    t = np.array([0.0, stop / 4, stop / 2, 3 * stop / 4, stop])
    r = c.run("FixedEnd", heavy, stop, stop / 4, {"time": t, "phi0": 0 * t, "w0": 0 * t, "eps0": 0 * t,
                                                   "Mc": np.full(t.size, Mc)}, [f"q_{b}" for b in c.b])
    q_f = np.array([r[f"q_{b}"][-1] for b in c.b])
    _add(res, "static deflection under a drag on the last body", "fmu", q_f - q_cf, q_cf, 1e-9,
         f"FixedEnd FMU with damping zeta_1 = 0.5 in 4 exact steps of {stop / 4:g} s: settled to round-off")


def _harmonic(c: _Ctx, ex) -> None:
    res, quick = c.res, c.quick
    nu = 0.8 * c.k1
    tr = proportional(c.tf.train, PSI / (2 * np.pi * nu))
    ch = Chain.from_train(tr)
    M31 = 10.0                                     # generalized amplitude on the motor axis [N m]
    he = harmonic_error(ch.fixed_end(), Load(M30=0.0, M31=M31, nu=nu))
    per = 2 * np.pi / nu
    h = c.h_ex
    n2 = int(round((3 if quick else 10) * per / h / 2)) * 2
    t_end = n2 * h
    th0, thd0 = he.amplitude * np.sin(he.phase), he.amplitude * nu * np.cos(he.phase)
    q_init, qd_init = np.r_[0.0, th0] / ch.ratio, np.r_[0.0, thd0] / ch.ratio
    iN = ch.ratio[-1]
    exh = ex.with_train(tr)
    rm0 = lambda t: (0.0, 0.0, 0.0)  # noqa: E731
    Mc = lambda t: iN * M31 * math.sin(nu * t)  # noqa: E731
    runs = [exh.simulate_fixed_end(rm0, Mc, t_end, hh, q_init=q_init, qdot_init=qd_init) for hh in (h, h / 2)]
    stride = (1, 2)
    xs = [_theta(ch, r.states[:, :ch.n_bodies])[::s] for r, s in zip(runs, stride)]
    ref = he(runs[0].time)
    _converged(res, f"steady-state harmonic error at nu = 0.8 k1 = {nu:.4g} rad/s (psi = {PSI})", xs[0], xs[1],
               ref, h)
    res.timings[f"exudyn (harmonic, h = {h / 2:.3g} s)"] = runs[1].info["wall_s"]
    if c.fmus is None:
        return
    hf = min(1e-4, per / 100)
    nf = int(round(t_end / hf))
    gain, delay = np.sinc(nu * hf / 2 / np.pi), hf / 2      # the hold's fundamental (see campaign._harmonic)
    th0z = he.amplitude * gain * np.sin(-nu * delay + he.phase)
    thd0z = he.amplitude * gain * nu * np.cos(-nu * delay + he.phase)
    starts = {f"theta_{b}_start": float(v) for b, v in zip(c.b[1:], th0z)}
    starts.update({f"dtheta_{b}_start": float(v) for b, v in zip(c.b[1:], thd0z)})
    t = np.arange(nf + 1) * hf
    r = c.run("FixedEnd", tr, nf * hf, hf, {"time": t, "phi0": 0 * t, "w0": 0 * t, "eps0": 0 * t,
                                             "Mc": iN * M31 * np.sin(nu * t)}, [f"theta_{b}" for b in c.b[1:]], starts)
    th_f = np.column_stack([r[f"theta_{b}"] for b in c.b[1:]])
    ref_z = he.amplitude * gain * np.sin(nu * (r.time[:, None] - delay) + he.phase)
    _add(res, f"steady-state harmonic error at nu = 0.8 k1 = {nu:.4g} rad/s (psi = {PSI})", "fmu", th_f - ref_z,
         ref_z, 1e-3, f"FixedEnd FMU, zero-order-hold drag at h = {hf:.3g} s, started on eq 24 corrected for the "
         "hold (delay h/2, gain sinc(nu h/2)); the remainder is the response to the hold's harmonics near 2 pi/h")


def _runup_train(c: _Ctx) -> GearTrain:
    """The file's damping, or (an undamped file) b = lam c with the first mode decaying like exp(-n1 t)."""
    if any(lk.damping for lk in c.tf.train.links):
        return c.tf.train
    return proportional(c.tf.train, 2 * N1 / c.k1**2)


def _runup(c: _Ctx, ex) -> None:
    from ..fmu.train_build import torque_runup  # noqa: PLC0415

    res, quick = c.res, c.quick
    tr = _runup_train(c)
    ch = Chain.from_train(tr)
    prof = trapezoid(EPS0, TP)
    hf = 1e-3
    stop = 0.2 if quick else 8.0
    t = np.arange(int(round(stop / hf)) + 1) * hf
    t0 = time.perf_counter()
    cf = transient_error(ch.fixed_end(), prof, t)
    res.timings["closed form (run-up, 1 ms grid)"] = time.perf_counter() - t0
    res.series.update(time=t, **{"closed form": cf.theta})
    if c.fmus is not None:
        r = c.run("FixedEnd", tr, stop, hf, {"time": t, "phi0": prof.phi(t), "w0": prof.w(t), "eps0": prof.eps(t),
                                             "Mc": 0 * t}, [f"theta_{b}" for b in c.b[1:]])
        th = np.column_stack([r[f"theta_{b}"] for b in c.b[1:]])
        res.series["fmu"] = th
        res.timings["fmu (fmpy, run-up, 1 ms steps)"] = r.info["wall_s"]
        _add(res, "run-up and braking theta_s(t)", "fmu", th - cf.theta, cf.theta, 1e-9,
             "FixedEnd FMU, exact steps of the held acceleration (1 ms, aligned with tp, tT) vs Duhamel's "
             "integral in closed form (eq 26)")
        M0 = float(np.sum(ch.J)) * prof.eps(t)
        r = c.run("Torque", tr, stop, hf, {"time": t, "M0": M0, "Mc": 0 * t}, [f"theta_{b}" for b in c.b[1:]]
                  + [f"phi_{c.b[0]}"])
        _, thq, _, _ = torque_runup(ch, t, np.array([0.0, TP, 2 * TP]), np.sum(ch.J) * np.array([EPS0, -EPS0, 0.0]),
                                    np.zeros(3))
        thf = np.column_stack([r[f"theta_{b}"] for b in c.b[1:]])
        _add(res, "torque-driven run-up M0 = sum(J*) eps0(t): theta_s(t)", "fmu", thf - thq, thq, 1e-9,
             "Torque FMU (exact steps) vs complex modes of the deformation subsystem with exact step responses")
    t_ex = 0.1 if quick else 1.0
    h = c.h_ex
    n_ex = int(round(t_ex / hf))
    t_ex = n_ex * hf
    exr = ex.with_train(tr)
    runs = [exr.simulate_fixed_end(scalar_motion(prof), 0.0, t_ex, hh) for hh in (h, h / 2)]
    xs = []
    for r, hh in zip(runs, (h, h / 2)):
        s = int(round(hf / hh))
        xs.append(_theta(ch, r.states[:, :ch.n_bodies])[::s][: n_ex + 1])
    res.series["exudyn"] = xs[1]
    res.timings[f"exudyn (trapezoidal, run-up {t_ex:g} s, h = {h / 2:.3g} s)"] = runs[1].info["wall_s"]
    _converged(res, "run-up and braking theta_s(t)", xs[0], xs[1], cf.theta[: n_ex + 1], h)


# ----------------------------------------------------------------------------- campaign
def run_train_campaign(toml_path, quick: bool = False, out_dir=None, fmu_dir=None, progress: bool = False):
    """Run the campaign for the train in ``toml_path`` and write its report.

    Returns ``(CampaignResult, [report paths])`` (``summary.md`` first; default folder
    :func:`torsionchain.validation.default_report_dir` ``/ train_<name>``).  Exudyn is the optional
    ``validation`` extra (:class:`ParameterError` naming it when missing); a bad file raises
    :class:`ParameterError`; a failed FMU build is a failed check.
    """
    from ..fmu.train_build import build_isolated, spec_from_file  # noqa: PLC0415
    from ..fmu.train_config import read_train_file  # noqa: PLC0415

    try:
        from .exudyn_train import ExudynTrain  # noqa: PLC0415
    except ImportError as exc:
        raise ParameterError("validation", "exudyn", f"{exc}") from None
    tf = read_train_file(toml_path)
    spec = spec_from_file(toml_path)
    res = CampaignResult(quick=quick)
    say = (lambda s: print(f"[train campaign] {s}", flush=True)) if progress else (lambda s: None)
    t0 = time.perf_counter()
    try:
        fd = Path(fmu_dir) if fmu_dir is not None else Path(tempfile.mkdtemp(prefix="tc_train_validate_"))
        paths = build_isolated(toml_path, spec.name, fd)
        fmus = {p.stem.rsplit("_", 1)[1]: p for p in paths}
        res.checks.append(Check("FMUs build", "fmu", 0.0, 0.0, 0.0, True, "torsionchain.fmu.train_build"))
    except Exception as exc:  # noqa: BLE001 - a failed build is a failed check
        fmus = None
        res.checks.append(Check("FMUs build", "fmu", math.inf, math.inf, 0.0, False, f"build failed: {exc}"))
    res.timings["FMU build (both)"] = time.perf_counter() - t0
    say("FMUs built")
    c = _Ctx(tf, spec, fmus, quick, res)
    ex = ExudynTrain(tf.train, names=tf.names)
    for part in (_frequencies, _static, _harmonic, _runup):
        part(c, ex)
        say(part.__name__.strip("_"))
    from . import default_report_dir  # noqa: PLC0415

    out = Path(out_dir) if out_dir is not None else default_report_dir() / f"train_{spec.name}"
    return res, write_train_report(res, out, c)


def write_train_report(res, out_dir, ctx=None) -> list:
    """``summary.md`` (every check with its tolerance's reason, Exudyn's convergence, wall times),
    written atomically; returns the paths."""
    from ..files import atomic_write_text  # noqa: PLC0415

    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError("out_dir", str(out), f"cannot create the report folder: {exc.strerror}") from None
    head = ["# torsionchain cross-validation report: user train", ""]
    if ctx is not None:
        sp = ctx.spec
        head += [f"Train **{sp.name}**: {sp.n_bodies} bodies ({', '.join(sp.bodies)}), links "
                 + ", ".join(f"{l} ({k})" for l, k in zip(sp.links, sp.kinds))
                 + f"; reduction ratio i_0N = {ctx.ch0.ratio[-1]:.6g}; fixed-end natural frequencies "
                 + ", ".join(f"{k:.6g}" for k in ctx.k) + " rad/s.", "",
                 f"Variant: {'quick' if res.quick else 'full'}.", ""]
    lines = head + ["| check | backend | max abs error | max rel error | tolerance | passed |",
                    "|---|---|---|---|---|---|"]
    for ch in res.checks:
        lines.append(f"| {ch.name} | {ch.backend} | {ch.max_abs_error:.3e} | {ch.max_rel_error:.3e} | "
                     f"{ch.tolerance:.1e} | {'yes' if ch.passed else '**NO**'} |")
    lines += ["", "## Tolerances", ""] + [f"- **{ch.name}** ({ch.backend}): {ch.note}" for ch in res.checks]
    lines += ["", "## Exudyn step-size convergence (trapezoidal rule)", "",
              "| check | h [s] | max rel error vs closed form | observed order |", "|---|---|---|---|"]
    for s in res.exudyn_sweep:
        o = s.get("observed_order")
        lines.append(f"| {s['check']} | {s['step_size_s']:.3g} | {s['max_rel_error']:.2e} | "
                     f"{'-' if o is None else f'{o:.2f}'} |")
    lines += ["", "## Wall times", "", "| run | wall time [s] |", "|---|---|"]
    lines += [f"| {k} | {v:.3f} |" for k, v in res.timings.items()]
    lines += ["", f"Overall: {'PASSED' if res.passed else 'FAILED'} "
                  f"({sum(ch.passed for ch in res.checks)}/{len(res.checks)} checks)."]
    md = out / "summary.md"
    atomic_write_text(md, "\n".join(lines) + "\n")
    return [md]
