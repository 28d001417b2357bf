"""A move on the chain with backlash and friction: what survives of the design.

The linear design (:mod:`.ranking`) assumes the mesh never opens.  Here a move is run through
the exact piecewise solver :func:`torsionchain.nonlinear.simulate`:

* :func:`physical_chain` -- the four-mass train a gap in metres needs (the paper's reduced chain
  is mapped onto the ``paper-physical`` train, as :func:`.verify.physical_params` does);
* :func:`loaded_start` -- the state at rest in static equilibrium under the drag, every gap
  closed on the flank the start loads (no spurious start impact);
* :func:`profile_input` -- a rotor profile as the solver's piecewise-linear input (exact for
  knot profiles: their acceleration is piecewise linear);
* :func:`run_move` -- the run on a grid refined after every mesh closing (the impact force is a
  sampled peak, so it is sampled finer than the fastest mode);
* :func:`move_errors` -- :func:`torsionchain.nonlinear.nonlinear_errors` of a run, SI keys;
* :func:`reduction_with_backlash` -- the residual-vibration reduction of a recommended move
  against a baseline, with and without a mesh gap.

The residual of a run is the half range ``(max - min) / 2`` of ``theta_{body+1}`` over a window
after the move end: with backlash the chain comes to rest anywhere inside the gap, so the
half range (not ``|theta|``) is the vibration amplitude; for the linear chain it is the
free-vibration envelope the fit of :func:`.verify.fit_free_vibration` measures.
"""
from __future__ import annotations

import math

import numpy as np

from ..chain import Chain
from ..modal import modal_analysis
from ..params import GearTrain, ParameterError, check_nonnegative
from ._common import TWO_PI

__all__ = ["physical_chain", "loaded_start", "profile_input", "run_move", "move_errors",
           "reduction_with_backlash"]


def physical_chain(chain: Chain, backlash=None) -> Chain:
    """The chain as a physical train, so that ``link_factor`` converts a mesh gap [m].

    A chain from a train is returned as it is; the paper's reduced chain becomes the
    ``paper-physical`` train (its dampings mapped, :func:`.verify.physical_params`).  Another
    reduced chain has no base radii: a mesh gap on it is refused (``backlash.mesh``).
    """
    if chain.train is not None:
        return chain
    from ..presets import PAPER_REDUCED  # noqa: PLC0415
    from .verify import physical_params  # noqa: PLC0415

    if chain.n_bodies == 4 and np.allclose(chain.J, PAPER_REDUCED["J"], rtol=1e-12) and np.allclose(
            chain.c, PAPER_REDUCED["c"], rtol=1e-12):
        return Chain.from_train(GearTrain.four_mass(**physical_params(chain)))
    if backlash is not None and not backlash.is_zero:
        raise ParameterError("backlash.mesh" if backlash.mesh else "backlash",
                             backlash.mesh if backlash.mesh else backlash.gaps,
                             "a reduced [chain] has no base radii: give the drive as [gear_train] or [train]")
    return chain


def loaded_start(model, eps_start: float, M_N: float = 0.0):
    """``(x0, mode0)``: rest in static equilibrium under the drag ``M_N`` (motor axis).

    Each gap link sits on the flank that carries the load: the drag's (every link transmits
    ``M_N``), or with no drag the flank the first acceleration ``eps_start`` pushes (the driven
    side lags: ``e_s < -g_s`` for ``eps_start > 0``).  The friction body is stuck when the held
    torque is within ``Mst`` (at rest in equilibrium it is 0).
    """
    n, ch = model.n, model.chain
    sign = float(np.sign(M_N)) if M_N != 0 else (-float(np.sign(eps_start)) if eps_start != 0 else -1.0)
    mode = list(model.default_mode())
    e = np.asarray(M_N, float) / ch.c * np.ones(model.n_links)      # c e = M_N on every link (no gap)
    for s in model.gap_links:
        mode[s] = int(sign)
        e[s] += mode[s] * model.half_gap[s]
    x = np.zeros(2 * n)
    x[1:n] = np.cumsum(e)                                            # theta_s = sum of the deflections
    if model.friction.has_events:
        z = model.augment(x, np.array([eps_start, M_N]), np.zeros(2))
        th = float(model.held_torque_form(tuple(mode)) @ z)
        mode[-1] = 0 if abs(th) <= model.Mst else int(np.sign(th))
    return x, tuple(mode)


