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
"""
from __future__ import annotations

import math
import time as _time

import numpy as np

from ..timeresp import TimeResponse
from .system import GEAR_FMU, GEAR_SIGNALS, MOTOR_SIGNALS, CosimError, CoupledSystem

__all__ = ["monolithic", "relative_coordinates"]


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


def _outputs(system: CoupledSystem, chain, motor, t, Y) -> dict:
    """The result signals (``motor.*``, ``gear.*``) of the states ``Y`` (rows) at ``t``."""
    n = chain.n_bodies
    rows = [motor.outputs(tk, Yk[2 * n:], Yk[n]) for tk, Yk in zip(t, Y)]
    out = {f"motor.{k}": np.array([r[k] for r in rows]) for k in MOTOR_SIGNALS[system.motor_type]}
    phi0, th, w0, dth = Y[:, 0], Y[:, 1:n], Y[:, n], Y[:, n + 1:2 * n]
    zero = np.zeros((t.size, 1))
    loads = chain.link_forces(np.hstack([zero, th]), np.hstack([zero, dth]))
    r = chain.ratio
    gear = {"w0": w0, "q0": phi0 / r[0], "q3": (phi0 + th[:, 2]) / r[3],
            "theta1": th[:, 0], "theta2": th[:, 1], "theta3": th[:, 2], "err3": th[:, 2] / r[3],
            "T01": loads[:, 0], "F12": loads[:, 1], "T23": loads[:, 2]}
    out.update({f"gear.{k}": gear[k] for k in GEAR_SIGNALS})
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
    """
    from scipy.integrate import solve_ivp  # noqa: PLC0415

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
