"""The chain model: reduction to the motor axis and the two formulations.

Data path: :class:`~torsionchain.params.GearTrain` (physical) →
:class:`Chain` (reduced to the motor axis, eqs 1–8) → :class:`FreeSystem`
(eq 11) or :class:`FixedEndSystem` (eqs 13–14) → modal analysis / responses /
time stepping.

Reduced coordinates are ``phi_s = i_0s * q_s`` (eq 1), where ``i_0s`` is the
product of the mesh ratios between the rotor and body ``s``.  A link's physical
deflection is ``d_s * (phi_s - phi_{s-1})`` (eq 2) with ``d_s = 1/i_0s`` for a
shaft and ``d_s = rb_in / i_0,s-1`` for a mesh.  Then (eqs 4, 6, 8)
``J*_s = J_s / i_0s**2``, ``c*_s = c_s d_s**2``, ``b*_s = b_s d_s**2`` and an
external physical torque ``M`` on body ``s`` does the generalized work of
``M / i_0s`` (eq 9).

Only numpy is imported (the FMUs bundle this module).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .params import Damping, GearTrain, ParameterError, as_array

__all__ = ["Chain", "FreeSystem", "FixedEndSystem", "chain_matrix", "reduce_to_motor_axis", "state_matrix"]


def chain_matrix(k, n_bodies: int | None = None, fixed_end: bool = False) -> np.ndarray:
    """The tridiagonal matrix of link coefficients ``k`` [..., N] (stiffnesses or dampings), stacked.

    Free chain (eq 11): row ``s`` holds ``k_s + k_{s+1}`` on the diagonal and ``-k_s``,
    ``-k_{s+1}`` beside it (``k_0 = k_{N+1} = 0``), shape ``(..., N+1, N+1)``.  ``fixed_end``
    (eq 14, ``theta_0 = 0``): the same without body 0's row and column, shape ``(..., N, N)``.
    Leading axes of ``k`` are samples (one matrix each); ``n_bodies``, if given, must be ``N + 1``.

    Parameters
    ----------
    k : array_like, shape (..., N)
        ``k[..., s]`` joins bodies ``s`` and ``s + 1``.
    n_bodies : int, optional
        ``N + 1``, checked.
    fixed_end : bool
        Leave out body 0 (the fixed-end system's matrices ``B``, ``C`` of eq 14).

    Returns
    -------
    ndarray, shape (..., N+1, N+1) or (..., N, N)
    """
    k = np.asarray(k, dtype=float)
    N = k.shape[-1]
    if n_bodies is not None and n_bodies != N + 1:
        raise ParameterError("n_bodies", n_bodies, f"{N} links join {N + 1} bodies")
    first = 1 if fixed_end else 0
    K = np.zeros(k.shape[:-1] + (N + 1 - first, N + 1 - first))
    row = np.arange(N + 1) - first              # body j's row (body 0 has none in the fixed-end form)
    i, j = row[:-1], row[1:]                    # link s joins bodies s and s+1
    K[..., j, j] += k
    K[..., i[first:], i[first:]] += k[..., first:]
    K[..., i[first:], j[first:]] = -k[..., first:]
    K[..., j[first:], i[first:]] = -k[..., first:]
    return K


def reduce_to_motor_axis(kinds, inertias, stiffness, damping, rb_in=None, rb_out=None) -> tuple:
    """Reduce physical trains to the motor axis (eqs 1-8), stacked over the leading axes.

    Parameters
    ----------
    kinds : sequence of {"shaft", "mesh"}, length N
        The links, shared by every sample.
    inertias : array_like, shape (..., N+1)
        ``J_s`` [kg m^2].
    stiffness, damping : array_like, shape (..., N)
        ``c_s``, ``b_s``: shaft N m/rad, N m s/rad; mesh N/m, N s/m.
    rb_in, rb_out : array_like, shape (..., N), optional
        The meshes' base radii [m] (the shafts' entries are not read).

    Returns
    -------
    J, c, b : ndarray
        ``J*_s = J_s / i_0s^2`` (eq 4), ``c*_s = c_s d_s^2`` (eq 6), ``b*_s = b_s d_s^2`` (eq 8).
    ratio : ndarray, shape (..., N+1)
        ``i_0s`` (eq 1), the product of the mesh ratios ``rb_out / rb_in`` from the rotor to body s.
    d : ndarray, shape (..., N)
        ``d_s`` of eq 2: ``rb_in / i_0,s-1`` for a mesh, ``1 / i_0s`` for a shaft.
    """
    J = np.asarray(inertias, dtype=float)
    stiff, damp = np.asarray(stiffness, dtype=float), np.asarray(damping, dtype=float)
    ratio = np.ones(J.shape)
    d = np.ones(stiff.shape)
    for s, kind in enumerate(kinds, start=1):
        if kind == "mesh":
            rin, rout = np.asarray(rb_in, float)[..., s - 1], np.asarray(rb_out, float)[..., s - 1]
            d[..., s - 1] = rin / ratio[..., s - 1]                # theta12 = rb1 (phi2 - phi1), eq 2
            ratio[..., s] = ratio[..., s - 1] * (rout / rin)       # i_0s = i_0,s-1 * rb_out/rb_in
        else:
            ratio[..., s] = ratio[..., s - 1]
            d[..., s - 1] = 1.0 / ratio[..., s]                    # theta23 = (phi3 - phi2)/i12, eq 2
    return J / ratio**2, stiff * d**2, damp * d**2, ratio, d       # eqs 4, 6, 8


def state_matrix(M, B, K) -> np.ndarray:
    """``A`` of ``d/dt [x, x'] = A [x, x']`` for ``M x'' + B x' + K x = 0``, stacked.

    ``M`` is the diagonal of the (diagonal) inertia matrix, shape ``(..., n)``; ``B``, ``K`` have
    shape ``(..., n, n)``; ``A`` has shape ``(..., 2n, 2n)``.
    """
    Minv = 1.0 / np.asarray(M, dtype=float)
    n = Minv.shape[-1]
    A = np.zeros(Minv.shape[:-1] + (2 * n, 2 * n))
    A[..., :n, n:] = np.eye(n)
    A[..., n:, :n] = -Minv[..., :, None] * K
    A[..., n:, n:] = -Minv[..., :, None] * B
    return A


@dataclass(frozen=True)
class Chain:
    """A chain reduced to the motor axis (paper Fig. 2).

    Attributes
    ----------
    J : ndarray, shape (N+1,)
        Reduced inertias ``J*_s`` [kg·m²] (eq 4).
    c : ndarray, shape (N,)
        Reduced link stiffnesses ``c*_s`` [N·m/rad] (eq 6); ``c[s-1]`` joins bodies s-1 and s.
    b : ndarray, shape (N,)
        Reduced link dampings ``b*_s`` [N·m·s/rad] (eq 8).
    ratio : ndarray, shape (N+1,)
        ``i_0s``; ``phi_s = ratio[s] * q_s`` (eq 1).
    link_factor : ndarray, shape (N,)
        ``d_s``: physical link deflection = ``d_s * (phi_s - phi_{s-1})`` (eq 2), in rad
        (shafts) or m (meshes).
    kinds : tuple of str
        ``"shaft"``/``"mesh"`` per link (``"reduced"`` if given already reduced).

    Examples
    --------
    The paper's physical train reduced (eq 1: ``i_0s``; eq 2: the mesh's ``d = rb1``):

    >>> import torsionchain as tc
    >>> chain = tc.Chain.from_train(tc.preset_train("paper-physical"))
    >>> chain.kinds, chain.ratio.tolist(), float(chain.link_factor[1])
    (('shaft', 'mesh', 'shaft'), [1.0, 1.0, 3.0, 3.0], 0.04)

    A chain given on the motor axis, and its fixed-end stiffness matrix ``C`` (eq 14):

    >>> tc.Chain.reduced([0.6, 2.9e-3, 1.5e-2, 2.7], [8e5, 1.44e6, 1.2e6]).fixed_end().K.tolist()
    [[2240000.0, -1440000.0, 0.0], [-1440000.0, 2640000.0, -1200000.0], [0.0, -1200000.0, 1200000.0]]
    """

    J: np.ndarray
    c: np.ndarray
    b: np.ndarray
    ratio: np.ndarray
    link_factor: np.ndarray
    kinds: tuple
    train: GearTrain | None = None

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_train(cls, train: GearTrain) -> "Chain":
        """Reduce a physical train to the motor axis (eqs 1–8)."""
        lk = train.links
        J, c, b, ratio, d = reduce_to_motor_axis(
            [x.kind for x in lk], train.inertias, [x.stiffness for x in lk], [x.damping for x in lk],
            [x.rb_in if x.kind == "mesh" else 1.0 for x in lk], [x.rb_out if x.kind == "mesh" else 1.0 for x in lk])
        return cls(J, c, b, ratio, d, tuple(x.kind for x in lk), train)

    @classmethod
    def reduced(cls, J, c, b=None) -> "Chain":
        """A chain given directly on the motor axis (the paper's example is given this way)."""
        J = as_array("J", J)
        c = as_array("c", c)
        if len(J) < 2:
            raise ParameterError("J", J.tolist(), "need at least 2 bodies")
        if len(c) != len(J) - 1:
            raise ParameterError("c", c.tolist(), f"need len(J) - 1 = {len(J) - 1} stiffnesses")
        b = np.zeros_like(c) if b is None else as_array("b", b, positive=False)
        if len(b) != len(c):
            raise ParameterError("b", b.tolist(), f"need {len(c)} dampings, one per link")
        n = len(J)
        return cls(J, c, b, np.ones(n), np.ones(n - 1), ("reduced",) * (n - 1), None)

    def with_damping(self, damping: Damping | None) -> "Chain":
        """A copy with the link dampings set by a damping model (``b_s = lambda c_s``)."""
        if damping is None or damping.factor is None:
            return self
        return replace(self, b=damping.factor * self.c)

    def with_b(self, b) -> "Chain":
        b = as_array("b", b, positive=False)
        if len(b) != len(self.c):
            raise ParameterError("b", b.tolist(), f"need {len(self.c)} dampings")
        return replace(self, b=b)

    # ------------------------------------------------------------------ properties
    @property
    def n_bodies(self) -> int:
        return len(self.J)

    @property
    def n_links(self) -> int:
        return len(self.c)

    @property
    def damping_factor(self) -> float | None:
        """lambda if ``b = lambda c`` for every link (stiffness-proportional), else None."""
        lam = self.b / self.c
        if np.allclose(lam, lam[0], rtol=1e-12, atol=0.0):
            return float(lam[0])
        return None

    # ------------------------------------------------------------------ maps (eqs 1, 2, 9)
    def to_physical(self, phi) -> np.ndarray:
        """Reduced angles (or speeds) ``phi_s`` → physical ``q_s = phi_s / i_0s`` (inverse of eq 1)."""
        return np.asarray(phi, dtype=float) / self.ratio

    def to_reduced(self, q) -> np.ndarray:
        """Physical angles ``q_s`` → reduced ``phi_s = i_0s q_s`` (eq 1)."""
        return np.asarray(q, dtype=float) * self.ratio

    def generalized_torque(self, body: int, torque) -> np.ndarray:
        """Reduced generalized torque of a physical torque on ``body`` (eq 9): ``M / i_0s``."""
        return np.asarray(torque, dtype=float) / self.ratio[body]

    def link_deflections(self, phi) -> np.ndarray:
        """Physical link deflections ``d_s (phi_s - phi_{s-1})`` (eq 2); last axis = bodies."""
        phi = np.asarray(phi, dtype=float)
        return np.diff(phi, axis=-1) * self.link_factor

    def link_forces(self, phi, phidot=None) -> np.ndarray:
        """Physical link loads: shaft torque [N·m] or mesh force [N] (elastic + damping).

        The reduced link torque ``c*_s dphi + b*_s dphidot`` equals ``d_s`` times the physical load.
        """
        phi = np.asarray(phi, dtype=float)
        red = np.diff(phi, axis=-1) * self.c
        if phidot is not None:
            red = red + np.diff(np.asarray(phidot, dtype=float), axis=-1) * self.b
        return red / self.link_factor

    # ------------------------------------------------------------------ formulations
    def free(self) -> "FreeSystem":
        return FreeSystem(self)

    def fixed_end(self) -> "FixedEndSystem":
        return FixedEndSystem(self)

    def kinetic_energy(self, phidot) -> np.ndarray:
        """``T = 1/2 sum J*_s phidot_s^2`` (eq 3); last axis = bodies."""
        w = np.asarray(phidot, dtype=float)
        return 0.5 * np.sum(self.J * w**2, axis=-1)

    def potential_energy(self, phi) -> np.ndarray:
        """``Pi = 1/2 sum c*_s (phi_s - phi_{s-1})^2`` (eq 5)."""
        return 0.5 * np.sum(self.c * np.diff(np.asarray(phi, dtype=float), axis=-1) ** 2, axis=-1)

    def dissipation_rate(self, phidot) -> np.ndarray:
        """``2 Phi = sum b*_s (phidot_s - phidot_{s-1})^2`` (eq 7), the dissipated power [W]."""
        return np.sum(self.b * np.diff(np.asarray(phidot, dtype=float), axis=-1) ** 2, axis=-1)


class _SecondOrder:
    """``M x'' + B x' + K x = F u``, with its first-order form ``[x, x']``."""

    M: np.ndarray
    B: np.ndarray
    K: np.ndarray
    F: np.ndarray
    input_names: tuple

    @property
    def n_dof(self) -> int:
        return self.M.shape[0]

    def state_space(self):
        """``(A, Bu)`` of ``d/dt [x, x'] = A [x, x'] + Bu u``."""
        n = self.n_dof
        Bu = np.zeros((2 * n, self.F.shape[1]))
        Bu[n:, :] = (1.0 / np.diag(self.M))[:, None] * self.F
        return state_matrix(np.diag(self.M), self.B, self.K), Bu


class FreeSystem(_SecondOrder):
    """The free, torque-driven chain of eq 11 (paper Fig. 2): ``N+1`` bodies, one rigid-body mode.

    Coordinates ``phi_0..phi_N``; inputs ``u = (M0, M_N)``: the drive torque on the rotor
    and the generalized drag torque on the last body (both on the motor axis).
    """

    kind = "free"
    input_names = ("M0", "M_N")

    def __init__(self, chain: Chain):
        self.chain = chain
        n = chain.n_bodies
        self.M = np.diag(chain.J)
        self.B = chain_matrix(chain.b)
        self.K = chain_matrix(chain.c)
        self.F = np.zeros((n, 2))
        self.F[0, 0] = 1.0
        self.F[-1, 1] = 1.0


class FixedEndSystem(_SecondOrder):
    """The chain with its left end moved by a prescribed rotor motion (eqs 12–14, Fig. 3).

    Coordinates ``theta_s = phi_s - phi_0(t)``, ``s = 1..N``.  Inputs
    ``u = (eps0, M_N)``: the rotor acceleration ``phi_0''`` and the generalized drag
    torque on the last body.  The forcing is ``M - J 1 eps0`` (eq 14).
    """

    kind = "fixed-end"
    input_names = ("eps0", "M_N")

    def __init__(self, chain: Chain):
        self.chain = chain
        n = chain.n_bodies
        self.M = np.diag(chain.J[1:])
        self.B = chain_matrix(chain.b, fixed_end=True)   # eq 14: B
        self.K = chain_matrix(chain.c, fixed_end=True)   # eq 14: C
        self.F = np.zeros((n - 1, 2))
        self.F[:, 0] = -chain.J[1:]                 # - J 1 phi0''
        self.F[-1, 1] = 1.0                         # M = (0, ..., M_N)

    def drive_torque(self, theta1, theta1dot, eps0) -> np.ndarray:
        """The rotor torque that the prescribed motion needs: ``M0 = J0 eps0 - b1 theta1' - c1 theta1`` (eq 13)."""
        ch = self.chain
        return ch.J[0] * np.asarray(eps0) - ch.b[0] * np.asarray(theta1dot) - ch.c[0] * np.asarray(theta1)
