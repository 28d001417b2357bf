"""Small helpers shared by the motion modules: the first mode's damping and the damped poles."""
from __future__ import annotations

import math

import numpy as np

from ..linalg import phi1 as _phi1
from ..modal import ModalModel

__all__ = ["TWO_PI"]

TWO_PI = 2.0 * math.pi


def _exp_conv(p, q, t):
    """``int_0^t e^{p (t - u)} e^{q u} du`` for ``t >= 0`` (broadcast), without overflow or cancellation."""
    p, q, t = np.broadcast_arrays(np.asarray(p, complex), np.asarray(q, complex), np.asarray(t, float))
    d = (q - p) * t
    out = np.empty(d.shape, complex)
    small = np.abs(d) < 1.0
    out[small] = np.exp(p[small] * t[small]) * t[small] * _phi1(d[small])
    big = ~small
    out[big] = (np.exp(q[big] * t[big]) - np.exp(p[big] * t[big])) / (q[big] - p[big])
    return out


def _first_mode_damping(modal: ModalModel):
    """``(k1, zeta1, kd1, n1)`` of the lowest mode."""
    k = float(modal.k[0])
    zeta = float(modal.zeta[0]) if modal.decoupled else float(-_group_poles(modal)[0].real / k)
    zeta = max(zeta, 0.0)
    kd = k * math.sqrt(max(1.0 - zeta * zeta, 0.0))
    return k, zeta, kd, zeta * k


def _group_poles(modal: ModalModel) -> np.ndarray:
    """One pole per mode with Im >= 0, ascending |p| (from the exact damped poles)."""
    p = modal.poles
    p = p[p.imag >= -1e-12 * np.abs(p)]
    return p[np.argsort(np.abs(p))][: modal.n_modes]
