"""Cross-validation campaign: closed form (core) vs FMU (fmpy) vs Exudyn.

Run by ``torsionchain validate`` (through :func:`torsionchain.validation.run_campaign`) on two
physical gear trains (:data:`TRAINS`): the ``paper-physical`` preset (rb1 = 0.04 m, rb2 = 0.12 m,
i12 = 3), whose reduction to the motor axis equals the paper's chain, and a second train with
another ratio (rb1 = 0.05 m, rb2 = 0.2 m, i12 = 4) and another reduced chain.  Every check's name
ends with its train's ratio, ``(i12 = 3)`` or ``(i12 = 4)``.  The core works on the reduced chain
(eqs 1-14), the FMUs on the same core stepper behind the FMI interface, and Exudyn on the PHYSICAL,
unreduced coordinates q0..q3 with its own assembly, so agreement checks the reduction (eqs 1-8) too.

Each comparison is a :class:`Check` with its measured maximum error and a tolerance taken from
the backends' own accuracy (:mod:`.tolerances`), its source stated in ``note``: Exudyn's runs are
made at ``2h`` and ``h`` and held to :func:`~.tolerances.convergence_tolerance` of the two (plus
Exudyn's Newton floor); exact-vs-exact comparisons (closed form vs an exact discretization) to
:func:`~.tolerances.roundoff_tolerance` of the chain's ``(k_N/k_1)^2``; the energy balance to the
quadrature's own convergence (the sampled power integrated at ``h`` and ``2h``).  The physics
battery (gear kinematics, energy balance, rest, reaction sign) runs on every backend.

This module is long because the campaign's parts share one context and one FMU
plumbing; each part is a short function.
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..chain import Chain
from ..modal import modal_analysis
from ..params import GearTrain, Load
from ..presets import PAPER_PHYSICAL
from ..profiles import trapezoid
from ..response import harmonic_error, static_error, transient_error
from ..stepper import simulate
from .tolerances import EXUDYN_FLOOR, convergence_tolerance, roundoff_tolerance

__all__ = ["Check", "CampaignResult", "run", "physical_params", "physical_chain", "TRAINS", "SECOND_PHYSICAL",
           "reduced_theta", "scalar_motion", "energy_terms", "physics_battery", "run_fixed",
           "convergence_tolerance"]

PSI, NU = 0.4, 350.0           # positional damping and harmonic drag (section 3)
M30, M31 = 10.0, 50.0          # motor-axis drag torques [N m]
EPS0, TP, N1 = 10.0, 3.0, 1.0  # run-up and braking (section 4)

_RB1, _RB2 = 0.05, 0.20
_I2 = _RB2 / _RB1
#: the second train: i12 = 4, reduced chain J* = (0.6, 4e-3, 2e-2, 2.0) kg m^2,
#: c* = (6e5, 2e6, 9e5) N m/rad (k1 = 389.6 rad/s, the paper's is 364.6)
SECOND_PHYSICAL = dict(J0=0.6, J1=4e-3, J2=2.0e-2 * _I2**2, J3=2.0 * _I2**2,
                       c01=6e5, c12=2.0e6 / _RB1**2, c23=9e5 * _I2**2,
                       b01=0.0, b12=0.0, b23=0.0, rb1=_RB1, rb2=_RB2)
#: the campaign's trains: name suffix -> physical four-mass parameters
TRAINS = {"i12 = 3": PAPER_PHYSICAL, "i12 = 4": SECOND_PHYSICAL}


@dataclass
class Check:
    name: str
    backend: str
    max_abs_error: float
    max_rel_error: float
    tolerance: float
    passed: bool
    note: str = ""

    def as_dict(self):
        d = asdict(self)
        for k in ("max_abs_error", "max_rel_error", "tolerance"):
            d[k] = float(d[k]) if np.isfinite(d[k]) else None
        return d


@dataclass
class CampaignResult:
    checks: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    exudyn_sweep: list = field(default_factory=list)
    series: dict = field(default_factory=dict)
    quick: bool = False
    #: the FMUs the campaign ran ({name: path}; None when the build failed)
    fmus: dict | None = None

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)


class _Progress:
    def __init__(self, total: int, stream=sys.stderr):
        self.total, self.i, self.stream = total, 0, stream
        self.t0 = time.perf_counter()

    def __call__(self, what: str):
        self.i += 1
        el = time.perf_counter() - self.t0
        bar = "#" * int(20 * self.i / self.total)
        print(f"[{bar:<20s}] {self.i}/{self.total} {what} ({el:.0f} s)", file=self.stream, flush=True)


def _rel(err, ref):
    ref = float(np.max(np.abs(ref)))
    return float(np.max(np.abs(err))) / ref if ref > 0 else float(np.max(np.abs(err)))


def _check(res, name, backend, err, ref, tol, note, rel=True):
    a = float(np.max(np.abs(err)))
    r = _rel(err, ref)
    res.checks.append(Check(name, backend, a, r, tol, bool((r if rel else a) <= tol), note))


def _conv_note(h: float, tol: float, e_h: float, e_h2: float, floor: float = EXUDYN_FLOOR) -> str:
    """The tolerance source of a check held to Exudyn's (or a held input's) step convergence."""
    order = math.log2(e_h / e_h2) if e_h > 0 and e_h2 > 0 else float("nan")
    return (f"tolerance {tol:.2e} = convergence_tolerance: 2 max|x_2h - x_h| / peak + {floor:g} (h = {h:g} s "
            f"checked, 2h = {2 * h:g} s run too); errors {e_h:.2e} (2h), {e_h2:.2e} (h), observed order {order:.2f}")


def physical_params(lam: float = 0.0, base: dict = PAPER_PHYSICAL) -> dict:
    """The physical train ``base`` (default the paper-physical preset) with stiffness-proportional
    damping ``b = lam c`` on every link.

    Proportional damping is invariant under the reduction (``b* = b d^2``, ``c* = c d^2``).
    """
    p = dict(base)
    p["b01"], p["b12"], p["b23"] = lam * p["c01"], lam * p["c12"], lam * p["c23"]
    return p


def physical_chain(p) -> Chain:
    """The reduced chain (eqs 1-8) of the physical four-mass parameters ``p``."""
    return Chain.from_train(GearTrain.four_mass(**p))


def reduced_theta(chain: Chain, q) -> np.ndarray:
    """theta_s = i_0s q_s - q_0 (eqs 1, 12) from physical angles (n, 4)."""
    phi = q * chain.ratio
    return phi[:, 1:] - phi[:, :1]


# ----------------------------------------------------------------------------- physics battery
def energy_terms(p: dict, t, q, qd, M0, Mc):
    """Input work, kinetic, potential and dissipated energy from PHYSICAL samples (trapezoid rule)."""
    J = np.array([p["J0"], p["J1"], p["J2"], p["J3"]])
    T = 0.5 * np.sum(J * qd**2, axis=1)
    d01, d12, d23 = q[:, 1] - q[:, 0], p["rb2"] * q[:, 2] - p["rb1"] * q[:, 1], q[:, 3] - q[:, 2]
    V = 0.5 * (p["c01"] * d01**2 + p["c12"] * d12**2 + p["c23"] * d23**2)
    v01, v12, v23 = qd[:, 1] - qd[:, 0], p["rb2"] * qd[:, 2] - p["rb1"] * qd[:, 1], qd[:, 3] - qd[:, 2]
    Pd = p["b01"] * v01**2 + p["b12"] * v12**2 + p["b23"] * v23**2
    Pin = M0 * qd[:, 0] + Mc * qd[:, 3]
    cum = lambda y: np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))])
    return cum(Pin), T - T[0], V - V[0], cum(Pd)


def _chain_numbers(p: dict):
    """``cond = (k_N/k_1)^2`` of the fixed-end chain and the slowest decay rate [1/s] of the free
    system's elastic modes under the proportional damping ``lam = b01/c01`` of ``p``."""
    ch = physical_chain(dict(p, b01=0.0, b12=0.0, b23=0.0))
    k = modal_analysis(ch.fixed_end()).k
    kf = modal_analysis(ch.free()).k[1:]
    lam = p["b01"] / p["c01"]
    z = 0.5 * lam * kf
    rate = np.where(z < 1.0, z * kf, kf * (z - np.sqrt(np.maximum(z**2 - 1.0, 0.0))))
    return float((k[-1] / k[0]) ** 2), float(rate.min())


