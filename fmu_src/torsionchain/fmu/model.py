"""The runtime model behind the two FMUs, free of pythonfmu (numpy and the bundled core only).

:class:`TorqueModel` (FMU ``GearTrainTorque``) is the free, torque-driven chain of
eq 11; :class:`FixedEndModel` (FMU ``GearTrainFixedEnd``) is the chain with a
prescribed rotor motion, eq 13.  Both are stepped with
:class:`torsionchain.stepper.ExactStepper` under a zero-order hold: the input
values set before ``doStep(t, h)`` are held over ``[t, t+h]`` and the state at
``t+h`` is exact (matrix exponential) for any ``h``.  Piecewise-constant inputs
that switch on the communication grid are therefore reproduced exactly.

State coordinates
-----------------
* Torque model: ``y = (phi0, theta1..3, w0, dtheta1..3)`` with ``theta_s = phi_s - phi0``
  (motor axis).  Stepping the deformations directly, instead of the absolute
  angles ``phi_s``, keeps their full relative precision after the rotor has
  turned through many radians (``phi_s - phi0`` of two large numbers would not).
* Fixed-end model: ``x = (theta1..3, dtheta1..3)`` (eq 13).

Each model keeps *all* of its state in plain attributes (parameters, held inputs,
lifecycle phase, time, state vector and the step sizes of the discretization
cache); :meth:`snapshot` / :meth:`restore` and :meth:`to_bytes` /
:meth:`from_bytes` round-trip it bit for bit (floats as ``float.hex``).

Long steps
----------
A step with ``h |lambda|_max > LONG_STEP_WH`` is taken in the split form of
:meth:`_Model._long_step` (static deflection plus the decaying transient, the rigid-body motion
in closed form): exact at any ``h`` for a damped chain, where the augmented exponential lost
~1e-12 h relative.  A step whose undecayed modes have a phase undetermined in float64 beyond
:data:`PHASE_TOL` is refused (fmi2Discard, with a message), never answered wrong with fmi2OK.

Backlash and friction
---------------------
With any link parameter nonzero (:mod:`.links`: the names, :class:`~torsionchain.fmu.links.LinkedChain`:
the stepping) ``_advance`` takes the exact piecewise step of :mod:`torsionchain.nonlinear` and
leaves the new mode pending until :meth:`ModelBase.step` accepts the state (``_commit``); the
outputs the links change (link loads, the fixed end's ``M0``, the modes) are overlaid on the
linear ones.  :class:`_PrescribedRotor` carries the fixed end's rotor, integrated from ``eps0``.

This module is long because the two models, their variable tables and the private ``_Model``
base with the exact long-step form and the links' hooks are one class hierarchy; split apart,
each part would be read only with the others.
"""
from __future__ import annotations

import math
from abc import abstractmethod

import numpy as np

from ..chain import Chain
from ..linalg import expm
from ..params import FOUR_MASS_DAMPING_KEYS, FOUR_MASS_KEYS, GearTrain, ParameterError, check_finite
from ..presets import PAPER_PHYSICAL
from ..stepper import ExactStepper
from .lifecycle import RUNTIME_ID, ModelBase, StateError, probe_dependencies
from .links import FOUR_MASS_LINKS, LINK_PARAMETERS, MODE_OUTPUTS, LinkedChain
from .variables import TINY, UNITS, Var

__all__ = ["Var", "UNITS", "TINY", "StateError", "TorqueModel", "FixedEndModel", "MODELS",
           "RUNTIME_ID", "dependencies"]

#: relative tolerance for reusing a cached discretization (masters' step sizes differ in the last bits)
STEP_RTOL = 1e-10
#: a step with ``h |lambda|_max`` above this (a thousand radians of the fastest mode) is taken in
#: the split form :meth:`_Model._long_step`, exact at any ``h`` (one huge step toward the static deflection)
LONG_STEP_WH = 1e3
#: largest accepted float64 phase uncertainty ``|lambda| h eps exp(Re(lambda) h)`` of a mode: the
#: master's ``h`` is itself known to one ulp, so a longer step of an undecayed mode is undetermined
PHASE_TOL = 1e-4


# --------------------------------------------------------------------------- variables
_BODY = {0: "the engine rotor (body 0)", 1: "gear 1, the driving gear (body 1)",
         2: "gear 2, the driven gear (body 2)", 3: "the actuating element (body 3)"}

