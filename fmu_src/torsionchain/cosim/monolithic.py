"""The monolithic reference: motor + free chain as one ODE, solved by ``solve_ivp`` (Radau).

The chain is the free system of eq 11 from :mod:`torsionchain.chain`
(``Chain.from_train(train).free()``: ``M phi'' + B phi' + K phi = F (M0, M_N)``, with
``M_N = Mc / i_03`` by eq 9).  It is integrated in the coordinates ``y = (phi0, theta1..3)``,
``theta_s = phi_s - phi0`` (eq 12), ``phi = T y``: since ``K 1 = B 1 = 0`` (the rigid-body
mode), ``K phi = K[:, 1:] theta`` and ``B phi' = B[:, 1:] theta'``, so

    (M T) y'' = F u - B[:, 1:] theta' - K[:, 1:] theta

and the (growing) rotor angle never enters: the small deformations keep their own
tolerance.  Against the exact matrix-exponential solution of the linear DC-servo case the
relative error at ``rtol = 1e-10`` is about 5e-11 (tests/test_cosim.py).

The servo axis (``ServoDrive`` + ``GearTrainTorque``, :mod:`torsionchain.cosim.servo`) is a sampled
system: its reference, :func:`servo_reference`, is the exact sampled closed loop of
:func:`torsionchain.servo.closed_loop` between the samples too (no ODE solver).
"""
from __future__ import annotations

import math
import time as _time

import numpy as np

from ..timeresp import TimeResponse
from ..params import ParameterError
from .servo import SERVO_FMU, ServoSystem, is_servo
from .system import GEAR_FMU, GEAR_SIGNALS, MOTOR_SIGNALS, CosimError, CoupledSystem

__all__ = ["monolithic", "relative_coordinates", "gear_outputs", "servo_reference"]


def relative_coordinates(free) -> tuple:
    """``(Ay, Av, Fy)`` with ``y'' = Ay y + Av y' + Fy u`` for ``y = (phi0, theta)`` of a
    :class:`~torsionchain.chain.FreeSystem`; the first columns of ``Ay`` and ``Av`` are zero."""
    n = free.n_dof
    T = np.eye(n)
    T[:, 0] = 1.0                                   # phi = T y
    MTinv = np.linalg.inv(free.M @ T)
    Ay, Av = np.zeros((n, n)), np.zeros((n, n))
    Ay[:, 1:] = -MTinv @ free.K[:, 1:]
    Av[:, 1:] = -MTinv @ free.B[:, 1:]
    return Ay, Av, MTinv @ free.F


def _coupled_ode(system: CoupledSystem) -> tuple:
    """``(rhs, y0, chain, motor)``; state ``Y = (phi0, theta1..3, w0, dtheta1..3, motor state)``."""
    chain = system.chain()
    Ay, Av, Fy = relative_coordinates(chain.free())
    n = Ay.shape[0]
    MN = float(chain.generalized_torque(n - 1, system.Mc))          # eq 9
    motor, xm0 = system.motor_model()

    def rhs(t, Y):
        y, v, xm = Y[:n], Y[n:2 * n], Y[2 * n:]
        acc = Ay @ y + Av @ v + Fy @ np.array([motor.torque(xm), MN])
        dxm = motor.rhs(t, xm, v[0], None, w0dot=acc[0])
        return np.concatenate([v, acc, dxm])

    return rhs, np.concatenate([np.zeros(2 * n), xm0]), chain, motor


def gear_outputs(chain, phi0, th, w0, dth) -> dict:
    """The gear train's signals ``gear.*`` (:data:`GEAR_SIGNALS`) of the rotor angle and speed and the
    deformations ``theta_s = phi_s - phi_0`` (eq 12) and their rates (rows of ``th``, ``dth``)."""
    zero = np.zeros((phi0.size, 1))
    loads = chain.link_forces(np.hstack([zero, th]), np.hstack([zero, dth]))
    r = chain.ratio
    gear = {"w0": w0, "q0": phi0 / r[0], "q3": (phi0 + th[:, 2]) / r[3],
            "theta1": th[:, 0], "theta2": th[:, 1], "theta3": th[:, 2], "err3": th[:, 2] / r[3],
            "T01": loads[:, 0], "F12": loads[:, 1], "T23": loads[:, 2]}
    return {f"gear.{k}": gear[k] for k in GEAR_SIGNALS}