def _battery_errors(p: dict, run):
    """(t_late, w1/w2 - i12 on the last 20 %, energy residual W - (T + V + D), W) of a free run."""
    t, q, qd, M0, Mc = run
    late = t >= t[-1] * 0.8
    ratio = qd[late, 1] / qd[late, 2] - p["rb2"] / p["rb1"]
    W, T, V, D = energy_terms(p, t, q, qd, M0, Mc)
    return t[late], ratio, W - (T + V + D), W


def _every_other(run):
    t, q, qd, M0, Mc = run
    return t[::2], q[::2], qd[::2], M0, Mc


def physics_battery(res: CampaignResult, backend: str, p: dict, free_run, fixed_run, rest_max: float, h: float,
                    tag: str = "", coarse_run=None):
    """Gear kinematics, energy balance, rest and reaction sign on one backend's runs.

    ``free_run``: (t, q, qd, M0, Mc) of a damped torque-driven run with constant M0, Mc (step ``h``,
    an even number of steps); ``coarse_run``: the same run at ``2h`` (a time-stepping backend: its
    tolerances then come from the convergence between the two).
    ``fixed_run``: (t, q, T01, M0_drive) of a fixed-end run-up (accelerating rotor).
    ``tag``: appended to the check names, e.g. ``"i12 = 3"``.
    """
    sfx = f" ({tag})" if tag else ""
    i12 = p["rb2"] / p["rb1"]
    cond, rate = _chain_numbers(p)
    t_late, ratio, bal, W = _battery_errors(p, free_run)
    remainder = math.exp(-rate * t_late[0])
    if coarse_run is None:
        tol = roundoff_tolerance(cond) + remainder
        src = (f"exact samples: round-off 1e3 eps (k_N/k_1)^2 = {roundoff_tolerance(cond):.2e} plus the "
               f"transients' remainder exp(-n_min t) = {remainder:.1e} at t = {t_late[0]:g} s")
    else:
        _, ratio_c, _, _ = _battery_errors(p, coarse_run)
        conv = convergence_tolerance(ratio_c, ratio[::2][: ratio_c.size], ref=i12, floor=EXUDYN_FLOOR)
        tol = conv + remainder
        src = (f"convergence_tolerance of the ratio at 2h and h (h = {h:g} s) + Newton floor {EXUDYN_FLOOR:g} = "
               f"{conv:.2e}, plus the transients' remainder exp(-n_min t) = {remainder:.1e} at t = {t_late[0]:g} s")
    _check(res, "gear kinematic ratio w1/w2 = i12 in steady state" + sfx, backend, ratio, i12, tol,
           "damped run with constant torques: after the transients decay (slowest elastic decay rate "
           f"n_min = {rate:.3g} 1/s) the deformations are constant, so w1/w2 -> rb2/rb1; tolerance {tol:.2e}: {src}")
    floor = bal.size * np.finfo(float).eps
    if coarse_run is None:
        _, _, bal_2h, _ = _battery_errors(p, _every_other(free_run))
        src = f"the trapezoid-rule quadrature of the sampled power at h = {h:g} s against 2h (every other sample)"
    else:
        _, _, bal_2h, _ = _battery_errors(p, coarse_run)
        src = f"the backend run and its quadrature at h = {h:g} s against the run at 2h"
    tol = convergence_tolerance(bal_2h, bal[::2][: bal_2h.size], ref=W, floor=floor)
    _check(res, "energy balance: work = kinetic + potential + dissipated" + sfx, backend, bal, W, tol,
           f"tolerance {tol:.2e} of the input work = convergence_tolerance: 2 max|residual_2h - residual_h| "
           f"(both O(h^2)) from {src}, + n eps = {floor:.1e} for the summation")
    _check(res, "rest under zero input" + sfx, backend, np.array([rest_max]), np.array([1.0]), 0.0,
           "from rest with zero torques every angle must stay exactly 0 (absolute, rad): a linear map "
           "of the zero state and zero input is 0 in floating point (tolerance 0)", rel=False)
    tf, qf, T01, M0d = fixed_run
    acc = (tf > 0.05) & (tf < TP)
    frac_ok = float(np.mean(T01[acc] < 0))
    m0_ok = float(np.mean(M0d[acc] > 0)) if M0d is not None else 1.0
    err = np.array([1.0 - min(frac_ok, m0_ok)])
    res.checks.append(Check("sign of the reaction torque while accelerating" + sfx, backend, float(err[0]),
                            float(err[0]), 0.0, bool(err[0] == 0.0),
                            "run-up: the shaft torque T01 = c01 (q1 - q0) < 0 (gear lags the rotor) and "
                            "the drive torque M0 > 0 at every sample (fraction of violating samples, tolerance 0)"))


