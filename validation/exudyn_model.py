"""Independent Exudyn multibody model of the paper's 4-mass geared drive.

Purpose
-------
This module is a *cross-check* of the reduction to the motor axis (paper
section 2, eqs. 1-8).  It never uses the reduced quantities ``J*``, ``c*``,
``b*``: the model is built from the PHYSICAL, unreduced parameters on four
separate axes, and Exudyn assembles mass matrix, stiffness and damping itself.

Coordinates and signs (as in the paper)
---------------------------------------
Absolute rotation angles ``q0`` (engine rotor), ``q1`` (gear 1), ``q2``
(gear 2), ``q3`` (actuating element), each about its own axis, inertias
``J0..J3`` [kg m^2].

* shaft 0-1: torque ``c01*(q1-q0) + b01*(q1'-q0')``  [N m/rad, N m s/rad]
* gear mesh 1-2, along the line of action:
  deflection ``theta12 = rb2*q2 - rb1*q1`` [m],
  force ``F12 = c12*theta12 + b12*theta12'`` [N/m, N s/m];
  from the potential ``1/2 c12 theta12^2`` the generalized torques are
  ``+rb1*F12`` on q1 and ``-rb2*F12`` on q2.  Gear ratio ``i12 = rb2/rb1``;
  rigid kinematics ``rb1*q1 = rb2*q2`` (both angles positive, paper
  convention).
* shaft 2-3: torque ``c23*(q3-q2) + b23*(q3'-q2')``
* external torques: ``M0`` on q0 and ``Mc`` on q3 (positive along positive q).

Exudyn realisation (and why)
----------------------------
* Each rotating body is a ``Node1D`` (one ODE2 coordinate = absolute angle)
  carrying an ``ObjectRotationalMass1D`` with its physical inertia.  Exudyn
  assembles the diagonal physical mass matrix diag(J0, J1, J2, J3).
* Shafts 0-1 and 2-3 are ``ObjectConnectorCoordinateSpringDamper`` between
  ``MarkerNodeCoordinate`` markers (relative angle ``q_m1 - q_m0``).
* The gear mesh (default ``mesh="spring-damper-ext"``) is an
  ``ObjectConnectorCoordinateSpringDamperExt`` with marker 0 on gear 1,
  marker 1 on gear 2, ``factor0=rb1``, ``factor1=rb2``.  Exudyn's definition
  ``q = f1*q_m1 - f0*q_m0 = rb2*q2 - rb1*q1 = theta12`` and virtual work
  ``f_SD * (f1 dq_m1 - f0 dq_m0)`` is exactly the mesh potential above, so the
  gear ratio enters only through the physical base radii.  Friction is
  switched off (all friction forces 0, regularized "CASE 1" friction branch via
  ``frictionProportionalZone>0`` so no data node is needed).
  QUIRK (Exudyn 1.13.6, verified here): the *analytic* Jacobian of
  CoordinateSpringDamperExt ignores factor0/factor1 (its forces use them).
  With it the fixed-end eigenvalues come out as 175 / 9194 / 563279 rad/s
  instead of 365 / 10243 / 29048 rad/s, and implicit integration uses a wrong
  iteration matrix.  Therefore every settings object built here sets
  ``newton.numericalDifferentiation.forODE2Connectors = True`` (static and
  time integration) and that settings object is passed to
  ``ComputeODE2Eigenvalues``.  For a linear spring the forward difference is
  exact up to round-off, so eigenvalues agree with the exact ones to ~1e-9.
* Alternative mesh element ``mesh="generic-ode2"``: an ``ObjectGenericODE2``
  on the nodes of gears 1 and 2 with zero mass matrix and the stiffness /
  damping matrices ``c12 * g g^T``, ``b12 * g g^T`` with
  ``g = d theta12 / d(q1, q2) = (-rb1, rb2)``.  It has an exact analytic
  Jacobian and serves as a second, independent Exudyn path for the mesh.
* Fixed-end system (rotor motion ``q0(t)`` prescribed):
  - implicit solvers (generalized-alpha, trapezoidal): node 0 exists and an
    ``ObjectConnectorCoordinate`` (ground - q0) with ``offsetUserFunction``
    ``phi0(t)`` and ``offsetUserFunction_t`` ``w0(t)`` prescribes it (index-3
    for generalized-alpha, index-2 / velocity level for TrapezoidalIndex2).
  - explicit solver (RK44): Exudyn's explicit solvers silently ignore a
    coordinate constraint that prescribes motion.  The rotor is therefore not
    integrated at all: q0 is *not* a coordinate, and shaft 0-1 is a
    CoordinateSpringDamper from ground to q1 whose ``springForceUserFunction``
    returns ``c01*(q1 - phi0(t)) + b01*(q1' - w0(t))``, i.e. the exact shaft
    torque with the prescribed rotor motion.  This is the same physics as the
    constrained system (the constraint only eliminates q0), evaluated at each
    Runge-Kutta stage time.  q0, q0' in the result are then ``phi0(t)``,
    ``w0(t)``.  (A very stiff rotor suspension was rejected: it adds a
    spurious stiff mode that limits the explicit step.)
* Free system: all four nodes are free; ``M0`` and ``Mc`` are
  ``LoadCoordinate`` loads (constant values if a number is given, a Python
  ``loadUserFunction`` if a callable is given).  The system has a rigid-body
  mode (eigenvalue ~0).

Solvers
-------
``"generalized-alpha"``: Exudyn GeneralizedAlpha (index 3) with
``spectral_radius`` (rho_inf, default 0.8 -> mild numerical damping of modes
with omega*h >> 1; rho_inf = 1 is the undamped trapezoidal / Newmark
average-acceleration rule).  ``"trapezoidal"``: Exudyn TrapezoidalIndex2
(undamped, second order).  ``"RK44"``: classical explicit Runge-Kutta 4
(stable for omega_max*h < 2.78; the stiff mesh mode ~29048 rad/s of the paper
preset limits h < ~9.5e-5 s).

All runs use a constant step (no adaptive step, no automatic step size),
results are recorded by internal-storage node sensors at every step (t = 0
included), all file output and rendering are off, verboseMode = 0.  Every call
builds a fresh ``exu.SystemContainer()`` so calls are independent.

Newton tolerance: the angles grow large during a run-up, so the absolute
tolerance is not tightened; the system is linear and Newton converges in one
iteration with the (numerically exact) Jacobian, the relative tolerance is
set to 1e-10.
"""
from __future__ import annotations

