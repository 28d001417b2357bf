"""Time-domain solver of the nonlinear chain for any input profile.

:func:`simulate` steps a :class:`~torsionchain.nonlinear.model.NonlinearChain` exactly with a
:class:`~torsionchain.nonlinear.stepper.PiecewiseStepper` on the output grid, split at the knots
of the input, and returns a :class:`~torsionchain.timeresp.TimeResponse` with the states, the
link loads, the mode signals (``mesh_contact`` −1/0/+1, ``stuck3`` 0/1) and the events in
``info["events"]``.  The input is a :class:`PiecewiseLinearInput` (exact for its knots, so the
result does not depend on the output grid), a rotor profile
(:class:`~torsionchain.profiles.PiecewiseConstantAcceleration`) or samples on the output grid
(first-order hold).  With every nonlinear parameter 0 the linear path is taken:
:func:`torsionchain.stepper.simulate` for samples (bit-identical), the
:class:`~torsionchain.stepper.ExactStepper` piece by piece otherwise.
:func:`nonlinear_errors` condenses a run: lost motion, impact, stop error, stick time.
Only numpy is imported.
"""
from __future__ import annotations

import numpy as np

from ..params import ParameterError
from ..profiles import PiecewiseConstantAcceleration
from ..stepper import ExactStepper, simulate as linear_simulate
from ..timeresp import TimeResponse
from .model import NonlinearChain
from .stepper import PiecewiseStepper

__all__ = ["PiecewiseLinearInput", "simulate", "nonlinear_errors", "state_labels"]


class PiecewiseLinearInput:
    """Inputs ``(u0, M_N)`` linear between knots; a repeated knot time is a jump (left, right value).

    Parameters
    ----------
    times : array (k,), non-decreasing
    values : array (k, 2)
    """

    def __init__(self, times, values):
        t = np.asarray(times, float)
        v = np.asarray(values, float).reshape(t.size, -1)
        if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) < 0) or not np.all(np.isfinite(v)):
            raise ParameterError("inputs", t.tolist()[:4], "knot times must be non-decreasing, values finite")
        self.times, self.values = t, v

    @classmethod
    def from_profile(cls, profile: PiecewiseConstantAcceleration, t_end: float, M_N: float = 0.0):
        """The rotor acceleration of a profile (exact: constant between its switching times)."""
        tk, vk = [0.0], [float(profile.eps(0.0))]
        for ti in profile.times:
            if 0.0 < ti < t_end:
                tk += [ti, ti]
                vk += [float(profile.eps(np.nextafter(ti, -np.inf))), float(profile.eps(ti))]
        tk.append(t_end)
        vk.append(float(profile.eps(np.nextafter(t_end, -np.inf))))
        return cls(tk, np.column_stack([vk, np.full(len(vk), float(M_N))]))

    @classmethod
    def from_function(cls, f, t_end: float, dt: float):
        """``f(t) -> (u0, M_N)`` sampled every ``dt`` (linear in between), independent of any output grid."""
        t = np.linspace(0.0, t_end, int(round(t_end / dt)) + 1)
        return cls(t, np.array([f(ti) for ti in t], float))

    def value(self, t: float, side: str = "right") -> np.ndarray:
        """``u(t+)`` (``side="right"``) or ``u(t-)`` (``"left"``), linear between the knots."""
        tk, v = self.times, self.values
        if side == "right":
            i = int(np.searchsorted(tk, t, side="right")) - 1
            if i >= tk.size - 1:
                return v[-1].copy()
            i = max(i, 0)
        else:
            j = int(np.searchsorted(tk, t, side="left"))
            if j <= 0:
                return v[0].copy()
            i = min(j, tk.size - 1) - 1
        t0, t1 = tk[i], tk[i + 1]
        w = min(max((t - t0) / (t1 - t0), 0.0), 1.0)
        return (1.0 - w) * v[i] + w * v[i + 1]

    def pieces(self, a: float, b: float):
        """``[(ta, tb, u(ta+), u(tb-)), ...]`` covering ``[a, b]``, split at the knots."""
        inner = np.unique(self.times[(self.times > a) & (self.times < b)])
        cuts = np.concatenate(([a], inner, [b]))
        return [(ta, tb, self.value(ta, "right"), self.value(tb, "left")) for ta, tb in zip(cuts[:-1], cuts[1:])]


def state_labels(n: int) -> tuple:
    return ("phi0", *(f"theta{s}" for s in range(1, n)), "w0", *(f"dtheta{s}" for s in range(1, n)))