# ----------------------------------------------------------------------------- campaign
class _Context:
    """What every part of the campaign shares for one train: the result, the FMUs, the Exudyn
    class, the undamped chain (``k1``, ``i12``, ``cond = (k_N/k_1)^2``), the run-up profile, and
    ``tag`` (the train's name suffix)."""

    def __init__(self, res: CampaignResult, fmus, exudyn_cls, quick: bool, base: dict = PAPER_PHYSICAL,
                 tag: str = "i12 = 3", primary: bool = True):
        self.res, self.fmus, self.Ex, self.quick = res, fmus, exudyn_cls, quick
        self.base, self.tag, self.primary = base, tag, primary    # primary: its run-up is the report's plot
        self.p0 = physical_params(0.0, base)
        self.ch0 = physical_chain(self.p0)
        k = modal_analysis(self.ch0.fixed_end()).k
        self.k1, self.cond = k[0], float((k[-1] / k[0]) ** 2)
        self.i12 = self.ch0.ratio[-1]
        self.prof = trapezoid(EPS0, TP)

    def params(self, lam: float) -> dict:
        return physical_params(lam, self.base)

    def name(self, text: str) -> str:
        return f"{text} ({self.tag})"

    def roundoff(self) -> tuple:
        """The exact-vs-exact tolerance and its note."""
        tol = roundoff_tolerance(self.cond)
        return tol, f"tolerance {tol:.2e} = round-off 1e3 eps (k_N/k_1)^2, (k_N/k_1)^2 = {self.cond:.3g}"


