"""Gains for the servo axis: the stability limit in ``Kv`` and two proposals for ``Kv``.

* :func:`stability_limit` -- the smallest ``Kv`` at which a closed-loop pole crosses the imaginary
  axis (sampled: the unit circle), from the poles: a log scan for the first unstable gain, then
  Brent's method on the spectral abscissa (``max |z| - 1``);
* :func:`kv_for_damping` -- the largest ``Kv`` (from below, the first crossing) with a damping
  ratio ``>= zeta`` on every closed-loop pole;
* :func:`kv_for_phase_margin` -- the largest ``Kv`` (the first crossing) at which the position
  loop broken at the plant input keeps a phase margin ``>= pm`` with a stable closed loop;
* :func:`sweep` -- errors, damping and stability over a range of ``Kv``, semi- and full closed
  loop side by side (the trade-off figure of ``torsionchain design --servo``).

The loop's other gains stay as given.  Only numpy and scipy are imported.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

from ..chain import Chain
from ..params import Load, Motion
from .analysis import analyze, poles
from .margins import margins
from .model import loop_at_plant_input
from .params import ServoParams

__all__ = ["stability_limit", "kv_for_damping", "kv_for_phase_margin", "sweep", "KV_RANGE"]

#: the Kv scanned by default [1/s]: from a loop far slower than the chain to one far faster
KV_RANGE = (0.1, 1e4)
_SCAN = 97                                          # log-spaced scan points (4 decades at ~24 per decade... 5)


def _instability(chain: Chain, servo: ServoParams, kv: float) -> float:
    """``max Re s`` (continuous) or ``max |z| - 1`` (sampled) at ``Kv = kv``: > 0 is unstable."""
    p = poles(chain, servo.with_(Kv=kv))
    return p.radius - 1.0 if servo.sampled else p.abscissa


def _first_crossing(f, kv_range, n: int = _SCAN):
    """The first ``Kv`` of a log scan where ``f`` turns positive, refined by Brent; ``None`` if it never
    does, ``kv_range[0]`` if it already is there."""
    grid = np.geomspace(kv_range[0], kv_range[1], n)
    prev = f(grid[0])
    if prev > 0:
        return float(grid[0])
    for a, b in zip(grid[:-1], grid[1:]):
        fb = f(b)
        if fb > 0:
            return float(brentq(f, a, b, xtol=1e-13 * b, rtol=4 * np.finfo(float).eps))
        prev = fb
    return None


def stability_limit(chain: Chain, servo: ServoParams, kv_range=KV_RANGE):
    """The smallest ``Kv`` in ``kv_range`` where the closed loop turns unstable (None: stable on all of it)."""
    return _first_crossing(lambda kv: _instability(chain, servo, kv), kv_range)


def kv_for_damping(chain: Chain, servo: ServoParams, zeta: float, kv_range=KV_RANGE):
    """The largest ``Kv`` up to which every closed-loop pole keeps ``zeta_i >= zeta`` (the first crossing
    of a log scan, refined by Brent).  None when even ``kv_range[0]`` has a pole below ``zeta``;
    ``kv_range[1]`` when no pole drops below it in the range."""
    k = _first_crossing(lambda kv: zeta - poles(chain, servo.with_(Kv=kv)).min_damping, kv_range)
    if k is None:
        return float(kv_range[1])
    return None if k == kv_range[0] else k


def _pm_shortfall(chain: Chain, servo: ServoParams, kv: float, pm: float) -> float:
    s = servo.with_(Kv=kv)
    if _instability(chain, servo, kv) > 0:
        return 180.0
    m = margins(loop_at_plant_input(chain, s, position=True)).phase_margin_deg
    return pm - m if np.isfinite(m) else 0.0 - 1e-3


def kv_for_phase_margin(chain: Chain, servo: ServoParams, pm_deg: float, kv_range=KV_RANGE):
    """The largest ``Kv`` up to which the position loop keeps a phase margin ``>= pm_deg`` and the closed
    loop stays stable (first crossing of a log scan, refined); None / ``kv_range[1]`` as
    :func:`kv_for_damping`."""
    k = _first_crossing(lambda kv: _pm_shortfall(chain, servo, kv, pm_deg), kv_range)
    if k is None:
        return float(kv_range[1])
    return None if k == kv_range[0] else k


def sweep(chain: Chain, servo: ServoParams, kv, load: Load | None = None, motion: Motion | None = None,
          h: float = 1e-3) -> dict:
    """For each ``Kv`` in ``kv`` and each feedback (``"motor"``, ``"load"``): the closed loop's
    stability, minimum damping ratio, the actuating element's peak transient error ``|e_N|``
    (the paper's run-up and braking as command), its residual after ``tT``, and the amplitude of its
    harmonic error under the paper's load.  Unstable points carry NaN errors."""
    kv = np.asarray(kv, float)
    out = {"Kv_1_s": kv}
    for fb in ("motor", "load"):
        rows = {"stable": [], "min_damping": [], "peak_e_N_rad": [], "residual_e_N_rad": [],
                "harmonic_e_N_rad": []}
        for k in kv:
            s = servo.with_(Kv=float(k), feedback=fb)
            p = poles(chain, s)
            rows["stable"].append(p.stable)
            rows["min_damping"].append(p.min_damping)
            if not p.stable:
                for key in ("peak_e_N_rad", "residual_e_N_rad", "harmonic_e_N_rad"):
                    rows[key].append(np.nan)
                continue
            a = analyze(chain, s, load, motion, h=h)
            summ = a.transient_summary()
            rows["peak_e_N_rad"].append(summ["peak_abs"][0])
            rows["residual_e_N_rad"].append(summ["residual_abs_after_tT"][0])
            rows["harmonic_e_N_rad"].append(a.harmonic.amplitude[0])
        out[fb] = {k: np.asarray(v) for k, v in rows.items()}
    return out