#: unit, quantity and description of each four-mass parameter (:data:`~torsionchain.params.FOUR_MASS_KEYS`)
_TRAIN_META = {
    "J0": ("kg.m2", "MomentOfInertia",
           "Moment of inertia of the engine rotor (body 0) about its axis; must be > 0"),
    "J1": ("kg.m2", "MomentOfInertia",
           "Moment of inertia of gear 1 (driving gear, on the motor axis); must be > 0"),
    "J2": ("kg.m2", "MomentOfInertia",
           "Moment of inertia of gear 2 (driven gear) about its own axis; must be > 0"),
    "J3": ("kg.m2", "MomentOfInertia",
           "Moment of inertia of the actuating element about its own axis; must be > 0"),
    "c01": ("N.m/rad", "RotationalSpringConstant",
            "Torsional stiffness of the shaft rotor - gear 1 (link 0-1); must be > 0"),
    "c12": ("N/m", "TranslationalSpringConstant",
            "Mesh stiffness of the gear pair 1-2 along the line of action (link 1-2); must be > 0"),
    "c23": ("N.m/rad", "RotationalSpringConstant",
            "Torsional stiffness of the shaft gear 2 - actuating element (link 2-3); must be > 0"),
    "b01": ("N.m.s/rad", "RotationalDampingConstant",
            "Viscous damping of the shaft rotor - gear 1 (link 0-1); must be >= 0"),
    "b12": ("N.s/m", "TranslationalDampingConstant",
            "Viscous mesh damping of the gear pair 1-2 along the line of action; must be >= 0"),
    "b23": ("N.m.s/rad", "RotationalDampingConstant",
            "Viscous damping of the shaft gear 2 - actuating element (link 2-3); must be >= 0"),
    "rb1": ("m", "Length", "Base-circle radius of gear 1 (driving); gear ratio i12 = rb2/rb1; must be > 0"),
    "rb2": ("m", "Length", "Base-circle radius of gear 2 (driven); gear ratio i12 = rb2/rb1; must be > 0"),
}
#: the C role and index (body or link) of each four-mass parameter
_TRAIN_ROLE = {"J0": ("TC_R_P_J", 0), "J1": ("TC_R_P_J", 1), "J2": ("TC_R_P_J", 2), "J3": ("TC_R_P_J", 3),
               "c01": ("TC_R_P_C", 0), "c12": ("TC_R_P_C", 1), "c23": ("TC_R_P_C", 2),
               "b01": ("TC_R_P_B", 0), "b12": ("TC_R_P_B", 1), "b23": ("TC_R_P_B", 2),
               "rb1": ("TC_R_P_RBIN", 1), "rb2": ("TC_R_P_RBOUT", 1)}
#: the twelve train parameters, start values the paper's (presets.PAPER_PHYSICAL); ``min`` 0 for
#: the dampings, the smallest positive double for the others (which must be > 0)
TRAIN_PARAMETERS = tuple(
    Var(k, "parameter", *_TRAIN_META[k], PAPER_PHYSICAL[k], 0.0 if k in FOUR_MASS_DAMPING_KEYS else TINY,
        role=_TRAIN_ROLE[k][0], index=_TRAIN_ROLE[k][1])
    for k in FOUR_MASS_KEYS)
TRAIN_NAMES = FOUR_MASS_KEYS


def _deformation_starts(fixed: bool):
    """``theta<s>_start``, ``dtheta<s>_start``; index: the state entry each initializes (torque model
    ``(phi0, theta1..3, w0, dtheta1..3)``, fixed end ``(theta1..3, dtheta1..3)``)."""
    out = []
    for s in (1, 2, 3):
        out.append(Var(f"theta{s}_start", "parameter", "rad", "Angle",
                       f"Initial deformation theta{s} = phi{s} - phi0 of {_BODY[s]} relative to the "
                       "rotor, on the motor axis", 0.0, role="TC_R_P_X0", index=s - 1 if fixed else s))
    for s in (1, 2, 3):
        out.append(Var(f"dtheta{s}_start", "parameter", "rad/s", "AngularVelocity",
                       f"Initial deformation rate d(theta{s})/dt on the motor axis", 0.0, role="TC_R_P_X0",
                       index=2 + s if fixed else 4 + s))
    return tuple(out)


_MC = Var("Mc", "input", "N.m", "Torque",
          "External torque on the actuating element (body 3) in its own axis; positive along positive "
          "q3 (virtual work, eq 9), so a drag on a forward-turning element is negative; generalized "
          "torque on the motor axis M3 = Mc/i12. Held constant over each communication step", 0.0,
          role="TC_R_IN_MLAST")

_ABS_ANGLES = tuple(
    Var(f"q{s}", "output", "rad", "Angle",
        f"Absolute rotation angle of {_BODY[s]} in its own axis (q{s} = phi{s}/i_0{s})",
        display_unit="deg", role="TC_R_O_Q", index=s) for s in range(4))
_DEFORMATIONS = tuple(
    Var(f"theta{s}", "output", "rad", "Angle",
        f"Deformation coordinate theta{s} = phi{s} - phi0 of {_BODY[s]}, on the motor axis (eq 12)",
        role="TC_R_O_TH", index=s) for s in (1, 2, 3))
_DEFORMATION_RATES = tuple(
    Var(f"dtheta{s}", "output", "rad/s", "AngularVelocity",
        f"Deformation rate d(theta{s})/dt on the motor axis", role="TC_R_O_DTH", index=s) for s in (1, 2, 3))
