"""The runtime models of every gear-train FMU, free of pythonfmu (numpy and the bundled core only).

:func:`make_models` turns a :class:`~torsionchain.fmu.spec.TrainSpec` into two models, their
variables the spec's table (:func:`torsionchain.fmu.spec.chain_variables`): ``Torque``, the free,
torque-driven chain of eq 11, and ``FixedEnd``, the chain with a prescribed rotor motion, eq 13.
The four-mass FMUs are the spec :meth:`~torsionchain.fmu.spec.TrainSpec.four_mass`:
:data:`TorqueModel` (``GearTrainTorque``) and :data:`FixedEndModel` (``GearTrainFixedEnd``).
Both are stepped with :class:`torsionchain.stepper.ExactStepper` under a zero-order hold: the input
values set before ``doStep(t, h)`` are held over ``[t, t+h]`` and the state at
``t+h`` is exact (matrix exponential) for any ``h``.  Piecewise-constant inputs
that switch on the communication grid are therefore reproduced exactly.  Every value the model
reads or writes is found by the variable's C role and index, never by its name.

State coordinates
-----------------
* Torque model: ``y = (phi0, theta_1..N, w0, dtheta_1..N)`` with ``theta_s = phi_s - phi0``
  (motor axis).  Stepping the deformations directly, instead of the absolute
  angles ``phi_s``, keeps their full relative precision after the rotor has
  turned through many radians (``phi_s - phi0`` of two large numbers would not).
* Fixed-end model: ``x = (theta_1..N, dtheta_1..N)`` (eq 13).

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

This module is long because the two models and the private ``_Model`` base with the exact
long-step form and the links' hooks are one class hierarchy; split apart, each part would be read
only with the others.
"""
from __future__ import annotations

import math
from abc import abstractmethod

import numpy as np

from ..chain import Chain
from ..linalg import expm
from ..params import (GearTrain, Link, ParameterError, check_finite, check_nonnegative, check_positive,
                      check_range)
from ..stepper import ExactStepper
from .lifecycle import RUNTIME_ID, ModelBase, StateError, probe_dependencies
from .links import LinkedChain
from .spec import TrainSpec, chain_variables
from .variables import TINY, UNITS, Var

__all__ = ["Var", "UNITS", "TINY", "StateError", "TorqueModel", "FixedEndModel", "MODELS", "make_models",
           "RUNTIME_ID", "dependencies"]

