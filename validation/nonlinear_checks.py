"""Named validation checks of the nonlinear links: core (exact piecewise) vs Exudyn.

Three load cases on the ``paper-physical`` train with stiffness-proportional damping
(``lambda = 1e-4 s``), each run by :func:`torsionchain.nonlinear.simulate` and by the Exudyn
model of :mod:`torsionchain.validation.exudyn_nonlinear` (physical axes, user-function links,
RK44) at a step ``h`` and ``h/2``:

* run-up and braking with backlash in the mesh (the reversal impact),
* a reversing harmonic rotor motion through the mesh gap,
* a stop with stiction on the actuating element.

Tolerances come from Exudyn's step-size convergence, never from the code under test: the error
of the ``h/2`` run is at most its difference to the ``h`` run for any order >= 1 (switching
makes RK44 first order at the events), so the tolerance is ``3 x max|theta(h) - theta(h/2)|``
(plus, with stiction, the give of Exudyn's anchor spring ``Mst / k_st``).  :func:`nonlinear_checks`
returns :class:`~torsionchain.validation.campaign.Check` objects for the campaign.
"""
from __future__ import annotations

import math

import numpy as np

from ..nonlinear import Backlash, Friction, NonlinearChain, PiecewiseLinearInput, simulate
from ..profiles import trapezoid
from .campaign import Check, physical_chain, physical_params, reduced_theta

__all__ = ["nonlinear_checks", "CASES", "run_case", "reversal_figure", "run_fmu_reversal", "fmu_reversal"]

LAM = 1e-4                                   # [s]: RK44 needs lambda w_max^2 h < 2.78 at h = 2e-5 s
GAP = 1e-4                                   # mesh gap [m]
A_HARM, NU_HARM = 0.01, 30.0                 # reversing rotor motion phi0 = A sin(nu t) [rad, rad/s]
FRICTION = Friction(Mf=300.0, bv=3.0, Mst=900.0)   # on the actuator, physical [N m]


class _Harmonic:
    """Rotor motion ``phi0 = A sin(nu t)`` as ``(phi, w, eps)`` (Exudyn's rotor_motion)."""

    def __init__(self, A, nu):
        self.A, self.nu = A, nu

    def __call__(self, t):
        s, c = math.sin(self.nu * t), math.cos(self.nu * t)
        return self.A * s, self.A * self.nu * c, -self.A * self.nu**2 * s


def _case(name):
    p = physical_params(LAM)
    ch = physical_chain(p)
    if name == "reversal":
        return p, ch, Backlash(mesh=GAP), None, trapezoid(10.0, 0.1, 0.2), 0.2
    if name == "harmonic":
        return p, ch, Backlash(mesh=GAP), None, _Harmonic(A_HARM, NU_HARM), 0.25
    if name == "stiction":
        return p, ch, None, FRICTION, trapezoid(10.0, 0.1, 0.2), 0.3
    raise ValueError(name)


CASES = {"reversal": "run-up and braking with backlash: the reversal impact",
         "harmonic": "reversing harmonic drive through the mesh gap",
         "stiction": "stop with stiction on the actuating element"}


def _core(name, t):
    p, ch, bl, fr, motion, T = _case(name)
    model = NonlinearChain(ch, bl, fr)
    x0 = np.zeros(8)
    if bl is not None:                        # at rest on the backward flank (the forward drive's)
        x0[2] = x0[3] = -model.half_gap[1]
    if name == "harmonic":
        x0[4] = A_HARM * NU_HARM
        inp = PiecewiseLinearInput.from_function(lambda s: (motion(s)[2], 0.0), T, 1e-5)
        mode0 = (1, -1, 1, 1)
    else:
        inp = motion
        mode0 = None if bl is None else (1, -1, 1, 1)
    return model, simulate(model, t, inp, x0=x0, mode0=mode0)


def _exudyn(name, h, k_st=None):
    from .exudyn_nonlinear import ExudynNonlinearGearTrain   # noqa: PLC0415 - Exudyn is optional

    p, ch, bl, fr, motion, T = _case(name)
    ex = ExudynNonlinearGearTrain(p, bl, fr, stick_stiffness=k_st)
    q0 = np.zeros(4)
    if bl is not None:
        q0[2] = q0[3] = -0.5 * bl.mesh / p["rb2"]
    w0 = np.full(4, motion(0.0)[1]) / ch.ratio      # every body turns with the rotor at the start
    r = ex.run_fixed_end(motion, 0.0, T, h, q_init=q0, qdot_init=w0)
    return ex, r.time, reduced_theta(ch, r.states[:, :4])


def run_case(name, h=2e-5, dt_out=1e-3):
    """Core and Exudyn (``h``, ``h/2``) on the output grid ``dt_out``: a dict of arrays and numbers."""
    T = _case(name)[-1]
    t = np.linspace(0.0, T, int(round(T / dt_out)) + 1)
    model, core = _core(name, t)
    runs = {}
    k_st = model.chain.train.inertias[-1] * (0.2 / h) ** 2     # one anchor spring for both steps
    for hh in (h, h / 2):
        ex, te, th = _exudyn(name, hh, k_st)
        idx = np.searchsorted(te, t - 1e-9 * T)
        runs[hh] = (ex, th[idx])
    th_core = core.states[:, 1:4]
    diff = np.max(np.abs(runs[h][1] - runs[h / 2][1]))
    err = np.max(np.abs(th_core - runs[h / 2][1]))
    ref = np.max(np.abs(th_core))
    out = dict(t=t, core=core, exudyn_h=runs[h][1], exudyn_h2=runs[h / 2][1], diff=diff, err=err, ref=ref,
               model=model, n_events=core.info["n_events"])
    ex2 = runs[h / 2][0]
    if ex2.stick is not None:
        out["give"] = ex2.friction.Mst / ex2.stick.k * model.chain.ratio[-1]   # reduced angle
        out["stick_time_exudyn"] = ex2.stick.stick_time(T)
    return out


