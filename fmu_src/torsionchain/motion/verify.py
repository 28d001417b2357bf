"""Verification of a move on the other backends: the fixed-end FMU (fmpy) and the Exudyn model.

:func:`physical_params` maps a reduced chain onto the physical four-mass parameters the
backends take; :func:`fit_free_vibration` fits the free-vibration amplitudes to their samples;
:func:`verify_with_backends` runs both and compares with the core's closed form.  The FMU goes
through :mod:`torsionchain.validation.fmu_runner` (fresh process), Exudyn through
:mod:`torsionchain.validation.exudyn_model` (the ``validation`` extra).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..chain import Chain
from ..modal import ModalModel, modal_analysis
from ..params import FOUR_MASS_KEYS, GearTrain, ParameterError
from ..response import pole_form
from ._common import TWO_PI, _group_poles
from .profiles import Profile
from .residual import residual, theta_response

__all__ = ["physical_params", "fit_free_vibration", "verify_with_backends"]


def physical_params(chain_or_params) -> dict:
    """Physical four-mass parameters (FMU / Exudyn) of a chain or a parameter dict.

    A reduced chain equal to the paper's is mapped onto the ``paper-physical`` preset (rb1 = 0.04 m,
    rb2 = 0.12 m), its dampings ``b*`` to ``b* / d_s^2``; another reduced four-body chain onto unit base
    radii; a chain from a physical four-mass train gives that train's values.
    """
    from ..presets import PAPER_PHYSICAL, PAPER_REDUCED  # noqa: PLC0415

    if isinstance(chain_or_params, dict):
        missing = [k for k in FOUR_MASS_KEYS[:7] + ("rb1", "rb2") if k not in chain_or_params]
        if missing:
            raise ParameterError("params", missing, "missing four-mass keys")
        p = {k: float(chain_or_params.get(k, 0.0)) for k in FOUR_MASS_KEYS}
        GearTrain.four_mass(**p)  # validates
        return p
    ch = chain_or_params
    if ch.train is not None:
        try:
            p = ch.train.four_mass_dict()
        except ParameterError:
            raise ParameterError("chain", ch.kinds, "backends need a four-mass shaft-mesh-shaft train") from None
        p = {k: float(v) for k, v in p.items()}
        # the chain's b may have been replaced (damping model): map the reduced b back
        ref = Chain.from_train(GearTrain.four_mass(**p))
        bb = ch.b / ref.link_factor**2
        p.update(b01=float(bb[0]), b12=float(bb[1]), b23=float(bb[2]))
    else:
        if ch.n_bodies != 4:
            raise ParameterError("chain", ch.n_bodies, "backends need four bodies")
        if np.allclose(ch.J, PAPER_REDUCED["J"], rtol=1e-12) and np.allclose(ch.c, PAPER_REDUCED["c"], rtol=1e-12):
            p = dict(PAPER_PHYSICAL)
        else:
            p = dict(J0=ch.J[0], J1=ch.J[1], J2=ch.J[2], J3=ch.J[3], c01=ch.c[0], c12=ch.c[1], c23=ch.c[2],
                     b01=0.0, b12=0.0, b23=0.0, rb1=1.0, rb2=1.0)
        ref = Chain.from_train(GearTrain.four_mass(**p))
        bb = ch.b / ref.link_factor**2
        p.update(b01=bb[0], b12=bb[1], b23=bb[2])
        p = {k: float(v) for k, v in p.items()}
    check = Chain.from_train(GearTrain.four_mass(**p))
    for name in ("J", "c", "b"):
        a, b = getattr(check, name), getattr(ch, name)
        if not np.allclose(a, b, rtol=1e-9, atol=1e-12 * float(np.max(np.abs(b)) or 1.0)):
            raise ParameterError(f"chain.{name}", list(b), "the physical mapping does not reproduce the chain")
    return p


def fit_free_vibration(t, theta, t_end: float, modal: ModalModel, window: float | None = None) -> np.ndarray:
    """Per-mode free-vibration amplitudes at ``t_end`` fitted (least squares) to samples ``theta(t)``
    of one coordinate after the move: basis ``e^{-n_m tau} cos/sin(k_dm tau)``.  Returns ``(modes,)``."""
    t = np.asarray(t, float)
    y = np.asarray(theta, float)
    T1 = TWO_PI / modal.k[0]
    window = 3 * T1 if window is None else window
    sel = (t >= t_end - 1e-12) & (t <= t_end + window)
    tau = t[sel] - t_end
    poles = _group_poles(modal)
    cols = []
    for p in poles:
        if abs(p.imag) > 1e-12 * abs(p):
            cols += [np.exp(p.real * tau) * np.cos(p.imag * tau), np.exp(p.real * tau) * np.sin(p.imag * tau)]
        else:
            cols += [np.exp(p.real * tau), tau * np.exp(p.real * tau)]
    X = np.column_stack(cols)
    coef, *_ = np.linalg.lstsq(X, y[sel], rcond=None)
    return np.hypot(coef[0::2], coef[1::2])



_FMU_CACHE: dict = {}


def _fixed_end_fmu(fmu, fmu_dir):
    """Path of the fixed-end FMU: given, or built by ``torsionchain.fmu.build.build_all`` (cached)."""
    if fmu is not None:
        return Path(fmu), None
    try:
        from ..fmu.build import build_all  # noqa: PLC0415
    except Exception as exc:  # noqa: BLE001 - the builder is optional (the fmu extra)
        return None, f"FMU builder not importable: {type(exc).__name__}: {exc}"
    key = str(fmu_dir)
    if key not in _FMU_CACHE:
        import tempfile  # noqa: PLC0415

        from ..hosts.isolated import safe_base  # noqa: PLC0415

        d = Path(fmu_dir) if fmu_dir else Path(tempfile.mkdtemp(prefix="tc_design_fmu_", dir=safe_base()))
        try:
            paths = [Path(p) for p in build_all(d)]
        except Exception as exc:  # noqa: BLE001
            return None, f"FMU build failed: {type(exc).__name__}: {exc}"
        sel = [p for p in paths if p.stem == "GearTrainFixedEnd"] or [p for p in paths if "fixed" in p.stem.lower()]
        if not sel:
            return None, f"no fixed-end FMU among {[p.name for p in paths]}"
        _FMU_CACHE[key] = sel[0]
    return _FMU_CACHE[key], None


class _Case:
    """The physical chain, its fixed-end system and the closed-form reference of one verification."""

    def __init__(self, p: dict, profile: Profile, window, body: int):
        self.p, self.profile, self.body = p, profile, body
        self.chain = Chain.from_train(GearTrain.four_mass(**p))
        self.system = self.chain.fixed_end()
        self.modal = modal_analysis(self.system)
        self.pf = pole_form(self.system, self.modal)
        self.te = profile.end_time
        self.window = 3 * TWO_PI / self.modal.k[0] if window is None else float(window)
        self.t_stop = self.te + self.window

    def fit(self, t, theta):
        return fit_free_vibration(t, theta, self.te, self.modal, self.window)


def _verify_fmu(case: _Case, fmu, fmu_dir, step: float) -> dict:
    """The move on the fixed-end FMU (step-averaged acceleration held over each step) vs the core."""
    from ..stepper import simulate  # noqa: PLC0415

    fo = {"available": False}
    path, why = _fixed_end_fmu(fmu, fmu_dir)
    if path is None:
        fo["reason"] = why
        return fo
    try:
        from ..validation.fmu_runner import run_fmu  # noqa: PLC0415

        prof, system, body, te = case.profile, case.system, case.body, case.te
        h = float(step)
        t = np.arange(int(math.ceil(case.t_stop / h)) + 1) * h
        wv = prof.w(t)
        eps_avg = np.zeros(t.size)
        eps_avg[:-1] = np.diff(wv) / h
        inputs = {"time": t, "phi0": prof.phi(t), "w0": wv, "eps0": eps_avg, "Mc": np.zeros(t.size)}
        outs = [f"theta{s}" for s in range(1, system.n_dof + 1)]
        run = run_fmu(path, float(t[-1]), h, outs, case.p, inputs)
        th_f = np.column_stack([np.interp(t, run.time, run[o]) for o in outs])
        ref = simulate(system, t, np.column_stack([eps_avg, np.zeros(t.size)]), hold="zoh")
        exact = theta_response(system, prof, t, case.pf)
        fit, fit_ref = case.fit(t, th_f[:, body]), case.fit(t, ref.x[:, body])
        scale = float(np.max(np.abs(ref.x))) or 1.0
        fo.update(available=True, fmu=str(path), step_s=h, wall_time_s=run.info["wall_s"],
                  max_abs_diff_vs_core_same_input_rad=float(np.max(np.abs(th_f - ref.x))),
                  rel_diff_vs_core_same_input=float(np.max(np.abs(th_f - ref.x))) / scale,
                  max_abs_diff_vs_exact_profile_rad=float(np.max(np.abs(th_f - exact))),
                  residual_fit_per_mode_rad=fit, residual_fit_rad=float(fit.sum()),
                  core_same_input_residual_fit_rad=float(fit_ref.sum()),
                  post_move_peak_rad=float(np.max(np.abs(th_f[t >= te, body]))))
    except Exception as exc:  # noqa: BLE001 - a backend failure is a result, reported
        fo.update(available=False, reason=f"FMU run failed: {type(exc).__name__}: {exc}")
    return fo


def _verify_exudyn(case: _Case, step: float) -> dict:
    """The move on the Exudyn model (physical coordinates, prescribed rotor motion) vs the closed form."""
    eo = {"available": False}
    try:
        from ..validation.exudyn_model import ExudynGearTrain  # noqa: PLC0415
    except Exception as exc:  # noqa: BLE001
        eo["reason"] = f"Exudyn model not importable: {type(exc).__name__}: {exc}"
        return eo
    try:
        body, te = case.body, case.te
        h = float(step)
        t_stop = int(math.ceil(case.t_stop / h)) * h
        ex = ExudynGearTrain.from_dict(case.p)
        r = ex.simulate_fixed_end(case.profile.scalar_motion(), 0.0, t_stop, h, solver="trapezoidal")
        phi = r.states[:, :4] * case.chain.ratio
        th_e = phi[:, 1:] - phi[:, :1]
        # compare on a 0.1 ms subgrid (the closed form is exact at any time) plus every post-move sample
        stride = max(1, int(round(1e-4 / h)))
        idx = np.union1d(np.arange(0, r.time.size, stride), np.nonzero(r.time >= te)[0])
        exact = theta_response(case.system, case.profile, r.time[idx], case.pf)
        diff = float(np.max(np.abs(th_e[idx] - exact)))
        post = r.time[idx] >= te
        fit = case.fit(r.time, th_e[:, body])
        scale = float(np.max(np.abs(exact))) or 1.0
        eo.update(available=True, step_s=h, solver="trapezoidal", wall_time_s=r.info["wall_s"],
                  max_abs_diff_vs_exact_rad=diff, rel_diff_vs_exact=diff / scale,
                  residual_fit_per_mode_rad=fit, residual_fit_rad=float(fit.sum()),
                  post_move_peak_rad=float(np.max(np.abs(th_e[idx][post, body]))),
                  closed_form_post_move_peak_rad=float(np.max(np.abs(exact[post, body]))))
    except Exception as exc:  # noqa: BLE001
        eo.update(available=False, reason=f"Exudyn run failed: {type(exc).__name__}: {exc}")
    return eo


def verify_with_backends(chain_or_params, profile: Profile, *, backends=("fmu", "exudyn"), fmu=None,
                         fmu_dir=None, fmu_step: float = 5e-5, exudyn_step: float = 1e-5,
                         window: float | None = None, body: int = 1, progress=None) -> dict:
    """Run ``profile`` on the fixed-end FMU (fmpy) and on the Exudyn model; compare with the core.

    Parameters
    ----------
    chain_or_params : Chain (its damping as it is, see :func:`physical_params`) or physical dict.
    profile : the rotor motion.
    fmu : path of a fixed-end FMU; default: built by ``torsionchain.fmu.build.build_all`` (if importable).
    fmu_step : communication step [s].  The FMU holds its inputs over a step, so it gets the
        step-averaged acceleration (angle and speed exact at every step); the core is run with
        the same held input (:func:`torsionchain.stepper.simulate`, ``hold="zoh"``) for an exact
        comparison, and the residual is also compared with the closed form of the exact profile.
    exudyn_step : Exudyn TrapezoidalIndex2 step [s] (the prescribed rotor motion is exact).
    window : fit window after the move end (default 3 T1).
    progress : callable(str), optional
        Called with one line before each backend starts and when it ends (the CLI prints them
        on stderr: each backend takes tens of seconds).

    Returns a dict with ``closed_form`` (residual of ``theta_{body+1}``), ``fmu`` and ``exudyn``
    (``available``, ``reason``, ``residual_fit_rad`` per mode / total, ``max_abs_diff_rad`` vs
    the reference, ``wall_time_s``).  A backend that cannot run is reported with its reason.
    """
    p = physical_params(chain_or_params)
    case = _Case(p, profile, window, body)
    r_cf = residual(case.system, profile, case.modal, case.pf)
    out = {"profile": profile.name, "move_time_s": case.te, "physical_params": p, "body": body + 1,
           "closed_form": {"residual_rad": r_cf.amplitude[body], "residual_per_mode_rad": r_cf.per_mode[body],
                           "residual_all_rad": r_cf.amplitude}}
    say = progress or (lambda line: None)
    if "fmu" in backends:
        say(f"verify {profile.name}: fixed-end FMU in fmpy, step {fmu_step:g} s ...")
        out["fmu"] = _verify_fmu(case, fmu, fmu_dir, fmu_step)
        say(f"verify {profile.name}: FMU {'done' if out['fmu'].get('available') else 'unavailable'}")
    if "exudyn" in backends:
        say(f"verify {profile.name}: Exudyn, step {exudyn_step:g} s ...")
        out["exudyn"] = _verify_exudyn(case, exudyn_step)
    return out