def _outputs(system: CoupledSystem, chain, motor, t, Y) -> dict:
    """The result signals (``motor.*``, ``gear.*``) of the states ``Y`` (rows) at ``t``."""
    n = chain.n_bodies
    rows = [motor.outputs(tk, Yk[2 * n:], Yk[n]) for tk, Yk in zip(t, Y)]
    out = {f"motor.{k}": np.array([r[k] for r in rows]) for k in MOTOR_SIGNALS[system.motor_type]}
    out.update(gear_outputs(chain, Y[:, 0], Y[:, 1:n], Y[:, n], Y[:, n + 1:2 * n]))
    return out


def _atol(system: CoupledSystem, chain, n_motor: int, rtol: float, atol_scale: float) -> np.ndarray:
    """Absolute tolerances: angle and speed scales of the rotor, the deformations and the motor."""
    torque_scale = 100.0
    th = torque_scale / float(np.min(chain.c))
    k_max = math.sqrt(float(np.max(chain.c)) / float(np.min(chain.J)))
    scale = np.concatenate([[1.0], [th] * 3, [1.0], [th * k_max] * 3,
                            [10.0, 1.0] if n_motor == 2 else [torque_scale]])
    return rtol * scale * atol_scale


def monolithic(system: CoupledSystem, t=None, rtol: float = 1e-10, method: str = "Radau",
               atol_scale: float = 1.0) -> TimeResponse:
    """The coupled system as one ODE, ``scipy.integrate.solve_ivp`` at ``rtol``, sampled at ``t``.

    ``t`` defaults to the system's communication grid.  The integration restarts at the
    reference profile's breakpoints (where the motor's right-hand side has kinks).  Returns a
    response with the signals of :func:`~torsionchain.cosim.engines.run`; ``info``:
    ``engine = "monolithic-<method>"``, ``rtol``, ``nfev``, ``wall_s``, ``system``.

    A :class:`~torsionchain.cosim.servo.ServoSystem` (the sampled controller with the chain) has its
    exact reference instead, :func:`servo_reference` (``rtol``, ``method``, ``atol_scale`` unused).
    """
    from scipy.integrate import solve_ivp  # noqa: PLC0415

    if is_servo(system):
        return servo_reference(system, t)
    if not system.is_linear:
        raise CosimError("the monolithic reference covers the linear chain only: this system has "
                         f"backlash or friction ({', '.join(k for k, v in system.links.items() if v)}); "
                         "run without --compare, or compare two step sizes")
    t = system.grid if t is None else np.asarray(t, float)
    rhs, y0, chain, motor = _coupled_ode(system)
    atol = _atol(system, chain, y0.size - 2 * chain.n_bodies, rtol, atol_scale)
    bps = motor.ref.breakpoints() if hasattr(motor, "ref") else ()
    cuts = [0.0] + [b for b in bps if 0.0 < b < t[-1]] + [float(t[-1])]
    Y = np.empty((t.size, y0.size))
    y, nfev = y0.copy(), 0
    t0 = _time.perf_counter()
    for a, b in zip(cuts[:-1], cuts[1:]):
        sel = np.flatnonzero((t >= a) & (t <= b))
        te = t[sel]
        if te.size == 0 or te[-1] != b:
            te = np.append(te, b)
        sol = solve_ivp(rhs, (a, b), y, method=method, t_eval=te, rtol=rtol, atol=atol)
        if sol.status != 0:
            raise CosimError(f"monolithic solve_ivp failed on [{a}, {b}]: {sol.message}")
        Y[sel] = sol.y.T[:sel.size]
        nfev += sol.nfev
        y = sol.y[:, -1].copy()
    wall = _time.perf_counter() - t0
    engine = f"monolithic-{method}"
    return TimeResponse.from_signals(t.copy(), _outputs(system, chain, motor, t, Y),
                                     title=f"{system.motor_type} + {GEAR_FMU}, {engine}",
                                     info={"engine": engine, "rtol": rtol, "nfev": nfev, "wall_s": wall,
                                           "system": system.to_dict()})