def run(quick: bool = False, fmu_dir=None, progress: bool = True) -> CampaignResult:
    """Run all comparisons on both trains (:data:`TRAINS`).  ``quick`` shortens the runs (as in the
    test suite).

    Exudyn is the optional ``validation`` extra; without it this raises :class:`ImportError`
    naming the extra.  A failed FMU build is a failed check (the FMU checks are then left out).
    """
    from .exudyn_model import ExudynGearTrain  # noqa: PLC0415 - Exudyn: the optional validation extra

    res = CampaignResult(quick=quick)
    parts = ((_natural_frequencies, "natural frequencies"), (_static_deflection, "static deflection"),
             (_harmonic, "steady-state harmonic"), (_transient, "run-up and braking transient"),
             (_exudyn_sweep, "Exudyn solver/step sweep"), (_free_run, "torque-driven free run"),
             (_battery, "physics battery"))
    prog = _Progress(1 + len(parts) * len(TRAINS) + (0 if quick else 1)) if progress else (lambda s: None)
    try:
        fmus = _fmus(fmu_dir)
        res.checks.append(Check("FMUs build", "fmu", 0.0, 0.0, 0.0, True, "torsionchain.fmu.build.build_all"))
    except Exception as exc:  # noqa: BLE001 - a failed build is a failed check, never a skip
        fmus = None
        res.checks.append(Check("FMUs build", "fmu", math.inf, math.inf, 0.0, False, f"build failed: {exc}"))
    res.fmus = fmus
    prog("FMUs built")
    for first, (tag, base) in zip((True, False), TRAINS.items()):
        ctx = _Context(res, fmus, ExudynGearTrain, quick, base, tag, primary=first)
        for part, label in parts:
            if part is _exudyn_sweep and not first:
                prog(f"{label} (paper's train only)")
                continue                       # the solver/step table: on the paper's train only
            part(ctx)
            prog(f"{label} ({tag})")
    if not quick:
        prog("done")
    return res


def _exudyn_pair(simulate_at, h: float):
    """Exudyn's run at ``2h`` and at ``h`` (``simulate_at(step)`` returns its result)."""
    return simulate_at(2 * h), simulate_at(h)


def _natural_frequencies(c: _Context) -> None:
    """Exudyn's eigenvalues on physical coordinates vs the reduced chain's."""
    res, ExudynGearTrain, p0, ch0 = c.res, c.Ex, c.p0, c.ch0
    ex0 = ExudynGearTrain.from_dict(p0)
    tol, src = c.roundoff()
    for kind in ("fixed-end", "free"):
        kc = modal_analysis(ch0.fixed_end() if kind == "fixed-end" else ch0.free()).k
        ke = ex0.natural_frequencies(kind)
        sl = slice(1, None) if kind == "free" else slice(None)
        _check(res, c.name(f"natural frequencies, {kind} system"), "exudyn", ke[sl] - kc[sl], kc[sl], tol,
               "Exudyn ComputeODE2Eigenvalues on physical coordinates (connector Jacobian by numerical "
               f"differentiation, exact for linear springs up to round-off) vs eigh of the reduced chain; {src}")


def _static_deflection(c: _Context) -> None:
    """Static deflection under the drag M30: Exudyn's static solver and the damped FMU."""
    res, fmus, ExudynGearTrain, k1, i12, p0, ch0 = c.res, c.fmus, c.Ex, c.k1, c.i12, c.p0, c.ch0
    ex0 = ExudynGearTrain.from_dict(p0)
    Mc_static = -M30 * i12                          # physical drag torque on q3 [N m]
    th_cf = static_error(ch0.fixed_end(), [0.0, 0.0, -M30]).theta
    q_cf = np.r_[0.0, th_cf] / ch0.ratio
    q_ex = ex0.static_deflection(Mc_static)
    tol, src = c.roundoff()
    _check(res, c.name("static deflection under M30"), "exudyn", q_ex - q_cf, q_cf, tol,
           "Exudyn static solver (Newton on a linear problem: one step, exact Jacobian) on physical angles "
           f"vs C^-1 M; {src}")
    lam_s = 2 * 0.5 / k1   # heavy damping: zeta_1 = 0.5, settles in a few periods
    ps = c.params(lam_s)
    fr = run_fixed(fmus, ps, stop=2.0, h=2.0 / 4, eps=lambda t: 0 * t, Mc=Mc_static)
    if fr is not None:
        q_f = np.array([fr[f"q{s}"][-1] for s in range(4)])
        _check(res, c.name("static deflection under M30"), "fmu", q_f - q_cf, q_cf, tol,
               "fixed-end FMU with damping zeta_1 = 0.5 stepped in 4 exact steps of 0.5 s: the exact "
               f"discretization has settled (remainder exp(-k1) = 0 in double); {src}")