import time
from typing import Callable, Optional, Sequence, Union

import numpy as np

from ..params import FOUR_MASS_KEYS
from ..timeresp import TimeResponse
from ..presets import PAPER_PHYSICAL   # the one copy: rb1 = 0.04 m, rb2 = 0.12 m, reduction = paper's chain

try:
    import exudyn as exu
    import exudyn.itemInterface as eii
except ImportError as _exc:  # the validation extra
    raise ImportError("torsionchain.validation.exudyn_model needs Exudyn, the optional 'validation' extra: "
                      "pip install 'torsionchain[validation]'") from _exc

__all__ = ["PAPER_PHYSICAL", "STATE_LABELS", "ExudynGearTrain"]

_SOLVERS = {
    "generalized-alpha": exu.DynamicSolverType.GeneralizedAlpha,
    "trapezoidal": exu.DynamicSolverType.TrapezoidalIndex2,
    "RK44": exu.DynamicSolverType.RK44,
}
_EXPLICIT = {"RK44"}
_MESH_MODELS = ("spring-damper-ext", "generic-ode2")

Scalar = Union[float, Callable[[float], float]]


#: state labels of a run: absolute physical angles q0..q3 [rad], then their rates w0..w3 [rad/s]
STATE_LABELS = ("q0", "q1", "q2", "q3", "w0", "w1", "w2", "w3")


def _response(kind: str, time, q, qdot, wall: float, solver: str, step_size: float) -> TimeResponse:
    """A run as a :class:`~torsionchain.timeresp.TimeResponse`: ``states`` = ``[q, qdot]``
    (:data:`STATE_LABELS`); ``info``: ``wall_s`` (solve incl. assembly), ``solver``, ``step_size``."""
    return TimeResponse(time, states=np.hstack([q, qdot]), state_labels=STATE_LABELS,
                        title=f"Exudyn {kind} gear train", info=dict(wall_s=wall, solver=solver,
                                                                     step_size=float(step_size)))