# ============================================================================ the servo axis: exact
def _loop_states(system: ServoSystem) -> tuple:
    """``(X, n_p, plant)``: the sampled closed loop's states ``[x_p, z, d]`` at ``k Ts``, k = 0..K."""
    from ..servo import closed_loop, plant  # noqa: PLC0415
    from ..stepper import Discretization, propagate  # noqa: PLC0415

    chain, p = system.chain(), system.params()
    pl = plant(chain, p)
    cl = closed_loop(chain, p, pl)
    Ts = p.Ts
    K = int(math.ceil(system.stop_time / Ts - 1e-9))
    tk = np.arange(K + 1) * Ts
    prof = system.profile()
    u = np.column_stack([prof.phi(tk), prof.w(tk), prof.eps(tk), np.full(K + 1, system.M_N())])
    d = Discretization(Ts, "zoh", cl.A, cl.B, np.zeros_like(cl.B))
    return propagate(d, u), pl.n_states, pl


def servo_reference(system: ServoSystem, t=None):
    """The exact sampled closed loop on the grid ``t`` (default: the system's), a
    :class:`~torsionchain.timeresp.TimeResponse` with the signals of a run.

    At ``k Ts`` the states of :func:`torsionchain.servo.closed_loop`; at ``k Ts + j h`` the plant
    (chain and current lag) carried from ``k Ts`` by its exact zero-order hold over ``j h`` of the
    held command ``d_k`` and the drag.  ``t`` must be on the grid ``k Ts / m`` of the system's step.
    """
    from ..servo import discretize_zoh  # noqa: PLC0415
    from ..timeresp import TimeResponse  # noqa: PLC0415

    t = system.grid if t is None else np.asarray(t, float)
    t0 = _time.perf_counter()
    X, n, pl = _loop_states(system)
    Ts, h, m = system.servo["Ts"], system.step, system.substeps
    idx = np.rint(t / h).astype(int)
    if np.any(np.abs(idx * h - t) > 1e-9 * max(h, float(np.max(np.abs(t))))):
        raise ParameterError("t", "<grid>", f"must lie on the grid k Ts/m = k {h!r}")
    k, j = idx // m, idx % m
    Y = np.empty((t.size, n))
    MN = system.M_N()
    for jj in np.unique(j):
        sel = j == jj
        xp, dk = X[k[sel], :n], X[k[sel], n + 1]
        if jj == 0:
            Y[sel] = xp
        else:
            Phi, G = discretize_zoh(pl.A, np.column_stack([pl.Bu, pl.Bd]), jj * h)
            Y[sel] = xp @ Phi.T + np.outer(dk, G[:, 0]) + MN * G[:, 1]
    d_held = X[k, n + 1]
    M0 = Y[:, n - 1] if (pl.n_states > pl.n_chain) else d_held
    wall = _time.perf_counter() - t0
    signals = {"motor.M0": M0, "motor.M_cmd": d_held}
    signals.update(_gear_signals(system.chain(), Y[:, :pl.n_chain]))
    return TimeResponse.from_signals(t.copy(), signals, title=f"{SERVO_FMU} + {GEAR_FMU}, exact sampled closed loop",
                                     info={"engine": "exact-sampled", "wall_s": wall, "system": system.to_dict()})


def _gear_signals(chain, x) -> dict:
    """The gear train's outputs of the chain states ``x = [phi_0..phi_N, w_0..w_N]`` (rows)."""
    nb = chain.n_bodies
    phi, w = x[:, :nb], x[:, nb:]
    out = gear_outputs(chain, phi[:, 0], phi[:, 1:] - phi[:, :1], w[:, 0], w[:, 1:] - w[:, :1])
    out["gear.phi0"], out["gear.phi3"] = phi[:, 0], phi[:, nb - 1]
    return out