def _harmonic(c: _Context) -> None:
    """Steady-state harmonic error with positional damping (eq 24) on Exudyn and the FMU."""
    res, ExudynGearTrain, quick, i12 = c.res, c.Ex, c.quick, c.i12
    lam_h = PSI / (2 * np.pi * NU)
    ph = c.params(lam_h)
    chh = physical_chain(ph)
    he = harmonic_error(chh.fixed_end(), Load(M30=0.0, M31=M31, nu=NU))
    h_f, h_ex = 1e-4, 1e-5
    t_end = round((3 if quick else 20) * 2 * np.pi / NU / (2 * h_f)) * 2 * h_f   # every step divides it
    th0 = he.amplitude * np.sin(he.phase)          # steady state at t = 0
    thd0 = he.amplitude * NU * np.cos(he.phase)
    exh = ExudynGearTrain.from_dict(ph)
    Mc_h = lambda t: i12 * M31 * math.sin(NU * t)  # noqa: E731
    rm0 = lambda t: (0.0, 0.0, 0.0)  # noqa: E731
    q_init = np.r_[0.0, th0] / chh.ratio
    qd_init = np.r_[0.0, thd0] / chh.ratio
    r2, r1 = _exudyn_pair(lambda hh: exh.simulate_fixed_end(rm0, Mc_h, t_end, hh, solver="trapezoidal",
                                                            q_init=q_init, qdot_init=qd_init), h_ex)
    e2 = reduced_theta(chh, r2.states[:, :4]) - he(r2.time)
    th_ref = he(r1.time)
    e1 = reduced_theta(chh, r1.states[:, :4]) - th_ref
    tol = convergence_tolerance(e2, e1[::2][: len(e2)], ref=th_ref, floor=EXUDYN_FLOOR)
    name = c.name("steady-state harmonic error at nu = 350 rad/s (psi = 0.4)")
    _check(res, name, "exudyn", e1, th_ref, tol, "started on the closed-form steady state (eq 24), trapezoidal "
           "rule (phase error (nu h)^2/12 per radian plus the stiff modes' start-up); "
           + _conv_note(h_ex, tol, _rel(e2, th_ref), _rel(e1, th_ref)))
    # The FMU holds Mc constant over each step (ZOH): the held sine's fundamental is the sine
    # delayed by h/2 and scaled by sinc(nu h/2), its other harmonics lie at 2 pi/h +- nu, far above
    # every mode.  The closed form with that correction is the reference, and the FMU starts on it.
    errs = []
    for hh in (2 * h_f, h_f):
        gain, delay = np.sinc(NU * hh / 2 / np.pi), hh / 2
        th0z = he.amplitude * gain * np.sin(-NU * delay + he.phase)
        thd0z = he.amplitude * gain * NU * np.cos(-NU * delay + he.phase)
        fr = run_fixed(c.fmus, ph, stop=t_end, h=hh, eps=lambda t: 0 * t, Mc=lambda t: i12 * M31 * np.sin(NU * t),
                       theta0=th0z, dtheta0=thd0z)
        if fr is None:
            return
        th_f = np.column_stack([fr[f"theta{s}"] for s in (1, 2, 3)])
        ref_zoh = he.amplitude * gain * np.sin(NU * (fr.time[:, None] - delay) + he.phase)
        errs.append(th_f - ref_zoh)
    tol = convergence_tolerance(errs[0], errs[1][::2][: len(errs[0])], ref=ref_zoh, floor=c.roundoff()[0])
    _check(res, name, "fmu", errs[1], ref_zoh, tol, f"FMU with zero-order-hold input at h = {h_f:g} s, started on "
           "eq 24 corrected for the hold (delay h/2, gain sinc(nu h/2)); what remains is the response to the hold's "
           "harmonics at 2 pi/h +- nu (first order in h); " + _conv_note(h_f, tol, _rel(errs[0], ref_zoh),
                                                                        _rel(errs[1], ref_zoh), c.roundoff()[0]))