def _inputs(model, time, inputs, M_N):
    if isinstance(inputs, PiecewiseLinearInput):
        return inputs, None
    if isinstance(inputs, PiecewiseConstantAcceleration):
        if model.system != "fixed-end":
            raise ParameterError("inputs", "profile", "a rotor profile drives the fixed-end system")
        return PiecewiseLinearInput.from_profile(inputs, float(time[-1]), M_N), None
    u = np.asarray(inputs, float)
    if u.shape != (time.size, 2):
        raise ParameterError("inputs", u.shape, f"expected samples of shape ({time.size}, 2)")
    return PiecewiseLinearInput(time, u), u


def _linear_path(model, time, pl, u, x):
    """The linear chain: ``stepper.simulate`` on samples, else the ExactStepper piece by piece."""
    n = model.n
    sysm = model.chain.fixed_end() if model.system == "fixed-end" else model.chain.free()
    out = np.empty((time.size, 2 * n))
    if model.system == "free":
        if u is not None:
            r = linear_simulate(sysm, time, u, x0=x[:n] @ model.P.T, v0=x[n:] @ model.P.T, hold="foh")
            return np.hstack([r.x, r.xdot]) @ model.Tinv.T
        st = ExactStepper(sysm, hold="foh", rtol=0.0)
        xa = model.T @ x
        out[0] = x
        for k in range(time.size - 1):
            for ta, tb, ua, ub in pl.pieces(time[k], time[k + 1]):
                xa = st.step(xa, ua, ub, tb - ta)
            out[k + 1] = model.Tinv @ xa
        return out
    th = np.concatenate([x[1:n], x[n + 1:]])
    phi, w = x[0], x[n]
    if u is not None:
        r = linear_simulate(sysm, time, u, x0=th[:n - 1], v0=th[n - 1:], hold="foh")
        dt = np.diff(time)
        eps = u[:, 0]
        w_all = w + np.concatenate([[0.0], np.cumsum(0.5 * (eps[1:] + eps[:-1]) * dt)])
        ph = phi + np.concatenate([[0.0], np.cumsum(dt * (w_all[:-1] + dt * (eps[:-1] / 3 + eps[1:] / 6)))])
        return np.column_stack([ph, r.x, w_all, r.xdot])
    st = ExactStepper(sysm, hold="foh", rtol=0.0)
    out[0] = x
    for k in range(time.size - 1):
        for ta, tb, ua, ub in pl.pieces(time[k], time[k + 1]):
            d = tb - ta
            th = st.step(th, ua, ub, d)
            phi += d * (w + d * (ua[0] / 3 + ub[0] / 6))
            w += 0.5 * d * (ua[0] + ub[0])
        out[k + 1] = np.concatenate([[phi], th[:n - 1], [w], th[n - 1:]])
    return out


def simulate(model: NonlinearChain, time, inputs, *, M_N: float = 0.0, x0=None, mode0=None,
             stepper: PiecewiseStepper | None = None, max_events: int = 200) -> TimeResponse:
    """Simulate ``model`` exactly at the samples ``time`` (events located inside the steps).

    Parameters
    ----------
    model : NonlinearChain
    time : array (n,), strictly increasing
    inputs : PiecewiseLinearInput, PiecewiseConstantAcceleration (fixed-end) or array (n, 2)
        ``(eps0, M_N)`` (fixed-end) or ``(M0, M_N)`` (free), on the motor axis.
    M_N : float
        Constant drag with a profile input.
    x0 : array (2n,), optional
        Initial ``[y, v]`` (see :mod:`~torsionchain.nonlinear.model`); rest by default (and the
        profile's ``phi_start``, ``w_start``).
    mode0 : tuple, optional
        Initial mode; by default :meth:`NonlinearChain.initial_mode`.
    """
    time = np.asarray(time, float)
    if time.ndim != 1 or time.size < 2 or np.any(np.diff(time) <= 0):
        raise ParameterError("time", time.tolist()[:4], "must be strictly increasing, at least 2 samples")
    pl, u = _inputs(model, time, inputs, M_N)
    n = model.n
    x = np.zeros(2 * n) if x0 is None else np.asarray(x0, float).copy()
    if x0 is None and isinstance(inputs, PiecewiseConstantAcceleration):
        x[0], x[n] = inputs.phi_start, inputs.w_start
    if model.is_linear:
        states = _linear_path(model, time, pl, u, x)
        modes = np.tile(model.default_mode(), (time.size, 1))
        return _response(model, time, states, modes, pl, [], dict(path="linear"))
    st = stepper or PiecewiseStepper(model, max_events=max_events)
    mode = tuple(mode0) if mode0 is not None else model.initial_mode(x, pl.value(time[0]))
    states = np.empty((time.size, 2 * n))
    modes = np.empty((time.size, len(mode)), int)
    states[0], modes[0] = x, mode
    events, worst = [], 0
    for k in range(time.size - 1):
        n_step = 0
        for ta, tb, ua, ub in pl.pieces(time[k], time[k + 1]):
            x, mode, ev = st.step(x, mode, ua, ub, tb - ta, t0=ta)
            events += ev
            n_step += len(ev)
        worst = max(worst, n_step)
        states[k + 1], modes[k + 1] = x, mode
    info = dict(path="piecewise-exact", mode0=list(modes[0]), max_events_per_step=worst,
                chatter=sum(e["element"] == "chatter" for e in events))
    return _response(model, time, states, modes, pl, events, info)


