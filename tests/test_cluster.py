"""A real Dask cluster: ``dask scheduler`` and ``dask worker`` processes on 127.0.0.1.

The workers run in their own folder (not the client's), so a relative ``--fmu`` path only works
when the client resolves it.  Results must equal the in-process ones; a worker killed mid-run
must not lose work.  Every process is started in its own session and stopped by its id in the
fixture's finalizer.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("distributed")

from torsionchain import tolerance as T  # noqa: E402
from torsionchain.presets import preset_chain  # noqa: E402
from torsionchain.sweep import SweepGrid, closed_form_points, parse_range, run_sweep  # noqa: E402

BIN = Path(sys.executable).parent
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen) -> None:
    """End ``proc`` and its children (its own session) by its id: SIGTERM, then SIGKILL."""
    if proc.poll() is not None:
        return
    for sig, wait in ((signal.SIGTERM, 10), (signal.SIGKILL, 5)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            continue


class _Cluster:
    def __init__(self, root: Path, n_workers: int = 2):
        self.root = root
        self.procs: dict[str, subprocess.Popen] = {}
        port = _free_port()
        self.address = f"tcp://127.0.0.1:{port}"
        wdir = root / "workers"
        wdir.mkdir()
        self._start("scheduler", [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                  "--no-dashboard", "--idle-timeout", "600"], wdir)
        for i in range(n_workers):
            self._start(f"w{i}", [str(BIN / "dask"), "worker", self.address, "--host", "127.0.0.1",
                                  "--nthreads", "1", "--nworkers", "1", "--no-dashboard", "--name", f"w{i}",
                                  "--death-timeout", "60", "--memory-limit", "0"], wdir)
        from dask.distributed import Client  # noqa: PLC0415

        with Client(self.address, timeout=30) as c:          # the scheduler answers
            if n_workers:
                c.wait_for_workers(n_workers, timeout=60)

    def _start(self, name, cmd, cwd):
        log = open(self.root / f"{name}.log", "wb")          # noqa: SIM115 - closed with the process
        self.procs[name] = subprocess.Popen(cmd, cwd=cwd, env=ENV, stdout=log, stderr=subprocess.STDOUT,
                                            start_new_session=True)

    def stop(self):
        for name in [n for n in self.procs if n != "scheduler"] + ["scheduler"]:
            _stop(self.procs[name])


@pytest.fixture
def cluster(tmp_path):
    c = None
    try:
        c = _Cluster(tmp_path)
        yield c
    finally:
        if c is not None:
            c.stop()


def _cli(args, cwd, timeout=300):
    proc = subprocess.run([str(BIN / "torsionchain"), *args], cwd=cwd, env=ENV, capture_output=True, text=True,
                          timeout=timeout)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc


def _table(path: Path):
    with open(path) as f:
        cols = f.readline().strip().split(",")
    return cols, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


#: Results computed in a worker process against the same computation here: other BLAS thread
#: counts reorder the sums of the eigensolves and products (a few eps, times the modal spread
#: (w3/w1)^2 ~ 6e3 of the paper's chain): 1e-11 of a column's peak on any IEEE machine.
CROSS_PROCESS_RTOL = 1e-11


def _close(a, b) -> bool:
    a, b = np.asarray(a, float), np.asarray(b, float)
    peak = np.maximum(np.max(np.abs(b), axis=0), np.finfo(float).tiny)
    return a.shape == b.shape and bool(np.all(np.max(np.abs(a - b), axis=0) <= CROSS_PROCESS_RTOL * peak))


@pytest.mark.slow          # about 15 s: real processes, an FMU sweep
def test_sweeps_and_monte_carlo_on_a_real_cluster(cluster, tmp_path, fmus):
    client_dir = tmp_path / "client"
    (client_dir / "build").mkdir(parents=True)
    shutil.copy(fmus["fixed"], client_dir / "build" / "GearTrainFixedEnd.fmu")
    # closed form: every point equal to the in-process evaluation
    _cli(["sweep", "--scheduler", cluster.address, "--c-scale", "0.5:2:4", "--J-scale", "1,1.5", "--tp",
          "0.05:3:60", "--psi", "0.4", "--out", "cf.csv"], client_dir)
    cols, tab = _table(client_dir / "cf.csv")
    grid = SweepGrid(parse_range("c", "0.5:2:4"), parse_range("J", "1,1.5"), parse_range("tp", "0.05:3:60"),
                     parse_range("psi", "0.4"))
    base = preset_chain("paper")
    # the workers run in other processes with one BLAS thread: the same numbers to reordered sums
    assert _close(tab[:, 4:], closed_form_points(grid.points(), base.J, base.c))
    assert np.array_equal(tab[:, :4], grid.points())
    # FMU sweep with a RELATIVE --fmu path (the workers run elsewhere): equal to a local run
    _cli(["sweep", "--scheduler", cluster.address, "--evaluator", "fmu", "--fmu", "build/GearTrainFixedEnd.fmu",
          "--c-scale", "1", "--J-scale", "1", "--tp", "0.1:0.3:6", "--psi", "0.4", "--out", "fmu.csv"], client_dir)
    _, ftab = _table(client_dir / "fmu.csv")
    g2 = SweepGrid(np.array([1.0]), np.array([1.0]), parse_range("tp", "0.1:0.3:6"), np.array([0.4]))
    _, ref, _ = run_sweep(g2, evaluator="fmu", n_workers=1, fmu_path=fmus["fixed"], progress=False)
    assert np.array_equal(ftab[:, :4], ref[:, :4]) and _close(ftab, ref)
    # Monte Carlo through the CLI: equal to the in-process study
    proc = _cli(["sweep", "--scheduler", cluster.address, "--monte-carlo", "3000", "--vary", "c12=10%,J3=5%",
                 "--seed", "3", "--out", "mc.csv", "--json"], client_dir)
    doc = json.loads(proc.stdout)
    ref = T.monte_carlo(preset_chain("paper"), T.parse_vary("c12=10%,J3=5%"), n=3000, seed=3, n_workers=0)
    mcols, mtab = _table(client_dir / "mc.csv")
    assert mcols == ref.table()[0] and _close(mtab, ref.table()[1])
    assert doc["metrics"]["residual_rad"]["percentiles"]["p99"] == pytest.approx(ref.percentiles["residual_rad"][99.0],
                                                                                 rel=CROSS_PROCESS_RTOL)


def _finished(address) -> int:
    from dask.distributed import Client  # noqa: PLC0415

    with Client(address, timeout=10) as c:
        return c.run_on_scheduler(lambda dask_scheduler: sum(ts.state == "memory"
                                                             for ts in dask_scheduler.tasks.values()))


@pytest.mark.slow
def test_a_killed_worker_loses_no_work(cluster):
    """Kill one of the two workers once the first task is done: every sample still arrives."""
    paper = preset_chain("paper")
    vary = {"c12": ("normal", 0.05)}
    out = {}
    run = threading.Thread(target=lambda: out.update(r=T.monte_carlo(paper, vary, n=32 * T.BLOCK, seed=9,
                                                                     scheduler=cluster.address)))
    run.start()
    t_end = time.monotonic() + 120
    while _finished(cluster.address) < 1 and time.monotonic() < t_end and run.is_alive():
        time.sleep(0.2)
    assert run.is_alive(), "the study ended before a worker could be killed"
    _stop(cluster.procs["w1"])
    run.join(timeout=300)
    assert not run.is_alive()
    ref = T.monte_carlo(paper, vary, n=32 * T.BLOCK, seed=9, n_workers=0)
    assert np.array_equal(out["r"].values, ref.values)


@pytest.mark.slow
def test_no_worker_is_one_line_after_the_timeout(tmp_path):
    c = _Cluster(tmp_path, n_workers=0)
    try:
        t0 = time.monotonic()
        proc = subprocess.run([str(BIN / "torsionchain"), "sweep", "--scheduler", c.address, "--timeout", "3",
                               "--out", str(tmp_path / "s.csv")], env=ENV, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2 and proc.stderr.count("\n") == 2, proc.stderr     # the start line, the error
        assert f"error: scheduler = '{c.address}': no worker joined within 3 s" in proc.stderr
        assert time.monotonic() - t0 < 60 and not (tmp_path / "s.csv").exists()
    finally:
        c.stop()


# ------------------------------------------------------------------ the driver's parts (no processes)
def test_plan_chunk_from_the_cost_per_point():
    from torsionchain.sweep import MIN_TASK_S, TARGET_TASK_S, plan_chunk

    assert plan_chunk(10**8, 1e-6, 8) == 1_000_000                 # 1 s tasks, 100 of them
    assert plan_chunk(10**6, 1e-5, 2) == round(TARGET_TASK_S / 1e-5)   # 10 tasks of 1 s
    assert plan_chunk(40_000, 1e-5, 2) == 5_000                      # balance: 8 tasks, 50 ms each
    assert plan_chunk(1_000, 1e-5, 2) == 1_000                       # 10 ms of work: one task
    assert plan_chunk(40_000, 1e-5, 2) * 1e-5 >= MIN_TASK_S


def test_tables_keep_every_bit(tmp_path):
    """CSV (repr floats) and Parquet read back exactly, subnormals and 17-digit values included."""
    from torsionchain.sweep import write_table

    tab = np.array([[1 / 3, 2.0**-1074, 1e308, -0.1], [np.pi, 1 + 2**-52, 123456789.12345679, 0.0]])
    write_table(tmp_path / "t.csv", ["a", "b", "c", "d"], tab)
    assert np.array_equal(np.loadtxt(tmp_path / "t.csv", delimiter=",", skiprows=1), tab)
    pq = pytest.importorskip("pyarrow.parquet")
    write_table(tmp_path / "t.parquet", ["a", "b", "c", "d"], tab)
    back = pq.read_table(tmp_path / "t.parquet")
    assert back.column_names == ["a", "b", "c", "d"]
    assert np.array_equal(np.column_stack([back[c].to_numpy() for c in "abcd"]), tab)


def test_fmu_bytes_for_a_worker_that_cannot_read_the_path(tmp_path):
    from torsionchain.sweep import _local_copy

    data = b"PK\x03\x04 not really an FMU"
    got = Path(_local_copy(str(tmp_path / "nowhere" / "GearTrainFixedEnd.fmu"), data))
    assert got.read_bytes() == data
    here = tmp_path / "x.fmu"
    here.write_bytes(b"other")
    assert _local_copy(str(here), data) == str(here)               # readable: used as it is


def test_local_sweep_is_split_by_threads_and_streamed(tmp_path):
    """A LocalCluster of two workers: chunks from the measured cost give several tasks per thread,
    and the Parquet file streamed in the grid's order equals the in-memory evaluation."""
    pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    grid = SweepGrid(parse_range("c", "0.5:2:20"), parse_range("J", "0.5:2:10"), parse_range("tp", "0.05:3:400"),
                     parse_range("psi", "0.2,0.4"))
    cols, table, info = run_sweep(grid, n_workers=2, progress=False, out=tmp_path / "s.parquet")
    assert info["threads"] == 2 and info["tasks"] == -(-grid.size // info["chunk"])
    assert info["tasks"] >= 2 * info["threads"]
    base = preset_chain("paper")
    ref = np.hstack([grid.points(), closed_form_points(grid.points(), base.J, base.c)])
    back = pq.read_table(tmp_path / "s.parquet")
    assert back.column_names == cols
    assert np.array_equal(np.column_stack([back[c].to_numpy() for c in cols]), ref)
    assert np.array_equal(table, ref)
