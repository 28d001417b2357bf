"""A loaded machine: the batch path with default BLAS threads within 1.2x of one thread.

A CPU burner (one ``while True: pass`` process per core, bounded in time and killed by the
fixture's finalizer) runs for the duration of the measurement.  The check is a ratio of two
timings taken in alternating pairs under the same load (the median of the pair ratios), not an
absolute time.  The one-thread run is the independent reference: ``threadpoolctl`` limits every
pool from outside, whatever the batch path does inside.
"""
import os
import time

import pytest

pytest.importorskip("threadpoolctl")

from torsionchain.bench.loaded import TARGET_RATIO, cpu_burner, loaded_pair  # noqa: E402


@pytest.fixture
def burner():
    """One busy-loop process per core for at most 60 s; killed when the test ends, however it ends."""
    cm = cpu_burner(seconds=60.0)
    procs = cm.__enter__()
    try:
        yield procs
    finally:
        cm.__exit__(None, None, None)
        assert all(p.poll() is not None for p in procs)       # none left running


def test_burner_is_bounded_and_killed():
    with cpu_burner(seconds=30.0, processes=1) as procs:
        assert procs[0].poll() is None
    assert procs[0].returncode is not None
    t0 = time.perf_counter()
    with cpu_burner(seconds=1.0, processes=1) as procs:       # ends itself on its alarm
        procs[0].wait(timeout=20)
    assert procs[0].returncode != 0 and time.perf_counter() - t0 < 20
    with pytest.raises(ValueError, match="processes = 0"):
        with cpu_burner(processes=0):
            pass


def test_default_threads_within_1p2_of_one_thread_under_load(burner):
    assert len(burner) == (os.cpu_count() or 1) and all(p.poll() is None for p in burner)
    m = loaded_pair(pairs=9, calls=6)
    assert all(p.poll() is None for p in burner)              # the load held for the whole measurement
    assert len(m["ratio_runs"]) == 9
    assert m["ratio"] <= TARGET_RATIO, (
        f"default/one-thread = {m['ratio']:.2f} (pairs {[round(r, 2) for r in m['ratio_runs']]}, "
        f"default BLAS threads {m['default_blas_threads']})")
