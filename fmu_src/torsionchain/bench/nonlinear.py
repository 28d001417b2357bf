"""The cost of a step with an event against one without, for ``torsionchain bench``.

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


#: the rattling case of :func:`bench_native_rattle`: the paper-physical fixed-end train (undamped
#: mesh) with a 10 um gap and stiction on the actuating element, driven by eps0 = +-200 rad/s^2
#: reversing every 36 ms (a whole number of the 1-2-3 ms step cycle: both steppings see the same drive)
RATTLE_LINKS = dict(backlash=1e-5, Mf=2.0, bv=0.1, Mst=3.0)
RATTLE_DRIVE = (200.0, 0.036)
RATTLE_T = 10.0


def _links_bench(exe, d, guid, steps, params, drive_vr, amp, logging):
    """One run of ``links_bench``: per simulated second the wall time, the CPU time, the steps and
    the events (counted with logging on)."""
    import subprocess  # noqa: PLC0415

    cmd = [str(exe), str(d), "GearTrainFixedEnd", guid, repr(RATTLE_T), steps,
           ",".join(f"{k}={v!r}" for k, v in params.items()), drive_vr, repr(amp), repr(RATTLE_DRIVE[1]),
           str(int(logging))]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    if proc.returncode != 0 or "done" not in proc.stdout:
        raise RuntimeError(f"links_bench failed ({proc.returncode}): {proc.stderr[-1000:]}")
    rows = [ln.split() for ln in proc.stdout.splitlines() if ln.startswith("second")]
    return (np.array([float(r[3]) for r in rows]), np.array([float(r[5]) for r in rows]),
            np.array([int(r[7]) for r in rows]), np.array([int(r[9]) for r in rows]))


def _rattle_summary(walls, cpus, rest_wall, rest_cpu, n_steps, events) -> dict:
    """Per stepping: the median cost of each simulated second over the repeats (wall and CPU),
    last over first per repeat (median, spread), the real-time factor of the dearest second, the
    cost per located event ((cost - cost at rest) / events)."""
    out = {}
    for key, W, rest in (("", np.array(walls), rest_wall), ("_cpu", np.array(cpus), rest_cpu)):
        ratio = W[:, -1] / W[:, 0]
        per_s = np.median(W, axis=0)
        total = float(np.median(W.sum(axis=1)))
        rf = 1.0 / W.max(axis=1)
        out.update({f"per_second{key}_s": per_s.tolist(), f"first{key}_s": float(per_s[0]),
                    f"last{key}_s": float(per_s[-1]), f"last_over_first{key}": float(np.median(ratio)),
                    f"last_over_first{key}_spread": [float(ratio.min()), float(ratio.max())],
                    f"realtime_factor{key}": float(np.median(rf)),
                    f"realtime_factor{key}_spread": [float(rf.min()), float(rf.max())],
                    f"per_1ms_step{key}_s": float(per_s.max() / 1000.0), f"rest{key}_s": float(rest),
                    f"per_event{key}_s": float(max(total - rest, 0.0) / max(events.sum(), 1))})
    out.update({"steps": int(n_steps.sum()), "events_per_s": events.tolist()})
    return out


def bench_native_rattle(quick: bool = False, log=print) -> dict:
    """The native ``GearTrainFixedEnd`` with the links over 10 s of rattling, second by second.

    A plain C host (``native/c/links_bench.c``) steps the FMU (built here) at h = 1 ms and with h
    cycling 1, 2, 3 ms, timing each ``fmi2DoStep`` (wall and thread CPU time) with logging off, the
    two steppings in alternating rounds (each sees the same load); a run with logging on counts the
    located events per second; the same FMU at rest (no drive: no event, the full search on every
    interval) gives the cost of a step without events.  Returns, per stepping
    (:func:`_rattle_summary`), the cost of each simulated second (median of the repeats),
    ``last_over_first`` with its spread over the repeats, ``realtime_factor`` (1 s over the dearest
    second, median and spread over the repeats), ``events_per_s`` and ``per_event_s``; each also
    from the CPU time (``..._cpu``: on a shared machine the wall time counts the other processes).
    """
    import tempfile  # noqa: PLC0415
    import zipfile  # noqa: PLC0415
    from pathlib import Path  # noqa: PLC0415
    from xml.etree.ElementTree import fromstring  # noqa: PLC0415

    from ..native.build import NativeBuildError, build_one, c_source_dir, find_compiler, fmi_headers_dir  # noqa: PLC0415
    from ..hosts.cross import LINUX64  # noqa: PLC0415
    from ..presets import PAPER_PHYSICAL  # noqa: PLC0415
    import subprocess  # noqa: PLC0415

    cc = find_compiler()
    if cc is None:
        raise NativeBuildError("no C compiler found")
    repeats = 3 if quick else 5
    out = {"case": dict(RATTLE_LINKS, eps0=RATTLE_DRIVE[0], reversal_s=RATTLE_DRIVE[1], t_end_s=RATTLE_T),
           "repeats": repeats}
    steppings = (("h_1ms", "0.001"), ("h_cycling_1_2_3ms", "0.001,0.002,0.003"))
    with tempfile.TemporaryDirectory(prefix="tc-rattle-") as tmp:
        exe = Path(tmp) / "links_bench"
        proc = subprocess.run([cc, "-O2", f"-I{fmi_headers_dir()}", "-o", str(exe),
                               str(c_source_dir() / "links_bench.c"), "-ldl", "-lm"], capture_output=True, text=True)
        if proc.returncode != 0:
            raise NativeBuildError(f"compiling links_bench failed:\n{proc.stderr}")
        fmu = build_one("GearTrainFixedEnd", tmp, validate=False, platforms=(LINUX64,))   # the host's binary only
        d = Path(tmp) / "fmu"
        with zipfile.ZipFile(fmu) as z:
            z.extractall(d)
        root = fromstring((d / "modelDescription.xml").read_bytes())
        vr = {sv.get("name"): sv.get("valueReference") for sv in root.find("ModelVariables")}
        params = {vr[k]: v for k, v in dict(PAPER_PHYSICAL, **RATTLE_LINKS).items()}
        args = (exe, d.resolve(), root.get("guid"))
        runs = {name: [] for name, _ in steppings}
        for _ in range(repeats):                            # alternating rounds
            for name, steps in steppings:
                runs[name].append(_links_bench(*args, steps, params, vr["eps0"], RATTLE_DRIVE[0], False))
        for name, steps in steppings:
            rests = [_links_bench(*args, steps, params, vr["eps0"], 0.0, False) for _ in range(2)]
            _, _, n_steps, events = _links_bench(*args, steps, params, vr["eps0"], RATTLE_DRIVE[0], True)
            r = _rattle_summary([w for w, _, _, _ in runs[name]], [c for _, c, _, _ in runs[name]],
                                min(w.sum() for w, _, _, _ in rests), min(c.sum() for _, c, _, _ in rests),
                                n_steps, events)
            out[name] = r
            for key, what in (("", "wall"), ("_cpu", "CPU")):
                lo, hi = r[f"last_over_first{key}_spread"]
                rlo, rhi = r[f"realtime_factor{key}_spread"]
                log(f"native rattle ({name}, {what}): {r[f'first{key}_s'] * 1e3:.1f} ms for the first simulated "
                    f"second, {r[f'last{key}_s'] * 1e3:.1f} ms for the last ({r[f'last_over_first{key}']:.2f}x, "
                    f"spread {lo:.2f}..{hi:.2f}), {r[f'realtime_factor{key}']:.0f}x real time (dearest second, "
                    f"spread {rlo:.0f}..{rhi:.0f}), {int(events.sum() / RATTLE_T)} events/s, "
                    f"{r[f'per_event{key}_s'] * 1e6:.1f} us per event (at rest "
                    f"{r[f'rest{key}_s'] / RATTLE_T * 1e3:.1f} ms per simulated second)")
    return out