def run_fmu_reversal(fmu, dt: float = 1e-3):
    """The reversal case through a built fixed-end FMU (``GearTrainFixedEnd``, pythonfmu or native;
    :func:`.campaign.run_fixed`: fmpy in a fresh process, ``dt`` steps, eps0 held: exact for the
    trapezoid, whose switches lie on the grid), started at rest on the drive flank.  Returns its
    TimeResponse (theta1..3, q0..3, mesh_contact)."""
    from .campaign import run_fixed  # noqa: PLC0415

    p, ch, bl, _, prof, T = _case("reversal")
    g = 0.5 * bl.mesh / ch.link_factor[1]
    return run_fixed({"GearTrainFixedEnd": fmu}, dict(p, backlash=bl.mesh), T, dt, None, 0.0, prof=prof,
                     theta0=(0.0, -g, -g), dtheta0=(0.0, 0.0, 0.0), extra=("mesh_contact",))


def fmu_reversal(fmus, h: float = 2e-5, dt: float = 1e-3):
    """:func:`run_fmu_reversal` of ``fmus["GearTrainFixedEnd"]`` against Exudyn at ``h`` and ``h/2``:
    ``(err, tol, ref, n_mode_changes)`` [rad on the motor axis]."""
    T = _case("reversal")[-1]
    r = run_fmu_reversal(fmus["GearTrainFixedEnd"], dt)
    fmu = np.column_stack([r[f"theta{s}"] for s in (1, 2, 3)])
    runs = []
    for hh in (h, h / 2):
        _, te, th = _exudyn("reversal", hh)
        runs.append(th[np.searchsorted(te, r.time - 1e-9 * T)])
    tol = 3.0 * float(np.max(np.abs(runs[0] - runs[1])))
    err = float(np.max(np.abs(fmu - runs[1])))
    return err, tol, float(np.max(np.abs(fmu))), int(np.count_nonzero(np.diff(r["mesh_contact"])))


def nonlinear_checks(quick: bool = False, fmus=None) -> list:
    """The named checks (``quick``: the step ``h = 2e-5 s``, else ``1e-5 s``); with ``fmus``
    ({name: path}, the campaign's) also the reversal through the ``GearTrainFixedEnd`` FMU."""
    h = 2e-5 if quick else 1e-5
    checks = []
    if fmus is not None:
        err, tol, ref, n_sw = fmu_reversal(fmus, 2 * h)
        checks.append(Check("nonlinear: the fixed-end FMU through the gap (fmpy)", "fmu", err, err / ref,
                            tol / ref, bool(err <= tol),
                            f"GearTrainFixedEnd with backlash = {GAP:g} m, 1 ms steps ({n_sw} mode changes at "
                            f"the step ends) vs Exudyn RK44 at {h:g} s; tolerance 3x |Exudyn(2h) - Exudyn(h)|"))
    for name, label in CASES.items():
        r = run_case(name, h)
        tol = 3.0 * r["diff"] + r.get("give", 0.0)
        rel_err, rel_tol = r["err"] / r["ref"], tol / r["ref"]
        note = (f"theta_1..3 (motor axis) of the exact piecewise core ({r['n_events']} events) vs Exudyn "
                f"RK44 at h/2 = {h / 2:g} s; tolerance 3x |Exudyn(h) - Exudyn(h/2)| = {3 * r['diff']:.2e} rad"
                + (f" + the anchor spring's give Mst/k_st = {r['give']:.1e} rad" if "give" in r else ""))
        checks.append(Check(f"nonlinear: {label}", "exudyn", r["err"], rel_err, rel_tol, bool(rel_err <= rel_tol),
                            note))
        if name == "stiction":
            from ..nonlinear import nonlinear_errors   # noqa: PLC0415 - the same package, kept local for clarity

            st = nonlinear_errors(r["core"], r["model"])["stick_time"]
            d_st = abs(st - r["stick_time_exudyn"])
            checks.append(Check("nonlinear: stick time of the stop", "exudyn", d_st, d_st / st, 2 * h / st,
                                bool(d_st <= 2 * h), f"core {st:.6f} s vs Exudyn {r['stick_time_exudyn']:.6f} s; "
                                "Exudyn switches once per step: tolerance two steps"))
    return checks


def reversal_figure(path, h: float = 1e-5, fmu=None):
    """The README figure: θ3 through the reversal, linear / backlash (core) / Exudyn / the fixed-end
    FMU ``fmu`` (a built ``GearTrainFixedEnd``, if given) on one plot."""
    from ..nonlinear.figure import plot_reversal   # noqa: PLC0415 - matplotlib only when plotting

    _, te, th = _exudyn("reversal", h)
    p, ch = _case("reversal")[:2]
    fm = None
    if fmu is not None:
        r = run_fmu_reversal(fmu)
        fm = dict(t=r.time, theta=np.column_stack([r[f"theta{s}"] for s in (1, 2, 3)]))
    return plot_reversal(path, ch, GAP, exudyn=dict(t=te, theta=th), fmu=fm)