def _transient(c: _Context) -> None:
    """The paper's run-up and braking (Fig. 4): FMU and Exudyn vs Duhamel's integral (eq 26)."""
    res, fmus, ExudynGearTrain, quick, k1, prof = c.res, c.fmus, c.Ex, c.quick, c.k1, c.prof
    pt = c.params(2 * N1 / k1**2)
    cht = physical_chain(pt)
    t_stop = 0.2 if quick else 8.0
    h_f = 1e-3
    n_f = int(round(t_stop / h_f))
    tt = np.arange(n_f + 1) * h_f
    t0 = time.perf_counter()
    tr_cf = transient_error(cht.fixed_end(), prof, tt)
    res.timings[c.name("closed form (run-up, 1 ms grid)")] = time.perf_counter() - t0
    if c.primary:
        res.series["time"] = tt
        res.series["closed form"] = tr_cf.theta
    name = c.name("run-up and braking transient theta_s(t) (Fig. 4)")
    fr = run_fixed(fmus, pt, stop=t_stop, h=h_f, eps=prof.eps, Mc=0.0, prof=prof)
    if fr is not None:
        th_f = np.column_stack([fr[f"theta{s}"] for s in (1, 2, 3)])
        if c.primary:
            res.series["fmu"] = th_f
        res.timings[c.name("fmu (fmpy, run-up, 1 ms steps)")] = fr.info["wall_s"]
        tol, src = c.roundoff()
        _check(res, name, "fmu", th_f - tr_cf.theta, tr_cf.theta, tol, "exact discretization with the "
               "piecewise-constant acceleration held over 1 ms steps aligned with tp and tT vs Duhamel's integral "
               f"in closed form (eq 26); {src}")
    h_ex = 1e-5
    ex_t = ExudynGearTrain.from_dict(pt)
    r2, r1 = _exudyn_pair(lambda hh: ex_t.simulate_fixed_end(scalar_motion(prof), 0.0, t_stop, hh,
                                                             solver="trapezoidal"), h_ex)
    res.timings[c.name(f"exudyn (trapezoidal, run-up, h = {h_ex:g} s)")] = r1.info["wall_s"]
    th2 = reduced_theta(cht, r2.states[:, :4])[:: int(round(h_f / (2 * h_ex)))][: tt.size]
    th1 = reduced_theta(cht, r1.states[:, :4])[:: int(round(h_f / h_ex))][: tt.size]
    if c.primary:
        res.series["exudyn"] = th1
    e2, e1 = th2 - tr_cf.theta, th1 - tr_cf.theta
    tol = convergence_tolerance(e2, e1, ref=tr_cf.theta, floor=EXUDYN_FLOOR)
    _check(res, name, "exudyn", e1, tr_cf.theta, tol, "trapezoidal rule vs Duhamel's integral (eq 26) on the 1 ms "
           "grid; " + _conv_note(h_ex, tol, _rel(e2, tr_cf.theta), _rel(e1, tr_cf.theta)))


def _exudyn_sweep(c: _Context) -> None:
    """Exudyn's error against solver and step on the run-up (a table, no check)."""
    res, ExudynGearTrain, quick, k1, prof = c.res, c.Ex, c.quick, c.k1, c.prof
    h_f = 1e-3                      # the run-up's output grid (see _transient)
    pt = c.params(2 * N1 / k1**2)
    cht = physical_chain(pt)
    k_max = float(modal_analysis(cht.fixed_end()).k[-1])
    ex_t = ExudynGearTrain.from_dict(pt)
    t_sw = 0.1 if quick else 0.5
    nn = int(round(t_sw / h_f))
    ts = np.arange(nn + 1) * h_f
    ref = transient_error(cht.fixed_end(), prof, ts).theta
    grid = [("trapezoidal", 2e-5), ("generalized-alpha", 2e-5), ("RK44", 2e-5)] if quick else [
        (s, h) for s in ("trapezoidal", "generalized-alpha", "RK44") for h in (5e-5, 2e-5, 1e-5, 5e-6)]
    for solver, hh in grid:
        try:
            rr = ex_t.simulate_fixed_end(scalar_motion(prof), 0.0, t_sw, hh, solver=solver)
            th = reduced_theta(cht, rr.states[:, :4])[:: int(round(h_f / hh))][: ts.size]
            err = _rel(th - ref, ref)
            res.exudyn_sweep.append({"solver": solver, "step_size_s": hh, "max_rel_error": err,
                                     "wall_time_s": rr.info["wall_s"], "k3_h": k_max * hh})
        except Exception as exc:  # noqa: BLE001 - an unstable or failing setting is a result
            res.exudyn_sweep.append({"solver": solver, "step_size_s": hh, "max_rel_error": None,
                                     "wall_time_s": None, "k3_h": k_max * hh, "failed": str(exc)[:200]})


