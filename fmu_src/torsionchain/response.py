"""Dynamic errors of the chain in closed form (paper sections 3 and 4).

* :func:`static_error` — the static deformation under a constant load.
* :func:`dynamic_compliance` — ``e_sr(j nu)`` (eq 22) by a direct solve,
  exact for any damping; :func:`dynamic_compliance_modal` is the modal sum of
  eq 22 itself (decoupled damping only).
* :func:`kinematic_transfer` — ``sigma_s(j nu)`` (eq 23).
* :func:`harmonic_error` — the steady-state error under
  ``M3 = -M30 + M31 sin(nu t)`` (eq 24), amplitude and phase for each mass.
* :func:`transient_error` — the error under a prescribed rotor acceleration,
  Duhamel's integral (eq 26) in closed form for a piecewise-constant
  acceleration, with the first-mode approximation (eq 27) and its error.
* :func:`duhamel` — Duhamel's integral for any sampled acceleration profile
  (exact for its piecewise-linear interpolant), vectorized with a recursive
  filter: the batch path for long runs.

The time-domain functions decompose the response into first-order complex
modes.  With decoupled damping these are the paper's modes (eq 18, two poles
each); otherwise they are the complex modes of the first-order system.  The
choice is reported in the result's ``method``; decoupling is never assumed
silently.

This module is long because the static, harmonic and transient errors share one pole form
(:func:`pole_form`) and the batch path its discretization, and each public function carries its
numpydoc sections with a runnable example; each part is a short function.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from . import kernels
from .linalg import phi1 as _phi1, phi2 as _phi2
from .modal import ModalModel, modal_analysis, modal_poles
from .params import Load
from .profiles import PiecewiseConstantAcceleration
from .stepper import ChainResponse, NonFiniteInput, discretize, propagate
from .threads import single_blas_thread

__all__ = [
    "StaticErrorResult",
    "HarmonicErrorResult",
    "FrequencyResponse",
    "TransientErrorResult",
    "static_error",
    "dynamic_compliance",
    "dynamic_compliance_modal",
    "kinematic_transfer",
    "frequency_response",
    "harmonic_error",
    "transient_error",
    "duhamel",
    "batch_response",
    "batch_method",
    "PoleForm",
    "pole_form",
]

#: deprecated names of the result types (they read like exceptions), kept for one release as
#: aliases that warn (:func:`__getattr__`)
_DEPRECATED_NAMES = {"StaticError": "StaticErrorResult", "HarmonicError": "HarmonicErrorResult",
                     "TransientError": "TransientErrorResult"}


def __getattr__(name: str):
    """A deprecated alias of :data:`_DEPRECATED_NAMES`, with a :class:`DeprecationWarning` (PEP 562)."""
    new = _DEPRECATED_NAMES.get(name)
    if new is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    warnings.warn(f"torsionchain.response.{name} is renamed {new} (a result, not an exception); "
                  f"the old name goes in the next release", DeprecationWarning, stacklevel=2)
    return globals()[new]


# ----------------------------------------------------------------------------- results
@dataclass
class StaticErrorResult:
    """Static deformation ``theta = C^-1 M`` and its principal coordinates ``z_m0``."""

    theta: np.ndarray
    z: np.ndarray


@dataclass
class HarmonicErrorResult:
    """Steady-state error ``theta_s(t) = static_s + amplitude_s sin(nu t + phase_s)`` (eq 24).

    ``z_amplitude``/``z_phase`` are the principal-coordinate terms ``z~_m`` (decoupled damping only,
    else NaN).  Angles in rad, phases in rad.
    """

    nu: float
    static: np.ndarray
    amplitude: np.ndarray
    phase: np.ndarray
    z_static: np.ndarray
    z_amplitude: np.ndarray
    z_phase: np.ndarray
    method: str

    def __call__(self, t) -> np.ndarray:
        t = np.asarray(t, float)[..., None]
        return self.static + self.amplitude * np.sin(self.nu * t + self.phase)


@dataclass
class FrequencyResponse:
    """``e[k, s, r] = e_sr(j nu_k)`` [rad/(N·m)] and ``sigma[k, s] = sigma_s(j nu_k)`` [s²]."""

    nu: np.ndarray
    e: np.ndarray
    sigma: np.ndarray


class TransientErrorResult(ChainResponse):
    """Transient deformation under a prescribed rotor acceleration (eq 26): a
    :class:`~torsionchain.stepper.ChainResponse` of the fixed-end system (``states`` are
    ``theta1..N``, ``dtheta1..N``, the full modal sum) whose ``outputs`` are the first-mode
    approximation ``theta1_first_mode..`` (eq 27).

    Attributes
    ----------
    theta, theta_dot : (n, dof) — the full modal sum (``x``, ``xdot``)
    theta_first_mode : (n, dof) — eq 27, the first mode only (``outputs``)
    first_mode_error : (dof,) — ``max_t |theta - theta_first_mode|``
    method : "modal" (decoupled, eq 26) or "complex-modes" (also ``info["method"]``)
    """

    def __init__(self, time, theta, theta_dot, theta_first_mode, first_mode_error, method: str, system):
        n = np.shape(theta)[1]
        super().__init__(time, theta, theta_dot, None, system, outputs=theta_first_mode,
                         output_labels=[f"theta{s}_first_mode" for s in range(1, n + 1)],
                         title="transient error (eq 26)", info={"method": method})
        self.first_mode_error = np.asarray(first_mode_error, dtype=float)
        self.method = method

    theta = ChainResponse.x
    theta_dot = ChainResponse.xdot

    @property
    def theta_first_mode(self) -> np.ndarray:
        return self.outputs


# ----------------------------------------------------------------------------- frequency domain
def _dynamic_stiffness(system, nu: float) -> np.ndarray:
    return system.K - nu**2 * system.M + 1j * nu * system.B


def dynamic_compliance(system, nu) -> np.ndarray:
    """``e(j nu) = (C - nu^2 J + j nu B)^-1`` (eq 22), shape ``(len(nu), n, n)``; exact for any damping."""
    nu = np.atleast_1d(np.asarray(nu, float))
    return np.array([np.linalg.inv(_dynamic_stiffness(system, w)) for w in nu])


def dynamic_compliance_modal(modal: ModalModel, nu) -> np.ndarray:
    """The modal sum of eq 22: ``e_sr = sum_m h_ms h_mr / (alpha_m p^2 + beta_m p + gamma_m)``, ``p = j nu``.

    Raises ``ValueError`` if the damping does not decouple the modes.
    """
    if not modal.decoupled:
        raise ValueError(f"damping couples the modes (coupling {modal.coupling:.2e}); "
                         "eq 22 does not apply, use dynamic_compliance()")
    nu = np.atleast_1d(np.asarray(nu, float))
    p = 1j * nu[:, None]
    den = modal.alpha * p**2 + np.diag(modal.beta) * p + modal.gamma  # (n_nu, modes)
    return np.einsum("sm,rm,km->ksr", modal.H, modal.H, 1.0 / den)


def kinematic_transfer(system, nu) -> np.ndarray:
    """``sigma_s(j nu) = [e(j nu) J 1]_s`` (eq 23), shape ``(len(nu), n)`` [s²]."""
    e = dynamic_compliance(system, nu)
    return e @ np.diag(system.M)


def frequency_response(system, nu) -> FrequencyResponse:
    """The dynamic compliances ``e_sr(j nu)`` (eq 22) and kinematic transfers ``sigma_s(j nu)``
    (eq 23) on a grid of frequencies, by a direct solve: exact for any damping.

    Parameters
    ----------
    system : FixedEndSystem or FreeSystem
        The chain's formulation.
    nu : float or array_like, shape (k,)
        Frequencies [rad/s].

    Returns
    -------
    FrequencyResponse
        ``nu`` (k,), ``e`` (k, n, n) [rad/(N m)] (``e[k, s, r]``: coordinate ``s`` per unit
        torque on ``r``) and ``sigma`` (k, n) [s^2].

    Raises
    ------
    numpy.linalg.LinAlgError
        Where ``C - nu^2 J + j nu B`` is singular: ``nu = 0`` for the free system, or a natural
        frequency of an undamped one.

    Examples
    --------
    At ``nu = 0`` the last mass's compliance is the springs in series, ``1/c1 + 1/c2 + 1/c3``:

    >>> import torsionchain as tc
    >>> fr = tc.frequency_response(tc.preset_chain("paper").fixed_end(), [0.0, 100.0])
    >>> fr.e.shape, f"{fr.e[0, 2, 2].real:.6e}"               # rad/(N m)
    ((2, 3, 3), '2.777778e-06')
    """
    nu = np.atleast_1d(np.asarray(nu, float))
    e = dynamic_compliance(system, nu)
    return FrequencyResponse(nu, e, e @ np.diag(system.M))


# ----------------------------------------------------------------------------- static and harmonic
def _static_solve(system, M) -> np.ndarray:
    """``C^-1 M``.  For the fixed-end chain in closed form (series springs): link ``s`` carries
    ``sum_{j >= s} M_j``, so ``theta_s = sum_{i <= s} (sum_{j >= i} M_j) / c_i``.  This is exact
    to rounding even when the stiffnesses span many decades, where assembling ``C``
    (``c_s + c_{s+1}``) already loses ``eps * c_max / c_min``."""
    M = np.asarray(M, float)
    chain = getattr(system, "chain", None)
    if getattr(system, "kind", None) == "fixed-end" and chain is not None and M.ndim == 1:
        link_torque = np.cumsum(M[::-1])[::-1]
        return np.cumsum(link_torque / chain.c)
    return np.linalg.solve(system.K, M)


def static_error(system, M) -> StaticErrorResult:
    """Static deformation under constant generalized torques: ``theta = C^-1 M``.

    For the fixed-end system and ``M = (0, .., -M30)`` this is ``Delta_s`` of eq 24, solved there
    in closed form (springs in series): exact to rounding for any spread of the stiffnesses.

    Parameters
    ----------
    system : FixedEndSystem or FreeSystem
        The chain's formulation (:meth:`~torsionchain.chain.Chain.fixed_end`).
    M : array_like, shape (n,)
        Generalized torques on the system's coordinates [N m], on the motor axis (eq 9); for the
        fixed-end system on masses 1..N.

    Returns
    -------
    StaticErrorResult
        ``theta`` (n,) [rad] and the principal coordinates ``z`` (n,), ``z_m0 = M^T h_m / gamma_m``.

    Raises
    ------
    numpy.linalg.LinAlgError
        For the free system: its ``C`` is singular (the rigid-body mode); use the fixed-end system.

    Examples
    --------
    The paper's chain under a drag of 10 N m on the last mass; the springs in series give
    ``theta_3 = -10 (1/c1 + 1/c2 + 1/c3)``:

    >>> import torsionchain as tc
    >>> res = tc.static_error(tc.preset_chain("paper").fixed_end(), [0.0, 0.0, -10.0])
    >>> [f"{x:.4e}" for x in res.theta]                       # rad
    ['-1.2500e-05', '-1.9444e-05', '-2.7778e-05']
    """
    M = np.asarray(M, float)
    theta = _static_solve(system, M)
    modal = modal_analysis(system)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (modal.H.T @ M) / modal.gamma          # z_m0 = M^T h_m / gamma_m
    return StaticErrorResult(theta, z)


def harmonic_error(system, load: Load, body: int | None = None) -> HarmonicErrorResult:
    """Steady-state error under the drag ``M_body = -M30 + M31 sin(nu t)`` (eq 24).

    Exact for any damping (a direct solve of eq 22); with decoupled damping also the paper's
    principal-coordinate terms.

    Parameters
    ----------
    system : FixedEndSystem or FreeSystem
        Its damping is used as it is: for the paper's positional damping build the chain with
        ``Damping("positional", psi, nu)`` at the load's ``nu``.
    load : Load
        ``M30``, ``M31`` [N m] on the motor axis and ``nu`` [rad/s].
    body : int, optional
        The loaded coordinate, 0-based (fixed-end: mass ``body + 1``); default the last, the
        actuating element.

    Returns
    -------
    HarmonicErrorResult
        ``static``, ``amplitude`` [rad] and ``phase`` [rad] of every coordinate (calling it,
        ``res(t)``, gives ``theta(t)``); ``method`` ``"modal"`` (decoupled damping; ``z_static``,
        ``z_amplitude``, ``z_phase`` hold the terms ``z~_m``) or ``"direct"`` (those are NaN).

    Raises
    ------
    numpy.linalg.LinAlgError
        For the free system: its ``C`` is singular (the rigid-body mode); use the fixed-end system.
    IndexError
        ``body`` is not a coordinate of ``system``.

    Examples
    --------
    The paper's load case (section 3): positional damping ``psi = 0.4`` at ``nu = 350 rad/s``:

    >>> import torsionchain as tc
    >>> from torsionchain.params import Damping
    >>> chain = tc.preset_chain("paper").with_damping(Damping("positional", psi=0.4, nu=350.0))
    >>> res = tc.harmonic_error(chain.fixed_end(), tc.Load(M30=10.0, M31=50.0, nu=350.0))
    >>> res.method, [f"{a:.4e}" for a in res.amplitude]      # rad
    ('modal', ['6.1898e-04', '9.6270e-04', '1.3737e-03'])
    """
    n = system.n_dof
    r = n - 1 if body is None else body
    e0 = _static_solve(system, np.eye(n)[r])
    e = dynamic_compliance(system, load.nu)[0][:, r]
    modal = modal_analysis(system)
    static = -load.M30 * e0
    z_static = -load.M30 * modal.H[r, :] / modal.gamma
    if modal.decoupled:
        p = 1j * load.nu
        zc = load.M31 * modal.H[r, :] / (modal.alpha * p**2 + np.diag(modal.beta) * p + modal.gamma)
        z_amp, z_ph, method = np.abs(zc), np.angle(zc), "modal"
    else:
        z_amp = z_ph = np.full(n, np.nan)
        method = "direct"
    return HarmonicErrorResult(float(load.nu), static, load.M31 * np.abs(e), np.angle(e),
                         z_static, z_amp, z_ph, method)


# ----------------------------------------------------------------------------- pole form
@dataclass
class PoleForm:
    """First-order modal form: ``q_j' = p_j q_j + b_j u``, ``x = Re(Cx q)``, ``x' = Re(Cv q)``.

    ``group[j]`` is the index of the (undamped) mode that pole ``j`` belongs to, ascending in
    frequency; the first mode is ``group == 0``.
    """

    p: np.ndarray
    b: np.ndarray
    Cx: np.ndarray
    Cv: np.ndarray
    group: np.ndarray
    method: str


def pole_form(system, modal: ModalModel | None = None) -> PoleForm:
    """Decompose a fixed-end system into first-order modes (paper modes if damping decouples)."""
    modal = modal_analysis(system) if modal is None else modal
    F = system.F
    if modal.decoupled and np.all(modal.gamma > 0):
        ps, bs, cx, cv, grp = [], [], [], [], []
        for m in range(modal.n_modes):
            a, bt, g = modal.alpha[m], modal.beta[m, m], modal.gamma[m]
            p1, p2 = modal_poles(a, bt, g)          # a double pole nudged apart
            w = modal.H[:, m] / (a * (p1 - p2))  # z = (q1 - q2) / (alpha (p1 - p2))
            f = modal.H[:, m] @ F                   # Z_m = h_m^T F u
            for pk, sgn in ((p1, 1.0), (p2, -1.0)):
                ps.append(pk)
                bs.append(f)
                cx.append(sgn * w)
                cv.append(sgn * pk * w)
                grp.append(m)
        return PoleForm(np.array(ps), np.array(bs, dtype=complex), np.array(cx).T, np.array(cv).T,
                        np.array(grp), "modal")
    A, Bu = system.state_space()
    lam, V = np.linalg.eig(A)
    order = np.argsort(np.abs(lam))
    lam, V = lam[order], V[:, order]
    n = system.n_dof
    b = np.linalg.solve(V, Bu.astype(complex))
    # group complex-conjugate pairs into modes by ascending |p|
    group = np.empty(lam.size, int)
    g, j = 0, 0
    while j < lam.size:
        group[j] = g
        if j + 1 < lam.size and abs(lam[j + 1] - np.conj(lam[j])) <= 1e-9 * abs(lam[j]) and lam[j].imag != 0:
            group[j + 1] = g
            j += 1
        j += 1
        g += 1
    return PoleForm(lam, b, V[:n, :], V[n:, :], group, "complex-modes")


# ----------------------------------------------------------------------------- transient
def _combine(pf: PoleForm, q: np.ndarray, mask=None):
    Cx, Cv = pf.Cx, pf.Cv
    if mask is not None:
        Cx, Cv = Cx[:, mask], Cv[:, mask]
        q = q[:, mask]
    return (q @ Cx.T).real, (q @ Cv.T).real


def transient_error(system, profile: PiecewiseConstantAcceleration, time, M_N: float = 0.0) -> TransientErrorResult:
    """Deformation of the fixed-end system under a piecewise-constant rotor acceleration (eq 26).

    Exact in closed form: each jump ``Delta eps_i`` at ``t_i`` excites every first-order mode with
    ``q_j(t) = b_j Delta eps_i (e^{p_j (t - t_i)} - 1) / p_j``.  Starts at rest.

    Parameters
    ----------
    system : FixedEndSystem
        The chain with its rotor's motion prescribed (:meth:`~torsionchain.chain.Chain.fixed_end`);
        any damping (decoupled: the paper's modes; else complex modes, see ``method``).
    profile : PiecewiseConstantAcceleration
        The rotor's acceleration ``phi_0''(t)`` (e.g. :func:`~torsionchain.profiles.trapezoid`).
    time : array_like, shape (m,)
        The times [s] to evaluate at.
    M_N : float
        A constant generalized torque on the last mass from ``t = 0`` [N m] (the paper takes the
        external moments as zero here).

    Returns
    -------
    TransientErrorResult
        A :class:`~torsionchain.timeresp.TimeResponse`: ``theta``, ``theta_dot`` (m, n) [rad,
        rad/s] (the full modal sum), ``theta_first_mode`` (eq 27), ``first_mode_error`` (n,)
        ``max_t |theta - theta_first_mode|`` and ``method``.

    Examples
    --------
    The paper's run-up and braking (section 4) with stiffness-proportional damping
    ``b = lambda c`` (``lambda = 1.5e-5 s``: first-mode decay ``n1 = lambda k1^2 / 2 = 1 1/s``):

    >>> import numpy as np
    >>> import torsionchain as tc
    >>> from torsionchain.params import Damping
    >>> chain = tc.preset_chain("paper").with_damping(Damping("proportional", lam=1.5e-5))
    >>> t = np.linspace(0.0, 8.0, 8001)                       # s
    >>> res = tc.transient_error(chain.fixed_end(), tc.trapezoid(eps0=10.0, tp=3.0), t)
    >>> res.method, f"{np.abs(res.theta[:, 2]).max():.3e}"    # the last mass's peak [rad]
    ('modal', '2.204e-04')
    >>> bool(res.first_mode_error[2] < 1e-3 * np.abs(res.theta[:, 2]).max())   # eq 27 suffices
    True
    """
    t = np.asarray(time, float)
    pf = pole_form(system)
    q = np.zeros((t.size, pf.p.size), complex)
    for ti, dj in zip(profile.times, profile.jumps):
        tau = np.maximum(t - ti, 0.0)[:, None]
        q += dj * pf.b[:, 0][None, :] * tau * _phi1(pf.p[None, :] * tau)
    if M_N:
        tau = np.maximum(t, 0.0)[:, None]
        q += M_N * pf.b[:, 1][None, :] * tau * _phi1(pf.p[None, :] * tau)
    th, thd = _combine(pf, q)
    th1, _ = _combine(pf, q, pf.group == 0)
    return TransientErrorResult(t, th, thd, th1, np.abs(th - th1).max(axis=0), pf.method, system)


def _half_poles(pf: PoleForm):
    """Indices of the poles to filter and their weights: one of each conjugate pair (weight 2)."""
    keep, weight = [], []
    for j, pj in enumerate(pf.p):
        if pj.imag > 0:
            keep.append(j)
            weight.append(2.0)
        elif pj.imag == 0:
            keep.append(j)
            weight.append(1.0)
    keep = np.array(keep, int)
    # every pole with Im < 0 must have its conjugate among the kept ones
    if 2 * np.sum(np.array(weight) == 2.0) + np.sum(np.array(weight) == 1.0) != pf.p.size:
        raise ValueError("pole form: complex poles are not in conjugate pairs")
    return keep, np.array(weight)


def _filter_poles(pf: PoleForm, t, u, hold: str = "foh"):
    """Run the first-order modal recursions (FOH-exact) on a uniform grid; one pole per conjugate pair."""
    from scipy.signal import lfilter  # noqa: PLC0415  (kept out of the FMU runtime)

    t = np.asarray(t, float)
    h = float(t[1] - t[0])
    if not np.allclose(np.diff(t), h, rtol=1e-9, atol=0):
        raise ValueError("time: must be a uniform grid")
    keep, weight = _half_poles(pf)
    p = pf.p[keep]
    z = p * h
    E = np.exp(z)
    if hold == "foh":
        a1 = h * _phi2(z)
        a0 = h * _phi1(z) - a1
    else:
        a1 = np.zeros_like(z)
        a0 = h * _phi1(z)
    f = u @ pf.b[keep].T  # (n, kept poles)
    q = np.empty((t.size, keep.size), complex)
    for j in range(keep.size):
        zi = np.array([-a1[j] * f[0, j]])  # q_0 = 0: the response starts at rest
        q[:, j] = lfilter(np.array([a1[j], a0[j]]), np.array([1.0, -E[j]]), f[:, j], zi=zi)[0]
    return keep, weight, q


def _real_combine(C, keep, weight, q, mask=None):
    Ck = C[:, keep] * weight
    if mask is not None:
        Ck = Ck[:, mask]
        q = q[:, mask]
    return q.real @ Ck.real.T - q.imag @ Ck.imag.T


def batch_response(system, time, eps, M_N=None, rates: bool = False, hold: str = "foh"):
    """The fast batch path: ``theta(t)`` (and ``theta'(t)`` if ``rates``) of a fixed-end system
    under sampled inputs.

    Inputs are sampled on a uniform grid and interpolated linearly (``hold="foh"``) or held over
    each step (``"zoh"``; exact for piecewise-constant inputs switching on the grid), starting at
    rest.  It is the exact discretization of :mod:`torsionchain.stepper` (one matrix
    exponential, any damping), ``x_{k+1} = Phi x_k + G0 u_k + G1 u_{k+1}``, run by

    * :func:`torsionchain.kernels.lanes_response` (numba installed, at most
      :data:`~torsionchain.kernels.MAX_STATES` states): the recursion in 16 SIMD lanes of
      256-sample blocks, compiled, no BLAS (:func:`batch_method` names the kernel used);
    * else :func:`torsionchain.stepper.propagate`: blocks of 16 steps as matrix products on one
      BLAS thread (:func:`torsionchain.threads.single_blas_thread`: threads only cost on these small blocks).

    Both add the subnormal guard (``1e-250`` of the inputs' scale, from the block sums) and
    refuse non-finite inputs, naming the field; they agree to ~1e-13 relative.

    Parameters
    ----------
    system : FixedEndSystem
        The chain with its rotor's motion prescribed; any damping.
    time : array_like, shape (m,)
        A uniform, increasing grid [s] of at least 2 samples.
    eps : float or array_like, shape (m,)
        The rotor's acceleration ``phi_0''`` at the samples [rad/s^2].
    M_N : float or array_like, shape (m,), optional
        A generalized torque on the last mass at the samples [N m].
    rates : bool
        Also return ``theta'``.
    hold : {"foh", "zoh"}
        Linear interpolation of the samples, or each held over its step.

    Returns
    -------
    theta : ndarray, shape (m, n)
        [rad]; with ``rates`` the pair ``(theta, theta_dot)``, ``theta_dot`` [rad/s].

    Raises
    ------
    ValueError
        ``time`` not a uniform increasing 1-D grid of at least 2 samples; an input not finite
        (the message names ``eps`` or ``M_N``).

    Examples
    --------
    The paper's trapezoid switches on the grid, so the held samples give the closed form of
    :func:`transient_error` (8000 steps of a stable recursion: rounding about
    ``4 (m + 64) eps k3 / k1``, 6e-10 relative):

    >>> import numpy as np
    >>> import torsionchain as tc
    >>> from torsionchain.params import Damping
    >>> fixed = tc.preset_chain("paper").with_damping(Damping("proportional", lam=1.5e-5)).fixed_end()
    >>> t = np.linspace(0.0, 8.0, 8001)                       # s
    >>> move = tc.trapezoid(eps0=10.0, tp=3.0)
    >>> theta = tc.batch_response(fixed, t, move.eps(t), hold="zoh")
    >>> exact = tc.transient_error(fixed, move, t).theta
    >>> theta.shape, bool(np.abs(theta - exact).max() < 1e-9 * np.abs(exact).max())
    ((8001, 3), True)
    """
    t = np.asarray(time, float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"time: needs a 1-D grid of at least 2 samples, got shape {t.shape}")
    h = float(t[1] - t[0])
    if not h > 0 or abs((t[-1] - t[0]) - h * (t.size - 1)) > 1e-9 * abs(t[-1] - t[0]):
        raise ValueError("time: must be a uniform, increasing grid")
    n = system.n_dof
    A, Bu = system.state_space()
    C = np.eye(2 * n)[: (2 * n if rates else n)]
    u = _batch_samples(t.size, eps, M_N)
    y = None
    if kernels.supports(A.shape[0]):               # compiled, no BLAS: no thread limit to set
        d = _cached_discretization(A, Bu[:, :u.shape[1]], h, hold)
        y = kernels.lanes_response(_lane_maps(d), u, C.shape[0], _OFFSET_REL)   # None: not finite
    if y is None:
        y = _numpy_batch(A, Bu, h, hold, u, C, t.size, eps, M_N)
    return (y[:, :n], y[:, n:]) if rates else y


def _numpy_batch(A, Bu, h, hold, u, C, N, eps, M_N):
    """The numpy block products (:func:`torsionchain.stepper.propagate`) on one BLAS thread."""
    with single_blas_thread():                     # small blocks: BLAS threads only cost
        d = _cached_discretization(A, Bu[:, :u.shape[1]], h, hold)
        y = None
        if N > 2 * _BLOCK:
            try:                                   # offset and finite check from the block sums
                with np.errstate(over="ignore", invalid="ignore"):     # the retry below warns
                    y = propagate(d, u, C, block=_BLOCK, auto_offset=_OFFSET_REL)
            except NonFiniteInput:
                y = None                           # look closer below (and raise with the name)
        if y is None:
            u, offset = _batch_inputs(N, eps, M_N)
            y = propagate(d, u, C, block=_BLOCK, u_offset=offset)
    return y


_BLOCK = 16                                        # steps per block of propagate
_OFFSET_REL = 1e-250                               # the subnormal guard, relative to the inputs


_DISCRETIZATIONS: dict = {}


def batch_method(system) -> str:
    """The kernel :func:`batch_response` runs for ``system``: ``"numba-lanes"`` (the compiled
    kernel, :mod:`torsionchain.kernels`) or ``"numpy-blocks"`` (:func:`torsionchain.stepper.propagate`)."""
    return kernels.METHOD if kernels.supports(2 * system.n_dof) else "numpy-blocks"


def _lane_maps(d):
    """The kernel's block maps of ``d`` (:func:`torsionchain.kernels.lane_maps`), cached on ``d``."""
    mp = d.__dict__.get("_lane_maps")
    if mp is None:
        mp = d.__dict__["_lane_maps"] = kernels.lane_maps(d.Phi, d.G0, d.G1)
    return mp


def _cached_discretization(A, Bu, h: float, hold: str):
    """:func:`torsionchain.stepper.discretize`, cached for repeated runs of the same system and
    step (it also carries the cached block maps of :func:`~torsionchain.stepper.propagate`)."""
    key = (A.shape, A.tobytes(), Bu.shape, Bu.tobytes(), h, hold)
    d = _DISCRETIZATIONS.get(key)
    if d is None:
        if len(_DISCRETIZATIONS) >= 8:
            _DISCRETIZATIONS.pop(next(iter(_DISCRETIZATIONS)))
        d = _DISCRETIZATIONS[key] = discretize(A, Bu, h, hold)
    return d


def _batch_samples(N: int, eps, M_N):
    """The input samples ``(N, m)``: a view of ``eps`` where it can be."""
    cols = [np.broadcast_to(np.asarray(v, float), (N,)) for v in ((eps,) if M_N is None else (eps, M_N))]
    if len(cols) == 1:
        return np.ascontiguousarray(cols[0]).reshape(N, 1)
    u = np.empty((N, len(cols)))
    for j, c in enumerate(cols):
        u[:, j] = c
    return u


def _batch_inputs(N: int, eps, M_N):
    """The input samples ``(N, m)`` (see :func:`_batch_samples`) and the offset that keeps
    decaying states out of the subnormal range (10-100x slower arithmetic), from the inputs.

    The offset is ``1e-250`` of the inputs' RMS, added by :func:`torsionchain.stepper.propagate`
    without a copy; it changes the result by a relative 1e-250.  Non-finite inputs raise.
    The batch path takes this slower road only where ``propagate``'s own check (``auto_offset``,
    from the block sums) found something not finite, or for short runs.
    """
    names = ("eps",) if M_N is None else ("eps", "M_N")
    u = _batch_samples(N, eps, M_N)
    scale = 0.0
    for j, name in enumerate(names):
        c = u[:, j]
        with np.errstate(over="ignore", invalid="ignore"):
            rms = float(np.sqrt(np.dot(c, c) / N))     # one BLAS pass
        if not np.isfinite(rms):                   # NaN/inf, or squares past the range: look closer
            rms = max(float(c.max()), -float(c.min()))     # NaN propagates
            if not np.isfinite(rms):
                raise ValueError(f"{name}: inputs must be finite (peak {rms!r})")
        scale = max(scale, rms)
    offset = _OFFSET_REL * scale
    return u, (offset if offset > 0 else None)


def duhamel(system, time, eps, M_N=None) -> TransientErrorResult:
    """Duhamel's integral (eq 26) for any sampled rotor acceleration ``eps`` on a uniform grid.

    Exact for the piecewise-linear interpolant of the samples: each first-order mode obeys
    ``q_{k+1} = e^{p h} q_k + b (a0 u_k + a1 u_{k+1})`` with ``a0 = h (phi1 - phi2)``, ``a1 = h phi2``
    (``phi1 = (e^z - 1)/z``, ``phi2 = (e^z - 1 - z)/z^2``, ``z = p h``), run by ``scipy.signal.lfilter``.
    ``M_N`` is an optional sampled generalized torque on the last mass.
    """
    t = np.asarray(time, float)
    u = np.zeros((t.size, 2))
    u[:, 0] = eps
    if M_N is not None:
        u[:, 1] = M_N
    pf = pole_form(system)
    with single_blas_thread():                     # (N, modes) @ (modes, n) products: threads only cost
        keep, weight, q = _filter_poles(pf, t, u)
        th = _real_combine(pf.Cx, keep, weight, q)
        thd = _real_combine(pf.Cv, keep, weight, q)
        th1 = _real_combine(pf.Cx, keep, weight, q, pf.group[keep] == 0)
    return TransientErrorResult(t, th, thd, th1, np.abs(th - th1).max(axis=0), pf.method, system)