#: relative tolerance for reusing a cached discretization (masters' step sizes differ in the last bits)
STEP_RTOL = 1e-10
#: a step with ``h |lambda|_max`` above this (a thousand radians of the fastest mode) is taken in
#: the split form :meth:`_Model._long_step`, exact at any ``h`` (one huge step toward the static deflection)
LONG_STEP_WH = 1e3
#: largest accepted float64 phase uncertainty ``|lambda| h eps exp(Re(lambda) h)`` of a mode: the
#: master's ``h`` is itself known to one ulp, so a longer step of an undecayed mode is undetermined
PHASE_TOL = 1e-4
#: the core's range (``params.RANGES``) of each parameter role; ``{}``: the link's kind
_RANGE_OF_ROLE = {"TC_R_P_J": "inertia", "TC_R_P_C": "{}_stiffness", "TC_R_P_B": "{}_damping",
                  "TC_R_P_RBIN": "base_radius", "TC_R_P_RBOUT": "base_radius"}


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

    #: the spec (:class:`~torsionchain.fmu.spec.TrainSpec`), the variant, and the spec's parameters
    #: ``J``, ``c``, ``b``, base radii (:func:`make_models` sets them from the variable table)
    SPEC = None
    VARIANT = ""
    PARAMS: tuple = ()
    #: the roles of the outputs in the order :meth:`_outputs` computes them (the output map's rows)
    VALUE_ORDER: tuple = ()

    @classmethod
    def parameters(cls) -> tuple:
        return cls.PARAMS + cls.STARTS + cls.LINK_PARAMETERS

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
        """Validate the parameters (in the table's order, each under its FMU name with its accurate
        range, ``params.RANGES``); return ``(chain, system, x0)``.  Raises ParameterError."""
        kinds = cls.SPEC.kinds
        got, name = {}, {}
        for v in cls.PARAMS:
            check = check_nonnegative if v.role == "TC_R_P_B" else check_positive
            rng = _RANGE_OF_ROLE[v.role].format(kinds[v.index] if v.role in ("TC_R_P_C", "TC_R_P_B") else "")
            got[v.role, v.index] = check_range(v.name, check(v.name, values[v.name]), rng)
            name[v.role, v.index] = v.name
        for s, k in enumerate(kinds):
            if k == "mesh":
                check_range(f"{name['TC_R_P_RBOUT', s]}/{name['TC_R_P_RBIN', s]}",
                            got["TC_R_P_RBOUT", s] / got["TC_R_P_RBIN", s], "gear_ratio")
        links = tuple(Link(k, got["TC_R_P_C", s], got["TC_R_P_B", s], got.get(("TC_R_P_RBIN", s)),
                           got.get(("TC_R_P_RBOUT", s))) for s, k in enumerate(kinds))
        for v in cls.STARTS:
            check_finite(v.name, values[v.name])
        J = tuple(got["TC_R_P_J", s] for s in range(len(kinds) + 1))
        chain = Chain.from_train(GearTrain(J, links))
        system = cls._system(chain)
        A, Bu = system.state_space()
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(Bu))):
            last = {"TC_R_P_J": len(kinds), "TC_R_P_C": len(kinds) - 1, "TC_R_P_B": len(kinds) - 1}
            raise ParameterError(", ".join(f"{name[r, 0]}..{name[r, i]}" for r, i in last.items()),
                                 dict(J=chain.J.tolist(), c=chain.c.tolist()),
                                 "the reduced chain has non-finite coefficients (stiffness/inertia overflow)")
        x0 = np.zeros(cls.N_STATE)
        for v in cls.STARTS:                  # index: the state entry each start value initializes
            x0[v.index] = values[v.name]
        return chain, system, x0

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

    def _outputs(self, chain, x, u) -> dict:
        """``{name: value}`` of every output from the state ``x`` and the inputs ``u`` (OUTPUT_INPUTS),
        each by its role and index: the absolute angles ``q = phi/i_0s`` and speeds, the reduced angles
        (eq 1), the deformations (eq 12), the link loads (eq 2), the dynamic error, the fixed end's
        ``M0`` (eq 13)."""
        phi, w, th, dth = self._kinematics(chain, x, u)
        zero = np.zeros(1)
        th0, dth0 = np.concatenate([zero, th]), np.concatenate([zero, dth])   # by body, 0 for the rotor
        value = {"TC_R_O_Q": phi / chain.ratio, "TC_R_O_W": w, "TC_R_O_PHI": phi, "TC_R_O_TH": th0,
                 "TC_R_O_DTH": dth0, "TC_R_O_LOAD": chain.link_forces(th0, dth0),
                 "TC_R_O_ERR": (th[-1] / chain.ratio[-1],), "TC_R_O_ERRM": (th[-1],)}
        if self.VARIANT == "FixedEnd":
            value["TC_R_O_M0"] = (chain.J[0] * u[2] - chain.b[0] * dth[0] - chain.c[0] * th[0],)   # eq 13
        return {v.name: value[v.role][v.index] for v in self._value_rows()}

    @classmethod
    def _value_rows(cls) -> tuple:
        """The outputs in :attr:`VALUE_ORDER` of their roles (the table's order within a role)."""
        rows = cls.__dict__.get("_rows")
        if rows is None:
            rows = tuple(sorted(cls.OUTPUTS, key=lambda v: cls.VALUE_ORDER.index(v.role)))
            cls._rows = rows
        return rows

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

    @abstractmethod
    def _input_vector(self):
        """The held input vector ``u`` of the system (generalized torques on the motor axis)."""

    @abstractmethod
    def _kinematics(self, chain, x, u) -> tuple:
        """``(phi, w, theta, dtheta)``: the reduced angles and absolute speeds of every body (eq 1) and
        the deformations and their rates of bodies 1..N, from the state and the inputs."""

    def summary(self) -> str:
        ch = self._chain
        if ch is None:
            return f"{self.kind}: not initialized"
        head, ratio = self.SPEC.naming_table.summary
        head = head.format(kind=self.kind, n=ch.n_bodies)
        f = lambda a: "[" + ", ".join(f"{v:.6g}" for v in a) + "]"  # noqa: E731
        return (f"{head}J* = {f(ch.J)} kg.m2, c* = {f(ch.c)} N.m/rad, "
                f"b* = {f(ch.b)} N.m.s/rad, {ratio} = {ch.ratio[-1]:.6g}; zero-order hold, exact steps")


class _Torque(_Model):
    """Free chain, torque-driven (eq 11): ``y = (phi0, theta_1..N, w0, dtheta_1..N)``; inputs ``M0``,
    ``Mc``; no direct feedthrough."""

    VARIANT = "Torque"
    LINK_SYSTEM = "free"
    VALUE_ORDER = ("TC_R_O_Q", "TC_R_O_W", "TC_R_O_PHI", "TC_R_O_TH", "TC_R_O_DTH", "TC_R_O_LOAD",
                   "TC_R_O_ERR", "TC_R_O_ERRM")

    @staticmethod
    def _system(chain):
        return _FreeDeformationSystem(chain)

    def _input_vector(self, chain=None):
        return np.array([self.values["M0"], self.values["Mc"] / (chain or self._chain).ratio[-1]])

    def _kinematics(self, chain, y, u) -> tuple:
        n = chain.n_bodies
        phi0, th, w0, dth = y[0], y[1:n], y[n], y[n + 1:]
        phi = np.concatenate([[phi0], phi0 + th])
        return phi, np.concatenate([[w0], w0 + dth]) / chain.ratio, th, dth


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