def _free_run(c: _Context) -> None:
    """Torque-driven free system (torque step, sinusoidal drag): FMU and Exudyn vs the exact stepper."""
    res, fmus, ExudynGearTrain, quick, k1, i12 = c.res, c.fmus, c.Ex, c.quick, c.k1, c.i12
    pf = c.params(2 * 0.05 / k1)     # zeta_1 = 5 %
    chf = physical_chain(pf)
    t_stop = 0.2 if quick else 1.0
    h_f = 1e-4
    n_f = int(round(t_stop / h_f))
    tg = np.arange(n_f + 1) * h_f
    M0v = np.where(tg >= 0.0, 300.0, 0.0)
    Mcv = -150.0 + 60.0 * np.sin(NU * tg)
    u = np.column_stack([M0v, Mcv / i12])
    t0 = time.perf_counter()
    sim = simulate(chf.free(), tg, u, hold="zoh")
    res.timings[c.name("core exact stepper (free run)")] = time.perf_counter() - t0
    q_cf = chf.to_physical(sim.x)
    d_cf = reduced_theta(chf, q_cf)
    name = c.name("torque-driven free run: torque step and sinusoidal drag")
    fr = _run_torque(fmus, pf, stop=t_stop, h=h_f, M0=M0v, Mc=Mcv, t=tg)
    if fr is not None:
        q_f = np.column_stack([fr[f"q{s}"] for s in range(4)])
        res.timings[c.name("fmu (fmpy, free run)")] = fr.info["wall_s"]
        tol, src = c.roundoff()
        _check(res, name, "fmu", reduced_theta(chf, q_f) - d_cf, d_cf, tol,
               f"both hold the inputs over the step; FMU through fmpy vs the core's exact stepper; {src}")
    h_ex = 1e-5
    exf = ExudynGearTrain.from_dict(pf)
    zoh = lambda f: (lambda t: f(math.floor(t / h_f + 1e-9) * h_f))  # noqa: E731
    r2, r1 = _exudyn_pair(lambda hh: exf.simulate_free(zoh(lambda t: 300.0), zoh(lambda t: -150.0 + 60.0 * math.sin(NU * t)),
                                                       t_stop, hh, solver="trapezoidal"), h_ex)
    res.timings[c.name(f"exudyn (trapezoidal, free run, h = {h_ex:g} s)")] = r1.info["wall_s"]
    e2 = reduced_theta(chf, r2.states[:, :4][:: int(round(h_f / (2 * h_ex)))][: tg.size]) - d_cf
    e1 = reduced_theta(chf, r1.states[:, :4][:: int(round(h_f / h_ex))][: tg.size]) - d_cf
    tol = convergence_tolerance(e2, e1, ref=d_cf, floor=EXUDYN_FLOOR)
    _check(res, name, "exudyn", e1, d_cf, tol, "deformations theta_s; Exudyn sees the same held inputs; "
           "trapezoidal rule, the mesh modes excited by the step and damped at zeta_1 = 5 %; "
           + _conv_note(h_ex, tol, _rel(e2, d_cf), _rel(e1, d_cf)))


def _battery(c: _Context) -> None:
    """The physics battery (:func:`physics_battery`) on the closed form, the FMU and Exudyn."""
    res, fmus, ExudynGearTrain, quick, k1, i12, prof = c.res, c.fmus, c.Ex, c.quick, c.k1, c.i12, c.prof
    t_stop_b = 0.3 if quick else 1.5
    h_b = 1e-4
    nb = int(round(t_stop_b / h_b))
    tb = np.arange(nb + 1) * h_b
    M0c, Mcc = 300.0, -150.0
    pb = c.params(2 * 0.3 / k1)
    chb = physical_chain(pb)
    cfb = simulate(chb.free(), tb, np.column_stack([np.full(tb.size, M0c), np.full(tb.size, Mcc / i12)]), hold="zoh")
    q_b, qd_b = chb.to_physical(cfb.x), chb.to_physical(cfb.xdot)
    rest = simulate(chb.free(), tb[:100], np.zeros((100, 2)), hold="zoh")
    t_fix = 0.3
    t_run = np.arange(int(round(t_fix / 1e-3)) + 1) * 1e-3
    trb = transient_error(chb.fixed_end(), prof, t_run)
    T01 = chb.link_forces(np.column_stack([np.zeros_like(t_run), trb.theta]))[:, 0]
    M0d = chb.fixed_end().drive_torque(trb.theta[:, 0], trb.theta_dot[:, 0], prof.eps(t_run))
    physics_battery(res, "closed form", pb, (tb, q_b, qd_b, M0c, Mcc), (t_run, None, T01, M0d),
                    float(np.abs(rest.x).max()), h_b, tag=c.tag)
    frb = _run_torque(fmus, pb, stop=t_stop_b, h=h_b, M0=np.full(tb.size, M0c), Mc=np.full(tb.size, Mcc), t=tb,
                      extra=["w0", "w1", "w2", "w3"])
    fr0 = _run_torque(fmus, pb, stop=0.01, h=h_b, M0=np.zeros(101), Mc=np.zeros(101), t=np.arange(101) * h_b)
    frr = run_fixed(fmus, pb, stop=t_fix, h=1e-3, eps=prof.eps, Mc=0.0, prof=prof, extra=["T01", "M0"])
    if frb is not None and fr0 is not None and frr is not None:
        qf = np.column_stack([frb[f"q{s}"] for s in range(4)])
        qdf = np.column_stack([frb[f"w{s}"] for s in range(4)])
        rest_f = max(float(np.abs(fr0[f"q{s}"]).max()) for s in range(4))
        physics_battery(res, "fmu", pb, (frb.time, qf, qdf, M0c, Mcc),
                        (frr.time, None, frr["T01"], frr["M0"]), rest_f, h_b, tag=c.tag)
    exb = ExudynGearTrain.from_dict(pb)
    h_e = 1e-5
    reb2, reb = _exudyn_pair(lambda hh: exb.simulate_free(M0c, Mcc, t_stop_b, hh, solver="trapezoidal"), h_e)
    re0 = exb.simulate_free(0.0, 0.0, 0.01, h_e, solver="trapezoidal")
    rer = exb.simulate_fixed_end(scalar_motion(prof), 0.0, t_fix, h_e, solver="trapezoidal")
    T01e = pb["c01"] * (rer.states[:, :4][:, 1] - rer.states[:, :4][:, 0])
    run_of = lambda r: (r.time, r.states[:, :4], r.states[:, 4:], M0c, Mcc)  # noqa: E731
    physics_battery(res, "exudyn", pb, run_of(reb), (rer.time, None, T01e, None),
                    float(np.abs(re0.states[:, :4]).max()), h_e, tag=c.tag, coarse_run=run_of(reb2))


