"""Ranking of candidate moves: :func:`design` and its JSON document :func:`design_dict`.

Candidates: the time-optimal trapezoid (baseline), a trapezoid tuned to a residual minimum, an
S-curve, cycloidal moves, and the trapezoid shaped by ZV, ZVD, EI and two-mode shapers.  Each is
scored by move time, residual vibration (:mod:`.residual`) and robustness to a first-frequency error.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..chain import Chain
from ..modal import ModalModel, modal_analysis
from ..params import ParameterError, check_nonnegative, check_positive
from ..response import pole_form
from ._common import TWO_PI, _first_mode_damping, _group_poles
from .profiles import Profile, _check_move, cycloidal_profile, s_curve_profile, trapezoid_profile, triangle_profile
from .residual import (Residual, damped_chain, pulse_pair_minima, pulse_pair_residual, residual, theta_response,
                       with_frequency_scale)
from .shapers import ei, zv, zvd

__all__ = ["Candidate", "DesignResult", "design", "design_dict"]


@dataclass
class Candidate:
    name: str
    kind: str
    profile: Profile
    move_time: float
    residual: Residual
    peak_error: np.ndarray
    peaks: dict
    robust_ratio: np.ndarray = None        # residual / trapezoid residual on the same perturbed chain
    robust_ratio_nominal: np.ndarray = None  # residual / the nominal trapezoid residual
    robust_max: float = math.nan
    robust_max_nominal: float = math.nan
    reduction: float = math.nan
    extension: float = math.nan
    meets: dict = field(default_factory=dict)
    rank: int = 0
    note: str = ""


@dataclass
class DesignResult:
    chain: Chain
    modal: ModalModel
    angle: float
    vmax: float
    amax: float
    n1: float | None
    body: int
    candidates: list
    baseline: Candidate
    recommendation: Candidate
    freq_ratio: np.ndarray
    freq_error: float
    targets: dict
    tp_scan: dict
    T1: float
    T1_damped: float


def _tuned_trapezoid(angle, vmax, amax, k1, n1, kd1):
    base = trapezoid_profile(angle, vmax, amax)
    ta0 = base.params["acceleration_time_s"]
    m = max(1, int(math.floor(ta0 * kd1 / TWO_PI)))
    mins = pulse_pair_minima(k1, n1, 4, start=m)
    ta = float(mins[mins >= ta0 * (1 - 1e-12)][0])
    return trapezoid_profile(angle, vmax, amax, ta=max(ta, ta0), name="trapezoid-tuned")


def _tuned_cycloid(angle, vmax, amax, system, modal, pf):
    """Cycloid with its duration at the first first-mode residual minimum at or after the shortest one
    (near ``k_d1 T = 2 pi m``; with strong damping, ``n1 T >> 1``, the minimum is shallow)."""
    from scipy.optimize import minimize_scalar

    base = cycloidal_profile(angle, vmax, amax)
    k1, zeta1, kd1, n1 = _first_mode_damping(modal)
    Td = TWO_PI / kd1
    m = max(2, int(math.ceil(base.T / Td)))
    lo, hi = max(base.T, (m - 0.5) * Td), (m + 0.5) * Td
    f = lambda T: residual(system, cycloidal_profile(angle, vmax, amax, T), modal, pf).per_mode[:, 0].max()
    r = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": 1e-12 * hi})
    T = float(r.x) if r.fun < f(base.T) else base.T
    return cycloidal_profile(angle, vmax, amax, T=T, name="cycloidal-tuned")


def _candidates(chain_d: Chain, modal: ModalModel, angle, vmax, amax, vtol):
    system = chain_d.fixed_end()
    pf = pole_form(system, modal)
    k1, zeta1, kd1, n1 = _first_mode_damping(modal)
    T1 = TWO_PI / k1
    base = trapezoid_profile(angle, vmax, amax)
    out = [(base, "time-optimal trapezoidal speed under vmax, amax (the paper's run-up and braking)")]
    out.append((_tuned_trapezoid(angle, vmax, amax, k1, n1, kd1),
                "acceleration time at the first damped residual minimum of the pulse (k_d1 ta ~ 2 pi m)"))
    out.append((s_curve_profile(base, T1), "jerk-limited: each acceleration step ramped over T1 = 2 pi/k1"))
    out.append((cycloidal_profile(angle, vmax, amax), "cycloidal, shortest under vmax, amax"))
    out.append((_tuned_cycloid(angle, vmax, amax, system, modal, pf),
                "cycloidal, duration at a residual minimum near k_d1 T = 2 pi m"))
    s_zv, s_zvd, s_ei = zv(k1, zeta1), zvd(k1, zeta1), ei(k1, zeta1, vtol)
    out.append((base.shaped(s_zv, "zv"), "trapezoid shaped by ZV on mode 1"))
    out.append((base.shaped(s_zvd, "zvd"), "trapezoid shaped by ZVD on mode 1"))
    # ZVD timed on the undamped period T1 = 2 pi/k1 (impulses at 0, T1/2, T1): the damped period is
    # longer by a factor 1/sqrt(1 - zeta1^2) only, so the mistuning costs ~zeta1^2/2 of the reduction
    s_zvd1 = zvd(k1 / math.sqrt(1.0 - zeta1**2), zeta1)
    out.append((base.shaped(s_zvd1, "zvd-T1"), "trapezoid shaped by ZVD on mode 1, timed on T1 = 2 pi/k1"))
    out.append((base.shaped(s_ei, "ei"), f"trapezoid shaped by EI (V = {vtol:g}) on mode 1"))
    if modal.n_modes >= 2:
        k2 = float(modal.k[1])
        z2 = float(modal.zeta[1]) if modal.decoupled else float(-_group_poles(modal)[1].real / k2)
        if z2 < 1:
            out.append((base.shaped(s_zv * zv(k2, z2), "zv-zv"), "trapezoid shaped by ZV on modes 1 and 2"))
            out.append((base.shaped(s_zvd * zv(k2, z2), "zvd-zv"), "trapezoid shaped by ZVD (mode 1) * ZV (mode 2)"))
    return out


def _evaluate(system, modal, pf, profs, T1) -> list:
    """A :class:`Candidate` per ``(profile, note)``: residual and peak error on the nominal chain."""
    cands = []
    for prof, note in profs:
        r = residual(system, prof, modal, pf)
        # peak error: a coarse grid plus one first-mode period sampled densely after every knot
        dense = (prof.breakpoints()[:, None] + np.linspace(0.0, T1, 129)[None, :]).ravel()
        tt = np.union1d(np.linspace(0.0, prof.end_time, 2001), dense[dense <= prof.end_time])
        pk = np.abs(theta_response(system, prof, tt, pf)).max(axis=0)
        cands.append(Candidate(prof.name, prof.kind, prof, prof.end_time, r, pk, prof.peaks(), note=note))
    return cands


def _frequency_residuals(chain_d: Chain, cands, body, freq_error, n_freq):
    """Frequency ratios ``f`` and the residual of each candidate on the plant scaled by ``f``
    (profiles designed for the nominal chain): ``(fr, res_f[candidate, f])``."""
    fr = np.unique(np.concatenate([np.linspace(1 - 2 * freq_error, 1 + 2 * freq_error, n_freq),
                                   [1 - freq_error, 1.0, 1 + freq_error]])) if freq_error > 0 else np.array([1.0])
    fr = fr[fr > 0]
    res_f = np.empty((len(cands), fr.size))
    for j, f in enumerate(fr):
        sys_f = with_frequency_scale(chain_d, f).fixed_end()
        md_f = modal_analysis(sys_f)
        pf_f = pole_form(sys_f, md_f)
        for i, c in enumerate(cands):
            res_f[i, j] = residual(sys_f, c.profile, md_f, pf_f).amplitude[body]
    return fr, res_f


def _score(cands, fr, res_f, body, freq_error, T1, T1d, vmax, amax, reduction_min, robust_max) -> None:
    """Fill robustness, reduction, extension and the ``meets`` flags of every candidate (in place)."""
    base = cands[0]
    band = (fr >= 1 - freq_error - 1e-12) & (fr <= 1 + freq_error + 1e-12)
    r0 = base.residual.amplitude[body]
    for i, c in enumerate(cands):
        with np.errstate(divide="ignore", invalid="ignore"):
            c.robust_ratio = np.where(res_f[0] > 0, res_f[i] / res_f[0], np.inf)
            c.robust_ratio_nominal = res_f[i] / r0 if r0 > 0 else np.full(fr.size, np.inf)
        c.robust_max = float(np.max(c.robust_ratio[band]))
        c.robust_max_nominal = float(np.max(c.robust_ratio_nominal[band]))
        c.reduction = float(r0 / c.residual.amplitude[body]) if c.residual.amplitude[body] > 0 else math.inf
        c.extension = c.move_time - base.move_time
        c.meets = {
            "residual_reduction": bool(c.reduction >= reduction_min),
            "move_extension": bool(c.extension <= T1 * (1 + 1e-9)),
            "move_extension_damped_period": bool(c.extension <= T1d * (1 + 1e-9)),
            # both readings of "the trapezoid's residual": on the same perturbed chain and the nominal one
            "robustness": bool(max(c.robust_max, c.robust_max_nominal) <= robust_max),
            "speed_limit": bool(c.peaks["peak_speed_rad_s"] <= vmax * (1 + 1e-9)),
            "acceleration_limit": bool(c.peaks["peak_acceleration_rad_s2"] <= amax * (1 + 1e-9)),
        }
        c.meets["all"] = bool(c.meets["residual_reduction"] and c.meets["move_extension"]
                              and c.meets["robustness"])


def _rank(cands, body) -> list:
    """Sorted by tier (all targets; reduction and robustness; reduction; none), then move time or residual."""
    def key(c):
        tier = 0 if c.meets["all"] else (1 if c.meets["residual_reduction"] and c.meets["robustness"]
                                         else (2 if c.meets["residual_reduction"] else 3))
        return (tier, c.move_time if tier < 3 else c.residual.amplitude[body], c.residual.amplitude[body])

    ranked = sorted(cands, key=key)
    for i, c in enumerate(ranked, start=1):
        c.rank = i
    return ranked


def _tp_scan(chain_d: Chain, system, modal, pf, body, amax, T1, k1, nn1) -> dict:
    """Residual of the pulse pair (the paper's run-up and braking) vs ``tp``, mode 1, in ``theta_body``."""
    md0 = modal_analysis(chain_d.with_b(np.zeros_like(chain_d.c)).fixed_end())
    k10, rho10 = float(md0.k[0]), abs(float(md0.rho[body, 0]))
    tp = np.linspace(T1 / 50, 8 * T1, 801)
    mins = pulse_pair_minima(k1, nn1, 7)
    if modal.decoupled:
        rho1 = abs(float(modal.rho[body, 0]))
        damped = pulse_pair_residual(k1, nn1, tp, amax, rho1)
        at_min = pulse_pair_residual(k1, nn1, mins, amax, rho1)
    else:  # complex modes: the pulse-pair residual evaluated exactly, point by point
        pp = lambda x: residual(system, triangle_profile(amax, x), modal, pf).per_mode[body, 0]
        damped = np.array([pp(x) for x in tp])
        at_min = np.array([pp(x) for x in mins])
    return {
        "tp_s": tp,
        "residual_rad": damped,
        "residual_undamped_rad": pulse_pair_residual(k10, 0.0, tp, amax, rho10),
        "zeros_undamped_s": TWO_PI * np.arange(1, 8) / k10,
        "minima_damped_s": mins,
        "minima_damped_residual_rad": at_min,
        "eps0_rad_s2": amax,
    }


def design(chain: Chain, angle: float = 90.0, vmax: float = 30.0, amax: float = 10.0, n1: float | None = 1.0,
           body: int = 1, freq_error: float = 0.1, vtol: float = 0.05, reduction_min: float = 100.0,
           robust_max: float = 0.05, n_freq: int = 81) -> DesignResult:
    """Rank candidate profiles for a move of ``angle`` [rad] under ``vmax`` [rad/s], ``amax`` [rad/s^2].

    ``n1``: first-mode decay rate [1/s] of stiffness-proportional damping (paper: 1/s); None keeps
    the chain's damping.  ``body``: 0-based index of the reported ``theta`` (default 1: ``theta_2``).
    Targets: residual reduction vs the time-optimal trapezoid >= ``reduction_min``; move longer
    by at most ``T1 = 2 pi / k1`` (``meets["move_extension"]``) or the damped free-vibration period
    ``2 pi / k_d1`` (``meets["move_extension_damped_period"]``); residual at most ``robust_max`` times
    the trapezoid's for every first-frequency error within ``+-freq_error`` (the profiles designed for
    the nominal chain, the plant's stiffness and damping scaled by ``f^2``), against both the
    trapezoid on the same perturbed chain and the nominal trapezoid.

    Ranking: first the candidates meeting all three targets, then those meeting reduction and
    robustness, then reduction only — each by move time —, then the rest by residual.
    """
    angle, vmax, amax = _check_move(angle, vmax, amax)
    freq_error = check_nonnegative("freq_error", freq_error)
    if not freq_error < 0.5:
        raise ParameterError("freq_error", freq_error, "must be < 0.5")
    check_positive("vtol", vtol)
    chain_d = damped_chain(chain, n1)
    system = chain_d.fixed_end()
    if not (0 <= body < system.n_dof):
        raise ParameterError("body", body + 1, f"must be 1..{system.n_dof}")
    modal = modal_analysis(system)
    k1, zeta1, kd1, nn1 = _first_mode_damping(modal)
    if zeta1 >= 1:
        raise ParameterError("n1", n1, "the first mode is overdamped: nothing to shape")
    T1, T1d = TWO_PI / k1, TWO_PI / kd1
    pf = pole_form(system, modal)
    cands = _evaluate(system, modal, pf, _candidates(chain_d, modal, angle, vmax, amax, vtol), T1)
    base = cands[0]
    fr, res_f = _frequency_residuals(chain_d, cands, body, freq_error, n_freq)
    _score(cands, fr, res_f, body, freq_error, T1, T1d, vmax, amax, reduction_min, robust_max)
    ranked = _rank(cands, body)
    scan = _tp_scan(chain_d, system, modal, pf, body, amax, T1, k1, nn1)
    targets = {"residual_reduction_min": reduction_min, "extension_max_s": T1, "extension_max_damped_s": T1d,
               "robust_ratio_max": robust_max, "frequency_error": freq_error}
    return DesignResult(chain_d, modal, angle, vmax, amax, n1, body, ranked, base, ranked[0], fr, freq_error,
                        targets, scan, T1, T1d)


def design_dict(res: DesignResult) -> dict:
    """The ``design --json`` document (SI units)."""
    md = res.modal
    b = res.body
    cands = []
    for c in res.candidates:
        cands.append({
            "rank": c.rank, "name": c.name, "kind": c.kind, "note": c.note,
            "move_time_s": c.move_time, "extension_s": c.extension, "extension_over_T1": c.extension / res.T1,
            "residual_rad": c.residual.amplitude[b], "residual_all_rad": c.residual.amplitude,
            "residual_rss_rad": c.residual.rss, "residual_per_mode_rad": c.residual.per_mode,
            "reduction": c.reduction, "peak_error_rad": c.peak_error[b], "peak_error_all_rad": c.peak_error,
            "peak_speed_rad_s": c.peaks["peak_speed_rad_s"],
            "peak_acceleration_rad_s2": c.peaks["peak_acceleration_rad_s2"],
            "robust_max_ratio": c.robust_max, "robust_max_ratio_vs_nominal": c.robust_max_nominal,
            "robustness": max(c.robust_max, c.robust_max_nominal),  # the one measure the CLI prints (docs)
            "robust_ratio": c.robust_ratio, "meets": c.meets,
            "parameters": {k: v for k, v in c.profile.params.items()},
        })
    return {
        "chain": {"natural_frequencies_rad_s": md.k, "damping_ratio": md.zeta if md.decoupled else None,
                  "decay_rate_1_s": md.decay if md.decoupled else None, "decoupled": md.decoupled,
                  "T1_s": res.T1, "T1_damped_s": res.T1_damped, "rho_s2": md.rho if md.decoupled else None},
        "move": {"angle_rad": res.angle, "vmax_rad_s": res.vmax, "amax_rad_s2": res.amax, "n1_1_s": res.n1,
                 "body": b + 1},
        "targets": res.targets,
        "baseline": res.baseline.name,
        "recommendation": res.recommendation.name,
        "candidates": cands,
        "frequency_ratio": res.freq_ratio,
        "residual_vs_tp": res.tp_scan,
    }
