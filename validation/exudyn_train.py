"""Independent Exudyn model of any gear train from its TOML file.

The generalization of :mod:`.exudyn_model` (the paper's four masses) to ``N+1`` bodies and any
sequence of shafts and meshes.  Nothing reduced enters: every body is a ``Node1D`` (its absolute
angle ``q_s`` about its own axis) with an ``ObjectRotationalMass1D`` of its PHYSICAL inertia, and
Exudyn assembles mass, stiffness and damping itself.

* shaft ``s-1 -> s``: ``ObjectConnectorCoordinateSpringDamper`` between the two angles, torque
  ``c (q_s - q_{s-1}) + b (q_s' - q_{s-1}')``;
* mesh ``s-1 -> s``: ``ObjectConnectorCoordinateSpringDamperExt`` with ``factor0 = rb_in``,
  ``factor1 = rb_out``: deflection along the line of action ``rb_out q_s - rb_in q_{s-1}`` (eq 2,
  the paper's sign convention), friction off (as in :mod:`.exudyn_model`, whose quirk note applies:
  connector Jacobians by numerical differentiation); ``mesh="generic-ode2"`` uses an
  ``ObjectGenericODE2`` with ``c g g^T``, ``g = (-rb_in, rb_out)`` instead;
* free system: ``LoadCoordinate`` torques ``M0`` on body 0 and ``Mc`` on the last body;
* fixed end: ``ObjectConnectorCoordinate`` ground - body 0 with ``offsetUserFunction`` = the
  prescribed angle (implicit solvers only: generalized-alpha, trapezoidal).

Settings (silence, constant steps, Newton tolerance) are :class:`.exudyn_model.ExudynGearTrain`'s.
"""
from __future__ import annotations

import time
from typing import Callable, Optional, Union

import numpy as np

from ..params import GearTrain
from ..timeresp import TimeResponse
from .exudyn_model import _SOLVERS, ExudynGearTrain, eii, exu

__all__ = ["ExudynTrain"]

Scalar = Union[float, Callable[[float], float]]


