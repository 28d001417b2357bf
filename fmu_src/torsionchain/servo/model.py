"""The servo axis as a linear system: the plant, the loop and the closed loop, continuous or sampled.

**Plant.**  The free chain of eq 11 (``J phi'' + B phi' + C phi = F (M_0, M_N)``, paper Fig. 2),
state ``[phi_0..phi_N, phi_0'..phi_N']``, driven by the rotor torque ``M_0`` from the current loop,
with the drag ``M_N`` on the actuating element (motor axis) as disturbance input.  The current
loop adds its states after the chain's: ``M_0`` (lag ``T_i``) or ``(i, zi)`` (armature and PI).
The plant's input is the torque command ``M_cmd``; its outputs are ``phi_0``, ``w_0 = phi_0'`` and
``phi_N``.

**Closed loop, continuous** (state ``[x_p, z]``, ``z`` the speed integrator):
``e_w = Kv (phi_ref - y_p) + ff_v w_ref - w_0``, ``M_cmd = Kp (e_w + z / Tn) + ff_a J_tot a_ref``,
``z' = e_w``.

**Closed loop, sampled at Ts** (state ``[x_p, z, d]``, ``d`` the command being held): the plant is
discretized exactly at ``Ts`` (zero-order hold, one matrix exponential of the Van Loan block,
balanced); at ``t_k`` the controller reads ``y_k``, computes ``c_k`` as above with the integrator
``z_{k+1} = z_k + Ts e_k`` (forward rectangle), and ``c_k`` is applied from ``t_{k+1}`` to
``t_{k+2}``: ``d_{k+1} = c_k`` (one sample of computation delay).

The loop broken at the plant input is ``L = C_PI (Kv G_yp + G_w0)`` (sampled: times ``z^-1``),
with ``C_PI = Kp (1 + 1/(Tn s))`` (sampled ``Kp (1 + Ts / (Tn (z - 1)))``); the closed-loop poles are
the zeros of ``1 + L``.  Only numpy and scipy are imported.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..chain import Chain
from .params import ServoParams

__all__ = ["Plant", "StateSpace", "plant", "closed_loop", "loop_at_plant_input", "discretize_zoh",
           "REFERENCE_INPUTS"]

#: the closed loop's inputs: command angle, speed, acceleration, and the drag on the actuating element
REFERENCE_INPUTS = ("phi_ref", "w_ref", "a_ref", "M_N")


@dataclass(frozen=True)
class StateSpace:
    """``x' = A x + B u, y = C x + D u`` (``dt = 0``) or ``x_{k+1} = A x_k + B u_k`` (``dt = Ts``)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float = 0.0
    state_labels: tuple = ()
    input_labels: tuple = ()
    output_labels: tuple = ()

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    def __call__(self, s) -> np.ndarray:
        """The transfer matrix at the complex frequency ``s`` (``z`` when sampled), shape ``(ny, nu)``."""
        n = self.n_states
        return self.D + self.C @ np.linalg.solve(s * np.eye(n) - self.A, self.B.astype(complex))


@dataclass(frozen=True)
class Plant:
    """The chain with its current loop: input ``M_cmd``, disturbance ``M_N``, outputs ``phi_0, w_0, phi_N``.

    ``A`` (n, n), ``Bu`` (n,) the torque command, ``Bd`` (n,) the drag; ``c_phi0``, ``c_w0``, ``c_phiN``
    the output rows; ``n_chain`` the chain's ``2 (N+1)`` states (first in the state).
    """

    A: np.ndarray
    Bu: np.ndarray
    Bd: np.ndarray
    c_phi0: np.ndarray
    c_w0: np.ndarray
    c_phiN: np.ndarray
    n_chain: int
    state_labels: tuple

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    def c_feedback(self, feedback: str) -> np.ndarray:
        return self.c_phi0 if feedback == "motor" else self.c_phiN


def plant(chain: Chain, servo: ServoParams) -> Plant:
    """The free chain (eq 11) driven through the current loop of ``servo``."""
    Ac, Bc = chain.free().state_space()             # inputs (M0, M_N)
    nb = chain.n_bodies
    labels = [f"phi{s}" for s in range(nb)] + [f"w{s}" for s in range(nb)]
    b_M0, b_MN = Bc[:, 0], Bc[:, 1]
    if servo.current == "lag" and servo.T_i == 0.0:
        A, Bu, Bd = Ac, b_M0.copy(), b_MN.copy()
    elif servo.current == "lag":
        n = Ac.shape[0] + 1                           # + M0
        A = np.zeros((n, n))
        A[:-1, :-1] = Ac
        A[:-1, -1] = b_M0
        A[-1, -1] = -1.0 / servo.T_i
        Bu = np.zeros(n)
        Bu[-1] = 1.0 / servo.T_i
        Bd = np.r_[b_MN, 0.0]
        labels.append("M0")
    else:
        A, Bu, Bd = _armature(Ac, b_M0, b_MN, nb, servo)
        labels += ["i", "zi"]
    n = A.shape[0]
    rows = np.eye(n)
    return Plant(A, Bu, Bd, rows[0], rows[nb], rows[nb - 1], 2 * nb, tuple(labels))