def _response(model, time, states, modes, pl, events, info) -> TimeResponse:
    n, ch = model.n, model.chain
    u = np.array([pl.value(t) for t in time])
    z = np.column_stack([states, u, np.ones(time.size), np.zeros((time.size, 3))])
    names, cols = [], []
    lnames = ("T01", "F12", "T23") if model.n_links == 3 else tuple(f"load{s}" for s in range(model.n_links))
    for s in range(model.n_links):
        red = np.zeros(time.size)
        for m in np.unique(modes[:, s]):
            sel = modes[:, s] == m
            red[sel] = z[sel] @ model.load_form(s, int(m))
        names.append(lnames[s])
        cols.append(red / ch.link_factor[s])
    k = model.fbody
    fr = np.zeros(time.size)
    if not model.friction.is_zero:
        w = z @ model.speed_form(k)
        held = np.array([model.held_torque_form(tuple(mm)) @ zz for mm, zz in zip(modes, z)])
        sig = modes[:, -1] if model.friction.has_events else np.zeros(time.size)
        fr = np.where(sig == 0, -held, -sig * model.Mf - model.bv * w) if model.friction.has_events else (
            -model.bv * w)
        fr = fr * ch.ratio[k]
    contact = modes[:, 1] if model.n_links == 3 else np.ones(time.size)
    stuck = (modes[:, -1] == 0).astype(float) if model.friction.has_events else np.zeros(time.size)
    names += ["mesh_contact", f"stuck{k}", "friction_torque"]
    cols += [contact.astype(float), stuck, fr]
    if model.n_links == 3:
        names += ["contact01", "contact23"]
        cols += [modes[:, 0].astype(float), modes[:, 2].astype(float)]
    info = dict(info, events=events, n_events=len(events), system=model.system,
                half_gap=model.half_gap.tolist())
    return TimeResponse(time, np.column_stack(cols), names, states=states, state_labels=state_labels(n),
                        inputs=u, input_labels=model.input_names(),
                        title=f"nonlinear {model.system} chain", info=info)


def nonlinear_errors(resp: TimeResponse, model: NonlinearChain, window: float = 5e-3) -> dict:
    """What an engineer reads off a run with backlash and friction (for ``torsionchain errors``).

    Returns
    -------
    dict
        ``lost_motion`` [rad, motor axis]: the largest rotor travel while the mesh was open;
        ``impact_force`` [N]: the largest mesh force within ``window`` after a closing (samples);
        ``impact_speed`` [m/s]: the largest closing speed of the mesh; ``n_impacts``;
        ``stop_error`` [rad, actuator axis]: ``theta_N / i_0N`` at the end;
        ``stick_time`` [s]: total time stuck; ``n_events``.
    """
    ev = [e for e in resp.info.get("events", []) if e["element"] != "chatter"]
    n, t = model.n, resp.time
    lost, opened = 0.0, None
    closings = []
    for e in ev:
        if e["element"] != "mesh":
            continue
        if e["after"] == 0:
            opened = e["state"][0]
        else:
            closings.append(e)
            if opened is not None:
                lost = max(lost, abs(e["state"][0] - opened))
                opened = None
    peak = 0.0
    if "F12" in resp:
        for e in closings:
            sel = (t >= e["time"]) & (t <= e["time"] + window)
            if np.any(sel):
                peak = max(peak, float(np.max(np.abs(resp["F12"][sel]))))
    stick = 0.0
    stuck_since = t[0] if (model.friction.has_events and resp[f"stuck{model.fbody}"][0] == 1) else None
    for e in ev:
        if e["element"] != "friction":
            continue
        if e["after"] == 0 and stuck_since is None:
            stuck_since = e["time"]
        elif e["after"] != 0 and stuck_since is not None:
            stick += e["time"] - stuck_since
            stuck_since = None
    if stuck_since is not None:
        stick += t[-1] - stuck_since
    return dict(lost_motion=lost, impact_force=peak, n_impacts=len(closings),
                impact_speed=max((abs(e["rate"]) for e in closings), default=0.0),
                stop_error=float(resp[f"theta{n - 1}"][-1] / model.chain.ratio[-1]),
                stick_time=stick, n_events=len(ev))