def profile_input(profile, t_end: float, M_N: float = 0.0, dt: float | None = None):
    """The rotor acceleration of ``profile`` as a :class:`~torsionchain.nonlinear.PiecewiseLinearInput`.

    Knot profiles are piecewise linear in ``eps``: their knots make the input exact.  Other
    profiles (cycloidal, shaped) are sampled every ``dt`` (default ``end_time / 2000``) between
    their breakpoints, linear in between.
    """
    from ..nonlinear import PiecewiseLinearInput  # noqa: PLC0415
    from .profiles import KnotProfile  # noqa: PLC0415

    te = float(profile.end_time)
    knots = np.asarray(profile.breakpoints(), float)
    if not isinstance(profile, KnotProfile):
        dt = te / 2000 if dt is None else float(dt)
        knots = np.union1d(knots, np.linspace(0.0, te, max(2, int(math.ceil(te / dt))) + 1))
    knots = knots[(knots > 0.0) & (knots < t_end)]
    tk, vk = [0.0], [float(profile.eps(0.0))]
    for ti in knots:
        left, right = float(profile.eps(np.nextafter(ti, -np.inf))), float(profile.eps(ti))
        tk += [ti, ti] if left != right else [ti]
        vk += [left, right] if left != right else [right]
    tk.append(float(t_end))
    vk.append(float(profile.eps(np.nextafter(t_end, -np.inf))))
    return PiecewiseLinearInput(tk, np.column_stack([vk, np.full(len(vk), float(M_N))]))


def _fine_step(model) -> float:
    """A twentieth of the fastest mode's period of the chain in contact."""
    k = modal_analysis(model.chain.fixed_end()).k
    return TWO_PI / float(np.max(k)) / 20


def run_move(model, inputs, t_end: float, *, x0=None, mode0=None, dt: float = 1e-3,
             window: float = 5e-3, max_fine: int = 40000, after=None, refine: bool = True):
    """Simulate ``model`` to ``t_end``; the grid is refined over ``window`` after each mesh closing.

    A first run on the grid ``dt`` finds the closings; the second samples ``[t_c, t_c + window]``
    at :func:`_fine_step` (at most ``max_fine`` fine samples in all, coarser beyond).  Events are
    located exactly, so the trajectory at the common samples does not depend on the grid.
    ``after = (t_a, h)`` samples ``[t_a, t_end]`` every ``h`` (a residual measure); ``refine=False``
    skips the second run.  Returns the last run's :class:`~torsionchain.timeresp.TimeResponse`.
    """
    from ..nonlinear import simulate  # noqa: PLC0415

    t = np.linspace(0.0, t_end, max(2, int(math.ceil(t_end / dt))) + 1)
    if after is not None and after[1] < dt:          # the samples a measure needs after ``after[0]``
        ta = float(after[0])
        n_a = max(2, int(math.ceil((t_end - ta) / after[1])) + 1)
        t = np.unique(np.concatenate([t[t < ta], np.linspace(ta, t_end, n_a)]))
    resp = simulate(model, t, inputs, x0=x0, mode0=mode0)
    if not refine:
        return resp
    closings = [e["time"] for e in resp.info["events"] if e["element"] == "mesh" and e["after"] != 0]
    if not closings:
        return resp
    starts = np.unique(np.round(np.asarray(closings) / window) * window)
    spans = []
    for a in starts:                                  # merge overlapping windows
        a0, b0 = max(a - window, 0.0), min(a + 2 * window, t_end)
        if spans and a0 <= spans[-1][1]:
            spans[-1][1] = b0
        else:
            spans.append([a0, b0])
    total = sum(b - a for a, b in spans)
    h = max(_fine_step(model), total / max_fine)
    fine = [np.linspace(a, b, max(2, int(math.ceil((b - a) / h))) + 1) for a, b in spans]
    grid = np.unique(np.concatenate([t, *fine]))
    grid = grid[np.concatenate(([True], np.diff(grid) > 1e-12 * max(t_end, 1.0)))]
    return simulate(model, grid, inputs, x0=x0, mode0=mode0)


