"""The batch path on a loaded machine: default BLAS threads against one thread.

:func:`torsionchain.response.batch_response` limits its own BLAS pool
(:func:`torsionchain.threads.single_blas_thread`); this check shows that the limit holds.  The
paper's 8 s run-up at dt = 1e-5 s (800 001 samples) is run alternately with the environment as
it is (``default``) and inside ``threadpoolctl.threadpool_limits(1)`` (``one thread``), in pairs,
once on the machine as it is (``idle``) and once with a CPU burner on every core (``busy``,
:func:`cpu_burner`).  The ratio default / one thread is the median of the pair ratios with its
spread (:func:`.ratios.paired_ratio`); the target is <= 1.2 in both cases.  Each side of a
pair is ``calls`` consecutive calls (about 20 ms each idle), so that one scheduler time slice
does not decide a pair.  For reference (no target), the busy case also measures the kernel
without the limit (:func:`torsionchain.stepper.propagate` called directly): there OpenBLAS
threads compete with the burners for the cores.
"""
from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time

import numpy as np

from .ratios import paired_ratio

__all__ = ["cpu_burner", "bench_loaded", "loaded_pair", "TARGET_RATIO", "SAMPLES"]

#: target of the ratio default threads / one thread, idle and busy
TARGET_RATIO = 1.2
#: the paper's 8 s run-up at dt = 1e-5 s
SAMPLES = 800_001

#: one burner: spins until killed, and ends itself after ``seconds`` (SIGALRM) should its parent die
_BURN = "import signal, sys\nsignal.alarm(int(sys.argv[1]))\nwhile True:\n    pass\n"


@contextlib.contextmanager
def cpu_burner(seconds: float = 60.0, processes: int | None = None):
    """Context manager: ``processes`` (default: one per core) busy-loop processes for the block.

    Each runs ``while True: pass``, bounded in time twice: killed (SIGKILL) when the block ends,
    however it ends, and ending itself after ``seconds`` (an alarm) if this process dies first.
    Yields the list of :class:`subprocess.Popen`.
    """
    n = processes if processes is not None else (os.cpu_count() or 1)
    if n < 1 or not seconds > 0:
        raise ValueError(f"cpu_burner: processes = {n}, seconds = {seconds}: need >= 1 and > 0")
    procs = []
    try:
        for _ in range(n):
            procs.append(subprocess.Popen([sys.executable, "-c", _BURN, str(max(1, int(np.ceil(seconds))))],
                                          stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL))
        time.sleep(0.2)                         # the burners are spinning before the block starts
        yield procs
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
        for p in procs:
            p.wait()


def _case():
    from .peers import DT, setup_case  # noqa: PLC0415

    ch, prof, _ = setup_case()
    fx = ch.fixed_end()
    t = np.arange(SAMPLES) * DT
    return fx, t, prof.eps(t)


def _uncontrolled(case):
    """The batch path's kernel without its thread limit: ``propagate`` on the same discretization."""
    from ..stepper import discretize, propagate  # noqa: PLC0415

    fx, t, eps = case
    A, Bu = fx.state_space()
    d = discretize(A, Bu[:, :1], float(t[1] - t[0]), "zoh")
    u, C = eps.reshape(-1, 1), np.eye(2 * fx.n_dof)[: fx.n_dof]
    return lambda: propagate(d, u, C)


def loaded_pair(pairs: int = 11, case=None, calls: int = 3, call=None) -> dict:
    """Default-thread over one-thread wall time of the batch call, ``pairs`` alternating pairs.

    The one-thread call runs inside ``threadpoolctl.threadpool_limits(1)`` (entered before the
    clock starts); the default call with the BLAS pools as the environment left them.  Each side
    of a pair times ``calls`` consecutive calls.  ``call`` replaces the batch call.  Returns
    :func:`.ratios.paired_ratio`'s dict (``a_s``: default, ``b_s``: one thread) with
    ``default_blas_threads``, the BLAS pools' thread counts outside the limit.
    """
    from threadpoolctl import threadpool_limits  # noqa: PLC0415

    from ..response import batch_response  # noqa: PLC0415
    from ..threads import blas_threads  # noqa: PLC0415

    fx, t, eps = case if case is not None else _case()
    if call is None:
        call = lambda: batch_response(fx, t, eps, hold="zoh")   # noqa: E731

    def default():
        t0 = time.perf_counter()
        for _ in range(calls):
            call()
        return (time.perf_counter() - t0) / calls

    def one_thread():
        with threadpool_limits(limits=1):
            t0 = time.perf_counter()
            for _ in range(calls):
                call()
            return (time.perf_counter() - t0) / calls

    call()                                       # warm-up: discretization cached, pages touched
    m = paired_ratio(default, one_thread, pairs=pairs)
    m["default_blas_threads"] = blas_threads()
    return m


def bench_loaded(quick: bool = False, log=print) -> dict:
    """The loaded-machine check: ``idle`` and ``busy`` (a burner per core) ratios, with spreads.

    Keys: ``samples``, ``pairs``, ``calls`` (per side of a pair), ``burners``, ``target_ratio``,
    and ``idle`` / ``busy`` / ``busy_uncontrolled`` (the reference without the limit), each with
    ``ratio`` (median), ``ratio_spread`` ([min, max]), ``ratio_runs``, ``default_s`` and
    ``one_thread_s`` (medians, per call) and ``default_blas_threads``.
    """
    pairs, calls = (7, 4) if quick else (11, 6)
    case = _case()
    out = {"samples": SAMPLES, "pairs": pairs, "calls": calls, "burners": os.cpu_count() or 1,
           "target_ratio": TARGET_RATIO}
    for name in ("idle", "busy", "busy_uncontrolled"):
        with (contextlib.nullcontext() if name == "idle" else cpu_burner(120.0)):
            m = loaded_pair(pairs, case, calls, call=_uncontrolled(case) if name == "busy_uncontrolled" else None)
        out[name] = {"ratio": m["ratio"], "ratio_spread": m["ratio_spread"], "ratio_runs": m["ratio_runs"],
                     "default_s": m["a_s"], "one_thread_s": m["b_s"],
                     "default_blas_threads": m["default_blas_threads"]}
        log(f"loaded check ({name.replace('_', ', ')}): default threads {m['a_s'] * 1e3:.1f} ms, one thread "
            f"{m['b_s'] * 1e3:.1f} ms, ratio {m['ratio']:.2f} ({m['ratio_spread'][0]:.2f}..{m['ratio_spread'][1]:.2f}, "
            f"{pairs} pairs)")
    return out