def _armature(Ac, b_M0, b_MN, nb, servo: ServoParams):
    """The chain with the DC armature ``L i' = u - R i - kt w_0`` under ``u = Kpi (i_cmd - i + zi/Tni)``."""
    n = Ac.shape[0] + 2
    ii, iz = n - 2, n - 1
    A = np.zeros((n, n))
    A[:-2, :-2] = Ac
    A[:-2, ii] = servo.kt * b_M0                   # M0 = kt i
    A[ii, ii] = -(servo.R + servo.Kpi) / servo.L
    A[ii, nb] = -servo.kt / servo.L                # back-EMF of w0
    if servo.Tni > 0.0:
        A[ii, iz] = servo.Kpi / (servo.Tni * servo.L)
        A[iz, ii] = -1.0
    Bu = np.zeros(n)
    Bu[ii] = servo.Kpi / (servo.L * servo.kt)      # i_cmd = M_cmd / kt
    Bu[iz] = (1.0 / servo.kt) if servo.Tni > 0.0 else 0.0
    Bd = np.r_[b_MN, 0.0, 0.0]
    return A, Bu, Bd


def discretize_zoh(A, B, Ts: float):
    """``(Phi, Gamma)`` of ``x' = A x + B u`` with ``u`` held over ``Ts``: ``Phi = e^{A Ts}``,
    ``Gamma = int_0^Ts e^{A s} ds B``, from one exponential of the Van Loan block ``[[A, B], [0, 0]] Ts``
    balanced by a diagonal similarity (:func:`scipy.linalg.matrix_balance`): the chain's
    stiffness entries are ``c / J`` ~ 1e8 beside the identity block."""
    A = np.asarray(A, float)
    B = np.asarray(B, float).reshape(A.shape[0], -1)
    key = (A.shape, A.tobytes(), B.shape, B.tobytes(), float(Ts))
    hit = _ZOH_CACHE.get(key)
    if hit is not None:
        return hit[0].copy(), hit[1].copy()
    n, m = B.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = A * Ts
    big[:n, n:] = B * Ts
    bal, (scale, _) = sla.matrix_balance(big, permute=False, separate=True)
    E = sla.expm(bal) * scale[:, None] / scale[None, :]
    if len(_ZOH_CACHE) >= 32:
        _ZOH_CACHE.pop(next(iter(_ZOH_CACHE)))
    _ZOH_CACHE[key] = (E[:n, :n].copy(), E[:n, n:].copy())
    return E[:n, :n], E[:n, n:]


#: discretizations by (A, B, Ts): a gain scan discretizes the same plant again and again
_ZOH_CACHE: dict = {}


def _controller_terms(servo: ServoParams, chain: Chain):
    """``(gain on z, feedforward torque per a_ref)``: ``Kp / Tn`` (0 for P only) and ``ff_a J_tot``."""
    kz = servo.Kp / servo.Tn if servo.Tn > 0.0 else 0.0
    return kz, servo.ff_acceleration * float(np.sum(chain.J))