class ExudynTrain:
    """A physical train (:class:`~torsionchain.params.GearTrain`) in Exudyn; see the module docstring."""

    def __init__(self, train: GearTrain, *, mesh: str = "spring-damper-ext", names=None):
        if mesh not in ("spring-damper-ext", "generic-ode2"):
            raise ValueError("mesh must be 'spring-damper-ext' or 'generic-ode2'")
        self.train, self.mesh = train, mesh
        self.J = np.asarray(train.inertias, float)
        self.n = train.n_bodies
        self.labels = tuple(names.bodies) if names is not None else tuple(f"b{s}" for s in range(self.n))

    @classmethod
    def from_file(cls, toml_path, **kw) -> "ExudynTrain":
        from ..fmu.train_config import read_train_file  # noqa: PLC0415

        tf = read_train_file(toml_path)
        return cls(tf.train, names=tf.names, **kw)

    def with_train(self, train: GearTrain) -> "ExudynTrain":
        return ExudynTrain(train, mesh=self.mesh)

    def _settings(self, solver=None, t_end=1.0, step_size=1e-3, spectral_radius=0.8):
        return ExudynGearTrain._settings(self, solver, t_end, step_size, spectral_radius)

    # ------------------------------------------------------------------ build
    def _build(self, system: str, *, rotor_motion=None, M0: Optional[Scalar] = None, Mc: Optional[Scalar] = None,
               q_init=None, qdot_init=None, static: bool = False):
        n = self.n
        q0 = np.zeros(n) if q_init is None else np.asarray(q_init, float).copy()
        w0 = np.zeros(n) if qdot_init is None else np.asarray(qdot_init, float).copy()
        fixed = system == "fixed-end"
        if fixed:
            phi, w, _ = rotor_motion(0.0) if rotor_motion is not None else (0.0, 0.0, 0.0)
            q0[0], w0[0] = float(phi), float(w)
        SC = exu.SystemContainer()
        mbs = SC.AddSystem()
        nGround = mbs.AddNode(eii.NodePointGround(referenceCoordinates=[0, 0, 0]))
        mGround = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=nGround, coordinate=0))
        nodes, markers = [], []
        for s in range(n):
            nk = mbs.AddNode(eii.Node1D(referenceCoordinates=[0.0], initialCoordinates=[q0[s]],
                                        initialVelocities=[w0[s]]))
            mbs.AddObject(eii.ObjectRotationalMass1D(nodeNumber=nk, inertia=float(self.J[s])))
            nodes.append(nk)
            markers.append(mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=nk, coordinate=0)))
        for s, lk in enumerate(self.train.links, start=1):
            self._add_link(mbs, lk, markers[s - 1], markers[s], nodes[s - 1], nodes[s])
        if fixed:
            kw = {}
            if rotor_motion is not None and not static:
                kw = dict(offsetUserFunction=lambda mbs_, t, i, off: float(rotor_motion(t)[0]),
                          offsetUserFunction_t=lambda mbs_, t, i, off: float(rotor_motion(t)[1]))
            mbs.AddObject(eii.ObjectConnectorCoordinate(markerNumbers=[mGround, markers[0]], offset=0.0, **kw))
        for s, M in ((0, M0), (n - 1, Mc)):
            if M is None:
                continue
            if callable(M):
                mbs.AddLoad(eii.LoadCoordinate(markerNumber=markers[s], load=0.0,
                                               loadUserFunction=lambda mbs_, t, load, f=M: float(f(t))))
            else:
                mbs.AddLoad(eii.LoadCoordinate(markerNumber=markers[s], load=float(M)))
        return SC, mbs, nodes

    def _add_link(self, mbs, lk, m_in, m_out, n_in, n_out):
        if lk.kind == "shaft":
            mbs.AddObject(eii.ObjectConnectorCoordinateSpringDamper(
                markerNumbers=[m_in, m_out], stiffness=float(lk.stiffness), damping=float(lk.damping)))
        elif self.mesh == "spring-damper-ext":
            mbs.AddObject(eii.ObjectConnectorCoordinateSpringDamperExt(
                markerNumbers=[m_in, m_out], stiffness=float(lk.stiffness), damping=float(lk.damping),
                factor0=float(lk.rb_in), factor1=float(lk.rb_out), frictionProportionalZone=1e-3))
        else:
            g = np.array([-lk.rb_in, lk.rb_out])
            G = np.outer(g, g)
            mbs.AddObject(eii.ObjectGenericODE2(nodeNumbers=[n_in, n_out], massMatrix=np.zeros((2, 2)),
                                                stiffnessMatrix=lk.stiffness * G, dampingMatrix=lk.damping * G))

    # ------------------------------------------------------------------ analyses
    def natural_frequencies(self, system: str = "fixed-end") -> np.ndarray:
        """Undamped natural frequencies [rad/s], ascending (Exudyn's ``ComputeODE2Eigenvalues``)."""
        SC, mbs, _ = self._build(system)
        mbs.Assemble()
        ev, _ = mbs.ComputeODE2Eigenvalues(self._settings(), useAbsoluteValues=True)
        return np.sqrt(np.sort(np.abs(np.asarray(ev, float))))

    def static_deflection(self, Mc: float) -> np.ndarray:
        """Static angles ``q_0..q_N`` of the fixed-end system (``q_0 = 0``) under ``Mc`` on the last body."""
        SC, mbs, nodes = self._build("fixed-end", Mc=float(Mc), static=True)
        mbs.Assemble()
        if not mbs.SolveStatic(self._settings()):
            raise RuntimeError("Exudyn static solver failed")
        return np.array([np.ravel(mbs.GetNodeOutput(n, exu.OutputVariableType.Coordinates))[0] for n in nodes])

    def _run(self, system, solver, t_end, step_size, spectral_radius=0.8, **kw) -> TimeResponse:
        if solver not in _SOLVERS or solver == "RK44":
            raise ValueError("solver must be 'generalized-alpha' or 'trapezoidal'")
        nsteps = int(round(t_end / step_size))
        if abs(nsteps * step_size - t_end) > 1e-9 * max(1.0, t_end):
            raise ValueError("t_end must be an integer multiple of step_size")
        t0 = time.perf_counter()
        SC, mbs, nodes = self._build(system, **kw)
        sens = [tuple(mbs.AddSensor(eii.SensorNode(nodeNumber=nd, storeInternal=True, writeToFile=False,
                                                   fileName="", outputVariableType=ovt))
                      for ovt in (exu.OutputVariableType.Coordinates, exu.OutputVariableType.Coordinates_t))
                for nd in nodes]
        mbs.Assemble()
        if not mbs.SolveDynamic(self._settings(solver, t_end, step_size, spectral_radius),
                                solverType=_SOLVERS[solver]):
            raise RuntimeError(f"Exudyn {solver} time integration failed")
        wall = time.perf_counter() - t0
        data = [(np.asarray(mbs.GetSensorStoredData(a)), np.asarray(mbs.GetSensorStoredData(b))) for a, b in sens]
        tt = data[0][0][:, 0].copy()
        q = np.column_stack([d[0][:, 1] for d in data])
        qd = np.column_stack([d[1][:, 1] for d in data])
        labels = tuple(f"q_{b}" for b in self.labels) + tuple(f"w_{b}" for b in self.labels)
        return TimeResponse(tt, states=np.hstack([q, qd]), state_labels=labels, title=f"Exudyn {system} train",
                            info=dict(wall_s=wall, solver=solver, step_size=float(step_size)))

    def simulate_fixed_end(self, rotor_motion, Mc, t_end, step_size, solver="trapezoidal", q_init=None,
                           qdot_init=None, *, spectral_radius: float = 0.8) -> TimeResponse:
        """Body 0 moved by ``rotor_motion(t) -> (phi0, w0, eps0)``; ``Mc(t)`` [N m] on the last body."""
        return self._run("fixed-end", solver, t_end, step_size, spectral_radius, rotor_motion=rotor_motion,
                         Mc=Mc, q_init=q_init, qdot_init=qdot_init)

    def simulate_free(self, M0, Mc, t_end, step_size, solver="trapezoidal", q_init=None, qdot_init=None,
                      *, spectral_radius: float = 0.8) -> TimeResponse:
        """Torque-driven free chain: ``M0(t)`` on body 0, ``Mc(t)`` on the last body [N m]."""
        return self._run("free", solver, t_end, step_size, spectral_radius, M0=M0, Mc=Mc, q_init=q_init,
                         qdot_init=qdot_init)