_LINK_LOADS = (
    Var("T01", "output", "N.m", "Torque",
        "Load of the shaft rotor - gear 1 (elastic + damping), T01 = c01 (q1 - q0) + b01 (w1 - w0), "
        "i.e. stiffness times the deformation theta01 of eq 2; negative while the rotor drives "
        "the train forward", role="TC_R_O_LOAD", index=0),
    Var("F12", "output", "N", "Force",
        "Mesh force of the gear pair 1-2 along the line of action (elastic + damping), "
        "F12 = c12 (rb2 q2 - rb1 q1) + b12 (rb2 w2 - rb1 w1) (deformation theta12 of eq 2); "
        "negative while gear 1 drives gear 2 forward", role="TC_R_O_LOAD", index=1),
    Var("T23", "output", "N.m", "Torque",
        "Load of the shaft gear 2 - actuating element (elastic + damping), "
        "T23 = c23 (q3 - q2) + b23 (w3 - w2) (deformation theta23 of eq 2); in static equilibrium "
        "T23 = Mc", role="TC_R_O_LOAD", index=2),
)
_ERRORS = (
    Var("err3", "output", "rad", "Angle",
        "Dynamic error of the actuating element against its program motion, in its own axis: "
        "err3 = q3 - q0/i12 (= theta3/i12)", role="TC_R_O_ERR"),
    Var("err3_motor", "output", "rad", "Angle",
        "Dynamic error of the actuating element on the motor axis: err3_motor = theta3 = phi3 - phi0",
        role="TC_R_O_ERRM"),
)


# --------------------------------------------------------------------------- models
class _FreeDeformationSystem:
    """The free chain of eq 11, ``M phi'' + B phi' + K phi = F u`` (:class:`~torsionchain.chain.FreeSystem`),
    in the coordinates ``y = (phi0, theta1..N)``, ``theta_s = phi_s - phi0``: ``phi = T y`` with
    ``T = [[1, 0], [1, I]]``.

    The first-order matrices are ``T^-1 A T`` and ``T^-1 B``, written out from the structure so
    that nothing is rounded that need not be: ``K T`` and ``B T`` have an exactly zero first column
    (the rigid-body mode ``K 1 = B 1 = 0`` of a free chain), so ``phi0`` and ``w0`` enter nothing and
    rounding in a large ``phi0`` never leaks into theta; ``T^-1`` subtracts the rotor's row from the
    others (``theta_s'' = phi_s'' - phi0''``).
    """

    def __init__(self, chain: Chain):
        free = chain.free()
        N = chain.n_bodies
        minv = 1.0 / np.diag(free.M)
        # y'' = T^-1 M^-1 (-K T y - B T y' + F u); K T = [0 | K[:, 1:]], B T = [0 | B[:, 1:]]
        Kd, Bd = minv[:, None] * free.K[:, 1:], minv[:, None] * free.B[:, 1:]
        Fd = minv[:, None] * free.F
        A = np.zeros((2 * N, 2 * N))
        A[:N, N:] = np.eye(N)
        A[N, 1:N] = -Kd[0]
        A[N, N + 1:] = -Bd[0]
        A[N + 1:, 1:N] = -Kd[1:] + Kd[0]
        A[N + 1:, N + 1:] = -Bd[1:] + Bd[0]
        Bu = np.zeros((2 * N, free.F.shape[1]))
        Bu[N] = Fd[0]
        Bu[N + 1:] = Fd[1:] - Fd[0]
        self.A, self.Bu = A, Bu
        self.n_dof = N

    def state_space(self):
        return self.A, self.Bu


def _scaled_expm(A, h):
    """``exp(A h)`` of a second-order system ``[x, x']``, computed with the velocities scaled by the
    fastest stiffness rate ``w`` (``z = (x, x'/w)``: the blocks of ``A`` balanced, as in
    :func:`torsionchain.stepper.discretize`)."""
    n = A.shape[0] // 2
    stiff = np.abs(np.diag(A[n:, :n]))
    w = float(np.sqrt(stiff.max())) if stiff.size and stiff.max() > 0 else 1.0
    w = w if np.isfinite(w) and w > 0 else 1.0
    sc = np.concatenate([np.ones(n), np.full(n, 1.0 / w)])
    E = expm((sc[:, None] * A / sc[None, :]) * h)
    return E / sc[:, None] * sc[None, :]


def _cache_keys(stepper) -> list:
    """The step sizes an ExactStepper has cached, in insertion order (which decides future reuse)."""
    public = getattr(stepper, "cache_keys", None)
    keys = public() if callable(public) else stepper._cache.keys()  # noqa: SLF001
    return [float(k) for k in keys]


def _same_chain(a, b) -> bool:
    """Two chains with bit-identical coefficients (everything the outputs and the stepper use)."""
    return all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("J", "c", "b", "ratio", "link_factor"))