def move_errors(resp, model) -> dict:
    """:func:`~torsionchain.nonlinear.nonlinear_errors` with SI unit names: with backlash
    ``lost_motion_rad`` (motor axis), ``impact_force_N``, ``impact_speed_m_s``, ``n_impacts``; with
    friction ``stop_error_rad`` (actuator axis), ``stick_time_s``; and ``n_events``, ``chatter``."""
    from ..nonlinear import nonlinear_errors  # noqa: PLC0415

    ne = nonlinear_errors(resp, model)
    out = {}
    if model.gap_links:
        out.update(lost_motion_rad=ne["lost_motion"], impact_force_N=ne["impact_force"],
                   impact_speed_m_s=ne["impact_speed"], n_impacts=int(ne["n_impacts"]))
    if not model.friction.is_zero:
        out.update(stop_error_rad=ne["stop_error"], stick_time_s=ne["stick_time"])
    out.update(n_events=int(ne["n_events"]), chatter=int(resp.info.get("chatter", 0)))
    return out


def _half_range(resp, body: int, t0: float, t1: float) -> float:
    sel = (resp.time >= t0 - 1e-12) & (resp.time <= t1 + 1e-12)
    th = resp[f"theta{body + 1}"][sel]
    return 0.5 * float(np.max(th) - np.min(th))


def _residual_run(model, profile, body, window, dt):
    te = float(profile.end_time)
    t_end = te + window
    x0, mode0 = loaded_start(model, float(profile.eps(0.0)))
    resp = run_move(model, profile_input(profile, t_end), t_end, x0=x0, mode0=mode0,
                    dt=max(dt, min(1e-2, te / 50)), after=(te, dt), refine=False)
    out = {"residual_half_range_rad": _half_range(resp, body, te, t_end),
           "post_move_peak_abs_rad": float(np.max(np.abs(resp[f"theta{body + 1}"][resp.time >= te - 1e-12])))}
    if model.gap_links:       # event-exact keys only (the force peak is not sampled finely before te)
        ne = move_errors(resp, model)
        out.update({k: ne[k] for k in ("lost_motion_rad", "impact_speed_m_s", "n_impacts", "n_events", "chatter")})
    return out


def reduction_with_backlash(chain: Chain, recommended_profile, baseline_profile, gap: float, body: int,
                            window: float | None = None, dt: float | None = None) -> dict:
    """How much of the residual-vibration reduction of ``recommended_profile`` survives a mesh gap.

    Both moves are run through :func:`torsionchain.nonlinear.simulate` on ``chain`` (its damping
    as it is; the paper's reduced chain as the ``paper-physical`` train) without backlash and
    with a mesh gap ``gap`` [m].  The residual is the half range of ``theta_{body+1}`` (``body``
    0-based) over ``window`` (default 3 T1) after each move's end, sampled every ``dt`` (default
    a twentieth of the fastest mode's period, the same grid for both chains); the reduction is
    baseline residual / recommended residual.

    Returns
    -------
    dict
        ``gap_m``, ``gap_motor_rad`` (the gap on the motor axis), ``body``, ``window_s``,
        ``linear`` and ``with_backlash`` (each ``recommended``, ``baseline`` runs with
        ``residual_half_range_rad`` and, with backlash, the impact keys of :func:`move_errors`,
        and ``reduction``), and ``surviving_fraction`` = reduction with backlash / linear.
    """
    from ..nonlinear import Backlash, NonlinearChain  # noqa: PLC0415

    gap = check_nonnegative("backlash", gap)
    bl = Backlash(mesh=gap)
    ch = physical_chain(chain, bl)
    if ch.n_links != 3:
        raise ParameterError("chain", ch.kinds if ch.train is not None else ch.n_bodies,
                             "backlash in the mesh needs a four-mass shaft-mesh-shaft train")
    T1 = TWO_PI / float(modal_analysis(ch.fixed_end()).k[0])
    window = 3.0 * T1 if window is None else float(window)
    dt = _fine_step(NonlinearChain(ch)) if dt is None else float(dt)
    out = {"gap_m": gap, "gap_motor_rad": gap / float(ch.link_factor[1]), "body": body + 1, "window_s": window,
           "measure": "half range of theta after the move end"}
    for key, b in (("linear", None), ("with_backlash", bl)):
        model = NonlinearChain(ch, b)
        runs = {name: _residual_run(model, p, body, window, dt)
                for name, p in (("recommended", recommended_profile), ("baseline", baseline_profile))}
        rr, rb = runs["recommended"]["residual_half_range_rad"], runs["baseline"]["residual_half_range_rad"]
        runs["reduction"] = rb / rr if rr > 0 else math.inf
        out[key] = runs
    lin, nl = out["linear"]["reduction"], out["with_backlash"]["reduction"]
    out["surviving_fraction"] = nl / lin if math.isfinite(lin) and lin > 0 else math.nan
    return out
