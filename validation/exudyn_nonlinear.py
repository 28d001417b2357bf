"""Exudyn model of the physical gear train with backlash and friction with stiction.

An independent cross-check of :mod:`torsionchain.nonlinear`: the PHYSICAL four-mass train of
:mod:`torsionchain.validation.exudyn_model` (four ``Node1D`` axes, the base radii in the mesh),
with the nonlinear links written as Exudyn user functions, integrated by Exudyn's explicit RK44
at a constant step (no events: the switching is resolved by the small step, so the step-size
convergence h vs h/2 measures the error).

* Backlash (MSL ElastoBacklash): the shafts are ``ObjectConnectorCoordinateSpringDamper`` with a
  ``springForceUserFunction``; the mesh is an ``ObjectGenericODE2`` on gears 1 and 2 whose
  ``forceUserFunction`` returns ``(+rb1 F, -rb2 F)`` with ``theta12 = rb2 q2 - rb1 q1`` and
  ``F = max(c (theta - b/2) + d theta', 0)`` beyond the gap (``min(...)`` on the other flank,
  0 inside).
* Friction with stiction: a ``CoordinateSpringDamper`` from ground to the body whose user
  function is a stick-slip (bristle) model: stuck, a stiff spring-damper ``k_st`` to an anchor
  (the held torque); it slips when that torque exceeds ``Mst``; sliding, ``Mf sign(w) + bv w``;
  it sticks again where the speed changes sign.  The switching state is updated once per step
  in a ``PreStepUserFunction``.  The anchor spring lets the body give by ``Mst / k_st`` at most
  (a model error the comparison's tolerance states).
"""
from __future__ import annotations

from contextlib import contextmanager

import math

import numpy as np

from ..nonlinear import Backlash, Friction
from .exudyn_model import PAPER_PHYSICAL, ExudynGearTrain, eii, exu

__all__ = ["ExudynNonlinearGearTrain", "backlash_force"]


def backlash_force(c: float, d: float, gap: float, e: float, edot: float) -> float:
    """MSL ElastoBacklash: the link load for deflection ``e`` (total gap ``gap``)."""
    if gap == 0.0:
        return c * e + d * edot
    g = 0.5 * gap
    if e > g:
        return max(c * (e - g) + d * edot, 0.0)
    if e < -g:
        return min(c * (e + g) + d * edot, 0.0)
    return 0.0


class _StickSlip:
    """Bristle stick-slip friction on one body; ``force(q, w)`` is the connector force."""

    def __init__(self, fr: Friction, k_st: float, d_st: float, q0: float, w0: float):
        self.fr, self.k, self.d = fr, float(k_st), float(d_st)
        self.stuck = (w0 == 0.0)
        self.anchor, self.sign = float(q0), (1.0 if w0 >= 0 else -1.0)
        self.log = [(0.0, self.stuck)]

    def force(self, q, w):
        if self.stuck:
            return self.k * (q - self.anchor) + self.d * w
        return self.sign * self.fr.Mf + self.fr.bv * w

    def update(self, t, q, w):
        """Once per step: stuck -> slip beyond Mst; slip -> stuck where the speed changes sign."""
        if self.stuck:
            f = self.k * (q - self.anchor) + self.d * w
            if abs(f) > self.fr.Mst:
                self.stuck, self.sign = False, math.copysign(1.0, f)
                self.log.append((t, False))
        elif w * self.sign <= 0.0:
            self.stuck, self.anchor = True, q
            self.log.append((t, True))

    def stick_time(self, t_end: float) -> float:
        tot, since = 0.0, None
        for t, s in self.log + [(t_end, None)]:
            if since is not None:
                tot += t - since
                since = None
            if s:
                since = t
        return tot


