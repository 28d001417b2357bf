"""Independent reference computations for the core tests (owned by the core tests).

Each function here computes a result by a *different method* from the one the library uses, from
the raw chain parameters ``J``, ``c``, ``b`` only:

* :func:`holzer_response` -- Holzer's transfer method (dynamic stiffness of the chain beyond each
  link, marched from the free end), not a matrix inverse and not a modal sum;
* :func:`exact_static` -- ``C theta = M`` solved in exact rational arithmetic (not the series-spring
  formula the library uses for the fixed-end statics);
* :func:`two_dof_compliance_by_hand` -- Cramer's rule for the 3-body fixed-end chain, written out;
* :func:`augmented_step` -- one exact step with the input *rate* carried as a state, one
  ``scipy.linalg.expm`` of that block (the library uses Van Loan's Gamma/Lambda block, balanced,
  with its own Padé code);
* :func:`link_quadratic_form` -- modal quantities from the link-wise energies (eqs 3, 5, 7) instead of
  the matrix products ``H^T X H``.
"""
from __future__ import annotations

from fractions import Fraction

import numpy as np
import scipy.linalg as sla


def holzer_response(J, c, b, nu, M) -> np.ndarray:
    """Complex amplitudes ``theta_1..theta_N`` of the fixed-end chain under ``M e^{j nu t}``.

    Derivation (Holzer's transfer method in its stable, dynamic-stiffness form).  With
    ``theta_0 = 0`` and the complex link stiffness ``k_s = c_s + j nu b_s``, link ``s`` (bodies
    ``s-1``, ``s``) carries ``T_s = k_s (theta_s - theta_{s-1})``, and mass ``s`` obeys
    ``-nu^2 J_s theta_s + T_s - T_{s+1} = M_s`` with ``T_{N+1} = 0`` (free end).

    Everything beyond link ``s`` answers affinely, ``T_s = P_s theta_s + Q_s``.  At the free end
    ``P_N = nu^2 J_N``, ``Q_N = M_N``.  Eliminating ``theta_{s+1}`` between
    ``T_{s+1} = k (theta_{s+1} - theta_s)`` and ``T_{s+1} = P theta_{s+1} + Q`` (``k = k_{s+1}``,
    ``P = P_{s+1}``, ``Q = Q_{s+1}``) gives ``T_{s+1} = (k P theta_s + k Q) / (k - P)``, hence

        ``P_s = nu^2 J_s + k P / (k - P)``,   ``Q_s = M_s + k Q / (k - P)``.

    At the fixed end ``T_1 = k_1 theta_1 = P_1 theta_1 + Q_1``, so ``theta_1 = Q_1 / (k_1 - P_1)``;
    then ``theta_{s+1} = theta_s + T_{s+1} / k = (k theta_s + Q) / (k - P)``.  (Marching the state
    ``(theta, T)`` from the fixed end instead -- Holzer's original table -- loses digits above the
    highest natural frequency, where both solutions grow.)

    Parameters
    ----------
    J : (N+1,) reduced inertias (``J[0]``, the rotor, is not used: its motion is prescribed)
    c, b : (N,) link stiffnesses and dampings
    nu : float, rad/s
    M : (N,) or (N, r) load amplitudes on masses 1..N (columns: several load cases)

    Returns
    -------
    (N,) or (N, r) complex
    """
    J = np.asarray(J, float)
    c = np.asarray(c, float)
    b = np.asarray(b, float)
    M = np.asarray(M, complex)
    vec = M.ndim == 1
    M = M.reshape(len(c), -1)
    k = c + 1j * nu * b
    n = len(c)
    P = np.empty(n, complex)
    Q = np.empty_like(M)
    P[-1], Q[-1] = nu**2 * J[n], M[-1]
    for s in range(n - 2, -1, -1):              # mass s+1 (row s), link s+1 beyond it (k[s+1])
        kk = k[s + 1]
        P[s] = nu**2 * J[s + 1] + kk * P[s + 1] / (kk - P[s + 1])
        Q[s] = M[s] + kk * Q[s + 1] / (kk - P[s + 1])
    out = np.empty_like(M)
    out[0] = Q[0] / (k[0] - P[0])
    for s in range(n - 1):
        kk = k[s + 1]
        out[s + 1] = (kk * out[s] + Q[s + 1]) / (kk - P[s + 1])
    return out[:, 0] if vec else out


def holzer_compliance(J, c, b, nu) -> np.ndarray:
    """``e(j nu)`` (eq 22) column by column from :func:`holzer_response`, shape ``(len(nu), N, N)``."""
    n = len(c)
    return np.array([holzer_response(J, c, b, w, np.eye(n)) for w in np.atleast_1d(nu)])