class _Model(ModelBase):
    """The gear-train models; subclasses define the variables, the system and the outputs."""

    STARTS: tuple = ()
    STATE_FORMAT = "torsionchain-fmu-state"
    MAGIC = b"TCFMUST1"
    SET_CALL = "fmi2SetReal"
    EXTRA_STATE_LISTS = ("h_cache", "mode")
    #: the link parameters (backlash, friction: :mod:`.links`), after the rest, and their names
    #: (:class:`~torsionchain.fmu.links.LinkNames`; ``None``: a model without links)
    LINK_PARAMETERS: tuple = ()
    LINKS = None
    #: the nonlinear chain's system (:class:`~torsionchain.nonlinear.NonlinearChain`)
    LINK_SYSTEM = ""

    @classmethod
    def parameters(cls) -> tuple:
        return TRAIN_PARAMETERS + cls.STARTS + cls.LINK_PARAMETERS

    #: the inputs the outputs depend on directly (besides the state), in the order ``_outputs`` takes them
    OUTPUT_INPUTS: tuple = ()

    #: indices of the rigid-body state (torque model: ``phi0, w0``); the rest is the deformation
    RIGID: tuple = ()

    def __init__(self):
        super().__init__()
        self._chain = None
        self._stepper = None
        self._output_map = None
        self._long = None             # (A_dd, eigenvalues, ...) of the split long step, per system
        self._linked = None           # the LinkedChain (backlash, friction), None: the linear chain
        self._mode = ()               # its mode (contact01, mesh, contact23, friction); () linear
        self._pending = None          # (x on the chain's coordinates, mode, events) of the step being taken
        #: the mode outputs of the linear chain (every link in contact, nothing stuck)
        self._linear_modes = self.LINKS.linear_outputs() if self.LINKS is not None else None

    # ------------------------------------------------------------------ build
    @classmethod
    def _build(cls, values):
        """Validate the parameters; return ``(chain, system, x0)``.  Raises ParameterError."""
        train = GearTrain.four_mass(**{k: values[k] for k in TRAIN_NAMES})
        chain = Chain.from_train(train)
        for v in cls.STARTS:
            check_finite(v.name, values[v.name])
        system = cls._system(chain)
        A, Bu = system.state_space()
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(Bu))):
            raise ParameterError("J0..J3, c01..c23, b01..b23", dict(J=chain.J.tolist(), c=chain.c.tolist()),
                                 "the reduced chain has non-finite coefficients (stiffness/inertia overflow)")
        return chain, system, cls._initial_state(values)

    @classmethod
    def _assemble(cls, values):
        chain, system, x0 = cls._build(values)
        linked = LinkedChain.from_values(chain, values, cls.LINK_SYSTEM, cls.LINKS) if cls.LINKS else None
        return (chain, system, linked), x0

    @staticmethod
    def _source(built):
        return built[0], built[2]

    def _attach(self, built, s=None):
        """Install ``(chain, system)``; a restored snapshot's step sizes are discretized again."""
        if built is None:
            self._chain = self._stepper = self._linked = None
            self._mode = ()
            return
        chain, system, self._linked = built
        self._mode = () if s is None else tuple(int(m) for m in s["mode"])
        old_chain, old = self._chain, self._stepper
        if old_chain is not None and _same_chain(old_chain, chain):
            chain = old_chain            # a rollback keeps the output map (it is keyed on the chain)
        self._chain = chain
        self._stepper = ExactStepper(system, hold="zoh", rtol=STEP_RTOL)
        # a restored snapshot: the same keys in the same order give the same discretizations
        # (the live ones are reused where the system is the same: a rollback costs no expm)
        self._stepper.adopt(old, s["h_cache"] if s is not None else ())

    def _live(self):
        return None if self._chain is None else (self._chain, self._linked)

    def exit_initialization(self) -> list:
        msgs = super().exit_initialization()
        if self._linked is not None and self.phase == "step":
            self._mode = self._linked.initial_mode(self._link_state(self.x), self._input_vector())
        return msgs

    # ------------------------------------------------------------------ variable access
    def set(self, name: str, value) -> list:
        """As :meth:`ModelBase.set`, the value made a float first (even for an unknown name)."""
        return super().set(name, float(value))

    # ------------------------------------------------------------------ stepping / outputs
    def _advance(self, t, h):
        u = self._input_vector()
        if self._linked is not None:                  # backlash, friction: exact pieces, events
            self._pending = self._linked.step(self._link_state(self.x), self._mode, u, h, t)
            return self._from_link_state(self._pending[0])
        if h * self._long["rho"] > LONG_STEP_WH:       # (_refuse_step has built _long)
            return self._long_step(u, h)
        return self._stepper.step(self.x, u, u, h)

    def _commit(self) -> list:
        if self._pending is None:
            return []
        _, self._mode, events = self._pending
        self._pending = None
        return [self._linked.event_message(e) for e in events]

    def _link_state(self, x):
        """The nonlinear chain's state ``(phi0, theta1..3, w0, dtheta1..3)`` from the FMU's."""
        return np.asarray(x, float)

    def _from_link_state(self, x):
        return x

    def _long_data(self) -> dict:
        """The deformation subsystem ``z' = A_dd z + B_d u`` (autonomous: the rigid-body state
        enters nothing) and its eigenvalues, once per system."""
        st = self._stepper
        if self._long is None or self._long["stepper"] is not st:
            A, Bu = st.A, st.Bu
            R = list(self.RIGID)
            D = [k for k in range(A.shape[0]) if k not in R]
            Add = A[np.ix_(D, D)]
            with np.errstate(all="ignore"):
                lam = np.linalg.eigvals(Add)
            self._long = {"stepper": st, "D": D, "R": R, "A": Add, "B": Bu[D], "lam": lam,
                          "rho": float(np.max(np.abs(lam))) if lam.size else 0.0,
                          "a": A[R[1], D] if R else None, "b": Bu[R[1]] if R else None, "verdicts": {}}
        return self._long

    def _refuse_step(self, t, h):
        """Why a step of ``h`` cannot be exact in float64 (``None``: it can).  A mode that has not
        decayed after ``h`` has a phase ``|lambda| h`` known to ``|lambda| h eps`` only (``h``
        itself is a double): beyond :data:`PHASE_TOL` the result is undetermined."""
        why = self._linked.refusal(h) if self._linked is not None else None
        if why is not None:
            return why
        L = self._long_data()
        seen = L["verdicts"]
        if h in seen:                         # masters repeat their step sizes: decide once each
            return seen[h]
        if len(seen) > 64:
            seen.clear()
        seen[h] = why = self._phase_verdict(L["lam"], h)
        return why

    @staticmethod
    def _phase_verdict(lam, h):
        if not lam.size:
            return None
        with np.errstate(all="ignore"):
            unc = np.abs(lam) * h * np.finfo(float).eps * np.exp(np.minimum(lam.real * h, 0.0))
        k = int(np.argmax(unc))
        if unc[k] <= PHASE_TOL:
            return None
        return (f"communication step h = {h!r} s is too long for this chain: its mode lambda = "
                f"{lam[k].real:.6g}{lam[k].imag:+.6g}j 1/s has not decayed and its phase |lambda| h is "
                f"undetermined to {unc[k]:.3g} in float64 (accepted: {PHASE_TOL:g}; steps up to "
                f"{PHASE_TOL / (abs(lam[k]) * np.finfo(float).eps):.3g} s are); step discarded, state unchanged")

    def _long_step(self, u, h):
        """A step exact at any ``h``: the deformation relaxes towards its static
        value ``z_s = -A_dd^-1 B_d u``, ``z(h) = z_s + Phi (z - z_s)`` with ``Phi = exp(A_dd h)``;
        the rigid-body state (torque model) integrates ``w0' = g + a (z - z_s)`` in closed form with
        ``I1 = A_dd^-1 (Phi - I)``, ``I2 = A_dd^-1 (I1 - h I)``.  No term grows with ``h`` but the
        rigid motion itself (the augmented exponential's integral loses ~1e-12 h relative)."""
        L = self._long_data()
        A, D, R = L["A"], L["D"], L["R"]
        x = np.array(self.x, dtype=float)
        z = x[D]
        with np.errstate(all="ignore"):
            zs = -np.linalg.solve(A, L["B"] @ u)
            e = z - zs
            # every mode decayed below the smallest double: Phi is exactly 0 (and A h may overflow)
            Phi = np.zeros_like(A) if np.max(L["lam"].real) * h < -800.0 else _scaled_expm(A, h)
            out = np.empty_like(x)
            out[D] = zs + Phi @ e
            if R:
                I1e = np.linalg.solve(A, Phi @ e - e)
                I2e = np.linalg.solve(A, I1e - h * e)
                g = float(L["a"] @ zs + L["b"] @ u)
                phi0, w0 = x[R[0]], x[R[1]]
                out[R[1]] = w0 + g * h + float(L["a"] @ I1e)
                out[R[0]] = phi0 + w0 * h + 0.5 * g * h * h + float(L["a"] @ I2e)
        return out

    def _output_values(self, source, x) -> dict:
        chain, linked = source
        u = [self.values[n] for n in self.OUTPUT_INPUTS]
        if all(math.isfinite(v) for v in u):
            # every output is linear in the state and the inputs it uses: one matrix product
            # (a non-finite input would spread through the zero entries; it takes the direct path)
            if self._output_map is None or self._output_map[0] is not chain:
                self._output_map = (chain,) + self._linear_output_map(chain)
            _, names, O = self._output_map
            out = dict(zip(names, (O @ np.concatenate([x, u])).tolist()))
        else:
            with np.errstate(all="ignore"):
                out = {k: float(v) for k, v in self._outputs(chain, x, u).items()}
        if self.LINKS is None:
            return out
        if linked is None:
            out.update(self._linear_modes)
            return out
        return self._linked_outputs(chain, linked, x, out)

    def _linked_outputs(self, chain, linked, x, out) -> dict:
        """The outputs the links change: the link loads (0 in a gap, the gap offset in contact), the
        fixed-end drive torque ``M0`` (eq 13 with the link 0-1 torque), the mode."""
        try:
            u = self._input_vector(chain)
            xl = self._link_state(x)
            mode = self._mode if self.phase not in ("instantiated", "initialization") else \
                linked.initial_mode(xl, u)
            with np.errstate(all="ignore"):
                red = linked.link_torques(xl, mode, u)
        except (ValueError, FloatingPointError, np.linalg.LinAlgError):
            mode, red = linked.model.default_mode(), np.full(chain.n_links, math.nan)
        for s, name in enumerate(self.LINKS.loads):
            out[name] = float(red[s] / chain.link_factor[s])
        if "M0" in out and self.LINK_SYSTEM == "fixed-end":
            out["M0"] = float(chain.J[0] * self.values["eps0"] - red[0])
        out.update(linked.mode_outputs(mode))
        return out

    def _linear_output_map(self, chain):
        """``(names, O)`` with outputs = ``O @ [x, u]``: the columns are :meth:`_outputs` of unit vectors."""
        n_x, n_u = self.N_STATE, len(self.OUTPUT_INPUTS)
        cols, names = [], None
        for e in np.eye(n_x + n_u):
            out = self._outputs(chain, e[:n_x], list(e[n_x:]))
            names = names or list(out)
            cols.append([float(out[k]) for k in names])
        return names, np.array(cols).T

    @staticmethod
    def _link_outputs(chain, th, dth) -> dict:
        zero = np.zeros(1)
        loads = chain.link_forces(np.concatenate([zero, th]), np.concatenate([zero, dth]))
        i03 = chain.ratio[3]
        out = {f"theta{s}": th[s - 1] for s in (1, 2, 3)}
        out.update({f"dtheta{s}": dth[s - 1] for s in (1, 2, 3)})
        out.update(T01=loads[0], F12=loads[1], T23=loads[2], err3=th[2] / i03, err3_motor=th[2])
        return out

    # ------------------------------------------------------------------ state
    def _snapshot_extra(self) -> dict:
        return {"h_cache": _cache_keys(self._stepper) if self._stepper is not None else [],
                "mode": [float(m) for m in self._mode]}

    @classmethod
    def _check_extra_fields(cls, s) -> None:
        if not isinstance(s["h_cache"], list):
            raise StateError("bad step-size cache")
        if not isinstance(s["mode"], list):
            raise StateError("bad link mode")

    @classmethod
    def _check_state_values(cls, s) -> None:
        if not all(math.isfinite(v) and v > 0 for v in s["h_cache"]):
            raise StateError("bad step-size cache")
        names = cls.LINKS.parameters if cls.LINKS else ()
        nonlinear = any(s["values"].get(k, 0.0) != 0.0 for k in names) and s["phase"] in ("step", "terminated")
        if len(s["mode"]) != (len(cls.LINKS.gaps) + 1 if nonlinear else 0) or \
                not all(m in (-1.0, 0.0, 1.0) for m in s["mode"]):
            raise StateError(f"bad link mode {s['mode']} for these parameters")
        super()._check_state_values(s)

    # ------------------------------------------------------------------ to implement
    @staticmethod
    @abstractmethod
    def _system(chain):
        """The first-order system the stepper steps (``state_space() -> (A, Bu)``)."""

    @classmethod
    @abstractmethod
    def _initial_state(cls, values):
        """The state vector at the start time from the ``*_start`` parameters."""

    @abstractmethod
    def _input_vector(self):
        """The held input vector ``u`` of the system (generalized torques on the motor axis)."""

    @abstractmethod
    def _outputs(self, chain, x, u) -> dict:
        """``{name: value}`` of every output from the state ``x`` and the inputs ``u`` (OUTPUT_INPUTS)."""

    def _summary_head(self, chain) -> tuple:
        """``(prefix, name of the overall ratio)`` of :meth:`summary` (the train models say more)."""
        return "reduced chain ", "i12"

    def summary(self) -> str:
        ch = self._chain
        if ch is None:
            return f"{self.kind}: not initialized"
        head, ratio = self._summary_head(ch)
        f = lambda a: "[" + ", ".join(f"{v:.6g}" for v in a) + "]"  # noqa: E731
        return (f"{head}J* = {f(ch.J)} kg.m2, c* = {f(ch.c)} N.m/rad, "
                f"b* = {f(ch.b)} N.m.s/rad, {ratio} = {ch.ratio[-1]:.6g}; zero-order hold, exact steps")