class _FixedEnd(_PrescribedRotor):
    """Chain with prescribed rotor motion (eq 13): ``x = (theta_1..N, dtheta_1..N)``; inputs
    ``phi0, w0, eps0, Mc``.

    The deformations are driven by ``eps0`` and ``Mc`` only; ``phi0`` and ``w0`` enter the absolute
    outputs (direct feedthrough), ``eps0`` also the drive torque ``M0`` (eq 13, second line).
    """

    VARIANT = "FixedEnd"
    LINK_SYSTEM = "fixed-end"
    OUTPUT_INPUTS = ("phi0", "w0", "eps0")
    VALUE_ORDER = ("TC_R_O_PHI", "TC_R_O_Q", "TC_R_O_W", "TC_R_O_TH", "TC_R_O_DTH", "TC_R_O_LOAD",
                   "TC_R_O_ERR", "TC_R_O_ERRM", "TC_R_O_M0")

    @staticmethod
    def _system(chain):
        return chain.fixed_end()

    def _input_vector(self, chain=None):
        return np.array([self.values["eps0"], self.values["Mc"] / (chain or self._chain).ratio[-1]])

    def _kinematics(self, chain, x, u) -> tuple:
        m = chain.n_bodies - 1
        th, dth = x[:m], x[m:]
        phi0, w0 = u[0], u[1]
        phi = np.concatenate([[phi0], phi0 + th])
        return phi, np.concatenate([[w0], w0 + dth]) / chain.ratio, th, dth


_BASES = {"Torque": _Torque, "FixedEnd": _FixedEnd}


def make_models(spec: TrainSpec) -> dict:
    """``{"Torque": class, "FixedEnd": class}``: the runtime models of ``spec``, their variables the
    table's (:func:`torsionchain.fmu.spec.chain_variables`), model names ``spec.model_name(variant)``."""
    n = spec.n_bodies
    out = {}
    for variant, base in _BASES.items():
        t = chain_variables(spec, variant)
        name = spec.model_name(variant)
        out[variant] = type(name, (base,), {
            "__doc__": f"{base.__doc__}  Train {spec.name!r}: {n} bodies {', '.join(spec.bodies)}.",
            "kind": name, "SPEC": spec, "PARAMS": t.params, "STARTS": t.starts, "INPUTS": t.inputs,
            "OUTPUTS": t.outputs, "N_STATE": 2 * n if variant == "Torque" else 2 * (n - 1),
            "RIGID": (0, n) if variant == "Torque" else (), "LINK_PARAMETERS": t.link_params,
            "LATE_OUTPUTS": t.link_outputs, "LINKS": t.links, "__module__": __name__})
    return out


#: the four-mass FMUs' models: ``GearTrainTorque`` (eq 11) and ``GearTrainFixedEnd`` (eq 13)
_FOUR_MASS = make_models(TrainSpec.four_mass())
TorqueModel, FixedEndModel = _FOUR_MASS["Torque"], _FOUR_MASS["FixedEnd"]
MODELS = {m.kind: m for m in (TorqueModel, FixedEndModel)}



def dependencies(model_cls, seed: int = 20200117):
    """Structural dependencies of a chain model's outputs, found by perturbation at a random valid point.

    Returns ``(step, initial)``: ``step[out]`` lists the inputs ``out`` depends on directly in step
    mode (ModelStructure/Outputs); ``initial[out]`` lists the inputs and parameters its initial
    value depends on (ModelStructure/InitialUnknowns).  A quantity a variable does not use gives a
    bit-identical result, so the test is exact; the random base point avoids accidental zeros (the
    dampings made nonzero there: they enter the link loads).
    """
    rng = np.random.default_rng(seed)
    state = rng.uniform(-1.0, 1.0, model_cls.N_STATE)
    base = {}
    starts = {v.name for v in model_cls.STARTS}
    for v in model_cls.INPUTS + model_cls.parameters():
        if v.causality == "input" or v.name in starts:
            base[v.name] = float(rng.uniform(0.1, 1.0)) * (1 if rng.random() < 0.5 else -1)
        else:
            base[v.name] = (v.start if v.start else 1.0) * float(rng.uniform(0.5, 2.0))
    for v in model_cls.PARAMS:
        if v.role == "TC_R_P_B":
            base[v.name] = model_cls.SPEC.c[v.index] * 1e-5 * float(rng.uniform(0.5, 2.0))
    link_base_values(model_cls, base, rng)
    return link_dependencies(model_cls, *probe_dependencies(model_cls, base, state))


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
