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
  the matrix products ``H^T X H``;
* :func:`solve_ivp` -- scipy's ``solve_ivp`` that fails the test with the solver's own message when
  the reference integration did not finish (every ODE reference in the tests goes through it).
"""
from __future__ import annotations

from fractions import Fraction

import numpy as np
import scipy.integrate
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


def solve_ivp(fun, t_span, y0, **kw):
    """``scipy.integrate.solve_ivp(fun, t_span, y0, **kw)``, checked: a reference that stopped early
    (step size underflow, too much work, an event with ``terminal`` is *not* a failure) fails the
    test with the solver's message and where it stopped, never later with a shape error."""
    sol = scipy.integrate.solve_ivp(fun, t_span, y0, **kw)
    if sol.status < 0:
        raise AssertionError(f"reference solve_ivp({kw.get('method', 'RK45')}) failed at t = {sol.t[-1]!r} "
                             f"of {tuple(t_span)!r}: {sol.message}")
    return sol


def backlash_chain_reference(J, c, b, half_gap, eps, t_eval, s0, mode0, breaks=(), rtol=1e-12, atol=1e-15,
                             method="DOP853"):
    """The fixed-end chain with ElastoBacklash links, in absolute reduced angles, integrated by
    scipy with every contact change located as an event and the integration restarted there.

    A body-0 acceleration ``eps(t)`` drives bodies ``1..N-1``; link ``k`` (bodies ``k``, ``k+1``,
    deformation ``e``) with half gap ``g = half_gap[k] > 0`` is in one of three modes: ``+1``
    (``c (e - g) + b e'``), ``0`` (no torque), ``-1`` (``c (e + g) + b e'``); ``g = 0`` is the
    linear link.  Within a mode the right-hand side is linear, ``s' = A s + f + e0 eps(t)``, and
    smooth (DOP853 by default; ``Radau``/``BDF`` get the exact Jacobian ``A``); the guards (gap: ``e - g`` rising,
    ``e + g`` falling; contact: the torque crossing 0) end the piece, and the next mode follows from
    which guard fired.  ``breaks`` are the input's kinks (integrated up to, never across; ``eps`` is read on the
    piece's own side of them, since an implicit method's last stage sits on the end point).  The
    mode is an explicit state of the reference, not derived from the state, so a restart on a guard
    does not fire it again.  Returns ``(s at t_eval, the list of (time, link, new mode))``.
    """
    J, c, b, half_gap = (np.asarray(a, float) for a in (J, c, b, half_gap))
    n = J.size
    mode = [int(m) for m in mode0]

    def torque_row(k, m):
        """``(row, const)`` with link k's torque ``row @ s + const`` in mode ``m``."""
        row = np.zeros(2 * n)
        if half_gap[k] > 0 and m == 0:
            return row, 0.0
        row[[k + 1, k]], row[[n + k + 1, n + k]] = (c[k], -c[k]), (b[k], -b[k])
        return row, (-c[k] * m * half_gap[k] if half_gap[k] > 0 else 0.0)

    def system():
        """``s' = A s + f + e0 eps(t)`` in the current modes (linear in each)."""
        rows = [torque_row(k, mode[k]) for k in range(n - 1)]
        T, t0 = np.array([r for r, _ in rows]), np.array([k0 for _, k0 in rows])
        D = np.zeros((n, n - 1))                  # body j gets +T_j (link j, j+1) - T_{j-1}
        for k in range(n - 1):
            D[k + 1, k] -= 1.0 / J[k + 1]
            if k + 1 < n - 1:
                D[k + 1, k + 1] += 1.0 / J[k + 1]
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        A[n:] = D @ T
        f = np.r_[np.zeros(n), D @ t0]
        return A, f

    def guards():
        evs, what = [], []
        for k in range(n - 1):
            if half_gap[k] <= 0:
                continue
            if mode[k] == 0:
                for new, sign in ((1, 1.0), (-1, -1.0)):
                    f = (lambda k, sign: lambda t, s: sign * (s[k + 1] - s[k]) - half_gap[k])(k, sign)
                    f.terminal, f.direction = True, 1.0
                    evs.append(f)
                    what.append((k, new))
            else:
                m = mode[k]
                row, k0 = torque_row(k, m)
                f = (lambda row, k0, m: lambda t, s: m * (row @ s + k0))(row, k0, m)
                f.terminal, f.direction = True, -1.0
                evs.append(f)
                what.append((k, 0))
        return evs, what

    t_eval = np.asarray(t_eval, float)
    knots = sorted({float(t_eval[0]), float(t_eval[-1]), *(float(x) for x in breaks
                                                            if t_eval[0] < x < t_eval[-1])})
    out = np.empty((t_eval.size, 2 * n))
    s, events = np.asarray(s0, float), []
    out[0] = s
    for a, z in zip(knots[:-1], knots[1:]):
        t = a
        while t < z:
            evs, what = guards()
            A, f = system()

            inner = (a + 1e-12 * (z - a), z - 1e-12 * (z - a))

            def rhs(t, s, A=A, f=f, inner=inner):
                d = A @ s + f
                d[n] += eps(min(max(t, inner[0]), inner[1]))    # this piece's side of a kink
                return d

            jac = {"jac": A} if method in ("Radau", "BDF") else {}
            sol = solve_ivp(rhs, (t, z), s, method=method, rtol=rtol, atol=atol, events=evs or None,
                            dense_output=True, **jac)
            end = float(sol.t[-1])
            inside = (t_eval > t) & (t_eval <= end)
            if inside.any():
                out[inside] = sol.sol(t_eval[inside]).T
            if sol.status == 1:                                  # a guard fired: switch its link
                i = next(i for i, te in enumerate(sol.t_events) if te.size)
                t, s = float(sol.t_events[i][0]), sol.y_events[i][0]
                k, new = what[i]
                mode[k] = new
                events.append((t, k, new))
                if len(events) > 100_000:
                    raise AssertionError("reference: more than 1e5 contact changes (chattering)")
            else:
                t, s = z, sol.y[:, -1]
    return out, events
