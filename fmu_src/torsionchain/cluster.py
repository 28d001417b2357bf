"""The one way this package opens a Dask cluster: :func:`cluster_client`.

Used by the sweeps (:mod:`torsionchain.sweep`), the Monte Carlo tolerance studies
(:mod:`torsionchain.tolerance`) and the population cross-validation
(:mod:`torsionchain.validation.population`).  It sits below all of them (it imports only
:mod:`torsionchain.params`), so peers of one rank can share it.  ``dask.distributed`` (the
``sweep`` extra) is imported only when a client is opened.
"""
from __future__ import annotations

import contextlib
import warnings

from .params import ParameterError

__all__ = ["ONE_BLAS_THREAD", "cluster_client"]

#: environment of LocalCluster workers: one BLAS thread each (tasks also limit it with threadpoolctl)
ONE_BLAS_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@contextlib.contextmanager
def cluster_client(scheduler=None, n_workers: int = 2, timeout: float = 60.0):
    """A ``dask.distributed`` client: on ``scheduler`` (an address), or on a LocalCluster of
    ``n_workers`` one-thread processes with one BLAS thread each.  Waits at most ``timeout`` s for a
    worker (all ``n_workers`` of a local cluster), then raises :class:`ParameterError` (field ``scheduler``); closes what it started."""
    from dask.distributed import Client, LocalCluster  # noqa: PLC0415

    cluster = None
    if scheduler:
        try:
            client = Client(scheduler, timeout=timeout)
        except (OSError, TimeoutError) as exc:
            raise ParameterError("scheduler", scheduler, f"cannot connect within {timeout:g} s: "
                                                         f"{str(exc).splitlines()[0][:120]}") from None
    else:
        if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
            raise ParameterError("workers", n_workers, "must be an integer >= 1")
        with warnings.catch_warnings():      # its HTTP server moves off a busy port 8787: not news
            warnings.filterwarnings("ignore", message="Port .* is already in use")
            cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None, env=dict(ONE_BLAS_THREAD))
        client = Client(cluster)
    try:
        try:
            # a local cluster: all its workers (a sweep plans its tasks for the threads it sees)
            client.wait_for_workers(n_workers if cluster is not None else 1, timeout=timeout)
        except TimeoutError:
            raise ParameterError("scheduler", scheduler, f"no worker joined within {timeout:g} s "
                                                         f"(start one: dask worker {scheduler})") from None
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