def scalar_motion(prof):
    """A fast scalar ``t -> (phi0, w0, eps0)`` of a piecewise-constant acceleration (for Exudyn's
    per-step user functions)."""
    times = [float(x) for x in prof.times]
    jumps = [float(x) for x in prof.jumps]

    def f(t):
        phi = w = e = 0.0
        for ti, dj in zip(times, jumps):
            if t >= ti:
                tau = t - ti
                phi += 0.5 * dj * tau * tau
                w += dj * tau
                e += dj
        return phi, w, e

    return f


# ----------------------------------------------------------------------------- FMU plumbing
def _fmus(fmu_dir):
    """Build the FMUs (or use ``fmu_dir``); returns {name: path} or None if not buildable."""
    from ..fmu.build import build_all  # noqa: PLC0415

    if fmu_dir is None:
        import tempfile

        fmu_dir = Path(tempfile.mkdtemp(prefix="tc_validate_"))
    paths = {Path(p).stem: Path(p) for p in build_all(fmu_dir)}
    return paths


def _start_values(p, extra=None):
    sv = {k: float(v) for k, v in p.items()}
    sv.update(extra or {})
    return sv


def run_fixed(fmus, p, stop, h, eps, Mc, prof=None, theta0=None, dtheta0=None, extra=()):
    """Run the fixed-end FMU ``fmus["GearTrainFixedEnd"]`` (a fresh process) on the physical
    parameters ``p`` for ``stop`` s in steps ``h``: the motion ``prof`` (else the acceleration
    ``eps(t)`` from rest) and the drag ``Mc`` (a number or ``Mc(t)``) sampled at the step times and
    held over each step, optional start deformations ``theta0``, ``dtheta0`` (bodies 1..3).
    Returns the :class:`~torsionchain.timeresp.TimeResponse` (outputs theta1..3, q0..3 and
    ``extra``), or ``None`` when ``fmus`` is ``None`` (the build failed)."""
    from .fmu_runner import run_fmu  # noqa: PLC0415

    if fmus is None:
        return None
    n = int(round(stop / h))
    t = np.arange(n + 1) * h
    if prof is not None:
        phi, w, e = prof.phi(t), prof.w(t), prof.eps(t)
    else:
        phi, w, e = 0 * t, 0 * t, eps(t)
    mc = Mc(t) if callable(Mc) else np.full(t.size, float(Mc))
    sv = {}
    if theta0 is not None:
        sv.update({f"theta{s}_start": float(theta0[s - 1]) for s in (1, 2, 3)})
        sv.update({f"dtheta{s}_start": float(dtheta0[s - 1]) for s in (1, 2, 3)})
    outs = [f"theta{s}" for s in (1, 2, 3)] + [f"q{s}" for s in range(4)] + list(extra)
    return run_fmu(fmus["GearTrainFixedEnd"], stop, h, outs, _start_values(p, sv),
                   {"time": t, "phi0": phi, "w0": w, "eps0": e, "Mc": mc})


def _run_torque(fmus, p, stop, h, M0, Mc, t, extra=()):
    from .fmu_runner import run_fmu  # noqa: PLC0415

    if fmus is None:
        return None
    outs = [f"q{s}" for s in range(4)] + list(extra)
    return run_fmu(fmus["GearTrainTorque"], stop, h, outs, _start_values(p), {"time": t, "M0": M0, "Mc": Mc})