class ExudynGearTrain:
    """Physical 4-mass geared drive (rotor, gear 1, gear 2, actuator) in Exudyn.

    Parameters are SI physical values (see module docstring).  ``mesh``
    selects the Exudyn element for the gear mesh ("spring-damper-ext" or
    "generic-ode2").
    """

    def __init__(self, J0, J1, J2, J3, c01, c12, c23, b01=0.0, b12=0.0,
                 b23=0.0, rb1=PAPER_PHYSICAL["rb1"], rb2=PAPER_PHYSICAL["rb2"],
                 *, mesh: str = "spring-damper-ext"):
        self.J = np.array([J0, J1, J2, J3], dtype=float)
        self.c01, self.c12, self.c23 = float(c01), float(c12), float(c23)
        self.b01, self.b12, self.b23 = float(b01), float(b12), float(b23)
        self.rb1, self.rb2 = float(rb1), float(rb2)
        if np.any(self.J <= 0) or min(self.c01, self.c12, self.c23) <= 0:
            raise ValueError("inertias and stiffnesses must be positive")
        if self.rb1 <= 0 or self.rb2 <= 0:
            raise ValueError("base radii must be positive")
        if mesh not in _MESH_MODELS:
            raise ValueError(f"mesh must be one of {_MESH_MODELS}")
        self.mesh = mesh

    @classmethod
    def from_dict(cls, d, **kwargs):
        return cls(**{k: d[k] for k in FOUR_MASS_KEYS if k in d}, **kwargs)

    @property
    def i12(self) -> float:
        return self.rb2 / self.rb1

    # ------------------------------------------------------------------ build
    def _settings(self, solver: Optional[str] = None, t_end: float = 1.0,
                  step_size: float = 1e-3,
                  spectral_radius: float = 0.8) -> exu.SimulationSettings:
        s = exu.SimulationSettings()
        # silence and no files
        s.solution.file.write = False
        s.solution.sensors.active = True          # internal storage only
        s.solution.sensors.writePeriod = 0.0      # record every step
        s.solution.restart.write = False
        s.solution.file.writeHeader = False
        s.solution.file.writeFooter = False
        s.show.computationTime = False
        s.show.globalTimers = False
        s.staticSolver.verboseMode = 0
        s.timeIntegration.verboseMode = 0
        s.staticSolver.verboseModeFile = 0
        s.timeIntegration.verboseModeFile = 0
        # Exudyn 1.13.6: analytic Jacobian of CoordinateSpringDamperExt ignores
        # factor0/factor1 -> numerical differentiation of connectors.
        ext = self.mesh == "spring-damper-ext"
        s.staticSolver.newton.numericalDifferentiation.forODE2Connectors = ext
        s.timeIntegration.newton.numericalDifferentiation.forODE2Connectors = ext
        s.staticSolver.newton.relativeTolerance = 1e-10
        s.staticSolver.adaptiveStep = False
        s.staticSolver.numberOfLoadSteps = 1
        ti = s.timeIntegration
        ti.endTime = float(t_end)
        ti.numberOfSteps = max(1, int(round(t_end / step_size)))
        ti.adaptiveStep = False
        ti.automaticStepSize = False
        ti.initialStepSize = float(step_size)
        ti.minimumStepSize = float(step_size) * 1e-3
        ti.newton.relativeTolerance = 1e-10
        ti.newton.useModifiedNewton = False
        ti.generalizedAlpha.spectralRadius = float(spectral_radius)
        ti.generalizedAlpha.computeInitialAccelerations = True
        ti.explicit.computeEndOfStepAccelerations = True
        ti.explicit.eliminateConstraints = True
        return s

    def _build(self, system: str, *, explicit: bool = False,
               rotor_motion=None, M0: Optional[Scalar] = None,
               Mc: Optional[Scalar] = None,
               q_init: Optional[Sequence[float]] = None,
               qdot_init: Optional[Sequence[float]] = None,
               static: bool = False):
        """Return (SC, mbs, nodes) with nodes[k] the Node1D of q_k (None if q_k
        is not a coordinate)."""
        q0v = np.zeros(4) if q_init is None else np.asarray(q_init, float).copy()
        w0v = np.zeros(4) if qdot_init is None else np.asarray(qdot_init, float).copy()
        if q0v.shape != (4,) or w0v.shape != (4,):
            raise ValueError("q_init and qdot_init must have 4 entries (q0..q3)")
        fixed = system == "fixed-end"
        if system not in ("fixed-end", "free"):
            raise ValueError("system must be 'fixed-end' or 'free'")
        if fixed and rotor_motion is not None:
            phi, w, _ = rotor_motion(0.0)
            q0v[0], w0v[0] = float(phi), float(w)
        elif fixed:
            q0v[0], w0v[0] = 0.0, 0.0

        SC = exu.SystemContainer()
        mbs = SC.AddSystem()
        nGround = mbs.AddNode(eii.NodePointGround(referenceCoordinates=[0, 0, 0]))
        mGround = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=nGround,
                                                         coordinate=0))
        nodes: list = [None] * 4
        markers: list = [None] * 4
        omit_rotor = fixed and explicit
        for k in range(4):
            if k == 0 and omit_rotor:
                continue
            nk = mbs.AddNode(eii.Node1D(referenceCoordinates=[0.0],
                                        initialCoordinates=[q0v[k]],
                                        initialVelocities=[w0v[k]]))
            mbs.AddObject(eii.ObjectRotationalMass1D(nodeNumber=nk,
                                                     inertia=float(self.J[k])))
            nodes[k] = nk
            markers[k] = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=nk,
                                                                coordinate=0))

        self._add_links(mbs, mGround, markers, nodes, omit_rotor, rotor_motion)
        self._add_drive(mbs, mGround, markers, fixed and not omit_rotor, rotor_motion, static, M0, Mc)
        return SC, mbs, nodes

    def _add_links(self, mbs, mGround, markers, nodes, omit_rotor, rotor_motion):
        """Shaft 0-1 (ground to q1 with the prescribed rotor when ``omit_rotor``), the mesh, shaft 2-3."""
        # ---- shaft 0-1
        if omit_rotor:
            c01, b01 = self.c01, self.b01

            def shaft01(mbs_, t, itemNumber, displacement, velocity,
                        stiffness, damping, offset):
                phi, w, _ = rotor_motion(t)
                return c01 * (displacement - phi) + b01 * (velocity - w)

            mbs.AddObject(eii.ObjectConnectorCoordinateSpringDamper(
                markerNumbers=[mGround, markers[1]], stiffness=c01, damping=b01,
                springForceUserFunction=shaft01))
        else:
            mbs.AddObject(eii.ObjectConnectorCoordinateSpringDamper(
                markerNumbers=[markers[0], markers[1]], stiffness=self.c01,
                damping=self.b01))

        # ---- gear mesh 1-2 along the line of action
        if self.mesh == "spring-damper-ext":
            mbs.AddObject(eii.ObjectConnectorCoordinateSpringDamperExt(
                markerNumbers=[markers[1], markers[2]],
                stiffness=self.c12, damping=self.b12,
                factor0=self.rb1, factor1=self.rb2,
                frictionProportionalZone=1e-3,  # CASE 1 branch, no data node;
                # all friction forces are zero -> no friction at all
                ))
        else:
            g = np.array([-self.rb1, self.rb2])
            G = np.outer(g, g)
            mbs.AddObject(eii.ObjectGenericODE2(
                nodeNumbers=[nodes[1], nodes[2]],
                massMatrix=np.zeros((2, 2)),
                stiffnessMatrix=self.c12 * G,
                dampingMatrix=self.b12 * G))

        # ---- shaft 2-3
        mbs.AddObject(eii.ObjectConnectorCoordinateSpringDamper(
            markerNumbers=[markers[2], markers[3]], stiffness=self.c23,
            damping=self.b23))

    def _add_drive(self, mbs, mGround, markers, prescribed, rotor_motion, static, M0, Mc):
        """The prescribed rotor (a coordinate constraint; implicit, static, eigenvalues) and the torques."""
        # ---- prescribed rotor (implicit / static / eigenvalues)
        if prescribed:
            kw = {}
            if rotor_motion is not None and not static:
                kw = dict(
                    offsetUserFunction=lambda mbs_, t, i, off: float(rotor_motion(t)[0]),
                    offsetUserFunction_t=lambda mbs_, t, i, off: float(rotor_motion(t)[1]))
            mbs.AddObject(eii.ObjectConnectorCoordinate(
                markerNumbers=[mGround, markers[0]], offset=0.0,
                **kw))

        # ---- external torques
        for k, M in ((0, M0), (3, Mc)):
            if M is None or markers[k] is None:
                continue
            if callable(M):
                f = M
                mbs.AddLoad(eii.LoadCoordinate(
                    markerNumber=markers[k], load=0.0,
                    loadUserFunction=lambda mbs_, t, load, f=f: float(f(t))))
            else:
                mbs.AddLoad(eii.LoadCoordinate(markerNumber=markers[k],
                                               load=float(M)))

    # ----------------------------------------------------------- eigenvalues
    def natural_frequencies(self, system: str = "fixed-end") -> np.ndarray:
        """Undamped natural frequencies [rad/s], ascending, computed by
        Exudyn's ``ComputeODE2Eigenvalues`` (constraint projected by Exudyn's
        SVD null space for the fixed end).  "free" returns 4 values, the first
        being the ~0 rigid-body mode; "fixed-end" returns 3 values."""
        SC, mbs, nodes = self._build(system)
        mbs.Assemble()
        s = self._settings()
        ev, _ = mbs.ComputeODE2Eigenvalues(s, useAbsoluteValues=True)
        ev = np.sort(np.abs(np.asarray(ev, dtype=float)))
        return np.sqrt(ev)

    # ---------------------------------------------------------------- static
    def static_deflection(self, Mc: float) -> np.ndarray:
        """Static deflection q0..q3 [rad] of the fixed-end system (q0 = 0
        held) under a constant torque ``Mc`` on q3, from Exudyn's static
        solver."""
        SC, mbs, nodes = self._build("fixed-end", Mc=float(Mc), static=True)
        mbs.Assemble()
        s = self._settings()
        ok = mbs.SolveStatic(s)
        if not ok:
            raise RuntimeError("Exudyn static solver failed")
        return np.array([np.ravel(mbs.GetNodeOutput(
            n, exu.OutputVariableType.Coordinates))[0] for n in nodes])

    # -------------------------------------------------------------- dynamics
    def _run(self, system, solver, t_end, step_size, spectral_radius, **kw):
        if solver not in _SOLVERS:
            raise ValueError(f"solver must be one of {list(_SOLVERS)}")
        if step_size <= 0 or t_end <= 0:
            raise ValueError("t_end and step_size must be positive")
        nsteps = int(round(t_end / step_size))
        if abs(nsteps * step_size - t_end) > 1e-9 * max(1.0, t_end):
            raise ValueError("t_end must be an integer multiple of step_size")
        explicit = solver in _EXPLICIT
        t_start = time.perf_counter()
        SC, mbs, nodes = self._build(system, explicit=explicit, **kw)
        sensors = []
        for n in nodes:
            if n is None:
                sensors.append(None)
                continue
            sensors.append(tuple(
                mbs.AddSensor(eii.SensorNode(nodeNumber=n, storeInternal=True,
                                             writeToFile=False, fileName='',
                                             outputVariableType=ovt))
                for ovt in (exu.OutputVariableType.Coordinates,
                            exu.OutputVariableType.Coordinates_t)))
        mbs.Assemble()
        s = self._settings(solver, t_end, step_size, spectral_radius)
        ok = mbs.SolveDynamic(s, solverType=_SOLVERS[solver])
        if not ok:
            raise RuntimeError(f"Exudyn {solver} time integration failed")
        wall = time.perf_counter() - t_start

        tt = None
        q = qd = None
        for k, sn in enumerate(sensors):
            if sn is None:
                continue
            dq = np.asarray(mbs.GetSensorStoredData(sn[0]))
            dv = np.asarray(mbs.GetSensorStoredData(sn[1]))
            if tt is None:
                tt = dq[:, 0].copy()
                q = np.empty((len(tt), 4))
                qd = np.empty((len(tt), 4))
            q[:, k] = dq[:, 1]
            qd[:, k] = dv[:, 1]
        if sensors[0] is None:      # rotor not integrated (explicit fixed end)
            rm = kw["rotor_motion"]
            for j, tj in enumerate(tt):
                phi, w, _ = rm(float(tj))
                q[j, 0], qd[j, 0] = phi, w
        return _response(system, tt, q, qd, wall, solver, step_size)

    def simulate_fixed_end(self, rotor_motion, Mc, t_end, step_size,
                           solver="generalized-alpha", q_init=None,
                           qdot_init=None, *, spectral_radius: float = 0.8
                           ) -> TimeResponse:
        """Fixed-end system: rotor motion prescribed by
        ``rotor_motion(t) -> (phi0, w0, eps0)`` [rad, rad/s, rad/s^2]; drag
        torque ``Mc(t)`` [N m] on q3 (a constant number is accepted too).
        q_init[0]/qdot_init[0] are replaced by ``rotor_motion(0)``.

        ``eps0`` is not needed by the model (Exudyn differentiates the
        prescribed angle itself); it is part of the callable's signature for
        compatibility with the rest of the package.  With index-3
        generalized-alpha (rho_inf < 1) the recorded rotor *velocity* shows a
        small decaying start-up oscillation (1e-6 rad/s for the paper preset
        at h = 1e-5); positions satisfy the constraint to round-off."""
        return self._run("fixed-end", solver, t_end, step_size,
                         spectral_radius, rotor_motion=rotor_motion, Mc=Mc,
                         q_init=q_init, qdot_init=qdot_init)

    def simulate_free(self, M0, Mc, t_end, step_size,
                      solver="generalized-alpha", q_init=None, qdot_init=None,
                      *, spectral_radius: float = 0.8) -> TimeResponse:
        """Torque-driven free system: ``M0(t)`` on q0, ``Mc(t)`` on q3 [N m]
        (constants accepted)."""
        return self._run("free", solver, t_end, step_size, spectral_radius,
                         M0=M0, Mc=Mc, q_init=q_init, qdot_init=qdot_init)
