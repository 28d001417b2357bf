"""The cost of a step with an event against one without (issue #14), for ``torsionchain bench``.

The paper-physical train with a 0.1 mm mesh gap, torque-free: the rotor and gear 1 turn at
0.37 rad/s, gear 2 and the load are at rest, so the mesh crosses its gap and closes at
``half gap / w`` = 3.38 ms.  One 1 ms step of :class:`torsionchain.nonlinear.PiecewiseStepper` in free
flight (no event: 0..1 ms) is timed against the 1 ms step that contains the closing (3..4 ms), in
alternating pairs (:func:`.ratios.paired_ratio`); the linear :class:`torsionchain.stepper.ExactStepper`
step of the same chain is the reference.
"""
from __future__ import annotations

import time

import numpy as np

from .ratios import paired_ratio

__all__ = ["bench_nonlinear_step"]

_H = 1e-3


def _per_call(f, calls: int) -> float:
    t0 = time.perf_counter()
    for _ in range(calls):
        f()
    return (time.perf_counter() - t0) / calls


def bench_nonlinear_step(quick: bool = False, log=print) -> dict:
    """``{"no_event_s", "event_s", "event_over_no_event" (+ spread), "linear_s", "no_event_over_linear"}``."""
    from ..nonlinear import Backlash, NonlinearChain, PiecewiseStepper  # noqa: PLC0415
    from ..presets import preset_chain  # noqa: PLC0415
    from ..stepper import ExactStepper  # noqa: PLC0415

    chain = preset_chain("paper-physical")
    model = NonlinearChain(chain, Backlash(mesh=1e-4), system="free")
    x0 = np.zeros(8)
    x0[4], x0[6], x0[7] = 0.37, -0.37, -0.37
    u = np.zeros(2)
    st = PiecewiseStepper(model)
    mode0 = model.initial_mode(x0, u)
    xs, ms = x0, mode0
    for k in range(3):                                     # to 3 ms, just before the closing
        xs, ms, _ = st.step(xs, ms, u, u, _H, k * _H)
    _, _, ev_a = st.step(x0, mode0, u, u, _H, 0.0)
    _, _, ev_b = st.step(xs, ms, u, u, _H, 3 * _H)
    if ev_a or len(ev_b) != 1:
        raise RuntimeError(f"bench case: {len(ev_a)} events in the free-flight step, {len(ev_b)} in the closing step")
    calls, pairs = (20, 3) if quick else (100, 5)
    m = paired_ratio(lambda: _per_call(lambda: st.step(xs, ms, u, u, _H, 3 * _H), calls),
                     lambda: _per_call(lambda: st.step(x0, mode0, u, u, _H, 0.0), calls), pairs)
    lin = ExactStepper(chain.free(), hold="zoh")
    x = np.zeros(2 * chain.n_bodies)
    lin.step(x, u, u, _H)
    linear_s = _per_call(lambda: lin.step(x, u, u, _H), 20 * calls)
    out = {"step_s": _H, "event_s": m["a_s"], "no_event_s": m["b_s"], "event_over_no_event": m["ratio"],
           "event_over_no_event_spread": m["ratio_spread"], "linear_s": linear_s,
           "no_event_over_linear": m["b_s"] / linear_s}
    log(f"nonlinear step (1 ms, backlash): {m['b_s'] * 1e6:.0f} us without an event, {m['a_s'] * 1e6:.0f} us with "
        f"one ({m['ratio']:.1f}x, spread {m['ratio_spread'][0]:.1f}..{m['ratio_spread'][1]:.1f}); the linear "
        f"exact step {linear_s * 1e6:.1f} us")
    return out