def closed_loop(chain: Chain, servo: ServoParams, pl: Plant | None = None) -> StateSpace:
    """The closed loop with inputs :data:`REFERENCE_INPUTS` and the plant's whole state as output.

    Continuous when ``servo.Ts == 0`` (state ``[x_p, z]``), else sampled (state ``[x_p, z, d]``;
    ``B`` holds the sampled inputs, the drag ``M_N`` held over each sample).  With ``Tn = 0`` the
    integrator state stays in the state with zero gain (its pole at 0, or 1, is then uncontrollable
    and unobservable, and not reported by :func:`torsionchain.servo.analysis.poles`).
    """
    pl = plant(chain, servo) if pl is None else pl
    n = pl.n_states
    kz, kff = _controller_terms(servo, chain)
    cy = pl.c_feedback(servo.feedback)
    # e_w = Kv phi_ref + ff_v w_ref - (Kv cy + cw) x  ;  M_cmd = Kp e_w + kz z + kff a_ref
    q = servo.Kv * cy + pl.c_w0                      # row: Kv y_p + w0
    e_in = np.array([servo.Kv, servo.ff_velocity, 0.0, 0.0])   # e_w's dependence on the inputs
    m_in = servo.Kp * e_in + np.array([0.0, 0.0, kff, 0.0])     # M_cmd's
    labels = (*pl.state_labels, "z")
    out_labels = (*pl.state_labels, "M0")
    C_out = np.vstack([np.hstack([np.eye(n), np.zeros((n, 1))]), np.zeros((1, n + 1))])
    D_out = np.zeros((n + 1, 4))
    if not servo.sampled:
        A = np.zeros((n + 1, n + 1))
        A[:n, :n] = pl.A - np.outer(pl.Bu, servo.Kp * q)
        A[:n, n] = pl.Bu * kz
        A[n, :n] = -q
        B = np.zeros((n + 1, 4))
        B[:n] = np.outer(pl.Bu, m_in)
        B[:n, 3] += pl.Bd
        B[n] = e_in
        _torque_row(C_out, D_out, pl, servo, np.r_[-servo.Kp * q, kz], m_in)
        return StateSpace(A, B, C_out, D_out, 0.0, labels, REFERENCE_INPUTS, out_labels)
    Ts = servo.Ts
    Phi, G = discretize_zoh(pl.A, np.column_stack([pl.Bu, pl.Bd]), Ts)
    A = np.zeros((n + 2, n + 2))
    A[:n, :n] = Phi
    A[:n, n + 1] = G[:, 0]                           # the held command d_k
    A[n, :n] = -Ts * q
    A[n, n] = 1.0
    A[n + 1, :n] = -servo.Kp * q                     # d_{k+1} = c_k
    A[n + 1, n] = kz
    B = np.zeros((n + 2, 4))
    B[:n, 3] = G[:, 1]
    B[n] = Ts * e_in
    B[n + 1] = m_in
    C_out = np.hstack([C_out, np.zeros((n + 1, 1))])
    held = np.zeros(n + 2)
    held[n + 1] = 1.0
    _torque_row(C_out, D_out, pl, servo, held, np.zeros(4))
    return StateSpace(A, B, C_out, D_out, Ts, (*labels, "d"), REFERENCE_INPUTS, out_labels)


def _torque_row(C_out, D_out, pl: Plant, servo: ServoParams, command_row, command_in) -> None:
    """The last output row: the rotor torque ``M_0`` -- the lag's state, ``kt i``, or (``T_i = 0``) the
    command itself (``command_row`` over the loop's state, ``command_in`` over the inputs)."""
    n = pl.n_states
    if servo.current == "armature":
        C_out[-1, n - 2] = servo.kt
    elif servo.T_i > 0.0:
        C_out[-1, n - 1] = 1.0
    else:                                              # M0 = M_cmd (continuous) or the held d (sampled)
        C_out[-1, :] = command_row
        D_out[-1, :] = command_in


def loop_at_plant_input(chain: Chain, servo: ServoParams, position: bool = True,
                        pl: Plant | None = None) -> StateSpace:
    """The loop broken at the plant input, SISO: ``L = C_PI (Kv G_yp + G_w0)`` (``position=False``:
    the speed loop alone, ``L = C_PI G_w0``); sampled: ``z^-1 C_PI(z) (Kv G_yp(z) + G_w0(z))``.

    The closed loop is ``u = -L u``: its poles are the zeros of ``1 + L``.
    """
    pl = plant(chain, servo) if pl is None else pl
    n = pl.n_states
    kv = servo.Kv if position else 0.0
    kz, _ = _controller_terms(servo, chain)
    q = kv * pl.c_feedback(servo.feedback) + pl.c_w0
    if not servo.sampled:
        A = np.zeros((n + 1, n + 1))                 # [x_p, z]
        A[:n, :n] = pl.A
        A[n, :n] = q
        B = np.r_[pl.Bu, 0.0][:, None]
        C = np.r_[servo.Kp * q, kz][None, :]
        return StateSpace(A, B, C, np.zeros((1, 1)), 0.0)
    Ts = servo.Ts
    Phi, G = discretize_zoh(pl.A, pl.Bu, Ts)
    A = np.zeros((n + 2, n + 2))                     # [x_p, z, d]
    A[:n, :n] = Phi
    A[:n, n + 1] = G[:, 0]
    A[n, :n] = Ts * q
    A[n, n] = 1.0
    B = np.zeros((n + 2, 1))
    B[n + 1, 0] = 1.0                                # d_{k+1} = u_k
    C = np.r_[servo.Kp * q, kz, 0.0][None, :]
    return StateSpace(A, B, C, np.zeros((1, 1)), Ts)
