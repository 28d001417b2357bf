"""Modal analysis of the chain (paper section 3, eqs 15–18).

:class:`ModalModel` holds the natural frequencies ``k_m``, the mode shapes
``h_m`` (as in the paper, first component 1, and mass-normalized), the modal
inertias ``alpha_m``, stiffnesses ``gamma_m``, participations ``g_m``, the
coefficients ``rho_s^(m)`` and the modal damping matrix ``beta_ms`` with a
check of whether it is diagonal.  It also holds the complex poles of the
damped system, exact for any damping.

Convention: mode ``m`` is column ``m`` of :attr:`ModalModel.H`; ``H[s, m]`` is
the paper's ``h_ms`` (component ``s`` of mode ``m``).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

__all__ = ["ModalModel", "modal_analysis", "natural_frequencies", "frequency_equation", "modal_poles",
           "DOUBLE_POLE_RTOL"]

#: relative size of an off-diagonal modal damping term that still counts as decoupled
DECOUPLING_RTOL = 1e-9
#: two poles of one mode closer than this (relative) are a double pole, nudged apart by it
DOUBLE_POLE_RTOL = 1e-7


def modal_poles(alpha, beta, gamma) -> tuple:
    """The poles ``p1, p2`` of a decoupled mode, ``alpha p^2 + beta p + gamma = 0`` (eq 18), elementwise.

    A critically damped mode (``|p1 - p2| < DOUBLE_POLE_RTOL |p1|``) has a double pole, where the
    modal solutions' ``1 / (p1 - p2)`` breaks down; its poles are nudged apart to
    ``p1 (1 + DOUBLE_POLE_RTOL)``, ``p2 (1 - DOUBLE_POLE_RTOL)``, which keeps their sum (the
    damping) to first order and changes their product (the stiffness) by a relative ``1e-14``.

    Parameters
    ----------
    alpha, beta, gamma : array_like
        The modal inertia, damping and stiffness (eq 17), broadcast together.

    Returns
    -------
    p1, p2 : ndarray, complex
        The poles ``(-beta +- sqrt(beta^2 - 4 alpha gamma)) / (2 alpha)``.
    """
    alpha, beta, gamma = (np.asarray(x, dtype=float) for x in (alpha, beta, gamma))
    disc = np.sqrt((beta * beta - 4 * alpha * gamma).astype(complex))
    p1, p2 = (-beta + disc) / (2 * alpha), (-beta - disc) / (2 * alpha)
    double = np.abs(p1 - p2) < DOUBLE_POLE_RTOL * np.abs(p1)
    return (np.where(double, p1 * (1 + DOUBLE_POLE_RTOL), p1)[()],
            np.where(double, p2 * (1 - DOUBLE_POLE_RTOL), p2)[()])


@dataclass(frozen=True)
class ModalModel:
    """Modes of a :class:`~torsionchain.chain.FixedEndSystem` or :class:`~torsionchain.chain.FreeSystem`.

    Attributes
    ----------
    system : the analysed system
    k : ndarray (n,)
        Natural frequencies ``k_m`` [rad/s], ascending (``k_0 = 0`` for the free system's rigid mode).
    H : ndarray (n, n)
        Mode shapes, column ``m`` is ``h_m`` with first component 1 (paper normalization).
    H_mass : ndarray (n, n)
        Mass-normalized mode shapes, ``H_mass.T @ J @ H_mass = I``.
    alpha, gamma : ndarray (n,)
        Modal inertia ``(J h_m)^T h_m`` [kg·m²] and stiffness ``(C h_m)^T h_m`` [N·m/rad] (eq 17).
    g : ndarray (n,)
        Participation ``g_m = (J 1)^T h_m`` [kg·m²] (eq 17).
    beta : ndarray (n, n)
        ``beta_ms = (B h_m)^T h_s`` [N·m·s/rad] (eq 17).
    decoupled : bool
        True if ``beta`` is diagonal to :data:`DECOUPLING_RTOL` (eq 18 then holds exactly).
    poles : ndarray (2n,) complex
        Eigenvalues of the damped first-order system, exact for any damping.
    orthogonality_error : float
        Largest off-diagonal term of ``H^T J H`` and ``H^T C H``, relative to the diagonal.
    """

    system: object
    k: np.ndarray
    H: np.ndarray
    H_mass: np.ndarray
    alpha: np.ndarray
    gamma: np.ndarray
    g: np.ndarray
    beta: np.ndarray
    decoupled: bool
    poles: np.ndarray
    orthogonality_error: float
    coupling: float

    @property
    def n_modes(self) -> int:
        return self.k.size

    @property
    def natural_frequencies(self) -> np.ndarray:
        """``k_m`` [rad/s]."""
        return self.k

    @property
    def rho(self) -> np.ndarray:
        """``rho[s, m] = g_m h_ms / gamma_m`` [s²] (eq 25); NaN for a rigid-body mode."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.gamma > 0, self.H * self.g / self.gamma, np.nan)

    @property
    def zeta(self) -> np.ndarray:
        """Modal damping ratios ``beta_m / (2 sqrt(alpha_m gamma_m))`` (diagonal of beta)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.diag(self.beta) / (2.0 * np.sqrt(self.alpha * self.gamma))

    @property
    def decay(self) -> np.ndarray:
        """Decay rates ``n_m = beta_m / (2 alpha_m)`` [1/s]."""
        return np.diag(self.beta) / (2.0 * self.alpha)

    @property
    def periods(self) -> np.ndarray:
        with np.errstate(divide="ignore"):
            return 2 * np.pi / self.k


def frequency_equation(system) -> np.ndarray:
    """Coefficients of ``det(C - k^2 J)`` as a polynomial in ``k^2``, highest power first.

    For the 3-mass fixed-end chain this is the paper's frequency equation (section 3),
    up to its overall sign.
    """
    lam = np.linalg.eigvals(np.linalg.solve(system.M, system.K)).real
    n = system.n_dof
    # det(K - lam M) = det(M) prod(lam_i - lam) = (-1)^n det(M) prod(lam - lam_i)
    return (-1) ** n * np.prod(np.diag(system.M)) * np.poly(np.sort(lam))


def natural_frequencies(system) -> np.ndarray:
    """Undamped natural frequencies ``k_m`` [rad/s] of a system, ascending."""
    return modal_analysis(system).k


def _eigh_generalized(K: np.ndarray, M_diag: np.ndarray):
    """Solve ``K v = w^2 M v`` for diagonal ``M`` via the symmetric form ``M^-1/2 K M^-1/2``."""
    r = 1.0 / np.sqrt(M_diag)
    S = r[:, None] * K * r[None, :]
    S = 0.5 * (S + S.T)
    _, W = np.linalg.eigh(S)
    # the eigenvalues-only driver (root-free QR) is markedly more accurate for the low modes of
    # graded chains (stiffnesses/inertias spanning many decades) than the one that also returns vectors
    lam = np.linalg.eigvalsh(S)
    V = r[:, None] * W  # mass-normalized: V^T M V = I
    return lam, V


def _check_eigenvalues(lam: np.ndarray, n_rigid: int, kind: str) -> None:
    """Refuse an elastic eigenvalue ``<= 0``; warn where the spread bounds the low modes' error above 1e-6."""
    if np.any(lam[n_rigid:] <= 0):
        raise ValueError(f"eigenvalue {lam[n_rigid:].min():.3e} <= 0 of the {kind} "
                         f"system: the stiffnesses/inertias span too many decades for double precision "
                         f"(eigenvalue spread {np.abs(lam).max() / max(np.abs(lam[n_rigid:]).min(), 1e-300):.1e})")
    # backward-stable eigensolvers (and assembling C) err by ~eps * lam_max in each eigenvalue
    spread = lam[-1] / lam[n_rigid] if lam.size > n_rigid else 1.0
    k_bound = 5.0 * lam.size * np.finfo(float).eps * spread  # relative error bound of k_m
    if k_bound > 1e-6:
        warnings.warn(f"eigenvalue spread {spread:.1e}: the lowest natural frequencies may be in error "
                      f"by up to {k_bound:.0e} (relative)", RuntimeWarning, stacklevel=3)


def _modal_coupling(beta: np.ndarray, lam: np.ndarray) -> tuple:
    """``(coupling, decoupled)``: the largest coupling of a pair of elastic modes,
    ``|beta_ms| / sqrt(beta_mm beta_ss)`` (<= 1, beta is PSD), and whether it is within
    :data:`DECOUPLING_RTOL`.  Normalizing by the largest diagonal term instead would hide the
    coupling of the low modes behind a heavily damped high mode.  Rigid modes are left out: link
    dampers give ``B 1 = 0``."""
    el = lam > 0
    be = beta[np.ix_(el, el)]
    bd = np.abs(np.diag(be))
    offb = np.abs(be - np.diag(np.diag(be)))
    bmax = np.abs(be).max() if be.size else 0.0
    if bmax > 0:
        den = np.sqrt(np.outer(bd, bd))
        with np.errstate(divide="ignore", invalid="ignore"):
            pair = np.where(offb > 0, offb / np.where(den > 0, den, 1e-300 * bmax), 0.0)
        coupling = float(pair.max()) if pair.size else 0.0
    else:
        coupling = 0.0
    return coupling, bool(bmax == 0 or coupling <= DECOUPLING_RTOL)


def modal_analysis(system) -> ModalModel:
    """Modes of a fixed-end or free chain system (eqs 15–17).

    ``C h = k^2 J h`` is solved in its symmetric form ``J^-1/2 C J^-1/2``; the poles come from the
    first-order form (any damping); ``decoupled``: the modal damping matrix is diagonal (eq 18).

    Parameters
    ----------
    system : FixedEndSystem or FreeSystem
        The chain's formulation (:meth:`~torsionchain.chain.Chain.fixed_end`, ``.free``).

    Returns
    -------
    ModalModel
        ``k`` [rad/s] ascending (the free system's rigid mode ``k_0 = 0``), the mode shapes ``H``
        (first component 1) and ``H_mass``, the modal ``alpha``, ``gamma``, ``g``, ``beta`` of
        eq 17, ``rho`` (eq 25), ``decoupled`` and the complex ``poles``.

    Raises
    ------
    ValueError
        An elastic mode's eigenvalue came out ``<= 0``: the stiffnesses or inertias span too
        many decades for double precision.

    Warns
    -----
    RuntimeWarning
        The eigenvalue spread bounds the lowest frequencies' relative error above ``1e-6``; or a
        mode's first component is about 0 (it is normalized by its largest one instead).

    Examples
    --------
    The paper's fixed-end chain (section 3 prints ``k = 364, 10243, 29048 1/s``):

    >>> import torsionchain as tc
    >>> modes = tc.modal_analysis(tc.preset_chain("paper").fixed_end())
    >>> [round(float(k), 1) for k in modes.k]                  # rad/s
    [364.6, 10243.3, 29048.2]
    >>> modes.H[:, 0].round(4).tolist()                        # the first mode, h_01 = 1
    [1.0, 1.5553, 2.219]
    >>> float(tc.modal_analysis(tc.preset_chain("paper").free()).k[0])   # the rigid rotation
    0.0
    """
    Md = np.diag(system.M).copy()
    K, B = system.K, system.B
    lam, V = _eigh_generalized(K, Md)
    # A connected free chain (all c > 0) has exactly one rigid-body mode, the smallest eigenvalue;
    # a fixed-end chain has none.  (A relative threshold would zero genuine low modes of stiff,
    # widely spread chains, e.g. stiffness ratio 1e12.)
    n_rigid = 1 if getattr(system, "kind", None) == "free" else 0
    lam = lam.copy()
    lam[:n_rigid] = 0.0
    if n_rigid:
        V = V.copy()
        V[:, 0] = 1.0 / np.sqrt(Md.sum())  # the rigid rotation, exactly (mass-normalized)
    _check_eigenvalues(lam, n_rigid, getattr(system, "kind", ""))
    k = np.sqrt(lam)
    # paper normalization: first component 1
    first = V[0, :]
    small = np.abs(first) < 1e-12 * np.abs(V).max(axis=0)
    if np.any(small):
        warnings.warn("a mode has a first component ~0; normalizing it by its largest component",
                      RuntimeWarning, stacklevel=2)
    pivot = np.where(small, V[np.argmax(np.abs(V), axis=0), np.arange(V.shape[1])], first)
    H = V / pivot
    Mm = H.T @ (Md[:, None] * H)
    Km = H.T @ K @ H
    alpha = np.diag(Mm).copy()
    gamma = np.diag(Km).copy()
    gamma = np.where(lam == 0.0, 0.0, gamma)
    off = lambda X: np.abs(X - np.diag(np.diag(X))).max() / max(np.abs(np.diag(X)).max(), 1e-300)
    ortho = max(off(Mm), off(Km))
    beta = H.T @ B @ H
    coupling, decoupled = _modal_coupling(beta, lam)
    g = Md @ H  # (J 1)^T h_m
    A, _ = system.state_space()
    poles = np.linalg.eigvals(A)
    poles = poles[np.lexsort((poles.imag, np.abs(poles)))]
    return ModalModel(system, k, H, V * np.sign(first)[None, :] if not np.any(small) else V, alpha,
                      gamma, g, beta, decoupled, poles, float(ortho), coupling)
