"""Named validation checks of the servo axis: the exact sampled closed loop vs Exudyn.

The example servo axis (``presets/servo.toml``: ``Kv = 50 1/s``, ``Kp = 600 N·m·s/rad``,
``Tn = 20 ms``, current lag ``T_i = 0.2 ms``, ``Ts = 125 µs``) around the ``paper-physical`` train
with stiffness-proportional damping ``b = 7.5e-5 s · c``, a constant drag ``M30 = 10 N·m`` on the
actuating element, and the paper's run-up and braking (section 4, ``eps0 = 10 rad/s^2``,
``tp = 3 s``, ``tT = 6 s``, 8 s) as the position command -- semi-closed loop (motor encoder) and
full closed loop (load encoder).  ``quick`` shortens the move to ``tp = 20 ms`` (60 ms) and adds
the velocity and torque feedforward.

The core is :func:`torsionchain.servo.transient_response` (the plant discretized exactly at
``Ts``); Exudyn is :mod:`torsionchain.validation.exudyn_servo` (the physical train, the controller
in user functions, RK44 at ``Ts/4`` and ``Ts/8``).  Compared at the sample instants: the errors
``e_N``, ``e_0`` [rad] and the rotor torque ``M0`` [N·m], each relative to its peak.  The tolerance
is Exudyn's own convergence, :func:`~.tolerances.convergence_tolerance` of the two runs (RK44 is
fourth order inside a sample, so the error at ``Ts/8`` is about ``1/15`` of their difference), plus
the rounding of the angles over Exudyn's ``n`` steps, ``4 (n + 64) eps max|phi_ref|`` [rad] (a
linear bound; times ``Kp Kv`` for the torque, which sees an angle through the position gain).  The
short move is limited by Exudyn's convergence, the paper's 8 s move (512 000 steps, angles to
90 rad) by rounding.
"""
from __future__ import annotations

import numpy as np

from ..profiles import trapezoid
from ..servo import ServoParams, transient_response
from .campaign import Check, physical_chain, physical_params
from .tolerances import convergence_tolerance

__all__ = ["servo_checks", "run_servo_case", "LAM", "SUBSTEPS"]

LAM = 7.5e-5                 # [s] b = LAM c; RK44 needs LAM w_max^2 h < 2.78: h < 4.4e-5 s
SUBSTEPS = (4, 8)            # RK44 steps per sample: h = Ts/4 = 31 µs and Ts/8
M30 = 10.0                   # [N m] drag on the actuating element (motor axis)
EXAMPLE = dict(Kv=50.0, Kp=600.0, Tn=0.02, T_i=2e-4, M_max=60.0, Ts=1.25e-4)


def _case(feedback: str, quick: bool):
    if quick:
        servo = ServoParams(**EXAMPLE, feedback=feedback, ff_velocity=1.0, ff_acceleration=0.5)
        return servo, trapezoid(10.0, 0.02, 0.04), 0.06
    return ServoParams(**EXAMPLE, feedback=feedback), trapezoid(10.0, 3.0, 6.0), 8.0


def run_servo_case(feedback: str, quick: bool = True) -> dict:
    """The core and Exudyn (at both :data:`SUBSTEPS`) on one case: per output (``e_N``, ``e_0``, ``M0``)
    the relative errors of both runs, the tolerance and the peak."""
    from .exudyn_servo import run_exudyn_servo  # noqa: PLC0415 - Exudyn is optional

    p = physical_params(LAM)
    ch = physical_chain(p)
    servo, prof, T = _case(feedback, quick)
    n = int(round(T / servo.Ts))
    t = np.arange(n) * servo.Ts
    core = transient_response(ch, servo, prof, t, M_N=-M30)
    runs = [run_exudyn_servo(p, ch, servo, prof, T, m, -M30) for m in SUBSTEPS]
    eps = np.finfo(float).eps
    out = {"servo": servo, "n_samples": n, "t_end": T}
    # rounding of the angles (up to max|phi_ref|) over Exudyn's steps, a bound in rad; the torque
    # sees it through the position gain Kp Kv
    angle_floor = 4.0 * (n * SUBSTEPS[-1] + 64) * eps * float(np.max(np.abs(prof.phi(t))))
    for name in ("e_N", "e_0", "M0"):
        ref = core[name]
        peak = float(np.max(np.abs(ref)))
        floor = angle_floor * (servo.Kp * servo.Kv if name == "M0" else 1.0) / peak
        e = [r[name] - ref for r in runs]
        tol = convergence_tolerance(e[0], e[1], ref=ref, floor=floor)
        out[name] = dict(err_h=float(np.max(np.abs(e[0]))) / peak, err_h2=float(np.max(np.abs(e[1]))) / peak,
                         tol=tol, floor=floor, peak=peak, abs_err=float(np.max(np.abs(e[1]))))
    return out


def servo_checks(quick: bool = False) -> list:
    """The named checks: both feedbacks, ``e_N``, ``e_0`` and ``M0`` each (:class:`~.campaign.Check`)."""
    checks = []
    for fb, loop in (("motor", "semi-closed loop"), ("load", "full closed loop")):
        r = run_servo_case(fb, quick)
        s = r["servo"]
        move = "run-up and braking tp = 20 ms, feedforward" if quick else "the paper's run-up and braking (8 s)"
        for name, what in (("e_N", "actuating element's error"), ("e_0", "motor's error"), ("M0", "rotor torque")):
            d = r[name]
            checks.append(Check(
                f"servo: {loop}, {what} {name} (sampled, {move})", "exudyn", d["abs_err"], d["err_h2"], d["tol"],
                bool(d["err_h2"] <= d["tol"]),
                f"exact sampled closed loop (Ts = {s.Ts:g} s, ZOH, one-sample delay, Kv = {s.Kv:g} 1/s) vs Exudyn "
                f"RK44 on the physical train with the controller as user functions, {r['n_samples']} samples; "
                f"tolerance {d['tol']:.2e} = 2 max|x(Ts/{SUBSTEPS[0]}) - x(Ts/{SUBSTEPS[1]})| / peak + round-off "
                f"{d['floor']:.1e}; relative errors {d['err_h']:.2e} (Ts/{SUBSTEPS[0]}), {d['err_h2']:.2e} "
                f"(Ts/{SUBSTEPS[1]}), peak {d['peak']:.3e}"))
    return checks