class TorqueModel(_Model):
    """Free chain, torque-driven (eq 11).  Inputs ``M0``, ``Mc``; no direct feedthrough."""

    kind = "GearTrainTorque"
    N_STATE = 8
    LINK_PARAMETERS = LINK_PARAMETERS
    LINKS = FOUR_MASS_LINKS
    LATE_OUTPUTS = MODE_OUTPUTS
    LINK_SYSTEM = "free"
    RIGID = (0, 4)                      # phi0, w0
    STARTS = (
        Var("q0_start", "parameter", "rad", "Angle", "Initial rotor angle q0 = phi0", 0.0, role="TC_R_P_X0"),
        Var("w0_start", "parameter", "rad/s", "AngularVelocity", "Initial rotor speed w0", 0.0,
            role="TC_R_P_X0", index=4),
    ) + _deformation_starts(fixed=False)
    INPUTS = (
        Var("M0", "input", "N.m", "Torque",
            "Drive torque on the engine rotor (body 0), positive along positive q0. Held constant over "
            "each communication step", 0.0, role="TC_R_IN_M0"),
        _MC,
    )
    OUTPUTS = (
        _ABS_ANGLES
        + tuple(Var(f"w{s}", "output", "rad/s", "AngularVelocity",
                    f"Absolute angular speed of {_BODY[s]} in its own axis", display_unit="rev/min",
                    role="TC_R_O_W", index=s) for s in range(4))
        + tuple(Var(f"phi{s}", "output", "rad", "Angle",
                    f"Rotation angle of {_BODY[s]} reduced to the motor axis, phi{s} = i_0{s} q{s} (eq 1)",
                    role="TC_R_O_PHI", index=s) for s in range(4))
        + _DEFORMATIONS + _DEFORMATION_RATES + _LINK_LOADS + _ERRORS
    )

    @staticmethod
    def _system(chain):
        return _FreeDeformationSystem(chain)

    @classmethod
    def _initial_state(cls, v):
        return np.array([v["q0_start"], v["theta1_start"], v["theta2_start"], v["theta3_start"],
                         v["w0_start"], v["dtheta1_start"], v["dtheta2_start"], v["dtheta3_start"]])

    def _input_vector(self, chain=None):
        return np.array([self.values["M0"], self.values["Mc"] / (chain or self._chain).ratio[3]])

    def _outputs(self, chain, y, u) -> dict:
        phi0, th, w0, dth = y[0], y[1:4], y[4], y[5:8]
        phi = np.concatenate([[phi0], phi0 + th])
        phid = np.concatenate([[w0], w0 + dth])
        q, w = phi / chain.ratio, phid / chain.ratio
        out = {f"q{s}": q[s] for s in range(4)}
        out.update({f"w{s}": w[s] for s in range(4)})
        out.update({f"phi{s}": phi[s] for s in range(4)})
        out.update(self._link_outputs(chain, th, dth))
        return out


