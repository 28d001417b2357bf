"""Residual vibration after a move, from the exact end state or in closed form.

After the move ends at ``t_e`` every mode ``m`` vibrates freely,
``z_m(t_e + tau) = e^{-n_m tau} (a cos k_dm tau + b sin k_dm tau)`` with ``a = z_m(t_e)``,
``b = (z_m'(t_e) + n_m z_m(t_e)) / k_dm``; its amplitude in ``theta_s`` is ``|h_ms| A_m``,
``A_m = sqrt(a^2 + b^2)``.  In closed form (Duhamel, eq 26):
``|h_ms| A_m = |rho_s^(m)| k_m^2 / k_dm |F_m|``, ``F_m = int_0^te e^{s_m (te - t)} eps(t) dt``.
The paper's run-up and braking (pulse pair, ``tT = 2 tp``) gives
``A = |rho| eps0 (1 - 2 e^{-n tp} cos(k_d tp) + e^{-2 n tp}) / sqrt(1 - zeta^2)``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..chain import Chain
from ..modal import ModalModel, modal_analysis
from ..params import Damping, check_nonnegative
from ._common import TWO_PI
from .profiles import Profile

__all__ = ["Residual", "residual_from_state", "end_state", "residual", "residual_closed_form",
           "residual_piecewise_constant", "pulse_pair_residual", "pulse_pair_minima", "theta_response",
           "damped_chain", "with_frequency_scale"]


@dataclass
class Residual:
    """Free-vibration amplitude after the move (see module docstring).

    ``per_mode[s, m]``: amplitude of mode ``m`` in ``theta_s`` at ``time`` [rad];
    ``amplitude[s] = sum_m per_mode[s, m]``; ``rss[s]`` the root-sum-square; ``modal[m]`` the
    principal-coordinate amplitude ``A_m`` (paper normalization ``h_m1 = 1``; NaN for complex modes).
    """

    time: float
    amplitude: np.ndarray
    rss: np.ndarray
    per_mode: np.ndarray
    modal: np.ndarray
    method: str

    def as_dict(self):
        return {"time_s": self.time, "amplitude_rad": self.amplitude, "rss_rad": self.rss,
                "per_mode_rad": self.per_mode, "method": self.method}


def residual_from_state(system, theta, theta_dot, modal: ModalModel | None = None, time: float = 0.0) -> Residual:
    """Free-vibration amplitudes of a fixed-end system released from ``(theta, theta_dot)`` with no input."""
    modal = modal_analysis(system) if modal is None else modal
    th = np.asarray(theta, float)
    thd = np.asarray(theta_dot, float)
    n = system.n_dof
    if modal.decoupled and np.all(modal.gamma > 0):
        Md = np.diag(system.M)
        H = modal.H
        z = (H.T @ (Md * th)) / modal.alpha
        zd = (H.T @ (Md * thd)) / modal.alpha
        nm = modal.decay
        k = modal.k
        A = np.empty(k.size)
        for m in range(k.size):
            if nm[m] < k[m] * (1 - 1e-9):
                kd = math.sqrt(k[m] ** 2 - nm[m] ** 2)
                A[m] = math.hypot(z[m], (zd[m] + nm[m] * z[m]) / kd)
            else:  # overdamped: two real exponentials, bound |c1| + |c2|
                r = math.sqrt(max(nm[m] ** 2 - k[m] ** 2, 0.0)) + 1e-9 * k[m]
                r1, r2 = -nm[m] + r, -nm[m] - r
                c1 = (zd[m] - r2 * z[m]) / (r1 - r2)
                A[m] = abs(c1) + abs(z[m] - c1)
        per = np.abs(H) * A[None, :]
        modal_amp, method = A, "modal"
    else:
        Am, _ = system.state_space()
        lam, Vec = np.linalg.eig(Am)
        c = np.linalg.solve(Vec, np.concatenate([th, thd]).astype(complex))
        contrib = Vec[:n, :] * c[None, :]                       # (dof, poles)
        order = np.argsort(np.abs(lam))
        per = np.zeros((n, modal.n_modes))
        used = np.zeros(lam.size, bool)
        g = 0
        for j in order:
            if used[j]:
                continue
            used[j] = True
            if abs(lam[j].imag) > 1e-12 * abs(lam[j]):
                jj = [i for i in order if not used[i] and abs(lam[i] - np.conj(lam[j])) <= 1e-8 * abs(lam[j])]
                if jj:
                    used[jj[0]] = True
                per[:, min(g, modal.n_modes - 1)] += 2 * np.abs(contrib[:, j]) if jj else np.abs(contrib[:, j])
                g += 1
            else:  # real poles of an overdamped mode: pair the next real one into the same mode
                per[:, min(g, modal.n_modes - 1)] += np.abs(contrib[:, j].real)
                jj = [i for i in order if not used[i] and abs(lam[i].imag) <= 1e-12 * abs(lam[i])]
                if jj:
                    used[jj[0]] = True
                    per[:, min(g, modal.n_modes - 1)] += np.abs(contrib[:, jj[0]].real)
                g += 1
        modal_amp, method = np.full(modal.n_modes, np.nan), "complex-modes"
    return Residual(float(time), per.sum(axis=1), np.sqrt((per**2).sum(axis=1)), per, modal_amp, method)


def end_state(system, profile: Profile, pf=None):
    """``(theta, theta_dot)`` at the end of the move (exact, first-order modal form of the core)."""
    from ..response import pole_form

    pf = pole_form(system) if pf is None else pf
    q = pf.b[:, 0] * profile.modal_integral(pf.p, [profile.end_time])[0]
    return (pf.Cx @ q).real, (pf.Cv @ q).real


def residual(system, profile: Profile, modal: ModalModel | None = None, pf=None) -> Residual:
    """Residual vibration after ``profile`` (exact: Duhamel's integral in closed form, then
    :func:`residual_from_state`)."""
    modal = modal_analysis(system) if modal is None else modal
    th, thd = end_state(system, profile, pf)
    return residual_from_state(system, th, thd, modal, profile.end_time)


def residual_closed_form(modal: ModalModel, profile: Profile) -> np.ndarray:
    """``per_mode[s, m] = |rho_s^(m)| k_m^2 / k_dm |F_m|``, ``F_m = int_0^te e^{s_m (te-t)} eps dt``
    (eq 26's free part; decoupled, underdamped modes)."""
    if not modal.decoupled:
        raise ValueError("residual_closed_form needs damping that decouples the modes (eq 18)")
    n, k = modal.decay, modal.k
    kd = np.sqrt(k**2 - n**2)
    s = -n + 1j * kd
    F = profile.modal_integral(s, [profile.end_time])[0]
    return np.abs(modal.rho) * (k**2 / kd * np.abs(F))[None, :]


def residual_piecewise_constant(modal: ModalModel, times, jumps, t_end=None) -> np.ndarray:
    """``per_mode[s, m] = |rho_s^(m)| |sum_i D_i e^{s_m (te - t_i)}| / sqrt(1 - zeta_m^2)`` for a
    piecewise-constant acceleration (jumps ``D_i`` at ``t_i``, ``sum D_i = 0``)."""
    times = np.asarray(times, float)
    jumps = np.asarray(jumps, float)
    te = times[-1] if t_end is None else float(t_end)
    n, k = modal.decay, modal.k
    kd = np.sqrt(k**2 - n**2)
    s = -n + 1j * kd
    S = np.abs(np.sum(jumps[:, None] * np.exp(np.outer(te - times, s)), axis=0))
    return np.abs(modal.rho) * (S * k / kd)[None, :]


def pulse_pair_residual(k, n, tp, eps0: float = 1.0, rho: float = 1.0):
    """Residual of the paper's run-up and braking (pulse pair, ``tT = 2 tp``) in one mode:
    ``|rho| eps0 (1 - 2 e^{-n tp} cos(k_d tp) + e^{-2 n tp}) / sqrt(1 - zeta^2)``."""
    tp = np.asarray(tp, float)
    kd = math.sqrt(k * k - n * n)
    return abs(rho) * abs(eps0) * (1 - 2 * np.exp(-n * tp) * np.cos(kd * tp) + np.exp(-2 * n * tp)) * k / kd


def pulse_pair_minima(k: float, n: float, count: int = 5, start: int = 1) -> np.ndarray:
    """Run-up times ``tp`` of the residual minima of :func:`pulse_pair_residual` (``m = start..``).

    Undamped: ``tp = 2 pi m / k`` (zeros).  Damped: the root of
    ``k_d tp = 2 pi m - atan(n/k_d) + asin(zeta e^{-n tp})`` (fixed point, contracting since
    ``n zeta / k_d << 1``), i.e. slightly before ``2 pi m / k_d``.
    """
    kd = math.sqrt(k * k - n * n)
    zeta = n / k
    out = []
    for m in range(start, start + count):
        tp = TWO_PI * m / kd
        for _ in range(100):
            new = (TWO_PI * m - math.atan2(n, kd) + math.asin(zeta * math.exp(-n * tp))) / kd
            if abs(new - tp) <= 1e-16 * max(tp, 1.0):
                tp = new
                break
            tp = new
        out.append(tp)
    return np.array(out)


def theta_response(system, profile: Profile, t, pf=None) -> np.ndarray:
    """``theta(t)`` of the fixed-end system under ``profile`` (exact closed form), shape ``(len(t), dof)``."""
    from ..response import pole_form

    pf = pole_form(system) if pf is None else pf
    q = profile.modal_integral(pf.p, t) * pf.b[:, 0][None, :]
    return (q @ pf.Cx.T).real


# ============================================================================ chains
def damped_chain(chain: Chain, n1: float | None) -> Chain:
    """The chain with stiffness-proportional damping ``lambda = 2 n1 / k1^2`` (first-mode decay ``n1``,
    paper section 4); ``n1=None`` keeps the chain's own damping."""
    if n1 is None:
        return chain
    n1 = check_nonnegative("n1", n1)
    k1 = modal_analysis(chain.with_b(np.zeros_like(chain.c)).fixed_end()).k[0]
    return chain.with_damping(Damping("proportional", lam=2.0 * n1 / k1**2))


def with_frequency_scale(chain: Chain, f: float) -> Chain:
    """All natural frequencies times ``f``: stiffness and damping times ``f^2`` (``b = lambda c`` keeps
    ``lambda``; damping ratios scale by ``f``)."""
    return replace(chain, c=chain.c * f * f, b=chain.b * f * f, train=None)