class ExudynNonlinearGearTrain(ExudynGearTrain):
    """The Exudyn four-mass train with :class:`~torsionchain.nonlinear.Backlash` and
    :class:`~torsionchain.nonlinear.Friction` (RK44 only; see the module docstring).

    Parameters
    ----------
    params : dict
        The physical four-mass parameters (``PAPER_PHYSICAL`` keys).
    backlash, friction : optional
    stick_stiffness : float, optional
        ``k_st`` [N·m/rad] of the stuck body; by default ``J (0.2/h)^2`` is chosen per run so
        the anchor mode stays inside RK44's stability at the step.
    """

    def __init__(self, params=PAPER_PHYSICAL, backlash: Backlash | None = None,
                 friction: Friction | None = None, stick_stiffness: float | None = None):
        super().__init__(**{k: params[k] for k in ("J0", "J1", "J2", "J3", "c01", "c12", "c23",
                                                  "b01", "b12", "b23", "rb1", "rb2")},
                         mesh="generic-ode2")
        self.backlash = backlash or Backlash()
        self.friction = friction or Friction()
        self.stick_stiffness = stick_stiffness
        self.stick = None
        self._h = None

    def _shaft(self, mbs, markers, c, d, gap, rotor_motion=None):
        def f(mbs_, t, i, u, v, k_, d_, off):
            if rotor_motion is not None:
                phi, w, _ = rotor_motion(t)
                u, v = u - phi, v - w
            return backlash_force(c, d, gap, u, v)
        mbs.AddObject(eii.ObjectConnectorCoordinateSpringDamper(markerNumbers=markers, stiffness=c,
                                                                damping=d, springForceUserFunction=f))

    def _add_links(self, mbs, mGround, markers, nodes, omit_rotor, rotor_motion):
        bl = self.backlash
        if omit_rotor:
            self._shaft(mbs, [mGround, markers[1]], self.c01, self.b01, bl.shaft01, rotor_motion)
        else:
            self._shaft(mbs, [markers[0], markers[1]], self.c01, self.b01, bl.shaft01)
        rb1, rb2, c12, b12, gap = self.rb1, self.rb2, self.c12, self.b12, bl.mesh

        def mesh(mbs_, t, i, q, qt):
            F = backlash_force(c12, b12, gap, rb2 * q[1] - rb1 * q[0], rb2 * qt[1] - rb1 * qt[0])
            return [rb1 * F, -rb2 * F]
        mbs.AddObject(eii.ObjectGenericODE2(nodeNumbers=[nodes[1], nodes[2]], massMatrix=np.zeros((2, 2)),
                                            stiffnessMatrix=np.zeros((2, 2)), dampingMatrix=np.zeros((2, 2)),
                                            forceUserFunction=mesh))
        self._shaft(mbs, [markers[2], markers[3]], self.c23, self.b23, bl.shaft23)
        self._nodes = nodes

    def _add_drive(self, mbs, mGround, markers, prescribed, rotor_motion, static, M0, Mc):
        super()._add_drive(mbs, mGround, markers, prescribed, rotor_motion, static, M0, Mc)
        fr = self.friction
        if fr.is_zero:
            return
        k = 3 if fr.on == "actuator" else 0
        J = float(self.J[k])
        h = self._h or 1e-5
        kst = self.stick_stiffness or J * (0.2 / h) ** 2
        q0, w0 = self._start[0][k], self._start[1][k]
        st = self.stick = _StickSlip(fr, kst, 2.0 * 0.7 * math.sqrt(kst * J), q0, w0)
        node = self._nodes[k]

        def f(mbs_, t, i, u, v, k_, d_, off):
            return st.force(u, v)
        mbs.AddObject(eii.ObjectConnectorCoordinateSpringDamper(markerNumbers=[mGround, markers[k]],
                                                                stiffness=0.0, damping=0.0,
                                                                springForceUserFunction=f))

        def pre(mbs_, t):
            q = float(np.ravel(mbs_.GetNodeOutput(node, exu.OutputVariableType.Coordinates))[0])
            w = float(np.ravel(mbs_.GetNodeOutput(node, exu.OutputVariableType.Coordinates_t))[0])
            st.update(t, q, w)
            return True
        mbs.SetPreStepUserFunction(pre)

    def _prepare(self, h, q_init, qdot_init):
        self._h = h
        self._start = (np.zeros(4) if q_init is None else np.asarray(q_init, float),
                       np.zeros(4) if qdot_init is None else np.asarray(qdot_init, float))

    def run_fixed_end(self, rotor_motion, Mc, t_end, h, q_init=None, qdot_init=None):
        """Fixed-end run (RK44, rotor prescribed); the TimeResponse of ``simulate_fixed_end``."""
        self._prepare(h, q_init, qdot_init)
        with _user_function_runs():
            return self.simulate_fixed_end(rotor_motion, Mc, t_end, h, solver="RK44", q_init=q_init,
                                           qdot_init=qdot_init)

    def run_free(self, M0, Mc, t_end, h, q_init=None, qdot_init=None):
        """Torque-driven free run (RK44)."""
        self._prepare(h, q_init, qdot_init)
        with _user_function_runs():
            return self.simulate_free(M0, Mc, t_end, h, solver="RK44", q_init=q_init, qdot_init=qdot_init)


@contextmanager
def _user_function_runs():
    """Exudyn's memory-allocation warning off for one run (its threshold,
    ``exudyn.solver.solverCheckMemoryAllocationsThreshold``, made infinite: Exudyn 1.13.6's explicit
    branch does not read ``solverCheckMemoryAllocations``):
    RK44 with Python user functions (the links here, by design) allocates in every step, and the
    check would print a warning after each run that is known and accepted (it costs speed, not
    accuracy); a failed solve still raises (``SolveDynamic``'s result)."""
    import exudyn.solver as exs  # noqa: PLC0415

    old = exs.solverCheckMemoryAllocationsThreshold
    exs.solverCheckMemoryAllocationsThreshold = math.inf
    try:
        yield
    finally:
        exs.solverCheckMemoryAllocationsThreshold = old