class _PrescribedRotor(_Model):
    """Base of the fixed-end models (four-mass and trains): the rotor angle and speed the links see,
    integrated from ``eps0`` and kept in the FMU state (empty, and unused, without links)."""

    EXTRA_STATE_LISTS = ("h_cache", "mode", "rotor")

    def __init__(self):
        super().__init__()
        self._rotor = ()              # with links: (phi0, w0) integrated from eps0

    def _link_state(self, x):
        """``(phi0, theta, w0, dtheta)``.  With links the rotor's angle and speed are integrated
        from the held ``eps0`` (exact), from the inputs ``phi0``, ``w0`` at initialization: the
        friction sees the last body's absolute speed ``w0 + dtheta_N``, which must be the
        same speed the deformations were driven with.  Before initialization: the inputs."""
        x = np.asarray(x, float)
        m = x.size // 2
        phi0, w0 = self._rotor if len(self._rotor) else (self.values["phi0"], self.values["w0"])
        return np.concatenate([[phi0], x[:m], [w0], x[m:]])

    def _from_link_state(self, x):
        m = x.size // 2
        return np.concatenate([x[1:m], x[m + 1:]])

    def _commit(self) -> list:
        if self._pending is not None:             # the rotor of the accepted step
            x = self._pending[0]
            self._rotor = (float(x[0]), float(x[x.size // 2]))
        return super()._commit()

    def exit_initialization(self) -> list:
        self._rotor = ()
        msgs = super().exit_initialization()
        if self._linked is not None and self.phase == "step":
            self._rotor = (float(self.values["phi0"]), float(self.values["w0"]))
        return msgs

    def _attach(self, built, s=None):
        super()._attach(built, s)
        self._rotor = tuple(s["rotor"]) if (s is not None and built is not None) else ()

    def _snapshot_extra(self) -> dict:
        return dict(super()._snapshot_extra(), rotor=[float(v) for v in self._rotor])

    @classmethod
    def _check_extra_fields(cls, s) -> None:
        super()._check_extra_fields(s)
        if not isinstance(s["rotor"], list) or len(s["rotor"]) != (2 if s["mode"] else 0):
            raise StateError("bad rotor state")

    @classmethod
    def _check_state_values(cls, s) -> None:
        if not all(math.isfinite(v) for v in s["rotor"]):
            raise StateError(f"rotor state holds non-finite values {s['rotor']}")
        super()._check_state_values(s)


class FixedEndModel(_PrescribedRotor):
    """Chain with prescribed rotor motion (eq 13).  Inputs ``phi0, w0, eps0, Mc``.

    The deformations are driven by ``eps0`` and ``Mc`` only; ``phi0`` and ``w0`` enter the absolute
    outputs (direct feedthrough), ``eps0`` also the drive torque ``M0`` (eq 13, second line).
    """

    kind = "GearTrainFixedEnd"
    N_STATE = 6
    LINK_PARAMETERS = LINK_PARAMETERS
    LINKS = FOUR_MASS_LINKS
    LATE_OUTPUTS = MODE_OUTPUTS
    LINK_SYSTEM = "fixed-end"
    STARTS = _deformation_starts(fixed=True)
    INPUTS = (
        Var("phi0", "input", "rad", "Angle",
            "Prescribed rotor angle phi0(t) = q0(t); enters only the absolute outputs (q, phi)", 0.0,
            role="TC_R_IN_PHI0"),
        Var("w0", "input", "rad/s", "AngularVelocity",
            "Prescribed rotor speed d(phi0)/dt; enters only the absolute speed outputs w1..w3", 0.0,
            role="TC_R_IN_W0"),
        Var("eps0", "input", "rad/s2", "AngularAcceleration",
            "Prescribed rotor acceleration d2(phi0)/dt2; drives the deformations (eq 13) and M0. Held "
            "constant over each communication step", 0.0, role="TC_R_IN_EPS0"),
        _MC,
    )
    OUTPUTS = (
        _DEFORMATIONS + _DEFORMATION_RATES
        + tuple(Var(f"phi{s}", "output", "rad", "Angle",
                    f"Rotation angle of {_BODY[s]} reduced to the motor axis, phi{s} = phi0 + theta{s}",
                    role="TC_R_O_PHI", index=s) for s in (1, 2, 3))
        + _ABS_ANGLES
        + tuple(Var(f"w{s}", "output", "rad/s", "AngularVelocity",
                    f"Absolute angular speed of {_BODY[s]} in its own axis, (w0 + dtheta{s})/i_0{s} "
                    "(the rotor speed w0 is the input)", display_unit="rev/min", role="TC_R_O_W", index=s)
                for s in (1, 2, 3))
        + _LINK_LOADS
        + (Var("M0", "output", "N.m", "Torque",
               "Drive torque the prescribed motion needs, M0 = J0 eps0 - b1 dtheta1 - c1 theta1 "
               "(eq 13, second line); direct feedthrough from eps0", role="TC_R_O_M0"),)
        + _ERRORS
    )

    @staticmethod
    def _system(chain):
        return chain.fixed_end()

    @classmethod
    def _initial_state(cls, v):
        return np.array([v["theta1_start"], v["theta2_start"], v["theta3_start"],
                         v["dtheta1_start"], v["dtheta2_start"], v["dtheta3_start"]])

    def _input_vector(self, chain=None):
        return np.array([self.values["eps0"], self.values["Mc"] / (chain or self._chain).ratio[3]])

    OUTPUT_INPUTS = ("phi0", "w0", "eps0")

    def _outputs(self, chain, x, u) -> dict:
        th, dth = x[:3], x[3:]
        phi0, w0, eps0 = u
        phi = np.concatenate([[phi0], phi0 + th])
        q = phi / chain.ratio
        w = (w0 + dth) / chain.ratio[1:]
        out = {f"phi{s}": phi[s] for s in (1, 2, 3)}
        out.update({f"q{s}": q[s] for s in range(4)})
        out.update({f"w{s}": w[s - 1] for s in (1, 2, 3)})
        out.update(self._link_outputs(chain, th, dth))
        out["M0"] = chain.J[0] * eps0 - chain.b[0] * dth[0] - chain.c[0] * th[0]   # eq 13
        return out


MODELS = {m.kind: m for m in (TorqueModel, FixedEndModel)}


def dependencies(model_cls, seed: int = 20200117):
    """Structural dependencies of the outputs, found by perturbation at a random valid point.

    Returns ``(step, initial)``: ``step[out]`` lists the inputs ``out`` depends on directly in step
    mode (ModelStructure/Outputs); ``initial[out]`` lists the inputs and parameters its initial
    value depends on (ModelStructure/InitialUnknowns).  A quantity a variable does not use gives a
    bit-identical result, so the test is exact; the random base point avoids accidental zeros.
    """
    rng = np.random.default_rng(seed)
    rng_state = rng.uniform(-1.0, 1.0, model_cls.N_STATE)
    base = {}
    for v in model_cls.INPUTS + model_cls.parameters():
        if v.name in TRAIN_NAMES:
            base[v.name] = (v.start if v.start else 1.0) * float(rng.uniform(0.5, 2.0))
        else:
            base[v.name] = float(rng.uniform(0.1, 1.0)) * (1 if rng.random() < 0.5 else -1)
    for k in FOUR_MASS_DAMPING_KEYS:    # damping enters the link loads; make it nonzero
        base[k] = float(rng.uniform(0.5, 2.0)) * {"b01": 10.0, "b12": 1e4, "b23": 50.0}[k]
    link_base_values(model_cls, base, rng)
    return link_dependencies(model_cls, *probe_dependencies(model_cls, base, rng_state))


def link_base_values(model_cls, base: dict, rng) -> None:
    """Valid, nonzero link parameters at the dependency probe's base point (gaps, Mst > Mf)."""
    if model_cls.LINKS is None:
        return
    for k in model_cls.LINKS.gaps:
        base[k] = float(rng.uniform(0.5, 2.0)) * 1e-5
    for k, scale in zip(model_cls.LINKS.friction, (1.0, 0.1, 10.0)):
        base[k] = float(rng.uniform(0.5, 2.0)) * scale


def link_dependencies(model_cls, step: dict, initial: dict) -> tuple:
    """A mode flips only at thresholds, which a perturbation cannot see: its initial value may depend
    on every known (input and parameter)."""
    knowns = [v.name for v in model_cls.INPUTS + model_cls.parameters()]
    for v in model_cls.LATE_OUTPUTS:
        initial[v.name] = knowns
    return step, initial