def exact_static(c, M) -> np.ndarray:
    """``theta`` with ``C theta = M`` for the fixed-end chain, in exact rational arithmetic.

    ``C`` (eq 14) is assembled from the floats ``c`` taken as exact (``C_ii = c_i + c_{i+1}``,
    ``C_i,i+1 = -c_{i+1}``) and solved by tridiagonal Gaussian elimination in :class:`Fraction`;
    only the result is rounded.  Exact however many decades the stiffnesses span.
    """
    cf = [Fraction(float(x)) for x in c]
    Mf = [Fraction(float(x)) for x in M]
    n = len(cf)
    diag = [cf[i] + (cf[i + 1] if i + 1 < n else 0) for i in range(n)]
    off = [-cf[i + 1] for i in range(n - 1)]
    d, rhs = diag[:], Mf[:]
    for i in range(1, n):                       # forward elimination
        f = off[i - 1] / d[i - 1]
        d[i] -= f * off[i - 1]
        rhs[i] -= f * rhs[i - 1]
    x = [Fraction(0)] * n
    for i in range(n - 1, -1, -1):              # back substitution
        x[i] = (rhs[i] - (off[i] * x[i + 1] if i + 1 < n else 0)) / d[i]
    return np.array([float(v) for v in x])


def two_dof_compliance_by_hand(J, c, b, nu) -> np.ndarray:
    """``e(j nu)`` of the 3-body fixed-end chain (2 dof) by Cramer's rule.

    With ``k_s = c_s + j nu b_s`` the dynamic stiffness of masses 1, 2 is
    ``D = [[k1 + k2 - nu^2 J1, -k2], [-k2, k2 - nu^2 J2]]``, so
    ``e = [[k2 - nu^2 J2, k2], [k2, k1 + k2 - nu^2 J1]] / det D`` with
    ``det D = (k1 + k2 - nu^2 J1)(k2 - nu^2 J2) - k2^2``.
    """
    J1, J2 = float(J[1]), float(J[2])
    k1 = c[0] + 1j * nu * b[0]
    k2 = c[1] + 1j * nu * b[1]
    d11, d22 = k1 + k2 - nu**2 * J1, k2 - nu**2 * J2
    det = d11 * d22 - k2**2
    return np.array([[d22, k2], [k2, d11]]) / det


def augmented_step(A, Bu, x0, u0, u1, h) -> np.ndarray:
    """State after one step ``h`` of ``x' = A x + Bu u`` with ``u`` linear from ``u0`` to ``u1``.

    The input and its (constant) rate are states: ``z = [x, u, r]``, ``x' = A x + Bu u``, ``u' = r``,
    ``r' = 0``, so ``z(h) = e^{Z h} z(0)`` with ``Z = [[A, Bu, 0], [0, 0, I], [0, 0, 0]]`` and
    ``z(0) = [x0, u0, (u1 - u0) / h]`` (exact for a linear input; ``u1 = u0`` is the constant hold).
    """
    n2, m = np.shape(Bu)
    Z = np.zeros((n2 + 2 * m, n2 + 2 * m))
    Z[:n2, :n2] = A
    Z[:n2, n2:n2 + m] = Bu
    Z[n2:n2 + m, n2 + m:] = np.eye(m)
    u0, u1 = np.asarray(u0, float), np.asarray(u1, float)
    z0 = np.concatenate([np.asarray(x0, float), u0, (u1 - u0) / h])
    return (sla.expm(Z * h) @ z0)[:n2]


def link_quadratic_form(J, k, H, fixed_end: bool = True) -> tuple:
    """Modal forms from the link-wise energies of the mode shapes (paper eqs 3, 5, 7).

    For mode shapes ``H`` (columns) of the fixed-end chain (``theta_0 = 0`` prepended), the link
    deflections are ``D = diff([0, h])``; then ``alpha_m = sum_s J_s h_ms^2`` (kinetic energy, eq 3)
    and ``X_ml = sum_s k_s D_sm D_sl`` (eq 5 with ``k = c``: ``gamma``; eq 7 with ``k = b``: ``beta``).

    Returns ``(alpha, X)``: the vector of modal inertias and the matrix ``X``.
    """
    H = np.asarray(H, float)
    Jb = np.asarray(J, float)[1:] if fixed_end else np.asarray(J, float)
    Hp = np.vstack([np.zeros((1, H.shape[1])), H]) if fixed_end else H
    D = np.diff(Hp, axis=0)
    alpha = np.sum(Jb[:, None] * H**2, axis=0)
    X = D.T @ (np.asarray(k, float)[:, None] * D)
    return alpha, X
