"""Gain and phase margins of a SISO loop, exact: crossings from eigenvalue problems, refined by root finding.

For ``L(s) = D + C (sI - A)^-1 B``:

* **gain crossings** ``|L(j w)| = 1`` are the imaginary eigenvalues ``j w`` of the Hamiltonian
  ``H = [[A - B R^-1 D C, -B R^-1 B^T], [C^T S^-1 C, -A^T + C^T D R^-1 B^T]]``, ``R = D^2 - 1``,
  ``S = D^2 - 1`` (Boyd, Balakrishnan and Kabamba 1989, at the level ``gamma = 1``);
* **phase crossings** ``Im L(j w) = 0`` are the imaginary zeros of ``L(s) - L(-s)``, the finite
  generalized eigenvalues of its Rosenbrock pencil.

Each candidate is refined by Brent's method on ``|L(j w)| - 1`` (or ``Im L(j w)``) in a bracket
around it and kept only if the function changes sign there (a pole of ``L`` is not a crossing).
A sampled loop ``L(z)`` is first mapped to the w-plane, ``z = (1 + w) / (1 - w)``, where the unit
circle is the imaginary axis and ``w = j tan(w_z Ts / 2)``: the crossings and the values of ``L``
are the same, so the same method applies.  Only numpy and scipy are imported.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
from scipy.optimize import brentq

from .model import StateSpace

__all__ = ["Margins", "margins", "to_w_plane", "frequency_value"]

#: a candidate eigenvalue counts as imaginary when ``|Re| <= _IMAG_RTOL |lambda|``; every candidate
#: is then checked by a sign change, so a loose bound only costs a few evaluations
_IMAG_RTOL = 1e-4
#: a refined crossing is one where ``|L| - 1`` (or ``Im L / |L|``) is below this (Brent's end is ~1e-15)
_CHECK_RTOL = 1e-8


@dataclass
class Margins:
    """Margins of a loop broken at the plant input (``1 + L = 0`` closes it).

    Attributes
    ----------
    phase_margin_deg : float
        At each gain crossing ``w_c``, ``(arg L(j w_c) mod 360 deg) - 180 deg``, in [-180, 180); the one
        smallest in magnitude (python-control's ``stability_margins`` convention); NaN if none.  With
        several crossings (a resonance in the loop) the sign alone is no stability verdict: the
        poles are.
    w_gain_crossing : float
        Its frequency [rad/s].
    gain_margin : float
        The upper gain margin: the smallest ``1 / |L|`` above 1 at a crossing of the negative real
        axis (``inf`` if none).
    w_phase_crossing : float
        Its frequency [rad/s] (NaN if none).
    gain_margin_lower : float
        The lower gain margin: the largest ``1 / |L|`` below 1 at a crossing of the negative real
        axis (0 if none: no lower limit).
    gain_crossings, phase_crossings : ndarray
        Every gain crossing ``w`` and every negative-real-axis crossing ``w`` [rad/s], ascending.
    """

    phase_margin_deg: float
    w_gain_crossing: float
    gain_margin: float
    w_phase_crossing: float
    gain_margin_lower: float
    gain_crossings: np.ndarray = field(default_factory=lambda: np.zeros(0))
    phase_crossings: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def gain_margin_db(self) -> float:
        return float(20.0 * np.log10(self.gain_margin)) if self.gain_margin > 0 else -np.inf

    def as_dict(self) -> dict:
        return {"phase_margin_deg": self.phase_margin_deg, "w_gain_crossing_rad_s": self.w_gain_crossing,
                "gain_margin": self.gain_margin, "gain_margin_db": self.gain_margin_db,
                "w_phase_crossing_rad_s": self.w_phase_crossing, "gain_margin_lower": self.gain_margin_lower,
                "gain_crossings_rad_s": self.gain_crossings, "phase_crossings_rad_s": self.phase_crossings}


def to_w_plane(sys: StateSpace) -> StateSpace:
    """The bilinear map ``z = (1 + w) / (1 - w)`` of a sampled system: ``G_w(w) = G((1 + w) / (1 - w))``.

    With ``F = (A + I)^-1``: ``A_w = F (A - I)``, ``B_w = sqrt(2) F B``, ``C_w = sqrt(2) C F``,
    ``D_w = D - C F B``.
    """
    n = sys.n_states
    F = np.linalg.inv(sys.A + np.eye(n))
    r2 = np.sqrt(2.0)
    return StateSpace(F @ (sys.A - np.eye(n)), r2 * F @ sys.B, r2 * sys.C @ F, sys.D - sys.C @ F @ sys.B, 0.0)


def frequency_value(sys: StateSpace, w) -> np.ndarray:
    """``L(j w)`` (continuous) or ``L(e^{j w Ts})`` (sampled) of a SISO system, for each ``w`` [rad/s]."""
    w = np.atleast_1d(np.asarray(w, float))
    pts = np.exp(1j * w * sys.dt) if sys.dt else 1j * w
    return np.array([sys(p)[0, 0] for p in pts])


def _imag_candidates(lam: np.ndarray) -> np.ndarray:
    lam = lam[np.isfinite(lam)]
    keep = (np.abs(lam.real) <= _IMAG_RTOL * np.abs(lam)) & (lam.imag > 0)
    return np.unique(lam.imag[keep])


def _gain_candidates(s: StateSpace) -> np.ndarray:
    A, B, C = s.A, s.B, s.C
    d = float(s.D[0, 0])
    r = d * d - 1.0
    if abs(r) < 1e-12:
        raise ValueError("margins: |D| = 1, the Hamiltonian is singular")
    H = np.block([[A - B @ C * (d / r), -(B @ B.T) / r],
                  [(C.T @ C) / r, -A.T + (C.T @ B.T) * (d / r)]])
    return _imag_candidates(np.linalg.eigvals(H))


def _phase_candidates(s: StateSpace) -> np.ndarray:
    n = s.n_states
    A2 = sla.block_diag(s.A, -s.A)
    B2 = np.vstack([s.B, s.B])
    C2 = np.hstack([s.C, s.C])                      # L(s) - L(-s): the D terms cancel
    pencil = np.block([[A2, B2], [C2, np.zeros((1, 1))]])
    E = sla.block_diag(np.eye(2 * n), np.zeros((1, 1)))
    lam = sla.eigvals(pencil, E)
    return _imag_candidates(lam)


def _refine(f, w0: float, wmax: float):
    """A root of ``f`` within a few relative widths of ``w0`` (Brent), or None if ``f`` keeps its sign."""
    for rel in (1e-9, 1e-7, 1e-5, 1e-3):
        a, b = w0 * (1 - rel), min(w0 * (1 + rel), wmax)
        fa, fb = f(a), f(b)
        if not (np.isfinite(fa) and np.isfinite(fb)):
            return None
        if fa == 0.0:
            return a
        if fa * fb < 0:
            return brentq(f, a, b, xtol=1e-15 * w0, rtol=4 * np.finfo(float).eps, maxiter=200)
    return None


def margins(loop: StateSpace) -> Margins:
    """Gain and phase margins of the SISO loop ``loop`` (continuous, or sampled with ``dt = Ts``)."""
    s = to_w_plane(loop) if loop.dt else loop
    Ts = loop.dt

    def L(wm):                                      # L at the w-plane frequency wm
        return s(1j * wm)[0, 0]

    wmax = np.inf
    to_w = (lambda wm: 2.0 / Ts * np.arctan(wm)) if Ts else (lambda wm: wm)
    gains = [_refine(lambda x: abs(L(x)) - 1.0, w, wmax) for w in _gain_candidates(s)]
    phases = [_refine(lambda x: L(x).imag, w, wmax) for w in _phase_candidates(s)]
    # a sign change at a pole of L is no crossing: the value there must be the crossing's
    gains = sorted({g for g in gains if g is not None and abs(abs(L(g)) - 1.0) <= _CHECK_RTOL})
    phases = sorted({p for p in phases if p is not None and L(p).real < 0.0
                     and abs(L(p).imag) <= _CHECK_RTOL * abs(L(p))})
    pm, wc = np.nan, np.nan
    for g in gains:
        m = float(np.remainder(np.degrees(np.angle(L(g))), 360.0) - 180.0)
        if np.isnan(pm) or abs(m) < abs(pm):
            pm, wc = m, to_w(g)
    gm, wp, gm_low = np.inf, np.nan, 0.0
    for p in phases:
        k = 1.0 / abs(L(p))
        if k > 1.0 and k < gm:
            gm, wp = k, to_w(p)
        elif k < 1.0:
            gm_low = max(gm_low, k)
    return Margins(pm, float(wc), float(gm), float(wp), float(gm_low),
                   np.array([to_w(g) for g in gains]), np.array([to_w(p) for p in phases]))
